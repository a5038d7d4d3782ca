//! Training outputs: the weights file, `learning_curve.png`, `training_report.json` / `.md`.

use std::path::{Path, PathBuf};

use seebelow_plots::plotters::coord::Shift;
use seebelow_plots::plotters::prelude::*;
use serde_json::json;

use crate::cem::{self, Trained};
use crate::config::{LoadedConfig, Reward};
use crate::error::{TrainError, TrainResult};

/// File names in the output directory.
pub const WEIGHTS: &str = "weights.toml";
/// The learning-curve plot.
pub const CURVE: &str = "learning_curve.png";

fn write(path: &Path, text: &str) -> TrainResult<()> {
    std::fs::write(path, text).map_err(|e| TrainError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// One curve of the learning-curve plot: name, colour, value per generation.
type Series = (&'static str, RGBColor, fn(&cem::Generation) -> f64);

/// Plots the per-generation rewards (mean policy, best candidate, elite, population).
pub fn plot_curve(path: &Path, trained: &Trained, trained_reward: Reward) -> TrainResult<()> {
    seebelow_plots::ensure_font().map_err(|e| TrainError::Plot(e.to_string()))?;
    let gens = &trained.generations;
    let n = gens.len().max(1) as f64;
    let lo = gens
        .iter()
        .map(|g| g.population_reward.min(g.mean_policy_reward))
        .fold(1.0f64, f64::min);
    let hi = gens.iter().map(|g| g.best_reward).fold(0.0f64, f64::max);
    let (y0, y1) = ((lo - 0.05).max(0.0), (hi + 0.05).min(1.05).max(lo + 0.1));
    let draw = |root: &DrawingArea<BitMapBackend<'_>, Shift>| -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "rl sampler training (CEM, {} episodes, {:.0} s wall)",
                    trained.episodes, trained.wall_s
                ),
                ("sans-serif", 24),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(65)
            .build_cartesian_2d(-0.5..n - 0.5, y0..y1)
            .map_err(|e| e.to_string())?;
        let reward = match trained_reward {
            Reward::World => "world-frame F-score (located)",
            Reward::Tip => "tip-centre world-frame F-score",
            Reward::Mean => "mean of located and tip-centre world-frame F",
        };
        chart
            .configure_mesh()
            .x_desc("generation")
            .x_label_formatter(&|x: &f64| format!("{x:.0}"))
            .y_desc(format!("mean reward ({reward})"))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(|e| e.to_string())?;
        let series: [Series; 4] = [
            ("mean policy", RGBColor(200, 40, 30), |g| {
                g.mean_policy_reward
            }),
            ("best candidate", RGBColor(40, 140, 60), |g| g.best_reward),
            ("elite", RGBColor(60, 120, 200), |g| g.elite_reward),
            ("population", RGBColor(130, 130, 130), |g| {
                g.population_reward
            }),
        ];
        for (name, colour, f) in series {
            let pts: Vec<(f64, f64)> = gens.iter().map(|g| (g.generation as f64, f(g))).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x - 10, y), (x + 10, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())
    };
    seebelow_plots::render(path, (1000, 620), draw).map_err(|e| TrainError::Plot(e.to_string()))
}

/// Writes the weights, the plot and the reports into `out`; returns the weights file.
pub fn write_all(cfg: &LoadedConfig, trained: &Trained, out: &Path) -> TrainResult<PathBuf> {
    std::fs::create_dir_all(out).map_err(|e| TrainError::Io {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    let weights = out.join(WEIGHTS);
    trained.policy.save(&weights, cem::meta(cfg, trained))?;
    plot_curve(&out.join(CURVE), trained, cfg.config.train.reward)?;
    let t = &cfg.config.train;
    let report = json!({
        "config_file": cfg.path.display().to_string(),
        "config": cfg.text,
        "seed": t.seed,
        "wall_s": trained.wall_s,
        "episodes": trained.episodes,
        "generations": trained.generations,
        "selection": trained.selection,
        "selected": trained.selected,
        "policy": trained.policy.to_spec(),
    });
    write(
        &out.join("training_report.json"),
        &format!(
            "{}\n",
            serde_json::to_string_pretty(&report).unwrap_or_default()
        ),
    )?;
    let mut md = format!(
        "# rl sampler training\n\nConfig `{}`, seed {}, {} generations × {} candidates × {} episodes = {} episodes (budgets {:?}, reward {:?}), {:.0} s wall.\n\n| generation | mean policy | best | elite | population | mean std after | failed | wall (s) |\n|---|---|---|---|---|---|---|---|\n",
        cfg.path.display(),
        t.seed,
        t.generations,
        t.population,
        t.episodes,
        trained.episodes,
        t.budgets,
        t.reward,
        trained.wall_s
    );
    for g in &trained.generations {
        md.push_str(&format!(
            "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.0} |\n",
            g.generation,
            g.mean_policy_reward,
            g.best_reward,
            g.elite_reward,
            g.population_reward,
            g.std_after,
            g.failed,
            g.wall_s
        ));
    }
    if !trained.selection.is_empty() {
        md.push_str(&format!(
            "\nFinal selection on {} fresh training-stream episodes (mean reward):\n\n| policy | reward |\n|---|---|\n",
            t.validation_episodes
        ));
        for sel in &trained.selection {
            md.push_str(&format!("| {} | {:.4} |\n", sel.name, sel.reward));
        }
        md.push_str(&format!("\nWritten: **{}**.\n", trained.selected));
    }
    md.push_str("\nWritten policy (linear weights):\n\n| feature | weight |\n|---|---|\n");
    let spec = trained.policy.to_spec();
    for (f, w) in spec.features.iter().zip(&spec.linear) {
        md.push_str(&format!("| `{f}` | {w:+.4} |\n"));
    }
    write(&out.join("training_report.md"), &md)?;
    Ok(weights)
}
