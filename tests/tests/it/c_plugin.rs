//! A plugin written in C (`examples/c/grid_sweep_sampler.c`, which includes only the generated
//! header `core/sdk/include/seebelow_plugin.h`), built here with the system C compiler: listed
//! by `seebelow plugins --plugin-path`, run in an experiment through the real loader and
//! runtime, its config read from the flat entries (ABI 4), its errors located and clean; and a
//! force sensor in C (`examples/c/constant_force_sensor.c`) that measures as the Rust mock does.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use seebelow_integration::*;
use seebelow_runtime::RuntimeError;
use seebelow_runtime::error::ConfigError;
use seebelow_runtime::experiment::{self, RunOptions};
use seebelow_runtime::loader::Registry;
use seebelow_sdk::Role;

const LIBRARY: &str = "seebelow_plugin_grid_sweep";

fn lib_file(name: &str) -> String {
    format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    )
}

/// Builds the C sampler example into a fresh directory, as `libseebelow_plugin_grid_sweep.so`.
fn build_c_sampler() -> Option<(tempfile::TempDir, PathBuf)> {
    build_c("examples/c/grid_sweep_sampler.c", LIBRARY)
}

/// Builds an example with the system C compiler (`CC`, else `cc`) into a fresh directory, as
/// `lib<library>.so`. `None`, with a message, when there is no compiler — except under CI,
/// where that fails the test.
fn build_c(source: &str, library: &str) -> Option<(tempfile::TempDir, PathBuf)> {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let found = Command::new(&cc)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(std::env::var_os("CI").is_none(), "CI: no C compiler `{cc}`");
        eprintln!("skipped: no C compiler `{cc}`; set CC");
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let plugin_dir = dir.path().canonicalize().unwrap();
    let out = Command::new(&cc)
        .args([
            "-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Werror", "-I",
        ])
        .arg(path("core/sdk/include"))
        .arg(path(source))
        .arg("-o")
        .arg(plugin_dir.join(lib_file(library)))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{source} does not build:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some((dir, plugin_dir))
}

/// Runs the mock experiment with `set` overrides (the C sampler's first), searching the C
/// plugin's directory and the built plugins.
fn run_mock(plugin_dir: &Path, set: &[&str], out: &Path) -> Result<(), RuntimeError> {
    let mut all = vec!["sampler.plugin=grid-sweep"];
    all.extend_from_slice(set);
    run_mock_with(plugin_dir, &all, out)
}

/// Runs the mock experiment with `set` overrides, searching `plugin_dir` and the built plugins.
fn run_mock_with(plugin_dir: &Path, set: &[&str], out: &Path) -> Result<(), RuntimeError> {
    let exp = load("configs/mock.toml", set)?;
    experiment::run(
        &exp,
        &RunOptions {
            out_dir: out.to_path_buf(),
            plugin_dirs: vec![plugin_dir.to_path_buf(), artifacts()],
            progress: None,
            existing: Default::default(),
            jobs: None,
        },
    )
    .map(drop)
}

