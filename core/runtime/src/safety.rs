//! The safety stage: every command from a strategy passes through it before the robot sees it.
//!
//! Rules, checked every control tick, in order:
//! 1. a robot fault, a measured force above `hard_force_limit_n` (or not finite), a
//!    force-sensor dropout longer than `sensor_timeout_s`, or the tip
//!    outside the workspace (the ROI box plus `workspace_margin_m`) unless it is already moving
//!    back and the command brings it back → retract at once;
//! 2. the watchdog: a strategy that takes longer than its tick budget ([`SafetyStage::watchdog_s`])
//!    to answer, fails, or produces a non-finite command → retract (the palpation is aborted);
//! 3. a commanded force above `max_command_force_n` (f_adm) is scaled down to it;
//! 4. tip speed: in wrench mode, above `max_speed_m_s` the part of the commanded force that
//!    would speed the tip up is removed and a braking force `−BRAKE_DAMPING·(|v| − limit)·v̂`
//!    added; in contact (measured force above [`CONTACT_FORCE_N`]) the same is done for the
//!    speed into the contact, against the measured reaction force, above [`PRESS_SPEED_M_S`]
//!    (the total stays within f_adm);
//! 5. a pose target outside the workspace is clamped into it; a pose target further than
//!    `max_speed · 50 ms` ahead of the tip is pulled in so the commanded motion respects the
//!    speed limit; in contact, a pose target leads the tip into the contact no further than the
//!    stiffest measured contact lets the force rise before f_adm, and not at all while the tip
//!    presses faster than the press speed;
//! 6. an impedance command's target goes through rule 5, then the force its spring can produce
//!    at the current tip position, `|K·(target − p) + f_ff|`, is bounded by f_adm (the target
//!    is pulled toward the tip and the feed-forward scaled), its translational damping by
//!    `f_adm / max_speed_m_s` and its damping ratio by 1; over the speed limits of rule 4 the
//!    spring and feed-forward lose their part along the motion (the damping brakes);
//! 7. in hover mode (`[safety] mode = "hover"`, `seebelow run --dry-run`) a tip closer than
//!    `hover_height_m` to the registered surface ends the palpation with a retract: the dry
//!    run for hardware, which never touches the tissue; a measured force over
//!    [`DRY_RUN_CONTACT_N`] there is a touch (`DryRunContact`), which retracts and stops the run.
//!
//! The arm's own estimate of the external force (`RobotState::wrench_ext`, independent of the
//! force sensor) over the hard limit retracts too (`ArmForceLimit`): a stuck or disconnected
//! sensor cannot hide a press the arm feels.
//!
//! Every intervention is recorded with its cause (the recorder writes them to `safety.jsonl`).

use seebelow_sdk::*;
use serde::Serialize;

use crate::validate::{Invalid, Validate, ceiling, positive_up_to, within};
use schemars::JsonSchema;
use serde::Deserialize;

/// Measured force (N) above which the tip counts as in contact for the speed limit.
pub const CONTACT_FORCE_N: f64 = 1.0;
/// The measured reaction force (base frame, N) and its norm when the tip is in contact: a
/// valid, finite sample above [`CONTACT_FORCE_N`].
fn in_contact(input: &ControlInput) -> Option<(nalgebra::Vector3<f64>, f64)> {
    let reaction = input.robot.pose.orientation.na() * input.force.force.na();
    let f = reaction.norm();
    (input.force.valid != 0 && f.is_finite() && f > CONTACT_FORCE_N).then_some((reaction, f))
}

/// Travel into a contact over which the safety stage measures the contact's stiffness (m).
const STIFFNESS_BASE_M: f64 = 1e-4;
/// Measured force (N) above which the dry run has touched something (ten times the noise of a
/// 0.03 N sensor): it is stopped with a retract and the run fails.
pub const DRY_RUN_CONTACT_N: f64 = 0.3;
/// Limit of the tip's speed into a contact, against the measured reaction force (m/s).
pub const PRESS_SPEED_M_S: f64 = 0.02;
/// Damping of the braking force applied above the speed limit (N·s/m).
pub const BRAKE_DAMPING: f64 = 200.0;
/// How far inside the workspace a retract's target is kept (m).
pub const RETRACT_INSET_M: f64 = 0.002;
/// Default wall-clock budget of one strategy tick (s), `[safety] watchdog_s`.
pub const DEFAULT_WATCHDOG_S: f64 = 0.25;

pub use seebelow_records::safety::Cause;

/// One intervention.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SafetyEvent {
    /// Time (s).
    pub t: f64,
    /// What happened.
    #[serde(flatten)]
    pub cause: Cause,
}

/// An axis-aligned box in the base frame (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Workspace {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Workspace {
    /// True when `p` lies inside.
    pub fn contains(&self, p: &Vec3) -> bool {
        p.x >= self.min.x
            && p.x <= self.max.x
            && p.y >= self.min.y
            && p.y <= self.max.y
            && p.z >= self.min.z
            && p.z <= self.max.z
    }
    /// The closest point inside.
    pub fn clamp(&self, p: &Vec3) -> Vec3 {
        // max/min, not clamp: never panics, and a NaN coordinate lands on the box.
        Vec3::new(
            p.x.max(self.min.x).min(self.max.x),
            p.y.max(self.min.y).min(self.max.y),
            p.z.max(self.min.z).min(self.max.z),
        )
    }
    /// The box shrunk by `inset` (m) on every side, never past its centre.
    pub fn inset(&self, inset: f64) -> Self {
        let shrink = |lo: f64, hi: f64| {
            let d = inset.max(0.0).min(0.5 * (hi - lo).max(0.0));
            (lo + d, hi - d)
        };
        let (x, y, z) = (
            shrink(self.min.x, self.max.x),
            shrink(self.min.y, self.max.y),
            shrink(self.min.z, self.max.z),
        );
        Self {
            min: Vec3::new(x.0, y.0, z.0),
            max: Vec3::new(x.1, y.1, z.1),
        }
    }
    /// The box around the grid's valid cells, grown by `margin` (m) and by `above` upward.
    pub fn around_grid(grid: &GridView<'_>, margin: f64, above: f64) -> Option<Self> {
        let mut it = grid.cells.iter().filter(|c| c.valid != 0).map(|c| c.point);
        let first = it.next()?;
        let (mut min, mut max) = (first, first);
        for p in it {
            min = Vec3::new(min.x.min(p.x), min.y.min(p.y), min.z.min(p.z));
            max = Vec3::new(max.x.max(p.x), max.y.max(p.y), max.z.max(p.z));
        }
        Some(Self {
            min: Vec3::new(min.x - margin, min.y - margin, min.z - margin),
            max: Vec3::new(max.x + margin, max.y + margin, max.z + margin + above),
        })
    }
}

