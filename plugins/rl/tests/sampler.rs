//! The `rl` sampler: the conformance kit, its weights-file and config errors, its argmax
//! against features computed independently, and its coverage-like starting policy against
//! the `coverage` acquisition computed on a separate GP surrogate.

use std::path::Path;

use seebelow_gp::acquisition::{argmax_masked, ln_prob_above};
use seebelow_gp::sampling::{GpConfig, StiffnessThreshold, Surrogate};
use seebelow_learn::{Feature, Policy, PolicySpec};
use seebelow_plugin_rl::{RlConfig, RlSampler};
use seebelow_sdk::testing::{check_sampler, observation as obs};
use seebelow_sdk::{Context, ErrorKind, Grid, Observation, Plugin, Proposal, Sampler};

fn grid(n: u32) -> Grid {
    Grid::flat(n, n, 0.001, |_, _| true)
}

#[test]
fn rl_conforms_with_the_shipped_policy_and_palpates_every_valid_cell() {
    // The default weights path is relative to the repository root; tests run in the crate's.
    let config = RlConfig {
        weights: concat!(env!("CARGO_MANIFEST_DIR"), "/weights/default.toml").into(),
        ..RlConfig::default()
    };
    let report = check_sampler::<RlSampler>(&config, 7);
    assert_eq!(report.proposals.len(), report.valid_cells);
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

fn make(cfg: RlConfig) -> Result<RlSampler, seebelow_sdk::PluginError> {
    RlSampler::new(cfg, &Context::new(3, 0))
}

#[test]
fn weights_file_errors_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let good = "format = \"seebelow-rl-policy\"\nversion = 1\n[policy]\nfeatures = [\"p_tumor\", \"d_hit\"]\nlinear = [1.0, 0.5]\n";
    let ok = write(dir.path(), "ok.toml", good);
    let s = make(RlConfig {
        weights: ok,
        ..RlConfig::default()
    })
    .unwrap();
    assert_eq!(s.policy().features(), &[Feature::PTumor, Feature::DHit]);

    let cases = [
        ("missing.toml", None, "cannot read"),
        (
            "bad.toml",
            Some("format = \"seebelow-rl-policy\"\nversion = 1\n[policy\n"),
            "malformed",
        ),
        (
            "short.toml",
            Some(
                "format = \"seebelow-rl-policy\"\nversion = 1\n[policy]\nfeatures = [\"p_tumor\", \"d_hit\"]\nlinear = [1.0]\n",
            ),
            "`linear`: has 1 values, expected 2",
        ),
        (
            "nan.toml",
            Some(
                "format = \"seebelow-rl-policy\"\nversion = 1\n[policy]\nfeatures = [\"p_tumor\", \"d_hit\"]\nlinear = [1.0, nan]\n",
            ),
            "must be finite",
        ),
        (
            "unknown.toml",
            Some(
                "format = \"seebelow-rl-policy\"\nversion = 1\n[policy]\nfeatures = [\"p_tumour\"]\nlinear = [1.0]\n",
            ),
            "unknown feature `p_tumour`",
        ),
        (
            "format.toml",
            Some(
                "format = \"something-else\"\nversion = 1\n[policy]\nfeatures = [\"p_tumor\"]\nlinear = [1.0]\n",
            ),
            "`format`",
        ),
        (
            "extra.toml",
            Some(
                "format = \"seebelow-rl-policy\"\nversion = 1\nweights = 3\n[policy]\nfeatures = [\"p_tumor\"]\nlinear = [1.0]\n",
            ),
            "malformed",
        ),
    ];
    for (name, text, needle) in cases {
        let path = match text {
            Some(t) => write(dir.path(), name, t),
            None => dir.path().join(name).to_string_lossy().into_owned(),
        };
        let e = make(RlConfig {
            weights: path.clone(),
            ..RlConfig::default()
        })
        .unwrap_err();
        assert_eq!(e.kind, ErrorKind::Config, "{name}");
        assert_eq!(e.key.as_deref(), Some("weights"), "{name}");
        assert!(e.message.contains(needle), "{name}: {}", e.message);
        assert!(
            e.message.contains(&path),
            "{name} names the file: {}",
            e.message
        );
    }
    // An inline policy is checked the same way, and named as inline.
    let e = make(RlConfig {
        policy: Some(PolicySpec {
            hidden: 1,
            ..PolicySpec::linear(&["p_tumor"], vec![1.0])
        }),
        ..RlConfig::default()
    })
    .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("policy"));
    assert!(
        e.message.contains("inline") && e.message.contains("`w1`"),
        "{}",
        e.message
    );
    // A bad footprint radius is a config error on its key.
    let e = make(RlConfig {
        footprint_radius: 0.0,
        policy: Some(PolicySpec::linear(&["p_tumor"], vec![1.0])),
        ..RlConfig::default()
    })
    .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("footprint_radius"));
}

/// Synthetic stiffness field: a disc of 600 N/m, radius 6 mm, at (13, 11) mm in 150 N/m.
fn field(g: &Grid, cell: u32) -> f64 {
    let (u, v) = g.info.uv(cell);
    let (x, y) = (u as f64 * 1e-3 - 0.013, v as f64 * 1e-3 - 0.011);
    if (x * x + y * y).sqrt() < 0.006 {
        600.0
    } else {
        150.0
    }
}

