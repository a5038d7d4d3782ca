//! Mock plugins for every role but the sampler (see `seebelow-plugin-mock-sampler`), for
//! integration tests and `configs/mock.toml`. They are simple on purpose, but real: each one
//! goes through the real loader and ABI, and each can be told to fail in a chosen way.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use std::io::Write;

use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

/// A failure to inject into a mock, chosen in its config.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", rename_all = "kebab-case")]
pub enum Fault {
    /// Behave.
    #[default]
    None,
    /// Panic.
    Panic,
    /// Return an error.
    Error,
    /// Return NaN.
    Nan,
}

/// Config of [`MockScene`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct MockSceneConfig {
    /// Side of the square scanned patch (m).
    pub size_m: f64,
    /// Spacing of the scanned points (m).
    pub spacing_m: f64,
    /// Height of the flat surface (m).
    pub z_m: f64,
}

impl Default for MockSceneConfig {
    fn default() -> Self {
        Self {
            size_m: 0.04,
            spacing_m: 0.002,
            z_m: 0.0,
        }
    }
}

/// A fixed scene: a flat square patch of points centred on the origin.
pub struct MockScene(MockSceneConfig);

impl Plugin for MockScene {
    type Config = MockSceneConfig;
    const NAME: &'static str = "mock-scene";
    const DESCRIPTION: &'static str = "Fixed scene: a flat square patch of points";
    fn new(config: Self::Config, _: &Context) -> PluginResult<Self> {
        if !(config.spacing_m.is_finite() && config.spacing_m > 0.0 && config.size_m > 0.0) {
            return Err(PluginError::config(
                "spacing_m",
                "size_m and spacing_m must be positive",
            ));
        }
        Ok(Self(config))
    }
}

impl SceneSource for MockScene {
    fn capture(&mut self) -> PluginResult<Vec<Vec3>> {
        let c = &self.0;
        let n = (c.size_m / c.spacing_m).round() as usize + 1;
        let half = c.size_m / 2.0;
        let mut pts = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                pts.push(Vec3::new(
                    -half + i as f64 * c.spacing_m,
                    -half + j as f64 * c.spacing_m,
                    c.z_m,
                ));
            }
        }
        info!("mock scene: {} points", pts.len());
        Ok(pts)
    }
}

/// Config of [`MockRegistration`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct MockRegistrationConfig {
    /// Grid spacing (m).
    pub spacing_m: f64,
}

impl Default for MockRegistrationConfig {
    fn default() -> Self {
        Self { spacing_m: 0.004 }
    }
}

/// Bins the cloud into an axis-aligned grid; each cell takes the nearest point, normal up.
pub struct MockRegistration(MockRegistrationConfig);

impl Plugin for MockRegistration {
    type Config = MockRegistrationConfig;
    const NAME: &'static str = "mock-registration";
    const DESCRIPTION: &'static str = "Axis-aligned grid over the cloud, normals up";
    fn new(config: Self::Config, _: &Context) -> PluginResult<Self> {
        if !(config.spacing_m.is_finite() && config.spacing_m > 0.0) {
            return Err(PluginError::config(
                "spacing_m",
                "spacing_m must be positive",
            ));
        }
        Ok(Self(config))
    }
}

impl Registration for MockRegistration {
    fn register(&mut self, cloud: &[Vec3]) -> PluginResult<RegistrationResult> {
        let first = cloud
            .first()
            .ok_or_else(|| PluginError::input("empty cloud"))?;
        let (mut lo, mut hi) = (*first, *first);
        for p in cloud {
            lo = Vec3::new(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z));
            hi = Vec3::new(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z));
        }
        let h = self.0.spacing_m;
        let nu = ((hi.x - lo.x) / h).floor() as u32 + 1;
        let nv = ((hi.y - lo.y) / h).floor() as u32 + 1;
        let mut best: Vec<Option<(f64, Vec3)>> = vec![None; (nu * nv) as usize];
        for p in cloud {
            let u = (((p.x - lo.x) / h).round() as u32).min(nu - 1);
            let v = (((p.y - lo.y) / h).round() as u32).min(nv - 1);
            let cx = lo.x + u as f64 * h;
            let cy = lo.y + v as f64 * h;
            let d = (p.x - cx).powi(2) + (p.y - cy).powi(2);
            let slot = &mut best[(v * nu + u) as usize];
            if slot.is_none_or(|(bd, _)| d < bd) {
                *slot = Some((d, *p));
            }
        }
        let cells = best
            .iter()
            .enumerate()
            .map(|(i, b)| GridCell {
                u: i as u32 % nu,
                v: i as u32 / nu,
                point: b.map_or(Vec3::ZERO, |(_, p)| p),
                normal: Vec3::Z,
                valid: b.is_some() as u8,
            })
            .collect();
        let info = GridInfo {
            nu,
            nv,
            dx: h,
            dy: h,
            frame: Pose {
                position: Vec3::new(lo.x, lo.y, 0.0),
                orientation: Quat::IDENTITY,
            },
        };
        Ok(RegistrationResult {
            grid: Grid { info, cells },
            surface_mesh: Mesh::default(),
            roi_mesh: Mesh::default(),
        })
    }
}

