//! Evaluation of a reconstruction against the ground truth: two 10 mm hemisphere caps
//! (≈ 2 000 triangles each) sampled at 10 000 points, both protocols; and the k-d tree
//! nearest-neighbour pass alone.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use seebelow_geometry::eval::{EvalParams, evaluate, nearest_distances};
use seebelow_geometry::sample::sample_surface;
use seebelow_sdk::{Mesh, Vec3};

/// A hemisphere of radius `r` (m) centred at `c`, as `rings × sectors` quads split in two.
fn cap(r: f64, c: Vec3, rings: u32, sectors: u32) -> Mesh {
    seebelow_geometry::synth::spherical_cap(r, std::f64::consts::FRAC_PI_2, rings, sectors, |p| {
        Vec3::new(c.x + p.x, c.y + p.y, c.z + p.z)
    })
}

fn bench(c: &mut Criterion) {
    let gt = cap(0.01, Vec3::ZERO, 16, 64);
    let rec = cap(0.0105, Vec3::new(0.001, 0.0, -0.0005), 16, 64);
    let params = EvalParams::default();
    let mut g = c.benchmark_group("eval");
    g.sample_size(20);
    g.bench_function("evaluate_caps_10k_samples_both_protocols", |b| {
        b.iter(|| evaluate(black_box(&rec), black_box(&gt), black_box(&params)).expect("eval"))
    });
    let a = sample_surface(&rec, 10_000, 1).expect("sample");
    let bpts = sample_surface(&gt, 10_000, 2).expect("sample");
    g.bench_function("nearest_distances_10k_to_10k", |b| {
        b.iter(|| nearest_distances(black_box(&a), black_box(&bpts)).expect("nn"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
