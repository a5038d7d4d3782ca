//! Sampler-side glue shared by the sampler plugins: observation bookkeeping, candidate sets,
//! the `gp` config table, the GP surrogate on stiffness (N/m) and per-cell estimates.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seebelow_sdk::check::{self, positive, positive_bounds as bounds};
use seebelow_sdk::stats::median;
use seebelow_sdk::{
    CellEstimate, GridInfo, GridView, ModelValue, Observation, PluginError, PluginResult, Proposal,
};
use serde::{Deserialize, Serialize};

use crate::acquisition::prob_above;
use crate::fit::{FitOptions, HyperBounds, log_marginal_likelihood};
use crate::gp::{Candidates, Gp, Normalisation, Posterior, PriorMean, TargetScale};
use crate::kernel::{Hyper, KernelKind};

/// Default contrast of a tumor reading over healthy tissue's (`stiffness_contrast`): 10 %
/// above it, several times the spread of the simulator's healthy readings over one ROI
/// (±1.5 %) and below the contrast of the weakest tumor readings at a rim (≈ 1.15).
pub const DEFAULT_STIFFNESS_CONTRAST: f64 = 1.1;

/// A tumor reading stands this many spreads of healthy tissue's readings above their median,
/// whatever the contrast: noise is not a tumor.
pub const HEALTHY_SPREAD_Z: f64 = 3.0;

/// How a sampler tells a tumor reading from healthy tissue: a reading (N/m) is above the
/// threshold when it exceeds `absolute` and, with a `contrast`, both `contrast × k_h` and
/// `k_h + 3 s_h`, where `k_h` and `s_h` are the median and spread (1.4826 × MAD, at least the
/// standard deviation in a small class) of the trial's healthy readings so far
/// ([`healthy_readings`]).
///
/// A stiff inclusion only stiffens the tissue over it, so healthy tissue's level is the
/// lowest cluster of readings, and a contrast over it carries from one phantom, fat thickness
/// or modulus to the next where a fixed k_thres does not: healthy tissue under 10 mm of fat
/// reads ≈ 377 N/m, above the 325 N/m that separated the 15 mm phantom's classes.
/// `absolute` (0 = none) is the paper's fixed k_thres, for reproductions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffnessThreshold {
    /// Fixed threshold (N/m); 0 for none.
    pub absolute: f64,
    /// Contrast over healthy tissue's readings (dimensionless, > 1); 0 for none.
    pub contrast: f64,
}

impl StiffnessThreshold {
    /// A fixed threshold (N/m) alone.
    pub fn absolute(k: f64) -> Self {
        StiffnessThreshold {
            absolute: k,
            contrast: 0.0,
        }
    }
    /// A contrast over healthy tissue's readings alone.
    pub fn relative(contrast: f64) -> Self {
        StiffnessThreshold {
            absolute: 0.0,
            contrast,
        }
    }
    /// Checks both parts, naming the config key of a bad one.
    pub fn validate(&self, absolute_key: &str, contrast_key: &str) -> PluginResult<()> {
        if !(self.absolute.is_finite() && self.absolute >= 0.0) {
            return Err(PluginError::config(
                absolute_key,
                format!(
                    "must be finite and ≥ 0 (N/m; 0 = none), got {}",
                    self.absolute
                ),
            ));
        }
        if !(self.contrast == 0.0 || (self.contrast.is_finite() && self.contrast > 1.0)) {
            return Err(PluginError::config(
                contrast_key,
                format!(
                    "must be > 1 (a ratio over healthy tissue's readings; 0 = none), got {}",
                    self.contrast
                ),
            ));
        }
        if self.absolute == 0.0 && self.contrast == 0.0 {
            return Err(PluginError::config(
                contrast_key,
                format!(
                    "is 0 and so is `{absolute_key}`: nothing would tell tumor from healthy \
                     (set either)"
                ),
            ));
        }
        Ok(())
    }
    /// The threshold (N/m) given the readings so far; `f64::MAX` (nothing is above) while a
    /// contrast alone has no reading to scale.
    pub fn value(&self, observations: &[Observation]) -> f64 {
        let mut relative = 0.0;
        if self.contrast > 0.0 {
            let mut k: Vec<f64> = observations
                .iter()
                .map(|o| o.stiffness)
                .filter(|k| k.is_finite() && *k > 0.0)
                .collect();
            k.sort_by(f64::total_cmp);
            let healthy = &k[..healthy_readings(&k, self.contrast)];
            if let Some((level, spread)) = level_and_spread(healthy) {
                relative = (self.contrast * level).max(level + HEALTHY_SPREAD_Z * spread);
            }
        }
        let t = self.absolute.max(relative);
        if t > 0.0 { t } else { f64::MAX }
    }
}

