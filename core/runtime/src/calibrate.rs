//! `seebelow calibrate-sensor`: the load cell's offset and the tip's mass from a few static
//! poses, written as a `[sensing]` snippet.
//!
//! The robot lifts the tip `lift_m` above where it starts, then holds it still in
//! [`CalibrationPlan::tilts`] orientations (the start orientation, and tilted about the tool's
//! x and y axes by ± `tilt_rad`). At each pose it waits until the tool has turned and stopped,
//! settles, and averages the raw sensor readings; each average, with the sensor's orientation
//! (from its IMU, or from the robot's pose and `[calibration] sensor_to_tool`), is one
//! equation set of the paper's model `f = o + Rᵀ·m·g⃗`, solved by least squares
//! ([`seebelow_control::gravity::calibrate`]). Every command passes the safety stage (pose
//! targets within the speed limit, a retract on a force limit or a fault), so nothing touches
//! the phantom: keep the tip in free air.

use std::path::PathBuf;

use nalgebra::{UnitQuaternion, Vector3};
use seebelow_control::gravity::{self, GravityCompensator, GravityConfig};
use seebelow_sdk::*;

use crate::calibration::Calibration;
use crate::clock::Clock;
use crate::config::Experiment;
use crate::error::RuntimeError;
use crate::plugin::{ForceSensorHandle, RobotHandle};
use crate::resolve::{create_plugins, resolve};
use crate::safety::{SafetyStage, Verdict};
use crate::sensing::Sensing;

/// How the calibration moves the tool.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationPlan {
    /// Height above the start position at which the tool is turned (m).
    pub lift_m: f64,
    /// Tilt of the tool away from its start orientation (rad).
    pub tilt_rad: f64,
    /// Time to rest at each pose before averaging (s).
    pub settle_s: f64,
    /// Time over which the readings are averaged at each pose (s).
    pub average_s: f64,
    /// Longest wait for a pose to be reached (s).
    pub reach_timeout_s: f64,
}

impl Default for CalibrationPlan {
    fn default() -> Self {
        Self {
            lift_m: 0.03,
            tilt_rad: 0.6,
            settle_s: 0.5,
            average_s: 0.5,
            reach_timeout_s: 10.0,
        }
    }
}

/// The lift calibrate-sensor accepts (m): up, out of the tissue, and within an arm's reach.
pub const LIFT_RANGE_M: (f64, f64) = (0.005, 0.2);
/// The tilt calibrate-sensor accepts (rad): enough to separate the tip's weight from the
/// sensor's offset, and never past 60°.
pub const TILT_RANGE_RAD: (f64, f64) = (0.05, std::f64::consts::FRAC_PI_3);

impl CalibrationPlan {
    /// Checks the moves before the arm makes any: the lift is upward (positive), finite and in
    /// [`LIFT_RANGE_M`], the tilt in [`TILT_RANGE_RAD`], the times positive and finite.
    pub fn validate(&self) -> Result<(), RuntimeError> {
        let within = |key: &'static str, v: f64, (lo, hi): (f64, f64), unit: &str, why: &str| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(RuntimeError::Plan {
                    key,
                    message: format!("{v} {unit} is outside [{lo}, {hi}] {unit}{why}"),
                })
            }
        };
        within(
            "lift-m",
            self.lift_m,
            LIFT_RANGE_M,
            "m",
            " (the tool rises by it, above where it starts, to calibrate in free air: a negative lift would press it into the tissue)",
        )?;
        within("tilt-rad", self.tilt_rad, TILT_RANGE_RAD, "rad", "")?;
        for (key, v) in [
            ("settle-s", self.settle_s),
            ("average-s", self.average_s),
            ("reach-timeout-s", self.reach_timeout_s),
        ] {
            within(key, v, (1e-3, 600.0), "s", "")?;
        }
        Ok(())
    }

    /// The tool orientations, as rotations applied to the start orientation in the tool frame.
    pub fn tilts(&self) -> Vec<UnitQuaternion<f64>> {
        let a = self.tilt_rad;
        let mut out = vec![UnitQuaternion::identity()];
        for axis in [Vector3::x_axis(), Vector3::y_axis()] {
            for sign in [1.0, -1.0] {
                out.push(UnitQuaternion::from_axis_angle(&axis, sign * a));
            }
        }
        out
    }
}

