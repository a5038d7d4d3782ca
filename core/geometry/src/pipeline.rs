//! The registration stage end to end: depth-camera cloud → cleaned cloud → smooth surface
//! mesh → ROI crop → surface grid.
//!
//! Every length is in metres and every angle in radians.

use seebelow_sdk::{Quat, RegistrationResult, Vec3};
use serde::{Deserialize, Serialize};

use crate::cloud::{
    KnnGraph, Orientation, column_downsample, fit_local_surfaces, fit_plane, statistical_inliers,
    validate_cloud,
};
use crate::error::{GeometryError, Result};
use crate::grid::{GridParams, build_grid};
use crate::mesh::{MeshParams, SurfaceMesh, taubin_smooth, triangulate_height_field};
use crate::roi::{CropMode, OrientedBox, crop_mesh};

/// How triangles are kept when the mesh is cropped to the ROI.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CropRule {
    /// All three vertices inside the box.
    #[default]
    AllVertices,
    /// The centroid inside the box.
    Centroid,
}

/// The surgeon's region of interest: a box by centre, half-extents and rotation, or by its
/// eight corners.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoiParams {
    /// Box centre (m, base frame).
    pub center: [f64; 3],
    /// Half-extents along the box axes (m).
    pub half_extents: [f64; 3],
    /// Box rotation as roll, pitch, yaw (rad, ZYX).
    pub rpy: [f64; 3],
    /// Box rotation as a quaternion `[w, x, y, z]`, instead of `rpy`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quaternion: Option<[f64; 4]>,
    /// The eight corner points (m), instead of centre, half-extents and rotation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corners: Option<Vec<[f64; 3]>>,
}

impl Default for RoiParams {
    fn default() -> Self {
        Self {
            center: [0.0, 0.0, 0.0],
            half_extents: [0.03, 0.03, 0.1],
            rpy: [0.0, 0.0, 0.0],
            quaternion: None,
            corners: None,
        }
    }
}

impl RoiParams {
    /// The oriented box these parameters describe.
    pub fn to_box(&self) -> Result<OrientedBox> {
        let d = RoiParams::default();
        if let Some(corners) = &self.corners {
            if self.center != d.center
                || self.half_extents != d.half_extents
                || self.rpy != d.rpy
                || self.quaternion.is_some()
            {
                return Err(GeometryError::param(
                    "roi.corners",
                    "corners with center/half_extents/rpy/quaternion",
                    "give either the eight corners or center, half_extents and a rotation",
                ));
            }
            let pts: Vec<Vec3> = corners.iter().map(|&c| Vec3::from(c)).collect();
            return OrientedBox::from_corners(&pts);
        }
        let center = Vec3::from(self.center);
        let half = Vec3::from(self.half_extents);
        match self.quaternion {
            Some(q) => {
                if self.rpy != d.rpy {
                    return Err(GeometryError::param(
                        "roi.quaternion",
                        "quaternion with rpy",
                        "give the rotation as rpy or as quaternion, not both",
                    ));
                }
                OrientedBox::new(
                    center,
                    half,
                    Quat {
                        w: q[0],
                        x: q[1],
                        y: q[2],
                        z: q[3],
                    },
                )
            }
            None => OrientedBox::from_rpy(center, half, Vec3::from(self.rpy)),
        }
    }
}

