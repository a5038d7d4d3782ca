//! `coverage`'s `propose` on `seebelow_gp::fixtures::ProposeBench` (100 × 100 grid, 100
//! observations), with fixed hyper-parameters.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use seebelow_gp::fixtures::ProposeBench;
use seebelow_plugin_coverage::{CoverageConfig, CoverageSampler};
use seebelow_sdk::{Context, Plugin};
use std::hint::black_box;

fn propose(c: &mut Criterion) {
    let bench = ProposeBench::default();
    let mut config = CoverageConfig::default();
    config.gp.refit_every = 0;
    let s = bench
        .primed(CoverageSampler::new(config, &Context::new(1, 0)).unwrap())
        .unwrap();
    c.bench_function("coverage propose 100x100, n=100, fixed hyper", |b| {
        b.iter_batched(
            || s.clone(),
            |s| black_box(bench.step(s).unwrap()),
            BatchSize::LargeInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = propose
}
criterion_main!(benches);
