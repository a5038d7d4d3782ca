//! PLY and STL reading and writing.

use std::io::Write;
use std::path::Path;

use seebelow_geometry::GeometryError;
use seebelow_geometry::io::*;
use seebelow_sdk::{Grid, GridCell, GridInfo, Mesh, Vec3};

fn pts() -> Vec<Vec3> {
    (0..50)
        .map(|i| {
            Vec3::new(
                i as f64 * 0.001,
                -0.25 + i as f64 * 1e-7,
                0.5 / (i + 1) as f64,
            )
        })
        .collect()
}

#[test]
fn point_clouds_round_trip_exactly_in_both_formats() {
    let dir = tempfile::tempdir().unwrap();
    let p = pts();
    let n: Vec<Vec3> = p.iter().map(|_| Vec3::new(0.0, 0.6, 0.8)).collect();
    for fmt in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
        let path = dir.path().join(format!("c{fmt:?}.ply"));
        write_points_ply_as(&path, &p, Some(&n), fmt).unwrap();
        let back = read_point_cloud_ply(&path).unwrap();
        assert_eq!(back.points, p, "{fmt:?}");
        assert_eq!(back.normals.as_deref(), Some(&n[..]));
        assert!(back.colors.is_none());
    }
    let path = dir.path().join("plain.ply");
    write_points_ply(&path, &p, None).unwrap();
    let back = read_point_cloud_ply(&path).unwrap();
    assert_eq!(back.points, p);
    assert!(back.normals.is_none());
    let head = std::fs::read(&path).unwrap();
    assert!(head.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
}

#[test]
fn reads_float_clouds_with_colours() {
    let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n0.5 1 2 255 0 10\n-1 0.25 3 1 2 3\n";
    let c = read_point_cloud_ply_from(&mut text.as_bytes(), Path::new("mem")).unwrap();
    assert_eq!(
        c.points,
        vec![Vec3::new(0.5, 1.0, 2.0), Vec3::new(-1.0, 0.25, 3.0)]
    );
    assert_eq!(c.colors, Some(vec![[255, 0, 10], [1, 2, 3]]));
}

#[test]
fn binary_little_endian_written_by_hand_is_read() {
    let mut data = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in [1.0f32, 2.0, 3.0, -4.0, 5.5, 0.125] {
        data.extend_from_slice(&v.to_le_bytes());
    }
    let c = read_point_cloud_ply_from(&mut &data[..], Path::new("mem")).unwrap();
    assert_eq!(
        c.points,
        vec![Vec3::new(1.0, 2.0, 3.0), Vec3::new(-4.0, 5.5, 0.125)]
    );
    // Truncated: the second vertex loses its last coordinate.
    let cut = &data[..data.len() - 4];
    let err = read_point_cloud_ply_from(&mut &cut[..], Path::new("cut.ply")).unwrap_err();
    assert!(matches!(err, GeometryError::Malformed { .. }), "{err}");
    assert!(err.to_string().contains("cut.ply"), "{err}");
}

#[test]
fn malformed_files_are_typed_errors() {
    let cases: [(&str, &str); 4] = [
        ("not a ply file\n", ""),
        (
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 1 1\n",
            "expected 3",
        ),
        (
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n",
            "`z`",
        ),
        (
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 zero 0\n",
            "",
        ),
    ];
    for (text, needle) in cases {
        let err =
            read_point_cloud_ply_from(&mut text.as_bytes(), Path::new("bad.ply")).unwrap_err();
        assert!(
            matches!(err, GeometryError::Malformed { .. }),
            "{text}: {err}"
        );
        assert!(err.to_string().contains(needle), "{text}: {err}");
    }
    let err = read_point_cloud_ply("/nonexistent/x.ply").unwrap_err();
    assert!(matches!(err, GeometryError::Io { .. }), "{err}");
}

#[test]
fn meshes_round_trip_and_polygons_are_fanned() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = Mesh {
        vertices: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.5),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    };
    for fmt in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
        let path = dir.path().join(format!("m{fmt:?}.ply"));
        write_mesh_ply_as(&path, &mesh, None, fmt).unwrap();
        assert_eq!(read_mesh_ply(&path).unwrap(), mesh);
    }
    let quad = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    let m = read_mesh_ply_from(&mut quad.as_bytes(), Path::new("q")).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    let bad = quad.replace("4 0 1 2 3", "3 0 1 9");
    let err = read_mesh_ply_from(&mut bad.as_bytes(), Path::new("q")).unwrap_err();
    assert!(err.to_string().contains("indexes past"), "{err}");
    // A mesh with a bad index is refused by the writer too.
    let broken = Mesh {
        vertices: mesh.vertices.clone(),
        triangles: vec![[0, 1, 7]],
    };
    assert!(write_mesh_ply(dir.path().join("b.ply"), &broken).is_err());
}

#[test]
fn stl_meshes_are_read_with_shared_vertices() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.stl");
    let mut f = std::fs::File::create(&path).unwrap();
    write!(
        f,
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n"
    )
    .unwrap();
    drop(f);
    let m = read_mesh_stl(&path).unwrap();
    assert_eq!(m.vertices.len(), 4);
    assert_eq!(m.triangles.len(), 2);
    let bad = dir.path().join("bad.stl");
    std::fs::write(&bad, b"solid x\nfacet nonsense\n").unwrap();
    assert!(matches!(
        read_mesh_stl(&bad).unwrap_err(),
        GeometryError::Malformed { format: "STL", .. }
    ));
}

#[test]
fn grids_are_written_with_cell_addresses() {
    let dir = tempfile::tempdir().unwrap();
    let cells: Vec<GridCell> = (0..6)
        .map(|i| GridCell {
            u: i % 3,
            v: i / 3,
            point: Vec3::new(i as f64 * 0.002, 0.0, 0.01),
            normal: Vec3::Z,
            valid: (i != 4) as u8,
        })
        .collect();
    let grid = Grid {
        info: GridInfo {
            nu: 3,
            nv: 2,
            dx: 0.002,
            dy: 0.002,
            frame: Default::default(),
        },
        cells,
    };
    let path = dir.path().join("g.ply");
    write_grid_ply_as(&path, &grid, PlyFormat::Ascii).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("property uint u") && text.contains("property uchar valid"));
    assert!(text.contains("comment grid nu 3 nv 2 dx 0.002"));
    let back = read_point_cloud_ply(&path).unwrap();
    assert_eq!(back.points.len(), 6);
    assert_eq!(back.points[5], grid.cells[5].point);
    write_grid_ply(dir.path().join("g.bin.ply"), &grid).unwrap();
    let short = Grid {
        info: grid.info,
        cells: grid.cells[..5].to_vec(),
    };
    assert!(matches!(
        write_grid_ply(dir.path().join("s.ply"), &short).unwrap_err(),
        GeometryError::LengthMismatch(_)
    ));
}
