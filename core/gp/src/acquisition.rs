//! The normal distribution and the acquisition functions shared by the sampler plugins.
//!
//! All functions take the posterior mean `mu` and standard deviation `sigma` in the same
//! units (normalised or N/m, as each function says) and return a score to maximise.

const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// `(t, q)` with `erfc(x) = t·e^q` for `x ≥ 0` (Numerical Recipes' Chebyshev fit, relative
/// error < 1.2e-7 on `erfc`).
#[inline]
fn erfc_parts(x: f64) -> (f64, f64) {
    let t = 1.0 / (1.0 + 0.5 * x);
    let q = -x * x - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    (t, q)
}

/// `ln erfc(x)` for `x ≥ 0`, without underflow for large `x`.
fn ln_erfc_pos(x: f64) -> f64 {
    let (t, q) = erfc_parts(x);
    t.ln() + q
}

/// The complementary error function (relative error < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let (t, q) = erfc_parts(x.abs());
    let e = t * q.exp();
    if x >= 0.0 { e } else { 2.0 - e }
}

/// Standard normal density φ(z).
pub fn norm_pdf(z: f64) -> f64 {
    FRAC_1_SQRT_2PI * (-0.5 * z * z).exp()
}

/// Standard normal distribution function Φ(z).
pub fn norm_cdf(z: f64) -> f64 {
    0.5 * erfc(-z * std::f64::consts::FRAC_1_SQRT_2)
}

/// `ln Φ(z)`, accurate far into the lower tail (no underflow to `−inf` for finite `z`).
pub fn ln_norm_cdf(z: f64) -> f64 {
    let x = -z * std::f64::consts::FRAC_1_SQRT_2;
    if x >= 0.0 {
        ln_erfc_pos(x) - std::f64::consts::LN_2
    } else {
        (-0.5 * ln_erfc_pos(-x).exp()).ln_1p()
    }
}

/// Expected improvement over `best` for maximisation, with exploration margin `xi`:
/// `EI = (μ − best − ξ) Φ(z) + σ φ(z)`, `z = (μ − best − ξ)/σ`; `max(0, μ − best − ξ)` at σ = 0.
pub fn expected_improvement(mu: f64, sigma: f64, best: f64, xi: f64) -> f64 {
    let imp = mu - best - xi;
    if sigma.is_nan() || sigma <= 1e-12 {
        return imp.max(0.0);
    }
    let z = imp / sigma;
    (imp * norm_cdf(z) + sigma * norm_pdf(z)).max(0.0)
}

/// Upper confidence bound `μ + √β σ`.
pub fn upper_confidence_bound(mu: f64, sigma: f64, beta: f64) -> f64 {
    mu + beta.sqrt() * sigma
}

/// Probability that the latent value exceeds `threshold`: `Φ((μ − threshold)/σ)`
/// (a step at σ = 0).
pub fn prob_above(mu: f64, sigma: f64, threshold: f64) -> f64 {
    if sigma.is_nan() || sigma <= 1e-12 {
        return if mu > threshold { 1.0 } else { 0.0 };
    }
    norm_cdf((mu - threshold) / sigma)
}

/// `ln P(f > threshold)`, finite far into the tail; `−inf` only for a certain "below" at σ = 0.
pub fn ln_prob_above(mu: f64, sigma: f64, threshold: f64) -> f64 {
    if sigma.is_nan() || sigma <= 1e-12 {
        return if mu > threshold {
            0.0
        } else {
            f64::NEG_INFINITY
        };
    }
    ln_norm_cdf((mu - threshold) / sigma)
}

/// Level-set classes of Gotovos et al. (2013).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LevelClass {
    /// Not yet classified.
    Unclassified,
    /// Above the threshold with confidence.
    Above,
    /// Below the threshold with confidence.
    Below,
}

/// LSE classification of a confidence interval `[lo, hi]` against threshold `h` with accuracy
/// `eps`: above when `lo + ε > h`, below when `hi − ε ≤ h`, else unclassified.
pub fn lse_classify(lo: f64, hi: f64, h: f64, eps: f64) -> LevelClass {
    if lo + eps > h {
        LevelClass::Above
    } else if hi - eps <= h {
        LevelClass::Below
    } else {
        LevelClass::Unclassified
    }
}

/// LSE ambiguity `min(hi − h, h − lo)`: large for an interval straddling `h` widely.
pub fn lse_ambiguity(lo: f64, hi: f64, h: f64) -> f64 {
    (hi - h).min(h - lo)
}

