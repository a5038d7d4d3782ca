//! The roles a plugin can play, each a safe trait.
//!
//! Every plugin type implements [`Plugin`] (its name, config and constructor) and exactly one
//! role trait. [`crate::export_plugins!`] turns a list of such types into a library.

use std::any::Any;
use std::sync::Arc;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::PluginResult;
use crate::types::*;

/// The role a plugin plays in the pipeline.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// Shared state for the other plugins of one library (a simulated world, a device link).
    World = 1,
    /// Surface point clouds (a depth camera).
    SceneSource = 2,
    /// Timestamped 3-axis force plus tool orientation (load cell + IMU).
    ForceSensor = 3,
    /// The arm: state out, Cartesian command in, fixed-step `step`.
    Robot = 4,
    /// Cloud → mesh → ROI → surface grid.
    Registration = 5,
    /// Picks the next cell to palpate (ask/tell).
    Sampler = 6,
    /// Turns a target cell into robot commands, tick by tick.
    PalpationStrategy = 7,
    /// Points → tumor surface mesh.
    Reconstructor = 8,
}

impl Role {
    /// Every role, in pipeline order.
    pub const ALL: [Role; 8] = [
        Role::World,
        Role::SceneSource,
        Role::ForceSensor,
        Role::Robot,
        Role::Registration,
        Role::Sampler,
        Role::PalpationStrategy,
        Role::Reconstructor,
    ];
    /// Decodes a role from its ABI code.
    pub fn from_code(code: u32) -> Option<Role> {
        Role::ALL.into_iter().find(|r| *r as u32 == code)
    }
    /// The config table that names this role's plugin (`[sampler]`, `[robot]` …).
    pub fn table(self) -> &'static str {
        match self {
            Role::World => "world",
            Role::SceneSource => "scene",
            Role::ForceSensor => "force_sensor",
            Role::Robot => "robot",
            Role::Registration => "registration",
            Role::Sampler => "sampler",
            Role::PalpationStrategy => "strategy",
            Role::Reconstructor => "reconstructor",
        }
    }
    /// A human name ("scene source", "sampler" …).
    pub fn name(self) -> &'static str {
        match self {
            Role::World => "world",
            Role::SceneSource => "scene source",
            Role::ForceSensor => "force sensor",
            Role::Robot => "robot",
            Role::Registration => "registration",
            Role::Sampler => "sampler",
            Role::PalpationStrategy => "palpation strategy",
            Role::Reconstructor => "reconstructor",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a plugin is given when it is created.
pub struct Context {
    /// Seed for this plugin instance (derived from the experiment seed, trial and role).
    pub seed: u64,
    /// Trial number within the experiment (0-based).
    pub trial: u32,
    /// The run directory of this trial, for plugins that write files of their own.
    pub run_dir: String,
    /// The trial's safety limits (`[safety]`), to validate a config against.
    pub safety: SafetyLimits,
    /// This library's world instance, when the experiment has one from the same library.
    pub(crate) world: Option<Arc<dyn Any + Send + Sync>>,
}

impl Context {
    /// A context for creating plugins directly in Rust (tests, benchmarks), with the runtime's
    /// default safety limits.
    pub fn new(seed: u64, trial: u32) -> Self {
        Self {
            seed,
            trial,
            run_dir: String::new(),
            safety: SafetyLimits::default(),
            world: None,
        }
    }
    /// The same context with other safety limits.
    pub fn with_safety(mut self, safety: SafetyLimits) -> Self {
        self.safety = safety;
        self
    }
    /// The same context with a world attached (for direct, in-process use).
    pub fn with_world<W: World>(mut self, world: Arc<W>) -> Self {
        self.world = Some(world);
        self
    }
    /// The library's world of type `W`, if the experiment created one.
    pub fn world<W: World>(&self) -> Option<Arc<W>> {
        self.world.clone()?.downcast::<W>().ok()
    }
    /// A random generator seeded by [`Context::seed`]: the same seed gives the same stream.
    pub fn rng(&self) -> crate::rng::SeededRng {
        crate::rng::seeded(self.seed)
    }
}

/// Longest plugin or library name, bytes.
pub const MAX_NAME_LEN: usize = 64;

/// Whether `name` may name a plugin or library: 1 to [`MAX_NAME_LEN`] ASCII letters, digits,
/// `-`, `_` and `.`, starting with a letter or digit (names appear in config files, file names
/// and log lines). `export_plugins!` checks every `Plugin::NAME` with it at compile time, the
/// host every loaded descriptor.
pub const fn is_valid_name(name: &str) -> bool {
    let b = name.as_bytes();
    if b.is_empty() || b.len() > MAX_NAME_LEN || !b[0].is_ascii_alphanumeric() {
        return false;
    }
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if !(c.is_ascii_alphanumeric() || c == b'-' || c == b'_' || c == b'.') {
            return false;
        }
        i += 1;
    }
    true
}

