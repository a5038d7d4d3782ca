//! The held-out comparison: phantoms from their own seed stream (never drawn in training)
//! plus the worlds of named experiment files (the Table 1 phantoms), every sampler with the
//! base experiment's strategy and reconstructor, at every budget, with common random numbers
//! (the same phantom and trial seed for every sampler and budget).

use std::path::{Path, PathBuf};
use std::time::Instant;

use seebelow_runtime::Experiment;
use seebelow_runtime::experiment::derive_seed;
use serde::Serialize;
use toml::{Table, Value};

use crate::bench::{Bench, Episode, progress_lines};
use crate::config::LoadedConfig;
use crate::error::{TrainError, TrainResult};
use crate::phantom;

/// Seed stream of the held-out phantoms (the training stream is [`crate::cem::TRAIN_STREAM`]).
pub const HELDOUT_STREAM: u64 = 0xB0B;

/// One held-out phantom.
#[derive(Clone, Debug, Serialize)]
pub struct HeldoutPhantom {
    /// Description.
    pub label: String,
    /// Its `[world]` table.
    #[serde(skip)]
    pub world: Table,
    /// The trial's experiment seed.
    pub seed: u64,
}

/// Scores of one sampler at one budget, one entry per phantom.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// Sampler plugin.
    pub sampler: String,
    /// Palpation budget.
    pub budget: u32,
    /// World-frame F-score per phantom.
    pub f_world: Vec<f64>,
    /// World-frame F-score of the tip-centre surface per phantom.
    pub f_tip: Vec<f64>,
    /// Failed trials (scored 0), with their messages.
    pub failures: Vec<String>,
}

/// The whole comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Heldout {
    /// The phantoms, in score order.
    pub phantoms: Vec<HeldoutPhantom>,
    /// One row per (sampler, budget).
    pub rows: Vec<Row>,
    /// The weights file the `rl` rows used.
    pub weights: String,
    /// Wall time (s).
    pub wall_s: f64,
}

/// The held-out phantoms of a training config.
pub fn phantoms(cfg: &LoadedConfig, base_world: &Table) -> TrainResult<Vec<HeldoutPhantom>> {
    let h = &cfg.config.heldout;
    let stream = derive_seed(h.seed, HELDOUT_STREAM);
    let mut out = Vec::new();
    for i in 0..h.phantoms {
        let s = derive_seed(stream, u64::from(i));
        let ph = phantom::draw(&cfg.config.randomise, derive_seed(s, 1));
        let mut world = base_world.clone();
        ph.apply(&mut world);
        out.push(HeldoutPhantom {
            label: ph.label,
            world,
            seed: derive_seed(s, 3),
        });
    }
    for (j, file) in h.extra.iter().enumerate() {
        let path = cfg.resolve(file);
        let exp =
            Experiment::load(&path, &[]).map_err(|e| TrainError::Experiment(e.to_string()))?;
        let Some(Value::Table(world)) = exp.table.get("world") else {
            return Err(TrainError::Config {
                path: cfg.path.clone(),
                message: format!("heldout.extra: {} has no [world] table", path.display()),
            });
        };
        out.push(HeldoutPhantom {
            label: format!("{} (its own world)", exp.experiment.name),
            world: world.clone(),
            seed: derive_seed(stream, 1_000_000 + j as u64),
        });
    }
    Ok(out)
}

/// Runs the comparison with `weights` for the `rl` rows.
pub fn evaluate(
    cfg: &LoadedConfig,
    weights: &Path,
    plugin_dirs: &[PathBuf],
    verbose: bool,
) -> TrainResult<Heldout> {
    let start = Instant::now();
    let h = &cfg.config.heldout;
    let mut bench = Bench::new(&cfg.resolve(&cfg.config.train.base), &[], plugin_dirs)?;
    let phantoms = phantoms(cfg, &bench.base_world())?;
    let weights_abs = if weights.is_absolute() {
        weights.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(weights))
            .unwrap_or_else(|_| weights.to_path_buf())
    };
    // Check the weights now, for a clear error before any trial runs.
    seebelow_learn::Policy::load(&weights_abs)?;
    let mut runs = Vec::new();
    let mut keys = Vec::new();
    for sampler in &h.samplers {
        let mut table = Table::new();
        table.insert("plugin".into(), Value::String(sampler.clone()));
        if sampler == "rl" {
            table.insert(
                "weights".into(),
                Value::String(weights_abs.to_string_lossy().into_owned()),
            );
        }
        for &budget in &h.budgets {
            keys.push((sampler.clone(), budget));
            for p in &phantoms {
                runs.push(Episode {
                    world: p.world.clone(),
                    sampler: table.clone(),
                    budget,
                    seed: p.seed,
                });
            }
        }
    }
    let palpations: u64 = runs.iter().map(|e| u64::from(e.budget)).sum();
    let progress =
        verbose.then(|| progress_lines("held-out".into(), palpations, (palpations / 20).max(1)));
    let outcomes = bench.run(&runs, progress)?;
    let n = phantoms.len();
    let rows = keys
        .into_iter()
        .enumerate()
        .map(|(k, (sampler, budget))| {
            let chunk = &outcomes[k * n..(k + 1) * n];
            Row {
                sampler,
                budget,
                f_world: chunk
                    .iter()
                    .map(|o| o.as_ref().map_or(0.0, |o| o.f_world))
                    .collect(),
                f_tip: chunk
                    .iter()
                    .map(|o| o.as_ref().map_or(0.0, |o| o.f_tip))
                    .collect(),
                failures: chunk.iter().filter_map(|o| o.clone().err()).collect(),
            }
        })
        .collect();
    Ok(Heldout {
        phantoms,
        rows,
        weights: weights.display().to_string(),
        wall_s: start.elapsed().as_secs_f64(),
    })
}

