//! A calibrated map from a contact's indentation and force to the tissue column under the tip,
//! assuming no contact law.
//!
//! On a reference phantom whose rigid surface lies at a known depth `D` below the skin, a probe
//! pressed along the normal traces a loading curve: its indentation `δ` (from the undeformed
//! skin, the tip's lowest point) at each force `F`. For any tissue whose columns stiffen
//! monotonically as they thin, a deeper surface gives a larger indentation at the same force,
//! so at each force the references' indentations `δ_j(F)` rise with their depths `D_j`, and a
//! contact `(δ, F)` over a column of unknown thickness is inverted by interpolating `D` between
//! the references at that force. Nothing else is assumed: not the curve's shape in `F`, not how
//! the layers combine.
//!
//! * [`TissueMap::calibrate`] resamples every reference curve on a common force grid (from
//!   [`MapOptions::min_force_n`] in steps of [`MapOptions::force_step_n`]), takes each depth's
//!   median and spread, and chooses the interpolation between depths ([`Interpolation`]:
//!   piecewise-linear, or monotone cubic) by leave-one-depth-out error: each interior depth is
//!   predicted from the others at every force it covers. Three depths or more.
//! * [`TissueMap::invert`] gives the column's thickness with an uncertainty (the held-out error
//!   and the references' own spread, in depth) and whether it was extrapolated (a force or an
//!   indentation outside what the references covered).
//! * [`TissueMap::drift`] inverts one loading curve at each of its forces: over a flat column
//!   of the calibrated tissue the thickness stays put, over another tissue it drifts with the
//!   force, because that tissue's curves have another shape. [`TissueMap::quality`] turns a
//!   trial's drifts into [`Quality`].
//!
//! Units: m, N.

use schemars::JsonSchema;
use seebelow_sdk::stats::{median, quantile};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How the map interpolates the depth between references at one force.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Piecewise-linear in (indentation, depth).
    #[default]
    Linear,
    /// Monotone piecewise-cubic Hermite (Fritsch–Carlson), C¹.
    Pchip,
}

impl Interpolation {
    /// Every choice, in the order the calibration tries them.
    pub const ALL: [Interpolation; 2] = [Interpolation::Linear, Interpolation::Pchip];
}

/// One reference probe's loading curve over a rigid surface at a known depth.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceCurve {
    /// Depth of the rigid surface below the undeformed skin (m).
    pub depth_m: f64,
    /// `(indentation from the undeformed skin m, force along the normal N)` in time order, from
    /// first touch to the peak force.
    pub samples: Vec<(f64, f64)>,
}

/// Options of [`TissueMap::calibrate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapOptions {
    /// The force grid's first row (N): under it, contact geometry and noise dominate.
    pub min_force_n: f64,
    /// The force grid's spacing (N).
    pub force_step_n: f64,
}

impl Default for MapOptions {
    fn default() -> Self {
        Self {
            min_force_n: 1.0,
            force_step_n: 0.25,
        }
    }
}

/// The calibrated map: for each reference depth, its median indentation at each force of a
/// common grid. What `seebelow calibrate-tissue` writes into `[location] map`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TissueMap {
    /// The force grid (N), ascending, evenly spaced.
    pub forces_n: Vec<f64>,
    /// The references' depths below the skin (m), ascending.
    pub depths_m: Vec<f64>,
    /// `indentations_m[j][k]`: depth `j`'s median indentation at `forces_n[k]` (m); a depth's
    /// row ends at the last force its curves reached.
    pub indentations_m: Vec<Vec<f64>>,
    /// The spread (1.4826 × median absolute deviation) of those indentations among the
    /// depth's curves (m), same shape; 0 for a depth probed once.
    pub spreads_m: Vec<Vec<f64>>,
    /// The interpolation between depths, as the held-out error chose it.
    pub interpolation: Interpolation,
    /// Root-mean-square depth error of that interpolation, each interior depth predicted from
    /// the others (m).
    pub held_out_rms_m: f64,
    /// The largest such error (m).
    pub held_out_max_m: f64,
    /// 90th percentile of the depth drift along the reference curves themselves (m): what a
    /// curve of the calibrated tissue drifts by.
    pub drift_m: f64,
}

/// A contact inverted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inverted {
    /// Thickness of the column under the tip: the rigid surface's depth below the undeformed
    /// skin (m).
    pub column_m: f64,
    /// Its standard uncertainty (m).
    pub sigma_m: f64,
    /// Whether the force or the indentation lay outside what the references covered.
    pub extrapolated: bool,
}

