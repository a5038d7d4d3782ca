//! The reconstructor plugin `gp-height`: the tumor surface as a Gaussian-process height field
//! over the surface grid's plane.
//!
//! The points (tip-centre waypoints, base frame, m) are expressed in the grid's plane frame
//! ([`GridInfo::frame`]); their height `h` above the plane is regressed on the plane
//! coordinates `(x, y)` with an exact GP ([`seebelow_gp::Gp`], hyper-parameters fitted by
//! maximum marginal likelihood on a subsample). The posterior mean is evaluated on a regular
//! lattice of spacing `lattice_spacing_m` restricted to the points' footprint (nodes within
//! `footprint_radius_m` of a point and inside the points' convex hull grown by
//! `hull_margin_m`, in the plane: a concave-ish hull), the lattice is triangulated (two triangles
//! per full cell, one per cell with three nodes) and lifted back to the base frame. The points
//! are fitted as given: the runtime locates the tumor surface before meshing, so no
//! tip-to-tumor offset is applied here. Fewer than three points or collinear points give a
//! vertex-only mesh (the points themselves). See `docs/reconstruction.md`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{UnitQuaternion, Vector3};
use seebelow_geometry::cloud::fit_plane;
use seebelow_gp::{
    Candidates, FitOptions, Gp, GpError, Hyper, HyperBounds, KernelKind, PriorMean, TargetScale,
};
use seebelow_sdk::check::{positive, positive_bounds as bounds};
use seebelow_sdk::{
    Context, GridInfo, Mesh, Plugin, PluginError, PluginResult, Reconstructor, Vec3,
};
use serde::{Deserialize, Serialize};

/// Config of `gp-height` (SI units; every key optional, unknown keys rejected).
///
/// Heights are normalised as `(h − mean)/s` with `s = max(sample std, min_scale_m)`;
/// `signal_var` and `noise_var` are in those units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpHeightConfig {
    /// Lattice spacing in the grid plane (m, > 0; default 0.001).
    pub lattice_spacing_m: f64,
    /// Lattice nodes farther than this from every point (in the plane) are left out (m, > 0;
    /// default 0.003).
    pub footprint_radius_m: f64,
    /// Lattice nodes farther than this outside the points' convex hull (in the plane) are left
    /// out, so the surface is not extrapolated past the data (m, ≥ 0; default 0).
    pub hull_margin_m: f64,
    /// Largest lattice (nodes of the footprint's bounding box) accepted (default 250 000).
    pub max_nodes: usize,
    /// Points regressed at most; more are thinned by a fixed stride (default 1000).
    pub max_points: usize,
    /// Kernel family: `"matern52"` (default) or `"squared-exponential"`.
    pub kernel: KernelKind,
    /// Initial (or fixed) length scale ℓ (m; default 0.005).
    pub length_scale_m: f64,
    /// Initial (or fixed) signal variance σf² (normalised units²; default 1.0).
    pub signal_var: f64,
    /// Initial (or fixed) noise variance σn² (normalised units²; default 0.001).
    pub noise_var: f64,
    /// Fit the hyper-parameters by maximum marginal likelihood (default true).
    pub fit_hyper: bool,
    /// Points the fit uses at most (stride subsample; default 300).
    pub max_fit_points: usize,
    /// Starts of the likelihood maximisation (≥ 1; default 3).
    pub restarts: u32,
    /// L-BFGS iterations per start (default 40).
    pub max_iters: u32,
    /// Length-scale bounds for the fit (m; default [0.001, 0.05]).
    pub length_scale_bounds_m: [f64; 2],
    /// Signal-variance bounds for the fit (normalised units²; default [0.01, 100]).
    pub signal_var_bounds: [f64; 2],
    /// Noise-variance bounds for the fit (normalised units²; default [1e-6, 1]).
    pub noise_var_bounds: [f64; 2],
    /// Smallest height scale `s` (m, > 0; default 1e-4), so a flat patch is not blown up.
    pub min_scale_m: f64,
}

