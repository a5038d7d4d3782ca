//! GP correctness against independent closed forms (plain nalgebra), incremental vs batch
//! updates, numerical robustness and hyper-parameter recovery.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use seebelow_gp::{
    Candidates, FitOptions, Gp, Hyper, HyperBounds, KernelKind, PriorMean, TargetScale,
    log_marginal_likelihood,
};

/// The kernel written out independently of the library.
fn k_ref(kind: KernelKind, h: Hyper, a: [f64; 2], b: [f64; 2]) -> f64 {
    let r = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    match kind {
        KernelKind::SquaredExponential => {
            h.signal_var * (-(r * r) / (2.0 * h.length_scale * h.length_scale)).exp()
        }
        KernelKind::Matern52 => {
            let s = 5f64.sqrt() * r / h.length_scale;
            h.signal_var * (1.0 + s + s * s / 3.0) * (-s).exp()
        }
    }
}

/// Closed-form posterior mean k*ᵀK⁻¹y and variance k** − k*ᵀK⁻¹k* with nalgebra's LU inverse.
fn closed_form(
    kind: KernelKind,
    h: Hyper,
    xs: &[[f64; 2]],
    y: &[f64],
    cands: &[[f64; 2]],
) -> (Vec<f64>, Vec<f64>) {
    let n = xs.len();
    let k = DMatrix::from_fn(n, n, |i, j| {
        k_ref(kind, h, xs[i], xs[j]) + if i == j { h.noise_var } else { 0.0 }
    });
    let kinv = k.try_inverse().expect("invertible");
    let yv = DVector::from_column_slice(y);
    let alpha = &kinv * yv;
    let mut mean = Vec::new();
    let mut var = Vec::new();
    for c in cands {
        let ks = DVector::from_fn(n, |i, _| k_ref(kind, h, xs[i], *c));
        mean.push(ks.dot(&alpha));
        var.push(k_ref(kind, h, *c, *c) - ks.dot(&(&kinv * &ks)));
    }
    (mean, var)
}

fn rand_points(rng: &mut ChaCha8Rng, n: usize, side: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|_| [rng.random::<f64>() * side, rng.random::<f64>() * side])
        .collect()
}

fn raw_gp(kind: KernelKind, h: Hyper, c: Candidates) -> Gp {
    Gp::new(kind, h, c, PriorMean::Fixed(0.0), TargetScale::Fixed(1.0)).unwrap()
}

const KINDS: [KernelKind; 2] = [KernelKind::SquaredExponential, KernelKind::Matern52];

#[test]
fn posterior_matches_closed_form_on_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for kind in KINDS {
        let h = Hyper::new(1.7, 0.25, 0.05).unwrap();
        let xs = rand_points(&mut rng, 15, 1.0);
        let y: Vec<f64> = xs
            .iter()
            .map(|p| (3.0 * p[0]).sin() + p[1] * p[1])
            .collect();
        let cands = rand_points(&mut rng, 40, 1.2);
        let mut gp = raw_gp(kind, h, Candidates::Points(cands.clone()));
        for (x, yi) in xs.iter().zip(&y) {
            gp.push_point(*x, *yi).unwrap();
        }
        let (mean, var) = gp.posterior_normalised();
        let (m_ref, v_ref) = closed_form(kind, h, &xs, &y, &cands);
        for j in 0..cands.len() {
            assert!((mean[j] - m_ref[j]).abs() < 1e-9, "{kind:?} mean {j}");
            assert!((var[j] - v_ref[j]).abs() < 1e-9, "{kind:?} var {j}");
        }
        // Arbitrary-point prediction agrees too.
        let (pm, pv) = gp.predict_normalised(&cands);
        for j in 0..cands.len() {
            assert!((pm[j] - m_ref[j]).abs() < 1e-9 && (pv[j] - v_ref[j]).abs() < 1e-9);
        }
    }
}

