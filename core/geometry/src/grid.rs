//! The surface grid: a uniform (u, v) lattice in the ROI's own plane frame, lifted onto the
//! surface with Sibson's C1 natural-neighbour interpolation.
//!
//! The plane frame comes from PCA of the cropped surface: its z axis is the outward normal of
//! the best-fit plane, its x axis the ROI box's x axis projected into that plane. Cell (u, v)
//! lies above `frame · (u·dx, v·dy, 0)`; the lattice is centred on the cropped surface's
//! footprint in that plane. A cell whose lattice point falls outside the projected ROI mesh
//! is masked (`valid = 0`, point = lattice point, normal = frame z). Lengths in metres.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};
use seebelow_sdk::{Grid, GridCell, GridInfo, GridView, Pose, Quat, Vec3};
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

use crate::cloud::{Orientation, fit_plane};
use crate::error::{GeometryError, Result};
use crate::mesh::SurfaceMesh;
use crate::roi::OrientedBox;

/// Parameters of [`build_grid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridParams {
    /// Cell spacing along the frame's x axis (m).
    pub dx: f64,
    /// Cell spacing along the frame's y axis (m).
    pub dy: f64,
    /// Which way is outside (the frame's z axis follows it).
    pub orientation: Orientation,
}

impl Default for GridParams {
    fn default() -> Self {
        Self {
            dx: 0.002,
            dy: 0.002,
            orientation: Orientation::Along(Vec3::Z),
        }
    }
}

/// Height-field data at one ROI vertex, in the plane frame.
struct Node {
    pos: Point2<f64>,
    height: f64,
    grad: Vector2<f64>,
}

impl HasPosition for Node {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// The ROI plane frame: origin (m) and rotation whose columns are x, y, z (z outward).
pub fn plane_frame(
    roi_mesh: &SurfaceMesh,
    roi: &OrientedBox,
    orientation: Orientation,
) -> Result<(Vector3<f64>, Matrix3<f64>)> {
    let plane = fit_plane(&roi_mesh.vertices, "grid plane fit")?;
    let mut n = plane.normal;
    let mean_normal: Vector3<f64> = roi_mesh.normals.iter().map(|v| v.na()).sum();
    let reference = if mean_normal.norm() > 0.0 {
        mean_normal
    } else {
        match orientation {
            Orientation::Along(d) => d.na(),
            Orientation::TowardPoint(c) => c.na() - plane.centroid,
        }
    };
    if n.dot(&reference) < 0.0 {
        n = -n;
    }
    let [bx, by, _] = roi.axes();
    let mut x = bx - n * bx.dot(&n);
    if x.norm() < 1e-6 {
        x = by - n * by.dot(&n);
    }
    if x.norm() < 1e-6 {
        x = plane.major;
    }
    let x = x.normalize();
    let y = n.cross(&x);
    Ok((plane.centroid, Matrix3::from_columns(&[x, y, n])))
}

fn check_spacing(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::param(
            name,
            v,
            "grid spacing must be a finite number > 0",
        ))
    }
}

/// Most cells a surface grid may have (a resource bound: 1000 × 1000 lattice points).
pub const MAX_CELLS: usize = 1_000_000;

