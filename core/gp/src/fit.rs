//! Hyper-parameters by maximising the log marginal likelihood.
//!
//! The three log hyper-parameters `(ln σf², ln ℓ, ln σn²)` are mapped into their bounds by a
//! logistic transform, `ln θ = lo + (hi − lo)·sigmoid(z)`, and `−log p(y | X, θ)` is minimised
//! over `z` with L-BFGS (two-loop recursion, Armijo backtracking) from several deterministic
//! starts; the best end point wins. Gradients are analytic:
//! `∂ log p / ∂θ = ½ tr((ααᵀ − K⁻¹) ∂K/∂θ)`, `α = K⁻¹ y`.

use faer::Mat;

use crate::error::{GpError, GpResult};
use crate::gp::Gp;
use crate::kernel::{Hyper, Kernel, KernelKind, dist2};
use crate::linalg::{cholesky_lower, llt_inverse_lower};

/// Box bounds for the hyper-parameters, each `[lo, hi]` with `0 < lo <= hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HyperBounds {
    /// Signal variance bounds (normalised units²).
    pub signal_var: [f64; 2],
    /// Length scale bounds (m).
    pub length_scale: [f64; 2],
    /// Noise variance bounds (normalised units²).
    pub noise_var: [f64; 2],
}

impl HyperBounds {
    /// Checks each pair is `0 < lo <= hi < inf`.
    pub fn validate(&self) -> GpResult<()> {
        for (name, [lo, hi]) in [
            ("signal_var", self.signal_var),
            ("length_scale", self.length_scale),
            ("noise_var", self.noise_var),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(GpError::InvalidBounds { name, lo, hi });
            }
        }
        Ok(())
    }
    fn log_bounds(&self) -> [[f64; 2]; 3] {
        [
            [self.signal_var[0].ln(), self.signal_var[1].ln()],
            [self.length_scale[0].ln(), self.length_scale[1].ln()],
            [self.noise_var[0].ln(), self.noise_var[1].ln()],
        ]
    }
    /// Clamps a hyper-parameter set into the bounds.
    pub fn clamp(&self, h: Hyper) -> Hyper {
        Hyper {
            signal_var: h.signal_var.clamp(self.signal_var[0], self.signal_var[1]),
            length_scale: h
                .length_scale
                .clamp(self.length_scale[0], self.length_scale[1]),
            noise_var: h.noise_var.clamp(self.noise_var[0], self.noise_var[1]),
        }
    }
}

/// How to fit hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Bounds of the search.
    pub bounds: HyperBounds,
    /// Number of starts: the current hyper-parameters plus `restarts − 1` spread over the
    /// length-scale range (≥ 1).
    pub restarts: usize,
    /// L-BFGS iterations per start.
    pub max_iters: usize,
}

/// The outcome of a fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitReport {
    /// The fitted hyper-parameters.
    pub hyper: Hyper,
    /// The log marginal likelihood at the optimum (normalised targets).
    pub log_likelihood: f64,
    /// Objective evaluations spent over all starts.
    pub evaluations: usize,
}

/// Log marginal likelihood of `y` at inputs `xs` and its gradient with respect to
/// `(ln σf², ln ℓ, ln σn²)`; `None` when the covariance cannot be factored.
pub fn log_marginal_likelihood(
    kind: KernelKind,
    hyper: Hyper,
    xs: &[[f64; 2]],
    y: &[f64],
) -> Option<(f64, [f64; 3])> {
    let n = xs.len();
    let mut d2 = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            d2[i * n + j] = dist2(xs[i], xs[j]);
        }
    }
    lml_d2(kind, hyper, &d2, y)
}

