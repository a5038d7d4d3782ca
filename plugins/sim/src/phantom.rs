//! The phantom: its geometry (top surface, layers, rigid tumors) and the contact model.
//!
//! Everything geometric is computed in the phantom frame (origin at the top surface's centre,
//! z up, rotated by `pose.yaw` about the base z axis) and converted at the boundary.

use nalgebra::{Point3, Vector3};
use seebelow_sdk::{Mesh, PluginError, PluginResult, Vec3};

use crate::config::{SurfaceKind, TissueModel, TumorConfig, TumorShape, WorldConfig};
use crate::continuum::{self, ForceTable, HertzLaw, Law, MAX_PRONY, Relaxation};
use crate::meshio::{self, TriMesh};
use crate::tissue::{Column, ColumnResponse};

/// Half-width of the smoothed corners of the layer-thickness clamps (m).
const SOFT_CORNER: f64 = 0.25e-3;
/// Indentation over which the normal damping ramps in (m).
const DAMPING_RAMP: f64 = 1e-3;

/// The top surface as a height function of the phantom frame's (x, y).
#[derive(Clone, Debug, PartialEq)]
pub struct Surface {
    kind: SurfaceKind,
    radius: f64,
    /// (cx, cy, amplitude, width) per bump.
    bumps: Vec<[f64; 4]>,
}

impl Surface {
    /// Height S and its gradient (∂S/∂x, ∂S/∂y) at (x, y) (m, m/m).
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> (f64, f64, f64) {
        match self.kind {
            SurfaceKind::Flat => (0.0, 0.0, 0.0),
            SurfaceKind::Cylinder => {
                let r = self.radius;
                let c = (r * r - y * y).max(1e-12).sqrt();
                (c - r, 0.0, -y / c)
            }
            SurfaceKind::Bumps => {
                let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
                for &[cx, cy, a, w] in &self.bumps {
                    let dx = x - cx;
                    let dy = y - cy;
                    let inv = 1.0 / (w * w);
                    let e = a * (-0.5 * (dx * dx + dy * dy) * inv).exp();
                    s += e;
                    sx -= e * dx * inv;
                    sy -= e * dy * inv;
                }
                (s, sx, sy)
            }
        }
    }

    /// An upper bound of S over the plane (m).
    pub fn max_height(&self) -> f64 {
        match self.kind {
            SurfaceKind::Bumps => self.bumps.iter().map(|b| b[2].max(0.0)).sum(),
            _ => 0.0,
        }
    }

    /// A lower bound of S over |y| ≤ `half_y` (m).
    pub fn min_height(&self, half_y: f64) -> f64 {
        match self.kind {
            SurfaceKind::Flat => 0.0,
            SurfaceKind::Cylinder => self.eval(0.0, half_y).0,
            SurfaceKind::Bumps => self.bumps.iter().map(|b| b[2].min(0.0)).sum(),
        }
    }

    /// A bound on |∇S| over |y| ≤ `half_y` (m/m).
    pub fn slope_bound(&self, half_y: f64) -> f64 {
        match self.kind {
            SurfaceKind::Flat => 0.0,
            SurfaceKind::Cylinder => {
                let (_, _, sy) = self.eval(0.0, half_y);
                sy.abs()
            }
            SurfaceKind::Bumps => self
                .bumps
                .iter()
                .map(|b| b[2].abs() / b[3] * (-0.5f64).exp())
                .sum(),
        }
    }
}

/// A tumor's geometry in its own frame (origin at the base centre on the muscle top).
#[derive(Clone, Debug, PartialEq)]
enum Shape {
    Ellipsoid {
        a: f64,
        b: f64,
        c: f64,
    },
    Crescent {
        r: f64,
        rc: f64,
        off: f64,
        h: f64,
        fillet: f64,
    },
    Mesh(TriMesh),
    Blob {
        r0: f64,
        a: [f64; 3],
        phi: [f64; 3],
        h: f64,
    },
}

/// Plan radius of a blob outline at polar angle `theta` (rad):
/// `r₀·(1 + Σₖ aₖ cos(kθ + φₖ))`, k = 2, 3, 4.
#[inline]
pub fn blob_radius(r0: f64, a: &[f64; 3], phi: &[f64; 3], theta: f64) -> f64 {
    let mut s = 1.0;
    for k in 0..3 {
        s += a[k] * ((k as f64 + 2.0) * theta + phi[k]).cos();
    }
    r0 * s
}

impl Shape {
    /// Height of the top surface above the base at local (x, y), `None` outside (analytic only).
    #[inline]
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        match *self {
            Shape::Ellipsoid { a, b, c } => {
                let q = 1.0 - (x / a).powi(2) - (y / b).powi(2);
                (q > 0.0).then(|| c * q.sqrt())
            }
            Shape::Crescent {
                r,
                rc,
                off,
                h,
                fillet,
            } => {
                let d = crescent_sdf(x, y, r, rc, off);
                if d <= 0.0 {
                    None
                } else if d >= fillet {
                    Some(h)
                } else {
                    let e = fillet - d;
                    Some(h - fillet + (fillet * fillet - e * e).max(0.0).sqrt())
                }
            }
            Shape::Blob { r0, a, phi, h } => {
                let rho = (x * x + y * y).sqrt();
                let r = blob_radius(r0, &a, &phi, y.atan2(x));
                let s = rho / r;
                (s < 1.0).then(|| h * (1.0 - s * s).sqrt())
            }
            Shape::Mesh(_) => None,
        }
    }

    /// A level function of the plan outline at local (x, y) (m): positive inside, zero on the
    /// outline, negative outside (analytic shapes; the crescent's is its signed distance).
    #[inline]
    fn level(&self, x: f64, y: f64) -> f64 {
        match *self {
            Shape::Ellipsoid { a, b, .. } => a.min(b) * (1.0 - (x / a).hypot(y / b)),
            Shape::Crescent { r, rc, off, .. } => crescent_sdf(x, y, r, rc, off),
            Shape::Blob { r0, a, phi, .. } => {
                blob_radius(r0, &a, &phi, y.atan2(x)) - (x * x + y * y).sqrt()
            }
            Shape::Mesh(_) => -1.0,
        }
    }

    /// Height of the top surface on the plan outline (m): the wall's height, 0 for a dome.
    fn rim_height(&self) -> f64 {
        match *self {
            Shape::Crescent { h, fillet, .. } => h - fillet,
            _ => 0.0,
        }
    }

    /// Local bounding box [xmin, xmax, ymin, ymax] (m).
    fn bbox(&self) -> [f64; 4] {
        match self {
            Shape::Ellipsoid { a, b, .. } => [-a, *a, -b, *b],
            Shape::Crescent { r, .. } => [-r, *r, -r, *r],
            Shape::Blob { r0, a, .. } => {
                let r = r0 * (1.0 + a.iter().map(|v| v.abs()).sum::<f64>());
                [-r, r, -r, r]
            }
            Shape::Mesh(m) => {
                let mut bb = [
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                ];
                for v in &m.vertices {
                    bb[0] = bb[0].min(v.x);
                    bb[1] = bb[1].max(v.x);
                    bb[2] = bb[2].min(v.y);
                    bb[3] = bb[3].max(v.y);
                }
                bb
            }
        }
    }

    /// Highest point above the base (m).
    fn max_height(&self) -> f64 {
        match self {
            Shape::Ellipsoid { c, .. } => *c,
            Shape::Crescent { h, .. } => *h,
            Shape::Blob { h, .. } => *h,
            Shape::Mesh(m) => m
                .vertices
                .iter()
                .map(|v| v.z)
                .fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// The exposed surface (above the base plane) in the local frame.
    fn exposed(&self) -> TriMesh {
        match self {
            Shape::Ellipsoid { a, b, c } => dome(*a, *b, *c, 24, 72),
            Shape::Crescent { r, .. } => {
                let step = 0.25e-3;
                outline_mesh(self, [-r, *r, -r, *r], step)
            }
            Shape::Blob { .. } => outline_mesh(self, self.bbox(), 0.25e-3),
            Shape::Mesh(m) => upper_envelope(m, self.bbox(), 0.1e-3),
        }
    }
}

/// The height of triangle `abc` over (x, y), when (x, y) lies in its plan (edges included).
#[inline]
fn lift(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>, x: f64, y: f64) -> Option<f64> {
    let det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
    if det.abs() < 1e-18 {
        return None;
    }
    let l1 = ((b.x - x) * (c.y - y) - (c.x - x) * (b.y - y)) / det;
    let l2 = ((c.x - x) * (a.y - y) - (a.x - x) * (c.y - y)) / det;
    let l3 = 1.0 - l1 - l2;
    (l1 >= -1e-9 && l2 >= -1e-9 && l3 >= -1e-9).then(|| l1 * a.z + l2 * b.z + l3 * c.z)
}

/// The surface of a closed mesh visible from above, clipped at the base plane: on a lattice of
/// `step` over `bb` (0.1 mm: the cells cut by the silhouette are left out, a strip of under one
/// step along the rim), the highest point of the mesh over each node (faces under an overhang and
/// walls seen edge-on are not part of it), meshed where all four corners of a cell are covered.
/// One connected height field with shared vertices, every triangle facing up.
fn upper_envelope(mesh: &TriMesh, bb: [f64; 4], step: f64) -> TriMesh {
    let g = Lattice::new(bb, step);
    let mut top = vec![f64::NEG_INFINITY; g.nx * g.ny];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        let xs = g.range(a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x), 0);
        for j in g.range(a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y), 1) {
            for i in xs.clone() {
                let (x, y) = g.node(i, j);
                if let Some(z) = lift(&a, &b, &c, x, y) {
                    let k = j * g.nx + i;
                    top[k] = top[k].max(z);
                }
            }
        }
    }
    let h: Vec<Option<f64>> = top.into_iter().map(|z| (z > 0.0).then_some(z)).collect();
    g.mesh(&h)
}

