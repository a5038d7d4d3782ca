//! Analytic test surfaces and a pinhole depth camera with a RealSense-D415-like noise model,
//! for tests and benchmarks that need scans with a known truth.
//!
//! Every surface is a height field `z = f(x, y)` in the base frame (m) with an exact normal.
//! The camera looks straight down (−z) from its position; depth noise is Gaussian along the
//! ray with the stereo model `σ(z) = z² · subpixel / (f · baseline)`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seebelow_sdk::{Mesh, Vec3};

use nalgebra::Vector3;

/// One Gaussian bump of a [`Surface::Bumps`] field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bump {
    /// Centre x (m).
    pub x: f64,
    /// Centre y (m).
    pub y: f64,
    /// Height (m, negative for a dent).
    pub amplitude: f64,
    /// Standard deviation of the Gaussian (m).
    pub sigma: f64,
}

/// An analytic height-field surface in the base frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Surface {
    /// `z = z0`.
    Plane {
        /// Height (m).
        z0: f64,
    },
    /// `z = z0 + sx·x + sy·y`.
    TiltedPlane {
        /// Height at the origin (m).
        z0: f64,
        /// Slope along x (dimensionless).
        sx: f64,
        /// Slope along y (dimensionless).
        sy: f64,
    },
    /// The top of a cylinder of radius `radius` with its axis along y: `z = top − R + √(R² − x²)`.
    Cylinder {
        /// Height of the crest (m).
        top: f64,
        /// Radius (m).
        radius: f64,
    },
    /// `z = z0 + Σ aᵢ·exp(−((x−xᵢ)² + (y−yᵢ)²) / 2σᵢ²)`.
    Bumps {
        /// Base height (m).
        z0: f64,
        /// The bumps.
        bumps: Vec<Bump>,
    },
}

impl Surface {
    /// A smooth field of four overlapping bumps and dents, 3–8 mm high, around the origin.
    pub fn bump_field(z0: f64) -> Self {
        Surface::Bumps {
            z0,
            bumps: vec![
                Bump {
                    x: 0.010,
                    y: 0.005,
                    amplitude: 0.008,
                    sigma: 0.015,
                },
                Bump {
                    x: -0.020,
                    y: -0.015,
                    amplitude: 0.005,
                    sigma: 0.012,
                },
                Bump {
                    x: -0.015,
                    y: 0.020,
                    amplitude: -0.004,
                    sigma: 0.010,
                },
                Bump {
                    x: 0.025,
                    y: -0.020,
                    amplitude: 0.003,
                    sigma: 0.020,
                },
            ],
        }
    }

    /// Height and gradient `(z, ∂z/∂x, ∂z/∂y)` at (x, y), `None` off the surface.
    pub fn eval(&self, x: f64, y: f64) -> Option<(f64, f64, f64)> {
        match self {
            Surface::Plane { z0 } => Some((*z0, 0.0, 0.0)),
            Surface::TiltedPlane { z0, sx, sy } => Some((z0 + sx * x + sy * y, *sx, *sy)),
            Surface::Cylinder { top, radius } => {
                let s = radius * radius - x * x;
                if s <= 0.0 {
                    return None;
                }
                let r = s.sqrt();
                Some((top - radius + r, -x / r, 0.0))
            }
            Surface::Bumps { z0, bumps } => {
                let (mut z, mut gx, mut gy) = (*z0, 0.0, 0.0);
                for b in bumps {
                    let (dx, dy) = (x - b.x, y - b.y);
                    let s2 = b.sigma * b.sigma;
                    let e = b.amplitude * (-(dx * dx + dy * dy) / (2.0 * s2)).exp();
                    z += e;
                    gx -= e * dx / s2;
                    gy -= e * dy / s2;
                }
                Some((z, gx, gy))
            }
        }
    }

    /// The unit upward normal at (x, y).
    pub fn normal_at(&self, x: f64, y: f64) -> Option<Vec3> {
        let (_, gx, gy) = self.eval(x, y)?;
        Some(Vec3::from(Vector3::new(-gx, -gy, 1.0).normalize()))
    }

    /// Signed distance (m, positive above) from `p` to the surface, and the unit normal at
    /// the closest point. Exact for planes and the cylinder; first-order in the distance for
    /// bumps (the errors measured here are far below a millimetre, where that is exact to
    /// well under a micrometre).
    pub fn distance(&self, p: Vec3) -> Option<(f64, Vec3)> {
        match self {
            Surface::Cylinder { top, radius } => {
                let zc = top - radius;
                let d = Vector3::new(p.x, 0.0, p.z - zc);
                let l = d.norm();
                (l > 0.0).then(|| (l - radius, Vec3::from(d / l)))
            }
            _ => {
                let (z, gx, gy) = self.eval(p.x, p.y)?;
                let n = Vector3::new(-gx, -gy, 1.0).normalize();
                Some(((p.z - z) * n.z, Vec3::from(n)))
            }
        }
    }
}