#[test]
fn normalisation_maps_back_to_raw_units() {
    // With sample-mean centring and a fixed scale s, the raw posterior is m + s·(closed form on
    // (y − m)/s) for the mean and s·sqrt(var) for the std.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let h = Hyper::new(1.0, 0.3, 0.02).unwrap();
    let xs = rand_points(&mut rng, 10, 1.0);
    let y: Vec<f64> = xs.iter().map(|p| 150.0 + 400.0 * p[0]).collect();
    let cands = rand_points(&mut rng, 20, 1.0);
    let mut gp = Gp::new(
        KernelKind::Matern52,
        h,
        Candidates::Points(cands.clone()),
        PriorMean::SampleMean,
        TargetScale::Fixed(200.0),
    )
    .unwrap();
    for (x, yi) in xs.iter().zip(&y) {
        gp.push_point(*x, *yi).unwrap();
    }
    let m = y.iter().sum::<f64>() / y.len() as f64;
    let yn: Vec<f64> = y.iter().map(|v| (v - m) / 200.0).collect();
    let (m_ref, v_ref) = closed_form(KernelKind::Matern52, h, &xs, &yn, &cands);
    let post = gp.posterior();
    for j in 0..cands.len() {
        assert!((post.mean[j] - (m + 200.0 * m_ref[j])).abs() < 1e-7);
        assert!((post.std[j] - 200.0 * v_ref[j].sqrt()).abs() < 1e-7);
    }
}

fn lattice(nu: usize, nv: usize, d: f64) -> (Candidates, Vec<[f64; 2]>) {
    let mut pts = Vec::new();
    for v in 0..nv {
        for u in 0..nu {
            pts.push([u as f64 * d, v as f64 * d]);
        }
    }
    (
        Candidates::Lattice {
            nu,
            nv,
            dx: d,
            dy: d,
        },
        pts,
    )
}

#[test]
fn lattice_posterior_matches_closed_form_and_variance_is_bounded() {
    let (nu, nv, d) = (17, 13, 0.001);
    let (cand, pts) = lattice(nu, nv, d);
    for kind in KINDS {
        let h = Hyper::new(1.0, 0.002, 1e-3).unwrap();
        let mut gp = raw_gp(kind, h, cand.clone());
        // Observations on a sparse sub-lattice (every 4th cell), well apart.
        let mut cells = Vec::new();
        for v in (1..nv).step_by(4) {
            for u in (2..nu).step_by(4) {
                cells.push(v * nu + u);
            }
        }
        let y: Vec<f64> = cells
            .iter()
            .map(|&c| (pts[c][0] * 900.0).cos() - pts[c][1] * 300.0)
            .collect();
        for (c, yi) in cells.iter().zip(&y) {
            gp.push_candidate(*c, *yi).unwrap();
        }
        let xs: Vec<[f64; 2]> = cells.iter().map(|&c| pts[c]).collect();
        let (m_ref, v_ref) = closed_form(kind, h, &xs, &y, &pts);
        let (mean, var) = gp.posterior_normalised();
        for j in 0..pts.len() {
            assert!((mean[j] - m_ref[j]).abs() < 1e-9, "{kind:?} mean {j}");
            assert!((var[j] - v_ref[j]).abs() < 1e-9, "{kind:?} var {j}");
            // Never above the prior variance.
            assert!(var[j] <= h.signal_var + 1e-12);
        }
        // Smallest at the observed cells: each below σn², every unobserved cell above all.
        let max_obs = cells.iter().map(|&c| var[c]).fold(0.0, f64::max);
        let min_unobs = (0..pts.len())
            .filter(|j| !cells.contains(j))
            .map(|j| var[j])
            .fold(f64::INFINITY, f64::min);
        assert!(max_obs < h.noise_var, "{max_obs}");
        assert!(min_unobs > max_obs, "{min_unobs} vs {max_obs}");
    }
}

#[test]
fn incremental_updates_equal_batch_refactor() {
    let (cand, _) = lattice(30, 20, 0.001);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for kind in KINDS {
        let h = Hyper::new(0.8, 0.003, 0.01).unwrap();
        let mut inc = raw_gp(kind, h, cand.clone());
        let mut cells: Vec<usize> = (0..40).map(|_| rng.random_range(0..600)).collect();
        cells.push(cells[3]); // a duplicate input
        for (i, c) in cells.iter().enumerate() {
            inc.push_candidate(*c, (i as f64 * 0.37).sin()).unwrap();
        }
        // Batch: the same data, factored from scratch.
        let mut batch = inc.clone();
        batch.rebuild().unwrap();
        assert_eq!(inc.jitter(), 0.0);
        let (li, lb) = (inc.cholesky_dense(), batch.cholesky_dense());
        for (a, b) in li.iter().zip(&lb) {
            assert!((a - b).abs() < 1e-10);
        }
        for i in 0..inc.n_obs() {
            for (a, b) in inc.v_row(i).iter().zip(batch.v_row(i)) {
                assert!((a - b).abs() < 1e-9);
            }
        }
        let (mi, vi) = inc.posterior_normalised();
        let (mb, vb) = batch.posterior_normalised();
        for j in 0..mi.len() {
            assert!((mi[j] - mb[j]).abs() < 1e-9 && (vi[j] - vb[j]).abs() < 1e-9);
        }
    }
}

