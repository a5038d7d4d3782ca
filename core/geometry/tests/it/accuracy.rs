//! Registration accuracy against analytic surfaces scanned by a simulated depth camera.
//!
//! The truth is the analytic surface: grid points are scored by their distance to it and
//! grid normals by their angle to its exact normal at the closest point.

use seebelow_geometry::GridExt;
use seebelow_geometry::pipeline::{RegistrationParams, register_detailed};
use seebelow_geometry::synth::{DepthCamera, NoiseModel, ScanParams, Surface, scan};
use seebelow_sdk::Grid;

struct Score {
    valid: usize,
    rms_mm: f64,
    max_mm: f64,
    rms_deg: f64,
    max_deg: f64,
}

fn score(grid: &Grid, surface: &Surface) -> Score {
    let (mut s2, mut a2, mut max_d, mut max_a, mut n) = (0.0, 0.0, 0.0f64, 0.0f64, 0usize);
    for c in grid.cells.iter().filter(|c| c.valid != 0) {
        let (d, truth) = surface
            .distance(c.point)
            .expect("grid point over the surface");
        let cos = (c.normal.na().dot(&truth.na()) / c.normal.norm()).clamp(-1.0, 1.0);
        let a = cos.acos().to_degrees();
        s2 += d * d;
        a2 += a * a;
        max_d = max_d.max(d.abs());
        max_a = max_a.max(a);
        n += 1;
    }
    assert!(n > 0, "no valid cells");
    Score {
        valid: n,
        rms_mm: (s2 / n as f64).sqrt() * 1e3,
        max_mm: max_d * 1e3,
        rms_deg: (a2 / n as f64).sqrt(),
        max_deg: max_a,
    }
}

fn run(surface: &Surface, noise: Option<NoiseModel>, seed: u64) -> Score {
    let cloud = scan(
        surface,
        &ScanParams {
            camera: DepthCamera::d415(0.5),
            noise,
            crop: (0.05, 0.05),
            seed,
        },
    );
    assert!(cloud.len() > 20_000, "scan has {} points", cloud.len());
    let params = RegistrationParams::default();
    let reg = register_detailed(&cloud, &params).expect("registration");
    let grid = &reg.result.grid;
    // A 60 mm ROI at 2 mm spacing: about 30 x 30 cells.
    assert!(grid.info.nu >= 28 && grid.info.nv >= 28, "{:?}", grid.info);
    // Every cell whose lattice point lies 2 mm or more inside the ROI's footprint is valid.
    let mut interior = 0;
    for c in &grid.cells {
        let l = reg.roi.to_local(&grid.lattice_point(c.u, c.v).na());
        let inside = l.x.abs() <= reg.roi.half_extents.x - 0.002
            && l.y.abs() <= reg.roi.half_extents.y - 0.002;
        if inside {
            interior += 1;
            assert_eq!(c.valid, 1, "interior cell ({}, {}) is masked", c.u, c.v);
        }
    }
    assert!(interior > 600, "{interior} interior cells");
    let s = score(grid, surface);
    eprintln!(
        "{surface:?} noise={} : {} cells, dist rms {:.4} mm max {:.4} mm, normal rms {:.3} deg max {:.3} deg",
        noise.is_some(),
        s.valid,
        s.rms_mm,
        s.max_mm,
        s.rms_deg,
        s.max_deg
    );
    s
}

#[test]
fn noise_free_bump_field_is_accurate() {
    let s = run(&Surface::bump_field(0.0), None, 1);
    assert!(s.rms_mm < 0.1, "rms {} mm", s.rms_mm);
    assert!(s.rms_deg < 1.0, "rms {} deg", s.rms_deg);
}

#[test]
fn noise_free_cylinder_is_accurate() {
    let s = run(
        &Surface::Cylinder {
            top: 0.0,
            radius: 0.15,
        },
        None,
        1,
    );
    assert!(s.rms_mm < 0.1, "rms {} mm", s.rms_mm);
    assert!(s.max_deg < 0.5, "max {} deg", s.max_deg);
}

#[test]
fn noise_free_planes_give_exact_normals() {
    let flat = run(&Surface::Plane { z0: 0.0 }, None, 1);
    assert!(flat.max_deg < 0.5, "max {} deg", flat.max_deg);
    assert!(flat.rms_mm < 0.01, "rms {} mm", flat.rms_mm);
    let tilted = run(
        &Surface::TiltedPlane {
            z0: 0.0,
            sx: 0.3,
            sy: -0.2,
        },
        None,
        1,
    );
    assert!(tilted.max_deg < 0.5, "max {} deg", tilted.max_deg);
    assert!(tilted.rms_mm < 0.01, "rms {} mm", tilted.rms_mm);
}

#[test]
fn noisy_bump_field_is_within_tolerance() {
    let s = run(&Surface::bump_field(0.0), Some(NoiseModel::d415()), 7);
    assert!(s.rms_mm < 0.5, "rms {} mm", s.rms_mm);
    assert!(s.rms_deg < 3.0, "rms {} deg", s.rms_deg);
}

#[test]
fn noisy_planes_and_cylinder_normals_are_close() {
    for (surface, seed) in [
        (Surface::Plane { z0: 0.0 }, 3),
        (
            Surface::TiltedPlane {
                z0: 0.0,
                sx: 0.3,
                sy: -0.2,
            },
            4,
        ),
        (
            Surface::Cylinder {
                top: 0.0,
                radius: 0.15,
            },
            5,
        ),
    ] {
        let s = run(&surface, Some(NoiseModel::d415()), seed);
        assert!(s.rms_mm < 0.5, "{surface:?}: rms {} mm", s.rms_mm);
        assert!(s.rms_deg < 3.0, "{surface:?}: rms {} deg", s.rms_deg);
    }
}

#[test]
fn synthetic_scans_lie_on_the_surface_with_the_modelled_noise() {
    let surface = Surface::Cylinder {
        top: 0.0,
        radius: 0.15,
    };
    let mut params = ScanParams {
        camera: DepthCamera::d415(0.5),
        noise: None,
        crop: (0.02, 0.02),
        seed: 3,
    };
    let exact = scan(&surface, &params);
    assert!(exact.len() > 5000);
    for p in &exact {
        assert!(surface.distance(*p).unwrap().0.abs() < 1e-9);
    }
    let model = NoiseModel {
        dropout: 0.1,
        outlier_fraction: 0.0,
        ..NoiseModel::d415()
    };
    params.noise = Some(model);
    let noisy = scan(&surface, &params);
    let kept = noisy.len() as f64 / exact.len() as f64;
    assert!((kept - 0.9).abs() < 0.02, "{kept}");
    // Near the crest the ray is almost normal, so the distance error is the depth error.
    let d: Vec<f64> = noisy
        .iter()
        .map(|p| surface.distance(*p).unwrap().0)
        .collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    let sigma = model.sigma(0.5, 1000.0);
    assert!(
        (rms / sigma - 1.0).abs() < 0.05,
        "rms {rms} vs sigma {sigma}"
    );
}
