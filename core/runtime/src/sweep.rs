//! Sweeps: many experiment files (variants) × their trials, optionally sharded across machines,
//! merged into one summary (`summary.json`, `summary.md`).
//!
//! Layout: `<out>/<variant>/config.resolved.toml`, `<out>/<variant>/provenance.json` and
//! `<out>/<variant>/trial-XXX/…` (one run directory per trial). A shard writes only its own trial
//! directories; `merge` reads any number of such trees and summarises every trial it finds, so
//! the union of all shards merges into the same summary as one unsharded sweep.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::config::{Experiment, ExperimentSection, Reference};
use crate::error::RuntimeError;
use crate::experiment::{ProgressFn, Resolved, Unit, provenance, resolve, run_units};
use crate::records::{self, SCHEMA_VERSION, Status, TrialCounts, TrialRecord};
use crate::rundir::Existing;
use crate::rundir::write;

/// Which part of a sweep to run: shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based shard number.
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `K/N` (1 ≤ K ≤ N).
    pub fn parse(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("shard `{s}`: expected K/N, e.g. 2/4"))?;
        let k: u32 = k
            .trim()
            .parse()
            .map_err(|_| format!("shard `{s}`: K is not a number"))?;
        let n: u32 = n
            .trim()
            .parse()
            .map_err(|_| format!("shard `{s}`: N is not a number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("shard `{s}`: need 1 ≤ K ≤ N"));
        }
        Ok(Shard { index: k, count: n })
    }

    /// True when work item `i` (0-based, over all variants' trials) belongs to this shard.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count as usize == (self.index - 1) as usize
    }
}

/// The experiment files named by `paths`: files as given, directories expanded to their
/// `*.toml` files (sorted), skipping files whose name starts with `_` (shared bases).
pub fn collect(paths: &[PathBuf]) -> Result<Vec<PathBuf>, RuntimeError> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| RuntimeError::io(p, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.extension().is_some_and(|x| x == "toml")
                        && f.file_name()
                            .and_then(|n| n.to_str())
                            .is_some_and(|n| !n.starts_with('_'))
                })
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

/// One variant of a sweep.
pub struct Variant {
    /// The experiment.
    pub exp: Experiment,
    /// Its plugins.
    pub resolved: Resolved,
}

/// Loads and resolves every variant; names must be unique.
pub fn load_variants(
    files: &[PathBuf],
    overrides: &[String],
    plugin_dirs: &[PathBuf],
) -> Result<Vec<Variant>, RuntimeError> {
    let mut variants: Vec<Variant> = Vec::new();
    for f in files {
        let exp = Experiment::load(f, overrides)?;
        if let Some(other) = variants
            .iter()
            .find(|v| v.exp.experiment.name == exp.experiment.name)
        {
            return Err(RuntimeError::Internal(format!(
                "variants {} and {} share the experiment name `{}`",
                other.exp.path.display(),
                f.display(),
                exp.experiment.name
            )));
        }
        let resolved = resolve(&exp, plugin_dirs)?;
        variants.push(Variant { exp, resolved });
    }
    Ok(variants)
}

