//! The fixed-step control loop: robot + force sensor + palpation strategy + safety stage.
//!
//! It runs on its own thread. The control actor hands it one palpation at a time over a
//! channel and gets one report back when the palpation is over; nothing crosses a mailbox per
//! tick.

use std::thread::JoinHandle;
use std::time::Instant;

use crossbeam::channel::{Receiver, Sender};
use seebelow_sdk::*;
use serde::Serialize;

use crate::calibration::Calibration;
use crate::clock::Clock;
use crate::error::{CallError, RuntimeError};
use crate::plugin::{ForceSensorHandle, RobotHandle, StrategyHandle};
use crate::safety::{Cause, SafetyEvent, SafetyStage, Verdict};
use crate::sensing::Sensing;
use crate::validate::{Invalid, Validate, ceiling, count_up_to, positive_up_to, within};
use schemars::JsonSchema;
use serde::Deserialize;

/// A recorded trajectory waypoint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Waypoint {
    /// Time (s).
    pub t: f64,
    /// Tip position the strategy emitted (m).
    pub p: Vec3,
    /// What the runtime measured at that tick.
    pub contact: Contact,
}

/// The tip position and the force on the tip at one tick, as the runtime measured them
/// (base frame): the locator's input, never a plugin's claim.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Contact {
    /// Tip-centre position (m).
    pub tip: Vec3,
    /// Force the tissue exerts on the tip, gravity-compensated (N); NaN when the sample is
    /// not valid.
    pub force: Vec3,
}

impl Contact {
    /// The contact of a tick's input.
    pub fn of(input: &ControlInput) -> Self {
        let force = match input.force.valid {
            0 => Vec3::new(f64::NAN, f64::NAN, f64::NAN),
            _ => Vec3::from(input.robot.pose.orientation.na() * input.force.force.na()),
        };
        Self {
            tip: input.robot.pose.position,
            force,
        }
    }
}

/// One palpation to run.
#[derive(Clone, Copy, Debug)]
pub struct PalpationRequest {
    /// The palpation's number in the trial (0-based).
    pub number: u32,
    /// Linear index of the target cell.
    pub cell_index: u32,
    /// The target cell.
    pub cell: GridCell,
}

/// What one palpation produced.
#[derive(Clone, Debug)]
pub struct PalpationReport {
    /// The outcome, with `cell` filled in.
    pub observation: Observation,
    /// Waypoints emitted by the strategy.
    pub waypoints: Vec<Waypoint>,
    /// Safety interventions.
    pub safety: Vec<SafetyEvent>,
    /// Control ticks run.
    pub ticks: u64,
    /// Clock overruns during the palpation (real-time clock only).
    pub overruns: u64,
    /// True when the runtime ended the palpation (safety retract or timeout).
    pub aborted: bool,
    /// True when the palpation hit `max_palpation_s`.
    pub timed_out: bool,
    /// Largest measured force (norm of the valid compensated samples, N) over the palpation,
    /// including any retract.
    pub max_measured_force_n: f64,
    /// Set when the palpation ended the experiment (a non-finite command); recorded first.
    pub fatal: Option<CallError>,
    /// Set when the dry run touched something: why, in words; recorded first, then the
    /// experiment stops.
    pub dry_run_contact: Option<String>,
    /// Largest force (norm, N) sent to the robot in wrench mode, after the safety stage.
    pub max_commanded_force_n: f64,
    /// Every control tick's input (robot state, compensated force), retract included, when
    /// [`ControlLoop::record_ticks`] is set; else empty.
    pub samples: Vec<ControlInput>,
    /// True when hover mode ended the palpation above the surface (the dry run); not an abort.
    pub hovered: bool,
    /// Force samples the sensor reported lost during the palpation.
    pub lost_samples: u64,
    /// Lateness of every tick on a wall clock (s); empty on the virtual clock.
    pub lateness: Vec<f32>,
    /// Every tick's contact from the start up to the first waypoint (the whole palpation when
    /// there is none): the loading curve the locator fits.
    pub loading: Vec<Contact>,
    /// The robot's and the force sensor's plugin names, for messages.
    pub devices: (String, String),
}

impl PalpationReport {
    /// Why the runtime ended this palpation early (`max_palpation_s` names the timeout), or
    /// `None` when the strategy finished it.
    pub fn abort_reason(&self, max_palpation_s: f64) -> Option<String> {
        if !self.aborted {
            return None;
        }
        if self.timed_out {
            return Some(format!(
                "it timed out after control.max_palpation_s = {max_palpation_s} s"
            ));
        }
        Some(match self.last_retract() {
            None => "the safety stage retracted the robot".to_string(),
            Some(e) => {
                let device = match e.cause {
                    Cause::SensorDropout { .. } | Cause::SensorFault { .. } => {
                        format!("force sensor `{}`: ", self.devices.1)
                    }
                    Cause::RobotFault { .. } => format!("robot `{}`: ", self.devices.0),
                    _ => String::new(),
                };
                format!(
                    "the safety stage retracted the robot: {device}{:?}",
                    e.cause
                )
            }
        })
    }