/// What the calibration found.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorCalibration {
    /// The `[sensing]` values.
    pub sensing: GravityConfig,
    /// Poses held.
    pub poses: usize,
    /// The readings at rest the fit used (raw, sensor frame, with the orientation used).
    pub samples: Vec<ForceSample>,
    /// RMS of the compensated force over those readings with the new values (N): the fit's
    /// residual, sensor noise included.
    pub residual_rms_n: f64,
    /// The sensor's noise at rest along the tool axis: the median over the poses of the raw
    /// readings' standard deviation (N). The strategies measure it again before every descent.
    pub noise_n: f64,
}

impl SensorCalibration {
    /// The `[sensing]` table to paste into an experiment file.
    pub fn toml_snippet(&self, source: &str) -> String {
        let s = &self.sensing;
        let [ox, oy, oz] = s.offset_n;
        format!(
            "# From `seebelow calibrate-sensor {source}`: {} poses, {} readings, residual {:.4} N RMS.\n\
             # Noise at rest {:.4} N along the tool axis: first contact is detected {:.3} N over the free-air level\n\
             # (`[strategy.probe] contact_noise_sigmas` 6 × the noise each descent measures again, docs/control.md).\n\
             [sensing]\n\
             gravity_compensation = true\n\
             offset_n = [{ox:.6}, {oy:.6}, {oz:.6}]\n\
             tip_mass_kg = {:.6}\n\
             gravity_m_s2 = {}\n",
            self.poses,
            self.samples.len(),
            self.residual_rms_n,
            self.noise_n,
            6.0 * self.noise_n,
            s.tip_mass_kg,
            s.gravity_m_s2
        )
    }
}

/// The devices the calibration drives, on the experiment's clock, through the safety stage.
struct Rig {
    robot: RobotHandle,
    sensor: ForceSensorHandle,
    clock: Box<dyn Clock>,
    safety: SafetyStage,
    sensing: Sensing,
    calibration: Calibration,
}

impl Rig {
    /// Moves to `target` and holds it; with `average`, returns the valid readings taken after
    /// it has settled (raw, with their orientation filled in).
    fn hold_at(
        &mut self,
        target: Pose,
        plan: &CalibrationPlan,
        average: bool,
        (pose, poses): (usize, usize),
    ) -> Result<Vec<ForceSample>, RuntimeError> {
        let dt = self.clock.dt();
        let (t0, mut reached_at, mut rest) = (self.clock.now(), None, Vec::new());
        let hold_s = plan.settle_s + if average { plan.average_s } else { 0.0 };
        loop {
            // A signal (SIGINT, SIGTERM, SIGHUP, SIGPIPE) stops the calibration where it is:
            // in free air, so the robot holds there.
            if crate::interrupt::level() >= crate::interrupt::FINISH {
                self.robot.command(&RobotCommand::hold())?;
                return Err(RuntimeError::CalibrationInterrupted { pose, poses });
            }
            let state = self.calibration.tip_state(self.robot.state()?);
            let now = self.clock.now();
            let raw = self.sensor.read(now)?;
            let force = self.sensing.oriented(&raw, &state.pose.orientation);
            let input = ControlInput {
                t: now,
                dt,
                robot: state,
                force,
            };
            let Verdict::Pass(cmd) = self.safety.filter(&RobotCommand::pose(target), &input) else {
                let why = self.safety.events.last().map(|e| format!("{:?}", e.cause));
                self.robot.command(&RobotCommand::hold())?;
                return Err(RuntimeError::Internal(format!(
                    "calibration stopped by the safety stage: {}",
                    why.unwrap_or_default()
                )));
            };
            let there = (state.pose.position.na() - target.position.na()).norm() < 1e-3
                && state
                    .pose
                    .orientation
                    .na()
                    .angle_to(&target.orientation.na())
                    < 0.01
                && state.twist.linear.norm() < 1e-3;
            if there && reached_at.is_none() {
                reached_at = Some(now);
            }
            match reached_at {
                Some(r) if now - r >= hold_s => return Ok(rest),
                Some(r) if average && now - r >= plan.settle_s && force.valid != 0 => {
                    rest.push(force);
                }
                None if now - t0 > plan.reach_timeout_s => {
                    return Err(RuntimeError::Internal(format!(
                        "calibration: the robot did not reach the pose {target:?} within {} s",
                        plan.reach_timeout_s
                    )));
                }
                _ => {}
            }
            self.robot.command(&self.calibration.robot_command(&cmd))?;
            self.robot.step(dt)?;
            self.clock.tick();
        }
    }
}

