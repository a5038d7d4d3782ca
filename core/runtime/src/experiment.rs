//! Running an experiment: resolve plugins, then run each trial's actor graph, writing the run
//! directory as it goes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use actix::prelude::*;
use seebelow_geometry::eval::{EvalParams, Evaluation, Scores, evaluate};
use seebelow_sdk::*;
use serde_json::json;

use crate::actors::*;
use crate::clock::{Clock, RealTimeClock, VirtualClock};
use crate::config::{ClockMode, Experiment};
use crate::control::{self, ControlLoop, PalpationRequest};
use crate::error::{CallError, Failure, RuntimeError};
use crate::loader::{self, Library, PluginInfo, Registry};
use crate::plugin::*;
use crate::recorder::{Plots, Record, Recorder};
use crate::safety::{SafetyStage, Workspace};
use crate::sensing::Sensing;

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

pub use crate::rundir::Existing;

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
    pub existing: crate::rundir::Existing,
    /// Most trials run at once (`--jobs`); `None`: one per core.
    pub jobs: Option<std::num::NonZeroUsize>,
}

/// The result of one trial.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct TrialSummary {
    /// Trial number.
    pub trial: u32,
    /// Trial seed.
    pub seed: u64,
    /// Trial directory (not serialised, so that summaries of identical runs are identical).
    #[serde(skip)]
    pub dir: PathBuf,
    /// Palpations run.
    pub palpations: u32,
    /// Palpations classified as tumor.
    pub hits: u32,
    /// Reconstruction points.
    pub reconstruction_points: usize,
    /// Triangles in the reconstruction.
    pub reconstruction_triangles: usize,
    /// Control ticks run.
    pub ticks: u64,
    /// Simulated (or real) time spent palpating (s).
    pub palpation_time_s: f64,
    /// Clock overruns (real-time clock).
    pub overruns: u64,
    /// Safety interventions.
    pub safety_events: usize,
    /// Scores of the reconstruction against the world's ground truth, when it has one.
    #[serde(skip)]
    pub evaluation: Option<Evaluation>,
    /// The same for the offset-corrected reconstruction, when `[evaluation]` asks for one.
    #[serde(skip)]
    pub evaluation_corrected: Option<Evaluation>,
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

/// The plugins an experiment uses, resolved once.
pub struct Resolved {
    /// Per role: plugin and library.
    pub plugins: BTreeMap<Role, (PluginInfo, Arc<Library>)>,
    /// Libraries skipped while scanning, with the reason.
    pub skipped: Vec<String>,
}

/// The search directories for an experiment.
pub fn plugin_dirs(exp: &Experiment, extra: &[PathBuf]) -> Vec<PathBuf> {
    let mut dirs = extra.to_vec();
    dirs.extend(exp.plugin_dirs());
    dirs.extend(loader::default_dirs());
    dirs
}

/// Finds every plugin the experiment names; fails on the first one missing or ambiguous, and
/// when a directory of `extra_dirs` (`--plugin-path`) does not exist. Libraries skipped while
/// scanning are logged as warnings and kept in [`Resolved::skipped`].
pub fn resolve(exp: &Experiment, extra_dirs: &[PathBuf]) -> Result<Resolved, RuntimeError> {
    loader::check_dirs(extra_dirs)?;
    let needs_scan = exp.roles.values().any(|t| t.library.is_none());
    let registry = if needs_scan {
        Registry::scan(&plugin_dirs(exp, extra_dirs))
    } else {
        Registry::default()
    };
    for s in &registry.skipped {
        tracing::warn!("skipped: {s}");
    }
    let mut plugins = BTreeMap::new();
    for (role, table) in &exp.roles {
        let found = registry.resolve(*role, &table.plugin, table.library.as_deref())?;
        plugins.insert(*role, found);
    }
    Ok(Resolved {
        plugins,
        skipped: registry.skipped,
    })
}