    /// True when the runtime ended this palpation because a device failed (a sensor dropout or
    /// fault, a robot fault), not the strategy or the clock.
    pub fn device_abort(&self) -> bool {
        self.aborted
            && !self.timed_out
            && self.last_retract().is_some_and(|e| {
                matches!(
                    e.cause,
                    Cause::SensorDropout { .. }
                        | Cause::SensorFault { .. }
                        | Cause::RobotFault { .. }
                )
            })
    }

    /// The last intervention that retracted the robot.
    fn last_retract(&self) -> Option<&SafetyEvent> {
        self.safety.iter().rev().find(|e| e.cause.retracts())
    }
}

/// The devices and the strategy the loop drives.
pub struct ControlLoop {
    /// The robot.
    pub robot: RobotHandle,
    /// The load cell.
    pub sensor: ForceSensorHandle,
    /// The palpation strategy.
    pub strategy: StrategyHandle,
    /// The clock.
    pub clock: Box<dyn Clock>,
    /// The safety stage.
    pub safety: SafetyStage,
    /// Load-cell calibration.
    pub sensing: Sensing,
    /// Tip offset between the robot's end-effector frame and the tip centre.
    pub calibration: Calibration,
    /// Longest palpation (s).
    pub max_palpation_s: f64,
    /// Longest retract (s).
    pub max_retract_s: f64,
    /// Keep every tick's input in the report (for the MCAP sink).
    pub record_ticks: bool,
    /// The ticks of the palpation under way (`record_ticks`); start with it empty.
    pub samples: Vec<ControlInput>,
    /// Force samples lost in the palpation under way; start at 0.
    pub lost_samples: u64,
}

impl ControlLoop {
    /// The tick's input from the robot's own state (end-effector frame).
    fn input(&mut self, robot: RobotState) -> Result<ControlInput, CallError> {
        let robot = self.calibration.tip_state(robot);
        let t = self.clock.now();
        let raw = self.sensor.read(t)?;
        self.lost_samples += u64::from(raw.lost);
        Ok(ControlInput {
            t,
            dt: self.clock.dt(),
            robot,
            force: self.sensing.apply(&raw, &robot.pose.orientation),
        })
    }

    /// One tick of the devices: command, step, read.
    fn advance(&mut self, command: &RobotCommand) -> Result<ControlInput, CallError> {
        self.robot
            .command(&self.calibration.robot_command(command))?;
        let state = self.robot.step(self.clock.dt())?;
        self.clock.tick();
        let input = self.input(state)?;
        if self.record_ticks {
            self.samples.push(input);
        }
        Ok(input)
    }

    /// A device failed mid-palpation (a robot whose state stream stopped or that reports an
    /// error, a sensor that failed): the loop cannot go on, so it commands one retract pose
    /// goal from the last known pose, which a robot still listening executes with its own
    /// controller, and returns the failure with what was commanded.
    fn device_failed(&mut self, last: &ControlInput, mut e: CallError) -> CallError {
        let distance = self.safety.retract_distance();
        let goal = self.safety.retract_command_by(&last.robot.pose, distance);
        let sent = self.robot.command(&self.calibration.robot_command(&goal));
        let what = match sent {
            Ok(()) => format!(
                "a retract of {:.0} mm along the tool axis was commanded",
                distance * 1e3
            ),
            Err(r) => format!("commanding a retract failed too: {}", r.message),
        };
        e.message = format!("{}; {what}", e.message);
        e
    }

    /// Backs the tip off along the tool axis by the retract distance, moving the pose target
    /// at half the speed limit, while watching the measured force; records a
    /// [`Cause::Retracted`] event.
    fn retract(&mut self, mut input: ControlInput) -> Result<u64, CallError> {
        let from = input.robot.pose;
        let start = from.position.na();
        let distance = self.safety.retract_distance();
        let speed = 0.5 * self.safety.max_speed();
        let axis = from.z_axis().na();
        let t0 = input.t;
        let end = input.t + self.max_retract_s;
        let mut ticks = 0;
        let mut max_force: f64 = 0.0;
        let backed = |p: &nalgebra::Vector3<f64>| -(p - start).dot(&axis);
        // The last target, kept inside the workspace (`retract_command_by`).
        let goal = self
            .safety
            .retract_command_by(&from, distance)
            .target
            .position
            .na();
        while (input.robot.pose.position.na() - goal).norm() > 0.05 * distance && input.t < end {
            let s = (speed * (input.t - t0 + self.clock.dt())).min(distance);
            let cmd = self.safety.retract_command_by(&from, s);
            input = self
                .advance(&cmd)
                .map_err(|e| self.device_failed(&input, e))?;
            // Faults and limits are recorded by the retract's own event; keep watching forces.
            let _ = self.safety.check_state(&input);
            if input.force.valid != 0 {
                max_force = max_force.max(input.force.force.norm());
            }
            ticks += 1;
        }
        self.robot.command(&RobotCommand::hold())?;
        let to = input.robot.pose.position;
        self.safety.record(
            input.t,
            Cause::Retracted {
                from: [start.x, start.y, start.z],
                to: [to.x, to.y, to.z],
                distance_m: backed(&to.na()),
                max_force_n: max_force,
            },
        );
        Ok(ticks)
    }

