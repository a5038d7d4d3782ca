//! `deoxys`: a Franka Panda through a deoxys franka-interface, over ZeroMQ and protobuf.
//!
//! The plugin plays deoxys's workstation side ([`proto`] for the messages, [`zmq`] for the
//! sockets): it binds a PUB socket on the interface's `sub_port` and sends
//! `FrankaControlMessage`s; it connects a SUB socket to `tcp://interface_address:pub_port` and
//! reads `FrankaRobotStateMessage`s. At creation it waits up to `connect_timeout_s` for a
//! first state (so `seebelow check` fails on an unreachable interface, naming
//! `interface_address`), then sends the controller-switch handshake (`handshake_messages`
//! `NO_CONTROL` messages `handshake_interval_s` apart).
//!
//! Commands become OSC pose goals (absolute, base frame, axis-angle), sent at `goal_rate_hz`
//! with the latest command: an impedance command's stiffness goes with its goal, its
//! feed-forward force folded into the goal (the OSC message carries no force), and, with
//! `apparent_mass_kg`, its damping matched by a softer stiffness with the same force at the
//! current pose (the interface damps critically); pose and hold commands use
//! `stiffness_n_per_m`. Wrench commands are refused (deoxys's OSC takes none): a strategy must
//! use `command_mode = "impedance"`, which `seebelow check` enforces.
//!
//! No call blocks: states are drained from the socket at every step, the newest kept; a state
//! older than `state_timeout_s`, a robot error flag, or the arm in `Reflex`, `UserStopped` or
//! `Guiding` mode is an error of `step` naming libfranka's errors, after which the runtime
//! commands a retract (the next goal is sent at once). The tip's twist is the finite
//! difference of the last two states.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod proto;
pub mod zmq;

use std::time::{Duration, Instant};

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use prost::Message;
use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

use proto::{
    Any, ControllerType, FrankaControlMessage, FrankaDummyControllerMessage,
    FrankaOscControllerConfig, FrankaOscPoseControllerMessage, FrankaRobotStateMessage, Goal,
    RobotMode, TrajInterpolatorType,
};

/// How the interface interpolates from one goal to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", rename_all = "kebab-case")]
pub enum Interpolator {
    /// Each goal is applied at once.
    None,
    /// Linear in position.
    LinearPosition,
    /// Linear in position, spherical-linear in orientation (deoxys's default for OSC).
    LinearPose,
    /// Minimum jerk.
    MinJerkPose,
}

impl Interpolator {
    fn wire(self) -> TrajInterpolatorType {
        match self {
            Interpolator::None => TrajInterpolatorType::NoOp,
            Interpolator::LinearPosition => TrajInterpolatorType::LinearPosition,
            Interpolator::LinearPose => TrajInterpolatorType::LinearPose,
            Interpolator::MinJerkPose => TrajInterpolatorType::MinJerkPose,
        }
    }
}

