//! Cost of one 1 kHz control tick: contour-following strategy + safety stage + simulated robot
//! and load cell (with gravity compensation), palpating cells on and off the default
//! hemisphere in turn, in process (no plugin ABI, no actors). The strategy is the
//! `contour-following` plugin's `seebelow_control::palpation::Palpation` state machine.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use seebelow_control::palpation::{ContourConfig, Palpation, ProbeConfig};
use seebelow_plugin_sim::{
    LoadCellConfig, RobotConfig, SimLoadCell, SimRobot, SimWorld, WorldConfig,
};
use seebelow_runtime::calibration::Calibration;
use seebelow_runtime::config::{SafetySection, SensingSection};
use seebelow_runtime::safety::{SafetyStage, Verdict, Workspace};
use seebelow_runtime::sensing::Sensing;
use seebelow_sdk::*;

struct Bench {
    world: Arc<SimWorld>,
    robot: SimRobot,
    cell: SimLoadCell,
    sensing: Sensing,
    safety: SafetyStage,
    strategy: Palpation,
    input: ControlInput,
    targets: Vec<GridCell>,
    next: usize,
    ticks: u64,
}

impl Bench {
    fn new() -> Self {
        let mut wc = WorldConfig::default();
        wc.pose.position = [0.0, 0.0, 0.0];
        let world = Arc::new(SimWorld::new(wc, &Context::new(1, 0)).unwrap());
        let ctx = Context::new(1, 0).with_world(world.clone());
        let rc = RobotConfig {
            initial_position: [0.0, 0.0, 0.05],
            workspace_min: [-0.3, -0.3, -0.1],
            workspace_max: [0.3, 0.3, 0.6],
            ..RobotConfig::default()
        };
        let mut robot = SimRobot::new(rc, &ctx).unwrap();
        let cell = SimLoadCell::new(LoadCellConfig::default(), &ctx).unwrap();
        let sensing = Sensing::new(
            &SensingSection {
                gravity_compensation: true,
                offset_n: [0.03, -0.02, 0.8],
                tip_mass_kg: 0.05,
                gravity_m_s2: 9.80665,
            },
            Calibration::default(),
        )
        .unwrap();
        let safety = SafetyStage::new(
            SafetySection {
                max_command_force_n: 9.0,
                ..SafetySection::default()
            },
            Some(Workspace {
                min: Vec3::new(-0.055, -0.055, -0.03),
                max: Vec3::new(0.055, 0.055, 0.07),
            }),
        )
        .expect("valid limits");
        // The plugin's state machine (the plugin itself cannot be linked next to the sim's
        // exported symbols in one binary).
        let strategy =
            Palpation::new(ProbeConfig::default(), Some(ContourConfig::default())).unwrap();
        let targets = [(0.0, 0.0), (0.004, 0.002), (0.018, -0.01), (-0.003, 0.005)]
            .iter()
            .map(|&(x, y)| {
                let (p, n) = world.phantom().surface_at(x, y).unwrap();
                GridCell {
                    u: 0,
                    v: 0,
                    point: Vec3::from(p),
                    normal: Vec3::from(n),
                    valid: 1,
                }
            })
            .collect();
        let state = robot.state().unwrap();
        let input = ControlInput {
            t: state.t,
            dt: 1e-3,
            robot: state,
            force: ForceSample::default(),
        };
        let mut b = Self {
            world,
            robot,
            cell,
            sensing,
            safety,
            strategy,
            input,
            targets,
            next: 0,
            ticks: 0,
        };
        b.begin();
        b
    }

    fn begin(&mut self) {
        let target = self.targets[self.next % self.targets.len()];
        self.next += 1;
        self.safety.begin_palpation(self.input.t);
        self.strategy.begin(&target, &self.input).unwrap();
    }

    /// One control tick: strategy, safety, robot command + step, load cell + compensation.
    fn tick(&mut self) {
        let step = self.strategy.step(&self.input);
        let cmd = match self.safety.filter(&step.command, &self.input) {
            Verdict::Pass(c) => c,
            Verdict::Retract => RobotCommand::hold(),
        };
        if step.status == StrategyStatus::Done {
            self.begin();
            return;
        }
        self.robot.command(&cmd).unwrap();
        let state = self.robot.step(1e-3).unwrap();
        let raw = self.cell.read(state.t).unwrap();
        self.input = ControlInput {
            t: state.t,
            dt: 1e-3,
            robot: state,
            force: self.sensing.apply(&raw, &state.pose.orientation),
        };
        self.ticks += 1;
    }
}

fn control_tick(c: &mut Criterion) {
    let mut b = Bench::new();
    // Warm up over a few palpations so the measured ticks mix every phase.
    for _ in 0..20_000 {
        b.tick();
    }
    assert!(b.next > 2, "palpations finish");
    assert!(b.world.snapshot().unwrap().t > 19.0);
    c.bench_function("control_tick_contour_following_sim_1khz", |bench| {
        bench.iter(|| b.tick())
    });
}

criterion_group!(benches, control_tick);
criterion_main!(benches);
