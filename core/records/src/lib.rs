//! The run directory's contract: one serde type per file (and per CSV row), each with a JSON
//! Schema (`seebelow_runtime::records::schemas`; `seebelow schema --records DIR` writes them,
//! `docs/schemas/` holds the published copies). A light crate (serde, serde_json, csv,
//! schemars) so that tools and plugin tests can read a run without the runtime. The recorder writes these types, `sweep`/`merge` read them back, and
//! [`read_trial`], [`read_jsonl`] and [`read_csv`] give any tool the typed contents.
//!
//! Every JSON file and every JSON line carries `schema_version` ([`SCHEMA_VERSION`]); readers
//! refuse another version with [`RecordError::Version`]. Units are SI and named in the fields.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

pub mod eval;
pub mod safety;

pub use eval::{Evaluation, ExactScores, PointSource, Scores};
pub use safety::Cause;

/// The version of every record type below; bumped when any of them changes incompatibly.
pub const SCHEMA_VERSION: u32 = 2;

/// Why a record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file (or one of its lines or rows) does not match its record type.
    #[error("{path}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 1-based line, when the file has lines.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// The file was written with another schema version.
    #[error(
        "{path}: written with record schema version {found}, this seebelow reads version {SCHEMA_VERSION}"
    )]
    Version {
        /// The file.
        path: PathBuf,
        /// Its version (0: it has none, written before versions existed).
        found: u32,
    },
}

// ---------------------------------------------------------------------------------------------
// events.jsonl

/// One pipeline event (a line of `events.jsonl`, tagged by `event`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "event", rename_all = "kebab-case")]
pub enum Event {
    /// The scene source captured a cloud.
    Capture {
        /// Points in the cloud.
        points: usize,
    },
    /// Registration produced the grid.
    Register {
        /// Cells in the grid.
        cells: usize,
        /// Cells on the scanned surface.
        valid_cells: usize,
    },
    /// The sampler proposed a cell.
    Propose {
        /// Palpation number (0-based).
        palpation: u32,
        /// Linear cell index.
        cell: u32,
        /// Column of the cell.
        u: u32,
        /// Row of the cell.
        v: u32,
    },
    /// A palpation ended.
    Palpate {
        /// Palpation number.
        palpation: u32,
        /// Linear cell index.
        cell: u32,
        /// Measured stiffness k = f_z/d_z (N/m).
        stiffness_n_per_m: f64,
        /// 1 when classified as tumor, else 0.
        hit: u8,
        /// Control ticks run.
        ticks: u64,
        /// Waypoints emitted.
        waypoints: usize,
        /// True when the runtime ended it early.
        aborted: bool,
    },
    /// The sampler took the observation.
    Observe {
        /// Palpation number.
        palpation: u32,
        /// Linear cell index.
        cell: u32,
    },
    /// The sampler had no cell left to propose.
    Exhausted {
        /// Palpations done.
        palpation: u32,
    },
    /// The run was interrupted (SIGINT/SIGTERM) before this palpation.
    Interrupted {
        /// Palpations done.
        palpation: u32,
    },
    /// The sampler's final estimate was taken.
    Estimate {
        /// Cells estimated.
        cells: usize,
    },
    /// The locator moved the hits' contacts down to the rigid surface under them.
    Locate {
        /// Contacts handed in.
        contacts: usize,
        /// Contacts located.
        located: usize,
        /// Hits whose loading curve was fitted.
        fitted: usize,
        /// Mean tissue left under the tip (m).
        mean_residual_m: f64,
    },
    /// The reconstructor built a surface.
    Reconstruct {
        /// Which: `reconstruction` (the located surface) or `reconstruction_tip`.
        surface: String,
        /// Points it was given.
        points: usize,
        /// Triangles it produced.
        triangles: usize,
    },
    /// The (located) reconstruction was scored against the ground truth.
    Evaluate {
        /// World-frame F-score.
        fscore_world: f64,
        /// Centred F-score.
        fscore_centred: f64,
        /// World-frame centroid error (m).
        centroid_error_m: f64,
        /// World-frame Chamfer distance (m).
        chamfer_m: f64,
    },
    /// The tip-centre surface was scored.
    EvaluateTip {
        /// World-frame F-score.
        fscore_world: f64,
        /// Centred F-score.
        fscore_centred: f64,
    },
}

