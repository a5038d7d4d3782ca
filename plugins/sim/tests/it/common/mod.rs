//! Helpers shared by the simulator's integration tests.
#![allow(dead_code)]

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use seebelow_plugin_sim::{SimWorld, WorldConfig};
use seebelow_sdk::{Context, Plugin};

/// A world from a config, seeded.
pub fn world(cfg: WorldConfig, seed: u64) -> Arc<SimWorld> {
    Arc::new(SimWorld::new(cfg, &Context::new(seed, 0)).expect("world"))
}

/// A context carrying `world`.
pub fn ctx(world: &Arc<SimWorld>, seed: u64) -> Context {
    Context::new(seed, 0).with_world(world.clone())
}

/// The probe pointing straight down (tool z = −base z).
pub fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
}

/// Compressive force f_z (N) along the probe, for a vertical probe: the contact force's
/// base-z component.
pub fn fz_at(world: &SimWorld, p: Vector3<f64>) -> f64 {
    world.phantom().contact(&p, &Vector3::zeros(), 0.0).force.z
}

/// Indentation (m) from first contact at which a vertical probe above base (x, y) first
/// reaches `force` (N), by 0.01 mm steps; `None` if not within `max` (m).
pub fn depth_for_force(world: &SimWorld, x: f64, y: f64, force: f64, max: f64) -> Option<f64> {
    let (surf, _) = world.phantom().surface_at(x, y)?;
    let z_contact = surf.z + world.phantom().tip_radius();
    let step = 1e-5;
    let n = (max / step).ceil() as usize;
    (0..=n)
        .map(|i| i as f64 * step)
        .find(|d| fz_at(world, Vector3::new(x, y, z_contact - d)) >= force)
}
