//! Config validation, tumor shapes (analytic and mesh) and the ground-truth mesh.

use crate::common;

use common::*;
use nalgebra::Vector3;
use seebelow_plugin_sim::config::{SurfaceKind, TumorConfig, TumorShape};
use seebelow_plugin_sim::{SimWorld, WorldConfig};
use seebelow_sdk::{Context, ErrorKind, Mesh, Plugin, World};

fn try_world(cfg: WorldConfig) -> Result<SimWorld, seebelow_sdk::PluginError> {
    SimWorld::new(cfg, &Context::new(1, 0))
}

fn area(m: &Mesh) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.vertices[i as usize].na());
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum()
}

/// Writes a closed box mesh [−h0, h0] × [−h1, h1] × [z0, z1] (m) as STL; `drop` leaves out
/// the last `drop` triangles (an open mesh).
fn box_stl(dir: &std::path::Path, h: [f64; 2], z: [f64; 2], drop: usize) -> String {
    let c = |i: usize| {
        let x = if i & 1 == 0 { -h[0] } else { h[0] };
        let y = if i & 2 == 0 { -h[1] } else { h[1] };
        let zz = if i & 4 == 0 { z[0] } else { z[1] };
        stl_io::Vertex::new([x as f32, y as f32, zz as f32])
    };
    // Outward-oriented faces of the cube with corners indexed by bits (x, y, z).
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut tris = Vec::new();
    for q in quads {
        for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            tris.push(stl_io::Triangle {
                normal: stl_io::Normal::new([0.0, 0.0, 0.0]),
                vertices: t.map(c),
            });
        }
    }
    tris.truncate(tris.len() - drop);
    let path = dir.join(format!("box{drop}.stl"));
    let mut f = std::fs::File::create(&path).unwrap();
    stl_io::write_stl(&mut f, tris.iter()).unwrap();
    path.to_string_lossy().into_owned()
}

#[test]
fn negative_thickness_is_rejected_with_its_key() {
    let mut c = WorldConfig::default();
    c.layers.fat = -0.01;
    let e = try_world(c).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Config);
    assert_eq!(e.key.as_deref(), Some("layers.fat"));
}

#[test]
fn tumor_above_the_skin_is_rejected() {
    let mut c = WorldConfig::default();
    c.tumors[0].radius = 0.017; // fat is 15 mm: it would poke into the skin
    let e = try_world(c).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("tumors[0]"));
    assert!(e.message.contains("skin"), "{}", e.message);
}

#[test]
fn tumor_outside_the_phantom_is_rejected() {
    let mut c = WorldConfig::default();
    c.tumors[0].position = [0.095, 0.0];
    let e = try_world(c).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("tumors[0].position"));
}

#[test]
fn unknown_shape_names_its_key() {
    let text = "[[tumors]]\nshape = \"cube\"\n";
    let e = seebelow_sdk::parse_config::<WorldConfig>(text).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Config);
    assert!(e.key.as_deref().unwrap_or("").contains("shape"), "{e:?}");
}

#[test]
fn config_round_trips_through_toml() {
    let c = WorldConfig::default();
    let text = toml::to_string(&c).unwrap();
    let back: WorldConfig = seebelow_sdk::parse_config(&text).unwrap();
    assert_eq!(back, c);
}

#[test]
fn open_mesh_is_rejected_and_closed_mesh_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = WorldConfig::default();
    c.surface.kind = SurfaceKind::Flat;
    c.tumors = vec![TumorConfig {
        shape: TumorShape::Mesh,
        path: box_stl(dir.path(), [0.005, 0.004], [-0.002, 0.006], 1),
        ..TumorConfig::default()
    }];
    let e = try_world(c.clone()).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("tumors[0].path"));
    assert!(e.message.contains("not closed"), "{}", e.message);

    c.tumors[0].path = box_stl(dir.path(), [0.010, 0.008], [-0.002, 0.008], 0);
    let w = try_world(c).unwrap();
    // Exposed surface of the box above the muscle (z ≥ 0 of its frame): the 10 × 8 mm top
    // plus four walls 8 mm high.
    let gt = w.ground_truth().unwrap().unwrap();
    let expect = 0.020 * 0.016 + 2.0 * (0.020 + 0.016) * 0.008;
    assert!(
        (area(&gt) - expect).abs() < 1e-3 * expect,
        "{} vs {expect}",
        area(&gt)
    );
    let base = w.phantom().tumor_base_z(0).unwrap();
    assert!(
        gt.vertices
            .iter()
            .all(|v| v.z >= base - 1e-9 && v.z <= base + 0.008 + 1e-6)
    );
    // The flat top is rigid under 4 + 7 mm of tissue: 5 N within 10 mm of indentation.
    let d = depth_for_force(&w, 0.5, 0.0, 5.0, 0.03).unwrap();
    assert!(d < 0.010, "{d}");
}

