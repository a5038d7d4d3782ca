//! Sampler plugin `random` (see `docs/samplers.md`): uniform random search over the
//! unvisited valid cells, the paper's baseline. Its estimates are empirical (no model).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use seebelow_gp::sampling::{
    DEFAULT_STIFFNESS_CONTRAST, StiffnessThreshold, Tracker, validate_grid,
};
use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::{
    CellEstimate, Context, GridView, Observation, Plugin, PluginResult, Proposal, Sampler,
};

/// Config of the `random` sampler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct RandomConfig {
    /// Fixed stiffness above which a reading counts as tumor in the estimates (N/m); 0 for
    /// none. Default 0.
    pub stiffness_threshold: f64,
    /// A reading counts as tumor when it exceeds this ratio over healthy tissue's readings
    /// (and their noise, and `stiffness_threshold`); 0 for none. Default 1.1.
    pub stiffness_contrast: f64,
}

impl RandomConfig {
    /// The stiffness threshold `stiffness_threshold` and `stiffness_contrast` set.
    pub fn threshold(&self) -> StiffnessThreshold {
        StiffnessThreshold {
            absolute: self.stiffness_threshold,
            contrast: self.stiffness_contrast,
        }
    }
}

impl Default for RandomConfig {
    fn default() -> Self {
        RandomConfig {
            stiffness_threshold: 0.0,
            stiffness_contrast: DEFAULT_STIFFNESS_CONTRAST,
        }
    }
}

/// Uniform random search.
#[derive(Clone, Debug)]
pub struct RandomSampler {
    cfg: RandomConfig,
    rng: ChaCha8Rng,
    tracker: Tracker,
}

impl Plugin for RandomSampler {
    type Config = RandomConfig;
    const NAME: &'static str = "random";
    const DESCRIPTION: &'static str = "Random search: uniform over the unvisited valid cells";
    fn new(config: RandomConfig, ctx: &Context) -> PluginResult<Self> {
        config
            .threshold()
            .validate("stiffness_threshold", "stiffness_contrast")?;
        Ok(RandomSampler {
            cfg: config,
            rng: ChaCha8Rng::seed_from_u64(ctx.seed),
            tracker: Tracker::new(),
        })
    }
}

impl Sampler for RandomSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        validate_grid(grid, true)?;
        self.tracker.sync(grid, history)?;
        Ok(self
            .tracker
            .random_candidate(&mut self.rng)
            .map_or(Proposal::Exhausted, Proposal::Cell))
    }

    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.tracker.observe(observation)
    }

    /// Empirical estimates: at a palpated cell the mean (and spread) of its readings and the
    /// fraction above the threshold; elsewhere the mean and std of all readings and the
    /// smoothed tumor fraction `(hits + 1)/(n + 2)` (0.5 before any palpation).
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.tracker.sync(grid, &[])?;
        let n_cells = grid.cells.len();
        let mut sum = vec![0.0; n_cells];
        let mut sum2 = vec![0.0; n_cells];
        let mut count = vec![0u32; n_cells];
        let mut above = vec![0u32; n_cells];
        let obs = self.tracker.observations();
        let thr = self.cfg.threshold().value(obs);
        for o in obs {
            let c = o.cell as usize;
            sum[c] += o.stiffness;
            sum2[c] += o.stiffness * o.stiffness;
            count[c] += 1;
            above[c] += u32::from(o.stiffness > thr);
        }
        let n = obs.len() as f64;
        let (gmean, gstd) = if obs.is_empty() {
            (0.0, 0.0)
        } else {
            let m = obs.iter().map(|o| o.stiffness).sum::<f64>() / n;
            let v = obs.iter().map(|o| (o.stiffness - m).powi(2)).sum::<f64>() / n;
            (m, v.sqrt())
        };
        let hits = obs.iter().filter(|o| o.stiffness > thr).count() as f64;
        let prior_p = (hits + 1.0) / (n + 2.0);
        Ok((0..n_cells)
            .map(|c| {
                if count[c] == 0 {
                    CellEstimate {
                        mean: gmean,
                        std: gstd,
                        p_tumor: prior_p,
                    }
                } else {
                    let k = count[c] as f64;
                    let m = sum[c] / k;
                    CellEstimate {
                        mean: m,
                        std: (sum2[c] / k - m * m).max(0.0).sqrt(),
                        p_tumor: above[c] as f64 / k,
                    }
                }
            })
            .collect())
    }
}

seebelow_sdk::export_plugins!(sampler: RandomSampler);