/// How far a trial's located surface can be trusted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Quality {
    /// The trial's curves are the calibrated tissue's and its contacts lie within the
    /// calibrated range.
    Calibrated,
    /// The tissue matches, but many contacts lie outside the calibrated forces or depths.
    Extrapolated,
    /// No calibration, or the trial's curves are not the calibrated tissue's.
    #[default]
    Uncalibrated,
}

impl std::fmt::Display for Quality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Quality::Calibrated => "calibrated",
            Quality::Extrapolated => "extrapolated",
            Quality::Uncalibrated => "uncalibrated",
        })
    }
}

/// What went wrong calibrating or checking a map.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum MapError {
    /// Fewer than three distinct depths have usable curves.
    #[error(
        "the references give usable loading curves at {found} distinct depth(s) ({depths}); the map needs three or more (a held-out depth between two others)"
    )]
    TooFewDepths {
        /// How many.
        found: usize,
        /// Which (mm, for the message).
        depths: String,
    },
    /// The curves do not reach two forces of the grid at two depths or more.
    #[error(
        "the reference curves do not reach {min_force_n} N and one force step beyond at two depths or more: press harder, or lower the grid's first force"
    )]
    TooFewForces {
        /// The grid's first force (N).
        min_force_n: f64,
    },
    /// A deeper reference is not softer than a shallower one at some force.
    #[error(
        "at {force_n:.2} N the reference {deep_mm:.2} mm deep indents {deep_ind_mm:.2} mm, no more than the one {shallow_mm:.2} mm deep ({shallow_ind_mm:.2} mm): are the depths right, and in the order given?"
    )]
    NotMonotone {
        /// The force (N).
        force_n: f64,
        /// The shallower depth (mm).
        shallow_mm: f64,
        /// Its indentation (mm).
        shallow_ind_mm: f64,
        /// The deeper depth (mm).
        deep_mm: f64,
        /// Its indentation (mm).
        deep_ind_mm: f64,
    },
    /// A bad option or a malformed map.
    #[error("{0}")]
    Invalid(String),
}

/// What [`TissueMap::calibrate`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MapCalibration {
    /// The map.
    pub map: TissueMap,
    /// Curves used per depth, in the map's depth order.
    pub curves: Vec<usize>,
    /// Each interpolation's held-out `(RMS m, max m)`, in [`Interpolation::ALL`]'s order.
    pub held_out: Vec<(Interpolation, f64, f64)>,
    /// Each end depth predicted from the others by linear extrapolation: `(depth m, RMS error
    /// m)` — what an extrapolated contact can be off by.
    pub extrapolation: Vec<(f64, f64)>,
}

/// Indentations of one curve at the grid's forces (`None` past its peak): the first crossing of
/// each force on the way up, linear between the samples around it.
fn resample(samples: &[(f64, f64)], forces: &[f64]) -> Vec<Option<f64>> {
    let peak = samples
        .iter()
        .enumerate()
        .filter(|(_, s)| s.0.is_finite() && s.1.is_finite())
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .map(|(i, _)| i);
    let Some(peak) = peak else {
        return vec![None; forces.len()];
    };
    let rise = &samples[..=peak];
    let mut out = Vec::with_capacity(forces.len());
    let mut i = 0;
    for &f in forces {
        while rise.get(i).is_some_and(|s| s.1.is_nan() || s.1 < f) {
            i += 1;
        }
        out.push(match i {
            _ if i >= rise.len() => None,
            0 => (rise[0].1 == f).then_some(rise[0].0),
            _ => {
                let (a, b) = (rise[i - 1], rise[i]);
                match a.0.is_finite() && a.1.is_finite() && b.1 > a.1 {
                    true => Some(a.0 + (b.0 - a.0) * (f - a.1) / (b.1 - a.1)),
                    false => Some(b.0),
                }
            }
        });
    }
    out
}

/// Interpolates `y(x)` through points with strictly increasing `x`; outside them, linear along
/// the end segment. `None` for fewer than two points.
fn interpolate(x: &[f64], y: &[f64], at: f64, how: Interpolation) -> Option<f64> {
    let n = x.len();
    if n < 2 || y.len() != n {
        return None;
    }
    if at <= x[0] || at >= x[n - 1] {
        let (i, j) = if at <= x[0] { (0, 1) } else { (n - 2, n - 1) };
        return Some(y[i] + (y[j] - y[i]) * (at - x[i]) / (x[j] - x[i]));
    }
    let k = x.partition_point(|&v| v <= at).saturating_sub(1).min(n - 2);
    let h = x[k + 1] - x[k];
    let t = (at - x[k]) / h;
    match how {
        Interpolation::Linear => Some(y[k] + (y[k + 1] - y[k]) * t),
        Interpolation::Pchip => {
            let d = pchip_slopes(x, y);
            let (t2, t3) = (t * t, t * t * t);
            Some(
                (2.0 * t3 - 3.0 * t2 + 1.0) * y[k]
                    + (t3 - 2.0 * t2 + t) * h * d[k]
                    + (-2.0 * t3 + 3.0 * t2) * y[k + 1]
                    + (t3 - t2) * h * d[k + 1],
            )
        }
    }
}

