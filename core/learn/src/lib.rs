//! The learned sampler `rl` (`docs/samplers.md`, "Learned sampler"): per-cell features from
//! the GP posterior and the palpation history ([`features`]), a small scoring policy and its
//! weights file ([`policy`]), and the sampler itself ([`sampler`]). The trainer is
//! `seebelow-train`; the plugin library is `plugins/rl`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod features;
pub mod policy;
pub mod sampler;

pub use features::{Feature, FeatureInputs, FeatureMatrix};
pub use policy::{Policy, PolicyError, PolicySpec, WeightsFile};
pub use sampler::{DEFAULT_WEIGHTS, RlConfig, RlSampler};
