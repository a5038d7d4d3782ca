//! Exact GP regression over a fixed candidate set, updated one observation at a time.
//!
//! The model keeps, for `n` observations and `N` candidates:
//! * the Cholesky factor `L` of `K(X, X) + (σn² + jitter) I` (packed lower triangle, n²/2),
//! * `V = L⁻¹ K(X, C)` (n × N, one row per observation),
//! * the column sums of squares of `V` (N), so the posterior variance is
//!   `σf² − Σᵢ V[i, j]²` without touching `V` again.
//!
//! Adding an observation appends one row to `L` and one row to `V` in O(n² + n·N); a change
//! of hyper-parameters refactors in O(n³ + n²·N). Memory is O(n·N + n²).

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, MatMut, Par};

use crate::error::{GpError, GpResult};
use crate::kernel::{Hyper, Kernel, KernelKind, dist2};
use crate::linalg::cholesky_lower;

/// Smallest squared pivot of the Cholesky factor, relative to the prior variance, accepted
/// without adding jitter.
const PIVOT_FLOOR: f64 = 1e-11;

/// Where the GP is evaluated: the candidate inputs (m).
#[derive(Clone, Debug, PartialEq)]
pub enum Candidates {
    /// Arbitrary plane points.
    Points(Vec<[f64; 2]>),
    /// A regular lattice: candidate `v·nu + u` sits at `(u·dx, v·dy)` (a seebelow surface grid).
    Lattice {
        /// Cells along x.
        nu: usize,
        /// Cells along y.
        nv: usize,
        /// Spacing along x (m).
        dx: f64,
        /// Spacing along y (m).
        dy: f64,
    },
}

/// The prior mean of the raw targets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PriorMean {
    /// The sample mean of the observed targets (zero mean on the normalised targets).
    SampleMean,
    /// A fixed value in target units.
    Fixed(f64),
}

/// How raw targets are scaled before regression.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TargetScale {
    /// Divide by the sample standard deviation, but never by less than `min` (target units).
    SampleStd {
        /// Smallest scale used (target units, > 0).
        min: f64,
    },
    /// Divide by a fixed value (target units, > 0).
    Fixed(f64),
}

/// The affine map between raw and normalised targets: `raw = mean + scale · normalised`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normalisation {
    /// Offset (target units).
    pub mean: f64,
    /// Scale (target units).
    pub scale: f64,
}

/// Posterior mean and standard deviation at every candidate.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Posterior {
    /// Posterior mean of the latent function.
    pub mean: Vec<f64>,
    /// Posterior standard deviation of the latent function (noise excluded).
    pub std: Vec<f64>,
}

/// Kernel values on a lattice, by absolute offset `(|du|, |dv|)`.
#[derive(Clone, Debug)]
struct LatticeTable {
    nu: usize,
    nv: usize,
    dx: f64,
    dy: f64,
    table: Vec<f64>,
}

impl LatticeTable {
    fn new(nu: usize, nv: usize, dx: f64, dy: f64, kernel: &Kernel) -> Self {
        let mut t = LatticeTable {
            nu,
            nv,
            dx,
            dy,
            table: vec![0.0; nu * nv],
        };
        t.refresh(kernel);
        t
    }
    fn refresh(&mut self, kernel: &Kernel) {
        for dv in 0..self.nv {
            let y = dv as f64 * self.dy;
            for du in 0..self.nu {
                let x = du as f64 * self.dx;
                self.table[dv * self.nu + du] = kernel.eval_r2(x * x + y * y);
            }
        }
    }
    /// Kernel values between lattice cell `c` and every cell, into `out`.
    fn row(&self, c: usize, out: &mut [f64]) {
        let (u0, v0) = (c % self.nu, c / self.nu);
        for v in 0..self.nv {
            let dv = v.abs_diff(v0);
            let trow = &self.table[dv * self.nu..(dv + 1) * self.nu];
            let orow = &mut out[v * self.nu..(v + 1) * self.nu];
            orow[u0..].copy_from_slice(&trow[..self.nu - u0]);
            for (u, o) in orow[..u0].iter_mut().enumerate() {
                *o = trow[u0 - u];
            }
        }
    }
}

