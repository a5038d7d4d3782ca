//! Sampler plugin `rl` (see `docs/samplers.md`, "Learned sampler"): the GP skeleton shared by
//! the GP samplers (`seebelow-gp`: initial design, search phase until the first hit), then the
//! argmax of a learned policy over the unvisited valid cells. The features and the policy are
//! `seebelow-learn`'s (the trainer, `seebelow-train`, uses them too); the shipped policy is
//! `plugins/rl/weights/default.toml`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use std::path::{Path, PathBuf};

use seebelow_gp::acquisition::argmax_masked;
use seebelow_gp::sampling::GpSamplerCore;
use seebelow_learn::features::from_surrogate;
use seebelow_learn::{Policy, PolicySpec};
use seebelow_sdk::check::positive;
use seebelow_sdk::{
    CellEstimate, Context, GridView, ModelValue, Observation, Plugin, PluginError, PluginResult,
    Proposal, Sampler,
};

/// The shipped weights file, relative to the working directory (the repository root).
pub const DEFAULT_WEIGHTS: &str = "plugins/rl/weights/default.toml";

seebelow_gp::gp_sampler_config! {
    /// Config of the `rl` sampler.
    pub struct RlConfig {
        /// Random palpations before the policy (or the search phase) takes over. Default 0.
        n_initial: u32 = 0,
        /// Weights file (TOML, `docs/samplers.md`); a relative path is resolved against the
        /// working directory. Default `plugins/rl/weights/default.toml` (the shipped policy).
        pub weights: String = DEFAULT_WEIGHTS.into(),
        /// An inline policy used instead of the file (the trainer's candidates); absent by
        /// default.
        #[serde(skip_serializing_if = "Option::is_none")]
        pub policy: Option<PolicySpec> = None,
        /// Radius ρ of the surface one contour-following palpation covers (m); the unit of the
        /// distance features. Default 0.004.
        pub footprint_radius: f64 = 0.004,
    }
}

impl RlConfig {
    /// The weights file as resolved (relative paths against the working directory).
    pub fn weights_path(&self) -> PathBuf {
        let p = Path::new(&self.weights);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p))
        }
    }

    /// The policy: the inline one when given, else the weights file's.
    pub fn load_policy(&self) -> PluginResult<Policy> {
        match &self.policy {
            Some(spec) => Policy::from_spec(spec, "inline `policy` table")
                .map_err(|e| PluginError::config("policy", e.to_string())),
            None => {
                if self.weights.is_empty() {
                    return Err(PluginError::config(
                        "weights",
                        "is empty: name a weights file (the shipped one is plugins/rl/weights/default.toml)",
                    ));
                }
                Policy::load(&self.weights_path())
                    .map_err(|e| PluginError::config("weights", e.to_string()))
            }
        }
    }
}

/// The learned sampler.
#[derive(Clone, Debug)]
pub struct RlSampler {
    rho: f64,
    policy: Policy,
    core: GpSamplerCore,
}

impl RlSampler {
    /// The policy in use.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
}

impl Plugin for RlSampler {
    type Config = RlConfig;
    const NAME: &'static str = "rl";
    const DESCRIPTION: &'static str =
        "Learned: a policy trained in the simulator scores each cell from GP and coverage features";
    fn new(config: RlConfig, ctx: &Context) -> PluginResult<Self> {
        let rho = config.footprint_radius;
        positive("footprint_radius", rho, "m")?;
        let policy = config.load_policy()?;
        Ok(RlSampler {
            rho,
            policy,
            core: config.core(ctx.seed)?,
        })
    }
}

impl Sampler for RlSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let rho = self.rho;
        let policy = &self.policy;
        self.core.propose(grid, history, |s| {
            let m = from_surrogate(s, rho);
            let score = policy.score_all(&m);
            let post = s.posterior();
            let t = s.tracker();
            argmax_masked(&score, &post.std, |i| t.is_candidate(i)).map(|i| i as u32)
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

seebelow_sdk::export_plugins!(sampler: RlSampler);
