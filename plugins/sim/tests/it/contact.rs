//! The contact model against the configured geometry.

use crate::common;

use common::*;
use nalgebra::Vector3;
use seebelow_plugin_sim::WorldConfig;
use seebelow_plugin_sim::config::SurfaceKind;

fn flat() -> WorldConfig {
    let mut c = WorldConfig::default();
    c.surface.kind = SurfaceKind::Flat;
    c
}

#[test]
fn no_force_out_of_contact() {
    for cfg in [WorldConfig::default(), flat()] {
        let w = world(cfg, 1);
        let a = w.phantom().tip_radius();
        for (x, y) in [(0.5, 0.0), (0.45, 0.02), (0.55, -0.05), (0.52, 0.004)] {
            let (s, _) = w.phantom().surface_at(x, y).unwrap();
            // 0.1 mm clear of the surface, and far above.
            for gap in [1e-4, 0.01, 0.2] {
                let c = w.phantom().contact(
                    &Vector3::new(x, y, s.z + a + gap),
                    &Vector3::new(0.0, 0.0, -0.1),
                    0.0,
                );
                assert_eq!(c.force, Vector3::zeros(), "{x} {y} {gap}");
            }
        }
        // Outside the footprint (0.2 × 0.15 m around (0.5, 0)) nothing resists.
        let c = w
            .phantom()
            .contact(&Vector3::new(0.65, 0.0, -0.01), &Vector3::zeros(), 0.0);
        assert_eq!(c.force, Vector3::zeros());
    }
}

#[test]
fn force_rises_monotonically_with_indentation() {
    let w = world(WorldConfig::default(), 1);
    let a = w.phantom().tip_radius();
    for (x, y) in [(0.5, 0.0), (0.506, 0.0), (0.55, 0.03), (0.5, 0.0105)] {
        let (s, _) = w.phantom().surface_at(x, y).unwrap();
        let mut prev = 0.0;
        for i in 1..=250 {
            let d = i as f64 * 1e-4;
            let f = fz_at(&w, Vector3::new(x, y, s.z + a - d));
            assert!(
                f > prev,
                "not increasing at ({x}, {y}), depth {d}: {f} after {prev}"
            );
            prev = f;
        }
    }
}

#[test]
fn tumor_apex_reaches_5n_within_10mm_but_healthy_tissue_needs_well_over_12mm() {
    for cfg in [WorldConfig::default(), flat()] {
        let w = world(cfg, 1);
        let apex = w.phantom().tumor_top(0).unwrap();
        let d_tumor = depth_for_force(&w, apex.x, apex.y, 5.0, 0.03).unwrap();
        assert!(d_tumor < 0.010, "over the apex 5 N needs {d_tumor} m");
        // 40 mm from the tumor's centre in several directions: healthy tissue.
        for (dx, dy) in [(0.04, 0.0), (-0.04, 0.0), (0.0, 0.04), (0.03, -0.03)] {
            let d = depth_for_force(&w, apex.x + dx, apex.y + dy, 5.0, 0.03).unwrap();
            assert!(d > 0.015, "healthy tissue reaches 5 N at {d} m");
        }
    }
}

#[test]
fn tip_to_tumor_offset_at_5n_is_tip_radius_plus_residual_tissue() {
    let w = world(flat(), 1);
    let p = w.phantom();
    let apex = p.tumor_top(0).unwrap();
    let d = depth_for_force(&w, apex.x, apex.y, 5.0, 0.03).unwrap();
    let tip_z = p.surface_at(apex.x, apex.y).unwrap().0.z + p.tip_radius() - d;
    let offset = tip_z - apex.z;
    // The tip stays out of the tumor, with some tissue left between: at least the radius,
    // at most the radius plus the uncompressed cover (4 mm skin + 5 mm fat).
    assert!(offset > p.tip_radius() + 0.5e-3, "offset {offset}");
    assert!(offset < p.tip_radius() + 0.009, "offset {offset}");
    println!(
        "tip-to-tumor offset at 5 N over the apex: {:.2} mm (indentation {:.2} mm)",
        offset * 1e3,
        d * 1e3
    );
}