/// An exact GP regression model over a fixed candidate set.
#[derive(Clone, Debug)]
pub struct Gp {
    kernel: Kernel,
    cand: Vec<[f64; 2]>,
    lattice: Option<LatticeTable>,
    xs: Vec<[f64; 2]>,
    xcell: Vec<Option<usize>>,
    ys: Vec<f64>,
    /// Packed lower-triangular Cholesky factor, row i at `i(i+1)/2`.
    chol: Vec<f64>,
    /// `L⁻¹ K(X, C)`, one row of N per observation (rows are separate allocations, so
    /// appending one never copies the others).
    v: Vec<Vec<f64>>,
    /// Column sums of squares of `v`.
    vsq: Vec<f64>,
    /// `L⁻¹ y` (raw targets) and `L⁻¹ 1`.
    zy: Vec<f64>,
    z1: Vec<f64>,
    /// `Vᵀ L⁻¹ y` and `Vᵀ L⁻¹ 1` per candidate: the posterior mean on normalised targets is
    /// `(a − m·b)/s` for any centring `m` and scale `s`, so it costs O(N) however the
    /// normalisation moves.
    mean_a: Vec<f64>,
    mean_b: Vec<f64>,
    jitter: f64,
    prior_mean: PriorMean,
    scale: TargetScale,
}

impl Gp {
    /// A model with no observations over `candidates`.
    pub fn new(
        kind: KernelKind,
        hyper: Hyper,
        candidates: Candidates,
        prior_mean: PriorMean,
        scale: TargetScale,
    ) -> GpResult<Self> {
        hyper.validate()?;
        match scale {
            TargetScale::SampleStd { min: s } | TargetScale::Fixed(s) => {
                if !(s.is_finite() && s > 0.0) {
                    return Err(GpError::InvalidHyper {
                        name: "target_scale",
                        value: s,
                    });
                }
            }
        }
        if let PriorMean::Fixed(m) = prior_mean
            && !m.is_finite()
        {
            return Err(GpError::NonFinite {
                what: "prior mean",
                value: m,
            });
        }
        let kernel = Kernel { kind, hyper };
        let (cand, lattice) = match candidates {
            Candidates::Points(p) => {
                for c in &p {
                    for value in c {
                        if !value.is_finite() {
                            return Err(GpError::NonFinite {
                                what: "candidate",
                                value: *value,
                            });
                        }
                    }
                }
                (p, None)
            }
            Candidates::Lattice { nu, nv, dx, dy } => {
                if nu == 0 || nv == 0 {
                    return Err(GpError::InvalidLattice(format!("{nu} x {nv} cells")));
                }
                if !(dx.is_finite() && dx > 0.0 && dy.is_finite() && dy > 0.0) {
                    return Err(GpError::InvalidLattice(format!("spacing {dx} x {dy} m")));
                }
                let mut p = Vec::with_capacity(nu * nv);
                for v in 0..nv {
                    for u in 0..nu {
                        p.push([u as f64 * dx, v as f64 * dy]);
                    }
                }
                (p, Some(LatticeTable::new(nu, nv, dx, dy, &kernel)))
            }
        };
        let n_cand = cand.len();
        Ok(Gp {
            kernel,
            cand,
            lattice,
            xs: Vec::new(),
            xcell: Vec::new(),
            ys: Vec::new(),
            chol: Vec::new(),
            v: Vec::new(),
            vsq: vec![0.0; n_cand],
            zy: Vec::new(),
            z1: Vec::new(),
            mean_a: vec![0.0; n_cand],
            mean_b: vec![0.0; n_cand],
            jitter: 0.0,
            prior_mean,
            scale,
        })
    }