/// Runs the calibration with the experiment's robot and force sensor.
pub fn calibrate_sensor(
    exp: &Experiment,
    plugin_dirs: &[PathBuf],
    plan: &CalibrationPlan,
) -> Result<SensorCalibration, RuntimeError> {
    plan.validate()?;
    let resolved = resolve(exp, plugin_dirs)?;
    let dir = std::env::temp_dir();
    let plugins = create_plugins(exp, &resolved, 0, exp.experiment.seed, &dir)?;
    let internal = |e: String| RuntimeError::Internal(e);
    let calibration = Calibration::of(exp)?;
    let dt = 1.0 / exp.control.rate_hz;
    let mut rig = Rig {
        robot: plugins.robot,
        sensor: plugins.sensor,
        clock: crate::clock::for_mode(exp.experiment.clock, dt),
        safety: SafetyStage::new(exp.safety.clone(), None)
            .map_err(|e| internal(format!("[safety] {}: {}", e.key, e.message)))?,
        // Raw readings are fitted; the sensing stage only fills in their orientation.
        sensing: Sensing::new(&GravityConfig::default(), calibration)
            .map_err(|e| internal(e.to_string()))?,
        calibration,
    };
    let start = calibration.tip_state(rig.robot.state()?);
    rig.safety.begin_palpation(0.0);
    let lifted = Vec3::from(start.pose.position.na() + Vector3::z() * plan.lift_m);
    let tilts = plan.tilts();
    let mut samples = Vec::new();
    let mut noise = Vec::new();
    let poses = tilts.len() + 1;
    for (k, tilt) in tilts.iter().enumerate() {
        let orientation = (start.pose.orientation.na() * tilt).into();
        let rest = rig.hold_at(
            Pose {
                position: lifted,
                orientation,
            },
            plan,
            true,
            (k + 1, poses),
        )?;
        if rest.is_empty() {
            return Err(internal(
                "calibration: the sensor gave no valid reading at a pose".into(),
            ));
        }
        // The noise at rest along the tool axis at this pose: the spread of the raw z readings.
        let z: Vec<f64> = rest.iter().map(|r| r.force.z).collect();
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        noise.push((z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / z.len() as f64).sqrt());
        samples.extend(rest);
    }
    rig.hold_at(start.pose, plan, false, (poses, poses))?;
    rig.robot.command(&RobotCommand::hold())?;
    let sensing = gravity::calibrate(&samples, exp.sensing.gravity_m_s2)
        .map_err(|e| internal(format!("calibration: {e}")))?;
    let comp = GravityCompensator::new(sensing).map_err(|e| internal(e.to_string()))?;
    let sq: f64 = samples
        .iter()
        .map(|s| comp.compensate(s).force.na().norm_squared())
        .sum();
    Ok(SensorCalibration {
        sensing,
        noise_n: seebelow_tissue::law::median(noise.iter().copied()).unwrap_or(0.0),
        poses: tilts.len(),
        residual_rms_n: (sq / samples.len() as f64).sqrt(),
        samples,
    })
}

// ---------------------------------------------------------------------------------------------
// calibrate-tissue

/// A reference phantom for `seebelow calibrate-tissue`: its experiment (discrete probes over
/// it) and the depth of its rigid surface below the skin at every probed cell (m).
#[derive(Clone, Debug)]
pub struct Reference {
    /// The experiment that probes it.
    pub experiment: Experiment,
    /// Depth of the rigid surface below the skin at the probed cells (m).
    pub inclusion_depth_m: f64,
}