/// Checks an experiment without running it: resolves and creates every plugin once.
pub fn check(exp: &Experiment, extra_dirs: &[PathBuf]) -> Result<Resolved, RuntimeError> {
    let resolved = resolve(exp, extra_dirs)?;
    let dir = std::env::temp_dir();
    let mut plugins = create_plugins(exp, &resolved, 0, exp.experiment.seed, &dir)?;
    // Everything up to the first motion: one scan, registered (no robot command is sent), so
    // that an ROI off the scanned surface or a grid the registration refuses fails here too.
    let cloud = plugins.scene.capture()?;
    let registered = plugins
        .registration
        .register(&cloud)
        .map_err(|e| config_or_call(exp, e))?;
    check_grid(exp, &registered.grid)?;
    drop(plugins);
    Ok(resolved)
}

/// A registered grid must have cells to palpate: none means the ROI misses the scanned surface.
fn check_grid(exp: &Experiment, grid: &Grid) -> Result<usize, RuntimeError> {
    let valid = grid.cells.iter().filter(|c| c.valid != 0).count();
    if valid == 0 {
        return Err(RuntimeError::Config(exp.plugin_config_error(
            Role::Registration,
            Some("roi"),
            &format!(
                "the registered grid has no valid cell ({} cells, none on the scanned surface): the ROI does not lie on the scan",
                grid.cells.len()
            ),
        )));
    }
    Ok(valid)
}

/// SplitMix64: derives independent seeds from one.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of trial `trial`.
pub fn trial_seed(experiment_seed: u64, trial: u32) -> u64 {
    derive_seed(experiment_seed, 1 + trial as u64)
}

/// One trial's plugin instances.
struct Plugins {
    world: Option<WorldHandle>,
    scene: SceneHandle,
    sensor: ForceSensorHandle,
    robot: RobotHandle,
    registration: RegistrationHandle,
    sampler: SamplerHandle,
    strategy: StrategyHandle,
    reconstructor: ReconstructorHandle,
    /// A second reconstructor with the tip-offset correction, when `[evaluation]` asks for it.
    corrected: Option<ReconstructorHandle>,
}

fn create_plugins(
    exp: &Experiment,
    resolved: &Resolved,
    trial: u32,
    seed: u64,
    dir: &Path,
) -> Result<Plugins, RuntimeError> {
    let run_dir = dir.to_string_lossy().into_owned();
    let safety = SafetyLimits {
        hard_force_limit_n: exp.safety.hard_force_limit_n,
        max_command_force_n: exp.safety.max_command_force_n,
        max_speed_m_s: exp.safety.max_speed_m_s,
    };
    let make_with = |role: Role,
                     world: Option<&WorldHandle>,
                     extra: Option<(&str, toml::Value)>|
     -> Result<Instance, RuntimeError> {
        let missing = || RuntimeError::Internal(format!("no plugin resolved for {role}"));
        let (info, lib) = resolved.plugins.get(&role).ok_or_else(missing)?;
        let table = exp.roles.get(&role).ok_or_else(missing)?;
        let mut config = table.config.clone();
        let corrected = extra.is_some();
        if let Some((k, v)) = extra {
            config.insert(k.to_string(), v);
        }
        let text = toml::to_string(&config).unwrap_or_default();
        let spec = CreateSpec {
            seed: derive_seed(seed, role as u64),
            trial,
            run_dir: &run_dir,
            world,
            safety,
        };
        Instance::create(info, lib.clone(), &text, &spec).map_err(|e| match e.key.as_deref() {
            // The key was added by `[evaluation] offset_correction_m`: say so, and point there.
            Some("offset_correction_m") if corrected => {
                RuntimeError::Config(crate::error::ConfigError::Invalid {
                    location: exp
                        .sources
                        .locate("evaluation.offset_correction_m")
                        .unwrap_or_else(|| crate::error::Location::file(&exp.path)),
                    key: "evaluation.offset_correction_m".into(),
                    message: format!(
                        "the {role} plugin `{}` has no `offset_correction_m`, so it cannot build the offset-corrected reconstruction; set this to 0 or use a reconstructor that has it",
                        e.plugin
                    ),
                })
            }
            _ => config_or_call(exp, e),
        })
    };
    let make = |role: Role, world: Option<&WorldHandle>| make_with(role, world, None);
    let world = match resolved.plugins.contains_key(&Role::World) {
        true => Some(WorldHandle::new(make(Role::World, None)?)?),
        false => None,
    };
    let w = world.as_ref();
    Ok(Plugins {
        scene: SceneHandle::new(make(Role::SceneSource, w)?)?,
        sensor: ForceSensorHandle::new(make(Role::ForceSensor, w)?)?,
        robot: RobotHandle::new(make(Role::Robot, w)?)?,
        registration: RegistrationHandle::new(make(Role::Registration, w)?)?,
        sampler: SamplerHandle::new(make(Role::Sampler, w)?)?,
        strategy: StrategyHandle::new(make(Role::PalpationStrategy, w)?)?,
        reconstructor: ReconstructorHandle::new(make(Role::Reconstructor, w)?)?,
        corrected: match exp.evaluation.offset_correction_m {
            d if d > 0.0 => Some(ReconstructorHandle::new(make_with(
                Role::Reconstructor,
                w,
                Some(("offset_correction_m", toml::Value::Float(d))),
            )?)?),
            _ => None,
        },
        world,
    })
}