/// Every parameter of the registration stage, with documented defaults (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationParams {
    /// Column edge for down-sampling in the scan's best-fit plane (m); 0 disables
    /// down-sampling. Default 1 mm.
    pub voxel_size: f64,
    /// Points of a column farther than this from its median height are dropped before
    /// averaging (m): the flying-pixel gate. Default 3 mm.
    pub depth_tolerance: f64,
    /// Neighbours for statistical outlier removal; 0 disables it. Default 16.
    pub outlier_k: usize,
    /// A point is an outlier when its mean neighbour distance exceeds the cloud's mean by
    /// this many standard deviations. Default 2.
    pub outlier_std_ratio: f64,
    /// Neighbours of the local PCA + quadratic fit that smooths points and gives normals.
    /// Default 64.
    pub normal_k: usize,
    /// The outward direction (base frame): normals and the grid's z axis point along it.
    /// Default up, `[0, 0, 1]`.
    pub outward: [f64; 3],
    /// Mesh triangles with a longer edge are dropped (m). Default 5 mm.
    pub max_edge_length: f64,
    /// Mesh triangles tilted more than this from the scan's best-fit plane are dropped (rad).
    /// Default 1.4 (≈ 80°).
    pub max_tilt: f64,
    /// Taubin smoothing iterations on the mesh after the local fits; 0 (default) keeps the
    /// fitted surface, which is already smooth.
    pub smoothing_iterations: u32,
    /// Taubin shrink factor λ. Default 0.5.
    pub taubin_lambda: f64,
    /// Taubin inflate factor μ (< −λ). Default −0.53.
    pub taubin_mu: f64,
    /// Which triangles the ROI crop keeps. Default `all_vertices`.
    pub crop: CropRule,
    /// Grid spacing along the plane frame's x axis (m). Default 2 mm.
    pub dx: f64,
    /// Grid spacing along the plane frame's y axis (m). Default 2 mm.
    pub dy: f64,
    /// The region of interest. Default a 60 × 60 × 200 mm box centred at the origin.
    pub roi: RoiParams,
}

impl Default for RegistrationParams {
    fn default() -> Self {
        Self {
            voxel_size: 0.001,
            depth_tolerance: 0.003,
            outlier_k: 16,
            outlier_std_ratio: 2.0,
            normal_k: 64,
            outward: [0.0, 0.0, 1.0],
            max_edge_length: 0.005,
            max_tilt: 1.4,
            smoothing_iterations: 0,
            taubin_lambda: 0.5,
            taubin_mu: -0.53,
            crop: CropRule::AllVertices,
            dx: 0.002,
            dy: 0.002,
            roi: RoiParams::default(),
        }
    }
}

impl RegistrationParams {
    /// Checks every parameter's range (the data-independent part of validation).
    pub fn validate(&self) -> Result<OrientedBox> {
        let finite_nonneg = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(GeometryError::param(
                    name,
                    v,
                    "must be a finite number >= 0",
                ))
            }
        };
        finite_nonneg("voxel_size", self.voxel_size)?;
        if self.depth_tolerance.is_nan() || self.depth_tolerance <= 0.0 {
            return Err(GeometryError::param(
                "depth_tolerance",
                self.depth_tolerance,
                "must be a number > 0",
            ));
        }
        if self.outlier_k > 0
            && !(self.outlier_std_ratio.is_finite() && self.outlier_std_ratio > 0.0)
        {
            return Err(GeometryError::param(
                "outlier_std_ratio",
                self.outlier_std_ratio,
                "must be a finite number > 0",
            ));
        }
        if self.normal_k < 3 {
            return Err(GeometryError::param(
                "normal_k",
                self.normal_k,
                "must be at least 3",
            ));
        }
        let o = Vec3::from(self.outward);
        if !(o.is_finite() && o.norm() > 0.0) {
            return Err(GeometryError::param(
                "outward",
                format!("{:?}", self.outward),
                "must be a finite non-zero vector",
            ));
        }
        for (name, v) in [("dx", self.dx), ("dy", self.dy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(GeometryError::param(
                    name,
                    v,
                    "grid spacing must be a finite number > 0",
                ));
            }
        }
        if !(self.max_edge_length.is_finite() && self.max_edge_length > 0.0) {
            return Err(GeometryError::param(
                "max_edge_length",
                self.max_edge_length,
                "must be a finite number > 0",
            ));
        }
        if !(self.max_tilt.is_finite() && self.max_tilt > 0.0) {
            return Err(GeometryError::param(
                "max_tilt",
                self.max_tilt,
                "must be a finite angle > 0",
            ));
        }
        let roi = self.roi.to_box()?;
        // Resource bound before any work: the grid lies in the ROI box, so no extent of it is
        // longer than the box's diagonal.
        let diagonal = 2.0 * roi.half_extents.norm();
        let cells = (diagonal / self.dx + 1.0) * (diagonal / self.dy + 1.0);
        if cells > crate::grid::MAX_CELLS as f64 {
            return Err(GeometryError::param(
                "dx, dy",
                format!("{} m x {} m", self.dx, self.dy),
                format!(
                    "too fine for the ROI (box diagonal {diagonal:.4} m): up to {cells:.3e} cells, more than the {} allowed",
                    crate::grid::MAX_CELLS
                ),
            ));
        }
        Ok(roi)
    }

    fn orientation(&self) -> Orientation {
        Orientation::Along(Vec3::from(self.outward))
    }
}

