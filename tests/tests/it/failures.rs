//! Failure cases: each gives one clear error, a non-zero exit, and leaves the data recorded
//! before the failure intact.

use seebelow_integration::*;

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&read(dir, "summary.json")).unwrap()
}

#[test]
fn a_panicking_sampler_stops_the_run_cleanly() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into("tests/configs/panic-sampler.toml", &[], out.path()).unwrap_err();
    let msg = err.to_string();
    assert_eq!(
        msg,
        "plugin `mock-sampler` (sampler) failed in `propose`: panicked in propose: mock-sampler: injected panic at propose 4"
    );
    // the three palpations before the panic are on disk, complete
    let rows = csv_rows(out.path(), "palpations.csv");
    assert_eq!(rows.len(), 3);
    assert_eq!(
        rows.iter().map(|r| r[1].as_str()).collect::<Vec<_>>(),
        ["0", "5", "10"]
    );
    assert_eq!(csv_rows(out.path(), "waypoints.csv").len(), 15);
    assert_eq!(
        events(out.path()).last().map(String::as_str),
        Some("observe")
    );
    let s = summary(out.path());
    assert_eq!(s["status"], "failed");
    assert_eq!(s["error"], msg);
}

#[test]
fn a_bad_sampler_model_fails_the_trial_after_the_reconstruction_is_on_disk() {
    let good = tempfile::tempdir().unwrap();
    let set = [r#"sampler.model=[["mock.stride_cells", 5.0], ["mock.x-y", -0.5]]"#];
    run_into("configs/mock.toml", &set, good.path()).unwrap();
    assert_eq!(
        summary(good.path())["sampler_model"],
        serde_json::json!({"mock.stride_cells": 5.0, "mock.x-y": -0.5})
    );
    let prefix = "plugin `mock-sampler` (sampler) failed in `model`: returned ";
    for (model, why) in [
        (r#"[["mock.k", nan]]"#, "a non-finite value: mock.k = NaN"),
        (r#"[["mock.k", inf]]"#, "a non-finite value: mock.k = inf"),
        (
            r#"[["", 1.0]]"#,
            r#"an invalid value: value 0 has the invalid name """#,
        ),
        (
            r#"[["mock.k", 1.0], ["gp length", 2.0]]"#,
            r#"an invalid value: value 1 has the invalid name "gp length""#,
        ),
        (
            r#"[["mock.k", 1.0], ["mock.k", 2.0]]"#,
            "an invalid value: mock.k is given twice",
        ),
    ] {
        let out = tempfile::tempdir().unwrap();
        let set = format!("sampler.model={model}");
        let err = run_into("configs/mock.toml", &[set.as_str()], out.path()).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with(&format!("{prefix}{why}")), "{model}: {msg}");
        // Asked last: the reconstruction and the final estimate were recorded before.
        let s = summary(out.path());
        assert_eq!(s["status"], "failed", "{model}");
        assert_eq!(s["error"], msg);
        assert!(s.get("sampler_model").is_none(), "{s}");
        assert!(out.path().join("reconstruction.ply").exists(), "{model}");
        assert_eq!(csv_rows(out.path(), "palpations.csv").len(), 12, "{model}");
        assert!(
            events(out.path()).iter().any(|e| e == "reconstruct"),
            "{model}"
        );
    }
}

#[test]
fn a_nan_outcome_is_reported_with_plugin_and_call() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into("tests/configs/nan-outcome.toml", &[], out.path()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.starts_with("plugin `mock-strategy` (palpation strategy) failed in `outcome`: returned a non-finite value:"),
        "{msg}"
    );
    assert!(msg.contains("stiffness: NaN"), "{msg}");
    assert_eq!(csv_rows(out.path(), "palpations.csv").len(), 2);
    assert_eq!(summary(out.path())["status"], "failed");
}

#[test]
fn a_nan_robot_state_is_reported_with_plugin_and_call() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into("tests/configs/nan-robot.toml", &[], out.path()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.starts_with(
            "plugin `mock-robot` (robot) failed in `step`: returned a non-finite value: robot state"
        ),
        "{msg}"
    );
    // 49 steps per palpation: steps 1–98 are palpations 0 and 1, step 130 falls in the third
    assert_eq!(csv_rows(out.path(), "palpations.csv").len(), 2);
}

#[test]
fn a_library_built_for_another_abi_is_refused_naming_both_versions() {
    let lib = library("seebelow_fixture_wrong_abi");
    let set = format!("sampler.library={}", lib.display());
    let out = tempfile::tempdir().unwrap();
    let err = run_into("configs/mock.toml", &[&set], out.path()).unwrap_err();
    let expected = format!(
        "{} was built for plugin ABI version {}, but this host speaks ABI version {}; rebuild the plugin against seebelow-sdk with ABI {}",
        lib.canonicalize().unwrap().display(),
        seebelow_sdk::abi::ABI_VERSION + 1,
        seebelow_sdk::abi::ABI_VERSION,
        seebelow_sdk::abi::ABI_VERSION
    );
    assert_eq!(err.to_string(), expected);
    // refused before anything ran: no palpation was recorded
    assert!(!out.path().join("palpations.csv").exists());
}

#[test]
fn a_missing_plugin_lists_what_is_available() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into(
        "configs/mock.toml",
        &["sampler.plugin=no-such-sampler"],
        out.path(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.starts_with("no sampler plugin named `no-such-sampler`; available sampler plugins: "),
        "{err}"
    );
    for name in ["farthest-point", "mock-sampler"] {
        assert!(err.contains(name), "{err}");
    }
    assert!(
        !err.contains("mock-robot"),
        "only samplers are listed: {err}"
    );
    // The directories searched, the `--plugin-path` ones first.
    let searched = err
        .split_once("\n  searched, in order:\n")
        .map(|(_, rest)| rest)
        .unwrap_or_else(|| panic!("no searched directories: {err}"));
    let first = searched.lines().next().unwrap_or_default().trim();
    assert_eq!(first, artifacts().display().to_string(), "{err}");
    assert!(err.contains("--plugin-path DIR"), "{err}");
}

#[test]
fn a_plugin_of_the_wrong_role_is_refused() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into(
        "configs/mock.toml",
        &["sampler.plugin=mock-robot"],
        out.path(),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        err,
        "plugin `mock-robot` is a robot plugin, but [sampler] needs a sampler plugin"
    );
}

#[test]
fn an_unknown_plugin_config_key_names_file_line_and_key() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into("tests/configs/bad-key.toml", &[], out.path())
        .unwrap_err()
        .to_string();
    let file = path("tests/configs/bad-key.toml");
    assert!(
        err.starts_with(&format!(
            "{}:4:1: key `sampler.strde`: plugin `mock-sampler`: unknown field `strde`",
            file.display()
        )),
        "{err}"
    );
}

#[test]
fn an_unknown_core_key_from_the_command_line_is_named() {
    let err = load("configs/mock.toml", &["experiment.palpatons=3"])
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with(
            "--set experiment.palpatons=3: key `experiment.palpatons`: unknown field `palpatons`"
        ),
        "{err}"
    );
}

#[test]
fn the_cli_exits_non_zero_with_one_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let out = cli(&[
        "run",
        "tests/configs/panic-sampler.toml",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "a clean exit, not a crash");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("error: "))
        .collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].contains("plugin `mock-sampler` (sampler) failed in `propose`"),
        "{stderr}"
    );
    assert_eq!(csv_rows(dir.path(), "palpations.csv").len(), 3);
}
