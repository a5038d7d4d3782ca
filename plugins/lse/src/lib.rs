//! Sampler plugin `lse` (see `docs/samplers.md`): level-set estimation (Gotovos et al., IJCAI
//! 2013) of the region where stiffness exceeds the tumor threshold. It targets the tumor's
//! boundary rather than its stiffest point.
//!
//! Each cell keeps a confidence interval `C_t = C_{t−1} ∩ [μ − √β σ, μ + √β σ]` (N/m; reset
//! when the hyper-parameters or the threshold change). A cell is classified above the
//! threshold `h` when `lo + ε > h`, below when `hi − ε ≤ h`; the next palpation is the
//! unvisited unclassified cell of largest ambiguity `min(hi − h, h − lo)` (the unvisited cell
//! of largest ambiguity when every unvisited cell is classified).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_gp::acquisition::{LevelClass, argmax_masked, lse_ambiguity, lse_classify};
use seebelow_gp::sampling::{GpSamplerCore, Surrogate};
use seebelow_sdk::check::non_negative;
use seebelow_sdk::{
    CellEstimate, Context, GridView, ModelValue, Observation, Plugin, PluginResult, Proposal,
    Sampler,
};

seebelow_gp::gp_sampler_config! {
    /// Config of the `lse` sampler.
    pub struct LseConfig {
        /// Random palpations before LSE takes over. Default 1.
        n_initial: u32 = 1,
        /// Confidence width β: intervals are μ ± √β σ. Default 9 (√β = 3, as in Gotovos et
        /// al.).
        pub beta: f64 = 9.0,
        /// Classification accuracy ε (N/m). Default 25.
        pub epsilon: f64 = 25.0,
    }
}

/// Per-cell intervals and classes.
#[derive(Clone, Debug, Default)]
struct LseState {
    generation: u64,
    threshold: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    class: Vec<LevelClass>,
}

impl LseState {
    #[allow(clippy::needless_range_loop)]
    fn choose(&mut self, s: &Surrogate, beta: f64, eps: f64) -> Option<u32> {
        let post = s.posterior();
        let n = post.mean.len();
        let h = s.threshold();
        // A new model, or a new threshold (healthy readings move it), invalidates every
        // classification made so far.
        if self.generation != s.generation() || self.threshold != h || self.lo.len() != n {
            self.generation = s.generation();
            self.threshold = h;
            self.lo = vec![f64::NEG_INFINITY; n];
            self.hi = vec![f64::INFINITY; n];
            self.class = vec![LevelClass::Unclassified; n];
        }
        let w = beta.sqrt();
        let mut amb = vec![0.0; n];
        for j in 0..n {
            let (qlo, qhi) = (
                post.mean[j] - w * post.std[j],
                post.mean[j] + w * post.std[j],
            );
            let (mut lo, mut hi) = (self.lo[j].max(qlo), self.hi[j].min(qhi));
            if lo > hi {
                (lo, hi) = (qlo, qhi);
            }
            self.lo[j] = lo;
            self.hi[j] = hi;
            if self.class[j] == LevelClass::Unclassified {
                self.class[j] = lse_classify(lo, hi, h, eps);
            }
            amb[j] = lse_ambiguity(lo, hi, h);
        }
        let t = s.tracker();
        argmax_masked(&amb, &post.std, |i| {
            t.is_candidate(i) && self.class[i] == LevelClass::Unclassified
        })
        .or_else(|| argmax_masked(&amb, &post.std, |i| t.is_candidate(i)))
        .map(|i| i as u32)
    }
}

/// Level-set estimation of the tumor region.
#[derive(Clone, Debug)]
pub struct LseSampler {
    beta: f64,
    epsilon: f64,
    state: LseState,
    core: GpSamplerCore,
}

impl Plugin for LseSampler {
    type Config = LseConfig;
    const NAME: &'static str = "lse";
    const DESCRIPTION: &'static str =
        "Level-set estimation: palpates the most ambiguous cell about the tumor threshold";
    fn new(config: LseConfig, ctx: &Context) -> PluginResult<Self> {
        non_negative("beta", config.beta, "normalised units")?;
        non_negative("epsilon", config.epsilon, "N/m")?;
        Ok(LseSampler {
            beta: config.beta,
            epsilon: config.epsilon,
            state: LseState::default(),
            core: config.core(ctx.seed)?,
        })
    }
}

impl Sampler for LseSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let (beta, eps) = (self.beta, self.epsilon);
        let state = &mut self.state;
        self.core
            .propose(grid, history, |s| state.choose(s, beta, eps))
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

seebelow_sdk::export_plugins!(sampler: LseSampler);
