//! `scene-file`: a scene source that reads a recorded point cloud from a file (PLY or XYZ)
//! instead of a depth camera.
//!
//! The file is read in `new`, so that `seebelow check` catches a missing or malformed file, and
//! read again at every `capture` (nothing is cached), so a file re-recorded between trials is
//! picked up. Parsing and filtering live in [`scan`]; this file is the plugin glue.
//!
//! The plugin applies no extrinsic: its [`SceneSource::frame`] says which frame the file's points are
//! in, and the core maps camera-frame points to the base frame.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod scan;

use std::path::PathBuf;

use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

pub use scan::{DEFAULT_MAX_POINTS, ScanError, load};

/// The frame a file's points are in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", rename_all = "lowercase")]
pub enum Frame {
    /// The depth camera's optical frame (z along the optical axis), as RealSense and Open3D
    /// clouds are.
    #[default]
    Camera,
    /// The robot's base frame, as the recorder's `scan.ply` is.
    Base,
}

/// The file format, `auto` choosing by extension.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", rename_all = "lowercase")]
pub enum Format {
    /// By the file's extension (case-insensitive): `.ply` is PLY; `.xyz`, `.txt`, `.pts` are XYZ.
    #[default]
    Auto,
    /// PLY: ascii, binary_little_endian or binary_big_endian; vertex `x y z` (float or double).
    Ply,
    /// ASCII, one point per line: `x y z` separated by spaces, tabs or commas.
    Xyz,
}

/// Config of [`SceneFile`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct SceneFileConfig {
    /// The point-cloud file; a relative path is resolved against the working directory.
    pub path: String,
    /// `auto` (by extension: .ply → PLY; .xyz, .txt, .pts → XYZ), `ply` or `xyz`.
    pub format: Format,
    /// The frame the file's points are in: `camera` (default) or `base`; no transform is applied here.
    pub frame: Frame,
    /// Keep only points with `min ≤ z ≤ max`, z being camera depth (m); camera frame only; absent = all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth_range_m: Option<[f64; 2]>,
    /// Voxel down-sampling edge (m): one point per occupied voxel, its points' centroid; 0 = off.
    pub voxel_m: f64,
    /// Most points the file may hold (a sanity cap, checked before filtering); more is an error.
    pub max_points: usize,
}

impl Default for SceneFileConfig {
    fn default() -> Self {
        Self {
            path: String::new(),
            format: Format::Auto,
            frame: Frame::Camera,
            depth_range_m: None,
            voxel_m: 0.0,
            max_points: DEFAULT_MAX_POINTS,
        }
    }
}

/// The scene source: re-reads its file at every capture.
pub struct SceneFile {
    config: SceneFileConfig,
    /// The file, resolved against the working directory once, in `new`.
    path: PathBuf,
}

impl SceneFile {
    /// The file read at each capture, as resolved in `new`.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

/// A config error naming the key the [`ScanError`] is about (`path` for the file's problems).
fn config_error(e: &ScanError) -> PluginError {
    match e {
        // The host prefixes the key: the message alone.
        ScanError::Config { key, message } => PluginError::config(*key, message.clone()),
        e => PluginError::config(e.config_key(), e.to_string()),
    }
}

impl Plugin for SceneFile {
    type Config = SceneFileConfig;
    const NAME: &'static str = "scene-file";
    const DESCRIPTION: &'static str = "Recorded point cloud read from a PLY or XYZ file";

    fn new(config: Self::Config, _ctx: &Context) -> PluginResult<Self> {
        scan::validate(&config).map_err(|e| config_error(&e))?;
        let path = scan::resolve_path(&config.path);
        let points = scan::load_path(&path, &config).map_err(|e| config_error(&e))?;
        info!(
            "scene-file: {} ({} frame) holds {} points after filtering",
            path.display(),
            match config.frame {
                Frame::Camera => "camera",
                Frame::Base => "base",
            },
            points.len()
        );
        Ok(Self { config, path })
    }
}

impl SceneSource for SceneFile {
    fn capture(&mut self) -> PluginResult<Vec<Vec3>> {
        let points = scan::load_path(&self.path, &self.config)
            .map_err(|e| PluginError::new(e.to_string()))?;
        info!(
            "scene-file: {} points from {}",
            points.len(),
            self.path.display()
        );
        Ok(points)
    }
    fn frame(&self) -> CloudFrame {
        match self.config.frame {
            Frame::Camera => CloudFrame::Camera,
            Frame::Base => CloudFrame::Base,
        }
    }
}

export_plugins!(scene_source: SceneFile);

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(path: &std::path::Path) -> SceneFileConfig {
        SceneFileConfig {
            path: path.to_str().unwrap().to_string(),
            ..SceneFileConfig::default()
        }
    }