/// A plugin's config error becomes a located config error; anything else stays a call error.
fn config_or_call(exp: &Experiment, e: CallError) -> RuntimeError {
    match e.failure {
        Failure::Plugin(ErrorKind::Config) => RuntimeError::Config(exp.plugin_config_error(
            e.role,
            e.key.as_deref(),
            &format!("plugin `{}`: {}", e.plugin, e.message),
        )),
        _ => RuntimeError::Call(e),
    }
}

/// Provenance of a run: seeds, plugins and their libraries, the code version.
pub fn provenance(exp: &Experiment, resolved: &Resolved) -> serde_json::Value {
    let plugins: Vec<_> = resolved
        .plugins
        .iter()
        .map(|(role, (info, lib))| {
            json!({
                "role": role.table(),
                "plugin": info.name,
                "version": info.version,
                "library": lib.name,
                "library_file": lib.path.file_name().map(|n| n.to_string_lossy().into_owned()),
                "library_sha256": lib.sha256(),
                "library_sdk_version": lib.sdk_version,
            })
        })
        .collect();
    let dir = exp.path.parent().unwrap_or(Path::new("."));
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            })
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let files: Vec<String> = exp
        .sources
        .files()
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    json!({
        "experiment": exp.experiment.name,
        "seed": exp.experiment.seed,
        "trials": exp.experiment.trials,
        "trial_seeds": (0..exp.experiment.trials).map(|t| trial_seed(exp.experiment.seed, t)).collect::<Vec<_>>(),
        "abi_version": seebelow_sdk::abi::ABI_VERSION,
        "seebelow_version": env!("CARGO_PKG_VERSION"),
        "config_files": files,
        "git_commit": git(&["rev-parse", "HEAD"]),
        "git_dirty": git(&["status", "--porcelain"]).map(|s| !s.is_empty()),
        "plugins": plugins,
    })
}

fn write(path: &Path, text: &str) -> Result<(), RuntimeError> {
    seebelow_sdk::fs::write_atomic(path, text.as_bytes()).map_err(|e| RuntimeError::io(path, e))
}