/// Runs this shard's trials of every variant into `out`; returns how many trials ran.
///
/// Every trial directory this shard owns is taken first ([`crate::rundir::take`]): locked for
/// the sweep's duration and, when it already holds files, refused or (with
/// [`Existing::Replace`]) cleared, so nothing of an earlier sweep is overwritten unasked and
/// two sweeps never write one trial. Shards of one sweep own disjoint trials and may share
/// `out`. Trials that fail are recorded (their `summary.json` says why) and counted; the sweep
/// goes on.
pub fn run(
    variants: &[Variant],
    out: &Path,
    shard: Shard,
    existing: Existing,
    jobs: Option<std::num::NonZeroUsize>,
    progress: Option<ProgressFn>,
) -> Result<(usize, Vec<String>), RuntimeError> {
    let mut units = Vec::new();
    let mut i = 0usize;
    for v in variants {
        let vdir = out.join(&v.exp.experiment.name);
        for trial in 0..v.exp.experiment.trials {
            if shard.owns(i) {
                units.push(Unit {
                    exp: &v.exp,
                    resolved: &v.resolved,
                    trial,
                    dir: vdir.join(format!("trial-{trial:03}")),
                });
            }
            i += 1;
        }
    }
    // All taken before anything is written: a refused trial stops the sweep untouched.
    let _locks = units
        .iter()
        .map(|u| crate::rundir::take(&u.dir, existing))
        .collect::<Result<Vec<_>, _>>()?;
    for v in variants {
        let vdir = out.join(&v.exp.experiment.name);
        std::fs::create_dir_all(&vdir).map_err(|e| RuntimeError::io(&vdir, e))?;
        write(&vdir.join("config.resolved.toml"), &v.exp.resolved_toml())?;
        let prov = records::json_file(&provenance(&v.exp, &v.resolved));
        write(&vdir.join("provenance.json"), &prov)?;
    }
    let (results, _) = run_units(&units, jobs, progress);
    let failures = results
        .iter()
        .filter_map(|(i, r, _)| {
            r.as_ref().err().map(|e| {
                let u = units.get(*i as usize);
                format!(
                    "{} trial {}: {e}",
                    u.map_or("?", |u| u.exp.experiment.name.as_str()),
                    u.map_or(0, |u| u.trial)
                )
            })
        })
        .collect();
    Ok((units.len(), failures))
}

/// Statistics of one metric over trials.
#[derive(Clone, Debug, Default, Serialize, Deserialize, JsonSchema, PartialEq)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub std: f64,
    /// Maximum.
    pub max: f64,
    /// Minimum.
    pub min: f64,
    /// Number of values.
    pub n: usize,
}

impl Stat {
    /// Statistics of `v` (None when empty).
    pub fn of(v: &[f64]) -> Option<Stat> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Some(Stat {
            mean,
            std: var.sqrt(),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            n: v.len(),
        })
    }
}

/// One variant's summary.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
pub struct VariantSummary {
    /// Experiment name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Sampler plugin.
    pub sampler: String,
    /// Strategy plugin.
    pub strategy: String,
    /// Palpation budget per trial.
    pub budget: u32,
    /// Trials found.
    pub trials: usize,
    /// Trials that failed.
    pub failed: usize,
    /// Palpations per trial.
    pub palpations: Option<Stat>,
    /// Hits per trial.
    pub hits: Option<Stat>,
    /// World-frame F-score.
    pub fscore_world: Option<Stat>,
    /// Centred F-score.
    pub fscore_centred: Option<Stat>,
    /// World-frame Chamfer distance (m).
    pub chamfer_world_m: Option<Stat>,
    /// Centroid error (m).
    pub centroid_error_m: Option<Stat>,
    /// World-frame F-score of the tip-centre surface (not located).
    pub fscore_world_tip: Option<Stat>,
    /// Published reference results, quoted from the config.
    pub reference: Option<Reference>,
    /// Every trial's world-frame F-score, in trial order.
    pub fscores_world: Vec<f64>,
    /// Every trial's centred F-score, in trial order.
    pub fscores_centred: Vec<f64>,
    /// Every trial's tip-centre world-frame F-score, in trial order.
    pub fscores_world_tip: Vec<f64>,
}

/// The summary of a sweep (the sweep directory's `summary.json`).
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
pub struct SweepSummary {
    /// [`SCHEMA_VERSION`] of the records it was merged from.
    pub schema_version: u32,
    /// One entry per variant, in name order.
    pub variants: Vec<VariantSummary>,
}

/// What `merge` needs of a variant's `config.resolved.toml`.
#[derive(Deserialize)]
struct VariantConfig {
    experiment: ExperimentSection,
    #[serde(default)]
    sampler: Option<PluginName>,
    #[serde(default)]
    strategy: Option<PluginName>,
}

/// A role table's plugin name.
#[derive(Deserialize)]
struct PluginName {
    plugin: String,
}

