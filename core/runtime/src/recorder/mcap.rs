//! The MCAP sink (`[recorder] mcap = true`): `recording.mcap` in the trial directory, JSON
//! messages under Foxglove's well-known schema names, so the file opens in Foxglove and loads
//! with any MCAP reader (e.g. the `mcap` Python package).
//!
//! Every message's log time is the experiment clock (ns; the scene and grid at 0, the
//! end-of-trial data at the last tick). Positions are in metres in the robot base frame
//! (`frame_id` `base`), forces in newtons in the load-cell frame (`tool`). Topics:
//!
//! | topic | schema | one message per |
//! |---|---|---|
//! | `/scan` | `foxglove.PointCloud` | capture (the scan) |
//! | `/grid` | `foxglove.PointCloud` (x, y, z, nx, ny, nz) | valid grid cell set |
//! | `/tip_pose` | `foxglove.PoseInFrame` | control tick (a row of `palpations.csv` has `ticks` of them) |
//! | `/force` | `foxglove.Vector3` (N, gravity-compensated) | control tick |
//! | `/waypoints` | `foxglove.PoseInFrame` | waypoint (a row of `waypoints.csv`) |
//! | `/estimate` | `foxglove.PointCloud` (x, y, z, mean, std, p_tumor) | estimate taken |
//! | `/reconstruction_points` | `foxglove.PointCloud` | the reconstructor's input |
//! | `/surfaces` | `foxglove.SceneUpdate` (triangle lists) | mesh (ground truth, registration, reconstruction) |
//!
//! Per-tick samples are collected by the control loop only when this sink is on.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use seebelow_sdk::*;
use serde::Serialize;

use super::{Cloud, Record, Sink, Surface};
use crate::error::RuntimeError;

/// File name of the recording, in the trial directory.
pub const FILE: &str = "recording.mcap";
/// Frame of positions.
pub const BASE_FRAME: &str = "base";

/// A Foxglove time (s, ns).
#[derive(Serialize, JsonSchema, Clone, Copy)]
#[schemars(title = "time")]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds, below 1e9.
    pub nsec: u32,
}