    /// Runs one palpation to its end.
    pub fn palpate(&mut self, req: &PalpationRequest) -> Result<PalpationReport, RuntimeError> {
        let overruns0 = self.clock.overruns();
        self.samples.clear();
        self.lost_samples = 0;
        // The idle time since the last palpation is not lateness.
        self.clock.anchor();
        let state = self.robot.state()?;
        let input = self.input(state)?;
        self.safety.begin_palpation(input.t);
        self.strategy.begin(&req.cell, &input)?;
        let run = self.run_ticks(input)?;
        let events = std::mem::take(&mut self.safety.events);
        // A non-finite command is a misbehaving plugin: the robot is retracted, the palpation is
        // recorded, and the experiment stops.
        let fatal = events
            .iter()
            .find_map(|e| match e.cause {
                Cause::NonFiniteCommand => Some("command is not finite".to_string()),
                Cause::NonUnitOrientation { norm } => Some(format!(
                    "commanded orientation is not a rotation (quaternion norm {norm})"
                )),
                _ => None,
            })
            .map(|what| CallError {
                plugin: self.strategy.name().to_string(),
                role: Role::PalpationStrategy,
                call: "step",
                failure: crate::error::Failure::NonFinite,
                message: format!("{what}; the safety stage retracted the robot"),
                key: None,
            });
        let dry_run_contact = events.iter().find_map(|e| match e.cause {
            Cause::DryRunContact {
                force_n, height_m, ..
            } => Some(match height_m {
                Some(h) => format!(
                    "the dry run touched something: {force_n:.2} N measured with the tip {:.1} mm above the registered surface; the registered surface lies about that far below the real one: check the scan, the camera extrinsic ([calibration] camera_to_base) and the tip offset; the robot was retracted",
                    h * 1e3
                ),
                None => format!(
                    "the dry run touched something: {force_n:.2} N measured; check the registration and the calibration; the robot was retracted"
                ),
            }),
            _ => None,
        });
        let mut observation = match fatal {
            Some(_) => Observation::default(),
            None => self.strategy.outcome()?,
        };
        observation.cell = req.cell_index;
        Ok(PalpationReport {
            observation,
            waypoints: run.waypoints,
            safety: events,
            ticks: run.ticks,
            overruns: self.clock.overruns() - overruns0,
            aborted: run.aborted,
            timed_out: run.timed_out,
            max_measured_force_n: self.safety.max_measured_force,
            max_commanded_force_n: self.safety.max_commanded_force,
            fatal,
            dry_run_contact,
            samples: std::mem::take(&mut self.samples),
            hovered: run.hovered,
            lost_samples: self.lost_samples,
            lateness: self.clock.take_lateness(),
            loading: run.loading,
            devices: (
                self.robot.name().to_string(),
                self.sensor.name().to_string(),
            ),
        })
    }

    /// The fixed-step loop of one palpation: strategy → safety stage → devices, until the
    /// strategy is done, the safety stage retracts, the run is interrupted or time runs out.
    fn run_ticks(&mut self, mut input: ControlInput) -> Result<TickRun, RuntimeError> {
        let t0 = input.t;
        let mut run = TickRun::default();
        let wall = self.clock.is_wall();
        loop {
            let started = wall.then(Instant::now);
            let step = match self.strategy.step(&input) {
                Ok(step) => step,
                Err(e) => {
                    // The watchdog: a failing strategy leaves the robot retracted.
                    let message = e.to_string();
                    self.safety
                        .record(input.t, Cause::StrategyFailed { message });
                    self.retract(input)?;
                    return Err(e.into());
                }
            };
            // The watchdog counts wall time on a wall clock only: on the virtual clock a loaded
            // machine must not change what a seeded run does.
            let elapsed = started.map_or(0.0, |s| s.elapsed().as_secs_f64());
            if step.emit_waypoint != 0 {
                let (t, p) = (input.t, step.waypoint);
                let contact = Contact::of(&input);
                run.waypoints.push(Waypoint { t, p, contact });
            }
            if run.waypoints.is_empty() {
                run.loading.push(Contact::of(&input));
            }
            if crate::interrupt::level() >= crate::interrupt::ABORT {
                self.safety.record(input.t, Cause::Interrupted);
                run.aborted = true;
                run.ticks += self.retract(input)?;
                return Ok(run);
            }
            let cmd = match self.safety.filter_timed(&step.command, &input, elapsed) {
                Verdict::Pass(cmd) => cmd,
                Verdict::Retract => {
                    let hover = self.safety.events.last().map(|e| &e.cause);
                    run.hovered = matches!(hover, Some(Cause::Hover { .. }));
                    run.aborted = !run.hovered;
                    run.ticks += self.retract(input)?;
                    return Ok(run);
                }
            };
            if step.status == StrategyStatus::Done {
                return Ok(run);
            }
            input = self
                .advance(&cmd)
                .map_err(|e| self.device_failed(&input, e))?;
            run.ticks += 1;
            if input.t - t0 >= self.max_palpation_s {
                run.timed_out = true;
                run.aborted = true;
                run.ticks += self.retract(input)?;
                return Ok(run);
            }
        }
    }
}

