//! Training: the cross-entropy method over the policy's weight vector.
//!
//! Each generation draws `episodes` episodes (phantom, budget, trial seed) from the training
//! seed stream; every candidate of the generation runs on the same episodes (common random
//! numbers), so candidates are compared on equal terms. Candidate 0 is the current mean; the
//! others are `mean + std ⊙ z`, z standard normal. The `elite` best (by mean reward over the
//! episodes, ties to the lower index) refit the mean and std:
//! `mean ← (1 − α) mean + α mean(elite)`, `std ← max(min_std, (1 − α) std + α std(elite))`.
//! At the end, the initial policy, the mean after half the generations and the final mean run
//! on `validation_episodes` fresh episodes of the training stream (never the held-out
//! stream), and the best of the three by mean reward is the policy written (ties to the later).

use std::path::PathBuf;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seebelow_learn::{Feature, Policy};
use seebelow_runtime::experiment::derive_seed;
use serde::Serialize;
use toml::{Table, Value};

use crate::bench::{Bench, Episode, progress_lines};
use crate::config::LoadedConfig;
use crate::error::{TrainError, TrainResult};
use crate::phantom;

/// Seed stream of the training episodes' phantoms and trials.
pub const TRAIN_STREAM: u64 = 0xA11CE;
/// Seed stream of the optimiser's draws.
const OPT_STREAM: u64 = 0x0C3E;

/// Statistics of one generation.
#[derive(Clone, Debug, Serialize)]
pub struct Generation {
    /// Generation number (0-based).
    pub generation: u32,
    /// Mean reward of the current mean policy (candidate 0).
    pub mean_policy_reward: f64,
    /// Best candidate's mean reward.
    pub best_reward: f64,
    /// Mean reward of the elite.
    pub elite_reward: f64,
    /// Mean reward over the population.
    pub population_reward: f64,
    /// Average per-weight standard deviation after the update.
    pub std_after: f64,
    /// Failed episodes in this generation (scored 0).
    pub failed: usize,
    /// The phantoms of this generation's episodes.
    pub phantoms: Vec<String>,
    /// Wall time of the generation (s).
    pub wall_s: f64,
}

/// One policy of the final selection.
#[derive(Clone, Debug, Serialize)]
pub struct Selection {
    /// Which policy: `initial`, `half-time mean` or `final mean`.
    pub name: String,
    /// Mean reward on the validation episodes.
    pub reward: f64,
    /// Its weights.
    pub params: Vec<f64>,
}

/// The outcome of training.
#[derive(Clone, Debug)]
pub struct Trained {
    /// The policy written (the selection's winner, else the final mean).
    pub policy: Policy,
    /// The final selection (empty with `validation_episodes = 0`).
    pub selection: Vec<Selection>,
    /// The selected policy's name.
    pub selected: String,
    /// Per-generation statistics.
    pub generations: Vec<Generation>,
    /// Episodes run.
    pub episodes: usize,
    /// Wall time (s).
    pub wall_s: f64,
}

/// Every episode once per parameter vector, each with its policy inline in `[sampler]`, in
/// order: candidate-major, then episode. `what` names the candidates in the error.
fn policy_runs<'a, T: 'a>(
    init: &Policy,
    params: impl Iterator<Item = &'a Vec<f64>>,
    episodes: &[(Episode, T)],
    what: &str,
) -> TrainResult<Vec<Episode>> {
    let mut runs = Vec::new();
    for p in params {
        let policy = init
            .with_params(p)
            .ok_or_else(|| TrainError::Experiment(format!("{what} has non-finite weights")))?;
        let table = rl_table(&policy);
        for (ep, _) in episodes {
            let mut ep = ep.clone();
            ep.sampler = table.clone();
            runs.push(ep);
        }
    }
    Ok(runs)
}

