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

/// Declares [`Errors`] from (field number, libfranka name) pairs, with its [`Errors::names`].
macro_rules! errors {
    ($($tag:literal $name:ident),* $(,)?) => {
        /// `FrankaRobotStateMessage.Errors`: libfranka's error flags (its names), by field
        /// number.
        #[allow(missing_docs)]
        #[derive(Clone, Copy, PartialEq, Message)]
        pub struct Errors {
            $(
                #[prost(bool, tag = $tag)]
                pub $name: bool,
            )*
        }

        impl Errors {
            /// The names of the flags that are set, in field order (libfranka's names).
            pub fn names(&self) -> Vec<&'static str> {
                let mut set = Vec::new();
                $(
                    if self.$name {
                        set.push(stringify!($name));
                    }
                )*
                set
            }
        }
    };
}

errors! {
    "1" joint_position_limits_violation,
    "2" cartesian_position_limits_violation,
    "3" self_collision_avoidance_violation,
    "4" joint_velocity_violation,
    "5" cartesian_velocity_violation,
    "6" force_control_safety_violation,
    "7" joint_reflex,
    "8" cartesian_reflex,
    "9" max_goal_pose_deviation_violation,
    "10" max_path_pose_deviation_violation,
    "11" cartesian_velocity_profile_safety_violation,
    "12" joint_position_motion_generator_start_pose_invalid,
    "13" joint_motion_generator_position_limits_violation,
    "14" joint_motion_generator_velocity_limits_violation,
    "15" joint_motion_generator_velocity_discontinuity,
    "16" joint_motion_generator_acceleration_discontinuity,
    "17" cartesian_position_motion_generator_start_pose_invalid,
    "18" cartesian_motion_generator_elbow_limit_violation,
    "19" cartesian_motion_generator_velocity_limits_violation,
    "20" cartesian_motion_generator_velocity_discontinuity,
    "21" cartesian_motion_generator_acceleration_discontinuity,
    "22" cartesian_motion_generator_elbow_sign_inconsistent,
    "23" cartesian_motion_generator_start_elbow_invalid,
    "24" cartesian_motion_generator_joint_position_limits_violation,
    "25" cartesian_motion_generator_joint_velocity_limits_violation,
    "26" cartesian_motion_generator_joint_velocity_discontinuity,
    "27" cartesian_motion_generator_joint_acceleration_discontinuity,
    "28" cartesian_position_motion_generator_invalid_frame,
    "29" force_controller_desired_force_tolerance_violation,
    "30" controller_torque_discontinuity,
    "31" start_elbow_sign_inconsistent,
    "32" communication_constraints_violation,
    "33" power_limit_violation,
    "34" joint_p2p_insufficient_torque_for_planning,
    "35" tau_j_range_violation,
    "36" instability_detected,
    "37" joint_move_in_wrong_direction,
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
