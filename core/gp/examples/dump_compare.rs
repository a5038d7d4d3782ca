//! Dumps a GP problem (100 observations on a 100 × 100 lattice) for
//! `benches/sklearn_compare.py` and times seebelow-gp on it: hyper-parameter fit (3 starts)
//! plus posterior mean/std and expected improvement at every cell.
//!
//! Usage: `cargo run --release -p seebelow-gp --example dump_compare -- OUT_DIR`

use std::io::Write;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seebelow_gp::acquisition::expected_improvement;
use seebelow_gp::{
    Candidates, FitOptions, Gp, Hyper, HyperBounds, KernelKind, PriorMean, TargetScale,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| ".".into());
    let (n_side, d) = (100usize, 0.001);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut cells = Vec::new();
    while cells.len() < 100 {
        let c = rng.random_range(0..n_side * n_side);
        if !cells.contains(&c) {
            cells.push(c);
        }
    }
    let y: Vec<f64> = cells
        .iter()
        .map(|&c| {
            let (u, v) = ((c % n_side) as f64, (c / n_side) as f64);
            let r = ((u - 50.0).powi(2) + (v - 50.0).powi(2)).sqrt() * d;
            (if r < 0.015 { 600.0 } else { 150.0 }) + rng.random::<f64>() * 40.0 - 20.0
        })
        .collect();
    let opts = FitOptions {
        bounds: HyperBounds {
            signal_var: [0.1, 10.0],
            length_scale: [0.001, 0.03],
            noise_var: [1e-4, 0.5],
        },
        restarts: 3,
        max_iters: 40,
    };
    let reps = 20;
    let t0 = Instant::now();
    let mut last = None;
    for _ in 0..reps {
        let mut gp = Gp::new(
            KernelKind::Matern52,
            Hyper::new(1.0, 0.004, 0.01)?,
            Candidates::Lattice {
                nu: n_side,
                nv: n_side,
                dx: d,
                dy: d,
            },
            PriorMean::SampleMean,
            TargetScale::SampleStd { min: 1e-9 },
        )?;
        for (c, yi) in cells.iter().zip(&y) {
            gp.push_candidate(*c, *yi)?;
        }
        let rep = gp.fit(&opts)?;
        let (m, v) = gp.posterior_normalised();
        let best = gp
            .normalised_targets()
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max);
        let ei: Vec<f64> = m
            .iter()
            .zip(&v)
            .map(|(m, v)| expected_improvement(*m, v.sqrt(), best, 0.01))
            .collect();
        last = Some((rep, ei.iter().cloned().fold(0.0, f64::max)));
    }
    let secs = t0.elapsed().as_secs_f64() / reps as f64;
    let (rep, max_ei) = last.ok_or("no run")?;
    let mut f = std::fs::File::create(format!("{out}/gp_problem.csv"))?;
    writeln!(f, "x,y,target")?;
    for (c, yi) in cells.iter().zip(&y) {
        writeln!(
            f,
            "{},{},{}",
            (c % n_side) as f64 * d,
            (c / n_side) as f64 * d,
            yi
        )?;
    }
    let mut f = std::fs::File::create(format!("{out}/gp_rust.txt"))?;
    writeln!(
        f,
        "seconds {secs}\nsignal_var {}\nlength_scale {}\nnoise_var {}\nlml {}\nmax_ei {max_ei}",
        rep.hyper.signal_var, rep.hyper.length_scale, rep.hyper.noise_var, rep.log_likelihood
    )?;
    println!(
        "seebelow-gp: fit + predict + EI on {} cells: {:.2} ms (ℓ = {:.4} m, σf² = {:.3}, σn² = {:.4}, lml {:.2})",
        n_side * n_side,
        secs * 1e3,
        rep.hyper.length_scale,
        rep.hyper.signal_var,
        rep.hyper.noise_var,
        rep.log_likelihood
    );
    Ok(())
}