/// What the stage decided for one tick.
#[derive(Clone, Debug, PartialEq)]
// Returned by value every control tick: boxing the command would allocate at 1 kHz.
#[allow(clippy::large_enum_variant)]
pub enum Verdict {
    /// Send this (possibly limited) command.
    Pass(RobotCommand),
    /// Stop the strategy and retract.
    Retract,
}

/// The safety stage's state for one trial.
pub struct SafetyStage {
    cfg: SafetySection,
    workspace: Option<Workspace>,
    surface: Option<Grid>,
    last_valid_force_t: Option<f64>,
    /// Wall-clock budget of one strategy tick (s); a slower answer retracts.
    pub watchdog_s: f64,
    /// Largest measured force (norm of valid samples) in the current palpation (N).
    pub max_measured_force: f64,
    /// Largest commanded force (norm, wrench mode, after filtering) in the current palpation (N).
    pub max_commanded_force: f64,
    /// Every intervention so far in the current palpation.
    pub events: Vec<SafetyEvent>,
    /// The last contact seen (tip position, measured force along its reaction, N) and the
    /// stiffest contact slope measured since the palpation began (N/m), for rule 5.
    contact: Option<(nalgebra::Vector3<f64>, f64)>,
    contact_stiffness: f64,
}

impl SafetyStage {
    /// A stage with limits from config and an optional workspace box; limits outside the
    /// runtime's ceilings (or NaN, ∞, ≤ 0) are refused, so no stage runs with a limit off.
    pub fn new(
        cfg: SafetySection,
        workspace: Option<Workspace>,
    ) -> Result<Self, crate::validate::Invalid> {
        cfg.validate()?;
        if let Some(ws) = &workspace
            && !(ws
                .min
                .na()
                .iter()
                .chain(ws.max.na().iter())
                .all(|v| v.is_finite())
                && ws.min.x <= ws.max.x
                && ws.min.y <= ws.max.y
                && ws.min.z <= ws.max.z)
        {
            return Err(crate::validate::Invalid {
                key: "workspace_margin_m",
                message: format!("the workspace box {ws:?} is empty or not finite"),
            });
        }
        Ok(Self {
            watchdog_s: cfg.watchdog_s,
            cfg,
            workspace,
            surface: None,
            last_valid_force_t: None,
            max_measured_force: 0.0,
            max_commanded_force: 0.0,
            events: Vec::new(),
            contact: None,
            contact_stiffness: 0.0,
        })
    }

    /// The admissible force (N).
    pub fn max_command_force(&self) -> f64 {
        self.cfg.max_command_force_n
    }

    /// The retract distance (m).
    pub fn retract_distance(&self) -> f64 {
        self.cfg.retract_distance_m
    }

    /// The speed limit away from contact (m/s).
    pub fn max_speed(&self) -> f64 {
        self.cfg.max_speed_m_s
    }

    /// The workspace box, if any.
    pub fn workspace(&self) -> Option<Workspace> {
        self.workspace
    }

    /// The same stage knowing the registered surface (needed by hover mode).
    pub fn with_surface(mut self, grid: Grid) -> Self {
        self.surface = Some(grid);
        self
    }

    /// True in hover mode (the dry run).
    pub fn hovering(&self) -> bool {
        self.cfg.mode == SafetyMode::Hover
    }

    /// The tip's height above the registered surface (m): along the normal of the valid cell
    /// nearest to the tip in the grid's plane; `None` without a surface.
    pub fn height_above_surface(&self, p: &Vec3) -> Option<f64> {
        let grid = self.surface.as_ref()?;
        let info = &grid.info;
        let frame = info.frame.orientation.na();
        let local = frame.inverse() * (p.na() - info.frame.position.na());
        let (du, dv) = (local.x / info.dx, local.y / info.dy);
        let fits = |x: f64, n: u32| x.is_finite() && x >= -0.5 && x < n as f64 - 0.5;
        let direct = (fits(du, info.nu) && fits(dv, info.nv))
            .then(|| info.index(du.round() as u32, dv.round() as u32))
            .flatten()
            .and_then(|i| grid.cells.get(i as usize))
            .filter(|c| c.valid != 0);
        let cell = direct.or_else(|| {
            grid.cells.iter().filter(|c| c.valid != 0).min_by(|a, b| {
                let d = |c: &GridCell| {
                    let (x, y) = (c.u as f64 - du, c.v as f64 - dv);
                    x * x + y * y
                };
                d(a).total_cmp(&d(b))
            })
        })?;
        Some((p.na() - cell.point.na()).dot(&cell.normal.na()))
    }

    /// Hover mode's rules: the cause when the tip touched something (a measured force over
    /// [`DRY_RUN_CONTACT_N`]), or when it is closer to the surface than allowed.
    fn too_close(&self, input: &ControlInput) -> Option<Cause> {
        if !self.hovering() {
            return None;
        }
        let p = input.robot.pose.position;
        let f = input.force.force.norm();
        if input.force.valid != 0 && f > DRY_RUN_CONTACT_N {
            return Some(Cause::DryRunContact {
                position: [p.x, p.y, p.z],
                force_n: f,
                height_m: self.height_above_surface(&p),
            });
        }
        let height = self.height_above_surface(&p)?;
        (height.is_nan() || height < self.cfg.hover_height_m).then(|| Cause::Hover {
            position: [p.x, p.y, p.z],
            height_m: height,
            approach_speed_m_s: -input.robot.twist.linear.na().dot(&self.surface_normal()),
        })
    }

