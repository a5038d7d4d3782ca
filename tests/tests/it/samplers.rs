//! The shipped samplers compared on the synthetic disc (`seebelow_gp::fixtures::DiscField`: a
//! disc of 600 N/m, radius 6 mm, in 150 N/m tissue plus N(0, 20²) N/m noise, on a 40 × 40
//! grid of 1 mm, placed at random per seed). Each sampler is its own plugin library, so they
//! meet here, through the runtime's handles on the built `cdylib`s (one test binary cannot
//! link two plugin crates: docs/plugins.md, "Test it").

use seebelow_gp::fixtures::{DISC_RADIUS as R, DiscField};
use seebelow_gp::sampling::{GpConfig, StiffnessThreshold, Surrogate};
use seebelow_integration::library;
use seebelow_runtime::loader::load_library;
use seebelow_runtime::plugin::{CreateSpec, Instance, SamplerHandle};
use seebelow_sdk::{Grid, GridView, Observation, Proposal, SafetyLimits};

const N: u32 = 40;
const D: f64 = 0.001;
const SEEDS: u64 = 20;
const BUDGET: usize = 60;
const CLASSIFY_AT: usize = 40;

/// The field's own classes told by the paper's fixed k_thres (325 N/m, between 150 and 600):
/// the level the reference estimator delineates.
const FIXED: &str = "stiffness_threshold = 325.0\nstiffness_contrast = 0.0\n";

/// A fresh instance of the sampler plugin `name` (library `seebelow_plugin_<name>`) with the
/// config `config` (TOML; "" for its defaults).
fn sampler(name: &str, seed: u64, config: &str) -> SamplerHandle {
    let lib = load_library(&library(&format!(
        "seebelow_plugin_{}",
        name.replace('-', "_")
    )))
    .unwrap();
    let info = lib.plugins.iter().find(|p| p.name == name).unwrap().clone();
    let spec = CreateSpec {
        seed,
        trial: 0,
        run_dir: "",
        world: None,
        safety: SafetyLimits::default(),
    };
    SamplerHandle::new(Instance::create(&info, lib, config, &spec).unwrap()).unwrap()
}

struct Run {
    first_hit: usize,
    history: Vec<Observation>,
    own_accuracy: f64,
}

fn run(s: &mut SamplerHandle, seed: u64, g: &Grid) -> Run {
    let view = g.view();
    let mut field = DiscField::new(seed, (N - 1) as f64 * D);
    let mut history = Vec::new();
    let mut first_hit = BUDGET + 1;
    let mut own_accuracy = 0.0;
    for i in 0..BUDGET {
        let Proposal::Cell(c) = s.propose(&view, &history).unwrap() else {
            panic!("exhausted early")
        };
        assert!(history.iter().all(|o: &Observation| o.cell != c), "revisit");
        let o = field.palpate(&view, c);
        if o.hit == 1 && first_hit > BUDGET {
            first_hit = i + 1;
        }
        history.push(o);
        s.observe(&o).unwrap();
        if i + 1 == CLASSIFY_AT {
            let est = s.estimate(&view).unwrap();
            assert_eq!(est.len(), view.cells.len());
            assert!(est.iter().all(|e| e.mean.is_finite()
                && e.std.is_finite()
                && (0.0..=1.0).contains(&e.p_tumor)));
            own_accuracy = boundary_accuracy(&field, &view, |c| est[c as usize].p_tumor);
        }
    }
    Run {
        first_hit,
        history,
        own_accuracy,
    }
}

/// Fraction of boundary cells (within 2 mm of the disc's rim) classified right by
/// `p_tumor > 0.5`.
fn boundary_accuracy(field: &DiscField, g: &GridView<'_>, p: impl Fn(u32) -> f64) -> f64 {
    let mut total = 0;
    let mut right = 0;
    for c in 0..g.cells.len() as u32 {
        if (field.dist(g, c) - R).abs() <= 0.002 {
            total += 1;
            if (p(c) > 0.5) == field.inside(g, c) {
                right += 1;
            }
        }
    }
    right as f64 / total as f64
}

/// The same estimator for every sampler: a GP surrogate with the default config (one
/// likelihood fit) on the first `CLASSIFY_AT` observations.
fn reference_accuracy(seed: u64, g: &Grid, history: &[Observation]) -> f64 {
    let view = g.view();
    let field = DiscField::new(seed, (N - 1) as f64 * D);
    let mut s = Surrogate::new(GpConfig::default(), StiffnessThreshold::absolute(325.0)).unwrap();
    s.sync(&view, &history[..CLASSIFY_AT]).unwrap();
    if s.informative() {
        s.refit().unwrap();
    }
    let est = s.estimate(&view).unwrap();
    boundary_accuracy(&field, &view, |c| est[c as usize].p_tumor)
}

#[derive(Default, Debug)]
struct Stats {
    first_hit: f64,
    reference: f64,
    own: f64,
}

fn evaluate(name: &str, config: &str) -> Stats {
    let g = Grid::flat(N, N, D, |_, _| true);
    let mut st = Stats::default();
    for seed in 0..SEEDS {
        let mut s = sampler(name, seed, config);
        let r = run(&mut s, seed, &g);
        st.first_hit += r.first_hit as f64 / SEEDS as f64;
        st.own += r.own_accuracy / SEEDS as f64;
        st.reference += reference_accuracy(seed, &g, &r.history) / SEEDS as f64;
    }
    st
}

#[test]
fn samplers_find_and_delineate_the_disc() {
    let names = ["random", "bo-ei", "bo-ucb", "lse", "coverage"];
    for (what, config) in [("fixed k_thres", FIXED), ("defaults", "")] {
        let st: Vec<Stats> = names.iter().map(|n| evaluate(n, config)).collect();
        for (name, s) in names.iter().zip(&st) {
            eprintln!(
                "{what:13} {name:9} first hit {:5.2}  boundary accuracy after {CLASSIFY_AT}: reference {:.3}, own {:.3}",
                s.first_hit, s.reference, s.own
            );
        }
        let by = |n: &str| &st[names.iter().position(|m| *m == n).unwrap_or(0)];
        let (random, ei) = (by("random"), by("bo-ei"));
        // Finding the disc: fewer palpations to the first hit than random search, whether
        // the samplers are told the field's level or find healthy tissue's from its readings
        // (150 N/m with 13 % noise: a contrast of 1.1 alone would take noise for tumor).
        for name in ["bo-ei", "lse", "coverage"] {
            let s = by(name);
            assert!(
                s.first_hit < random.first_hit,
                "{what}: {name}: {} vs random {}",
                s.first_hit,
                random.first_hit
            );
        }
        if config != FIXED {
            continue;
        }
        // Delineating {k > 325 N/m}: boundary cells classified better than by bo-ei and
        // random, with the same estimator on each sampler's palpations, when the samplers
        // target the level it classifies by.
        for name in ["lse", "coverage"] {
            let s = by(name);
            assert!(
                s.reference > ei.reference && s.reference > random.reference,
                "{name}: {} vs bo-ei {} / random {}",
                s.reference,
                ei.reference,
                random.reference
            );
        }
    }
}
