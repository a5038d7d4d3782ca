//! The simulated arm: a Cartesian point mass at the tip, orientation kinematic.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use seebelow_sdk::{
    CommandMode, Context, ModeSet, Plugin, PluginError, PluginResult, Pose, Robot, RobotCommand,
    RobotInfo, RobotState, Twist, Vec3, Wrench, fault,
};

use crate::config::RobotConfig;
use crate::world::{SimState, SimWorld, world_from};

/// The simulated Franka: wrench-, pose-, impedance- or hold-commanded Cartesian dynamics with
/// faults. In impedance mode its own controller updates `K·(target − p) − D·v + f_ff` at
/// `controller_hz` and holds it in between; orientation follows the target kinematically in
/// every mode (rotational stiffness is not modelled).
pub struct SimRobot {
    world: Arc<SimWorld>,
    cfg: RobotConfig,
    command: RobotCommand,
    hold: (Vector3<f64>, UnitQuaternion<f64>),
    fault: u32,
    rng: ChaCha8Rng,
    wrench_noise: (Vector3<f64>, Vector3<f64>),
    /// The impedance controller's force, held until its next update (N).
    held: Vector3<f64>,
}

fn check(key: &str, ok: bool, msg: impl Into<String>) -> PluginResult<()> {
    if ok {
        Ok(())
    } else {
        Err(PluginError::config(key, msg))
    }
}

impl SimRobot {
    fn validate(c: &RobotConfig) -> PluginResult<()> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        check("mass", pos(c.mass), "must be a finite mass > 0 kg")?;
        check("damping", nonneg(c.damping), "must be finite and ≥ 0 N·s/m")?;
        check("kp", nonneg(c.kp), "must be finite and ≥ 0 N/m")?;
        check("kd", nonneg(c.kd), "must be finite and ≥ 0 N·s/m")?;
        check(
            "max_angular_speed",
            pos(c.max_angular_speed),
            "must be > 0 rad/s",
        )?;
        check(
            "initial_position",
            c.initial_position.iter().all(|v| v.is_finite()),
            "must be finite",
        )?;
        check(
            "initial_rpy",
            c.initial_rpy.iter().all(|v| v.is_finite()),
            "must be finite",
        )?;
        check(
            "workspace_max",
            (0..3).all(|i| {
                c.workspace_min[i].is_finite()
                    && c.workspace_max[i].is_finite()
                    && c.workspace_min[i] < c.workspace_max[i]
            }),
            "every component must be finite and exceed workspace_min's",
        )?;
        check(
            "initial_position",
            (0..3).all(|i| {
                (c.workspace_min[i]..=c.workspace_max[i]).contains(&c.initial_position[i])
            }),
            "must lie inside the workspace box",
        )?;
        check("force_limit", pos(c.force_limit), "must be > 0 N")?;
        check("wrench_noise", nonneg(c.wrench_noise), "must be ≥ 0 N")?;
        check("torque_noise", nonneg(c.torque_noise), "must be ≥ 0 N·m")?;
        check("max_substeps", c.max_substeps >= 1, "must be ≥ 1")?;
        check(
            "flange_offset_m",
            c.flange_offset_m.iter().all(|v| v.is_finite()),
            "must be finite",
        )?;
        check(
            "controller_hz",
            c.controller_hz.is_finite() && (100.0..=100_000.0).contains(&c.controller_hz),
            "must be a rate in [100, 100 000] Hz",
        )?;
        Ok(())
    }

    /// The current fault bits.
    pub fn fault(&self) -> u32 {
        self.fault
    }

    fn trip(&mut self, bits: u32, s: &SimState) {
        if self.fault == fault::NONE {
            self.hold = (s.position, s.orientation);
        }
        self.fault |= bits;
    }

    /// The tip's offset from the reported end-effector frame, in the base frame (m).
    fn flange_to_tip(&self, q: &UnitQuaternion<f64>) -> Vector3<f64> {
        q * Vector3::from(self.cfg.flange_offset_m)
    }

    fn report(&self, s: &SimState) -> RobotState {
        let r = self.flange_to_tip(&s.orientation);
        RobotState {
            t: s.t,
            pose: Pose {
                position: Vec3::from(s.position - r),
                orientation: s.orientation.into(),
            },
            twist: Twist {
                linear: Vec3::from(s.velocity - s.angular_velocity.cross(&r)),
                angular: Vec3::from(s.angular_velocity),
            },
            wrench_ext: Wrench {
                force: Vec3::from(s.contact.force + self.wrench_noise.0),
                torque: Vec3::from(self.wrench_noise.1),
            },
            fault: self.fault,
        }
    }

    /// The control force (N) at (p, v) and the stiffness/damping it adds.
    #[inline]
    fn control_force(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, f64, f64) {
        let c = &self.cfg;
        let target = |t: Vector3<f64>| (c.kp * (t - p) - c.kd * v, c.kp, c.kd);
        if self.fault != fault::NONE {
            return target(self.hold.0);
        }
        match self.command.mode {
            CommandMode::Wrench => (self.command.wrench.force.na(), 0.0, 0.0),
            CommandMode::Impedance => (self.held, 0.0, 0.0),
            CommandMode::Pose => target(self.command.target.position.na()),
            CommandMode::Hold => target(self.hold.0),
        }
    }
}

