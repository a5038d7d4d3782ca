//! Running an experiment: resolve its plugins ([`crate::resolve`]), take the run directory,
//! write its config and provenance, run its trials on the worker pool ([`crate::pool`], one
//! [`crate::trial`] each), and write `timing.json`. `--resume` keeps the trials that finished.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use seebelow_geometry::eval::Evaluation;

use crate::config::Experiment;
use crate::error::RuntimeError;
use crate::records::{
    self, RecordError, Resume, SCHEMA_VERSION, Status, Timing, TrialCounts, TrialTiming,
};
use crate::rundir::write;

pub use crate::pool::{Unit, UnitResult, run_units};
pub use crate::provenance::provenance;
pub use crate::resolve::{Resolved, check, plugin_dirs, resolve};
pub use crate::rundir::Existing;
pub use crate::seeds::{derive_seed, trial_seed};
pub use crate::trial::run_trial;

/// Progress of a running experiment, reported after every palpation.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Trial number.
    pub trial: u32,
    /// Palpations done in this trial.
    pub palpations: u32,
    /// Palpation budget per trial.
    pub budget: u32,
}

/// A progress callback.
pub type ProgressFn = Arc<dyn Fn(&Progress) + Send + Sync>;

/// How to run an experiment.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// The run directory.
    pub out_dir: PathBuf,
    /// Extra plugin directories (searched before the config's and the defaults).
    pub plugin_dirs: Vec<PathBuf>,
    /// Progress callback.
    pub progress: Option<ProgressFn>,
    /// What to do when the run directory already holds files (default: refuse).
    pub existing: Existing,
    /// Most trials run at once (`--jobs`); `None`: one per core.
    pub jobs: Option<std::num::NonZeroUsize>,
}

/// The result of one trial.
#[derive(Clone, Debug)]
pub struct TrialSummary {
    /// Trial number.
    pub trial: u32,
    /// Trial seed.
    pub seed: u64,
    /// Trial directory.
    pub dir: PathBuf,
    /// What the trial did.
    pub counts: TrialCounts,
    /// Scores of the reconstruction (the located surface) against the world's ground truth,
    /// when it has one.
    pub evaluation: Option<Evaluation>,
    /// The same for the tip-centre surface.
    pub evaluation_tip: Option<Evaluation>,
    /// The sampler's model behind its final estimate (name → value, units in the names).
    pub sampler_model: BTreeMap<String, f64>,
    /// Lateness of every control tick on a wall clock (s), for `timing.json`.
    pub lateness: Vec<f32>,
    /// Where the located tumor is, with the location's quality (`None` when nothing was
    /// located).
    pub tumor: Option<seebelow_records::LocatedTumor>,
}

impl TrialSummary {
    /// A trial that has done nothing yet.
    pub fn new(trial: u32, seed: u64, dir: &Path) -> Self {
        Self {
            trial,
            seed,
            dir: dir.to_path_buf(),
            counts: TrialCounts::default(),
            evaluation: None,
            evaluation_tip: None,
            sampler_model: BTreeMap::new(),
            lateness: Vec::new(),
            tumor: None,
        }
    }
}

/// The result of an experiment.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// The run directory.
    pub dir: PathBuf,
    /// One entry per trial.
    pub trials: Vec<TrialSummary>,
    /// Wall time (s).
    pub wall_s: f64,
}

fn record_error(dir: &Path, e: RecordError) -> RuntimeError {
    RuntimeError::RunDirectory {
        path: dir.to_path_buf(),
        message: e.to_string(),
    }
}