    #[test]
    fn defaults_serialise_and_an_empty_path_is_a_config_error() {
        let text = toml::to_string(&SceneFileConfig::default()).unwrap();
        assert!(text.contains("path = \"\""), "{text}");
        assert!(text.contains("frame = \"camera\""), "{text}");
        let back: SceneFileConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, SceneFileConfig::default());
        let e = SceneFile::new(SceneFileConfig::default(), &Context::new(0, 0))
            .err()
            .unwrap();
        assert_eq!(e.kind, ErrorKind::Config);
        assert_eq!(e.key.as_deref(), Some("path"));
    }

    #[test]
    fn config_keys_parse_and_unknown_keys_are_refused() {
        let c: SceneFileConfig = parse_config(
            "path = \"a.xyz\"\nformat = \"xyz\"\nframe = \"base\"\nvoxel_m = 0.002\nmax_points = 7\n",
        )
        .unwrap();
        assert_eq!(c.format, Format::Xyz);
        assert_eq!(c.frame, Frame::Base);
        assert_eq!(c.voxel_m, 0.002);
        assert_eq!(c.max_points, 7);
        let e = parse_config::<SceneFileConfig>("depth_range = [0.1, 0.5]\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("depth_range"));
    }

    #[test]
    fn a_bad_file_in_new_is_a_config_error_on_path_with_the_location() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.xyz");
        std::fs::write(&p, "0 0 0.5\n1 2 oops\n").unwrap();
        let e = SceneFile::new(cfg(&p), &Context::new(0, 0)).err().unwrap();
        assert_eq!(e.kind, ErrorKind::Config);
        assert_eq!(e.key.as_deref(), Some("path"));
        assert!(
            e.message.contains(p.to_str().unwrap()) && e.message.contains(":2:5"),
            "{}",
            e.message
        );
        let missing = dir.path().join("missing.ply");
        let e = SceneFile::new(cfg(&missing), &Context::new(0, 0))
            .err()
            .unwrap();
        assert_eq!(e.key.as_deref(), Some("path"));
        assert!(e.message.contains("missing.ply"), "{}", e.message);
    }

    #[test]
    fn a_depth_range_in_the_base_frame_is_refused_by_key() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("scan.xyz");
        std::fs::write(&p, "0 0 0.5\n").unwrap();
        let c = SceneFileConfig {
            frame: Frame::Base,
            depth_range_m: Some([0.1, 1.0]),
            ..cfg(&p)
        };
        let e = SceneFile::new(c, &Context::new(0, 0)).err().unwrap();
        assert_eq!(e.key.as_deref(), Some("depth_range_m"));
        assert!(e.message.contains("camera"), "{}", e.message);
    }

    #[test]
    fn capture_rereads_the_file_and_reports_its_frame() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("scan.txt");
        std::fs::write(&p, "0 0 0.5\n").unwrap();
        let mut s = SceneFile::new(cfg(&p), &Context::new(0, 0)).unwrap();
        assert_eq!(s.frame(), CloudFrame::Camera);
        assert_eq!(s.capture().unwrap(), vec![Vec3::new(0.0, 0.0, 0.5)]);
        std::fs::write(&p, "1 2 3\n4 5 6\n").unwrap();
        assert_eq!(
            s.capture().unwrap(),
            vec![Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0)]
        );
        // A file broken after `new` fails the capture, naming the file and line.
        std::fs::write(&p, "1 2 3\n4 5\n").unwrap();
        let e = s.capture().unwrap_err();
        assert_eq!(e.kind, ErrorKind::Internal);
        assert!(
            e.message.contains(p.to_str().unwrap()) && e.message.contains(":2"),
            "{}",
            e.message
        );
    }
}