/// Config of [`Deoxys`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct DeoxysConfig {
    /// The franka-interface computer's address (deoxys YAML: `NUC.IP`).
    pub interface_address: String,
    /// The interface's state port (`NUC.PUB_PORT`): the plugin's SUB connects to it.
    pub pub_port: u16,
    /// The interface's command port (`NUC.SUB_PORT`): the plugin's PUB binds it.
    pub sub_port: u16,
    /// The local address the PUB binds on (`*`: every interface).
    pub bind_address: String,
    /// Goals per second (Hz); the interface's `CONTROL.POLICY_RATE` should match it, since
    /// its interpolator spans `interpolator_time_fraction / POLICY_RATE` seconds.
    pub goal_rate_hz: f64,
    /// The interface's state rate (`CONTROL.STATE_PUBLISHER_RATE`, Hz).
    pub state_rate_hz: f64,
    /// A state older than this stops the run (s).
    pub state_timeout_s: f64,
    /// Longest wait for the first state at start (s).
    pub connect_timeout_s: f64,
    /// The `timeout` of each goal: the interface stops the controller when no newer goal
    /// arrives within it (s).
    pub control_timeout_s: f64,
    /// `NO_CONTROL` messages sent before the first OSC goal.
    pub handshake_messages: u32,
    /// Spacing of the handshake's messages (s).
    pub handshake_interval_s: f64,
    /// Goal interpolation on the interface.
    pub interpolator: Interpolator,
    /// The interpolation's length as a fraction of the goal period.
    pub interpolator_time_fraction: f64,
    /// Translational stiffness of pose and hold goals (N/m, base axes).
    pub stiffness_n_per_m: [f64; 3],
    /// Rotational stiffness of every goal (N·m/rad) unless an impedance command sets it.
    pub rotational_stiffness_nm_per_rad: [f64; 3],
    /// Largest translational stiffness a command may ask for (N/m); more is an error. The
    /// contact-safe contour law pairs 10⁵ N/m with a pose-error bound of 50 µm (≤ 5 N), and the
    /// safety stage bounds |K·e + f_ff| by the admissible force whatever K is.
    pub max_stiffness_n_per_m: f64,
    /// Largest rotational stiffness (N·m/rad).
    pub max_rotational_stiffness_nm_per_rad: f64,
    /// Added to the arm's mass matrix diagonal (7, deoxys's `residual_mass_vec`).
    pub residual_mass_vec: Vec<f64>,
    /// The arm's apparent Cartesian mass at the tool (kg), for matching a commanded damping
    /// with the interface's critical damping (see `impedance_goal`); 0 sends the commanded
    /// stiffness as is. A calibration value: a step response of the arm gives it.
    pub apparent_mass_kg: f64,
    /// The libzmq shared library to open.
    pub libzmq: String,
}

impl Default for DeoxysConfig {
    fn default() -> Self {
        Self {
            interface_address: "127.0.0.1".into(),
            pub_port: 5556,
            sub_port: 5555,
            bind_address: "*".into(),
            goal_rate_hz: 80.0,
            state_rate_hz: 100.0,
            state_timeout_s: 0.1,
            connect_timeout_s: 2.0,
            control_timeout_s: 0.2,
            handshake_messages: 20,
            handshake_interval_s: 0.05,
            interpolator: Interpolator::LinearPose,
            interpolator_time_fraction: 0.3,
            stiffness_n_per_m: [150.0; 3],
            rotational_stiffness_nm_per_rad: [250.0; 3],
            max_stiffness_n_per_m: 100_000.0,
            max_rotational_stiffness_nm_per_rad: 300.0,
            residual_mass_vec: vec![0.0, 0.0, 0.0, 0.0, 0.1, 0.5, 0.5],
            apparent_mass_kg: 0.0,
            libzmq: "libzmq.so.5".into(),
        }
    }
}

fn validate(c: &DeoxysConfig) -> PluginResult<()> {
    let range = |key: &str, v: f64, lo: f64, hi: f64| match v.is_finite() && v >= lo && v <= hi {
        true => Ok(()),
        false => Err(PluginError::config(
            key,
            format!("must be finite and in [{lo}, {hi}], got {v}"),
        )),
    };
    range("goal_rate_hz", c.goal_rate_hz, 1.0, 1000.0)?;
    range("state_rate_hz", c.state_rate_hz, 1.0, 1000.0)?;
    range("state_timeout_s", c.state_timeout_s, 0.001, 5.0)?;
    range("connect_timeout_s", c.connect_timeout_s, 0.01, 60.0)?;
    range("control_timeout_s", c.control_timeout_s, 0.001, 5.0)?;
    range("handshake_interval_s", c.handshake_interval_s, 0.0, 1.0)?;
    range(
        "interpolator_time_fraction",
        c.interpolator_time_fraction,
        0.0,
        1.0,
    )?;
    range("max_stiffness_n_per_m", c.max_stiffness_n_per_m, 0.0, 1e5)?;
    range("apparent_mass_kg", c.apparent_mass_kg, 0.0, 100.0)?;
    range(
        "max_rotational_stiffness_nm_per_rad",
        c.max_rotational_stiffness_nm_per_rad,
        0.0,
        1e4,
    )?;
    for (key, v, hi) in [
        (
            "stiffness_n_per_m",
            c.stiffness_n_per_m,
            c.max_stiffness_n_per_m,
        ),
        (
            "rotational_stiffness_nm_per_rad",
            c.rotational_stiffness_nm_per_rad,
            c.max_rotational_stiffness_nm_per_rad,
        ),
    ] {
        for x in v {
            range(key, x, 0.0, hi)?;
        }
    }
    if c.control_timeout_s * c.goal_rate_hz < 2.0 {
        return Err(PluginError::config(
            "control_timeout_s",
            format!(
                "must span at least two goal periods (1/goal_rate_hz = {:.4} s), or the interface stops between goals",
                1.0 / c.goal_rate_hz
            ),
        ));
    }
    if c.residual_mass_vec.len() != 7 || c.residual_mass_vec.iter().any(|m| !m.is_finite()) {
        return Err(PluginError::config(
            "residual_mass_vec",
            "must hold 7 finite numbers (one per joint)",
        ));
    }
    Ok(())
}

