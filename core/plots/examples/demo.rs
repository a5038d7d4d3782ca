//! Writes the three plots on synthetic data into a directory (default `plots-demo`):
//! `cargo run -p seebelow-plots --features demo --example demo -- OUT_DIR`.

use seebelow_plots::{EstimateField, plot_estimate, plot_sweep, plot_waypoints};
use seebelow_sdk::{CellEstimate, Grid, Mesh, Vec3};

fn grid(nu: u32, nv: u32) -> Grid {
    // A masked corner.
    Grid::flat(nu, nv, 0.002, |u, v| u + v > 3)
}

fn estimates(g: &Grid) -> Vec<CellEstimate> {
    g.cells
        .iter()
        .map(|c| {
            let d = ((c.u as f64 - 12.0).powi(2) + (c.v as f64 - 8.0).powi(2)).sqrt();
            let p = (-d * d / 20.0).exp();
            CellEstimate {
                mean: 200.0 + 3000.0 * p,
                std: 50.0,
                p_tumor: p,
            }
        })
        .collect()
}

/// A 10 mm hemisphere as a ring mesh.
fn cap(r: f64, lift: f64) -> Mesh {
    seebelow_geometry::synth::spherical_cap(r, std::f64::consts::FRAC_PI_2, 8, 32, |p| {
        Vec3::new(0.5 + p.x, p.y, p.z + lift)
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or("plots-demo".into()));
    std::fs::create_dir_all(&dir)?;
    let g = grid(25, 18);
    let est = estimates(&g);
    let palpated = [
        (12 + 8 * 25, true),
        (13 + 8 * 25, true),
        (11 + 9 * 25, true),
        (2 + 15 * 25, false),
        (20, false),
        (24 + 17 * 25, false),
    ];
    plot_estimate(
        dir.join("estimate_mean.png"),
        &g,
        &est,
        &palpated,
        EstimateField::Mean,
    )?;
    plot_estimate(
        dir.join("estimate_p_tumor.png"),
        &g,
        &est,
        &palpated,
        EstimateField::PTumor,
    )?;
    let waypoints: Vec<Vec3> = (0..120)
        .map(|i| {
            let t = i as f64 * 0.15;
            let rho = 0.002 + 0.0001 * i as f64;
            let z = (0.015f64.powi(2) - rho * rho).sqrt();
            Vec3::new(0.5 + rho * t.cos(), rho * t.sin(), z)
        })
        .collect();
    plot_waypoints(
        dir.join("waypoints.png"),
        &waypoints,
        Some(&cap(0.01, 0.0)),
        Some(&cap(0.0105, 0.0005)),
    )?;
    let variants = vec![
        ("random".to_string(), vec![0.61, 0.55, 0.7, 0.64, 0.58]),
        ("bo-ei".to_string(), vec![0.81, 0.85, 0.78, 0.9, 0.83]),
        ("lse".to_string(), vec![0.88]),
        ("coverage".to_string(), vec![]),
    ];
    plot_sweep(dir.join("sweep.png"), &variants)?;
    println!("wrote plots to {}", dir.display());
    Ok(())
}
