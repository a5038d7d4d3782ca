//! Triangle surface meshes of a 2.5D scan: Delaunay triangulation in the best-fit plane with
//! long-edge and tilt filters, Laplacian and Taubin smoothing, normals and areas.
//!
//! All lengths are in metres, angles in radians.

use std::collections::HashMap;

use nalgebra::Vector3;
use seebelow_sdk::{Mesh, Vec3};
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

use crate::cloud::{Orientation, fit_plane};
use crate::error::{GeometryError, Result};

/// A triangle mesh with a unit normal per vertex.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    /// Vertex positions (m).
    pub vertices: Vec<Vec3>,
    /// Unit outward normal per vertex.
    pub normals: Vec<Vec3>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl SurfaceMesh {
    /// Builds a mesh from an SDK mesh, computing area-weighted vertex normals.
    pub fn from_mesh(mesh: &Mesh) -> Result<Self> {
        validate_mesh(mesh)?;
        let mut m = SurfaceMesh {
            vertices: mesh.vertices.clone(),
            normals: Vec::new(),
            triangles: mesh.triangles.clone(),
        };
        m.normals = vertex_normals(&m.vertices, &m.triangles);
        Ok(m)
    }

    /// The SDK mesh (positions and triangles; normals dropped).
    pub fn to_mesh(&self) -> Mesh {
        Mesh {
            vertices: self.vertices.clone(),
            triangles: self.triangles.clone(),
        }
    }

    /// Total surface area (m²).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| triangle_area(&self.vertices, t))
            .sum()
    }

    /// Recomputes the vertex normals from the faces (area weighted).
    pub fn recompute_normals(&mut self) {
        self.normals = vertex_normals(&self.vertices, &self.triangles);
    }
}

/// Checks that a mesh's coordinates are finite and its indices in range.
pub fn validate_mesh(mesh: &Mesh) -> Result<()> {
    if let Some(i) = mesh.vertices.iter().position(|v| !v.is_finite()) {
        return Err(GeometryError::InvalidMesh(format!(
            "vertex {i} has a non-finite coordinate"
        )));
    }
    let n = mesh.vertices.len();
    if let Some((i, t)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&v| v as usize >= n))
    {
        return Err(GeometryError::InvalidMesh(format!(
            "triangle {i} {t:?} indexes past the {n} vertices"
        )));
    }
    Ok(())
}

/// Area of one triangle (m²).
pub fn triangle_area(vertices: &[Vec3], t: &[u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| vertices[i as usize].na());
    0.5 * (b - a).cross(&(c - a)).norm()
}

/// Area-weighted vertex normals (unit; zero for vertices in no triangle).
pub fn vertex_normals(vertices: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vector3::<f64>::zeros(); vertices.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize].na());
        // The cross product's length is twice the area: area weighting for free.
        let n = (b - a).cross(&(c - a));
        for &i in t {
            acc[i as usize] += n;
        }
    }
    acc.into_iter()
        .map(|n| {
            let l = n.norm();
            if l > 0.0 {
                Vec3::from(n / l)
            } else {
                Vec3::ZERO
            }
        })
        .collect()
}

/// Parameters of [`triangulate_height_field`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshParams {
    /// Triangles with a 3D edge longer than this are dropped (m): removes hull-spanning
    /// slivers and bridges over dropouts.
    pub max_edge_length: f64,
    /// Triangles tilted more than this from the best-fit plane are dropped (rad): removes
    /// the steep walls left by depth discontinuities and stray outliers.
    pub max_tilt: f64,
    /// Which way is outside (the triangle winding and normal sign follow it).
    pub orientation: Orientation,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self {
            max_edge_length: 0.005,
            max_tilt: 80f64.to_radians(),
            orientation: Orientation::Along(Vec3::Z),
        }
    }
}

struct Site {
    pos: Point2<f64>,
    index: u32,
}

impl HasPosition for Site {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// Triangulates a 2.5D point set: Delaunay in its best-fit (PCA) plane, then drops triangles
/// with an edge over `max_edge_length` or a tilt over `max_tilt`, and unused vertices.
///
/// `normals` (one per point, e.g. from [`crate::cloud::fit_local_surfaces`]) become the
/// vertex normals; pass `None` to compute them from the faces.
pub fn triangulate_height_field(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    params: &MeshParams,
) -> Result<SurfaceMesh> {
    if !(params.max_edge_length.is_finite() && params.max_edge_length > 0.0) {
        return Err(GeometryError::param(
            "max_edge_length",
            params.max_edge_length,
            "must be a finite number > 0",
        ));
    }
    if !(params.max_tilt.is_finite() && params.max_tilt > 0.0) {
        return Err(GeometryError::param(
            "max_tilt",
            params.max_tilt,
            "must be a finite angle > 0",
        ));
    }
    if let Some(n) = normals
        && n.len() != points.len()
    {
        return Err(GeometryError::LengthMismatch(format!(
            "{} normals for {} points",
            n.len(),
            points.len()
        )));
    }
    let plane = fit_plane(points, "meshing")?;
    let mut normal = plane.normal;
    let reference = match params.orientation {
        Orientation::Along(d) => d.na(),
        Orientation::TowardPoint(c) => c.na() - plane.centroid,
    };
    if normal.dot(&reference) < 0.0 {
        normal = -normal;
    }
    let ex = plane.major;
    let ey = normal.cross(&ex);
    let sites: Vec<Site> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let d = p.na() - plane.centroid;
            Site {
                pos: Point2::new(d.dot(&ex), d.dot(&ey)),
                index: i as u32,
            }
        })
        .collect();
    let tri: DelaunayTriangulation<Site> =
        DelaunayTriangulation::bulk_load(sites).map_err(|e| GeometryError::Numerical {
            stage: "Delaunay triangulation",
            reason: format!("{e:?}"),
        })?;
    let max_e2 = params.max_edge_length * params.max_edge_length;
    let cos_tilt = params.max_tilt.cos();
    let mut triangles = Vec::with_capacity(tri.num_inner_faces());
    for face in tri.inner_faces() {
        let mut t = face.vertices().map(|v| v.data().index);
        let [a, b, c] = t.map(|i| points[i as usize].na());
        if (b - a).norm_squared() > max_e2
            || (c - b).norm_squared() > max_e2
            || (a - c).norm_squared() > max_e2
        {
            continue;
        }
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len <= 0.0 {
            continue;
        }
        let cos = n.dot(&normal) / len;
        if cos < 0.0 {
            // Wind counter-clockwise as seen from outside.
            t.swap(1, 2);
        }
        if cos.abs() < cos_tilt {
            continue;
        }
        triangles.push(t);
    }
    if triangles.is_empty() {
        return Err(GeometryError::Degenerate {
            stage: "meshing",
            reason: format!(
                "no triangle passed the filters (max edge {} m); the points may be too sparse",
                params.max_edge_length
            ),
        });
    }
    Ok(compact(points, normals, &triangles, Some(&normal)))
}

