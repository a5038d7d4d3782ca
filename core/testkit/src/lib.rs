//! Testing a seebelow plugin from its own crate, in or out of the seebelow repository.
//!
//! * [`Experiment`]: runs an experiment file through the real `seebelow` binary (every plugin
//!   loaded by the real loader, the plugin under test from its cargo output directory) and
//!   returns the run directory's typed contents ([`RunDir`]).
//! * [`seebelow_sdk::testing`] (re-exported as [`conformance`]): the checks every plugin of a
//!   role must pass, called on the type directly.
//!
//! The binary is `$SEEBELOW` when set, else `seebelow` on `PATH`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use std::path::{Path, PathBuf};
use std::process::Command;

pub use seebelow_records as records;
pub use seebelow_sdk::testing as conformance;

use seebelow_records::{
    EventLine, PalpationRow, Provenance, RecordError, SafetyLine, TrialRecord, WaypointRow,
};

/// The environment variable naming the `seebelow` binary.
pub const BINARY_ENV: &str = "SEEBELOW";

/// Why an experiment could not be run or read.
#[derive(Debug, thiserror::Error)]
pub enum TestkitError {
    /// No `seebelow` binary was found.
    #[error("no `seebelow` binary: set ${BINARY_ENV} to its path or put it on PATH")]
    NoBinary,
    /// The binary could not be started.
    #[error("cannot run {}: {source}", binary.display())]
    Spawn {
        /// The binary.
        binary: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A variable `cargo test` sets is missing (the function runs outside `cargo test`).
    #[error("{0} is not set: run this under `cargo test`")]
    NotUnderCargo(&'static str),
    /// `seebelow` (or `cargo build`) exited with an error.
    #[error("`{}` failed ({status}):\n{stderr}", args.join(" "))]
    Failed {
        /// Its arguments.
        args: Vec<String>,
        /// Its exit status.
        status: std::process::ExitStatus,
        /// What it printed on stderr (the located error).
        stderr: String,
    },
    /// A record file of the run could not be read.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The run directory could not be created or listed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// The `seebelow` binary: `$SEEBELOW`, else the first `seebelow` on `PATH`.
pub fn seebelow_binary() -> Result<PathBuf, TestkitError> {
    if let Some(p) = std::env::var_os(BINARY_ENV) {
        return Ok(PathBuf::from(p));
    }
    let name = format!("seebelow{}", std::env::consts::EXE_SUFFIX);
    std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|d| d.join(&name))
        .find(|p| p.is_file())
        .ok_or(TestkitError::NoBinary)
}

/// Builds the `cdylib` of the crate under test (`cargo test` links its tests against the rlib
/// only) with the test's own profile, and returns the directory that holds it, for
/// [`Experiment::plugin_path`]. Runs `$CARGO build --lib` on `$CARGO_MANIFEST_DIR`, both of which
/// `cargo test` sets.
pub fn build_plugin() -> Result<PathBuf, TestkitError> {
    let var = |name: &'static str| std::env::var_os(name).ok_or(TestkitError::NotUnderCargo(name));
    let cargo = PathBuf::from(var("CARGO")?);
    let manifest = PathBuf::from(var("CARGO_MANIFEST_DIR")?).join("Cargo.toml");
    let out_dir =
        cargo_output_dir().ok_or(TestkitError::NotUnderCargo("the test binary's path"))?;
    let mut args = vec![
        cargo.display().to_string(),
        "build".to_string(),
        "--lib".to_string(),
        "--manifest-path".to_string(),
        manifest.display().to_string(),
    ];
    match out_dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => {}
        Some("release") => args.push("--release".into()),
        Some(profile) => args.extend(["--profile".to_string(), profile.to_string()]),
        None => {}
    }
    run_command(&cargo, args)?;
    Ok(out_dir)
}

/// Runs `program` with `line[1..]` (`line[0]` names it in errors); its stdout on success.
fn run_command(program: &Path, line: Vec<String>) -> Result<String, TestkitError> {
    let out = Command::new(program)
        .args(&line[1..])
        .output()
        .map_err(|source| TestkitError::Spawn {
            binary: program.to_path_buf(),
            source,
        })?;
    if !out.status.success() {
        return Err(TestkitError::Failed {
            args: line,
            status: out.status,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The cargo output directory (`target/<profile>`) of the running test binary.
pub fn cargo_output_dir() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    // target/<profile>/deps/<test binary>
    let deps = exe.parent()?;
    Some(match deps.file_name() {
        Some(n) if n == "deps" => deps.parent()?.to_path_buf(),
        _ => deps.to_path_buf(),
    })
}

/// An experiment to run through the `seebelow` binary.
#[derive(Clone, Debug)]
pub struct Experiment {
    config: PathBuf,
    set: Vec<String>,
    plugin_path: Vec<PathBuf>,
    binary: Option<PathBuf>,
}

impl Experiment {
    /// The experiment file `config`, unchanged.
    pub fn new(config: impl Into<PathBuf>) -> Self {
        Self {
            config: config.into(),
            set: Vec::new(),
            plugin_path: Vec::new(),
            binary: None,
        }
    }
    /// Overrides a config key (`"sampler.plugin=thompson"`), as `--set` does.
    pub fn set(mut self, key_value: impl Into<String>) -> Self {
        self.set.push(key_value.into());
        self
    }
    /// Adds a plugin directory, searched before the defaults, as `--plugin-path` does.
    pub fn plugin_path(mut self, dir: impl Into<PathBuf>) -> Self {
        self.plugin_path.push(dir.into());
        self
    }
    /// Uses this `seebelow` binary instead of [`seebelow_binary`]'s.
    pub fn binary(mut self, path: impl Into<PathBuf>) -> Self {
        self.binary = Some(path.into());
        self
    }
    /// `seebelow check`: loads and configures every plugin without running anything.
    pub fn check(&self) -> Result<String, TestkitError> {
        let mut args = vec!["check".to_string(), self.config.display().to_string()];
        args.extend(self.common_args());
        self.invoke(args)
    }
    /// Runs into `out` (which must not hold another run) and reads the run directory back.
    pub fn run_into(&self, out: &Path) -> Result<RunDir, TestkitError> {
        let mut args = vec![
            "run".to_string(),
            self.config.display().to_string(),
            "--out".to_string(),
            out.display().to_string(),
        ];
        args.extend(self.common_args());
        self.invoke(args)?;
        RunDir::read(out)
    }
    fn common_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        for s in &self.set {
            args.extend(["--set".to_string(), s.clone()]);
        }
        for d in &self.plugin_path {
            args.extend(["--plugin-path".to_string(), d.display().to_string()]);
        }
        args
    }
    fn invoke(&self, args: Vec<String>) -> Result<String, TestkitError> {
        let binary = match &self.binary {
            Some(b) => b.clone(),
            None => seebelow_binary()?,
        };
        let mut line = vec![binary.display().to_string()];
        line.extend(args);
        run_command(&binary, line)
    }
}

/// One trial's records.
#[derive(Clone, Debug)]
pub struct Trial {
    /// The trial's directory.
    pub dir: PathBuf,
    /// `summary.json`.
    pub summary: TrialRecord,
    /// `palpations.csv`, one row per palpation.
    pub palpations: Vec<PalpationRow>,
    /// `waypoints.csv`.
    pub waypoints: Vec<WaypointRow>,
    /// `events.jsonl`.
    pub events: Vec<EventLine>,
    /// `safety.jsonl`.
    pub safety: Vec<SafetyLine>,
}

impl Trial {
    /// Reads the trial in `dir`.
    pub fn read(dir: &Path) -> Result<Self, RecordError> {
        Ok(Self {
            dir: dir.to_path_buf(),
            summary: seebelow_records::read_trial(dir)?,
            palpations: seebelow_records::read_csv(&dir.join("palpations.csv"))?,
            waypoints: seebelow_records::read_csv(&dir.join("waypoints.csv"))?,
            events: seebelow_records::read_jsonl(&dir.join("events.jsonl"))?,
            safety: seebelow_records::read_jsonl(&dir.join("safety.jsonl"))?,
        })
    }
}

/// A run directory's typed contents.
#[derive(Clone, Debug)]
pub struct RunDir {
    /// The directory.
    pub dir: PathBuf,
    /// `provenance.json`.
    pub provenance: Provenance,
    /// The trials, in order (one trial's files sit in the run directory itself, several in
    /// `trial-NNN/`).
    pub trials: Vec<Trial>,
}

impl RunDir {
    /// Reads the run in `dir`.
    pub fn read(dir: &Path) -> Result<Self, TestkitError> {
        let provenance: Provenance = seebelow_records::read_json(&dir.join("provenance.json"))?;
        let trials = if provenance.trials == 1 {
            vec![Trial::read(dir)?]
        } else {
            (0..provenance.trials)
                .map(|t| Trial::read(&dir.join(format!("trial-{t:03}"))))
                .collect::<Result<_, _>>()?
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            provenance,
            trials,
        })
    }
    /// The provenance entry of the plugin playing `role` (`"sampler"`, …).
    pub fn plugin(&self, role: &str) -> Option<&seebelow_records::PluginProvenance> {
        self.provenance.plugins.iter().find(|p| p.role == role)
    }
}

/// A fresh, empty directory under the system's temporary directory, for a run's output.
pub fn scratch_dir(label: &str) -> Result<PathBuf, TestkitError> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let dir = std::env::temp_dir().join(format!(
        "seebelow-testkit-{label}-{}-{n}-{nanos}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).map_err(|source| TestkitError::Io {
        path: dir.clone(),
        source,
    })?;
    Ok(dir)
}