/// Builds the surface grid over a cropped ROI mesh (see the module docs).
pub fn build_grid(roi_mesh: &SurfaceMesh, roi: &OrientedBox, params: &GridParams) -> Result<Grid> {
    check_spacing("dx", params.dx)?;
    check_spacing("dy", params.dy)?;
    if roi_mesh.triangles.is_empty() {
        return Err(GeometryError::EmptyRoi { what: "triangles" });
    }
    if roi_mesh.normals.len() != roi_mesh.vertices.len() {
        return Err(GeometryError::LengthMismatch(format!(
            "{} normals for {} vertices",
            roi_mesh.normals.len(),
            roi_mesh.vertices.len()
        )));
    }
    let (c, r) = plane_frame(roi_mesh, roi, params.orientation)?;
    let rt = r.transpose();
    let local: Vec<Vector3<f64>> = roi_mesh
        .vertices
        .iter()
        .map(|v| rt * (v.na() - c))
        .collect();
    let (mut amin, mut amax, mut bmin, mut bmax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for l in &local {
        amin = amin.min(l.x);
        amax = amax.max(l.x);
        bmin = bmin.min(l.y);
        bmax = bmax.max(l.y);
    }
    let (ex, ey) = (amax - amin, bmax - bmin);
    if params.dx > ex {
        return Err(GeometryError::GridSpacingTooLarge {
            axis: "dx",
            spacing: params.dx,
            extent: ex,
        });
    }
    if params.dy > ey {
        return Err(GeometryError::GridSpacingTooLarge {
            axis: "dy",
            spacing: params.dy,
            extent: ey,
        });
    }
    let nu_f = (ex / params.dx + 1e-9).floor() + 1.0;
    let nv_f = (ey / params.dy + 1e-9).floor() + 1.0;
    if nu_f * nv_f > MAX_CELLS as f64 {
        return Err(GeometryError::param(
            "dx, dy",
            format!("{} x {} cells", nu_f, nv_f),
            format!("the grid would have more than {MAX_CELLS} cells"),
        ));
    }
    let (nu, nv) = (nu_f as u32, nv_f as u32);
    let ox = amin + 0.5 * (ex - (nu - 1) as f64 * params.dx);
    let oy = bmin + 0.5 * (ey - (nv - 1) as f64 * params.dy);

    // Coverage: lattice points inside a projected ROI triangle.
    let mut covered = vec![false; nu as usize * nv as usize];
    let to_cell = |l: &Vector3<f64>| Vector2::new((l.x - ox) / params.dx, (l.y - oy) / params.dy);
    for t in &roi_mesh.triangles {
        let [a, b, cc] = t.map(|i| to_cell(&local[i as usize]));
        let det = (b - a).perp(&(cc - a));
        if det.abs() < 1e-14 {
            continue;
        }
        let u0 = a.x.min(b.x).min(cc.x).ceil().max(0.0) as i64;
        let u1 = (a.x.max(b.x).max(cc.x).floor() as i64).min(nu as i64 - 1);
        let v0 = a.y.min(b.y).min(cc.y).ceil().max(0.0) as i64;
        let v1 = (a.y.max(b.y).max(cc.y).floor() as i64).min(nv as i64 - 1);
        for v in v0..=v1 {
            for u in u0..=u1 {
                let p = Vector2::new(u as f64, v as f64);
                let l1 = (b - p).perp(&(cc - p)) / det;
                let l2 = (cc - p).perp(&(a - p)) / det;
                let l3 = 1.0 - l1 - l2;
                let eps = -1e-9;
                if l1 >= eps && l2 >= eps && l3 >= eps {
                    covered[v as usize * nu as usize + u as usize] = true;
                }
            }
        }
    }

    // Sibson C1 interpolant of the height field with per-vertex gradients from the normals.
    let nodes: Vec<Node> = local
        .iter()
        .zip(&roi_mesh.normals)
        .map(|(l, n)| {
            let nl = rt * n.na();
            let nz = nl.z.max(0.05);
            Node {
                pos: Point2::new(l.x, l.y),
                height: l.z,
                grad: Vector2::new(-nl.x / nz, -nl.y / nz),
            }
        })
        .collect();
    let tri: DelaunayTriangulation<Node> =
        DelaunayTriangulation::bulk_load(nodes).map_err(|e| GeometryError::Numerical {
            stage: "grid triangulation",
            reason: format!("{e:?}"),
        })?;
    let nn = tri.natural_neighbor();
    let mut weights = Vec::new();
    let frame_rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let origin = c + r * Vector3::new(ox, oy, 0.0);
    let frame_z = Vec3::from(r.column(2).into_owned());
    let mut cells = Vec::with_capacity(covered.len());
    let mut n_valid = 0usize;
    for v in 0..nv {
        for u in 0..nu {
            let (a, b) = (ox + u as f64 * params.dx, oy + v as f64 * params.dy);
            let lattice = Vec3::from(
                origin + r * Vector3::new(u as f64 * params.dx, v as f64 * params.dy, 0.0),
            );
            let mut cell = GridCell {
                u,
                v,
                point: lattice,
                normal: frame_z,
                valid: 0,
            };
            if covered[(v * nu + u) as usize] {
                nn.get_weights(Point2::new(a, b), &mut weights);
                if let Some((h, g)) = sibson_c1(&tri, &weights, Vector2::new(a, b)) {
                    let nl = Vector3::new(-g.x, -g.y, 1.0).normalize();
                    cell.point = Vec3::from(c + r * Vector3::new(a, b, h));
                    cell.normal = Vec3::from(r * nl);
                    cell.valid = 1;
                    n_valid += 1;
                }
            }
            cells.push(cell);
        }
    }
    if n_valid == 0 {
        return Err(GeometryError::EmptyRoi { what: "grid cells" });
    }
    Ok(Grid {
        info: GridInfo {
            nu,
            nv,
            dx: params.dx,
            dy: params.dy,
            frame: Pose {
                position: Vec3::from(origin),
                orientation: Quat::from(frame_rot),
            },
        },
        cells,
    })
}

/// Sibson's C1 natural-neighbour blend (flatness 0.5) of heights with gradients, and the
/// natural-neighbour (C0) interpolation of the gradients; `None` outside the hull.
fn sibson_c1(
    tri: &DelaunayTriangulation<Node>,
    weights: &[(spade::handles::FixedVertexHandle, f64)],
    q: Vector2<f64>,
) -> Option<(f64, Vector2<f64>)> {
    if weights.is_empty() {
        return None;
    }
    let (mut sum_c0, mut sum_c1, mut sum_c1w, mut alpha, mut beta) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut grad = Vector2::zeros();
    for &(h, w) in weights {
        let vh = tri.vertex(h);
        let node = vh.data();
        let d = q - Vector2::new(node.pos.x, node.pos.y);
        let r2 = d.norm_squared();
        if r2 == 0.0 {
            return Some((node.height, node.grad));
        }
        let c1w = w / r2.sqrt();
        let zeta = node.height + d.dot(&node.grad);
        alpha += c1w * r2;
        beta += w * r2;
        sum_c1w += c1w;
        sum_c1 += zeta * c1w;
        sum_c0 += node.height * w;
        grad += node.grad * w;
    }
    alpha /= sum_c1w;
    sum_c1 /= sum_c1w;
    let h = (alpha * sum_c0 + beta * sum_c1) / (alpha + beta);
    (h.is_finite() && grad.iter().all(|g| g.is_finite())).then_some((h, grad))
}

/// Lookups on a surface grid: (u, v) to lattice point and cell, and back from 3D points.
pub trait GridExt {
    /// The borrowed grid.
    fn grid_view(&self) -> GridView<'_>;

    /// The lattice point of (u, v) in the base frame: `frame · (u·dx, v·dy, 0)` (m).
    fn lattice_point(&self, u: u32, v: u32) -> Vec3 {
        let g = self.grid_view().info;
        let f = g.frame;
        Vec3::from(
            f.position.na()
                + f.orientation.na() * Vector3::new(u as f64 * g.dx, v as f64 * g.dy, 0.0),
        )
    }

    /// The valid cell at (u, v): its surface point (m) and unit outward normal.
    fn point_normal(&self, u: u32, v: u32) -> Option<(Vec3, Vec3)> {
        let g = self.grid_view();
        let i = g.info.index(u, v)?;
        let c = g.cell(i)?;
        (c.valid != 0).then_some((c.point, c.normal))
    }

    /// A base-frame point in plane-frame coordinates (m): x, y in the lattice plane, z above it.
    fn to_plane(&self, p: Vec3) -> Vec3 {
        let f = self.grid_view().info.frame;
        Vec3::from(
            f.orientation
                .na()
                .inverse_transform_vector(&(p.na() - f.position.na())),
        )
    }

    /// The linear index of the valid cell whose surface point is nearest to `p` (m).
    fn nearest_cell(&self, p: Vec3) -> Option<u32> {
        let g = self.grid_view();
        if !p.is_finite() || g.info.dx <= 0.0 || g.info.dy <= 0.0 {
            return None;
        }
        let l = self.to_plane(p);
        let u = (l.x / g.info.dx)
            .round()
            .clamp(0.0, g.info.nu.saturating_sub(1) as f64) as u32;
        let v = (l.y / g.info.dy)
            .round()
            .clamp(0.0, g.info.nv.saturating_sub(1) as f64) as u32;
        let d2 = |c: &GridCell| (c.point.na() - p.na()).norm_squared();
        // Search rings around the projected cell; stop once a ring's distance bound exceeds the best.
        let mut best: Option<(u32, f64)> = None;
        let max_ring = g.info.nu.max(g.info.nv);
        let spacing = g.info.dx.min(g.info.dy);
        for ring in 0..=max_ring {
            if let Some((_, bd)) = best {
                let bound = (ring as f64 - 1.0).max(0.0) * spacing;
                if bound * bound > bd {
                    break;
                }
            }
            let (r, ui, vi) = (ring as i64, u as i64, v as i64);
            for dv in -r..=r {
                for du in -r..=r {
                    if du.abs() != r && dv.abs() != r {
                        continue;
                    }
                    let (cu, cv) = (ui + du, vi + dv);
                    if cu < 0 || cv < 0 || cu >= g.info.nu as i64 || cv >= g.info.nv as i64 {
                        continue;
                    }
                    let idx = cv as u32 * g.info.nu + cu as u32;
                    if let Some(c) = g.cell(idx)
                        && c.valid != 0
                    {
                        let d = d2(c);
                        if best.is_none_or(|(_, bd)| d < bd) {
                            best = Some((idx, d));
                        }
                    }
                }
            }
        }
        best.map(|(i, _)| i)
    }
}

impl GridExt for Grid {
    fn grid_view(&self) -> GridView<'_> {
        self.view()
    }
}

impl GridExt for GridView<'_> {
    fn grid_view(&self) -> GridView<'_> {
        *self
    }
}
