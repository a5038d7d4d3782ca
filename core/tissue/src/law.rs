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
//! One law fitted on the hits errs where a column's make-up differs from theirs (a deep column
//! past a tumor's flank is mostly the softer bulk: inverted 0.5 mm too deep at light force). A [`Cover`] (the skin, of
//! known thickness and with a half force a fixed ratio of the bulk's) over the bulk fixes that:
//! [`fit_covered`] fits the bulk under it, [`column_m`] inverts a contact to its column's
//! thickness, and [`fit_layers`] measures the cover on reference curves at two or more known
//! depths.
//!
//! `B` comes from the trial's own curves; `ε_m` (the compressible fraction of the tissue's
//! thickness, 1 when all of it can compress) and the cover are what the curves of one trial
//! cannot give, measured once on reference phantoms of known inclusion depth (`seebelow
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

/// A cover layer over the bulk of the column (skin over fat): two densifying layers in series,
/// `δ(F) = C·F/(r·B + F) + A·F/(B + F)`, with the cover's capacity `C = ε_m·t_c` (m) and its
/// half force `r·B` a fixed ratio `r` of the bulk's `B`. The ratio and the cover's thickness
/// are the tissue's (`seebelow calibrate-tissue` measures them); `B` is fitted on each trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cover {
    /// `C = ε_m·t_c`: what of the cover can compress (m); 0 for one layer.
    pub capacity_m: f64,
    /// `r`: the cover's half force over the bulk's (dimensionless, > 0).
    pub half_force_ratio: f64,
}

impl Cover {
    /// No cover: the one-layer law.
    pub const NONE: Cover = Cover {
        capacity_m: 0.0,
        half_force_ratio: 1.0,
    };

    /// The cover's compression at force `f` (N) when the bulk's half force is `b` (N) (m).
    pub fn compression_m(&self, f: f64, b: f64) -> f64 {
        match self.capacity_m > 0.0 {
            true => self.capacity_m * f / (self.half_force_ratio * b + f),
            false => 0.0,
        }
    }
}

/// Fits `s = s₀ + A·F/(B + F)` to a loading curve by least squares: `travel_m[i]` the tip's
/// travel into the tissue (m, any origin), `force_n[i]` the compressive force (N). Samples
/// below `min_force_n` are left out (the first touch is where contact geometry, not the
/// layer, dominates). `None` when fewer than [`MIN_SAMPLES`] remain, a value is not finite, the
/// forces do not vary, or the curve does not stiffen (`B` would be unbounded: no layer over a
/// rigid body).
pub fn fit_loading(travel_m: &[f64], force_n: &[f64], min_force_n: f64) -> Option<LoadingFit> {
    fit_covered(travel_m, force_n, min_force_n, Cover::NONE)
}