/// A line of `events.jsonl`: the event, numbered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EventLine {
    /// [`SCHEMA_VERSION`].
    #[serde(default)]
    pub schema_version: u32,
    /// Position in the trial's event stream (0-based).
    pub seq: u64,
    /// The event.
    #[serde(flatten)]
    pub event: Event,
}

/// A line of `safety.jsonl`: one intervention of the safety stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SafetyLine {
    /// [`SCHEMA_VERSION`].
    #[serde(default)]
    pub schema_version: u32,
    /// Palpation number.
    pub palpation: u32,
    /// Trial time of the intervention (s).
    pub t: f64,
    /// What happened.
    #[serde(flatten)]
    pub cause: Cause,
}

// ---------------------------------------------------------------------------------------------
// summary.json

/// How a trial stands (`summary.json`'s `status`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// Under way (or the process died).
    Running,
    /// Finished.
    Ok,
    /// Stopped by an error, named in `error`.
    Failed,
    /// Stopped by SIGINT/SIGTERM.
    Interrupted,
}

/// A finished trial's counts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrialCounts {
    /// Palpations run.
    pub palpations: u32,
    /// Palpations classified as tumor.
    pub hits: u32,
    /// Reconstruction points.
    pub reconstruction_points: usize,
    /// Triangles in the reconstruction.
    pub reconstruction_triangles: usize,
    /// Control ticks run.
    pub ticks: u64,
    /// Simulated (or real) time spent palpating (s).
    pub palpation_time_s: f64,
    /// Clock overruns (real-time clock).
    pub overruns: u64,
    /// Safety interventions.
    pub safety_events: usize,
    /// Force samples the sensor reported lost (sequence gaps).
    #[serde(default)]
    pub lost_force_samples: u64,
    /// Palpations that hover mode (the dry run) stopped above the surface.
    #[serde(default)]
    pub hovered: u32,
}

/// `summary.json`: how the trial ended and what it found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrialRecord {
    /// [`SCHEMA_VERSION`].
    #[serde(default)]
    pub schema_version: u32,
    /// How the trial stands.
    pub status: Status,
    /// Trial number.
    pub trial: u32,
    /// Trial seed.
    pub seed: u64,
    /// The error that stopped it (status `failed` or `interrupted`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Counts (status `ok`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counts: Option<TrialCounts>,
    /// Scores of the reconstruction (the located tumor surface) against the world's ground
    /// truth, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<Evaluation>,
    /// Scores of the tip-centre surface (the raw waypoints, not located).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation_tip: Option<Evaluation>,
    /// The sampler's model behind its final estimate, as named numbers with the unit in the
    /// name (a GP sampler's fitted hyper-parameters: `gp.length_scale_m` …); absent for a
    /// sampler without a model.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub sampler_model: BTreeMap<String, f64>,
    /// Where the located tumor is (status `ok` with located points), before any score.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tumor: Option<LocatedTumor>,
}

/// Where the located tumor is: what a surgeon reads, with uncertainties, before any score
/// against a ground truth. Base frame, SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LocatedTumor {
    /// How far the located surface can be trusted: `calibrated`, `extrapolated` (many contacts
    /// outside the calibrated range) or `uncalibrated` (no calibration for this tissue).
    pub quality: String,
    /// Why, in words.
    pub quality_reason: String,
    /// Located points.
    pub points: usize,
    /// Centroid of the located surface (the reconstructed mesh, area-weighted; the located
    /// points' where the mesh has no area), base frame (m).
    pub centroid_m: [f64; 3],
    /// Its standard uncertainty per base axis (m): the points' spread over √n and their mean
    /// depth uncertainty along the skin normal, which moves them all alike.
    pub centroid_sigma_m: [f64; 3],
    /// Extent of the located points along the registration plane's x and y and its normal
    /// (m).
    pub extent_m: [f64; 3],
    /// Depth of the located surface's top below the undeformed skin (m): the shallowest
    /// located point.
    pub top_depth_m: f64,
    /// Its standard uncertainty (m).
    pub top_depth_sigma_m: f64,
    /// Area of the reconstructed surface mesh (m²).
    pub area_m2: f64,
}

