//! Locating the tumor under the tip (`[location]`): every hit's measured contacts (the
//! contour-following waypoints, or the deepest point of a discrete probe) moved from the tip
//! centre down to the rigid surface it presses on, using only what the trial measured.
//!
//! Per hit, the loading curve (travel along the cell's normal against the force along it, from
//! the runtime's own ticks) is fitted by the densifying-layer law ([`seebelow_control::tissue`])
//! under the calibrated cover (the skin, `cover_thickness_m`, with half force
//! `cover_half_force_ratio` times the bulk's): the bulk's capacity `A` and half force `B`; the
//! trial's `B` is the lower quartile of its hits' good fits ([`HALF_FORCE_QUANTILE`]; it
//! depends on the tissue and the tip, not on the thickness). At each contact, with the undeformed skin under the tip from the
//! registered grid (point and normal, bilinear over the cell corners): indentation
//! `δ = (skin − tip)·n + a`, force `F = f·n`; the column's thickness `t` is what the law needs
//! to compress by `δ` under `F` ([`seebelow_control::tissue::column_m`]), the tissue left under
//! the tip `t − δ`, and the located point `tip − (a + t − δ)·n`. `ε_m`
//! (`compressible_fraction`) and the cover are measured once by `seebelow calibrate-tissue`;
//! with no cover (`cover_thickness_m = 0`) the law is one layer, `t = δ·(B + F)/(ε_m·F)`.
//!
//! Past the rim: along one trace, the felt slope `|f − (f·n)n| / f·n` (the reaction's tilt
//! off the skin normal) rises down the tumor's flank and collapses where the tip leaves the
//! wall for the deep tissue beyond; the contacts that have lost most of the trace's steepest
//! slope over a deeper column than the steepest contact's are left out ([`rim_cut`]).
//!
//! With `method = "map"` the column comes instead from a calibrated map that assumes no law
//! ([`seebelow_tissue::map`], `seebelow calibrate-tissue` with three or more reference depths):
//! each contact's `(δ, F)` is interpolated between reference curves of known depth, with an
//! uncertainty and an extrapolation flag, and every palpation's loading curve is inverted at
//! each of its forces to tell whether the trial's tissue is the calibrated one ([`Quality`]).
//!
//! Healthy tissue the tumor test let through (a thin fat layer reaches f_thres before
//! d_thres): every palpation's peak, misses too, is inverted to its column, the deepest is
//! healthy tissue's floor, and a hit that never met a wall with a column that deep is left out
//! (`healthy_margin_m`). Units: SI.

use nalgebra::{UnitQuaternion, Vector3};
use schemars::JsonSchema;
use seebelow_sdk::{Grid, GridCell, Vec3};
use seebelow_tissue::law::{Cover, LoadingFit, column_m, felt_slope, fit_covered, quantile};
use seebelow_tissue::{Quality, TissueMap};
use serde::{Deserialize, Serialize};

use crate::control::{Contact, PalpationReport};
use crate::validate::{Invalid, Validate, positive_up_to, show, within};

/// `[location]`: how the tumor surface is located under the tip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LocationSection {
    /// How a contact is inverted to the column under it: `law` (the densifying-layer law
    /// with the keys below) or `map` (the calibrated [`TissueMap`] in `map`, no law assumed).
    pub method: LocateMethod,
    /// The calibrated map (`method = "map"`; `seebelow calibrate-tissue` writes it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<TissueMap>,
    /// Radius of the spherical tip (m): the probe's geometry.
    pub tip_radius_m: f64,
    /// ε_m: the fraction of the tissue's thickness that can compress at all, in (0, 1]
    /// (`seebelow calibrate-tissue` measures it; 1 when not calibrated).
    pub compressible_fraction: f64,
    /// Thickness of the cover layer (skin) over the bulk of the tissue (m); 0 fits one layer
    /// (`seebelow calibrate-tissue` with two reference depths measures it).
    pub cover_thickness_m: f64,
    /// The cover's half force over the bulk's (dimensionless, > 0; from `calibrate-tissue`):
    /// the trial fits the bulk's, the cover's follows.
    pub cover_half_force_ratio: f64,
    /// Smallest force of the loading-curve samples fitted (N).
    pub fit_min_force_n: f64,
    /// Smallest force along the normal at which a contact is located (N).
    pub min_force_n: f64,
    /// Largest root-mean-square residual of a loading-curve fit that is used (m): a curve the
    /// law does not describe (a slip, a second contact) is left out.
    pub max_fit_rms_m: f64,
    /// A trace's contacts whose felt slope (lateral over normal force) is below this fraction
    /// of the trace's steepest, over a deeper column than the steepest contact's, are past the
    /// rim and left out; in [0, 1), 0 keeps every contact.
    pub rim_slope_drop: f64,
    /// A trace whose steepest felt slope stays under this never reached a wall: nothing of it
    /// is cut (dimensionless, lateral over normal force).
    pub rim_min_slope: f64,
    /// A hit whose contacts never met a wall (felt slope under `rim_min_slope`) and whose
    /// peak column is within this of the trial's deepest (hits and misses) is healthy tissue
    /// and left out, in a trial where some hit lies twice this shallower (m, ≥ 0; 0 keeps
    /// every hit).
    pub healthy_margin_m: f64,
    /// Record every hit's fitted loading curve in `location.json` (`curve`: travel m, force N);
    /// `seebelow calibrate-tissue` turns it on to fit the layers.
    pub record_curves: bool,
    /// The discrete probe's tumor test (`[strategy.probe]` `force_threshold_n`,
    /// `depth_threshold_m`), filled in from the strategy's config, not a `[location]` key:
    /// under the map a contact whose column fails it is not on the tumor.
    #[serde(skip)]
    #[schemars(skip)]
    pub tumor_test: Option<TumorTest>,
}

/// The discrete probe's tumor test: tumor where the indentation at `force_threshold_n` stays
/// under `depth_threshold_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TumorTest {
    /// f_thres (N).
    pub force_threshold_n: f64,
    /// d_thres (m).
    pub depth_threshold_m: f64,
}

impl TumorTest {
    /// The deepest column the test calls tumor under `map`: the one that reaches f_thres at
    /// d_thres (m); `None` when the map cannot invert that point.
    pub fn column_m(&self, map: &TissueMap) -> Option<f64> {
        map.invert(self.depth_threshold_m, self.force_threshold_n)
            .map(|i| i.column_m)
    }
}

impl Default for LocationSection {
    fn default() -> Self {
        Self {
            method: LocateMethod::Law,
            map: None,
            tip_radius_m: 0.0025,
            compressible_fraction: 1.0,
            cover_thickness_m: 0.0,
            cover_half_force_ratio: 1.0,
            fit_min_force_n: 1.0,
            min_force_n: 1.0,
            max_fit_rms_m: 2e-4,
            rim_slope_drop: 0.5,
            rim_min_slope: 0.5,
            healthy_margin_m: 0.002,
            record_curves: false,
            tumor_test: None,
        }
    }
}

