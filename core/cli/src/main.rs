//! `seebelow`: run palpation experiments from TOML files.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use seebelow_runtime::experiment::{self, Progress, RunOptions};
use seebelow_runtime::loader::{self, Registry};
use seebelow_runtime::{Experiment, config};

/// Autonomous robotic palpation experiments.
#[derive(Parser)]
#[command(name = "seebelow", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment and write its run directory.
    Run {
        /// The experiment file.
        config: PathBuf,
        /// Run directory (default: runs/<name>-<UTC time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a config key: --set sampler.plugin=random (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extra plugin directory (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
    },
    /// Validate an experiment and load its plugins without running it.
    Check {
        /// The experiment file.
        config: PathBuf,
        /// Override a config key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extra plugin directory (repeatable).
        #[arg(long = "plugin-path", value_name = "DIR")]
        plugin_path: Vec<PathBuf>,
    },
    /// List every plugin found.
    Plugins {
        /// Directory to search instead of the defaults (repeatable).
        #[arg(long = "path", value_name = "DIR")]
        path: Vec<PathBuf>,
        /// Also print each plugin's default config.
        #[arg(long)]
        defaults: bool,
    },
    /// Print the JSON Schema of experiment files.
    Schema,
}

fn main() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("SEEBELOW_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(true)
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
        } => run(&config, out, &set, plugin_path),
        Command::Check {
            config,
            set,
            plugin_path,
        } => {
            let exp = Experiment::load(&config, &set)?;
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
        Command::Plugins { path, defaults } => {
            let dirs = if path.is_empty() {
                loader::default_dirs()
            } else {
                path
            };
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
                    for line in p.default_config.lines() {
                        println!("    {line}");
                    }
                }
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
        Command::Schema => {
            println!("{}", config::json_schema());
            Ok(())
        }
    }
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
    Path::new("runs").join(format!("{name}-{stamp}"))
}

fn run(path: &Path, out: Option<PathBuf>, set: &[String], plugin_dirs: Vec<PathBuf>) -> Result<()> {
    let exp = Experiment::load(path, set)?;
    let out_dir = out.unwrap_or_else(|| default_out(&exp.experiment.name));
    let total = u64::from(exp.experiment.trials) * u64::from(exp.experiment.palpations);
    let progress: experiment::ProgressFn = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} palpations {elapsed_precise}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Arc::new(move |_: &Progress| bar.inc(1))
    } else {
        Arc::new(|p: &Progress| {
            eprintln!("trial {} palpation {}/{}", p.trial, p.palpations, p.budget);
        })
    };
    let opts = RunOptions {
        out_dir: out_dir.clone(),
        plugin_dirs,
        progress: Some(progress),
    };
    println!("run directory: {}", out_dir.display());
    let summary = experiment::run(&exp, &opts).with_context(|| {
        format!(
            "experiment `{}` failed; partial results in {}",
            exp.experiment.name,
            out_dir.display()
        )
    })?;
    for t in &summary.trials {
        println!(
            "trial {}: {} palpations, {} hits, {} reconstruction points, {:.2} s palpating (clock), {} safety events",
            t.trial,
            t.palpations,
            t.hits,
            t.reconstruction_points,
            t.palpation_time_s,
            t.safety_events
        );
    }
    println!(
        "done in {:.2} s wall; run directory: {}",
        summary.wall_s,
        summary.dir.display()
    );
    Ok(())
}
