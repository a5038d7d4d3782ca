//! The samplers on a synthetic stiffness field: a disc of 600 N/m (radius 6 mm) in 150 N/m
//! tissue plus N(0, 20²) N/m noise, on a 40 × 40 grid with 1 mm spacing, the disc placed at
//! random per seed. Driven through the `Sampler` trait directly.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seebelow_gp::samplers::bo_ei::BoEiSampler;
use seebelow_gp::samplers::bo_ucb::BoUcbSampler;
use seebelow_gp::samplers::coverage::CoverageSampler;
use seebelow_gp::samplers::lse::LseSampler;
use seebelow_gp::samplers::random::RandomSampler;
use seebelow_gp::sampling::{GpConfig, Surrogate};
use seebelow_sdk::{Context, Grid, GridView, Observation, Plugin, Proposal, Sampler};

const N: u32 = 40;
const D: f64 = 0.001;
const R: f64 = 0.006;
const K_IN: f64 = 600.0;
const K_OUT: f64 = 150.0;
const NOISE: f64 = 20.0;
const SEEDS: u64 = 20;
const BUDGET: usize = 60;
const CLASSIFY_AT: usize = 40;

fn grid(nu: u32, nv: u32) -> Grid {
    Grid::flat(nu, nv, D, |_, _| true)
}

/// The disc field of one seed.
struct Field {
    centre: (f64, f64),
    rng: ChaCha8Rng,
}

impl Field {
    fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        let span = (N - 1) as f64 * D - 2.0 * R;
        let centre = (
            R + rng.random::<f64>() * span,
            R + rng.random::<f64>() * span,
        );
        Field { centre, rng }
    }
    fn dist(&self, g: &GridView<'_>, cell: u32) -> f64 {
        let (x, y) = g.plane_xy(cell);
        ((x - self.centre.0).powi(2) + (y - self.centre.1).powi(2)).sqrt()
    }
    fn inside(&self, g: &GridView<'_>, cell: u32) -> bool {
        self.dist(g, cell) <= R
    }
    fn palpate(&mut self, g: &GridView<'_>, cell: u32) -> Observation {
        let inside = self.inside(g, cell);
        let noise: f64 = Normal::new(0.0, NOISE).unwrap().sample(&mut self.rng);
        Observation {
            cell,
            stiffness: if inside { K_IN } else { K_OUT } + noise,
            hit: inside as u8,
            ..Default::default()
        }
    }
}

struct Run {
    first_hit: usize,
    history: Vec<Observation>,
    own_accuracy: f64,
}

