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

impl CalibrationPlan {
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
}

impl SensorCalibration {
    /// The `[sensing]` table to paste into an experiment file.
    pub fn toml_snippet(&self, source: &str) -> String {
        let s = &self.sensing;
        let [ox, oy, oz] = s.offset_n;
        format!(
            "# From `seebelow calibrate-sensor {source}`: {} poses, {} readings, residual {:.4} N RMS.\n\
             [sensing]\n\
             gravity_compensation = true\n\
             offset_n = [{ox:.6}, {oy:.6}, {oz:.6}]\n\
             tip_mass_kg = {:.6}\n\
             gravity_m_s2 = {}\n",
            self.poses,
            self.samples.len(),
            self.residual_rms_n,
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
    ) -> Result<Vec<ForceSample>, RuntimeError> {
        let dt = self.clock.dt();
        let (t0, mut reached_at, mut rest) = (self.clock.now(), None, Vec::new());
        let hold_s = plan.settle_s + if average { plan.average_s } else { 0.0 };
        loop {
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
    for tilt in &tilts {
        let orientation = (start.pose.orientation.na() * tilt).into();
        let rest = rig.hold_at(
            Pose {
                position: lifted,
                orientation,
            },
            plan,
            true,
        )?;
        if rest.is_empty() {
            return Err(internal(
                "calibration: the sensor gave no valid reading at a pose".into(),
            ));
        }
        samples.extend(rest);
    }
    rig.hold_at(start.pose, plan, false)?;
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
        poses: tilts.len(),
        residual_rms_n: (sq / samples.len() as f64).sqrt(),
        samples,
    })
}

// ---------------------------------------------------------------------------------------------
// calibrate-tissue

/// What `seebelow calibrate-tissue` measured on a reference phantom.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TissueCalibration {
    /// ε_m: the median over the probes of capacity / known depth.
    pub compressible_fraction: f64,
    /// Smallest and largest per-probe value.
    pub range: (f64, f64),
    /// Probes that gave a value (hits located at their peak).
    pub probes: usize,
    /// Palpations run.
    pub palpations: u32,
    /// The known depth of the rigid surface below the skin (m).
    pub inclusion_depth_m: f64,
    /// The trial's median half force (N).
    pub half_force_n: Option<f64>,
}

impl TissueCalibration {
    /// The `[location]` lines to paste into an experiment file.
    pub fn toml_snippet(&self, source: &str) -> String {
        format!(
            "# From `seebelow calibrate-tissue {source} --inclusion-depth-m {}`: {} of {} probes, per-probe {:.4}..{:.4}, half force {} N.\n\
             [location]\n\
             compressible_fraction = {:.4}\n",
            self.inclusion_depth_m,
            self.probes,
            self.palpations,
            self.range.0,
            self.range.1,
            self.half_force_n
                .map_or("–".to_string(), |b| format!("{b:.3}")),
            self.compressible_fraction,
        )
    }
}

/// Runs `exp` (discrete probes over a reference phantom whose rigid surface lies
/// `inclusion_depth_m` below the skin at every probed cell) into `opts.out_dir` and measures
/// the compressible fraction ε_m the locator needs: each hit's capacity from the skin `A`
/// (located as every contact is, with ε_m = 1) over the known depth; the median over the hits.
pub fn calibrate_tissue(
    exp: &Experiment,
    opts: &crate::experiment::RunOptions,
    inclusion_depth_m: f64,
) -> Result<TissueCalibration, RuntimeError> {
    if !(inclusion_depth_m > 0.0 && inclusion_depth_m < 0.2) {
        return Err(RuntimeError::Internal(format!(
            "--inclusion-depth-m {inclusion_depth_m} must be in (0, 0.2) m"
        )));
    }
    let mut exp = exp.clone();
    exp.location.compressible_fraction = 1.0;
    let summary = crate::experiment::run(&exp, opts)?;
    let mut values = Vec::new();
    let mut palpations = 0;
    let mut half_force_n = None;
    for t in &summary.trials {
        palpations += t.counts.palpations;
        let path = t.dir.join("location.json");
        let record: crate::locate::LocationRecord =
            crate::records::read_json(&path).map_err(|e| RuntimeError::Internal(e.to_string()))?;
        half_force_n = half_force_n.or(record.half_force_n);
        values.extend(
            record
                .hits
                .iter()
                .filter_map(|h| h.peak)
                .map(|p| p.capacity_m / inclusion_depth_m),
        );
    }
    let compressible_fraction = seebelow_control::tissue::median(values.iter().copied())
        .ok_or_else(|| {
            RuntimeError::Internal(
                "no probe of the reference phantom was a hit with a fitted loading curve: probe over the inclusion (the ROI), with a discrete strategy whose thresholds classify it as tumor".into(),
            )
        })?;
    let range = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if !(compressible_fraction > 0.0 && compressible_fraction <= 1.0) {
        return Err(RuntimeError::Internal(format!(
            "the probes give a compressible fraction of {compressible_fraction:.3}, outside (0, 1]: is the inclusion depth right ({inclusion_depth_m} m below the skin)?"
        )));
    }
    Ok(TissueCalibration {
        compressible_fraction,
        range,
        probes: values.len(),
        palpations,
        inclusion_depth_m,
        half_force_n,
    })
}
