//! The end-of-trial plots (`[recorder] plots = true`): `estimate_mean.png`,
//! `estimate_p_tumor.png` and `trajectories.png`, drawn from the records once the trial ended
//! `ok`.

use std::path::{Path, PathBuf};

use seebelow_plots::{EstimateField, plot_estimate, plot_waypoints};
use seebelow_sdk::*;

use super::{Record, Sink, Surface, output};
use crate::error::RuntimeError;
use crate::records::Status;

/// Collects what the plots show, and draws them when the trial has ended well.
pub struct PlotSink {
    dir: PathBuf,
    grid: Option<Grid>,
    /// The final estimate.
    estimate: Option<Vec<CellEstimate>>,
    /// Palpated cells and whether each was a hit.
    palpated: Vec<(u32, bool)>,
    /// Every waypoint of the trial (m).
    waypoints: Vec<Vec3>,
    ground_truth: Option<Mesh>,
    reconstruction: Option<Mesh>,
    ok: bool,
}

impl PlotSink {
    /// Plots into `dir`.
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            grid: None,
            estimate: None,
            palpated: Vec::new(),
            waypoints: Vec::new(),
            ground_truth: None,
            reconstruction: None,
            ok: false,
        }
    }
}

impl Sink for PlotSink {
    fn record(&mut self, record: &Record) -> Result<(), RuntimeError> {
        match record {
            Record::Grid(grid) => self.grid = Some(grid.clone()),
            Record::Palpation { report, .. } => {
                let o = &report.observation;
                self.palpated.push((o.cell, o.hit != 0));
                self.waypoints.extend(report.waypoints.iter().map(|w| w.p));
            }
            Record::Estimate {
                estimate,
                history: false,
                ..
            } => self.estimate = Some(estimate.clone()),
            Record::Mesh {
                surface: Surface::GroundTruth,
                mesh,
            } => self.ground_truth = Some(mesh.clone()),
            Record::Mesh {
                surface: Surface::Reconstruction,
                mesh,
            } => self.reconstruction = Some(mesh.clone()),
            Record::Summary(s) => self.ok = s.status == Status::Ok,
            _ => {}
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), RuntimeError> {
        let (true, Some(grid), Some(estimate)) = (self.ok, &self.grid, &self.estimate) else {
            return Ok(());
        };
        for (name, field) in [
            ("estimate_mean.png", EstimateField::Mean),
            ("estimate_p_tumor.png", EstimateField::PTumor),
        ] {
            let path = self.dir.join(name);
            plot_estimate(&path, grid, estimate, &self.palpated, field)
                .map_err(|e| output(&path, e))?;
        }
        let path = self.dir.join("trajectories.png");
        let recon = self.reconstruction.as_ref().filter(|m| !m.is_empty());
        let truth = self.ground_truth.as_ref().filter(|m| !m.is_empty());
        // Healthy tissue with no tumor (a calibration reference): no trajectory to draw.
        if self.waypoints.is_empty() && truth.is_none() && recon.is_none() {
            return Ok(());
        }
        plot_waypoints(&path, &self.waypoints, truth, recon).map_err(|e| output(&path, e))
    }
}