    /// The registered grid's plane normal (base z without a surface).
    fn surface_normal(&self) -> nalgebra::Vector3<f64> {
        self.surface
            .as_ref()
            .map_or(nalgebra::Vector3::z(), |g| g.info.frame.z_axis().na())
    }

    /// Clears per-palpation state.
    pub fn begin_palpation(&mut self, t: f64) {
        self.events.clear();
        self.last_valid_force_t = Some(t);
        self.max_measured_force = 0.0;
        self.max_commanded_force = 0.0;
        self.contact = None;
        self.contact_stiffness = 0.0;
    }

    /// Records an intervention.
    pub fn record(&mut self, t: f64, cause: Cause) {
        self.events.push(SafetyEvent { t, cause });
    }

    fn record_once(&mut self, t: f64, cause: Cause) {
        let same = self
            .events
            .last()
            .is_some_and(|e| std::mem::discriminant(&e.cause) == std::mem::discriminant(&cause));
        if !same {
            self.record(t, cause);
        }
    }

    /// Checks the measured state alone (run every tick, also while retracting).
    pub fn check_state(&mut self, input: &ControlInput) -> Option<Cause> {
        let t = input.t;
        if input.robot.fault != fault::NONE {
            return Some(Cause::RobotFault {
                code: input.robot.fault,
            });
        }
        if input.force.status != 0 {
            return Some(Cause::SensorFault {
                status: input.force.status,
            });
        }
        // A second, independent force check: the arm's own estimate (zero where it has none).
        let arm = input.robot.wrench_ext.force.na().norm();
        if arm.is_nan() || arm > self.cfg.hard_force_limit_n {
            return Some(Cause::ArmForceLimit { force_n: arm });
        }
        if input.force.valid != 0 {
            self.last_valid_force_t = Some(t);
            let f = input.force.force.norm();
            if f.is_finite() {
                self.max_measured_force = self.max_measured_force.max(f);
            }
            if f.is_nan() || f > self.cfg.hard_force_limit_n {
                return Some(Cause::ForceLimit { force_n: f });
            }
        } else if let Some(last) = self.last_valid_force_t
            && t - last > self.cfg.sensor_timeout_s
        {
            return Some(Cause::SensorDropout { seconds: t - last });
        }
        None
    }

    /// Filters one strategy command (no watchdog timing; see [`SafetyStage::filter_timed`]).
    pub fn filter(&mut self, command: &RobotCommand, input: &ControlInput) -> Verdict {
        self.filter_timed(command, input, 0.0)
    }

    /// Filters one strategy command that took `elapsed_s` of wall time to compute.
    pub fn filter_timed(
        &mut self,
        command: &RobotCommand,
        input: &ControlInput,
        elapsed_s: f64,
    ) -> Verdict {
        let cause = self
            .check_state(input)
            .or_else(|| self.too_close(input))
            .or_else(|| self.leaving_workspace(command, input))
            .or_else(|| (elapsed_s > self.watchdog_s).then_some(Cause::Watchdog { elapsed_s }))
            .or_else(|| (!command.is_finite()).then_some(Cause::NonFiniteCommand))
            .or_else(|| {
                let q = command.target.orientation;
                (command.mode != CommandMode::Hold && !q.is_unit())
                    .then(|| Cause::NonUnitOrientation { norm: q.norm() })
            });
        if let Some(cause) = cause {
            self.record(input.t, cause);
            return Verdict::Retract;
        }
        let mut cmd = *command;
        match cmd.mode {
            CommandMode::Wrench => {
                let f = self.limit_wrench(cmd.wrench.force.na(), input);
                cmd.wrench.force = Vec3::from(f);
                self.max_commanded_force = self.max_commanded_force.max(f.norm());
            }
            CommandMode::Pose => {
                self.limit_pose(&mut cmd, input);
                self.limit_pose_in_contact(&mut cmd, input);
            }
            CommandMode::Impedance => self.limit_impedance(&mut cmd, input),
            CommandMode::Hold => {}
        }
        Verdict::Pass(cmd)
    }

    /// Outside the workspace only a command that brings the tip back passes: the cause when
    /// this one does not.
    fn leaving_workspace(&self, command: &RobotCommand, input: &ControlInput) -> Option<Cause> {
        let p = input.robot.pose.position;
        let ws = self.workspace.as_ref().filter(|ws| !ws.contains(&p))?;
        let inward = ws.clamp(&p).na() - p.na();
        let moving_out = input.robot.twist.linear.na().dot(&inward) < 0.0;
        let returns = match command.mode {
            CommandMode::Wrench => command.wrench.force.na().dot(&inward) > 0.0,
            // Targets are clamped into the workspace (rules 5 and 6).
            CommandMode::Pose | CommandMode::Impedance => true,
            CommandMode::Hold => false,
        };
        (moving_out || !returns).then_some(Cause::Workspace {
            position: [p.x, p.y, p.z],
        })
    }

    /// A wrench command's force within f_adm and the speed limits (rules 3 and 4).
    fn limit_wrench(
        &mut self,
        mut f: nalgebra::Vector3<f64>,
        input: &ControlInput,
    ) -> nalgebra::Vector3<f64> {
        let limit = self.cfg.max_command_force_n;
        let commanded = f.norm();
        if commanded > limit {
            f *= limit / commanded;
            let commanded_n = commanded;
            self.record(input.t, Cause::ForceClamped { commanded_n });
        }
        let v = input.robot.twist.linear.na();
        let speed = v.norm();
        let v_lim = self.cfg.max_speed_m_s;
        if speed > v_lim {
            let dir = v / speed;
            f += dir * (-f.dot(&dir).max(0.0) - BRAKE_DAMPING * (speed - v_lim));
            self.record_once(
                input.t,
                Cause::SpeedLimited {
                    speed_m_s: speed,
                    limit_m_s: v_lim,
                },
            );
        }
        // In contact, the speed into the contact (against the measured reaction force) is
        // limited much more, so that the tip cannot hit a stiff inclusion hard.
        if let Some((reaction, fr)) = in_contact(input) {
            let out = reaction / fr;
            let pressing = -v.dot(&out);
            if pressing > PRESS_SPEED_M_S {
                f += out * ((-f.dot(&out)).max(0.0) + BRAKE_DAMPING * (pressing - PRESS_SPEED_M_S));
                self.record_once(
                    input.t,
                    Cause::SpeedLimited {
                        speed_m_s: pressing,
                        limit_m_s: PRESS_SPEED_M_S,
                    },
                );
            }
        }
        let n = f.norm();
        if n > limit {
            f *= limit / n;
        }
        f
    }