/// [`log_marginal_likelihood`] from precomputed squared distances (row-major n × n).
fn lml_d2(kind: KernelKind, hyper: Hyper, d2: &[f64], y: &[f64]) -> Option<(f64, [f64; 3])> {
    let n = y.len();
    let kernel = Kernel { kind, hyper };
    let mut k = Mat::<f64>::zeros(n, n);
    // Lower triangles (column-major, `j·n + i`, i ≥ j) of K_f and ∂K/∂ln ℓ.
    let mut kf = vec![0.0; n * n];
    let mut dl = vec![0.0; n * n];
    for j in 0..n {
        let col = k.col_as_slice_mut(j);
        for i in j..n {
            let (kv, dv) = kernel.eval_with_dlog_length(d2[i * n + j]);
            col[i] = kv;
            kf[j * n + i] = kv;
            dl[j * n + i] = dv;
        }
        col[j] += hyper.noise_var;
    }
    cholesky_lower(k.as_mut()).ok()?;
    // α = K⁻¹ y by forward (column-oriented) and back substitution.
    let mut alpha = y.to_vec();
    let mut logdet = 0.0;
    for j in 0..n {
        let col = k.col_as_slice(j);
        logdet += 2.0 * col[j].ln();
        alpha[j] /= col[j];
        let aj = alpha[j];
        for (a, l) in alpha[j + 1..].iter_mut().zip(&col[j + 1..]) {
            *a -= l * aj;
        }
    }
    for i in (0..n).rev() {
        let col = k.col_as_slice(i);
        let s: f64 = col[i + 1..]
            .iter()
            .zip(&alpha[i + 1..])
            .map(|(l, a)| l * a)
            .sum();
        alpha[i] = (alpha[i] - s) / col[i];
    }
    let fit: f64 = y.iter().zip(&alpha).map(|(a, b)| a * b).sum();
    let lml = -0.5 * fit - 0.5 * logdet - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    let kinv = llt_inverse_lower(k.as_ref());
    let (mut gs, mut gl, mut gn) = (0.0, 0.0, 0.0);
    for j in 0..n {
        let kc = &kinv.col_as_slice(j)[j..];
        let (kfc, dlc) = (&kf[j * n + j..(j + 1) * n], &dl[j * n + j..(j + 1) * n]);
        let aj = alpha[j];
        let wd = aj * aj - kc[0];
        gs += wd * kfc[0];
        gl += wd * dlc[0];
        gn += wd;
        let (mut s1, mut s2) = (0.0, 0.0);
        for t in 1..kc.len() {
            let w = alpha[j + t] * aj - kc[t];
            s1 += w * kfc[t];
            s2 += w * dlc[t];
        }
        gs += 2.0 * s1;
        gl += 2.0 * s2;
    }
    let grad = [0.5 * gs, 0.5 * gl, 0.5 * hyper.noise_var * gn];
    (lml.is_finite() && grad.iter().all(|g| g.is_finite())).then_some((lml, grad))
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// An objective: value and gradient at a point, `None` where it cannot be evaluated.
type Objective<'a> = dyn FnMut(&[f64]) -> Option<(f64, Vec<f64>)> + 'a;

/// Minimises `f` with L-BFGS from `x0`; returns the end point, its value and the evaluations.
fn lbfgs(f: &mut Objective<'_>, x0: Vec<f64>, max_iters: usize) -> Option<(Vec<f64>, f64, usize)> {
    const MEMORY: usize = 6;
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut evals = 1;
    let (mut fx, mut g) = f(&x0)?;
    let mut x = x0;
    let mut hist: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    for _ in 0..max_iters {
        let gnorm = dot(&g, &g).sqrt();
        if gnorm < 1e-7 {
            break;
        }
        // Two-loop recursion.
        let mut q = g.clone();
        let mut alphas = Vec::with_capacity(hist.len());
        for (s, y) in hist.iter().rev() {
            let a = dot(s, &q) / dot(y, s);
            for (qi, yi) in q.iter_mut().zip(y) {
                *qi -= a * yi;
            }
            alphas.push(a);
        }
        let gamma = match hist.last() {
            Some((s, y)) => dot(s, y) / dot(y, y),
            None => 1.0 / gnorm.max(1.0),
        };
        for qi in &mut q {
            *qi *= gamma;
        }
        for ((s, y), a) in hist.iter().zip(alphas.iter().rev()) {
            let b = dot(y, &q) / dot(y, s);
            for (qi, si) in q.iter_mut().zip(s) {
                *qi += si * (a - b);
            }
        }
        let mut d: Vec<f64> = q.iter().map(|v| -v).collect();
        let mut slope = dot(&d, &g);
        if slope.is_nan() || slope >= 0.0 {
            hist.clear();
            d = g.iter().map(|v| -v / gnorm.max(1.0)).collect();
            slope = dot(&d, &g);
        }
        // Armijo backtracking.
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..40 {
            let xn: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a + t * b).collect();
            evals += 1;
            if let Some((fnew, gnew)) = f(&xn)
                && fnew <= fx + 1e-4 * t * slope
            {
                accepted = Some((xn, fnew, gnew));
                break;
            }
            t *= 0.5;
        }
        let Some((xn, fnew, gnew)) = accepted else {
            if hist.is_empty() {
                break;
            }
            hist.clear();
            continue;
        };
        let s: Vec<f64> = xn.iter().zip(&x).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = gnew.iter().zip(&g).map(|(a, b)| a - b).collect();
        if dot(&s, &y) > 1e-12 {
            if hist.len() == MEMORY {
                hist.remove(0);
            }
            hist.push((s, y));
        }
        let done = (fx - fnew).abs() <= 1e-10 * (1.0 + fx.abs());
        x = xn;
        fx = fnew;
        g = gnew;
        if done {
            break;
        }
    }
    Some((x, fx, evals))
}