impl SimRobot {
    /// The impedance law at the state: `K·(target − p) − D·v + f_ff`, with `D = 2ζ·√(K·m)`
    /// when the command gives a damping ratio ζ (N).
    fn impedance_force(&self, s: &SimState) -> Vector3<f64> {
        let c = &self.command;
        let k = c.impedance.stiffness_n_per_m.na();
        let d = match c.impedance.damping_ratio {
            z if z > 0.0 => k.map(|k| 2.0 * z * (k * self.cfg.mass).sqrt()),
            _ => c.impedance.damping_n_s_per_m.na(),
        };
        k.component_mul(&(c.target.position.na() - s.position)) - d.component_mul(&s.velocity)
            + c.wrench.force.na()
    }

    /// Advances by `dt` (s): contact dynamics, orientation, faults, the next noise draw.
    fn advance(&mut self, dt: f64) -> PluginResult<RobotState> {
        let phantom = self.world.phantom();
        let mut guard = self.world.lock()?;
        let mut s = *guard;
        if self.command.mode == CommandMode::Impedance {
            self.held = self.impedance_force(&s);
        }
        let m = self.cfg.mass;
        let b = self.cfg.damping;
        let h_min = dt / self.cfg.max_substeps as f64;
        let mut remaining = dt;
        let mut contact = s.contact;
        let tissue_damping = self.world.config().tissue.damping;
        // Stable sub-step for stiffness k and damping c: semi-implicit Euler needs h·ω < 2 and
        // h·c/m < 2; keep a wide margin.
        let stable = |k: f64, c: f64| {
            let h_k = if k > 0.0 {
                0.3 / (k / m).sqrt()
            } else {
                f64::INFINITY
            };
            let h_c = if c > 0.0 { 0.5 * m / c } else { f64::INFINITY };
            h_k.min(h_c)
        };
        while remaining > 1e-12 {
            let (fc, k_ctrl, b_ctrl) = self.control_force(&s.position, &s.velocity);
            let c_tot = |c: &crate::phantom::Contact| {
                b + b_ctrl + phantom_damping(c.indentation, tissue_damping) + c.friction_damping
            };
            let mut h = stable(k_ctrl + contact.stiffness.max(0.0), c_tot(&contact));
            // Near or in contact, move at most 20 µm per sub-step so that stiffening is seen.
            let speed = s.velocity.norm();
            if contact.indentation > -2e-3 && speed > 0.0 {
                h = h.min(2e-5 / speed);
            }
            h = h.max(h_min).min(remaining);
            let force = fc + contact.force - b * s.velocity;
            loop {
                let v1 = s.velocity + force * (h / m);
                let p1 = s.position + v1 * h;
                // The viscoelastic state advances from the last accepted contact only.
                let c1 = phantom.contact_step(&p1, &v1, &contact, h);
                let h_new = stable(k_ctrl + c1.stiffness.max(0.0), c_tot(&c1));
                // Reject a step that lands where the tissue is much stiffer than assumed.
                if h_new >= 0.7 * h || h <= h_min * (1.0 + 1e-9) {
                    s.velocity = v1;
                    s.position = p1;
                    contact = c1;
                    remaining -= h;
                    break;
                }
                h = h_new.max(h_min).min(remaining);
            }
        }
        // Orientation: rate-limited slerp toward the target.
        let target = if self.fault != fault::NONE || self.command.mode == CommandMode::Hold {
            self.hold.1
        } else {
            self.command.target.orientation.na()
        };
        let delta = target * s.orientation.inverse();
        let angle = delta.angle();
        let max_step = self.cfg.max_angular_speed * dt;
        if angle > 1e-12 {
            let frac = (max_step / angle).min(1.0);
            let next = s.orientation.slerp(&target, frac);
            let turned = (next * s.orientation.inverse()).scaled_axis();
            s.angular_velocity = turned / dt;
            s.orientation = next;
        } else {
            s.angular_velocity = Vector3::zeros();
        }
        s.t += dt;
        s.contact = contact;
        *guard = s;
        drop(guard);

        if contact.force.norm() > self.cfg.force_limit {
            self.trip(fault::FORCE_LIMIT, &s);
        }
        let inside = (0..3).all(|i| {
            (self.cfg.workspace_min[i]..=self.cfg.workspace_max[i]).contains(&s.position[i])
        });
        if !inside || !s.position.iter().all(|v| v.is_finite()) {
            self.trip(fault::WORKSPACE, &s);
        }
        let sf = self.cfg.wrench_noise;
        let st = self.cfg.torque_noise;
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        self.wrench_noise = (
            Vector3::new(n(), n(), n()) * sf,
            Vector3::new(n(), n(), n()) * st,
        );
        Ok(self.report(&s))
    }
}