/// Signed distance (positive inside) to a crescent: a disk of radius `r` minus a disk of
/// radius `rc` centred at (`off`, 0).
#[inline]
fn crescent_sdf(x: f64, y: f64, r: f64, rc: f64, off: f64) -> f64 {
    let outer = r - (x * x + y * y).sqrt();
    let cut = ((x - off).powi(2) + y * y).sqrt() - rc;
    outer.min(cut)
}

/// A half-ellipsoid dome as a latitude–longitude mesh, outward oriented, base ring at z = 0.
fn dome(a: f64, b: f64, c: f64, n_lat: usize, n_lon: usize) -> TriMesh {
    let mut m = TriMesh::default();
    for i in 0..n_lat {
        let phi = std::f64::consts::FRAC_PI_2 * i as f64 / n_lat as f64;
        for j in 0..n_lon {
            let th = std::f64::consts::TAU * j as f64 / n_lon as f64;
            m.vertices.push(Point3::new(
                a * phi.cos() * th.cos(),
                b * phi.cos() * th.sin(),
                c * phi.sin(),
            ));
        }
    }
    m.vertices.push(Point3::new(0.0, 0.0, c));
    let apex = (m.vertices.len() - 1) as u32;
    let id = |i: usize, j: usize| (i * n_lon + j % n_lon) as u32;
    for i in 0..n_lat {
        for j in 0..n_lon {
            if i + 1 < n_lat {
                m.triangles.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
                m.triangles.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
            } else {
                m.triangles.push([id(i, j), id(i, j + 1), apex]);
            }
        }
    }
    m
}

/// The exposed surface of an analytic shape: its top as a height field over a lattice of
/// spacing `step` over `bb`, cut along the exact plan outline (marching squares: a cell the
/// outline crosses keeps its inside corners and the crossings on its edges, found by bisection
/// of [`Shape::level`]), and the vertical wall from the outline at [`Shape::rim_height`] down to
/// the base plane (none for a dome). Vertices are shared (a crossing belongs to the lattice
/// edge it lies on), the top faces up and the wall outward, so the mesh is consistently wound
/// and its area does not depend on how the lattice meets the outline.
fn outline_mesh(shape: &Shape, bb: [f64; 4], step: f64) -> TriMesh {
    let g = Lattice::new(bb, step);
    let (nx, ny) = (g.nx, g.ny);
    let level: Vec<f64> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (x, y) = g.node(i, j);
            shape.level(x, y)
        })
        .collect();
    let rim = shape.rim_height();
    let mut m = TriMesh::default();
    let mut node_id = vec![u32::MAX; nx * ny];
    // Crossings by lattice edge: (node, 0 = toward +x, 1 = toward +y) → (top, bottom) vertex.
    let mut cross = std::collections::HashMap::<(usize, u8), (u32, u32)>::new();
    let node = |m: &mut TriMesh, ids: &mut [u32], i: usize, j: usize| -> u32 {
        let k = j * nx + i;
        if ids[k] == u32::MAX {
            let (x, y) = g.node(i, j);
            let z = shape.height(x, y).unwrap_or(rim);
            m.vertices.push(Point3::new(x, y, z));
            ids[k] = (m.vertices.len() - 1) as u32;
        }
        ids[k]
    };
    let crossing = |m: &mut TriMesh,
                    cross: &mut std::collections::HashMap<(usize, u8), (u32, u32)>,
                    (i, j): (usize, usize),
                    dir: u8|
     -> u32 {
        let key = (j * nx + i, dir);
        if let Some(&(top, _)) = cross.get(&key) {
            return top;
        }
        let (x0, y0) = g.node(i, j);
        let (x1, y1) = if dir == 0 {
            g.node(i + 1, j)
        } else {
            g.node(i, j + 1)
        };
        // Bisection between the inside and the outside end.
        let (mut a, mut b) = (0.0, 1.0);
        let inside_at_0 = level[key.0] > 0.0;
        for _ in 0..40 {
            let t = 0.5 * (a + b);
            let inside = shape.level(x0 + t * (x1 - x0), y0 + t * (y1 - y0)) > 0.0;
            if inside == inside_at_0 {
                a = t;
            } else {
                b = t;
            }
        }
        let t = 0.5 * (a + b);
        let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
        m.vertices
            .push(Point3::new(x, y, shape.height(x, y).unwrap_or(rim)));
        let top = (m.vertices.len() - 1) as u32;
        let bottom = match rim > 0.0 {
            true => {
                m.vertices.push(Point3::new(x, y, 0.0));
                (m.vertices.len() - 1) as u32
            }
            false => top,
        };
        cross.insert(key, (top, bottom));
        top
    };
    let mut walls: Vec<(u32, u32)> = Vec::new();
    for j in 0..ny.saturating_sub(1) {
        for i in 0..nx.saturating_sub(1) {
            // Counter-clockwise corners, and the lattice edge from each to the next.
            let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let edges = [((i, j), 0u8), ((i + 1, j), 1), ((i, j + 1), 0), ((i, j), 1)];
            let inside = corners.map(|(a, b)| level[b * nx + a] > 0.0);
            let n_in = inside.iter().filter(|v| **v).count();
            if n_in == 0 {
                continue;
            }
            // A saddle (opposite corners inside) whose centre is outside is two pieces.
            let (cx, cy) = g.node(i, j);
            let centre_in = shape.level(cx + 0.5 * g.step[0], cy + 0.5 * g.step[1]) > 0.0;
            let saddle = n_in == 2 && inside[0] == inside[2] && !centre_in;
            let mut pieces: Vec<Vec<(u32, bool)>> = vec![Vec::new()];
            for k in 0..4 {
                let next = (k + 1) % 4;
                if inside[k] {
                    let (a, b) = corners[k];
                    let id = node(&mut m, &mut node_id, a, b);
                    if let Some(p) = pieces.last_mut() {
                        p.push((id, false));
                    }
                }
                if inside[k] != inside[next] {
                    let id = crossing(&mut m, &mut cross, edges[k].0, edges[k].1);
                    if let Some(p) = pieces.last_mut() {
                        p.push((id, true));
                    }
                    if saddle && !inside[next] {
                        pieces.push(Vec::new());
                    }
                }
            }
            if saddle {
                // The walk's last piece continues into its first.
                let tail = pieces.pop().unwrap_or_default();
                if let Some(first) = pieces.first_mut() {
                    let mut joined = tail;
                    joined.append(first);
                    *first = joined;
                }
            }
            for poly in pieces.iter().filter(|p| p.len() >= 3) {
                for k in 1..poly.len() - 1 {
                    m.triangles.push([poly[0].0, poly[k].0, poly[k + 1].0]);
                }
                // The outline runs between two consecutive crossings, inside on its left.
                for k in 0..poly.len() {
                    let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
                    if a.1 && b.1 {
                        walls.push((a.0, b.0));
                    }
                }
            }
        }
    }
    if rim > 0.0 {
        let bottom: std::collections::HashMap<u32, u32> = cross.values().copied().collect();
        for (a, b) in walls {
            // Every wall edge joins two crossings, each with its vertex on the base.
            if let (Some(&ab), Some(&bb)) = (bottom.get(&a), bottom.get(&b)) {
                m.triangles.push([a, ab, bb]);
                m.triangles.push([a, bb, b]);
            }
        }
    }
    // Crossings on a lattice node make zero-area triangles: drop them.
    let v = &m.vertices;
    m.triangles.retain(|t| {
        let [p, q, r] = t.map(|i| v[i as usize]);
        (q - p).cross(&(r - p)).norm() > 1e-18
    });
    m
}