/// Config of [`MockRobot`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct MockRobotConfig {
    /// Start position of the tip (m).
    pub start_m: [f64; 3],
    /// Compliance in wrench mode: velocity per newton (m/s/N).
    pub compliance_m_per_s_n: f64,
    /// Report a NaN state after this many steps (0: never).
    pub nan_after_steps: u64,
    /// The command modes it accepts.
    pub modes: Vec<CommandMode>,
    /// Say it is simulated (`false`: it claims to be hardware, for the clock checks).
    pub simulated: bool,
    /// Stream its state at this rate (Hz) like a real arm: `step` blocks until the next state
    /// is due (`blocking_step = 1`); 0 integrates at once.
    pub stream_hz: f64,
}

impl Default for MockRobotConfig {
    fn default() -> Self {
        Self {
            start_m: [0.0, 0.0, 0.05],
            compliance_m_per_s_n: 0.01,
            nan_after_steps: 0,
            modes: CommandMode::ALL.to_vec(),
            simulated: true,
            stream_hz: 0.0,
        }
    }
}

/// A robot that copies commands to its state: pose and impedance targets are reached at once,
/// wrenches move the tip at `compliance · force`.
pub struct MockRobot {
    cfg: MockRobotConfig,
    state: RobotState,
    command: RobotCommand,
    steps: u64,
    /// When the next streamed state is due (`stream_hz` > 0).
    next_state: Option<std::time::Instant>,
}

impl Plugin for MockRobot {
    type Config = MockRobotConfig;
    const NAME: &'static str = "mock-robot";
    const DESCRIPTION: &'static str = "Robot that copies commands to its state";
    fn new(cfg: Self::Config, _: &Context) -> PluginResult<Self> {
        let mut state = RobotState::default();
        state.pose.position = cfg.start_m.into();
        Ok(Self {
            cfg,
            state,
            command: RobotCommand::hold(),
            steps: 0,
            next_state: None,
        })
    }
}

impl Robot for MockRobot {
    fn info(&self) -> RobotInfo {
        let streams = self.cfg.stream_hz > 0.0;
        RobotInfo {
            rate_hz: if streams { self.cfg.stream_hz } else { 1000.0 },
            modes: ModeSet::of(&self.cfg.modes),
            simulated: u8::from(self.cfg.simulated),
            blocking_step: u8::from(streams),
        }
    }
    fn state(&mut self) -> PluginResult<RobotState> {
        Ok(self.state)
    }
    fn command(&mut self, command: &RobotCommand) -> PluginResult<()> {
        self.command = *command;
        Ok(())
    }
    fn step(&mut self, dt: f64) -> PluginResult<RobotState> {
        if self.cfg.stream_hz > 0.0 {
            // Wait for the next state of the stream, as a real arm's interface does.
            let period = std::time::Duration::from_secs_f64(1.0 / self.cfg.stream_hz);
            let now = std::time::Instant::now();
            let due = self.next_state.map_or(now + period, |d| d.max(now));
            std::thread::sleep(due.saturating_duration_since(now));
            self.next_state = Some(due + period);
        }
        let before = self.state.pose.position;
        match self.command.mode {
            CommandMode::Hold => {}
            CommandMode::Pose | CommandMode::Impedance => self.state.pose = self.command.target,
            CommandMode::Wrench => {
                let f = self.command.wrench.force;
                let k = self.cfg.compliance_m_per_s_n * dt;
                let p = &mut self.state.pose.position;
                *p = Vec3::new(p.x + f.x * k, p.y + f.y * k, p.z + f.z * k);
                self.state.pose.orientation = self.command.target.orientation;
            }
        }
        let p = self.state.pose.position;
        self.state.twist.linear = Vec3::new(
            (p.x - before.x) / dt,
            (p.y - before.y) / dt,
            (p.z - before.z) / dt,
        );
        self.state.t += dt;
        self.steps += 1;
        if self.cfg.nan_after_steps > 0 && self.steps >= self.cfg.nan_after_steps {
            self.state.pose.position.x = f64::NAN;
        }
        Ok(self.state)
    }
}

