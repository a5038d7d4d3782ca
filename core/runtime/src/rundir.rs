//! Taking a run directory: refusing one that holds other data, and an exclusive lock so that two
//! runs never write into the same directory.

use std::fs::File;
use std::path::{Path, PathBuf};

use crate::error::RuntimeError;

/// Name of the lock file inside a run directory.
pub const LOCK_FILE: &str = ".seebelow.lock";

/// Files that mark a directory as a seebelow run directory.
const MARKERS: [&str; 2] = ["config.resolved.toml", "provenance.json"];

/// An exclusive hold on a run directory, released when dropped (or when the process dies: the
/// lock is an advisory `flock` on [`LOCK_FILE`], which the kernel drops with the process).
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    dir: PathBuf,
}

impl RunLock {
    /// The locked directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// What to do with a directory that already holds files.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Existing {
    /// Refuse it (the default).
    #[default]
    Refuse,
    /// Delete an earlier run's files first; refused when the directory is not a run directory.
    Replace,
    /// Keep its files (`--resume`): the directory must be a run directory.
    Keep,
}

/// Writes `text` to `path` atomically (temporary file, then rename), as every whole-file record
/// of a run directory is written.
pub(crate) fn write(path: &Path, text: &str) -> Result<(), RuntimeError> {
    seebelow_sdk::fs::write_atomic(path, text.as_bytes()).map_err(|e| RuntimeError::io(path, e))
}

fn err(dir: &Path, message: impl Into<String>) -> RuntimeError {
    RuntimeError::RunDirectory {
        path: dir.to_path_buf(),
        message: message.into(),
    }
}

/// True when `dir` holds the files of a seebelow run, or of a trial of a sweep variant (a
/// `summary.json` below a directory that holds a run's files).
pub fn is_run_dir(dir: &Path) -> bool {
    let marked = |d: &Path| MARKERS.iter().any(|m| d.join(m).is_file());
    marked(dir) || (dir.join("summary.json").is_file() && dir.parent().is_some_and(marked))
}

/// Creates (if needed) and locks `dir`, treating existing contents as `existing` says.
pub fn take(dir: &Path, existing: Existing) -> Result<RunLock, RuntimeError> {
    if dir.exists() && !dir.is_dir() {
        return Err(err(dir, "exists and is not a directory"));
    }
    std::fs::create_dir_all(dir).map_err(|e| RuntimeError::io(dir, e))?;
    let lock_path = dir.join(LOCK_FILE);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| RuntimeError::io(&lock_path, e))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(err(
                dir,
                "another seebelow run is writing into it (its lock is held); wait for it or choose another --out",
            ));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(RuntimeError::io(&lock_path, e)),
    }
    let others: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| RuntimeError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_none_or(|n| n != LOCK_FILE))
        .collect();
    if !others.is_empty() {
        match existing {
            Existing::Refuse => {
                return Err(err(
                    dir,
                    format!(
                        "is not empty ({} entries); choose another --out, pass --force to replace an earlier run, or --resume to continue it",
                        others.len()
                    ),
                ));
            }
            Existing::Replace | Existing::Keep if !is_run_dir(dir) => {
                return Err(err(
                    dir,
                    "holds files but no seebelow run (no config.resolved.toml or provenance.json); refusing to touch it",
                ));
            }
            Existing::Replace => {
                for p in others {
                    let removed = if p.is_dir() {
                        std::fs::remove_dir_all(&p)
                    } else {
                        std::fs::remove_file(&p)
                    };
                    removed.map_err(|e| RuntimeError::io(&p, e))?;
                }
            }
            Existing::Keep => {}
        }
    }
    Ok(RunLock {
        _file: file,
        dir: dir.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_is_taken_once_and_never_over_foreign_files() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run");
        let lock = take(&dir, Existing::Refuse).unwrap();
        // A second taker (even with --force) is refused while the first holds the lock.
        let e = take(&dir, Existing::Replace).unwrap_err().to_string();
        assert!(e.contains("another seebelow run"), "{e}");
        std::fs::write(dir.join("config.resolved.toml"), "x").unwrap();
        drop(lock);
        let e = take(&dir, Existing::Refuse).unwrap_err().to_string();
        assert!(e.contains("not empty"), "{e}");
        // --force removes an earlier run's files.
        std::fs::create_dir(dir.join("trial-000")).unwrap();
        let lock = take(&dir, Existing::Replace).unwrap();
        assert!(!dir.join("config.resolved.toml").exists());
        assert!(!dir.join("trial-000").exists());
        drop(lock);
        // A directory of other files is never deleted.
        let other = tmp.path().join("notes");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join("thesis.tex"), "x").unwrap();
        let e = take(&other, Existing::Replace).unwrap_err().to_string();
        assert!(e.contains("no seebelow run"), "{e}");
        assert!(other.join("thesis.tex").exists());
        // A file where the directory should be.
        let e = take(&other.join("thesis.tex"), Existing::Refuse)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a directory"), "{e}");
    }
}