/// A uniform lattice of nodes over a local bounding box.
struct Lattice {
    bb: [f64; 4],
    /// Node spacing along x and y: at most the requested step, the last node on the box's edge.
    step: [f64; 2],
    nx: usize,
    ny: usize,
}

impl Lattice {
    fn new(bb: [f64; 4], step: f64) -> Lattice {
        let n = |lo: f64, hi: f64| ((hi - lo) / step).ceil().max(1.0) as usize + 1;
        let (nx, ny) = (n(bb[0], bb[1]), n(bb[2], bb[3]));
        let step = [
            (bb[1] - bb[0]) / (nx - 1) as f64,
            (bb[3] - bb[2]) / (ny - 1) as f64,
        ];
        Lattice { bb, step, nx, ny }
    }

    fn node(&self, i: usize, j: usize) -> (f64, f64) {
        (
            self.bb[0] + i as f64 * self.step[0],
            self.bb[2] + j as f64 * self.step[1],
        )
    }

    /// The node indices whose coordinate along `axis` (0: x, 1: y) lies in [lo, hi].
    fn range(&self, lo: f64, hi: f64, axis: usize) -> std::ops::RangeInclusive<usize> {
        let (origin, step, n) = match axis {
            0 => (self.bb[0], self.step[0], self.nx),
            _ => (self.bb[2], self.step[1], self.ny),
        };
        let a = ((lo - origin) / step - 1e-9).ceil().max(0.0) as usize;
        let b = (((hi - origin) / step + 1e-9).floor().max(0.0) as usize).min(n - 1);
        a..=b
    }

    /// The height field `h` (one per node, `None` outside) as triangles with shared vertices,
    /// facing up, over the cells with every corner inside.
    fn mesh(&self, h: &[Option<f64>]) -> TriMesh {
        let nx = self.nx;
        let mut m = TriMesh::default();
        let mut index = vec![u32::MAX; h.len()];
        for j in 0..self.ny.saturating_sub(1) {
            for i in 0..nx.saturating_sub(1) {
                let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                let inside = |&(a, b): &(usize, usize)| h[b * nx + a].is_some();
                if !corners.iter().all(inside) {
                    continue;
                }
                let ids = corners.map(|(a, b)| {
                    let k = b * nx + a;
                    if index[k] == u32::MAX {
                        let (x, y) = self.node(a, b);
                        m.vertices.push(Point3::new(x, y, h[k].unwrap_or_default()));
                        index[k] = (m.vertices.len() - 1) as u32;
                    }
                    index[k]
                });
                m.triangles.push([ids[0], ids[1], ids[2]]);
                m.triangles.push([ids[0], ids[2], ids[3]]);
            }
        }
        m
    }
}

/// One rigid tumor placed in the phantom.
#[derive(Clone, Debug, PartialEq)]
pub struct Tumor {
    shape: Shape,
    /// Centre in the phantom frame (m).
    center: [f64; 2],
    cos: f64,
    sin: f64,
    /// Height of the base plane (the muscle top at the centre), phantom frame (m).
    base_z: f64,
}

impl Tumor {
    /// Phantom-frame (x, y) → local.
    #[inline]
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let dx = x - self.center[0];
        let dy = y - self.center[1];
        (
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
        )
    }

    /// Local point → phantom frame.
    fn to_phantom(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::new(
            self.center[0] + self.cos * p.x - self.sin * p.y,
            self.center[1] + self.sin * p.x + self.cos * p.y,
            self.base_z + p.z,
        )
    }

    /// Phantom-frame bounding box [xmin, xmax, ymin, ymax] (m).
    fn bbox(&self) -> [f64; 4] {
        let b = self.shape.bbox();
        let mut out = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for (x, y) in [(b[0], b[2]), (b[1], b[2]), (b[0], b[3]), (b[1], b[3])] {
            let p = self.to_phantom(&Point3::new(x, y, 0.0));
            out[0] = out[0].min(p.x);
            out[1] = out[1].max(p.x);
            out[2] = out[2].min(p.y);
            out[3] = out[3].max(p.y);
        }
        out
    }

    /// Writes the tumor's top height (phantom-frame z) into `top`, keeping the maximum.
    fn rasterize(&self, g: &GridSpec, top: &mut [f64]) {
        match &self.shape {
            Shape::Mesh(m) => {
                let pts: Vec<Point3<f64>> = m.vertices.iter().map(|v| self.to_phantom(v)).collect();
                for t in &m.triangles {
                    let [a, b, c] = t.map(|i| pts[i as usize]);
                    let (i0, i1, j0, j1) = g.node_range([
                        a.x.min(b.x).min(c.x),
                        a.x.max(b.x).max(c.x),
                        a.y.min(b.y).min(c.y),
                        a.y.max(b.y).max(c.y),
                    ]);
                    for j in j0..=j1 {
                        for i in i0..=i1 {
                            let (x, y) = g.node(i, j);
                            if let Some(z) = lift(&a, &b, &c, x, y) {
                                let k = j * g.nx + i;
                                top[k] = top[k].max(z);
                            }
                        }
                    }
                }
            }
            shape => {
                let (i0, i1, j0, j1) = g.node_range(self.bbox());
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        let (x, y) = g.node(i, j);
                        let (lx, ly) = self.local(x, y);
                        if let Some(h) = shape.height(lx, ly) {
                            let k = j * g.nx + i;
                            top[k] = top[k].max(self.base_z + h);
                        }
                    }
                }
            }
        }
    }
}

/// A uniform node lattice in the phantom frame.
#[derive(Clone, Copy, Debug, PartialEq)]
struct GridSpec {
    x0: f64,
    y0: f64,
    res: f64,
    nx: usize,
    ny: usize,
}

impl GridSpec {
    #[inline]
    fn node(&self, i: usize, j: usize) -> (f64, f64) {
        (self.x0 + i as f64 * self.res, self.y0 + j as f64 * self.res)
    }
    /// Inclusive node index ranges covering a bounding box.
    fn node_range(&self, bb: [f64; 4]) -> (usize, usize, usize, usize) {
        let clampi = |v: f64, n: usize| (v.max(0.0) as usize).min(n - 1);
        (
            clampi(((bb[0] - self.x0) / self.res).floor(), self.nx),
            clampi(((bb[1] - self.x0) / self.res).ceil(), self.nx),
            clampi(((bb[2] - self.y0) / self.res).floor(), self.ny),
            clampi(((bb[3] - self.y0) / self.res).ceil(), self.ny),
        )
    }
}

/// The effective depth of the rigid boundary below the top surface, smoothed, with gradient.
#[derive(Clone, Debug, PartialEq)]
struct DepthGrid {
    spec: GridSpec,
    /// Per node: [depth D (m), ∂D/∂x, ∂D/∂y].
    values: Vec<[f64; 3]>,
}

impl DepthGrid {
    /// Bilinear sample of [D, ∂D/∂x, ∂D/∂y] at (x, y); `None` outside the lattice.
    #[inline]
    fn sample(&self, x: f64, y: f64) -> Option<[f64; 3]> {
        let g = &self.spec;
        let fx = (x - g.x0) / g.res;
        let fy = (y - g.y0) / g.res;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let i = fx as usize;
        let j = fy as usize;
        if i + 1 >= g.nx || j + 1 >= g.ny {
            return None;
        }
        let tx = fx - i as f64;
        let ty = fy - j as f64;
        let k = j * g.nx + i;
        let (a, b, c, d) = (
            self.values[k],
            self.values[k + 1],
            self.values[k + g.nx],
            self.values[k + g.nx + 1],
        );
        let mut out = [0.0; 3];
        for m in 0..3 {
            let lo = a[m] + (b[m] - a[m]) * tx;
            let hi = c[m] + (d[m] - c[m]) * tx;
            out[m] = lo + (hi - lo) * ty;
        }
        Some(out)
    }
}

