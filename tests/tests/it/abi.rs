//! The plugin ABI's host-side rules with the real libraries: handles check the role, corrupt
//! and truncated libraries are skipped by name, duplicate plugin names and missing plugin
//! directories are errors, and plugins see the trial's safety limits.

use std::path::{Path, PathBuf};

use seebelow_integration::*;
use seebelow_runtime::RuntimeError;
use seebelow_runtime::config::Experiment;
use seebelow_runtime::error::{ConfigError, LoadError};
use seebelow_runtime::experiment;
use seebelow_runtime::loader::{self, load_library};
use seebelow_runtime::plugin::{CreateSpec, Instance, RobotHandle, SamplerHandle};
use seebelow_sdk::{Grid, Proposal, Role, SafetyLimits};

fn text(out: &std::process::Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn lib_file(name: &str) -> String {
    format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    )
}

/// A scratch directory, canonicalised so that paths in messages compare equal.
fn scratch() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().canonicalize().unwrap();
    (dir, path)
}

fn spec() -> CreateSpec<'static> {
    CreateSpec {
        seed: 1,
        trial: 0,
        run_dir: "",
        world: None,
        safety: SafetyLimits::default(),
    }
}

#[test]
fn a_handle_refuses_an_instance_of_another_role() {
    let lib = load_library(&library("seebelow_plugin_farthest_point")).unwrap();
    let info = lib
        .plugins
        .iter()
        .find(|p| p.name == "farthest-point")
        .unwrap()
        .clone();
    let inst = Instance::create(&info, lib.clone(), "", &spec()).unwrap();
    assert_eq!(inst.role(), Role::Sampler);
    let err = RobotHandle::new(inst)
        .err()
        .expect("a sampler is not a robot");
    assert!(
        matches!(
            &err,
            LoadError::WrongRole { name, expected: Role::Robot, actual: Role::Sampler }
                if name == "farthest-point"
        ),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "plugin `farthest-point` is a sampler plugin, but [robot] needs a robot plugin"
    );
    // The right role wraps and works: the first proposal is a cell of the grid.
    let inst = Instance::create(&info, lib.clone(), "", &spec()).unwrap();
    let mut sampler = SamplerHandle::new(inst).unwrap();
    let grid = Grid::flat(5, 5, 0.002, |_, _| true);
    match sampler.propose(&grid.view(), &[]).unwrap() {
        Proposal::Cell(c) => assert!(c < 25, "{c}"),
        Proposal::Exhausted => panic!("a fresh 5 × 5 grid is not exhausted"),
    }
}

#[test]
fn plugin_info_from_one_library_cannot_create_through_another() {
    let farthest = load_library(&library("seebelow_plugin_farthest_point")).unwrap();
    let mock = load_library(&library("seebelow_plugin_mock")).unwrap();
    let info = farthest.plugins[0].clone();
    let err = Instance::create(&info, mock.clone(), "", &spec())
        .err()
        .expect("the descriptor index belongs to another library");
    assert_eq!(err.call, "create");
    assert!(
        err.message.contains("libseebelow_plugin_farthest_point")
            && err.message.contains("libseebelow_plugin_mock"),
        "{}",
        err.message
    );
}

/// Writes the first `len` bytes of the `random` plugin into `dir` under a scanned name.
fn truncated_copy(dir: &Path, len: usize) -> PathBuf {
    let bytes = std::fs::read(library("seebelow_plugin_random")).unwrap();
    assert!(
        bytes.len() > len,
        "the plugin is only {} bytes",
        bytes.len()
    );
    let bad = dir.join(lib_file("seebelow_plugin_x"));
    std::fs::write(&bad, &bytes[..len]).unwrap();
    bad
}

#[test]
fn a_truncated_library_is_skipped_by_name_by_plugins_and_check() {
    let (_keep, dir) = scratch();
    let bad = truncated_copy(&dir, 4096);
    let skipped = format!("{} is not a loadable library: truncated", bad.display());

    let out = cli(&["plugins", "--plugin-path", dir.to_str().unwrap()]);
    let (_, stderr) = text(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "a clean exit, not a crash: {stderr}"
    );
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with("skipped: ") && l.contains(&skipped)),
        "{stderr}"
    );

    let out = cli(&[
        "check",
        "configs/mock.toml",
        "--plugin-path",
        dir.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stdout.contains("configs/mock.toml: ok"), "{stdout}");
    assert!(
        stderr
            .lines()
            .any(|l| l.contains("skipped: ") && l.contains(&skipped)),
        "{stderr}"
    );
}

