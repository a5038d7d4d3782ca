//! The surgeon's region of interest: an oriented box, and cropping a mesh to it.
//!
//! Lengths in metres, angles in radians.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use seebelow_sdk::{Quat, Vec3};

use crate::error::{GeometryError, Result};
use crate::mesh::{SurfaceMesh, compact};

/// An oriented box: centre, half-extents along its own axes, and its rotation in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrientedBox {
    /// Centre (m, base frame).
    pub center: Vector3<f64>,
    /// Half-extents along the box's x, y, z axes (m).
    pub half_extents: Vector3<f64>,
    /// Rotation from box frame to base frame.
    pub rotation: UnitQuaternion<f64>,
}

impl OrientedBox {
    /// A box from centre (m), half-extents (m, all > 0) and a rotation.
    pub fn new(center: Vec3, half_extents: Vec3, rotation: Quat) -> Result<Self> {
        if !center.is_finite() {
            return Err(GeometryError::param(
                "roi.center",
                format!("{center:?}"),
                "must be finite",
            ));
        }
        if !(half_extents.is_finite()
            && half_extents.x > 0.0
            && half_extents.y > 0.0
            && half_extents.z > 0.0)
        {
            return Err(GeometryError::param(
                "roi.half_extents",
                format!("{half_extents:?}"),
                "every half-extent must be a finite number > 0",
            ));
        }
        let q = nalgebra::Quaternion::new(rotation.w, rotation.x, rotation.y, rotation.z);
        if !(rotation.is_finite() && q.norm() > 1e-9) {
            return Err(GeometryError::param(
                "roi.quaternion",
                format!("{rotation:?}"),
                "must be a finite, non-zero quaternion [w, x, y, z]",
            ));
        }
        Ok(Self {
            center: center.na(),
            half_extents: half_extents.na(),
            rotation: UnitQuaternion::from_quaternion(q),
        })
    }

    /// An axis-aligned box.
    pub fn axis_aligned(center: Vec3, half_extents: Vec3) -> Result<Self> {
        Self::new(center, half_extents, Quat::IDENTITY)
    }