impl Default for GpHeightConfig {
    fn default() -> Self {
        Self {
            lattice_spacing_m: 0.001,
            footprint_radius_m: 0.003,
            hull_margin_m: 0.0,
            max_nodes: 250_000,
            max_points: 1000,
            kernel: KernelKind::Matern52,
            length_scale_m: 0.005,
            signal_var: 1.0,
            noise_var: 0.001,
            fit_hyper: true,
            max_fit_points: 300,
            restarts: 3,
            max_iters: 40,
            length_scale_bounds_m: [0.001, 0.05],
            signal_var_bounds: [0.01, 100.0],
            noise_var_bounds: [1e-6, 1.0],
            min_scale_m: 1e-4,
        }
    }
}

fn at_least_one(key: &str, value: usize) -> PluginResult<()> {
    if value >= 1 {
        Ok(())
    } else {
        Err(PluginError::config(
            key,
            format!("{key} must be at least 1"),
        ))
    }
}

impl GpHeightConfig {
    /// Checks every key's range, naming the key on failure.
    pub fn validate(&self) -> PluginResult<()> {
        positive("lattice_spacing_m", self.lattice_spacing_m, "m")?;
        positive("footprint_radius_m", self.footprint_radius_m, "m")?;
        if !(self.hull_margin_m.is_finite() && self.hull_margin_m >= 0.0) {
            return Err(PluginError::config(
                "hull_margin_m",
                format!(
                    "hull_margin_m must be a finite length >= 0 m, got {}",
                    self.hull_margin_m
                ),
            ));
        }
        at_least_one("max_nodes", self.max_nodes)?;
        if self.max_points < 3 {
            return Err(PluginError::config(
                "max_points",
                format!("max_points must be at least 3, got {}", self.max_points),
            ));
        }
        positive("length_scale_m", self.length_scale_m, "m")?;
        positive("signal_var", self.signal_var, "normalised units²")?;
        positive("noise_var", self.noise_var, "normalised units²")?;
        if self.max_fit_points < 2 {
            return Err(PluginError::config(
                "max_fit_points",
                format!(
                    "max_fit_points must be at least 2, got {}",
                    self.max_fit_points
                ),
            ));
        }
        at_least_one("restarts", self.restarts as usize)?;
        bounds("length_scale_bounds_m", self.length_scale_bounds_m, "m")?;
        bounds(
            "signal_var_bounds",
            self.signal_var_bounds,
            "normalised units²",
        )?;
        bounds(
            "noise_var_bounds",
            self.noise_var_bounds,
            "normalised units²",
        )?;
        positive("min_scale_m", self.min_scale_m, "m")?;
        Ok(())
    }

    fn hyper(&self) -> Hyper {
        Hyper {
            signal_var: self.signal_var,
            length_scale: self.length_scale_m,
            noise_var: self.noise_var,
        }
    }

    fn fit_options(&self) -> FitOptions {
        FitOptions {
            bounds: HyperBounds {
                signal_var: self.signal_var_bounds,
                length_scale: self.length_scale_bounds_m,
                noise_var: self.noise_var_bounds,
            },
            restarts: self.restarts as usize,
            max_iters: self.max_iters as usize,
        }
    }
}

/// Reconstructor: GP height field over the grid plane, triangulated on the footprint lattice.
#[derive(Debug)]
pub struct GpHeight {
    config: GpHeightConfig,
    last_hyper: Option<Hyper>,
}

impl GpHeight {
    /// The config in use.
    pub fn config(&self) -> &GpHeightConfig {
        &self.config
    }
    /// The hyper-parameters of the last fitted surface, if any.
    pub fn last_hyper(&self) -> Option<Hyper> {
        self.last_hyper
    }
}

impl Plugin for GpHeight {
    type Config = GpHeightConfig;
    const NAME: &'static str = "gp-height";
    const DESCRIPTION: &'static str = "Gaussian-process height field over the grid plane, evaluated and triangulated on a lattice over the points' footprint";

    fn new(config: Self::Config, _ctx: &Context) -> PluginResult<Self> {
        config.validate()?;
        Ok(Self {
            config,
            last_hyper: None,
        })
    }
}

impl Reconstructor for GpHeight {
    fn reconstruct(&mut self, points: &[Vec3], grid: &GridInfo) -> PluginResult<Mesh> {
        let out = reconstruct_height(points, grid, &self.config)?;
        self.last_hyper = out.hyper;
        Ok(out.mesh)
    }
}

/// What [`reconstruct_height`] produces.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightField {
    /// The surface (base frame, m); vertex-only for degenerate input.
    pub mesh: Mesh,
    /// The GP's hyper-parameters (`None` for degenerate input).
    pub hyper: Option<Hyper>,
}