/// The sampler table of the `rl` sampler with an inline policy.
pub fn rl_table(policy: &Policy) -> Table {
    let mut t = Table::new();
    t.insert("plugin".into(), Value::String("rl".into()));
    if let Ok(v) = Value::try_from(policy.to_spec()) {
        t.insert("policy".into(), v);
    }
    t
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller on (0, 1].
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The initial policy: `coverage`-equivalent linear weights on the configured features, plus
/// small hidden weights when the config asks for hidden units.
pub fn initial_policy(cfg: &LoadedConfig) -> Policy {
    let t = &cfg.config.train;
    let features: Vec<Feature> = t
        .features
        .iter()
        .filter_map(|f| Feature::from_name(f))
        .collect();
    let base = Policy::coverage_like(&features);
    if t.hidden == 0 {
        return base;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(t.seed, OPT_STREAM + 1));
    base.with_hidden(t.hidden as usize, &mut || 0.1 * normal(&mut rng))
}

/// The episodes of generation `g` for a world template: phantoms and budgets from the
/// training stream.
pub fn generation_episodes(
    cfg: &LoadedConfig,
    base_world: &Table,
    g: u32,
) -> Vec<(Episode, String)> {
    let t = &cfg.config.train;
    (0..t.episodes)
        .map(|e| {
            let s = derive_seed(
                derive_seed(t.seed, TRAIN_STREAM),
                u64::from(g) * 10_000 + u64::from(e),
            );
            let ph = phantom::draw(&cfg.config.randomise, derive_seed(s, 1));
            let mut world = base_world.clone();
            ph.apply(&mut world);
            let budget = t.budgets[(derive_seed(s, 2) % t.budgets.len() as u64) as usize];
            (
                Episode {
                    world,
                    sampler: Table::new(),
                    budget,
                    seed: derive_seed(s, 3),
                },
                format!("{} · {budget} palpations", ph.label),
            )
        })
        .collect()
}

/// Trains a policy; `report` is called after every generation.
pub fn train(
    cfg: &LoadedConfig,
    plugin_dirs: &[PathBuf],
    verbose: bool,
    report: &mut dyn FnMut(&Generation),
) -> TrainResult<Trained> {
    let start = Instant::now();
    let t = &cfg.config.train;
    let mut bench = Bench::new(&cfg.resolve(&t.base), &t.overrides, plugin_dirs)?;
    let base_world = bench.base_world();
    let init = initial_policy(cfg);
    let dim = init.n_params();
    let mut mean = init.params();
    let mut std = vec![t.init_std; dim];
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(t.seed, OPT_STREAM));
    let mut generations = Vec::new();
    let mut total = 0usize;
    let mut half_mean = mean.clone();
    for g in 0..t.generations {
        let g_start = Instant::now();
        let episodes = generation_episodes(cfg, &base_world, g);
        let pop = t.population as usize;
        let mut candidates: Vec<Vec<f64>> = vec![mean.clone()];
        while candidates.len() < pop {
            let z: Vec<f64> = (0..dim).map(|_| normal(&mut rng)).collect();
            candidates.push(
                (0..dim)
                    .map(|i| mean[i] + std[i] * z[i])
                    .collect::<Vec<f64>>(),
            );
            if candidates.len() < pop {
                // Antithetic partner.
                candidates.push((0..dim).map(|i| mean[i] - std[i] * z[i]).collect());
            }
        }
        let runs = policy_runs(&init, candidates.iter(), &episodes, "a candidate")?;
        let palpations: u64 = runs.iter().map(|e| u64::from(e.budget)).sum();
        let progress = verbose.then(|| {
            progress_lines(
                format!("generation {}/{}", g + 1, t.generations),
                palpations,
                (palpations / 4).max(1),
            )
        });
        let outcomes = bench.run(&runs, progress)?;
        total += outcomes.len();
        let failed: Vec<&String> = outcomes.iter().filter_map(|o| o.as_ref().err()).collect();
        if failed.len() * 4 > outcomes.len() {
            return Err(TrainError::Episodes {
                failed: failed.len(),
                total: outcomes.len(),
                first: failed[0].clone(),
            });
        }
        let n_ep = episodes.len();
        let rewards: Vec<f64> = (0..pop)
            .map(|c| {
                outcomes[c * n_ep..(c + 1) * n_ep]
                    .iter()
                    .map(|o| o.as_ref().map_or(0.0, |o| o.reward(t.reward)))
                    .sum::<f64>()
                    / n_ep as f64
            })
            .collect();
        let mut order: Vec<usize> = (0..pop).collect();
        order.sort_by(|&a, &b| rewards[b].total_cmp(&rewards[a]).then(a.cmp(&b)));
        let elite: Vec<usize> = order[..t.elite as usize].to_vec();
        let k = elite.len() as f64;
        let a = t.smoothing;
        for i in 0..dim {
            let m = elite.iter().map(|&e| candidates[e][i]).sum::<f64>() / k;
            let v = elite
                .iter()
                .map(|&e| (candidates[e][i] - m).powi(2))
                .sum::<f64>()
                / k;
            mean[i] = (1.0 - a) * mean[i] + a * m;
            std[i] = ((1.0 - a) * std[i] + a * v.sqrt()).max(t.min_std);
        }
        let stats = Generation {
            generation: g,
            mean_policy_reward: rewards[0],
            best_reward: rewards[order[0]],
            elite_reward: elite.iter().map(|&e| rewards[e]).sum::<f64>() / k,
            population_reward: rewards.iter().sum::<f64>() / pop as f64,
            std_after: std.iter().sum::<f64>() / dim as f64,
            failed: failed.len(),
            phantoms: episodes.iter().map(|(_, l)| l.clone()).collect(),
            wall_s: g_start.elapsed().as_secs_f64(),
        };
        report(&stats);
        generations.push(stats);
        if g + 1 == t.generations.div_ceil(2) {
            half_mean = mean.clone();
        }
    }
    let mut selection = Vec::new();
    let mut chosen = ("final mean".to_string(), mean.clone());
    if t.validation_episodes > 0 {
        let mut vcfg = cfg.clone();
        vcfg.config.train.episodes = t.validation_episodes;
        // Generation index far past any training generation: fresh episodes, same stream.
        let episodes = generation_episodes(&vcfg, &base_world, VALIDATION_GENERATION);
        let named = [
            ("initial", init.params()),
            ("half-time mean", half_mean),
            ("final mean", mean.clone()),
        ];
        let runs = policy_runs(
            &init,
            named.iter().map(|(_, p)| p),
            &episodes,
            "a selection candidate",
        )?;
        let palpations: u64 = runs.iter().map(|e| u64::from(e.budget)).sum();
        let progress = verbose
            .then(|| progress_lines("selection".into(), palpations, (palpations / 4).max(1)));
        let outcomes = bench.run(&runs, progress)?;
        total += outcomes.len();
        let n = episodes.len();
        let mut best = f64::NEG_INFINITY;
        for (k, (name, p)) in named.into_iter().enumerate() {
            let r = outcomes[k * n..(k + 1) * n]
                .iter()
                .map(|o| o.as_ref().map_or(0.0, |o| o.reward(t.reward)))
                .sum::<f64>()
                / n as f64;
            if r >= best {
                best = r;
                chosen = (name.to_string(), p.clone());
            }
            selection.push(Selection {
                name: name.to_string(),
                reward: r,
                params: p,
            });
        }
    }
    let policy = init
        .with_params(&chosen.1)
        .ok_or_else(|| TrainError::Experiment("the chosen policy has non-finite weights".into()))?;
    Ok(Trained {
        policy,
        selection,
        selected: chosen.0,
        generations,
        episodes: total,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

/// The generation index of the final selection's episodes.
pub const VALIDATION_GENERATION: u32 = 1_000_000;

/// The weights file's `[meta]` table: what reproduces the training (no wall times, so the
/// file is identical for identical inputs).
pub fn meta(cfg: &LoadedConfig, trained: &Trained) -> Table {
    let t = &cfg.config.train;
    let mut m = Table::new();
    m.insert(
        "trainer".into(),
        Value::String("seebelow train-sampler (cross-entropy method)".into()),
    );
    m.insert(
        "config".into(),
        Value::String(
            cfg.path
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default(),
        ),
    );
    m.insert("seed".into(), Value::Integer(t.seed as i64));
    m.insert(
        "generations".into(),
        Value::Integer(i64::from(t.generations)),
    );
    m.insert("population".into(), Value::Integer(i64::from(t.population)));
    m.insert(
        "episodes_per_generation".into(),
        Value::Integer(i64::from(t.episodes)),
    );
    m.insert("episodes".into(), Value::Integer(trained.episodes as i64));
    m.insert(
        "budgets".into(),
        Value::Array(
            t.budgets
                .iter()
                .map(|b| Value::Integer(i64::from(*b)))
                .collect(),
        ),
    );
    m.insert("selected".into(), Value::String(trained.selected.clone()));
    for sel in &trained.selection {
        m.insert(
            format!("validation_reward_{}", sel.name.replace([' ', '-'], "_")),
            Value::Float(sel.reward),
        );
    }
    if let Some(last) = trained.generations.last() {
        m.insert(
            "last_generation_mean_policy_reward".into(),
            Value::Float(last.mean_policy_reward),
        );
    }
    m
}