/// [`fit_loading`] under a known [`Cover`]: `s = s₀ + cover.compression_m(F, B) + A·F/(B + F)`,
/// fitting the bulk's capacity `A`, its half force `B` and `s₀`.
pub fn fit_covered(
    travel_m: &[f64],
    force_n: &[f64],
    min_force_n: f64,
    cover: Cover,
) -> Option<LoadingFit> {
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
        let bulk = |&(s, f): &(f64, f64)| (f / (b + f), s - cover.compression_m(f, b));
        let (mut sx, mut ss) = (0.0, 0.0);
        for (x, s) in pts.iter().map(bulk) {
            sx += x;
            ss += s;
        }
        let (mx, ms) = (sx / n, ss / n);
        let (mut sxx, mut sxs) = (0.0, 0.0);
        for (x, s) in pts.iter().map(bulk) {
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
            .map(bulk)
            .map(|(x, s)| (s - s0 - a * x).powi(2))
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

/// The thickness of the column (m, rigid surface to undeformed skin) pressed to indentation
/// `indentation_m` (m, from the undeformed skin) by `force_n` (N), for the bulk's half force
/// `half_force_n` (N), compressible fraction `compressible_fraction` and `cover`: the cover's
/// thickness plus the bulk's, `(C + (δ − δ_c)·(B + F)/F)/ε_m` with `δ_c` the cover's
/// compression; a column compressed less than the cover alone would be is all cover,
/// `δ·(r·B + F)/(ε_m·F)`. `None` unless the inputs are positive and finite.
pub fn column_m(
    indentation_m: f64,
    force_n: f64,
    half_force_n: f64,
    compressible_fraction: f64,
    cover: Cover,
) -> Option<f64> {
    let (d, f, b, em) = (indentation_m, force_n, half_force_n, compressible_fraction);
    let ok = [d, f, b, em].iter().all(|x| x.is_finite() && *x > 0.0);
    if !ok {
        return None;
    }
    let dc = cover.compression_m(f, b);
    Some(match d >= dc {
        true => (cover.capacity_m + (d - dc) * (b + f) / f) / em,
        false => d * (cover.half_force_ratio * b + f) / (em * f),
    })
}

/// Loading curves of probes over rigid surfaces at known depths, fitted by a [`Cover`] over a
/// bulk: what `seebelow calibrate-tissue` measures on reference phantoms.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LayerFit {
    /// The cover's thickness `t_c` (m).
    pub cover_thickness_m: f64,
    /// The cover's half force (N).
    pub cover_half_force_n: f64,
    /// The bulk's half force (N).
    pub bulk_half_force_n: f64,
    /// `ε_m` as the curves' shapes give it (dimensionless).
    pub compressible_fraction: f64,
    /// Root-mean-square residual over every sample (m).
    pub rms_m: f64,
    /// Samples fitted.
    pub samples: usize,
}

impl LayerFit {
    /// The cover as the contact law takes it, with compressible fraction `em`.
    pub fn cover(&self, em: f64) -> Cover {
        Cover {
            capacity_m: em * self.cover_thickness_m,
            half_force_ratio: self.cover_half_force_n / self.bulk_half_force_n,
        }
    }
}

/// Fits a cover over a bulk to reference loading curves, `(depth_m, [(travel_m, force_n)])`:
/// each probe over a rigid surface `depth_m` (m) below the skin, travel in any origin (its
/// own `s₀` is fitted), samples under `min_force_n` left out. Model: `s = s₀ᵢ +
/// ε_m·t_c·F/(B_c + F) + ε_m·(Dᵢ − t_c)·F/(B_b + F)`: linear in (`ε_m·t_c`, `ε_m`) and the
/// offsets for fixed half forces, which are searched on a log grid and refined. The depths
/// must differ (by 1 mm or more): at one depth the two layers' shares are not identified.
/// `None` without two depths, with fewer than [`MIN_SAMPLES`] per curve, or when the fit is
/// not physical (`t_c` outside (0, shallowest depth), `ε_m` outside (0, 1]).
pub fn fit_layers(curves: &[(f64, &[(f64, f64)])], min_force_n: f64) -> Option<LayerFit> {
    let curves: Vec<(f64, Vec<(f64, f64)>)> = curves
        .iter()
        .map(|(d, c)| {
            let pts = c
                .iter()
                .copied()
                .filter(|&(s, f)| f >= min_force_n && s.is_finite() && f.is_finite())
                .collect::<Vec<_>>();
            (*d, pts)
        })
        .filter(|(d, c)| c.len() >= MIN_SAMPLES && d.is_finite() && *d > 0.0)
        .collect();
    let shallowest = curves.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
    let deepest = curves.iter().map(|c| c.0).fold(0.0, f64::max);
    if curves.is_empty() || deepest - shallowest < 1e-3 {
        return None;
    }
    let f_max = median(
        curves
            .iter()
            .map(|c| c.1.iter().map(|p| p.1).fold(0.0, f64::max)),
    )?;
    // For fixed (B_c, B_b): centred least squares in (u = ε·t_c, w = ε).
    let solve = |bc: f64, bb: f64| -> Option<(f64, f64, f64)> {
        let (mut s11, mut s12, mut s22, mut s1y, mut s2y, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (d, c) in &curves {
            let row = |&(s, f): &(f64, f64)| {
                let (xc, xb) = (f / (bc + f), f / (bb + f));
                (xc - xb, d * xb, s)
            };
            let n = c.len() as f64;
            let (m1, m2, my) = c.iter().map(row).fold((0.0, 0.0, 0.0), |a, r| {
                (a.0 + r.0 / n, a.1 + r.1 / n, a.2 + r.2 / n)
            });
            for (x1, x2, y) in c.iter().map(row) {
                let (x1, x2, y) = (x1 - m1, x2 - m2, y - my);
                s11 += x1 * x1;
                s12 += x1 * x2;
                s22 += x2 * x2;
                s1y += x1 * y;
                s2y += x2 * y;
                syy += y * y;
            }
        }
        let det = s11 * s22 - s12 * s12;
        if det.is_nan() || det <= 1e-12 * s11 * s22 {
            return None;
        }
        let u = (s1y * s22 - s2y * s12) / det;
        let w = (s2y * s11 - s1y * s12) / det;
        let sse = syy - u * s1y - w * s2y;
        Some((u, w, sse.max(0.0)))
    };
    let sse = |lc: f64, lb: f64| solve(lc.exp(), lb.exp()).map_or(f64::INFINITY, |r| r.2);
    let (lo, hi) = ((1e-2 * f_max).ln(), (1e2 * f_max).ln());
    const STEPS: usize = 48;
    let mut step = (hi - lo) / STEPS as f64;
    let mut best = (f64::INFINITY, lo, lo);
    for i in 0..=STEPS {
        for j in 0..=STEPS {
            let (lc, lb) = (lo + step * i as f64, lo + step * j as f64);
            let e = sse(lc, lb);
            if e < best.0 {
                best = (e, lc, lb);
            }
        }
    }
    for _ in 0..12 {
        let (_, c0, b0) = best;
        for i in -4..=4 {
            for j in -4..=4 {
                let (lc, lb) = (c0 + step * i as f64 / 4.0, b0 + step * j as f64 / 4.0);
                let e = sse(lc, lb);
                if e < best.0 {
                    best = (e, lc, lb);
                }
            }
        }
        step /= 2.0;
    }
    let (bc, bb) = (best.1.exp(), best.2.exp());
    let (u, w, sse) = solve(bc, bb)?;
    let t_c = u / w;
    let samples: usize = curves.iter().map(|c| c.1.len()).sum();
    let physical = w > 0.0 && w <= 1.0 && t_c > 0.0 && t_c < shallowest;
    physical.then(|| LayerFit {
        cover_thickness_m: t_c,
        cover_half_force_n: bc,
        bulk_half_force_n: bb,
        compressible_fraction: w,
        rms_m: (sse / samples as f64).sqrt(),
        samples,
    })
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

pub use seebelow_sdk::stats::{median, quantile};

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

    /// The simulator's layer stiffnesses `k = E·π·r²` (N): skin 40 kPa, fat 15 kPa, r 5 mm.
    const K_SKIN: f64 = 40e3 * std::f64::consts::PI * 0.005 * 0.005;
    const K_FAT: f64 = 15e3 * std::f64::consts::PI * 0.005 * 0.005;

    /// The simulator's skin-over-fat column (`εᵢ = F/(kᵢ + F/ε_m)`, docs/simulator.md) at
    /// depth `d` below the skin: skin 4 mm, the rest fat, ε_m 0.9.
    fn skin_over_fat(d: f64, f: f64) -> f64 {
        let em = 0.9;
        0.004 * f / (K_SKIN + f / em) + (d - 0.004) * f / (K_FAT + f / em)
    }

    #[test]
    fn a_cover_over_a_bulk_is_recovered_from_two_depths() {
        // Closed form: B = ε_m·k for each layer, t_c = 4 mm; each curve with its own origin.
        let f: Vec<f64> = (0..=160).map(|i| 1.0 + i as f64 * 0.025).collect();
        let curve = |d: f64, s0: f64| -> Vec<(f64, f64)> {
            f.iter().map(|&f| (s0 + skin_over_fat(d, f), f)).collect()
        };
        let (a, b, c) = (
            curve(0.012, -0.0024),
            curve(0.016, -0.0021),
            curve(0.014, 0.001),
        );
        let curves = [
            (0.012, a.as_slice()),
            (0.016, b.as_slice()),
            (0.014, c.as_slice()),
        ];
        let fit = fit_layers(&curves, 1.0).unwrap();
        assert!((fit.cover_thickness_m - 0.004).abs() < 2e-5, "{fit:?}");
        assert!(
            (fit.cover_half_force_n - 0.9 * K_SKIN).abs() < 0.01,
            "{fit:?}"
        );
        assert!(
            (fit.bulk_half_force_n - 0.9 * K_FAT).abs() < 0.005,
            "{fit:?}"
        );
        assert!((fit.compressible_fraction - 0.9).abs() < 1e-3, "{fit:?}");
        assert!(fit.rms_m < 1e-7, "{fit:?}");
        // One depth does not separate the layers; samples under the floor are not fitted.
        assert!(fit_layers(&curves[..1], 1.0).is_none());
        assert!(fit_layers(&curves[..2], 10.0).is_none());
    }

    #[test]
    fn a_covered_column_is_inverted_to_its_thickness() {
        let cover = Cover {
            capacity_m: 0.9 * 0.004,
            half_force_ratio: K_SKIN / K_FAT,
        };
        let bulk_b = 0.9 * K_FAT;
        for (d, f) in [(0.009, 5.0), (0.013, 2.0), (0.024, 1.5), (0.006, 8.0)] {
            let t = column_m(skin_over_fat(d, f), f, bulk_b, 0.9, cover).unwrap();
            assert!((t - d).abs() < 1e-12, "{d} m at {f} N: {t}");
        }
        // A column thinner than the cover is all cover: 3 mm of skin over the rigid body.
        let skin = |f: f64| 0.003 * f / (K_SKIN + f / 0.9);
        let t = column_m(skin(4.0), 4.0, bulk_b, 0.9, cover).unwrap();
        assert!((t - 0.003).abs() < 1e-12, "{t}");
        // With no cover it is the one-layer law: A/ε_m.
        let one = column_m(0.004, 2.0, 1.0, 0.9, Cover::NONE).unwrap();
        assert!((one - capacity_m(0.004, 2.0, 1.0).unwrap() / 0.9).abs() < 1e-15);
        assert!(column_m(0.0, 2.0, 1.0, 0.9, cover).is_none());
        assert!(column_m(0.004, f64::NAN, 1.0, 0.9, cover).is_none());
        // The trial's bulk half force, fitted under the known cover, is the bulk's.
        let f: Vec<f64> = (0..=120).map(|i| 1.0 + i as f64 * 0.033).collect();
        let s: Vec<f64> = f.iter().map(|&f| 0.003 + skin_over_fat(0.011, f)).collect();
        let fit = fit_covered(&s, &f, 1.0, cover).unwrap();
        assert!((fit.half_force_n - bulk_b).abs() < 1e-5, "{fit:?}");
        assert!((fit.capacity_m - 0.9 * 0.007).abs() < 1e-8, "{fit:?}");
        assert!((fit.offset_m - 0.003).abs() < 1e-8, "{fit:?}");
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
    }
}