/// Fritsch–Carlson slopes of the monotone cubic through the points (the end slopes by the
/// shape-preserving three-point formula).
fn pchip_slopes(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let del: Vec<f64> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
    if n == 2 {
        return vec![del[0]; 2];
    }
    let mut d = vec![0.0; n];
    for i in 1..n - 1 {
        if del[i - 1] * del[i] > 0.0 {
            let (w1, w2) = (2.0 * h[i] + h[i - 1], h[i] + 2.0 * h[i - 1]);
            d[i] = (w1 + w2) / (w1 / del[i - 1] + w2 / del[i]);
        }
    }
    let end = |h0: f64, h1: f64, d0: f64, d1: f64| {
        let s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
        if s.signum() != d0.signum() {
            0.0
        } else if d0.signum() != d1.signum() && s.abs() > 3.0 * d0.abs() {
            3.0 * d0
        } else {
            s
        }
    };
    d[0] = end(h[0], h[1], del[0], del[1]);
    d[n - 1] = end(h[n - 2], h[n - 3], del[n - 2], del[n - 3]);
    d
}

/// Robust spread: 1.4826 × the median absolute deviation (0 for one value).
fn spread(values: &[f64]) -> f64 {
    let Some(m) = median(values.iter().copied()) else {
        return 0.0;
    };
    median(values.iter().map(|v| (v - m).abs())).map_or(0.0, |mad| 1.4826 * mad)
}