/// How the locator inverts a contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum LocateMethod {
    /// The densifying-layer law, its constants from `[location]`.
    #[default]
    Law,
    /// The calibrated map in `[location] map`.
    Map,
}

impl LocationSection {
    /// The cover layer the contact law has (none when `cover_thickness_m` is 0).
    pub fn cover(&self) -> Cover {
        Cover {
            capacity_m: self.compressible_fraction * self.cover_thickness_m,
            half_force_ratio: self.cover_half_force_ratio,
        }
    }
}

impl Validate for LocationSection {
    fn validate(&self) -> Result<(), Invalid> {
        positive_up_to("tip_radius_m", self.tip_radius_m, 0.05, "m")?;
        match (&self.method, &self.map) {
            (LocateMethod::Map, None) => {
                return Err(Invalid {
                    key: "map",
                    message: "`method = \"map\"` needs the calibrated `map` that `seebelow calibrate-tissue` writes (three or more reference depths)".into(),
                });
            }
            (_, Some(map)) => map.validate().map_err(|e| Invalid {
                key: "map",
                message: format!("the calibrated map is not usable: {e}"),
            })?,
            _ => {}
        }
        if !(self.compressible_fraction > 0.0 && self.compressible_fraction <= 1.0) {
            return Err(Invalid {
                key: "compressible_fraction",
                message: format!(
                    "`compressible_fraction` = {} must be in (0, 1]",
                    show(self.compressible_fraction)
                ),
            });
        }
        within("cover_thickness_m", self.cover_thickness_m, (0.0, 0.1), "m")?;
        positive_up_to(
            "cover_half_force_ratio",
            self.cover_half_force_ratio,
            1000.0,
            "(cover over bulk)",
        )?;
        within("healthy_margin_m", self.healthy_margin_m, (0.0, 0.05), "m")?;
        positive_up_to("fit_min_force_n", self.fit_min_force_n, 1000.0, "N")?;
        positive_up_to("min_force_n", self.min_force_n, 1000.0, "N")?;
        positive_up_to("max_fit_rms_m", self.max_fit_rms_m, 0.01, "m")?;
        if !(self.rim_slope_drop >= 0.0 && self.rim_slope_drop < 1.0) {
            return Err(Invalid {
                key: "rim_slope_drop",
                message: format!(
                    "`rim_slope_drop` = {} must be in [0, 1)",
                    show(self.rim_slope_drop)
                ),
            });
        }
        positive_up_to(
            "rim_min_slope",
            self.rim_min_slope,
            100.0,
            "(lateral over normal force)",
        )
    }
}

/// One palpation (a hit, or a miss that only tells how deep healthy tissue is): its
/// loading-curve fit and the contacts to locate.
#[derive(Clone, Debug)]
pub struct Hit {
    /// Palpation number.
    pub palpation: u32,
    /// Whether the strategy's tumor test called it a hit.
    pub hit: bool,
    /// The palpated cell.
    pub cell: GridCell,
    /// The loading curve's fit, when it stiffens.
    pub fit: Option<LoadingFit>,
    /// The contacts: the waypoints, or the deepest point of a discrete probe.
    pub contacts: Vec<Contact>,
    /// The contact at the loading curve's peak force.
    pub peak: Option<Contact>,
    /// The loading curve's final rise: travel along the cell's normal from the cell point (m)
    /// and force along it (N), from the last sample under `fit_min_force_n` (which the fit
    /// leaves out) to the peak.
    pub curve: Vec<(f64, f64)>,
}

impl Hit {
    /// A hit's fit and contacts from its report.
    pub fn of(
        palpation: u32,
        cell: &GridCell,
        report: &PalpationReport,
        sec: &LocationSection,
    ) -> Self {
        let n = cell.normal.na();
        let along = |c: &Contact| {
            let travel = (cell.point.na() - c.tip.na()).dot(&n);
            (travel, c.force.na().dot(&n))
        };
        let curve: Vec<(f64, f64)> = report.loading.iter().map(along).collect();
        // The final rise to the largest force: from the last sample below the fit's floor.
        let peak = curve
            .iter()
            .enumerate()
            .filter(|(_, p)| p.1.is_finite())
            .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
            .map(|(i, _)| i);
        // The last sample under the floor stays in (the fit leaves it out): a curve resampled
        // at the floor's force is then bracketed. A lost sample (a sensor dropout, NaN) is
        // left out, not taken for the curve's start.
        let rise: Vec<(f64, f64)> = peak.map_or_else(Vec::new, |peak| {
            let start = curve[..peak]
                .iter()
                .rposition(|p| p.1 < sec.fit_min_force_n)
                .unwrap_or(0);
            curve[start..=peak]
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .copied()
                .collect()
        });
        let fit = peak.and_then(|_| {
            let (s, f): (Vec<f64>, Vec<f64>) = rise.iter().copied().unzip();
            fit_covered(&s, &f, sec.fit_min_force_n, sec.cover())
        });
        let peak = peak.map(|i| report.loading[i]);
        let contacts = match report.waypoints.is_empty() {
            false => report.waypoints.iter().map(|w| w.contact).collect(),
            true => peak.into_iter().collect(),
        };
        Self {
            palpation,
            hit: report.observation.hit != 0,
            cell: *cell,
            fit,
            contacts,
            peak,
            curve: rise,
        }
    }
}

/// The undeformed skin from the registered grid: bilinear in the plane frame over the valid
/// corners of the cell a point lies over.
pub struct Skin<'a> {
    grid: &'a Grid,
    origin: Vector3<f64>,
    to_plane: UnitQuaternion<f64>,
}

impl<'a> Skin<'a> {
    /// The grid's skin.
    pub fn new(grid: &'a Grid) -> Self {
        let frame = grid.info.frame;
        Self {
            grid,
            origin: frame.position.na(),
            to_plane: frame.orientation.na().inverse(),
        }
    }

