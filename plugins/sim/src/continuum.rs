//! The continuum and fem-table tissue laws: the elastic normal force of a spherical tip on a
//! bonded layer of (effective) thickness `h` over a rigid body, its stored energy, the
//! quasi-linear viscoelastic relaxation and the effective thickness of a stress bulb.
//!
//! Continuum (every term's source is in `docs/simulator.md`):
//!
//! * Hertz with the bonded finite-thickness correction of Dimitriadis et al. (2002, ν = 0.5):
//!   `F = (16/9)·E·√R·δ^{3/2}·C(χ)`, `C = 1 + 1.133χ + 1.283χ² + 0.769χ³ + 0.0975χ⁴`,
//!   `χ = √(Rδ)/h`; past `δ = R` (the contact radius reaches the tip's radius) continued with
//!   its tangent there, a flat punch (`dF/dδ = (8/3)·E·R` times the correction's tangent);
//! * the layered modulus `1/E = ∫₀^h w/E(z) dz / ∫₀^h w dz` with the on-axis stress of a
//!   circular contact `w(z) = 1 − z³/(a² + z²)^{3/2}`, `a = min(√(Rδ), R)`;
//! * Demiray/Fung strain stiffening `S = exp(β·(λ² + 2/λ − 3))`, `λ = 1 − δ/h`;
//! * beyond `force_cap` a linear continuation with the tangent there.
//!
//! Fem-table: the same, with the elastic force interpolated from a table `F(δ; h)`.

use seebelow_sdk::{PluginError, PluginResult};

/// Largest number of Prony terms.
pub const MAX_PRONY: usize = 4;

/// Smallest stretch the stiffening is evaluated at (the layer never compresses further).
pub const LAMBDA_MIN: f64 = 0.05;

