//! Features against hand-computed values, policy scoring and argmax, the weights file's
//! errors, and the `rl` sampler against the `coverage` sampler it starts from.

use std::path::Path;

use seebelow_gp::acquisition::{argmax_masked, ln_prob_above};
use seebelow_gp::sampling::{GpConfig, Surrogate};
use seebelow_learn::features::{self, Feature, FeatureInputs};
use seebelow_learn::{Policy, PolicySpec, RlConfig, RlSampler};
use seebelow_sdk::{Context, ErrorKind, Grid, Observation, Plugin, Proposal, Sampler};

fn grid(nu: u32, nv: u32, d: f64) -> Grid {
    Grid::flat(nu, nv, d, |_, _| true)
}

fn obs(cell: u32, stiffness: f64) -> Observation {
    Observation {
        cell,
        stiffness,
        hit: u8::from(stiffness > 325.0),
        ..Observation::default()
    }
}

/// Φ(1), from tables (Abramowitz & Stegun 26.1).
const PHI_1: f64 = 0.841_344_746_068_543;

#[test]
fn features_match_hand_computed_values_on_a_5x5_grid() {
    let g = grid(5, 5, 0.001);
    let n = 25;
    let valid = vec![true; n];
    // P = ½ everywhere except cell 13 = (3, 2): μ = 425, σ = 100 ⇒ P = Φ(1).
    let mut mean = vec![325.0; n];
    let std = vec![100.0; n];
    mean[13] = 425.0;
    let rel_std: Vec<f64> = (0..n).map(|i| i as f64 / 25.0).collect();
    let border_d2 = vec![1e-6; n]; // 1 mm everywhere
    let history = [obs(12, 500.0), obs(0, 200.0)]; // a hit at the centre, a miss at (0, 0)
    let m = features::compute(&FeatureInputs {
        info: g.info,
        valid: &valid,
        mean: &mean,
        std: &std,
        rel_std: &rel_std,
        border_d2: &border_d2,
        observations: &history,
        threshold: 325.0,
        rho: 0.001,
    });
    assert_eq!(m.cells, 25);
    let c = 13;
    // Φ comes from an erfc approximation of relative error < 1.2e-7 (seebelow-gp).
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
    assert!(close(m.get(c, Feature::Bias), 1.0));
    assert!(close(m.get(c, Feature::PTumor), PHI_1));
    // Disc of radius 1 mm around (3, 2): itself (Φ(1)) and four neighbours (½ each).
    assert!(close(
        m.get(c, Feature::PNeighbourhood),
        (PHI_1 + 2.0) / 5.0
    ));
    assert!(close(m.get(c, Feature::Mean), 0.5f64.tanh()));
    assert!(close(m.get(c, Feature::Std), 13.0 / 25.0));
    // 1 mm from the hit at (2, 2): d/2ρ = ½ for both distances.
    assert!(close(m.get(c, Feature::DPalpated), 0.5));
    assert!(close(m.get(c, Feature::DHit), 0.5));
    assert!(close(m.get(c, Feature::DBorder), 0.5));
    // Of (3,2), (2,2), (4,2), (3,1), (3,3) only the first two lie within 1 mm of the hit.
    assert!(close(m.get(c, Feature::HitCover), 2.0 / 5.0));
    assert!(close(m.get(c, Feature::PNovelty), PHI_1));
    assert!(close(
        m.get(c, Feature::LnCoverage),
        (PHI_1.ln() + 30.0) / 30.0
    ));
    assert!(close(m.get(c, Feature::PHitNovelty), PHI_1));
    assert!(close(m.get(c, Feature::Edge), 4.0 * PHI_1 * (1.0 - PHI_1)));

    // Corner (4, 4): 2√2 mm from the hit (saturated), neighbourhood cut by the grid's edge.
    let k = 24;
    assert!(close(m.get(k, Feature::DPalpated), 1.0));
    assert!(close(m.get(k, Feature::DHit), 1.0));
    assert!(close(m.get(k, Feature::HitCover), 0.0));
    assert!(close(m.get(k, Feature::PNeighbourhood), 0.5));
    assert!(close(m.get(k, Feature::Edge), 1.0));
    // (1, 0): 1 mm from the miss at (0, 0), √5 mm from the hit (saturated at 2 mm).
    assert!(close(m.get(1, Feature::DPalpated), 0.5));
    assert!(close(m.get(1, Feature::DHit), 1.0));
    // ln_coverage at a palpated cell: novelty 0 ⇒ ln 0 = −∞, floored at −30 ⇒ 0.
    assert!(close(m.get(12, Feature::LnCoverage), 0.0));
}

#[test]
fn features_before_any_palpation_are_saturated() {
    let g = grid(3, 3, 0.002);
    let valid = vec![true; 9];
    let m = features::compute(&FeatureInputs {
        info: g.info,
        valid: &valid,
        mean: &[],
        std: &[],
        rel_std: &[],
        border_d2: &[],
        observations: &[],
        threshold: 325.0,
        rho: 0.004,
    });
    for i in 0..9 {
        assert_eq!(m.get(i, Feature::DPalpated), 1.0);
        assert_eq!(m.get(i, Feature::DHit), 1.0);
        assert_eq!(m.get(i, Feature::HitCover), 0.0);
        assert_eq!(m.get(i, Feature::Std), 1.0);
        assert_eq!(m.get(i, Feature::PTumor), 0.0); // μ = 0 N/m, σ = 0: certainly below
    }
}

