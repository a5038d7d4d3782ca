//! Per-cell features the `rl` policy scores: computed from the GP posterior of stiffness and
//! the palpation history, each bounded (mostly in [0, 1]) and independent of the grid's size,
//! so one policy transfers across grids and ROI shapes.
//!
//! Distances are in units of the contour-following footprint radius ρ (m) and saturate at
//! 2ρ (they are divided by 2ρ), so "far" means "two footprints or more".

use seebelow_gp::acquisition::{ln_prob_above, prob_above};
use seebelow_gp::sampling::Surrogate;
use seebelow_sdk::{GridInfo, Observation};

/// Scale of the `mean` feature (N/m): `tanh((μ − k_thres)/MEAN_SCALE)`.
pub const MEAN_SCALE: f64 = 200.0;
/// Floor of `ln P + ln novelty` in the `ln_coverage` feature.
pub const LN_FLOOR: f64 = -30.0;

/// One feature of a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Feature {
    /// Constant 1 (matters only for the hidden layer of an MLP policy).
    Bias,
    /// `P(k > k_thres) = Φ((μ − k_thres)/σ)` at the cell.
    PTumor,
    /// Mean `P(tumor)` over the valid cells within ρ of the cell (itself included): high
    /// inside a probable tumor, about ½ at its edge.
    PNeighbourhood,
    /// `tanh((μ − k_thres)/200 N/m)`.
    Mean,
    /// Posterior std relative to the prior's, `σ'/σf` in normalised units, in [0, 1].
    Std,
    /// Distance to the nearest palpated cell, `min(d, 2ρ)/2ρ` (1 before any palpation).
    DPalpated,
    /// Distance to the nearest hit (reading above the threshold), `min(d, 2ρ)/2ρ` (1 before any).
    DHit,
    /// Distance to the nearest point outside the ROI, `min(d, 2ρ)/2ρ`.
    DBorder,
    /// Fraction of the valid cells within ρ of the cell that lie within ρ of a hit.
    HitCover,
    /// The `coverage` acquisition `P · min(1, d_palpated/ρ)`.
    PNovelty,
    /// `(max(ln P + ln min(1, d_palpated/ρ), −30) + 30)/30`: the `coverage` sampler's log
    /// score mapped to [0, 1] (a policy with weight 1 here and 0 elsewhere ranks like it).
    LnCoverage,
    /// `P · min(1, d_hit/ρ)`: probable tumor not yet covered by a hit's footprint.
    PHitNovelty,
    /// `4 P (1 − P)`: 1 on the estimated tumor edge, 0 where the class is certain.
    Edge,
}

impl Feature {
    /// Every feature, in the canonical order.
    pub const ALL: [Feature; 13] = [
        Feature::Bias,
        Feature::PTumor,
        Feature::PNeighbourhood,
        Feature::Mean,
        Feature::Std,
        Feature::DPalpated,
        Feature::DHit,
        Feature::DBorder,
        Feature::HitCover,
        Feature::PNovelty,
        Feature::LnCoverage,
        Feature::PHitNovelty,
        Feature::Edge,
    ];
    /// Number of features.
    pub const COUNT: usize = Self::ALL.len();

    /// The feature's name in weights files.
    pub fn name(self) -> &'static str {
        match self {
            Feature::Bias => "bias",
            Feature::PTumor => "p_tumor",
            Feature::PNeighbourhood => "p_neighbourhood",
            Feature::Mean => "mean",
            Feature::Std => "std",
            Feature::DPalpated => "d_palpated",
            Feature::DHit => "d_hit",
            Feature::DBorder => "d_border",
            Feature::HitCover => "hit_cover",
            Feature::PNovelty => "p_novelty",
            Feature::LnCoverage => "ln_coverage",
            Feature::PHitNovelty => "p_hit_novelty",
            Feature::Edge => "edge",
        }
    }

    /// The feature of a name, if any.
    pub fn from_name(name: &str) -> Option<Feature> {
        Self::ALL.iter().copied().find(|f| f.name() == name)
    }

    /// Position in [`Feature::ALL`] (the column in a [`FeatureMatrix`]).
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Everything the features are computed from, in plain arrays over the grid's cells
/// (row-major in v, like `GridView::cells`).
#[derive(Clone, Debug)]
pub struct FeatureInputs<'a> {
    /// Lattice geometry (cell spacing in m).
    pub info: GridInfo,
    /// Whether each cell is inside the ROI.
    pub valid: &'a [bool],
    /// Posterior mean of stiffness (N/m).
    pub mean: &'a [f64],
    /// Posterior standard deviation of stiffness (N/m).
    pub std: &'a [f64],
    /// Posterior std relative to the prior std, in [0, 1].
    pub rel_std: &'a [f64],
    /// Squared distance to the nearest point outside the ROI (m²).
    pub border_d2: &'a [f64],
    /// Every observation so far.
    pub observations: &'a [Observation],
    /// Stiffness threshold (N/m).
    pub threshold: f64,
    /// Contour-following footprint radius ρ (m).
    pub rho: f64,
}

/// Features of every cell: `cells × Feature::COUNT`, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMatrix {
    /// Row-major values.
    pub values: Vec<f64>,
    /// Number of cells (rows).
    pub cells: usize,
}

impl FeatureMatrix {
    /// The features of cell `i`, in [`Feature::ALL`] order.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.values[i * Feature::COUNT..(i + 1) * Feature::COUNT]
    }
    /// One feature of cell `i`.
    pub fn get(&self, i: usize, f: Feature) -> f64 {
        self.values[i * Feature::COUNT + f.index()]
    }
}

