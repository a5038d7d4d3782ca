//! Reading and writing point clouds, meshes and grids: PLY (ascii and binary little-endian)
//! through `ply-rs-bw`, STL meshes through `stl_io`.
//!
//! Coordinates are metres in whatever frame the data is in (base frame for everything the
//! pipeline writes). Writers use `double` properties, so a round trip is exact.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType,
    ScalarType,
};
use ply_rs_bw::writer::Writer;
use seebelow_sdk::{Grid, Mesh, Vec3};

use crate::error::{GeometryError, Result};
use crate::mesh::validate_mesh;

/// A point cloud as read from a file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions (m).
    pub points: Vec<Vec3>,
    /// Per-point normals, when the file has `nx, ny, nz`.
    pub normals: Option<Vec<Vec3>>,
    /// Per-point RGB colours, when the file has `red, green, blue`.
    pub colors: Option<Vec<[u8; 3]>>,
}

/// PLY payload encodings the writers produce.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlyFormat {
    /// Binary little-endian (compact; the default).
    #[default]
    BinaryLittleEndian,
    /// Human-readable ascii.
    Ascii,
}

fn malformed(path: &Path, reason: impl Into<String>) -> GeometryError {
    GeometryError::Malformed {
        path: path.to_path_buf(),
        format: "PLY",
        reason: reason.into(),
    }
}

