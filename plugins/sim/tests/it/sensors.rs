//! The load cell + IMU, the gravity compensation of its readings, and the camera.

use crate::common;

use common::*;
use nalgebra::{UnitQuaternion, Vector3};
use seebelow_control::gravity::{GravityCompensator, GravityConfig, calibrate};
use seebelow_plugin_sim::config::SurfaceKind;
use seebelow_plugin_sim::{CameraConfig, LoadCellConfig, SimCamera, SimLoadCell, WorldConfig};
use seebelow_runtime::calibration::Calibration;
use seebelow_runtime::sensing::Sensing;
use seebelow_sdk::{ForceSensor, Plugin, Quat, SceneSource};

fn flat_world(seed: u64) -> std::sync::Arc<seebelow_plugin_sim::SimWorld> {
    let mut c = WorldConfig::default();
    c.surface.kind = SurfaceKind::Flat;
    world(c, seed)
}

/// The tool at rest 10 cm above the phantom in orientation `q`.
fn rest(w: &seebelow_plugin_sim::SimWorld, q: UnitQuaternion<f64>) {
    w.set_tip(Vector3::new(0.5, 0.0, 0.1), q).unwrap();
}

#[test]
fn resting_reading_is_weight_plus_offset_plus_bias() {
    let w = flat_world(1);
    let cfg = LoadCellConfig {
        dropout: 0.0,
        ..LoadCellConfig::default()
    };
    let mut cell = SimLoadCell::new(cfg.clone(), &ctx(&w, 1)).unwrap();
    rest(&w, down());
    let n = 4000;
    let mut mean = Vector3::zeros();
    let mut sq = Vector3::zeros();
    for i in 0..n {
        let s = cell.read(i as f64 * 1e-3).unwrap();
        assert_eq!(s.valid, 1);
        mean += s.force.na();
        sq += s.force.na().component_mul(&s.force.na());
    }
    mean /= n as f64;
    let var = sq / n as f64 - mean.component_mul(&mean);
    // Probe down: the weight pulls along +tool z.
    let expect = Vector3::new(
        cfg.bias[0],
        cfg.bias[1],
        cfg.bias[2] + cfg.z_offset + cfg.tip_mass * cfg.gravity,
    );
    assert!((mean - expect).norm() < 1e-3, "{mean:?} vs {expect:?}");
    for k in 0..3 {
        assert!(
            (var[k].sqrt() - cfg.noise).abs() < 0.1 * cfg.noise,
            "σ {}",
            var[k].sqrt()
        );
    }
}

#[test]
fn contact_force_reads_as_compression_along_the_probe() {
    let w = flat_world(1);
    let cfg = LoadCellConfig {
        dropout: 0.0,
        noise: 0.0,
        imu_noise: [0.0; 3],
        ..LoadCellConfig::default()
    };
    let mut cell = SimLoadCell::new(cfg, &ctx(&w, 1)).unwrap();
    let p = Vector3::new(0.45, 0.0, w.phantom().tip_radius() - 0.015);
    w.set_tip(p, down()).unwrap();
    let f_env = w.snapshot().unwrap().contact.force;
    let s = cell.read(0.0).unwrap();
    let comp = GravityCompensator::new(seebelow_control::gravity::GravityConfig {
        gravity_compensation: true,
        offset_n: [0.03, -0.02, 0.8],
        tip_mass_kg: 0.05,
        gravity_m_s2: 9.80665,
    })
    .unwrap();
    let f = comp.compensate(&s).force;
    // Environment pushes up (base +z) = along −tool z: f_z = −force.z equals it.
    assert!((-f.z - f_env.z).abs() < 1e-9, "{f:?} vs {f_env:?}");
    assert!(f_env.z > 3.0);
}

#[test]
fn sample_and_hold_between_samples() {
    let w = flat_world(1);
    let cfg = LoadCellConfig {
        rate: 100.0,
        dropout: 0.0,
        ..LoadCellConfig::default()
    };
    let mut cell = SimLoadCell::new(cfg, &ctx(&w, 1)).unwrap();
    rest(&w, down());
    let samples: Vec<_> = (0..100)
        .map(|i| cell.read(i as f64 * 1e-3).unwrap())
        .collect();
    for (i, s) in samples.iter().enumerate() {
        let first = &samples[i / 10 * 10];
        assert_eq!(
            s, first,
            "reading {i} should hold the sample of its 10 ms period"
        );
    }
    assert_ne!(samples[0].force, samples[10].force);
}

#[test]
fn dropouts_happen_at_the_configured_rate() {
    let w = flat_world(1);
    let cfg = LoadCellConfig {
        dropout: 0.1,
        ..LoadCellConfig::default()
    };
    let mut cell = SimLoadCell::new(cfg, &ctx(&w, 1)).unwrap();
    rest(&w, down());
    let n = 20000;
    let dropped = (0..n)
        .filter(|i| cell.read(*i as f64 * 1e-3).unwrap().valid == 0)
        .count();
    let p = dropped as f64 / n as f64;
    // Binomial σ = sqrt(0.1·0.9/20000) ≈ 0.002.
    assert!((p - 0.1).abs() < 0.01, "{p}");
}