/// What `seebelow calibrate-tissue` measured on its reference phantoms.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TissueCalibration {
    /// ε_m: the median over the probes of the compressible fraction their peak gives.
    pub compressible_fraction: f64,
    /// Smallest and largest per-probe value.
    pub range: (f64, f64),
    /// Probes that gave a value (hits located at their peak).
    pub probes: usize,
    /// Palpations run.
    pub palpations: u32,
    /// The known depths of the references' rigid surfaces below the skin, in their order (m).
    pub depths_m: Vec<f64>,
    /// The cover over the bulk, from two or more depths (`None` from one: one layer).
    pub layers: Option<seebelow_tissue::law::LayerFit>,
    /// The one-layer half force of the first reference's trial (N).
    pub half_force_n: Option<f64>,
    /// The law-free map, from three or more depths (every probe's loading curve).
    pub map: Option<seebelow_tissue::MapCalibration>,
    /// Why the densifying-layer law's constants could not be measured, when the map was.
    pub law_error: Option<String>,
    /// The median displacement d_z (since first contact) at which the strategy stopped on the
    /// deepest reference, healthy tissue (m), and over how many probes.
    pub healthy_displacement_m: Option<(f64, usize)>,
}

/// The tumor test's d_thres is this fraction of healthy tissue's displacement to f_thres
/// (or to the stroke's end): a cell is a hit when it reaches f_thres in a tenth less travel
/// than healthy tissue. On the column simulator's defaults it gives the 15 mm the paper's
/// bench was tuned to (0.9 × 16.7 mm).
pub const HEALTHY_DISPLACEMENT_FRACTION: f64 = 0.9;

impl TissueCalibration {
    /// d_thres from the healthy reference (m), when there was one.
    pub fn depth_threshold_m(&self) -> Option<f64> {
        self.healthy_displacement_m
            .map(|(d, _)| HEALTHY_DISPLACEMENT_FRACTION * d)
    }

    /// The `[strategy.probe]` lines for d_thres.
    fn threshold_snippet(&self) -> String {
        match (self.depth_threshold_m(), self.healthy_displacement_m) {
            (Some(t), Some((d, n))) => format!(
                "# d_thres: {HEALTHY_DISPLACEMENT_FRACTION} × the median displacement at which healthy tissue (the deepest reference, {n} probes) stopped, {:.2} mm.\n[strategy.probe]\ndepth_threshold_m = {t:.5}\n",
                d * 1e3
            ),
            _ => String::new(),
        }
    }
}

impl TissueCalibration {
    /// The `[location]` lines to paste into an experiment file.
    pub fn toml_snippet(&self, source: &str) -> String {
        let Some(cal) = &self.map else {
            return self.law_snippet(source);
        };
        let m = &cal.map;
        let depths: Vec<String> = m.depths_m.iter().map(|d| format!("{d}")).collect();
        let held: Vec<String> = cal
            .held_out
            .iter()
            .map(|(how, rms, max)| {
                format!("{how:?} RMS {:.3} mm (max {:.3})", rms * 1e3, max * 1e3)
            })
            .collect();
        let extra: Vec<String> = cal
            .extrapolation
            .iter()
            .map(|(d, rms)| format!("{:.1} mm from the others {:.2} mm", d * 1e3, rms * 1e3))
            .collect();
        let mut out = format!(
            "# From `seebelow calibrate-tissue {source} --inclusion-depth-m {}`: a law-free map over {} depths ({} curves), {:.2}–{:.2} N.\n\
             # Leave-one-depth-out depth error: {}; chosen: {:?}. Extrapolated: {}. Curves' own drift (90th pct) {:.3} mm.\n",
            depths.join(","),
            m.depths_m.len(),
            cal.curves.iter().sum::<usize>(),
            m.forces_n[0],
            m.forces_n[m.forces_n.len() - 1],
            held.join(", "),
            m.interpolation,
            extra.join(", "),
            m.drift_m * 1e3,
        );
        if let Some(e) = &self.law_error {
            out += &format!("# The densifying-layer law's constants were not measured: {e}\n");
        }
        out += "[location]\nmethod = \"map\"\n";
        #[derive(serde::Serialize)]
        struct Wrap<'a> {
            map: &'a seebelow_tissue::TissueMap,
        }
        let table = toml::to_string(&Wrap { map: m }).unwrap_or_default();
        out += &table.replace("[map]", "[location.map]");
        out += &self.threshold_snippet();
        out += "# The same map for the contour-following rim test (docs/control.md; contour-following only: a discrete-strategy experiment leaves this table out).\n";
        out += &table.replace("[map]", "[strategy.contour.rim_map]");
        out
    }

    /// The law's `[location]` lines (fewer than three depths).
    fn law_snippet(&self, source: &str) -> String {
        let depths: Vec<String> = self.depths_m.iter().map(|d| format!("{d}")).collect();
        let mut out = format!(
            "# From `seebelow calibrate-tissue {source} --inclusion-depth-m {}`: {} of {} probes, per-probe {:.4}..{:.4}",
            depths.join(","),
            self.probes,
            self.palpations,
            self.range.0,
            self.range.1,
        );
        match &self.layers {
            Some(l) => {
                out += &format!(
                    ", cover {:.3} N over bulk {:.3} N, fit RMS {:.1} µm over {} samples.\n\
                 [location]\n\
                 compressible_fraction = {:.4}\n\
                 cover_thickness_m = {:.5}\n\
                 cover_half_force_ratio = {:.4}\n",
                    l.cover_half_force_n,
                    l.bulk_half_force_n,
                    l.rms_m * 1e6,
                    l.samples,
                    self.compressible_fraction,
                    l.cover_thickness_m,
                    l.cover_half_force_n / l.bulk_half_force_n,
                )
            }
            None => {
                out += &format!(
                    ", half force {} N.\n[location]\ncompressible_fraction = {:.4}\ncover_thickness_m = 0.0\n",
                    self.half_force_n
                        .map_or("–".to_string(), |b| format!("{b:.3}")),
                    self.compressible_fraction,
                )
            }
        }
        out += &self.threshold_snippet();
        out
    }
}

