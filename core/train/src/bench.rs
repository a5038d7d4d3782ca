//! Episodes: real simulated trials through `seebelow-runtime` (the plugins loaded from the
//! plugin directories like `seebelow run` does), one per (world, budget, seed, sampler), run on
//! the runtime's worker pool into a scratch directory.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use seebelow_runtime::Experiment;
use seebelow_runtime::config::SourceMap;
use seebelow_runtime::experiment::{self, ProgressFn, Resolved, Unit};
use toml::{Table, Value};

use crate::config::Reward;
use crate::error::{TrainError, TrainResult};

/// One episode to run.
#[derive(Clone, Debug)]
pub struct Episode {
    /// The `[world]` table.
    pub world: Table,
    /// The `[sampler]` table (with `plugin`).
    pub sampler: Table,
    /// Palpation budget.
    pub budget: u32,
    /// Experiment seed (the trial seed derives from it).
    pub seed: u64,
}

/// The outcome of one episode: world-frame F-scores of the reconstruction (the located
/// surface) and of the tip-centre surface.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Outcome {
    /// `evaluation.world.fscore`.
    pub f_world: f64,
    /// `evaluation_tip.world.fscore` (0 when none).
    pub f_tip: f64,
    /// Palpations classified as tumor.
    pub hits: u32,
}

impl Outcome {
    /// The reward of this outcome.
    pub fn reward(&self, r: Reward) -> f64 {
        match r {
            Reward::World => self.f_world,
            Reward::Tip => self.f_tip,
            Reward::Mean => 0.5 * (self.f_world + self.f_tip),
        }
    }
}

/// The base experiment and the resolved plugins per sampler.
pub struct Bench {
    base: Experiment,
    plugin_dirs: Vec<PathBuf>,
    resolved: BTreeMap<String, Resolved>,
}

impl Bench {
    /// Loads the base experiment with `--set`-style overrides.
    pub fn new(base: &Path, overrides: &[String], plugin_dirs: &[PathBuf]) -> TrainResult<Bench> {
        let exp =
            Experiment::load(base, overrides).map_err(|e| TrainError::Experiment(e.to_string()))?;
        Ok(Bench {
            base: exp,
            plugin_dirs: plugin_dirs.to_vec(),
            resolved: BTreeMap::new(),
        })
    }

    /// The base experiment's `[world]` table.
    pub fn base_world(&self) -> Table {
        match self.base.table.get("world") {
            Some(Value::Table(t)) => t.clone(),
            _ => Table::new(),
        }
    }

    /// The experiment of an episode.
    pub fn experiment(&self, ep: &Episode) -> TrainResult<Experiment> {
        let mut table = self.base.table.clone();
        table.insert("world".into(), Value::Table(ep.world.clone()));
        table.insert("sampler".into(), Value::Table(ep.sampler.clone()));
        let mut rec = Table::new();
        rec.insert("plots".into(), Value::Boolean(false));
        rec.insert("waypoints".into(), Value::Boolean(false));
        rec.insert("estimate_every_palpation".into(), Value::Boolean(false));
        table.insert("recorder".into(), Value::Table(rec));
        if let Some(Value::Table(e)) = table.get_mut("experiment") {
            e.insert(
                "seed".into(),
                Value::Integer((ep.seed & (i64::MAX as u64)) as i64),
            );
            e.insert("trials".into(), Value::Integer(1));
            e.insert("palpations".into(), Value::Integer(i64::from(ep.budget)));
            e.remove("reference");
        }
        Experiment::from_table(&self.base.path, table, SourceMap::default())
            .map_err(|e| TrainError::Experiment(e.to_string()))
    }

    /// Resolves (once) the plugins of an experiment with `sampler` as its sampler.
    fn resolve(&mut self, sampler: &str, exp: &Experiment) -> TrainResult<()> {
        if !self.resolved.contains_key(sampler) {
            let r = experiment::resolve(exp, &self.plugin_dirs)
                .map_err(|e| TrainError::Experiment(e.to_string()))?;
            self.resolved.insert(sampler.to_string(), r);
        }
        Ok(())
    }

    /// Runs episodes on the worker pool (one per core); one result per episode, in order.
    /// A failed episode is an `Err` with its message.
    pub fn run(
        &mut self,
        episodes: &[Episode],
        progress: Option<ProgressFn>,
    ) -> TrainResult<Vec<Result<Outcome, String>>> {
        let mut exps = Vec::with_capacity(episodes.len());
        let mut names = Vec::with_capacity(episodes.len());
        for ep in episodes {
            let name = match ep.sampler.get("plugin") {
                Some(Value::String(s)) => s.clone(),
                _ => {
                    return Err(TrainError::Experiment(
                        "episode sampler without `plugin`".into(),
                    ));
                }
            };
            let exp = self.experiment(ep)?;
            self.resolve(&name, &exp)?;
            exps.push(exp);
            names.push(name);
        }
        let scratch = tempfile::tempdir().map_err(|e| TrainError::Io {
            path: std::env::temp_dir(),
            message: e.to_string(),
        })?;
        let mut units = Vec::with_capacity(exps.len());
        for (i, (exp, name)) in exps.iter().zip(&names).enumerate() {
            let resolved = self
                .resolved
                .get(name)
                .ok_or_else(|| TrainError::Experiment(format!("sampler `{name}` unresolved")))?;
            units.push(Unit {
                exp,
                resolved,
                trial: 0,
                dir: scratch.path().join(format!("ep-{i:05}")),
            });
        }
        let (results, _) = experiment::run_units(&units, None, progress);
        let mut out: Vec<Result<Outcome, String>> =
            vec![Err("episode did not run".to_string()); episodes.len()];
        for (i, r, _) in results {
            let Some(slot) = out.get_mut(i as usize) else {
                continue;
            };
            *slot = match r {
                Ok(s) => match &s.evaluation {
                    Some(e) => Ok(Outcome {
                        f_world: e.world.fscore,
                        f_tip: s.evaluation_tip.as_ref().map_or(0.0, |c| c.world.fscore),
                        hits: s.counts.hits,
                    }),
                    None => Err("the world has no ground truth to score against".into()),
                },
                Err(e) => Err(e.to_string()),
            };
        }
        Ok(out)
    }
}

/// A progress callback that prints a line every `every` palpations of `total`.
pub fn progress_lines(label: String, total: u64, every: u64) -> ProgressFn {
    let done = Arc::new(std::sync::atomic::AtomicU64::new(0));
    Arc::new(move |_p| {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        if every > 0 && (n.is_multiple_of(every) || n == total) {
            eprintln!("{label}: {n}/{total} palpations");
        }
    })
}