    /// The kernel (family and hyper-parameters).
    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }
    /// Number of candidates.
    pub fn n_candidates(&self) -> usize {
        self.cand.len()
    }
    /// Number of observations.
    pub fn n_obs(&self) -> usize {
        self.xs.len()
    }
    /// Candidate inputs (m).
    pub fn candidates(&self) -> &[[f64; 2]] {
        &self.cand
    }
    /// Observed inputs (m).
    pub fn inputs(&self) -> &[[f64; 2]] {
        &self.xs
    }
    /// Observed raw targets.
    pub fn targets(&self) -> &[f64] {
        &self.ys
    }
    /// The diagonal jitter currently added for numerical stability (normalised units²).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }
    /// `L⁻¹ K(X, C)` row `i` (for inspection and tests).
    pub fn v_row(&self, i: usize) -> &[f64] {
        &self.v[i]
    }
    /// The Cholesky factor as a dense row-major n × n matrix (for inspection and tests).
    pub fn cholesky_dense(&self) -> Vec<f64> {
        let n = self.xs.len();
        let mut out = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                out[i * n + j] = self.chol[i * (i + 1) / 2 + j];
            }
        }
        out
    }

    /// The current raw ↔ normalised target map.
    pub fn normalisation(&self) -> Normalisation {
        let n = self.ys.len();
        let sample_mean = if n > 0 {
            self.ys.iter().sum::<f64>() / n as f64
        } else {
            0.0
        };
        let mean = match self.prior_mean {
            PriorMean::SampleMean => sample_mean,
            PriorMean::Fixed(m) => m,
        };
        let scale = match self.scale {
            TargetScale::Fixed(s) => s,
            TargetScale::SampleStd { min } => {
                let var = if n > 1 {
                    self.ys
                        .iter()
                        .map(|y| (y - sample_mean) * (y - sample_mean))
                        .sum::<f64>()
                        / n as f64
                } else {
                    0.0
                };
                var.sqrt().max(min)
            }
        };
        Normalisation { mean, scale }
    }

    /// The observed targets mapped to normalised units.
    pub fn normalised_targets(&self) -> Vec<f64> {
        let nm = self.normalisation();
        self.ys.iter().map(|y| (y - nm.mean) / nm.scale).collect()
    }

    /// Adds an observation at candidate `index` (incremental, O(n² + n·N)).
    pub fn push_candidate(&mut self, index: usize, y: f64) -> GpResult<()> {
        let x = *self.cand.get(index).ok_or(GpError::BadIndex {
            index,
            len: self.cand.len(),
        })?;
        self.push_impl(x, Some(index), y)
    }

    /// Adds an observation at an arbitrary input `x` (m) (incremental, O(n² + n·N)).
    pub fn push_point(&mut self, x: [f64; 2], y: f64) -> GpResult<()> {
        for value in x {
            if !value.is_finite() {
                return Err(GpError::NonFinite {
                    what: "input",
                    value,
                });
            }
        }
        self.push_impl(x, None, y)
    }

    /// Replaces the hyper-parameters and refactors everything (O(n³ + n²·N)).
    pub fn set_hyper(&mut self, hyper: Hyper) -> GpResult<()> {
        hyper.validate()?;
        self.kernel.hyper = hyper;
        if let Some(t) = &mut self.lattice {
            t.refresh(&self.kernel);
        }
        self.rebuild()
    }

    /// Removes every observation (keeps candidates and hyper-parameters).
    pub fn clear(&mut self) {
        self.xs.clear();
        self.xcell.clear();
        self.ys.clear();
        self.chol.clear();
        self.v.clear();
        self.reset_sums();
        self.jitter = 0.0;
    }

    fn reset_sums(&mut self) {
        for x in self
            .vsq
            .iter_mut()
            .chain(self.mean_a.iter_mut())
            .chain(self.mean_b.iter_mut())
        {
            *x = 0.0;
        }
        self.zy.clear();
        self.z1.clear();
    }

    fn kernel_row(&self, x: [f64; 2], cell: Option<usize>, out: &mut [f64]) {
        match (&self.lattice, cell) {
            (Some(t), Some(c)) => t.row(c, out),
            _ => {
                for (o, c) in out.iter_mut().zip(&self.cand) {
                    *o = self.kernel.eval(x, *c);
                }
            }
        }
    }

    fn push_impl(&mut self, x: [f64; 2], cell: Option<usize>, y: f64) -> GpResult<()> {
        if !y.is_finite() {
            return Err(GpError::NonFinite {
                what: "target",
                value: y,
            });
        }
        let n = self.xs.len();
        let h = self.kernel.hyper;
        let kvec: Vec<f64> = self.xs.iter().map(|xi| self.kernel.eval(*xi, x)).collect();
        let l = self.forward_solve(&kvec);
        let kappa = h.signal_var + h.noise_var + self.jitter;
        let d2 = kappa - l.iter().map(|a| a * a).sum::<f64>();
        self.xs.push(x);
        self.xcell.push(cell);
        self.ys.push(y);
        if d2.is_nan() || d2 <= PIVOT_FLOOR * kappa {
            // Numerically a duplicate of the span of earlier inputs: refactor with jitter.
            return self.rebuild();
        }
        let d = d2.sqrt();
        let zy_new = (y - dot(&l, &self.zy)) / d;
        let z1_new = (1.0 - l.iter().zip(&self.z1).map(|(a, b)| a * b).sum::<f64>()) / d;
        self.zy.push(zy_new);
        self.z1.push(z1_new);
        self.chol.extend_from_slice(&l);
        self.chol.push(d);
        let nc = self.cand.len();
        let mut row = vec![0.0; nc];
        self.kernel_row(x, cell, &mut row);
        for (li, vi) in l.iter().zip(&self.v) {
            if *li != 0.0 {
                axpy(&mut row, -li, vi);
            }
        }
        let inv_d = 1.0 / d;
        for (((r, s), a), b) in row
            .iter_mut()
            .zip(self.vsq.iter_mut())
            .zip(self.mean_a.iter_mut())
            .zip(self.mean_b.iter_mut())
        {
            *r *= inv_d;
            *s += *r * *r;
            *a += zy_new * *r;
            *b += z1_new * *r;
        }
        self.v.push(row);
        debug_assert_eq!(self.v.len(), n + 1);
        Ok(())
    }

    /// Refactors `L`, `V` and the variance sums from scratch, with jitter if needed.
    pub fn rebuild(&mut self) -> GpResult<()> {
        let n = self.xs.len();
        let nc = self.cand.len();
        self.chol.clear();
        self.v.clear();
        self.reset_sums();
        self.jitter = 0.0;
        if n == 0 {
            return Ok(());
        }
        let h = self.kernel.hyper;
        let mut base = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            let xj = self.xs[j];
            let col = base.col_as_slice_mut(j);
            for (i, c) in col.iter_mut().enumerate().skip(j) {
                *c = self.kernel.eval(self.xs[i], xj);
            }
        }
        let mut jitter = 0.0;
        let max_jitter = 1e-2 * h.signal_var;
        let l = loop {
            let mut a = base.clone();
            for i in 0..n {
                a[(i, i)] += h.noise_var + jitter;
            }
            let floor = PIVOT_FLOOR * (h.signal_var + h.noise_var + jitter);
            if cholesky_lower(a.as_mut()).is_ok() && (0..n).all(|i| a[(i, i)] * a[(i, i)] > floor) {
                break a;
            }
            jitter = if jitter == 0.0 {
                1e-10 * h.signal_var
            } else {
                jitter * 10.0
            };
            if jitter > max_jitter {
                return Err(GpError::NotPositiveDefinite { jitter: max_jitter });
            }
        };
        self.jitter = jitter;
        self.chol.reserve(n * (n + 1) / 2);
        for i in 0..n {
            for j in 0..=i {
                self.chol.push(l[(i, j)]);
            }
        }
        if nc == 0 {
            // No candidates: V has n empty rows (`chunks` rejects a zero width).
            self.v = vec![Vec::new(); n];
        } else {
            let mut buf = vec![0.0; n * nc];
            for (i, row) in buf.chunks_mut(nc).enumerate() {
                self.kernel_row(self.xs[i], self.xcell[i], row);
            }
            {
                let rhs = MatMut::from_row_major_slice_mut(&mut buf, n, nc);
                solve_lower_triangular_in_place(l.as_ref(), rhs, Par::Seq);
            }
            self.v = buf.chunks(nc).map(<[f64]>::to_vec).collect();
        }
        self.zy = self.forward_solve(&self.ys);
        self.z1 = self.forward_solve(&vec![1.0; n]);
        for i in 0..n {
            let (zy, z1) = (self.zy[i], self.z1[i]);
            for (((s, a), b), r) in self
                .vsq
                .iter_mut()
                .zip(self.mean_a.iter_mut())
                .zip(self.mean_b.iter_mut())
                .zip(&self.v[i])
            {
                *s += r * r;
                *a += zy * r;
                *b += z1 * r;
            }
        }
        Ok(())
    }

    /// Solves `L z = b` with the packed factor.
    fn forward_solve(&self, b: &[f64]) -> Vec<f64> {
        let mut z = Vec::with_capacity(b.len());
        for (i, bi) in b.iter().enumerate() {
            let row = &self.chol[i * (i + 1) / 2..i * (i + 1) / 2 + i + 1];
            let s: f64 = row[..i].iter().zip(&z).map(|(a, b)| a * b).sum();
            z.push((bi - s) / row[i]);
        }
        z
    }

    /// Solves `Lᵀ z = b` with the packed factor.
    fn backward_solve(&self, b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut z = b.to_vec();
        for i in (0..n).rev() {
            let d = self.chol[i * (i + 1) / 2 + i];
            z[i] /= d;
            let zi = z[i];
            let row = &self.chol[i * (i + 1) / 2..i * (i + 1) / 2 + i];
            for (zj, lij) in z[..i].iter_mut().zip(row) {
                *zj -= lij * zi;
            }
        }
        z
    }

    /// `K⁻¹ y` on the normalised targets (the GP weights).
    pub fn weights(&self) -> Vec<f64> {
        let beta = self.forward_solve(&self.normalised_targets());
        self.backward_solve(&beta)
    }

    /// Posterior mean and variance at every candidate, in normalised units (O(N)).
    pub fn posterior_normalised(&self) -> (Vec<f64>, Vec<f64>) {
        let nm = self.normalisation();
        let inv_s = 1.0 / nm.scale;
        let mean = self
            .mean_a
            .iter()
            .zip(&self.mean_b)
            .map(|(a, b)| (a - nm.mean * b) * inv_s)
            .collect();
        let sf = self.kernel.hyper.signal_var;
        let var = self.vsq.iter().map(|s| (sf - s).max(0.0)).collect();
        (mean, var)
    }

    /// Posterior mean and standard deviation at every candidate, in raw target units.
    pub fn posterior(&self) -> Posterior {
        let nm = self.normalisation();
        let (mut mean, var) = self.posterior_normalised();
        for m in &mut mean {
            *m = nm.mean + nm.scale * *m;
        }
        let std = var.into_iter().map(|v| nm.scale * v.sqrt()).collect();
        Posterior { mean, std }
    }

    /// Posterior mean and variance (normalised units) at arbitrary points (O(n² per point)).
    pub fn predict_normalised(&self, points: &[[f64; 2]]) -> (Vec<f64>, Vec<f64>) {
        let beta = self.forward_solve(&self.normalised_targets());
        let sf = self.kernel.hyper.signal_var;
        let mut mean = Vec::with_capacity(points.len());
        let mut var = Vec::with_capacity(points.len());
        for p in points {
            let k: Vec<f64> = self.xs.iter().map(|x| self.kernel.eval(*x, *p)).collect();
            let w = self.forward_solve(&k);
            mean.push(w.iter().zip(&beta).map(|(a, b)| a * b).sum());
            var.push((sf - w.iter().map(|a| a * a).sum::<f64>()).max(0.0));
        }
        (mean, var)
    }

    /// Squared distances between observed inputs (row-major n × n), for fitting.
    pub(crate) fn input_dist2(&self) -> Vec<f64> {
        let n = self.xs.len();
        let mut d = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                d[i * n + j] = dist2(self.xs[i], self.xs[j]);
            }
        }
        d
    }
}

/// `a·b`.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `y += a·x`.
#[inline]
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}