/// One reference probe's record: its depth, loading curve and located peak.
struct Probe {
    depth_m: f64,
    curve: Vec<(f64, f64)>,
    peak: crate::locate::Peak,
}

/// Runs every reference (discrete probes over a phantom whose rigid surface lies at a known
/// depth below the skin at every probed cell) and measures the tissue's constants for
/// `[location]`: with two or more depths, the cover over the bulk (thickness, half-force
/// ratio: [`seebelow_tissue::law::fit_layers`] on the recorded loading curves) and ε_m
/// from each probe's peak under that law; with one depth, ε_m alone (one layer: capacity /
/// depth). The median over the probes. One reference runs into `opts.out_dir`, several into
/// its sub-directories `<i>-<name>`.
pub fn calibrate_tissue(
    references: &[Reference],
    opts: &crate::experiment::RunOptions,
) -> Result<TissueCalibration, RuntimeError> {
    let err = |m: String| RuntimeError::Internal(m);
    if references.is_empty() {
        return Err(err("calibrate-tissue needs a reference phantom".into()));
    }
    let mut probes = Vec::new();
    let mut curves = Vec::new();
    let deepest = references
        .iter()
        .map(|r| r.inclusion_depth_m)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut healthy = Vec::new();
    let (mut palpations, mut half_force_n, mut min_force) = (0, None, f64::INFINITY);
    for (i, r) in references.iter().enumerate() {
        let depth = r.inclusion_depth_m;
        if !(depth > 0.0 && depth < 0.2) {
            return Err(err(format!(
                "--inclusion-depth-m {depth} must be in (0, 0.2) m"
            )));
        }
        let mut exp = r.experiment.clone();
        exp.location.compressible_fraction = 1.0;
        exp.location.cover_thickness_m = 0.0;
        exp.location.record_curves = true;
        min_force = f64::min(min_force, exp.location.fit_min_force_n);
        let mut o = opts.clone();
        if references.len() > 1 {
            o.out_dir = opts.out_dir.join(format!("{i}-{}", exp.experiment.name));
        }
        let summary = crate::experiment::run(&exp, &o)?;
        for t in &summary.trials {
            palpations += t.counts.palpations;
            let record: crate::locate::LocationRecord =
                crate::records::read_json(&t.dir.join("location.json"))
                    .map_err(|e| err(e.to_string()))?;
            half_force_n = half_force_n.or(record.half_force_n);
            if depth == deepest && references.len() > 1 {
                let rows: Vec<seebelow_records::PalpationRow> =
                    crate::records::read_csv(&t.dir.join("palpations.csv"))
                        .map_err(|e| err(e.to_string()))?;
                healthy.extend(
                    rows.iter()
                        .filter(|r| r.aborted == 0 && r.max_force_n > 0.0)
                        .map(|r| r.displacement_m),
                );
            }
            curves.extend(
                record
                    .probes
                    .iter()
                    .map(|p| seebelow_tissue::ReferenceCurve {
                        depth_m: depth,
                        samples: p.curve.iter().map(|s| (s[0], s[1])).collect(),
                    }),
            );
            probes.extend(record.hits.iter().filter_map(|h| {
                Some(Probe {
                    depth_m: depth,
                    curve: h.curve.iter().map(|p| (p[0], p[1])).collect(),
                    peak: h.peak?,
                })
            }));
        }
    }
    let depths_m: Vec<f64> = references.iter().map(|r| r.inclusion_depth_m).collect();
    let mut distinct = depths_m.clone();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    // Three depths or more: the law-free map from every probe's curve (hits and misses).
    let map = match distinct.len() >= 3 {
        false => None,
        true => Some(
            seebelow_tissue::TissueMap::calibrate(
                &curves,
                &seebelow_tissue::MapOptions {
                    min_force_n: min_force,
                    ..Default::default()
                },
            )
            .map_err(|e| err(format!("calibrate-tissue: {e}")))?,
        ),
    };
    let healthy_displacement_m =
        seebelow_tissue::law::median(healthy.iter().copied()).map(|d| (d, healthy.len()));
    match law_constants(&probes, &depths_m, &distinct, min_force) {
        Ok((compressible_fraction, range, n, layers)) => Ok(TissueCalibration {
            compressible_fraction,
            range,
            probes: n,
            palpations,
            depths_m,
            layers,
            half_force_n,
            map,
            law_error: None,
            healthy_displacement_m,
        }),
        Err(e) if map.is_some() => Ok(TissueCalibration {
            compressible_fraction: f64::NAN,
            range: (f64::NAN, f64::NAN),
            probes: 0,
            palpations,
            depths_m,
            layers: None,
            half_force_n,
            map,
            law_error: Some(e.to_string()),
            healthy_displacement_m,
        }),
        Err(e) => Err(e),
    }
}