    /// The skin point and unit outward normal under `p` (base frame); `None` when no valid
    /// cell is near.
    pub fn at(&self, p: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let info = &self.grid.info;
        if info.nu == 0 || info.nv == 0 || !(info.dx > 0.0 && info.dy > 0.0) {
            return None;
        }
        let q = self.to_plane * (p - self.origin);
        let clamp = |x: f64, n: u32| x.clamp(0.0, (n.max(1) - 1) as f64);
        let (u, v) = (clamp(q.x / info.dx, info.nu), clamp(q.y / info.dy, info.nv));
        let (u0, v0) = (u.floor() as u32, v.floor() as u32);
        let (fu, fv) = (u - u0 as f64, v - v0 as f64);
        let from_plane = self.to_plane.inverse();
        let (mut h, mut nrm, mut w_sum) = (0.0, Vector3::zeros(), 0.0);
        for (du, dv, w) in [
            (0, 0, (1.0 - fu) * (1.0 - fv)),
            (1, 0, fu * (1.0 - fv)),
            (0, 1, (1.0 - fu) * fv),
            (1, 1, fu * fv),
        ] {
            let Some(i) = info.index((u0 + du).min(info.nu - 1), (v0 + dv).min(info.nv - 1)) else {
                continue;
            };
            let Some(c) = self.grid.cells.get(i as usize).filter(|c| c.valid != 0) else {
                continue;
            };
            let w = w + 1e-9;
            h += w * (self.to_plane * (c.point.na() - self.origin)).z;
            nrm += w * c.normal.na();
            w_sum += w;
        }
        if w_sum <= 0.0 {
            return None;
        }
        let point = self.origin + from_plane * Vector3::new(q.x, q.y, h / w_sum);
        let normal = nrm.try_normalize(1e-12)?;
        Some((point, normal))
    }
}

/// `location.json`: what the locator fitted and did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LocationRecord {
    /// [`crate::records::SCHEMA_VERSION`].
    #[serde(default)]
    pub schema_version: u32,
    /// The `[location]` it ran with.
    pub section: Option<LocationSection>,
    /// Each hit's loading-curve fit (`null` where the curve did not stiffen).
    pub hits: Vec<HitFit>,
    /// The bulk's half force B used for every contact (the cover's is
    /// `cover_half_force_ratio` times it): the lower quartile of the good fits of the hits
    /// that are not healthy (N; `null` without any: nothing located).
    pub half_force_n: Option<f64>,
    /// Hits whose fit went into it.
    pub fits_used: usize,
    /// Contacts handed in.
    pub contacts: usize,
    /// Contacts located.
    pub located: usize,
    /// Contacts left out for a force below `min_force_n` (or not valid).
    pub low_force: usize,
    /// Contacts left out for lying above the skin or off the grid.
    pub off_skin: usize,
    /// Contacts left out as past the tumor's rim (`rim_slope_drop`).
    #[serde(default)]
    pub past_rim: usize,
    /// The deepest column the tumor test calls tumor under the map (m; `null` under the law).
    #[serde(default)]
    pub tumor_column_m: Option<f64>,
    /// Contacts left out because their column fails the tumor test (deeper than
    /// `tumor_column_m`): healthy tissue the trace reached past the rim.
    #[serde(default)]
    pub not_tumor: usize,
    /// The deepest column under any palpation's peak, hits and misses (m; `null` without a
    /// half force): healthy tissue's floor.
    #[serde(default)]
    pub healthy_depth_m: Option<f64>,
    /// Hits told apart as healthy tissue (`healthy_margin_m`), left out whole.
    #[serde(default)]
    pub healthy: usize,
    /// Their contacts.
    #[serde(default)]
    pub healthy_contacts: usize,
    /// Contacts not located for want of a half force (no hit's fit usable).
    #[serde(default)]
    pub unfitted: usize,
    /// Mean tissue left under the tip over the located contacts (m).
    pub mean_residual_m: f64,
    /// How far the located surface can be trusted.
    #[serde(default)]
    pub quality: Quality,
    /// Why, in words.
    #[serde(default)]
    pub quality_reason: String,
    /// Located contacts outside the calibrated forces or depths (`map`).
    #[serde(default)]
    pub extrapolated: usize,
    /// Loading curves inverted along their forces to judge the tissue (`map`).
    #[serde(default)]
    pub drift_curves: usize,
    /// The median over them of how far the inverted column drifts with the force (m; `map`).
    #[serde(default)]
    pub median_drift_m: Option<f64>,
    /// Every palpated cell was a hit (and there were [`ALL_HITS_MIN`] or more): the tumor test
    /// does not tell healthy tissue apart, and the location is not calibrated.
    #[serde(default)]
    pub all_hits: bool,
    /// Every palpation's loading curve, `[indentation from the skin m, force N]` (only with
    /// `record_curves`: what `seebelow calibrate-tissue` reads).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeCurve>,
}

/// One palpation's loading curve, as recorded for the calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ProbeCurve {
    /// Palpation number.
    pub palpation: u32,
    /// Whether the strategy's tumor test called it a hit.
    pub hit: bool,
    /// `[indentation from the undeformed skin (tip's lowest point) m, force along the normal
    /// N]`, from the last sample under `fit_min_force_n` to the peak force.
    pub curve: Vec<[f64; 2]>,
}

/// One hit's fit, as recorded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct HitFit {
    /// Palpation number.
    pub palpation: u32,
    /// Cell (linear index is not kept here: u, v).
    pub u: u32,
    /// Cell row.
    pub v: u32,
    /// The fit.
    pub fit: Option<LoadingFit>,
    /// At the hit's peak force, located like every contact (`null` when it could not be):
    /// the indentation from the skin (m), the force (N) and what of the column can compress
    /// (m).
    pub peak: Option<Peak>,
    /// The steepest felt slope over the hit's located contacts (lateral over normal force;
    /// `null` without any).
    #[serde(default)]
    pub max_slope: Option<f64>,
    /// Of the hit's contacts, those left out as past the rim.
    #[serde(default)]
    pub past_rim: usize,
    /// Told apart as healthy tissue: never met a wall, as deep as the trial's deepest column.
    #[serde(default)]
    pub healthy: bool,
    /// The fitted loading curve, `[travel m, force N]` (only with `record_curves`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub curve: Vec<[f64; 2]>,
}

/// One contact as the locator saw it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Peak {
    /// Indentation from the undeformed skin, tip radius included (m).
    pub indentation_m: f64,
    /// Force along the skin normal (N).
    pub force_n: f64,
    /// What of the column can compress, `ε_m·t`, with `t` its thickness under the contact
    /// law (m); under the map, the column's thickness `t`.
    pub capacity_m: f64,
    /// Tissue left under the tip, `t − δ` (m).
    pub residual_m: f64,
    /// Felt slope: the force's part across the skin normal over its part along it.
    #[serde(default)]
    pub slope: f64,
    /// Standard uncertainty of the located depth (m; `map` only, 0 under the law).
    #[serde(default)]
    pub sigma_m: f64,
    /// Outside the calibrated forces or depths (`map` only).
    #[serde(default)]
    pub extrapolated: bool,
}

/// The located points and what was done.
pub struct Location {
    /// Points on the estimated rigid surface (m).
    pub points: Vec<Vec3>,
    /// Each point's standard uncertainty along the skin normal (m; 0 under the law).
    pub sigmas: Vec<f64>,
    /// The record.
    pub record: LocationRecord,
}

/// Why a contact was not located.
enum Skip {
    LowForce,
    OffSkin,
}