#[test]
fn force_is_continuous_in_position() {
    let w = world(WorldConfig::default(), 1);
    let apex = w.phantom().tumor_top(0).unwrap();
    let z = apex.z + 0.004;
    // Sweep across the tumor and its edge at a fixed height, at two step sizes.
    let sweep = |step: f64| {
        let n = (0.05 / step) as usize;
        let mut max_jump: f64 = 0.0;
        let mut prev: Option<Vector3<f64>> = None;
        for i in 0..=n {
            let x = apex.x - 0.025 + i as f64 * step;
            let f = w
                .phantom()
                .contact(&Vector3::new(x, apex.y + 0.002, z), &Vector3::zeros(), 0.0)
                .force;
            if let Some(p) = prev {
                max_jump = max_jump.max((f - p).norm());
            }
            prev = Some(f);
        }
        max_jump
    };
    let j1 = sweep(1e-4);
    let j2 = sweep(5e-5);
    // Steep, not discontinuous: across the rim the tip meets the rigid wall under 4 mm of
    // tissue (the rigid surface rounded by 1.5 mm), ≈ 0.65 N per 0.1 mm.
    assert!(j1 < 1.0, "force jumps by {j1} N over 0.1 mm");
    // No discontinuity: halving the step roughly halves the largest change.
    assert!(j2 < 0.7 * j1, "jump {j2} N at 0.05 mm vs {j1} N at 0.1 mm");
}

#[test]
fn lateral_force_points_down_the_tumor_slope() {
    let w = world(flat(), 1);
    let apex = w.phantom().tumor_top(0).unwrap();
    for (dx, dy) in [(0.005, 0.0), (-0.005, 0.0), (0.0, 0.006), (-0.004, -0.004)] {
        let (x, y) = (apex.x + dx, apex.y + dy);
        let d = depth_for_force(&w, x, y, 5.0, 0.03).unwrap();
        let z = w.phantom().surface_at(x, y).unwrap().0.z + w.phantom().tip_radius() - d;
        let f = w
            .phantom()
            .contact(&Vector3::new(x, y, z), &Vector3::zeros(), 0.0)
            .force;
        let outward = Vector3::new(dx, dy, 0.0).normalize();
        let lateral = Vector3::new(f.x, f.y, 0.0);
        assert!(lateral.dot(&outward) > 0.3 * f.z, "({dx}, {dy}): {f:?}");
        // Nearly all of it radial (no spurious sideways push).
        assert!(
            (lateral - outward * lateral.dot(&outward)).norm() < 0.05 * lateral.norm(),
            "{f:?}"
        );
        // Bounded by the hemisphere's steepest local slope there (plus the smoothing's margin).
        let rho = (dx * dx + dy * dy).sqrt();
        let slope = rho / (0.01f64.powi(2) - rho * rho).sqrt();
        assert!(lateral.norm() < 1.5 * slope * f.z, "{f:?} slope {slope}");
    }
}

#[test]
fn lateral_force_points_down_a_curved_skin() {
    // Cylinder (axis along x, apex on y = 0): at y > 0 the skin slopes down toward +y.
    let w = world(WorldConfig::default(), 1);
    for y in [0.03, -0.05] {
        let x = 0.45;
        let (s, n) = w.phantom().surface_at(x, y).unwrap();
        let z = s.z + w.phantom().tip_radius() - 0.01;
        let f = w
            .phantom()
            .contact(&Vector3::new(x, y, z), &Vector3::zeros(), 0.0)
            .force;
        assert!(f.y * y > 0.0, "{f:?} at y = {y}");
        // Along the skin normal.
        assert!((f.normalize() - n).norm() < 1e-9, "{f:?} vs {n:?}");
    }
}

#[test]
fn viscous_damping_resists_motion_into_tissue() {
    let w = world(flat(), 1);
    let p = Vector3::new(0.45, 0.0, w.phantom().tip_radius() - 0.01);
    let still = w.phantom().contact(&p, &Vector3::zeros(), 0.0).force.z;
    let pressing = w
        .phantom()
        .contact(&p, &Vector3::new(0.0, 0.0, -0.02), 0.0)
        .force
        .z;
    let leaving = w
        .phantom()
        .contact(&p, &Vector3::new(0.0, 0.0, 0.02), 0.0)
        .force
        .z;
    let b = w.config().tissue.damping;
    assert!((pressing - still - b * 0.02).abs() < 1e-9);
    assert!((still - leaving - b * 0.02).abs() < 1e-9);
}
