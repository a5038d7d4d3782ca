//! Sampler plugin `bo-ei`, the paper's sampler (see `docs/samplers.md`): Bayesian
//! optimisation of stiffness with expected improvement. `n_initial` random palpations, then
//! the search phase (greedy maximin until the first reading above the threshold), then EI on
//! normalised stiffness. The GP, its skeleton and the shared keys are `seebelow-gp`'s.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_gp::acquisition::expected_improvement;
use seebelow_gp::sampling::GpSamplerCore;
use seebelow_sdk::check::non_negative;
use seebelow_sdk::{
    CellEstimate, Context, GridView, ModelValue, Observation, Plugin, PluginResult, Proposal,
    Sampler,
};

seebelow_gp::gp_sampler_config! {
    /// Config of the `bo-ei` sampler.
    pub struct BoEiConfig {
        /// Random palpations before EI takes over. Default 10 (as in the paper).
        n_initial: u32 = 10,
        /// Exploration margin ξ of EI, in normalised stiffness units. Default 0.01.
        pub xi: f64 = 0.01,
    }
}

/// GP Bayesian optimisation with expected improvement.
#[derive(Clone, Debug)]
pub struct BoEiSampler {
    /// The exploration margin ξ (normalised units).
    xi: f64,
    core: GpSamplerCore,
}

impl Plugin for BoEiSampler {
    type Config = BoEiConfig;
    const NAME: &'static str = "bo-ei";
    const DESCRIPTION: &'static str =
        "GP Bayesian optimisation of stiffness with expected improvement (the paper's sampler)";
    fn new(config: BoEiConfig, ctx: &Context) -> PluginResult<Self> {
        non_negative("xi", config.xi, "normalised units")?;
        let core = config.core(ctx.seed)?;
        Ok(BoEiSampler {
            xi: config.xi,
            core,
        })
    }
}

impl Sampler for BoEiSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let xi = self.xi;
        self.core.propose(grid, history, |s| {
            s.argmax_normalised(|mean, sd, best| expected_improvement(mean, sd, best, xi))
        })
    }
    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.core.observe(observation)
    }
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.core.estimate(grid)
    }
    fn model(&mut self) -> PluginResult<Vec<ModelValue>> {
        Ok(self.core.model())
    }
}

seebelow_sdk::export_plugins!(sampler: BoEiSampler);