/// A contact's indentation from the undeformed skin, tip radius included (m), its force along
/// the skin normal (N), and that normal.
fn indentation(
    skin: &Skin,
    sec: &LocationSection,
    c: &Contact,
) -> Result<(f64, f64, Vector3<f64>), Skip> {
    let tip = c.tip.na();
    let (surface, n) = skin.at(&tip).ok_or(Skip::OffSkin)?;
    let force = c.force.na().dot(&n);
    if force.is_nan() || force < sec.min_force_n {
        return Err(Skip::LowForce);
    }
    let delta = (surface - tip).dot(&n) + sec.tip_radius_m;
    if !(delta > 0.0 && delta.is_finite() && tip.iter().all(|x| x.is_finite())) {
        return Err(Skip::OffSkin);
    }
    Ok((delta, force, n))
}

/// The contacts of one trace (as `(capacity A, felt slope)`) that lie past the tumor's rim:
/// a slope below `drop` times the trace's steepest over a larger capacity than the steepest
/// contact's. Nothing when the steepest slope is below `min_slope` or `drop` is 0.
pub fn rim_cut(trace: &[(f64, f64)], drop: f64, min_slope: f64) -> Vec<bool> {
    let steepest = trace
        .iter()
        .filter(|c| c.1.is_finite() && c.0.is_finite())
        .max_by(|a, b| a.1.total_cmp(&b.1));
    match steepest {
        Some(&(a_peak, s_peak)) if drop > 0.0 && s_peak >= min_slope => trace
            .iter()
            .map(|&(a, s)| s < drop * s_peak && a > a_peak)
            .collect(),
        _ => vec![false; trace.len()],
    }
}

/// How a trial inverts its contacts to the columns under them.
#[derive(Clone, Copy)]
enum Inverter<'a> {
    /// The densifying-layer law with the trial's half force (N).
    Law(f64),
    /// The calibrated map.
    Map(&'a TissueMap),
}

/// One contact located: the point on the rigid surface under it and what led there.
fn seen(
    skin: &Skin,
    inverter: Inverter,
    sec: &LocationSection,
    c: &Contact,
) -> Result<(Vector3<f64>, Peak), Skip> {
    let (delta, force, n) = indentation(skin, sec, c)?;
    let (column, capacity, sigma, extrapolated) = match inverter {
        Inverter::Law(half_force_n) => {
            let em = sec.compressible_fraction;
            let column =
                column_m(delta, force, half_force_n, em, sec.cover()).ok_or(Skip::OffSkin)?;
            (column, em * column, 0.0, false)
        }
        Inverter::Map(map) => {
            let inv = map.invert(delta, force).ok_or(Skip::OffSkin)?;
            (inv.column_m, inv.column_m, inv.sigma_m, inv.extrapolated)
        }
    };
    let residual = (column - delta).max(0.0);
    let peak = Peak {
        indentation_m: delta,
        force_n: force,
        capacity_m: capacity,
        residual_m: residual,
        slope: felt_slope(&c.force.na(), &n),
        sigma_m: sigma,
        extrapolated,
    };
    Ok((c.tip.na() - n * (sec.tip_radius_m + residual), peak))
}

/// The trial's half force is this quantile of its hits' usable fits: the lower quartile, because
/// whatever else a curve meets stiffens it (muscle under a column near the rim, a tip sliding
/// down a wall while it indents) and only raises its fitted half force. In the simulator the
/// lower quartile is the bulk's to 0.02 N on every bench (1.03–1.06 N; moduli ±30 %: 1.36 N,
/// 0.72 N), while the median rose to 1.41 N under 10 mm of fat, whose tail reached 4.6 N.
pub const HALF_FORCE_QUANTILE: f64 = 0.25;

/// Half forces a usable fit may have, as fractions of the largest force it was fitted to: a
/// curve whose half force lies far beyond its forces barely stiffens (a straight line: no layer
/// densifying over a rigid body), one at a thousandth of them is a step, not a layer.
pub const HALF_FORCE_RANGE: (f64, f64) = (0.02, 2.0);

/// Whether a hit's fit goes into the trial's half force: a small residual and a half force
/// within [`HALF_FORCE_RANGE`] of its largest force. (Measured over 5096 hits' fits in the
/// simulator: median 0.35, 95 % under 0.97; a wild one, B = 1578 N at 5 N, made the median of two
/// fits 790 N and put a located point 5 m deep.)
pub fn usable(fit: &LoadingFit, sec: &LocationSection) -> bool {
    let ratio = fit.half_force_n / fit.max_force_n;
    fit.rms_m <= sec.max_fit_rms_m && ratio >= HALF_FORCE_RANGE.0 && ratio <= HALF_FORCE_RANGE.1
}

/// Which hits are healthy tissue, and the trial's healthy depth (the deepest palpation's
/// column, m): a hit whose contacts never met a wall (felt slope under `rim_min_slope`) and
/// whose peak column is within `healthy_margin_m` of the deepest, in a trial where some hit's
/// column is shallower than the deepest by twice that (a rigid body nearer the skin than
/// healthy tissue's floor). Per palpation, with the trial's inverter.
fn healthy(
    palpations: &[Hit],
    skin: &Skin,
    inverter: Inverter,
    sec: &LocationSection,
) -> (Vec<bool>, Option<f64>) {
    let em = match inverter {
        Inverter::Law(_) => sec.compressible_fraction,
        Inverter::Map(_) => 1.0,
    };
    let seen_at = |c: &Contact| seen(skin, inverter, sec, c).ok().map(|s| s.1);
    let columns: Vec<Option<f64>> = palpations
        .iter()
        .map(|h| h.peak.as_ref().and_then(seen_at).map(|p| p.capacity_m / em))
        .collect();
    let deepest = columns.iter().flatten().copied().reduce(f64::max);
    let shallowest = palpations
        .iter()
        .zip(&columns)
        .filter(|(h, _)| h.hit)
        .filter_map(|(_, c)| *c)
        .reduce(f64::min);
    let m = sec.healthy_margin_m;
    let (Some(deep), Some(shallow)) = (deepest, shallowest) else {
        return (vec![false; palpations.len()], deepest);
    };
    if m <= 0.0 || shallow >= deep - 2.0 * m {
        return (vec![false; palpations.len()], deepest);
    }
    let flags = palpations
        .iter()
        .zip(&columns)
        .map(|(h, column)| {
            let steepest = h
                .contacts
                .iter()
                .chain(h.peak.as_ref())
                .filter_map(seen_at)
                .map(|p| p.slope)
                .filter(|s| s.is_finite())
                .fold(0.0, f64::max);
            h.hit && steepest < sec.rim_min_slope && column.is_some_and(|c| c >= deep - m)
        })
        .collect();
    (flags, deepest)
}

