//! The `coverage` sampler: palpations for reconstruction. It spends palpations where the
//! tumor probably is and where no palpation has been yet, so that contour-following
//! trajectories started from the hits cover the whole tumor surface.
//!
//! Acquisition (maximised over the unvisited valid cells):
//! `a(x) = P(x) · min(1, d(x)/ρ)`, with `P(x) = Φ((μ(x) − k_thres)/σ(x))` the posterior
//! probability that the cell is tumor, `d(x)` the distance to the nearest palpated cell and
//! `ρ` the contour-following footprint radius. It is evaluated as `ln P + ln min(1, d/ρ)` so
//! that it stays informative when every `P` is tiny (before the first hit it then behaves as
//! uncertainty-driven space filling).

use crate::acquisition::{argmax_masked, coverage_novelty, ln_prob_above};
use crate::sampling::{DEFAULT_STIFFNESS_THRESHOLD, GpConfig, GpSamplerCore};
use seebelow_sdk::{
    CellEstimate, Context, GridView, Observation, Plugin, PluginError, PluginResult, Proposal,
    Sampler,
};
use serde::{Deserialize, Serialize};

/// Config of the `coverage` sampler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoverageConfig {
    /// Random palpations before the acquisition takes over. Default 1.
    pub n_initial: u32,
    /// Radius ρ of the surface one contour-following palpation covers (m). Default 0.004.
    pub footprint_radius: f64,
    /// Stiffness threshold k_thres between healthy tissue and tumor (N/m). Default 325.
    pub stiffness_threshold: f64,
    /// Until a reading exceeds the threshold, palpate the cell farthest from every palpated
    /// cell and from the ROI border (greedy maximin search) instead of the acquisition, whose
    /// uncertainty term would otherwise favour the ROI's rim. Default true.
    pub search_phase: bool,
    /// The GP model.
    pub gp: GpConfig,
}

impl Default for CoverageConfig {
    fn default() -> Self {
        CoverageConfig {
            n_initial: 1,
            footprint_radius: 0.004,
            stiffness_threshold: DEFAULT_STIFFNESS_THRESHOLD,
            search_phase: true,
            gp: GpConfig::default(),
        }
    }
}

/// Coverage-driven sampling for reconstruction.
#[derive(Clone, Debug)]
pub struct CoverageSampler {
    rho: f64,
    core: GpSamplerCore,
}

impl Plugin for CoverageSampler {
    type Config = CoverageConfig;
    const NAME: &'static str = "coverage";
    const DESCRIPTION: &'static str =
        "Reconstruction coverage: P(tumor) times novelty w.r.t. the contour-following footprint";
    fn new(config: CoverageConfig, ctx: &Context) -> PluginResult<Self> {
        let rho = config.footprint_radius;
        if !(rho.is_finite() && rho > 0.0) {
            return Err(PluginError::config(
                "footprint_radius",
                format!("must be a finite positive distance (m), got {rho}"),
            ));
        }
        Ok(CoverageSampler {
            rho,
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

impl Sampler for CoverageSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let rho = self.rho;
        self.core.propose(grid, history, |s| {
            let post = s.posterior();
            let h = s.threshold();
            let t = s.tracker();
            let score: Vec<f64> = post
                .mean
                .iter()
                .zip(&post.std)
                .zip(t.nearest_d2())
                .map(|((m, sd), d2)| {
                    ln_prob_above(*m, *sd, h) + coverage_novelty(d2.sqrt(), rho).ln()
                })
                .collect();
            argmax_masked(&score, &post.std, |i| t.is_candidate(i)).map(|i| i as u32)
        })
    }
    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.core.observe(observation)
    }
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.core.estimate(grid)
    }
}
