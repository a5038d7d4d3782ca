//! Helpers shared by the integration tests: where the workspace, the plugin libraries and the
//! `seebelow` binary are, and how to run an experiment into a scratch directory.
//!
//! The tests load the real `cdylib` plugins that `cargo build --workspace` puts in the target
//! directory (the README's test command builds them first).

use std::path::{Path, PathBuf};
use std::process::Output;

use seebelow_runtime::experiment::{self, RunOptions, RunSummary};
use seebelow_runtime::{Experiment, RuntimeError};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// The directory holding the built plugin libraries and the `seebelow` binary: next to the
/// test binary, or `SEEBELOW_TEST_ARTIFACTS` (the Rerun test, built in its own profile, uses
/// the default build's plugins: `.ci/run-extended`).
pub fn artifacts() -> PathBuf {
    if let Some(dir) = std::env::var_os("SEEBELOW_TEST_ARTIFACTS") {
        return PathBuf::from(dir);
    }
    let exe = std::env::current_exe().unwrap_or_default();
    // target/<profile>/deps/<test binary>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let mock = dir.join(format!(
        "{}seebelow_plugin_mock{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ));
    assert!(
        mock.exists(),
        "{} is missing: build the plugins first with `cargo build --workspace`",
        mock.display()
    );
    dir
}

/// Path of a file under the workspace root.
pub fn path(rel: &str) -> PathBuf {
    root().join(rel)
}

/// Path of a built library by crate name (e.g. `seebelow_fixture_wrong_abi`).
pub fn library(name: &str) -> PathBuf {
    artifacts().join(format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}

/// Loads a config (relative to the workspace root) with overrides.
pub fn load(config: &str, set: &[&str]) -> Result<Experiment, RuntimeError> {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Ok(Experiment::load(&path(config), &set)?)
}

/// Runs a config into `out`, searching the built plugins.
pub fn run_into(config: &str, set: &[&str], out: &Path) -> Result<RunSummary, RuntimeError> {
    let exp = load(config, set)?;
    experiment::run(
        &exp,
        &RunOptions {
            out_dir: out.to_path_buf(),
            plugin_dirs: vec![artifacts()],
            progress: None,
            existing: Default::default(),
            jobs: None,
        },
    )
}

/// Runs the `seebelow` binary.
pub fn cli(args: &[&str]) -> Output {
    let bin = artifacts().join(format!("seebelow{}", std::env::consts::EXE_SUFFIX));
    std::process::Command::new(&bin)
        .args(args)
        .current_dir(root())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", bin.display()))
}

/// Reads a text file of a run directory.
pub fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()))
}

/// Data rows of a CSV file (header excluded).
pub fn csv_rows(dir: &Path, name: &str) -> Vec<Vec<String>> {
    read(dir, name)
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The `event` field of every line of `events.jsonl`.
pub fn events(dir: &Path) -> Vec<String> {
    read(dir, "events.jsonl")
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap_or_default();
            v["event"].as_str().unwrap_or("?").to_string()
        })
        .collect()
}

/// Every JSONL line up to the last complete one parses; every complete CSV row has the header's
/// number of fields.
pub fn assert_parseable(dir: &Path) {
    for e in std::fs::read_dir(dir).expect("dir").filter_map(|e| e.ok()) {
        let p = e.path();
        let name = p
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        let text = std::fs::read_to_string(&p).unwrap_or_default();
        let complete = match text.rfind('\n') {
            Some(i) => &text[..=i],
            None => "",
        };
        if name.ends_with(".jsonl") {
            for line in complete.lines() {
                serde_json::from_str::<serde_json::Value>(line)
                    .unwrap_or_else(|e| panic!("{name}: {e}: {line}"));
            }
        } else if name.ends_with(".csv") {
            let mut lines = complete.lines();
            let Some(header) = lines.next() else { continue };
            let fields = header.split(',').count();
            for line in lines {
                assert_eq!(line.split(',').count(), fields, "{name}: {line}");
            }
        } else if name.ends_with(".json") {
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("{name} is not whole JSON: {e}"));
        }
    }
}

/// Asserts that a `seebelow` call succeeded, showing its stderr when it did not.
pub fn assert_ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A Python interpreter that can import every module of `imports` (comma-separated, as in
/// `import a, b`): `SEEBELOW_PYTHON`, else the workspace's `.venv` (made by `.ci/run` from
/// `tests/python/requirements.txt`). `None`, with a message naming `what`, when there is none
/// — except under CI (`CI` set), where a missing reference implementation fails the test.
pub fn python_with(imports: &str, what: &str) -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("SEEBELOW_PYTHON").map(PathBuf::from),
        Some(root().join(".venv/bin/python")),
    ];
    for p in candidates.into_iter().flatten() {
        let ok = std::process::Command::new(&p)
            .args(["-c", &format!("import {imports}")])
            .status()
            .is_ok_and(|s| s.success());
        if ok {
            return Some(p);
        }
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI: no Python with {what} (.ci/run installs them into .venv)"
    );
    eprintln!("skipped: no Python with {what}; run .ci/run or set SEEBELOW_PYTHON");
    None
}

/// A TCP port free on 127.0.0.1 now (for an emulator to bind).
pub fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(0)
}
