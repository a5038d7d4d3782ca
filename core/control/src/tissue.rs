//! The tissue left under the tip: a densifying-layer contact law fitted to force–indentation
//! curves, and from it the distance from the tip down to the rigid surface it presses on.
//!
//! A layer of thickness `t` over a rigid body, pressed by the tip, compresses by
//! `δ(F) = ε_m·t·F / (B + F)` (a spring that densifies: linear at small strain, diverging as the
//! strain approaches `ε_m`). `B` (N, the *half force*: at `F = B` half of what can compress has
//! compressed) depends on the tissue's modulus and the contact area, not on the thickness;
//! `A = ε_m·t` (m, the *capacity*) is what can compress at all. A sum of such layers is fitted
//! well by one such law. So:
//!
//! * one palpation's loading curve gives `A` and `B` ([`fit_loading`]); the tissue under the
//!   tip at force `F` is `t − δ(F) = A/ε_m − A·F/(B + F)`;
//! * a point pressed to indentation `δ` at force `F` with the same `B` has `A = δ·(B + F)/F`,
//!   so the tissue left under it is [`residual_m`] `= δ·((B + F)/(ε_m·F) − 1)`, and it would
//!   reach force `f` at [`indentation_at`] `= A·f/(B + f)`.
//!
//! `B` comes from the trial's own curves; `ε_m` (the compressible fraction of the tissue's
//! thickness, 1 when all of it can compress) is the one material parameter the curves cannot
//! give, measured once on a reference phantom of known inclusion depth (`seebelow
//! calibrate-tissue`). Units: m, N.

/// A force–indentation curve fitted by `s = s₀ + A·F/(B + F)`.
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct LoadingFit {
    /// `s₀`: the travel at zero force, where the tip first touched (m, in the curve's own
    /// travel coordinate).
    pub offset_m: f64,
    /// `A`: what can compress at all, from first touch (m).
    pub capacity_m: f64,
    /// `B`: the force at which half of the capacity has compressed (N).
    pub half_force_n: f64,
    /// Root-mean-square residual of the fit (m).
    pub rms_m: f64,
    /// Samples fitted.
    pub samples: usize,
    /// Largest force of the samples fitted (N).
    pub max_force_n: f64,
}

impl LoadingFit {
    /// The fitted travel at force `f` (N), in the curve's coordinate (m).
    pub fn travel_at(&self, f: f64) -> f64 {
        self.offset_m + self.capacity_m * f / (self.half_force_n + f)
    }
    /// The indentation from first touch at force `f` (m).
    pub fn indentation_at(&self, f: f64) -> f64 {
        self.capacity_m * f / (self.half_force_n + f)
    }
}

/// Fewest samples a curve is fitted from.
pub const MIN_SAMPLES: usize = 8;

/// Fits `s = s₀ + A·F/(B + F)` to a loading curve by least squares: `travel_m[i]` the tip's
/// travel into the tissue (m, any origin), `force_n[i]` the compressive force (N). Samples
/// below `min_force_n` are left out (the first touch is where contact geometry, not the
/// layer, dominates). `None` when fewer than [`MIN_SAMPLES`] remain, a value is not finite, the
/// forces do not vary, or the curve does not stiffen (`B` would be unbounded: no layer over a
/// rigid body).
pub fn fit_loading(travel_m: &[f64], force_n: &[f64], min_force_n: f64) -> Option<LoadingFit> {
    let pts: Vec<(f64, f64)> = travel_m
        .iter()
        .zip(force_n)
        .filter(|&(_, &f)| f >= min_force_n)
        .map(|(&s, &f)| (s, f))
        .collect();
    if pts.len() < MIN_SAMPLES || pts.iter().any(|(s, f)| !(s.is_finite() && f.is_finite())) {
        return None;
    }
    let f_max = pts.iter().map(|p| p.1).fold(0.0, f64::max);
    let f_min = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    if f_max <= 0.0 || f_max - f_min < 1e-9 * f_max {
        return None;
    }
    // For a fixed B the model is linear in (s₀, A): solve that, then search ln B.
    let solve = |b: f64| -> Option<(f64, f64, f64)> {
        let n = pts.len() as f64;
        let xs = pts.iter().map(|&(_, f)| f / (b + f));
        let (mut sx, mut ss) = (0.0, 0.0);
        for (x, &(s, _)) in xs.clone().zip(&pts) {
            sx += x;
            ss += s;
        }
        let (mx, ms) = (sx / n, ss / n);
        let (mut sxx, mut sxs) = (0.0, 0.0);
        for (x, &(s, _)) in xs.zip(&pts) {
            sxx += (x - mx) * (x - mx);
            sxs += (x - mx) * (s - ms);
        }
        if sxx <= 0.0 {
            return None;
        }
        let a = sxs / sxx;
        let s0 = ms - a * mx;
        let sse: f64 = pts
            .iter()
            .map(|&(s, f)| (s - s0 - a * f / (b + f)).powi(2))
            .sum();
        Some((s0, a, sse))
    };
    let (lo, hi) = ((1e-3 * f_max).ln(), (1e3 * f_max).ln());
    const STEPS: usize = 60;
    let at = |i: usize| lo + (hi - lo) * i as f64 / STEPS as f64;
    let sse = |ln_b: f64| solve(ln_b.exp()).map_or(f64::INFINITY, |r| r.2);
    let best = (0..=STEPS)
        .min_by(|&i, &j| sse(at(i)).total_cmp(&sse(at(j))))
        .unwrap_or(0);
    if best == STEPS {
        return None; // still improving toward a straight line: no stiffening
    }
    // Golden-section refinement between the neighbours of the best grid point.
    let (mut a, mut b) = (at(best.saturating_sub(1)), at((best + 1).min(STEPS)));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    for _ in 0..60 {
        if sse(c) < sse(d) {
            b = d;
        } else {
            a = c;
        }
        c = b - g * (b - a);
        d = a + g * (b - a);
    }
    let half_force_n = (0.5 * (a + b)).exp();
    let (offset_m, capacity_m, sse) = solve(half_force_n)?;
    if !(capacity_m > 0.0 && capacity_m.is_finite() && offset_m.is_finite()) {
        return None;
    }
    Some(LoadingFit {
        offset_m,
        capacity_m,
        half_force_n,
        rms_m: (sse / pts.len() as f64).sqrt(),
        samples: pts.len(),
        max_force_n: f_max,
    })
}