impl Gp {
    /// Fits the hyper-parameters to the current observations (normalised targets) and
    /// refactors the model with them.
    pub fn fit(&mut self, opts: &FitOptions) -> GpResult<FitReport> {
        opts.bounds.validate()?;
        let n = self.n_obs();
        if n < 2 {
            return Err(GpError::TooFewObservations { needed: 2, have: n });
        }
        let kind = self.kernel().kind;
        let d2 = self.input_dist2();
        let y = self.normalised_targets();
        let lb = opts.bounds.log_bounds();
        let to_hyper = |z: &[f64]| -> ([f64; 3], [f64; 3]) {
            let mut th = [0.0; 3];
            let mut jac = [0.0; 3];
            for p in 0..3 {
                let w = lb[p][1] - lb[p][0];
                let s = sigmoid(z[p]);
                th[p] = lb[p][0] + w * s;
                jac[p] = w * s * (1.0 - s);
            }
            (th, jac)
        };
        let mut objective = |z: &[f64]| -> Option<(f64, Vec<f64>)> {
            let (th, jac) = to_hyper(z);
            let h = Hyper {
                signal_var: th[0].exp(),
                length_scale: th[1].exp(),
                noise_var: th[2].exp(),
            };
            let (lml, g) = lml_d2(kind, h, &d2, &y)?;
            Some((-lml, (0..3).map(|p| -g[p] * jac[p]).collect()))
        };
        let to_z = |h: Hyper| -> Vec<f64> {
            let th = [h.signal_var.ln(), h.length_scale.ln(), h.noise_var.ln()];
            (0..3)
                .map(|p| {
                    let w = lb[p][1] - lb[p][0];
                    let t = if w > 0.0 {
                        ((th[p] - lb[p][0]) / w).clamp(1e-4, 1.0 - 1e-4)
                    } else {
                        0.5
                    };
                    (t / (1.0 - t)).ln()
                })
                .collect()
        };
        let current = opts.bounds.clamp(self.kernel().hyper);
        let mut starts = vec![to_z(current)];
        let extra = opts.restarts.max(1) - 1;
        for k in 0..extra {
            let q = (k as f64 + 0.5) / extra as f64;
            let ls = (lb[1][0] + q * (lb[1][1] - lb[1][0])).exp();
            starts.push(to_z(opts.bounds.clamp(Hyper {
                signal_var: 1.0,
                length_scale: ls,
                noise_var: 1e-2,
            })));
        }
        let mut best: Option<(Vec<f64>, f64)> = None;
        let mut evaluations = 0;
        for z0 in starts {
            if let Some((z, f, e)) = lbfgs(&mut objective, z0, opts.max_iters) {
                evaluations += e;
                if best.as_ref().is_none_or(|(_, bf)| f < *bf) {
                    best = Some((z, f));
                }
            } else {
                evaluations += 1;
            }
        }
        let Some((z, f)) = best else {
            return Err(GpError::NotPositiveDefinite { jitter: 0.0 });
        };
        let (th, _) = to_hyper(&z);
        let hyper = Hyper::new(th[0].exp(), th[1].exp(), th[2].exp())?;
        self.set_hyper(hyper)?;
        Ok(FitReport {
            hyper,
            log_likelihood: -f,
            evaluations,
        })
    }
}