/// The contact of the tip with the phantom at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Contact {
    /// Force the phantom exerts on the tip, base frame (N).
    pub force: Vector3<f64>,
    /// Tangent stiffness of the tissue column along the normal (N/m).
    pub stiffness: f64,
    /// Elastic column force along the surface normal, before damping (N).
    pub column_force: f64,
    /// Indentation along the surface normal (m); ≤ 0 out of contact.
    pub indentation: f64,
    /// Depth of the rigid boundary below the surface under the tip (m); the continuum and
    /// fem-table models' effective thickness of the stress bulb.
    pub rigid_depth: f64,
    /// Continuum and fem-table: the instantaneous elastic normal force F_e (N), before
    /// relaxation (0 for the column).
    pub elastic_force: f64,
    /// Continuum and fem-table: the quasi-linear viscoelastic internal variables qᵢ (N).
    pub relax: [f64; MAX_PRONY],
    /// Continuum and fem-table: the friction's effective viscous coefficient μN/v₀ at low
    /// sliding speed (N·s/m), for the robot's stable-step choice (0 for the column).
    pub friction_damping: f64,
}

/// The continuum or fem-table model's parameters and its effective-thickness field.
#[derive(Clone, Debug, PartialEq)]
struct ContinuumModel {
    law: Law,
    relax: Relaxation,
    friction: f64,
    friction_speed: f64,
    /// Per node: [h_eff (m), ∂h/∂x, ∂h/∂y]; `None` without tumors (h = D₀ everywhere).
    field: Option<DepthGrid>,
}

/// The phantom: geometry, tissue parameters, precomputed rigid-depth field.
#[derive(Clone, Debug, PartialEq)]
pub struct Phantom {
    position: Vector3<f64>,
    cos: f64,
    sin: f64,
    half: [f64; 2],
    tip_radius: f64,
    skin: f64,
    fat: f64,
    muscle: f64,
    base: f64,
    k: [f64; 3],
    strain_limit: f64,
    force_cap: f64,
    damping: f64,
    surface: Surface,
    tumors: Vec<Tumor>,
    grid: Option<DepthGrid>,
    continuum: Option<Box<ContinuumModel>>,
}

fn positive(key: &str, v: f64) -> PluginResult<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(PluginError::config(
            key,
            format!("must be a finite value > 0, got {v}"),
        ))
    }
}

fn non_negative(key: &str, v: f64) -> PluginResult<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(PluginError::config(
            key,
            format!("must be a finite value ≥ 0, got {v}"),
        ))
    }
}

fn finite(key: &str, v: &[f64]) -> PluginResult<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(PluginError::config(key, "must be finite"))
    }
}

/// The C¹ ramp max(x, 0) with a rounded corner, and its derivative.
#[inline]
fn ramp(x: f64) -> (f64, f64) {
    let e = SOFT_CORNER;
    if x <= -e {
        (0.0, 0.0)
    } else if x >= e {
        (x, 1.0)
    } else {
        ((x + e) * (x + e) / (4.0 * e), (x + e) / (2.0 * e))
    }
}

impl Phantom {
    /// Builds and validates the phantom from the world config.
    pub fn build(cfg: &WorldConfig) -> PluginResult<Self> {
        positive("tip_radius", cfg.tip_radius)?;
        positive("size", cfg.size[0])?;
        positive("size", cfg.size[1])?;
        let res = positive("grid_resolution", cfg.grid_resolution)?;
        if !(1e-5..=2e-3).contains(&res) {
            return Err(PluginError::config(
                "grid_resolution",
                format!("must lie in [1e-5, 2e-3] m, got {res}"),
            ));
        }
        finite("pose.position", &cfg.pose.position)?;
        finite("pose.yaw", &[cfg.pose.yaw])?;
        let half = [cfg.size[0] / 2.0, cfg.size[1] / 2.0];

        let surface = Surface {
            kind: cfg.surface.kind,
            radius: cfg.surface.radius,
            bumps: cfg
                .surface
                .bumps
                .iter()
                .map(|b| [b.center[0], b.center[1], b.amplitude, b.width])
                .collect(),
        };
        match cfg.surface.kind {
            SurfaceKind::Cylinder => {
                positive("surface.radius", cfg.surface.radius)?;
                if cfg.surface.radius <= half[1] * 1.05 {
                    return Err(PluginError::config(
                        "surface.radius",
                        format!(
                            "the cylinder radius {} m must exceed the phantom's half-width {} m (with 5 % margin)",
                            cfg.surface.radius, half[1]
                        ),
                    ));
                }
            }
            SurfaceKind::Bumps => {
                for (i, b) in cfg.surface.bumps.iter().enumerate() {
                    finite(&format!("surface.bumps[{i}].center"), &b.center)?;
                    finite(&format!("surface.bumps[{i}].amplitude"), &[b.amplitude])?;
                    positive(&format!("surface.bumps[{i}].width"), b.width)?;
                }
            }
            SurfaceKind::Flat => {}
        }

        let skin = positive("layers.skin", cfg.layers.skin)?;
        let fat = positive("layers.fat", cfg.layers.fat)?;
        let muscle = positive("layers.muscle", cfg.layers.muscle)?;
        let base = non_negative("layers.base", cfg.layers.base)?;

        let t = &cfg.tissue;
        let e = [
            positive("tissue.skin_modulus", t.skin_modulus)?,
            positive("tissue.fat_modulus", t.fat_modulus)?,
            positive("tissue.muscle_modulus", t.muscle_modulus)?,
        ];
        let rc = positive("tissue.column_radius", t.column_radius)?;
        let area = std::f64::consts::PI * rc * rc;
        let strain_limit = positive("tissue.strain_limit", t.strain_limit)?;
        if strain_limit >= 1.0 {
            return Err(PluginError::config(
                "tissue.strain_limit",
                format!("must lie in (0, 1), got {strain_limit}"),
            ));
        }
        let damping = non_negative("tissue.damping", t.damping)?;
        let sigma = non_negative("tissue.footprint_sigma", t.footprint_sigma)?;
        let force_cap = positive("tissue.force_cap", t.force_cap)?;

        let mut phantom = Phantom {
            position: Vector3::from(cfg.pose.position),
            cos: cfg.pose.yaw.cos(),
            sin: cfg.pose.yaw.sin(),
            half,
            tip_radius: cfg.tip_radius,
            skin,
            fat,
            muscle,
            base,
            k: e.map(|ei| ei * area),
            strain_limit,
            force_cap,
            damping,
            surface,
            tumors: Vec::new(),
            grid: None,
            continuum: None,
        };
        for (i, tc) in cfg.tumors.iter().enumerate() {
            let tumor = phantom.make_tumor(i, tc)?;
            phantom.tumors.push(tumor);
        }
        phantom.grid = phantom.build_grid(res, sigma)?;
        if t.model != TissueModel::Column {
            phantom.continuum = Some(Box::new(phantom.build_continuum(cfg, e)?));
        }
        Ok(phantom)
    }

    fn build_continuum(&self, cfg: &WorldConfig, moduli: [f64; 3]) -> PluginResult<ContinuumModel> {
        let t = &cfg.tissue;
        let stiffening = non_negative("tissue.stiffening", t.stiffening)?;
        let friction = non_negative("tissue.friction", t.friction)?;
        let friction_speed = positive("tissue.friction_speed_m_s", t.friction_speed_m_s)?;
        let res = positive("tissue.field_resolution", t.field_resolution)?;
        if !(5e-5..=2e-3).contains(&res) {
            return Err(PluginError::config(
                "tissue.field_resolution",
                format!("must lie in [5e-5, 2e-3] m, got {res}"),
            ));
        }
        let power = t.bulb_power;
        if !(1.0..=MAX_BULB_POWER).contains(&power) {
            return Err(PluginError::config(
                "tissue.bulb_power",
                format!("must lie in [1, {MAX_BULB_POWER}], got {power}"),
            ));
        }
        let relax = Relaxation::new(&t.relax_fractions, &t.relax_times_s)?;
        let law = match t.model {
            TissueModel::FemTable => Law::Table(self.load_table(cfg)?),
            _ => Law::Hertz(HertzLaw {
                tip_radius: self.tip_radius,
                layers: [self.skin, self.fat],
                moduli,
                stiffening,
                force_cap: self.force_cap,
            }),
        };
        Ok(ContinuumModel {
            law,
            relax,
            friction,
            friction_speed,
            field: self.build_thickness_field(res, power)?,
        })
    }