/// An OSC goal: the pose and its stiffness.
#[derive(Clone, Copy, Debug, PartialEq)]
struct OscGoal {
    position: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
    stiffness: [f64; 3],
    rotational_stiffness: [f64; 3],
}

impl OscGoal {
    /// Finite position and orientation (the quaternion itself: a NaN one has no axis, and its
    /// axis-angle would read as the identity), finite non-negative stiffnesses.
    fn is_sendable(&self) -> bool {
        Quat::from(self.orientation).is_unit()
            && self.position.iter().all(|v| v.is_finite())
            && self
                .stiffness
                .iter()
                .chain(&self.rotational_stiffness)
                .all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// A decoded robot state, and when it arrived.
#[derive(Clone, Copy, Debug)]
struct Received {
    state: RobotState,
    frame: u64,
    at: Instant,
}

/// The Franka through deoxys: two sockets and the latest state.
pub struct Deoxys {
    cfg: DeoxysConfig,
    publisher: zmq::Socket,
    subscriber: zmq::Socket,
    _context: zmq::Context,
    endpoint: String,
    buf: Vec<u8>,
    latest: Option<Received>,
    previous: Option<Received>,
    goal: Option<OscGoal>,
    last_sent: Option<Instant>,
    /// The hold pose of the current run of hold commands.
    hold: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    /// A step has failed: the next command goes out at once (the runtime's retract).
    failed: bool,
    /// Goals sent since the start.
    pub goals_sent: u64,
}

fn wire(what: &str) -> impl Fn(zmq::Error) -> PluginError + '_ {
    move |e| PluginError::new(format!("deoxys: {what}: {e}"))
}

/// The pose of a column-major 4×4 transform, or why it is not one.
pub fn pose_from_column_major(m: &[f64]) -> Result<(Vector3<f64>, UnitQuaternion<f64>), String> {
    if m.len() != 16 || m.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "O_T_EE must hold 16 finite numbers, got {}",
            m.len()
        ));
    }
    let r = Matrix3::new(m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]);
    let det = r.determinant();
    if (det - 1.0).abs() > 1e-3 || (r.transpose() * r - Matrix3::identity()).norm() > 1e-3 {
        return Err(format!(
            "O_T_EE's rotation is not orthonormal (det {det:.6})"
        ));
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok((Vector3::new(m[12], m[13], m[14]), q))
}