impl TissueMap {
    /// Calibrates the map from reference curves at three or more distinct depths.
    pub fn calibrate(
        curves: &[ReferenceCurve],
        opts: &MapOptions,
    ) -> Result<MapCalibration, MapError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(opts.min_force_n) && ok(opts.force_step_n)) {
            return Err(MapError::Invalid(format!(
                "the force grid needs a first force and a step > 0 N, got {} and {}",
                opts.min_force_n, opts.force_step_n
            )));
        }
        let mut depths: Vec<f64> = curves
            .iter()
            .map(|c| c.depth_m)
            .filter(|&d| ok(d))
            .collect();
        depths.sort_by(f64::total_cmp);
        depths.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
        let peak = curves
            .iter()
            .flat_map(|c| c.samples.iter().map(|s| s.1))
            .filter(|f| f.is_finite())
            .fold(0.0, f64::max);
        let rows = ((peak - opts.min_force_n) / opts.force_step_n).floor();
        if rows.is_nan() || rows < 1.0 {
            return Err(MapError::TooFewForces {
                min_force_n: opts.min_force_n,
            });
        }
        let forces: Vec<f64> = (0..=rows.min(10_000.0) as usize)
            .map(|k| opts.min_force_n + k as f64 * opts.force_step_n)
            .collect();
        // Each depth's median indentation per force, while at least half its curves reach it.
        let mut table = Vec::new();
        for &d in &depths {
            let sampled: Vec<Vec<Option<f64>>> = curves
                .iter()
                .filter(|c| (c.depth_m - d).abs() < 1e-6)
                .map(|c| resample(&c.samples, &forces))
                .filter(|r| r.first().is_some_and(Option::is_some))
                .collect();
            let (mut ind, mut spr) = (Vec::new(), Vec::new());
            for k in 0..forces.len() {
                let at: Vec<f64> = sampled.iter().filter_map(|r| r[k]).collect();
                if at.is_empty() || 2 * at.len() < sampled.len() {
                    break;
                }
                ind.push(median(at.iter().copied()).unwrap_or(f64::NAN));
                spr.push(spread(&at));
            }
            if !ind.is_empty() {
                table.push((d, ind, spr, sampled.len()));
            }
        }
        let found: Vec<f64> = table.iter().map(|t| t.0).collect();
        if found.len() < 3 {
            return Err(MapError::TooFewDepths {
                found: found.len(),
                depths: found
                    .iter()
                    .map(|d| format!("{:.2} mm", d * 1e3))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        // The grid ends where fewer than two depths reach.
        let reach = |k: usize| table.iter().filter(|t| t.1.len() > k).count();
        let rows = (0..forces.len()).take_while(|&k| reach(k) >= 2).count();
        if rows < 2 {
            return Err(MapError::TooFewForces {
                min_force_n: opts.min_force_n,
            });
        }
        let mut map = TissueMap {
            forces_n: forces[..rows].to_vec(),
            depths_m: found,
            indentations_m: table
                .iter()
                .map(|t| t.1[..t.1.len().min(rows)].to_vec())
                .collect(),
            spreads_m: table
                .iter()
                .map(|t| t.2[..t.2.len().min(rows)].to_vec())
                .collect(),
            interpolation: Interpolation::Linear,
            held_out_rms_m: 0.0,
            held_out_max_m: 0.0,
            drift_m: 0.0,
        };
        map.check_monotone()?;
        // Leave one interior depth out at a time, predict it at every force it covers.
        let mut held_out = Vec::new();
        for how in Interpolation::ALL {
            let mut errors = Vec::new();
            for j in 1..map.depths_m.len() - 1 {
                let rest = map.without(j, how);
                for (k, &f) in map.forces_n.iter().enumerate() {
                    let Some(&delta) = map.indentations_m[j].get(k) else {
                        break;
                    };
                    let (x, _) = rest.points_at(f);
                    // Only where the others bracket it: interpolation, not extrapolation.
                    if x.first().is_some_and(|&x0| x0 < delta)
                        && x.last().is_some_and(|&x1| x1 > delta)
                        && let Some(inv) = rest.invert(delta, f)
                    {
                        errors.push(inv.column_m - map.depths_m[j]);
                    }
                }
            }
            if errors.is_empty() {
                return Err(MapError::TooFewDepths {
                    found: map.depths_m.len(),
                    depths: "no interior depth is bracketed by two others at any force".into(),
                });
            }
            let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
            let max = errors.iter().fold(0.0, |m: f64, e| m.max(e.abs()));
            held_out.push((how, rms, max));
        }
        let best = held_out
            .iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .copied()
            .unwrap_or((Interpolation::Linear, 0.0, 0.0));
        (map.interpolation, map.held_out_rms_m, map.held_out_max_m) = best;
        let mut extrapolation = Vec::new();
        for j in [0, map.depths_m.len() - 1] {
            let rest = map.without(j, Interpolation::Linear);
            let errs: Vec<f64> = map
                .forces_n
                .iter()
                .zip(&map.indentations_m[j])
                .filter_map(|(&f, &delta)| rest.invert(delta, f))
                .map(|inv| inv.column_m - map.depths_m[j])
                .collect();
            if !errs.is_empty() {
                let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
                extrapolation.push((map.depths_m[j], rms));
            }
        }
        // What the calibrated tissue's own curves drift by.
        let drifts: Vec<f64> = curves
            .iter()
            .filter_map(|c| map.drift(&c.samples))
            .map(f64::abs)
            .collect();
        map.drift_m = quantile(drifts.iter().copied(), 0.9).unwrap_or(0.0);
        Ok(MapCalibration {
            curves: table.iter().map(|t| t.3).collect(),
            map,
            held_out,
            extrapolation,
        })
    }

    /// The map without depth `j`, interpolating `how` (for held-out errors).
    fn without(&self, j: usize, how: Interpolation) -> TissueMap {
        let mut m = self.clone();
        m.depths_m.remove(j);
        m.indentations_m.remove(j);
        m.spreads_m.remove(j);
        m.interpolation = how;
        m.held_out_rms_m = 0.0;
        m
    }

    /// Every depth's indentation and spread at force `f` (linear between the grid's rows), for
    /// the depths whose rows reach it: `(indentations, (depths, spreads))`.
    fn points_at(&self, f: f64) -> (Vec<f64>, (Vec<f64>, Vec<f64>)) {
        let n = self.forces_n.len();
        let (f0, step) = (self.forces_n[0], self.forces_n[1] - self.forces_n[0]);
        let at = ((f - f0) / step).clamp(0.0, (n - 1) as f64);
        let k = (at.floor() as usize).min(n - 2);
        let t = at - k as f64;
        let (mut x, mut d, mut s) = (Vec::new(), Vec::new(), Vec::new());
        for (j, row) in self.indentations_m.iter().enumerate() {
            let spr = &self.spreads_m[j];
            let value = match (row.get(k), row.get(k + 1)) {
                (Some(a), Some(b)) => Some((a + (b - a) * t, spr[k] + (spr[k + 1] - spr[k]) * t)),
                (Some(a), None) if t <= 1e-9 => Some((*a, spr[k])),
                _ => None,
            };
            if let Some((v, sp)) = value {
                x.push(v);
                d.push(self.depths_m[j]);
                s.push(sp);
            }
        }
        (x, (d, s))
    }

    /// The column under a contact at indentation `indentation_m` (from the undeformed skin, m)
    /// under force `force_n` along the normal (N); `None` unless both are finite and positive
    /// and two depths reach that force.
    pub fn invert(&self, indentation_m: f64, force_n: f64) -> Option<Inverted> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(indentation_m) && ok(force_n)) || self.forces_n.len() < 2 {
            return None;
        }
        let (f_lo, f_hi) = (self.forces_n[0], self.forces_n[self.forces_n.len() - 1]);
        let f = force_n.clamp(f_lo, f_hi);
        let (x, (d, s)) = self.points_at(f);
        let column = interpolate(&x, &d, indentation_m, self.interpolation)?;
        // A reference's own indentation is inside, to a twentieth of the gap to the next.
        let m = x.len() - 1;
        let outside = indentation_m < x[0] - 0.05 * (x[1] - x[0])
            || indentation_m > x[m] + 0.05 * (x[m] - x[m - 1]);
        // The references' spread in indentation, as depth through the local slope dδ/dD.
        let k = x
            .partition_point(|&v| v <= indentation_m)
            .clamp(1, x.len() - 1);
        let slope = (x[k] - x[k - 1]) / (d[k] - d[k - 1]);
        let t = ((indentation_m - x[k - 1]) / (x[k] - x[k - 1])).clamp(0.0, 1.0);
        let noise = (s[k - 1] + (s[k] - s[k - 1]) * t) / slope;
        let beyond = match outside {
            true => (column - d[0]).min(0.0).abs() + (column - d[d.len() - 1]).max(0.0),
            false => 0.0,
        };
        let sigma = (self.held_out_rms_m.powi(2) + noise.powi(2)).sqrt() + 0.5 * beyond;
        Some(Inverted {
            column_m: column,
            sigma_m: sigma,
            extrapolated: outside || force_n < f_lo || force_n > f_hi,
        })
    }

    /// The indentation (m) at which a column `column_m` thick (m) carries `force_n` (N), the
    /// map read the other way; `None` unless both are finite and positive.
    pub fn indentation_at(&self, column_m: f64, force_n: f64) -> Option<f64> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(column_m) && ok(force_n)) || self.forces_n.len() < 2 {
            return None;
        }
        let (x, (d, _)) = self.points_at(force_n);
        interpolate(&d, &x, column_m, self.interpolation)
    }

    /// How much the column inverted along one loading curve (`(indentation m, force N)`, first
    /// touch to peak) changes with the force: the median column over the upper half of its
    /// forces on the grid minus that over the lower half (m). `None` when the curve spans
    /// fewer than four of the grid's forces.
    pub fn drift(&self, samples: &[(f64, f64)]) -> Option<f64> {
        let columns: Vec<f64> = resample(samples, &self.forces_n)
            .into_iter()
            .zip(&self.forces_n)
            .filter_map(|(delta, &f)| self.invert(delta?, f))
            .map(|inv| inv.column_m)
            .collect();
        if columns.len() < 4 {
            return None;
        }
        let half = columns.len() / 2;
        Some(
            median(columns[columns.len() - half..].iter().copied())?
                - median(columns[..half].iter().copied())?,
        )
    }

    /// The tolerance on a trial's median drift: three times the references' own, and at least
    /// [`MIN_DRIFT_TOLERANCE_M`] (m).
    pub fn drift_tolerance_m(&self) -> f64 {
        (3.0 * self.drift_m).max(MIN_DRIFT_TOLERANCE_M)
    }

    /// A trial's quality from its curves' drifts (m) and the share of its located contacts that
    /// were extrapolated: [`Quality::Uncalibrated`] when the median |drift| exceeds
    /// [`TissueMap::drift_tolerance_m`], or with no curve to judge by; else
    /// [`Quality::Extrapolated`] when more than [`MAX_EXTRAPOLATED_SHARE`] were extrapolated.
    pub fn quality(&self, drifts: &[f64], extrapolated_share: f64) -> Quality {
        match median(drifts.iter().map(|d| d.abs())) {
            None => Quality::Uncalibrated,
            Some(d) if d > self.drift_tolerance_m() => Quality::Uncalibrated,
            Some(_) if extrapolated_share > MAX_EXTRAPOLATED_SHARE => Quality::Extrapolated,
            Some(_) => Quality::Calibrated,
        }
    }

    /// Checks a map read from a config: shapes, order, finiteness and monotonicity.
    pub fn validate(&self) -> Result<(), MapError> {
        let bad = |m: &str| Err(MapError::Invalid(m.to_string()));
        let f = &self.forces_n;
        if f.len() < 2 || !f.iter().all(|v| v.is_finite() && *v > 0.0) {
            return bad("`forces_n` needs two or more finite forces > 0 N");
        }
        let step = f[1] - f[0];
        if !f
            .windows(2)
            .all(|w| step > 0.0 && ((w[1] - w[0]) - step).abs() <= 1e-6 * step.max(1.0))
        {
            return bad("`forces_n` must be ascending and evenly spaced");
        }
        let d = &self.depths_m;
        if d.len() < 2
            || !d.iter().all(|v| v.is_finite() && *v > 0.0)
            || !d.windows(2).all(|w| w[1] > w[0])
        {
            return bad("`depths_m` needs two or more finite depths > 0 m, ascending");
        }
        if self.indentations_m.len() != d.len() || self.spreads_m.len() != d.len() {
            return bad("`indentations_m` and `spreads_m` need one row per depth");
        }
        for (row, spr) in self.indentations_m.iter().zip(&self.spreads_m) {
            if row.is_empty() || row.len() > f.len() || spr.len() != row.len() {
                return bad(
                    "each depth's `indentations_m` row needs 1 to `forces_n`'s length values, and `spreads_m` the same count",
                );
            }
            if !row.iter().all(|v| v.is_finite() && *v > 0.0)
                || !spr.iter().all(|v| v.is_finite() && *v >= 0.0)
            {
                return bad("indentations must be finite and > 0 m, spreads finite and ≥ 0 m");
            }
        }
        if !(0..f.len()).all(|k| self.indentations_m.iter().filter(|r| r.len() > k).count() >= 2) {
            return bad("every force of `forces_n` needs two depths or more that reach it");
        }
        let fine = |v: f64| v.is_finite() && v >= 0.0;
        if !(fine(self.held_out_rms_m) && fine(self.held_out_max_m) && fine(self.drift_m)) {
            return bad(
                "`held_out_rms_m`, `held_out_max_m` and `drift_m` must be finite and ≥ 0 m",
            );
        }
        self.check_monotone()
    }

    /// At every force, the deeper of two references indents more.
    fn check_monotone(&self) -> Result<(), MapError> {
        for (k, &f) in self.forces_n.iter().enumerate() {
            let mut prev: Option<(f64, f64)> = None;
            for (j, row) in self.indentations_m.iter().enumerate() {
                let Some(&x) = row.get(k) else { continue };
                let d = self.depths_m[j];
                if let Some((pd, px)) = prev
                    && x.partial_cmp(&px) != Some(std::cmp::Ordering::Greater)
                {
                    return Err(MapError::NotMonotone {
                        force_n: f,
                        shallow_mm: pd * 1e3,
                        shallow_ind_mm: px * 1e3,
                        deep_mm: d * 1e3,
                        deep_ind_mm: x * 1e3,
                    });
                }
                prev = Some((d, x));
            }
        }
        Ok(())
    }
}

