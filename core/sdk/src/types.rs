//! Plain data exchanged between the stages. The `#[repr(C)]` types cross the ABI as they are
//! (their sizes and alignments are pinned in [`crate::abi`]); the two that hold a Rust enum,
//! [`RobotCommand`] and [`StrategyStep`], cross as [`crate::abi::AbiRobotCommand`] and
//! [`crate::abi::AbiStrategyStep`], with the enum as an integer code checked on the way in.
//!
//! Units are SI everywhere: positions in metres, forces in newtons, times in seconds,
//! angles in radians, stiffness in newtons per metre. Frames: unless a name says otherwise
//! a vector is expressed in the robot's base frame (z up). The tool frame's z axis points
//! along the probe, from the flange out through the tip, so pressing into tissue whose
//! outward normal is `n` means the tool z axis is `-n`.

use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A 3-vector (m, N, m/s, rad … as the field it sits in says).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vec3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

impl Vec3 {
    /// The zero vector.
    pub const ZERO: Vec3 = Vec3::new(0.0, 0.0, 0.0);
    /// The unit z vector.
    pub const Z: Vec3 = Vec3::new(0.0, 0.0, 1.0);

    /// Builds a vector from its components.
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
    /// As a nalgebra vector.
    pub fn na(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.z)
    }
    /// As a nalgebra point.
    pub fn point(&self) -> Point3<f64> {
        Point3::new(self.x, self.y, self.z)
    }
    /// Euclidean norm.
    pub fn norm(&self) -> f64 {
        self.na().norm()
    }
}

impl From<Vector3<f64>> for Vec3 {
    fn from(v: Vector3<f64>) -> Self {
        Vec3::new(v.x, v.y, v.z)
    }
}
impl From<Point3<f64>> for Vec3 {
    fn from(p: Point3<f64>) -> Self {
        Vec3::new(p.x, p.y, p.z)
    }
}
impl From<[f64; 3]> for Vec3 {
    fn from(a: [f64; 3]) -> Self {
        Vec3::new(a[0], a[1], a[2])
    }
}

/// A unit quaternion `w + xi + yj + zk` (Hamilton convention).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    /// Scalar part.
    pub w: f64,
    /// i part.
    pub x: f64,
    /// j part.
    pub y: f64,
    /// k part.
    pub z: f64,
}

impl Default for Quat {
    fn default() -> Self {
        Quat::IDENTITY
    }
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
    /// Its norm, `√(w² + x² + y² + z²)`.
    pub fn norm(&self) -> f64 {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }
    /// True when it is a rotation: finite and of unit norm within `UNIT_TOLERANCE`.
    pub fn is_unit(&self) -> bool {
        self.is_finite() && (self.norm() - 1.0).abs() <= Self::UNIT_TOLERANCE
    }
    /// How far from 1 the norm of a quaternion that stands for a rotation may be.
    pub const UNIT_TOLERANCE: f64 = 1e-6;
    /// As a nalgebra unit quaternion (renormalised).
    pub fn na(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(self.w, self.x, self.y, self.z))
    }
    /// The rotation matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.na().to_rotation_matrix().into_inner()
    }
}

impl From<UnitQuaternion<f64>> for Quat {
    fn from(q: UnitQuaternion<f64>) -> Self {
        let q = q.into_inner();
        Quat {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        }
    }
}

/// A rigid pose: position (m) and orientation of a frame in the base frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Origin of the frame (m).
    pub position: Vec3,
    /// Orientation of the frame.
    pub orientation: Quat,
}

impl Pose {
    /// True when position and orientation are finite.
    pub fn is_finite(&self) -> bool {
        self.position.is_finite() && self.orientation.is_finite()
    }
    /// The frame's z axis in the base frame (for the tool: the probe axis).
    pub fn z_axis(&self) -> Vec3 {
        Vec3::from(self.orientation.na() * Vector3::z())
    }
}

/// Linear (m/s) and angular (rad/s) velocity.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear: Vec3,
    /// Angular velocity (rad/s).
    pub angular: Vec3,
}

/// Force (N) and torque (N·m).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force: Vec3,
    /// Torque (N·m).
    pub torque: Vec3,
}