impl Plugin for SimRobot {
    type Config = RobotConfig;
    const NAME: &'static str = "sim-robot";
    const DESCRIPTION: &'static str = "Simulated Cartesian arm (Franka-like) with wrench, pose, impedance and hold modes, in the sim world";

    fn new(cfg: RobotConfig, ctx: &Context) -> PluginResult<Self> {
        Self::validate(&cfg)?;
        let world = world_from(ctx, Self::NAME)?;
        let position = Vector3::from(cfg.initial_position);
        let [r, p, y] = cfg.initial_rpy;
        let orientation = UnitQuaternion::from_euler_angles(r, p, y);
        world.set_tip(position, orientation)?;
        {
            let mut s = world.lock()?;
            s.t = 0.0;
        }
        Ok(Self {
            world,
            command: RobotCommand::hold(),
            hold: (position, orientation),
            fault: fault::NONE,
            rng: crate::rng(ctx.seed, crate::STREAM_ROBOT),
            wrench_noise: (Vector3::zeros(), Vector3::zeros()),
            held: Vector3::zeros(),
            cfg,
        })
    }
}

impl Robot for SimRobot {
    fn info(&self) -> RobotInfo {
        RobotInfo {
            rate_hz: self.cfg.controller_hz,
            modes: ModeSet::of(&CommandMode::ALL),
            simulated: 1,
            blocking_step: 0,
        }
    }

    fn state(&mut self) -> PluginResult<RobotState> {
        let s = self.world.snapshot()?;
        Ok(self.report(&s))
    }

    fn command(&mut self, command: &RobotCommand) -> PluginResult<()> {
        let s = self.world.snapshot()?;
        let q = command.target.orientation;
        let qn = (q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
        if !command.is_finite() || (command.mode != CommandMode::Hold && qn < 1e-9) {
            self.trip(fault::BAD_COMMAND, &s);
            return Ok(());
        }
        if self.fault != fault::NONE {
            return Ok(());
        }
        if command.mode == CommandMode::Hold && self.command.mode != CommandMode::Hold {
            self.hold = (s.position, s.orientation);
        }
        self.command = *command;
        // Targets name the end-effector frame; the simulation integrates the tip.
        let r = self.flange_to_tip(&command.target.orientation.na());
        self.command.target.position = Vec3::from(command.target.position.na() + r);
        Ok(())
    }

    fn step(&mut self, dt: f64) -> PluginResult<RobotState> {
        if !(dt.is_finite() && dt > 0.0 && dt <= 1.0) {
            return Err(PluginError::input(format!(
                "step: dt must lie in (0, 1] s, got {dt}"
            )));
        }
        // The impedance controller updates at its own rate; the other modes are integrated
        // over the whole step.
        let updates = match self.command.mode {
            CommandMode::Impedance => ((dt * self.cfg.controller_hz).round() as u32).max(1),
            _ => 1,
        };
        let mut state = self.advance(dt / updates as f64)?;
        for _ in 1..updates {
            state = self.advance(dt / updates as f64)?;
        }
        Ok(state)
    }
}

/// The phantom's normal damping at an indentation (N·s/m), as the contact model applies it.
#[inline]
fn phantom_damping(indentation: f64, damping: f64) -> f64 {
    if indentation <= 0.0 {
        0.0
    } else {
        damping * (indentation / 1e-3).min(1.0)
    }
}
