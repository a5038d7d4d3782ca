//! Sampler plugin `rl` (see `docs/samplers.md`, "Learned sampler"). The implementation lives in
//! [`seebelow_learn`], so the trainer and the tests can use it directly; this crate is the
//! loadable plugin library. The shipped policy is `plugins/rl/weights/default.toml`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub use seebelow_learn::{RlConfig, RlSampler};

seebelow_sdk::export_plugins!(sampler: RlSampler);