impl Time {
    fn of_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.Vector3`.
#[derive(Serialize, JsonSchema, Clone, Copy)]
#[schemars(title = "foxglove.Vector3")]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<Vec3> for Vector3 {
    fn from(v: Vec3) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

/// `foxglove.Quaternion`.
#[derive(Serialize, JsonSchema, Clone, Copy)]
#[schemars(title = "foxglove.Quaternion")]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `foxglove.Pose`.
#[derive(Serialize, JsonSchema, Clone, Copy)]
#[schemars(title = "foxglove.Pose")]
pub struct FoxPose {
    /// Position (m).
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl FoxPose {
    const IDENTITY: FoxPose = FoxPose {
        position: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
    };

    fn at(p: Vec3) -> Self {
        Self {
            position: p.into(),
            ..Self::IDENTITY
        }
    }
}

impl From<Pose> for FoxPose {
    fn from(p: Pose) -> Self {
        let q = p.orientation;
        Self {
            position: p.position.into(),
            orientation: Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        }
    }
}

/// `foxglove.PoseInFrame`.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.PoseInFrame")]
pub struct PoseInFrame {
    /// Time of the pose.
    pub timestamp: Time,
    /// Frame of reference.
    pub frame_id: String,
    /// The pose.
    pub pose: FoxPose,
}

/// `foxglove.PackedElementField`.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.PackedElementField")]
pub struct PackedElementField {
    /// Field name.
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// Numeric type (8: FLOAT64).
    #[serde(rename = "type")]
    pub kind: u8,
}

/// `foxglove.PointCloud`, its points packed as little-endian f64 fields.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.PointCloud")]
pub struct PointCloud {
    /// Time of the cloud.
    pub timestamp: Time,
    /// Frame of reference.
    pub frame_id: String,
    /// Origin of the cloud in the frame.
    pub pose: FoxPose,
    /// Bytes per point.
    pub point_stride: u32,
    /// The fields of a point.
    pub fields: Vec<PackedElementField>,
    /// The points (base64 in JSON).
    #[schemars(extend("contentEncoding" = "base64"))]
    pub data: String,
}

/// `foxglove.Color` (components in [0, 1]).
#[derive(Serialize, JsonSchema, Clone, Copy)]
#[schemars(title = "foxglove.Color")]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// `foxglove.TriangleListPrimitive`.
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.TriangleListPrimitive")]
pub struct TriangleList {
    /// Origin of the points.
    pub pose: FoxPose,
    /// Vertices (m).
    pub points: Vec<Vector3>,
    /// Colour of every triangle.
    pub color: Color,
    /// Vertex indices, three per triangle.
    pub indices: Vec<u32>,
}

/// `foxglove.SceneEntity` (the triangle lists it uses).
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.SceneEntity")]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// Frame of reference.
    pub frame_id: String,
    /// Identifier (the mesh's name).
    pub id: String,
    /// Keep the entity until replaced.
    pub frame_locked: bool,
    /// The triangles.
    pub triangles: Vec<TriangleList>,
}

/// `foxglove.SceneUpdate` (entities only).
#[derive(Serialize, JsonSchema)]
#[schemars(title = "foxglove.SceneUpdate")]
pub struct SceneUpdate {
    /// Entities added or replaced.
    pub entities: Vec<SceneEntity>,
}

/// A schema as Foxglove reads JSON schemas: self-contained, no `$ref`.
fn schema_of<T: JsonSchema>() -> Vec<u8> {
    let settings = schemars::generate::SchemaSettings::draft07().with(|s| {
        s.inline_subschemas = true;
    });
    let schema = settings.into_generator().into_root_schema_for::<T>();
    serde_json::to_vec(&schema).unwrap_or_default()
}

const FLOAT64: u8 = 8;

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for (i, shift) in [18u32, 12, 6, 0].into_iter().enumerate() {
            if i <= c.len() {
                out.push(char::from(A[((n >> shift) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A cloud of f64 fields (`names`), one row of values per point.
fn cloud(t_ns: u64, names: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> PointCloud {
    let mut data = Vec::new();
    for row in rows {
        for v in row {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    PointCloud {
        timestamp: Time::of_ns(t_ns),
        frame_id: BASE_FRAME.into(),
        pose: FoxPose::IDENTITY,
        point_stride: 8 * names.len() as u32,
        fields: (0u32..)
            .zip(names)
            .map(|(i, n)| PackedElementField {
                name: (*n).into(),
                offset: 8 * i,
                kind: FLOAT64,
            })
            .collect(),
        data: base64(&data),
    }
}

/// The trial clock (s) as MCAP nanoseconds.
fn ns(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as u64
    } else {
        0
    }
}

/// Channels of the recording.
#[derive(Clone, Copy)]
enum Topic {
    Scan,
    Grid,
    TipPose,
    Force,
    Waypoints,
    Estimate,
    ReconstructionPoints,
    TipPoints,
    Surfaces,
}

impl Topic {
    const ALL: [Topic; 9] = [
        Topic::Scan,
        Topic::Grid,
        Topic::TipPose,
        Topic::Force,
        Topic::Waypoints,
        Topic::Estimate,
        Topic::ReconstructionPoints,
        Topic::TipPoints,
        Topic::Surfaces,
    ];

    fn name(self) -> &'static str {
        match self {
            Topic::Scan => "/scan",
            Topic::Grid => "/grid",
            Topic::TipPose => "/tip_pose",
            Topic::Force => "/force",
            Topic::Waypoints => "/waypoints",
            Topic::Estimate => "/estimate",
            Topic::ReconstructionPoints => "/reconstruction_points",
            Topic::TipPoints => "/reconstruction_tip_points",
            Topic::Surfaces => "/surfaces",
        }
    }

    fn schema(self) -> (&'static str, Vec<u8>) {
        match self {
            Topic::Scan
            | Topic::Grid
            | Topic::Estimate
            | Topic::ReconstructionPoints
            | Topic::TipPoints => ("foxglove.PointCloud", schema_of::<PointCloud>()),
            Topic::TipPose | Topic::Waypoints => {
                ("foxglove.PoseInFrame", schema_of::<PoseInFrame>())
            }
            Topic::Force => ("foxglove.Vector3", schema_of::<Vector3>()),
            Topic::Surfaces => ("foxglove.SceneUpdate", schema_of::<SceneUpdate>()),
        }
    }
}

/// Writes one trial's `recording.mcap`.
pub struct McapSink {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    channels: Vec<u16>,
    sequence: u32,
    /// Latest experiment-clock time seen (ns).
    now_ns: u64,
    /// Valid cells of the grid, for placing estimates.
    cells: Vec<(usize, Vec3)>,
}

fn fail(path: &Path, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Output {
        path: path.to_path_buf(),
        message: format!("MCAP recording: {e}"),
    }
}

impl McapSink {
    /// Starts `recording.mcap` in `dir` (which must exist).
    pub fn create(dir: &Path) -> Result<Self, RuntimeError> {
        let path = dir.join(FILE);
        let file = File::create(&path).map_err(|e| RuntimeError::io(&path, e))?;
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("seebelow ", env!("CARGO_PKG_VERSION")));
        let mut writer = options
            .create(BufWriter::new(file))
            .map_err(|e| fail(&path, e))?;
        let mut channels = Vec::new();
        for topic in Topic::ALL {
            let (name, schema) = topic.schema();
            let schema_id = writer
                .add_schema(name, "jsonschema", &schema)
                .map_err(|e| fail(&path, e))?;
            let id = writer
                .add_channel(schema_id, topic.name(), "json", &BTreeMap::new())
                .map_err(|e| fail(&path, e))?;
            channels.push(id);
        }
        Ok(Self {
            writer: Some(writer),
            path,
            channels,
            sequence: 0,
            now_ns: 0,
            cells: Vec::new(),
        })
    }

    fn write(
        &mut self,
        topic: Topic,
        t_ns: u64,
        message: &impl Serialize,
    ) -> Result<(), RuntimeError> {
        let data = serde_json::to_vec(message).map_err(|e| fail(&self.path, e))?;
        let channel_id = self.channels[topic as usize];
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let Some(w) = self.writer.as_mut() else {
            return Err(fail(&self.path, "the recording is closed"));
        };
        w.write_to_known_channel(&header, &data)
            .map_err(|e| fail(&self.path, e))
    }

    fn palpation(&mut self, report: &crate::control::PalpationReport) -> Result<(), RuntimeError> {
        for s in &report.samples {
            let t = ns(s.t);
            let pose = PoseInFrame {
                timestamp: Time::of_ns(t),
                frame_id: BASE_FRAME.into(),
                pose: s.robot.pose.into(),
            };
            self.write(Topic::TipPose, t, &pose)?;
            self.write(Topic::Force, t, &Vector3::from(s.force.force))?;
            self.now_ns = self.now_ns.max(t);
        }
        for w in &report.waypoints {
            let t = ns(w.t);
            let pose = PoseInFrame {
                timestamp: Time::of_ns(t),
                frame_id: BASE_FRAME.into(),
                pose: FoxPose::at(w.p),
            };
            self.write(Topic::Waypoints, t, &pose)?;
            self.now_ns = self.now_ns.max(t);
        }
        Ok(())
    }

    fn mesh(&mut self, surface: Surface, mesh: &Mesh) -> Result<(), RuntimeError> {
        let color = match surface {
            Surface::GroundTruth => (0.94, 0.63, 0.12, 0.6),
            Surface::Reconstruction => (0.16, 0.7, 0.35, 1.0),
            Surface::TipCentre => (0.12, 0.59, 0.63, 1.0),
            Surface::SurfaceMesh | Surface::RoiMesh => (0.78, 0.67, 0.59, 0.35),
        };
        let t = self.now_ns;
        let update = SceneUpdate {
            entities: vec![SceneEntity {
                timestamp: Time::of_ns(t),
                frame_id: BASE_FRAME.into(),
                id: surface.stem().into(),
                frame_locked: false,
                triangles: vec![TriangleList {
                    pose: FoxPose::IDENTITY,
                    points: mesh.vertices.iter().map(|&v| v.into()).collect(),
                    color: Color {
                        r: color.0,
                        g: color.1,
                        b: color.2,
                        a: color.3,
                    },
                    indices: mesh.triangles.iter().flatten().copied().collect(),
                }],
            }],
        };
        self.write(Topic::Surfaces, t, &update)
    }
}

impl Sink for McapSink {
    fn record(&mut self, record: &Record) -> Result<(), RuntimeError> {
        let xyz = |p: &Vec3| vec![p.x, p.y, p.z];
        match record {
            Record::Points { cloud: c, points } => {
                let topic = match c {
                    Cloud::Scan => Topic::Scan,
                    Cloud::ReconstructionPoints => Topic::ReconstructionPoints,
                    Cloud::TipPoints => Topic::TipPoints,
                };
                let t = self.now_ns;
                self.write(
                    topic,
                    t,
                    &cloud(t, &["x", "y", "z"], points.iter().map(xyz)),
                )
            }
            Record::Grid(grid) => {
                self.cells = (0..)
                    .zip(&grid.cells)
                    .filter(|(_, c)| c.valid != 0)
                    .map(|(i, c)| (i, c.point))
                    .collect();
                let rows = grid.cells.iter().filter(|c| c.valid != 0).map(|c| {
                    let (p, n) = (c.point, c.normal);
                    vec![p.x, p.y, p.z, n.x, n.y, n.z]
                });
                let names = ["x", "y", "z", "nx", "ny", "nz"];
                let t = self.now_ns;
                self.write(Topic::Grid, t, &cloud(t, &names, rows))
            }
            Record::Palpation { report, .. } => self.palpation(report),
            Record::Estimate { estimate, .. } => {
                let rows = self.cells.iter().filter_map(|(i, p)| {
                    let e = estimate.get(*i)?;
                    Some(vec![p.x, p.y, p.z, e.mean, e.std, e.p_tumor])
                });
                let names = ["x", "y", "z", "mean", "std", "p_tumor"];
                let t = self.now_ns;
                let c = cloud(t, &names, rows);
                self.write(Topic::Estimate, t, &c)
            }
            Record::Mesh { surface, mesh } => self.mesh(*surface, mesh),
            Record::Event(_) | Record::Summary(_) | Record::Location(_) => Ok(()),
        }
    }

    fn finish(&mut self) -> Result<(), RuntimeError> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| fail(&self.path, e))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_test_vectors() {
        for (plain, encoded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), encoded);
        }
    }
}