/// A pinhole depth camera looking straight down (−z), image x along base +x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthCamera {
    /// Optical centre (m, base frame).
    pub position: Vec3,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length (px).
    pub focal: f64,
}

impl DepthCamera {
    /// A D415-like depth stream: 1280 × 720 px, 1000 px focal length (≈ 65° × 40° field of
    /// view), `height` metres above the origin.
    pub fn d415(height: f64) -> Self {
        Self {
            position: Vec3::new(0.0, 0.0, height),
            width: 1280,
            height: 720,
            focal: 1000.0,
        }
    }
}

/// A D415-like depth error model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// Stereo matching error (px); σ(z) = z² · subpixel / (focal · baseline).
    pub subpixel: f64,
    /// Stereo baseline (m).
    pub baseline: f64,
    /// Fraction of pixels with no depth.
    pub dropout: f64,
    /// Fraction of pixels with a gross depth error ("flying pixels").
    pub outlier_fraction: f64,
    /// Largest gross depth error (m), uniform in ±this.
    pub outlier_range: f64,
}

impl NoiseModel {
    /// D415-like: 55 mm baseline, 0.15 px subpixel error (σ ≈ 0.7 mm at 0.5 m), 3 % dropouts,
    /// 0.05 % flying pixels up to ±30 mm.
    pub fn d415() -> Self {
        Self {
            subpixel: 0.15,
            baseline: 0.055,
            dropout: 0.03,
            outlier_fraction: 0.0005,
            outlier_range: 0.03,
        }
    }

    /// Depth noise standard deviation at depth `z` (m) for a camera of focal length `focal` (px).
    pub fn sigma(&self, z: f64, focal: f64) -> f64 {
        z * z * self.subpixel / (focal * self.baseline)
    }
}

/// What to scan and how.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanParams {
    /// The camera.
    pub camera: DepthCamera,
    /// Noise; `None` for an exact scan.
    pub noise: Option<NoiseModel>,
    /// Keep only points with |x| ≤ this.0 and |y| ≤ this.1 (m): the workspace crop.
    pub crop: (f64, f64),
    /// Seed of the noise.
    pub seed: u64,
}

/// Casts one ray per pixel at the surface and returns the hit points (m, base frame).
pub fn scan(surface: &Surface, params: &ScanParams) -> Vec<Vec3> {
    let cam = params.camera;
    let o = cam.position.na();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let unit = Normal::new(0.0, 1.0).ok();
    let (cx, cy) = (cam.width as f64 / 2.0, cam.height as f64 / 2.0);
    let z_ref = surface.eval(0.0, 0.0).map(|s| s.0).unwrap_or(0.0);
    let depth_ref = (o.z - z_ref).max(1e-3);
    let mut out = Vec::new();
    for j in 0..cam.height {
        for i in 0..cam.width {
            // Camera frame: x right (= base x), y down (= base −y), z forward (= base −z).
            let d = Vector3::new(
                (i as f64 + 0.5 - cx) / cam.focal,
                -(j as f64 + 0.5 - cy) / cam.focal,
                -1.0,
            );
            // Quick reject against the crop at the reference depth (with a margin).
            let px = o.x + d.x * depth_ref;
            let py = o.y + d.y * depth_ref;
            if px.abs() > params.crop.0 * 1.2 + 0.01 || py.abs() > params.crop.1 * 1.2 + 0.01 {
                continue;
            }
            let Some(t) = intersect(surface, &o, &d, depth_ref) else {
                continue;
            };
            let mut depth = t;
            if let Some(noise) = &params.noise {
                if rng.random::<f64>() < noise.dropout {
                    continue;
                }
                if let Some(n) = &unit {
                    depth += noise.sigma(depth, cam.focal) * n.sample(&mut rng);
                }
                if rng.random::<f64>() < noise.outlier_fraction {
                    depth += (rng.random::<f64>() * 2.0 - 1.0) * noise.outlier_range;
                }
            }
            let p = o + d * depth;
            if p.x.abs() <= params.crop.0 && p.y.abs() <= params.crop.1 {
                out.push(Vec3::from(p));
            }
        }
    }
    out
}