/// Readings from which a class's median absolute deviation alone is its spread; in smaller
/// classes it can be near 0 by chance, so the sample standard deviation bounds it from below.
pub const ROBUST_SPREAD_READINGS: usize = 8;

/// Median and spread of finite values: 1.4826 × the median absolute deviation (the standard
/// deviation of normal noise), at least the sample standard deviation in a class of fewer than
/// [`ROBUST_SPREAD_READINGS`]; `None` when empty.
fn level_and_spread(values: &[f64]) -> Option<(f64, f64)> {
    let level = median(values.iter().copied())?;
    let robust = 1.4826 * median(values.iter().map(|k| (k - level).abs()))?;
    let n = values.len();
    if n == 1 || n >= ROBUST_SPREAD_READINGS {
        return Some((level, robust));
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|k| (k - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    Some((level, robust.max(var.sqrt())))
}

/// Fewest readings a healthy class is told apart with: fewer have no spread to speak of.
pub const MIN_HEALTHY_READINGS: usize = 3;

/// How many of the sorted positive readings `k` (N/m, ascending) are healthy tissue's: the
/// lower class of the split that best separates two classes (largest between-class variance,
/// Otsu's criterion), when it holds at least [`MIN_HEALTHY_READINGS`] and the upper class's
/// softest reading stands above the lower class's threshold (`contrast` × its median and 3
/// spreads over it); otherwise all of them (one class: no tumor read yet, nothing but tumor,
/// or too few readings to tell).
pub fn healthy_readings(k: &[f64], contrast: f64) -> usize {
    let n = k.len();
    if n <= MIN_HEALTHY_READINGS {
        return n;
    }
    let total: f64 = k.iter().sum();
    let mut below = 0.0;
    let mut best = (0.0, n);
    for m in 1..n {
        below += k[m - 1];
        let (w0, w1) = (m as f64, (n - m) as f64);
        let gap = below / w0 - (total - below) / w1;
        let between = w0 * w1 * gap * gap;
        if between > best.0 {
            best = (between, m);
        }
    }
    let m = best.1;
    match level_and_spread(&k[..m]) {
        Some((level, spread))
            if m >= MIN_HEALTHY_READINGS
                && m < n
                && k[m] > (contrast * level).max(level + HEALTHY_SPREAD_Z * spread) =>
        {
            m
        }
        _ => n,
    }
}

impl Default for StiffnessThreshold {
    fn default() -> Self {
        StiffnessThreshold::relative(DEFAULT_STIFFNESS_CONTRAST)
    }
}

/// The `gp` table of every GP sampler's config: kernel, hyper-parameters and their fitting.
///
/// Targets are normalised as `(k − m)/s` with `m` the sample mean (or `prior_mean`) and
/// `s = max(sample std, min_scale)`; `signal_var` and `noise_var` are in those units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpConfig {
    /// Kernel family: `"matern52"` (default) or `"squared-exponential"`.
    pub kernel: KernelKind,
    /// Initial (or fixed) length scale ℓ (m). Default 0.004.
    pub length_scale: f64,
    /// Initial (or fixed) signal variance σf² (normalised units²). Default 1.0.
    pub signal_var: f64,
    /// Initial (or fixed) noise variance σn² (normalised units²). Default 0.01.
    pub noise_var: f64,
    /// Refit hyper-parameters every this many new observations; 0 keeps them fixed.
    /// Default 5.
    pub refit_every: u32,
    /// Starts of the multi-start likelihood maximisation. Default 3.
    pub restarts: u32,
    /// L-BFGS iterations per start. Default 40.
    pub max_iters: u32,
    /// Length-scale bounds for fitting (m). Default [0.001, 0.03].
    pub length_scale_bounds: [f64; 2],
    /// Signal-variance bounds for fitting (normalised units²). Default [0.1, 10].
    pub signal_var_bounds: [f64; 2],
    /// Noise-variance bounds for fitting (normalised units²). Default [1e-4, 0.5].
    pub noise_var_bounds: [f64; 2],
    /// Smallest target scale `s` (N/m), so a flat field is not blown up to unit variance.
    /// Default 100.
    pub min_scale: f64,
    /// Fixed prior mean of stiffness (N/m); absent means the sample mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prior_mean: Option<f64>,
}

impl Default for GpConfig {
    fn default() -> Self {
        GpConfig {
            kernel: KernelKind::Matern52,
            length_scale: 0.004,
            signal_var: 1.0,
            noise_var: 0.01,
            refit_every: 5,
            restarts: 3,
            max_iters: 40,
            length_scale_bounds: [0.001, 0.03],
            signal_var_bounds: [0.1, 10.0],
            noise_var_bounds: [1e-4, 0.5],
            min_scale: 100.0,
            prior_mean: None,
        }
    }
}

impl GpConfig {
    /// Checks every value; errors name the key as `{prefix}.{field}`.
    pub fn validate(&self, prefix: &str) -> PluginResult<()> {
        let k = |f: &str| {
            if prefix.is_empty() {
                f.to_string()
            } else {
                format!("{prefix}.{f}")
            }
        };
        positive(&k("length_scale"), self.length_scale, "m")?;
        positive(&k("signal_var"), self.signal_var, "normalised units²")?;
        positive(&k("noise_var"), self.noise_var, "normalised units²")?;
        positive(&k("min_scale"), self.min_scale, "N/m")?;
        bounds(&k("length_scale_bounds"), self.length_scale_bounds, "m")?;
        bounds(
            &k("signal_var_bounds"),
            self.signal_var_bounds,
            "normalised units²",
        )?;
        bounds(
            &k("noise_var_bounds"),
            self.noise_var_bounds,
            "normalised units²",
        )?;
        if self.restarts == 0 {
            return Err(PluginError::config(k("restarts"), "must be at least 1"));
        }
        if let Some(m) = self.prior_mean
            && !m.is_finite()
        {
            return Err(PluginError::config(
                k("prior_mean"),
                format!("must be finite (N/m), got {m}"),
            ));
        }
        Ok(())
    }
    /// The configured initial hyper-parameters.
    pub fn hyper(&self) -> Hyper {
        Hyper {
            signal_var: self.signal_var,
            length_scale: self.length_scale,
            noise_var: self.noise_var,
        }
    }
    /// The fitting options.
    pub fn fit_options(&self) -> FitOptions {
        FitOptions {
            bounds: HyperBounds {
                signal_var: self.signal_var_bounds,
                length_scale: self.length_scale_bounds,
                noise_var: self.noise_var_bounds,
            },
            restarts: self.restarts as usize,
            max_iters: self.max_iters as usize,
        }
    }
}

/// Checks a grid is well formed; with `need_valid`, that it has at least one valid cell
/// (`seebelow_sdk::check`'s sampler input checks).
pub fn validate_grid(grid: &GridView<'_>, need_valid: bool) -> PluginResult<()> {
    if need_valid {
        check::sampler_inputs(grid, &[])
    } else {
        check::grid_shape(grid)
    }
}

/// Observation bookkeeping: the observations so far, the grid they refer to, which cells
/// are visited and each cell's distance to the nearest palpation.
#[derive(Clone, Debug, Default)]
pub struct Tracker {
    obs: Vec<Observation>,
    info: Option<GridInfo>,
    valid: Vec<bool>,
    visited: Vec<bool>,
    nearest_d2: Vec<f64>,
    border_d2: Vec<f64>,
    marked: usize,
}

impl Tracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }
    /// Every observation so far, in order.
    pub fn observations(&self) -> &[Observation] {
        &self.obs
    }
    /// True once a grid has been seen.
    pub fn has_grid(&self) -> bool {
        self.info.is_some()
    }
    /// The grid's lattice geometry, once seen.
    pub fn info(&self) -> Option<GridInfo> {
        self.info
    }
    /// Whether cell `i` is valid (false before a grid was seen).
    pub fn is_valid(&self, i: usize) -> bool {
        self.valid.get(i).copied().unwrap_or(false)
    }
    /// Whether cell `i` has been palpated.
    pub fn is_visited(&self, i: usize) -> bool {
        self.visited.get(i).copied().unwrap_or(false)
    }
    /// Whether cell `i` is a candidate: valid and not yet palpated.
    pub fn is_candidate(&self, i: usize) -> bool {
        self.is_valid(i) && !self.is_visited(i)
    }
    /// Number of candidate cells.
    pub fn n_candidates(&self) -> usize {
        (0..self.valid.len())
            .filter(|&i| self.is_candidate(i))
            .count()
    }
    /// Squared distance (m²) from each cell to the nearest palpated cell (`inf` before any).
    pub fn nearest_d2(&self) -> &[f64] {
        &self.nearest_d2
    }

    /// Squared distance (m²) from each cell to the nearest point outside the ROI: the first
    /// lattice position off the grid or the nearest masked-out cell.
    pub fn border_d2(&self) -> &[f64] {
        &self.border_d2
    }

    fn compute_border(&mut self) {
        let Some(info) = self.info else { return };
        let (nu, nv) = (info.nu as usize, info.nv as usize);
        let xy = |i: usize| ((i % nu) as f64 * info.dx, (i / nu) as f64 * info.dy);
        // Masked-out cells next to a valid cell (the inner rim of the ROI's outside).
        let valid = &self.valid;
        let rim: Vec<(f64, f64)> = (0..valid.len())
            .filter(|&i| {
                !valid[i] && {
                    let (u, v) = (i % nu, i / nu);
                    (u > 0 && valid[i - 1])
                        || (u + 1 < nu && valid[i + 1])
                        || (v > 0 && valid[i - nu])
                        || (v + 1 < nv && valid[i + nu])
                }
            })
            .map(xy)
            .collect();
        self.border_d2 = (0..valid.len())
            .map(|i| {
                let (u, v) = (i % nu, i / nu);
                let edge = ((u + 1) as f64 * info.dx)
                    .min((nu - u) as f64 * info.dx)
                    .min((v + 1) as f64 * info.dy)
                    .min((nv - v) as f64 * info.dy);
                let (x, y) = xy(i);
                rim.iter()
                    .map(|(a, b)| (a - x) * (a - x) + (b - y) * (b - y))
                    .fold(edge * edge, f64::min)
            })
            .collect();
    }

    /// True once some observation exceeds `threshold` (N/m).
    pub fn any_above(&self, threshold: f64) -> bool {
        self.obs.iter().any(|o| o.stiffness > threshold)
    }

    /// The search-phase choice: the candidate farthest from every palpated cell and from the
    /// ROI's border (greedy maximin), ties broken by `tiebreak`.
    pub fn maximin_candidate(&self, tiebreak: &[f64]) -> Option<u32> {
        let score: Vec<f64> = self
            .nearest_d2
            .iter()
            .zip(&self.border_d2)
            .map(|(a, b)| a.min(*b))
            .collect();
        crate::acquisition::argmax_masked(&score, tiebreak, |i| self.is_candidate(i))
            .map(|i| i as u32)
    }

    /// Records an observation.
    pub fn observe(&mut self, o: &Observation) -> PluginResult<()> {
        check::observation(o)?;
        if let Some(info) = self.info
            && o.cell as usize >= info.len()
        {
            return Err(PluginError::input(format!(
                "observation at cell {} but the grid has {} cells",
                o.cell,
                info.len()
            )));
        }
        self.obs.push(*o);
        self.mark();
        Ok(())
    }

    fn mark(&mut self) {
        let Some(info) = self.info else { return };
        for o in &self.obs[self.marked..] {
            let c = o.cell as usize;
            self.visited[c] = true;
            let (u0, v0) = info.uv(o.cell);
            let (x0, y0) = (u0 as f64 * info.dx, v0 as f64 * info.dy);
            for (j, d) in self.nearest_d2.iter_mut().enumerate() {
                let (u, v) = info.uv(j as u32);
                let dx = u as f64 * info.dx - x0;
                let dy = v as f64 * info.dy - y0;
                *d = d.min(dx * dx + dy * dy);
            }
        }
        self.marked = self.obs.len();
    }

    /// Brings the tracker up to date with `grid` and the runtime's `history`; returns true
    /// when everything was reset (new grid or a history that does not extend what was seen),
    /// so derived state must be rebuilt from [`Self::observations`].
    pub fn sync(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<bool> {
        validate_grid(grid, false)?;
        let same_grid = self.info == Some(grid.info)
            && self.valid.len() == grid.cells.len()
            && self
                .valid
                .iter()
                .zip(grid.cells)
                .all(|(v, c)| *v == (c.valid != 0));
        let k = self.obs.len();
        let mut reset = !same_grid;
        let mut new_obs = self.obs.clone();
        if history.len() >= k && history[..k] == self.obs[..] {
            new_obs.extend_from_slice(&history[k..]);
        } else if history.len() < k && self.obs[..history.len()] == *history {
            // We were told more through `observe` than the history shows: keep ours.
        } else {
            new_obs = history.to_vec();
            reset = true;
        }
        for o in &new_obs {
            check::observation(o)?;
            if o.cell as usize >= grid.cells.len() {
                return Err(PluginError::input(format!(
                    "observation at cell {} but the grid has {} cells",
                    o.cell,
                    grid.cells.len()
                )));
            }
        }
        if reset {
            self.info = Some(grid.info);
            self.valid = grid.cells.iter().map(|c| c.valid != 0).collect();
            self.visited = vec![false; grid.cells.len()];
            self.nearest_d2 = vec![f64::INFINITY; grid.cells.len()];
            self.marked = 0;
            self.compute_border();
        }
        self.obs = new_obs;
        self.mark();
        Ok(reset)
    }

    /// A uniformly random candidate cell, or `None` when every valid cell is visited.
    pub fn random_candidate<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<u32> {
        let count = self.n_candidates();
        if count == 0 {
            return None;
        }
        let k = rng.random_range(0..count);
        (0..self.valid.len())
            .filter(|&i| self.is_candidate(i))
            .nth(k)
            .map(|i| i as u32)
    }
}

