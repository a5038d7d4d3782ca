//! `[calibration]`: the rig's geometry as data — where the tip sits on the robot's
//! end-effector, how the force sensor is mounted on the tool, where the camera is in the base
//! frame — applied by the core, so that device plugins report raw frames and no plugin carries
//! a lab's numbers.
//!
//! * `tip_offset_m`: the tip centre in the robot's end-effector frame (m). Robot plugins report
//!   the end-effector pose (a Franka's flange, or the tip itself when the offset is built in, as
//!   in the simulator); the core adds the offset to every state and takes it off every command.
//! * `sensor_to_tool`: the force sensor's frame in the tool frame. Readings are turned into the
//!   tool frame after gravity compensation; without an IMU the sensor's orientation is the
//!   robot's tool orientation times this rotation.
//! * `camera_to_base`: the camera's optical frame in the base frame (hand–eye calibration),
//!   applied to clouds that a scene source reports in the camera frame.
//!
//! Transforms are written either as a 4×4 homogeneous `matrix` (row-major, rows of four,
//! metres) or as `position_m` plus a unit quaternion, `quaternion_xyzw` (ROS, Eigen's
//! `coeffs()`) or `quaternion_wxyz` (Hamilton order, Open3D); the key says which order.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use schemars::JsonSchema;
use seebelow_sdk::*;
use serde::{Deserialize, Serialize};

use crate::validate::{Invalid, Validate};

/// A rigid transform as written in a config file (one of two forms; see the module docs).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TransformSpec {
    /// Homogeneous 4×4 matrix, row-major (translation in metres in the last column).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix: Option<[[f64; 4]; 4]>,
    /// Translation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_m: Option<[f64; 3]>,
    /// Rotation as a unit quaternion in x, y, z, w order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_xyzw: Option<[f64; 4]>,
    /// Rotation as a unit quaternion in w, x, y, z order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_wxyz: Option<[f64; 4]>,
}

/// How far a written rotation may be from a proper rotation (orthonormality, unit norm).
const ROTATION_TOLERANCE: f64 = 1e-6;

impl TransformSpec {
    /// The transform, or what is wrong with it (a message naming the sub-key).
    pub fn isometry(&self) -> Result<Isometry3<f64>, (&'static str, String)> {
        let quats = [
            self.quaternion_xyzw.is_some(),
            self.quaternion_wxyz.is_some(),
        ];
        match (&self.matrix, quats) {
            (Some(_), [false, false]) if self.position_m.is_none() => self.matrix_isometry(),
            (Some(_), _) => Err((
                "matrix",
                "give either `matrix` or `position_m` with one quaternion, not both".into(),
            )),
            (None, [true, true]) => Err((
                "quaternion_xyzw",
                "give one of `quaternion_xyzw` and `quaternion_wxyz`, not both".into(),
            )),
            (None, _) => self.parts_isometry(),
        }
    }

    fn matrix_isometry(&self) -> Result<Isometry3<f64>, (&'static str, String)> {
        let m = self.matrix.unwrap_or_default();
        let bad = |msg: String| Err(("matrix", msg));
        if !m.iter().flatten().all(|v| v.is_finite()) {
            return bad("every entry must be finite".into());
        }
        if m[3] != [0.0, 0.0, 0.0, 1.0] {
            return bad(format!("the last row must be [0, 0, 0, 1], got {:?}", m[3]));
        }
        let r = Matrix3::from_fn(|i, j| m[i][j]);
        let off = (r.transpose() * r - Matrix3::identity()).abs().max();
        if off > ROTATION_TOLERANCE || (r.determinant() - 1.0).abs() > ROTATION_TOLERANCE {
            return bad(format!(
                "the upper-left 3×3 block is not a rotation (|RᵀR − I| = {off:.1e}, det = {:.6})",
                r.determinant()
            ));
        }
        let rotation = UnitQuaternion::from_matrix(&r);
        let t = Translation3::new(m[0][3], m[1][3], m[2][3]);
        Ok(Isometry3::from_parts(t, rotation))
    }

    fn parts_isometry(&self) -> Result<Isometry3<f64>, (&'static str, String)> {
        let p = self.position_m.unwrap_or_default();
        if !p.iter().all(|v| v.is_finite()) {
            return Err(("position_m", "every component must be finite".into()));
        }
        let (key, q) = match (self.quaternion_xyzw, self.quaternion_wxyz) {
            (Some([x, y, z, w]), _) => ("quaternion_xyzw", [w, x, y, z]),
            (_, Some(q)) => ("quaternion_wxyz", q),
            (None, None) => ("quaternion_xyzw", [1.0, 0.0, 0.0, 0.0]),
        };
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && (norm - 1.0).abs() <= 1e-3) {
            return Err((
                key,
                format!("must be a unit quaternion (norm {norm:.6}, allowed 1 ± 0.001)"),
            ));
        }
        let rotation =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        Ok(Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            rotation,
        ))
    }
}