/// Runs an experiment: every trial, in parallel across cores, into `opts.out_dir`.
pub fn run(exp: &Experiment, opts: &RunOptions) -> Result<RunSummary, RuntimeError> {
    let start = Instant::now();
    let resolved = resolve(exp, &opts.plugin_dirs)?;
    let dir = &opts.out_dir;
    // Held until the run ends: no second run writes into the same directory.
    let _lock = crate::rundir::take(dir, opts.existing)?;
    let resuming = opts.existing == Existing::Keep;
    let mut prov = provenance(exp, &resolved);
    if resuming {
        check_same_experiment(exp, dir)?;
    }
    write(&dir.join("config.resolved.toml"), &exp.resolved_toml())?;

    let n = exp.experiment.trials;
    let trial_dir = |trial: u32| {
        if n == 1 {
            dir.clone()
        } else {
            dir.join(format!("trial-{trial:03}"))
        }
    };
    let mut kept = Vec::new();
    let mut units: Vec<Unit<'_>> = Vec::new();
    for trial in 0..n {
        let tdir = trial_dir(trial);
        if resuming {
            if let Some(done) = finished_trial(&tdir) {
                kept.push(done);
                continue;
            }
            clear_trial(&tdir, n == 1)?;
        }
        units.push(Unit {
            exp,
            resolved: &resolved,
            trial,
            dir: tdir,
        });
    }
    if resuming {
        let earlier = read_json(&dir.join("provenance.json"));
        let mut resumed = earlier
            .as_ref()
            .and_then(|p| p.get("resumed"))
            .and_then(|r| r.as_array())
            .cloned()
            .unwrap_or_default();
        resumed.push(json!({
            "kept_trials": kept.iter().map(|t: &TrialSummary| t.trial).collect::<Vec<_>>(),
            "restarted_trials": units.iter().map(|u| u.trial).collect::<Vec<_>>(),
        }));
        if let Some(o) = prov.as_object_mut() {
            o.insert("resumed".into(), resumed.into());
        }
    }
    let prov = serde_json::to_string_pretty(&prov).unwrap_or_default();
    write(&dir.join("provenance.json"), &format!("{prov}\n"))?;

    let (mut results, workers) = run_units(&units, opts.jobs, opts.progress.clone());
    // Unit indices back to trial numbers.
    for r in &mut results {
        if let Some(u) = units.get(r.0 as usize) {
            r.0 = u.trial;
        }
    }
    results.sort_by_key(|r| r.0);
    let wall_s = start.elapsed().as_secs_f64();
    let timing = json!({
        "wall_s": wall_s,
        "workers": workers,
        "trials": results.iter().map(|(t, _, s)| json!({"trial": t, "wall_s": s})).collect::<Vec<_>>(),
    });
    // A trial's own failure (e.g. a full disk) is reported before a failure to write timing.json.
    let timing_written = write(
        &dir.join("timing.json"),
        &format!(
            "{}\n",
            serde_json::to_string_pretty(&timing).unwrap_or_default()
        ),
    );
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

fn read_json(path: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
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

/// A trial that finished (`summary.json` says `ok`), read back for `--resume`.
fn finished_trial(dir: &Path) -> Option<TrialSummary> {
    let v = read_json(&dir.join("summary.json"))?;
    if v.get("status")?.as_str()? != "ok" {
        return None;
    }
    let mut t: TrialSummary = serde_json::from_value(v.get("trial")?.clone()).ok()?;
    t.dir = dir.to_path_buf();
    let eval = |k: &str| {
        v.get(k)
            .filter(|e| !e.is_null())
            .and_then(|e| serde_json::from_value(e.clone()).ok())
    };
    t.evaluation = eval("evaluation");
    t.evaluation_corrected = eval("evaluation_corrected");
    Some(t)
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

/// One trial of one experiment, to run.
pub struct Unit<'a> {
    /// The experiment.
    pub exp: &'a Experiment,
    /// Its resolved plugins.
    pub resolved: &'a Resolved,
    /// Trial number.
    pub trial: u32,
    /// The trial's directory.
    pub dir: PathBuf,
}

/// The outcome of one unit: its index in the input, its result, and its wall time (s).
pub type UnitResult = (u32, Result<TrialSummary, RuntimeError>, f64);

/// Runs units on a pool of worker threads (`jobs` of them, or one per core, never more than
/// there are units); returns the results sorted by unit index and the number of workers.
pub fn run_units(
    units: &[Unit<'_>],
    jobs: Option<std::num::NonZeroUsize>,
    progress: Option<ProgressFn>,
) -> (Vec<UnitResult>, usize) {
    let n = units.len() as u32;
    let workers = jobs
        .or_else(|| std::thread::available_parallelism().ok())
        .map_or(1, |p| p.get())
        .min(units.len())
        .max(1);
    let next = std::sync::atomic::AtomicU32::new(0);
    let mut results: Vec<UnitResult> = Vec::new();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let next = &next;
                let progress = progress.clone();
                std::thread::Builder::new()
                    .name(format!("trial-worker-{w}"))
                    .spawn_scoped(s, move || {
                        let mut out = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            let Some(u) = units.get(i as usize) else {
                                break;
                            };
                            let t0 = Instant::now();
                            let r = run_trial(u.exp, u.resolved, u.trial, &u.dir, progress.clone());
                            out.push((i, r, t0.elapsed().as_secs_f64()));
                        }
                        out
                    })
            })
            .collect();
        for h in handles {
            let failed = |m: String| (n, Err(RuntimeError::Internal(m)), 0.0);
            match h {
                Ok(h) => match h.join() {
                    Ok(r) => results.extend(r),
                    Err(_) => results.push(failed("a trial thread panicked".into())),
                },
                Err(e) => results.push(failed(format!("cannot start a trial thread: {e}"))),
            }
        }
    });
    results.sort_by_key(|r| r.0);
    (results, workers)
}