    /// A box rotated by roll, pitch, yaw (rad, ZYX: `R = Rz(yaw)·Ry(pitch)·Rx(roll)`).
    pub fn from_rpy(center: Vec3, half_extents: Vec3, rpy: Vec3) -> Result<Self> {
        if !rpy.is_finite() {
            return Err(GeometryError::param(
                "roi.rpy",
                format!("{rpy:?}"),
                "must be finite",
            ));
        }
        let q = UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z);
        Self::new(center, half_extents, Quat::from(q))
    }

    /// The paper's form: a box from its eight corner points, in any order.
    ///
    /// The corners must be those of a rectangular box to within 1 % of its diagonal. The box's
    /// z axis is the edge direction closest to the base z axis (pointing up), its x axis the
    /// remaining edge closest to the base x axis (pointing along +x).
    pub fn from_corners(corners: &[Vec3]) -> Result<Self> {
        if corners.len() != 8 {
            return Err(GeometryError::InvalidCorners(format!(
                "expected 8 corner points, got {}",
                corners.len()
            )));
        }
        if let Some(i) = corners.iter().position(|c| !c.is_finite()) {
            return Err(GeometryError::InvalidCorners(format!(
                "corner {i} is not finite"
            )));
        }
        let pts: Vec<Vector3<f64>> = corners.iter().map(|c| c.na()).collect();
        let center = pts.iter().sum::<Vector3<f64>>() / 8.0;
        let diag = pts.iter().map(|p| (p - center).norm()).fold(0.0, f64::max) * 2.0;
        if diag <= 1e-9 {
            return Err(GeometryError::InvalidCorners("the corners coincide".into()));
        }
        let tol = 0.01 * diag;
        // The three edges from corner 0: the most nearly perpendicular triple of vectors to
        // the other corners (a box's face and space diagonals are never perpendicular triples).
        let v: Vec<Vector3<f64>> = (1..8).map(|i| pts[i] - pts[0]).collect();
        if let Some(i) = v.iter().position(|d| d.norm() <= tol) {
            return Err(GeometryError::InvalidCorners(format!(
                "corner {} nearly coincides with corner 0",
                i + 1
            )));
        }
        let cos = |a: &Vector3<f64>, b: &Vector3<f64>| (a.dot(b) / (a.norm() * b.norm())).abs();
        let mut best: Option<([usize; 3], f64)> = None;
        for a in 0..7 {
            for b in a + 1..7 {
                for c in b + 1..7 {
                    let worst = cos(&v[a], &v[b])
                        .max(cos(&v[a], &v[c]))
                        .max(cos(&v[b], &v[c]));
                    if best.is_none_or(|(_, w)| worst < w) {
                        best = Some(([a, b, c], worst));
                    }
                }
            }
        }
        let Some((triple, worst)) = best else {
            return Err(GeometryError::InvalidCorners("no edges found".into()));
        };
        if worst > 0.01 {
            return Err(GeometryError::InvalidCorners(format!(
                "no three edges at corner 0 are perpendicular (best angle off by {:.2}°)",
                90.0 - worst.clamp(0.0, 1.0).acos().to_degrees()
            )));
        }
        let e = triple.map(|i| v[i]);
        // Every corner must be corner 0 plus a distinct subset of the edges.
        let mut used = [false; 8];
        for mask in 0..8u32 {
            let expected = pts[0]
                + (0..3)
                    .filter(|k| mask & (1 << k) != 0)
                    .map(|k| e[k])
                    .sum::<Vector3<f64>>();
            let found = (0..8).find(|&i| !used[i] && (pts[i] - expected).norm() <= tol);
            match found {
                Some(i) => used[i] = true,
                None => {
                    return Err(GeometryError::InvalidCorners(format!(
                        "no corner near {:?}: the points are not the corners of a box",
                        expected.as_slice()
                    )));
                }
            }
        }
        // Axis assignment: z closest to base z, x closest to base x among the rest.
        let mut dirs: Vec<(Vector3<f64>, f64)> =
            e.iter().map(|v| (v.normalize(), v.norm())).collect();
        let zi = (0..3)
            .max_by(|&a, &b| dirs[a].0.z.abs().total_cmp(&dirs[b].0.z.abs()))
            .unwrap_or(2);
        let (mut z, lz) = dirs.remove(zi);
        if z.z < 0.0 {
            z = -z;
        }
        let xi = if dirs[0].0.x.abs() >= dirs[1].0.x.abs() {
            0
        } else {
            1
        };
        let (mut x, lx) = dirs[xi];
        if x.x < 0.0 {
            x = -x;
        }
        let (_, ly) = dirs[1 - xi];
        let y = z.cross(&x);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Ok(Self {
            center,
            half_extents: Vector3::new(lx, ly, lz) * 0.5,
            rotation: UnitQuaternion::from_rotation_matrix(&rot),
        })
    }

    /// The box's x, y, z axes in the base frame.
    pub fn axes(&self) -> [Vector3<f64>; 3] {
        let m = self.rotation.to_rotation_matrix();
        [
            m.matrix().column(0).into_owned(),
            m.matrix().column(1).into_owned(),
            m.matrix().column(2).into_owned(),
        ]
    }

    /// A point in box coordinates (m, relative to the centre along the box axes).
    pub fn to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(&(p - self.center))
    }

    /// True when `p` lies inside the box or on its boundary.
    pub fn contains(&self, p: Vec3) -> bool {
        let l = self.to_local(&p.na());
        l.x.abs() <= self.half_extents.x
            && l.y.abs() <= self.half_extents.y
            && l.z.abs() <= self.half_extents.z
    }

    /// The eight corners (base frame, m); corner `i` has sign pattern `(bit0, bit1, bit2)` on x, y, z.
    pub fn corners(&self) -> [Vec3; 8] {
        std::array::from_fn(|i| {
            let s = Vector3::new(
                if i & 1 != 0 { 1.0 } else { -1.0 },
                if i & 2 != 0 { 1.0 } else { -1.0 },
                if i & 4 != 0 { 1.0 } else { -1.0 },
            );
            Vec3::from(self.center + self.rotation * s.component_mul(&self.half_extents))
        })
    }
}

/// Which triangles survive [`crop_mesh`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CropMode {
    /// Keep a triangle when all three vertices are inside (the crop never leaves the box).
    #[default]
    AllVertices,
    /// Keep a triangle when its centroid is inside (a closer fit to the box's outline).
    Centroid,
}

/// Crops a mesh to the box; fails with [`GeometryError::EmptyRoi`] when nothing is inside.
pub fn crop_mesh(mesh: &SurfaceMesh, roi: &OrientedBox, mode: CropMode) -> Result<SurfaceMesh> {
    if mesh.vertices.is_empty() || !mesh.vertices.iter().any(|v| roi.contains(*v)) {
        return Err(GeometryError::EmptyRoi { what: "points" });
    }
    let inside: Vec<bool> = mesh.vertices.iter().map(|v| roi.contains(*v)).collect();
    let kept: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .filter(|t| match mode {
            CropMode::AllVertices => t.iter().all(|&i| inside[i as usize]),
            CropMode::Centroid => {
                let c = t
                    .iter()
                    .map(|&i| mesh.vertices[i as usize].na())
                    .sum::<Vector3<f64>>()
                    / 3.0;
                roi.contains(Vec3::from(c))
            }
        })
        .copied()
        .collect();
    if kept.is_empty() {
        return Err(GeometryError::EmptyRoi { what: "triangles" });
    }
    let normals = (mesh.normals.len() == mesh.vertices.len()).then_some(&mesh.normals[..]);
    Ok(compact(&mesh.vertices, normals, &kept, None))
}