/// The smallest tolerance on a trial's median drift (m). Measured in the simulator: trials on
/// the calibrated tissue drift by 0.03–0.10 mm (median over their curves), the column and
/// continuum tissues under each other's map by 0.77–1.4 mm.
pub const MIN_DRIFT_TOLERANCE_M: f64 = 0.0004;

/// The share of located contacts above which a trial's surface is [`Quality::Extrapolated`].
pub const MAX_EXTRAPOLATED_SHARE: f64 = 0.2;

#[cfg(test)]
mod tests {
    use super::*;

    /// A Hertz contact of a 2.5 mm sphere on a bonded incompressible layer of thickness `h`
    /// (Dimitriadis et al. 2002), 20 kPa: force at indentation `d` — not the map's assumption,
    /// nor the densifying law.
    fn hertz_layer(h: f64, d: f64) -> f64 {
        let (e, r) = (20e3, 0.0025);
        let chi = (r * d).sqrt() / h;
        let corr =
            1.0 + 1.133 * chi + 1.283 * chi.powi(2) + 0.769 * chi.powi(3) + 0.0975 * chi.powi(4);
        16.0 / 9.0 * e * r.sqrt() * d.powf(1.5) * corr * (1.0 / (1.0 - d / h)).powi(2)
    }

    /// A loading curve of that law over depth `h`, sampled every 20 µm to `f_max`.
    fn curve(h: f64, f_max: f64, noise: f64, seed: u64) -> ReferenceCurve {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        let mut jitter = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * noise
        };
        let mut samples = Vec::new();
        let mut d: f64 = 0.0;
        loop {
            d += 2e-5;
            let f = hertz_layer(h, d);
            samples.push((d + jitter(), f));
            if f >= f_max || d >= h {
                break;
            }
        }
        ReferenceCurve {
            depth_m: h,
            samples,
        }
    }

    /// Indentation of that law at force `f` over depth `h`, by bisection.
    fn indentation(h: f64, f: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, h * (1.0 - 1e-9));
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if hertz_layer(h, mid) < f {
                lo = mid
            } else {
                hi = mid
            }
        }
        0.5 * (lo + hi)
    }

    #[test]
    fn a_law_it_does_not_assume_is_inverted_between_and_at_the_references() {
        let depths = [0.008, 0.012, 0.016, 0.022, 0.029];
        let curves: Vec<ReferenceCurve> = depths.iter().map(|&h| curve(h, 8.0, 0.0, 1)).collect();
        let cal = TissueMap::calibrate(&curves, &MapOptions::default()).unwrap();
        let map = &cal.map;
        assert_eq!(map.depths_m.len(), 5);
        assert!(
            map.forces_n[0] == 1.0 && (map.forces_n[map.forces_n.len() - 1] - 8.0).abs() < 1e-9
        );
        // At the references themselves the inversion is their depth.
        for &h in &depths {
            let inv = map.invert(indentation(h, 3.0), 3.0).unwrap();
            assert!((inv.column_m - h).abs() < 2e-5, "{h}: {inv:?}");
            assert!(!inv.extrapolated);
        }
        // Between them, within the held-out error the calibration reports (and it is small).
        assert!(map.held_out_rms_m < 1e-3, "{cal:?}");
        for h in [0.010, 0.014, 0.019, 0.026] {
            for f in [1.5, 3.0, 5.0, 7.5] {
                let inv = map.invert(indentation(h, f), f).unwrap();
                let err = (inv.column_m - h).abs();
                assert!(err < 2.0 * map.held_out_max_m + 1e-4, "{h} at {f}: {inv:?}");
                assert!(inv.sigma_m >= map.held_out_rms_m, "{inv:?}");
            }
        }
        // Read the other way, the map gives the law's indentation at a reference depth.
        let d = map.indentation_at(0.016, 5.0).unwrap();
        assert!((d - indentation(0.016, 5.0)).abs() < 2e-5, "{d}");
        // Over a flat column of this tissue the inverted thickness does not drift.
        let c = curve(0.014, 8.0, 0.0, 2);
        assert!(map.drift(&c.samples).unwrap().abs() < map.drift_tolerance_m());
    }

    #[test]
    fn the_held_out_error_chooses_the_interpolation_and_both_are_reported() {
        let curves: Vec<ReferenceCurve> = [0.006, 0.009, 0.013, 0.018, 0.024, 0.029]
            .iter()
            .map(|&h| curve(h, 6.0, 0.0, 3))
            .collect();
        let cal = TissueMap::calibrate(&curves, &MapOptions::default()).unwrap();
        eprintln!("held out: {:?}", cal.held_out);
        assert_eq!(cal.held_out.len(), 2);
        let best = cal
            .held_out
            .iter()
            .map(|h| h.1)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(cal.map.held_out_rms_m, best);
        let chosen = cal
            .held_out
            .iter()
            .find(|h| h.0 == cal.map.interpolation)
            .unwrap();
        assert_eq!(chosen.1, best);
        // The column at fixed force is convex in the indentation here: the cubic does better.
        assert_eq!(
            cal.map.interpolation,
            Interpolation::Pchip,
            "{:?}",
            cal.held_out
        );
    }

    #[test]
    fn outside_the_references_is_extrapolated_with_a_larger_uncertainty() {
        let curves: Vec<ReferenceCurve> = [0.010, 0.014, 0.018]
            .iter()
            .map(|&h| curve(h, 5.0, 0.0, 4))
            .collect();
        let map = TissueMap::calibrate(&curves, &MapOptions::default())
            .unwrap()
            .map;
        let inside = map.invert(indentation(0.012, 3.0), 3.0).unwrap();
        let deep = map.invert(indentation(0.026, 3.0), 3.0).unwrap();
        let shallow = map.invert(indentation(0.006, 3.0), 3.0).unwrap();
        let strong = map.invert(indentation(0.012, 9.0), 9.0).unwrap();
        assert!(!inside.extrapolated);
        for inv in [deep, shallow, strong] {
            assert!(inv.extrapolated, "{inv:?}");
        }
        assert!(
            deep.column_m > 0.018 && shallow.column_m < 0.010,
            "{deep:?} {shallow:?}"
        );
        assert!(
            deep.sigma_m > inside.sigma_m + 0.5 * 0.004,
            "{deep:?} vs {inside:?}"
        );
        assert!(map.invert(-1e-3, 3.0).is_none() && map.invert(1e-3, f64::NAN).is_none());
    }

    #[test]
    fn curves_of_another_tissue_drift_and_the_trial_is_not_calibrated_for_it() {
        let depths = [0.008, 0.012, 0.016, 0.022, 0.029];
        let curves: Vec<ReferenceCurve> = depths.iter().map(|&h| curve(h, 8.0, 2e-5, 5)).collect();
        let map = TissueMap::calibrate(&curves, &MapOptions::default())
            .unwrap()
            .map;
        // The same tissue, five columns between the references: small drifts.
        let same: Vec<f64> = [0.009, 0.011, 0.015, 0.02, 0.025]
            .iter()
            .filter_map(|&h| map.drift(&curve(h, 6.0, 2e-5, 6).samples))
            .collect();
        assert_eq!(same.len(), 5);
        assert_eq!(map.quality(&same, 0.0), Quality::Calibrated, "{same:?}");
        assert_eq!(map.quality(&same, 0.5), Quality::Extrapolated);
        // Densifying layers (another law entirely): δ = ε·t·F/(B + F).
        let other: Vec<f64> = [0.009, 0.011, 0.015, 0.02, 0.025]
            .iter()
            .filter_map(|&t| {
                let samples: Vec<(f64, f64)> = (1..400)
                    .map(|i| i as f64 * 0.02)
                    .map(|f| (0.9 * t * f / (1.2 + f), f))
                    .collect();
                map.drift(&samples)
            })
            .collect();
        eprintln!(
            "drifts: same {same:?}, other {other:?}, tolerance {}",
            map.drift_tolerance_m()
        );
        assert!(!other.is_empty());
        assert_eq!(map.quality(&other, 0.0), Quality::Uncalibrated, "{other:?}");
        assert_eq!(map.quality(&[], 0.0), Quality::Uncalibrated);
    }

    #[test]
    fn calibration_refuses_what_cannot_be_a_map() {
        let two: Vec<ReferenceCurve> = [0.010, 0.014]
            .iter()
            .map(|&h| curve(h, 5.0, 0.0, 7))
            .collect();
        assert!(matches!(
            TissueMap::calibrate(&two, &MapOptions::default()),
            Err(MapError::TooFewDepths { found: 2, .. })
        ));
        // Depths given in the wrong order: a "deeper" reference that is stiffer.
        let mut swapped: Vec<ReferenceCurve> = [0.010, 0.014, 0.018]
            .iter()
            .map(|&h| curve(h, 5.0, 0.0, 8))
            .collect();
        swapped[0].depth_m = 0.016;
        let err = TissueMap::calibrate(&swapped, &MapOptions::default()).unwrap_err();
        assert!(matches!(err, MapError::NotMonotone { .. }), "{err}");
        let weak: Vec<ReferenceCurve> = [0.010, 0.014, 0.018]
            .iter()
            .map(|&h| curve(h, 0.9, 0.0, 9))
            .collect();
        assert!(matches!(
            TissueMap::calibrate(&weak, &MapOptions::default()),
            Err(MapError::TooFewForces { .. })
        ));
    }

    #[test]
    fn a_map_survives_toml_and_a_malformed_one_is_refused() {
        let curves: Vec<ReferenceCurve> = [0.010, 0.014, 0.018]
            .iter()
            .map(|&h| curve(h, 5.0, 0.0, 10))
            .collect();
        let map = TissueMap::calibrate(&curves, &MapOptions::default())
            .unwrap()
            .map;
        let text = toml::to_string(&map).unwrap();
        let back: TissueMap = toml::from_str(&text).unwrap();
        assert_eq!(back, map);
        back.validate().unwrap();
        let mut bad = map.clone();
        bad.indentations_m[1][0] = bad.indentations_m[0][0];
        assert!(matches!(bad.validate(), Err(MapError::NotMonotone { .. })));
        let mut bad = map.clone();
        bad.spreads_m[0].pop();
        assert!(bad.validate().is_err());
        let mut bad = map;
        bad.forces_n[1] = bad.forces_n[0];
        assert!(bad.validate().is_err());
    }

    #[test]
    fn the_monotone_cubic_keeps_monotone_data_monotone() {
        let x = [0.0, 1.0, 1.1, 3.0, 3.2];
        let y = [0.0, 0.1, 2.0, 2.05, 5.0];
        let mut prev = f64::NEG_INFINITY;
        for i in 0..=320 {
            let v = interpolate(&x, &y, i as f64 * 0.01, Interpolation::Pchip).unwrap();
            assert!(v >= prev - 1e-12, "{i}: {v} < {prev}");
            prev = v;
        }
        // Through the knots, and linear data stays linear.
        for (a, b) in x.iter().zip(y) {
            assert!((interpolate(&x, &y, *a, Interpolation::Pchip).unwrap() - b).abs() < 1e-12);
        }
        let lin = interpolate(
            &[0.0, 1.0, 2.0],
            &[0.0, 2.0, 4.0],
            1.5,
            Interpolation::Pchip,
        );
        assert!((lin.unwrap() - 3.0).abs() < 1e-12);
    }
}