fn drive<S: Sampler>(s: &mut S, g: &Grid, n: usize) -> Vec<u32> {
    let mut history = Vec::new();
    let mut cells = Vec::new();
    for _ in 0..n {
        let Proposal::Cell(c) = s.propose(&g.view(), &history).unwrap() else {
            break;
        };
        let o = obs(c, field(g, c));
        s.observe(&o).unwrap();
        history.push(o);
        cells.push(c);
    }
    cells
}

#[test]
fn coverage_like_policy_maximises_ln_p_plus_ln_novelty() {
    // The trainer's starting point ranks cells by ln P + ln min(1, d/ρ) (the `coverage`
    // acquisition of Table 1's first version). Check every proposal after the first hit
    // against that argmax, computed on a separate GP surrogate fed the same history.
    let g = grid(24);
    let ctx = Context::new(11, 0);
    let rho = 0.004;
    let policy = Policy::coverage_like(&[Feature::PTumor]);
    let make = || {
        RlSampler::new(
            RlConfig {
                policy: Some(policy.to_spec()),
                n_initial: 1,
                footprint_radius: rho,
                stiffness_threshold: 325.0,
                stiffness_contrast: 0.0,
                ..RlConfig::default()
            },
            &ctx,
        )
        .unwrap()
    };
    let mut rl = make();
    let mut shadow =
        Surrogate::new(GpConfig::default(), StiffnessThreshold::absolute(325.0)).unwrap();
    let mut history: Vec<Observation> = Vec::new();
    let mut checked = 0;
    for _ in 0..30 {
        let Proposal::Cell(c) = rl.propose(&g.view(), &history).unwrap() else {
            panic!("exhausted")
        };
        shadow.sync(&g.view(), &history).unwrap();
        if shadow.tracker().any_above(325.0) {
            shadow.maybe_refit().unwrap();
            let post = shadow.posterior();
            let t = shadow.tracker();
            let score: Vec<f64> = (0..g.cells.len())
                .map(|i| {
                    ln_prob_above(post.mean[i], post.std[i], 325.0)
                        + (t.nearest_d2()[i].sqrt() / rho).min(1.0).ln()
                })
                .collect();
            let want = argmax_masked(&score, &post.std, |i| t.is_candidate(i)).unwrap();
            assert_eq!(c as usize, want, "palpation {}", history.len());
            checked += 1;
        }
        let o = obs(c, field(&g, c));
        rl.observe(&o).unwrap();
        history.push(o);
    }
    assert!(
        checked >= 20,
        "only {checked} proposals after the first hit"
    );
    // Deterministic per seed.
    let mut again = make();
    assert_eq!(
        drive(&mut again, &g, 30),
        history.iter().map(|o| o.cell).collect::<Vec<_>>()
    );
}

#[test]
fn the_policy_argmax_is_the_best_unvisited_cell() {
    // After a hit, a policy on −hit_cover + d_palpated picks the unvisited cell maximising
    // exactly that, computed here from the same features.
    let g = grid(12);
    let sp = PolicySpec::linear(&["hit_cover", "d_palpated"], vec![-1.0, 2.0]);
    let mut s = RlSampler::new(
        RlConfig {
            policy: Some(sp.clone()),
            footprint_radius: 0.002,
            ..RlConfig::default()
        },
        &Context::new(5, 0),
    )
    .unwrap();
    let history = vec![obs(5 * 12 + 5, 600.0), obs(0, 150.0), obs(143, 150.0)];
    for o in &history {
        s.observe(o).unwrap();
    }
    let Proposal::Cell(c) = s.propose(&g.view(), &history).unwrap() else {
        panic!("exhausted")
    };
    // Brute force: hit_cover needs the disc of radius 2 mm; d_palpated = min(d, 4 mm)/4 mm.
    let pts: Vec<(f64, f64)> = history
        .iter()
        .map(|o| {
            let (u, v) = g.info.uv(o.cell);
            (u as f64, v as f64)
        })
        .collect();
    let score = |i: u32| {
        let (u, v) = g.info.uv(i);
        let (u, v) = (u as f64, v as f64);
        let d = pts
            .iter()
            .map(|(a, b)| ((a - u).powi(2) + (b - v).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        let (mut count, mut cov) = (0, 0);
        for j in 0..144u32 {
            let (a, b) = g.info.uv(j);
            let (a, b) = (a as f64, b as f64);
            if (a - u).powi(2) + (b - v).powi(2) <= 4.0 + 1e-9 {
                count += 1;
                cov += usize::from((a - 5.0).powi(2) + (b - 5.0).powi(2) <= 4.0 + 1e-9);
            }
        }
        -(cov as f64 / count as f64) + 2.0 * (d / 4.0).min(1.0)
    };
    let visited: Vec<u32> = history.iter().map(|o| o.cell).collect();
    let best = (0..144u32)
        .filter(|i| !visited.contains(i))
        .map(score)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(!visited.contains(&c));
    assert!(
        (score(c) - best).abs() < 1e-9,
        "chose {c} scoring {} < {best}",
        score(c)
    );
    assert_eq!(
        best, 2.0,
        "some cell is far from all palpations and uncovered"
    );
}