/// Config of [`MockForceSensor`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct MockForceSensorConfig {
    /// The constant force it reads (N, tool frame).
    pub force_n: [f64; 3],
    /// Status bits it reports from `fault_after_s` on (0: healthy).
    pub fault_status: u32,
    /// Time from which it reports `fault_status` (s).
    pub fault_after_s: f64,
}

/// A force sensor that reads a constant force.
pub struct MockForceSensor(MockForceSensorConfig);

impl Plugin for MockForceSensor {
    type Config = MockForceSensorConfig;
    const NAME: &'static str = "mock-force";
    const DESCRIPTION: &'static str = "Force sensor reading a constant force";
    fn new(cfg: Self::Config, _: &Context) -> PluginResult<Self> {
        Ok(Self(cfg))
    }
}

impl ForceSensor for MockForceSensor {
    fn read(&mut self, t: f64) -> PluginResult<ForceSample> {
        let mut s = ForceSample::with_imu(t, self.0.force_n.into(), Vec3::ZERO);
        if t >= self.0.fault_after_s {
            s.status = self.0.fault_status;
        }
        Ok(s)
    }
}

/// Config of [`MockStrategy`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct MockStrategyConfig {
    /// Ticks per palpation.
    pub ticks: u32,
    /// Emit a waypoint every this many ticks (0: none).
    pub waypoint_every: u32,
    /// Centre of the synthetic stiff disc, x and y (m).
    pub disc_center_m: [f64; 2],
    /// Radius of the disc (m).
    pub disc_radius_m: f64,
    /// Stiffness inside the disc (N/m).
    pub stiffness_in_n_per_m: f64,
    /// Stiffness outside (N/m).
    pub stiffness_out_n_per_m: f64,
    /// Palpation (0-based) at which to inject `fault`.
    pub fault_at_palpation: u32,
    /// What to inject: `panic` in `step`, `error` in `outcome`, `nan` stiffness in `outcome`.
    pub fault: Fault,
    /// Command a force of this magnitude (N) along −z instead of a pose target (0: pose).
    pub push_force_n: f64,
}

impl Default for MockStrategyConfig {
    fn default() -> Self {
        Self {
            ticks: 20,
            waypoint_every: 5,
            disc_center_m: [0.0, 0.0],
            disc_radius_m: 0.008,
            stiffness_in_n_per_m: 600.0,
            stiffness_out_n_per_m: 150.0,
            fault_at_palpation: 0,
            fault: Fault::None,
            push_force_n: 0.0,
        }
    }
}

/// A strategy that visits the target for a fixed number of ticks and reports a stiffness from a
/// synthetic disc.
pub struct MockStrategy {
    cfg: MockStrategyConfig,
    target: GridCell,
    tick: u32,
    palpation: u32,
    t0: f64,
    t: f64,
}

impl Plugin for MockStrategy {
    type Config = MockStrategyConfig;
    const NAME: &'static str = "mock-strategy";
    const DESCRIPTION: &'static str = "Fixed-length palpation over a synthetic stiff disc";
    fn new(cfg: Self::Config, _: &Context) -> PluginResult<Self> {
        if cfg.ticks == 0 {
            return Err(PluginError::config("ticks", "ticks must be at least 1"));
        }
        Ok(Self {
            cfg,
            target: GridCell::default(),
            tick: 0,
            palpation: 0,
            t0: 0.0,
            t: 0.0,
        })
    }
}

impl MockStrategy {
    fn faulty(&self, fault: Fault) -> bool {
        self.cfg.fault == fault && self.palpation == self.cfg.fault_at_palpation + 1
    }
}