/// Locates every hit's contacts on the rigid surface under them; `palpations` are every
/// palpation of the trial, hits and misses (the misses only tell how deep healthy tissue is).
pub fn locate(palpations: &[Hit], grid: &Grid, sec: &LocationSection) -> Location {
    let skin = Skin::new(grid);
    let good = |h: &Hit| h.fit.filter(|f| usable(f, sec));
    let half_force = |keep: &dyn Fn(usize) -> bool| {
        let fits = palpations
            .iter()
            .enumerate()
            .filter(|(i, h)| h.hit && keep(*i));
        let fits: Vec<f64> = fits
            .filter_map(|(_, h)| good(h))
            .map(|f| f.half_force_n)
            .collect();
        (
            fits.len(),
            quantile(fits.iter().copied(), HALF_FORCE_QUANTILE),
        )
    };
    let map = match sec.method {
        LocateMethod::Map => sec.map.as_ref(),
        LocateMethod::Law => None,
    };
    let inverter = |b: Option<f64>| match map {
        Some(m) => Some(Inverter::Map(m)),
        None => b.map(Inverter::Law),
    };
    // Healthy tissue the tumor test let through (a thin fat layer reaches f_thres before
    // d_thres) is told by the first half force, then left out of the second.
    let (flags, healthy_depth_m) = match inverter(half_force(&|_| true).1) {
        Some(inv) => healthy(palpations, &skin, inv, sec),
        None => (vec![false; palpations.len()], None),
    };
    let (fits_used, half_force_n) = half_force(&|i| !flags[i]);
    let inverter = inverter(half_force_n);
    let hits: Vec<(&Hit, bool)> = palpations
        .iter()
        .zip(flags)
        .filter(|(h, _)| h.hit)
        .collect();
    let mut record = LocationRecord {
        schema_version: crate::records::SCHEMA_VERSION,
        section: Some(sec.clone()),
        hits: hits
            .iter()
            .map(|&(h, healthy)| HitFit {
                palpation: h.palpation,
                u: h.cell.u,
                v: h.cell.v,
                fit: h.fit,
                peak: None,
                max_slope: None,
                past_rim: 0,
                healthy,
                curve: match sec.record_curves {
                    true => h.curve.iter().map(|&(s, f)| [s, f]).collect(),
                    false => Vec::new(),
                },
            })
            .collect(),
        half_force_n,
        fits_used,
        healthy_depth_m,
        healthy: hits.iter().filter(|h| h.1).count(),
        ..Default::default()
    };
    if sec.record_curves {
        record.probes = palpations
            .iter()
            .map(|h| ProbeCurve {
                palpation: h.palpation,
                hit: h.hit,
                curve: h
                    .curve
                    .iter()
                    .map(|&(s, f)| [s + sec.tip_radius_m, f])
                    .collect(),
            })
            .collect();
    }
    let mut points = Vec::new();
    let mut sigmas = Vec::new();
    let mut residual_sum = 0.0;
    let tumor_column = map.zip(sec.tumor_test).and_then(|(m, t)| t.column_m(m));
    record.tumor_column_m = tumor_column;
    if let Some(inv) = inverter {
        for ((h, _), r) in hits.iter().zip(&mut record.hits) {
            r.peak = h
                .peak
                .and_then(|c| seen(&skin, inv, sec, &c).ok())
                .map(|s| s.1);
        }
    }
    for ((h, healthy), r) in hits.iter().zip(&mut record.hits) {
        record.contacts += h.contacts.len();
        let Some(inv) = inverter else {
            record.unfitted += h.contacts.len();
            continue;
        };
        let mut trace = Vec::with_capacity(h.contacts.len());
        for c in &h.contacts {
            match seen(&skin, inv, sec, c) {
                Ok(s) => trace.push(s),
                Err(Skip::LowForce) => record.low_force += 1,
                Err(Skip::OffSkin) => record.off_skin += 1,
            }
        }
        let shape: Vec<(f64, f64)> = trace.iter().map(|s| (s.1.capacity_m, s.1.slope)).collect();
        r.max_slope = shape.iter().map(|s| s.1).reduce(f64::max);
        if *healthy {
            record.healthy_contacts += trace.len();
            continue;
        }
        let past = rim_cut(&shape, sec.rim_slope_drop, sec.rim_min_slope);
        for ((point, peak), past) in trace.into_iter().zip(past) {
            if past {
                r.past_rim += 1;
                record.past_rim += 1;
            } else if tumor_column.is_some_and(|t| peak.capacity_m > t) {
                record.not_tumor += 1;
            } else {
                residual_sum += peak.residual_m;
                record.extrapolated += usize::from(peak.extrapolated);
                points.push(Vec3::from(point));
                sigmas.push(peak.sigma_m);
            }
        }
    }
    record.located = points.len();
    if record.located > 0 {
        record.mean_residual_m = residual_sum / record.located as f64;
    }
    (record.quality, record.quality_reason) = match map {
        None => (
            Quality::Uncalibrated,
            "the law locator inverts the densifying-layer law and cannot tell whether this tissue follows it; calibrate a map (`seebelow calibrate-tissue`, three or more depths) and set `[location] method = \"map\"`".into(),
        ),
        Some(m) => {
            // Every palpation's loading curve inverted at each of its forces.
            let drifts: Vec<f64> = palpations
                .iter()
                .filter_map(|h| {
                    let samples: Vec<(f64, f64)> = h
                        .curve
                        .iter()
                        .map(|&(s, f)| (s + sec.tip_radius_m, f))
                        .collect();
                    m.drift(&samples)
                })
                .collect();
            record.drift_curves = drifts.len();
            record.median_drift_m = seebelow_sdk::stats::median(drifts.iter().map(|d| d.abs()));
            let share = match record.located {
                0 => 0.0,
                n => record.extrapolated as f64 / n as f64,
            };
            let quality = m.quality(&drifts, share);
            let reason = match (quality, record.median_drift_m) {
                (Quality::Uncalibrated, None) => {
                    "no loading curve spans four of the map's forces: nothing tells whether this is the calibrated tissue".to_string()
                }
                (Quality::Uncalibrated, Some(d)) => format!(
                    "not calibrated for this tissue: the columns inverted along the trial's loading curves drift by {:.2} mm (median over {} curves) against the calibrated tissue's {:.2} mm (tolerance {:.2} mm)",
                    d * 1e3,
                    drifts.len(),
                    m.drift_m * 1e3,
                    m.drift_tolerance_m() * 1e3
                ),
                (Quality::Extrapolated, _) => format!(
                    "{} of {} located contacts lie outside the calibrated forces ({:.2}–{:.2} N) or depths ({:.1}–{:.1} mm)",
                    record.extrapolated,
                    record.located,
                    m.forces_n[0],
                    m.forces_n[m.forces_n.len() - 1],
                    m.depths_m[0] * 1e3,
                    m.depths_m[m.depths_m.len() - 1] * 1e3
                ),
                (Quality::Calibrated, d) => format!(
                    "the trial's curves match the calibrated tissue (median drift {:.2} mm, tolerance {:.2} mm)",
                    d.unwrap_or(0.0) * 1e3,
                    m.drift_tolerance_m() * 1e3
                ),
            };
            (quality, reason)
        }
    };
    // Every cell a hit: the tumor test does not tell healthy tissue apart here (a depth
    // threshold from another tissue), whatever the inversion says.
    record.all_hits = palpations.len() >= ALL_HITS_MIN && palpations.iter().all(|h| h.hit);
    if record.all_hits {
        record.quality = Quality::Uncalibrated;
        record.quality_reason = format!(
            "every one of the {} palpated cells was a hit: the tumor test's depth threshold does not tell healthy tissue apart here (calibrate it on this tissue: `seebelow calibrate-tissue` with a healthy reference); {}",
            palpations.len(),
            record.quality_reason
        );
    }
    Location {
        points,
        sigmas,
        record,
    }
}