/// The registration result plus the intermediate surfaces with their vertex normals.
#[derive(Clone, Debug, PartialEq)]
pub struct Registered {
    /// What the registration plugin returns.
    pub result: RegistrationResult,
    /// The smooth surface mesh of the whole scan, with vertex normals.
    pub surface: SurfaceMesh,
    /// The mesh cropped to the ROI, with vertex normals.
    pub roi_surface: SurfaceMesh,
    /// The ROI box used.
    pub roi: OrientedBox,
    /// Points left after down-sampling.
    pub downsampled_points: usize,
    /// Points left after outlier removal.
    pub inlier_points: usize,
}

/// Runs the whole registration stage on a cloud (base frame, m).
pub fn register(cloud: &[Vec3], params: &RegistrationParams) -> Result<RegistrationResult> {
    register_detailed(cloud, params).map(|r| r.result)
}

/// Runs the whole registration stage and keeps the intermediate surfaces.
pub fn register_detailed(cloud: &[Vec3], params: &RegistrationParams) -> Result<Registered> {
    let roi = params.validate()?;
    validate_cloud(cloud)?;
    if !cloud.iter().any(|p| roi.contains(*p)) {
        return Err(GeometryError::EmptyRoi { what: "points" });
    }
    // Reject coincident or collinear scans before any neighbourhood work.
    fit_plane(cloud, "registration")?;
    let points = if params.voxel_size > 0.0 {
        column_downsample(cloud, params.voxel_size, params.depth_tolerance)?
    } else {
        cloud.to_vec()
    };
    let downsampled_points = points.len();
    let orientation = params.orientation();
    let k_graph = params.normal_k.max(params.outlier_k + 1);
    let graph = KnnGraph::build(&points, k_graph)?;
    let mask = if params.outlier_k > 0 {
        Some(statistical_inliers(
            &graph,
            params.outlier_k,
            params.outlier_std_ratio,
        )?)
    } else {
        None
    };
    let fitted = fit_local_surfaces(
        &points,
        &graph,
        mask.as_deref(),
        params.normal_k,
        orientation,
    )?;
    let inlier_points = fitted.len();
    let smoothed: Vec<Vec3> = fitted.iter().map(|s| s.point).collect();
    let normals: Vec<Vec3> = fitted.iter().map(|s| s.normal).collect();
    let mut surface = triangulate_height_field(
        &smoothed,
        Some(&normals),
        &MeshParams {
            max_edge_length: params.max_edge_length,
            max_tilt: params.max_tilt,
            orientation,
        },
    )?;
    if params.smoothing_iterations > 0 {
        taubin_smooth(
            &mut surface,
            params.smoothing_iterations,
            params.taubin_lambda,
            params.taubin_mu,
        )?;
    }
    let mode = match params.crop {
        CropRule::AllVertices => CropMode::AllVertices,
        CropRule::Centroid => CropMode::Centroid,
    };
    let roi_surface = crop_mesh(&surface, &roi, mode)?;
    let grid = build_grid(
        &roi_surface,
        &roi,
        &GridParams {
            dx: params.dx,
            dy: params.dy,
            orientation,
        },
    )?;
    Ok(Registered {
        result: RegistrationResult {
            grid,
            surface_mesh: surface.to_mesh(),
            roi_mesh: roi_surface.to_mesh(),
        },
        surface,
        roi_surface,
        roi,
        downsampled_points,
        inlier_points,
    })
}