impl Wrench {
    /// True when force and torque are finite.
    pub fn is_finite(&self) -> bool {
        self.force.is_finite() && self.torque.is_finite()
    }
}

/// The robot's state as it reports it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Time of the state (s, on the experiment clock).
    pub t: f64,
    /// Tool-tip pose (the centre of the spherical tip) in the base frame.
    pub pose: Pose,
    /// Tool-tip twist in the base frame.
    pub twist: Twist,
    /// The robot's own estimate of the external wrench on the tool, base frame (N, N·m).
    pub wrench_ext: Wrench,
    /// Non-zero when the robot has tripped a fault (force limit, workspace …); see [`fault`].
    pub fault: u32,
}

impl RobotState {
    /// True when every number in the state is finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite()
            && self.pose.is_finite()
            && self.twist.linear.is_finite()
            && self.twist.angular.is_finite()
            && self.wrench_ext.is_finite()
    }
}

/// Robot fault codes ([`RobotState::fault`]); bits may combine.
pub mod fault {
    /// No fault.
    pub const NONE: u32 = 0;
    /// The contact force passed the robot's hard limit.
    pub const FORCE_LIMIT: u32 = 1;
    /// The tool left the robot's workspace.
    pub const WORKSPACE: u32 = 2;
    /// A command was not finite.
    pub const BAD_COMMAND: u32 = 4;
}

/// How the robot should interpret a [`RobotCommand`].
#[repr(u32)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommandMode {
    /// Hold the current pose (the robot's own controller).
    #[default]
    Hold = 0,
    /// Apply `wrench` at the tool (force/impedance control computed by the strategy),
    /// while the robot's own controller keeps `target.orientation`.
    Wrench = 1,
    /// Track `target` with the robot's own Cartesian controller.
    Pose = 2,
    /// Cartesian impedance closed by the robot's own controller: it applies
    /// `K·(target − p) − D·ṗ + wrench` (`K`, `D` from [`RobotCommand::impedance`], `wrench` the
    /// feed-forward), as deoxys' OSC, libfranka and franka_ros2 do.
    Impedance = 3,
}

impl CommandMode {
    /// Every mode, in code order.
    pub const ALL: [CommandMode; 4] = [
        CommandMode::Hold,
        CommandMode::Wrench,
        CommandMode::Pose,
        CommandMode::Impedance,
    ];
    /// This mode's bit in a [`ModeSet`].
    pub const fn bit(self) -> u32 {
        1 << self as u32
    }
    /// The name used in config files (`"wrench"`, `"impedance"` …).
    pub fn name(self) -> &'static str {
        match self {
            CommandMode::Hold => "hold",
            CommandMode::Wrench => "wrench",
            CommandMode::Pose => "pose",
            CommandMode::Impedance => "impedance",
        }
    }
}

/// A set of [`CommandMode`]s as bits (`1 << mode`): what a robot accepts or a strategy sends.
#[repr(transparent)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ModeSet(pub u32);

impl ModeSet {
    /// The modes of the list.
    pub const fn of(modes: &[CommandMode]) -> ModeSet {
        let mut bits = 0;
        let mut i = 0;
        while i < modes.len() {
            bits |= modes[i].bit();
            i += 1;
        }
        ModeSet(bits)
    }
    /// True when the set holds `mode`.
    pub const fn contains(self, mode: CommandMode) -> bool {
        self.0 & mode.bit() != 0
    }
    /// The modes of `self` that `other` lacks.
    pub const fn missing_from(self, other: ModeSet) -> ModeSet {
        ModeSet(self.0 & !other.0)
    }
    /// True when the set is empty.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// The known modes in the set.
    pub fn modes(self) -> impl Iterator<Item = CommandMode> {
        CommandMode::ALL
            .into_iter()
            .filter(move |m| self.contains(*m))
    }
}

impl std::fmt::Display for ModeSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.modes().map(CommandMode::name).collect();
        match names.is_empty() {
            true => f.write_str("none"),
            false => f.write_str(&names.join(", ")),
        }
    }
}