impl TrialRecord {
    /// A trial just started.
    pub fn running(trial: u32, seed: u64) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            status: Status::Running,
            trial,
            seed,
            error: None,
            counts: None,
            evaluation: None,
            evaluation_tip: None,
            sampler_model: BTreeMap::new(),
            tumor: None,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// timing.json, provenance.json

/// One trial's wall time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrialTiming {
    /// Trial number.
    pub trial: u32,
    /// Wall time (s).
    pub wall_s: f64,
    /// How late the control ticks were, on a wall clock (absent on the virtual clock).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tick_lateness: Option<Lateness>,
}

/// The distribution of control-tick lateness (how long after its deadline each tick ended).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Lateness {
    /// Ticks measured.
    pub ticks: u64,
    /// Median lateness (s).
    pub p50_s: f64,
    /// 99th-percentile lateness (s).
    pub p99_s: f64,
    /// Largest lateness (s).
    pub max_s: f64,
    /// Histogram: ticks whose lateness is at most `upper_s` (and above the previous bin's).
    pub histogram: Vec<LatenessBin>,
}

/// One bin of [`Lateness::histogram`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LatenessBin {
    /// Upper edge (s); the last bin is unbounded (`null`).
    pub upper_s: Option<f64>,
    /// Ticks in the bin.
    pub count: u64,
}

/// Upper edges of the lateness histogram's bins (s), 1-2-5 steps from 10 µs to 100 ms.
const LATENESS_EDGES_S: [f64; 10] = [1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-1];

impl Lateness {
    /// The distribution of `samples` (s); `None` when there are none.
    pub fn of(samples: &[f32]) -> Option<Lateness> {
        if samples.is_empty() {
            return None;
        }
        // To the nanosecond: the f32 samples hold no more.
        let ns = |v: &f32| (f64::from(*v) * 1e9).round() / 1e9;
        let mut sorted: Vec<f64> = samples.iter().map(ns).collect();
        sorted.sort_by(f64::total_cmp);
        // Nearest-rank percentiles.
        let rank =
            |q: f64| sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1];
        let mut histogram: Vec<LatenessBin> = LATENESS_EDGES_S
            .iter()
            .map(|e| LatenessBin {
                upper_s: Some(*e),
                count: 0,
            })
            .chain(std::iter::once(LatenessBin {
                upper_s: None,
                count: 0,
            }))
            .collect();
        for v in &sorted {
            let bin = LATENESS_EDGES_S
                .iter()
                .position(|e| v <= e)
                .unwrap_or(LATENESS_EDGES_S.len());
            histogram[bin].count += 1;
        }
        Some(Lateness {
            ticks: sorted.len() as u64,
            p50_s: rank(0.5),
            p99_s: rank(0.99),
            max_s: sorted[sorted.len() - 1],
            histogram,
        })
    }
}

/// `timing.json`: wall-clock times, the only file that differs between identical runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Timing {
    /// [`SCHEMA_VERSION`].
    #[serde(default)]
    pub schema_version: u32,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Worker threads that ran trials.
    pub workers: usize,
    /// Trials run by this invocation.
    pub trials: Vec<TrialTiming>,
}

/// One plugin a run used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PluginProvenance {
    /// The role's table name (`sampler`, `robot`, …).
    pub role: String,
    /// Plugin name.
    pub plugin: String,
    /// Plugin version.
    pub version: String,
    /// Library (crate) name.
    pub library: String,
    /// Library file name.
    pub library_file: Option<String>,
    /// Absolute path of the library file that was loaded (an out-of-tree plugin's location).
    #[serde(default)]
    pub library_path: Option<String>,
    /// sha256 of the library file (hex), or why it is unknown.
    pub library_sha256: String,
    /// SDK version the library was built with.
    pub library_sdk_version: String,
}

/// One `--resume` of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Resume {
    /// Trials that had finished and were kept.
    pub kept_trials: Vec<u32>,
    /// Trials that ran again.
    pub restarted_trials: Vec<u32>,
}