fn run_dir_error(path: &Path, message: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::RunDirectory {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// The variant directories of one sweep output directory, sorted.
fn variant_dirs(dir: &Path) -> Result<Vec<PathBuf>, RuntimeError> {
    if !dir.is_dir() {
        return Err(run_dir_error(
            dir,
            "is not a directory (expected a sweep output directory)",
        ));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| RuntimeError::io(dir, e))?;
    let mut vdirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    vdirs.sort();
    vdirs.retain(|v| v.join("config.resolved.toml").is_file());
    if vdirs.is_empty() {
        return Err(run_dir_error(
            dir,
            "is not a sweep output directory (no variant directory with config.resolved.toml)",
        ));
    }
    Ok(vdirs)
}

/// A variant directory's trial directories that hold a `summary.json`, sorted.
fn trial_dirs(vdir: &Path) -> Result<Vec<PathBuf>, RuntimeError> {
    let mut tdirs: Vec<PathBuf> = std::fs::read_dir(vdir)
        .map_err(|e| RuntimeError::io(vdir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("trial-"))
                && p.join("summary.json").is_file()
        })
        .collect();
    tdirs.sort();
    Ok(tdirs)
}

/// One variant's config and trial records, by trial directory name.
type Found = BTreeMap<String, (VariantConfig, BTreeMap<String, TrialRecord>)>;

/// Reads every `<dir>/<variant>/trial-*/summary.json` under `dirs` and summarises per variant.
/// Trial records of another schema version than this seebelow's, or of several versions, are
/// refused with the directories that hold each.
pub fn merge(dirs: &[PathBuf]) -> Result<SweepSummary, RuntimeError> {
    let mut found: Found = BTreeMap::new();
    let mut versions: BTreeMap<u32, PathBuf> = BTreeMap::new();
    for dir in dirs {
        for vdir in variant_dirs(dir)? {
            let cfg_path = vdir.join("config.resolved.toml");
            let text =
                std::fs::read_to_string(&cfg_path).map_err(|e| RuntimeError::io(&cfg_path, e))?;
            let config: VariantConfig =
                toml::from_str(&text).map_err(|e| RuntimeError::Output {
                    path: cfg_path.clone(),
                    message: e.to_string(),
                })?;
            let name = vdir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let entry = found
                .entry(name)
                .or_insert_with(|| (config, BTreeMap::new()));
            for tdir in trial_dirs(&vdir)? {
                let path = tdir.join("summary.json");
                let version = records::file_version(&path).map_err(|e| run_dir_error(&tdir, e))?;
                versions.entry(version).or_insert_with(|| tdir.clone());
                let key = tdir
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                if version == SCHEMA_VERSION && !entry.1.contains_key(&key) {
                    let record = records::read_trial(&tdir).map_err(|e| run_dir_error(&tdir, e))?;
                    entry.1.insert(key, record);
                }
            }
        }
    }
    check_versions(&versions)?;
    let variants = found
        .into_iter()
        .map(|(name, (cfg, trials))| summarise(name, &cfg, &trials))
        .collect();
    Ok(SweepSummary {
        schema_version: SCHEMA_VERSION,
        variants,
    })
}

/// Refuses trial records of several schema versions, or of one this seebelow does not read.
fn check_versions(versions: &BTreeMap<u32, PathBuf>) -> Result<(), RuntimeError> {
    let mixed = versions.len() > 1;
    let Some((version, dir)) = versions.iter().find(|(v, _)| **v != SCHEMA_VERSION) else {
        return Ok(());
    };
    let listing: Vec<String> = versions
        .iter()
        .map(|(v, d)| format!("version {v} (e.g. {})", d.display()))
        .collect();
    let message = match mixed {
        true => format!(
            "the trials to merge were written with different record schema versions: {}; merge only runs of one seebelow version",
            listing.join(", ")
        ),
        false => format!(
            "summary.json has record schema version {version}, this seebelow reads version {SCHEMA_VERSION}"
        ),
    };
    Err(run_dir_error(dir, message))
}

/// One variant's statistics over its trials.
fn summarise(
    name: String,
    cfg: &VariantConfig,
    trials: &BTreeMap<String, TrialRecord>,
) -> VariantSummary {
    let ok: Vec<&TrialRecord> = trials.values().filter(|t| t.status == Status::Ok).collect();
    let collect = |f: &dyn Fn(&TrialRecord) -> Option<f64>| -> Vec<f64> {
        ok.iter().filter_map(|t| f(t)).collect()
    };
    let world = |t: &TrialRecord| t.evaluation.as_ref().map(|e| e.world);
    let fscores_world = collect(&|t| world(t).map(|s| s.fscore));
    let fscores_centred = collect(&|t| t.evaluation.as_ref().map(|e| e.centred.fscore));
    let fscores_world_tip = collect(&|t| t.evaluation_tip.as_ref().map(|e| e.world.fscore));
    // Non-finite values (a trial with no reconstruction has no Chamfer distance) are left out.
    let finite = |v: Vec<f64>| v.into_iter().filter(|x| x.is_finite()).collect::<Vec<_>>();
    let counts = |f: fn(&TrialCounts) -> f64| collect(&|t| t.counts.as_ref().map(f));
    VariantSummary {
        description: cfg.experiment.description.clone(),
        sampler: cfg
            .sampler
            .as_ref()
            .map(|p| p.plugin.clone())
            .unwrap_or_default(),
        strategy: cfg
            .strategy
            .as_ref()
            .map(|p| p.plugin.clone())
            .unwrap_or_default(),
        budget: cfg.experiment.palpations,
        trials: trials.len(),
        failed: trials.len() - ok.len(),
        palpations: Stat::of(&counts(|c| f64::from(c.palpations))),
        hits: Stat::of(&counts(|c| f64::from(c.hits))),
        fscore_world: Stat::of(&fscores_world),
        fscore_centred: Stat::of(&fscores_centred),
        chamfer_world_m: Stat::of(&finite(collect(&|t| world(t).map(|s| s.chamfer_m)))),
        centroid_error_m: Stat::of(&finite(collect(&|t| world(t).map(|s| s.centroid_error_m)))),
        fscore_world_tip: Stat::of(&fscores_world_tip),
        reference: cfg.experiment.reference.clone(),
        fscores_world,
        fscores_centred,
        fscores_world_tip,
        name,
    }
}

fn fmt_stat(s: &Option<Stat>, digits: usize) -> (String, String) {
    match s {
        Some(s) => (
            format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std),
            format!("{:.*}", digits, s.max),
        ),
        None => ("–".into(), "–".into()),
    }
}