fn run<S: Sampler>(s: &mut S, seed: u64, g: &Grid) -> Run {
    let view = g.view();
    let mut field = Field::new(seed);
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
fn boundary_accuracy(field: &Field, g: &GridView<'_>, p: impl Fn(u32) -> f64) -> f64 {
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
    let field = Field::new(seed);
    let mut s = Surrogate::new(GpConfig::default(), 325.0).unwrap();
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

fn evaluate<S: Sampler>(make: impl Fn(u64) -> S) -> Stats {
    let g = grid(N, N);
    let mut st = Stats::default();
    for seed in 0..SEEDS {
        let mut s = make(seed);
        let r = run(&mut s, seed, &g);
        st.first_hit += r.first_hit as f64 / SEEDS as f64;
        st.own += r.own_accuracy / SEEDS as f64;
        st.reference += reference_accuracy(seed, &g, &r.history) / SEEDS as f64;
    }
    st
}

fn make<S: Plugin>(seed: u64) -> S {
    S::new(S::Config::default(), &Context::new(seed, 0)).unwrap()
}

#[test]
fn samplers_find_and_delineate_the_disc() {
    let random = evaluate(make::<RandomSampler>);
    let ei = evaluate(make::<BoEiSampler>);
    let ucb = evaluate(make::<BoUcbSampler>);
    let lse = evaluate(make::<LseSampler>);
    let cov = evaluate(make::<CoverageSampler>);
    for (name, s) in [
        ("random", &random),
        ("bo-ei", &ei),
        ("bo-ucb", &ucb),
        ("lse", &lse),
        ("coverage", &cov),
    ] {
        eprintln!(
            "{name:9} first hit {:5.2}  boundary accuracy after {CLASSIFY_AT}: reference {:.3}, own {:.3}",
            s.first_hit, s.reference, s.own
        );
    }
    // Finding the disc: fewer palpations to the first hit than random search.
    for (name, s) in [("bo-ei", &ei), ("lse", &lse), ("coverage", &cov)] {
        assert!(
            s.first_hit < random.first_hit,
            "{name}: {} vs random {}",
            s.first_hit,
            random.first_hit
        );
    }
    // Delineating it: boundary cells classified better than by bo-ei and random, with the
    // same estimator on each sampler's palpations.
    for (name, s) in [("lse", &lse), ("coverage", &cov)] {
        assert!(
            s.reference > ei.reference && s.reference > random.reference,
            "{name}: {} vs bo-ei {} / random {}",
            s.reference,
            ei.reference,
            random.reference
        );
    }
}

/// `coverage` on the disc: at the end of the budget every cell well inside the disc lies
/// within one footprint of some palpation (the traces cover the tumor), and no more palpations
/// land on the disc than pairwise-separated traces fit into it (the surplus goes elsewhere).
#[test]
fn coverage_covers_the_disc_then_spends_the_rest_elsewhere() {
    let g = grid(N, N);
    let view = g.view();
    let rho = 0.004; // the default footprint radius (m)
    // Disjoint disks of radius ρ/2 around trace starts ≥ ρ apart fit in the disc grown by ρ/2:
    // at most ((R + ρ/2)/(ρ/2))² of them, times the hexagonal packing density π/√12.
    let packing = ((R + rho / 2.0) / (rho / 2.0)).powi(2) * std::f64::consts::PI / 12f64.sqrt();
    let mut uncovered = 0;
    for seed in 0..SEEDS {
        let mut s = make::<CoverageSampler>(seed);
        let r = run(&mut s, seed, &g);
        let field = Field::new(seed);
        let on_disc = r
            .history
            .iter()
            .filter(|o| field.inside(&view, o.cell))
            .count();
        assert!(
            (on_disc as f64) <= packing.floor() + 1.0,
            "seed {seed}: {on_disc} palpations on the disc, packing bound {packing:.1}"
        );
        for c in 0..view.cells.len() as u32 {
            if field.dist(&view, c) > R - 0.001 {
                continue;
            }
            let (x, y) = view.plane_xy(c);
            let near = r.history.iter().any(|o| {
                let (a, b) = view.plane_xy(o.cell);
                (a - x).hypot(b - y) <= rho + 1e-9
            });
            uncovered += usize::from(!near);
        }
    }
    assert_eq!(
        uncovered, 0,
        "disc cells farther than ρ from every palpation"
    );
}

#[test]
fn the_estimate_is_refitted_on_every_observation_without_changing_the_search() {
    let g = grid(N, N);
    let view = g.view();
    let mut field = Field::new(3);
    // Refits every 1000 observations: the search never refits in this test.
    let cfg = GpConfig {
        refit_every: 1000,
        ..GpConfig::default()
    };
    let mut s = Surrogate::new(cfg, 325.0).unwrap();
    let mut history = Vec::new();
    for i in 0..40u32 {
        history.push(field.palpate(&view, (i * 37) % (N * N)));
    }
    s.sync(&view, &history).unwrap();
    assert!(s.informative(), "the history spans both classes");
    let stale = s.hyper();
    let generation = s.generation();
    let est = s.estimate(&view).unwrap();
    // The estimate's model is the optimum on all data: the same as an explicit refit …
    assert_eq!(
        (s.hyper(), s.generation()),
        (stale, generation),
        "search untouched"
    );
    let fitted = s.refitted().unwrap();
    let hyper = fitted.kernel().hyper;
    assert_ne!(hyper, stale);
    let post = fitted.posterior();
    for (i, e) in est.iter().enumerate() {
        assert_eq!((e.mean, e.std), (post.mean[i], post.std[i]));
    }
    // … whose likelihood is at least the stale hyper-parameters' (on the same data).
    let kind = fitted.kernel().kind;
    let (xs, y) = (fitted.inputs().to_vec(), fitted.normalised_targets());
    let ll = |h| {
        seebelow_gp::log_marginal_likelihood(kind, h, &xs, &y)
            .unwrap()
            .0
    };
    assert!(
        ll(hyper) >= ll(stale) - 1e-9,
        "{} < {}",
        ll(hyper),
        ll(stale)
    );
    let mut refit = s.clone();
    // After an explicit refit there is nothing new: the estimate uses the search's model.
    refit.refit().unwrap();
    assert!(refit.refitted().is_none());
}
