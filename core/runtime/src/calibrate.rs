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
