//! One `propose` on a 100 × 100 grid (1 mm spacing) with 100 observations, with fixed
//! hyper-parameters and including a hyper-parameter refit, plus the GP update primitives.
//!
//! Each timed iteration takes a sampler that has seen 99 observations, tells it the 100th
//! (`observe`, the incremental O(n·N) update) and asks for the next cell (`propose`).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seebelow_gp::samplers::bo_ei::{BoEiConfig, BoEiSampler};
use seebelow_gp::samplers::coverage::{CoverageConfig, CoverageSampler};
use seebelow_gp::samplers::lse::{LseConfig, LseSampler};
use seebelow_gp::sampling::GpConfig;
use seebelow_gp::{Candidates, Gp, Hyper, KernelKind, PriorMean, TargetScale};
use seebelow_sdk::{Context, Grid, Observation, Plugin, Proposal, Sampler};
use std::hint::black_box;

const N: u32 = 100;
const D: f64 = 0.001;

fn grid() -> Grid {
    Grid::flat(N, N, D, |_, _| true)
}

/// 100 observations at distinct random cells of a field with a 15 mm stiff disc at the centre.
fn observations() -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut cells: Vec<u32> = Vec::new();
    while cells.len() < 100 {
        let c = rng.random_range(0..N * N);
        if !cells.contains(&c) {
            cells.push(c);
        }
    }
    cells
        .into_iter()
        .map(|c| {
            let (u, v) = (c % N, c / N);
            let r = ((u as f64 - 50.0).powi(2) + (v as f64 - 50.0).powi(2)).sqrt() * D;
            let k = if r < 0.015 { 600.0 } else { 150.0 } + rng.random::<f64>() * 40.0 - 20.0;
            Observation {
                cell: c,
                stiffness: k,
                hit: (k > 325.0) as u8,
                ..Default::default()
            }
        })
        .collect()
}

/// A sampler that has seen the first 99 observations and proposed once.
fn primed<S: Sampler + Clone>(mut s: S, g: &Grid, obs: &[Observation]) -> S {
    for o in &obs[..99] {
        s.observe(o).unwrap();
    }
    let _ = s.propose(&g.view(), &obs[..99]).unwrap();
    s
}

fn bench_sampler<S: Sampler + Clone>(c: &mut Criterion, name: &str, s: S) {
    let g = grid();
    let obs = observations();
    let s = primed(s, &g, &obs);
    c.bench_function(name, |b| {
        b.iter_batched(
            || s.clone(),
            |mut s| {
                s.observe(&obs[99]).unwrap();
                let p = s.propose(&g.view(), &obs).unwrap();
                assert!(matches!(p, Proposal::Cell(_)));
                // Returned, so the 10⁶-float state is dropped outside the timing.
                (black_box(p), s)
            },
            BatchSize::LargeInput,
        )
    });
}

fn gp_config(refit_every: u32) -> GpConfig {
    GpConfig {
        refit_every,
        ..GpConfig::default()
    }
}

fn samplers(c: &mut Criterion) {
    let ctx = Context::new(1, 0);
    let ei = |refit| {
        BoEiSampler::new(
            BoEiConfig {
                gp: gp_config(refit),
                ..BoEiConfig::default()
            },
            &ctx,
        )
        .unwrap()
    };
    bench_sampler(c, "bo-ei propose 100x100, n=100, fixed hyper", ei(0));
    bench_sampler(c, "bo-ei propose 100x100, n=100, with refit", ei(1));
    let lse = LseSampler::new(
        LseConfig {
            gp: gp_config(0),
            ..LseConfig::default()
        },
        &ctx,
    )
    .unwrap();
    bench_sampler(c, "lse propose 100x100, n=100, fixed hyper", lse);
    let cov = CoverageSampler::new(
        CoverageConfig {
            gp: gp_config(0),
            ..CoverageConfig::default()
        },
        &ctx,
    )
    .unwrap();
    bench_sampler(c, "coverage propose 100x100, n=100, fixed hyper", cov);
}

fn primitives(c: &mut Criterion) {
    let obs = observations();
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
    targets = samplers, primitives
}
criterion_main!(benches);