/// Decodes one state message into a robot state, or the robot's errors.
pub fn decode_state(bytes: &[u8]) -> Result<(RobotState, u64), String> {
    let msg = FrankaRobotStateMessage::decode(bytes)
        .map_err(|e| format!("cannot decode FrankaRobotStateMessage: {e}"))?;
    let mut errors = msg.current_errors.map(|e| e.names()).unwrap_or_default();
    let mode = RobotMode::try_from(msg.robot_mode).unwrap_or(RobotMode::Other);
    if matches!(
        mode,
        RobotMode::Reflex | RobotMode::UserStopped | RobotMode::Guiding
    ) || !errors.is_empty()
    {
        if errors.is_empty() {
            errors = msg
                .last_motion_errors
                .map(|e| e.names())
                .unwrap_or_default();
        }
        let names = match errors.is_empty() {
            true => "no error flags".to_string(),
            false => errors.join(", "),
        };
        return Err(format!("the arm reports robot_mode {mode:?}: {names}"));
    }
    let (position, orientation) = pose_from_column_major(&msg.o_t_ee)?;
    let w = &msg.o_f_ext_hat_k;
    if w.len() != 6 || w.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "O_F_ext_hat_K must hold 6 finite numbers, got {}",
            w.len()
        ));
    }
    let state = RobotState {
        t: msg.time.map_or(0.0, |d| d.to_sec),
        pose: Pose {
            position: position.into(),
            orientation: orientation.into(),
        },
        twist: Twist::default(),
        wrench_ext: Wrench {
            force: Vec3::new(w[0], w[1], w[2]),
            torque: Vec3::new(w[3], w[4], w[5]),
        },
        fault: fault::NONE,
    };
    Ok((state, msg.frame))
}

impl Deoxys {
    fn control_message(&self, controller: ControllerType, msg: Any) -> FrankaControlMessage {
        FrankaControlMessage {
            termination: false,
            controller_type: controller as i32,
            traj_interpolator_type: self.cfg.interpolator.wire() as i32,
            traj_interpolator_time_fraction: self.cfg.interpolator_time_fraction,
            control_msg: Some(msg),
            timeout: self.cfg.control_timeout_s,
        }
    }

    /// The handshake before the first OSC goal.
    fn handshake(&mut self) -> PluginResult<()> {
        let dummy = FrankaDummyControllerMessage {
            goal: Some(Goal::default()),
            termination: false,
        };
        let mut msg = self.control_message(
            ControllerType::NoControl,
            Any::pack(FrankaDummyControllerMessage::NAME, &dummy),
        );
        msg.traj_interpolator_type = TrajInterpolatorType::NoOp as i32;
        msg.timeout = 0.2;
        let bytes = msg.encode_to_vec();
        for i in 0..self.cfg.handshake_messages {
            if i > 0 {
                std::thread::sleep(Duration::from_secs_f64(self.cfg.handshake_interval_s));
            }
            self.publisher.send(&bytes).map_err(wire("handshake"))?;
        }
        Ok(())
    }

    /// Sends `goal` as an OSC pose message.
    fn send_goal(&mut self, goal: &OscGoal) -> PluginResult<()> {
        let aa = goal.orientation.scaled_axis();
        // The last line of defence on the wire: never send a goal the arm cannot follow.
        if !goal.is_sendable() {
            return Err(PluginError::new(format!(
                "deoxys: refusing to send a goal that is not finite: position {:?}, axis-angle {:?}, stiffness {:?}, rotational {:?}",
                goal.position.as_slice(),
                aa.as_slice(),
                goal.stiffness,
                goal.rotational_stiffness
            )));
        }
        let osc = FrankaOscPoseControllerMessage {
            goal: Some(Goal {
                is_delta: false,
                x: goal.position.x,
                y: goal.position.y,
                z: goal.position.z,
                ax: aa.x,
                ay: aa.y,
                az: aa.z,
            }),
            translational_stiffness: goal.stiffness.to_vec(),
            rotational_stiffness: goal.rotational_stiffness.to_vec(),
            termination: false,
            config: Some(FrankaOscControllerConfig {
                residual_mass_vec: self.cfg.residual_mass_vec.clone(),
            }),
        };
        let msg = self.control_message(
            ControllerType::OscPose,
            Any::pack(FrankaOscPoseControllerMessage::NAME, &osc),
        );
        self.publisher
            .send(&msg.encode_to_vec())
            .map_err(wire("sending a goal"))?;
        self.last_sent = Some(Instant::now());
        self.goals_sent += 1;
        Ok(())
    }