#[test]
fn imu_reports_the_tool_attitude() {
    let w = flat_world(1);
    let cfg = LoadCellConfig {
        imu_noise: [0.0; 3],
        ..LoadCellConfig::default()
    };
    let mut cell = SimLoadCell::new(cfg, &ctx(&w, 1)).unwrap();
    let q = UnitQuaternion::from_euler_angles(2.8, 0.3, -1.1);
    rest(&w, q);
    let s = cell.read(0.0).unwrap();
    assert!(
        (s.rpy.x - 2.8).abs() < 1e-9
            && (s.rpy.y - 0.3).abs() < 1e-9
            && (s.rpy.z + 1.1).abs() < 1e-9,
        "{:?}",
        s.rpy
    );
}

/// The runtime's sensing stage on the sim load cell: calibrate from readings at rest in six
/// orientations, then compensate 400 others (roll, pitch over a wide range, any yaw). With
/// `imu = false` the cell reports no orientation and the core takes it from the robot's pose
/// (here, the tip's orientation in the world), as for an ATI Net F/T; returns the largest
/// compensated force (N).
fn compensated_sweep(imu: bool) -> f64 {
    let w = flat_world(9);
    let cfg = LoadCellConfig {
        imu,
        ..LoadCellConfig::default()
    };
    let mut cell = SimLoadCell::new(cfg.clone(), &ctx(&w, 9)).unwrap();
    let core = Sensing::new(&GravityConfig::default(), Calibration::default()).unwrap();
    let mut t = 0.0;
    let mut read = |cell: &mut SimLoadCell, q: &UnitQuaternion<f64>| {
        t += 1e-3;
        let s = cell.read(t).unwrap();
        assert_eq!(s.has_orientation, u8::from(imu));
        core.oriented(&s, &Quat::from(*q))
    };
    let mut calib = Vec::new();
    for (r, p) in [
        (3.1, 0.0),
        (2.6, 0.0),
        (3.1, 0.5),
        (3.6, -0.3),
        (2.0, 0.8),
        (1.57, 0.0),
    ] {
        let q = UnitQuaternion::from_euler_angles(r, p, 0.4);
        rest(&w, q);
        calib.extend((0..200).map(|_| read(&mut cell, &q)));
    }
    let est = calibrate(&calib, cfg.gravity).unwrap();
    assert!((est.tip_mass_kg - cfg.tip_mass).abs() < 1e-3, "{est:?}");
    let offset = Vector3::new(cfg.bias[0], cfg.bias[1], cfg.bias[2] + cfg.z_offset);
    assert!(
        (Vector3::from(est.offset_n) - offset).norm() < 5e-3,
        "{est:?}"
    );
    let core = Sensing::new(&est, Calibration::default()).unwrap();
    let mut worst: f64 = 0.0;
    let mut raw_worst: f64 = 0.0;
    for i in 0..400 {
        let r = std::f64::consts::PI + 1.2 * ((i as f64) * 0.37).sin();
        let p = 1.0 * ((i as f64) * 0.23).cos();
        let y = (i as f64) * 0.7;
        let q = UnitQuaternion::from_euler_angles(r, p, y);
        rest(&w, q);
        t += 1e-3;
        let s = cell.read(t).unwrap();
        if s.valid == 0 {
            continue;
        }
        raw_worst = raw_worst.max(s.force.norm());
        worst = worst.max(core.apply(&s, &Quat::from(q)).force.norm());
    }
    assert!(
        raw_worst > 0.5,
        "raw readings carry the weight and offset: {raw_worst}"
    );
    eprintln!("imu = {imu}: largest compensated force {worst:.4} N (raw {raw_worst:.3} N)");
    worst
}

#[test]
fn gravity_compensation_holds_through_many_orientations() {
    let worst = compensated_sweep(true);
    assert!(worst < 0.05, "compensated force norm reached {worst} N");
}

#[test]
fn without_an_imu_the_robot_pose_gives_the_orientation() {
    let worst = compensated_sweep(false);
    assert!(worst < 0.05, "compensated force norm reached {worst} N");
}