/// Scores a reconstruction against the ground truth; no reconstruction at all scores F = 0.
fn score(exp: &Experiment, mesh: &Mesh, gt: &Mesh) -> Result<Evaluation, RuntimeError> {
    let params = EvalParams {
        radius_m: exp.evaluation.radius_m,
        samples: exp.evaluation.samples,
        seed: exp.evaluation.seed,
    };
    if mesh.vertices.is_empty() {
        let nothing = Scores {
            precision: 0.0,
            recall: 0.0,
            fscore: 0.0,
            chamfer_m: f64::NAN,
            centroid_error_m: f64::NAN,
        };
        let gt_points = if gt.triangles.is_empty() {
            gt.vertices.len()
        } else {
            params.samples
        };
        return Ok(Evaluation {
            radius_m: params.radius_m,
            samples: params.samples,
            reconstruction_points: 0,
            ground_truth_points: gt_points,
            reconstruction_source: seebelow_geometry::eval::PointSource::Points,
            ground_truth_source: seebelow_geometry::eval::PointSource::SampledMesh,
            world: nothing,
            centred: nothing,
        });
    }
    evaluate(mesh, gt, &params).map_err(|e| RuntimeError::Internal(format!("evaluation: {e}")))
}

/// Runs one trial on its own actor system.
pub fn run_trial(
    exp: &Experiment,
    resolved: &Resolved,
    trial: u32,
    dir: &Path,
    progress: Option<ProgressFn>,
) -> Result<TrialSummary, RuntimeError> {
    let seed = trial_seed(exp.experiment.seed, trial);
    let system = System::new();
    system.block_on(async {
        let recorder = Recorder::with_options(dir, &exp.recorder)?.start();
        // From the start, the directory says the trial is under way (replaced when it ends).
        let running = json!({"status": "running", "trial": trial, "seed": seed});
        write(&dir.join("summary.json"), &format!("{running}\n"))?;
        let result = drive(exp, resolved, trial, seed, dir, &recorder, progress).await;
        let summary = match &result {
            Ok(s) => json!({"status": "ok", "trial": s, "evaluation": s.evaluation, "evaluation_corrected": s.evaluation_corrected}),
            Err(e) => {
                let status = match e {
                    RuntimeError::Interrupted { .. } => "interrupted",
                    _ => "failed",
                };
                json!({"status": status, "error": e.to_string(), "trial": trial, "seed": seed})
            }
        };
        let flushed = recorder.send(Record::Summary(summary)).await;
        let result = result?;
        flushed.map_err(|e| RuntimeError::Internal(format!("recorder: {e}")))??;
        Ok(result)
    })
}

async fn ask<A, M, T>(addr: &Addr<A>, msg: M) -> Result<T, RuntimeError>
where
    A: Actor<Context = actix::Context<A>> + Handler<M>,
    M: Message<Result = Result<T, RuntimeError>> + Send + 'static,
    T: Send + 'static,
{
    addr.send(msg)
        .await
        .map_err(|e| RuntimeError::Internal(format!("actor mailbox: {e}")))?
}