/// The model behind an estimate: its kernel, hyper-parameters, data and target normalisation
/// (a copy of the inputs and targets, O(n), so that its likelihood is computed only when
/// asked for).
#[derive(Clone, Debug, PartialEq)]
pub struct EstimateModel {
    /// The kernel family.
    pub kind: KernelKind,
    /// The hyper-parameters (σf², σn² in normalised units², ℓ in m).
    pub hyper: Hyper,
    /// The raw ↔ normalised stiffness map (N/m).
    pub normalisation: Normalisation,
    /// The observation inputs (plane coordinates, m).
    pub inputs: Vec<[f64; 2]>,
    /// The normalised targets, one per input.
    pub targets: Vec<f64>,
}

impl EstimateModel {
    /// What `gp` is: its kernel, hyper-parameters, data and normalisation.
    pub fn of(gp: &Gp) -> Self {
        let kernel = gp.kernel();
        EstimateModel {
            kind: kernel.kind,
            hyper: kernel.hyper,
            normalisation: gp.normalisation(),
            inputs: gp.inputs().to_vec(),
            targets: gp.normalised_targets(),
        }
    }
    /// Observations the model holds.
    pub fn observations(&self) -> usize {
        self.inputs.len()
    }
    /// Log marginal likelihood of the normalised targets at the hyper-parameters (O(n³));
    /// `None` when the covariance cannot be factored without jitter.
    pub fn log_marginal_likelihood(&self) -> Option<f64> {
        log_marginal_likelihood(self.kind, self.hyper, &self.inputs, &self.targets)
            .map(|(l, _)| l)
            .filter(|l| l.is_finite())
    }
    /// As a sampler's [`ModelValue`]s (`gp.length_scale_m` …, units in the names); values
    /// that are not finite are left out.
    pub fn values(&self) -> Vec<ModelValue> {
        let h = self.hyper;
        let nm = self.normalisation;
        let mut out = vec![
            ModelValue::new("gp.signal_var_normalised", h.signal_var),
            ModelValue::new("gp.length_scale_m", h.length_scale),
            ModelValue::new("gp.noise_var_normalised", h.noise_var),
        ];
        if let Some(l) = self.log_marginal_likelihood() {
            out.push(ModelValue::new("gp.log_marginal_likelihood", l));
        }
        out.push(ModelValue::new(
            "gp.observations",
            self.observations() as f64,
        ));
        out.push(ModelValue::new("gp.target_mean_n_per_m", nm.mean));
        out.push(ModelValue::new("gp.target_scale_n_per_m", nm.scale));
        out.retain(|v| v.value.is_finite());
        out
    }
}

