//! Sampler plugin `coverage` (see `docs/samplers.md`). The implementation lives in
//! [`seebelow_gp::samplers::coverage`], so that several samplers can be linked into one test or
//! benchmark binary; this crate is the loadable plugin library.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub use seebelow_gp::samplers::coverage::{CoverageConfig, CoverageSampler};

seebelow_sdk::export_plugins!(sampler: CoverageSampler);