/// `[calibration]`: tip offset, sensor mount and camera extrinsic (see the module docs).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSection {
    /// The tip centre in the robot's end-effector frame (m).
    pub tip_offset_m: [f64; 3],
    /// The force sensor's frame in the tool frame.
    pub sensor_to_tool: TransformSpec,
    /// The camera's optical frame in the base frame.
    pub camera_to_base: TransformSpec,
}

/// Largest tip offset (m): a probe longer than this is not a palpation tip.
const MAX_TIP_OFFSET_M: f64 = 0.5;

impl Validate for CalibrationSection {
    fn validate(&self) -> Result<(), Invalid> {
        let t = Vector3::from(self.tip_offset_m);
        if !(t.iter().all(|v| v.is_finite()) && t.norm() <= MAX_TIP_OFFSET_M) {
            return Err(Invalid {
                key: "tip_offset_m",
                message: format!(
                    "`tip_offset_m` = {:?} must be finite and at most {MAX_TIP_OFFSET_M} m long",
                    self.tip_offset_m
                ),
            });
        }
        for (name, spec) in [
            ("sensor_to_tool", &self.sensor_to_tool),
            ("camera_to_base", &self.camera_to_base),
        ] {
            spec.isometry().map_err(|(key, message)| Invalid {
                key: sub_key(name, key),
                message: format!("`{name}.{key}`: {message}"),
            })?;
        }
        Ok(())
    }
}

/// `name.key` as a static string (the keys are a fixed set).
fn sub_key(name: &str, key: &str) -> &'static str {
    match (name, key) {
        ("sensor_to_tool", "matrix") => "sensor_to_tool.matrix",
        ("sensor_to_tool", "position_m") => "sensor_to_tool.position_m",
        ("sensor_to_tool", "quaternion_wxyz") => "sensor_to_tool.quaternion_wxyz",
        ("sensor_to_tool", _) => "sensor_to_tool.quaternion_xyzw",
        ("camera_to_base", "matrix") => "camera_to_base.matrix",
        ("camera_to_base", "position_m") => "camera_to_base.position_m",
        ("camera_to_base", "quaternion_wxyz") => "camera_to_base.quaternion_wxyz",
        _ => "camera_to_base.quaternion_xyzw",
    }
}

/// The calibration in effect for one trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    tip_offset: Vector3<f64>,
    sensor_to_tool: Isometry3<f64>,
    camera_to_base: Isometry3<f64>,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            tip_offset: Vector3::zeros(),
            sensor_to_tool: Isometry3::identity(),
            camera_to_base: Isometry3::identity(),
        }
    }
}

impl Calibration {
    /// The calibration of a validated section.
    pub fn new(cfg: &CalibrationSection) -> Result<Self, Invalid> {
        cfg.validate()?;
        let iso = |s: &TransformSpec| s.isometry().unwrap_or_else(|_| Isometry3::identity());
        Ok(Self {
            tip_offset: Vector3::from(cfg.tip_offset_m),
            sensor_to_tool: iso(&cfg.sensor_to_tool),
            camera_to_base: iso(&cfg.camera_to_base),
        })
    }

    /// The experiment's calibration (its section was validated when the config was loaded, so
    /// a failure here is internal).
    pub fn of(exp: &crate::config::Experiment) -> Result<Self, crate::error::RuntimeError> {
        Self::new(&exp.calibration).map_err(|e| {
            crate::error::RuntimeError::Internal(format!("[calibration] {}: {}", e.key, e.message))
        })
    }

    /// True when the tip offset is zero (states and commands pass unchanged).
    fn no_tip_offset(&self) -> bool {
        self.tip_offset == Vector3::zeros()
    }

    /// A robot's end-effector state as the tip centre's state.
    pub fn tip_state(&self, mut s: RobotState) -> RobotState {
        if self.no_tip_offset() {
            return s;
        }
        let r = s.pose.orientation.na() * self.tip_offset;
        let omega = s.twist.angular.na();
        let force = s.wrench_ext.force.na();
        s.pose.position = Vec3::from(s.pose.position.na() + r);
        s.twist.linear = Vec3::from(s.twist.linear.na() + omega.cross(&r));
        s.wrench_ext.torque = Vec3::from(s.wrench_ext.torque.na() - r.cross(&force));
        s
    }

    /// A command about the tip centre as the robot's end-effector command.
    pub fn robot_command(&self, c: &RobotCommand) -> RobotCommand {
        if self.no_tip_offset() {
            return *c;
        }
        let mut out = *c;
        let r = c.target.orientation.na() * self.tip_offset;
        out.target.position = Vec3::from(c.target.position.na() - r);
        let force = c.wrench.force.na();
        out.wrench.torque = Vec3::from(c.wrench.torque.na() + r.cross(&force));
        out
    }