#[test]
fn truncated_libraries_of_any_length_are_refused_by_the_loader() {
    let (_keep, dir) = scratch();
    for len in [0, 3, 63, 64, 200, 4096, 65_536] {
        let bad = truncated_copy(&dir, len);
        // A new name each time: the loader caches by path.
        let named = dir.join(lib_file(&format!("seebelow_plugin_x{len}")));
        std::fs::rename(&bad, &named).unwrap();
        let err = load_library(&named)
            .err()
            .expect("a truncated library loads");
        assert!(
            matches!(&err, LoadError::Corrupt { path, .. } if *path == named),
            "{len} bytes: {err:?}"
        );
    }
}

#[test]
fn a_plugin_exported_by_two_library_files_is_an_error_unless_the_library_is_named() {
    let (_keep, dir) = scratch();
    let file = lib_file("seebelow_plugin_mock_sampler");
    let original = library("seebelow_plugin_mock_sampler")
        .canonicalize()
        .unwrap();
    let copy = dir.join(&file);
    std::fs::copy(&original, &copy).unwrap();

    let out = cli(&[
        "plugins",
        "--plugin-path",
        dir.to_str().unwrap(),
        "--plugin-path",
        artifacts().to_str().unwrap(),
    ]);
    let (_, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let warning = format!(
        "warning: sampler plugin `mock-sampler` is exported by 2 libraries: {}, {};",
        copy.display(),
        original.display()
    );
    assert!(stderr.contains(&warning), "{stderr}");

    let out = cli(&[
        "check",
        "configs/mock.toml",
        "--plugin-path",
        dir.to_str().unwrap(),
    ]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let error = format!(
        "error: sampler plugin `mock-sampler` is exported by two libraries: {} and {}",
        copy.display(),
        original.display()
    );
    assert!(stderr.contains(&error), "{stderr}");

    // Naming the file resolves the clash.
    let set = format!("sampler.library={}", copy.display());
    let out = cli(&[
        "check",
        "configs/mock.toml",
        "--plugin-path",
        dir.to_str().unwrap(),
        "--set",
        &set,
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let line = stdout
        .lines()
        .find(|l| l.contains("[sampler]"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(line.contains(&copy.display().to_string()), "{line}");
}

#[test]
fn a_missing_plugin_directory_is_an_error() {
    let (_keep, dir) = scratch();
    let missing = dir.join("no-such-dir");
    let m = missing.to_str().unwrap();
    for args in [
        vec!["check", "configs/mock.toml", "--plugin-path", m],
        vec!["run", "configs/mock.toml", "--plugin-path", m, "--out", m],
        vec!["sweep", "configs/mock.toml", "--plugin-path", m, "--out", m],
        vec!["plugins", "--plugin-path", m],
    ] {
        let out = cli(&args);
        let (_, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains(&format!("plugin directory {m}: ")),
            "{args:?}: {stderr}"
        );
        assert!(!missing.exists(), "{args:?} created the directory");
    }
    let exp = load("configs/mock.toml", &[]).unwrap();
    match experiment::check(&exp, std::slice::from_ref(&missing)) {
        Err(RuntimeError::Load(LoadError::MissingDir { path, .. })) => assert_eq!(path, missing),
        other => panic!("{:?}", other.err()),
    }
    // A plugin directory that exists is fine, even when empty.
    assert!(loader::check_dirs(&[dir]).is_ok());
}

fn check_hemisphere(set: &[&str]) -> Result<(), RuntimeError> {
    let exp: Experiment = load("tests/configs/control-hemisphere.toml", set)?;
    experiment::check(&exp, &[artifacts()]).map(drop)
}

#[test]
fn a_force_threshold_above_the_hard_force_limit_is_a_located_config_error() {
    // The defaults (threshold 5 N, hard limit 15 N) pass.
    check_hemisphere(&[]).unwrap();
    // (The command limit must not exceed the hard limit, so it comes down with it.)
    let err = check_hemisphere(&[
        "safety.hard_force_limit_n=4",
        "safety.max_command_force_n=4",
    ])
    .unwrap_err();
    let RuntimeError::Config(ConfigError::Invalid {
        location,
        key,
        message,
    }) = &err
    else {
        panic!("not a config error: {err}");
    };
    assert_eq!(key, "strategy.probe.force_threshold_n");
    assert_eq!(location.file, path("tests/configs/control-hemisphere.toml"));
    assert!(location.line > 0, "located in the file: {location}");
    assert!(
        message.starts_with("plugin `contour-following`: force_threshold_n = 5 N must be below [safety] hard_force_limit_n = 4 N"),
        "{message}"
    );
    // The plugin saw the limit it was given: 5.5 N lets the 5 N threshold through.
    check_hemisphere(&[
        "safety.hard_force_limit_n=5.5",
        "safety.max_command_force_n=5.5",
    ])
    .unwrap();
}
