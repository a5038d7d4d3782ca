//! The optional Rerun sink (cargo feature `rerun`): mirrors a trial's records into
//! `recording.rrd` in the trial directory, on two timelines, for the Rerun viewer.
//!
//! Timelines: `palpation` (sequence: palpation n's data is at n, the scene before the first
//! palpation at 0, the end-of-trial data at N, the number of palpations) and `sim_time`
//! (duration, the experiment clock in s, as stamped on the trajectory waypoints).
//!
//! Entities (all positions in metres, robot base frame, `world` is right-handed Z-up):
//! * `world/scan`: the captured point cloud (Points3D);
//! * `world/grid`: the valid surface-grid cells (Points3D), `world/grid/normals` their outward
//!   normals (Arrows3D, half a cell long);
//! * `world/surface_mesh`, `world/roi_mesh`: the registration's meshes (Mesh3D);
//! * `world/ground_truth`: the world's true tumor surface, when it has one (Mesh3D);
//! * `world/palpations/<n>/trajectory`: palpation n's waypoints (LineStrips3D, red for a hit,
//!   blue for no hit), `world/palpations/<n>/contact`: its first contact point (Points3D);
//! * `world/probe`: the tip at each waypoint, on `sim_time` (Points3D);
//! * `world/estimate`: the grid cells coloured by the sampler's p_tumor (blue 0 … red 1), at
//!   every estimate the recorder gets (after every palpation with
//!   `estimate_every_palpation = true`, else only the final one);
//! * `world/reconstruction_points`, `world/reconstruction`, `world/reconstruction_tip`:
//!   the reconstructor's input points and output meshes (a mesh without triangles is logged as
//!   points);
//! * `plots/stiffness_n_per_m`, `plots/max_force_n`: per-palpation scalars (N/m, N);
//! * `summary`: the trial's `summary.json` as a text document.

use std::path::{Path, PathBuf};

use rerun::{
    Arrows3D, Color, LineStrips3D, Mesh3D, Points3D, RecordingStream, RecordingStreamBuilder,
    Scalars, TextDocument, ViewCoordinates,
};
use seebelow_sdk::*;

use crate::control::PalpationReport;

use super::{Cloud, Record, Sink, Surface};
use crate::error::RuntimeError;

/// File name of the recording, in the trial directory.
pub const FILE: &str = "recording.rrd";
/// Name of the sequence timeline counting palpations.
pub const TIMELINE_PALPATION: &str = "palpation";
/// Name of the duration timeline of the experiment clock (s).
pub const TIMELINE_SIM_TIME: &str = "sim_time";
/// Rerun application id of every recording.
pub const APPLICATION_ID: &str = "seebelow";

/// Colour of a palpation classified as tumor (red).
fn hit() -> Color {
    Color::from_rgb(220, 50, 40)
}

/// Colour of a palpation classified as no tumor (blue).
fn miss() -> Color {
    Color::from_rgb(60, 120, 220)
}

