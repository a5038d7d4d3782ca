//! The run directory's files, written incrementally and flushed after every record:
//! * `events.jsonl`: one [`EventLine`] per pipeline event, numbered;
//! * `palpations.csv` ([`PalpationRow`]), `waypoints.csv` ([`WaypointRow`]),
//!   `safety.jsonl` ([`SafetyLine`]): per palpation;
//! * `grid.csv` ([`GridRow`]), `estimate.csv` ([`EstimateRow`]), `estimates.csv`
//!   ([`EstimateHistoryRow`], with `estimate_every_palpation`), PLY files for clouds and meshes;
//! * `summary.json` ([`crate::records::TrialRecord`]): replaced atomically (write and rename).

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use seebelow_geometry::io;
use serde::Serialize;

use super::{Record, Sink, output};
use crate::error::RuntimeError;
use crate::records::{
    self, EstimateHistoryRow, EstimateRow, EventLine, GridRow, PalpationRow, SCHEMA_VERSION,
    SafetyLine, WaypointRow,
};

/// Writes the run directory's own files.
pub struct FileSink {
    dir: PathBuf,
    files: HashMap<&'static str, BufWriter<File>>,
    seq: u64,
    /// Columns of the grid (for the cells' (u, v) in estimates).
    nu: u32,
}

impl FileSink {
    /// A sink writing into `dir` (created if needed).
    pub fn new(dir: &Path) -> Result<Self, RuntimeError> {
        std::fs::create_dir_all(dir).map_err(|e| RuntimeError::io(dir, e))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            files: HashMap::new(),
            seq: 0,
            nu: 1,
        })
    }

    /// Appends `text` to `name`, creating it with `header` first.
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

    /// Appends CSV rows to `name` (its header, from the row type, when the file is new).
    fn append_rows<T: Serialize + Default>(
        &mut self,
        name: &'static str,
        rows: &[T],
    ) -> Result<(), RuntimeError> {
        let path = self.dir.join(name);
        let text = records::csv_text(rows, false).map_err(|e| output(&path, e))?;
        let header = match self.files.contains_key(name) {
            true => String::new(),
            false => records::csv_header::<T>().map_err(|e| output(&path, e))?,
        };
        self.append(name, &header, &text)
    }

    /// Replaces `name` atomically with CSV rows (and their header).
    fn write_rows<T: Serialize + Default>(
        &self,
        name: &str,
        rows: &[T],
    ) -> Result<(), RuntimeError> {
        let path = self.dir.join(name);
        let header = records::csv_header::<T>().map_err(|e| output(&path, e))?;
        let text = records::csv_text(rows, false).map_err(|e| output(&path, e))?;
        self.write_file(name, &format!("{header}{text}"))
    }

    fn write_file(&self, name: &str, text: &str) -> Result<(), RuntimeError> {
        let path = self.dir.join(name);
        seebelow_sdk::fs::write_atomic(&path, text.as_bytes())
            .map_err(|e| RuntimeError::io(&path, e))
    }

    fn palpation(
        &mut self,
        number: u32,
        cell: &seebelow_sdk::GridCell,
        report: &crate::control::PalpationReport,
    ) -> Result<(), RuntimeError> {
        let o = &report.observation;
        let row = PalpationRow {
            palpation: number,
            cell: o.cell,
            u: cell.u,
            v: cell.v,
            stiffness_n_per_m: o.stiffness,
            hit: o.hit,
            contact_x_m: o.contact.x,
            contact_y_m: o.contact.y,
            contact_z_m: o.contact.z,
            deepest_x_m: o.deepest.x,
            deepest_y_m: o.deepest.y,
            deepest_z_m: o.deepest.z,
            max_force_n: o.max_force,
            displacement_m: o.displacement,
            duration_s: o.duration,
            ticks: report.ticks,
            aborted: u8::from(report.aborted),
            timed_out: u8::from(report.timed_out),
            safety_events: report.safety.len(),
            max_measured_force_n: report.max_measured_force_n,
            max_commanded_force_n: report.max_commanded_force_n,
        };
        self.append_rows("palpations.csv", &[row])?;
        let waypoints: Vec<WaypointRow> = report
            .waypoints
            .iter()
            .map(|w| WaypointRow {
                palpation: number,
                t_s: w.t,
                x_m: w.p.x,
                y_m: w.p.y,
                z_m: w.p.z,
                tip_x_m: w.contact.tip.x,
                tip_y_m: w.contact.tip.y,
                tip_z_m: w.contact.tip.z,
                fx_n: w.contact.force.x,
                fy_n: w.contact.force.y,
                fz_n: w.contact.force.z,
            })
            .collect();
        self.append_rows("waypoints.csv", &waypoints)?;
        let safety: String = report
            .safety
            .iter()
            .map(|e| {
                records::json_line(&SafetyLine {
                    schema_version: SCHEMA_VERSION,
                    palpation: number,
                    t: e.t,
                    cause: e.cause.clone(),
                })
            })
            .collect();
        self.append("safety.jsonl", "", &safety)
    }

    fn grid(&mut self, grid: &seebelow_sdk::Grid) -> Result<(), RuntimeError> {
        self.nu = grid.info.nu.max(1);
        let rows: Vec<GridRow> = (0u32..)
            .zip(&grid.cells)
            .map(|(i, c)| GridRow {
                cell: i,
                u: c.u,
                v: c.v,
                valid: c.valid,
                x_m: c.point.x,
                y_m: c.point.y,
                z_m: c.point.z,
                nx: c.normal.x,
                ny: c.normal.y,
                nz: c.normal.z,
            })
            .collect();
        self.write_rows("grid.csv", &rows)?;
        let path = self.dir.join("grid.ply");
        io::write_grid_ply(&path, grid).map_err(|e| output(&path, e))
    }

    fn estimate(
        &mut self,
        palpations: u32,
        estimate: &[seebelow_sdk::CellEstimate],
        history: bool,
    ) -> Result<(), RuntimeError> {
        let nu = self.nu;
        let rows: Vec<EstimateRow> = (0u32..)
            .zip(estimate)
            .map(|(i, e)| EstimateRow {
                cell: i,
                u: i % nu,
                v: i / nu,
                mean_n_per_m: e.mean,
                std_n_per_m: e.std,
                p_tumor: e.p_tumor,
            })
            .collect();
        self.write_rows("estimate.csv", &rows)?;
        if history {
            let rows: Vec<EstimateHistoryRow> = rows
                .into_iter()
                .map(|r| EstimateHistoryRow {
                    palpations,
                    cell: r.cell,
                    u: r.u,
                    v: r.v,
                    mean_n_per_m: r.mean_n_per_m,
                    std_n_per_m: r.std_n_per_m,
                    p_tumor: r.p_tumor,
                })
                .collect();
            self.append_rows("estimates.csv", &rows)?;
        }
        Ok(())
    }
}

