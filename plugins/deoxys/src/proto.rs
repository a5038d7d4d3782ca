//! deoxys's franka-interface messages (proto3), written from the field numbers of its
//! `franka_controller.proto` and `franka_robot_state.proto`; only the fields this plugin reads
//! or writes are declared (protobuf skips the others). The reference `.proto` the emulator
//! compiles is `plugins/deoxys/proto/deoxys.proto`; the two must agree field by field, and the
//! protocol tests decode each side's bytes with the other.
//!
//! The `.proto` files declare no package, so a message's `google.protobuf.Any` type URL is
//! `type.googleapis.com/<MessageName>`.

use prost::Message;

/// The prefix of an `Any`'s type URL.
pub const TYPE_URL_PREFIX: &str = "type.googleapis.com/";

/// `google.protobuf.Any`: a packed message and its type URL.
#[derive(Clone, PartialEq, Message)]
pub struct Any {
    /// `type.googleapis.com/<MessageName>`.
    #[prost(string, tag = "1")]
    pub type_url: String,
    /// The packed message's bytes.
    #[prost(bytes = "vec", tag = "2")]
    pub value: Vec<u8>,
}

impl Any {
    /// Packs `msg` under its message `name`.
    pub fn pack(name: &str, msg: &impl Message) -> Any {
        Any {
            type_url: format!("{TYPE_URL_PREFIX}{name}"),
            value: msg.encode_to_vec(),
        }
    }
}

/// `FrankaControlMessage.ControllerType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum ControllerType {
    /// No controller: the handshake before a controller switch.
    NoControl = 0,
    /// Operational-space impedance on the end-effector pose.
    OscPose = 1,
    /// OSC on position only.
    OscPosition = 2,
    /// Joint position.
    JointPosition = 3,
    /// Joint impedance.
    JointImpedance = 4,
    /// Joint velocity.
    JointVelocity = 5,
    /// Joint torque.
    Torque = 6,
    /// OSC with yaw only.
    OscYaw = 7,
    /// Cartesian velocity.
    CartesianVelocity = 8,
}

/// `FrankaControlMessage.TrajInterpolatorType` (the Cartesian ones this plugin can ask for).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum TrajInterpolatorType {
    /// The goal is applied at once.
    NoOp = 0,
    /// Linear in position.
    LinearPosition = 1,
    /// Linear in position, spherical-linear in orientation.
    LinearPose = 2,
    /// Minimum jerk in pose.
    MinJerkPose = 3,
}

/// `Goal`: a Cartesian target, position (m) and axis-angle rotation (rad), base frame.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Goal {
    /// A delta on the current pose rather than an absolute target.
    #[prost(bool, tag = "1")]
    pub is_delta: bool,
    /// x (m).
    #[prost(double, tag = "2")]
    pub x: f64,
    /// y (m).
    #[prost(double, tag = "3")]
    pub y: f64,
    /// z (m).
    #[prost(double, tag = "4")]
    pub z: f64,
    /// Axis-angle x (rad).
    #[prost(double, tag = "5")]
    pub ax: f64,
    /// Axis-angle y (rad).
    #[prost(double, tag = "6")]
    pub ay: f64,
    /// Axis-angle z (rad).
    #[prost(double, tag = "7")]
    pub az: f64,
}

/// `FrankaOSCControllerConfig`.
#[derive(Clone, PartialEq, Message)]
pub struct FrankaOscControllerConfig {
    /// Added to the arm's mass matrix diagonal (7 joints, kg·m²).
    #[prost(double, repeated, tag = "1")]
    pub residual_mass_vec: Vec<f64>,
}

/// `FrankaOSCPoseControllerMessage`: a pose goal with its stiffness.
#[derive(Clone, PartialEq, Message)]
pub struct FrankaOscPoseControllerMessage {
    /// The target.
    #[prost(message, optional, tag = "1")]
    pub goal: Option<Goal>,
    /// Translational stiffness (3, N/m).
    #[prost(double, repeated, tag = "2")]
    pub translational_stiffness: Vec<f64>,
    /// Rotational stiffness (3, N·m/rad).
    #[prost(double, repeated, tag = "3")]
    pub rotational_stiffness: Vec<f64>,
    /// Stop the controller.
    #[prost(bool, tag = "4")]
    pub termination: bool,
    /// Controller config.
    #[prost(message, optional, tag = "5")]
    pub config: Option<FrankaOscControllerConfig>,
}