/// Gauss–Legendre nodes and weights on [−1, 1], 8 points.
const GL8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_65, 0.362_683_783_378_362),
    (0.183_434_642_495_65, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// ∫ₐᵇ f by 8-point Gauss–Legendre.
#[inline]
fn gauss(a: f64, b: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
    let m = 0.5 * (a + b);
    let r = 0.5 * (b - a);
    GL8.iter().map(|&(x, w)| w * f(m + r * x)).sum::<f64>() * r
}

/// The bonded-sample correction of Dimitriadis et al. (2002) for ν = 0.5 and its derivative.
#[inline]
pub fn bonded_correction(chi: f64) -> (f64, f64) {
    let c = 1.0 + chi * (1.133 + chi * (1.283 + chi * (0.769 + chi * 0.0975)));
    let d = 1.133 + chi * (2.0 * 1.283 + chi * (3.0 * 0.769 + chi * 4.0 * 0.0975));
    (c, d)
}

/// `W(z) = ∫₀^z w`, `w(t) = 1 − t³/(a² + t²)^{3/2}`: the on-axis stress of a circular contact of
/// radius `a` integrated to depth `z`, `z − √(a² + z²) − a²/√(a² + z²) + 2a`, written without
/// the cancellation of `z − √(a² + z²)` when `a ≪ z`.
#[inline]
pub fn stress_weight_integral(z: f64, a: f64) -> f64 {
    if z <= 0.0 {
        return 0.0;
    }
    let r = (a * a + z * z).sqrt();
    2.0 * a - a * a / (z + r) - a * a / r
}

/// Half-width of the rounded corner of the layer cuts (m), as the column's.
const SOFT_CORNER: f64 = 0.25e-3;

/// The C¹ ramp max(x, 0) with its corner rounded over ±[`SOFT_CORNER`].
#[inline]
fn soft_ramp(x: f64) -> f64 {
    let e = SOFT_CORNER;
    if x <= -e {
        0.0
    } else if x >= e {
        x
    } else {
        (x + e) * (x + e) / (4.0 * e)
    }
}

/// The continuum model's elastic law.
#[derive(Clone, Debug, PartialEq)]
pub struct HertzLaw {
    /// Tip radius R (m).
    pub tip_radius: f64,
    /// Skin and fat thicknesses (m); the muscle is the rest of `h`.
    pub layers: [f64; 2],
    /// Young's moduli of skin, fat, muscle (Pa).
    pub moduli: [f64; 3],
    /// Stiffening exponent β.
    pub stiffening: f64,
    /// Force beyond which the law continues linearly (N).
    pub force_cap: f64,
}

impl HertzLaw {
    /// The effective modulus under a contact of radius `a` over a stack `h` thick (Pa).
    pub fn effective_modulus(&self, a: f64, h: f64) -> f64 {
        let [ts, tf] = self.layers;
        let total = stress_weight_integral(h, a);
        if a.is_nan() || a <= 0.0 || total.is_nan() || total <= 0.0 {
            return self.moduli[0];
        }
        // The layer interfaces cut at h, min(b, h), with the corner rounded over ±0.25 mm (C¹,
        // as the column's layer clamps): a sharp cut would make ∂E/∂h, and with it the lateral
        // force, jump where h crosses an interface (the new sliver's modulus changes there).
        let cut = |b: f64| h - soft_ramp(h - b);
        let z = [0.0, cut(ts), cut(ts + tf), h];
        let mut inv = 0.0;
        for i in 0..3 {
            let wi = stress_weight_integral(z[i + 1], a) - stress_weight_integral(z[i], a);
            inv += wi / self.moduli[i];
        }
        total / inv
    }

    /// The linear-elastic layered Hertz force at indentation `d ≤ R` over thickness `h` (N).
    #[inline]
    fn hertz(&self, d: f64, h: f64) -> f64 {
        let r = self.tip_radius;
        let a = (r * d).sqrt();
        let e = self.effective_modulus(a, h);
        let (c, _) = bonded_correction(a / h);
        16.0 / 9.0 * e * r.sqrt() * d * d.sqrt() * c
    }

    /// The flat punch's start: the Hertz force at `δ = R` over `h` and its tangent there (the
    /// law is C¹ at R by construction; one-sided second-order difference).
    #[inline]
    fn punch(&self, h: f64) -> (f64, f64) {
        let r = self.tip_radius;
        let f_r = self.hertz(r, h);
        let e = 1e-4 * r;
        let slope =
            (3.0 * f_r - 4.0 * self.hertz(r - e, h) + self.hertz(r - 2.0 * e, h)) / (2.0 * e);
        (f_r, slope)
    }

    /// The linear-elastic part: Hertz to `δ = R`, then the flat punch `punch` (from
    /// [`HertzLaw::punch`] at the same `h`).
    #[inline]
    fn linear(&self, d: f64, h: f64, punch: (f64, f64)) -> f64 {
        let r = self.tip_radius;
        if d <= r {
            return self.hertz(d.max(0.0), h);
        }
        punch.0 + punch.1 * (d - r)
    }

    /// Strain stiffening factor at indentation `d` over thickness `h`.
    #[inline]
    fn stiffen(&self, d: f64, h: f64) -> f64 {
        if self.stiffening == 0.0 {
            return 1.0;
        }
        let l = (1.0 - d / h).max(LAMBDA_MIN);
        (self.stiffening * (l * l + 2.0 / l - 3.0)).exp()
    }

    /// The uncapped elastic force (N).
    #[inline]
    pub fn raw(&self, d: f64, h: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        let punch = if d > self.tip_radius {
            self.punch(h)
        } else {
            (0.0, 0.0)
        };
        self.raw_with(d, h, punch)
    }

    #[inline]
    fn raw_with(&self, d: f64, h: f64, punch: (f64, f64)) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        self.linear(d, h, punch) * self.stiffen(d, h)
    }

    /// ∫₀^d raw (N·m), split at R, the Hertz part in `δ = d·s²` (smooth in s).
    fn raw_energy(&self, d: f64, h: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        let r = self.tip_radius;
        let d1 = d.min(r);
        let none = (0.0, 0.0);
        let mut u = gauss(0.0, 1.0, |s| {
            self.raw_with(d1 * s * s, h, none) * 2.0 * d1 * s
        });
        if d > r {
            let punch = self.punch(h);
            u += gauss(r, d, |x| self.raw_with(x, h, punch));
        }
        u
    }

    /// The indentation where the raw force reaches the cap, if it does by `d`.
    fn cap_point(&self, d: f64, h: f64) -> Option<f64> {
        if self.raw(d, h) <= self.force_cap {
            return None;
        }
        let (mut lo, mut hi) = (0.0, d);
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if self.raw(m, h) > self.force_cap {
                hi = m;
            } else {
                lo = m;
            }
        }
        Some(0.5 * (lo + hi))
    }

    fn raw_slope(&self, d: f64, h: f64) -> f64 {
        let e = 1e-7 + 1e-6 * d;
        let lo = (d - e).max(0.0);
        let r = self.tip_radius;
        if lo > r {
            let punch = self.punch(h);
            return (self.raw_with(d + e, h, punch) - self.raw_with(lo, h, punch)) / (d + e - lo);
        }
        (self.raw(d + e, h) - self.raw(lo, h)) / (d + e - lo)
    }
}

