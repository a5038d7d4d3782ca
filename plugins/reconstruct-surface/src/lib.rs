//! The reconstructor plugin `surface-2.5d`: the tumor surface as a 2.5D triangle mesh of the
//! palpation points over the surface grid's plane.
//!
//! The points (tip-centre waypoints pressed against the tumor, base frame, m) are projected
//! into the grid's plane frame ([`GridInfo::frame`]), Delaunay-triangulated there with
//! [`seebelow_geometry::mesh::triangulate_height_field`], lifted back to their 3D positions,
//! filtered (3D edges longer than `max_edge_length_m`, triangles tilted more than
//! `max_tilt_rad` from the grid plane, slivers of collinear points) and optionally
//! Taubin-smoothed. The points are meshed as given: the runtime locates the tumor surface
//! before meshing, so no tip-to-tumor offset is applied here. Fewer than three points,
//! collinear points or points that leave no triangle give a vertex-only mesh (the points
//! themselves), so that a run with few hits still finishes.
//! See `docs/reconstruction.md`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use nalgebra::{UnitQuaternion, Vector3};
use seebelow_geometry::SurfaceMesh;
use seebelow_geometry::cloud::Orientation;
use seebelow_geometry::mesh::{MeshParams, taubin_smooth, triangulate_height_field};
use seebelow_sdk::{
    Context, GridInfo, Mesh, Plugin, PluginError, PluginResult, Reconstructor, Vec3,
};
use serde::{Deserialize, Serialize};

/// Triangles with `2·area < SLIVER_RATIO · longest_edge²` are dropped as degenerate.
const SLIVER_RATIO: f64 = 1e-6;

/// Config of `surface-2.5d` (SI units; every key optional, unknown keys rejected).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Surface25dConfig {
    /// Triangles with a 3D edge longer than this are dropped (m, > 0; default 0.008).
    pub max_edge_length_m: f64,
    /// Triangles tilted more than this from the grid plane are dropped (rad, in (0, π/2];
    /// default 1.4835 = 85°).
    pub max_tilt_rad: f64,
    /// Taubin smoothing iterations (0 = off, the default).
    pub smoothing_iterations: u32,
    /// Taubin shrinking factor λ (0 < λ < 1; default 0.5).
    pub taubin_lambda: f64,
    /// Taubin inflating factor μ (−1 < μ < −λ; default −0.53).
    pub taubin_mu: f64,
}

impl Default for Surface25dConfig {
    fn default() -> Self {
        Self {
            max_edge_length_m: 0.008,
            max_tilt_rad: 85f64.to_radians(),
            smoothing_iterations: 0,
            taubin_lambda: 0.5,
            taubin_mu: -0.53,
        }
    }
}

impl Surface25dConfig {
    /// Checks every key's range, naming the key on failure.
    pub fn validate(&self) -> PluginResult<()> {
        if !(self.max_edge_length_m.is_finite() && self.max_edge_length_m > 0.0) {
            return Err(PluginError::config(
                "max_edge_length_m",
                format!(
                    "max_edge_length_m must be a finite length > 0 m, got {}",
                    self.max_edge_length_m
                ),
            ));
        }
        if !(self.max_tilt_rad > 0.0 && self.max_tilt_rad <= std::f64::consts::FRAC_PI_2) {
            return Err(PluginError::config(
                "max_tilt_rad",
                format!(
                    "max_tilt_rad must be in (0, π/2] rad, got {}",
                    self.max_tilt_rad
                ),
            ));
        }
        if !(self.taubin_lambda > 0.0 && self.taubin_lambda < 1.0) {
            return Err(PluginError::config(
                "taubin_lambda",
                format!(
                    "taubin_lambda must be in (0, 1), got {}",
                    self.taubin_lambda
                ),
            ));
        }
        if !(self.taubin_mu > -1.0 && self.taubin_mu < -self.taubin_lambda) {
            return Err(PluginError::config(
                "taubin_mu",
                format!(
                    "taubin_mu must be in (-1, -taubin_lambda) = (-1, {}), got {}",
                    -self.taubin_lambda, self.taubin_mu
                ),
            ));
        }
        Ok(())
    }
}

/// Reconstructor: 2.5D Delaunay surface of the points over the grid plane.
#[derive(Debug)]
pub struct Surface25d {
    config: Surface25dConfig,
}

impl Surface25d {
    /// The config in use.
    pub fn config(&self) -> &Surface25dConfig {
        &self.config
    }
}

impl Plugin for Surface25d {
    type Config = Surface25dConfig;
    const NAME: &'static str = "surface-2.5d";
    const DESCRIPTION: &'static str = "2.5D Delaunay surface of the palpation points over the grid plane, long-edge filtered, optional smoothing";

    fn new(config: Self::Config, _ctx: &Context) -> PluginResult<Self> {
        config.validate()?;
        Ok(Self { config })
    }
}