/// `provenance.json`: what produced the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Provenance {
    /// [`SCHEMA_VERSION`].
    #[serde(default)]
    pub schema_version: u32,
    /// Experiment name.
    pub experiment: String,
    /// Experiment seed.
    pub seed: u64,
    /// Trials.
    pub trials: u32,
    /// Every trial's seed, in trial order.
    pub trial_seeds: Vec<u64>,
    /// Plugin ABI version of this seebelow.
    pub abi_version: u32,
    /// seebelow version.
    pub seebelow_version: String,
    /// The config files read (the experiment file and what it extends).
    pub config_files: Vec<String>,
    /// `git rev-parse HEAD` next to the config, when it is in a repository.
    pub git_commit: Option<String>,
    /// True when that work tree had uncommitted changes.
    pub git_dirty: Option<bool>,
    /// The plugins, by role.
    pub plugins: Vec<PluginProvenance>,
    /// Every `--resume`, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumed: Vec<Resume>,
}

// ---------------------------------------------------------------------------------------------
// CSV rows

/// A row of `palpations.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PalpationRow {
    /// Palpation number.
    pub palpation: u32,
    /// Linear cell index.
    pub cell: u32,
    /// Column.
    pub u: u32,
    /// Row.
    pub v: u32,
    /// Stiffness k = f_z/d_z (N/m).
    pub stiffness_n_per_m: f64,
    /// 1 when classified as tumor.
    pub hit: u8,
    /// First contact (m).
    pub contact_x_m: f64,
    /// First contact (m).
    pub contact_y_m: f64,
    /// First contact (m).
    pub contact_z_m: f64,
    /// Deepest point (m).
    pub deepest_x_m: f64,
    /// Deepest point (m).
    pub deepest_y_m: f64,
    /// Deepest point (m).
    pub deepest_z_m: f64,
    /// Largest normal force (N).
    pub max_force_n: f64,
    /// Indentation d_z (m).
    pub displacement_m: f64,
    /// Duration (s).
    pub duration_s: f64,
    /// Control ticks.
    pub ticks: u64,
    /// 1 when the runtime ended it early.
    pub aborted: u8,
    /// 1 when it hit `max_palpation_s`.
    pub timed_out: u8,
    /// Safety interventions.
    pub safety_events: usize,
    /// Largest measured force (N).
    pub max_measured_force_n: f64,
    /// Largest commanded force after the safety stage (N).
    pub max_commanded_force_n: f64,
}

/// A row of `waypoints.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WaypointRow {
    /// Palpation number.
    pub palpation: u32,
    /// Trial time (s).
    pub t_s: f64,
    /// Tip position (m).
    pub x_m: f64,
    /// Tip position (m).
    pub y_m: f64,
    /// Tip position (m).
    pub z_m: f64,
    /// Measured tip-centre position at that tick (m).
    #[serde(default)]
    pub tip_x_m: f64,
    /// Measured tip-centre position (m).
    #[serde(default)]
    pub tip_y_m: f64,
    /// Measured tip-centre position (m).
    #[serde(default)]
    pub tip_z_m: f64,
    /// Measured force of the tissue on the tip, base frame (N; empty when not valid).
    #[serde(default)]
    pub fx_n: f64,
    /// Measured force, base frame (N).
    #[serde(default)]
    pub fy_n: f64,
    /// Measured force, base frame (N).
    #[serde(default)]
    pub fz_n: f64,
}

/// A row of `grid.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GridRow {
    /// Linear cell index.
    pub cell: u32,
    /// Column.
    pub u: u32,
    /// Row.
    pub v: u32,
    /// 1 when the cell lies on the scanned surface.
    pub valid: u8,
    /// Surface point (m).
    pub x_m: f64,
    /// Surface point (m).
    pub y_m: f64,
    /// Surface point (m).
    pub z_m: f64,
    /// Unit surface normal.
    pub nx: f64,
    /// Unit surface normal.
    pub ny: f64,
    /// Unit surface normal.
    pub nz: f64,
}

/// A row of `estimate.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EstimateRow {
    /// Linear cell index.
    pub cell: u32,
    /// Column.
    pub u: u32,
    /// Row.
    pub v: u32,
    /// Posterior mean stiffness (N/m).
    pub mean_n_per_m: f64,
    /// Posterior standard deviation (N/m).
    pub std_n_per_m: f64,
    /// Probability that the cell lies over tumor.
    pub p_tumor: f64,
}