/// What a robot is and does, reported once after it is created.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotInfo {
    /// The robot's native control rate (Hz): the rate at which its own controller runs and
    /// its state arrives (a simulator: the rate it is stepped at).
    pub rate_hz: f64,
    /// The command modes it accepts.
    pub modes: ModeSet,
    /// 1 for a simulated robot, 0 for hardware.
    pub simulated: u8,
    /// 1 when `step` blocks until the robot's next state (the state stream paces the control
    /// loop), 0 when it integrates at once (simulation).
    pub blocking_step: u8,
}

/// Cartesian impedance of an [`CommandMode::Impedance`] command, along the base frame's axes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Impedance {
    /// Translational stiffness (N/m).
    pub stiffness_n_per_m: Vec3,
    /// Rotational stiffness (N·m/rad).
    pub rotational_stiffness_nm_per_rad: Vec3,
    /// Translational damping (N·s/m), used when `damping_ratio` is 0.
    pub damping_n_s_per_m: Vec3,
    /// Rotational damping (N·m·s/rad), used when `damping_ratio` is 0.
    pub rotational_damping_nm_s_per_rad: Vec3,
    /// Damping ratio ζ: when > 0 the robot derives its damping as `2ζ·√(K·m)` with its own
    /// apparent mass `m`, and the damping fields are ignored.
    pub damping_ratio: f64,
}

impl Impedance {
    /// True when every number is finite and none is negative.
    pub fn is_valid(&self) -> bool {
        [
            self.stiffness_n_per_m,
            self.rotational_stiffness_nm_per_rad,
            self.damping_n_s_per_m,
            self.rotational_damping_nm_s_per_rad,
        ]
        .iter()
        .all(|v| v.is_finite() && v.x >= 0.0 && v.y >= 0.0 && v.z >= 0.0)
            && self.damping_ratio.is_finite()
            && self.damping_ratio >= 0.0
    }
    /// The largest translational stiffness (N/m).
    pub fn max_stiffness(&self) -> f64 {
        let k = self.stiffness_n_per_m;
        k.x.max(k.y).max(k.z)
    }
}

/// An integer code that names no variant of the enum it was read as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} code {code}")]
pub struct UnknownCode {
    /// What the code stands for ("command mode", "strategy status").
    pub what: &'static str,
    /// The code.
    pub code: u32,
}

impl TryFrom<u32> for CommandMode {
    type Error = UnknownCode;
    fn try_from(code: u32) -> Result<Self, UnknownCode> {
        match code {
            0 => Ok(CommandMode::Hold),
            1 => Ok(CommandMode::Wrench),
            2 => Ok(CommandMode::Pose),
            3 => Ok(CommandMode::Impedance),
            _ => Err(UnknownCode {
                what: "command mode",
                code,
            }),
        }
    }
}

/// A command to the robot for one control tick (crosses the ABI as
/// [`crate::abi::AbiRobotCommand`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotCommand {
    /// How to read the rest of the command.
    pub mode: CommandMode,
    /// Commanded tool wrench in the base frame (N, N·m): the whole command in
    /// [`CommandMode::Wrench`], the feed-forward in [`CommandMode::Impedance`].
    pub wrench: Wrench,
    /// Target pose; its orientation is used in every mode but `Hold`, its position in `Pose`
    /// and `Impedance` (the impedance's equilibrium).
    pub target: Pose,
    /// Stiffness and damping, for [`CommandMode::Impedance`].
    pub impedance: Impedance,
}

impl RobotCommand {
    /// A hold command.
    pub fn hold() -> Self {
        Self::default()
    }
    /// A pose-tracking command.
    pub fn pose(target: Pose) -> Self {
        Self {
            mode: CommandMode::Pose,
            target,
            ..Self::default()
        }
    }
    /// A wrench command keeping `orientation`.
    pub fn wrench(force: Vec3, orientation: Quat) -> Self {
        Self {
            mode: CommandMode::Wrench,
            wrench: Wrench {
                force,
                torque: Vec3::ZERO,
            },
            target: Pose {
                position: Vec3::ZERO,
                orientation,
            },
            ..Self::default()
        }
    }
    /// A Cartesian impedance command: equilibrium `target`, `impedance`, feed-forward force
    /// `feed_forward` (N, base frame).
    pub fn impedance(target: Pose, impedance: Impedance, feed_forward: Vec3) -> Self {
        Self {
            mode: CommandMode::Impedance,
            wrench: Wrench {
                force: feed_forward,
                torque: Vec3::ZERO,
            },
            target,
            impedance,
        }
    }
    /// True when every number in the command is finite (and, in impedance mode, no stiffness
    /// or damping is negative).
    pub fn is_finite(&self) -> bool {
        self.wrench.is_finite()
            && self.target.is_finite()
            && (self.mode != CommandMode::Impedance || self.impedance.is_valid())
    }
}

