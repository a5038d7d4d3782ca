//! `gp-height` on 300 and 1 000 points of a 15 mm spherical cap (polar angle ≤ 1.2 rad;
//! hyper-parameters fitted on ≤ 300 points, 1 mm lattice).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use seebelow_plugin_gp_height::{GpHeightConfig, reconstruct_height};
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
    let config = GpHeightConfig::default();
    let mut g = c.benchmark_group("gp_height");
    g.sample_size(10);
    for n in [300, 1000] {
        let pts = cap_points(n);
        g.bench_function(format!("cap_{n}_points_fit_and_mesh"), |b| {
            b.iter(|| reconstruct_height(black_box(&pts), &grid, &config).expect("mesh"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