#[test]
fn duplicates_without_noise_get_jitter_not_a_panic() {
    let (cand, _) = lattice(10, 10, 0.001);
    let h = Hyper::new(1.0, 0.003, 1e-14).unwrap();
    let mut gp = raw_gp(KernelKind::SquaredExponential, h, cand);
    for _ in 0..3 {
        gp.push_candidate(55, 1.0).unwrap();
        gp.push_candidate(12, -1.0).unwrap();
    }
    assert!(gp.jitter() > 0.0);
    let (m, v) = gp.posterior_normalised();
    assert!(m.iter().chain(&v).all(|x| x.is_finite()));
    assert!((m[55] - 1.0).abs() < 1e-3 && (m[12] + 1.0).abs() < 1e-3);
}

#[test]
fn bad_inputs_are_errors() {
    let (cand, _) = lattice(5, 5, 0.001);
    let h = Hyper::new(1.0, 0.003, 0.01).unwrap();
    let mut gp = raw_gp(KernelKind::Matern52, h, cand);
    assert!(gp.push_candidate(3, f64::NAN).is_err());
    assert!(gp.push_candidate(3, f64::INFINITY).is_err());
    assert!(gp.push_candidate(25, 1.0).is_err());
    assert!(gp.push_point([f64::NAN, 0.0], 1.0).is_err());
    assert_eq!(gp.n_obs(), 0);
    assert!(
        gp.set_hyper(Hyper {
            signal_var: 1.0,
            length_scale: -1.0,
            noise_var: 0.1
        })
        .is_err()
    );
    let bad = Candidates::Lattice {
        nu: 0,
        nv: 3,
        dx: 0.001,
        dy: 0.001,
    };
    assert!(
        Gp::new(
            KernelKind::Matern52,
            h,
            bad,
            PriorMean::SampleMean,
            TargetScale::Fixed(1.0)
        )
        .is_err()
    );
    assert!(gp.fit(&opts(3)).is_err()); // no data
}

fn opts(restarts: usize) -> FitOptions {
    FitOptions {
        bounds: HyperBounds {
            signal_var: [0.05, 20.0],
            length_scale: [0.02, 2.0],
            noise_var: [1e-4, 1.0],
        },
        restarts,
        max_iters: 60,
    }
}

#[test]
fn likelihood_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let xs = rand_points(&mut rng, 25, 1.0);
    let y: Vec<f64> = xs.iter().map(|p| (4.0 * p[0]).sin() * p[1]).collect();
    for kind in KINDS {
        let h = Hyper::new(0.7, 0.3, 0.05).unwrap();
        let (_, g) = log_marginal_likelihood(kind, h, &xs, &y).unwrap();
        let eps = 1e-6;
        for p in 0..3 {
            let bump = |s: f64| {
                let mut t = [h.signal_var.ln(), h.length_scale.ln(), h.noise_var.ln()];
                t[p] += s;
                let hh = Hyper::new(t[0].exp(), t[1].exp(), t[2].exp()).unwrap();
                log_marginal_likelihood(kind, hh, &xs, &y).unwrap().0
            };
            let fd = (bump(eps) - bump(-eps)) / (2.0 * eps);
            assert!(
                (g[p] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                "{kind:?} p{p}: {} vs {fd}",
                g[p]
            );
        }
        // The value itself against the closed form −½yᵀK⁻¹y − ½ln|K| − n/2 ln 2π.
        let n = xs.len();
        let k = DMatrix::from_fn(n, n, |i, j| {
            k_ref(kind, h, xs[i], xs[j]) + if i == j { h.noise_var } else { 0.0 }
        });
        let yv = DVector::from_column_slice(&y);
        let want = -0.5 * yv.dot(&(k.clone().try_inverse().unwrap() * &yv))
            - 0.5 * k.determinant().ln()
            - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        let got = log_marginal_likelihood(kind, h, &xs, &y).unwrap().0;
        assert!((got - want).abs() < 1e-8, "{got} vs {want}");
    }
}

