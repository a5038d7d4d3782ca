//! `bo-ei`'s `propose` on `seebelow_gp::fixtures::ProposeBench` (100 × 100 grid, 100
//! observations), with fixed hyper-parameters and with a refit due at every call.

use seebelow_plugin_bo_ei::{BoEiConfig, BoEiSampler};
use seebelow_sdk::{Context, Plugin};

/// `bo-ei` refitting every `refit_every` observations (0: never).
fn bo_ei(refit_every: u32) -> BoEiSampler {
    let mut config = BoEiConfig::default();
    config.gp.refit_every = refit_every;
    BoEiSampler::new(config, &Context::new(1, 0)).unwrap()
}

seebelow_gp::propose_bench!(
    "bo-ei propose 100x100, n=100, fixed hyper" => bo_ei(0),
    "bo-ei propose 100x100, n=100, with refit" => bo_ei(1),
);
