//! `coverage` through the sampler conformance kit, its own config checks (the shared GP keys
//! are tested where they are defined, in `seebelow-gp`), and its rule on the synthetic disc.

use seebelow_gp::fixtures::{DISC_RADIUS as R, DiscField};
use seebelow_plugin_coverage::{CoverageConfig, CoverageSampler};
use seebelow_sdk::testing::{check_sampler, config_error};
use seebelow_sdk::{Context, Grid, Observation, Plugin, Proposal, Sampler};

#[test]
fn coverage_conforms_and_palpates_every_valid_cell() {
    let report = check_sampler::<CoverageSampler>(&CoverageConfig::default(), 5);
    assert_eq!(report.proposals.len(), report.valid_cells);
}

#[test]
fn coverage_config_errors_name_their_key() {
    for (text, key) in [
        ("footprint_radius = 0.0\n", "footprint_radius"),
        ("explore_clearance = -0.001\n", "explore_clearance"),
        ("start_min_p = 1.5\n", "start_min_p"),
        ("[gp]\nlength_scale = 0.0\n", "gp.length_scale"),
    ] {
        let e = config_error::<CoverageSampler>(text);
        assert_eq!(e.key.as_deref(), Some(key), "{text}: {}", e.message);
    }
    let d = CoverageConfig::default();
    assert_eq!(
        (
            d.n_initial,
            d.footprint_radius,
            d.start_min_p,
            d.explore_clearance
        ),
        (1, 0.004, 0.5, 0.008)
    );
}

/// `coverage` on the disc (40 × 40 grid of 1 mm, 60 palpations, 20 seeds): at the end of the
/// budget every cell well inside the disc lies within one footprint of some palpation (the
/// traces cover the tumor), and no more palpations land on the disc than pairwise-separated
/// traces fit into it (the surplus goes elsewhere).
#[test]
fn coverage_covers_the_disc_then_spends_the_rest_elsewhere() {
    const N: u32 = 40;
    const D: f64 = 0.001;
    let g = Grid::flat(N, N, D, |_, _| true);
    let view = g.view();
    let rho = 0.004; // the default footprint radius (m)
    // Disjoint disks of radius ρ/2 around trace starts ≥ ρ apart fit in the disc grown by ρ/2:
    // at most ((R + ρ/2)/(ρ/2))² of them, times the hexagonal packing density π/√12.
    let packing = ((R + rho / 2.0) / (rho / 2.0)).powi(2) * std::f64::consts::PI / 12f64.sqrt();
    let mut uncovered = 0;
    for seed in 0..20 {
        let mut s =
            CoverageSampler::new(CoverageConfig::default(), &Context::new(seed, 0)).unwrap();
        let mut field = DiscField::new(seed, (N - 1) as f64 * D);
        let mut history: Vec<Observation> = Vec::new();
        for _ in 0..60 {
            let Proposal::Cell(c) = s.propose(&view, &history).unwrap() else {
                panic!("exhausted early")
            };
            assert!(history.iter().all(|o| o.cell != c), "revisit");
            let o = field.palpate(&view, c);
            history.push(o);
            s.observe(&o).unwrap();
        }
        let on_disc = history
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
            let near = history.iter().any(|o| {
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