impl Reconstructor for Surface25d {
    fn reconstruct(&mut self, points: &[Vec3], grid: &GridInfo) -> PluginResult<Mesh> {
        reconstruct_surface(points, grid, &self.config)
    }
}

/// Fails with a bad-input error naming the first non-finite point.
pub fn check_points(points: &[Vec3]) -> PluginResult<()> {
    match points.iter().position(|p| !p.is_finite()) {
        Some(i) => Err(PluginError::input(format!(
            "reconstruction point {i} is not finite: {:?}",
            points[i]
        ))),
        None => Ok(()),
    }
}

/// The grid plane frame: origin (m) and rotation (columns x, y, outward normal z).
pub fn plane_frame(grid: &GridInfo) -> PluginResult<(Vector3<f64>, UnitQuaternion<f64>)> {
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

/// The points as a vertex-only mesh (no triangles).
pub fn vertex_only(points: &[Vec3]) -> Mesh {
    Mesh {
        vertices: points.to_vec(),
        triangles: Vec::new(),
    }
}

/// The whole `surface-2.5d` reconstruction (see the crate docs); `config` must be valid.
pub fn reconstruct_surface(
    points: &[Vec3],
    grid: &GridInfo,
    config: &Surface25dConfig,
) -> PluginResult<Mesh> {
    check_points(points)?;
    let (origin, rot) = plane_frame(grid)?;
    let normal = rot * Vector3::z();
    let fallback = || vertex_only(points);
    if points.len() < 3 {
        return Ok(fallback());
    }
    // Flatten into the plane frame so the Delaunay triangulation is that of the plane
    // projection; each point carries its index through the mesher in its "normal" (the
    // mesher keeps one given normal per kept vertex).
    let flat: Vec<Vec3> = points
        .iter()
        .map(|p| {
            let l = rot.inverse_transform_vector(&(p.na() - origin));
            Vec3::new(l.x, l.y, 0.0)
        })
        .collect();
    let carriers: Vec<Vec3> = (0..points.len())
        .map(|i| Vec3::new(i as f64, 0.0, 0.0))
        .collect();
    let params = MeshParams {
        // In-plane edges are never longer than 3D ones: this pass loses no kept triangle.
        max_edge_length: config.max_edge_length_m,
        max_tilt: std::f64::consts::FRAC_PI_2,
        orientation: Orientation::Along(Vec3::Z),
    };
    let Ok(flat_mesh) = triangulate_height_field(&flat, Some(&carriers), &params) else {
        // Too few, coincident or collinear points, or no triangle short enough.
        return Ok(fallback());
    };
    let index: Vec<usize> = flat_mesh.normals.iter().map(|n| n.x as usize).collect();
    let max_e2 = config.max_edge_length_m * config.max_edge_length_m;
    let cos_tilt = config.max_tilt_rad.cos();
    let mut triangles = Vec::with_capacity(flat_mesh.triangles.len());
    for t in &flat_mesh.triangles {
        let mut t = t.map(|k| index[k as usize] as u32);
        let [a, b, c] = t.map(|i| points[i as usize].na());
        let longest2 = (b - a)
            .norm_squared()
            .max((c - b).norm_squared())
            .max((a - c).norm_squared());
        if longest2 > max_e2 {
            continue;
        }
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        // Slivers of (nearly) collinear points along the hull: twice the area under 1e-6 of
        // the longest edge squared (a right isosceles triangle has 0.5).
        if len <= SLIVER_RATIO * longest2 {
            continue;
        }
        let cos = n.dot(&normal) / len;
        if cos < 0.0 {
            t.swap(1, 2);
        }
        if cos.abs() < cos_tilt {
            continue;
        }
        triangles.push(t);
    }
    if triangles.is_empty() {
        return Ok(fallback());
    }
    let mut mesh = compact(points, &triangles);
    if config.smoothing_iterations > 0 {
        taubin_smooth(
            &mut mesh,
            config.smoothing_iterations,
            config.taubin_lambda,
            config.taubin_mu,
        )
        .map_err(|e| PluginError::config("taubin_mu", e.to_string()))?;
    }
    Ok(mesh.to_mesh())
}

/// The mesh of the referenced points only, triangles renumbered, with vertex normals.
fn compact(points: &[Vec3], triangles: &[[u32; 3]]) -> SurfaceMesh {
    let mut remap = vec![u32::MAX; points.len()];
    let mut vertices = Vec::new();
    let mut out = Vec::with_capacity(triangles.len());
    for t in triangles {
        out.push(t.map(|i| {
            let i = i as usize;
            if remap[i] == u32::MAX {
                remap[i] = vertices.len() as u32;
                vertices.push(points[i]);
            }
            remap[i]
        }));
    }
    let mut mesh = SurfaceMesh {
        vertices,
        normals: Vec::new(),
        triangles: out,
    };
    mesh.recompute_normals();
    mesh
}

seebelow_sdk::export_plugins!(reconstructor: Surface25d);
