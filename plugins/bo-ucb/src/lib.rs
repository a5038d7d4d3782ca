//! Sampler plugin `bo-ucb` (see `docs/samplers.md`): Bayesian optimisation of stiffness with
//! the upper confidence bound `μ + √β σ` on normalised stiffness, after the initial design and
//! the search phase of the GP skeleton (`seebelow-gp`).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_gp::acquisition::upper_confidence_bound;
use seebelow_gp::sampling::GpSamplerCore;
use seebelow_sdk::check::non_negative;
use seebelow_sdk::{
    CellEstimate, Context, GridView, ModelValue, Observation, Plugin, PluginResult, Proposal,
    Sampler,
};

seebelow_gp::gp_sampler_config! {
    /// Config of the `bo-ucb` sampler.
    pub struct BoUcbConfig {
        /// Random palpations before UCB takes over. Default 1.
        n_initial: u32 = 1,
        /// Exploration weight β (UCB = μ + √β σ, normalised units). Default 4.
        pub beta: f64 = 4.0,
    }
}

/// GP Bayesian optimisation with the upper confidence bound.
#[derive(Clone, Debug)]
pub struct BoUcbSampler {
    /// The exploration weight β (normalised units).
    beta: f64,
    core: GpSamplerCore,
}

impl Plugin for BoUcbSampler {
    type Config = BoUcbConfig;
    const NAME: &'static str = "bo-ucb";
    const DESCRIPTION: &'static str =
        "GP Bayesian optimisation of stiffness with the upper confidence bound";
    fn new(config: BoUcbConfig, ctx: &Context) -> PluginResult<Self> {
        non_negative("beta", config.beta, "normalised units")?;
        let core = config.core(ctx.seed)?;
        Ok(BoUcbSampler {
            beta: config.beta,
            core,
        })
    }
}

impl Sampler for BoUcbSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let beta = self.beta;
        self.core.propose(grid, history, |s| {
            s.argmax_normalised(|mean, sd, _best| upper_confidence_bound(mean, sd, beta))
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

seebelow_sdk::export_plugins!(sampler: BoUcbSampler);