/// The summary as a Markdown report.
pub fn markdown(summary: &SweepSummary) -> String {
    let mut s = String::from("# Sweep summary\n\n");
    s.push_str(
        "F-scores at r = 3 mm (unless a variant's `[evaluation]` says otherwise), over the trials \
         that finished. The reconstruction is the **located** tumor surface (each contact moved \
         from the tip centre down to the rigid surface under it, from the trial's own \
         force–indentation data; docs/reconstruction.md). **World** scores it where it was \
         found (localisation counts), with its centroid error and Chamfer distance; **centred** \
         moves both surfaces to their own centroids first, the protocol of the paper's \
         evaluation; **tip, world** scores the raw tip-centre surface. Simulated results; the \
         paper's numbers are quoted as published and are **hardware results, centred**.\n\n",
    );
    s.push_str("| variant | sampler | strategy | #P | trials | F world mean ± sd | F world max | centroid (mm) | Chamfer (mm) | F centred mean ± sd | F centred max | F tip, world | hits | paper mean (hw, centred) | paper max (hw, centred) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for v in &summary.variants {
        let (wm, wx) = fmt_stat(&v.fscore_world, 2);
        let (cm, cx) = fmt_stat(&v.fscore_centred, 2);
        let (tip, _) = fmt_stat(&v.fscore_world_tip, 2);
        let mm = |s: &Option<Stat>| {
            s.as_ref()
                .map_or("–".into(), |c| format!("{:.1}", c.mean * 1000.0))
        };
        let (centroid, chamfer) = (mm(&v.centroid_error_m), mm(&v.chamfer_world_m));
        let hits = v
            .hits
            .as_ref()
            .map_or("–".into(), |h| format!("{:.1}", h.mean));
        let r = |pick: fn(&Reference) -> Option<f64>| {
            v.reference
                .as_ref()
                .and_then(pick)
                .map_or("–".into(), |x| format!("{x:.2}"))
        };
        let trials = if v.failed > 0 {
            format!("{} ({} failed)", v.trials, v.failed)
        } else {
            v.trials.to_string()
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            v.name,
            v.sampler,
            v.strategy,
            v.budget,
            trials,
            wm,
            wx,
            centroid,
            chamfer,
            cm,
            cx,
            tip,
            hits,
            r(|r| r.mean_f),
            r(|r| r.max_f)
        ));
    }
    s
}

