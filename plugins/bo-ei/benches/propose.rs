//! `bo-ei`'s `propose` on `seebelow_gp::fixtures::ProposeBench` (100 × 100 grid, 100
//! observations), with fixed hyper-parameters and with a refit due.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use seebelow_gp::fixtures::ProposeBench;
use seebelow_gp::sampling::GpConfig;
use seebelow_plugin_bo_ei::{BoEiConfig, BoEiSampler};
use seebelow_sdk::{Context, Plugin};
use std::hint::black_box;

fn propose(c: &mut Criterion) {
    let bench = ProposeBench::default();
    for (label, refit_every) in [("fixed hyper", 0), ("with refit", 1)] {
        let gp = GpConfig {
            refit_every,
            ..GpConfig::default()
        };
        let config = BoEiConfig {
            gp,
            ..BoEiConfig::default()
        };
        let s = BoEiSampler::new(config, &Context::new(1, 0)).unwrap();
        let s = bench.primed(s).unwrap();
        c.bench_function(&format!("bo-ei propose 100x100, n=100, {label}"), |b| {
            b.iter_batched(
                || s.clone(),
                |s| black_box(bench.step(s).unwrap()),
                BatchSize::LargeInput,
            )
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = propose
}
criterion_main!(benches);