fn saturate(d: f64, rho: f64) -> f64 {
    if d.is_finite() {
        (d / (2.0 * rho)).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// Computes every cell's features. Arrays shorter than the grid count as missing (posterior
/// mean 0 N/m, std 0, relative std 1, border distance infinite).
pub fn compute(inp: &FeatureInputs<'_>) -> FeatureMatrix {
    let info = inp.info;
    let n = info.len();
    let (nu, nv) = (info.nu as usize, info.nv as usize);
    let xy = |i: usize| ((i % nu) as f64 * info.dx, (i / nu) as f64 * info.dy);
    let rho = inp.rho;
    let at = |a: &[f64], i: usize, d: f64| a.get(i).copied().unwrap_or(d);
    let valid = |i: usize| inp.valid.get(i).copied().unwrap_or(false);

    // Nearest palpation and nearest hit, per cell (m).
    let obs_xy: Vec<((f64, f64), bool)> = inp
        .observations
        .iter()
        .filter(|o| (o.cell as usize) < n)
        .map(|o| (xy(o.cell as usize), o.stiffness > inp.threshold))
        .collect();
    let mut d_pal = vec![f64::INFINITY; n];
    let mut d_hit = vec![f64::INFINITY; n];
    for (i, (dp, dh)) in d_pal.iter_mut().zip(d_hit.iter_mut()).enumerate() {
        let (x, y) = xy(i);
        for &((a, b), hit) in &obs_xy {
            let d = ((a - x).powi(2) + (b - y).powi(2)).sqrt();
            *dp = dp.min(d);
            if hit {
                *dh = dh.min(d);
            }
        }
    }
    let p: Vec<f64> = (0..n)
        .map(|i| prob_above(at(inp.mean, i, 0.0), at(inp.std, i, 0.0), inp.threshold))
        .collect();
    // Lattice offsets within ρ (the footprint disc).
    let ru = if info.dx > 0.0 {
        (rho / info.dx).floor() as i64
    } else {
        0
    };
    let rv = if info.dy > 0.0 {
        (rho / info.dy).floor() as i64
    } else {
        0
    };
    let mut disc = Vec::new();
    for dv in -rv..=rv {
        for du in -ru..=ru {
            let (ex, ey) = (du as f64 * info.dx, dv as f64 * info.dy);
            if ex * ex + ey * ey <= rho * rho * (1.0 + 1e-9) {
                disc.push((du, dv));
            }
        }
    }
    let covered: Vec<bool> = d_hit.iter().map(|d| *d <= rho * (1.0 + 1e-9)).collect();
    let mut values = Vec::with_capacity(n * Feature::COUNT);
    for i in 0..n {
        let (u, v) = ((i % nu) as i64, (i / nu) as i64);
        let (mut count, mut p_sum, mut cov) = (0usize, 0.0, 0usize);
        for &(du, dv) in &disc {
            let (a, b) = (u + du, v + dv);
            if a < 0 || b < 0 || a >= nu as i64 || b >= nv as i64 {
                continue;
            }
            let j = b as usize * nu + a as usize;
            if !valid(j) {
                continue;
            }
            count += 1;
            p_sum += p[j];
            cov += usize::from(covered[j]);
        }
        let (p_nb, hit_cover) = if count > 0 {
            (p_sum / count as f64, cov as f64 / count as f64)
        } else {
            (p[i], 0.0)
        };
        let mean = at(inp.mean, i, 0.0);
        let sd = at(inp.std, i, 0.0);
        let novelty = if d_pal[i].is_finite() {
            (d_pal[i] / rho).min(1.0)
        } else {
            1.0
        };
        let hit_novelty = if d_hit[i].is_finite() {
            (d_hit[i] / rho).min(1.0)
        } else {
            1.0
        };
        let ln_cov = (ln_prob_above(mean, sd, inp.threshold) + novelty.ln()).max(LN_FLOOR);
        let border = at(inp.border_d2, i, f64::INFINITY).sqrt();
        let row = [
            1.0,
            p[i],
            p_nb,
            ((mean - inp.threshold) / MEAN_SCALE).tanh(),
            at(inp.rel_std, i, 1.0).clamp(0.0, 1.0),
            saturate(d_pal[i], rho),
            saturate(d_hit[i], rho),
            saturate(border, rho),
            hit_cover,
            p[i] * novelty,
            (ln_cov - LN_FLOOR) / -LN_FLOOR,
            p[i] * hit_novelty,
            4.0 * p[i] * (1.0 - p[i]),
        ];
        debug_assert_eq!(row.len(), Feature::COUNT);
        values.extend(row.iter().map(|x| if x.is_finite() { *x } else { 0.0 }));
    }
    FeatureMatrix { values, cells: n }
}

/// The features of every cell of the surrogate's current grid (empty before a grid).
pub fn from_surrogate(s: &Surrogate, rho: f64) -> FeatureMatrix {
    let t = s.tracker();
    let Some(info) = t.info() else {
        return FeatureMatrix {
            values: Vec::new(),
            cells: 0,
        };
    };
    let n = info.len();
    let valid: Vec<bool> = (0..n).map(|i| t.is_valid(i)).collect();
    let post = s.posterior();
    let (_, var_n, _) = s.posterior_normalised();
    let sf = s.hyper().signal_var.max(1e-300).sqrt();
    let rel_std: Vec<f64> = var_n.iter().map(|v| v.max(0.0).sqrt() / sf).collect();
    compute(&FeatureInputs {
        info,
        valid: &valid,
        mean: &post.mean,
        std: &post.std,
        rel_std: &rel_std,
        border_d2: t.border_d2(),
        observations: t.observations(),
        threshold: s.threshold(),
        rho,
    })
}