    /// The sensor's orientation in the base frame for a tool at `tool` orientation.
    pub fn sensor_orientation(&self, tool: &Quat) -> UnitQuaternion<f64> {
        tool.na() * self.sensor_to_tool.rotation
    }

    /// A force and torque in the sensor frame, expressed in the tool frame (torque about the
    /// tool origin).
    pub fn to_tool(&self, force: Vec3, torque: Vec3) -> (Vec3, Vec3) {
        if self.sensor_to_tool == Isometry3::identity() {
            return (force, torque);
        }
        let f = self.sensor_to_tool.rotation * force.na();
        let t = self.sensor_to_tool.rotation * torque.na()
            + self.sensor_to_tool.translation.vector.cross(&f);
        (Vec3::from(f), Vec3::from(t))
    }

    /// A scene source's cloud in the base frame.
    pub fn cloud_to_base(&self, points: Vec<Vec3>, frame: CloudFrame) -> Vec<Vec3> {
        match frame {
            CloudFrame::Base => points,
            CloudFrame::Camera => points
                .into_iter()
                .map(|p| Vec3::from(self.camera_to_base * p.point()))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> TransformSpec {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn both_quaternion_orders_and_the_matrix_give_the_same_transform() {
        // 90° about z, then 1 m along x: the matrix written out by hand.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let xyzw = spec(&format!(
            "position_m = [1, 0, 0]\nquaternion_xyzw = [0, 0, {s}, {s}]"
        ));
        let wxyz = spec(&format!(
            "position_m = [1, 0, 0]\nquaternion_wxyz = [{s}, 0, 0, {s}]"
        ));
        let m = spec("matrix = [[0, -1, 0, 1], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]");
        let p = nalgebra::Point3::new(0.1, 0.2, 0.3);
        let expect = nalgebra::Point3::new(1.0 - 0.2, 0.1, 0.3);
        for t in [xyzw, wxyz, m] {
            let got = t.isometry().unwrap() * p;
            assert!((got - expect).norm() < 1e-12, "{got:?}");
        }
    }

    #[test]
    fn bad_transforms_name_their_key() {
        let cases = [
            ("quaternion_xyzw = [0, 0, 0, 2]", "quaternion_xyzw"),
            (
                "quaternion_wxyz = [1, 0, 0, 0]\nquaternion_xyzw = [0, 0, 0, 1]",
                "quaternion_xyzw",
            ),
            (
                "matrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]",
                "matrix",
            ),
            (
                "matrix = [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
                "matrix",
            ),
            (
                "matrix = [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
                "matrix",
            ),
            ("position_m = [nan, 0, 0]", "position_m"),
        ];
        for (text, key) in cases {
            let err = spec(text).isometry().unwrap_err();
            assert_eq!(err.0, key, "{text}: {err:?}");
        }
        assert!(toml::from_str::<TransformSpec>("quaternion = [1, 0, 0, 0]").is_err());
    }

    #[test]
    fn the_tip_offset_moves_states_out_and_commands_back() {
        let cal = Calibration::new(&CalibrationSection {
            tip_offset_m: [0.0, 0.0, 0.1],
            ..CalibrationSection::default()
        })
        .unwrap();
        // Tool pointing down (180° about x): the tip is 0.1 m below the flange.
        let down: Quat = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0).into();
        // Turning about base x at 1 rad/s: the tip (0.1 m below) moves along +y at 0.1 m/s.
        let s = RobotState {
            pose: Pose {
                position: Vec3::new(0.5, 0.0, 0.3),
                orientation: down,
            },
            twist: Twist {
                linear: Vec3::ZERO,
                angular: Vec3::new(1.0, 0.0, 0.0),
            },
            ..RobotState::default()
        };
        let tip = cal.tip_state(s);
        assert!((tip.pose.position.na() - Vector3::new(0.5, 0.0, 0.2)).norm() < 1e-12);
        assert!((tip.twist.linear.na() - Vector3::new(0.0, 0.1, 0.0)).norm() < 1e-12);
        let cmd = RobotCommand::pose(tip.pose);
        let back = cal.robot_command(&cmd);
        assert!((back.target.position.na() - s.pose.position.na()).norm() < 1e-12);
    }

    #[test]
    fn camera_points_reach_the_base_frame_and_base_points_stay() {
        let cal = Calibration::new(&CalibrationSection {
            camera_to_base: spec("position_m = [0, 0, 1]\nquaternion_xyzw = [1, 0, 0, 0]"),
            ..CalibrationSection::default()
        })
        .unwrap();
        // A camera 1 m up looking down (180° about x): a point 0.8 m in front is at z = 0.2.
        let p = vec![Vec3::new(0.1, 0.0, 0.8)];
        let out = cal.cloud_to_base(p.clone(), CloudFrame::Camera);
        assert!((out[0].na() - Vector3::new(0.1, 0.0, 0.2)).norm() < 1e-12);
        assert_eq!(cal.cloud_to_base(p.clone(), CloudFrame::Base), p);
    }
}