/// The capacity `A = δ·(B + F)/F` (m) of a column at indentation `indentation_m` (from the
/// undeformed skin, m) under force `force_n` (N), for half force `half_force_n` (N); `None`
/// unless the three are positive and finite.
pub fn capacity_m(indentation_m: f64, force_n: f64, half_force_n: f64) -> Option<f64> {
    let ok = indentation_m > 0.0
        && force_n > 0.0
        && indentation_m.is_finite()
        && force_n.is_finite()
        && half_force_n > 0.0;
    ok.then(|| indentation_m * (half_force_n + force_n) / force_n)
}

/// Tissue left between the tip and the rigid surface (m) at indentation `indentation_m` (from
/// the undeformed skin, m) under force `force_n` (N), for half force `half_force_n` (N) and
/// compressible fraction `compressible_fraction` (ε_m, in (0, 1]): `A/ε_m − δ`. `None` unless
/// the inputs are positive and finite.
pub fn residual_m(
    indentation_m: f64,
    force_n: f64,
    half_force_n: f64,
    compressible_fraction: f64,
) -> Option<f64> {
    let a = capacity_m(indentation_m, force_n, half_force_n)?;
    (compressible_fraction > 0.0).then(|| a / compressible_fraction - indentation_m)
}

/// The indentation (m) at which a column pressed to `indentation_m` (m) by `force_n` (N)
/// would carry `target_n` (N), for half force `half_force_n` (N): `A·f/(B + f)`; `None`
/// unless the inputs are positive and finite.
pub fn indentation_at(
    indentation_m: f64,
    force_n: f64,
    half_force_n: f64,
    target_n: f64,
) -> Option<f64> {
    let a = capacity_m(indentation_m, force_n, half_force_n)?;
    (target_n > 0.0).then(|| a * target_n / (half_force_n + target_n))
}

/// The felt slope of a contact: the force's part across the unit normal `n` over its part
/// along it, `|f − (f·n)n| / f·n` (dimensionless; not finite unless `f·n > 0`). Pressed into a
/// thinly covered slope, the tissue pushes the tip down the slope: this rises on a rigid wall
/// and collapses off it.
pub fn felt_slope(force: &nalgebra::Vector3<f64>, n: &nalgebra::Vector3<f64>) -> f64 {
    let along = force.dot(n);
    (force - n * along).norm() / along
}