/// What the tick loop of one palpation did.
#[derive(Default)]
struct TickRun {
    waypoints: Vec<Waypoint>,
    loading: Vec<Contact>,
    ticks: u64,
    aborted: bool,
    timed_out: bool,
    hovered: bool,
}

/// A palpation request with its reply channel.
pub type Job = (
    PalpationRequest,
    tokio::sync::oneshot::Sender<Result<PalpationReport, RuntimeError>>,
);

/// The control thread: send jobs, drop the sender to stop it.
pub struct ControlThread {
    /// Where to send jobs.
    pub jobs: Sender<Job>,
    /// The thread.
    pub handle: JoinHandle<()>,
}

/// Starts the control loop on its own thread.
pub fn spawn(mut control: ControlLoop, name: String) -> Result<ControlThread, RuntimeError> {
    let (tx, rx): (Sender<Job>, Receiver<Job>) = crossbeam::channel::bounded(1);
    let wall = control.clock.is_wall();
    let handle = std::thread::Builder::new()
        .name(name)
        .spawn(move || {
            if wall {
                raise_priority();
            }
            while let Ok((req, reply)) = rx.recv() {
                let result = control.palpate(&req);
                let failed = result.is_err();
                let _ = reply.send(result);
                if failed {
                    break;
                }
            }
        })
        .map_err(|e| RuntimeError::Internal(format!("cannot start the control thread: {e}")))?;
    Ok(ControlThread { jobs: tx, handle })
}

/// Real-time priority of the control thread on a wall clock (SCHED_FIFO).
pub const REALTIME_PRIORITY: i32 = 80;

/// Puts the calling thread under SCHED_FIFO at [`REALTIME_PRIORITY`] where the process may
/// (root, CAP_SYS_NICE or an rtprio limit); logs what it got either way.
fn raise_priority() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param {
            sched_priority: REALTIME_PRIORITY,
        };
        // SAFETY: `param` is a valid sched_param; 0 names the calling thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            tracing::info!("control thread: real-time priority SCHED_FIFO {REALTIME_PRIORITY}");
        } else {
            let e = std::io::Error::last_os_error();
            tracing::warn!(
                "control thread: could not get real-time priority (SCHED_FIFO {REALTIME_PRIORITY}: {e}); running at normal priority, expect more tick lateness (grant CAP_SYS_NICE or an rtprio limit, docs/hardware.md)"
            );
        }
    }
    #[cfg(not(target_os = "linux"))]
    tracing::warn!("control thread: real-time priority is only requested on Linux");
}

// ---------------------------------------------------------------------------------------------
// Config

/// `[control]`: the fixed-step control loop.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSection {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Longest a palpation may take before the runtime ends it (s, experiment clock).
    pub max_palpation_s: f64,
    /// Palpations in a row the safety stage may abort (or that time out) before the trial
    /// fails: a trial whose every palpation is aborted has not measured anything (an ROI off
    /// the scanned surface, a strategy that cannot reach the cells).
    pub max_consecutive_aborts: u32,
}

impl Default for ControlSection {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            max_palpation_s: 30.0,
            max_consecutive_aborts: 5,
        }
    }
}

impl Validate for ControlSection {
    fn validate(&self) -> Result<(), Invalid> {
        within("rate_hz", self.rate_hz, ceiling::RATE_HZ, "Hz")?;
        positive_up_to(
            "max_palpation_s",
            self.max_palpation_s,
            ceiling::PALPATION_S,
            "s",
        )?;
        count_up_to(
            "max_consecutive_aborts",
            self.max_consecutive_aborts,
            ceiling::CONSECUTIVE_ABORTS,
        )
    }
}