/// The elastic normal law of a model: force, tangent stiffness and stored energy.
#[derive(Clone, Debug, PartialEq)]
pub enum Law {
    /// The continuum formula.
    Hertz(HertzLaw),
    /// A finite-element table.
    Table(ForceTable),
}

impl Law {
    /// Elastic force (N) and tangent stiffness dF/dδ (N/m) at indentation `d` over `h`.
    pub fn force(&self, d: f64, h: f64) -> (f64, f64) {
        if d <= 0.0 {
            return (0.0, 0.0);
        }
        match self {
            Law::Hertz(l) => match l.cap_point(d, h) {
                None => (l.raw(d, h), l.raw_slope(d, h)),
                // (cap_point evaluates raw once; the slope two more times.)
                Some(dc) => {
                    let k = l.raw_slope(dc, h);
                    (l.force_cap + k * (d - dc), k)
                }
            },
            Law::Table(t) => t.force(d, h),
        }
    }

    /// The stored energy `U(δ, h) = ∫₀^δ F dδ'` (N·m).
    pub fn energy(&self, d: f64, h: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        match self {
            Law::Hertz(l) => match l.cap_point(d, h) {
                None => l.raw_energy(d, h),
                Some(dc) => {
                    let k = l.raw_slope(dc, h);
                    let x = d - dc;
                    l.raw_energy(dc, h) + l.force_cap * x + 0.5 * k * x * x
                }
            },
            Law::Table(t) => t.energy(d, h),
        }
    }

    /// ∂U/∂h at fixed δ (N), by central differences (≤ 0: a thicker layer stores less).
    pub fn energy_dh(&self, d: f64, h: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        let e = 1e-6 + 1e-5 * h;
        (self.energy(d, h + e) - self.energy(d, (h - e).max(1e-6))) / (h + e - (h - e).max(1e-6))
    }
}

/// Fung's quasi-linear viscoelasticity as Prony terms: `G(t) = g∞ + Σ gᵢ e^{−t/τᵢ}`, `G(0) = 1`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Relaxation {
    /// Fractions gᵢ.
    pub g: Vec<f64>,
    /// Time constants τᵢ (s).
    pub tau: Vec<f64>,
}

