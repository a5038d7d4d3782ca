//! The runtime's typed errors.

use std::fmt;
use std::path::{Path, PathBuf};

use seebelow_sdk::{ErrorKind, Role};
use thiserror::Error;

/// A position in a config file (1-based line and column; 0 when unknown).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The file (or `--set …` for a command-line override).
    pub file: PathBuf,
    /// Line, 1-based.
    pub line: usize,
    /// Column, 1-based (in characters).
    pub column: usize,
}

impl Location {
    /// A location naming only a file.
    pub fn file(path: &Path) -> Self {
        Self {
            file: path.to_path_buf(),
            line: 0,
            column: 0,
        }
    }
    /// The location of byte `offset` in `text`, read from `path`.
    pub fn at(path: &Path, text: &str, offset: usize) -> Self {
        let offset = offset.min(text.len());
        let before = &text[..text.floor_char_boundary(offset)];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        Self {
            file: path.to_path_buf(),
            line,
            column,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}", self.file.display())
        } else {
            write!(f, "{}:{}:{}", self.file.display(), self.line, self.column)
        }
    }
}

/// A config problem, located.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read (missing, not a regular file, too large, not UTF-8).
    #[error("config {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: seebelow_sdk::fs::ReadError,
    },
    /// The file is not valid TOML.
    #[error("{location}: invalid TOML: {message}")]
    Syntax {
        /// Where.
        location: Location,
        /// The parser's message.
        message: String,
    },
    /// A key is unknown or its value is invalid.
    #[error("{location}: key `{key}`: {message}")]
    Invalid {
        /// Where the key was written.
        location: Location,
        /// The dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A `--set` override is malformed.
    #[error("--set {spec}: {message}")]
    Override {
        /// The override as given.
        spec: String,
        /// What is wrong.
        message: String,
    },
}

/// A problem loading a plugin library or finding a plugin.
#[derive(Debug, Error)]
pub enum LoadError {
    /// The library could not be opened.
    #[error("cannot load plugin library {}: {message}", path.display())]
    Open {
        /// The library.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// A required symbol is missing.
    #[error("{} is not a seebelow plugin library: missing symbol `{symbol}`", path.display())]
    NotAPlugin {
        /// The library.
        path: PathBuf,
        /// The missing symbol.
        symbol: &'static str,
    },
    /// The library speaks another ABI version.
    #[error(
        "{} was built for plugin ABI version {found}, but this host speaks ABI version {expected}; rebuild the plugin against seebelow-sdk with ABI {expected}",
        path.display()
    )]
    AbiMismatch {
        /// The library.
        path: PathBuf,
        /// Its ABI version.
        found: u32,
        /// The host's ABI version.
        expected: u32,
    },
    /// The library's descriptor is malformed.
    #[error("{}: malformed plugin descriptor: {message}", path.display())]
    Malformed {
        /// The library.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No plugin of that name and role was found.
    #[error("{}", not_found_message(name, *role, available, skipped, searched))]
    NotFound {
        /// The name asked for.
        name: String,
        /// The role asked for.
        role: Role,
        /// Names of the plugins of that role that are available.
        available: Vec<String>,
        /// Libraries that were skipped while scanning, with the reason.
        skipped: Vec<String>,
        /// The directories searched, in order (empty for a library named by `library = …`).
        searched: Vec<PathBuf>,
    },
    /// The plugin exists but plays another role.
    #[error("plugin `{name}` is a {actual} plugin, but [{}] needs a {expected} plugin", expected.table())]
    WrongRole {
        /// The plugin.
        name: String,
        /// The role the table needs.
        expected: Role,
        /// The role it plays.
        actual: Role,
    },
    /// Two library files export a plugin of the same role and name.
    #[error(
        "{role} plugin `{name}` is exported by two libraries: {} and {}; remove one from the plugin path or choose one with `library = \"…\"` in [{}]",
        first.display(),
        second.display(),
        role.table()
    )]
    Duplicate {
        /// The plugin name.
        name: String,
        /// Its role.
        role: Role,
        /// The library found first.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// The file is not a whole ELF library for this host (truncated, corrupt, foreign).
    #[error("{} is not a loadable library: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A plugin directory named explicitly does not exist.
    #[error("plugin directory {}: {message}", path.display())]
    MissingDir {
        /// The directory.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

fn not_found_message(
    name: &str,
    role: Role,
    available: &[String],
    skipped: &[String],
    searched: &[PathBuf],
) -> String {
    let mut s = format!("no {role} plugin named `{name}`");
    if available.is_empty() {
        s.push_str(&format!(
            "; no {role} plugins were found (check [plugins] paths)"
        ));
    } else {
        s.push_str(&format!(
            "; available {role} plugins: {}",
            available.join(", ")
        ));
    }
    if !searched.is_empty() {
        s.push_str("\n  searched, in order:");
        for d in searched {
            let note = if d.is_dir() { "" } else { " (missing)" };
            s.push_str(&format!("\n    {}{note}", d.display()));
        }
        s.push_str("\n  (add a directory with --plugin-path DIR, [plugins] paths or $SEEBELOW_PLUGIN_PATH)");
    }
    for k in skipped {
        s.push_str(&format!("\n  skipped: {k}"));
    }
    s
}

/// How a plugin call failed.
#[derive(Clone, Debug, PartialEq)]
pub enum Failure {
    /// The plugin returned an error (or panicked, `ErrorKind::Panic`).
    Plugin(ErrorKind),
    /// The plugin returned a non-finite number.
    NonFinite,
    /// The plugin returned something inconsistent (an invalid cell, a wrong length …).
    Invalid,
}

/// A failed call into a plugin, naming the plugin and the call.
#[derive(Clone, Debug, Error, PartialEq)]
#[error(
    "plugin `{plugin}` ({role}) failed in `{call}`: {}{message}",
    failure_prefix(failure)
)]
pub struct CallError {
    /// The plugin's name.
    pub plugin: String,
    /// Its role.
    pub role: Role,
    /// The call that failed.
    pub call: &'static str,
    /// How it failed.
    pub failure: Failure,
    /// The message.
    pub message: String,
    /// For config errors: the offending key, relative to the plugin's table.
    pub key: Option<String>,
}

