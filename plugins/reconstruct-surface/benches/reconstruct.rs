//! `surface-2.5d` on 1 000 points of a 15 mm spherical cap (polar angle ≤ 1.2 rad), and on
//! 10 000 points of a plane.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use seebelow_plugin_reconstruct_surface::{Surface25dConfig, reconstruct_surface};
use seebelow_sdk::{GridInfo, Vec3};

fn cap_points(n: usize) -> Vec<Vec3> {
    // A deterministic golden-angle spiral over the cap's directions (polar ≤ 1.2 rad).
    let c0 = 1.2f64.cos();
    (0..n)
        .map(|i| {
            let cz = 1.0 - (1.0 - c0) * (i as f64 + 0.5) / n as f64;
            let s = (1.0 - cz * cz).sqrt();
            let az = i as f64 * 2.399_963_229_728_653;
            Vec3::new(0.015 * s * az.cos(), 0.015 * s * az.sin(), 0.015 * cz)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let grid = GridInfo::default();
    let cap = cap_points(1_000);
    let plane: Vec<Vec3> = (0..10_000)
        .map(|i| Vec3::new((i % 100) as f64 * 0.0005, (i / 100) as f64 * 0.0005, 0.0))
        .collect();
    let config = Surface25dConfig::default();
    let mut g = c.benchmark_group("surface_2_5d");
    g.bench_function("cap_1000_points", |b| {
        b.iter(|| reconstruct_surface(black_box(&cap), &grid, &config).expect("mesh"))
    });
    g.bench_function("plane_10000_points", |b| {
        b.iter(|| reconstruct_surface(black_box(&plane), &grid, &config).expect("mesh"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