impl Sink for FileSink {
    fn record(&mut self, msg: &Record) -> Result<(), RuntimeError> {
        match msg {
            Record::Event(event) => {
                let line = EventLine {
                    schema_version: SCHEMA_VERSION,
                    seq: self.seq,
                    event: event.clone(),
                };
                self.seq += 1;
                self.append("events.jsonl", "", &records::json_line(&line))
            }
            Record::Palpation {
                number,
                cell,
                report,
            } => self.palpation(*number, cell, report),
            Record::Points { cloud, points } => {
                let path = self.dir.join(format!("{}.ply", cloud.stem()));
                io::write_points_ply(&path, points, None).map_err(|e| output(&path, e))
            }
            Record::Mesh { surface, mesh } => {
                let path = self.dir.join(format!("{}.ply", surface.stem()));
                io::write_mesh_ply(&path, mesh).map_err(|e| output(&path, e))
            }
            Record::Grid(grid) => self.grid(grid),
            Record::Estimate {
                palpations,
                estimate,
                history,
            } => self.estimate(*palpations, estimate, *history),
            Record::Location(location) => {
                self.write_file("location.json", &records::json_file(location))
            }
            Record::Summary(summary) => {
                self.write_file("summary.json", &records::json_file(summary))
            }
        }
    }
}
