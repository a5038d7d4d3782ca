//! The whole registration stage on a 300 000-point D415-like scan, to a 1 mm grid over the
//! default 60 × 60 mm ROI; plus its main stages alone.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use seebelow_geometry::cloud::{KnnGraph, Orientation, column_downsample, fit_local_surfaces};
use seebelow_geometry::pipeline::{RegistrationParams, register};
use seebelow_geometry::synth::{DepthCamera, NoiseModel, ScanParams, Surface, scan};
use seebelow_sdk::Vec3;

fn scan_300k() -> Vec<Vec3> {
    // 0.5 mm pixels at 0.5 m: a 300 x 250 mm workspace crop holds about 300 000 points.
    let mut cloud = scan(
        &Surface::bump_field(0.0),
        &ScanParams {
            camera: DepthCamera::d415(0.5),
            noise: Some(NoiseModel::d415()),
            crop: (0.155, 0.13),
            seed: 42,
        },
    );
    cloud.truncate(300_000);
    assert_eq!(cloud.len(), 300_000, "the scan is too small");
    cloud
}

fn bench(c: &mut Criterion) {
    let cloud = scan_300k();
    let params = RegistrationParams {
        dx: 0.001,
        dy: 0.001,
        ..RegistrationParams::default()
    };
    let mut g = c.benchmark_group("registration");
    g.sample_size(10);
    g.bench_function("pipeline_300k_points_1mm_grid", |b| {
        b.iter(|| register(black_box(&cloud), black_box(&params)).expect("registration"))
    });
    g.bench_function("column_downsample_300k", |b| {
        b.iter(|| column_downsample(black_box(&cloud), 0.001, 0.003).expect("downsample"))
    });
    let down = column_downsample(&cloud, 0.001, 0.003).expect("downsample");
    g.bench_function("knn_graph_k64", |b| {
        b.iter(|| KnnGraph::build(black_box(&down), 64).expect("knn"))
    });
    let graph = KnnGraph::build(&down, 64).expect("knn");
    g.bench_function("local_fits_k64", |b| {
        b.iter(|| {
            fit_local_surfaces(&down, &graph, None, 64, Orientation::Along(Vec3::Z)).expect("fit")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
