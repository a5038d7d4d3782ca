//! The recorder: the actor that takes a trial's typed [`Record`]s, in order, and hands each to
//! its [`Sink`]s.
//!
//! The run directory's files ([`files::FileSink`]: `events.jsonl`, the CSVs, PLYs and
//! `summary.json`, flushed after every record so whatever happened before a failure is on disk)
//! are always written. The other sinks are chosen by `[recorder]` in [`sinks`]:
//! * [`plots::PlotSink`] (`plots = true`): the end-of-trial PNGs;
//! * [`mcap::McapSink`] (`mcap = true`): `recording.mcap` for Foxglove;
//! * `rerun::RerunSink` (`rerun = true`, cargo feature `rerun`): `recording.rrd`.
//!
//! Adding a sink: implement [`Sink`] in a module of this directory and add one line to
//! [`sinks`] (`docs/architecture.md` shows an example).
//!
//! A sink that fails is closed; the files are still written, the failure ends the trial, and
//! `summary.json` says so.

use std::path::Path;

use actix::prelude::*;
use seebelow_sdk::*;

use crate::control::PalpationReport;
use crate::error::RuntimeError;
use crate::records::{Event, Status, TrialRecord};
use crate::validate::{Invalid, Validate};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

pub mod files;
pub mod mcap;
pub mod plots;
#[cfg(feature = "rerun")]
pub mod rerun;

/// A point cloud the trial produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cloud {
    /// The depth camera's scan.
    Scan,
    /// The located points: the reconstruction's input.
    ReconstructionPoints,
    /// The hits' raw tip centres.
    TipPoints,
}

/// A mesh the trial produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Surface {
    /// The world's true tumor surface.
    GroundTruth,
    /// The registration's smoothed surface mesh.
    SurfaceMesh,
    /// The surface mesh cropped to the ROI.
    RoiMesh,
    /// The reconstructed tumor surface.
    Reconstruction,
    /// The surface through the raw tip centres.
    TipCentre,
}

impl Cloud {
    /// File stem (and entity name) of the cloud.
    pub fn stem(self) -> &'static str {
        match self {
            Cloud::Scan => "scan",
            Cloud::ReconstructionPoints => "reconstruction_points",
            Cloud::TipPoints => "reconstruction_tip_points",
        }
    }
}

impl Surface {
    /// File stem (and entity name) of the mesh.
    pub fn stem(self) -> &'static str {
        match self {
            Surface::GroundTruth => "ground_truth",
            Surface::SurfaceMesh => "surface_mesh",
            Surface::RoiMesh => "roi_mesh",
            Surface::Reconstruction => "reconstruction",
            Surface::TipCentre => "reconstruction_tip",
        }
    }
}

/// One thing a trial records, in the order it happens.
#[derive(Message)]
#[rtype(result = "Result<(), RuntimeError>")]
pub enum Record {
    /// A pipeline event (a line of `events.jsonl`; the file sink numbers it).
    Event(Event),
    /// A finished palpation.
    Palpation {
        /// Its number.
        number: u32,
        /// The target cell.
        cell: GridCell,
        /// The report.
        report: Box<PalpationReport>,
    },
    /// A point cloud (m).
    Points {
        /// Which.
        cloud: Cloud,
        /// The points.
        points: Vec<Vec3>,
    },
    /// A mesh (m).
    Mesh {
        /// Which.
        surface: Surface,
        /// The mesh.
        mesh: Mesh,
    },
    /// The surface grid.
    Grid(Grid),
    /// The sampler's estimate.
    Estimate {
        /// After this many palpations.
        palpations: u32,
        /// One entry per cell.
        estimate: Vec<CellEstimate>,
        /// True for the estimates taken after every palpation (`estimate_every_palpation`),
        /// false for the final one.
        history: bool,
    },
    /// What the locator fitted and did (`location.json`).
    Location(Box<crate::locate::LocationRecord>),
    /// How the trial ended: the last record.
    Summary(Box<TrialRecord>),
}

/// A consumer of a trial's records.
pub trait Sink: Send {
    /// Takes one record.
    fn record(&mut self, record: &Record) -> Result<(), RuntimeError>;
    /// Completes the output after the summary was recorded.
    fn finish(&mut self) -> Result<(), RuntimeError> {
        Ok(())
    }
}

