//! `surface-2.5d` through its trait: points on hemisphere caps (on the true surface and 5 mm
//! off it), face orientation and winding, planes, tilted grid frames, degenerate inputs and
//! config errors.

use std::collections::HashMap;

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seebelow_geometry::eval::{EvalParams, evaluate};
use seebelow_geometry::synth::CapScene as Scene;
use seebelow_plugin_reconstruct_surface::{Surface25d, Surface25dConfig};
use seebelow_sdk::{
    Context, ErrorKind, GridInfo, Mesh, Plugin, Pose, Quat, Reconstructor, Vec3, parse_config,
};

const R: f64 = 0.01;
const OFFSET: f64 = 0.005;
const NOISE: f64 = 0.0002; // m, isotropic tip-position noise
const MAX_POLAR: f64 = 1.2; // rad, ≈ 69°: the slope the palpation still reaches

fn upright() -> Scene {
    Scene::upright(Vector3::new(0.5, 0.02, -0.015), R, MAX_POLAR)
}

fn tilted() -> Scene {
    Scene {
        centre: Vector3::new(0.45, -0.03, 0.01),
        rot: UnitQuaternion::from_euler_angles(0.35, -0.2, 0.8),
        radius: R,
        max_polar: MAX_POLAR,
    }
}

fn plugin(text: &str) -> Surface25d {
    let cfg: Surface25dConfig = parse_config(text).expect("config");
    Surface25d::new(cfg, &Context::new(3, 0)).expect("plugin")
}

fn tri_normal(m: &Mesh, t: &[u32; 3]) -> Vector3<f64> {
    let [a, b, c] = t.map(|i| m.vertices[i as usize].na());
    (b - a).cross(&(c - a)).normalize()
}

/// `points` moved radially towards the scene's sphere centre by `d` (m).
fn moved_inward(scene: &Scene, points: &[Vec3], d: f64) -> Vec<Vec3> {
    points
        .iter()
        .map(|p| {
            let r = p.na() - scene.centre;
            Vec3::from(scene.centre + r * (1.0 - d / r.norm()))
        })
        .collect()
}

#[test]
fn points_on_the_true_surface_score_above_point_nine() {
    for scene in [upright(), tilted()] {
        // Tip centres 5 mm out, moved back inward along their radial direction by the known
        // offset: samples of the true 10 mm sphere (plus the tip noise).
        let tips = scene.tip_points(400, OFFSET, NOISE, 5);
        let points = moved_inward(&scene, &tips, OFFSET);
        for p in &points {
            let r = (p.na() - scene.centre).norm();
            assert!((r - R).abs() < 5.0 * NOISE, "{r}");
        }
        let truth = scene.cap();
        let params = EvalParams::default();

        let m = plugin("").reconstruct(&points, &scene.grid()).unwrap();
        assert!(m.triangles.len() > 500, "{}", m.triangles.len());
        // The mesh is made of the given points: no vertex is moved off the sphere.
        assert!(m.vertices.iter().all(|v| points.contains(v)));
        let e = evaluate(&m, &truth, &params).unwrap();
        eprintln!("true surface: world {:?}\ncentred {:?}", e.world, e.centred);
        assert!(e.world.fscore > 0.9, "{:?}", e.world);
        assert!(e.centred.fscore > 0.9, "{:?}", e.centred);
        assert!(e.world.chamfer_m < 1e-3, "{:?}", e.world);

        // Raw tip centres sit 5 mm off the truth and are meshed as given: nothing is within
        // 3 mm in the world frame.
        let raw = plugin("").reconstruct(&tips, &scene.grid()).unwrap();
        let e = evaluate(&raw, &truth, &params).unwrap();
        eprintln!("raw: world {:?}\ncentred {:?}", e.world, e.centred);
        assert!(e.world.fscore < 0.1, "{:?}", e.world);
        assert!(e.world.chamfer_m > 4e-3, "{:?}", e.world);
    }
}

/// Faces whose normal does not point along `up` (inverted), and directed edges used by more
/// than one face or undirected edges used by more than two (inconsistent winding).
fn inverted_and_bad_edges(m: &Mesh, up: &Vector3<f64>) -> (usize, usize) {
    let inverted = m
        .triangles
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(|i| m.vertices[i as usize].na());
            (b - a).cross(&(c - a)).dot(up) <= 0.0
        })
        .count();
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    let mut undirected: HashMap<(u32, u32), usize> = HashMap::new();
    for t in &m.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *directed.entry((a, b)).or_default() += 1;
            *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let bad = directed.values().filter(|&&n| n > 1).count()
        + undirected.values().filter(|&&n| n > 2).count();
    (inverted, bad)
}