/// What every plugin type provides: identity, config and a constructor.
pub trait Plugin: Sized + Send + 'static {
    /// The plugin's config, parsed from its TOML table (use `#[serde(deny_unknown_fields)]`).
    type Config: DeserializeOwned + Serialize + Default;
    /// Name used in experiment files (`plugin = "NAME"`), unique across all libraries.
    const NAME: &'static str;
    /// One-line description shown by `seebelow plugins`.
    const DESCRIPTION: &'static str;
    /// Creates an instance from its config.
    fn new(config: Self::Config, ctx: &Context) -> PluginResult<Self>;
}

/// Shared state for the other plugins of the same library; created first in each trial.
///
/// Interior mutability is the author's choice (a `Mutex` around the simulated world, say).
pub trait World: Plugin + Sync {
    /// The ground-truth tumor surface, when the world knows it (simulators do).
    fn ground_truth(&self) -> PluginResult<Option<Mesh>> {
        Ok(None)
    }
}

/// A source of surface point clouds (a depth camera, a recorded scan).
pub trait SceneSource: Plugin {
    /// Captures one point cloud of the scene (m), in the frame [`SceneSource::frame`] names.
    fn capture(&mut self) -> PluginResult<Vec<Vec3>>;
    /// The frame of the captured points: the base frame (the default, a simulated camera), or
    /// the camera frame, which the core maps to the base frame with `[calibration]
    /// camera_to_base`.
    fn frame(&self) -> CloudFrame {
        CloudFrame::Base
    }
}

/// A force (or force/torque) sensor on the tool, with an orientation when it has an IMU.
pub trait ForceSensor: Plugin {
    /// Reads the sensor at time `t` (s). A dropout is a sample with `valid = 0`; a sensor
    /// fault is a non-zero `status`; samples lost since the last read go in `lost`.
    fn read(&mut self, t: f64) -> PluginResult<ForceSample>;
}

/// The arm, driven at a fixed step.
///
/// It reports the pose of its end-effector frame (the flange, or the tip centre when the tip
/// offset is built in, as in the simulator); the core adds `[calibration] tip_offset_m` to get
/// the tip centre, and maps commands back. Every robot accepts [`CommandMode::Hold`] and
/// [`CommandMode::Pose`] (the runtime's retract uses them).
pub trait Robot: Plugin {
    /// What the robot is: simulated or real, its native rate, its command modes, its pacing.
    fn info(&self) -> RobotInfo;
    /// The current state.
    fn state(&mut self) -> PluginResult<RobotState>;
    /// Sets the command applied during the following steps.
    fn command(&mut self, command: &RobotCommand) -> PluginResult<()>;
    /// Advances by `dt` seconds (simulators integrate; hardware waits for the next state).
    fn step(&mut self, dt: f64) -> PluginResult<RobotState>;
}

/// Turns a scan into the surface grid.
pub trait Registration: Plugin {
    /// Registers a point cloud (base frame, m).
    fn register(&mut self, cloud: &[Vec3]) -> PluginResult<RegistrationResult>;
}

/// Picks the next cell to palpate, ask/tell.
pub trait Sampler: Plugin {
    /// The next cell to palpate, given the grid and every observation so far.
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal>;
    /// Takes the outcome of a palpation.
    fn observe(&mut self, observation: &Observation) -> PluginResult<()>;
    /// The current estimate for every cell of the grid (same length and order as `grid.cells`).
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>>;
    /// Named numbers describing the model behind the last estimate (units in the names, e.g.
    /// `gp.length_scale_m`), recorded in `summary.json`; empty (the default) for a sampler
    /// without a model, or before its first estimate.
    fn model(&mut self) -> PluginResult<Vec<ModelValue>> {
        Ok(Vec::new())
    }
}

/// A step-driven palpation controller.
pub trait PalpationStrategy: Plugin {
    /// The command modes its steps use; the runtime refuses a robot that lacks one of them
    /// (a located config error at `check`).
    fn modes(&self) -> ModeSet;
    /// Starts a palpation of `target` from the current state.
    fn begin(&mut self, target: &GridCell, input: &ControlInput) -> PluginResult<()>;
    /// One control tick: the command to apply and whether the palpation goes on.
    fn step(&mut self, input: &ControlInput) -> PluginResult<StrategyStep>;
    /// The outcome of the palpation that just finished (`cell` is filled in by the runtime).
    fn outcome(&mut self) -> PluginResult<Observation>;
}

/// Builds the tumor surface from palpation points.
pub trait Reconstructor: Plugin {
    /// Reconstructs a mesh from points (m), given the grid's plane frame.
    fn reconstruct(&mut self, points: &[Vec3], grid: &GridInfo) -> PluginResult<Mesh>;
}