/// The median of finite values; `None` for none.
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(match n % 2 {
        1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two densifying layers in series (the simulator's column law, an independent model):
    /// `δ(F) = Σ tᵢ·F/(kᵢ + F/ε_m)`.
    fn two_layers(f: f64) -> f64 {
        let em = 0.9;
        let layer = |t: f64, k: f64| t * f / (k + f / em);
        layer(0.004, 3.1) + layer(0.005, 1.18)
    }

    #[test]
    fn the_felt_slope_is_the_tangent_of_the_force_tilt() {
        let n = nalgebra::Vector3::z();
        let tilted = nalgebra::Vector3::new(3.0, 4.0, 10.0);
        assert!((felt_slope(&tilted, &n) - 0.5).abs() < 1e-12);
        assert_eq!(felt_slope(&(n * 2.0), &n), 0.0);
        assert!(!felt_slope(&nalgebra::Vector3::x(), &n).is_finite());
    }

    #[test]
    fn one_layer_is_recovered_exactly() {
        let (s0, a, b) = (-0.0021, 0.0063, 1.7);
        let f: Vec<f64> = (1..=200).map(|i| i as f64 * 0.025).collect();
        let s: Vec<f64> = f.iter().map(|&f| s0 + a * f / (b + f)).collect();
        let fit = fit_loading(&s, &f, 0.5).unwrap();
        assert!((fit.capacity_m - a).abs() < 1e-9, "{fit:?}");
        assert!((fit.half_force_n - b).abs() < 1e-6, "{fit:?}");
        assert!((fit.offset_m - s0).abs() < 1e-9, "{fit:?}");
        assert_eq!(fit.samples, 181);
    }

    #[test]
    fn two_layers_give_the_remaining_compression_to_a_fifth_of_a_millimetre() {
        // Loaded to 5 N: what can still compress is ε_m·(t₁ + t₂) − δ(5 N).
        let f: Vec<f64> = (1..=100).map(|i| i as f64 * 0.05).collect();
        let s: Vec<f64> = f.iter().map(|&f| two_layers(f)).collect();
        let fit = fit_loading(&s, &f, 1.0).unwrap();
        let remaining = 0.9 * 0.009 - two_layers(5.0);
        let fitted = fit.capacity_m - fit.indentation_at(5.0);
        assert!((fitted - remaining).abs() < 2e-4, "{fitted} vs {remaining}");
        // The residual under the tip, from the indentation alone and the fitted B.
        let r = residual_m(two_layers(5.0), 5.0, fit.half_force_n, 0.9).unwrap();
        let truth = 0.009 - two_layers(5.0);
        assert!((r - truth).abs() < 2e-4, "{r} vs {truth}");
    }

    #[test]
    fn thicker_cover_is_located_with_the_same_half_force() {
        // B fitted on a 4 + 5 mm column serves a 4 + 9 mm column (further down a slope) to
        // 0.7 mm at 3.5 N and above; it overestimates the residual more at lower forces
        // (1 mm at 2 N), where the thicker, softer layer dominates the curve.
        let f: Vec<f64> = (1..=100).map(|i| i as f64 * 0.05).collect();
        let s: Vec<f64> = f.iter().map(|&f| two_layers(f)).collect();
        let b = fit_loading(&s, &f, 1.0).unwrap().half_force_n;
        let em = 0.9;
        let thick = |f: f64| 0.004 * f / (3.1 + f / em) + 0.009 * f / (1.18 + f / em);
        for (force, tol) in [(2.0, 1.1e-3), (3.5, 7e-4), (5.0, 5e-4)] {
            let r = residual_m(thick(force), force, b, em).unwrap();
            let truth = 0.013 - thick(force);
            assert!((r - truth).abs() < tol, "{force} N: {r} vs {truth}");
        }
    }

    #[test]
    fn a_straight_line_has_no_rigid_body_under_it() {
        let f: Vec<f64> = (1..=50).map(|i| i as f64 * 0.1).collect();
        let s: Vec<f64> = f.iter().map(|&f| 0.002 * f).collect();
        assert!(fit_loading(&s, &f, 0.0).is_none());
        assert!(fit_loading(&s[..5], &f[..5], 0.0).is_none());
        let mut bad = s.clone();
        bad[3] = f64::NAN;
        assert!(fit_loading(&bad, &f, 0.0).is_none());
    }

    #[test]
    fn predicted_indentation_follows_the_law() {
        // A column at 4 mm under 2 N with B = 1 N has A = 6 mm: 5 N at 6·5/6 = 5 mm.
        let d = indentation_at(0.004, 2.0, 1.0, 5.0).unwrap();
        assert!((d - 0.005).abs() < 1e-12);
        assert!(residual_m(0.0, 2.0, 1.0, 0.9).is_none());
        assert!(residual_m(0.004, 0.0, 1.0, 0.9).is_none());
        assert_eq!(median([3.0, f64::NAN, 1.0, 2.0]), Some(2.0));
        assert_eq!(median([4.0, 1.0]), Some(2.5));
        assert_eq!(median([]), None);
    }
}