impl FrankaOscPoseControllerMessage {
    /// Its message name (the `Any` type URL's last part).
    pub const NAME: &'static str = "FrankaOSCPoseControllerMessage";
}

/// `FrankaDummyControllerMessage`: what `NO_CONTROL` carries.
#[derive(Clone, PartialEq, Message)]
pub struct FrankaDummyControllerMessage {
    /// Unused goal.
    #[prost(message, optional, tag = "1")]
    pub goal: Option<Goal>,
    /// Stop the controller.
    #[prost(bool, tag = "2")]
    pub termination: bool,
}

impl FrankaDummyControllerMessage {
    /// Its message name (the `Any` type URL's last part).
    pub const NAME: &'static str = "FrankaDummyControllerMessage";
}

/// `FrankaControlMessage`: the one message the workstation publishes.
#[derive(Clone, PartialEq, Message)]
pub struct FrankaControlMessage {
    /// Ask the interface to terminate.
    #[prost(bool, tag = "1")]
    pub termination: bool,
    /// Which controller `control_msg` is for.
    #[prost(enumeration = "ControllerType", tag = "2")]
    pub controller_type: i32,
    /// How the interface interpolates towards the goal.
    #[prost(enumeration = "TrajInterpolatorType", tag = "3")]
    pub traj_interpolator_type: i32,
    /// The interpolation's duration as a fraction of the policy period.
    #[prost(double, tag = "4")]
    pub traj_interpolator_time_fraction: f64,
    /// The controller's message.
    #[prost(message, optional, tag = "5")]
    pub control_msg: Option<Any>,
    /// The interface stops the controller when no newer message arrives within this (s).
    #[prost(double, tag = "6")]
    pub timeout: f64,
}

/// `FrankaRobotStateMessage.Errors`: libfranka's error flags (its names), by field number.
#[allow(missing_docs)]
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Errors {
    #[prost(bool, tag = "1")]
    pub joint_position_limits_violation: bool,
    #[prost(bool, tag = "2")]
    pub cartesian_position_limits_violation: bool,
    #[prost(bool, tag = "3")]
    pub self_collision_avoidance_violation: bool,
    #[prost(bool, tag = "4")]
    pub joint_velocity_violation: bool,
    #[prost(bool, tag = "5")]
    pub cartesian_velocity_violation: bool,
    #[prost(bool, tag = "6")]
    pub force_control_safety_violation: bool,
    #[prost(bool, tag = "7")]
    pub joint_reflex: bool,
    #[prost(bool, tag = "8")]
    pub cartesian_reflex: bool,
    #[prost(bool, tag = "9")]
    pub max_goal_pose_deviation_violation: bool,
    #[prost(bool, tag = "10")]
    pub max_path_pose_deviation_violation: bool,
    #[prost(bool, tag = "11")]
    pub cartesian_velocity_profile_safety_violation: bool,
    #[prost(bool, tag = "12")]
    pub joint_position_motion_generator_start_pose_invalid: bool,
    #[prost(bool, tag = "13")]
    pub joint_motion_generator_position_limits_violation: bool,
    #[prost(bool, tag = "14")]
    pub joint_motion_generator_velocity_limits_violation: bool,
    #[prost(bool, tag = "15")]
    pub joint_motion_generator_velocity_discontinuity: bool,
    #[prost(bool, tag = "16")]
    pub joint_motion_generator_acceleration_discontinuity: bool,
    #[prost(bool, tag = "17")]
    pub cartesian_position_motion_generator_start_pose_invalid: bool,
    #[prost(bool, tag = "18")]
    pub cartesian_motion_generator_elbow_limit_violation: bool,
    #[prost(bool, tag = "19")]
    pub cartesian_motion_generator_velocity_limits_violation: bool,
    #[prost(bool, tag = "20")]
    pub cartesian_motion_generator_velocity_discontinuity: bool,
    #[prost(bool, tag = "21")]
    pub cartesian_motion_generator_acceleration_discontinuity: bool,
    #[prost(bool, tag = "22")]
    pub cartesian_motion_generator_elbow_sign_inconsistent: bool,
    #[prost(bool, tag = "23")]
    pub cartesian_motion_generator_start_elbow_invalid: bool,
    #[prost(bool, tag = "24")]
    pub cartesian_motion_generator_joint_position_limits_violation: bool,
    #[prost(bool, tag = "25")]
    pub cartesian_motion_generator_joint_velocity_limits_violation: bool,
    #[prost(bool, tag = "26")]
    pub cartesian_motion_generator_joint_velocity_discontinuity: bool,
    #[prost(bool, tag = "27")]
    pub cartesian_motion_generator_joint_acceleration_discontinuity: bool,
    #[prost(bool, tag = "28")]
    pub cartesian_position_motion_generator_invalid_frame: bool,
    #[prost(bool, tag = "29")]
    pub force_controller_desired_force_tolerance_violation: bool,
    #[prost(bool, tag = "30")]
    pub controller_torque_discontinuity: bool,
    #[prost(bool, tag = "31")]
    pub start_elbow_sign_inconsistent: bool,
    #[prost(bool, tag = "32")]
    pub communication_constraints_violation: bool,
    #[prost(bool, tag = "33")]
    pub power_limit_violation: bool,
    #[prost(bool, tag = "34")]
    pub joint_p2p_insufficient_torque_for_planning: bool,
    #[prost(bool, tag = "35")]
    pub tau_j_range_violation: bool,
    #[prost(bool, tag = "36")]
    pub instability_detected: bool,
    #[prost(bool, tag = "37")]
    pub joint_move_in_wrong_direction: bool,
}