#[test]
fn camera_sees_the_flat_phantom_and_table() {
    let w = flat_world(2);
    let cfg = CameraConfig {
        stride: 4,
        ..CameraConfig::default()
    };
    let mut cam = SimCamera::new(cfg.clone(), &ctx(&w, 2)).unwrap();
    let cloud = cam.capture().unwrap();
    let pixels = (cfg.width / 4) as usize * (cfg.height / 4) as usize;
    assert!(
        cloud.len() as f64 > 0.9 * pixels as f64 && cloud.len() <= pixels,
        "{} of {pixels}",
        cloud.len()
    );
    // Points over the phantom's top (well inside its 0.2 × 0.15 m footprint) lie at z ≈ 0
    // with σ ≈ c·z² (depth 0.5 m).
    let top: Vec<f64> = cloud
        .iter()
        .filter(|p| (p.x - 0.5).abs() < 0.09 && p.y.abs() < 0.065)
        .map(|p| p.z)
        .collect();
    assert!(top.len() > 1000);
    let mut inliers: Vec<f64> = top.iter().copied().filter(|z| z.abs() < 0.01).collect();
    let frac_out = 1.0 - inliers.len() as f64 / top.len() as f64;
    assert!(frac_out < 0.01, "{frac_out}");
    let n = inliers.len() as f64;
    let mean = inliers.iter().sum::<f64>() / n;
    let sd = (inliers.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / n).sqrt();
    let expect = cfg.depth_noise * 0.5 * 0.5;
    assert!(mean.abs() < 1e-4, "{mean}");
    assert!((sd - expect).abs() < 0.15 * expect, "σ {sd} vs {expect}");
    inliers.clear();
    // The table lies at the phantom's bottom: skin + fat + muscle + base = 39 mm below.
    let table = cloud
        .iter()
        .filter(|p| (p.x - 0.5).abs() > 0.12 && (p.x - 0.5).abs() < 0.25)
        .count();
    let on_table = cloud
        .iter()
        .filter(|p| {
            (p.x - 0.5).abs() > 0.12 && (p.x - 0.5).abs() < 0.25 && (p.z + 0.039).abs() < 0.005
        })
        .count();
    assert!(
        table > 100 && on_table as f64 > 0.95 * table as f64,
        "{on_table} of {table}"
    );
}

#[test]
fn camera_is_deterministic_for_a_seed() {
    let w = flat_world(2);
    let cfg = CameraConfig {
        stride: 8,
        ..CameraConfig::default()
    };
    let a = SimCamera::new(cfg.clone(), &ctx(&w, 7))
        .unwrap()
        .capture()
        .unwrap();
    let b = SimCamera::new(cfg.clone(), &ctx(&w, 7))
        .unwrap()
        .capture()
        .unwrap();
    let c = SimCamera::new(cfg, &ctx(&w, 8)).unwrap().capture().unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn camera_follows_a_curved_surface() {
    let w = world(WorldConfig::default(), 2);
    let cfg = CameraConfig {
        stride: 4,
        outlier: 0.0,
        ..CameraConfig::default()
    };
    let cloud = SimCamera::new(cfg, &ctx(&w, 2)).unwrap().capture().unwrap();
    let mut n = 0;
    for p in cloud
        .iter()
        .filter(|p| (p.x - 0.5).abs() < 0.09 && p.y.abs() < 0.07)
    {
        let (s, _) = w.phantom().surface_at(p.x, p.y).unwrap();
        assert!((p.z - s.z).abs() < 0.004, "{p:?} vs {s:?}");
        n += 1;
    }
    assert!(n > 1000);
}

#[test]
fn bias_drift_is_a_seeded_random_walk_and_off_by_default() {
    let w = flat_world(1);
    rest(&w, down());
    let quiet = LoadCellConfig {
        dropout: 0.0,
        noise: 0.0,
        ..LoadCellConfig::default()
    };
    let drifting = LoadCellConfig {
        drift_n_per_sqrt_s: 0.02,
        ..quiet.clone()
    };
    let read_all = |cfg: &LoadCellConfig, seed: u64, n: usize| -> Vec<Vector3<f64>> {
        let mut cell = SimLoadCell::new(cfg.clone(), &ctx(&w, seed)).unwrap();
        (0..n)
            .map(|i| cell.read(i as f64 * 1e-3).unwrap().force.na())
            .collect()
    };
    let n = 50_000;
    let base = read_all(&quiet, 3, n);
    assert!(base.iter().all(|f| *f == base[0]), "no drift by default");
    let a = read_all(&drifting, 3, n);
    assert_eq!(a, read_all(&drifting, 3, n), "reproducible for a seed");
    assert_ne!(a, read_all(&drifting, 4, n));
    // Increments over one 1 ms period: 𝒩(0, drift²·1 ms) per axis.
    let mut sq = 0.0;
    let mut count = 0.0;
    for k in 1..n {
        let d = a[k] - a[k - 1];
        sq += d.norm_squared();
        count += 3.0;
    }
    let sigma = (sq / count).sqrt();
    let expect = 0.02 * 1e-3f64.sqrt();
    assert!((sigma / expect - 1.0).abs() < 0.02, "{sigma} vs {expect}");
    // Reading sparsely, the walk covers the elapsed time: over 1 s increments of σ·√1 s.
    let mut cell = SimLoadCell::new(drifting.clone(), &ctx(&w, 5)).unwrap();
    let sparse: Vec<Vector3<f64>> = (0..400)
        .map(|i| cell.read(i as f64).unwrap().force.na())
        .collect();
    let sq: f64 = sparse
        .windows(2)
        .map(|p| (p[1] - p[0]).norm_squared())
        .sum();
    let sigma = (sq / (3.0 * 399.0)).sqrt();
    assert!((sigma / 0.02 - 1.0).abs() < 0.1, "{sigma}");
}