impl Relaxation {
    /// Validates the keys `relax_fractions` and `relax_times_s`.
    pub fn new(g: &[f64], tau: &[f64]) -> PluginResult<Self> {
        if g.len() != tau.len() {
            return Err(PluginError::config(
                "tissue.relax_times_s",
                format!(
                    "needs one time constant per relax fraction: {} fractions, {} times",
                    g.len(),
                    tau.len()
                ),
            ));
        }
        if g.len() > MAX_PRONY {
            return Err(PluginError::config(
                "tissue.relax_fractions",
                format!("at most {MAX_PRONY} Prony terms, got {}", g.len()),
            ));
        }
        if !g.iter().all(|v| v.is_finite() && *v >= 0.0) || g.iter().sum::<f64>() >= 1.0 {
            return Err(PluginError::config(
                "tissue.relax_fractions",
                format!("each fraction must be ≥ 0 and their sum < 1, got {g:?}"),
            ));
        }
        if !tau.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(PluginError::config(
                "tissue.relax_times_s",
                format!("every time constant must be finite and > 0 s, got {tau:?}"),
            ));
        }
        Ok(Self {
            g: g.to_vec(),
            tau: tau.to_vec(),
        })
    }

    /// The long-term fraction g∞ = 1 − Σgᵢ.
    pub fn g_inf(&self) -> f64 {
        1.0 - self.g.iter().sum::<f64>()
    }

    /// The internal variables after a step of `dt` (s) in which the elastic force went from
    /// `f0` to `f1` linearly: `qᵢ ← e^{−dt/τᵢ}·qᵢ + τᵢ/dt·(1 − e^{−dt/τᵢ})·(f1 − f0)`, the exact
    /// hereditary integral `qᵢ(t) = ∫ e^{−(t−s)/τᵢ} dF_e(s)` for a linear ramp.
    pub fn advance(&self, q: &[f64; MAX_PRONY], f0: f64, f1: f64, dt: f64) -> [f64; MAX_PRONY] {
        let mut out = [0.0; MAX_PRONY];
        for (i, &tau) in self.tau.iter().enumerate() {
            let x = dt / tau;
            let decay = (-x).exp();
            // (1 − e^{−x})/x, well conditioned at small x.
            let ramp = if x < 1e-6 {
                1.0 - 0.5 * x
            } else {
                -(-x).exp_m1() / x
            };
            out[i] = decay * q[i] + ramp * (f1 - f0);
        }
        out
    }

    /// The relaxed force `g∞·F_e + Σ gᵢ·qᵢ` (N).
    pub fn force(&self, fe: f64, q: &[f64; MAX_PRONY]) -> f64 {
        let mut f = self.g_inf() * fe;
        for (i, g) in self.g.iter().enumerate() {
            f += g * q[i];
        }
        f
    }

    /// The internal variables of a contact loaded instantaneously to `fe` (qᵢ = F_e).
    pub fn instantaneous(&self, fe: f64) -> [f64; MAX_PRONY] {
        let mut q = [0.0; MAX_PRONY];
        for v in q.iter_mut().take(self.g.len()) {
            *v = fe;
        }
        q
    }
}

/// Panels of μ = cos θ for the stress-bulb rays, each with 8 Gauss–Legendre nodes: finer
/// toward the normal, where the integrands are largest, and narrow enough that the jump of the ray
/// length at a body's silhouette costs ≤ 0.13 mm of h_eff (docs/simulator.md).
pub const RAY_PANELS: [f64; 10] = [0.0, 0.5, 0.7, 0.8, 0.86, 0.9, 0.93, 0.96, 0.98, 1.0];
/// Azimuths of the stress-bulb rays on the equator; a ring at polar angle θ gets
/// `RAY_AZIMUTH·sin θ` of them (an even number, at least a quarter of it).
pub const RAY_AZIMUTH: usize = 48;
/// Default power p of the stress-bulb mean `h = (⟨ℓ⁻ᵖ⟩)^(−1/p)`: 3, the thickness scaling of a
/// thin bonded incompressible layer's stiffness (∝ h⁻³); checked against a finite-element model
/// over rigid spheres (docs/fem-inclusion.md). 1 is the plain harmonic mean.
pub const DEFAULT_BULB_POWER: f64 = 3.0;

/// One ray of the stress-bulb quadrature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BulbRay {
    /// Unit direction in a frame whose z is the inward normal.
    pub dir: [f64; 3],
    /// Its Boussinesq weight `cos²θ dΩ`.
    pub weight: f64,
}

/// The stress-bulb quadrature for one power p of the mean: the rays and `∫ cos²θ·cosᵖθ dΩ`.
#[derive(Clone, Debug, PartialEq)]
pub struct BulbRays {
    /// The rays.
    pub rays: Vec<BulbRay>,
    /// The power p (≥ 1).
    pub power: f64,
    /// `Σ weight·cosᵖθ`: the numerator, a plane's `∫ cos²θ·ℓ⁻ᵖ dΩ` times its depth to the p.
    num: f64,
}