/// Draws `y ~ N(0, K + σn² I)` at `xs`.
fn draw(kind: KernelKind, h: Hyper, xs: &[[f64; 2]], rng: &mut ChaCha8Rng) -> Vec<f64> {
    let n = xs.len();
    let k = DMatrix::from_fn(n, n, |i, j| {
        k_ref(kind, h, xs[i], xs[j]) + if i == j { h.noise_var + 1e-10 } else { 0.0 }
    });
    let l = k.cholesky().unwrap().l();
    let z = DVector::from_fn(n, |_, _| StandardNormal.sample(rng));
    (l * z).iter().copied().collect()
}

#[test]
fn fit_recovers_generating_hyper_parameters() {
    // 200 points on the unit square, ℓ = 0.15 (≈ 7 length scales across), σf² = 1,
    // σn² = 0.04. The MLE's sampling spread, measured over these draws, is ≈ 15 % relative
    // std for ℓ, ≈ 13 % for σn² and ≈ 50 % for σf² (weakly identified on a bounded domain).
    // The median of 5 draws has about half that spread, so the median tolerances (ℓ ± 20 %,
    // σn² ± 30 %, σf² within ×/÷ 2.5) are ≈ 2.5–3 of its stds; each single ℓ must also land
    // within [0.6, 1.6] × truth, which rejects a fit stuck at a bound (0.02 or 2.0) or at
    // the far-off start (0.6).
    let truth = Hyper::new(1.0, 0.15, 0.04).unwrap();
    for kind in KINDS {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let mut ls = Vec::new();
        let mut sf = Vec::new();
        let mut sn = Vec::new();
        for _ in 0..5 {
            let xs = rand_points(&mut rng, 200, 1.0);
            let y = draw(kind, truth, &xs, &mut rng);
            // Start far from the truth.
            let start = Hyper::new(3.0, 0.6, 0.3).unwrap();
            let mut gp = raw_gp(kind, start, Candidates::Points(vec![[0.5, 0.5]]));
            for (x, yi) in xs.iter().zip(&y) {
                gp.push_point(*x, *yi).unwrap();
            }
            let rep = gp.fit(&opts(2)).unwrap();
            assert_eq!(gp.kernel().hyper, rep.hyper);
            ls.push(rep.hyper.length_scale / truth.length_scale);
            sf.push(rep.hyper.signal_var / truth.signal_var);
            sn.push(rep.hyper.noise_var / truth.noise_var);
            // The optimum beats the truth's likelihood (it is a maximum).
            let at_truth = log_marginal_likelihood(kind, truth, &xs, &y).unwrap().0;
            assert!(rep.log_likelihood >= at_truth - 1e-6);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[2]
        };
        eprintln!("{kind:?}: ls {ls:?}\n sf {sf:?}\n sn {sn:?}");
        let (ml, ms, mn) = (median(&mut ls), median(&mut sf), median(&mut sn));
        assert!((ml - 1.0).abs() < 0.2, "{kind:?} length ratio {ml}");
        assert!((mn - 1.0).abs() < 0.3, "{kind:?} noise ratio {mn}");
        assert!(ms > 0.4 && ms < 2.5, "{kind:?} signal ratio {ms}");
        for r in &ls {
            assert!(*r > 0.6 && *r < 1.6, "{kind:?} single length ratio {r}");
        }
    }
}

/// A GP over no candidate points still takes observations, predicts elsewhere, refits and has
/// an empty posterior; it never panics.
#[test]
fn empty_candidate_set_is_usable() {
    for kind in KINDS {
        let h = Hyper::new(1.0, 0.3, 0.01).unwrap();
        let mut gp = raw_gp(kind, h, Candidates::Points(Vec::new()));
        assert_eq!(gp.n_candidates(), 0);
        let (m, v) = gp.posterior_normalised();
        assert!(m.is_empty() && v.is_empty());
        gp.push_point([0.0, 0.0], 1.0).unwrap();
        gp.push_point([0.5, 0.0], -1.0).unwrap();
        let (m, v) = gp.posterior_normalised();
        assert!(m.is_empty() && v.is_empty());
        // Off-candidate prediction: at an observed input the mean is close to its target.
        let (pm, pv) = gp.predict_normalised(&[[0.0, 0.0]]);
        assert!((pm[0] - 1.0).abs() < 0.05 && pv[0] < 0.02, "{pm:?} {pv:?}");
        gp.set_hyper(Hyper::new(2.0, 0.2, 0.01).unwrap()).unwrap();
        gp.rebuild().unwrap();
        assert!(gp.posterior().mean.is_empty());
        gp.fit(&opts(2)).unwrap();
    }
}
