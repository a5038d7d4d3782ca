//! Registration of the simulator's depth scan, checked against the phantom's analytic surface.
//!
//! `configs/sim-hemisphere.toml` puts a cylinder-section phantom (R = 0.3 m, axis along x) at
//! (0.5, 0, 0): its skin is z = √(R² − y²) − R with outward normal (0, y, √(R² − y²)) / R.

use seebelow_integration::*;

const R: f64 = 0.3;

/// RMS height error (m) and RMS normal error (degrees) of the valid grid cells.
fn grid_errors(dir: &std::path::Path) -> (f64, f64, usize) {
    let rows = csv_rows(dir, "grid.csv");
    let (mut dz2, mut da2, mut n) = (0.0, 0.0, 0usize);
    for r in rows.iter().filter(|r| r[3] == "1") {
        let f: Vec<f64> = r[4..10].iter().map(|x| x.parse().unwrap()).collect();
        let (y, z) = (f[1], f[2]);
        let s = (R * R - y * y).sqrt();
        dz2 += (z - (s - R)).powi(2);
        let truth = [0.0, y / R, s / R];
        let dot = f[3] * truth[0] + f[4] * truth[1] + f[5] * truth[2];
        let norm = (f[3] * f[3] + f[4] * f[4] + f[5] * f[5]).sqrt();
        da2 += (dot / norm).clamp(-1.0, 1.0).acos().to_degrees().powi(2);
        n += 1;
    }
    ((dz2 / n as f64).sqrt(), (da2 / n as f64).sqrt(), n)
}

fn run_registration(extra: &[&str]) -> tempfile::TempDir {
    let out = tempfile::tempdir().unwrap();
    let mut set = vec![
        "strategy.plugin=mock-strategy",
        "reconstructor.plugin=mock-reconstructor",
        "sampler.plugin=mock-sampler",
        "experiment.palpations=3",
    ];
    set.extend_from_slice(extra);
    run_into("configs/sim-hemisphere.toml", &set, out.path()).unwrap();
    out
}

#[test]
fn the_default_noisy_scan_registers_within_half_a_millimetre_and_three_degrees() {
    let out = run_registration(&[]);
    for f in [
        "scan.ply",
        "surface_mesh.ply",
        "roi_mesh.ply",
        "grid.ply",
        "ground_truth.ply",
    ] {
        assert!(out.path().join(f).metadata().unwrap().len() > 200, "{f}");
    }
    let (dz, da, n) = grid_errors(out.path());
    // 40 × 40 mm ROI at 2 mm: 20 × 20 cells, all on the phantom
    assert_eq!(n, 400);
    assert!(dz < 0.5e-3, "height RMS {:.3} mm", dz * 1e3);
    assert!(da < 3.0, "normal RMS {da:.2}°");
    eprintln!(
        "noisy scan: height RMS {:.3} mm, normal RMS {da:.2}°",
        dz * 1e3
    );
    // the later stages consume the grid: every proposed cell is a grid cell with its (u, v)
    let grid = csv_rows(out.path(), "grid.csv");
    for line in read(out.path(), "events.jsonl").lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if v["event"] == "propose" {
            let c = &grid[v["cell"].as_u64().unwrap() as usize];
            assert_eq!(
                (c[1].as_str(), c[2].as_str()),
                (v["u"].to_string().as_str(), v["v"].to_string().as_str())
            );
        }
    }
}

#[test]
fn a_noise_free_scan_registers_within_a_tenth_of_a_millimetre_and_one_degree() {
    let out = run_registration(&[
        "scene.depth_noise=0.0",
        "scene.dropout=0.0",
        "scene.outlier=0.0",
    ]);
    let (dz, da, n) = grid_errors(out.path());
    assert_eq!(n, 400);
    assert!(dz < 0.1e-3, "height RMS {:.4} mm", dz * 1e3);
    assert!(da < 1.0, "normal RMS {da:.3}°");
    eprintln!(
        "noise-free scan: height RMS {:.4} mm, normal RMS {da:.3}°",
        dz * 1e3
    );
}