/// Keeps only referenced vertices, renumbering triangles.
pub(crate) fn compact(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    triangles: &[[u32; 3]],
    fallback_normal: Option<&Vector3<f64>>,
) -> SurfaceMesh {
    let mut remap = vec![u32::MAX; points.len()];
    let mut vertices = Vec::new();
    let mut kept_normals = Vec::new();
    let mut out_tris = Vec::with_capacity(triangles.len());
    for t in triangles {
        let mut nt = [0u32; 3];
        for (k, &i) in t.iter().enumerate() {
            let i = i as usize;
            if remap[i] == u32::MAX {
                remap[i] = vertices.len() as u32;
                vertices.push(points[i]);
                if let Some(n) = normals {
                    kept_normals.push(n[i]);
                }
            }
            nt[k] = remap[i];
        }
        out_tris.push(nt);
    }
    let mut mesh = SurfaceMesh {
        vertices,
        normals: kept_normals,
        triangles: out_tris,
    };
    if normals.is_none() {
        mesh.recompute_normals();
        if let Some(f) = fallback_normal {
            for n in &mut mesh.normals {
                if n.norm() == 0.0 {
                    *n = Vec3::from(*f);
                }
            }
        }
    }
    mesh
}

/// Vertex adjacency lists and a boundary flag per vertex.
fn adjacency(mesh: &SurfaceMesh) -> (Vec<Vec<u32>>, Vec<bool>) {
    let n = mesh.vertices.len();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.triangles.len() * 2);
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    let mut adj = vec![Vec::new(); n];
    let mut boundary = vec![false; n];
    for (&(a, b), &count) in &edges {
        adj[a as usize].push(b);
        adj[b as usize].push(a);
        if count == 1 {
            boundary[a as usize] = true;
            boundary[b as usize] = true;
        }
    }
    for a in &mut adj {
        a.sort_unstable();
    }
    (adj, boundary)
}

fn umbrella_step(mesh: &mut SurfaceMesh, adj: &[Vec<u32>], boundary: &[bool], factor: f64) {
    let old: Vec<Vector3<f64>> = mesh.vertices.iter().map(|v| v.na()).collect();
    for (i, nb) in adj.iter().enumerate() {
        if boundary[i] || nb.is_empty() {
            continue;
        }
        let mean = nb.iter().map(|&j| old[j as usize]).sum::<Vector3<f64>>() / nb.len() as f64;
        mesh.vertices[i] = Vec3::from(old[i] + factor * (mean - old[i]));
    }
}

fn check_factor(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v.abs() < 1.0 {
        Ok(())
    } else {
        Err(GeometryError::param(
            name,
            v,
            "must be finite with |value| < 1",
        ))
    }
}

/// Uniform Laplacian smoothing (`iterations` steps of factor `lambda`); boundary vertices stay
/// fixed. Shrinks curved surfaces; see [`taubin_smooth`]. Recomputes the normals.
pub fn laplacian_smooth(mesh: &mut SurfaceMesh, iterations: u32, lambda: f64) -> Result<()> {
    check_factor("lambda", lambda)?;
    if iterations == 0 {
        return Ok(());
    }
    let (adj, boundary) = adjacency(mesh);
    for _ in 0..iterations {
        umbrella_step(mesh, &adj, &boundary, lambda);
    }
    mesh.recompute_normals();
    Ok(())
}

/// Taubin λ|μ smoothing (`iterations` pairs of a shrinking step `lambda` > 0 and an inflating
/// step `mu` < -lambda): a low-pass filter that does not shrink. Boundary vertices stay fixed.
/// Recomputes the normals.
pub fn taubin_smooth(mesh: &mut SurfaceMesh, iterations: u32, lambda: f64, mu: f64) -> Result<()> {
    check_factor("lambda", lambda)?;
    check_factor("mu", mu)?;
    if !(lambda > 0.0 && mu < -lambda) {
        return Err(GeometryError::param(
            "mu",
            mu,
            "Taubin smoothing needs lambda > 0 and mu < -lambda",
        ));
    }
    if iterations == 0 {
        return Ok(());
    }
    let (adj, boundary) = adjacency(mesh);
    for _ in 0..iterations {
        umbrella_step(mesh, &adj, &boundary, lambda);
        umbrella_step(mesh, &adj, &boundary, mu);
    }
    mesh.recompute_normals();
    Ok(())
}
