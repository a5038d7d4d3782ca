//! `lse`'s `propose` on `seebelow_gp::fixtures::ProposeBench` (100 × 100 grid, 100
//! observations), with fixed hyper-parameters.

use seebelow_plugin_lse::{LseConfig, LseSampler};
use seebelow_sdk::{Context, Plugin};

fn fixed() -> LseSampler {
    let mut config = LseConfig::default();
    config.gp.refit_every = 0;
    LseSampler::new(config, &Context::new(1, 0)).unwrap()
}

seebelow_gp::propose_bench!("lse propose 100x100, n=100, fixed hyper" => fixed());