/// A GP surrogate of stiffness (N/m) over a surface grid, kept in step with the observations.
#[derive(Clone, Debug)]
pub struct Surrogate {
    cfg: GpConfig,
    threshold: StiffnessThreshold,
    tracker: Tracker,
    gp: Option<Gp>,
    gp_n: usize,
    hyper: Hyper,
    last_fit_n: usize,
    generation: u64,
    estimate_model: Option<EstimateModel>,
}

impl Surrogate {
    /// A surrogate with a validated config and stiffness threshold.
    pub fn new(cfg: GpConfig, threshold: StiffnessThreshold) -> PluginResult<Self> {
        cfg.validate("gp")?;
        threshold.validate("stiffness_threshold", "stiffness_contrast")?;
        let hyper = cfg.hyper();
        Ok(Surrogate {
            cfg,
            threshold,
            tracker: Tracker::new(),
            gp: None,
            gp_n: 0,
            hyper,
            last_fit_n: 0,
            generation: 0,
            estimate_model: None,
        })
    }
    /// The config.
    pub fn config(&self) -> &GpConfig {
        &self.cfg
    }
    /// The stiffness threshold (N/m) given the observations so far
    /// ([`StiffnessThreshold::value`]).
    pub fn threshold(&self) -> f64 {
        self.threshold.value(&self.tracker.obs)
    }
    /// The observation tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }
    /// The GP, once a grid has been seen.
    pub fn gp(&self) -> Option<&Gp> {
        self.gp.as_ref()
    }
    /// The current hyper-parameters.
    pub fn hyper(&self) -> Hyper {
        self.hyper
    }
    /// Changes whenever the model is rebuilt or its hyper-parameters change.
    pub fn generation(&self) -> u64 {
        self.generation
    }
    /// The model the last [`Self::estimate`] used (the refitted copy when there was one, else
    /// the search's model); `None` before the first estimate, or when it had no grid cells.
    pub fn estimate_model(&self) -> Option<&EstimateModel> {
        self.estimate_model.as_ref()
    }

