//! `seebelow`: run palpation experiments from TOML files.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use seebelow_runtime::experiment::{self, Existing, Progress, RunOptions};
use seebelow_runtime::loader::{self, Registry};
use seebelow_runtime::{Experiment, config, sweep};

mod new_plugin;
mod train;

/// Autonomous robotic palpation experiments.
#[derive(Parser)]
#[command(name = "seebelow", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `seebelow sweep`'s arguments.
/// An experiment file with its overrides and extra plugin directories.
#[derive(Args)]
struct ExperimentArgs {
    /// The experiment file.
    config: PathBuf,
    /// Override a config key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Extra plugin directory (repeatable).
    #[arg(long = "plugin-path", value_name = "DIR")]
    plugin_path: Vec<PathBuf>,
}

#[derive(Args)]
struct SweepArgs {
    /// Experiment files, or directories of them (files starting with `_` are skipped).
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Output directory (default: runs/sweep-<UTC time>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run only shard K of N (work items are the variants' trials, dealt round-robin).
    #[arg(long, value_name = "K/N", conflicts_with = "emit_slurm")]
    shard: Option<String>,
    /// Replace the files of an earlier sweep's trials in `--out` (refused otherwise).
    #[arg(long)]
    force: bool,
    /// Most trials run at once (default: one per core); with several shards on one host,
    /// give each its share of the cores. With `--emit-slurm`: CPUs per array task.
    #[arg(long, value_name = "N")]
    jobs: Option<std::num::NonZeroUsize>,
    /// Override a config key in every variant (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Extra plugin directory (repeatable).
    #[arg(long = "plugin-path", value_name = "DIR")]
    plugin_path: Vec<PathBuf>,
    /// Instead of running, write Slurm scripts into DIR: a job array of `--shards` shards
    /// into `--out`/shards/K, a merge job into `--out`, and `submit.sh` to submit both.
    #[arg(long, value_name = "DIR", requires = "shards")]
    emit_slurm: Option<PathBuf>,
    /// Number of shards (array tasks) for `--emit-slurm`.
    #[arg(long, value_name = "N", requires = "emit_slurm")]
    shards: Option<std::num::NonZeroU32>,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment and write its run directory.
    Run {
        /// The experiment file (with `--resume`: taken from the run directory).
        #[arg(required_unless_present = "resume")]
        config: Option<PathBuf>,
        /// Run directory (default: runs/<name>-<UTC time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a config key: --set sampler.plugin=random (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extra plugin directory (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
        /// Replace an earlier run in `--out` (refused for a directory that holds no run).
        #[arg(long, conflicts_with = "resume")]
        force: bool,
        /// Continue a killed or interrupted run in DIR: finished trials are kept, unfinished
        /// ones run again, with the directory's own config.resolved.toml.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "out", "set"])]
        resume: Option<PathBuf>,
        /// Most trials run at once (default: one per core); with several shards on one host,
        /// give each its share of the cores.
        #[arg(long, value_name = "N")]
        jobs: Option<std::num::NonZeroUsize>,
        /// The dry run for hardware: `[safety] mode = "hover"`, every approach stops
        /// `hover_height_m` above the registered surface and nothing touches the tissue.
        #[arg(long, conflicts_with = "resume")]
        dry_run: bool,
    },
    /// Validate an experiment and load its plugins without running it.
    Check {
        #[command(flatten)]
        exp: ExperimentArgs,
        /// Check it as `run --dry-run` would run it.
        #[arg(long)]
        dry_run: bool,
    },
    /// Calibrate the force sensor's offset and the tip's mass from a few static poses in free
    /// air, and print (or write) the `[sensing]` table (uses the experiment's robot, force
    /// sensor, `[calibration]` and `[safety]`).
    CalibrateSensor {
        #[command(flatten)]
        exp: ExperimentArgs,
        /// Also write the `[sensing]` snippet to this file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Height above the start position at which the tool is turned (m, upward, 0.005–0.2;
        /// checked before the arm moves).
        #[arg(long, default_value_t = 0.03)]
        lift_m: f64,
        /// Tilt of the tool at the tilted poses (rad, 0.05–π/3; checked before the arm moves).
        #[arg(long, default_value_t = 0.6)]
        tilt_rad: f64,
    },
    /// Measure the tissue's constants for `[location]` (compressible fraction; with two or more
    /// reference depths also the cover layer over the bulk) by discrete probes over reference
    /// phantoms whose rigid inclusion lies at a known depth below the skin at every probed
    /// cell; prints (or writes) the `[location]` table. The run directory keeps every probe.
    CalibrateTissue {
        /// The reference phantoms' experiment files.
        #[arg(required = true)]
        configs: Vec<PathBuf>,
        /// Override a config key in every file (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extra plugin directory (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
        /// Depth of each file's rigid surface below the skin at the probed cells (m), in the
        /// files' order, comma-separated.
        #[arg(long, required = true, value_delimiter = ',')]
        inclusion_depth_m: Vec<f64>,
        /// Run directory (default `runs/<first file's name>`; with several files, one
        /// sub-directory `<i>-<name>` each).
        #[arg(long)]
        run_dir: Option<PathBuf>,
        /// Also write the `[location]` snippet to this file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// List every plugin found.
    Plugins {
        /// Extra plugin directory, searched before the defaults (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
        /// Also print each plugin's default config.
        #[arg(long)]
        defaults: bool,
    },
    /// Run several experiment files (variants) × their trials and summarise them.
    Sweep(SweepArgs),
    /// Merge sweep outputs (for example the shards of one sweep) into one summary.
    Merge {
        /// Sweep output directories.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write summary.json and summary.md.
        #[arg(long)]
        out: PathBuf,
    },
    /// Create a plugin crate outside this repository: it builds, is listed by `plugins
    /// --plugin-path DIR/target/release`, runs, and tests itself (conformance + a simulated run)
    /// with no edits.
    NewPlugin {
        /// The plugin's name (what experiment files say): lower-case, digits and `-`.
        name: String,
        /// Its role (templates: sampler).
        #[arg(long)]
        role: String,
        /// Where to create the crate (default: ./NAME); must be empty or missing.
        #[arg(long)]
        dir: Option<PathBuf>,
        /// A seebelow checkout to take the SDK and test kit from (default: the one this
        /// `seebelow` was built from).
        #[arg(long, value_name = "DIR", conflicts_with = "git")]
        seebelow_src: Option<PathBuf>,
        /// Take the SDK and test kit from this git repository instead.
        #[arg(long, value_name = "URL")]
        git: Option<String>,
        /// The git revision (commit, tag or branch) with `--git`.
        #[arg(long, value_name = "REV", requires = "git")]
        rev: Option<String>,
    },
    /// Print the JSON Schema of experiment files, or write the run directory's record schemas.
    Schema {
        /// Write the JSON Schema of every run-directory file (`<file>.schema.json`) into DIR.
        #[arg(long, value_name = "DIR")]
        records: Option<PathBuf>,
    },
    /// Train the `rl` sampler's policy in the simulator (cross-entropy method).
    TrainSampler {
        /// The training file (e.g. configs/train/rl.toml).
        config: PathBuf,
        /// Output directory: weights.toml, learning_curve.png, training_report.{json,md}
        /// (default: runs/train-rl-<UTC time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a training-file key: --set train.generations=4 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extra plugin directory (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
    },
    /// Compare the `rl` sampler with the others on the training file's held-out phantoms.
    EvalSampler {
        /// The training file (its [heldout] table and base experiment).
        config: PathBuf,
        /// The weights file of the `rl` rows.
        #[arg(long, default_value = "plugins/rl/weights/default.toml")]
        weights: PathBuf,
        /// Output directory for heldout.md and heldout.json (default: runs/heldout-<UTC time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a training-file key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extra plugin directory (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
    },
}

/// `println!` that never panics: a run whose stdout was closed (`seebelow run … | head`) goes
/// on to finish its palpation and stop on SIGPIPE, instead of dying mid-palpation.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `eprintln!` that never panics (a lost terminal, SIGHUP).
macro_rules! say_err {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

fn main() {
    // Output into a closed pipe (`seebelow schema | head`) ends the process quietly, as for
    // any Unix filter, instead of a panic on the failed write. A file-size limit (`ulimit -f`,
    // set by some batch schedulers) fails the write with EFBIG, reported like a full disk,
    // instead of killing the process with SIGXFSZ.
    #[cfg(unix)]
    // SAFETY: called first in `main`, before any other thread exists; SIG_DFL and SIG_IGN are
    // valid dispositions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // `SEEBELOW_LOG` takes `target=level` directives (`debug`, `info,seebelow_runtime=trace`).
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::prelude::*;
    let info = Targets::new().with_default(LevelFilter::INFO);
    let targets = match std::env::var("SEEBELOW_LOG") {
        Ok(s) => s.parse::<Targets>().unwrap_or_else(|e| {
            eprintln!("warning: SEEBELOW_LOG={s:?} is not a log filter ({e}); logging at `info`");
            info
        }),
        Err(_) => info,
    };
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_target(true),
        )
        .with(targets)
        .init();
    if let Err(e) = real_main() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main() -> Result<()> {
    match Cli::parse().command {
        Command::Run {
            config,
            out,
            set,
            plugin_path,
            force,
            resume,
            jobs,
            dry_run,
        } => match (resume, config) {
            (Some(dir), _) => {
                let config = dir.join("config.resolved.toml");
                anyhow::ensure!(
                    config.is_file(),
                    "--resume {}: not a run directory (no config.resolved.toml)",
                    dir.display()
                );
                run(&config, Some(dir), &[], plugin_path, Existing::Keep, jobs)
            }
            (None, Some(config)) => {
                let existing = if force {
                    Existing::Replace
                } else {
                    Existing::Refuse
                };
                run(
                    &config,
                    out,
                    &dry(set, dry_run),
                    plugin_path,
                    existing,
                    jobs,
                )
            }
            (None, None) => anyhow::bail!("give an experiment file, or --resume DIR"),
        },
        Command::Check {
            exp:
                ExperimentArgs {
                    config,
                    set,
                    plugin_path,
                },
            dry_run,
        } => {
            let exp = Experiment::load(&config, &dry(set, dry_run))?;
            let resolved = experiment::check(&exp, &plugin_path)?;
            println!("{}: ok", config.display());
            for (role, (info, lib)) in &resolved.plugins {
                println!(
                    "  [{}] {} {} ({})",
                    role.table(),
                    info.name,
                    info.version,
                    lib.path.display()
                );
            }
            Ok(())
        }
        Command::CalibrateSensor {
            exp:
                ExperimentArgs {
                    config,
                    set,
                    plugin_path,
                },
            out,
            lift_m,
            tilt_rad,
        } => {
            let exp = Experiment::load(&config, &set)?;
            let plan = seebelow_runtime::calibrate::CalibrationPlan {
                lift_m,
                tilt_rad,
                ..Default::default()
            };
            install_signal_handlers();
            let found =
                match seebelow_runtime::calibrate::calibrate_sensor(&exp, &plugin_path, &plan) {
                    Err(e @ seebelow_runtime::RuntimeError::CalibrationInterrupted { .. }) => {
                        say_err!("{e}");
                        std::process::exit(130);
                    }
                    other => other?,
                };
            let snippet = found.toml_snippet(&config.display().to_string());
            emit_snippet(&snippet, out.as_deref())
        }
        Command::CalibrateTissue {
            configs,
            set,
            plugin_path,
            inclusion_depth_m,
            run_dir,
            out,
        } => {
            if configs.len() != inclusion_depth_m.len() {
                anyhow::bail!(
                    "{} experiment files but {} --inclusion-depth-m values: give one depth per file, in order",
                    configs.len(),
                    inclusion_depth_m.len()
                );
            }
            let mut references = Vec::new();
            for (config, depth) in configs.iter().zip(&inclusion_depth_m) {
                references.push(seebelow_runtime::calibrate::Reference {
                    experiment: Experiment::load(config, &set)?,
                    inclusion_depth_m: *depth,
                });
            }
            let first = &references[0].experiment.experiment.name;
            install_signal_handlers();
            let opts = RunOptions {
                out_dir: run_dir.unwrap_or_else(|| PathBuf::from("runs").join(first)),
                plugin_dirs: plugin_path,
                existing: Existing::Replace,
                ..Default::default()
            };
            let found = seebelow_runtime::calibrate::calibrate_tissue(&references, &opts)?;
            let names: Vec<String> = configs.iter().map(|c| c.display().to_string()).collect();
            let snippet = found.toml_snippet(&names.join(" "));
            emit_snippet(&snippet, out.as_deref())
        }
        Command::Plugins {
            plugin_path,
            defaults,
        } => {
            loader::check_dirs(&plugin_path)?;
            let mut dirs = plugin_path;
            dirs.extend(loader::default_dirs());
            let reg = Registry::scan(&dirs);
            let mut rows: Vec<_> = reg.plugins().collect();
            rows.sort_by(|a, b| (a.0.role, &a.0.name).cmp(&(b.0.role, &b.0.name)));
            println!(
                "{:<22} {:<20} {:<8} {:<34} DESCRIPTION",
                "NAME", "ROLE", "VERSION", "LIBRARY"
            );
            for (p, lib) in &rows {
                let file = lib
                    .path
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default();
                println!(
                    "{:<22} {:<20} {:<8} {:<34} {}",
                    p.name,
                    p.role.name(),
                    p.version,
                    file,
                    p.description
                );
                if defaults {
                    match &p.default_config_error {
                        Some(e) => println!("    # no default config: {e}"),
                        None => {
                            for line in p.default_config.lines() {
                                println!("    {line}");
                            }
                        }
                    }
                }
            }
            for (p, lib) in &rows {
                if let Some(e) = &p.default_config_error {
                    eprintln!(
                        "warning: plugin `{}` ({}): default config failed: {e}",
                        p.name,
                        lib.path.display()
                    );
                }
            }
            for d in reg.duplicates() {
                eprintln!(
                    "warning: {} plugin `{}` is exported by {} libraries: {}; an experiment naming it must choose one with `library = \"…\"`",
                    d.role,
                    d.name,
                    d.libraries.len(),
                    d.libraries
                        .iter()
                        .map(|l| l.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            for s in &reg.skipped {
                eprintln!("skipped: {s}");
            }
            if rows.is_empty() {
                eprintln!(
                    "no plugins found in: {}",
                    dirs.iter()
                        .map(|d| d.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            Ok(())
        }
        Command::Sweep(args) if args.emit_slurm.is_some() => emit_slurm(args),
        Command::Sweep(args) => sweep_cmd(args),
        Command::Merge { dirs, out } => {
            let summary = sweep::merge(&dirs)?;
            sweep::write_summary(&summary, &out)?;
            print!("{}", sweep::markdown(&summary));
            println!("\nsummary: {}", out.join("summary.md").display());
            Ok(())
        }
        Command::NewPlugin {
            name,
            role,
            dir,
            seebelow_src,
            git,
            rev,
        } => {
            let source = match (seebelow_src, git) {
                (Some(root), _) => {
                    let root = std::path::absolute(&root)?;
                    if !root.join("core/sdk/Cargo.toml").is_file() {
                        anyhow::bail!(
                            "{}: not a seebelow checkout (no core/sdk/Cargo.toml)",
                            root.display()
                        );
                    }
                    new_plugin::Source::Path(root)
                }
                (None, Some(url)) => new_plugin::Source::Git { url, rev },
                (None, None) => new_plugin::Source::built_from().ok_or_else(|| {
                    anyhow::anyhow!(
                        "the seebelow checkout this binary was built from is gone: pass --seebelow-src DIR or --git URL"
                    )
                })?,
            };
            let dir = dir.unwrap_or_else(|| PathBuf::from(&name));
            let files = new_plugin::create(&name, &role, &dir, &source)?;
            for f in &files {
                println!("wrote {}", f.display());
            }
            println!(
                "\nnext: cd {} && cargo build --release && seebelow plugins --plugin-path target/release",
                dir.display()
            );
            Ok(())
        }
        Command::Schema { records: None } => {
            println!("{}", config::json_schema());
            Ok(())
        }
        Command::Schema { records: Some(dir) } => {
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            for (file, schema) in seebelow_runtime::records::schemas() {
                let path = dir.join(seebelow_runtime::records::schema_file(file));
                let text = seebelow_runtime::records::json_file(&schema);
                std::fs::write(&path, text)
                    .with_context(|| format!("writing {}", path.display()))?;
                println!("{}", path.display());
            }
            Ok(())
        }
        Command::TrainSampler {
            config,
            out,
            set,
            plugin_path,
        } => train::train_sampler(
            &config,
            out.unwrap_or_else(|| default_out("train-rl")),
            &set,
            &plugin_path,
        ),
        Command::EvalSampler {
            config,
            weights,
            out,
            set,
            plugin_path,
        } => train::eval_sampler(
            &config,
            &weights,
            out.unwrap_or_else(|| default_out("heldout")),
            &set,
            &plugin_path,
        ),
    }
}

/// `sweep --emit-slurm DIR`: checks every variant as `sweep` would, then writes the scripts.
fn emit_slurm(args: SweepArgs) -> Result<()> {
    let (Some(dir), Some(shards)) = (args.emit_slurm, args.shards) else {
        anyhow::bail!("--emit-slurm needs --shards N");
    };
    let files = sweep::collect(&args.paths)?;
    anyhow::ensure!(!files.is_empty(), "no experiment files in the given paths");
    // Everything a shard would refuse is refused here, before any job is queued.
    sweep::load_variants(&files, &args.set, &args.plugin_path)?;
    let abs = |p: &Path| std::path::absolute(p).with_context(|| p.display().to_string());
    let out = abs(&args.out.unwrap_or_else(|| default_out("sweep")))?;
    let plan = sweep::SlurmPlan {
        exe: std::env::current_exe().context("cannot name the seebelow executable")?,
        paths: args.paths.iter().map(|p| abs(p)).collect::<Result<_>>()?,
        shards: shards.get(),
        cpus_per_task: args.jobs.map_or(1, |j| j.get() as u32),
        out,
        overrides: args.set,
        plugin_dirs: args
            .plugin_path
            .iter()
            .map(|p| abs(p))
            .collect::<Result<_>>()?,
        name: files
            .first()
            .and_then(|f| f.parent())
            .and_then(|p| p.file_name())
            .map_or_else(
                || "seebelow-sweep".into(),
                |n| format!("seebelow-{}", n.to_string_lossy()),
            ),
    };
    std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
    for (name, text) in plan.scripts() {
        let path = dir.join(name);
        anyhow::ensure!(
            args.force || !path.exists(),
            "{} exists; pass --force to overwrite it",
            path.display()
        );
        std::fs::write(&path, text).with_context(|| path.display().to_string())?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
                .with_context(|| path.display().to_string())?;
        }
    }
    say!(
        "wrote {}/{{sweep.sbatch, merge.sbatch, submit.sh}}: {} shards into {}/shards; submit with {}/submit.sh",
        dir.display(),
        plan.shards,
        plan.out.display(),
        dir.display()
    );
    Ok(())
}

/// SIGINT, SIGTERM, SIGHUP and SIGPIPE end a run, a sweep or a calibration cleanly (the current
/// palpation finished or aborted with a retract, `interrupted`) instead of killing it.
fn install_signal_handlers() {
    if let Err(e) = seebelow_runtime::interrupt::install() {
        tracing::warn!("cannot install the signal handlers: {e}");
    }
}

fn progress_fn(total: u64) -> experiment::ProgressFn {
    if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} palpations {elapsed_precise}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Arc::new(move |_: &Progress| bar.inc(1))
    } else {
        Arc::new(|p: &Progress| {
            if p.palpations == p.budget || p.palpations.is_multiple_of(10) {
                say_err!("trial {} palpation {}/{}", p.trial, p.palpations, p.budget);
            }
        })
    }
}

fn sweep_cmd(args: SweepArgs) -> Result<()> {
    let SweepArgs {
        paths,
        out,
        shard,
        force,
        jobs,
        set,
        plugin_path: plugin_dirs,
        ..
    } = args;
    let shard = match shard {
        Some(s) => sweep::Shard::parse(&s).map_err(anyhow::Error::msg)?,
        None => sweep::Shard::ALL,
    };
    let files = sweep::collect(&paths)?;
    anyhow::ensure!(!files.is_empty(), "no experiment files in the given paths");
    let variants = sweep::load_variants(&files, &set, &plugin_dirs)?;
    let out = out.unwrap_or_else(|| default_out("sweep"));
    let total: u64 = variants
        .iter()
        .map(|v| u64::from(v.exp.experiment.trials) * u64::from(v.exp.experiment.palpations))
        .sum::<u64>()
        / u64::from(shard.count);
    say!("sweep directory: {}", out.display());
    install_signal_handlers();
    let start = std::time::Instant::now();
    let existing = if force {
        Existing::Replace
    } else {
        Existing::Refuse
    };
    let (ran, failures) = sweep::run(
        &variants,
        &out,
        shard,
        existing,
        jobs,
        Some(progress_fn(total)),
    )?;
    say!(
        "{ran} trials of {} variants in {:.1} s wall",
        variants.len(),
        start.elapsed().as_secs_f64()
    );
    if shard == sweep::Shard::ALL {
        let summary = sweep::merge(std::slice::from_ref(&out))?;
        sweep::write_summary(&summary, &out)?;
        print!("{}", sweep::markdown(&summary));
        say!("\nsummary: {}", out.join("summary.md").display());
    } else {
        say!(
            "shard {}/{} done; combine the shards with `seebelow merge DIR... --out DIR`",
            shard.index,
            shard.count
        );
    }
    for f in &failures {
        say_err!("failed: {f}");
    }
    anyhow::ensure!(failures.is_empty(), "{} trials failed", failures.len());
    Ok(())
}

fn default_out(name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let stamp = format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    );
    Path::new("runs").join(format!("{}-{stamp}", safe_name(name)))
}

/// An experiment name as one file name: path separators, dots at the start and control
/// characters cannot take the run directory out of `runs/`.
fn safe_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| match c {
            'a'..='z' | 'A'..='Z' | '0'..='9' | '-' | '_' | '.' => c,
            _ => '_',
        })
        .collect();
    let s = s.trim_start_matches('.');
    if s.is_empty() {
        "run".into()
    } else {
        s.chars().take(100).collect()
    }
}

/// The overrides with hover mode added for `--dry-run`.
fn dry(mut set: Vec<String>, dry_run: bool) -> Vec<String> {
    if dry_run {
        set.push("safety.mode=\"hover\"".into());
    }
    set
}

fn run(
    path: &Path,
    out: Option<PathBuf>,
    set: &[String],
    plugin_dirs: Vec<PathBuf>,
    existing: Existing,
    jobs: Option<std::num::NonZeroUsize>,
) -> Result<()> {
    let exp = Experiment::load(path, set)?;
    let out_dir = out.unwrap_or_else(|| default_out(&exp.experiment.name));
    let total = u64::from(exp.experiment.trials) * u64::from(exp.experiment.palpations);
    let progress = progress_fn(total);
    let opts = RunOptions {
        out_dir: out_dir.clone(),
        plugin_dirs,
        progress: Some(progress),
        existing,
        jobs,
    };
    say!("run directory: {}", out_dir.display());
    install_signal_handlers();
    let summary = experiment::run(&exp, &opts);
    if let Err(seebelow_runtime::RuntimeError::Interrupted { palpation }) = &summary {
        say_err!(
            "interrupted after {palpation} palpations (robot retracted); status = interrupted, partial results in {}",
            out_dir.display()
        );
        std::process::exit(130);
    }
    // Nothing was written for a refused directory: no "partial results" to point at.
    if let Err(e @ seebelow_runtime::RuntimeError::RunDirectory { .. }) = summary {
        return Err(e.into());
    }
    let summary = summary.with_context(|| {
        format!(
            "experiment `{}` failed; partial results in {}",
            exp.experiment.name,
            out_dir.display()
        )
    })?;
    for t in &summary.trials {
        // Where the tumor is first: what a surgeon reads, before any score.
        match &t.tumor {
            Some(x) => {
                let mm = |v: [f64; 3]| {
                    format!("({:.1}, {:.1}, {:.1})", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3)
                };
                say!(
                    "trial {}: tumor located ({}): centroid {} ± {} mm (base frame), top {:.1} ± {:.1} mm below the skin, extent {:.1} × {:.1} × {:.1} mm, area {:.0} mm²",
                    t.trial,
                    x.quality,
                    mm(x.centroid_m),
                    mm(x.centroid_sigma_m),
                    x.top_depth_m * 1e3,
                    x.top_depth_sigma_m * 1e3,
                    x.extent_m[0] * 1e3,
                    x.extent_m[1] * 1e3,
                    x.extent_m[2] * 1e3,
                    x.area_m2 * 1e6
                );
                say!("  location {}: {}", x.quality, x.quality_reason);
            }
            None => say!("trial {}: no tumor located", t.trial),
        }
        say!(
            "  {} palpations, {} hits, {} reconstruction points, {:.2} s palpating (clock), {} safety events",
            t.counts.palpations,
            t.counts.hits,
            t.counts.reconstruction_points,
            t.counts.palpation_time_s,
            t.counts.safety_events
        );
        if let Some(e) = &t.evaluation {
            say!(
                "  located tumor surface, world frame (r = {:.1} mm): F {:.3} (P {:.3}, R {:.3}); centroid error {:.2} mm; Chamfer {:.2} mm",
                e.radius_m * 1e3,
                e.world.fscore,
                e.world.precision,
                e.world.recall,
                e.world.centroid_error_m * 1e3,
                e.world.chamfer_m * 1e3
            );
            if let Some(x) = &e.exact {
                say!(
                    "    exact (point to surface): F {:.3} (P {:.3}, R {:.3}); Chamfer {:.2} mm",
                    x.fscore,
                    x.precision,
                    x.recall,
                    x.chamfer_m * 1e3
                );
            }
            say!(
                "    centred (the paper's protocol, shape only): F {:.3}",
                e.centred.fscore
            );
        }
        if let Some(e) = &t.evaluation_tip {
            say!(
                "  tip-centre surface (not located): world F {:.3} (P {:.3}, R {:.3}), centred {:.3}; centroid error {:.2} mm",
                e.world.fscore,
                e.world.precision,
                e.world.recall,
                e.centred.fscore,
                e.world.centroid_error_m * 1e3
            );
        }
        if !t.sampler_model.is_empty() {
            let values: Vec<String> = t
                .sampler_model
                .iter()
                .map(
                    |(name, value)| match value.fract() == 0.0 && value.abs() < 1e9 {
                        true => format!("{name} = {value:.0}"),
                        false => format!("{name} = {value:.4e}"),
                    },
                )
                .collect();
            say!("  sampler model: {}", values.join(", "));
        }
    }
    say!(
        "done in {:.2} s wall; run directory: {}",
        summary.wall_s,
        summary.dir.display()
    );
    Ok(())
}

/// Prints a config snippet, and writes it to `out` too when given.
fn emit_snippet(snippet: &str, out: Option<&Path>) -> Result<()> {
    print!("{snippet}");
    if let Some(out) = out {
        std::fs::write(out, snippet).with_context(|| format!("cannot write {}", out.display()))?;
    }
    Ok(())
}