/// The stress-bulb quadrature for the mean of power `power` (p ≥ 1): μ = cos θ by composite
/// 8-point Gauss–Legendre over [`RAY_PANELS`], the azimuth uniform on each ring ([`RAY_AZIMUTH`],
/// half a step off the frame's x axis, so mirror-symmetric about it), each ray weighted by the
/// Boussinesq `cos²θ dΩ`.
pub fn bulb_rays(power: f64) -> BulbRays {
    let mut rays = Vec::with_capacity((RAY_PANELS.len() - 1) * GL8.len() * RAY_AZIMUTH);
    for p in RAY_PANELS.windows(2) {
        let (lo, hi) = (p[0], p[1]);
        for &(x, w) in &GL8 {
            let mu = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x;
            let s = (1.0 - mu * mu).max(0.0).sqrt();
            // As many azimuths as the ring's circumference needs, at least RAY_AZIMUTH / 4.
            let n = ((RAY_AZIMUTH as f64 * s / 2.0).ceil() as usize * 2).max(RAY_AZIMUTH / 4);
            let dphi = std::f64::consts::TAU / n as f64;
            for j in 0..n {
                let phi = (j as f64 + 0.5) * dphi;
                rays.push(BulbRay {
                    dir: [s * phi.cos(), s * phi.sin(), mu],
                    weight: 0.5 * (hi - lo) * w * dphi * mu * mu,
                });
            }
        }
    }
    let num = rays.iter().map(|r| r.weight * r.dir[2].powf(power)).sum();
    BulbRays { rays, power, num }
}

/// The effective thickness of the stress bulb under a point:
/// `h = (∫ w·cosᵖθ dΩ / ∫ w·ℓ⁻ᵖ dΩ)^(1/p)` with the Boussinesq weight `w = cos²θ` and the
/// power p of `rays` ([`bulb_rays`]) and `ℓ(dir)` the distance along each ray to the first
/// rigid surface (`length` called with each direction in the frame whose z is the inward
/// normal). A rigid plane at depth `d` parallel to the skin gives exactly `d` (there
/// `ℓ = d/cos θ`).
pub fn effective_thickness(rays: &BulbRays, mut length: impl FnMut(&[f64; 3]) -> f64) -> f64 {
    let p = rays.power;
    let mut den = 0.0;
    if p == 3.0 {
        for r in &rays.rays {
            let l = length(&r.dir);
            den += r.weight / (l * l * l);
        }
        return (rays.num / den).cbrt();
    }
    for r in &rays.rays {
        den += r.weight * length(&r.dir).powf(-p);
    }
    (rays.num / den).powf(1.0 / p)
}

/// One cover's tabulated curve, a monotone piecewise-cubic Hermite (PCHIP) interpolant.
#[derive(Clone, Debug, PartialEq)]
struct Curve {
    d: Vec<f64>,
    f: Vec<f64>,
    /// Fritsch–Carlson slopes at the nodes.
    m: Vec<f64>,
    /// ∫₀^{d_k} F, at each node.
    cum: Vec<f64>,
}

impl Curve {
    fn new(d: Vec<f64>, f: Vec<f64>) -> Curve {
        let n = d.len();
        let del: Vec<f64> = (0..n - 1)
            .map(|k| (f[k + 1] - f[k]) / (d[k + 1] - d[k]))
            .collect();
        let mut m = vec![0.0; n];
        m[0] = del[0];
        m[n - 1] = del[n - 2];
        for k in 1..n - 1 {
            if del[k - 1] * del[k] <= 0.0 {
                m[k] = 0.0;
            } else {
                // Weighted harmonic mean (Fritsch–Butland), monotone.
                let h0 = d[k] - d[k - 1];
                let h1 = d[k + 1] - d[k];
                let w1 = 2.0 * h1 + h0;
                let w2 = h1 + 2.0 * h0;
                m[k] = (w1 + w2) / (w1 / del[k - 1] + w2 / del[k]);
            }
        }
        // End slopes limited to three times the secant (Fritsch–Carlson).
        for (k, s) in [(0, del[0]), (n - 1, del[n - 2])] {
            if s == 0.0 {
                m[k] = 0.0;
            } else {
                m[k] = m[k].clamp(0.0, 3.0 * s);
            }
        }
        let mut cum = vec![0.0; n];
        for k in 0..n - 1 {
            let h = d[k + 1] - d[k];
            cum[k + 1] = cum[k] + h * (f[k] + f[k + 1]) / 2.0 + h * h * (m[k] - m[k + 1]) / 12.0;
        }
        Curve { d, f, m, cum }
    }