    /// Reads the fem-table model's table (`table`, or the shipped one when empty) and checks
    /// that its tip and layers are the world's.
    fn load_table(&self, cfg: &WorldConfig) -> PluginResult<ForceTable> {
        let path: &str = if cfg.tissue.table.is_empty() {
            "the shipped plugins/sim/data/fem_indentation.csv"
        } else {
            &cfg.tissue.table
        };
        let text = if cfg.tissue.table.is_empty() {
            SHIPPED_FEM_TABLE.to_string()
        } else {
            std::fs::read_to_string(path).map_err(|e| {
                PluginError::config("tissue.table", format!("cannot read `{path}`: {e}"))
            })?
        };
        let table = ForceTable::parse(&text, "tissue.table")?;
        let meta = |name: &str| {
            table.meta(name).ok_or_else(|| {
                PluginError::config(
                    "tissue.table",
                    format!("`{path}` has no `# {name} = …` line"),
                )
            })
        };
        for (name, key, ours) in [
            ("tip_radius_m", "tip_radius", cfg.tip_radius),
            ("skin_m", "layers.skin", cfg.layers.skin),
            ("fat_m", "layers.fat", cfg.layers.fat),
            ("muscle_m", "layers.muscle", cfg.layers.muscle),
        ] {
            let theirs = meta(name)?;
            if (theirs - ours).abs() > 1e-6 * ours.abs() {
                return Err(PluginError::config(
                    key,
                    format!(
                        "is {ours}, but the fem table `{path}` was computed with {name} = {theirs}"
                    ),
                ));
            }
        }
        // The moduli: the table's, or all the same multiple of them (the forces scale with it).
        let t = &cfg.tissue;
        let mut scale = None;
        for (name, key, ours) in [
            ("skin_modulus_pa", "tissue.skin_modulus", t.skin_modulus),
            ("fat_modulus_pa", "tissue.fat_modulus", t.fat_modulus),
            (
                "muscle_modulus_pa",
                "tissue.muscle_modulus",
                t.muscle_modulus,
            ),
        ] {
            let k = ours / meta(name)?;
            match scale {
                None => scale = Some(k),
                Some(s) if (k - s).abs() <= 1e-6 * s => {}
                Some(s) => {
                    return Err(PluginError::config(
                        key,
                        format!(
                            "is {ours}: {k:.6} times the fem table `{path}`'s {name}, but the skin's is {s:.6} times its own; the table fits moduli that are its own or all one multiple of them"
                        ),
                    ));
                }
            }
        }
        let table = match scale {
            Some(k) if k.is_finite() && k > 0.0 => table.scaled(k),
            _ => {
                return Err(PluginError::config(
                    "tissue.skin_modulus",
                    format!("does not give a positive multiple of the fem table `{path}`'s moduli"),
                ));
            }
        };
        Ok(table)
    }

    /// The rigid bodies as ray targets, phantom frame.
    fn ray_bodies(&self) -> PluginResult<Vec<RayBody>> {
        let mut out = Vec::new();
        for (i, t) in self.tumors.iter().enumerate() {
            let local: Option<TriMesh> = match &t.shape {
                Shape::Ellipsoid { a, b, c } => {
                    out.push(RayBody::Ellipsoid {
                        origin: Vector3::new(t.center[0], t.center[1], t.base_z),
                        cos: t.cos,
                        sin: t.sin,
                        axes: Vector3::new(*a, *b, *c),
                    });
                    None
                }
                Shape::Mesh(m) => Some(m.clone()),
                shape => Some(height_lattice(shape, shape.bbox(), RAY_LATTICE)),
            };
            if let Some(m) = local {
                let vertices: Vec<Point3<f64>> =
                    m.vertices.iter().map(|v| t.to_phantom(v)).collect();
                let mesh = parry3d_f64::shape::TriMesh::new(vertices, m.triangles.clone())
                    .map_err(|e| {
                        PluginError::config(
                            format!("tumors[{i}]"),
                            format!("cannot ray-cast the tumor's mesh: {e}"),
                        )
                    })?;
                let mut bounds = [
                    Vector3::repeat(f64::INFINITY),
                    Vector3::repeat(f64::NEG_INFINITY),
                ];
                for v in mesh.vertices() {
                    bounds[0] = bounds[0].inf(&v.coords);
                    bounds[1] = bounds[1].sup(&v.coords);
                }
                let pad = Vector3::repeat(1e-6);
                bounds = [bounds[0] - pad, bounds[1] + pad];
                out.push(RayBody::Mesh(Box::new(mesh), bounds));
            }
        }
        Ok(out)
    }

    /// The effective thickness h_eff of the stress bulb ([`continuum::effective_thickness`],
    /// mean of power `power`) on a lattice of spacing `res` over the tumors plus a margin of D₀, tapered to D₀ over the
    /// lattice's outer `FIELD_TAPER`, with its gradient by central differences.
    fn build_thickness_field(&self, res: f64, power: f64) -> PluginResult<Option<DepthGrid>> {
        if self.tumors.is_empty() {
            return Ok(None);
        }
        let bodies = self.ray_bodies()?;
        let nominal = self.nominal_depth();
        let bb = self.tumors_bbox();
        let margin = nominal;
        let x0 = bb[0] - margin;
        let y0 = bb[2] - margin;
        let mut res = res;
        let dims = |res: f64| {
            (
                ((bb[1] + margin - x0) / res).ceil() as usize + 1,
                ((bb[3] + margin - y0) / res).ceil() as usize + 1,
            )
        };
        let (mut nx, mut ny) = dims(res);
        while nx * ny > 1_000_000 {
            res *= 1.5;
            (nx, ny) = dims(res);
        }
        let spec = GridSpec {
            x0,
            y0,
            res,
            nx,
            ny,
        };
        let rays = continuum::bulb_rays(power);
        let taper = FIELD_TAPER.min(0.5 * margin);
        let node_value = |i: usize, j: usize| -> f64 {
            let (x, y) = spec.node(i, j);
            let (s, sx, sy) = self.surface.eval(x, y);
            let n = Vector3::new(-sx, -sy, 1.0).normalize();
            let inward = -n;
            let ex = Vector3::x();
            let t1 = (ex - n * ex.dot(&n)).normalize();
            let t2 = inward.cross(&t1);
            let o = Point3::new(x, y, s);
            let h = continuum::effective_thickness(&rays, |d| {
                let dir = t1 * d[0] + t2 * d[1] + inward * d[2];
                let mut l = nominal / d[2];
                for b in &bodies {
                    if let Some(t) = b.cast(&o, &dir, l) {
                        l = l.min(t);
                    }
                }
                l.max(1e-6)
            });
            let edge = i.min(nx - 1 - i).min(j).min(ny - 1 - j) as f64 * res;
            let u = (edge / taper).min(1.0);
            let win = u * u * (3.0 - 2.0 * u);
            nominal + (h - nominal) * win
        };
        let mut h = vec![nominal; nx * ny];
        let threads = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
            .clamp(1, 4);
        let rows_per = ny.div_ceil(threads);
        std::thread::scope(|scope| {
            for (c, chunk) in h.chunks_mut(rows_per * nx).enumerate() {
                let node_value = &node_value;
                scope.spawn(move || {
                    for (k, out) in chunk.iter_mut().enumerate() {
                        let j = c * rows_per + k / nx;
                        *out = node_value(k % nx, j);
                    }
                });
            }
        });
        let values = with_gradient(&h, nx, ny, res);
        Ok(Some(DepthGrid { spec, values }))
    }

    /// The continuum or fem-table model's effective thickness h_eff and its gradient at
    /// phantom-frame (x, y) (m, m/m); `None` for the column model.
    pub fn effective_thickness(&self, x: f64, y: f64) -> Option<[f64; 3]> {
        let m = self.continuum.as_ref()?;
        Some(m.field.as_ref().and_then(|g| g.sample(x, y)).unwrap_or([
            self.nominal_depth(),
            0.0,
            0.0,
        ]))
    }

