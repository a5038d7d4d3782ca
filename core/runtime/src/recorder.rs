//! The recorder: writes a trial's run directory incrementally, flushing after every record,
//! so that whatever happened before a failure is on disk.
//!
//! Files (all in the trial directory):
//! * `events.jsonl`: one line per pipeline message, in order;
//! * `palpations.csv`: one row per palpation;
//! * `waypoints.csv`: every trajectory waypoint;
//! * `safety.jsonl`: every safety intervention;
//! * `grid.csv`, `estimate.csv`, `reconstruction_points.csv`, PLY files for clouds and meshes;
//! * `summary.json`: written first with `status = "running"`, replaced atomically (write and
//!   rename) with the trial's final status last;
//! * `recording.rrd`: a Rerun recording of the whole trial, when `[recorder] rerun = true` and
//!   seebelow was built with the `rerun` feature (see `crate::rerun_sink`, feature `rerun`).

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use actix::prelude::*;
use seebelow_sdk::*;
use serde::Serialize;

use seebelow_geometry::io;

use crate::config::RecorderSection;
use crate::control::PalpationReport;
use crate::error::RuntimeError;

fn output(path: &Path, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// One thing to record.
#[derive(Message)]
#[rtype(result = "Result<(), RuntimeError>")]
pub enum Record {
    /// A pipeline event (appended to `events.jsonl`).
    Event(serde_json::Value),
    /// A finished palpation.
    Palpation {
        /// Its number.
        number: u32,
        /// The target cell.
        cell: GridCell,
        /// The report.
        report: Box<PalpationReport>,
    },
    /// A point cloud, to `<name>.ply`.
    Points {
        /// File stem.
        name: &'static str,
        /// The points.
        points: Vec<Vec3>,
    },
    /// A mesh, to `<name>.ply`.
    Mesh {
        /// File stem.
        name: &'static str,
        /// The mesh.
        mesh: Mesh,
    },
    /// The surface grid, to `grid.csv` and `grid.ply`.
    Grid(Grid),
    /// The sampler's estimate, to `estimate.csv` (and `estimates.csv` when `history` is set).
    Estimate {
        /// After this many palpations.
        palpations: u32,
        /// One entry per cell.
        estimate: Vec<CellEstimate>,
        /// Also append to `estimates.csv`.
        history: bool,
    },
    /// The end-of-trial plots (`estimate_mean.png`, `estimate_p_tumor.png`, `trajectories.png`).
    Plots(Box<Plots>),
    /// The trial's summary, to `summary.json` (last).
    Summary(serde_json::Value),
}

/// What the end-of-trial plots show.
pub struct Plots {
    /// The surface grid.
    pub grid: Grid,
    /// The sampler's final estimate.
    pub estimate: Vec<CellEstimate>,
    /// Palpated cells and whether each was a hit.
    pub palpated: Vec<(u32, bool)>,
    /// Every waypoint of the trial (m).
    pub waypoints: Vec<Vec3>,
    /// The true tumor surface, when known.
    pub ground_truth: Option<Mesh>,
    /// The reconstruction.
    pub reconstruction: Mesh,
}

/// The recorder actor for one trial directory.
pub struct Recorder {
    dir: PathBuf,
    files: HashMap<&'static str, BufWriter<File>>,
    seq: u64,
    grid: Option<GridInfo>,
    /// The Rerun recording, while it is being written.
    #[cfg(feature = "rerun")]
    rerun: Option<crate::rerun_sink::RerunSink>,
}

impl Recorder {
    /// A recorder writing into `dir` (created if needed), with no Rerun recording.
    pub fn new(dir: &Path) -> Result<Self, RuntimeError> {
        std::fs::create_dir_all(dir).map_err(|e| RuntimeError::io(dir, e))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            files: HashMap::new(),
            seq: 0,
            grid: None,
            #[cfg(feature = "rerun")]
            rerun: None,
        })
    }

    /// A recorder writing into `dir` as `[recorder]` asks (`rerun = true`: also `recording.rrd`).
    pub fn with_options(dir: &Path, options: &RecorderSection) -> Result<Self, RuntimeError> {
        #[allow(unused_mut)]
        let mut recorder = Self::new(dir)?;
        if options.rerun {
            #[cfg(feature = "rerun")]
            {
                recorder.rerun = Some(crate::rerun_sink::RerunSink::create(dir)?);
            }
            #[cfg(not(feature = "rerun"))]
            return Err(RuntimeError::Output {
                path: dir.join("recording.rrd"),
                message: crate::config::NO_RERUN.into(),
            });
        }
        Ok(recorder)
    }

    /// Mirrors the record into the Rerun recording (if any), then writes its files. A Rerun
    /// failure closes the recording, the files are still written, and the failure is returned
    /// (and, on the summary, written into `summary.json`).
    fn handle_record(&mut self, msg: Record) -> Result<(), RuntimeError> {
        #[cfg(feature = "rerun")]
        if let Some(sink) = self.rerun.as_mut() {
            let mirrored = sink.record(&msg);
            let mirrored = match (&msg, mirrored) {
                // The recording is complete before `summary.json` says how the trial ended.
                (Record::Summary(_), Ok(())) => self.rerun.take().map_or(Ok(()), |s| s.finish()),
                (_, r) => r,
            };
            if let Err(e) = mirrored {
                self.rerun = None;
                let files = match msg {
                    Record::Summary(mut v) => {
                        if let Some(o) = v.as_object_mut()
                            && o.get("status").and_then(|s| s.as_str()) == Some("ok")
                        {
                            o.insert("status".into(), "failed".into());
                            o.insert("error".into(), e.to_string().into());
                        }
                        self.record(Record::Summary(v))
                    }
                    msg => self.record(msg),
                };
                files?;
                return Err(e);
            }
        }
        self.record(msg)
    }

    fn append(&mut self, name: &'static str, header: &str, text: &str) -> Result<(), RuntimeError> {
        let path = self.dir.join(name);
        if !self.files.contains_key(name) {
            let f = File::create(&path).map_err(|e| RuntimeError::io(&path, e))?;
            let mut w = BufWriter::new(f);
            w.write_all(header.as_bytes())
                .map_err(|e| RuntimeError::io(&path, e))?;
            self.files.insert(name, w);
        }
        if let Some(w) = self.files.get_mut(name) {
            w.write_all(text.as_bytes())
                .and_then(|_| w.flush())
                .map_err(|e| RuntimeError::io(&path, e))?;
        }
        Ok(())
    }

    fn write_file(&self, name: &str, text: &str) -> Result<(), RuntimeError> {
        let path = self.dir.join(name);
        seebelow_sdk::fs::write_atomic(&path, text.as_bytes())
            .map_err(|e| RuntimeError::io(&path, e))
    }

    fn json_line(v: &impl Serialize) -> String {
        let mut s = serde_json::to_string(v).unwrap_or_default();
        s.push('\n');
        s
    }

    fn record(&mut self, msg: Record) -> Result<(), RuntimeError> {
        match msg {
            Record::Event(mut v) => {
                if let Some(o) = v.as_object_mut() {
                    o.insert("seq".into(), self.seq.into());
                }
                self.seq += 1;
                self.append("events.jsonl", "", &Self::json_line(&v))
            }
            Record::Palpation {
                number,
                cell,
                report,
            } => {
                let o = &report.observation;
                let row = format!(
                    "{number},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                    o.cell,
                    cell.u,
                    cell.v,
                    o.stiffness,
                    o.hit,
                    o.contact.x,
                    o.contact.y,
                    o.contact.z,
                    o.deepest.x,
                    o.deepest.y,
                    o.deepest.z,
                    o.max_force,
                    o.displacement,
                    o.duration,
                    report.ticks,
                    report.aborted as u8,
                    report.timed_out as u8,
                    report.safety.len(),
                    report.max_measured_force_n,
                    report.max_commanded_force_n
                );
                self.append(
                    "palpations.csv",
                    "palpation,cell,u,v,stiffness_n_per_m,hit,contact_x_m,contact_y_m,contact_z_m,deepest_x_m,deepest_y_m,deepest_z_m,max_force_n,displacement_m,duration_s,ticks,aborted,timed_out,safety_events,max_measured_force_n,max_commanded_force_n\n",
                    &row,
                )?;
                let mut w = String::new();
                for p in &report.waypoints {
                    w.push_str(&format!("{number},{},{},{},{}\n", p.t, p.p.x, p.p.y, p.p.z));
                }
                self.append("waypoints.csv", "palpation,t_s,x_m,y_m,z_m\n", &w)?;
                let mut s = String::new();
                for e in &report.safety {
                    let mut v = serde_json::to_value(e).unwrap_or_default();
                    if let Some(o) = v.as_object_mut() {
                        o.insert("palpation".into(), number.into());
                    }
                    s.push_str(&Self::json_line(&v));
                }
                self.append("safety.jsonl", "", &s)
            }
            Record::Points { name, points } => {
                let path = self.dir.join(format!("{name}.ply"));
                io::write_points_ply(&path, &points, None).map_err(|e| output(&path, e))
            }
            Record::Mesh { name, mesh } => {
                let path = self.dir.join(format!("{name}.ply"));
                io::write_mesh_ply(&path, &mesh).map_err(|e| output(&path, e))
            }
            Record::Grid(grid) => {
                self.grid = Some(grid.info);
                let mut s = String::from("cell,u,v,valid,x_m,y_m,z_m,nx,ny,nz\n");
                for (i, c) in grid.cells.iter().enumerate() {
                    s.push_str(&format!(
                        "{i},{},{},{},{},{},{},{},{},{}\n",
                        c.u,
                        c.v,
                        c.valid,
                        c.point.x,
                        c.point.y,
                        c.point.z,
                        c.normal.x,
                        c.normal.y,
                        c.normal.z
                    ));
                }
                self.write_file("grid.csv", &s)?;
                let path = self.dir.join("grid.ply");
                io::write_grid_ply(&path, &grid).map_err(|e| output(&path, e))
            }
            Record::Estimate {
                palpations,
                estimate,
                history,
            } => {
                let nu = self.grid.map_or(1, |g| g.nu.max(1));
                let mut s = String::new();
                for (i, e) in estimate.iter().enumerate() {
                    let (u, v) = (i as u32 % nu, i as u32 / nu);
                    s.push_str(&format!("{i},{u},{v},{},{},{}\n", e.mean, e.std, e.p_tumor));
                }
                let header = "cell,u,v,mean_n_per_m,std_n_per_m,p_tumor\n";
                self.write_file("estimate.csv", &format!("{header}{s}"))?;
                if history {
                    let rows: String = s.lines().map(|l| format!("{palpations},{l}\n")).collect();
                    self.append(
                        "estimates.csv",
                        "palpations,cell,u,v,mean_n_per_m,std_n_per_m,p_tumor\n",
                        &rows,
                    )?;
                }
                Ok(())
            }
            Record::Plots(p) => {
                use seebelow_plots::{EstimateField, plot_estimate, plot_waypoints};
                for (name, field) in [
                    ("estimate_mean.png", EstimateField::Mean),
                    ("estimate_p_tumor.png", EstimateField::PTumor),
                ] {
                    let path = self.dir.join(name);
                    plot_estimate(&path, &p.grid, &p.estimate, &p.palpated, field)
                        .map_err(|e| output(&path, e))?;
                }
                let path = self.dir.join("trajectories.png");
                let recon = (!p.reconstruction.is_empty()).then_some(&p.reconstruction);
                plot_waypoints(&path, &p.waypoints, p.ground_truth.as_ref(), recon)
                    .map_err(|e| output(&path, e))
            }
            Record::Summary(v) => {
                let text = serde_json::to_string_pretty(&v).unwrap_or_default();
                self.write_file("summary.json", &format!("{text}\n"))
            }
        }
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