    fn gp_error(e: crate::error::GpError) -> PluginError {
        PluginError::new(format!("GP surrogate: {e}"))
    }

    fn apply_pending(&mut self) -> PluginResult<()> {
        let Some(gp) = &mut self.gp else {
            return Ok(());
        };
        for o in &self.tracker.obs[self.gp_n..] {
            gp.push_candidate(o.cell as usize, o.stiffness)
                .map_err(Self::gp_error)?;
        }
        self.gp_n = self.tracker.obs.len();
        Ok(())
    }

    /// Records an observation (incremental GP update when the grid is known).
    pub fn observe(&mut self, o: &Observation) -> PluginResult<()> {
        self.tracker.observe(o)?;
        self.apply_pending()
    }

    /// Brings the surrogate up to date with `grid` and `history`.
    pub fn sync(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<()> {
        let reset = self.tracker.sync(grid, history)?;
        if grid.cells.is_empty() {
            self.gp = None;
            self.gp_n = 0;
            return Ok(());
        }
        if reset || self.gp.is_none() {
            let info = grid.info;
            let gp = Gp::new(
                self.cfg.kernel,
                self.hyper,
                Candidates::Lattice {
                    nu: info.nu as usize,
                    nv: info.nv as usize,
                    dx: info.dx,
                    dy: info.dy,
                },
                match self.cfg.prior_mean {
                    Some(m) => PriorMean::Fixed(m),
                    None => PriorMean::SampleMean,
                },
                TargetScale::SampleStd {
                    min: self.cfg.min_scale,
                },
            )
            .map_err(Self::gp_error)?;
            self.gp = Some(gp);
            self.gp_n = 0;
            self.generation += 1;
        }
        self.apply_pending()
    }

    /// True when the observations span both classes (some above and some at or below the
    /// threshold): only then does the likelihood say anything about the length scale.
    pub fn informative(&self) -> bool {
        let (obs, h) = (&self.tracker.obs, self.threshold());
        obs.iter().any(|o| o.stiffness > h) && obs.iter().any(|o| o.stiffness <= h)
    }

    /// Refits the hyper-parameters when due (every `refit_every` new observations, once the
    /// data are [informative](Self::informative)); returns whether it refitted.
    pub fn maybe_refit(&mut self) -> PluginResult<bool> {
        let n = self.tracker.obs.len();
        let every = self.cfg.refit_every as usize;
        if every == 0 || n < 3 || n < self.last_fit_n + every || !self.informative() {
            return Ok(false);
        }
        self.refit()
    }

    /// Refits the hyper-parameters now; on a numerical failure keeps the previous ones.
    pub fn refit(&mut self) -> PluginResult<bool> {
        let opts = self.cfg.fit_options();
        let Some(gp) = &mut self.gp else {
            return Ok(false);
        };
        self.last_fit_n = self.tracker.obs.len();
        match gp.fit(&opts) {
            Ok(report) => {
                self.hyper = report.hyper;
                self.generation += 1;
                Ok(true)
            }
            Err(_) => {
                gp.set_hyper(self.hyper).map_err(Self::gp_error)?;
                Ok(false)
            }
        }
    }

    /// Posterior of stiffness at every cell (N/m); the prior when no grid has been seen.
    pub fn posterior(&self) -> Posterior {
        match &self.gp {
            Some(gp) => gp.posterior(),
            None => Posterior::default(),
        }
    }

    /// The candidate cell of largest `score(mean, std, best)` on normalised stiffness (each
    /// cell's posterior mean and std, the best observed value), ties broken by the larger
    /// std: the choice of an acquisition function such as expected improvement.
    pub fn argmax_normalised(&self, score: impl Fn(f64, f64, f64) -> f64) -> Option<u32> {
        let (mean, var, best) = self.posterior_normalised();
        let sigma: Vec<f64> = var.iter().map(|v| v.sqrt()).collect();
        let scores: Vec<f64> = mean
            .iter()
            .zip(&sigma)
            .map(|(m, sd)| score(*m, *sd, best))
            .collect();
        crate::acquisition::argmax_masked(&scores, &sigma, |i| self.tracker.is_candidate(i))
            .map(|i| i as u32)
    }

    /// Posterior mean and variance at every cell in normalised units, with the normalised
    /// best observed value (`−inf` before any observation).
    pub fn posterior_normalised(&self) -> (Vec<f64>, Vec<f64>, f64) {
        match &self.gp {
            Some(gp) => {
                let (m, v) = gp.posterior_normalised();
                let best = gp
                    .normalised_targets()
                    .into_iter()
                    .fold(f64::NEG_INFINITY, f64::max);
                (m, v, best)
            }
            None => (Vec::new(), Vec::new(), f64::NEG_INFINITY),
        }
    }

    /// Per-cell estimate: posterior mean and std (N/m) and `P(k > threshold)`, from the model
    /// refitted on every observation so far ([`Self::refitted`]) when observations arrived
    /// since the last fit; remembers that model ([`Self::estimate_model`]).
    pub fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.sync(grid, &[])?;
        let (post, model) = match (self.refitted(), &self.gp) {
            (Some(gp), _) => (gp.posterior(), Some(EstimateModel::of(&gp))),
            (None, Some(gp)) => (gp.posterior(), Some(EstimateModel::of(gp))),
            (None, None) => (Posterior::default(), None),
        };
        self.estimate_model = model;
        Ok(estimates_from(&post, self.threshold(), grid.cells.len()))
    }

