//! A researcher's plugin written outside the repository, as docs/plugins.md tells it: created
//! by `seebelow new-plugin`, built with cargo, listed, run in an experiment and tested by its
//! own `cargo test` (conformance checks and a simulated run), with no edits.

use std::path::Path;
use std::process::{Command, Output};

use seebelow_integration::*;

/// `cargo` as `cargo test` names it, without the variables that would point the nested build
/// at this workspace's target directory.
fn cargo(dir: &Path, args: &[&str]) -> Output {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    Command::new(cargo)
        .args(args)
        .current_dir(dir)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET_DIR")
        .output()
        .unwrap_or_else(|e| panic!("cargo {args:?}: {e}"))
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A TOML table by dotted path.
fn table<'a>(doc: &'a toml::Table, path: &[&str]) -> &'a toml::Table {
    path.iter().fold(doc, |t, k| {
        t.get(*k)
            .and_then(toml::Value::as_table)
            .unwrap_or_else(|| panic!("no [{}]", path.join(".")))
    })
}

#[test]
fn a_new_plugin_builds_lists_runs_and_tests_out_of_tree() {
    let tmp = tempfile::tempdir().unwrap();
    assert!(
        !tmp.path().starts_with(root()),
        "the scratch directory is outside the repository"
    );
    let seebelow = artifacts().join(format!("seebelow{}", std::env::consts::EXE_SUFFIX));
    let run = |dir: &Path, args: &[&str]| -> Output {
        Command::new(&seebelow)
            .args(args)
            .current_dir(dir)
            .output()
            .unwrap()
    };

    // 1. The crate, from an empty directory.
    let out = run(tmp.path(), &["new-plugin", "thompson", "--role", "sampler"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let krate = tmp.path().join("thompson");
    for f in [
        "Cargo.toml",
        "src/lib.rs",
        "tests/plugin.rs",
        "README.md",
        "experiment.toml",
    ] {
        assert!(krate.join(f).is_file(), "{f} missing: {stdout}");
    }
    // It carries the workspace's dev profile (out of a workspace, a crate does not inherit it).
    let ours: toml::Table = toml::from_str(&read(&krate, "Cargo.toml")).unwrap();
    let workspace: toml::Table = toml::from_str(&read(&root(), "Cargo.toml")).unwrap();
    for path in [&["profile", "dev"][..], &["profile", "dev", "package", "*"]] {
        let strip = |t: &toml::Table| {
            let mut t = t.clone();
            t.remove("package");
            t
        };
        assert_eq!(
            strip(table(&ours, path)),
            strip(table(&workspace, path)),
            "{path:?}"
        );
    }
    // A second crate in the same place is refused, not merged.
    let out = run(tmp.path(), &["new-plugin", "thompson", "--role", "sampler"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out).1.contains("exists and is not empty"),
        "{}",
        text(&out).1
    );

    // 2. Its release build, without a warning.
    let out = cargo(&krate, &["build", "--release"]);
    let (_, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    let release = krate.join("target/release");
    let release_arg = release.to_str().unwrap();

    // 3. Listed by `seebelow plugins --plugin-path`.
    let out = run(tmp.path(), &["plugins", "--plugin-path", release_arg]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("thompson "))
        .unwrap_or_else(|| panic!("thompson not listed:\n{stdout}"));
    assert!(
        line.contains("sampler") && line.contains("libseebelow_plugin_thompson"),
        "{line}"
    );

    // 4. Swapped into a shipped experiment by one `--set`.
    let rundir = tmp.path().join("run");
    let out = Command::new(&seebelow)
        .args([
            "run",
            "configs/sim-hemisphere.toml",
            "--set",
            "sampler.plugin=thompson",
        ])
        .args([
            "--set",
            "experiment.palpations=5",
            "--plugin-path",
            release_arg,
        ])
        .args(["--out", rundir.to_str().unwrap()])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out).1);
    let prov: seebelow_runtime::records::Provenance =
        seebelow_runtime::records::read_json(&rundir.join("provenance.json")).unwrap();
    let sampler = prov.plugins.iter().find(|p| p.role == "sampler").unwrap();
    assert_eq!(sampler.plugin, "thompson");
    let path = Path::new(sampler.library_path.as_deref().unwrap());
    assert_eq!(
        path.canonicalize().unwrap(),
        release
            .join("libseebelow_plugin_thompson.so")
            .canonicalize()
            .unwrap()
    );
    assert_eq!(csv_rows(&rundir, "palpations.csv").len(), 5);

    // 5. Its own tests: unit tests, the conformance checks and a simulated run.
    let out = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
        .arg("test")
        .current_dir(&krate)
        .env_remove("CARGO_TARGET_DIR")
        .env("SEEBELOW", &seebelow)
        .output()
        .unwrap();
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    for test in [
        "a_negative_spacing_is_refused_by_its_key",
        "palpations_keep_the_spacing_and_leave_no_gap_wider_than_it",
        "passes_the_sampler_conformance_checks",
        "runs_an_experiment_in_the_simulator",
    ] {
        assert!(
            stdout.contains(&format!("{test} ... ok")),
            "{test}:\n{stdout}"
        );
    }
}