impl Errors {
    /// The names of the flags that are set, in field order (libfranka's names).
    pub fn names(&self) -> Vec<&'static str> {
        let flags = [
            (
                self.joint_position_limits_violation,
                "joint_position_limits_violation",
            ),
            (
                self.cartesian_position_limits_violation,
                "cartesian_position_limits_violation",
            ),
            (
                self.self_collision_avoidance_violation,
                "self_collision_avoidance_violation",
            ),
            (self.joint_velocity_violation, "joint_velocity_violation"),
            (
                self.cartesian_velocity_violation,
                "cartesian_velocity_violation",
            ),
            (
                self.force_control_safety_violation,
                "force_control_safety_violation",
            ),
            (self.joint_reflex, "joint_reflex"),
            (self.cartesian_reflex, "cartesian_reflex"),
            (
                self.max_goal_pose_deviation_violation,
                "max_goal_pose_deviation_violation",
            ),
            (
                self.max_path_pose_deviation_violation,
                "max_path_pose_deviation_violation",
            ),
            (
                self.cartesian_velocity_profile_safety_violation,
                "cartesian_velocity_profile_safety_violation",
            ),
            (
                self.joint_position_motion_generator_start_pose_invalid,
                "joint_position_motion_generator_start_pose_invalid",
            ),
            (
                self.joint_motion_generator_position_limits_violation,
                "joint_motion_generator_position_limits_violation",
            ),
            (
                self.joint_motion_generator_velocity_limits_violation,
                "joint_motion_generator_velocity_limits_violation",
            ),
            (
                self.joint_motion_generator_velocity_discontinuity,
                "joint_motion_generator_velocity_discontinuity",
            ),
            (
                self.joint_motion_generator_acceleration_discontinuity,
                "joint_motion_generator_acceleration_discontinuity",
            ),
            (
                self.cartesian_position_motion_generator_start_pose_invalid,
                "cartesian_position_motion_generator_start_pose_invalid",
            ),
            (
                self.cartesian_motion_generator_elbow_limit_violation,
                "cartesian_motion_generator_elbow_limit_violation",
            ),
            (
                self.cartesian_motion_generator_velocity_limits_violation,
                "cartesian_motion_generator_velocity_limits_violation",
            ),
            (
                self.cartesian_motion_generator_velocity_discontinuity,
                "cartesian_motion_generator_velocity_discontinuity",
            ),
            (
                self.cartesian_motion_generator_acceleration_discontinuity,
                "cartesian_motion_generator_acceleration_discontinuity",
            ),
            (
                self.cartesian_motion_generator_elbow_sign_inconsistent,
                "cartesian_motion_generator_elbow_sign_inconsistent",
            ),
            (
                self.cartesian_motion_generator_start_elbow_invalid,
                "cartesian_motion_generator_start_elbow_invalid",
            ),
            (
                self.cartesian_motion_generator_joint_position_limits_violation,
                "cartesian_motion_generator_joint_position_limits_violation",
            ),
            (
                self.cartesian_motion_generator_joint_velocity_limits_violation,
                "cartesian_motion_generator_joint_velocity_limits_violation",
            ),
            (
                self.cartesian_motion_generator_joint_velocity_discontinuity,
                "cartesian_motion_generator_joint_velocity_discontinuity",
            ),
            (
                self.cartesian_motion_generator_joint_acceleration_discontinuity,
                "cartesian_motion_generator_joint_acceleration_discontinuity",
            ),
            (
                self.cartesian_position_motion_generator_invalid_frame,
                "cartesian_position_motion_generator_invalid_frame",
            ),
            (
                self.force_controller_desired_force_tolerance_violation,
                "force_controller_desired_force_tolerance_violation",
            ),
            (
                self.controller_torque_discontinuity,
                "controller_torque_discontinuity",
            ),
            (
                self.start_elbow_sign_inconsistent,
                "start_elbow_sign_inconsistent",
            ),
            (
                self.communication_constraints_violation,
                "communication_constraints_violation",
            ),
            (self.power_limit_violation, "power_limit_violation"),
            (
                self.joint_p2p_insufficient_torque_for_planning,
                "joint_p2p_insufficient_torque_for_planning",
            ),
            (self.tau_j_range_violation, "tau_j_range_violation"),
            (self.instability_detected, "instability_detected"),
            (
                self.joint_move_in_wrong_direction,
                "joint_move_in_wrong_direction",
            ),
        ];
        flags
            .into_iter()
            .filter_map(|(set, name)| set.then_some(name))
            .collect()
    }
}

