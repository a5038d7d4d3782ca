//! `discrete`: the paper's discrete probing strategy.
//!
//! Each palpation moves above the target cell along its normal, turns the probe to `−n`,
//! descends to first contact (force threshold), indents until `f_z ≥ f_thres` or
//! `d_z ≥ max_displacement_m`, retracts and reports the [`Observation`]: stiffness
//! `k = f_z / d_z`, the tumor test `f_z > f_thres ∧ d_z < d_thres`, the contact and deepest
//! points, the largest force, the displacement and the duration. It emits no waypoints: the
//! runtime takes a hit's reconstruction point from `Observation.deepest`.
//!
//! The state machine and control laws are `seebelow_control::palpation`; parameters and
//! equations are in `docs/control.md`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_control::ControlError;
use seebelow_control::palpation::{CommandOutput, Palpation, ProbeConfig};
use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

/// Config of [`Discrete`]: the `[strategy.probe]` table.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct DiscreteConfig {
    /// How the control laws reach the robot: `"wrench"` (a force computed every tick) or
    /// `"impedance"` (equilibrium, stiffness and damping for the robot's own controller).
    pub command_mode: CommandOutput,
    /// Probing parameters.
    pub probe: ProbeConfig,
}

/// The discrete probing strategy.
pub struct Discrete {
    palpation: Palpation,
}

/// A control-stage error as a plugin error (config errors keep their key).
pub fn plugin_error(e: ControlError) -> PluginError {
    match e {
        ControlError::Config { key, message } => PluginError::config(key, message),
        ControlError::Input(m) => PluginError::input(m),
    }
}

impl Plugin for Discrete {
    type Config = DiscreteConfig;
    const NAME: &'static str = "discrete";
    const DESCRIPTION: &'static str =
        "Discrete probing: indent along the normal to the force threshold, report stiffness";
    fn new(config: Self::Config, ctx: &Context) -> PluginResult<Self> {
        config
            .probe
            .validate_for(&ctx.safety)
            .map_err(plugin_error)?;
        Ok(Self {
            palpation: Palpation::new(config.probe, None)
                .map_err(plugin_error)?
                .with_output(config.command_mode),
        })
    }
}

impl PalpationStrategy for Discrete {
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

seebelow_sdk::export_plugins!(strategy: Discrete);