    /// The continuum or fem-table model's elastic normal force F_e (N) and its stored energy U
    /// (N·m) at indentation `delta` over thickness `h` (m); `None` for the column model.
    pub fn elastic_law(&self, delta: f64, h: f64) -> Option<(f64, f64)> {
        let m = self.continuum.as_ref()?;
        Some((m.law.force(delta, h).0, m.law.energy(delta, h)))
    }

    fn make_tumor(&self, i: usize, tc: &TumorConfig) -> PluginResult<Tumor> {
        let key = |k: &str| format!("tumors[{i}].{k}");
        finite(&key("position"), &tc.position)?;
        finite(&key("yaw"), &[tc.yaw])?;
        let shape = match tc.shape {
            TumorShape::Hemisphere => {
                let r = positive(&key("radius"), tc.radius)?;
                Shape::Ellipsoid { a: r, b: r, c: r }
            }
            TumorShape::Ellipsoid => Shape::Ellipsoid {
                a: positive(&key("semi_axes"), tc.semi_axes[0])?,
                b: positive(&key("semi_axes"), tc.semi_axes[1])?,
                c: positive(&key("semi_axes"), tc.semi_axes[2])?,
            },
            TumorShape::Crescent => {
                let r = positive(&key("radius"), tc.radius)?;
                let rc = positive(&key("cut_radius"), tc.cut_radius)?;
                let off = non_negative(&key("cut_offset"), tc.cut_offset)?;
                let h = positive(&key("height"), tc.height)?;
                let fillet = positive(&key("fillet"), tc.fillet)?;
                if fillet > h {
                    return Err(PluginError::config(
                        key("fillet"),
                        format!("the fillet {fillet} m cannot exceed the height {h} m"),
                    ));
                }
                if off + rc <= r {
                    // The cut disk lies inside: the shape would be a ring, not a crescent.
                    return Err(PluginError::config(
                        key("cut_offset"),
                        format!(
                            "cut_offset + cut_radius ({} m) must exceed radius ({r} m), otherwise the cut makes a ring",
                            off + rc
                        ),
                    ));
                }
                if off >= r + rc {
                    return Err(PluginError::config(
                        key("cut_offset"),
                        "the cut disk misses the crescent's disk entirely",
                    ));
                }
                Shape::Crescent {
                    r,
                    rc,
                    off,
                    h,
                    fillet,
                }
            }
            TumorShape::Blob => {
                let r0 = positive(&key("radius"), tc.radius)?;
                let h = positive(&key("height"), tc.height)?;
                finite(&key("lobes"), &tc.lobes)?;
                finite(&key("lobe_phases"), &tc.lobe_phases)?;
                let sum: f64 = tc.lobes.iter().map(|v| v.abs()).sum();
                if sum > 0.5 {
                    return Err(PluginError::config(
                        key("lobes"),
                        format!(
                            "the lobe amplitudes' absolute values add up to {sum}; at most 0.5 keeps the outline star-shaped and smooth"
                        ),
                    ));
                }
                Shape::Blob {
                    r0,
                    a: tc.lobes,
                    phi: tc.lobe_phases,
                    h,
                }
            }
            TumorShape::Mesh => {
                if tc.path.is_empty() {
                    return Err(PluginError::config(
                        key("path"),
                        "a mesh tumor needs a `path`",
                    ));
                }
                let scale = positive(&key("scale"), tc.scale)?;
                let mut mesh =
                    meshio::load(&tc.path).map_err(|m| PluginError::config(key("path"), m))?;
                meshio::check_closed(&mesh)
                    .map_err(|m| PluginError::config(key("path"), format!("`{}`: {m}", tc.path)))?;
                for v in &mut mesh.vertices {
                    *v = Point3::from(v.coords * scale);
                }
                if mesh.vertices.iter().all(|v| v.z <= 0.0) {
                    return Err(PluginError::config(
                        key("path"),
                        "the mesh lies entirely below its z = 0 plane, which sits on the muscle top: nothing would be exposed",
                    ));
                }
                Shape::Mesh(mesh)
            }
        };
        let (s, _, _) = self.surface.eval(tc.position[0], tc.position[1]);
        let tumor = Tumor {
            shape,
            center: tc.position,
            cos: tc.yaw.cos(),
            sin: tc.yaw.sin(),
            base_z: s - self.skin - self.fat,
        };
        let bb = tumor.bbox();
        if bb[0] < -self.half[0]
            || bb[1] > self.half[0]
            || bb[2] < -self.half[1]
            || bb[3] > self.half[1]
        {
            return Err(PluginError::config(
                key("position"),
                format!(
                    "tumor {i} reaches outside the phantom's footprint ({} × {} m centred on the phantom origin)",
                    2.0 * self.half[0],
                    2.0 * self.half[1]
                ),
            ));
        }
        Ok(tumor)
    }

    /// The nominal depth of the rigid base below the surface (skin + fat + muscle, m).
    pub fn nominal_depth(&self) -> f64 {
        self.skin + self.fat + self.muscle
    }

    /// The box `[x_min, x_max, y_min, y_max]` around every tumor's plan (phantom frame, m).
    fn tumors_bbox(&self) -> [f64; 4] {
        let empty = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        self.tumors.iter().map(Tumor::bbox).fold(empty, |bb, b| {
            [
                bb[0].min(b[0]),
                bb[1].max(b[1]),
                bb[2].min(b[2]),
                bb[3].max(b[3]),
            ]
        })
    }

    fn build_grid(&self, res: f64, sigma: f64) -> PluginResult<Option<DepthGrid>> {
        if self.tumors.is_empty() {
            return Ok(None);
        }
        let bb = self.tumors_bbox();
        let margin = 4.0 * sigma + 3.0 * res;
        let x0 = bb[0] - margin;
        let y0 = bb[2] - margin;
        let mut nx = ((bb[1] + margin - x0) / res).ceil() as usize + 1;
        let mut ny = ((bb[3] + margin - y0) / res).ceil() as usize + 1;
        let mut res = res;
        // Keep the lattice to a few million nodes even for widely spread tumors.
        while nx * ny > 4_000_000 {
            res *= 1.5;
            nx = ((bb[1] + margin - x0) / res).ceil() as usize + 1;
            ny = ((bb[3] + margin - y0) / res).ceil() as usize + 1;
        }
        let spec = GridSpec {
            x0,
            y0,
            res,
            nx,
            ny,
        };
        let nominal = self.nominal_depth();
        let surf: Vec<f64> = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .map(|(i, j)| {
                let (x, y) = spec.node(i, j);
                self.surface.eval(x, y).0
            })
            .collect();
        let mut depth = vec![nominal; nx * ny];
        for (ti, tumor) in self.tumors.iter().enumerate() {
            let mut top = vec![f64::NEG_INFINITY; nx * ny];
            tumor.rasterize(&spec, &mut top);
            for k in 0..nx * ny {
                if top[k] == f64::NEG_INFINITY {
                    continue;
                }
                let d = surf[k] - top[k];
                if d < self.skin - 1e-9 {
                    let (x, y) = spec.node(k % nx, k / nx);
                    return Err(PluginError::config(
                        format!("tumors[{ti}]"),
                        format!(
                            "tumor {ti} reaches {:.2} mm above the skin's underside at ({x:.4}, {y:.4}) m: it must stay under the fat (skin {} m, fat {} m thick); lower, shrink or move it",
                            (self.skin - d) * 1e3,
                            self.skin,
                            self.fat
                        ),
                    ));
                }
                depth[k] = depth[k].min(d);
            }
        }
        // The blur spreads a tumor's influence past its rim; it must not let the tip sink into
        // a rigid body, so the felt depth never exceeds the rigid surface under the tip (itself
        // rounded by `RIGID_SIGMA`, so that walls and fillets stay finitely steep), through a C¹
        // smooth minimum over `RIGID_BLEND`, which keeps the gradient continuous.
        let blurred = gaussian_blur(&depth, nx, ny, sigma / res);
        let rigid = gaussian_blur(&depth, nx, ny, (sigma.min(RIGID_SIGMA)) / res);
        let depth: Vec<f64> = rigid
            .iter()
            .zip(&blurred)
            .map(|(&raw, &b)| smooth_min(raw, b, RIGID_BLEND))
            .collect();
        let values = with_gradient(&depth, nx, ny, res);
        Ok(Some(DepthGrid { spec, values }))
    }

    /// Base-frame point → phantom frame.
    #[inline]
    pub fn to_phantom(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let d = p - self.position;
        Vector3::new(
            self.cos * d.x + self.sin * d.y,
            -self.sin * d.x + self.cos * d.y,
            d.z,
        )
    }

