//! `farthest-point`: a space-filling sampler, and the worked example of docs/plugins.md.
//!
//! It palpates the unvisited cell whose distance to the nearest palpated cell is largest
//! (greedy maximin design), starting from the valid cell closest to the grid's centre. It needs
//! no model of stiffness, so its estimate is the nearest observation's stiffness.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

/// Config of [`FarthestPoint`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct FarthestPointConfig {
    /// Cells closer than this to a palpated cell are never proposed (m).
    pub min_spacing_m: f64,
}

impl Default for FarthestPointConfig {
    fn default() -> Self {
        Self { min_spacing_m: 0.0 }
    }
}

/// The sampler's state: the observations so far.
pub struct FarthestPoint {
    config: FarthestPointConfig,
    observed: Vec<Observation>,
}

impl Plugin for FarthestPoint {
    type Config = FarthestPointConfig;
    const NAME: &'static str = "farthest-point";
    const DESCRIPTION: &'static str = "Space-filling: the cell farthest from all palpated cells";

    fn new(config: Self::Config, _ctx: &Context) -> PluginResult<Self> {
        if !(config.min_spacing_m.is_finite() && config.min_spacing_m >= 0.0) {
            return Err(PluginError::config("min_spacing_m", "must be ≥ 0 (metres)"));
        }
        Ok(Self {
            config,
            observed: Vec::new(),
        })
    }
}

/// Squared distance between two cells' surface points (m²).
fn dist2(a: &GridCell, b: &GridCell) -> f64 {
    let d = a.point.na() - b.point.na();
    d.norm_squared()
}

impl Sampler for FarthestPoint {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        // A grid with nothing to sample and NaN or out-of-grid history are bad input.
        check::sampler_inputs(grid, history)?;
        let palpated: Vec<&GridCell> = history.iter().filter_map(|o| grid.cell(o.cell)).collect();
        let min2 = self.config.min_spacing_m.powi(2);
        let mut best: Option<(f64, u32)> = None;
        for i in grid.valid_indices() {
            let Some(cell) = grid.cell(i) else { continue };
            let score = if palpated.is_empty() {
                // First palpation: closest to the centre of the lattice wins.
                let (cu, cv) = (grid.info.nu as f64 / 2.0, grid.info.nv as f64 / 2.0);
                -((cell.u as f64 - cu).powi(2) + (cell.v as f64 - cv).powi(2))
            } else {
                let nearest = palpated
                    .iter()
                    .map(|p| dist2(cell, p))
                    .fold(f64::INFINITY, f64::min);
                if nearest == 0.0 || nearest < min2 {
                    continue;
                }
                nearest
            };
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, i));
            }
        }
        Ok(best.map_or(Proposal::Exhausted, |(_, i)| Proposal::Cell(i)))
    }

    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        check::observation(observation)?;
        self.observed.push(*observation);
        Ok(())
    }

    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        let estimate = grid
            .cells
            .iter()
            .map(|cell| {
                let nearest = self
                    .observed
                    .iter()
                    .filter_map(|o| grid.cell(o.cell).map(|c| (dist2(cell, c), o)))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                match nearest {
                    Some((_, o)) => CellEstimate {
                        mean: o.stiffness,
                        std: 0.0,
                        p_tumor: f64::from(o.hit),
                    },
                    None => CellEstimate::default(),
                }
            })
            .collect();
        Ok(estimate)
    }
}

export_plugins!(sampler: FarthestPoint);
