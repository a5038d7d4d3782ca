//! Property tests of the file readers: arbitrary bytes and mutated valid files never panic;
//! whatever they accept is a valid mesh or cloud (finite points, triangle indices in range).

use std::io::Cursor;
use std::path::Path;

use proptest::prelude::*;
use seebelow_geometry::io;
use seebelow_sdk::{Mesh, Vec3};

fn tetra() -> Mesh {
    Mesh {
        vertices: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
            Vec3::new(0.0, 0.0, 0.01),
        ],
        triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    }
}

fn valid_mesh(m: &Mesh) -> bool {
    m.vertices
        .iter()
        .all(|v| v.x.is_finite() && v.y.is_finite() && v.z.is_finite())
        && m.triangles
            .iter()
            .all(|t| t.iter().all(|&i| (i as usize) < m.vertices.len()))
}

/// A valid mesh PLY of `format`, as bytes.
fn mesh_ply(format: io::PlyFormat) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("m.ply");
    io::write_mesh_ply_as(&p, &tetra(), None, format).expect("write");
    std::fs::read(&p).expect("read")
}

/// A valid binary STL of the tetrahedron.
fn stl() -> Vec<u8> {
    let mut b = vec![0u8; 80];
    let m = tetra();
    b.extend_from_slice(&(m.triangles.len() as u32).to_le_bytes());
    for t in &m.triangles {
        b.extend_from_slice(&[0u8; 12]);
        for &i in t {
            let v = m.vertices[i as usize];
            for c in [v.x, v.y, v.z] {
                b.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

/// `bytes` with up to 8 bytes overwritten and a random cut.
fn mutate(bytes: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let n = bytes.len();
    (prop::collection::vec((0..n, any::<u8>()), 0..8), 0..=n).prop_map(move |(edits, cut)| {
        let mut b = bytes.clone();
        for (i, v) in edits {
            b[i] = v;
        }
        b.truncate(cut.max(1));
        b
    })
}

fn path() -> &'static Path {
    Path::new("fuzz.ply")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_any_reader(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        if let Ok(m) = io::read_mesh_ply_from(&mut Cursor::new(&bytes), path()) {
            prop_assert!(valid_mesh(&m));
        }
        let _ = io::read_point_cloud_ply_from(&mut Cursor::new(&bytes), path());
        if let Ok(m) = io::read_mesh_stl_from(&mut Cursor::new(&bytes), path()) {
            prop_assert!(valid_mesh(&m));
        }
    }

    #[test]
    fn mutated_ascii_ply_never_panics(bytes in mutate(mesh_ply(io::PlyFormat::Ascii))) {
        if let Ok(m) = io::read_mesh_ply_from(&mut Cursor::new(&bytes), path()) {
            prop_assert!(valid_mesh(&m));
        }
        let _ = io::read_point_cloud_ply_from(&mut Cursor::new(&bytes), path());
    }

    #[test]
    fn mutated_binary_ply_never_panics(bytes in mutate(mesh_ply(io::PlyFormat::BinaryLittleEndian))) {
        if let Ok(m) = io::read_mesh_ply_from(&mut Cursor::new(&bytes), path()) {
            prop_assert!(valid_mesh(&m));
        }
        let _ = io::read_point_cloud_ply_from(&mut Cursor::new(&bytes), path());
    }

    #[test]
    fn mutated_stl_never_panics(bytes in mutate(stl())) {
        if let Ok(m) = io::read_mesh_stl_from(&mut Cursor::new(&bytes), path()) {
            prop_assert!(valid_mesh(&m));
        }
    }
}

#[test]
fn the_unmutated_files_are_read() {
    // The seeds of the properties are valid, so the properties start from files the readers
    // accept, and the mutations are what is tested.
    for f in [io::PlyFormat::Ascii, io::PlyFormat::BinaryLittleEndian] {
        let m = io::read_mesh_ply_from(&mut Cursor::new(mesh_ply(f)), path()).expect("ply");
        assert_eq!(m.triangles.len(), 4);
    }
    let m = io::read_mesh_stl_from(&mut Cursor::new(stl()), path()).expect("stl");
    assert_eq!((m.vertices.len(), m.triangles.len()), (4, 4));
}