impl PalpationStrategy for MockStrategy {
    fn modes(&self) -> ModeSet {
        match self.cfg.push_force_n > 0.0 {
            true => ModeSet::of(&[CommandMode::Wrench]),
            false => ModeSet::of(&[CommandMode::Pose]),
        }
    }
    fn begin(&mut self, target: &GridCell, input: &ControlInput) -> PluginResult<()> {
        self.target = *target;
        self.tick = 0;
        self.palpation += 1;
        self.t0 = input.t;
        Ok(())
    }
    fn step(&mut self, input: &ControlInput) -> PluginResult<StrategyStep> {
        if self.faulty(Fault::Panic) && self.tick == self.cfg.ticks / 2 {
            panic!("mock strategy: injected panic");
        }
        self.tick += 1;
        self.t = input.t;
        let p = self.target.point;
        let command = if self.cfg.push_force_n > 0.0 {
            RobotCommand::wrench(Vec3::new(0.0, 0.0, -self.cfg.push_force_n), Quat::IDENTITY)
        } else {
            RobotCommand::pose(Pose {
                position: p,
                orientation: Quat::IDENTITY,
            })
        };
        let emit = self.cfg.waypoint_every > 0 && self.tick.is_multiple_of(self.cfg.waypoint_every);
        Ok(StrategyStep {
            command,
            status: if self.tick >= self.cfg.ticks {
                StrategyStatus::Done
            } else {
                StrategyStatus::Running
            },
            emit_waypoint: emit as u8,
            waypoint: p,
        })
    }
    fn outcome(&mut self) -> PluginResult<Observation> {
        if self.faulty(Fault::Error) {
            return Err(PluginError::new("mock strategy: injected error"));
        }
        let p = self.target.point;
        let c = self.cfg.disc_center_m;
        let inside = ((p.x - c[0]).powi(2) + (p.y - c[1]).powi(2)).sqrt() <= self.cfg.disc_radius_m;
        let mut stiffness = if inside {
            self.cfg.stiffness_in_n_per_m
        } else {
            self.cfg.stiffness_out_n_per_m
        };
        if self.faulty(Fault::Nan) {
            stiffness = f64::NAN;
        }
        Ok(Observation {
            cell: 0,
            stiffness,
            hit: inside as u8,
            contact: p,
            deepest: p,
            max_force: 5.0,
            displacement: 5.0 / stiffness,
            duration: self.t - self.t0,
        })
    }
}

/// Config of [`MockReconstructor`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct MockReconstructorConfig {
    /// Write the received points to `mock_reconstructor_input.csv` in the run directory.
    pub record_input: bool,
}

/// A reconstructor that records what it receives and returns the points as a vertex-only mesh.
pub struct MockReconstructor {
    cfg: MockReconstructorConfig,
    run_dir: String,
}

impl Plugin for MockReconstructor {
    type Config = MockReconstructorConfig;
    const NAME: &'static str = "mock-reconstructor";
    const DESCRIPTION: &'static str = "Records its input; returns the points as a vertex-only mesh";
    fn new(cfg: Self::Config, ctx: &Context) -> PluginResult<Self> {
        Ok(Self {
            cfg,
            run_dir: ctx.run_dir.clone(),
        })
    }
}

impl Reconstructor for MockReconstructor {
    fn reconstruct(&mut self, points: &[Vec3], _: &GridInfo) -> PluginResult<Mesh> {
        info!("mock reconstructor received {} points", points.len());
        if self.cfg.record_input && !self.run_dir.is_empty() {
            let path = std::path::Path::new(&self.run_dir).join("mock_reconstructor_input.csv");
            let mut f = std::fs::File::create(&path)
                .map_err(|e| PluginError::new(format!("{}: {e}", path.display())))?;
            for p in points {
                writeln!(f, "{},{},{}", p.x, p.y, p.z)
                    .map_err(|e| PluginError::new(format!("{}: {e}", path.display())))?;
            }
        }
        Ok(Mesh {
            vertices: points.to_vec(),
            triangles: Vec::new(),
        })
    }
}

export_plugins!(
    scene_source: MockScene,
    registration: MockRegistration,
    robot: MockRobot,
    force_sensor: MockForceSensor,
    strategy: MockStrategy,
    reconstructor: MockReconstructor,
);
