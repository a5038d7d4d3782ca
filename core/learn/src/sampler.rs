//! The `rl` sampler: the GP skeleton shared by the GP samplers (search phase until the first
//! hit), then the policy's argmax over the unvisited valid cells.

use std::path::{Path, PathBuf};

use seebelow_gp::acquisition::argmax_masked;
use seebelow_gp::sampling::{DEFAULT_STIFFNESS_THRESHOLD, GpConfig, GpSamplerCore};
use seebelow_sdk::{
    CellEstimate, Context, GridView, Observation, Plugin, PluginError, PluginResult, Proposal,
    Sampler,
};
use serde::{Deserialize, Serialize};

use crate::features;
use crate::policy::{Policy, PolicySpec};

/// The shipped weights file, relative to the working directory (the repository root).
pub const DEFAULT_WEIGHTS: &str = "plugins/rl/weights/default.toml";

/// Config of the `rl` sampler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RlConfig {
    /// Weights file (TOML, `docs/samplers.md`); a relative path is resolved against the
    /// working directory. Default `plugins/rl/weights/default.toml` (the shipped policy).
    pub weights: String,
    /// An inline policy used instead of the file (the trainer's candidates); absent by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicySpec>,
    /// Random palpations before the policy (or the search phase) takes over. Default 0.
    pub n_initial: u32,
    /// Radius ρ of the surface one contour-following palpation covers (m); the unit of the
    /// distance features. Default 0.004.
    pub footprint_radius: f64,
    /// Stiffness threshold k_thres between healthy tissue and tumor (N/m). Default 325.
    pub stiffness_threshold: f64,
    /// Until a reading exceeds the threshold, palpate the greedy maximin cell (farthest from
    /// palpations and from the ROI border) instead of the policy. Default true.
    pub search_phase: bool,
    /// The GP model.
    pub gp: GpConfig,
}

impl Default for RlConfig {
    fn default() -> Self {
        RlConfig {
            weights: DEFAULT_WEIGHTS.into(),
            policy: None,
            n_initial: 0,
            footprint_radius: 0.004,
            stiffness_threshold: DEFAULT_STIFFNESS_THRESHOLD,
            search_phase: true,
            gp: GpConfig::default(),
        }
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
        seebelow_sdk::check::positive("footprint_radius", rho, "m")?;
        let policy = config.load_policy()?;
        Ok(RlSampler {
            rho,
            policy,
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

impl Sampler for RlSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        let rho = self.rho;
        let policy = &self.policy;
        self.core.propose(grid, history, |s| {
            let m = features::from_surrogate(s, rho);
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
}