    /// Phantom-frame vector → base frame (rotation only).
    #[inline]
    pub fn rotate_to_base(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            self.cos * v.x - self.sin * v.y,
            self.sin * v.x + self.cos * v.y,
            v.z,
        )
    }

    /// Phantom-frame point → base frame.
    #[inline]
    pub fn to_base(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotate_to_base(p) + self.position
    }

    /// The top surface.
    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    /// Half-extents of the footprint along the phantom's x and y (m).
    pub fn half_size(&self) -> [f64; 2] {
        self.half
    }

    /// Radius of the spherical tip (m).
    pub fn tip_radius(&self) -> f64 {
        self.tip_radius
    }

    /// Total thickness from the lowest surface point to the bottom of the base plate (m).
    pub fn table_z(&self) -> f64 {
        self.surface.min_height(self.half[1]) - self.nominal_depth() - self.base
    }

    /// The skin surface point above base-frame (x, y) and its outward unit normal, base
    /// frame; `None` outside the footprint.
    pub fn surface_at(&self, x: f64, y: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let q = self.to_phantom(&Vector3::new(x, y, self.position.z));
        if q.x.abs() > self.half[0] || q.y.abs() > self.half[1] {
            return None;
        }
        let (s, sx, sy) = self.surface.eval(q.x, q.y);
        let n = Vector3::new(-sx, -sy, 1.0).normalize();
        Some((
            self.to_base(&Vector3::new(q.x, q.y, s)),
            self.rotate_to_base(&n),
        ))
    }

    /// Base-frame position of tumor `i`'s highest point, for analytic shapes at its centre
    /// (m); `None` for a missing tumor.
    pub fn tumor_top(&self, i: usize) -> Option<Vector3<f64>> {
        let t = self.tumors.get(i)?;
        let local = match &t.shape {
            Shape::Mesh(m) => m
                .vertices
                .iter()
                .copied()
                .max_by(|a, b| a.z.total_cmp(&b.z))
                .unwrap_or(Point3::origin()),
            Shape::Crescent { r, rc, off, h, .. } => {
                // Centre of the crescent's widest part, on the −x side.
                let x = 0.5 * (-r + (off - rc).max(-r));
                Point3::new(x, 0.0, *h)
            }
            s => Point3::new(0.0, 0.0, s.max_height()),
        };
        Some(self.to_base(&t.to_phantom(&local).coords))
    }

    /// Base-frame height of tumor `i`'s base plane (the muscle top at its centre, m).
    pub fn tumor_base_z(&self, i: usize) -> Option<f64> {
        Some(self.tumors.get(i)?.base_z + self.position.z)
    }

    /// The contact after a step of `dt` (s) from the accepted contact `prev` to a tip centred
    /// at `p` moving at `v` (base frame): the continuum and fem-table models advance their
    /// viscoelastic state from `prev`'s; the column is [`Phantom::contact`] with `prev`'s force
    /// as the hint. Pass only contacts the caller commits as `prev`.
    #[inline]
    pub fn contact_step(
        &self,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        prev: &Contact,
        dt: f64,
    ) -> Contact {
        match &self.continuum {
            None => self.contact(p, v, prev.column_force),
            Some(m) => self.continuum_contact(m, p, v, Some((prev, dt))),
        }
    }

    /// The continuum or fem-table contact: without `prev`, loaded instantaneously (qᵢ = F_e).
    fn continuum_contact(
        &self,
        m: &ContinuumModel,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        prev: Option<(&Contact, f64)>,
    ) -> Contact {
        let state = |fe: f64| match prev {
            Some((c, dt)) => m.relax.advance(&c.relax, c.elastic_force, fe, dt),
            None => m.relax.instantaneous(fe),
        };
        let q = self.to_phantom(p);
        let nominal = self.nominal_depth();
        if q.x.abs() > self.half[0] || q.y.abs() > self.half[1] {
            return Contact {
                relax: state(0.0),
                ..Contact::default()
            };
        }
        let (s, sx, sy) = self.surface.eval(q.x, q.y);
        let inv = 1.0 / (1.0 + sx * sx + sy * sy).sqrt();
        let n = Vector3::new(-sx * inv, -sy * inv, inv);
        let delta = (s - q.z) * inv + self.tip_radius;
        let [h, gx, gy] = m
            .field
            .as_ref()
            .and_then(|g| g.sample(q.x, q.y))
            .unwrap_or([nominal, 0.0, 0.0]);
        if delta <= 0.0 {
            return Contact {
                indentation: delta,
                rigid_depth: h,
                relax: state(0.0),
                ..Contact::default()
            };
        }
        let (fe, stiffness) = m.law.force(delta, h);
        let relax = state(fe);
        let f_rel = m.relax.force(fe, &relax);
        // −∂U/∂p = −∂U/∂h·∇h_eff, the whole stress field relaxing as the normal force does.
        let lateral = if (gx != 0.0 || gy != 0.0) && fe > 0.0 {
            -m.law.energy_dh(delta, h) * f_rel.max(0.0) / fe
        } else {
            0.0
        };
        let vq = Vector3::new(
            self.cos * v.x + self.sin * v.y,
            -self.sin * v.x + self.cos * v.y,
            v.z,
        );
        let b = self.damping * (delta / DAMPING_RAMP).min(1.0);
        let vn = vq.dot(&n);
        let normal = (f_rel - b * vn).max(0.0);
        // Regularised Coulomb friction on the tangential velocity.
        let vt = vq - n * vn;
        let friction =
            vt * (-m.friction * normal / (vt.norm_squared() + m.friction_speed.powi(2)).sqrt());
        let f = n * normal + Vector3::new(gx, gy, 0.0) * lateral + friction;
        Contact {
            force: self.rotate_to_base(&f),
            stiffness,
            column_force: f_rel,
            indentation: delta,
            rigid_depth: h,
            elastic_force: fe,
            relax,
            friction_damping: m.friction * normal / m.friction_speed,
        }
    }

    /// The contact force on a tip centred at `p` moving at `v` (base frame, m and m/s).
    ///
    /// `hint` is a guess of the column force (N), e.g. the previous call's, for speed. The
    /// continuum and fem-table models take the contact as loaded instantaneously (their
    /// relaxation state is qᵢ = F_e); [`Phantom::contact_step`] carries it over time.
    #[inline]
    pub fn contact(&self, p: &Vector3<f64>, v: &Vector3<f64>, hint: f64) -> Contact {
        if let Some(m) = &self.continuum {
            return self.continuum_contact(m, p, v, None);
        }
        let q = self.to_phantom(p);
        if q.x.abs() > self.half[0] || q.y.abs() > self.half[1] {
            return Contact::default();
        }
        let (s, sx, sy) = self.surface.eval(q.x, q.y);
        let inv = 1.0 / (1.0 + sx * sx + sy * sy).sqrt();
        let n = Vector3::new(-sx * inv, -sy * inv, inv);
        let delta = (s - q.z) * inv + self.tip_radius;
        let nominal = self.nominal_depth();
        if delta <= 0.0 {
            return Contact {
                indentation: delta,
                rigid_depth: nominal,
                ..Contact::default()
            };
        }
        let [d, gx, gy] = self
            .grid
            .as_ref()
            .and_then(|g| g.sample(q.x, q.y))
            .unwrap_or([nominal, 0.0, 0.0]);
        let rest = d - self.skin;
        let (r0, dr0) = ramp(rest);
        let (r1, dr1) = ramp(rest - self.fat);
        let column = Column {
            t: [self.skin, (r0 - r1).max(0.0), r1],
            k: self.k,
            strain_limit: self.strain_limit,
            force_cap: self.force_cap,
        };
        let ColumnResponse {
            force,
            stiffness,
            du_dt,
        } = column.respond(delta, hint);
        // Lateral force −∂U/∂D·∇D: toward deeper rigid boundary, i.e. down the tumor's slope.
        let lateral = -(du_dt[1] * (dr0 - dr1) + du_dt[2] * dr1);
        let vq = Vector3::new(
            self.cos * v.x + self.sin * v.y,
            -self.sin * v.x + self.cos * v.y,
            v.z,
        );
        let b = self.damping * (delta / DAMPING_RAMP).min(1.0);
        let normal = (force - b * vq.dot(&n)).max(0.0);
        let f = n * normal + Vector3::new(gx, gy, 0.0) * lateral;
        Contact {
            force: self.rotate_to_base(&f),
            stiffness,
            column_force: force,
            indentation: delta,
            rigid_depth: d,
            ..Contact::default()
        }
    }

    /// The tumors' exposed surfaces (above the muscle), base frame.
    pub fn ground_truth(&self) -> Mesh {
        let mut mesh = Mesh::default();
        for t in &self.tumors {
            let local = t.shape.exposed();
            let offset = mesh.vertices.len() as u32;
            mesh.vertices.extend(
                local
                    .vertices
                    .iter()
                    .map(|v| Vec3::from(self.to_base(&t.to_phantom(v).coords))),
            );
            mesh.triangles
                .extend(local.triangles.iter().map(|tri| tri.map(|i| i + offset)));
        }
        mesh
    }
}