/// Mean and sample standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    seebelow_plots::mean_std(v).unwrap_or((f64::NAN, f64::NAN))
}

impl Heldout {
    fn row(&self, sampler: &str, budget: u32) -> Option<&Row> {
        self.rows
            .iter()
            .find(|r| r.sampler == sampler && r.budget == budget)
    }

    /// The results as markdown: mean ± std of both F-scores per sampler and budget, then the
    /// paired differences of `rl` against every other sampler.
    pub fn markdown(&self) -> String {
        let mut budgets: Vec<u32> = Vec::new();
        for r in &self.rows {
            if !budgets.contains(&r.budget) {
                budgets.push(r.budget);
            }
        }
        let mut samplers: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !samplers.contains(&r.sampler.as_str()) {
                samplers.push(&r.sampler);
            }
        }
        let n = self.phantoms.len();
        let mut s = format!(
            "Held-out phantoms: {n} (one trial each, the same phantom and seed for every sampler and budget); contour following, `surface-2.5d`; F-score radius 3 mm.\n\n"
        );
        s.push_str("World-frame F-score, mean ± std:\n\n| sampler |");
        for b in &budgets {
            s.push_str(&format!(" {b} palpations |"));
        }
        s.push_str("\n|---|");
        s.push_str(&"---|".repeat(budgets.len()));
        s.push('\n');
        for (title, tip) in [
            ("", false),
            (
                "Tip-centre surface (not located), world-frame F-score, mean ± std:\n\n",
                true,
            ),
        ] {
            if tip {
                s.push('\n');
                s.push_str(title);
                s.push_str("| sampler |");
                for b in &budgets {
                    s.push_str(&format!(" {b} palpations |"));
                }
                s.push_str("\n|---|");
                s.push_str(&"---|".repeat(budgets.len()));
                s.push('\n');
            }
            for sm in &samplers {
                s.push_str(&format!("| `{sm}` |"));
                for &b in &budgets {
                    match self.row(sm, b) {
                        Some(r) => {
                            let v = if tip { &r.f_tip } else { &r.f_world };
                            let (m, sd) = mean_std(v);
                            let best = samplers.iter().all(|o| {
                                self.row(o, b).is_none_or(|q| {
                                    let w = if tip { &q.f_tip } else { &q.f_world };
                                    mean_std(w).0 <= m
                                })
                            });
                            if best {
                                s.push_str(&format!(" **{m:.3}** ± {sd:.3} |"));
                            } else {
                                s.push_str(&format!(" {m:.3} ± {sd:.3} |"));
                            }
                        }
                        None => s.push_str(" – |"),
                    }
                }
                s.push('\n');
            }
        }
        if samplers.contains(&"rl") {
            s.push_str("\nPaired difference `rl` − other (world-frame F; mean ± standard error over phantoms; wins/ties/losses):\n\n| vs |");
            for b in &budgets {
                s.push_str(&format!(" {b} palpations |"));
            }
            s.push_str("\n|---|");
            s.push_str(&"---|".repeat(budgets.len()));
            s.push('\n');
            for sm in samplers.iter().filter(|s| **s != "rl") {
                s.push_str(&format!("| `{sm}` |"));
                for &b in &budgets {
                    match (self.row("rl", b), self.row(sm, b)) {
                        (Some(a), Some(o)) => {
                            let d: Vec<f64> = a
                                .f_world
                                .iter()
                                .zip(&o.f_world)
                                .map(|(x, y)| x - y)
                                .collect();
                            let (m, sd) = mean_std(&d);
                            let se = sd / (d.len() as f64).sqrt();
                            let w = d.iter().filter(|x| **x > 1e-12).count();
                            let l = d.iter().filter(|x| **x < -1e-12).count();
                            s.push_str(&format!(
                                " {m:+.3} ± {se:.3} ({w}/{}/{l}) |",
                                d.len() - w - l
                            ));
                        }
                        _ => s.push_str(" – |"),
                    }
                }
                s.push('\n');
            }
        }
        let failures: usize = self.rows.iter().map(|r| r.failures.len()).sum();
        s.push_str(&format!(
            "\n{} trials, {failures} failed (scored 0); weights `{}`; {:.0} s wall.\n",
            self.rows.len() * n,
            self.weights,
            self.wall_s
        ));
        s
    }
}