/// Runs an experiment: every trial, in parallel across cores, into `opts.out_dir`.
pub fn run(exp: &Experiment, opts: &RunOptions) -> Result<RunSummary, RuntimeError> {
    let start = Instant::now();
    let resolved = resolve(exp, &opts.plugin_dirs)?;
    let dir = &opts.out_dir;
    // Held until the run ends: no second run writes into the same directory.
    let _lock = crate::rundir::take(dir, opts.existing)?;
    let resuming = opts.existing == Existing::Keep;
    if resuming {
        check_same_experiment(exp, dir)?;
    }
    write(&dir.join("config.resolved.toml"), &exp.resolved_toml())?;

    let (kept, units) = plan(exp, &resolved, dir, resuming)?;
    let mut prov = provenance(exp, &resolved);
    if resuming {
        let earlier: Option<records::Provenance> =
            records::read_json(&dir.join("provenance.json")).ok();
        prov.resumed = earlier.map(|p| p.resumed).unwrap_or_default();
        prov.resumed.push(Resume {
            kept_trials: kept.iter().map(|t| t.trial).collect(),
            restarted_trials: units.iter().map(|u| u.trial).collect(),
        });
    }
    write(&dir.join("provenance.json"), &records::json_file(&prov))?;

    let (mut results, workers) = run_units(&units, opts.jobs, opts.progress.clone());
    // Unit indices back to trial numbers.
    for r in &mut results {
        if let Some(u) = units.get(r.0 as usize) {
            r.0 = u.trial;
        }
    }
    results.sort_by_key(|r| r.0);
    let wall_s = start.elapsed().as_secs_f64();
    let timing = Timing {
        schema_version: SCHEMA_VERSION,
        wall_s,
        workers,
        trials: results
            .iter()
            .map(|(trial, result, wall_s)| TrialTiming {
                trial: *trial,
                wall_s: *wall_s,
                tick_lateness: result
                    .as_ref()
                    .ok()
                    .and_then(|s| records::Lateness::of(&s.lateness)),
            })
            .collect(),
    };
    // A trial's own failure (e.g. a full disk) is reported before a failure to write timing.json.
    let timing_written = write(&dir.join("timing.json"), &records::json_file(&timing));
    let mut trials = kept;
    for (_, r, _) in results {
        trials.push(r?);
    }
    timing_written?;
    trials.sort_by_key(|t| t.trial);
    Ok(RunSummary {
        dir: dir.clone(),
        trials,
        wall_s,
    })
}

/// The trials to run (with `--resume`: the ones that did not finish, their directories
/// cleared) and the finished ones kept.
fn plan<'a>(
    exp: &'a Experiment,
    resolved: &'a Resolved,
    dir: &Path,
    resuming: bool,
) -> Result<(Vec<TrialSummary>, Vec<Unit<'a>>), RuntimeError> {
    let n = exp.experiment.trials;
    let mut kept = Vec::new();
    let mut units = Vec::new();
    for trial in 0..n {
        let tdir = match n {
            1 => dir.to_path_buf(),
            _ => dir.join(format!("trial-{trial:03}")),
        };
        if resuming {
            if let Some(done) = finished_trial(&tdir)? {
                kept.push(done);
                continue;
            }
            clear_trial(&tdir, n == 1)?;
        }
        units.push(Unit {
            exp,
            resolved,
            trial,
            dir: tdir,
        });
    }
    Ok((kept, units))
}

/// `--resume` continues only the experiment that the directory holds.
fn check_same_experiment(exp: &Experiment, dir: &Path) -> Result<(), RuntimeError> {
    let path = dir.join("config.resolved.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| RuntimeError::io(&path, e))?;
    let earlier: toml::Table = toml::from_str(&text).map_err(|e| RuntimeError::RunDirectory {
        path: dir.to_path_buf(),
        message: format!("config.resolved.toml is not valid TOML: {}", e.message()),
    })?;
    if earlier != exp.table {
        return Err(RuntimeError::RunDirectory {
            path: dir.to_path_buf(),
            message: "holds a different experiment than the one to resume (config.resolved.toml differs); resume with the directory's own config".into(),
        });
    }
    Ok(())
}

/// A trial that finished (`summary.json` says `ok`), read back for `--resume`; `None` when it
/// has to run again. A summary of another schema version is refused: one run directory never
/// mixes versions.
fn finished_trial(dir: &Path) -> Result<Option<TrialSummary>, RuntimeError> {
    let record = match records::read_trial(dir) {
        Ok(r) => r,
        Err(e @ RecordError::Version { .. }) => return Err(record_error(dir, e)),
        Err(_) => return Ok(None),
    };
    if record.status != Status::Ok {
        return Ok(None);
    }
    Ok(Some(TrialSummary {
        trial: record.trial,
        seed: record.seed,
        dir: dir.to_path_buf(),
        counts: record.counts.unwrap_or_default(),
        evaluation: record.evaluation,
        evaluation_tip: record.evaluation_tip,
        sampler_model: record.sampler_model,
        lateness: Vec::new(),
        tumor: record.tumor,
    }))
}

/// Removes an unfinished trial's files before it runs again (`--resume`); in a single-trial run
/// the trial's directory is the run directory, whose own files stay.
fn clear_trial(dir: &Path, is_run_dir: bool) -> Result<(), RuntimeError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    let keep = [
        "config.resolved.toml",
        "provenance.json",
        crate::rundir::LOCK_FILE,
    ];
    for e in entries.filter_map(Result::ok) {
        let p = e.path();
        let name = e.file_name();
        if is_run_dir && keep.iter().any(|k| name == *k) {
            continue;
        }
        let removed = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        removed.map_err(|e| RuntimeError::io(&p, e))?;
    }
    Ok(())
}
