//! The `surface-grid` plugin through its SDK traits: config parsing, a synthetic scan, errors.

use seebelow_geometry::synth::{DepthCamera, NoiseModel, ScanParams, Surface, scan};
use seebelow_plugin_surface_grid::{SurfaceGrid, SurfaceGridConfig};
use seebelow_sdk::{Context, ErrorKind, Plugin, Registration, Vec3, parse_config};

fn cylinder_scan() -> Vec<Vec3> {
    scan(
        &Surface::Cylinder {
            top: 0.02,
            radius: 0.15,
        },
        &ScanParams {
            camera: DepthCamera::d415(0.5),
            noise: Some(NoiseModel::d415()),
            crop: (0.05, 0.05),
            seed: 11,
        },
    )
}

fn plugin(text: &str) -> SurfaceGrid {
    let cfg: SurfaceGridConfig = parse_config(text).expect("config");
    SurfaceGrid::new(cfg, &Context::new(1, 0)).expect("plugin")
}

#[test]
fn default_config_round_trips_through_toml() {
    let text = seebelow_sdk::toml::to_string(&SurfaceGridConfig::default()).expect("serialize");
    let back: SurfaceGridConfig = parse_config(&text).expect("parse");
    assert_eq!(back, SurfaceGridConfig::default());
    assert!(text.contains("half_extents"), "{text}");
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let err = parse_config::<SurfaceGridConfig>("dx = 0.002\nbogus = 1\n").unwrap_err();
    assert_eq!(err.kind, ErrorKind::Config);
    assert_eq!(err.key.as_deref(), Some("bogus"));
    let err = parse_config::<SurfaceGridConfig>("[roi]\nradius = 1\n").unwrap_err();
    assert_eq!(err.key.as_deref(), Some("roi.radius"));
}

#[test]
fn registers_a_noisy_cylinder_scan() {
    let mut p = plugin("dx = 0.003\ndy = 0.003\n[roi]\ncenter = [0.0, 0.0, 0.02]\n");
    let r = p.register(&cylinder_scan()).expect("registration");
    let g = &r.grid;
    assert_eq!(g.info.dx, 0.003);
    assert_eq!(g.cells.len(), g.info.len());
    assert!(!r.surface_mesh.triangles.is_empty() && !r.roi_mesh.triangles.is_empty());
    assert!(r.roi_mesh.triangles.len() < r.surface_mesh.triangles.len());
    let (top, radius) = (0.02, 0.15);
    let mut n = 0;
    for (i, c) in g.cells.iter().enumerate() {
        assert_eq!(g.info.index(c.u, c.v), Some(i as u32));
        if c.valid == 0 {
            continue;
        }
        n += 1;
        // On the cylinder to well under a millimetre, normal radial to within a few degrees.
        let axis_to_p = seebelow_sdk::Vec3::new(c.point.x, 0.0, c.point.z - (top - radius));
        assert!(
            (axis_to_p.norm() - radius).abs() < 1e-3,
            "cell {i} off the surface"
        );
        let radial = axis_to_p.na() / axis_to_p.norm();
        let angle = c
            .normal
            .na()
            .dot(&radial)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(angle < 8.0, "cell {i}: normal off by {angle} deg");
        assert!((c.normal.norm() - 1.0).abs() < 1e-9);
    }
    assert!(n > 300, "{n} valid cells");
}

#[test]
fn roi_given_by_corners_works() {
    let mut corners = String::from("[roi]\ncorners = [");
    for i in 0..8 {
        let x = if i & 1 != 0 { 0.02 } else { -0.02 };
        let y = if i & 2 != 0 { 0.025 } else { -0.025 };
        let z = if i & 4 != 0 { 0.1 } else { -0.1 };
        corners.push_str(&format!("[{x}, {y}, {z}],"));
    }
    corners.push_str("]\n");
    let mut p = plugin(&corners);
    let r = p.register(&cylinder_scan()).expect("registration");
    for v in &r.roi_mesh.vertices {
        assert!(v.x.abs() <= 0.02 + 1e-12 && v.y.abs() <= 0.025 + 1e-12);
    }
}

#[test]
fn bad_config_is_a_config_error_naming_the_key() {
    for (text, key) in [
        ("dx = 0.0\n", "dx"),
        ("normal_k = 1\n", "normal_k"),
        (
            "[roi]\nhalf_extents = [0.03, -0.01, 0.1]\n",
            "roi.half_extents",
        ),
        ("[roi]\ncorners = [[0.0, 0.0, 0.0]]\n", "roi.corners"),
    ] {
        let cfg: SurfaceGridConfig = parse_config(text).expect("parses");
        let err = SurfaceGrid::new(cfg, &Context::new(1, 0)).unwrap_err();
        assert_eq!(err.kind, ErrorKind::Config, "{text}: {err:?}");
        assert_eq!(err.key.as_deref(), Some(key), "{text}: {err:?}");
    }
}

#[test]
fn bad_clouds_are_input_errors() {
    let mut p = plugin("");
    let err = p.register(&[]).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Input);
    assert!(err.message.contains("empty"), "{}", err.message);

    let mut cloud = cylinder_scan();
    cloud[5].y = f64::NAN;
    let err = p.register(&cloud).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Input);
    assert!(err.message.contains("non-finite"), "{}", err.message);

    let far: Vec<Vec3> = cylinder_scan()
        .into_iter()
        .map(|q| Vec3::new(q.x + 1.0, q.y, q.z))
        .collect();
    // A scan that misses the ROI box: the box is what the user wrote, so the error is the
    // config's, on `roi` (the runtime locates it at the file and line of `registration.roi`).
    let err = p.register(&far).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Config);
    assert_eq!(err.key.as_deref(), Some("roi"));
    assert!(
        err.message.contains("region of interest") && err.message.contains("scanned surface"),
        "{}",
        err.message
    );
}

#[test]
fn grid_spacing_larger_than_the_roi_is_named() {
    let mut p = plugin("dx = 0.08\n");
    let err = p.register(&cylinder_scan()).unwrap_err();
    assert_eq!(err.kind, ErrorKind::Config);
    assert_eq!(err.key.as_deref(), Some("dx"));
    assert!(err.message.contains("larger than"), "{}", err.message);
}
