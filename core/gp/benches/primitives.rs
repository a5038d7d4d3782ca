//! The GP primitives on a 100 × 100 lattice (1 mm spacing) with 100 observations: the
//! incremental update, the full refactor and the posterior. The samplers' `propose`
//! benchmarks are in their crates (`plugins/{bo-ei,lse,coverage}/benches/propose.rs`).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use seebelow_gp::fixtures::bench_observations;
use seebelow_gp::{Candidates, Gp, Hyper, KernelKind, PriorMean, TargetScale};
use std::hint::black_box;

const N: u32 = 100;
const D: f64 = 0.001;

fn primitives(c: &mut Criterion) {
    let obs = bench_observations(N);
    let h = Hyper::new(1.0, 0.004, 0.01).unwrap();
    let mut gp = Gp::new(
        KernelKind::Matern52,
        h,
        Candidates::Lattice {
            nu: N as usize,
            nv: N as usize,
            dx: D,
            dy: D,
        },
        PriorMean::SampleMean,
        TargetScale::SampleStd { min: 100.0 },
    )
    .unwrap();
    for o in &obs[..99] {
        gp.push_candidate(o.cell as usize, o.stiffness).unwrap();
    }
    c.bench_function("gp incremental push (n=99 -> 100, N=10^4)", |b| {
        b.iter_batched(
            || gp.clone(),
            |mut g| {
                g.push_candidate(obs[99].cell as usize, obs[99].stiffness)
                    .unwrap();
                g
            },
            BatchSize::LargeInput,
        )
    });
    gp.push_candidate(obs[99].cell as usize, obs[99].stiffness)
        .unwrap();
    c.bench_function("gp full refactor (n=100, N=10^4)", |b| {
        b.iter(|| {
            gp.rebuild().unwrap();
            black_box(gp.n_obs())
        })
    });
    c.bench_function("gp posterior mean+std (n=100, N=10^4)", |b| {
        b.iter(|| black_box(gp.posterior()))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = primitives
}
criterion_main!(benches);