/// A position (m) as the f32 triple Rerun stores.
fn p3(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Blue (0) → red (1) ramp for a probability.
fn ramp(p: f64) -> Color {
    let t = if p.is_finite() {
        p.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    Color::from_rgb(lerp(60.0, 220.0), lerp(120.0, 50.0), lerp(220.0, 40.0))
}

/// Writes one trial's `recording.rrd`.
pub struct RerunSink {
    rec: RecordingStream,
    path: PathBuf,
    /// Valid cells of the grid (for colouring estimates).
    cells: Vec<(usize, GridCell)>,
    /// Cell spacing (m), for point sizes.
    spacing_m: f64,
    /// Palpations recorded so far.
    palpations: u32,
    /// Latest experiment-clock time seen (s).
    sim_time_s: f64,
}

impl RerunSink {
    /// Starts `recording.rrd` in `dir` (the directory must exist).
    pub fn create(dir: &Path) -> Result<Self, RuntimeError> {
        let path = dir.join(FILE);
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| APPLICATION_ID.to_string());
        let rec = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_name(name)
            .default_enabled(true)
            .save(&path)
            .map_err(|e| fail(&path, e))?;
        let sink = Self {
            rec,
            path,
            cells: Vec::new(),
            spacing_m: 0.002,
            palpations: 0,
            sim_time_s: 0.0,
        };
        sink.rec
            .log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|e| fail(&sink.path, e))?;
        Ok(sink)
    }

    /// Where the recording is written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn at(&self, palpation: u32, sim_time_s: f64) {
        self.rec.set_time_sequence(TIMELINE_PALPATION, palpation);
        self.rec
            .set_duration_secs(TIMELINE_SIM_TIME, sim_time_s.max(0.0));
    }

    fn log(&self, entity: &str, what: &impl rerun::AsComponents) -> Result<(), RuntimeError> {
        self.rec.log(entity, what).map_err(|e| fail(&self.path, e))
    }

    fn mesh(&self, entity: &str, mesh: &Mesh, color: Color) -> Result<(), RuntimeError> {
        let vertices = mesh.vertices.iter().map(p3);
        if mesh.triangles.is_empty() {
            let radius = (self.spacing_m * 0.25) as f32;
            return self.log(
                entity,
                &Points3D::new(vertices)
                    .with_colors([color])
                    .with_radii([radius]),
            );
        }
        self.log(
            entity,
            &Mesh3D::new(vertices)
                .with_triangle_indices(mesh.triangles.iter().copied())
                .with_albedo_factor(rerun::Rgba32::from(color.to_array())),
        )
    }

    /// The surface grid: its valid cells and their normals.
    fn grid(&mut self, grid: &Grid) -> Result<(), RuntimeError> {
        self.spacing_m = grid.info.dx.min(grid.info.dy);
        if !(self.spacing_m.is_finite() && self.spacing_m > 0.0) {
            self.spacing_m = 0.002;
        }
        self.cells = grid
            .cells
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, c)| c.valid != 0)
            .collect();
        let half = self.spacing_m * 0.5;
        self.at(self.palpations, self.sim_time_s);
        self.log(
            "world/grid",
            &Points3D::new(self.cells.iter().map(|(_, c)| p3(&c.point)))
                .with_colors([Color::from_rgb(90, 90, 90)])
                .with_radii([(self.spacing_m * 0.1) as f32]),
        )?;
        self.log(
            "world/grid/normals",
            &Arrows3D::from_vectors(self.cells.iter().map(|(_, c)| {
                [
                    (c.normal.x * half) as f32,
                    (c.normal.y * half) as f32,
                    (c.normal.z * half) as f32,
                ]
            }))
            .with_origins(self.cells.iter().map(|(_, c)| p3(&c.point)))
            .with_colors([Color::from_rgb(120, 120, 200)]),
        )
    }

    /// One palpation: its trajectory, contact point and scalars.
    fn palpation(&mut self, number: u32, report: &PalpationReport) -> Result<(), RuntimeError> {
        let o = &report.observation;
        let color = if o.hit != 0 { hit() } else { miss() };
        let base = format!("world/palpations/{number}");
        for w in &report.waypoints {
            self.at(number, w.t);
            self.log(
                "world/probe",
                &Points3D::new([p3(&w.p)])
                    .with_colors([color])
                    .with_radii([(self.spacing_m * 0.3) as f32]),
            )?;
        }
        let end = match report.waypoints.last() {
            Some(w) if w.t.is_finite() => w.t.max(self.sim_time_s),
            _ => self.sim_time_s + o.duration.max(0.0),
        };
        if end.is_finite() {
            self.sim_time_s = end;
        }
        self.at(number, self.sim_time_s);
        self.log(
            &format!("{base}/trajectory"),
            &LineStrips3D::new([report.waypoints.iter().map(|w| p3(&w.p))])
                .with_colors([color])
                .with_radii([(self.spacing_m * 0.05) as f32]),
        )?;
        self.log(
            &format!("{base}/contact"),
            &Points3D::new([p3(&o.contact)])
                .with_colors([color])
                .with_radii([(self.spacing_m * 0.3) as f32]),
        )?;
        self.log("plots/stiffness_n_per_m", &Scalars::single(o.stiffness))?;
        self.log("plots/max_force_n", &Scalars::single(o.max_force))?;
        self.palpations = self.palpations.max(number + 1);
        Ok(())
    }

    /// An estimate: the valid cells coloured by p_tumor.
    fn estimate(
        &mut self,
        palpations: u32,
        estimate: &[CellEstimate],
        history: bool,
    ) -> Result<(), RuntimeError> {
        // After every palpation: at that palpation; the final one: at the end (N).
        let step = if history {
            palpations.saturating_sub(1)
        } else {
            palpations
        };
        self.at(step, self.sim_time_s);
        let cells: Vec<_> = self
            .cells
            .iter()
            .filter_map(|(i, c)| estimate.get(*i).map(|e| (c, e)))
            .collect();
        self.log(
            "world/estimate",
            &Points3D::new(cells.iter().map(|(c, _)| p3(&c.point)))
                .with_colors(cells.iter().map(|(_, e)| ramp(e.p_tumor)))
                .with_radii([(self.spacing_m * 0.35) as f32]),
        )
    }
}