/// Writes `summary.json`, `summary.md` and, when trials were scored, the F-score plots
/// `fscore_world.png`, `fscore_centred.png` and (with tip-centre scores)
/// `fscore_world_tip.png` into `out`.
pub fn write_summary(summary: &SweepSummary, out: &Path) -> Result<(), RuntimeError> {
    std::fs::create_dir_all(out).map_err(|e| RuntimeError::io(out, e))?;
    write(&out.join("summary.json"), &records::json_file(summary))?;
    write(&out.join("summary.md"), &markdown(summary))?;
    type Pick = fn(&VariantSummary) -> Vec<f64>;
    let world: Pick = |v| v.fscores_world.clone();
    let centred: Pick = |v| v.fscores_centred.clone();
    let tip: Pick = |v| v.fscores_world_tip.clone();
    for (name, metric, pick) in [
        ("fscore_world.png", "world-frame F-score", world),
        ("fscore_centred.png", "centred F-score", centred),
        (
            "fscore_world_tip.png",
            "world-frame F-score, tip-centre surface",
            tip,
        ),
    ] {
        let series: Vec<(String, Vec<f64>)> = summary
            .variants
            .iter()
            .map(|v| (v.name.clone(), pick(v)))
            .filter(|(_, f)| !f.is_empty())
            .collect();
        if !series.is_empty() {
            let path = out.join(name);
            seebelow_plots::plot_sweep_metric(&path, metric, &series).map_err(|e| {
                RuntimeError::Output {
                    path: path.clone(),
                    message: e.to_string(),
                }
            })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn variant(name: &str, world: &[f64], tip: &[f64]) -> VariantSummary {
        VariantSummary {
            name: name.into(),
            description: String::new(),
            sampler: "s".into(),
            strategy: "t".into(),
            budget: 10,
            trials: world.len(),
            failed: 0,
            palpations: None,
            hits: None,
            fscore_world: Stat::of(world),
            fscore_centred: Stat::of(world),
            chamfer_world_m: None,
            centroid_error_m: None,
            fscore_world_tip: Stat::of(tip),
            reference: None,
            fscores_world: world.to_vec(),
            fscores_centred: world.to_vec(),
            fscores_world_tip: tip.to_vec(),
        }
    }

    #[test]
    fn summary_plots_follow_the_scores_present() {
        let png =
            |d: &Path, f: &str| std::fs::read(d.join(f)).is_ok_and(|b| b.starts_with(b"\x89PNG"));
        let dir = tempfile::tempdir().unwrap();
        let with = SweepSummary {
            schema_version: SCHEMA_VERSION,
            variants: vec![
                variant("a", &[0.5, 0.6], &[0.8, 0.9]),
                variant("b", &[0.1], &[]),
            ],
        };
        write_summary(&with, dir.path()).unwrap();
        for f in [
            "fscore_world.png",
            "fscore_centred.png",
            "fscore_world_tip.png",
        ] {
            assert!(png(dir.path(), f), "{f}");
        }
        let dir = tempfile::tempdir().unwrap();
        let without = SweepSummary {
            schema_version: SCHEMA_VERSION,
            variants: vec![variant("a", &[0.5], &[])],
        };
        write_summary(&without, dir.path()).unwrap();
        assert!(png(dir.path(), "fscore_world.png"));
        assert!(!dir.path().join("fscore_world_tip.png").exists());
    }

    #[test]
    fn shards_partition_the_work() {
        let shards: Vec<Shard> = (1..=3).map(|k| Shard { index: k, count: 3 }).collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.owns(i)).count(), 1);
        }
        assert!(Shard::parse("0/3").is_err());
        assert!(Shard::parse("4/3").is_err());
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
    }

    #[test]
    fn stats_match_hand_computation() {
        let s = Stat::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.max, s.n), (1.0, 4.0, 4));
        assert!(Stat::of(&[]).is_none());
    }
}

