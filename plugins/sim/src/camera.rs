//! The simulated depth camera (RealSense D415-like) looking at the phantom.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use seebelow_sdk::{Context, Plugin, PluginError, PluginResult, SceneSource, Vec3};

use crate::config::CameraConfig;
use crate::phantom::Phantom;
use crate::world::{SimWorld, world_from};

/// A pinhole depth camera ray-casting the phantom's top, sides and the table around it.
pub struct SimCamera {
    world: Arc<SimWorld>,
    cfg: CameraConfig,
    /// Camera → base rotation (columns: camera x right, y down, z forward).
    rot: Matrix3<f64>,
    origin: Vector3<f64>,
    rng: ChaCha8Rng,
}

impl SimCamera {
    fn validate(c: &CameraConfig) -> PluginResult<Matrix3<f64>> {
        let bad = |key: &str, msg: String| Err(PluginError::config(key, msg));
        if c.width == 0 || c.height == 0 {
            return bad("width", "the image must have at least one pixel".into());
        }
        for (key, v) in [("fx", c.fx), ("fy", c.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(
                    key,
                    format!("must be a finite focal length > 0 px, got {v}"),
                );
            }
        }
        if !(c.cx.is_finite() && c.cy.is_finite()) {
            return bad("cx", "the principal point must be finite".into());
        }
        if c.stride == 0 {
            return bad("stride", "must be ≥ 1".into());
        }
        if !(c.depth_noise.is_finite() && c.depth_noise >= 0.0) {
            return bad("depth_noise", "must be finite and ≥ 0 1/m".into());
        }
        if !(c.min_depth.is_finite() && c.min_depth >= 0.0 && c.max_depth > c.min_depth) {
            return bad("max_depth", "need 0 ≤ min_depth < max_depth".into());
        }
        for (key, p) in [("dropout", c.dropout), ("outlier", c.outlier)] {
            if !(0.0..=1.0).contains(&p) {
                return bad(key, format!("must be a probability in [0, 1], got {p}"));
            }
        }
        if !(c.outlier_range.is_finite() && c.outlier_range >= 0.0) {
            return bad("outlier_range", "must be finite and ≥ 0 m".into());
        }
        if !c.table_size.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return bad("table_size", "must be finite and ≥ 0 m".into());
        }
        let pos = Vector3::from(c.position);
        let at = Vector3::from(c.look_at);
        let up = Vector3::from(c.up);
        if !(pos
            .iter()
            .chain(at.iter())
            .chain(up.iter())
            .all(|v| v.is_finite()))
        {
            return bad("position", "position, look_at and up must be finite".into());
        }
        let z = at - pos;
        if z.norm() < 1e-9 {
            return bad("look_at", "must differ from position".into());
        }
        let z = z.normalize();
        // Image y points down, i.e. against `up` projected on the image plane.
        let y = -(up - z * up.dot(&z));
        if y.norm() < 1e-6 {
            return bad("up", "must not be parallel to the optical axis".into());
        }
        let y = y.normalize();
        let x = y.cross(&z);
        Ok(Matrix3::from_columns(&[x, y, z]))
    }

    /// Casts one ray (phantom frame); returns the hit distance along the unit direction.
    fn cast(p: &Phantom, table: [f64; 2], o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let [hx, hy] = p.half_size();
        let s = p.surface();
        let z_table = p.table_z();
        // Table plane (limited to its extent).
        let table_hit = if d.z < 0.0 {
            let t = (z_table - o.z) / d.z;
            let q = o + d * t;
            (t > 0.0 && q.x.abs() <= table[0] / 2.0 && q.y.abs() <= table[1] / 2.0).then_some(t)
        } else {
            None
        };
        // Interval where the ray's (x, y) lies over the footprint (2D slab test).
        let mut t0 = 0.0f64;
        let mut t1 = table_hit.unwrap_or(f64::INFINITY).min(1e3);
        for (oc, dc, h) in [(o.x, d.x, hx), (o.y, d.y, hy)] {
            if dc.abs() < 1e-15 {
                if oc.abs() > h {
                    return table_hit;
                }
            } else {
                let (a, b) = ((-h - oc) / dc, (h - oc) / dc);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return table_hit;
        }
        let f = |t: f64| {
            let q = o + d * t;
            q.z - s.eval(q.x, q.y).0
        };
        // Entering the footprint below the top surface: the ray meets a side wall.
        let f0 = f(t0);
        if f0 <= 0.0 {
            let z = o.z + d.z * t0;
            return if z >= z_table { Some(t0) } else { table_hit };
        }
        // Conservative marching: the height gap closes at most at |d_z| + L·|d_xy| per metre.
        let lip = s.slope_bound(hy);
        let rate = d.z.abs() + lip * (d.x * d.x + d.y * d.y).sqrt();
        let mut t = t0;
        let mut g = f0;
        for _ in 0..200 {
            if g < 1e-7 {
                return Some(t);
            }
            t += g / rate.max(1e-9);
            if t > t1 {
                return table_hit;
            }
            g = f(t);
        }
        Some(t)
    }
}

impl Plugin for SimCamera {
    type Config = CameraConfig;
    const NAME: &'static str = "sim-camera";
    const DESCRIPTION: &'static str = "Simulated RealSense-like depth camera over the sim phantom: pinhole, z²-growing noise, dropouts, outliers";

    fn new(cfg: CameraConfig, ctx: &Context) -> PluginResult<Self> {
        let rot = Self::validate(&cfg)?;
        let world = world_from(ctx, Self::NAME)?;
        Ok(Self {
            world,
            origin: Vector3::from(cfg.position),
            rot,
            cfg,
            rng: crate::rng(ctx.seed, crate::STREAM_CAMERA),
        })
    }
}

impl SceneSource for SimCamera {
    fn capture(&mut self) -> PluginResult<Vec<Vec3>> {
        let p = self.world.phantom();
        let c = &self.cfg;
        let o = p.to_phantom(&self.origin);
        let rot_ph = {
            // Camera → phantom rotation: base rotation followed by the inverse phantom yaw.
            let cols: Vec<Vector3<f64>> = (0..3)
                .map(|i| {
                    let b = self.rot.column(i).into_owned();
                    p.to_phantom(&(b + self.origin)) - o
                })
                .collect();
            Matrix3::from_columns(&cols)
        };
        let mut out = Vec::with_capacity(
            (c.width as usize / c.stride as usize + 1)
                * (c.height as usize / c.stride as usize + 1),
        );
        for v in (0..c.height).step_by(c.stride as usize) {
            for u in (0..c.width).step_by(c.stride as usize) {
                let ray_c = Vector3::new((u as f64 - c.cx) / c.fx, (v as f64 - c.cy) / c.fy, 1.0);
                let dir_c = ray_c.normalize();
                let d = rot_ph * dir_c;
                let Some(t) = Self::cast(p, c.table_size, &o, &d) else {
                    continue;
                };
                // Depth along the optical axis.
                let z = t * dir_c.z;
                if c.dropout > 0.0 && self.rng.random_bool(c.dropout) {
                    continue;
                }
                let n: f64 = StandardNormal.sample(&mut self.rng);
                let mut zn = z + c.depth_noise * z * z * n;
                if c.outlier > 0.0 && self.rng.random_bool(c.outlier) {
                    zn = z + self.rng.random_range(-1.0..=1.0) * c.outlier_range;
                }
                if !(zn >= c.min_depth && zn <= c.max_depth) {
                    continue;
                }
                let q = o + d * (zn / dir_c.z);
                out.push(Vec3::from(p.to_base(&q)));
            }
        }
        Ok(out)
    }
}
