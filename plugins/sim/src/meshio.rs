//! Reading closed triangle meshes (PLY, STL) for mesh tumors, and the mesh helpers the
//! ground truth needs (welding, closedness, clipping at a plane).

use std::collections::HashMap;
use std::io::BufReader;
use std::path::Path;

use nalgebra::Point3;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

/// A triangle soup with shared vertices, in metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (m).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// Reads a PLY or STL file (by extension), welding coincident vertices.
pub fn load(path: &str) -> Result<TriMesh, String> {
    let lower = path.to_ascii_lowercase();
    let mesh = if lower.ends_with(".stl") {
        load_stl(path)?
    } else if lower.ends_with(".ply") {
        load_ply(path)?
    } else {
        return Err(format!(
            "`{path}`: unknown mesh format (expected a .ply or .stl file)"
        ));
    };
    if mesh.triangles.is_empty() {
        return Err(format!("`{path}`: the mesh has no triangles"));
    }
    Ok(weld(&mesh))
}

fn load_stl(path: &str) -> Result<TriMesh, String> {
    let file = seebelow_sdk::fs::open_bounded(Path::new(path), seebelow_sdk::fs::MAX_DATA_BYTES)
        .map_err(|e| e.to_string())?;
    let mut reader = BufReader::new(file);
    let stl =
        stl_io::read_stl(&mut reader).map_err(|e| format!("cannot read STL `{path}`: {e}"))?;
    let vertices = stl
        .vertices
        .iter()
        .map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    let mut triangles = Vec::with_capacity(stl.faces.len());
    for f in &stl.faces {
        let idx = f.vertices.map(|i| i as u32);
        triangles.push(idx);
    }
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

fn scalar(p: &Property) -> Option<f64> {
    match p {
        Property::Double(v) => Some(*v),
        other => other.to_f32_lossy().map(f64::from),
    }
}

fn load_ply(path: &str) -> Result<TriMesh, String> {
    let file = seebelow_sdk::fs::open_bounded(Path::new(path), seebelow_sdk::fs::MAX_DATA_BYTES)
        .map_err(|e| e.to_string())?;
    let mut reader = BufReader::new(file);
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
        .map_err(|e| format!("cannot read PLY `{path}`: {e}"))?;
    let verts = ply
        .payload
        .get("vertex")
        .ok_or_else(|| format!("`{path}`: no `vertex` element"))?;
    let mut vertices = Vec::with_capacity(verts.len());
    for (i, v) in verts.iter().enumerate() {
        let c = |name: &str| {
            v.get(name)
                .and_then(scalar)
                .ok_or_else(|| format!("`{path}`: vertex {i} has no numeric `{name}`"))
        };
        vertices.push(Point3::new(c("x")?, c("y")?, c("z")?));
    }
    let faces = ply
        .payload
        .get("face")
        .ok_or_else(|| format!("`{path}`: no `face` element"))?;
    let mut triangles = Vec::with_capacity(faces.len());
    for (i, f) in faces.iter().enumerate() {
        let idx = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(|p| p.to_u32_list())
            .ok_or_else(|| format!("`{path}`: face {i} has no `vertex_indices` list"))?;
        if idx.len() < 3 {
            return Err(format!("`{path}`: face {i} has fewer than 3 vertices"));
        }
        if let Some(bad) = idx.iter().find(|&&j| j as usize >= vertices.len()) {
            return Err(format!("`{path}`: face {i} refers to missing vertex {bad}"));
        }
        // Fan-triangulate polygons.
        for k in 1..idx.len() - 1 {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

/// Merges vertices at identical positions and drops degenerate triangles.
pub fn weld(mesh: &TriMesh) -> TriMesh {
    let mut map: HashMap<[u64; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut remap = Vec::with_capacity(mesh.vertices.len());
    for v in &mesh.vertices {
        let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
        let id = *map.entry(key).or_insert_with(|| {
            vertices.push(*v);
            (vertices.len() - 1) as u32
        });
        remap.push(id);
    }
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    TriMesh {
        vertices,
        triangles,
    }
}

/// Checks that a mesh is closed and consistently oriented: every edge is used exactly twice,
/// once in each direction.
pub fn check_closed(mesh: &TriMesh) -> Result<(), String> {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    let mut open = 0usize;
    let mut inconsistent = 0usize;
    for (&(a, b), &n) in &directed {
        let back = directed.get(&(b, a)).copied().unwrap_or(0);
        if n > 1 {
            inconsistent += 1;
        } else if back == 0 {
            open += 1;
        }
    }
    if open > 0 {
        return Err(format!(
            "the mesh is not closed: {open} boundary edge(s) have no neighbouring triangle"
        ));
    }
    if inconsistent > 0 {
        return Err(format!(
            "the mesh is not a consistently oriented closed surface: {inconsistent} edge(s) are shared the wrong way"
        ));
    }
    Ok(())
}

/// Total area of a mesh (m²).
pub fn area(mesh: &TriMesh) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum()
}
