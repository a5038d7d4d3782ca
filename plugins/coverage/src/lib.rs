//! Sampler plugin `coverage` (see `docs/samplers.md`): palpations for reconstruction. It
//! starts contour-following traces where the tumor probably is and no palpation has been yet,
//! so that the traces cover the whole tumor surface, and stops starting traces once they do.
//!
//! Rule, over the unvisited valid cells (`docs/samplers.md` has the reasoning and the numbers):
//! 1. before the first reading above the threshold: greedy maximin search (the cell farthest
//!    from every palpation and from the ROI border);
//! 2. **trace**: among the cells at least `ρ` (the trace footprint radius) from every
//!    palpation whose probability of tumor `P = Φ((μ − k_thres)/σ)` is at least
//!    `start_min_p`, the one of largest `P`;
//! 3. **explore**, once no such cell is left (the probable tumor is covered, and a further
//!    trace would only add points past its edge, which costs precision): greedy maximin among
//!    the cells at least `explore_clearance` from every hit, i.e. look for another tumor away
//!    from the known one; failing that, greedy maximin over all candidates.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_gp::acquisition::{argmax_masked, prob_above};
use seebelow_gp::sampling::{GpSamplerCore, Tracker};
use seebelow_sdk::check::{positive, probability};
use seebelow_sdk::{
    CellEstimate, Context, GridInfo, GridView, ModelValue, Observation, Plugin, PluginResult,
    Proposal, Sampler,
};

seebelow_gp::gp_sampler_config! {
    /// Config of the `coverage` sampler.
    pub struct CoverageConfig {
        /// Random palpations before the rule takes over. Default 1.
        n_initial: u32 = 1,
        /// Radius ρ of the surface one contour-following trace covers (m): traces start at
        /// least this far from every palpation. Default 0.004.
        pub footprint_radius: f64 = 0.004,
        /// Smallest probability of tumor of a cell where a trace is started. In (0, 1].
        /// Default 0.5.
        pub start_min_p: f64 = 0.5,
        /// Smallest distance from every hit of a cell palpated while exploring (m). Default
        /// 0.008.
        pub explore_clearance: f64 = 0.008,
    }
}

/// Coverage-driven sampling for reconstruction.
#[derive(Clone, Debug)]
pub struct CoverageSampler {
    rho: f64,
    start_min_p: f64,
    clearance: f64,
    core: GpSamplerCore,
}

impl Plugin for CoverageSampler {
    type Config = CoverageConfig;
    const NAME: &'static str = "coverage";
    const DESCRIPTION: &'static str = "Reconstruction coverage: one contour-following trace per footprint of probable tumor, then explore";
    fn new(config: CoverageConfig, ctx: &Context) -> PluginResult<Self> {
        positive("footprint_radius", config.footprint_radius, "m")?;
        positive("explore_clearance", config.explore_clearance, "m")?;
        probability("start_min_p", config.start_min_p)?;
        Ok(CoverageSampler {
            rho: config.footprint_radius,
            start_min_p: config.start_min_p,
            clearance: config.explore_clearance,
            core: config.core(ctx.seed)?,
        })
    }
}

impl Sampler for CoverageSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let (rho, start_min_p, clearance) = (self.rho, self.start_min_p, self.clearance);
        self.core.propose(grid, history, |s| {
            let t = s.tracker();
            let info = t.info()?;
            let post = s.posterior();
            let h = s.threshold();
            let p: Vec<f64> = post
                .mean
                .iter()
                .zip(&post.std)
                .map(|(m, sd)| prob_above(*m, *sd, h))
                .collect();
            let d2 = t.nearest_d2();
            // Lattice distances are exact multiples of the spacing: allow for rounding.
            let rho2 = rho * rho * (1.0 - 1e-9);
            let trace = argmax_masked(&p, &post.std, |i| {
                t.is_candidate(i) && p[i] >= start_min_p && d2[i] >= rho2
            });
            if let Some(c) = trace {
                return Some(c as u32);
            }
            let hit_d2 = hit_distance2(t, &info);
            let spread: Vec<f64> = d2
                .iter()
                .zip(t.border_d2())
                .map(|(a, b)| a.min(*b))
                .collect();
            let clear2 = clearance * clearance * (1.0 - 1e-9);
            argmax_masked(&spread, &post.std, |i| {
                t.is_candidate(i) && hit_d2[i] >= clear2
            })
            .or_else(|| argmax_masked(&spread, &post.std, |i| t.is_candidate(i)))
            .map(|i| i as u32)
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

/// Squared distance (m²) from each cell to the nearest palpation classified as a hit
/// (`inf` before any hit).
pub fn hit_distance2(t: &Tracker, info: &GridInfo) -> Vec<f64> {
    let hits: Vec<(f64, f64)> = t
        .observations()
        .iter()
        .filter(|o| o.hit != 0)
        .map(|o| {
            let (u, v) = info.uv(o.cell);
            (u as f64 * info.dx, v as f64 * info.dy)
        })
        .collect();
    (0..info.len() as u32)
        .map(|j| {
            let (u, v) = info.uv(j);
            let (x, y) = (u as f64 * info.dx, v as f64 * info.dy);
            hits.iter()
                .map(|(a, b)| (a - x) * (a - x) + (b - y) * (b - y))
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

seebelow_sdk::export_plugins!(sampler: CoverageSampler);