    /// Value, slope and integral from 0 at `x ≥ 0`.
    fn eval(&self, x: f64) -> (f64, f64, f64) {
        let n = self.d.len();
        if x >= self.d[n - 1] {
            // The last segment's slope, continued.
            let s = (self.f[n - 1] - self.f[n - 2]) / (self.d[n - 1] - self.d[n - 2]);
            let dx = x - self.d[n - 1];
            return (
                self.f[n - 1] + s * dx,
                s,
                self.cum[n - 1] + self.f[n - 1] * dx + 0.5 * s * dx * dx,
            );
        }
        let k = match self.d.binary_search_by(|v| v.total_cmp(&x)) {
            Ok(k) => k.min(n - 2),
            Err(k) => k.saturating_sub(1).min(n - 2),
        };
        let h = self.d[k + 1] - self.d[k];
        let t = (x - self.d[k]) / h;
        let (y0, y1, m0, m1) = (self.f[k], self.f[k + 1], self.m[k] * h, self.m[k + 1] * h);
        let t2 = t * t;
        let t3 = t2 * t;
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        let v = h00 * y0 + h10 * m0 + h01 * y1 + h11 * m1;
        let dv = ((6.0 * t2 - 6.0 * t) * y0
            + (3.0 * t2 - 4.0 * t + 1.0) * m0
            + (-6.0 * t2 + 6.0 * t) * y1
            + (3.0 * t2 - 2.0 * t) * m1)
            / h;
        // Antiderivatives of the Hermite basis from 0 to t.
        let t4 = t2 * t2;
        let i00 = 0.5 * t4 - t3 + t;
        let i10 = 0.25 * t4 - 2.0 / 3.0 * t3 + 0.5 * t2;
        let i01 = -0.5 * t4 + t3;
        let i11 = 0.25 * t4 - t3 / 3.0;
        let iv = h * (i00 * y0 + i10 * m0 + i01 * y1 + i11 * m1);
        (v, dv, self.cum[k] + iv)
    }
}

/// A finite-element force–indentation table `F(δ; h)`: per cover h a monotone PCHIP curve in δ,
/// linear in 1/h between covers, h clamped to the tabulated range, the last slope continued
/// past the deepest indentation.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceTable {
    covers: Vec<f64>,
    curves: Vec<Curve>,
    /// The `# key = value` lines.
    pub meta: Vec<(String, f64)>,
}

