//! The `bo-ei` sampler: Bayesian optimisation of stiffness with expected improvement, the
//! paper's sampler: `n_initial` random palpations, then EI on normalised stiffness.

use crate::acquisition::{argmax_masked, expected_improvement};
use crate::sampling::{DEFAULT_STIFFNESS_THRESHOLD, GpConfig, GpSamplerCore};
use seebelow_sdk::{
    CellEstimate, Context, GridView, Observation, Plugin, PluginError, PluginResult, Proposal,
    Sampler,
};
use serde::{Deserialize, Serialize};

/// Config of the `bo-ei` sampler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoEiConfig {
    /// Random palpations before EI takes over. Default 10 (as in the paper).
    pub n_initial: u32,
    /// Exploration margin ξ of EI, in normalised stiffness units. Default 0.01.
    pub xi: f64,
    /// Stiffness threshold for tumor (N/m), used by the estimates. Default 325.
    pub stiffness_threshold: f64,
    /// Until a reading exceeds the threshold, palpate the cell farthest from every palpated
    /// cell and from the ROI border (greedy maximin search) instead of the acquisition, whose
    /// uncertainty term would otherwise favour the ROI's rim. Default true.
    pub search_phase: bool,
    /// The GP model.
    pub gp: GpConfig,
}

impl Default for BoEiConfig {
    fn default() -> Self {
        BoEiConfig {
            n_initial: 10,
            xi: 0.01,
            stiffness_threshold: DEFAULT_STIFFNESS_THRESHOLD,
            search_phase: true,
            gp: GpConfig::default(),
        }
    }
}

/// GP Bayesian optimisation with expected improvement.
#[derive(Clone, Debug)]
pub struct BoEiSampler {
    xi: f64,
    core: GpSamplerCore,
}

impl Plugin for BoEiSampler {
    type Config = BoEiConfig;
    const NAME: &'static str = "bo-ei";
    const DESCRIPTION: &'static str =
        "GP Bayesian optimisation of stiffness with expected improvement (the paper's sampler)";
    fn new(config: BoEiConfig, ctx: &Context) -> PluginResult<Self> {
        if !(config.xi.is_finite() && config.xi >= 0.0) {
            return Err(PluginError::config(
                "xi",
                format!("must be finite and >= 0, got {}", config.xi),
            ));
        }
        Ok(BoEiSampler {
            xi: config.xi,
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

impl Sampler for BoEiSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let xi = self.xi;
        self.core.propose(grid, history, |s| {
            let (mean, var, best) = s.posterior_normalised();
            let sigma: Vec<f64> = var.iter().map(|v| v.sqrt()).collect();
            let ei: Vec<f64> = mean
                .iter()
                .zip(&sigma)
                .map(|(m, sd)| expected_improvement(*m, *sd, best, xi))
                .collect();
            let t = s.tracker();
            argmax_masked(&ei, &sigma, |i| t.is_candidate(i)).map(|i| i as u32)
        })
    }
    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.core.observe(observation)
    }
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.core.estimate(grid)
    }
}