/// Index of the largest `score[i]` among `i` where `mask(i)`; ties go to the larger
/// `tiebreak[i]`, then the lower index. `None` when no index passes the mask or every
/// score is NaN.
pub fn argmax_masked(
    score: &[f64],
    tiebreak: &[f64],
    mask: impl Fn(usize) -> bool,
) -> Option<usize> {
    let mut best: Option<(usize, f64, f64)> = None;
    for (i, (&s, &t)) in score.iter().zip(tiebreak).enumerate() {
        if !mask(i) || s.is_nan() {
            continue;
        }
        let better = match best {
            None => true,
            Some((_, bs, bt)) => s > bs || (s == bs && t > bt),
        };
        if better {
            best = Some((i, s, t));
        }
    }
    best.map(|b| b.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_cdf_matches_tabulated_values() {
        // Φ at standard table points (Abramowitz & Stegun, table 26.1).
        for (z, want) in [
            (0.0, 0.5),
            (1.0, 0.841_344_746_068_543),
            (-1.0, 0.158_655_253_931_457),
            (1.96, 0.975_002_104_851_780),
            (-3.0, 0.001_349_898_031_630_1),
        ] {
            assert!((norm_cdf(z) - want).abs() < 2e-7 * want.max(1e-3), "{z}");
        }
        // Far tail: Φ(−10) = 7.619853024160527e-24.
        let ln = ln_norm_cdf(-10.0);
        assert!(
            (ln - 7.619_853_024_160_527e-24f64.ln()).abs() < 1e-5,
            "{ln}"
        );
        assert!(ln_norm_cdf(-40.0).is_finite());
        assert!((ln_norm_cdf(3.0) - 0.998_650_101_968_369_9f64.ln()).abs() < 1e-7);
    }

    #[test]
    fn expected_improvement_closed_form() {
        // At μ = best, ξ = 0: EI = σ φ(0) = σ / √(2π).
        assert!((expected_improvement(1.0, 2.0, 1.0, 0.0) - 2.0 * FRAC_1_SQRT_2PI).abs() < 1e-12);
        // Deterministic case.
        assert_eq!(expected_improvement(3.0, 0.0, 1.0, 0.5), 1.5);
        assert_eq!(expected_improvement(0.0, 0.0, 1.0, 0.5), 0.0);
        // EI ≥ max(0, μ − best − ξ) and grows with σ.
        let a = expected_improvement(0.5, 0.1, 1.0, 0.01);
        let b = expected_improvement(0.5, 1.0, 1.0, 0.01);
        assert!(a >= 0.0 && b > a);
        // Numerical integral check: EI = ∫ max(0, f − best − ξ) N(f; μ, σ²) df.
        let (mu, s, best, xi) = (0.3, 0.7, 0.5, 0.01);
        let mut num = 0.0;
        let steps = 200_000;
        let (lo, hi) = (mu - 12.0 * s, mu + 12.0 * s);
        let h = (hi - lo) / steps as f64;
        for i in 0..steps {
            let f = lo + (i as f64 + 0.5) * h;
            num += (f - best - xi).max(0.0) * norm_pdf((f - mu) / s) / s * h;
        }
        assert!((expected_improvement(mu, s, best, xi) - num).abs() < 1e-6);
    }

    #[test]
    fn lse_rules() {
        assert_eq!(lse_classify(5.0, 9.0, 4.0, 0.0), LevelClass::Above);
        assert_eq!(lse_classify(1.0, 3.0, 4.0, 0.0), LevelClass::Below);
        assert_eq!(lse_classify(3.0, 5.0, 4.0, 0.0), LevelClass::Unclassified);
        // ε widens both classes.
        assert_eq!(lse_classify(3.5, 7.0, 4.0, 1.0), LevelClass::Above);
        assert_eq!(lse_ambiguity(3.0, 5.0, 4.0), 1.0);
        assert_eq!(lse_ambiguity(3.9, 9.0, 4.0), 0.10000000000000009);
    }

    #[test]
    fn argmax_breaks_ties() {
        let s = [1.0, 3.0, 3.0, f64::NAN, 0.0];
        let t = [0.0, 1.0, 2.0, 9.0, 0.0];
        assert_eq!(argmax_masked(&s, &t, |_| true), Some(2));
        assert_eq!(argmax_masked(&s, &t, |i| i != 2), Some(1));
        assert_eq!(argmax_masked(&s, &t, |i| i == 3), None);
    }
}