    /// Sends the current goal when a goal period has passed (or at once after a failure).
    fn send_if_due(&mut self) -> PluginResult<()> {
        let period = Duration::from_secs_f64(1.0 / self.cfg.goal_rate_hz);
        let due = self.failed || self.last_sent.is_none_or(|t| t.elapsed() >= period);
        match self.goal {
            Some(goal) if due => self.send_goal(&goal),
            _ => Ok(()),
        }
    }

    /// Reads every queued state, keeping the newest; errors when the arm reports one or the
    /// newest is older than `state_timeout_s`.
    fn receive(&mut self) -> PluginResult<RobotState> {
        let result = self.drain();
        if result.is_err() {
            self.failed = true;
        }
        result
    }

    fn drain(&mut self) -> PluginResult<RobotState> {
        while let Some(bytes) = self
            .subscriber
            .recv(&mut self.buf)
            .map_err(wire("receiving a state"))?
        {
            let (state, frame) = decode_state(bytes)
                .map_err(|e| PluginError::new(format!("deoxys at {}: {e}", self.endpoint)))?;
            if self.latest.is_some_and(|l| l.frame == frame) {
                continue;
            }
            self.previous = self.latest;
            self.latest = Some(Received {
                state,
                frame,
                at: Instant::now(),
            });
        }
        let Some(latest) = self.latest else {
            return Err(PluginError::new(format!(
                "deoxys: no state from {} yet",
                self.endpoint
            )));
        };
        let age = latest.at.elapsed().as_secs_f64();
        if age > self.cfg.state_timeout_s {
            return Err(PluginError::new(format!(
                "deoxys: no robot state from {} for {age:.3} s (state_timeout_s = {} s): the franka-interface stopped or the link is down",
                self.endpoint, self.cfg.state_timeout_s
            )));
        }
        let mut state = latest.state;
        state.twist = self.twist();
        Ok(state)
    }

    /// The finite difference of the last two states.
    fn twist(&self) -> Twist {
        let (Some(a), Some(b)) = (self.previous, self.latest) else {
            return Twist::default();
        };
        let dt_msg = b.state.t - a.state.t;
        let dt = if dt_msg > 0.0 {
            dt_msg
        } else {
            (b.at - a.at).as_secs_f64()
        };
        if dt <= 0.0 {
            return Twist::default();
        }
        let dp = (b.state.pose.position.na() - a.state.pose.position.na()) / dt;
        let dq = b.state.pose.orientation.na() * a.state.pose.orientation.na().inverse();
        Twist {
            linear: dp.into(),
            angular: (dq.scaled_axis() / dt).into(),
        }
    }

    /// The goal of `command`, given the current pose.
    fn goal_of(&mut self, command: &RobotCommand) -> PluginResult<OscGoal> {
        let c = &self.cfg;
        let rot = c.rotational_stiffness_nm_per_rad;
        if command.mode != CommandMode::Hold {
            self.hold = None;
        }
        let target = (
            command.target.position.na(),
            command.target.orientation.na(),
        );
        match command.mode {
            CommandMode::Hold => {
                let current = self
                    .latest
                    .map(|l| (l.state.pose.position.na(), l.state.pose.orientation.na()));
                let (position, orientation) = match (self.hold, current) {
                    (Some(h), _) | (None, Some(h)) => h,
                    (None, None) => return Err(PluginError::new("deoxys: hold before any state")),
                };
                self.hold = Some((position, orientation));
                Ok(OscGoal {
                    position,
                    orientation,
                    stiffness: c.stiffness_n_per_m,
                    rotational_stiffness: rot,
                })
            }
            CommandMode::Pose => Ok(OscGoal {
                position: target.0,
                orientation: target.1,
                stiffness: c.stiffness_n_per_m,
                rotational_stiffness: rot,
            }),
            CommandMode::Impedance => self.impedance_goal(command, target),
            CommandMode::Wrench => Err(PluginError::new(
                "deoxys: the OSC controller takes no wrench commands; use the strategy's `command_mode = \"impedance\"`",
            )),
        }
    }