fn io_err(path: &Path, source: std::io::Error) -> GeometryError {
    GeometryError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn scalar_f64(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

fn read_ply(reader: &mut impl Read, path: &Path) -> Result<Ply<DefaultElement>> {
    let mut buf = BufReader::new(reader);
    let parser = Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut buf)
        .map_err(|e| malformed(path, e.to_string()))?;
    for (name, def) in &ply.header.elements {
        let got = ply.payload.get(name).map_or(0, |v| v.len());
        if got != def.count {
            return Err(malformed(
                path,
                format!(
                    "truncated: the header declares {} `{name}` elements, the file holds {got}",
                    def.count
                ),
            ));
        }
    }
    Ok(ply)
}

fn vertex_xyz(ply: &Ply<DefaultElement>, path: &Path) -> Result<Vec<Vec3>> {
    let Some(vertices) = ply.payload.get("vertex") else {
        return Err(malformed(path, "no `vertex` element"));
    };
    let get = |e: &DefaultElement, i: usize, k: &str| -> Result<f64> {
        e.get(k)
            .and_then(scalar_f64)
            .ok_or_else(|| malformed(path, format!("vertex {i} has no scalar property `{k}`")))
    };
    vertices
        .iter()
        .enumerate()
        .map(|(i, e)| Ok(Vec3::new(get(e, i, "x")?, get(e, i, "y")?, get(e, i, "z")?)))
        .collect()
}

/// Reads a PLY point cloud (positions, plus normals and colours when present) from a reader.
pub fn read_point_cloud_ply_from(reader: &mut impl Read, path: &Path) -> Result<PointCloud> {
    let ply = read_ply(reader, path)?;
    let points = vertex_xyz(&ply, path)?;
    let vertices = &ply.payload["vertex"];
    let has = |k: &str| vertices.first().is_some_and(|e| e.contains_key(k));
    let normals = if has("nx") && has("ny") && has("nz") {
        let mut out = Vec::with_capacity(vertices.len());
        for (i, e) in vertices.iter().enumerate() {
            let g = |k: &str| {
                e.get(k).and_then(scalar_f64).ok_or_else(|| {
                    malformed(path, format!("vertex {i} has no scalar property `{k}`"))
                })
            };
            out.push(Vec3::new(g("nx")?, g("ny")?, g("nz")?));
        }
        Some(out)
    } else {
        None
    };
    let colors = if has("red") && has("green") && has("blue") {
        let mut out = Vec::with_capacity(vertices.len());
        for (i, e) in vertices.iter().enumerate() {
            let g = |k: &str| {
                e.get(k).and_then(|p| p.to_u8_color_lossy()).ok_or_else(|| {
                    malformed(path, format!("vertex {i} has no colour property `{k}`"))
                })
            };
            out.push([g("red")?, g("green")?, g("blue")?]);
        }
        Some(out)
    } else {
        None
    };
    Ok(PointCloud {
        points,
        normals,
        colors,
    })
}

/// Opens a regular file of at most [`seebelow_sdk::fs::MAX_DATA_BYTES`] for reading.
fn open(path: &Path) -> Result<std::io::Take<File>> {
    seebelow_sdk::fs::open_bounded(path, seebelow_sdk::fs::MAX_DATA_BYTES).map_err(|e| match e {
        seebelow_sdk::fs::ReadError::Io { source, .. } => io_err(path, source),
        other => io_err(path, std::io::Error::other(other.to_string())),
    })
}

/// Reads a PLY point cloud file (ascii or binary).
pub fn read_point_cloud_ply(path: impl AsRef<Path>) -> Result<PointCloud> {
    let path = path.as_ref();
    let mut f = open(path)?;
    read_point_cloud_ply_from(&mut f, path)
}

/// Reads a triangle mesh from PLY (polygons are fan-triangulated).
pub fn read_mesh_ply(path: impl AsRef<Path>) -> Result<Mesh> {
    let path = path.as_ref();
    let mut f = open(path)?;
    read_mesh_ply_from(&mut f, path)
}

/// Reads a triangle mesh from PLY data (polygons are fan-triangulated).
pub fn read_mesh_ply_from(reader: &mut impl Read, path: &Path) -> Result<Mesh> {
    let ply = read_ply(reader, path)?;
    let vertices = vertex_xyz(&ply, path)?;
    let mut triangles = Vec::new();
    if let Some(faces) = ply.payload.get("face") {
        for (i, f) in faces.iter().enumerate() {
            let list = f
                .get("vertex_indices")
                .or_else(|| f.get("vertex_index"))
                .and_then(|p| p.to_u32_list())
                .ok_or_else(|| {
                    malformed(
                        path,
                        format!("face {i} has no integer list `vertex_indices`"),
                    )
                })?;
            if list.len() < 3 {
                return Err(malformed(
                    path,
                    format!("face {i} has fewer than 3 vertices"),
                ));
            }
            for k in 1..list.len() - 1 {
                triangles.push([list[0], list[k], list[k + 1]]);
            }
        }
    }
    let mesh = Mesh {
        vertices,
        triangles,
    };
    validate_mesh(&mesh).map_err(|e| malformed(path, e.to_string()))?;
    Ok(mesh)
}

/// Reads an STL mesh (ascii or binary), merging shared vertices.
pub fn read_mesh_stl(path: impl AsRef<Path>) -> Result<Mesh> {
    let path = path.as_ref();
    let mut f = BufReader::new(open(path)?);
    read_mesh_stl_from(&mut f, path)
}

/// Reads an STL mesh (ascii or binary) from a reader, merging shared vertices (`path` names it
/// in errors).
pub fn read_mesh_stl_from<R: Read + std::io::Seek>(reader: &mut R, path: &Path) -> Result<Mesh> {
    let stl = stl_io::read_stl(reader).map_err(|e| GeometryError::Malformed {
        path: path.to_path_buf(),
        format: "STL",
        reason: e.to_string(),
    })?;
    let mesh = Mesh {
        vertices: stl
            .vertices
            .iter()
            .map(|v| Vec3::new(v.0[0] as f64, v.0[1] as f64, v.0[2] as f64))
            .collect(),
        triangles: stl
            .faces
            .iter()
            .map(|f| f.vertices.map(|i| i as u32))
            .collect(),
    };
    validate_mesh(&mesh).map_err(|e| GeometryError::Malformed {
        path: path.to_path_buf(),
        format: "STL",
        reason: e.to_string(),
    })?;
    Ok(mesh)
}

fn scalar_def(name: &str, t: ScalarType) -> PropertyDef {
    PropertyDef::new(name.to_string(), PropertyType::Scalar(t))
}

fn vertex_def(normals: bool, extra: &[(&str, ScalarType)]) -> ElementDef {
    let mut e = ElementDef::new("vertex".to_string());
    for k in ["x", "y", "z"] {
        e.properties.add(scalar_def(k, ScalarType::Double));
    }
    if normals {
        for k in ["nx", "ny", "nz"] {
            e.properties.add(scalar_def(k, ScalarType::Double));
        }
    }
    for (k, t) in extra {
        e.properties.add(scalar_def(k, t.clone()));
    }
    e
}

fn vertex_element(p: &Vec3, n: Option<&Vec3>) -> DefaultElement {
    let mut e = DefaultElement::new();
    e.insert("x".into(), Property::Double(p.x));
    e.insert("y".into(), Property::Double(p.y));
    e.insert("z".into(), Property::Double(p.z));
    if let Some(n) = n {
        e.insert("nx".into(), Property::Double(n.x));
        e.insert("ny".into(), Property::Double(n.y));
        e.insert("nz".into(), Property::Double(n.z));
    }
    e
}

fn new_ply(format: PlyFormat, comment: &str) -> Ply<DefaultElement> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = match format {
        PlyFormat::Ascii => Encoding::Ascii,
        PlyFormat::BinaryLittleEndian => Encoding::BinaryLittleEndian,
    };
    ply.header.comments.push(comment.to_string());
    ply.header
        .comments
        .push("units: metres; written by seebelow-geometry".to_string());
    ply
}

fn write_to(path: &Path, mut ply: Ply<DefaultElement>) -> Result<()> {
    let f = File::create(path).map_err(|e| io_err(path, e))?;
    let mut w = BufWriter::new(f);
    write_ply_to(&mut w, &mut ply, path)?;
    w.flush().map_err(|e| io_err(path, e))
}

fn write_ply_to(out: &mut impl Write, ply: &mut Ply<DefaultElement>, path: &Path) -> Result<()> {
    Writer::new()
        .write_ply(out, ply)
        .map_err(|e| io_err(path, e))?;
    Ok(())
}

