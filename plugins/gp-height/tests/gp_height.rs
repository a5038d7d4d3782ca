//! `gp-height` through its trait: points on hemisphere caps (on the true surface and 5 mm off
//! it), face orientation and winding, planes, the footprint lattice, degenerate inputs and
//! config errors.

use std::collections::HashMap;

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seebelow_geometry::eval::{EvalParams, evaluate};
use seebelow_geometry::synth::CapScene as Scene;
use seebelow_plugin_gp_height::{GpHeight, GpHeightConfig};
use seebelow_sdk::{
    Context, ErrorKind, GridInfo, Mesh, Plugin, Pose, Reconstructor, Vec3, parse_config,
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

fn plugin(text: &str) -> GpHeight {
    let cfg: GpHeightConfig = parse_config(text).expect("config");
    GpHeight::new(cfg, &Context::new(3, 0)).expect("plugin")
}

fn tri_normal(m: &Mesh, t: &[u32; 3]) -> Vector3<f64> {
    let [a, b, c] = t.map(|i| m.vertices[i as usize].na());
    (b - a).cross(&(c - a)).normalize()
}

/// A square lattice of `n × n` points with spacing `s` on the plane `h = ax + by + c` of the
/// scene's frame.
fn plane_points(scene: &Scene, n: usize, s: f64, (a, b, c): (f64, f64, f64)) -> Vec<Vec3> {
    let mut p = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (i as f64 * s, j as f64 * s);
            p.push(scene.to_base(Vector3::new(x, y, a * x + b * y + c)));
        }
    }
    p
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

        let mut p = plugin("");
        let m = p.reconstruct(&points, &scene.grid()).unwrap();
        // The plan is a disk of radius R·sin(MAX_POLAR) ≈ 9.3 mm: ≈ 545 triangles of the 1 mm
        // lattice when full.
        assert!(m.triangles.len() > 400, "{}", m.triangles.len());
        let e = evaluate(&m, &truth, &params).unwrap();
        eprintln!(
            "true surface: world {:?}\ncentred {:?}\nhyper {:?}",
            e.world,
            e.centred,
            p.last_hyper()
        );
        assert!(e.world.fscore > 0.9, "{:?}", e.world);
        assert!(e.centred.fscore > 0.9, "{:?}", e.centred);
        assert!(e.world.chamfer_m < 1e-3, "{:?}", e.world);

        // Raw tip centres sit 5 mm off the truth and are fitted as given.
        let raw = plugin("").reconstruct(&tips, &scene.grid()).unwrap();
        let e = evaluate(&raw, &truth, &params).unwrap();
        eprintln!("raw: world {:?}\ncentred {:?}", e.world, e.centred);
        assert!(e.world.fscore < 0.1, "{:?}", e.world);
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
    let up = Vector3::z();
    for (name, points) in [
        ("exact", scene.tip_points(400, 0.0, 0.0, 11)),
        ("noisy", scene.tip_points(400, 0.0, NOISE, 12)),
    ] {
        let m = plugin("").reconstruct(&points, &grid).unwrap();
        assert!(m.triangles.len() > 300, "{name}: {}", m.triangles.len());
        let (inverted, bad) = inverted_and_bad_edges(&m, &up);
        assert_eq!(inverted, 0, "{name}: inverted faces");
        assert_eq!(bad, 0, "{name}: edges with inconsistent winding");
    }
}

#[test]
fn a_tilted_plane_is_reproduced_and_faces_outward() {
    let scene = tilted();
    let (a, b, c) = (0.2, -0.1, 0.004);
    let points = plane_points(&scene, 12, 0.002, (a, b, c));
    let m = plugin("").reconstruct(&points, &scene.grid()).unwrap();
    assert!(!m.triangles.is_empty());
    let mut worst: f64 = 0.0;
    for v in &m.vertices {
        let l = scene.rot.inverse_transform_vector(&(v.na() - scene.centre));
        worst = worst.max((l.z - (a * l.x + b * l.y + c)).abs());
    }
    eprintln!("plane: worst height error {worst}");
    assert!(worst < 0.1e-3, "{worst}");
    let plane_n = scene.rot * Vector3::new(-a, -b, 1.0).normalize();
    for t in &m.triangles {
        assert!(tri_normal(&m, t).dot(&plane_n) > 0.999);
    }
}