/// One reading of the force(/torque) sensor on the tool, with its orientation when the sensor
/// has an IMU.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ForceSample {
    /// Time of the reading (s).
    pub t: f64,
    /// Force (N): in the sensor frame from a sensor plugin; gravity compensated and in the
    /// tool frame once it has passed the core sensing stage.
    pub force: Vec3,
    /// Torque (N·m), in the same frame as `force` (0 for a tri-axial load cell).
    pub torque: Vec3,
    /// The sensor's orientation in the inertial (base) frame as roll, pitch, yaw (rad, ZYX
    /// Euler), when `has_orientation` is 1 (an IMU on the sensor).
    pub rpy: Vec3,
    /// The sensor's own sample counter (0 when it has none).
    pub sequence: u64,
    /// Samples the sensor or its link lost since the previous reading (sequence gaps).
    pub lost: u32,
    /// Sensor status bits: 0 healthy; anything else is a fault and the safety stage retracts.
    pub status: u32,
    /// 1 when the reading is fresh and valid, 0 for a dropout.
    pub valid: u8,
    /// 1 when `rpy` holds an orientation (IMU present); 0 makes the core take the orientation
    /// from the robot's pose and the `[calibration]` sensor-to-tool transform.
    pub has_orientation: u8,
}

impl ForceSample {
    /// A valid reading of `force` (N) with orientation `rpy` (rad), as a load cell with an IMU
    /// gives it.
    pub fn with_imu(t: f64, force: Vec3, rpy: Vec3) -> Self {
        Self {
            t,
            force,
            rpy,
            valid: 1,
            has_orientation: 1,
            ..Self::default()
        }
    }
    /// A valid reading of force (N) and torque (N·m) without orientation, as an F/T sensor
    /// without an IMU gives it.
    pub fn without_imu(t: f64, force: Vec3, torque: Vec3) -> Self {
        Self {
            t,
            force,
            torque,
            valid: 1,
            ..Self::default()
        }
    }
}

/// The frame a scene source's points are in.
#[repr(u32)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CloudFrame {
    /// The robot's base frame.
    #[default]
    Base = 0,
    /// The camera's optical frame (z along the viewing direction).
    Camera = 1,
}

impl TryFrom<u32> for CloudFrame {
    type Error = UnknownCode;
    fn try_from(code: u32) -> Result<Self, UnknownCode> {
        match code {
            0 => Ok(CloudFrame::Base),
            1 => Ok(CloudFrame::Camera),
            _ => Err(UnknownCode {
                what: "cloud frame",
                code,
            }),
        }
    }
}

/// The surface grid's geometry: a uniform (u, v) lattice in the ROI's plane frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridInfo {
    /// Number of cells along the frame's x axis (u).
    pub nu: u32,
    /// Number of cells along the frame's y axis (v).
    pub nv: u32,
    /// Cell spacing along u (m).
    pub dx: f64,
    /// Cell spacing along v (m).
    pub dy: f64,
    /// The plane frame: cell (u, v) sits above `origin + (u·dx, v·dy, 0)` in this frame.
    pub frame: Pose,
}

impl GridInfo {
    /// Total number of cells (`nu · nv`).
    pub fn len(&self) -> usize {
        self.nu as usize * self.nv as usize
    }
    /// True for a grid with no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The linear index of (u, v) (row-major in v).
    pub fn index(&self, u: u32, v: u32) -> Option<u32> {
        (u < self.nu && v < self.nv).then(|| v * self.nu + u)
    }
    /// The (u, v) address of a linear index.
    pub fn uv(&self, index: u32) -> (u32, u32) {
        if self.nu == 0 {
            return (0, 0);
        }
        (index % self.nu, index / self.nu)
    }
}