fn points_ply(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    format: PlyFormat,
) -> Result<Ply<DefaultElement>> {
    if let Some(n) = normals
        && n.len() != points.len()
    {
        return Err(GeometryError::LengthMismatch(format!(
            "{} normals for {} points",
            n.len(),
            points.len()
        )));
    }
    let mut ply = new_ply(format, "point cloud");
    ply.header.elements.add(vertex_def(normals.is_some(), &[]));
    let list = points
        .iter()
        .enumerate()
        .map(|(i, p)| vertex_element(p, normals.map(|n| &n[i])))
        .collect();
    ply.payload.insert("vertex".into(), list);
    Ok(ply)
}

/// Writes a point cloud (optionally with normals) as binary little-endian PLY.
pub fn write_points_ply(
    path: impl AsRef<Path>,
    points: &[Vec3],
    normals: Option<&[Vec3]>,
) -> Result<()> {
    write_points_ply_as(path, points, normals, PlyFormat::default())
}

/// Writes a point cloud (optionally with normals) as PLY in the given format.
pub fn write_points_ply_as(
    path: impl AsRef<Path>,
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    format: PlyFormat,
) -> Result<()> {
    write_to(path.as_ref(), points_ply(points, normals, format)?)
}

fn mesh_ply(
    mesh: &Mesh,
    normals: Option<&[Vec3]>,
    format: PlyFormat,
) -> Result<Ply<DefaultElement>> {
    validate_mesh(mesh)?;
    let mut ply = points_ply(&mesh.vertices, normals, format)?;
    ply.header.comments[0] = "triangle mesh".to_string();
    let mut face = ElementDef::new("face".to_string());
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    ));
    ply.header.elements.add(face);
    let faces = mesh
        .triangles
        .iter()
        .map(|t| {
            let mut e = DefaultElement::new();
            e.insert("vertex_indices".into(), Property::ListUInt(t.to_vec()));
            e
        })
        .collect();
    ply.payload.insert("face".into(), faces);
    Ok(ply)
}

/// Writes a triangle mesh as binary little-endian PLY.
pub fn write_mesh_ply(path: impl AsRef<Path>, mesh: &Mesh) -> Result<()> {
    write_mesh_ply_as(path, mesh, None, PlyFormat::default())
}

/// Writes a triangle mesh, optionally with vertex normals, as PLY in the given format.
pub fn write_mesh_ply_as(
    path: impl AsRef<Path>,
    mesh: &Mesh,
    normals: Option<&[Vec3]>,
    format: PlyFormat,
) -> Result<()> {
    write_to(path.as_ref(), mesh_ply(mesh, normals, format)?)
}

fn grid_ply(grid: &Grid, format: PlyFormat) -> Result<Ply<DefaultElement>> {
    if grid.cells.len() != grid.info.len() {
        return Err(GeometryError::LengthMismatch(format!(
            "grid of {} x {} has {} cells",
            grid.info.nu,
            grid.info.nv,
            grid.cells.len()
        )));
    }
    let mut ply = new_ply(
        format,
        "surface grid: one vertex per cell (u, v), row-major in v",
    );
    let i = grid.info;
    let f = i.frame;
    ply.header.comments.push(format!(
        "grid nu {} nv {} dx {} dy {} frame_position {} {} {} frame_quaternion_wxyz {} {} {} {}",
        i.nu,
        i.nv,
        i.dx,
        i.dy,
        f.position.x,
        f.position.y,
        f.position.z,
        f.orientation.w,
        f.orientation.x,
        f.orientation.y,
        f.orientation.z
    ));
    ply.header.elements.add(vertex_def(
        true,
        &[
            ("u", ScalarType::UInt),
            ("v", ScalarType::UInt),
            ("valid", ScalarType::UChar),
        ],
    ));
    let list = grid
        .cells
        .iter()
        .map(|c| {
            let mut e = vertex_element(&c.point, Some(&c.normal));
            e.insert("u".into(), Property::UInt(c.u));
            e.insert("v".into(), Property::UInt(c.v));
            e.insert("valid".into(), Property::UChar(c.valid));
            e
        })
        .collect();
    ply.payload.insert("vertex".into(), list);
    Ok(ply)
}

/// Writes a surface grid as binary little-endian PLY: one vertex per cell with its normal and
/// `u`, `v`, `valid` properties; the lattice geometry goes in a header comment.
pub fn write_grid_ply(path: impl AsRef<Path>, grid: &Grid) -> Result<()> {
    write_grid_ply_as(path, grid, PlyFormat::default())
}

/// Writes a surface grid as PLY in the given format (see [`write_grid_ply`]).
pub fn write_grid_ply_as(path: impl AsRef<Path>, grid: &Grid, format: PlyFormat) -> Result<()> {
    write_to(path.as_ref(), grid_ply(grid, format)?)
}

/// Encodes a point cloud as PLY bytes (for in-memory use and tests).
pub fn points_ply_bytes(
    points: &[Vec3],
    normals: Option<&[Vec3]>,
    format: PlyFormat,
) -> Result<Vec<u8>> {
    let mut ply = points_ply(points, normals, format)?;
    let mut out = Vec::new();
    write_ply_to(&mut out, &mut ply, &PathBuf::new())?;
    Ok(out)
}
