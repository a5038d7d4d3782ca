//! Synthetic stiffness fields for the sampler crates' tests and benchmarks (N/m, m): a stiff
//! disc in soft tissue with Gaussian measurement noise ([`DiscField`]), and the
//! 100-observation problem of the `propose` benchmarks ([`ProposeBench`]).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seebelow_sdk::{Grid, GridView, Observation, PluginResult, Proposal, Sampler};

/// Radius of [`DiscField`]'s disc (m).
pub const DISC_RADIUS: f64 = 0.006;
/// Stiffness inside the disc (N/m).
pub const K_TUMOR: f64 = 600.0;
/// Stiffness outside the disc (N/m).
pub const K_TISSUE: f64 = 150.0;
/// Standard deviation of the measurement noise (N/m).
pub const NOISE: f64 = 20.0;

/// A disc of [`K_TUMOR`] (radius [`DISC_RADIUS`]) in [`K_TISSUE`] tissue, placed at random
/// per seed inside a square lattice; each palpation reads the stiffness plus N(0, NOISE²).
pub struct DiscField {
    /// The disc's centre in the grid's plane coordinates (m).
    pub centre: (f64, f64),
    rng: ChaCha8Rng,
}

impl DiscField {
    /// The field of `seed` on a square grid whose last cell is `extent` (m) from its first
    /// (`(n − 1)·spacing`): the disc lies wholly inside.
    pub fn new(seed: u64, extent: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        let span = extent - 2.0 * DISC_RADIUS;
        let centre = (
            DISC_RADIUS + rng.random::<f64>() * span,
            DISC_RADIUS + rng.random::<f64>() * span,
        );
        DiscField { centre, rng }
    }
    /// Distance from the cell to the disc's centre (m).
    pub fn dist(&self, g: &GridView<'_>, cell: u32) -> f64 {
        let (x, y) = g.plane_xy(cell);
        ((x - self.centre.0).powi(2) + (y - self.centre.1).powi(2)).sqrt()
    }
    /// True when the cell lies on the disc.
    pub fn inside(&self, g: &GridView<'_>, cell: u32) -> bool {
        self.dist(g, cell) <= DISC_RADIUS
    }
    /// One palpation of `cell`: its noisy stiffness, a hit on the disc.
    pub fn palpate(&mut self, g: &GridView<'_>, cell: u32) -> Observation {
        let inside = self.inside(g, cell);
        let noise = match Normal::new(0.0, NOISE) {
            Ok(normal) => normal.sample(&mut self.rng),
            Err(_) => 0.0,
        };
        Observation {
            cell,
            stiffness: if inside { K_TUMOR } else { K_TISSUE } + noise,
            hit: u8::from(inside),
            ..Default::default()
        }
    }
}

/// The `propose` benchmarks' problem: 100 observations at distinct random cells of an
/// `n × n` lattice of 1 mm, stiff (600 N/m) within 15 mm of its centre cell (50, 50) and 150
/// N/m elsewhere, plus uniform noise in ±20 N/m.
pub fn bench_observations(n: u32) -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut cells: Vec<u32> = Vec::new();
    while cells.len() < 100 {
        let c = rng.random_range(0..n * n);
        if !cells.contains(&c) {
            cells.push(c);
        }
    }
    cells
        .into_iter()
        .map(|c| {
            let (u, v) = (c % n, c / n);
            let r = ((u as f64 - 50.0).powi(2) + (v as f64 - 50.0).powi(2)).sqrt() * 0.001;
            let k = if r < 0.015 { 600.0 } else { 150.0 } + rng.random::<f64>() * 40.0 - 20.0;
            Observation {
                cell: c,
                stiffness: k,
                hit: u8::from(k > 325.0),
                ..Default::default()
            }
        })
        .collect()
}

/// The samplers' `propose` benchmark (`plugins/<name>/benches/propose.rs`): a 100 × 100
/// lattice of 1 mm and [`bench_observations`]. A timed iteration takes a [primed](Self::primed)
/// sampler, tells it the 100th observation (`observe`, the incremental O(n·N) update) and asks
/// for the next cell ([`step`](Self::step)).
pub struct ProposeBench {
    /// The grid.
    pub grid: Grid,
    /// The 100 observations.
    pub observations: Vec<Observation>,
}

impl Default for ProposeBench {
    fn default() -> Self {
        ProposeBench {
            grid: Grid::flat(100, 100, 0.001, |_, _| true),
            observations: bench_observations(100),
        }
    }
}

impl ProposeBench {
    /// The sampler after it was told the first 99 observations and proposed once.
    pub fn primed<S: Sampler>(&self, mut s: S) -> PluginResult<S> {
        let head = &self.observations[..99];
        for o in head {
            s.observe(o)?;
        }
        s.propose(&self.grid.view(), head)?;
        Ok(s)
    }
    /// One timed iteration: `observe` the 100th observation, then `propose`; returns the
    /// proposal with the sampler, so that its state is dropped outside the timing.
    pub fn step<S: Sampler>(&self, mut s: S) -> PluginResult<(Proposal, S)> {
        s.observe(&self.observations[99])?;
        let p = s.propose(&self.grid.view(), &self.observations)?;
        Ok((p, s))
    }
}

/// Defines a sampler crate's `propose` benchmark (`benches/propose.rs`, `harness = false`,
/// `criterion` as a dev-dependency): each `label => sampler` is [primed](ProposeBench::primed)
/// once, and every timed iteration runs [`ProposeBench::step`] on a clone of it.
///
/// ```text
/// seebelow_gp::propose_bench!("lse propose 100x100, n=100, fixed hyper" => fixed());
/// ```
#[macro_export]
macro_rules! propose_bench {
    ($($label:expr => $sampler:expr),+ $(,)?) => {
        fn propose(c: &mut ::criterion::Criterion) {
            let bench = $crate::fixtures::ProposeBench::default();
            $(
                let s = bench.primed($sampler).expect("the sampler takes the first 99 observations");
                c.bench_function($label, |b| {
                    b.iter_batched(
                        || s.clone(),
                        |s| ::std::hint::black_box(bench.step(s).expect("observe + propose")),
                        ::criterion::BatchSize::LargeInput,
                    )
                });
            )+
        }

        ::criterion::criterion_group! {
            name = benches;
            config = ::criterion::Criterion::default().sample_size(20);
            targets = propose
        }
        ::criterion::criterion_main!(benches);
    };
}
