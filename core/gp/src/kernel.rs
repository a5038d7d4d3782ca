//! Stationary covariance kernels on the plane.

use serde::{Deserialize, Serialize};

use crate::error::{GpError, GpResult};

/// The covariance function family.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelKind {
    /// Squared exponential `σf² exp(−r²/(2ℓ²))`.
    SquaredExponential,
    /// Matérn 5/2 `σf² (1 + s + s²/3) e^{−s}`, `s = √5 r/ℓ`.
    #[default]
    Matern52,
}

/// Kernel hyper-parameters (in the units of the normalised targets and of the inputs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hyper {
    /// Signal variance σf² (normalised target units²).
    pub signal_var: f64,
    /// Length scale ℓ (m, the unit of the inputs).
    pub length_scale: f64,
    /// Observation noise variance σn² (normalised target units²).
    pub noise_var: f64,
}

impl Hyper {
    /// Builds and validates a hyper-parameter set.
    pub fn new(signal_var: f64, length_scale: f64, noise_var: f64) -> GpResult<Self> {
        let h = Hyper {
            signal_var,
            length_scale,
            noise_var,
        };
        h.validate()?;
        Ok(h)
    }
    /// Checks every value is finite and positive.
    pub fn validate(&self) -> GpResult<()> {
        for (name, value) in [
            ("signal_var", self.signal_var),
            ("length_scale", self.length_scale),
            ("noise_var", self.noise_var),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(GpError::InvalidHyper { name, value });
            }
        }
        Ok(())
    }
}

/// A kernel: family plus hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kernel {
    /// Family.
    pub kind: KernelKind,
    /// Hyper-parameters.
    pub hyper: Hyper,
}

const SQRT5: f64 = 2.236_067_977_499_79;

impl Kernel {
    /// Signal covariance (without noise) at squared distance `r2` (m²).
    #[inline]
    pub fn eval_r2(&self, r2: f64) -> f64 {
        let h = &self.hyper;
        match self.kind {
            KernelKind::SquaredExponential => {
                h.signal_var * (-0.5 * r2 / (h.length_scale * h.length_scale)).exp()
            }
            KernelKind::Matern52 => {
                let s = SQRT5 * r2.sqrt() / h.length_scale;
                h.signal_var * (1.0 + s + s * s / 3.0) * (-s).exp()
            }
        }
    }
    /// Covariance between two plane points.
    #[inline]
    pub fn eval(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        self.eval_r2(dist2(a, b))
    }
    /// Signal covariance and its derivative with respect to `ln ℓ` at squared distance `r2`.
    #[inline]
    pub fn eval_with_dlog_length(&self, r2: f64) -> (f64, f64) {
        let h = &self.hyper;
        match self.kind {
            KernelKind::SquaredExponential => {
                let q = r2 / (h.length_scale * h.length_scale);
                let k = h.signal_var * (-0.5 * q).exp();
                (k, k * q)
            }
            KernelKind::Matern52 => {
                let s = SQRT5 * r2.sqrt() / h.length_scale;
                let e = (-s).exp();
                let k = h.signal_var * (1.0 + s + s * s / 3.0) * e;
                (k, h.signal_var * s * s * (1.0 + s) / 3.0 * e)
            }
        }
    }
}

/// Squared Euclidean distance of two plane points (m²).
#[inline]
pub fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(kind: KernelKind) -> Kernel {
        Kernel {
            kind,
            hyper: Hyper::new(2.0, 0.3, 0.1).unwrap(),
        }
    }

    #[test]
    fn closed_forms_at_known_distances() {
        let se = k(KernelKind::SquaredExponential);
        assert!((se.eval_r2(0.0) - 2.0).abs() < 1e-15);
        // r = ℓ → σf² e^{-1/2}
        assert!((se.eval_r2(0.09) - 2.0 * (-0.5f64).exp()).abs() < 1e-14);
        let m = k(KernelKind::Matern52);
        assert!((m.eval_r2(0.0) - 2.0).abs() < 1e-15);
        // r = ℓ → s = √5
        let s = 5f64.sqrt();
        let want = 2.0 * (1.0 + s + 5.0 / 3.0) * (-s).exp();
        assert!((m.eval_r2(0.09) - want).abs() < 1e-14);
    }

    #[test]
    fn length_derivative_matches_finite_difference() {
        for kind in [KernelKind::SquaredExponential, KernelKind::Matern52] {
            let base = k(kind);
            for r2 in [0.0, 0.01, 0.09, 0.5] {
                let (_, d) = base.eval_with_dlog_length(r2);
                let eps: f64 = 1e-6;
                let mut hi = base;
                hi.hyper.length_scale *= eps.exp();
                let mut lo = base;
                lo.hyper.length_scale *= (-eps).exp();
                let fd = (hi.eval_r2(r2) - lo.eval_r2(r2)) / (2.0 * eps);
                assert!((d - fd).abs() < 1e-7, "{kind:?} r2={r2}: {d} vs {fd}");
            }
        }
    }

    #[test]
    fn invalid_hyper_rejected() {
        assert!(Hyper::new(1.0, 0.0, 0.1).is_err());
        assert!(Hyper::new(1.0, -1.0, 0.1).is_err());
        assert!(Hyper::new(f64::NAN, 1.0, 0.1).is_err());
        assert!(Hyper::new(1.0, 1.0, f64::INFINITY).is_err());
    }
}