    /// An impedance command as a goal. The OSC message carries stiffness but no damping and
    /// no force: the interface damps critically for its stiffness (`D = 2√(K·m)`). So, per
    /// axis, with `apparent_mass_kg` = m > 0 and a commanded damping D, the goal's stiffness is
    /// `K' = min(K, D²/4m)` (whose critical damping is at most D), and the goal is placed where
    /// `K'` pulls with the command's force at the current pose, `K·(x_eq − p) + f_ff`. With
    /// m = 0 (or a damping ratio instead of a damping) K is sent as given and the feed-forward
    /// is folded into the goal as `x_eq + f_ff/K`. An axis without stiffness gets no force.
    fn impedance_goal(
        &self,
        command: &RobotCommand,
        (position, orientation): (Vector3<f64>, UnitQuaternion<f64>),
    ) -> PluginResult<OscGoal> {
        let imp = &command.impedance;
        let (k, kr) = (imp.stiffness_n_per_m, imp.rotational_stiffness_nm_per_rad);
        let (kmax, krmax) = (
            self.cfg.max_stiffness_n_per_m,
            self.cfg.max_rotational_stiffness_nm_per_rad,
        );
        if !imp.is_valid() || k.x.max(k.y).max(k.z) > kmax || kr.x.max(kr.y).max(kr.z) > krmax {
            return Err(PluginError::new(format!(
                "deoxys: impedance stiffness {k:?} N/m, {kr:?} N·m/rad is not within [0, {kmax}] N/m and [0, {krmax}] N·m/rad (max_stiffness_n_per_m, max_rotational_stiffness_nm_per_rad)"
            )));
        }
        let m = self.cfg.apparent_mass_kg;
        let here = self.latest.map(|l| l.state.pose.position.na());
        let (k, d, f) = (
            k.na(),
            imp.damping_n_s_per_m.na(),
            command.wrench.force.na(),
        );
        let matched = m > 0.0 && imp.damping_ratio == 0.0 && here.is_some();
        let p = here.unwrap_or(position);
        let mut goal = position;
        let mut stiffness = [0.0; 3];
        for i in 0..3 {
            let ki = if matched {
                k[i].min(d[i] * d[i] / (4.0 * m))
            } else {
                k[i]
            };
            stiffness[i] = ki;
            if ki > 1e-9 {
                // K'·(goal − p) = K·(x_eq − p) + f_ff.
                goal[i] = p[i] + (k[i] * (position[i] - p[i]) + f[i]) / ki;
            }
        }
        Ok(OscGoal {
            position: goal,
            orientation,
            stiffness,
            rotational_stiffness: [kr.x, kr.y, kr.z],
        })
    }
}

impl Plugin for Deoxys {
    type Config = DeoxysConfig;
    const NAME: &'static str = "deoxys";
    const DESCRIPTION: &'static str = "Franka Panda through a deoxys franka-interface (ZeroMQ + protobuf): OSC pose goals with per-command stiffness";