/// `FrankaRobotStateMessage.RobotMode`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum RobotMode {
    /// Other.
    Other = 0,
    /// Idle.
    Idle = 1,
    /// Moving under a controller.
    Move = 2,
    /// Hand guiding.
    Guiding = 3,
    /// A reflex stopped the arm.
    Reflex = 4,
    /// The user-stop button is pressed.
    UserStopped = 5,
    /// Recovering from an error.
    AutomaticErrorRecovery = 6,
}

/// `FrankaRobotStateMessage.Duration`.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Duration {
    /// Seconds.
    #[prost(double, tag = "1")]
    pub to_sec: f64,
    /// Milliseconds.
    #[prost(uint64, tag = "2")]
    pub to_m_sec: u64,
}

/// `FrankaRobotStateMessage` (the fields this plugin reads).
#[derive(Clone, PartialEq, Message)]
pub struct FrankaRobotStateMessage {
    /// End-effector pose in the base frame, 4×4 column-major (libfranka's convention).
    #[prost(double, repeated, tag = "1")]
    pub o_t_ee: Vec<f64>,
    /// Joint positions (7, rad).
    #[prost(double, repeated, tag = "24")]
    pub q: Vec<f64>,
    /// Joint velocities (7, rad/s).
    #[prost(double, repeated, tag = "26")]
    pub dq: Vec<f64>,
    /// Estimated external wrench on the stiffness frame, base frame (6, N and N·m).
    #[prost(double, repeated, tag = "34")]
    pub o_f_ext_hat_k: Vec<f64>,
    /// The same wrench in the stiffness frame (6).
    #[prost(double, repeated, tag = "35")]
    pub k_f_ext_hat_k: Vec<f64>,
    /// The errors now.
    #[prost(message, optional, tag = "42")]
    pub current_errors: Option<Errors>,
    /// The errors that stopped the last motion.
    #[prost(message, optional, tag = "43")]
    pub last_motion_errors: Option<Errors>,
    /// Fraction of the last 100 control commands that reached the arm in time.
    #[prost(double, tag = "44")]
    pub control_command_success_rate: f64,
    /// The arm's mode.
    #[prost(enumeration = "RobotMode", tag = "45")]
    pub robot_mode: i32,
    /// The state's time.
    #[prost(message, optional, tag = "46")]
    pub time: Option<Duration>,
    /// A counter per published state.
    #[prost(uint64, tag = "48")]
    pub frame: u64,
}