/// The finite-element reference's force–indentation table (`tests/python/fem/indent.py`),
/// the fem-table model's default.
const SHIPPED_FEM_TABLE: &str = include_str!("../data/fem_indentation.csv");

/// Spacing of the lattice that stands for an analytic crescent's or blob's top as a ray target
/// (m).
const RAY_LATTICE: f64 = 0.25e-3;

/// Width of the effective-thickness field's outer band over which it is tapered to D₀ (m).
const FIELD_TAPER: f64 = 0.005;

/// Largest `tissue.bulb_power`: beyond it the mean is nearly the shortest ray's length, which
/// the quadrature ([`continuum::RAY_PANELS`]) does not resolve.
const MAX_BULB_POWER: f64 = 6.0;

/// A rigid body as a target of the stress-bulb rays, phantom frame.
enum RayBody {
    /// A half-ellipsoid on its base plane, analytic.
    Ellipsoid {
        /// Base centre (phantom frame).
        origin: Vector3<f64>,
        cos: f64,
        sin: f64,
        axes: Vector3<f64>,
    },
    /// A triangle mesh (closed for mesh tumors, the top lattice for crescents and blobs) and
    /// its bounding box (min, max; phantom frame), tested first.
    Mesh(Box<parry3d_f64::shape::TriMesh>, [Vector3<f64>; 2]),
}

/// Whether the ray `o + t·dir`, 0 ≤ t ≤ max, meets the box `[lo, hi]` (slab test).
#[inline]
fn ray_meets_box(o: &Point3<f64>, dir: &Vector3<f64>, max: f64, b: &[Vector3<f64>; 2]) -> bool {
    let (mut t0, mut t1) = (0.0f64, max);
    for k in 0..3 {
        let inv = 1.0 / dir[k];
        let (mut a, mut c) = ((b[0][k] - o[k]) * inv, (b[1][k] - o[k]) * inv);
        if a > c {
            std::mem::swap(&mut a, &mut c);
        }
        // NaN (a ray parallel to a slab starting on its plane) leaves the bounds as they are.
        t0 = t0.max(a);
        t1 = t1.min(c);
        if t0 > t1 {
            return false;
        }
    }
    true
}

impl RayBody {
    /// Distance along the unit `dir` from `o` to the body's surface, if within `max`.
    #[inline]
    fn cast(&self, o: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<f64> {
        match self {
            RayBody::Ellipsoid {
                origin,
                cos,
                sin,
                axes,
            } => {
                let d = o.coords - origin;
                let lo = Vector3::new(cos * d.x + sin * d.y, -sin * d.x + cos * d.y, d.z);
                let ld = Vector3::new(cos * dir.x + sin * dir.y, -sin * dir.x + cos * dir.y, dir.z);
                let so = lo.component_div(axes);
                let sd = ld.component_div(axes);
                let a = sd.norm_squared();
                let b = 2.0 * so.dot(&sd);
                let c = so.norm_squared() - 1.0;
                let disc = b * b - 4.0 * a * c;
                if disc < 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / (2.0 * a);
                // Only the dome above the base plane is rigid; a ray entering the ellipsoid
                // below it has passed the base plane outside the dome, into the muscle.
                (t > 0.0 && t <= max && lo.z + t * ld.z >= 0.0).then_some(t)
            }
            RayBody::Mesh(m, bounds) => {
                use parry3d_f64::query::RayCast;
                if !ray_meets_box(o, dir, max, bounds) {
                    return None;
                }
                let ray = parry3d_f64::query::Ray::new(*o, *dir);
                m.cast_local_ray(&ray, max, false)
            }
        }
    }
}

/// An analytic tumor's top as a lattice of triangles over `bb` with spacing `step` (local
/// frame), height 0 outside the outline, keeping the cells with any corner inside: an open
/// surface standing for the body as a ray target (rays from above meet nothing else of it).
fn height_lattice(shape: &Shape, bb: [f64; 4], step: f64) -> TriMesh {
    let g = Lattice::new(bb, step);
    let mut m = TriMesh::default();
    for j in 0..g.ny {
        for i in 0..g.nx {
            let (x, y) = g.node(i, j);
            m.vertices
                .push(Point3::new(x, y, shape.height(x, y).unwrap_or(0.0)));
        }
    }
    for j in 0..g.ny.saturating_sub(1) {
        for i in 0..g.nx.saturating_sub(1) {
            let ids = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
                .map(|(a, b)| (b * g.nx + a) as u32);
            if ids.iter().all(|&k| m.vertices[k as usize].z <= 0.0) {
                continue;
            }
            m.triangles.push([ids[0], ids[1], ids[2]]);
            m.triangles.push([ids[0], ids[2], ids[3]]);
        }
    }
    m
}

/// Rounding of the rigid surface's own depth field (m): a 10 mm dome's apex sinks by
/// σ²/R = 0.2 mm.
const RIGID_SIGMA: f64 = 0.0015;

/// Width over which the felt depth blends from the blurred depth into the rigid one (m).
const RIGID_BLEND: f64 = 0.0002;

/// Each node's value of a field on an `nx × ny` lattice of spacing `res` (m) with its gradient
/// by central differences (one-sided at the edges): `[value, ∂/∂x, ∂/∂y]`.
fn with_gradient(field: &[f64], nx: usize, ny: usize, res: f64) -> Vec<[f64; 3]> {
    let mut values = vec![[0.0; 3]; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            let (il, ir) = (i.saturating_sub(1), (i + 1).min(nx - 1));
            let (jl, jr) = (j.saturating_sub(1), (j + 1).min(ny - 1));
            let gx = (field[j * nx + ir] - field[j * nx + il]) / ((ir - il) as f64 * res);
            let gy = (field[jr * nx + i] - field[jl * nx + i]) / ((jr - jl) as f64 * res);
            values[k] = [field[k], gx, gy];
        }
    }
    values
}

/// A C¹ minimum of the rigid depth `a` and the blurred depth `b`: `b` where `b ≤ a`, `a + k/2`
/// where `b ≥ a + k`, a quadratic blend between (so it equals both where they agree, as over a
/// flat top, and exceeds the rigid depth by at most `k/2`).
fn smooth_min(a: f64, b: f64, k: f64) -> f64 {
    let x = b - a;
    let over = if x <= 0.0 {
        0.0
    } else if x < k {
        x * x / (2.0 * k)
    } else {
        x - 0.5 * k
    };
    b - over
}

/// Separable Gaussian blur with standard deviation `sigma` nodes, edges clamped.
fn gaussian_blur(src: &[f64], nx: usize, ny: usize, sigma: f64) -> Vec<f64> {
    if sigma < 1e-3 {
        return src.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let mut w: Vec<f64> = (-r..=r)
        .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
        .collect();
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= sum);
    let mut tmp = vec![0.0; src.len()];
    for j in 0..ny {
        for i in 0..nx {
            let mut acc = 0.0;
            for (m, wk) in w.iter().enumerate() {
                let ii = (i as isize + m as isize - r).clamp(0, nx as isize - 1) as usize;
                acc += wk * src[j * nx + ii];
            }
            tmp[j * nx + i] = acc;
        }
    }
    let mut out = vec![0.0; src.len()];
    for j in 0..ny {
        for i in 0..nx {
            let mut acc = 0.0;
            for (m, wk) in w.iter().enumerate() {
                let jj = (j as isize + m as isize - r).clamp(0, ny as isize - 1) as usize;
                acc += wk * tmp[jj * nx + i];
            }
            out[j * nx + i] = acc;
        }
    }
    out
}