/// What `seebelow sweep --emit-slurm` writes: a job array of shards, then a merge.
#[derive(Clone, Debug)]
pub struct SlurmPlan {
    /// The `seebelow` executable the jobs run (absolute).
    pub exe: PathBuf,
    /// Experiment files and directories, as given to `sweep` (made absolute).
    pub paths: Vec<PathBuf>,
    /// Number of shards (array tasks).
    pub shards: u32,
    /// CPUs per array task, and the shard's `--jobs`.
    pub cpus_per_task: u32,
    /// The merged sweep's directory; shard `K` writes `OUT/shards/K`.
    pub out: PathBuf,
    /// `--set` overrides passed to every shard.
    pub overrides: Vec<String>,
    /// `--plugin-path` directories passed to every shard.
    pub plugin_dirs: Vec<PathBuf>,
    /// Job name.
    pub name: String,
}

/// Quotes `s` for a POSIX shell: unchanged when it is made only of safe characters, in single
/// quotes otherwise.
pub fn shell_quote(s: &str) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c);
    if !s.is_empty() && s.chars().all(safe) {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

impl SlurmPlan {
    fn line(words: impl IntoIterator<Item = String>) -> String {
        words
            .into_iter()
            .map(|w| shell_quote(&w))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The files to write, by name: `sweep.sbatch` (the array), `merge.sbatch` and `submit.sh`
    /// (submits the array, then the merge with `--dependency=afterok`).
    pub fn scripts(&self) -> Vec<(&'static str, String)> {
        let s = |p: &Path| p.display().to_string();
        let shards_dir = self.out.join("shards");
        let mut shard = vec![s(&self.exe), "sweep".to_string()];
        shard.extend(self.paths.iter().map(|p| s(p)));
        for o in &self.overrides {
            shard.extend(["--set".to_string(), o.clone()]);
        }
        for d in &self.plugin_dirs {
            shard.extend(["--plugin-path".to_string(), s(d)]);
        }
        let sweep = format!(
            "#!/bin/bash\n\
             # Written by `seebelow sweep --emit-slurm`: shard K of {n} per array task.\n\
             #SBATCH --job-name={name}\n\
             #SBATCH --array=1-{n}\n\
             #SBATCH --cpus-per-task={c}\n\
             set -euo pipefail\n\
             K=${{SLURM_ARRAY_TASK_ID:?run me with sbatch}}\n\
             {cmd} --shard \"$K/{n}\" --jobs \"${{SLURM_CPUS_PER_TASK:-{c}}}\" --out {shards}/\"$K\"\n",
            n = self.shards,
            name = shell_quote(&self.name),
            c = self.cpus_per_task,
            cmd = Self::line(shard),
            shards = shell_quote(&s(&shards_dir)),
        );
        let merge = format!(
            "#!/bin/bash\n\
             # Written by `seebelow sweep --emit-slurm`: merges the {n} shards into one summary.\n\
             #SBATCH --job-name={name}-merge\n\
             #SBATCH --cpus-per-task=1\n\
             set -euo pipefail\n\
             {exe} merge {dirs} --out {out}\n",
            n = self.shards,
            name = shell_quote(&self.name),
            exe = shell_quote(&s(&self.exe)),
            dirs = (1..=self.shards)
                .map(|k| shell_quote(&s(&shards_dir.join(k.to_string()))))
                .collect::<Vec<_>>()
                .join(" "),
            out = shell_quote(&s(&self.out)),
        );
        let submit = "#!/bin/bash\n\
             # Submits the shards as a job array, then the merge once every shard succeeded.\n\
             set -euo pipefail\n\
             cd \"$(dirname \"$0\")\"\n\
             array=$(sbatch --parsable sweep.sbatch)\n\
             array=${array%%;*}\n\
             sbatch --parsable --dependency=\"afterok:$array\" merge.sbatch\n"
            .to_string();
        vec![
            ("sweep.sbatch", sweep),
            ("merge.sbatch", merge),
            ("submit.sh", submit),
        ]
    }
}

#[cfg(test)]
mod slurm_tests {
    use super::*;

    #[test]
    fn shell_quoting_survives_spaces_quotes_and_empty_words() {
        assert_eq!(shell_quote("runs/a-1"), "runs/a-1");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("$HOME"), "'$HOME'");
    }
}
