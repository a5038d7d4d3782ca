//! The shared simulated world: the phantom plus the tip's state, behind a mutex.

use std::sync::{Mutex, MutexGuard};

use nalgebra::{UnitQuaternion, Vector3};
use seebelow_sdk::{Context, Mesh, Plugin, PluginError, PluginResult, World};

use crate::config::WorldConfig;
use crate::phantom::{Contact, Phantom};

/// The mutable part of the world: time and the tip's motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimState {
    /// Simulated time (s).
    pub t: f64,
    /// Tip-centre position, base frame (m).
    pub position: Vector3<f64>,
    /// Tool orientation (tool → base).
    pub orientation: UnitQuaternion<f64>,
    /// Tip linear velocity, base frame (m/s).
    pub velocity: Vector3<f64>,
    /// Tool angular velocity, base frame (rad/s).
    pub angular_velocity: Vector3<f64>,
    /// The contact at the current position and velocity.
    pub contact: Contact,
}

impl Default for SimState {
    fn default() -> Self {
        Self {
            t: 0.0,
            position: Vector3::new(0.5, 0.0, 0.1),
            orientation: UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            contact: Contact::default(),
        }
    }
}

/// The simulated bench shared by the robot, load cell and camera of one trial.
pub struct SimWorld {
    config: WorldConfig,
    phantom: Phantom,
    ground_truth: Mesh,
    seed: u64,
    state: Mutex<SimState>,
}

impl std::fmt::Debug for SimWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimWorld")
            .field("seed", &self.seed)
            .finish_non_exhaustive()
    }
}

impl SimWorld {
    /// The world's config.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The phantom (geometry and contact model).
    pub fn phantom(&self) -> &Phantom {
        &self.phantom
    }

    /// The seed the world was created with.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Locks the mutable state.
    pub fn lock(&self) -> PluginResult<MutexGuard<'_, SimState>> {
        self.state
            .lock()
            .map_err(|_| PluginError::new("sim-world: state poisoned by an earlier panic"))
    }

    /// A copy of the current state.
    pub fn snapshot(&self) -> PluginResult<SimState> {
        Ok(*self.lock()?)
    }

    /// Places the tip at rest at `position` (m, base frame) with `orientation` (tests, tools).
    pub fn set_tip(
        &self,
        position: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
    ) -> PluginResult<()> {
        let mut s = self.lock()?;
        s.position = position;
        s.orientation = orientation;
        s.velocity = Vector3::zeros();
        s.angular_velocity = Vector3::zeros();
        s.contact = self
            .phantom
            .contact(&position, &s.velocity, s.contact.column_force);
        Ok(())
    }
}

impl Plugin for SimWorld {
    type Config = WorldConfig;
    const NAME: &'static str = "sim-world";
    const DESCRIPTION: &'static str =
        "Simulated skin–fat–muscle phantom with rigid tumors, shared by the other sim plugins";

    fn new(config: WorldConfig, ctx: &Context) -> PluginResult<Self> {
        let phantom = Phantom::build(&config)?;
        let ground_truth = phantom.ground_truth();
        let mut state = SimState::default();
        state.contact = phantom.contact(&state.position, &state.velocity, 0.0);
        Ok(Self {
            config,
            phantom,
            ground_truth,
            seed: ctx.seed,
            state: Mutex::new(state),
        })
    }
}

impl World for SimWorld {
    fn ground_truth(&self) -> PluginResult<Option<Mesh>> {
        Ok(Some(self.ground_truth.clone()))
    }
}

/// The world from a context, or a config error saying the `[world]` table is missing.
pub fn world_from(ctx: &Context, who: &str) -> PluginResult<std::sync::Arc<SimWorld>> {
    ctx.world::<SimWorld>().ok_or_else(|| {
        PluginError::config(
            "plugin",
            format!(
                "{who} needs the simulated world: add a `[world]` table with `plugin = \"sim-world\"` to the experiment"
            ),
        )
    })
}