    /// A copy of the GP with its hyper-parameters refitted on every observation, when fits are
    /// on (`refit_every > 0`), the data are [informative](Self::informative) and some arrived
    /// since the last fit; `None` otherwise or when the fit fails. The search keeps its own
    /// model and refit schedule: estimating never changes what the sampler proposes next.
    pub fn refitted(&self) -> Option<Gp> {
        let gp = self.gp.as_ref()?;
        let n = self.tracker.obs.len();
        let stale = n >= 3 && n != self.last_fit_n;
        if self.cfg.refit_every == 0 || !stale || !self.informative() {
            return None;
        }
        let mut fitted = gp.clone();
        fitted.fit(&self.cfg.fit_options()).ok()?;
        Some(fitted)
    }
}

/// Per-cell estimates from a posterior (N/m), `P(k > threshold)`; prior-free zeros if the
/// posterior is shorter than the grid.
pub fn estimates_from(post: &Posterior, threshold: f64, n: usize) -> Vec<CellEstimate> {
    (0..n)
        .map(|i| {
            let (mean, std) = (
                post.mean.get(i).copied().unwrap_or(0.0),
                post.std.get(i).copied().unwrap_or(0.0),
            );
            CellEstimate {
                mean,
                std,
                p_tumor: prob_above(mean, std, threshold),
            }
        })
        .collect()
}