    /// A pose target inside the workspace and within the speed limit's reach (rule 5).
    fn limit_pose(&mut self, cmd: &mut RobotCommand, input: &ControlInput) {
        let mut target = cmd.target.position;
        if let Some(ws) = &self.workspace {
            target = ws.clamp(&target);
        }
        let p = input.robot.pose.position.na();
        let d = target.na() - p;
        // A pose target within `max_speed · τ` (τ = 50 ms, a typical servo horizon) keeps the
        // robot's own controller under the speed limit.
        let reach = self.cfg.max_speed_m_s * 0.05;
        if d.norm() > reach {
            target = Vec3::from(p + d * (reach / d.norm()));
        }
        if target != cmd.target.position {
            cmd.target.position = target;
            self.record_once(input.t, Cause::TargetLimited);
        }
    }

    /// In contact, a pose target's push into the contact: the robot's own position loop would
    /// drive the tip there whatever it costs, so the target may lie at most as far past the tip,
    /// along the reaction, as the stiffest contact measured this palpation lets it go before
    /// f_adm, and never more than the press speed's reach (`PRESS_SPEED_M_S` × 50 ms); none
    /// while the tip already presses faster than that (rule 5).
    fn limit_pose_in_contact(&mut self, cmd: &mut RobotCommand, input: &ControlInput) {
        let p = input.robot.pose.position.na();
        let Some((reaction, f)) = in_contact(input) else {
            self.contact = None;
            return;
        };
        let into = -reaction / f;
        // The slope over at least STIFFNESS_BASE_M of travel into the contact, so that the
        // sensor's noise does not pass for stiffness.
        match self.contact {
            Some((q, g)) => {
                let ds = (p - q).dot(&into);
                if ds >= STIFFNESS_BASE_M {
                    if f > g {
                        self.contact_stiffness = self.contact_stiffness.max((f - g) / ds);
                    }
                    self.contact = Some((p, f));
                } else if ds < 0.0 {
                    self.contact = Some((p, f));
                }
            }
            None => self.contact = Some((p, f)),
        }
        let pressing = input.robot.twist.linear.na().dot(&into);
        let mut allowed = match pressing > PRESS_SPEED_M_S {
            true => 0.0,
            false => f64::INFINITY,
        };
        if self.contact_stiffness > 0.0 {
            let room = (self.cfg.max_command_force_n - f).max(0.0) / self.contact_stiffness;
            allowed = allowed.min(room);
        }
        let target = cmd.target.position.na();
        let past = (target - p).dot(&into);
        if past > allowed {
            cmd.target.position = Vec3::from(target - into * (past - allowed));
            self.record_once(input.t, Cause::TargetLimited);
        }
    }

    /// An impedance command within f_adm, the damping ceilings and the speed limits (rule 6).
    fn limit_impedance(&mut self, cmd: &mut RobotCommand, input: &ControlInput) {
        self.limit_pose(cmd, input);
        let p = input.robot.pose.position.na();
        let k = cmd.impedance.stiffness_n_per_m.na();
        let mut e = cmd.target.position.na() - p;
        let mut ff = cmd.wrench.force.na();
        // Rule 4's directions: the motion over the speed limit, and into a contact too fast.
        let v = input.robot.twist.linear.na();
        let mut against = Vec::new();
        if v.norm() > self.cfg.max_speed_m_s {
            against.push((v.normalize(), v.norm(), self.cfg.max_speed_m_s));
        }
        if let Some((reaction, fr)) = in_contact(input) {
            let into = -reaction / fr;
            let pressing = v.dot(&into);
            if pressing > PRESS_SPEED_M_S {
                against.push((into, pressing, PRESS_SPEED_M_S));
            }
        }
        for (dir, speed, limit) in against {
            // Drop the spring's and the feed-forward's push along `dir` (the damping brakes).
            let spring = k.component_mul(&e);
            let push = spring.dot(&dir);
            if push > 0.0 {
                let kept = spring - dir * push;
                e = nalgebra::Vector3::from_fn(|i, _| match k[i] > 0.0 {
                    true => kept[i] / k[i],
                    false => e[i],
                });
            }
            ff -= dir * ff.dot(&dir).max(0.0);
            let cause = Cause::SpeedLimited {
                speed_m_s: speed,
                limit_m_s: limit,
            };
            self.record_once(input.t, cause);
        }
        let limit = self.cfg.max_command_force_n;
        let commanded = (k.component_mul(&e) + ff).norm();
        if commanded > limit {
            let s = limit / commanded;
            (e, ff) = (e * s, ff * s);
            self.record(
                input.t,
                Cause::ForceClamped {
                    commanded_n: commanded,
                },
            );
        }
        cmd.target.position = Vec3::from(p + e);
        cmd.wrench.force = Vec3::from(ff);
        cmd.wrench.torque = Vec3::ZERO;
        let d_max = limit / self.cfg.max_speed_m_s;
        let d = &mut cmd.impedance.damping_n_s_per_m;
        (d.x, d.y, d.z) = (d.x.min(d_max), d.y.min(d_max), d.z.min(d_max));
        cmd.impedance.damping_ratio = cmd.impedance.damping_ratio.min(1.0);
        let static_force = (k.component_mul(&e) + ff).norm();
        self.max_commanded_force = self.max_commanded_force.max(static_force);
    }

    /// The command that backs the tip off along the tool axis from `from` by the full
    /// retract distance.
    pub fn retract_command(&self, from: &Pose) -> RobotCommand {
        self.retract_command_by(from, self.cfg.retract_distance_m)
    }