fn check_points(points: &[Vec3]) -> PluginResult<()> {
    match points.iter().position(|p| !p.is_finite()) {
        Some(i) => Err(PluginError::input(format!(
            "reconstruction point {i} is not finite: {:?}",
            points[i]
        ))),
        None => Ok(()),
    }
}

fn plane_frame(grid: &GridInfo) -> PluginResult<(Vector3<f64>, UnitQuaternion<f64>)> {
    let f = grid.frame;
    let q = f.orientation;
    let norm2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    if !(f.is_finite() && norm2 > 1e-12) {
        return Err(PluginError::input(format!(
            "the grid's plane frame is not a finite pose with a non-zero quaternion: {f:?}"
        )));
    }
    Ok((f.position.na(), q.na()))
}

/// A convex polygon in the plane, counter-clockwise (m).
#[derive(Clone, Debug)]
struct ConvexHull {
    corners: Vec<[f64; 2]>,
}

impl ConvexHull {
    /// Andrew's monotone chain; collinear points on the hull are dropped.
    fn new(points: &[[f64; 2]]) -> Self {
        let mut p = points.to_vec();
        p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        p.dedup();
        if p.len() < 3 {
            return Self { corners: p };
        }
        let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
            (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
        };
        let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
        for pass in 0..2 {
            let start = hull.len();
            let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
                Box::new(p.iter())
            } else {
                Box::new(p.iter().rev())
            };
            for &q in iter {
                while hull.len() >= start + 2
                    && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
                {
                    hull.pop();
                }
                hull.push(q);
            }
            hull.pop();
        }
        Self { corners: hull }
    }

    /// True when `q` lies inside the hull or within `margin` (m) outside any edge's line.
    fn contains(&self, q: [f64; 2], margin: f64) -> bool {
        let n = self.corners.len();
        if n < 3 {
            return false;
        }
        (0..n).all(|k| {
            let a = self.corners[k];
            let b = self.corners[(k + 1) % n];
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let len = (ex * ex + ey * ey).sqrt();
            // Signed distance of q to the left of a→b (inside is positive).
            let side = (ex * (q[1] - a[1]) - ey * (q[0] - a[0])) / len;
            side >= -margin - 1e-12
        })
    }
}

fn gp_error(e: GpError) -> PluginError {
    PluginError::new(format!("GP height fit failed: {e}"))
}

/// Every `ceil(n / max)`-th element, so that at most `max` remain.
fn stride<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    let step = items.len().div_ceil(max.max(1)).max(1);
    items.iter().step_by(step).copied().collect()
}

