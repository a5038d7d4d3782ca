//! The tissue column under the tip: layers in series, each a densifying spring.
//!
//! A layer of thickness `t`, modulus `E`, loaded over the column area `A` carries the force
//! `F = k·ε/(1 − ε/ε_m)` at strain `ε = x/t` (compression `x`), with `k = E·A` (N). The
//! strain is `ε(F) = F/(k + F/ε_m)`, so the column's compression at force `F` is
//! `δ(F) = Σ tᵢ·εᵢ(F)`, which is inverted here by safeguarded Newton. Beyond `force_cap`
//! the column continues linearly with the stiffness it has there, so forces stay finite.

/// The three compressible layers' parameters, with the thicknesses of one column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Column {
    /// Layer thicknesses: skin, fat, muscle (m).
    pub t: [f64; 3],
    /// Layer load constants `E·A` (N).
    pub k: [f64; 3],
    /// Densification strain ε_m.
    pub strain_limit: f64,
    /// Force beyond which the law is continued linearly (N).
    pub force_cap: f64,
}

/// The column's response at one compression.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColumnResponse {
    /// Axial force (N).
    pub force: f64,
    /// Tangent stiffness dF/dδ (N/m).
    pub stiffness: f64,
    /// ∂U/∂tᵢ at fixed compression (N): how the stored energy changes with each layer's
    /// thickness; ≤ 0, a thicker layer stores less.
    pub du_dt: [f64; 3],
}

impl Column {
    /// Strain of a layer with load constant `k` at force `f`.
    #[inline]
    fn strain(&self, k: f64, f: f64) -> f64 {
        f / (k + f / self.strain_limit)
    }

    /// Compression δ(F) (m) and its derivative dδ/dF (m/N).
    #[inline]
    pub fn compression(&self, f: f64) -> (f64, f64) {
        let mut d = 0.0;
        let mut dd = 0.0;
        for i in 0..3 {
            let den = self.k[i] + f / self.strain_limit;
            d += self.t[i] * f / den;
            dd += self.t[i] * self.k[i] / (den * den);
        }
        (d, dd)
    }

    /// The force, stiffness and thickness sensitivities at compression `delta` (m).
    ///
    /// `hint` is a force guess (N), e.g. the previous step's; any value works.
    pub fn respond(&self, delta: f64, hint: f64) -> ColumnResponse {
        if delta <= 0.0 || self.t.iter().sum::<f64>() <= 0.0 {
            let (_, dd) = self.compression(0.0);
            return ColumnResponse {
                force: 0.0,
                stiffness: if dd > 0.0 { 1.0 / dd } else { 0.0 },
                du_dt: [0.0; 3],
            };
        }
        let (d_cap, dd_cap) = self.compression(self.force_cap);
        let (force, stiffness) = if delta >= d_cap {
            let k_cap = 1.0 / dd_cap;
            (self.force_cap + k_cap * (delta - d_cap), k_cap)
        } else {
            self.solve(delta, hint)
        };
        let f_law = force.min(self.force_cap);
        let em = self.strain_limit;
        let mut du_dt = [0.0; 3];
        for (i, out) in du_dt.iter_mut().enumerate() {
            let u = self.strain(self.k[i], f_law);
            let s = 1.0 - u / em;
            // ψ(u) = φ(u) − u·φ'(u) with φ the layer's energy per (k·t).
            let psi = -em * u - em * em * s.ln() - u * u / s;
            *out = self.k[i] * psi;
        }
        ColumnResponse {
            force,
            stiffness,
            du_dt,
        }
    }

    /// Solves δ(F) = delta for F in [0, force_cap] (the caller checked delta < δ(cap)).
    fn solve(&self, delta: f64, hint: f64) -> (f64, f64) {
        let mut lo = 0.0;
        let mut hi = self.force_cap;
        let mut f = if hint.is_finite() && hint > 0.0 && hint < hi {
            hint
        } else {
            let (_, dd0) = self.compression(0.0);
            (delta / dd0).min(0.5 * hi)
        };
        let mut dd = 1.0;
        for _ in 0..60 {
            let (d, d1) = self.compression(f);
            dd = d1;
            let g = d - delta;
            if g < 0.0 {
                lo = f;
            } else {
                hi = f;
            }
            let mut next = f - g / d1;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - f).abs() <= 1e-12 * (1.0 + f) || hi - lo <= 1e-12 {
                f = next;
                break;
            }
            f = next;
        }
        (f, 1.0 / dd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column() -> Column {
        Column {
            t: [0.004, 0.015, 0.010],
            k: [3.2, 1.2, 6.4],
            strain_limit: 0.9,
            force_cap: 500.0,
        }
    }

    #[test]
    fn inverse_matches_forward() {
        let c = column();
        for f in [0.01, 0.5, 5.0, 30.0, 200.0, 499.0] {
            let (d, _) = c.compression(f);
            for hint in [0.0, f * 0.5, f * 2.0, 1e9] {
                let r = c.respond(d, hint);
                assert!((r.force - f).abs() < 1e-6 * f.max(1.0), "{f} {hint} {r:?}");
            }
        }
    }

    #[test]
    fn single_linear_layer_closed_form() {
        // A layer at small strain is a spring k/t.
        let c = Column {
            t: [0.01, 0.0, 0.0],
            k: [2.0, 1.0, 1.0],
            strain_limit: 0.9,
            force_cap: 500.0,
        };
        let r = c.respond(1e-6, 0.0);
        assert!((r.stiffness - 200.0).abs() < 0.1, "{r:?}");
        assert!((r.force - 2e-4).abs() < 1e-7, "{r:?}");
    }

    #[test]
    fn du_dt_matches_finite_difference_of_energy() {
        // U(δ, t) = ∫ F dδ; check ∂U/∂t_fat at fixed δ numerically.
        let energy = |c: &Column, delta: f64| {
            let n = 4000;
            let h = delta / n as f64;
            (0..n)
                .map(|i| c.respond((i as f64 + 0.5) * h, 0.0).force * h)
                .sum::<f64>()
        };
        let c = column();
        let delta = 0.012;
        let r = c.respond(delta, 0.0);
        let dt = 1e-5;
        let mut cp = c;
        cp.t[1] += dt;
        let mut cm = c;
        cm.t[1] -= dt;
        let fd = (energy(&cp, delta) - energy(&cm, delta)) / (2.0 * dt);
        assert!(r.du_dt[1] < 0.0);
        assert!(
            (fd - r.du_dt[1]).abs() < 1e-3 * fd.abs(),
            "{fd} vs {}",
            r.du_dt[1]
        );
    }

    #[test]
    fn capped_region_is_continuous_and_linear() {
        let c = column();
        let (d_cap, _) = c.compression(c.force_cap);
        let below = c.respond(d_cap - 1e-9, 0.0);
        let above = c.respond(d_cap + 1e-9, 0.0);
        assert!((below.force - above.force).abs() < 1e-3 * c.force_cap);
        let far = c.respond(d_cap + 1e-3, 0.0);
        assert!((far.force - (c.force_cap + above.stiffness * 1e-3)).abs() < 1e-6 * far.force);
    }
}
