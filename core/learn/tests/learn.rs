//! Features against hand-computed values, policy scoring, the weights file's round trip and
//! parser. The `rl` sampler's own tests (its weights-file errors, its argmax, against the
//! `coverage` acquisition it starts from) are in `plugins/rl/tests`.

use seebelow_learn::features::{self, Feature, FeatureInputs};
use seebelow_learn::{Policy, PolicySpec};
use seebelow_sdk::{Grid, Observation};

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
        hidden,
        ..PolicySpec::linear(features, linear)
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