/// The propose/observe/estimate skeleton every GP sampler shares: `n_initial` uniformly random
/// palpations (the same stream as the `random` sampler for the same seed), then the sampler's
/// acquisition over the candidate cells, with hyper-parameter refits when due.
#[derive(Clone, Debug)]
pub struct GpSamplerCore {
    /// The surrogate.
    pub surrogate: Surrogate,
    rng: ChaCha8Rng,
    n_initial: usize,
    search_phase: bool,
}

impl GpSamplerCore {
    /// A core with a validated GP config, stiffness threshold, initial design size,
    /// search-phase switch and seed.
    pub fn new(
        gp: GpConfig,
        threshold: StiffnessThreshold,
        n_initial: u32,
        search_phase: bool,
        seed: u64,
    ) -> PluginResult<Self> {
        Ok(GpSamplerCore {
            surrogate: Surrogate::new(gp, threshold)?,
            rng: ChaCha8Rng::seed_from_u64(seed),
            n_initial: n_initial as usize,
            search_phase,
        })
    }

    /// Records an observation.
    pub fn observe(&mut self, o: &Observation) -> PluginResult<()> {
        self.surrogate.observe(o)
    }

    /// Per-cell estimates (N/m, `P(k > threshold)`).
    pub fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.surrogate.estimate(grid)
    }

    /// The model behind the last estimate as a sampler's [`ModelValue`]s
    /// ([`EstimateModel::values`]); empty before the first estimate.
    pub fn model(&self) -> Vec<ModelValue> {
        self.surrogate
            .estimate_model()
            .map(|m| m.values())
            .unwrap_or_default()
    }

    /// The next cell: random during the initial design; then, with the search phase on and
    /// no reading above the threshold yet, the greedy maximin cell (farthest from palpations
    /// and from the ROI border, random ties); else `acquire`'s choice among the candidates
    /// (a random candidate if it declines). `Exhausted` when no candidate is left.
    pub fn propose(
        &mut self,
        grid: &GridView<'_>,
        history: &[Observation],
        acquire: impl FnOnce(&Surrogate) -> Option<u32>,
    ) -> PluginResult<Proposal> {
        validate_grid(grid, true)?;
        self.surrogate.sync(grid, history)?;
        let tracker = self.surrogate.tracker();
        if tracker.n_candidates() == 0 {
            return Ok(Proposal::Exhausted);
        }
        if tracker.observations().len() < self.n_initial {
            return Ok(tracker
                .random_candidate(&mut self.rng)
                .map_or(Proposal::Exhausted, Proposal::Cell));
        }
        if self.search_phase && !tracker.any_above(self.surrogate.threshold()) {
            let tiebreak: Vec<f64> = (0..grid.cells.len())
                .map(|_| self.rng.random::<f64>())
                .collect();
            if let Some(c) = self.surrogate.tracker().maximin_candidate(&tiebreak) {
                return Ok(Proposal::Cell(c));
            }
        }
        self.surrogate.maybe_refit()?;
        if let Some(c) = acquire(&self.surrogate)
            && self.surrogate.tracker().is_candidate(c as usize)
        {
            return Ok(Proposal::Cell(c));
        }
        Ok(self
            .surrogate
            .tracker()
            .random_candidate(&mut self.rng)
            .map_or(Proposal::Exhausted, Proposal::Cell))
    }
}

