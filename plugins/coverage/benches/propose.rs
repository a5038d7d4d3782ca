//! `coverage`'s `propose` on `seebelow_gp::fixtures::ProposeBench` (100 × 100 grid, 100
//! observations), with fixed hyper-parameters.

use seebelow_plugin_coverage::{CoverageConfig, CoverageSampler};
use seebelow_sdk::{Context, Plugin};

seebelow_gp::propose_bench!(
    "coverage propose 100x100, n=100, fixed hyper" => {
        let mut config = CoverageConfig::default();
        config.gp.refit_every = 0;
        CoverageSampler::new(config, &Context::new(1, 0)).unwrap()
    }
);