/// The densifying-layer law's constants from the hits' peaks and curves: ε_m, its per-probe
/// range, the probes that gave it, and the cover over the bulk (two depths or more).
#[allow(clippy::type_complexity)]
fn law_constants(
    probes: &[Probe],
    depths_m: &[f64],
    distinct: &[f64],
    min_force: f64,
) -> Result<
    (
        f64,
        (f64, f64),
        usize,
        Option<seebelow_tissue::law::LayerFit>,
    ),
    RuntimeError,
> {
    let err = |m: String| RuntimeError::Internal(m);
    if probes.is_empty() {
        return Err(err("no probe of the reference phantoms was a hit with a fitted loading curve: probe over the inclusion (the ROI), with a discrete strategy whose thresholds classify it as tumor".into()));
    }
    let layers = match distinct.len() > 1 {
        false => None,
        true => {
            let curves: Vec<(f64, &[(f64, f64)])> = probes
                .iter()
                .map(|p| (p.depth_m, p.curve.as_slice()))
                .collect();
            let fit = seebelow_tissue::law::fit_layers(&curves, min_force).ok_or_else(|| {
                err(format!(
                    "the reference curves give no physical cover over a bulk (a cover thinner than the shallowest depth, ε_m in (0, 1]): are the depths {depths_m:?} m right, and do they differ by 1 mm or more?"
                ))
            })?;
            Some(fit)
        }
    };
    // ε_m from each probe's peak: the one that puts its column's floor at the known depth.
    let values: Vec<f64> = probes
        .iter()
        .map(|p| {
            let (d, f) = (p.peak.indentation_m, p.peak.force_n);
            match &layers {
                // The located capacity with ε_m = 1 is the column's thickness at ε_m = 1.
                None => p.peak.capacity_m / p.depth_m,
                Some(l) => {
                    let t_c = l.cover_thickness_m;
                    let (bc, bb) = (l.cover_half_force_n, l.bulk_half_force_n);
                    d / (t_c * f / (bc + f) + (p.depth_m - t_c) * f / (bb + f))
                }
            }
        })
        .filter(|v| v.is_finite())
        .collect();
    let compressible_fraction = seebelow_tissue::law::median(values.iter().copied())
        .ok_or_else(|| err("no reference probe gave a compressible fraction".into()))?;
    let range = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if !(compressible_fraction > 0.0 && compressible_fraction <= 1.0) {
        return Err(err(format!(
            "the probes give a compressible fraction of {compressible_fraction:.3}, outside (0, 1]: are the inclusion depths right ({depths_m:?} m below the skin)?"
        )));
    }
    Ok((compressible_fraction, range, values.len(), layers))
}