/// A row of `estimates.csv` (`[recorder] estimate_every_palpation`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EstimateHistoryRow {
    /// Palpations done when the estimate was taken.
    pub palpations: u32,
    /// Linear cell index.
    pub cell: u32,
    /// Column.
    pub u: u32,
    /// Row.
    pub v: u32,
    /// Posterior mean stiffness (N/m).
    pub mean_n_per_m: f64,
    /// Posterior standard deviation (N/m).
    pub std_n_per_m: f64,
    /// Probability that the cell lies over tumor.
    pub p_tumor: f64,
}

// ---------------------------------------------------------------------------------------------
// Schemas and readers

/// The file name of a record file's schema: `summary.json` → `summary.schema.json`.
pub fn schema_file(file: &str) -> String {
    let stem = file.rsplit_once('.').map_or(file, |(s, _)| s);
    let kind = file.rsplit_once('.').map_or("", |(_, k)| k);
    match kind {
        "json" => format!("{stem}.schema.json"),
        _ => format!("{stem}.{kind}.schema.json"),
    }
}

/// A value's `schema_version`, 0 when it has none.
fn version_of(v: &serde_json::Value) -> u32 {
    v.get("schema_version")
        .and_then(|s| s.as_u64())
        .map_or(0, |s| s as u32)
}

fn invalid(path: &Path, line: Option<usize>, e: impl std::fmt::Display) -> RecordError {
    RecordError::Invalid {
        path: path.to_path_buf(),
        line,
        message: e.to_string(),
    }
}

/// Parses one JSON document of a versioned record type.
fn parse_versioned<T: DeserializeOwned>(
    path: &Path,
    line: Option<usize>,
    text: &str,
) -> Result<T, RecordError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| invalid(path, line, e))?;
    let found = version_of(&v);
    if found != SCHEMA_VERSION {
        return Err(RecordError::Version {
            path: path.to_path_buf(),
            found,
        });
    }
    serde_json::from_value(v).map_err(|e| invalid(path, line, e))
}

fn read_text(path: &Path) -> Result<String, RecordError> {
    std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The `schema_version` of a JSON file (0 when it has none).
pub fn file_version(path: &Path) -> Result<u32, RecordError> {
    let v: serde_json::Value =
        serde_json::from_str(&read_text(path)?).map_err(|e| invalid(path, None, e))?;
    Ok(version_of(&v))
}

/// Reads a whole-file JSON record (`summary.json`, `timing.json`, `provenance.json`).
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, RecordError> {
    parse_versioned(path, None, &read_text(path)?)
}

/// Reads a trial's `summary.json`.
pub fn read_trial(dir: &Path) -> Result<TrialRecord, RecordError> {
    read_json(&dir.join("summary.json"))
}

/// Reads every line of a JSONL record file (`events.jsonl`, `safety.jsonl`); a missing file
/// has no lines.
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, RecordError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    read_text(path)?
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_versioned(path, Some(i + 1), l))
        .collect()
}

/// Reads every row of a CSV record file (`palpations.csv`, …); a missing file has no rows.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, RecordError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = read_text(path)?;
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    reader
        .deserialize()
        .enumerate()
        .map(|(i, r)| r.map_err(|e| invalid(path, Some(i + 2), e)))
        .collect()
}

/// The CSV header line of a row type (with its newline).
pub fn csv_header<T: Serialize + Default>() -> Result<String, csv::Error> {
    let text = csv_text(&[T::default()], true)?;
    Ok(text
        .lines()
        .next()
        .map(|l| format!("{l}\n"))
        .unwrap_or_default())
}

/// CSV rows as text (with the header line first when `header` is set).
pub fn csv_text<T: Serialize>(rows: &[T], header: bool) -> Result<String, csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(header)
        .from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// A record as one JSON line (with its newline).
pub fn json_line(v: &impl Serialize) -> String {
    let mut s = serde_json::to_string(v).unwrap_or_default();
    s.push('\n');
    s
}

/// A record as a whole JSON file (pretty, with a final newline).
pub fn json_file(v: &impl Serialize) -> String {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
    s.push('\n');
    s
}