/// The sinks `[recorder]` asks for, besides the run directory's files.
pub fn sinks(dir: &Path, options: &RecorderSection) -> Result<Vec<Box<dyn Sink>>, RuntimeError> {
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if options.plots {
        sinks.push(Box::new(plots::PlotSink::new(dir)));
    }
    if options.mcap {
        sinks.push(Box::new(mcap::McapSink::create(dir)?));
    }
    if options.rerun {
        #[cfg(feature = "rerun")]
        sinks.push(Box::new(rerun::RerunSink::create(dir)?));
        #[cfg(not(feature = "rerun"))]
        return Err(RuntimeError::Output {
            path: dir.join("recording.rrd"),
            message: crate::config::NO_RERUN.into(),
        });
    }
    Ok(sinks)
}

/// The recorder actor for one trial directory.
pub struct Recorder {
    files: files::FileSink,
    sinks: Vec<Box<dyn Sink>>,
}

impl Recorder {
    /// A recorder writing only the run directory's files into `dir` (created if needed).
    pub fn new(dir: &Path) -> Result<Self, RuntimeError> {
        Ok(Self {
            files: files::FileSink::new(dir)?,
            sinks: Vec::new(),
        })
    }

    /// A recorder writing into `dir` with the sinks `[recorder]` asks for.
    pub fn with_options(dir: &Path, options: &RecorderSection) -> Result<Self, RuntimeError> {
        let files = files::FileSink::new(dir)?;
        Ok(Self {
            files,
            sinks: sinks(dir, options)?,
        })
    }

    /// Hands the record to every sink, then to the files; a failing sink is closed, its error
    /// returned after the files were written (and, on the summary, written into it).
    pub fn handle_record(&mut self, mut msg: Record) -> Result<(), RuntimeError> {
        let last = matches!(msg, Record::Summary(_));
        let mut failure = None;
        self.sinks.retain_mut(|sink| {
            let done = sink
                .record(&msg)
                .and_then(|()| if last { sink.finish() } else { Ok(()) });
            match done {
                Ok(()) => true,
                Err(e) => {
                    failure.get_or_insert(e);
                    false
                }
            }
        });
        if let (Some(e), Record::Summary(summary)) = (&failure, &mut msg)
            && summary.status == Status::Ok
        {
            summary.status = Status::Failed;
            summary.error = Some(e.to_string());
        }
        self.files.record(&msg)?;
        failure.map_or(Ok(()), Err)
    }
}

impl Actor for Recorder {
    type Context = actix::Context<Self>;
}

impl Handler<Record> for Recorder {
    type Result = Result<(), RuntimeError>;
    fn handle(&mut self, msg: Record, _: &mut Self::Context) -> Self::Result {
        self.handle_record(msg)
    }
}

/// An output error on `path`.
pub(crate) fn output(path: &Path, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// Config

/// `[recorder]`: what the recorder writes.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderSection {
    /// Draw PNG plots (sampler estimate, trajectories) at the end of each trial.
    pub plots: bool,
    /// Record contour/probing waypoints.
    pub waypoints: bool,
    /// Write the sampler's estimate after every palpation (`estimates.csv`), not only at the end.
    pub estimate_every_palpation: bool,
    /// Also write a Rerun recording of each trial (`recording.rrd`: scan, grid, ground truth,
    /// palpation trajectories, estimates, reconstruction; needs the `rerun` cargo feature).
    pub rerun: bool,
    /// Also write an MCAP recording of each trial (`recording.mcap`, Foxglove schemas: scan,
    /// grid, tip pose and force at the control rate, waypoints, estimates, meshes).
    pub mcap: bool,
}

impl Default for RecorderSection {
    fn default() -> Self {
        Self {
            plots: true,
            waypoints: true,
            estimate_every_palpation: false,
            rerun: false,
            mcap: false,
        }
    }
}

impl Validate for RecorderSection {
    fn validate(&self) -> Result<(), Invalid> {
        if self.rerun && !crate::config::RERUN_SUPPORTED {
            return Err(Invalid {
                key: "rerun",
                message: crate::config::NO_RERUN.into(),
            });
        }
        Ok(())
    }
}