/// A CSV file of a run directory as rows of column name → value.
fn table(dir: &Path, name: &str) -> Vec<HashMap<String, String>> {
    let text = read(dir, name);
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn num(row: &HashMap<String, String>, column: &str) -> u32 {
    row[column]
        .parse()
        .unwrap_or_else(|e| panic!("{column} = {}: {e}", row[column]))
}

/// The boustrophedon sweep of a recorded grid, computed here from `grid.csv`: valid cells,
/// row v = 0 by increasing u, row 1 by decreasing u, and so on.
fn sweep(dir: &Path) -> Vec<u32> {
    let mut cells: Vec<(u32, u32, u32)> = table(dir, "grid.csv")
        .iter()
        .filter(|r| matches!(r["valid"].as_str(), "1" | "true"))
        .map(|r| (num(r, "v"), num(r, "u"), num(r, "cell")))
        .collect();
    cells.sort_by_key(|&(v, u, _)| (v, if v % 2 == 0 { u as i64 } else { -(u as i64) }));
    cells.into_iter().map(|(_, _, cell)| cell).collect()
}

#[test]
fn the_c_sampler_is_listed_by_seebelow_plugins() {
    let Some((_dir, plugin_dir)) = build_c_sampler() else {
        return;
    };
    let dir = plugin_dir.to_string_lossy().into_owned();
    let o = cli(&["plugins", "--plugin-path", &dir, "--defaults"]);
    assert_ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let row = stdout
        .lines()
        .find(|l| l.starts_with("grid-sweep "))
        .unwrap_or_else(|| panic!("no grid-sweep row:\n{stdout}"));
    let fields: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(
        fields[..4],
        [
            "grid-sweep",
            "sampler",
            "0.1.0",
            "libseebelow_plugin_grid_sweep.so"
        ],
        "{row}"
    );
    assert!(
        row.ends_with("Boustrophedon sweep of the valid cells, every stride-th (C)"),
        "{row}"
    );
    // Its default config, from the descriptor, follows the row.
    let after: Vec<&str> = stdout
        .lines()
        .skip_while(|l| !l.starts_with("grid-sweep "))
        .skip(1)
        .take(2)
        .collect();
    assert_eq!(after, ["    stride = 1", "    fail_at_propose = 0"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("grid_sweep"), "{stderr}");

    // The same through the catalogue the CLI reads: one sampler, nothing skipped.
    let reg = Registry::scan(std::slice::from_ref(&plugin_dir));
    assert!(reg.skipped.is_empty(), "{:?}", reg.skipped);
    let found: Vec<_> = reg
        .plugins()
        .map(|(p, lib)| (p.name.clone(), p.role, lib.path.clone()))
        .collect();
    assert_eq!(
        found,
        [(
            "grid-sweep".to_string(),
            Role::Sampler,
            plugin_dir.join(lib_file(LIBRARY))
        )]
    );
}

#[test]
fn the_c_sampler_runs_an_experiment_and_the_run_directory_shows_its_sweep() {
    let Some((_dir, plugin_dir)) = build_c_sampler() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let run = out.path().join("run");
    let (run_s, dir_s) = (
        run.to_string_lossy().into_owned(),
        plugin_dir.to_string_lossy().into_owned(),
    );
    let o = cli(&[
        "run",
        "configs/mock.toml",
        "--set",
        "sampler.plugin=grid-sweep",
        "--set",
        "sampler.stride=3",
        "--set",
        "experiment.palpations=8",
        "--plugin-path",
        &dir_s,
        "--out",
        &run_s,
    ]);
    assert_ok(&o);
    let sweep = sweep(&run);
    assert!(
        sweep.len() > 3 * 8,
        "the mock grid has {} valid cells",
        sweep.len()
    );
    // Palpation n is the (3n)-th cell of the sweep.
    let expected: Vec<u32> = (0..8).map(|n| sweep[3 * n]).collect();
    let palpated: Vec<u32> = table(&run, "palpations.csv")
        .iter()
        .map(|r| num(r, "cell"))
        .collect();
    assert_eq!(palpated, expected);
    // The sweep turns at the end of each row: some proposals come from a reversed row.
    let grid = table(&run, "grid.csv");
    let row_of = |cell: u32| {
        grid.iter()
            .find(|r| num(r, "cell") == cell)
            .map(|r| num(r, "v"))
            .unwrap_or(u32::MAX)
    };
    assert!(palpated.iter().any(|&c| row_of(c) % 2 == 1), "{palpated:?}");
    // Each proposal is an event, and the run ended well.
    assert_eq!(events(&run).iter().filter(|e| *e == "propose").count(), 8);
    let summary: serde_json::Value = serde_json::from_str(&read(&run, "summary.json")).unwrap();
    assert_eq!(summary["status"], "ok", "{summary}");
    // Its `model` reports the configured stride, recorded as the sampler's model.
    assert_eq!(
        summary["sampler_model"],
        serde_json::json!({"grid_sweep.stride_cells": 3.0}),
        "{summary}"
    );
    // The estimate is the C sampler's: each palpated cell's measured stiffness, 0 elsewhere.
    let stiffness: HashMap<u32, String> = table(&run, "palpations.csv")
        .iter()
        .map(|r| (num(r, "cell"), r["stiffness_n_per_m"].clone()))
        .collect();
    for row in table(&run, "estimate.csv") {
        let mean: f64 = row["mean_n_per_m"].parse().unwrap();
        match stiffness.get(&num(&row, "cell")) {
            Some(k) => assert_eq!(mean, k.parse::<f64>().unwrap(), "{row:?}"),
            None => assert_eq!(mean, 0.0, "{row:?}"),
        }
    }
    // Provenance names the C library.
    let provenance = read(&run, "provenance.json");
    assert!(
        provenance.contains("libseebelow_plugin_grid_sweep.so"),
        "{provenance}"
    );
}

#[test]
fn a_bad_c_config_value_is_a_located_error_naming_the_key() {
    let Some((_dir, plugin_dir)) = build_c_sampler() else {
        return;
    };
    let scratch = tempfile::tempdir().unwrap();
    let config = scratch.path().join("sweep.toml");
    std::fs::write(
        &config,
        format!(
            "extends = {:?}\n[sampler]\nplugin = \"grid-sweep\"\nstride = 0\n",
            path("configs/mock.toml").display().to_string()
        ),
    )
    .unwrap();
    let exp = seebelow_runtime::Experiment::load(&config, &[]).unwrap();
    let err = experiment::check(&exp, std::slice::from_ref(&plugin_dir))
        .map(drop)
        .unwrap_err();
    let RuntimeError::Config(ConfigError::Invalid {
        location,
        key,
        message,
    }) = &err
    else {
        panic!("not a located config error: {err}");
    };
    assert_eq!(key, "sampler.stride");
    assert_eq!(location.file, config);
    assert_eq!((location.line, location.column), (4, 1), "{err}");
    assert_eq!(
        message,
        "plugin `grid-sweep`: stride must be an integer from 1 to 1000000, not 0"
    );

    // A value of the wrong type and an unknown key, from the command line.
    let out = scratch.path().join("run");
    let err = run_mock(&plugin_dir, &["sampler.stride=2.5"], &out).unwrap_err();
    // Refused at creation: no palpation ran.
    assert!(!out.join("palpations.csv").exists());
    assert_eq!(
        err.to_string(),
        "--set sampler.stride=2.5: key `sampler.stride`: plugin `grid-sweep`: stride must be an integer"
    );
    let out = scratch.path().join("run-2");
    let err = run_mock(&plugin_dir, &["sampler.strides=2"], &out).unwrap_err();
    assert!(
        err.to_string().contains(
            "key `sampler.strides`: plugin `grid-sweep`: unknown field `strides`, expected `stride` or `fail_at_propose`"
        ),
        "{err}"
    );
}

#[test]
fn a_c_sampler_failing_in_propose_stops_the_run_naming_the_plugin() {
    let Some((_dir, plugin_dir)) = build_c_sampler() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let err = run_mock(&plugin_dir, &["sampler.fail_at_propose=3"], out.path()).unwrap_err();
    let msg = err.to_string();
    assert_eq!(
        msg,
        "plugin `grid-sweep` (sampler) failed in `propose`: injected error at propose 3"
    );
    // The two palpations before the failure are on disk, and the summary says why it stopped.
    assert_eq!(csv_rows(out.path(), "palpations.csv").len(), 2);
    assert_parseable(out.path());
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "failed");
    assert_eq!(summary["error"], msg);
}

#[test]
fn a_c_force_sensor_reads_its_config_array_and_measures_like_the_rust_mock() {
    let Some((_dir, plugin_dir)) = build_c(
        "examples/c/constant_force_sensor.c",
        "seebelow_plugin_constant_force",
    ) else {
        return;
    };
    let force = "force_sensor.force_n=[0.3, -0.4, 1.2]";
    let out = tempfile::tempdir().unwrap();
    let (c_run, rust_run) = (out.path().join("c"), out.path().join("rust"));
    run_mock_with(
        &plugin_dir,
        &["force_sensor.plugin=constant-force", force],
        &c_run,
    )
    .unwrap();
    run_mock_with(
        &plugin_dir,
        &["force_sensor.plugin=mock-force", force],
        &rust_run,
    )
    .unwrap();
    // The C sensor is indistinguishable from the Rust one with the same config.
    for file in ["palpations.csv", "waypoints.csv", "safety.jsonl"] {
        assert_eq!(read(&c_run, file), read(&rust_run, file), "{file}");
    }
    // Every palpation measured the configured force: |(0.3, -0.4, 1.2)| = 1.3 N.
    let rows = table(&c_run, "palpations.csv");
    assert_eq!(rows.len(), 12);
    for row in rows {
        let f: f64 = row["max_measured_force_n"].parse().unwrap();
        assert!((f - 1.3).abs() < 1e-9, "{row:?}");
    }

    // Two components are refused, naming the key.
    let err = run_mock_with(
        &plugin_dir,
        &[
            "force_sensor.plugin=constant-force",
            "force_sensor.force_n=[1.0, 2.0]",
        ],
        &out.path().join("bad"),
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "--set force_sensor.force_n=[1.0, 2.0]: key `force_sensor.force_n`: plugin `constant-force`: force_n must have three components (N)"
    );
}
