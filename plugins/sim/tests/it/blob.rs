//! The `blob` tumor shape: its rigid top and its ground-truth mesh against the analytic
//! outline `r(θ) = r₀(1 + Σ aₖ cos(kθ + φₖ))` and dome `h = H √(1 − (ρ/r(θ))²)`.

use crate::common;

use common::*;
use nalgebra::Vector3;
use seebelow_plugin_sim::config::{SurfaceKind, TumorConfig, TumorShape};
use seebelow_plugin_sim::{SimWorld, WorldConfig};
use seebelow_sdk::{Context, Plugin, World};

const R0: f64 = 0.008;
const H: f64 = 0.007;
const A: [f64; 3] = [0.2, 0.1, 0.08];
const PHI: [f64; 3] = [0.3, -1.0, 2.0];
const POS: [f64; 2] = [0.004, -0.003];
const YAW: f64 = 0.4;

/// The outline radius, written out independently of the simulator's code.
fn outline(theta: f64) -> f64 {
    R0 * (1.0
        + A[0] * (2.0 * theta + PHI[0]).cos()
        + A[1] * (3.0 * theta + PHI[1]).cos()
        + A[2] * (4.0 * theta + PHI[2]).cos())
}

/// Height above the tumor's base at local (x, y), 0 outside.
fn height(x: f64, y: f64) -> f64 {
    let rho = (x * x + y * y).sqrt();
    let s = rho / outline(y.atan2(x));
    if s < 1.0 {
        H * (1.0 - s * s).sqrt()
    } else {
        0.0
    }
}

fn blob_config(sigma: f64) -> WorldConfig {
    let mut c = WorldConfig::default();
    c.surface.kind = SurfaceKind::Flat;
    c.tissue.footprint_sigma = sigma;
    c.tumors = vec![TumorConfig {
        shape: TumorShape::Blob,
        position: POS,
        yaw: YAW,
        radius: R0,
        height: H,
        lobes: A,
        lobe_phases: PHI,
        ..TumorConfig::default()
    }];
    c
}

/// Phantom (= base minus the default pose offset, flat surface) to blob-local coordinates.
fn to_local(x: f64, y: f64) -> (f64, f64) {
    let (dx, dy) = (x - POS[0], y - POS[1]);
    (
        YAW.cos() * dx + YAW.sin() * dy,
        -YAW.sin() * dx + YAW.cos() * dy,
    )
}

#[test]
fn rigid_top_follows_the_analytic_blob() {
    // No lateral smoothing, so the rigid depth is the raw height field (bilinear on 0.25 mm).
    let w = world(blob_config(0.0), 1);
    let cover = 0.004 + 0.015; // skin + fat above the muscle top (flat surface at z = 0)
    let mut inside = 0;
    for (lx, ly) in [
        (0.0, 0.0),
        (0.003, 0.001),
        (-0.004, 0.002),
        (0.001, -0.005),
        (0.006, 0.0),
        (0.0, 0.011),
        (-0.012, -0.004),
    ] {
        // Local → phantom → base frame (phantom at [0.5, 0, 0], no yaw).
        let (x, y) = (
            POS[0] + YAW.cos() * lx - YAW.sin() * ly,
            POS[1] + YAW.sin() * lx + YAW.cos() * ly,
        );
        let p = Vector3::new(0.5 + x, y, -0.001);
        let c = w.phantom().contact(&p, &Vector3::zeros(), 0.0);
        // Under the blob the rigid boundary is its top; elsewhere the base plate under the
        // muscle, D₀ = 4 + 15 + 10 mm (the points are well away from the outline).
        let h = height(lx, ly);
        let want = if h > 0.0 { cover - h } else { 0.029 };
        assert!(
            (c.rigid_depth - want).abs() < 2e-4,
            "at local ({lx}, {ly}): rigid depth {} vs {want}",
            c.rigid_depth
        );
        inside += usize::from(h > 0.0);
    }
    assert!(inside >= 4, "the probe points must mostly hit the blob");
}

#[test]
fn ground_truth_mesh_is_the_blob_dome() {
    let w = world(blob_config(0.0025), 1);
    let gt = w.ground_truth().unwrap().unwrap();
    let base = w.phantom().tumor_base_z(0).unwrap();
    assert!(
        (base + 0.019).abs() < 1e-12,
        "base on the muscle top: {base}"
    );
    let mut top = 0;
    for v in &gt.vertices {
        let (lx, ly) = to_local(v.x - 0.5, v.y);
        let h = v.z - base;
        assert!(
            (h - height(lx, ly)).abs() < 1e-9,
            "vertex ({lx}, {ly}) at {h}"
        );
        top += usize::from(h > 0.0);
    }
    assert!(top > 500, "{top} vertices above the base");
    // Consistent orientation: every triangle's normal points up (a height field).
    for t in &gt.triangles {
        let [p, q, r] = t.map(|i| gt.vertices[i as usize].na());
        assert!((q - p).cross(&(r - p)).z > 0.0);
    }
    // Its plan area (the triangles' projections: the outline is cut exactly, not by whole
    // cells) matches ½∫r(θ)²dθ = π r₀² (1 + Σ aₖ²/2) within the chords' sagitta.
    let plan: f64 = gt
        .triangles
        .iter()
        .map(|t| {
            let [p, q, r] = t.map(|i| gt.vertices[i as usize].na());
            0.5 * (q - p).cross(&(r - p)).z
        })
        .sum();
    let sum_a2: f64 = A.iter().map(|a| a * a).sum();
    let exact = std::f64::consts::PI * R0 * R0 * (1.0 + 0.5 * sum_a2);
    assert!((plan - exact).abs() < 2e-3 * exact, "{plan} vs {exact}");
}

#[test]
fn bad_lobes_are_rejected_with_their_key() {
    let mut c = blob_config(0.0025);
    c.tumors[0].lobes = [0.3, 0.2, 0.1];
    let e = SimWorld::new(c.clone(), &Context::new(1, 0)).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("tumors[0].lobes"));
    c.tumors[0].lobes = [0.1, f64::NAN, 0.0];
    let e = SimWorld::new(c, &Context::new(1, 0)).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("tumors[0].lobes"));
}