/// One grid cell: its surface point and unit outward normal.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridCell {
    /// Column (along the frame's x axis).
    pub u: u32,
    /// Row (along the frame's y axis).
    pub v: u32,
    /// Surface point in the base frame (m).
    pub point: Vec3,
    /// Unit outward surface normal in the base frame.
    pub normal: Vec3,
    /// 1 when the cell lies on the surface, 0 when masked out (outside the footprint).
    pub valid: u8,
}

/// A whole surface grid, owned.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Lattice geometry.
    pub info: GridInfo,
    /// `info.len()` cells, row-major in v.
    pub cells: Vec<GridCell>,
}

impl Grid {
    /// A flat `nu × nv` lattice of `spacing` (m) in the base frame's z = 0 plane (identity
    /// frame, normals +z), cells valid where `valid(u, v)`: a test and example fixture.
    pub fn flat(nu: u32, nv: u32, spacing: f64, valid: impl Fn(u32, u32) -> bool) -> Grid {
        let mut cells = Vec::with_capacity(nu as usize * nv as usize);
        for v in 0..nv {
            for u in 0..nu {
                cells.push(GridCell {
                    u,
                    v,
                    point: Vec3::new(u as f64 * spacing, v as f64 * spacing, 0.0),
                    normal: Vec3::Z,
                    valid: u8::from(valid(u, v)),
                });
            }
        }
        Grid {
            info: GridInfo {
                nu,
                nv,
                dx: spacing,
                dy: spacing,
                frame: Pose::default(),
            },
            cells,
        }
    }
    /// A borrowed view.
    pub fn view(&self) -> GridView<'_> {
        GridView {
            info: self.info,
            cells: &self.cells,
        }
    }
}

/// A borrowed surface grid, as samplers and strategies see it.
#[derive(Clone, Copy, Debug)]
pub struct GridView<'a> {
    /// Lattice geometry.
    pub info: GridInfo,
    /// `info.len()` cells, row-major in v.
    pub cells: &'a [GridCell],
}

impl<'a> GridView<'a> {
    /// The cell at a linear index.
    pub fn cell(&self, index: u32) -> Option<&'a GridCell> {
        self.cells.get(index as usize)
    }
    /// Indices of the valid cells.
    pub fn valid_indices(&self) -> impl Iterator<Item = u32> + 'a {
        self.cells
            .iter()
            .enumerate()
            .filter(|(_, c)| c.valid != 0)
            .map(|(i, _)| i as u32)
    }
    /// The cell's 2D coordinates in the plane frame (m): `(u·dx, v·dy)`.
    pub fn plane_xy(&self, index: u32) -> (f64, f64) {
        let (u, v) = self.info.uv(index);
        (u as f64 * self.info.dx, v as f64 * self.info.dy)
    }
}

/// What one palpation found at a cell: the sampler's observation.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Linear index of the palpated cell.
    pub cell: u32,
    /// Stiffness estimate k = f_z / d_z (N/m).
    pub stiffness: f64,
    /// 1 when the palpation classified the cell as tumor.
    pub hit: u8,
    /// Tip position at first contact (m).
    pub contact: Vec3,
    /// Tip position at maximum indentation (m).
    pub deepest: Vec3,
    /// Largest force along the tool axis during indentation (N).
    pub max_force: f64,
    /// Indentation depth since first contact, d_z (m).
    pub displacement: f64,
    /// Duration of the palpation (s, on the experiment clock).
    pub duration: f64,
}

impl Observation {
    /// True when all numeric fields are finite.
    pub fn is_finite(&self) -> bool {
        self.stiffness.is_finite()
            && self.contact.is_finite()
            && self.deepest.is_finite()
            && self.max_force.is_finite()
            && self.displacement.is_finite()
            && self.duration.is_finite()
    }
}

/// A sampler's answer to `propose`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Proposal {
    /// Palpate this cell next (linear index).
    Cell(u32),
    /// No cell is left to palpate; the runtime ends the experiment.
    Exhausted,
}