/// Palpations from which a trial whose every cell was a hit is flagged.
pub const ALL_HITS_MIN: usize = 5;

/// Where the located tumor is, from the located points (their uncertainties), the mesh
/// reconstructed from them and the registered skin; `None` without a located point.
pub fn located_tumor(
    located: &Location,
    mesh: &seebelow_sdk::Mesh,
    grid: &Grid,
) -> Option<seebelow_records::LocatedTumor> {
    let pts: Vec<Vector3<f64>> = located.points.iter().map(|p| p.na()).collect();
    if pts.is_empty() {
        return None;
    }
    let n = pts.len() as f64;
    let centroid = pts.iter().sum::<Vector3<f64>>() / n;
    let frame = grid.info.frame;
    let to_plane = frame.orientation.na().inverse();
    let normal = frame.orientation.na() * Vector3::z();
    // The points' spread over √n, and their mean depth uncertainty along the normal (alike
    // for all of them, so it does not average out).
    let var = pts
        .iter()
        .map(|p| (p - centroid).component_mul(&(p - centroid)))
        .sum::<Vector3<f64>>()
        / (n - 1.0).max(1.0);
    let depth_sigma = located.sigmas.iter().sum::<f64>() / located.sigmas.len().max(1) as f64;
    let centroid_sigma: [f64; 3] =
        std::array::from_fn(|i| (var[i] / n + (depth_sigma * normal[i]).powi(2)).sqrt());
    let local: Vec<Vector3<f64>> = pts.iter().map(|p| to_plane * p).collect();
    let extent: [f64; 3] = std::array::from_fn(|i| {
        let (lo, hi) = local
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[i]), hi.max(p[i]))
            });
        hi - lo
    });
    let skin = Skin::new(grid);
    let top = pts
        .iter()
        .zip(located.sigmas.iter().chain(std::iter::repeat(&0.0)))
        .filter_map(|(p, &s)| skin.at(p).map(|(surface, n)| ((surface - p).dot(&n), s)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    // The surface's area and its area-weighted centroid (the points' where it has no area).
    let (area, moment) = mesh
        .triangles
        .iter()
        .filter_map(|t| {
            let v = |i: u32| mesh.vertices.get(i as usize).map(|v| v.na());
            let (a, b, c) = (v(t[0])?, v(t[1])?, v(t[2])?);
            let area = (b - a).cross(&(c - a)).norm() / 2.0;
            Some((area, (a + b + c) * (area / 3.0)))
        })
        .fold((0.0, Vector3::zeros()), |(s, m), (a, c)| (s + a, m + c));
    let centroid = match area > 0.0 {
        true => moment / area,
        false => centroid,
    };
    let r = &located.record;
    Some(seebelow_records::LocatedTumor {
        quality: r.quality.to_string(),
        quality_reason: r.quality_reason.clone(),
        points: pts.len(),
        centroid_m: centroid.into(),
        centroid_sigma_m: centroid_sigma,
        extent_m: extent,
        top_depth_m: top.map_or(f64::NAN, |t| t.0),
        top_depth_sigma_m: top.map_or(f64::NAN, |t| t.1),
        area_m2: area,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contacts_past_the_steepest_slope_over_a_deeper_column_are_past_the_rim() {
        // Down a flank (slope rising, column deepening), off the wall into deep tissue; the
        // order does not matter (a trace that follows the rim meets the steepest late).
        let trace = [
            (0.020, 0.2), // past the rim
            (0.008, 0.1),
            (0.010, 0.3),
            (0.017, 1.4),
            (0.019, 0.9), // still on the wall: more than half the steepest slope
            (0.021, 0.5), // past the rim
            (0.016, 0.3), // back on a shallower column: kept
            (0.022, 0.2), // past the rim
        ];
        let past = rim_cut(&trace, 0.5, 0.5);
        assert_eq!(past, [true, false, false, false, false, true, false, true]);
        // Off, or a trace that never met a wall (slope under the minimum): nothing cut.
        assert!(rim_cut(&trace, 0.0, 0.5).iter().all(|p| !p));
        let flat: Vec<(f64, f64)> = trace.iter().map(|&(a, s)| (a, s * 0.3)).collect();
        assert!(rim_cut(&flat, 0.5, 0.5).iter().all(|p| !p));
        // Non-finite entries are never the steepest and never cut; empty is empty.
        let odd = [(0.01, f64::NAN), (0.017, 1.0), (f64::NAN, 0.1), (0.02, 0.2)];
        assert_eq!(rim_cut(&odd, 0.5, 0.5), [false, false, false, true]);
        let all_odd = [(f64::NAN, 1.0), (0.01, f64::INFINITY)];
        assert_eq!(rim_cut(&all_odd, 0.5, 0.5), [false, false]);
        assert!(rim_cut(&[], 0.5, 0.5).is_empty());
    }

    #[test]
    fn a_fit_that_barely_stiffens_or_steps_is_not_used() {
        let sec = LocationSection::default();
        let fit = |b: f64| LoadingFit {
            offset_m: 0.0,
            capacity_m: 0.009,
            half_force_n: b,
            rms_m: 1e-5,
            samples: 100,
            max_force_n: 5.0,
        };
        assert!(usable(&fit(1.6), &sec));
        assert!(usable(&fit(10.0), &sec) && !usable(&fit(10.01), &sec));
        assert!(usable(&fit(0.1), &sec) && !usable(&fit(0.099), &sec));
        assert!(!usable(&fit(1578.0), &sec) && !usable(&fit(0.005), &sec));
        assert!(!usable(
            &LoadingFit {
                rms_m: 1e-3,
                ..fit(1.6)
            },
            &sec
        ));
        assert!(!usable(&fit(f64::NAN), &sec));
    }

    #[test]
    fn rim_cover_and_healthy_keys_are_range_checked() {
        let d = LocationSection::default;
        let bad = |drop, min, t, r| LocationSection {
            rim_slope_drop: drop,
            rim_min_slope: min,
            cover_thickness_m: t,
            cover_half_force_ratio: r,
            ..d()
        };
        let nan = f64::NAN;
        for (sec, key) in [
            (bad(1.0, 0.5, 0.0, 1.0), "rim_slope_drop"),
            (bad(-0.1, 0.5, 0.0, 1.0), "rim_slope_drop"),
            (bad(nan, 0.5, 0.0, 1.0), "rim_slope_drop"),
            (bad(0.5, 0.0, 0.0, 1.0), "rim_min_slope"),
            (bad(0.5, f64::INFINITY, 0.0, 1.0), "rim_min_slope"),
            (bad(0.5, 0.5, -1e-3, 2.0), "cover_thickness_m"),
            (bad(0.5, 0.5, 0.2, 2.0), "cover_thickness_m"),
            (bad(0.5, 0.5, nan, 2.0), "cover_thickness_m"),
            (bad(0.5, 0.5, 0.004, 0.0), "cover_half_force_ratio"),
            (bad(0.5, 0.5, 0.004, nan), "cover_half_force_ratio"),
        ] {
            assert_eq!(sec.validate().unwrap_err().key, key);
        }
        for m in [-1e-3, 0.1, f64::NAN] {
            let sec = LocationSection {
                healthy_margin_m: m,
                ..d()
            };
            assert_eq!(sec.validate().unwrap_err().key, "healthy_margin_m");
        }
        assert!(d().validate().is_ok());
        assert_eq!(LocationSection::default().cover().capacity_m, 0.0);
        let sec = LocationSection {
            compressible_fraction: 0.9,
            cover_thickness_m: 0.004,
            cover_half_force_ratio: 2.5,
            ..Default::default()
        };
        assert!(sec.validate().is_ok());
        assert!((sec.cover().capacity_m - 0.0036).abs() < 1e-15);
    }

    /// A palpation on a flat skin (z = 0, normal +z) at (x, y): its peak pressed by 5 N to the
    /// indentation a one-layer column `column_m` thick (B 1 N, ε_m 0.9) gives, with a
    /// sideways force `slope` times the normal one; a hit traces three such contacts.
    fn palpation(x: f64, y: f64, column_m: f64, slope: f64, hit: bool) -> Hit {
        let (f, b, em) = (5.0, 1.0, 0.9);
        let delta = em * column_m * f / (b + f);
        let contact = Contact {
            tip: Vec3::new(x, y, -(delta - 0.0025)),
            force: Vec3::new(slope * f, 0.0, f),
        };
        let fit = LoadingFit {
            offset_m: 0.0,
            capacity_m: em * column_m,
            half_force_n: b,
            rms_m: 1e-5,
            samples: 100,
            max_force_n: f,
        };
        let cell = GridCell {
            u: 0,
            v: 0,
            point: Vec3::new(x, y, 0.0),
            normal: Vec3::Z,
            valid: 1,
        };
        Hit {
            palpation: 0,
            hit,
            cell,
            fit: Some(fit),
            contacts: if hit { vec![contact; 3] } else { Vec::new() },
            peak: Some(contact),
            curve: Vec::new(),
        }
    }

    /// A Hertz contact of the 2.5 mm tip on a bonded incompressible layer `h` thick
    /// (Dimitriadis et al. 2002, 20 kPa) stiffening as it thins: force at indentation `d` —
    /// neither the map's assumption nor the densifying law.
    fn hertz(h: f64, d: f64) -> f64 {
        let chi = (0.0025 * d).sqrt() / h;
        let corr = 1.0 + 1.133 * chi + 1.283 * chi.powi(2) + 0.769 * chi.powi(3);
        16.0 / 9.0 * 20e3 * 0.05 * d.powf(1.5) * corr / (1.0 - d / h).powi(2)
    }

    /// A palpation over a flat column `h` thick of tissue `law`, pressed to `f_max`: its
    /// loading curve (travel from the skin, force) and its contact at the peak.
    fn pressed(x: f64, h: f64, f_max: f64, law: &dyn Fn(f64, f64) -> f64) -> Hit {
        let mut curve = Vec::new();
        let mut d: f64 = 0.0;
        while law(h, d) < f_max && d < h {
            d += 2e-5;
            curve.push((d - 0.0025, law(h, d)));
        }
        let mut hit = palpation(x, 0.01, h, 0.0, true);
        let f = law(h, d);
        let contact = Contact {
            tip: Vec3::new(x, 0.01, -(d - 0.0025)),
            force: Vec3::new(0.0, 0.0, f),
        };
        hit.contacts = vec![contact];
        hit.peak = Some(contact);
        hit.curve = curve;
        hit
    }

    /// The map calibrated on [`hertz`] tissue over plates 6, 9, 13, 18 and 29 mm deep.
    fn hertz_map() -> seebelow_tissue::MapCalibration {
        let refs: Vec<seebelow_tissue::ReferenceCurve> = [0.006, 0.009, 0.013, 0.018, 0.029]
            .iter()
            .map(|&h| {
                let hit = pressed(0.0, h, 6.0, &hertz);
                seebelow_tissue::ReferenceCurve {
                    depth_m: h,
                    samples: hit.curve.iter().map(|&(s, f)| (s + 0.0025, f)).collect(),
                }
            })
            .collect();
        TissueMap::calibrate(&refs, &Default::default()).unwrap()
    }

    #[test]
    fn under_the_map_a_contact_that_fails_the_tumor_test_is_not_located() {
        let map = hertz_map().map;
        // The test: tumor where 4 N is reached within the 15 mm column's indentation at 4 N,
        // so the deepest column it calls tumor is 15 mm (to the map's interpolation error).
        let f_t = 4.0;
        let d_15 = pressed(0.0, 0.015, f_t, &hertz).curve.last().unwrap().0 + 0.0025;
        let test = TumorTest {
            force_threshold_n: f_t,
            depth_threshold_m: d_15,
        };
        let limit = test.column_m(&map).unwrap();
        assert!((limit - 0.015).abs() < 0.5e-3, "{limit}");
        let grid = Grid::flat(11, 11, 0.002, |_, _| true);
        let columns = [0.008, 0.011, 0.0135, 0.017, 0.021];
        let hits: Vec<Hit> = columns
            .iter()
            .enumerate()
            .map(|(i, &h)| pressed(0.004 + 0.003 * i as f64, h, f_t, &hertz))
            .collect();
        let mut sec = LocationSection {
            method: LocateMethod::Map,
            map: Some(map),
            healthy_margin_m: 0.0,
            ..Default::default()
        };
        assert_eq!(locate(&hits, &grid, &sec).points.len(), 5);
        sec.tumor_test = Some(test);
        let loc = locate(&hits, &grid, &sec);
        // The 17 and 21 mm columns fail the test: healthy tissue, not the tumor's surface.
        assert_eq!(loc.points.len(), 3, "{:?}", loc.record);
        assert_eq!(loc.record.not_tumor, 2);
        assert_eq!(loc.record.tumor_column_m, Some(limit));
        assert!(loc.points.iter().all(|p| p.z > -0.015), "{:?}", loc.points);
        // Under the law the test is the strategy's alone: nothing cut.
        let law = LocationSection {
            tumor_test: Some(test),
            ..Default::default()
        };
        assert_eq!(locate(&hits, &grid, &law).record.not_tumor, 0);
    }

    #[test]
    fn the_map_locates_a_law_it_was_not_built_from_and_tells_another_tissue() {
        let cal = hertz_map();
        let sec = LocationSection {
            method: LocateMethod::Map,
            map: Some(cal.map.clone()),
            ..Default::default()
        };
        sec.validate().unwrap();
        let grid = Grid::flat(11, 11, 0.002, |_, _| true);
        let columns = [0.008, 0.011, 0.015, 0.021];
        // And a miss over healthy tissue, 29 mm deep (the deepest column is healthy tissue's).
        let mut healthy = pressed(0.002, 0.029, 4.0, &hertz);
        healthy.hit = false;
        let hits: Vec<Hit> = columns
            .iter()
            .enumerate()
            .map(|(i, &h)| pressed(0.004 + 0.004 * i as f64, h, 4.0, &hertz))
            .chain([healthy])
            .collect();
        let loc = locate(&hits, &grid, &sec);
        assert_eq!(loc.points.len(), 4, "{:?}", loc.record);
        for ((p, s), h) in loc.points.iter().zip(&loc.sigmas).zip(columns) {
            // The rigid surface lies `h` under the skin at z = 0.
            assert!(
                (p.z + h).abs() < 2.0 * cal.map.held_out_max_m + 2e-4,
                "{h}: {p:?}"
            );
            assert!(*s >= cal.map.held_out_rms_m && *s < 0.003, "{s}");
        }
        assert_eq!(
            loc.record.quality,
            Quality::Calibrated,
            "{}",
            loc.record.quality_reason
        );
        // Another tissue (densifying layers, δ = 0.9·t·F/(1.2 + F)) under the same map.
        let densifying = |h: f64, d: f64| {
            let x = d / (0.9 * h);
            if x < 1.0 {
                1.2 * x / (1.0 - x)
            } else {
                f64::INFINITY
            }
        };
        let other: Vec<Hit> = columns
            .iter()
            .enumerate()
            .map(|(i, &h)| pressed(0.004 + 0.004 * i as f64, h, 4.0, &densifying))
            .collect();
        let loc = locate(&other, &grid, &sec);
        assert_eq!(
            loc.record.quality,
            Quality::Uncalibrated,
            "{:?}",
            loc.record
        );
        assert!(
            loc.record
                .quality_reason
                .contains("not calibrated for this tissue")
        );
        // Five cells, every one a hit: not calibrated, whatever the curves say.
        let all: Vec<Hit> = (0..5)
            .map(|i| pressed(0.002 + 0.003 * i as f64, 0.011, 4.0, &hertz))
            .collect();
        let loc = locate(&all, &grid, &sec);
        assert!(loc.record.all_hits);
        assert_eq!(loc.record.quality, Quality::Uncalibrated);
        assert!(loc.record.quality_reason.contains("every one of the 5"));
        assert!(!locate(&hits, &grid, &sec).record.all_hits);
        // The law never claims to know.
        let law = locate(&hits, &grid, &LocationSection::default());
        assert_eq!(law.record.quality, Quality::Uncalibrated);
        // A map method without a map is a config error naming the key.
        let none = LocationSection {
            method: LocateMethod::Map,
            ..Default::default()
        };
        assert_eq!(none.validate().unwrap_err().key, "map");
    }

    #[test]
    fn hits_as_deep_as_healthy_tissue_that_never_met_a_wall_are_healthy() {
        let grid = Grid::flat(11, 11, 0.002, |_, _| true);
        let sec = LocationSection {
            compressible_fraction: 0.9,
            ..Default::default()
        };
        let at = |i: f64| 0.004 + 0.001 * i;
        let trial = [
            palpation(at(1.0), at(1.0), 0.024, 0.05, false), // a miss: healthy floor
            palpation(at(2.0), at(1.0), 0.0235, 0.05, true), // healthy, let through: cut
            palpation(at(3.0), at(1.0), 0.023, 1.2, true),   // as deep, met a wall: kept
            palpation(at(4.0), at(1.0), 0.012, 0.05, true),  // shallow apex, no wall: kept
            palpation(at(5.0), at(1.0), 0.015, 1.5, true),   // a flank: kept
            palpation(at(6.0), at(1.0), 0.0215, 0.1, true),  // 2.5 mm above the floor: kept
        ];
        let found = locate(&trial, &grid, &sec);
        let r = &found.record;
        let healthy: Vec<bool> = r.hits.iter().map(|h| h.healthy).collect();
        assert_eq!(healthy, [true, false, false, false, false]);
        assert_eq!((r.healthy, r.healthy_contacts), (1, 3));
        assert!((r.healthy_depth_m.unwrap() - 0.024).abs() < 1e-9, "{r:?}");
        assert_eq!(r.located, 12);
        assert_eq!(r.contacts, 15);
        assert_eq!(r.unfitted + r.low_force + r.off_skin + r.past_rim, 0);
        // No usable fit, no half force: every contact counted as unfitted, none located.
        let unfit: Vec<Hit> = trial
            .iter()
            .map(|h| Hit {
                fit: None,
                ..h.clone()
            })
            .collect();
        let none = locate(&unfit, &grid, &sec).record;
        assert_eq!((none.located, none.unfitted, none.contacts), (0, 15, 15));
        // A trial with nothing shallower than healthy tissue (a flat reference, or no tumor):
        // nothing is told apart, nor with the margin 0.
        let flat = [trial[0].clone(), trial[1].clone(), trial[5].clone()];
        assert_eq!(locate(&flat, &grid, &sec).record.healthy, 0);
        let off = LocationSection {
            healthy_margin_m: 0.0,
            ..sec.clone()
        };
        assert_eq!(locate(&trial, &grid, &off).record.healthy, 0);
    }

    #[test]
    fn skin_is_interpolated_on_a_tilted_plane() {
        // A flat grid, then a point 3 mm below it between cells.
        let grid = Grid::flat(5, 5, 0.002, |_, _| true);
        let skin = Skin::new(&grid);
        let (p, n) = skin.at(&Vector3::new(0.0031, 0.0047, -0.003)).unwrap();
        assert!(
            (p - Vector3::new(0.0031, 0.0047, 0.0)).norm() < 1e-12,
            "{p}"
        );
        assert!((n - Vector3::z()).norm() < 1e-12);
        let none = Grid::flat(5, 5, 0.002, |_, _| false);
        assert!(Skin::new(&none).at(&Vector3::zeros()).is_none());
    }
}
