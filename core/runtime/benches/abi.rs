//! Cost of a sampler call through the C ABI against the same call on the Rust type.
//!
//! Both sides run the `farthest-point` sampler's `propose` on a 30 × 30 grid with 40
//! observations (a realistic call: it scans every cell against every observation). The ABI
//! side loads the plugin's `cdylib` from the target directory through the real loader; build it
//! first with the same profile: `cargo build --release -p seebelow-plugin-farthest-point`.

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use seebelow_plugin_farthest_point::FarthestPoint;
use seebelow_runtime::loader::load_library;
use seebelow_runtime::plugin::{CreateSpec, Instance, SamplerHandle};
use seebelow_sdk::*;

fn grid(n: u32, h: f64) -> Grid {
    Grid::flat(n, n, h, |_, _| true)
}

fn history(grid: &Grid, n: usize) -> Vec<Observation> {
    (0..n)
        .map(|i| Observation {
            cell: ((i * 131) % grid.cells.len()) as u32,
            stiffness: 200.0 + i as f64,
            ..Default::default()
        })
        .collect()
}

fn library_path() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .map(|d| d.to_path_buf())
        .unwrap_or_default();
    dir.join(format!(
        "{}seebelow_plugin_farthest_point{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}

fn bench(c: &mut Criterion) {
    let g = grid(30, 0.002);
    let h = history(&g, 40);
    let view = g.view();

    let mut direct = FarthestPoint::new(Default::default(), &Context::new(1, 0)).unwrap();
    let path = library_path();
    let lib = load_library(&path).unwrap_or_else(|e| {
        panic!(
            "{e}\nbuild the plugin first: cargo build --release -p seebelow-plugin-farthest-point"
        )
    });
    let info = lib
        .plugins
        .iter()
        .find(|p| p.name == "farthest-point")
        .unwrap()
        .clone();
    let spec = CreateSpec {
        seed: 1,
        trial: 0,
        run_dir: "",
        world: None,
        safety: SafetyLimits::default(),
    };
    let mut abi =
        SamplerHandle::new(Instance::create(&info, lib.clone(), "", &spec).unwrap()).unwrap();
    assert_eq!(
        direct.propose(&view, &h).unwrap(),
        abi.propose(&view, &h).unwrap()
    );

    let mut group = c.benchmark_group("sampler_propose_30x30_40obs");
    group.bench_function("direct", |b| b.iter(|| direct.propose(&view, &h).unwrap()));
    group.bench_function("c_abi", |b| b.iter(|| abi.propose(&view, &h).unwrap()));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
