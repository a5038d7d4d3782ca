//! The machinery of the learned sampler `rl` (`docs/samplers.md`, "Learned sampler"): per-cell
//! features from the GP posterior and the palpation history ([`features`]), and a small
//! scoring policy with its weights file ([`policy`]). The sampler itself is the plugin crate
//! `plugins/rl`; the trainer is `seebelow-train`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod features;
pub mod policy;

pub use features::{Feature, FeatureInputs, FeatureMatrix};
pub use policy::{Policy, PolicyError, PolicySpec, WeightsFile};