#[test]
fn a_hemisphere_cap_has_no_inverted_faces_and_a_consistent_winding() {
    // A 10 mm hemisphere centred on the grid plane z = 0 (frame at the origin, normal +z).
    let grid = GridInfo {
        nu: 20,
        nv: 20,
        dx: 0.001,
        dy: 0.001,
        frame: Pose::default(),
    };
    let scene = Scene::upright(Vector3::zeros(), R, std::f64::consts::FRAC_PI_2);
    let random = scene.tip_points(400, 0.0, 0.0, 11);
    let noisy = scene.tip_points(400, 0.0, NOISE, 12);
    // A 1 mm lattice over the plane, lifted onto the sphere.
    let mut lattice = Vec::new();
    for j in -10..=10 {
        for i in -10..=10 {
            let (x, y) = (i as f64 * 0.001, j as f64 * 0.001);
            let s = R * R - x * x - y * y;
            if s >= 0.0 {
                lattice.push(Vec3::new(x, y, s.sqrt()));
            }
        }
    }
    let up = Vector3::z();
    for (name, points) in [
        ("random", &random),
        ("noisy", &noisy),
        ("lattice", &lattice),
    ] {
        let m = plugin("").reconstruct(points, &grid).unwrap();
        assert!(m.triangles.len() > 300, "{name}: {}", m.triangles.len());
        let (inverted, bad) = inverted_and_bad_edges(&m, &up);
        assert_eq!(inverted, 0, "{name}: inverted faces");
        assert_eq!(bad, 0, "{name}: edges with inconsistent winding");
    }
}

#[test]
fn triangles_face_out_of_the_grid_plane_and_respect_the_edge_limit() {
    let scene = tilted();
    let points = scene.tip_points(300, OFFSET, NOISE, 9);
    let m = plugin("max_edge_length_m = 0.006\n")
        .reconstruct(&points, &scene.grid())
        .unwrap();
    let n = scene.rot * Vector3::z();
    for t in &m.triangles {
        assert!(tri_normal(&m, t).dot(&n) > 85f64.to_radians().cos() - 1e-12);
        for k in 0..3 {
            let e = m.vertices[t[k] as usize].na() - m.vertices[t[(k + 1) % 3] as usize].na();
            assert!(e.norm() <= 0.006);
        }
    }
    // Every vertex is an input point and every vertex is used.
    let mut used = vec![false; m.vertices.len()];
    for t in &m.triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    assert!(used.iter().all(|&u| u));
    assert!(m.vertices.iter().all(|v| points.contains(v)));
}

/// A square lattice of `n × n` points with spacing `s` at height `h` in the scene's frame.
fn plane_points(scene: &Scene, n: usize, s: f64, h: f64) -> Vec<Vec3> {
    let mut p = Vec::new();
    for j in 0..n {
        for i in 0..n {
            p.push(scene.to_base(Vector3::new(i as f64 * s, j as f64 * s, h)));
        }
    }
    p
}

#[test]
fn a_plane_is_meshed_where_its_points_are() {
    let scene = tilted();
    let points = plane_points(&scene, 12, 0.002, 0.004);
    let m = plugin("").reconstruct(&points, &scene.grid()).unwrap();
    // 11 × 11 squares, two triangles each.
    assert_eq!(m.triangles.len(), 242);
    for v in &m.vertices {
        let local = scene.rot.inverse_transform_vector(&(v.na() - scene.centre));
        assert!((local.z - 0.004).abs() < 1e-12, "{}", local.z);
    }
}

#[test]
fn clusters_farther_apart_than_the_edge_limit_are_not_bridged() {
    let scene = upright();
    let mut points = plane_points(&scene, 5, 0.002, 0.0);
    let far: Vec<Vec3> = plane_points(&scene, 5, 0.002, 0.0)
        .into_iter()
        .map(|p| Vec3::new(p.x + 0.03, p.y, p.z))
        .collect();
    points.extend(far);
    let m = plugin("").reconstruct(&points, &scene.grid()).unwrap();
    assert_eq!(m.triangles.len(), 2 * 32);
    for t in &m.triangles {
        let xs = t.map(|i| m.vertices[i as usize].x);
        let left = xs.iter().filter(|&&x| x < scene.centre.x + 0.015).count();
        assert!(left == 0 || left == 3);
    }
}