fn spec(features: &[&str], hidden: usize, linear: Vec<f64>) -> PolicySpec {
    PolicySpec {
        features: features.iter().map(|s| s.to_string()).collect(),
        hidden,
        linear,
        w1: Vec::new(),
        b1: Vec::new(),
        w2: Vec::new(),
    }
}

#[test]
fn linear_and_mlp_scores_match_their_formulas() {
    let lin = Policy::from_spec(&spec(&["p_tumor", "d_hit"], 0, vec![2.0, -1.0]), "t").unwrap();
    let mut row = vec![0.0; Feature::COUNT];
    row[Feature::PTumor.index()] = 0.25;
    row[Feature::DHit.index()] = 0.75;
    row[Feature::Edge.index()] = 100.0; // not read by the policy
    assert!((lin.score_row(&row) - (2.0 * 0.25 - 0.75)).abs() < 1e-12);

    let mut s = spec(&["d_hit", "p_tumor"], 2, vec![0.5, 0.0]);
    s.w1 = vec![1.0, 2.0, -1.0, 0.5]; // unit 0: d_hit + 2 p; unit 1: −d_hit + ½ p
    s.b1 = vec![0.1, -0.2];
    s.w2 = vec![3.0, -1.5];
    let mlp = Policy::from_spec(&s, "t").unwrap();
    let want = 0.5 * 0.75 + 3.0 * (0.1 + 0.75 + 2.0 * 0.25f64).tanh()
        - 1.5 * (-0.2 - 0.75 + 0.5 * 0.25f64).tanh();
    assert!((mlp.score_row(&row) - want).abs() < 1e-12);
    // Parameters round-trip in the documented layout.
    assert_eq!(mlp.n_params(), 2 + 4 + 2 + 2);
    let p = mlp.params();
    assert_eq!(p, vec![0.5, 0.0, 1.0, 2.0, -1.0, 0.5, 0.1, -0.2, 3.0, -1.5]);
    assert_eq!(mlp.with_params(&p).unwrap(), mlp);
    assert!(mlp.with_params(&p[1..]).is_none());
    assert!(mlp.with_params(&[f64::NAN; 10]).is_none());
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
        policy: Some(spec(&["p_tumor"], 1, vec![1.0])),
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
        policy: Some(spec(&["p_tumor"], 0, vec![1.0])),
        ..RlConfig::default()
    })
    .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("footprint_radius"));
}

#[test]
fn weights_file_round_trips_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = spec(&["edge", "std", "bias"], 1, vec![0.1, 1.0 / 3.0, -2.5e-7]);
    s.w1 = vec![1e-3, std::f64::consts::PI, -0.7];
    s.b1 = vec![0.25];
    s.w2 = vec![-1.0];
    let p = Policy::from_spec(&s, "t").unwrap();
    let path = dir.path().join("w.toml");
    let mut meta = toml::Table::new();
    meta.insert("seed".into(), toml::Value::Integer(7));
    p.save(&path, meta).unwrap();
    assert_eq!(Policy::load(&path).unwrap(), p);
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
    let g = grid(24, 24, 0.001);
    let ctx = Context::new(11, 0);
    let rho = 0.004;
    let policy = Policy::coverage_like(&[Feature::PTumor]);
    let make = || {
        RlSampler::new(
            RlConfig {
                policy: Some(policy.to_spec()),
                n_initial: 1,
                footprint_radius: rho,
                ..RlConfig::default()
            },
            &ctx,
        )
        .unwrap()
    };
    let mut rl = make();
    let mut shadow = Surrogate::new(GpConfig::default(), 325.0).unwrap();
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
    let g = grid(12, 12, 0.001);
    let sp = spec(&["hit_cover", "d_palpated"], 0, vec![-1.0, 2.0]);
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

mod fuzz {
    //! The weights-file parser against arbitrary and mutated text: an error or a policy, never
    //! a panic.

    use std::path::Path;

    use proptest::prelude::*;
    use seebelow_learn::Policy;

    fn shipped() -> String {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../plugins/rl/weights/default.toml");
        std::fs::read_to_string(p).expect("the shipped weights")
    }

    #[test]
    fn the_shipped_weights_parse() {
        Policy::parse(&shipped(), Path::new("default.toml")).expect("shipped weights");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
            let _ = Policy::parse(&text, Path::new("x.toml"));
        }

        #[test]
        fn mutated_weights_never_panic(
            edits in prop::collection::vec((any::<prop::sample::Index>(), any::<char>()), 1..6),
            cut in any::<prop::sample::Index>(),
        ) {
            let mut chars: Vec<char> = shipped().chars().collect();
            for (i, c) in edits {
                let i = i.index(chars.len());
                chars[i] = c;
            }
            let keep = chars.len() / 2 + cut.index(chars.len() / 2 + 1);
            chars.truncate(keep);
            let text: String = chars.into_iter().collect();
            if let Ok(policy) = Policy::parse(&text, Path::new("x.toml")) {
                let _ = format!("{policy:?}");
            }
        }
    }
}