/// A sampler's current belief about one cell, for plots and the recorder.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CellEstimate {
    /// Posterior mean of stiffness (N/m).
    pub mean: f64,
    /// Posterior standard deviation of stiffness (N/m).
    pub std: f64,
    /// Probability that the cell is tumor, in [0, 1].
    pub p_tumor: f64,
}

/// One named number describing the model behind a sampler's last estimate (a GP's fitted
/// hyper-parameters, say), with its unit in the name: `gp.length_scale_m`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelValue {
    /// Dotted name with the unit as a suffix (`gp.length_scale_m`, `gp.noise_var_normalised`).
    pub name: String,
    /// The value (finite).
    pub value: f64,
}

impl ModelValue {
    /// A named value.
    pub fn new(name: impl Into<String>, value: f64) -> Self {
        Self {
            name: name.into(),
            value,
        }
    }
}

/// Longest [`ModelValue::name`], bytes.
pub const MAX_MODEL_NAME_LEN: usize = 128;

/// Whether `name` may name a [`ModelValue`]: 1 to [`MAX_MODEL_NAME_LEN`] ASCII letters,
/// digits, `_`, `-` and `.`, starting with a letter (names become JSON keys and CSV columns).
pub fn is_valid_model_name(name: &str) -> bool {
    let b = name.as_bytes();
    !b.is_empty()
        && b.len() <= MAX_MODEL_NAME_LEN
        && b[0].is_ascii_alphabetic()
        && b.iter()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, b'_' | b'-' | b'.'))
}

/// What the control loop hands the palpation strategy each tick.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControlInput {
    /// Time (s).
    pub t: f64,
    /// Control period (s).
    pub dt: f64,
    /// Robot state.
    pub robot: RobotState,
    /// Gravity-compensated load-cell reading (tool frame).
    pub force: ForceSample,
}

/// A strategy's state after a tick.
#[repr(u32)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum StrategyStatus {
    /// Keep ticking.
    #[default]
    Running = 0,
    /// The palpation is over; its outcome is ready.
    Done = 1,
}

impl TryFrom<u32> for StrategyStatus {
    type Error = UnknownCode;
    fn try_from(code: u32) -> Result<Self, UnknownCode> {
        match code {
            0 => Ok(StrategyStatus::Running),
            1 => Ok(StrategyStatus::Done),
            _ => Err(UnknownCode {
                what: "strategy status",
                code,
            }),
        }
    }
}

/// What a strategy returns from one tick (crosses the ABI as [`crate::abi::AbiStrategyStep`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StrategyStep {
    /// Command for the robot (it passes the safety stage first).
    pub command: RobotCommand,
    /// Whether the palpation goes on.
    pub status: StrategyStatus,
    /// 1 when `waypoint` is a new trajectory waypoint to record.
    pub emit_waypoint: u8,
    /// Waypoint (tip position, m) when `emit_waypoint` is 1.
    pub waypoint: Vec3,
}

/// The trial's safety limits (`[safety]`), handed to every plugin at creation so that it can
/// validate its own config against them. The runtime's safety stage enforces them regardless.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafetyLimits {
    /// Measured contact force above which the robot is retracted at once (N).
    pub hard_force_limit_n: f64,
    /// Largest commanded force (N), the admissible force f_adm.
    pub max_command_force_n: f64,
    /// Largest tip speed (m/s).
    pub max_speed_m_s: f64,
}

impl Default for SafetyLimits {
    /// The runtime's defaults: 15 N, 10 N, 0.1 m/s.
    fn default() -> Self {
        Self {
            hard_force_limit_n: 15.0,
            max_command_force_n: 10.0,
            max_speed_m_s: 0.1,
        }
    }
}

/// A triangle mesh, owned.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Vertex positions (m).
    pub vertices: Vec<Vec3>,
    /// Triangles as vertex indices (counter-clockwise seen from outside).
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// True when the mesh has neither vertices nor triangles.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty() && self.triangles.is_empty()
    }
}

/// What a registration plugin produces from one scan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RegistrationResult {
    /// The surface grid the samplers search over.
    pub grid: Grid,
    /// The smooth surface mesh of the whole scan.
    pub surface_mesh: Mesh,
    /// The surface mesh cropped to the ROI.
    pub roi_mesh: Mesh,
}