    fn new(cfg: DeoxysConfig, _: &Context) -> PluginResult<Self> {
        validate(&cfg)?;
        let context =
            zmq::Context::new(&cfg.libzmq).map_err(|e| PluginError::config("libzmq", e.0))?;
        let mut publisher = context.socket(zmq::PUB).map_err(wire("PUB socket"))?;
        let mut subscriber = context.socket(zmq::SUB).map_err(wire("SUB socket"))?;
        let bind = format!("tcp://{}:{}", cfg.bind_address, cfg.sub_port);
        publisher.set_hwm(16).map_err(wire("PUB high-water mark"))?;
        publisher
            .bind(&bind)
            .map_err(|e| PluginError::config("sub_port", e.0))?;
        let endpoint = format!("tcp://{}:{}", cfg.interface_address, cfg.pub_port);
        subscriber
            .set_hwm(64)
            .map_err(wire("SUB high-water mark"))?;
        subscriber
            .connect(&endpoint)
            .map_err(|e| PluginError::config("interface_address", e.0))?;
        subscriber.subscribe_all().map_err(wire("subscribe"))?;
        let mut robot = Deoxys {
            cfg,
            publisher,
            subscriber,
            _context: context,
            endpoint,
            buf: vec![0; 1 << 16],
            latest: None,
            previous: None,
            goal: None,
            last_sent: None,
            hold: None,
            failed: false,
            goals_sent: 0,
        };
        let deadline = Instant::now() + Duration::from_secs_f64(robot.cfg.connect_timeout_s);
        while robot.latest.is_none() {
            if let Err(e) = robot.drain()
                && robot.latest.is_some()
            {
                return Err(e);
            }
            if Instant::now() > deadline {
                return Err(PluginError::config(
                    "interface_address",
                    format!(
                        "no robot state from {} within connect_timeout_s = {} s (franka-interface not running, wrong address or pub_port, or a firewall)",
                        robot.endpoint, robot.cfg.connect_timeout_s
                    ),
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        robot.handshake()?;
        Ok(robot)
    }
}

impl Robot for Deoxys {
    fn info(&self) -> RobotInfo {
        RobotInfo {
            rate_hz: self.cfg.state_rate_hz,
            modes: ModeSet::of(&[CommandMode::Hold, CommandMode::Pose, CommandMode::Impedance]),
            simulated: 0,
            blocking_step: 0,
        }
    }

    fn state(&mut self) -> PluginResult<RobotState> {
        self.receive()
    }

    fn command(&mut self, command: &RobotCommand) -> PluginResult<()> {
        let goal = self.goal_of(command)?;
        self.goal = Some(goal);
        self.send_if_due()?;
        self.failed = false;
        Ok(())
    }

    fn step(&mut self, _dt: f64) -> PluginResult<RobotState> {
        self.receive()
    }
}

seebelow_sdk::export_plugins!(robot: Deoxys);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_major_transform_decodes_to_its_pose() {
        // 90° about z, then translation (0.4, -0.1, 0.3): columns are the rotated axes.
        let m = [
            0.0, 1.0, 0.0, 0.0, // x axis → +y
            -1.0, 0.0, 0.0, 0.0, // y axis → −x
            0.0, 0.0, 1.0, 0.0, // z axis
            0.4, -0.1, 0.3, 1.0,
        ];
        let (p, q) = pose_from_column_major(&m).unwrap();
        assert_eq!(p, Vector3::new(0.4, -0.1, 0.3));
        let x = q * Vector3::x();
        assert!((x - Vector3::y()).norm() < 1e-12, "{x}");
        assert!((q.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // A row-major reading of the same numbers is the inverse rotation: it must differ.
        let mut t = m;
        t.swap(1, 4);
        let (_, qt) = pose_from_column_major(&t).unwrap();
        assert!((qt * Vector3::x() + Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn only_finite_goals_are_sendable() {
        let ok = OscGoal {
            position: Vector3::new(0.4, 0.0, 0.3),
            orientation: UnitQuaternion::identity(),
            stiffness: [1000.0; 3],
            rotational_stiffness: [30.0; 3],
        };
        assert!(ok.is_sendable());
        // What a renormalised zero quaternion becomes.
        let nan_q = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            f64::NAN,
            f64::NAN,
            f64::NAN,
            f64::NAN,
        ));
        for bad in [
            OscGoal {
                orientation: nan_q,
                ..ok
            },
            OscGoal {
                position: Vector3::new(f64::INFINITY, 0.0, 0.0),
                ..ok
            },
            OscGoal {
                stiffness: [1000.0, f64::NAN, 1000.0],
                ..ok
            },
            OscGoal {
                rotational_stiffness: [-1.0, 30.0, 30.0],
                ..ok
            },
        ] {
            assert!(!bad.is_sendable(), "{bad:?}");
        }
    }

    #[test]
    fn a_non_rotation_is_refused() {
        let mut m = [0.0; 16];
        m[0] = 2.0;
        m[5] = 1.0;
        m[10] = 1.0;
        assert!(pose_from_column_major(&m).is_err());
        assert!(pose_from_column_major(&m[..12]).is_err());
    }

    fn state_bytes(mode: RobotMode, errors: Option<proto::Errors>) -> Vec<u8> {
        let mut m = [0.0; 16];
        (m[0], m[5], m[10], m[15]) = (1.0, -1.0, -1.0, 1.0);
        (m[12], m[13], m[14]) = (0.5, 0.0, 0.2);
        FrankaRobotStateMessage {
            o_t_ee: m.to_vec(),
            o_f_ext_hat_k: vec![0.1, 0.2, -3.0, 0.0, 0.0, 0.01],
            current_errors: errors,
            robot_mode: mode as i32,
            time: Some(proto::Duration {
                to_sec: 1.5,
                to_m_sec: 1500,
            }),
            frame: 7,
            ..Default::default()
        }
        .encode_to_vec()
    }

    #[test]
    fn a_state_message_decodes_pose_wrench_time_and_frame() {
        let (s, frame) = decode_state(&state_bytes(RobotMode::Move, None)).unwrap();
        assert_eq!(frame, 7);
        assert_eq!(s.t, 1.5);
        assert_eq!(s.pose.position, Vec3::new(0.5, 0.0, 0.2));
        // Rotation diag(1, −1, −1): the tool's z axis points down.
        assert!((s.pose.z_axis().na() + Vector3::z()).norm() < 1e-12);
        assert_eq!(s.wrench_ext.force, Vec3::new(0.1, 0.2, -3.0));
        assert_eq!(s.wrench_ext.torque.z, 0.01);
    }

    #[test]
    fn reflexes_and_error_flags_are_named() {
        let e = proto::Errors {
            cartesian_reflex: true,
            force_control_safety_violation: true,
            ..Default::default()
        };
        assert_eq!(
            e.names(),
            ["force_control_safety_violation", "cartesian_reflex"]
        );
        let err = decode_state(&state_bytes(RobotMode::Reflex, Some(e))).unwrap_err();
        assert!(
            err.contains("Reflex") && err.contains("cartesian_reflex"),
            "{err}"
        );
        let err = decode_state(&state_bytes(RobotMode::UserStopped, None)).unwrap_err();
        assert!(err.contains("UserStopped"), "{err}");
        let err = decode_state(&state_bytes(RobotMode::Move, Some(e))).unwrap_err();
        assert!(err.contains("force_control_safety_violation"), "{err}");
    }

    #[test]
    fn a_bad_config_names_its_key() {
        let bad = |f: fn(&mut DeoxysConfig)| {
            let mut c = DeoxysConfig::default();
            f(&mut c);
            validate(&c).unwrap_err().key
        };
        assert_eq!(
            bad(|c| c.goal_rate_hz = f64::NAN).as_deref(),
            Some("goal_rate_hz")
        );
        assert_eq!(
            bad(|c| c.control_timeout_s = 0.01).as_deref(),
            Some("control_timeout_s")
        );
        assert_eq!(
            bad(|c| c.stiffness_n_per_m = [2e5, 0.0, 0.0]).as_deref(),
            Some("stiffness_n_per_m")
        );
        assert_eq!(
            bad(|c| c.residual_mass_vec.pop().map(drop).unwrap_or(())).as_deref(),
            Some("residual_mass_vec")
        );
        assert!(validate(&DeoxysConfig::default()).is_ok());
    }

    #[test]
    fn a_missing_libzmq_is_a_located_error() {
        let cfg = DeoxysConfig {
            libzmq: "/nonexistent/libzmq.so.5".into(),
            ..DeoxysConfig::default()
        };
        let err = Deoxys::new(cfg, &Context::new(1, 0)).err().unwrap();
        assert_eq!(err.key.as_deref(), Some("libzmq"));
        assert!(err.to_string().contains("libzmq5"), "{err}");
    }
}