#[test]
fn smoothing_reduces_height_noise_on_a_plane() {
    let scene = upright();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let noise = Normal::new(0.0, 0.0005).unwrap();
    let points: Vec<Vec3> = plane_points(&scene, 20, 0.001, 0.0)
        .into_iter()
        .map(|p| Vec3::new(p.x, p.y, p.z + noise.sample(&mut rng)))
        .collect();
    let rms = |m: &Mesh| {
        (m.vertices
            .iter()
            .map(|v| (v.z - scene.centre.z).powi(2))
            .sum::<f64>()
            / m.vertices.len() as f64)
            .sqrt()
    };
    let raw = plugin("").reconstruct(&points, &scene.grid()).unwrap();
    let smooth = plugin("smoothing_iterations = 10\n")
        .reconstruct(&points, &scene.grid())
        .unwrap();
    assert_eq!(raw.triangles, smooth.triangles);
    assert!(
        rms(&smooth) < 0.6 * rms(&raw),
        "{} vs {}",
        rms(&smooth),
        rms(&raw)
    );
}

#[test]
fn degenerate_inputs_give_vertex_only_meshes() {
    let scene = upright();
    let grid = scene.grid();
    let mut p = plugin("");
    let empty = p.reconstruct(&[], &grid).unwrap();
    assert!(empty.is_empty());
    let two = [Vec3::new(0.5, 0.0, 0.01), Vec3::new(0.501, 0.0, 0.01)];
    let m = p.reconstruct(&two, &grid).unwrap();
    assert!(m.triangles.is_empty());
    // The points as given.
    assert_eq!(m.vertices, two);
    let line: Vec<Vec3> = (0..10)
        .map(|i| Vec3::new(0.5 + i as f64 * 0.001, 0.0, 0.0))
        .collect();
    let m = p.reconstruct(&line, &grid).unwrap();
    assert!(m.triangles.is_empty() && m.vertices.len() == 10);
    // Three points farther apart than the edge limit.
    let sparse = [
        Vec3::new(0.5, 0.0, 0.0),
        Vec3::new(0.52, 0.0, 0.0),
        Vec3::new(0.5, 0.02, 0.0),
    ];
    let m = p.reconstruct(&sparse, &grid).unwrap();
    assert!(m.triangles.is_empty() && m.vertices.len() == 3);
}

#[test]
fn non_finite_points_and_frames_are_input_errors() {
    let scene = upright();
    let mut p = plugin("");
    let mut pts = plane_points(&scene, 3, 0.002, 0.0);
    pts[4].y = f64::NAN;
    let err = p.reconstruct(&pts, &scene.grid()).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Input);
    assert!(err.message.contains("point 4"), "{}", err.message);
    let mut grid = scene.grid();
    grid.frame.orientation = Quat {
        w: 0.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    let err = p
        .reconstruct(&plane_points(&scene, 3, 0.002, 0.0), &grid)
        .unwrap_err();
    assert_eq!(err.kind, ErrorKind::Input);
}

#[test]
fn config_defaults_round_trip_and_bad_keys_are_named() {
    let text = seebelow_sdk::toml::to_string(&Surface25dConfig::default()).unwrap();
    let back: Surface25dConfig = parse_config(&text).unwrap();
    assert_eq!(back, Surface25dConfig::default());
    let err = parse_config::<Surface25dConfig>("bogus = 1\n").unwrap_err();
    assert_eq!(err.key.as_deref(), Some("bogus"));
    for (text, key) in [
        ("max_edge_length_m = 0.0\n", "max_edge_length_m"),
        ("max_tilt_rad = 2.0\n", "max_tilt_rad"),
        ("taubin_lambda = 1.5\n", "taubin_lambda"),
        ("taubin_mu = -0.4\n", "taubin_mu"),
    ] {
        let cfg: Surface25dConfig = parse_config(text).unwrap();
        let err = Surface25d::new(cfg, &Context::new(0, 0)).unwrap_err();
        assert_eq!(err.kind, ErrorKind::Config);
        assert_eq!(err.key.as_deref(), Some(key), "{text}");
    }
    // The removed tip-offset keys are unknown now.
    for (text, key) in [
        ("offset_correction_m = 0.005\n", "offset_correction_m"),
        ("offset_direction = \"grid_normal\"\n", "offset_direction"),
    ] {
        let err = parse_config::<Surface25dConfig>(text).unwrap_err();
        assert_eq!(err.key.as_deref(), Some(key), "{text}");
    }
}

#[test]
fn surface_passes_the_reconstructor_conformance_kit() {
    let mesh =
        seebelow_sdk::testing::check_reconstructor::<Surface25d>(&Surface25dConfig::default(), 3);
    // The dome's apex (4 mm above the grid plane) is reconstructed, not flattened away.
    let top = mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(top > 0.002, "highest vertex {top} m");
}