fn failure_prefix(f: &Failure) -> &'static str {
    match f {
        Failure::Plugin(ErrorKind::Panic) => "",
        Failure::Plugin(_) => "",
        Failure::NonFinite => "returned a non-finite value: ",
        Failure::Invalid => "returned an invalid value: ",
    }
}

/// Anything that stops an experiment.
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// A config problem.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A plugin library problem.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// A plugin call failed.
    #[error(transparent)]
    Call(#[from] CallError),
    /// The safety stage stopped the experiment.
    #[error("safety stop during palpation {palpation}: {cause}")]
    Safety {
        /// The palpation's number.
        palpation: u32,
        /// Why.
        cause: String,
    },
    /// Writing the run directory failed.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Encoding an output file failed.
    #[error("cannot write {}: {message}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Too many palpations in a row were aborted: the trial is not measuring anything.
    #[error(
        "{count} palpations in a row were aborted (the last: {last}); {hint} (limit: control.max_consecutive_aborts)"
    )]
    Aborting {
        /// Aborted palpations in a row.
        count: u32,
        /// Why the last one was aborted.
        last: String,
        /// What to look at.
        hint: String,
    },
    /// The run was interrupted (SIGINT/SIGTERM) before palpation `palpation`.
    #[error("interrupted before palpation {palpation}; the robot was retracted")]
    Interrupted {
        /// Palpations completed in the trial.
        palpation: u32,
    },
    /// The run directory cannot be used (not empty, in use by another run).
    #[error("run directory {}: {message}", path.display())]
    RunDirectory {
        /// The directory.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A signal stopped `calibrate-sensor`; the robot was told to hold where it was (in free
    /// air, where the calibration moves it).
    #[error(
        "calibrate-sensor interrupted (signal) at pose {pose} of {poses}; the robot holds where it was"
    )]
    CalibrationInterrupted {
        /// The pose it was moving to or resting at (1-based).
        pose: usize,
        /// Poses in the plan.
        poses: usize,
    },
    /// A calibration move was refused before the arm moved.
    #[error("calibrate-sensor --{key}: {message}")]
    Plan {
        /// The option (`lift-m`, `tilt-rad`, …).
        key: &'static str,
        /// Why.
        message: String,
    },
    /// An actor or thread stopped unexpectedly.
    #[error("runtime failure: {0}")]
    Internal(String),
}

impl RuntimeError {
    /// Wraps an I/O error with its path.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        RuntimeError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