/// The whole `gp-height` reconstruction (see the crate docs); `config` must be valid.
pub fn reconstruct_height(
    points: &[Vec3],
    grid: &GridInfo,
    config: &GpHeightConfig,
) -> PluginResult<HeightField> {
    check_points(points)?;
    let (origin, rot) = plane_frame(grid)?;
    let fallback = || HeightField {
        mesh: Mesh {
            vertices: points.to_vec(),
            triangles: Vec::new(),
        },
        hyper: None,
    };
    if points.len() < 3 {
        return Ok(fallback());
    }
    let local: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| rot.inverse_transform_vector(&(p.na() - origin)))
        .collect();
    // Collinear or coincident footprints span no surface.
    let flat: Vec<Vec3> = local.iter().map(|l| Vec3::new(l.x, l.y, 0.0)).collect();
    if fit_plane(&flat, "gp-height footprint").is_err() {
        return Ok(fallback());
    }

    // Footprint lattice: multiples of the spacing in the plane frame, within the footprint
    // radius of some point.
    let s = config.lattice_spacing_m;
    let fr = config.footprint_radius_m;
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for l in &local {
        xmin = xmin.min(l.x);
        xmax = xmax.max(l.x);
        ymin = ymin.min(l.y);
        ymax = ymax.max(l.y);
    }
    let i0 = ((xmin - fr) / s).floor();
    let j0 = ((ymin - fr) / s).floor();
    let ni = ((xmax + fr) / s).ceil() - i0 + 1.0;
    let nj = ((ymax + fr) / s).ceil() - j0 + 1.0;
    if ni * nj > config.max_nodes as f64 {
        return Err(PluginError::input(format!(
            "the points' footprint ({:.1} × {:.1} mm) needs {ni} × {nj} lattice nodes at \
             lattice_spacing_m = {s}, more than max_nodes = {}",
            (xmax - xmin) * 1e3,
            (ymax - ymin) * 1e3,
            config.max_nodes
        )));
    }
    let (ni, nj) = (ni as usize, nj as usize);
    let coords: Vec<[f64; 2]> = flat.iter().map(|p| [p.x, p.y]).collect();
    let tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(&coords)
        .map_err(|e| PluginError::new(format!("k-d tree construction failed: {e:?}")))?;
    let fr2 = fr * fr;
    let hull = ConvexHull::new(&coords);
    let mut node_of = vec![u32::MAX; ni * nj];
    let mut nodes: Vec<[f64; 2]> = Vec::new();
    for j in 0..nj {
        for i in 0..ni {
            let q = [(i0 + i as f64) * s, (j0 + j as f64) * s];
            let d2 = tree
                .query(&q)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute()
                .distance;
            if d2 <= fr2 && hull.contains(q, config.hull_margin_m) {
                node_of[j * ni + i] = nodes.len() as u32;
                nodes.push(q);
            }
        }
    }

    // Lattice triangles, counter-clockwise seen from +z of the plane frame (outward).
    let at = |i: usize, j: usize| node_of[j * ni + i];
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for j in 0..nj.saturating_sub(1) {
        for i in 0..ni.saturating_sub(1) {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            let has = |v: u32| v != u32::MAX;
            match (has(a), has(b), has(c), has(d)) {
                (true, true, true, true) => {
                    triangles.push([a, b, c]);
                    triangles.push([a, c, d]);
                }
                (true, true, true, false) => triangles.push([a, b, c]),
                (true, true, false, true) => triangles.push([a, b, d]),
                (true, false, true, true) => triangles.push([a, c, d]),
                (false, true, true, true) => triangles.push([b, c, d]),
                _ => {}
            }
        }
    }
    if triangles.is_empty() {
        return Ok(fallback());
    }
    // Keep only the nodes some triangle uses: they are the GP's candidates.
    let mut remap = vec![u32::MAX; nodes.len()];
    let mut used: Vec<[f64; 2]> = Vec::new();
    for t in &mut triangles {
        for v in t.iter_mut() {
            let k = *v as usize;
            if remap[k] == u32::MAX {
                remap[k] = used.len() as u32;
                used.push(nodes[k]);
            }
            *v = remap[k];
        }
    }

    // GP regression of height on plane position.
    let heights: Vec<([f64; 2], f64)> = local.iter().map(|l| ([l.x, l.y], l.z)).collect();
    let data = stride(&heights, config.max_points);
    let scale = TargetScale::SampleStd {
        min: config.min_scale_m,
    };
    let mut hyper = config.hyper();
    if config.fit_hyper {
        let fit_data = stride(&data, config.max_fit_points);
        let mut fit_gp = Gp::new(
            config.kernel,
            hyper,
            // One candidate: the model only fits here (an empty candidate set panics in
            // seebelow-gp's refactoring, `chunks_mut(0)`).
            Candidates::Points(vec![fit_data[0].0]),
            PriorMean::SampleMean,
            scale,
        )
        .map_err(gp_error)?;
        for (x, h) in &fit_data {
            fit_gp.push_point(*x, *h).map_err(gp_error)?;
        }
        hyper = fit_gp.fit(&config.fit_options()).map_err(gp_error)?.hyper;
    }
    let mut gp = Gp::new(
        config.kernel,
        hyper,
        Candidates::Points(used.clone()),
        PriorMean::SampleMean,
        scale,
    )
    .map_err(gp_error)?;
    for (x, h) in &data {
        gp.push_point(*x, *h).map_err(gp_error)?;
    }
    let mean = gp.posterior().mean;

    let vertices: Vec<Vec3> = used
        .iter()
        .zip(&mean)
        .map(|(xy, h)| Vec3::from(origin + rot * Vector3::new(xy[0], xy[1], *h)))
        .collect();
    Ok(HeightField {
        mesh: Mesh {
            vertices,
            triangles,
        },
        hyper: Some(hyper),
    })
}

seebelow_sdk::export_plugins!(reconstructor: GpHeight);
