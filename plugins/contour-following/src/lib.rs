//! `contour-following`: discrete probing, then contour following along the tumor.
//!
//! A palpation probes like `discrete`. After a hit (`f_z > f_thres ∧ d_z < d_thres`) it
//! switches to the contact-safe impedance law `f = K_p·e + K_d·ė` (pose error clamped to
//! `E_thres`, so `|f| ≤ f_adm = K_p·E_thres + 2·K_d·E_thres/T`) with the desired position
//! `p_d = p(t) + Δp_xy(t) − push·n` updated at 80 Hz, where `Δp_xy` is the paper's
//! minimum-jerk oscillation along the cell's x and y axes. It stops at the tumor–muscle
//! boundary (`d_z > d_thres ∧ f_z < f_thres`) or on the timeout, then retracts. It emits the
//! trace's tip positions as waypoints (80 Hz, from the end of the indentation to the end of the
//! trace); those are the palpation's reconstruction points. Non-hits behave like `discrete`.
//!
//! The state machine and control laws are `seebelow_control::palpation`; parameters and
//! equations are in `docs/control.md`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_control::ControlError;
use seebelow_control::palpation::{CommandOutput, ContourConfig, Palpation, ProbeConfig};
use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

/// Config of [`ContourFollowing`]: the `[strategy.probe]` and `[strategy.contour]` tables.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct ContourFollowingConfig {
    /// How the control laws reach the robot: `"wrench"` (a force computed every tick) or
    /// `"impedance"` (equilibrium, stiffness and damping for the robot's own controller).
    pub command_mode: CommandOutput,
    /// Probing parameters.
    pub probe: ProbeConfig,
    /// Contour-following parameters.
    pub contour: ContourConfig,
}

/// The contour-following strategy.
pub struct ContourFollowing {
    palpation: Palpation,
}

fn plugin_error(e: ControlError) -> PluginError {
    match e {
        ControlError::Config { key, message } => PluginError::config(key, message),
        ControlError::Input(m) => PluginError::input(m),
    }
}

impl ContourFollowing {
    /// The palpation state machine (for tests and benchmarks).
    pub fn palpation(&self) -> &Palpation {
        &self.palpation
    }
}

impl Plugin for ContourFollowing {
    type Config = ContourFollowingConfig;
    const NAME: &'static str = "contour-following";
    const DESCRIPTION: &'static str =
        "Probing, then impedance-controlled contour following to the tumor-muscle boundary";
    fn new(config: Self::Config, ctx: &Context) -> PluginResult<Self> {
        config
            .probe
            .validate_for(&ctx.safety)
            .map_err(plugin_error)?;
        Ok(Self {
            palpation: Palpation::new(config.probe, Some(config.contour))
                .map_err(plugin_error)?
                .with_output(config.command_mode),
        })
    }
}

impl PalpationStrategy for ContourFollowing {
    fn modes(&self) -> ModeSet {
        self.palpation.output().modes()
    }
    fn begin(&mut self, target: &GridCell, input: &ControlInput) -> PluginResult<()> {
        self.palpation.begin(target, input).map_err(plugin_error)
    }
    fn step(&mut self, input: &ControlInput) -> PluginResult<StrategyStep> {
        Ok(self.palpation.step(input))
    }
    fn outcome(&mut self) -> PluginResult<Observation> {
        Ok(self.palpation.outcome())
    }
}

seebelow_sdk::export_plugins!(strategy: ContourFollowing);
