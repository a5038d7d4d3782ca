//! Per-call cost of the Python bridge beside the Rust `bo-ei`, on `bo-ei`'s benchmark problem
//! (`seebelow_gp::fixtures::ProposeBench`: 100 × 100 cells of 1 mm, 100 observations).
//!
//! Every sampler is loaded from its `cdylib` through the runtime's loader, as a run loads it:
//! build them first with the bench profile,
//! `cargo build --release -p seebelow-plugin-python -p seebelow-plugin-bo-ei`. The Python
//! samplers need NumPy (and scikit-learn): `VIRTUAL_ENV`, else the workspace's `.venv`.
//!
//! * `propose`: a sampler told the first 99 observations (and asked once) is told the 100th
//!   and asked for the next cell, as after a palpation. `first_valid` (examples/python) does
//!   almost nothing itself, so its time is the bridge's: packing the grid check and history,
//!   the calls, checking the answer. `sklearn` refits its GP at every observation, like
//!   `bo-ei` "with refit".
//! * `estimate`: the whole grid's (mean, std, p_tumor), as at the end of a trial.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use seebelow_gp::fixtures::ProposeBench;
use seebelow_runtime::loader::{Library, load_library};
use seebelow_runtime::plugin::{CreateSpec, Instance, SamplerHandle};
use seebelow_sdk::{Proposal, SafetyLimits};
use std::hint::black_box;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The built plugin library `name` beside the bench binary (target/release/deps/..).
fn library(name: &str) -> Arc<Library> {
    let dir = seebelow_testkit::cargo_output_dir().unwrap_or_default();
    let path = dir.join(format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ));
    load_library(&path).unwrap_or_else(|e| {
        panic!("{e}\nbuild the plugins first: cargo build --release -p seebelow-plugin-python -p seebelow-plugin-bo-ei")
    })
}

/// A sampler instance of `plugin` from `lib` with the config `text`.
fn create(lib: &Arc<Library>, plugin: &str, text: &str) -> SamplerHandle {
    let info = lib
        .plugins
        .iter()
        .find(|p| p.name == plugin)
        .unwrap_or_else(|| panic!("no plugin `{plugin}`"))
        .clone();
    let spec = CreateSpec {
        seed: 1,
        trial: 0,
        run_dir: "",
        world: None,
        safety: SafetyLimits::default(),
    };
    let instance = Instance::create(&info, lib.clone(), text, &spec)
        .unwrap_or_else(|e| panic!("creating `{plugin}`: {e}"));
    SamplerHandle::new(instance).unwrap()
}

/// The `python` plugin's config for `class` in examples/python/`file`.
fn python_config(file: &str, class: &str) -> String {
    let venv = std::env::var("VIRTUAL_ENV")
        .map(PathBuf::from)
        .unwrap_or_else(|_| workspace().join(".venv"));
    let module = workspace().join("examples/python").join(file);
    format!(
        "module = {:?}\nclass = {class:?}\nvenv = {:?}\n",
        module.to_string_lossy(),
        venv.to_string_lossy()
    )
}

/// A sampler told the first 99 observations and asked once.
fn primed(bench: &ProposeBench, mut s: SamplerHandle) -> SamplerHandle {
    let head = &bench.observations[..99];
    for o in head {
        s.observe(o).unwrap();
    }
    s.propose(&bench.grid.view(), head).unwrap();
    s
}

fn bridge(c: &mut Criterion) {
    let bench = ProposeBench::default();
    let bo_ei = library("seebelow_plugin_bo_ei");
    let python = library("seebelow_plugin_python");
    // (label, library, plugin, config)
    let samplers = [
        (
            "bo-ei, fixed hyper",
            &bo_ei,
            "bo-ei",
            "[gp]\nrefit_every = 0\n".to_string(),
        ),
        (
            "bo-ei, with refit",
            &bo_ei,
            "bo-ei",
            "[gp]\nrefit_every = 1\n".to_string(),
        ),
        (
            "python first_valid (bridge only)",
            &python,
            "python",
            python_config("first_valid.py", "FirstValid"),
        ),
        (
            "python sklearn (GP-EI, refit)",
            &python,
            "python",
            python_config("sklearn_sampler.py", "SklearnEI"),
        ),
    ];
    let view = bench.grid.view();
    let mut group = c.benchmark_group("propose 100x100, n=100");
    for (name, lib, plugin, config) in &samplers {
        group.bench_function(*name, |b| {
            b.iter_batched(
                || primed(&bench, create(lib, plugin, config)),
                |mut s| {
                    s.observe(&bench.observations[99]).unwrap();
                    let p = s.propose(&view, &bench.observations).unwrap();
                    assert!(matches!(p, Proposal::Cell(_)));
                    // Returned, so the sampler is dropped outside the timing.
                    (black_box(p), s)
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
    let mut group = c.benchmark_group("estimate 100x100, n=100");
    for (name, lib, plugin, config) in &samplers {
        let mut s = primed(&bench, create(lib, plugin, config));
        s.observe(&bench.observations[99]).unwrap();
        s.propose(&view, &bench.observations).unwrap();
        group.bench_function(*name, |b| b.iter(|| black_box(s.estimate(&view).unwrap())));
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bridge
}
criterion_main!(benches);
