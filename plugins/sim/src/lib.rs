//! The simulated palpation bench: the embedded default that runs seebelow without hardware.
//!
//! One world ([`SimWorld`], plugin `sim-world`) holds a skin–fat–muscle phantom with rigid
//! tumors and the probe tip's state; the arm ([`SimRobot`], `sim-robot`), the load cell + IMU
//! ([`SimLoadCell`], `sim-loadcell`) and the depth camera ([`SimCamera`], `sim-camera`) share
//! it. Units are SI (m, N, s, rad). The model and its parameters are described in
//! `docs/simulator.md`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod camera;
pub mod config;
pub mod continuum;
pub mod loadcell;
pub mod meshio;
pub mod phantom;
pub mod robot;
pub mod tissue;
pub mod world;

pub use camera::SimCamera;
pub use config::{CameraConfig, LoadCellConfig, RobotConfig, WorldConfig};
pub use loadcell::SimLoadCell;
pub use robot::SimRobot;
pub use world::{SimState, SimWorld};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Random stream of the robot's wrench-estimate noise.
pub const STREAM_ROBOT: u64 = 1;
/// Random stream of the load cell's noise and dropouts.
pub const STREAM_LOADCELL: u64 = 2;
/// Random stream of the camera's noise, dropouts and outliers.
pub const STREAM_CAMERA: u64 = 3;

/// The seeded generator of one consumer: ChaCha8 from `seed`, on its own `stream`.
pub fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

seebelow_sdk::export_plugins!(
    world: SimWorld,
    robot: SimRobot,
    force_sensor: SimLoadCell,
    scene_source: SimCamera
);
