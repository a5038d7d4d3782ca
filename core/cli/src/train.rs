//! `seebelow train-sampler` and `seebelow eval-sampler`: train the `rl` sampler's policy in the
//! simulator and compare it with the other samplers on held-out phantoms.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use seebelow_train::{TrainConfig, cem, heldout, report};

/// Trains from a training file into `out`.
pub fn train_sampler(
    config: &Path,
    out: PathBuf,
    set: &[String],
    plugin_dirs: &[PathBuf],
) -> Result<()> {
    let cfg = TrainConfig::load(config, set)?;
    let t = &cfg.config.train;
    println!(
        "training the rl sampler: {} generations × {} candidates × {} episodes (budgets {:?}), seed {}; output {}",
        t.generations,
        t.population,
        t.episodes,
        t.budgets,
        t.seed,
        out.display()
    );
    let mut on_generation = |g: &cem::Generation| {
        println!(
            "generation {:>3}: mean policy {:.3}  best {:.3}  elite {:.3}  population {:.3}  std {:.3}  ({:.0} s{})",
            g.generation,
            g.mean_policy_reward,
            g.best_reward,
            g.elite_reward,
            g.population_reward,
            g.std_after,
            g.wall_s,
            if g.failed > 0 {
                format!(", {} failed", g.failed)
            } else {
                String::new()
            }
        );
    };
    let trained =
        cem::train(&cfg, plugin_dirs, true, &mut on_generation).context("training failed")?;
    let weights = report::write_all(&cfg, &trained, &out)?;
    println!(
        "done: {} episodes in {:.1} s wall\nweights: {}\nlearning curve: {}\nreport: {}",
        trained.episodes,
        trained.wall_s,
        weights.display(),
        out.join(report::CURVE).display(),
        out.join("training_report.md").display()
    );
    Ok(())
}

/// Runs the held-out comparison with `weights` and writes `heldout.md` / `heldout.json`.
pub fn eval_sampler(
    config: &Path,
    weights: &Path,
    out: PathBuf,
    set: &[String],
    plugin_dirs: &[PathBuf],
) -> Result<()> {
    let cfg = TrainConfig::load(config, set)?;
    let h = &cfg.config.heldout;
    println!(
        "held-out comparison: {} samplers × budgets {:?} × {} random + {} named phantoms; weights {}",
        h.samplers.len(),
        h.budgets,
        h.phantoms,
        h.extra.len(),
        weights.display()
    );
    let result = heldout::evaluate(&cfg, weights, plugin_dirs, true)
        .context("held-out evaluation failed")?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let md = result.markdown();
    std::fs::write(out.join("heldout.md"), &md)
        .with_context(|| format!("writing {}", out.join("heldout.md").display()))?;
    let json = serde_json::to_string_pretty(&result).unwrap_or_default();
    std::fs::write(out.join("heldout.json"), format!("{json}\n"))
        .with_context(|| format!("writing {}", out.join("heldout.json").display()))?;
    print!("{md}");
    println!("\nresults: {}", out.join("heldout.md").display());
    Ok(())
}