#[test]
fn the_lattice_covers_the_footprint_only() {
    let scene = upright();
    let points = scene.tip_points(200, OFFSET, NOISE, 8);
    let fr = 0.002;
    let s = 0.0005;
    let m = plugin(&format!(
        "footprint_radius_m = {fr}\nlattice_spacing_m = {s}\n"
    ))
    .reconstruct(&points, &scene.grid())
    .unwrap();
    let grid = scene.grid();
    let to_plane = |p: &Vec3| {
        let l = grid
            .frame
            .orientation
            .na()
            .inverse_transform_vector(&(p.na() - grid.frame.position.na()));
        (l.x, l.y)
    };
    let pts: Vec<(f64, f64)> = points.iter().map(to_plane).collect();
    for v in &m.vertices {
        let (x, y) = to_plane(v);
        // On the lattice: multiples of the spacing in the plane frame.
        assert!(
            ((x / s) - (x / s).round()).abs() < 1e-6 && ((y / s) - (y / s).round()).abs() < 1e-6
        );
        let d = pts
            .iter()
            .map(|(px, py)| ((px - x).powi(2) + (py - y).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(d <= fr + 1e-12, "{d}");
    }
    // The points' plan is a disk of radius (R + OFFSET)·sin(MAX_POLAR) ≈ 14 mm; the lattice
    // lies within it (convex hull) plus the footprint radius, and fills most of it.
    let rim = (R + OFFSET) * MAX_POLAR.sin() + fr;
    let max_nodes = std::f64::consts::PI * (rim + s).powi(2) / (s * s);
    assert!(
        (m.vertices.len() as f64) < max_nodes,
        "{} vs {max_nodes}",
        m.vertices.len()
    );
    assert!((m.vertices.len() as f64) > 0.8 * std::f64::consts::PI * (rim - fr).powi(2) / (s * s));
}

#[test]
fn fixed_hyper_parameters_are_used_as_given() {
    let scene = upright();
    let mut p = plugin("fit_hyper = false\nlength_scale_m = 0.007\nnoise_var = 0.01\n");
    p.reconstruct(&scene.tip_points(50, OFFSET, NOISE, 1), &scene.grid())
        .unwrap();
    let h = p.last_hyper().unwrap();
    assert_eq!(
        (h.length_scale, h.noise_var, h.signal_var),
        (0.007, 0.01, 1.0)
    );
    let mut p = plugin("");
    p.reconstruct(&scene.tip_points(50, OFFSET, NOISE, 1), &scene.grid())
        .unwrap();
    let h = p.last_hyper().unwrap();
    assert!(h.length_scale >= 0.001 && h.length_scale <= 0.05);
}

#[test]
fn noisy_heights_are_smoothed_below_the_noise() {
    let scene = upright();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let noise = Normal::new(0.0, 0.0005).unwrap();
    let points: Vec<Vec3> = plane_points(&scene, 15, 0.0015, (0.0, 0.0, 0.0))
        .into_iter()
        .map(|p| Vec3::new(p.x, p.y, p.z + noise.sample(&mut rng)))
        .collect();
    let mut p = plugin("");
    let m = p.reconstruct(&points, &scene.grid()).unwrap();
    let rms = (m
        .vertices
        .iter()
        .map(|v| (v.z - scene.centre.z).powi(2))
        .sum::<f64>()
        / m.vertices.len() as f64)
        .sqrt();
    eprintln!("noisy plane: surface rms {rms}, hyper {:?}", p.last_hyper());
    // 225 samples of 0.5 mm noise: a flat fit is off by about 0.5/√225 = 0.03 mm.
    assert!(rms < 0.1e-3, "{rms}");
}

#[test]
fn degenerate_inputs_give_vertex_only_meshes_and_bad_ones_errors() {
    let scene = upright();
    let grid = scene.grid();
    let mut p = plugin("");
    assert!(p.reconstruct(&[], &grid).unwrap().is_empty());
    let two = [Vec3::new(0.5, 0.0, 0.01), Vec3::new(0.501, 0.0, 0.01)];
    let m = p.reconstruct(&two, &grid).unwrap();
    assert!(m.triangles.is_empty());
    // The points as given.
    assert_eq!(m.vertices, two);
    assert!(p.last_hyper().is_none());
    let line: Vec<Vec3> = (0..10)
        .map(|i| Vec3::new(0.5 + i as f64 * 0.001, 0.0, 0.0))
        .collect();
    let m = p.reconstruct(&line, &grid).unwrap();
    assert!(m.triangles.is_empty() && m.vertices.len() == 10);

    let mut pts = scene.tip_points(10, OFFSET, NOISE, 3);
    pts[7].z = f64::INFINITY;
    let err = p.reconstruct(&pts, &grid).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Input);
    assert!(err.message.contains("point 7"), "{}", err.message);

    let far = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(10.0, 0.0, 0.0),
        Vec3::new(0.0, 10.0, 0.0),
    ];
    let err = p.reconstruct(&far, &grid).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Input);
    assert!(err.message.contains("max_nodes"), "{}", err.message);
}

#[test]
fn config_defaults_round_trip_and_bad_keys_are_named() {
    let text = seebelow_sdk::toml::to_string(&GpHeightConfig::default()).unwrap();
    let back: GpHeightConfig = parse_config(&text).unwrap();
    assert_eq!(back, GpHeightConfig::default());
    assert!(text.contains("kernel = \"matern52\""), "{text}");
    let err = parse_config::<GpHeightConfig>("bogus = 1\n").unwrap_err();
    assert_eq!(err.key.as_deref(), Some("bogus"));
    for (text, key) in [
        ("lattice_spacing_m = 0.0\n", "lattice_spacing_m"),
        ("footprint_radius_m = -1.0\n", "footprint_radius_m"),
        ("max_points = 2\n", "max_points"),
        ("length_scale_m = nan\n", "length_scale_m"),
        ("restarts = 0\n", "restarts"),
        (
            "length_scale_bounds_m = [0.01, 0.001]\n",
            "length_scale_bounds_m",
        ),
    ] {
        let cfg: GpHeightConfig = parse_config(text).unwrap();
        let err = GpHeight::new(cfg, &Context::new(0, 0)).unwrap_err();
        assert_eq!(err.kind, ErrorKind::Config);
        assert_eq!(err.key.as_deref(), Some(key), "{text}");
    }
    // The removed tip-offset keys are unknown now.
    for (text, key) in [
        ("offset_correction_m = 0.005\n", "offset_correction_m"),
        ("offset_direction = \"grid_normal\"\n", "offset_direction"),
    ] {
        let err = parse_config::<GpHeightConfig>(text).unwrap_err();
        assert_eq!(err.key.as_deref(), Some(key), "{text}");
    }
}

#[test]
fn gp_height_passes_the_reconstructor_conformance_kit() {
    let mesh =
        seebelow_sdk::testing::check_reconstructor::<GpHeight>(&GpHeightConfig::default(), 3);
    // The dome's apex (4 mm above the grid plane) is reconstructed, not flattened away.
    let top = mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(top > 0.002, "highest vertex {top} m");
}
