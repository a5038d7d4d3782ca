//! The error type of the geometry library.

use std::path::PathBuf;

use thiserror::Error;

/// Result of a geometry operation.
pub type Result<T> = std::result::Result<T, GeometryError>;

/// Everything that can go wrong in the geometry library, each naming its cause.
#[derive(Debug, Error)]
pub enum GeometryError {
    /// The point cloud has no points.
    #[error("the point cloud is empty")]
    EmptyCloud,
    /// A point has a NaN or infinite coordinate.
    #[error("point {index} has a non-finite coordinate ({x}, {y}, {z})")]
    NonFinite {
        /// Index of the first offending point.
        index: usize,
        /// Its x coordinate (m).
        x: f64,
        /// Its y coordinate (m).
        y: f64,
        /// Its z coordinate (m).
        z: f64,
    },
    /// A stage needs more points than it was given.
    #[error("{stage} needs at least {needed} points, got {got}")]
    TooFewPoints {
        /// The stage that failed.
        stage: &'static str,
        /// Points required.
        needed: usize,
        /// Points available.
        got: usize,
    },
    /// The points do not span a surface (all coincident or collinear).
    #[error("degenerate point set in {stage}: {reason}")]
    Degenerate {
        /// The stage that failed.
        stage: &'static str,
        /// What is degenerate.
        reason: String,
    },
    /// The region of interest holds no surface.
    #[error("the region of interest contains no {what}")]
    EmptyRoi {
        /// What is missing ("points", "triangles" …).
        what: &'static str,
    },
    /// A parameter is out of its range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name (as in the config).
        name: &'static str,
        /// The value given, printed.
        value: String,
        /// What the parameter must satisfy.
        reason: String,
    },
    /// The grid spacing does not fit into the region of interest.
    #[error(
        "grid spacing {axis} = {spacing} m is larger than the region of interest's extent along it ({extent} m)"
    )]
    GridSpacingTooLarge {
        /// "dx" or "dy".
        axis: &'static str,
        /// The spacing (m).
        spacing: f64,
        /// The extent of the ROI surface along that axis (m).
        extent: f64,
    },
    /// Eight ROI corner points that do not form a box.
    #[error("the ROI corners do not form a box: {0}")]
    InvalidCorners(String),
    /// Inputs whose lengths do not agree.
    #[error("length mismatch: {0}")]
    LengthMismatch(String),
    /// A mesh that is not usable (bad indices, no triangles …).
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file's contents are malformed or truncated.
    #[error("{path}: malformed {format} file: {reason}")]
    Malformed {
        /// The file (empty for in-memory data).
        path: PathBuf,
        /// "PLY" or "STL".
        format: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A numerical step failed (triangulation, spatial index …).
    #[error("{stage} failed: {reason}")]
    Numerical {
        /// The stage that failed.
        stage: &'static str,
        /// Why.
        reason: String,
    },
}

impl GeometryError {
    /// An [`GeometryError::InvalidParameter`] error.
    pub fn param(
        name: &'static str,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        GeometryError::InvalidParameter {
            name,
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// True when the error is about a parameter (a config problem) rather than the input data.
    pub fn is_parameter_error(&self) -> bool {
        matches!(
            self,
            GeometryError::InvalidParameter { .. } | GeometryError::InvalidCorners(_)
        )
    }
}
