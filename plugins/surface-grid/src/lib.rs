//! The registration plugin `surface-grid`: the SeeBelow paper's surgical scene registration.
//!
//! A depth-camera point cloud (base frame, m) is down-sampled in columns over its best-fit
//! plane, cleaned of statistical outliers, smoothed by local quadratic fits (which also give
//! the normals), triangulated in 2.5D, cropped to the surgeon's ROI box and lifted onto a
//! uniform (u, v) grid with Sibson's C1 natural-neighbour interpolation. The work is done by
//! [`seebelow_geometry::pipeline`]; this crate maps its config and errors. See
//! `docs/registration.md` for every key and default.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_geometry::GeometryError;
use seebelow_geometry::pipeline::{RegistrationParams, register};
use seebelow_sdk::{
    Context, Plugin, PluginError, PluginResult, Registration, RegistrationResult, Vec3,
};

/// The config of `surface-grid`: exactly [`RegistrationParams`] (SI units), defaults
/// documented there and in `docs/registration.md`.
pub type SurfaceGridConfig = RegistrationParams;

/// Registration plugin: cloud → smooth mesh → ROI crop → C1-interpolated surface grid.
#[derive(Debug)]
pub struct SurfaceGrid {
    params: RegistrationParams,
}

impl SurfaceGrid {
    /// The parameters in use.
    pub fn params(&self) -> &RegistrationParams {
        &self.params
    }
}

/// Maps a geometry error onto the SDK's kinds: parameter problems are config errors (with the
/// key), everything about the cloud itself is bad input.
pub fn to_plugin_error(err: GeometryError) -> PluginError {
    match &err {
        GeometryError::InvalidParameter { name, .. } => {
            PluginError::config(config_key(name), err.to_string())
        }
        GeometryError::InvalidCorners(_) => PluginError::config("roi.corners", err.to_string()),
        GeometryError::GridSpacingTooLarge { axis, .. } => {
            PluginError::config(*axis, err.to_string())
        }
        GeometryError::Numerical { .. } => PluginError::new(err.to_string()),
        // The ROI is config: a box that misses the scan is the config's error, located there.
        GeometryError::EmptyRoi { .. } => PluginError::config(
            "roi",
            format!("{err}: the ROI box does not lie on the scanned surface"),
        ),
        _ => PluginError::input(err.to_string()),
    }
}

/// The config key a geometry parameter name belongs to.
fn config_key(name: &str) -> String {
    match name {
        "roi.center" | "roi.half_extents" | "roi.rpy" | "roi.quaternion" | "roi.corners" => {
            name.to_string()
        }
        "dx, dy" => "dx".to_string(),
        "k" => "normal_k".to_string(),
        other => other.to_string(),
    }
}

impl Plugin for SurfaceGrid {
    type Config = SurfaceGridConfig;
    const NAME: &'static str = "surface-grid";
    const DESCRIPTION: &'static str = "Depth cloud to smooth surface mesh, ROI crop and a Sibson C1 surface grid of (point, normal) cells";

    fn new(config: Self::Config, _ctx: &Context) -> PluginResult<Self> {
        config.validate().map_err(to_plugin_error)?;
        Ok(Self { params: config })
    }
}

impl Registration for SurfaceGrid {
    fn register(&mut self, cloud: &[Vec3]) -> PluginResult<RegistrationResult> {
        register(cloud, &self.params).map_err(to_plugin_error)
    }
}

seebelow_sdk::export_plugins!(registration: SurfaceGrid);
