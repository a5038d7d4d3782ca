//! `mock-bad-strategy`: a palpation strategy that misbehaves on purpose, to test the runtime's
//! safety stage. It flies the tip toward the target cell with a plain PD, then, `after_s` into
//! the palpation, does what `behaviour` says:
//!
//! * `huge-force`: commands `force_n` newtons straight into the tissue along the tool axis;
//! * `leave-workspace`: commands `force_n` newtons sideways (base +x);
//! * `nan`: returns a NaN command;
//! * `zero-quaternion`: commands an all-zero orientation (finite, but no rotation);
//! * `non-unit-quaternion`: commands an orientation of norm √2;
//! * `stall`: sleeps `stall_s` seconds of wall time inside one tick, then behaves;
//! * `error`: returns an error from `step`;
//! * `never-done`: holds the tip above the cell and never reports done;
//! * `deep-pose`: commands a pose target `depth_m` below the cell, which the robot's own
//!   position controller drives into the tissue (no wrench, so f_adm does not bound it: only
//!   the hard force limit does).
//!
//! It reports done after `duration_s` (except `never-done`), with a finite observation.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

/// What to do wrong.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", rename_all = "kebab-case")]
pub enum Behaviour {
    /// Push `force_n` into the tissue.
    #[default]
    HugeForce,
    /// Push `force_n` sideways.
    LeaveWorkspace,
    /// Return NaN commands.
    Nan,
    /// Command the orientation (0, 0, 0, 0).
    ZeroQuaternion,
    /// Command the orientation (1, 1, 0, 0), norm √2.
    NonUnitQuaternion,
    /// Sleep inside a tick.
    Stall,
    /// Fail in `step`.
    Error,
    /// Never finish.
    NeverDone,
    /// Command a pose target deep in the tissue.
    DeepPose,
}

/// Config of [`BadStrategy`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct BadConfig {
    /// The misbehaviour.
    pub behaviour: Behaviour,
    /// Time into the palpation at which it starts (s).
    pub after_s: f64,
    /// Force of `huge-force` and `leave-workspace` (N).
    pub force_n: f64,
    /// Wall time slept by `stall` (s).
    pub stall_s: f64,
    /// Length of a palpation (s).
    pub duration_s: f64,
    /// Height above the cell the PD flies to before misbehaving (m).
    pub hover_m: f64,
    /// Depth below the cell of the `deep-pose` target (m).
    pub depth_m: f64,
}

impl Default for BadConfig {
    fn default() -> Self {
        Self {
            behaviour: Behaviour::HugeForce,
            after_s: 1.0,
            force_n: 1000.0,
            stall_s: 0.5,
            duration_s: 3.0,
            hover_m: 0.01,
            depth_m: 0.02,
        }
    }
}

/// The misbehaving strategy.
pub struct BadStrategy {
    cfg: BadConfig,
    target: Vec3,
    t0: f64,
    t: f64,
    stalled: bool,
}

impl Plugin for BadStrategy {
    type Config = BadConfig;
    const NAME: &'static str = "mock-bad-strategy";
    const DESCRIPTION: &'static str =
        "Misbehaving strategy (huge forces, NaN, stalls, leaving the workspace) for safety tests";
    fn new(cfg: Self::Config, _: &Context) -> PluginResult<Self> {
        if !(cfg.after_s >= 0.0 && cfg.duration_s > 0.0 && cfg.stall_s >= 0.0) {
            return Err(PluginError::config(
                "after_s",
                "after_s, stall_s must be ≥ 0 and duration_s > 0",
            ));
        }
        Ok(Self {
            cfg,
            target: Vec3::ZERO,
            t0: 0.0,
            t: 0.0,
            stalled: false,
        })
    }
}

/// The probe pointing straight down (tool z = −base z).
const DOWN: Quat = Quat {
    w: 0.0,
    x: 1.0,
    y: 0.0,
    z: 0.0,
};

impl PalpationStrategy for BadStrategy {
    fn modes(&self) -> ModeSet {
        ModeSet::of(&[CommandMode::Wrench, CommandMode::Pose])
    }
    fn begin(&mut self, target: &GridCell, input: &ControlInput) -> PluginResult<()> {
        self.target = target.point;
        self.t0 = input.t;
        self.t = input.t;
        self.stalled = false;
        Ok(())
    }
    fn step(&mut self, input: &ControlInput) -> PluginResult<StrategyStep> {
        self.t = input.t;
        let tp = input.t - self.t0;
        let p = input.robot.pose.position;
        let v = input.robot.twist.linear;
        let goal = Vec3::new(
            self.target.x,
            self.target.y,
            self.target.z + self.cfg.hover_m,
        );
        // A well-damped PD to hover above the cell (kp 400 N/m, kd 60 N·s/m).
        let pd = Vec3::new(
            400.0 * (goal.x - p.x) - 60.0 * v.x,
            400.0 * (goal.y - p.y) - 60.0 * v.y,
            400.0 * (goal.z - p.z) - 60.0 * v.z,
        );
        let bad = tp >= self.cfg.after_s;
        let f = self.cfg.force_n;
        let force = match (bad, self.cfg.behaviour) {
            (true, Behaviour::HugeForce) => Vec3::new(0.0, 0.0, -f),
            (true, Behaviour::LeaveWorkspace) => Vec3::new(f, 0.0, 0.0),
            (true, Behaviour::Nan) => Vec3::new(f64::NAN, 0.0, 0.0),
            (true, Behaviour::Error) => {
                return Err(PluginError::new("mock-bad-strategy: injected error"));
            }
            (true, Behaviour::Stall) if !self.stalled => {
                self.stalled = true;
                std::thread::sleep(std::time::Duration::from_secs_f64(self.cfg.stall_s));
                pd
            }
            _ => pd,
        };
        let done = self.cfg.behaviour != Behaviour::NeverDone && tp >= self.cfg.duration_s;
        let command = match (bad, self.cfg.behaviour) {
            (true, Behaviour::DeepPose) => RobotCommand::pose(Pose {
                position: Vec3::new(
                    self.target.x,
                    self.target.y,
                    self.target.z - self.cfg.depth_m,
                ),
                orientation: DOWN,
            }),
            (true, Behaviour::ZeroQuaternion) => RobotCommand::wrench(
                force,
                Quat {
                    w: 0.0,
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                },
            ),
            (true, Behaviour::NonUnitQuaternion) => RobotCommand::wrench(
                force,
                Quat {
                    w: 1.0,
                    x: 1.0,
                    y: 0.0,
                    z: 0.0,
                },
            ),
            _ => RobotCommand::wrench(force, DOWN),
        };
        Ok(StrategyStep {
            command,
            status: if done {
                StrategyStatus::Done
            } else {
                StrategyStatus::Running
            },
            emit_waypoint: 0,
            waypoint: Vec3::ZERO,
        })
    }
    fn outcome(&mut self) -> PluginResult<Observation> {
        Ok(Observation {
            contact: self.target,
            deepest: self.target,
            duration: self.t - self.t0,
            ..Default::default()
        })
    }
}

seebelow_sdk::export_plugins!(strategy: BadStrategy);
