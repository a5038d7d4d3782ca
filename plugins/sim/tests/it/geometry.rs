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
    // The surface visible from above: the box's 20 × 16 mm top (its walls are seen edge-on).
    let gt = w.ground_truth().unwrap().unwrap();
    let expect = 0.020 * 0.016;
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
    // The three upper faces, clipped at the muscle: a tetrahedron similar to the whole one
    // above it, scaled by 5/6 about the apex.
    let gt = w.ground_truth().unwrap().unwrap();
    let v = [
        Vector3::new(-0.006, -0.005, -0.001),
        Vector3::new(0.006, -0.005, -0.001),
        Vector3::new(0.0, 0.007, -0.001),
        Vector3::new(0.0, 0.0, 0.005),
    ];
    let tri = |a: usize, b: usize| 0.5 * (v[b] - v[a]).cross(&(v[3] - v[a])).norm();
    let expect = (tri(0, 1) + tri(1, 2) + tri(2, 0)) * (5.0f64 / 6.0).powi(2);
    let a = area(&gt);
    // The lattice (0.1 mm) keeps the cells wholly inside the rim: a strip of under a step.
    assert!(a < expect && a > 0.95 * expect, "{a} vs {expect}");
    assert_height_field(&gt);
}

/// A triangle mesh that is one height field: shared vertices, every triangle facing up, every
/// edge in at most two triangles and, when in two, once in each direction.
fn assert_height_field(m: &Mesh) {
    let mut edges = std::collections::HashMap::new();
    for t in &m.triangles {
        let [p, q, r] = t.map(|i| m.vertices[i as usize].na());
        assert!(
            (q - p).cross(&(r - p)).z > 0.0,
            "a face turned down or edge-on"
        );
        for k in 0..3 {
            *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        assert_eq!(n, 1, "edge {a}-{b} used twice the same way");
    }
    let mut seen = std::collections::HashSet::new();
    for v in &m.vertices {
        assert!(
            seen.insert([v.x.to_bits(), v.y.to_bits()]),
            "duplicate vertex: a soup"
        );
    }
}

#[test]
fn a_mesh_tumors_ground_truth_is_what_is_visible_from_above() {
    // An octahedron floating 2 mm above the muscle (half-diagonal 8 mm, half-height 6 mm):
    // its four lower faces lie under the overhang of the upper four.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("oct.ply");
    let (a, c, z): (f64, f64, f64) = (0.008, 0.006, 0.008);
    let vs = [
        [a, 0.0, z],
        [0.0, a, z],
        [-a, 0.0, z],
        [0.0, -a, z],
        [0.0, 0.0, z + c],
        [0.0, 0.0, z - c],
    ];
    let faces = [
        [0, 1, 4],
        [1, 2, 4],
        [2, 3, 4],
        [3, 0, 4],
        [1, 0, 5],
        [2, 1, 5],
        [3, 2, 5],
        [0, 3, 5],
    ];
    let mut text = String::from(
        "ply\nformat ascii 1.0\nelement vertex 6\nproperty double x\nproperty double y\nproperty double z\nelement face 8\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for v in vs {
        text.push_str(&format!("{} {} {}\n", v[0], v[1], v[2]));
    }
    for f in faces {
        text.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    std::fs::write(&path, text).unwrap();
    let c_ = WorldConfig {
        tumors: vec![TumorConfig {
            shape: TumorShape::Mesh,
            path: path.to_string_lossy().into_owned(),
            ..TumorConfig::default()
        }],
        ..WorldConfig::default()
    };
    let w = try_world(c_).unwrap();
    let gt = w.ground_truth().unwrap().unwrap();
    // Four faces of 0.5·a·√(a² + 2c²) each: half the closed mesh's area.
    let upper = 4.0 * 0.5 * a * (a * a + 2.0 * c * c).sqrt();
    let got = area(&gt);
    assert!(
        got < upper && got > 0.97 * upper,
        "{got} vs {upper} (closed: {})",
        2.0 * upper
    );
    assert_height_field(&gt);
    let base = w.phantom().tumor_base_z(0).unwrap();
    // Nothing below the equator is visible.
    assert!(gt.vertices.iter().all(|v| v.z >= base + z - 1e-9));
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
fn crescent_ground_truth_is_its_top_and_its_wall_whatever_the_lattice() {
    // The default crescent (disk r 10 mm minus a disk rc 8 mm 8 mm off, 7 mm high, 2 mm
    // fillet) under a flat skin, symmetric about the base frame's y = 0.
    let mut c = WorldConfig::default();
    c.surface.kind = SurfaceKind::Flat;
    c.tumors = vec![TumorConfig {
        shape: TumorShape::Crescent,
        ..TumorConfig::default()
    }];
    let t = c.tumors[0].clone();
    let w = try_world(c).unwrap();
    let gt = w.ground_truth().unwrap().unwrap();
    let base = w.phantom().tumor_base_z(0).unwrap();
    let (big, small, d) = (t.radius, t.cut_radius, t.cut_offset);
    // Circle–circle geometry, independently of the simulator: the half-angles at each centre
    // subtended by the two intersection points, the lens the cut removes, the outline's length.
    let alpha = ((d * d + big * big - small * small) / (2.0 * d * big)).acos();
    let beta = ((d * d + small * small - big * big) / (2.0 * d * small)).acos();
    let lens = big * big * (alpha - alpha.sin() * alpha.cos())
        + small * small * (beta - beta.sin() * beta.cos());
    let plan_exact = std::f64::consts::PI * big * big - lens;
    let perimeter = big * (std::f64::consts::TAU - 2.0 * alpha) + small * 2.0 * beta;
    let wall_exact = perimeter * (t.height - t.fillet);
    let sdf = |x: f64, y: f64| {
        let (x, y) = (x - 0.5 - t.position[0], y - t.position[1]);
        (big - x.hypot(y)).min((x - d).hypot(y) - small)
    };
    let (mut plan, mut wall, mut upper, mut lower) = (0.0, 0.0, 0.0, 0.0);
    let mut edges = std::collections::HashMap::new();
    for tri in &gt.triangles {
        let [p, q, r] = tri.map(|i| gt.vertices[i as usize].na());
        let n = (q - p).cross(&(r - p));
        let area = 0.5 * n.norm();
        let centre = (p + q + r) / 3.0;
        if n.z.abs() < 1e-9 * n.norm() {
            // A wall face: vertical, on the outline (its chords, within one 0.25 mm lattice
            // cell), facing out of the crescent (the signed distance falls along its normal).
            wall += area;
            let out = n.xy().normalize() * 1e-4;
            let (inner, outer) = (
                sdf(centre.x - out.x, centre.y - out.y),
                sdf(centre.x + out.x, centre.y + out.y),
            );
            assert!(outer < inner, "wall faces in at {centre:?}");
            assert!(
                sdf(centre.x, centre.y).abs() < 2.5e-4,
                "wall off the outline"
            );
            assert!(centre.z > base && centre.z < base + t.height - t.fillet);
        } else {
            assert!(n.z > 0.0, "a top face turned down");
            plan += 0.5 * n.z;
        }
        if centre.y > 0.0 {
            upper += area;
        } else {
            lower += area;
        }
        for k in 0..3 {
            *edges.entry((tri[k], tri[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        assert_eq!(
            n, 1,
            "edge {a}-{b} used twice the same way: inconsistent winding"
        );
    }
    assert!(
        (plan - plan_exact).abs() < 2e-3 * plan_exact,
        "plan {plan} vs {plan_exact}"
    );
    // The outline's polyline cuts the two horn tips' corners inside one lattice cell.
    assert!(
        (wall - wall_exact).abs() < 1.5e-2 * wall_exact,
        "wall {wall} vs {wall_exact}"
    );
    // A lattice that meets the outline differently on either side changes nothing.
    assert!(
        (upper - lower).abs() < 5e-3 * (upper + lower),
        "{upper} vs {lower}"
    );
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