async fn drive(
    exp: &Experiment,
    resolved: &Resolved,
    trial: u32,
    seed: u64,
    dir: &Path,
    recorder: &Addr<Recorder>,
    progress: Option<ProgressFn>,
) -> Result<TrialSummary, RuntimeError> {
    let event = |v: serde_json::Value| Record::Event(v);
    let mut plugins = create_plugins(exp, resolved, trial, seed, dir)?;
    let ground_truth = match plugins.world.as_mut() {
        Some(world) => world.ground_truth()?,
        None => None,
    };
    if let Some(gt) = &ground_truth {
        ask(
            recorder,
            Record::Mesh {
                name: "ground_truth",
                mesh: gt.clone(),
            },
        )
        .await?;
    }
    let Plugins {
        world,
        scene,
        sensor,
        robot,
        registration,
        sampler,
        strategy,
        reconstructor,
        corrected,
    } = plugins;

    let sensing = SensingActor(scene).start();
    let cloud = ask(&sensing, Capture).await?;
    ask(
        recorder,
        event(json!({"event": "capture", "points": cloud.len()})),
    )
    .await?;
    ask(
        recorder,
        Record::Points {
            name: "scan",
            points: cloud.clone(),
        },
    )
    .await?;

    let reg = RegistrationActor(registration).start();
    // A registration config error (an ROI off the scan) is located as `check` locates it.
    let registered = ask(&reg, Register(cloud)).await.map_err(|e| match e {
        RuntimeError::Call(c) => config_or_call(exp, c),
        e => e,
    })?;
    let grid = Arc::new(registered.grid);
    let valid = check_grid(exp, &grid)?;
    ask(
        recorder,
        event(json!({"event": "register", "cells": grid.cells.len(), "valid_cells": valid})),
    )
    .await?;
    ask(recorder, Record::Grid((*grid).clone())).await?;
    ask(
        recorder,
        Record::Mesh {
            name: "surface_mesh",
            mesh: registered.surface_mesh,
        },
    )
    .await?;
    ask(
        recorder,
        Record::Mesh {
            name: "roi_mesh",
            mesh: registered.roi_mesh,
        },
    )
    .await?;

    // Validated when the config was loaded.
    let sensing = Sensing::new(&exp.sensing).map_err(|(_, m)| RuntimeError::Internal(m))?;
    let dt = 1.0 / exp.control.rate_hz;
    let clock: Box<dyn Clock> = match exp.experiment.clock {
        ClockMode::Virtual => Box::new(VirtualClock::new(dt)),
        ClockMode::Realtime => Box::new(RealTimeClock::new(dt)),
    };
    let workspace = Workspace::around_grid(
        &grid.view(),
        exp.safety.workspace_margin_m,
        exp.safety.retract_distance_m * 2.0,
    );
    // Validated when the config was loaded; checked again where the limits take effect.
    let safety = SafetyStage::new(exp.safety.clone(), workspace)
        .map_err(|e| RuntimeError::Internal(format!("[safety] {}: {}", e.key, e.message)))?;
    let control = ControlLoop {
        robot,
        sensor,
        strategy,
        clock,
        safety,
        sensing,
        max_palpation_s: exp.control.max_palpation_s,
        max_retract_s: 2.0,
    };
    let thread = control::spawn(control, format!("control-{trial}"))?;
    let control::ControlThread { jobs, handle } = thread;
    let control_addr = ControlActor { jobs: Some(jobs) }.start();
    let search = SearchActor {
        sampler,
        grid: grid.clone(),
        history: Vec::new(),
    }
    .start();

    let mut summary = TrialSummary {
        trial,
        seed,
        dir: dir.to_path_buf(),
        palpations: 0,
        hits: 0,
        reconstruction_points: 0,
        reconstruction_triangles: 0,
        ticks: 0,
        palpation_time_s: 0.0,
        overruns: 0,
        safety_events: 0,
        evaluation: None,
        evaluation_corrected: None,
    };
    let mut points = Vec::new();
    let mut trace = Vec::new();
    let mut palpated = Vec::new();
    let budget = exp.experiment.palpations;
    let mut aborts_in_a_row = 0u32;
    let result: Result<(), RuntimeError> = async {
        for number in 0..budget {
            if crate::interrupt::level() >= crate::interrupt::FINISH {
                ask(recorder, event(json!({"event": "interrupted", "palpation": number}))).await?;
                return Err(RuntimeError::Interrupted { palpation: number });
            }
            let proposal = ask(&search, Propose).await?;
            let Proposal::Cell(cell_index) = proposal else {
                ask(recorder, event(json!({"event": "exhausted", "palpation": number}))).await?;
                break;
            };
            let cell = grid.cells[cell_index as usize];
            ask(recorder, event(json!({"event": "propose", "palpation": number, "cell": cell_index, "u": cell.u, "v": cell.v}))).await?;
            let report = ask(&control_addr, Palpate(PalpationRequest {
                number,
                cell_index,
                cell,
            }))
            .await?;
            let obs = report.observation;
            ask(recorder, event(json!({
                "event": "palpate", "palpation": number, "cell": cell_index,
                "stiffness_n_per_m": obs.stiffness, "hit": obs.hit, "ticks": report.ticks,
                "waypoints": report.waypoints.len(), "aborted": report.aborted,
            })))
            .await?;
            summary.palpations += 1;
            summary.hits += u32::from(obs.hit != 0);
            summary.ticks += report.ticks;
            summary.palpation_time_s += obs.duration;
            summary.overruns += report.overruns;
            summary.safety_events += report.safety.len();
            palpated.push((cell_index, obs.hit != 0));
            trace.extend(report.waypoints.iter().map(|w| w.p));
            if obs.hit != 0 {
                if report.waypoints.is_empty() {
                    points.push(obs.deepest);
                } else {
                    points.extend(report.waypoints.iter().map(|w| w.p));
                }
            }
            let fatal = report.fatal.clone();
            let abort = report.abort_reason(exp.control.max_palpation_s);
            ask(recorder, Record::Palpation {
                number,
                cell,
                report: Box::new(report),
            })
            .await?;
            if let Some(e) = fatal {
                return Err(e.into());
            }
            aborts_in_a_row = if abort.is_some() { aborts_in_a_row + 1 } else { 0 };
            if let Some(last) = abort.filter(|_| aborts_in_a_row >= exp.control.max_consecutive_aborts) {
                return Err(RuntimeError::Aborting {
                    count: aborts_in_a_row,
                    last,
                });
            }
            ask(&search, Observe(obs)).await?;
            ask(recorder, event(json!({"event": "observe", "palpation": number, "cell": cell_index}))).await?;
            if exp.recorder.estimate_every_palpation {
                let estimate = ask(&search, Estimate).await?;
                ask(recorder, Record::Estimate {
                    palpations: number + 1,
                    estimate,
                    history: true,
                })
                .await?;
            }
            if let Some(p) = &progress {
                p(&Progress {
                    trial,
                    palpations: number + 1,
                    budget,
                });
            }
        }
        let estimate = ask(&search, Estimate).await?;
        ask(recorder, event(json!({"event": "estimate", "cells": estimate.len()}))).await?;
        ask(recorder, Record::Estimate {
            palpations: summary.palpations,
            estimate: estimate.clone(),
            history: false,
        })
        .await?;
        let rec = ReconstructionActor(reconstructor).start();
        let mesh = ask(&rec, Reconstruct {
            points: points.clone(),
            grid: grid.info,
        })
        .await?;
        summary.reconstruction_points = points.len();
        summary.reconstruction_triangles = mesh.triangles.len();
        ask(recorder, event(json!({"event": "reconstruct", "points": points.len(), "triangles": mesh.triangles.len()}))).await?;
        ask(recorder, Record::Points {
            name: "reconstruction_points",
            points: points.clone(),
        })
        .await?;
        ask(recorder, Record::Mesh {
            name: "reconstruction",
            mesh: mesh.clone(),
        })
        .await?;
        if let Some(gt) = &ground_truth {
            let e = score(exp, &mesh, gt)?;
            ask(recorder, event(json!({"event": "evaluate", "fscore_world": e.world.fscore, "fscore_centred": e.centred.fscore}))).await?;
            summary.evaluation = Some(e);
        }
        if let Some(corrected) = corrected {
            let rec = ReconstructionActor(corrected).start();
            let fixed = ask(&rec, Reconstruct {
                points: points.clone(),
                grid: grid.info,
            })
            .await?;
            if let Some(gt) = &ground_truth {
                let e = score(exp, &fixed, gt)?;
                ask(recorder, event(json!({"event": "evaluate-corrected", "offset_m": exp.evaluation.offset_correction_m, "fscore_world": e.world.fscore, "fscore_centred": e.centred.fscore}))).await?;
                summary.evaluation_corrected = Some(e);
            }
            ask(recorder, Record::Mesh {
                name: "reconstruction_corrected",
                mesh: fixed,
            })
            .await?;
        }
        if exp.recorder.plots {
            ask(recorder, Record::Plots(Box::new(Plots {
                grid: (*grid).clone(),
                estimate,
                palpated,
                waypoints: trace,
                ground_truth: ground_truth.clone(),
                reconstruction: mesh,
            })))
            .await?;
        }
        Ok(())
    }
    .await;
    // Stop the control thread before the plugins (and the world) go away.
    let _ = control_addr.send(Shutdown).await;
    let _ = handle.join();
    drop(search);
    drop(world);
    result.map(|()| summary)
}