/// Newton's method on `g(t) = o_z + t·d_z − f(o_xy + t·d_xy)`, `t` the camera-frame depth.
fn intersect(surface: &Surface, o: &Vector3<f64>, d: &Vector3<f64>, t0: f64) -> Option<f64> {
    let mut t = t0;
    for _ in 0..60 {
        let p = o + d * t;
        let (z, gx, gy) = surface.eval(p.x, p.y)?;
        let g = p.z - z;
        let dg = d.z - gx * d.x - gy * d.y;
        if dg.abs() < 1e-12 {
            return None;
        }
        let step = g / dg;
        t -= step;
        if step.abs() < 1e-13 {
            return (t > 0.0).then_some(t);
        }
    }
    None
}

/// A triangulated spherical cap of radius `r` (m) around +z, from the apex down to polar angle
/// `max_polar` (rad), with `rings` × `sectors` quads; `place` maps each point, given relative to
/// the sphere's centre, to the frame of the returned mesh. Triangles wind outward.
pub fn spherical_cap(
    r: f64,
    max_polar: f64,
    rings: u32,
    sectors: u32,
    place: impl Fn(nalgebra::Vector3<f64>) -> Vec3,
) -> Mesh {
    let mut vertices = vec![place(nalgebra::Vector3::new(0.0, 0.0, r))];
    for i in 1..=rings {
        let polar = max_polar * i as f64 / rings as f64;
        for j in 0..sectors {
            let az = std::f64::consts::TAU * j as f64 / sectors as f64;
            vertices.push(place(
                r * nalgebra::Vector3::new(
                    polar.sin() * az.cos(),
                    polar.sin() * az.sin(),
                    polar.cos(),
                ),
            ));
        }
    }
    let id = |i: u32, j: u32| 1 + (i - 1) * sectors + j % sectors;
    let mut triangles = Vec::new();
    for j in 0..sectors {
        triangles.push([0, id(1, j), id(1, j + 1)]);
    }
    for i in 1..rings {
        for j in 0..sectors {
            triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh {
        vertices,
        triangles,
    }
}

/// A spherical tumor cap in a posed frame, palpated from above: the test scene shared by the
/// reconstructor tests. Lengths in m.
#[derive(Clone, Debug)]
pub struct CapScene {
    /// Sphere centre in the base frame (m).
    pub centre: Vector3<f64>,
    /// Orientation of the cap's frame (its z axis is the cap's axis).
    pub rot: nalgebra::UnitQuaternion<f64>,
    /// Sphere radius (m).
    pub radius: f64,
    /// Largest polar angle of the cap (rad).
    pub max_polar: f64,
}

impl CapScene {
    /// An upright cap of `radius` (m) up to polar angle `max_polar` (rad), centred at `centre`.
    pub fn upright(centre: Vector3<f64>, radius: f64, max_polar: f64) -> Self {
        CapScene {
            centre,
            rot: nalgebra::UnitQuaternion::identity(),
            radius,
            max_polar,
        }
    }
    /// A cap-frame point in the base frame.
    pub fn to_base(&self, local: Vector3<f64>) -> Vec3 {
        Vec3::from(self.centre + self.rot * local)
    }
    /// A 20 × 20 lattice of 2 mm in the cap's frame, origin at a corner 20 mm off the axis and
    /// 3 mm below the centre.
    pub fn grid(&self) -> seebelow_sdk::GridInfo {
        seebelow_sdk::GridInfo {
            nu: 20,
            nv: 20,
            dx: 0.002,
            dy: 0.002,
            frame: seebelow_sdk::Pose {
                position: self.to_base(Vector3::new(-0.02, -0.02, -0.003)),
                orientation: seebelow_sdk::Quat::from(self.rot),
            },
        }
    }
    /// The true cap as a fine mesh (24 rings × 96 sectors).
    pub fn cap(&self) -> Mesh {
        spherical_cap(self.radius, self.max_polar, 24, 96, |p| self.to_base(p))
    }
    /// `n` tip-centre points, uniform by area over the cap's directions, at radius
    /// `radius + offset` (m), with isotropic Gaussian noise of std `noise` (m); seeded.
    pub fn tip_points(&self, n: usize, offset: f64, noise: f64, seed: u64) -> Vec<Vec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let unit = Normal::new(0.0, 1.0).ok();
        let c0 = self.max_polar.cos();
        (0..n)
            .map(|_| {
                let cz = c0 + (1.0 - c0) * rng.random::<f64>();
                let s = (1.0 - cz * cz).sqrt();
                let az = std::f64::consts::TAU * rng.random::<f64>();
                let d = Vector3::new(s * az.cos(), s * az.sin(), cz);
                let mut g = || unit.map_or(0.0, |u| noise * u.sample(&mut rng));
                let e = Vector3::new(g(), g(), g());
                self.to_base((self.radius + offset) * d + e)
            })
            .collect()
    }
}