impl Sink for RerunSink {
    /// Mirrors one record into the recording.
    fn record(&mut self, msg: &Record) -> Result<(), RuntimeError> {
        match msg {
            Record::Event(_) => Ok(()),
            Record::Points { cloud, points } => {
                let (color, radius) = match cloud {
                    Cloud::Scan => (Color::from_rgb(150, 150, 150), 0.0003),
                    Cloud::ReconstructionPoints => {
                        (Color::from_rgb(40, 180, 90), self.spacing_m * 0.2)
                    }
                    Cloud::TipPoints => (Color::from_rgb(30, 150, 160), self.spacing_m * 0.2),
                };
                self.at(self.palpations, self.sim_time_s);
                self.log(
                    &format!("world/{}", cloud.stem()),
                    &Points3D::new(points.iter().map(p3))
                        .with_colors([color])
                        .with_radii([radius as f32]),
                )
            }
            Record::Mesh { surface, mesh } => {
                let color = match surface {
                    Surface::GroundTruth => Color::from_unmultiplied_rgba(240, 160, 30, 160),
                    Surface::Reconstruction => Color::from_rgb(40, 180, 90),
                    Surface::TipCentre => Color::from_rgb(30, 150, 160),
                    Surface::SurfaceMesh | Surface::RoiMesh => {
                        Color::from_unmultiplied_rgba(200, 170, 150, 90)
                    }
                };
                self.at(self.palpations, self.sim_time_s);
                self.mesh(&format!("world/{}", surface.stem()), mesh, color)
            }
            Record::Grid(grid) => self.grid(grid),
            Record::Palpation { number, report, .. } => self.palpation(*number, report),
            Record::Estimate {
                palpations,
                estimate,
                history,
            } => self.estimate(*palpations, estimate, *history),
            Record::Location(_) => Ok(()),
            Record::Summary(v) => {
                self.at(self.palpations, self.sim_time_s);
                let text = serde_json::to_string_pretty(v).unwrap_or_default();
                self.log("summary", &TextDocument::new(text))
            }
        }
    }

    /// Flushes everything to `recording.rrd` and closes it.
    fn finish(&mut self) -> Result<(), RuntimeError> {
        self.rec.flush_blocking().map_err(|e| fail(&self.path, e))?;
        self.rec.disconnect();
        Ok(())
    }
}

fn fail(path: &Path, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Output {
        path: path.to_path_buf(),
        message: format!("Rerun recording: {e}"),
    }
}
