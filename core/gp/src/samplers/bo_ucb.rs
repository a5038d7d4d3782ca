//! The `bo-ucb` sampler: Bayesian optimisation of stiffness with the upper confidence
//! bound `μ + √β σ` on normalised stiffness.

use crate::acquisition::{argmax_masked, upper_confidence_bound};
use crate::sampling::{DEFAULT_STIFFNESS_THRESHOLD, GpConfig, GpSamplerCore};
use seebelow_sdk::{
    CellEstimate, Context, GridView, Observation, Plugin, PluginError, PluginResult, Proposal,
    Sampler,
};
use serde::{Deserialize, Serialize};

/// Config of the `bo-ucb` sampler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoUcbConfig {
    /// Random palpations before UCB takes over. Default 1.
    pub n_initial: u32,
    /// Exploration weight β (UCB = μ + √β σ, normalised units). Default 4.
    pub beta: f64,
    /// Stiffness threshold for tumor (N/m), used by the estimates. Default 325.
    pub stiffness_threshold: f64,
    /// Until a reading exceeds the threshold, palpate the cell farthest from every palpated
    /// cell and from the ROI border (greedy maximin search) instead of the acquisition, whose
    /// uncertainty term would otherwise favour the ROI's rim. Default true.
    pub search_phase: bool,
    /// The GP model.
    pub gp: GpConfig,
}

impl Default for BoUcbConfig {
    fn default() -> Self {
        BoUcbConfig {
            n_initial: 1,
            beta: 4.0,
            stiffness_threshold: DEFAULT_STIFFNESS_THRESHOLD,
            search_phase: true,
            gp: GpConfig::default(),
        }
    }
}

/// GP Bayesian optimisation with the upper confidence bound.
#[derive(Clone, Debug)]
pub struct BoUcbSampler {
    beta: f64,
    core: GpSamplerCore,
}

impl Plugin for BoUcbSampler {
    type Config = BoUcbConfig;
    const NAME: &'static str = "bo-ucb";
    const DESCRIPTION: &'static str =
        "GP Bayesian optimisation of stiffness with the upper confidence bound";
    fn new(config: BoUcbConfig, ctx: &Context) -> PluginResult<Self> {
        if !(config.beta.is_finite() && config.beta >= 0.0) {
            return Err(PluginError::config(
                "beta",
                format!("must be finite and >= 0, got {}", config.beta),
            ));
        }
        Ok(BoUcbSampler {
            beta: config.beta,
            core: GpSamplerCore::new(
                config.gp,
                config.stiffness_threshold,
                config.n_initial,
                config.search_phase,
                ctx.seed,
            )?,
        })
    }
}

impl Sampler for BoUcbSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let beta = self.beta;
        self.core.propose(grid, history, |s| {
            let (mean, var, _) = s.posterior_normalised();
            let sigma: Vec<f64> = var.iter().map(|v| v.sqrt()).collect();
            let ucb: Vec<f64> = mean
                .iter()
                .zip(&sigma)
                .map(|(m, sd)| upper_confidence_bound(*m, *sd, beta))
                .collect();
            let t = s.tracker();
            argmax_masked(&ucb, &sigma, |i| t.is_candidate(i)).map(|i| i as u32)
        })
    }
    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.core.observe(observation)
    }
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.core.estimate(grid)
    }
}