    /// The command that backs the tip off along the tool axis from `from` by `distance` (m),
    /// its target kept [`RETRACT_INSET_M`] inside the workspace: whatever a trace did, the
    /// retract ends where the next palpation may start.
    pub fn retract_command_by(&self, from: &Pose, distance: f64) -> RobotCommand {
        let axis = from.z_axis();
        let p = from.position;
        let d = distance;
        let mut target = Vec3::new(p.x - axis.x * d, p.y - axis.y * d, p.z - axis.z * d);
        if let Some(ws) = &self.workspace {
            target = ws.inset(RETRACT_INSET_M).clamp(&target);
        }
        RobotCommand::pose(Pose {
            position: target,
            orientation: from.orientation,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(force: Vec3, pos: Vec3) -> ControlInput {
        ControlInput {
            t: 1.0,
            dt: 0.001,
            robot: RobotState {
                pose: Pose {
                    position: pos,
                    orientation: Quat::IDENTITY,
                },
                ..Default::default()
            },
            force: ForceSample::with_imu(1.0, force, Vec3::ZERO),
        }
    }

    fn stage() -> SafetyStage {
        SafetyStage::new(
            SafetySection::default(),
            Some(Workspace {
                min: Vec3::new(-0.1, -0.1, -0.1),
                max: Vec3::new(0.1, 0.1, 0.1),
            }),
        )
        .unwrap()
    }

    #[test]
    fn commanded_force_is_clamped_to_the_admissible_force() {
        let mut s = stage();
        let cmd = RobotCommand::wrench(Vec3::new(0.0, 30.0, -40.0), Quat::IDENTITY);
        let Verdict::Pass(out) = s.filter(&cmd, &input(Vec3::ZERO, Vec3::ZERO)) else {
            panic!()
        };
        assert!((out.wrench.force.norm() - 10.0).abs() < 1e-9);
        // direction kept: (0, 0.6, -0.8) · 10 N
        assert!((out.wrench.force.y - 6.0).abs() < 1e-9);
        assert!((out.wrench.force.z + 8.0).abs() < 1e-9);
        assert!(matches!(s.events[0].cause, Cause::ForceClamped { .. }));
    }

    #[test]
    fn hard_force_limit_and_nan_and_workspace_retract() {
        let mut s = stage();
        let ok = RobotCommand::hold();
        assert_eq!(
            s.filter(&ok, &input(Vec3::new(0.0, 0.0, 16.0), Vec3::ZERO)),
            Verdict::Retract
        );
        let nan = RobotCommand::wrench(Vec3::new(f64::NAN, 0.0, 0.0), Quat::IDENTITY);
        assert_eq!(
            s.filter(&nan, &input(Vec3::ZERO, Vec3::ZERO)),
            Verdict::Retract
        );
        assert_eq!(
            s.filter(&ok, &input(Vec3::ZERO, Vec3::new(0.2, 0.0, 0.0))),
            Verdict::Retract
        );
        let causes: Vec<_> = s.events.iter().map(|e| e.cause.clone()).collect();
        assert!(matches!(causes[0], Cause::ForceLimit { force_n } if force_n == 16.0));
        assert_eq!(causes[1], Cause::NonFiniteCommand);
        assert!(matches!(causes[2], Cause::Workspace { .. }));
    }

    #[test]
    fn an_orientation_that_is_not_a_rotation_retracts_in_every_moving_mode() {
        let at = |q: Quat| Pose {
            position: Vec3::ZERO,
            orientation: q,
        };
        let zero = Quat {
            w: 0.0,
            x: 0.0,
            y: 0.0,
            z: 0.0,
        };
        let long = Quat {
            w: 1.0,
            x: 1.0,
            y: 0.0,
            z: 0.0,
        };
        let imp = Impedance {
            stiffness_n_per_m: Vec3::new(100.0, 100.0, 100.0),
            ..Default::default()
        };
        for q in [zero, long] {
            for cmd in [
                RobotCommand::wrench(Vec3::ZERO, q),
                RobotCommand::pose(at(q)),
                RobotCommand::impedance(at(q), imp, Vec3::ZERO),
            ] {
                let mut s = stage();
                assert_eq!(
                    s.filter(&cmd, &input(Vec3::ZERO, Vec3::ZERO)),
                    Verdict::Retract,
                    "{cmd:?}"
                );
                assert!(
                    matches!(s.events[0].cause, Cause::NonUnitOrientation { norm } if (norm - q.norm()).abs() < 1e-12),
                    "{:?}",
                    s.events
                );
            }
        }
        // A unit quaternion a little off 1 in its last digits passes; a hold has no target.
        let mut s = stage();
        let nearly = Quat {
            w: (1.0 - 1e-7f64).sqrt(),
            x: 0.0,
            y: 0.0,
            z: 0.0,
        };
        assert!(matches!(
            s.filter(
                &RobotCommand::wrench(Vec3::ZERO, nearly),
                &input(Vec3::ZERO, Vec3::ZERO)
            ),
            Verdict::Pass(_)
        ));
        let mut hold = RobotCommand::hold();
        hold.target.orientation = zero;
        assert!(matches!(
            s.filter(&hold, &input(Vec3::ZERO, Vec3::ZERO)),
            Verdict::Pass(_)
        ));
    }

    #[test]
    fn pose_targets_are_kept_in_the_workspace_and_under_the_speed_limit() {
        let mut s = stage();
        let cmd = RobotCommand::pose(Pose {
            position: Vec3::new(5.0, 0.0, 0.0),
            orientation: Quat::IDENTITY,
        });
        let Verdict::Pass(out) = s.filter(&cmd, &input(Vec3::ZERO, Vec3::ZERO)) else {
            panic!()
        };
        // 0.1 m/s · 50 ms = 5 mm along +x
        assert!((out.target.position.x - 0.005).abs() < 1e-12);
    }

    #[test]
    fn dropout_longer_than_the_timeout_retracts() {
        let mut s = stage();
        s.begin_palpation(0.0);
        let mut i = input(Vec3::ZERO, Vec3::ZERO);
        i.force.valid = 0;
        i.t = 0.04;
        assert!(s.check_state(&i).is_none());
        i.t = 0.06;
        assert!(matches!(
            s.check_state(&i),
            Some(Cause::SensorDropout { .. })
        ));
    }

    #[test]
    fn outside_the_workspace_only_a_command_back_in_passes() {
        let mut s = stage();
        let i = input(Vec3::ZERO, Vec3::new(0.15, 0.0, 0.0));
        let back = RobotCommand::wrench(Vec3::new(-2.0, 0.0, 0.0), Quat::IDENTITY);
        let out = RobotCommand::wrench(Vec3::new(2.0, 0.0, 0.0), Quat::IDENTITY);
        assert!(matches!(s.filter(&back, &i), Verdict::Pass(_)));
        assert_eq!(s.filter(&out, &i), Verdict::Retract);
        // still moving out: retract whatever the command
        let mut i = i;
        i.robot.twist.linear = Vec3::new(0.01, 0.0, 0.0);
        assert_eq!(s.filter(&back, &i), Verdict::Retract);
        assert_eq!(s.events.len(), 2);
    }

    #[test]
    fn a_retract_ends_inside_the_workspace_whatever_the_trace_did() {
        let s = stage();
        let ws = s.workspace().unwrap();
        // A tip pressed past the workspace's side and below it, the tool tilted 0.5 rad: the
        // tool axis alone would back it off outside.
        let tilted =
            nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI - 0.5, 0.0, 0.0);
        for p in [
            Vec3::new(ws.max.x + 0.004, 0.0, ws.min.z - 0.001),
            Vec3::new(0.0, ws.min.y - 0.01, 0.0),
            Vec3::new(ws.max.x, ws.max.y, ws.max.z),
        ] {
            let from = Pose {
                position: p,
                orientation: tilted.into(),
            };
            let target = s.retract_command(&from).target.position;
            assert!(
                ws.inset(RETRACT_INSET_M - 1e-12).contains(&target),
                "{p:?} → {target:?}"
            );
        }
        // Inside and far from the walls, it is the plain back-off along the tool axis.
        let from = Pose {
            position: Vec3::ZERO,
            orientation: Quat::IDENTITY,
        };
        let target = s.retract_command_by(&from, 0.01).target.position;
        assert!((target.na() - nalgebra::Vector3::new(0.0, 0.0, -0.01)).norm() < 1e-15);
    }

    #[test]
    fn a_slow_strategy_trips_the_watchdog() {
        let mut s = stage();
        let ok = RobotCommand::hold();
        let i = input(Vec3::ZERO, Vec3::ZERO);
        assert!(matches!(s.filter_timed(&ok, &i, 0.001), Verdict::Pass(_)));
        assert_eq!(
            s.filter_timed(&ok, &i, s.watchdog_s * 1.5),
            Verdict::Retract
        );
        assert!(
            matches!(s.events[0].cause, Cause::Watchdog { elapsed_s } if elapsed_s > s.watchdog_s)
        );
        assert!(s.events[0].cause.retracts());
    }

    #[test]
    fn over_the_speed_limit_a_wrench_can_only_brake() {
        let mut s = stage();
        // Free space, moving at 0.15 m/s along −z, commanded 8 N along −z and 3 N along x.
        let mut i = input(Vec3::ZERO, Vec3::ZERO);
        i.robot.twist.linear = Vec3::new(0.0, 0.0, -0.15);
        let cmd = RobotCommand::wrench(Vec3::new(3.0, 0.0, -8.0), Quat::IDENTITY);
        let Verdict::Pass(out) = s.filter(&cmd, &i) else {
            panic!()
        };
        // the push along the velocity is gone and a brake of 200 · 0.05 = 10 N added,
        // the total limited to 10 N
        let f = out.wrench.force;
        let expect = Vec3::new(3.0, 0.0, 10.0);
        let scale = 10.0 / expect.norm();
        assert!(
            (f.x - 3.0 * scale).abs() < 1e-9 && (f.z - 10.0 * scale).abs() < 1e-9,
            "{f:?}"
        );
        assert!(
            matches!(s.events[0].cause, Cause::SpeedLimited { limit_m_s, .. } if limit_m_s == 0.1)
        );
        // in contact (reaction 3 N along +z, identity tool orientation), pressing down at
        // 0.05 m/s: the push along −z is removed and 200 · 0.03 = 6 N of brake added
        let mut i = input(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO);
        i.robot.twist.linear = Vec3::new(0.0, 0.0, -0.05);
        let Verdict::Pass(out) = s.filter(&cmd, &i) else {
            panic!()
        };
        assert!((out.wrench.force.z - 6.0).abs() < 1e-9 && (out.wrench.force.x - 3.0).abs() < 1e-9);
        // sliding sideways in contact is not limited
        i.robot.twist.linear = Vec3::new(0.05, 0.0, 0.0);
        let Verdict::Pass(out) = s.filter(&cmd, &i) else {
            panic!()
        };
        assert_eq!(out.wrench.force, cmd.wrench.force);
        // under the limit nothing changes
        i.robot.twist.linear = Vec3::new(0.0, 0.0, -0.01);
        let Verdict::Pass(out) = s.filter(&cmd, &i) else {
            panic!()
        };
        assert_eq!(out.wrench.force, cmd.wrench.force);
        // the largest force sent so far is the clamped first one
        assert!((s.max_commanded_force - 10.0).abs() < 1e-9);
    }

    #[test]
    fn an_impedance_spring_is_bounded_by_the_admissible_force() {
        let mut s = stage();
        let k = 10_000.0;
        let imp = Impedance {
            stiffness_n_per_m: Vec3::new(k, k, k),
            damping_n_s_per_m: Vec3::new(500.0, 50.0, 500.0),
            damping_ratio: 3.0,
            ..Impedance::default()
        };
        // Equilibrium 4 mm below the tip (inside the 5 mm reach), 2 N of feed-forward along −z:
        // the spring alone would press with 40 N + 2 N.
        let target = Pose {
            position: Vec3::new(0.0, 0.0, -0.004),
            orientation: Quat::IDENTITY,
        };
        let cmd = RobotCommand::impedance(target, imp, Vec3::new(0.0, 0.0, -2.0));
        let Verdict::Pass(out) = s.filter(&cmd, &input(Vec3::ZERO, Vec3::ZERO)) else {
            panic!()
        };
        // Scaled together to 10 N: 10/42 of each.
        let scale = 10.0 / 42.0;
        assert!(
            (out.target.position.z + 0.004 * scale).abs() < 1e-12,
            "{out:?}"
        );
        assert!((out.wrench.force.z + 2.0 * scale).abs() < 1e-12, "{out:?}");
        let spring = k * out.target.position.z + out.wrench.force.z;
        assert!((spring.abs() - 10.0).abs() < 1e-9);
        // Damping capped at f_adm / v_max = 10 N / 0.1 m/s; the damping ratio at 1.
        assert_eq!(
            out.impedance.damping_n_s_per_m,
            Vec3::new(100.0, 50.0, 100.0)
        );
        assert_eq!(out.impedance.damping_ratio, 1.0);
        assert!(
            matches!(s.events[0].cause, Cause::ForceClamped { commanded_n } if (commanded_n - 42.0).abs() < 1e-9)
        );
        // Negative stiffness is not a command.
        let mut bad = cmd;
        bad.impedance.stiffness_n_per_m.x = -1.0;
        assert_eq!(
            s.filter(&bad, &input(Vec3::ZERO, Vec3::ZERO)),
            Verdict::Retract
        );
    }

    #[test]
    fn over_the_speed_limit_an_impedance_spring_loses_its_push_along_the_motion() {
        let mut s = stage();
        let k = 1000.0;
        let imp = Impedance {
            stiffness_n_per_m: Vec3::new(k, k, k),
            ..Impedance::default()
        };
        // Moving along −z at 0.15 m/s, the equilibrium 2 mm further down and 2 mm along x.
        let mut i = input(Vec3::ZERO, Vec3::ZERO);
        i.robot.twist.linear = Vec3::new(0.0, 0.0, -0.15);
        let target = Pose {
            position: Vec3::new(0.002, 0.0, -0.002),
            orientation: Quat::IDENTITY,
        };
        let cmd = RobotCommand::impedance(target, imp, Vec3::ZERO);
        let Verdict::Pass(out) = s.filter(&cmd, &i) else {
            panic!()
        };
        assert!((out.target.position.x - 0.002).abs() < 1e-12);
        assert!(out.target.position.z.abs() < 1e-12, "{out:?}");
        assert!(matches!(s.events[0].cause, Cause::SpeedLimited { .. }));
    }

    #[test]
    fn a_sensor_fault_retracts() {
        let mut s = stage();
        let mut i = input(Vec3::ZERO, Vec3::ZERO);
        i.force.status = 0x8;
        assert_eq!(s.filter(&RobotCommand::hold(), &i), Verdict::Retract);
        assert_eq!(s.events[0].cause, Cause::SensorFault { status: 8 });
    }

    #[test]
    fn hover_mode_stops_above_the_registered_surface() {
        let cfg = SafetySection {
            mode: SafetyMode::Hover,
            hover_height_m: 0.01,
            ..SafetySection::default()
        };
        // A flat grid at z = 0 with 2 mm cells: heights are plain z.
        let grid = Grid::flat(10, 10, 0.002, |_, _| true);
        let mut s = SafetyStage::new(cfg, None).unwrap().with_surface(grid);
        assert_eq!(
            s.height_above_surface(&Vec3::new(0.01, 0.01, 0.03)),
            Some(0.03)
        );
        // Off the grid, the nearest valid cell's plane.
        assert_eq!(
            s.height_above_surface(&Vec3::new(0.5, -0.5, 0.02)),
            Some(0.02)
        );
        let hold = RobotCommand::hold();
        assert!(matches!(
            s.filter(&hold, &input(Vec3::ZERO, Vec3::new(0.01, 0.01, 0.011))),
            Verdict::Pass(_)
        ));
        let mut i = input(Vec3::ZERO, Vec3::new(0.01, 0.01, 0.0095));
        i.robot.twist.linear = Vec3::new(0.0, 0.0, -0.01);
        assert_eq!(s.filter(&hold, &i), Verdict::Retract);
        match &s.events[0].cause {
            Cause::Hover {
                height_m,
                approach_speed_m_s,
                ..
            } => {
                assert!((height_m - 0.0095).abs() < 1e-12);
                assert!((approach_speed_m_s - 0.01).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        // In contact mode the same tip passes.
        let mut s = stage().with_surface(Grid::flat(10, 10, 0.002, |_, _| true));
        assert!(matches!(s.filter(&hold, &i), Verdict::Pass(_)));
    }

    #[test]
    fn the_arms_own_force_estimate_over_the_hard_limit_retracts() {
        let mut s = stage();
        let hold = RobotCommand::hold();
        let mut i = input(Vec3::ZERO, Vec3::ZERO);
        i.robot.wrench_ext.force = Vec3::new(0.0, 0.0, 14.0);
        assert!(matches!(s.filter(&hold, &i), Verdict::Pass(_)));
        // A stuck force sensor reads nothing while the arm feels 500 N.
        i.robot.wrench_ext.force = Vec3::new(0.0, 0.0, 500.0);
        assert_eq!(s.filter(&hold, &i), Verdict::Retract);
        assert!(
            matches!(s.events[0].cause, Cause::ArmForceLimit { force_n } if force_n == 500.0),
            "{:?}",
            s.events
        );
        assert!(s.events[0].cause.retracts());
    }

    #[test]
    fn a_dry_run_that_feels_a_force_stops_wherever_the_tip_is() {
        let cfg = SafetySection {
            mode: SafetyMode::Hover,
            hover_height_m: 0.01,
            ..SafetySection::default()
        };
        let grid = Grid::flat(10, 10, 0.002, |_, _| true);
        let hold = RobotCommand::hold();
        // 25 mm above the registered surface, well over the hover height: noise passes, a touch
        // does not.
        let high = Vec3::new(0.01, 0.01, 0.025);
        let mut s = SafetyStage::new(cfg.clone(), None)
            .unwrap()
            .with_surface(grid);
        for f in [0.0, 0.2, DRY_RUN_CONTACT_N] {
            assert!(
                matches!(
                    s.filter(&hold, &input(Vec3::new(0.0, 0.0, f), high)),
                    Verdict::Pass(_)
                ),
                "{f} N"
            );
        }
        let touch = input(Vec3::new(0.2, 0.0, 0.25), high);
        assert_eq!(s.filter(&hold, &touch), Verdict::Retract);
        match &s.events[0].cause {
            Cause::DryRunContact {
                force_n, height_m, ..
            } => {
                assert!((force_n - (0.2f64.powi(2) + 0.25f64.powi(2)).sqrt()).abs() < 1e-12);
                assert!((height_m.unwrap() - 0.025).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        assert!(s.events[0].cause.retracts());
        // Not a dry run: the same force is a palpation's.
        assert!(matches!(stage().filter(&hold, &touch), Verdict::Pass(_)));
    }

    #[test]
    fn a_nan_force_retracts() {
        let mut s = stage();
        let i = input(Vec3::new(f64::NAN, 0.0, 0.0), Vec3::ZERO);
        assert_eq!(s.filter(&RobotCommand::hold(), &i), Verdict::Retract);
        assert!(matches!(s.events[0].cause, Cause::ForceLimit { .. }));
    }

    #[test]
    fn the_largest_measured_force_is_tracked_per_palpation() {
        let mut s = stage();
        s.begin_palpation(0.0);
        for f in [1.0, 7.5, 3.0] {
            s.check_state(&input(Vec3::new(0.0, 0.0, -f), Vec3::ZERO));
        }
        assert_eq!(s.max_measured_force, 7.5);
        s.begin_palpation(1.0);
        assert_eq!(s.max_measured_force, 0.0);
    }

    #[test]
    fn retract_backs_off_along_the_tool_axis() {
        let s = stage();
        // tool z = −x (rotation of +90° about y maps z to +x; −90° maps z to −x)
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.0, -std::f64::consts::FRAC_PI_2, 0.0);
        let from = Pose {
            position: Vec3::ZERO,
            orientation: q.into(),
        };
        let c = s.retract_command(&from);
        assert!((c.target.position.x - 0.02).abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------------
// Config

/// `[safety]`: limits the runtime's safety stage enforces on every command.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// Largest commanded force (N), the admissible force f_adm.
    pub max_command_force_n: f64,
    /// Measured contact force above which the robot is retracted at once (N).
    pub hard_force_limit_n: f64,
    /// Largest tip speed (m/s); faster commands are scaled down.
    pub max_speed_m_s: f64,
    /// Distance the tip backs off along the tool axis when retracting (m).
    pub retract_distance_m: f64,
    /// Margin added around the ROI box to form the allowed workspace (m).
    pub workspace_margin_m: f64,
    /// Longest a force-sensor dropout may last before the robot is retracted (s).
    pub sensor_timeout_s: f64,
    /// Wall-clock budget of one strategy tick (s): a slower tick retracts the robot (watchdog).
    /// Counted on the real-time clock only.
    pub watchdog_s: f64,
    /// `"contact"` palpates; `"hover"` is the dry run: every approach stops `hover_height_m`
    /// above the registered surface and nothing touches the tissue.
    pub mode: SafetyMode,
    /// Hover mode: the closest the tip may come to the registered surface (m).
    pub hover_height_m: f64,
}

/// What the safety stage lets the robot do (`[safety] mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SafetyMode {
    /// Palpate: contact within the force limits.
    #[default]
    Contact,
    /// Dry run: stop every approach `hover_height_m` above the registered surface.
    Hover,
}

impl Default for SafetySection {
    fn default() -> Self {
        Self {
            max_command_force_n: 10.0,
            hard_force_limit_n: 15.0,
            max_speed_m_s: 0.1,
            retract_distance_m: 0.02,
            workspace_margin_m: 0.03,
            sensor_timeout_s: 0.05,
            watchdog_s: crate::safety::DEFAULT_WATCHDOG_S,
            mode: SafetyMode::Contact,
            hover_height_m: 0.01,
        }
    }
}

impl Validate for SafetySection {
    fn validate(&self) -> Result<(), Invalid> {
        positive_up_to(
            "hard_force_limit_n",
            self.hard_force_limit_n,
            ceiling::FORCE_N,
            "N",
        )?;
        positive_up_to(
            "max_command_force_n",
            self.max_command_force_n,
            ceiling::FORCE_N,
            "N",
        )?;
        if self.max_command_force_n > self.hard_force_limit_n {
            return Err(Invalid {
                key: "max_command_force_n",
                message: format!(
                    "`max_command_force_n` = {} N is above `hard_force_limit_n` = {} N: the command limit must not exceed the hard limit",
                    self.max_command_force_n, self.hard_force_limit_n
                ),
            });
        }
        positive_up_to(
            "max_speed_m_s",
            self.max_speed_m_s,
            ceiling::SPEED_M_S,
            "m/s",
        )?;
        within(
            "retract_distance_m",
            self.retract_distance_m,
            ceiling::RETRACT_M,
            "m",
        )?;
        positive_up_to(
            "workspace_margin_m",
            self.workspace_margin_m,
            ceiling::WORKSPACE_MARGIN_M,
            "m",
        )?;
        positive_up_to(
            "sensor_timeout_s",
            self.sensor_timeout_s,
            ceiling::SENSOR_TIMEOUT_S,
            "s",
        )?;
        positive_up_to("watchdog_s", self.watchdog_s, ceiling::WATCHDOG_S, "s")?;
        // A floor, not a ceiling: no hover height can bring the tip onto the surface.
        if !(self.hover_height_m.is_finite() && self.hover_height_m >= ceiling::HOVER_MIN_M) {
            return Err(Invalid {
                key: "hover_height_m",
                message: format!(
                    "`hover_height_m` = {} m must be finite and at least {} m",
                    self.hover_height_m,
                    ceiling::HOVER_MIN_M
                ),
            });
        }
        positive_up_to(
            "hover_height_m",
            self.hover_height_m,
            ceiling::WORKSPACE_MARGIN_M,
            "m",
        )
    }
}
