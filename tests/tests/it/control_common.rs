//! Helpers shared by the `control_*` tests: reading a run directory of the simulated bench and
//! the true geometry of the default hemisphere in `tests/configs/control-hemisphere.toml`.
//!
//! Included by the other `control_*` files with `#[path]`; on its own it holds no tests.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use seebelow_integration::*;

/// Tumor radius (m): the sim's default hemisphere.
pub const R: f64 = 0.010;
/// The hemisphere's base centre in the base frame (m): the phantom sits at the origin with the
/// skin's top at z = 0 (cylinder surface, S(0, 0) = 0), the tumor on the muscle top,
/// z_b = S − t_skin − t_fat = −(4 + 15) mm.
pub const C: [f64; 3] = [0.0, 0.0, -0.019];
/// Tip-to-tumor offset at 5 N implied by the contact model (m): tip radius 2.5 mm plus
/// ≈ 2.5 mm of compressed skin and fat (docs/simulator.md, docs/control.md).
pub const OFFSET: f64 = 0.005;

/// One row of `palpations.csv`.
#[derive(Clone, Debug)]
pub struct Row {
    /// Palpation number.
    pub palpation: u32,
    /// Cell index.
    pub cell: u32,
    /// Stiffness (N/m).
    pub stiffness: f64,
    /// Classified as tumor.
    pub hit: bool,
    /// Contact point (m).
    pub contact: [f64; 3],
    /// Deepest point (m).
    pub deepest: [f64; 3],
    /// Largest f_z (N).
    pub max_force: f64,
    /// d_z (m).
    pub displacement: f64,
    /// Duration (s).
    pub duration: f64,
    /// Aborted by the runtime.
    pub aborted: bool,
    /// Safety events.
    pub safety_events: u32,
}

fn f(s: &str) -> f64 {
    s.parse().unwrap_or_else(|_| panic!("not a number: {s}"))
}

/// The trial directories of a run (the run directory itself for one trial).
pub fn trial_dirs(out: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_dir()
                && p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("trial-"))
        })
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        dirs.push(out.to_path_buf());
    }
    dirs
}

/// The rows of `palpations.csv` in `dir` (empty when there were no palpations).
pub fn palpations(dir: &Path) -> Vec<Row> {
    if !dir.join("palpations.csv").exists() {
        return Vec::new();
    }
    csv_rows(dir, "palpations.csv")
        .into_iter()
        .map(|r| Row {
            palpation: r[0].parse().unwrap(),
            cell: r[1].parse().unwrap(),
            stiffness: f(&r[4]),
            hit: r[5] == "1",
            contact: [f(&r[6]), f(&r[7]), f(&r[8])],
            deepest: [f(&r[9]), f(&r[10]), f(&r[11])],
            max_force: f(&r[12]),
            displacement: f(&r[13]),
            duration: f(&r[14]),
            aborted: r[16] == "1",
            safety_events: r[18].parse().unwrap(),
        })
        .collect()
}

/// Cell index → cell point (m), from `grid.csv`.
pub fn grid_points(dir: &Path) -> HashMap<u32, [f64; 3]> {
    csv_rows(dir, "grid.csv")
        .into_iter()
        .map(|r| (r[0].parse().unwrap(), [f(&r[4]), f(&r[5]), f(&r[6])]))
        .collect()
}

/// Palpation number → its waypoints (m), from `waypoints.csv`.
pub fn waypoints(dir: &Path) -> HashMap<u32, Vec<[f64; 3]>> {
    let mut out: HashMap<u32, Vec<[f64; 3]>> = HashMap::new();
    if !dir.join("waypoints.csv").exists() {
        return out;
    }
    for r in csv_rows(dir, "waypoints.csv") {
        out.entry(r[0].parse().unwrap())
            .or_default()
            .push([f(&r[2]), f(&r[3]), f(&r[4])]);
    }
    out
}

/// Every line of `safety.jsonl` (empty when there were no interventions).
pub fn safety(dir: &Path) -> Vec<serde_json::Value> {
    if !dir.join("safety.jsonl").exists() {
        return Vec::new();
    }
    read(dir, "safety.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Horizontal distance of a point from the tumor's axis (m).
pub fn radial(p: &[f64; 3]) -> f64 {
    ((p[0] - C[0]).powi(2) + (p[1] - C[1]).powi(2)).sqrt()
}

/// Distance of a point from the hemisphere's dome (m), for points above its base plane.
pub fn dome_distance(p: &[f64; 3]) -> f64 {
    let d = ((p[0] - C[0]).powi(2) + (p[1] - C[1]).powi(2) + (p[2] - C[2]).powi(2)).sqrt();
    d - R
}

/// Distance of a point from the tumor–muscle boundary, the rim circle of the dome (m).
pub fn rim_distance(p: &[f64; 3]) -> f64 {
    ((radial(p) - R).powi(2) + (p[2] - C[2]).powi(2)).sqrt()
}

/// A TOML array of cell indices for `--set sampler.cells=…`.
pub fn cell_list(cells: &[u32]) -> String {
    let items: Vec<String> = cells.iter().map(u32::to_string).collect();
    format!("sampler.cells=[{}]", items.join(","))
}

/// Cells of the control-hemisphere grid (21 × 21, 2.5 mm, centred on the tumor) whose
/// centres lie at horizontal distance `lo ≤ r < hi` (m) from the tumor's axis.
pub fn cells_between(lo: f64, hi: f64) -> Vec<u32> {
    let mut out = Vec::new();
    for v in 0..21u32 {
        for u in 0..21u32 {
            let x = -0.025 + u as f64 * 0.0025;
            let y = -0.025 + v as f64 * 0.0025;
            let r = (x * x + y * y).sqrt();
            if r >= lo && r < hi {
                out.push(v * 21 + u);
            }
        }
    }
    out
}