/// Defines a GP sampler's config struct: the sampler's own keys, then the keys every GP
/// sampler shares (`stiffness_threshold`, `stiffness_contrast`, `search_phase` and the `[gp]`
/// table, [`GpConfig`]), with `#[serde(deny_unknown_fields, default)]`, a `Default` from the
/// values given (the shared keys default to 0 N/m, [`DEFAULT_STIFFNESS_CONTRAST`], `true` and
/// [`GpConfig::default`]) and a `core(seed)`
/// method that validates the shared keys and builds the [`GpSamplerCore`].
///
/// Every GP sampler names its `n_initial` (random palpations before its rule takes over) and
/// its default first. One definition keeps the shared keys, their docs and their checks the
/// same in every sampler crate; `#[serde(flatten)]` would do it without a macro but loses the
/// position of a bad value (the host could no longer name its key). Used by
/// `plugins/{bo-ei,bo-ucb,lse,coverage,rl}`:
///
/// ```text
/// seebelow_gp::gp_sampler_config! {
///     /// Config of the `bo-ucb` sampler.
///     pub struct BoUcbConfig {
///         /// Random palpations before UCB takes over. Default 1.
///         n_initial: u32 = 1,
///         /// Exploration weight β (UCB = μ + √β σ, normalised units). Default 4.
///         pub beta: f64 = 4.0,
///     }
/// }
/// ```
#[macro_export]
macro_rules! gp_sampler_config {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $(#[$n_meta:meta])*
            n_initial: u32 = $n_initial:expr,
            $(
                $(#[$f_meta:meta])*
                pub $field:ident: $ty:ty = $default:expr,
            )*
        }
    ) => {
        $(#[$meta])*
        #[derive(
            Clone,
            Debug,
            PartialEq,
            ::seebelow_sdk::serde::Serialize,
            ::seebelow_sdk::serde::Deserialize,
        )]
        #[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
        pub struct $name {
            $(#[$n_meta])*
            pub n_initial: u32,
            $(
                $(#[$f_meta])*
                pub $field: $ty,
            )*
            /// Fixed stiffness threshold k_thres between healthy tissue and tumor (N/m), for
            /// the search phase and the estimates; 0 for none. Default 0.
            pub stiffness_threshold: f64,
            /// A reading is a tumor's when it exceeds this ratio over healthy tissue's readings
            /// (and their noise, and `stiffness_threshold`); 0 for none. Default 1.1.
            pub stiffness_contrast: f64,
            /// Until a reading exceeds the threshold, palpate the cell farthest from every
            /// palpated cell and from the ROI border (greedy maximin search) instead of the
            /// sampler's own rule, whose uncertainty term would otherwise favour the ROI's rim.
            /// Default true.
            pub search_phase: bool,
            /// The GP model.
            pub gp: $crate::sampling::GpConfig,
        }

        impl ::core::default::Default for $name {
            fn default() -> Self {
                Self {
                    n_initial: $n_initial,
                    $($field: $default,)*
                    stiffness_threshold: 0.0,
                    stiffness_contrast: $crate::sampling::DEFAULT_STIFFNESS_CONTRAST,
                    search_phase: true,
                    gp: $crate::sampling::GpConfig::default(),
                }
            }
        }

        impl $name {
            /// The stiffness threshold `stiffness_threshold` and `stiffness_contrast` set.
            pub fn threshold(&self) -> $crate::sampling::StiffnessThreshold {
                $crate::sampling::StiffnessThreshold {
                    absolute: self.stiffness_threshold,
                    contrast: self.stiffness_contrast,
                }
            }
            /// The GP skeleton these keys configure, seeded with `seed`; errors name the key
            /// (`gp.length_scale`, `stiffness_threshold`, …).
            pub fn core(
                &self,
                seed: u64,
            ) -> ::seebelow_sdk::PluginResult<$crate::sampling::GpSamplerCore> {
                $crate::sampling::GpSamplerCore::new(
                    self.gp.clone(),
                    self.threshold(),
                    self.n_initial,
                    self.search_phase,
                    seed,
                )
            }
        }
    };
}