impl ForceTable {
    /// Parses the CSV text; errors name `key` (the config key the table came from).
    pub fn parse(text: &str, key: &str) -> PluginResult<ForceTable> {
        let err = |line: usize, m: String| PluginError::config(key, format!("line {line}: {m}"));
        let mut meta = Vec::new();
        let mut header = false;
        let mut groups: Vec<(f64, Vec<f64>, Vec<f64>)> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let ln = i + 1;
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(c) = line.strip_prefix('#') {
                if let Some((k, v)) = c.split_once('=')
                    && let Ok(x) = v.trim().parse::<f64>()
                {
                    meta.push((k.trim().to_string(), x));
                }
                continue;
            }
            if !header {
                let cols: Vec<&str> = line.split(',').map(str::trim).collect();
                if cols != ["cover_m", "indentation_m", "force_n"] {
                    return Err(err(
                        ln,
                        format!(
                            "expected the header `cover_m,indentation_m,force_n`, got `{line}`"
                        ),
                    ));
                }
                header = true;
                continue;
            }
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| err(ln, format!("not three numbers: `{line}` ({e})")))?;
            if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
                return Err(err(
                    ln,
                    format!("expected three finite numbers, got `{line}`"),
                ));
            }
            let (h, d, f) = (v[0], v[1], v[2]);
            match groups.last_mut() {
                Some((c, ds, fs)) if *c == h => {
                    let (pd, pf) = (ds[ds.len() - 1], fs[fs.len() - 1]);
                    if d <= pd {
                        return Err(err(
                            ln,
                            format!("indentation {d} does not increase past {pd}"),
                        ));
                    }
                    if f < pf {
                        return Err(err(ln, format!("force {f} decreases from {pf}")));
                    }
                    ds.push(d);
                    fs.push(f);
                }
                last => {
                    if let Some((c, ds, _)) = last {
                        if h <= *c {
                            return Err(err(ln, format!("cover {h} does not increase past {c}")));
                        }
                        if ds.len() < 2 {
                            return Err(err(ln, format!("cover {c} has fewer than two rows")));
                        }
                    }
                    if h <= 0.0 || d != 0.0 || f != 0.0 {
                        return Err(err(
                            ln,
                            format!(
                                "a cover's rows start at indentation 0 with force 0 and the cover is > 0, got `{line}`"
                            ),
                        ));
                    }
                    groups.push((h, vec![d], vec![f]));
                }
            }
        }
        if !header || groups.is_empty() {
            return Err(PluginError::config(
                key,
                "the table has no header or no rows",
            ));
        }
        if groups.last().is_some_and(|g| g.1.len() < 2) {
            return Err(PluginError::config(
                key,
                "the last cover has fewer than two rows",
            ));
        }
        let covers = groups.iter().map(|g| g.0).collect();
        let curves = groups
            .into_iter()
            .map(|(_, d, f)| Curve::new(d, f))
            .collect();
        Ok(ForceTable {
            covers,
            curves,
            meta,
        })
    }

    /// The same table with every force multiplied by `k` (> 0): the table of a phantom whose
    /// moduli are all `k` times the table's (a hyperelastic solution at fixed ν scales with a
    /// common factor of the moduli, docs/fem-reference.md).
    pub fn scaled(mut self, k: f64) -> ForceTable {
        for c in &mut self.curves {
            for v in c.f.iter_mut().chain(c.m.iter_mut()).chain(c.cum.iter_mut()) {
                *v *= k;
            }
        }
        self
    }

    /// A `# key = value` entry.
    pub fn meta(&self, key: &str) -> Option<f64> {
        self.meta.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
    }

    /// The tabulated covers (m).
    pub fn covers(&self) -> &[f64] {
        &self.covers
    }

    /// The bracketing curves and the weight of the upper one, linear in 1/h.
    #[inline]
    fn bracket(&self, h: f64) -> (usize, usize, f64) {
        let n = self.covers.len();
        if n == 1 || h <= self.covers[0] {
            return (0, 0, 0.0);
        }
        if h >= self.covers[n - 1] {
            return (n - 1, n - 1, 0.0);
        }
        let j = self.covers.partition_point(|c| *c <= h) - 1;
        let (a, b) = (1.0 / self.covers[j], 1.0 / self.covers[j + 1]);
        (j, j + 1, (1.0 / h - a) / (b - a))
    }

    /// Force (N) and slope (N/m) at indentation `d` over cover `h`.
    pub fn force(&self, d: f64, h: f64) -> (f64, f64) {
        let (i, j, t) = self.bracket(h);
        let (f0, k0, _) = self.curves[i].eval(d);
        if t == 0.0 {
            return (f0, k0);
        }
        let (f1, k1, _) = self.curves[j].eval(d);
        (f0 + t * (f1 - f0), k0 + t * (k1 - k0))
    }

    /// ∫₀^d F (N·m) over cover `h`.
    pub fn energy(&self, d: f64, h: f64) -> f64 {
        let (i, j, t) = self.bracket(h);
        let u0 = self.curves[i].eval(d).2;
        if t == 0.0 {
            return u0;
        }
        u0 + t * (self.curves[j].eval(d).2 - u0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> HertzLaw {
        HertzLaw {
            tip_radius: 0.0025,
            layers: [0.004, 0.015],
            moduli: [40e3, 15e3, 80e3],
            stiffening: 0.4,
            force_cap: 500.0,
        }
    }

    #[test]
    fn weight_integral_matches_quadrature() {
        let a = 0.002;
        for z in [1e-4, 0.001, 0.004, 0.03] {
            let n = 20000;
            let h = z / n as f64;
            let q: f64 = (0..n)
                .map(|i| {
                    let t = (i as f64 + 0.5) * h;
                    (1.0 - t * t * t / (a * a + t * t).powf(1.5)) * h
                })
                .sum();
            let w = stress_weight_integral(z, a);
            assert!((w - q).abs() < 1e-6 * q.max(1e-9), "{z}: {w} vs {q}");
            let naive = z - (a * a + z * z).sqrt() - a * a / (a * a + z * z).sqrt() + 2.0 * a;
            assert!((w - naive).abs() < 1e-12);
        }
    }

    #[test]
    fn energy_matches_quadrature_of_force_and_is_c1_at_r() {
        let l = Law::Hertz(law());
        for (d, h) in [
            (0.001, 0.029),
            (0.004, 0.029),
            (0.012, 0.029),
            (0.008, 0.011),
        ] {
            let n = 20000;
            let s = d / n as f64;
            let q: f64 = (0..n).map(|i| l.force((i as f64 + 0.5) * s, h).0 * s).sum();
            let u = l.energy(d, h);
            assert!((u - q).abs() < 1e-5 * q, "{d} {h}: {u} vs {q}");
        }
        let r = 0.0025;
        let (_, k_lo) = l.force(r - 1e-7, 0.02);
        let (_, k_hi) = l.force(r + 1e-7, 0.02);
        assert!((k_lo - k_hi).abs() < 2e-3 * k_lo, "{k_lo} {k_hi}");
    }

    #[test]
    fn cap_continues_linearly() {
        let l = Law::Hertz(law());
        let h = 0.009;
        let mut d = 0.0;
        while l.force(d, h).0 < 500.0 {
            d += 1e-6;
        }
        let (f1, k1) = l.force(d + 1e-3, h);
        assert!((f1 - (500.0 + k1 * 1e-3)).abs() < 1.0, "{f1} {k1}");
    }

    #[test]
    fn relaxation_validation_names_keys() {
        let key = |g: &[f64], t: &[f64]| Relaxation::new(g, t).unwrap_err().key.unwrap();
        assert_eq!(key(&[0.6, 0.5], &[1.0, 2.0]), "tissue.relax_fractions");
        assert_eq!(key(&[-0.1], &[1.0]), "tissue.relax_fractions");
        assert_eq!(key(&[0.1], &[0.0]), "tissue.relax_times_s");
        assert_eq!(key(&[0.1], &[1.0, 2.0]), "tissue.relax_times_s");
        assert!(Relaxation::new(&[], &[]).is_ok());
    }

    #[test]
    fn pchip_is_monotone_hits_nodes_and_integrates() {
        let d = vec![0.0, 0.001, 0.002, 0.004, 0.008];
        let f = vec![0.0, 0.1, 0.1, 1.0, 5.0];
        let c = Curve::new(d.clone(), f.clone());
        for k in 0..d.len() {
            assert!((c.eval(d[k]).0 - f[k]).abs() < 1e-12);
        }
        let mut prev = -1.0;
        let n = 10000;
        let mut integral = 0.0;
        for i in 0..=n {
            let x = 0.008 * i as f64 / n as f64;
            let v = c.eval(x).0;
            assert!(v >= prev - 1e-12, "{x}: {v} < {prev}");
            prev = v;
            if i < n {
                integral += c.eval(x + 0.004 / n as f64).0 * 0.008 / n as f64;
            }
        }
        assert!((c.eval(0.008).2 - integral).abs() < 1e-6 * integral);
    }
}
