//! Geometry for seebelow: point clouds, PLY I/O, meshes, registration and evaluation.
//!
//! Units are SI throughout: positions and lengths in metres, angles in radians. Public APIs
//! take and return [`seebelow_sdk::Vec3`] in the robot's base frame unless a name says
//! otherwise.
//!
//! * [`io`]: PLY point clouds, meshes and grids (read and write), STL meshes (read).
//! * [`cloud`]: voxel down-sampling, statistical outlier removal, k-NN normals and local
//!   quadratic surface fits.
//! * [`mesh`]: 2.5D Delaunay surface meshing with edge and tilt filters, Laplacian/Taubin
//!   smoothing.
//! * [`roi`]: the surgeon's oriented box and mesh cropping.
//! * [`grid`]: the uniform (u, v) surface grid interpolated with Sibson's C1 natural-neighbour
//!   scheme.
//! * [`sample`]: seeded area-weighted sampling of mesh surfaces.
//! * [`eval`]: F-score, Chamfer distance and centroid error of a reconstruction against the
//!   ground truth, in the world frame and centred.
//! * [`pipeline`]: the whole registration stage, cloud to [`seebelow_sdk::RegistrationResult`].
//! * [`synth`]: analytic surfaces and a depth-camera model for tests and benchmarks.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod cloud;
pub mod error;
pub mod eval;
pub mod grid;
pub mod io;
pub mod mesh;
pub mod pipeline;
pub mod roi;
pub mod sample;
pub mod synth;

pub use error::{GeometryError, Result};
pub use grid::GridExt;
pub use mesh::SurfaceMesh;
pub use pipeline::{RegistrationParams, RoiParams, register};
pub use roi::OrientedBox;