#[test]
fn ply_mesh_loads_like_stl() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tet.ply");
    // A tetrahedron with its base at z = −1 mm and apex 5 mm above the muscle.
    let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n\
        -0.006 -0.005 -0.001\n0.006 -0.005 -0.001\n0.0 0.007 -0.001\n0.0 0.0 0.005\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 2 0 3\n";
    std::fs::write(&path, text).unwrap();
    let c = WorldConfig {
        tumors: vec![TumorConfig {
            shape: TumorShape::Mesh,
            path: path.to_string_lossy().into_owned(),
            ..TumorConfig::default()
        }],
        ..WorldConfig::default()
    };
    let w = try_world(c).unwrap();
    let top = w.phantom().tumor_top(0).unwrap();
    let base = w.phantom().tumor_base_z(0).unwrap();
    assert!((top.z - base - 0.005).abs() < 1e-6);
    let gt = w.ground_truth().unwrap().unwrap();
    assert_eq!(
        gt.triangles.len(),
        3,
        "only the three upper faces are exposed, clipped at the muscle"
    );
}

#[test]
fn hemisphere_ground_truth_is_the_dome() {
    let w = world(WorldConfig::default(), 1);
    let gt = w.ground_truth().unwrap().unwrap();
    let base = w.phantom().tumor_base_z(0).unwrap();
    let top = w.phantom().tumor_top(0).unwrap();
    let centre = Vector3::new(top.x, top.y, base);
    for v in &gt.vertices {
        assert!(((v.na() - centre).norm() - 0.01).abs() < 1e-9);
        assert!(v.z >= base - 1e-12);
    }
    // Curved area 2πr², no closing disk; outward orientation.
    let a = area(&gt);
    let expect = 2.0 * std::f64::consts::PI * 1e-4;
    assert!((a - expect).abs() < 0.01 * expect, "{a} vs {expect}");
    for t in &gt.triangles {
        let [p, q, r] = t.map(|i| gt.vertices[i as usize].na());
        let n = (q - p).cross(&(r - p));
        assert!(n.dot(&((p + q + r) / 3.0 - centre)) > 0.0);
    }
    // Sits where the config says: 4 + 15 mm below the cylinder's apex, at the phantom origin.
    assert!((base - (0.0 - 0.019)).abs() < 1e-12);
    assert!((top.x - 0.5).abs() < 1e-12 && top.y.abs() < 1e-12);
}

#[test]
fn crescent_is_flat_topped_with_rounded_edges() {
    let mut c = WorldConfig::default();
    c.surface.kind = SurfaceKind::Flat;
    c.tumors = vec![TumorConfig {
        shape: TumorShape::Crescent,
        position: [0.01, -0.02],
        yaw: 0.5,
        ..TumorConfig::default()
    }];
    let w = try_world(c.clone()).unwrap();
    let t = &c.tumors[0];
    let base = w.phantom().tumor_base_z(0).unwrap();
    let gt = w.ground_truth().unwrap().unwrap();
    let (cy, sy) = (t.yaw.cos(), t.yaw.sin());
    let mut flat = 0;
    for v in &gt.vertices {
        // Back to the crescent's own frame.
        let (dx, dy) = (v.x - 0.5 - t.position[0], v.y - t.position[1]);
        let (x, y) = (cy * dx + sy * dy, -sy * dx + cy * dy);
        let h = v.z - base;
        assert!(h >= -1e-12 && h <= t.height + 1e-12);
        let r_out = (x * x + y * y).sqrt();
        let r_cut = ((x - t.cut_offset).powi(2) + y * y).sqrt();
        if h > 1e-9 {
            // Inside the outer disk, outside the cut.
            assert!(
                r_out <= t.radius + 1e-9 && r_cut >= t.cut_radius - 1e-9,
                "({x}, {y})"
            );
        }
        let inner = (t.radius - r_out).min(r_cut - t.cut_radius);
        if inner > t.fillet + 1e-9 {
            assert!((h - t.height).abs() < 1e-12);
            flat += 1;
        }
    }
    assert!(flat > 100);
    // Its flat top (4 + 8 mm of tissue above) is found as tumor.
    let top = w.phantom().tumor_top(0).unwrap();
    let d = depth_for_force(&w, top.x, top.y, 5.0, 0.03).unwrap();
    assert!(d < 0.010, "{d}");
}

#[test]
fn several_tumors_and_a_rotated_phantom() {
    let mut c = WorldConfig::default();
    c.pose.position = [0.45, 0.1, 0.02];
    c.pose.yaw = 0.7;
    c.tumors = vec![
        TumorConfig {
            position: [-0.04, 0.0],
            ..TumorConfig::default()
        },
        TumorConfig {
            shape: TumorShape::Ellipsoid,
            position: [0.04, 0.02],
            yaw: 0.3,
            ..TumorConfig::default()
        },
    ];
    let w = try_world(c).unwrap();
    for i in 0..2 {
        let top = w.phantom().tumor_top(i).unwrap();
        let d = depth_for_force(&w, top.x, top.y, 5.0, 0.03).unwrap();
        assert!(d < 0.010, "tumor {i}: {d}");
    }
    // Midway between them, healthy tissue.
    let a = w.phantom().tumor_top(0).unwrap();
    let b = w.phantom().tumor_top(1).unwrap();
    let m = (a + b) / 2.0;
    assert!(depth_for_force(&w, m.x, m.y, 5.0, 0.03).unwrap() > 0.015);
    // The hemisphere's top, 1 cm above its base, at the rotated position.
    let expect = Vector3::new(0.45 + 0.7f64.cos() * -0.04, 0.1 + 0.7f64.sin() * -0.04, 0.0);
    assert!((a.xy() - expect.xy()).norm() < 1e-12);
    assert!((a.z - w.phantom().tumor_base_z(0).unwrap() - 0.01).abs() < 1e-12);
}
