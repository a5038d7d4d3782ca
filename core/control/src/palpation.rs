//! One palpation as a state machine: approach → descend → indent → [contour] → retract → done.
//!
//! * **approach**: lift along the target's normal if the tip is below the approach plane, then a
//!   minimum-jerk move to `approach_height_m` above the cell along its normal while the tool
//!   turns so that its axis is `−n`; it ends once the tip is there and aligned.
//! * **descend**: the tip first rests `tare_s` at the approach height, where the sensor's
//!   reading in free air is measured (its mean `b` and standard deviation `σ`: the noise of this
//!   sensor now, drift included); then the set point moves along `−n` at `descend_speed_m_s`
//!   until `f_z` reaches `b + max(contact_noise_sigmas·σ, contact_force_n)` (first contact,
//!   recorded), or gives up after `approach_height_m + max_displacement_m` of travel without
//!   contact.
//! * **indent**: the set point moves on at `indent_speed_m_s`; it stops at `f_z ≥ f_thres` or
//!   `d_z ≥ max_displacement_m` (or when the tip stalls). The cell is a hit when
//!   `f_z > f_thres` and `d_z < d_thres`; `k = f_z / d_z` at the stop.
//! * **contour** (contour following only, hits only): the clamped impedance law with the
//!   minimum-jerk oscillation and a steady push along `−n`, until `d_z > d_thres` and
//!   `f_z < f_thres` (the tumor–muscle boundary) or the timeout.
//! * **retract**: a minimum-jerk move back along `+n` to `approach_height_m` above the contact
//!   plane, then done.
//!
//! Every motion follows the operational-space PD or, in contour following, the clamped
//! impedance law, sent either as a Cartesian force computed every tick (the robot's wrench
//! mode) or as the law's equilibrium, stiffness, damping and feed-forward for the robot's own
//! impedance controller ([`CommandOutput`]). Units: SI.

use nalgebra::{UnitQuaternion, Vector3};
use seebelow_sdk::types::{
    CommandMode, ControlInput, GridCell, Impedance, ModeSet, Observation, Pose, RobotCommand,
    SafetyLimits, StrategyStatus, StrategyStep, Vec3,
};
use serde::{Deserialize, Serialize};

use crate::impedance::{CartesianPd, ClampedImpedance, clamp_norm};
use crate::minjerk::{Move, Oscillation};
use crate::probe::{Indentation, is_tumor, stiffness};
use crate::tissue::{LoadingFit, felt_slope, fit_loading, indentation_at};
use crate::{ControlError, check_in, check_nonneg, check_pos};

/// Probing parameters (`[strategy.probe]`), shared by both strategies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProbeConfig {
    /// Height above the cell, along its normal, where descents start and retracts end (m).
    pub approach_height_m: f64,
    /// Peak speed of approach moves (m/s).
    pub approach_speed_m_s: f64,
    /// Speed of the set point from the approach height down to first contact (m/s).
    pub descend_speed_m_s: f64,
    /// Speed of the set point while indenting (m/s).
    pub indent_speed_m_s: f64,
    /// Peak speed of the retract move (m/s).
    pub retract_speed_m_s: f64,
    /// Smallest rise of the force along the tool axis over its free-air level that marks
    /// first contact (N): the floor under `contact_noise_sigmas`·σ, for a noiseless sensor.
    pub contact_force_n: f64,
    /// First contact is a rise of `contact_noise_sigmas` standard deviations of the free-air
    /// reading measured before the descent (dimensionless, ≥ 3).
    pub contact_noise_sigmas: f64,
    /// Time at rest at the approach height over which the free-air reading is measured before
    /// each descent (s).
    pub tare_s: f64,
    /// Force threshold f_thres (N).
    pub force_threshold_n: f64,
    /// Displacement threshold d_thres (m): hits stop before it.
    pub depth_threshold_m: f64,
    /// Maximum probe displacement since contact (m).
    pub max_displacement_m: f64,
    /// Largest angle between the tool axis and `−n` at which the descent may start (rad).
    pub align_tolerance_rad: f64,
    /// Operational-space stiffness K_p (N/m).
    pub kp_n_per_m: f64,
    /// Operational-space damping K_d (N·s/m).
    pub kd_n_s_per_m: f64,
    /// Largest force the operational-space controller commands (N).
    pub max_force_n: f64,
}

impl Default for ProbeConfig {
    fn default() -> Self {
        Self {
            approach_height_m: 0.010,
            approach_speed_m_s: 0.05,
            descend_speed_m_s: 0.01,
            indent_speed_m_s: 0.01,
            retract_speed_m_s: 0.05,
            contact_force_n: 0.05,
            contact_noise_sigmas: 6.0,
            tare_s: 0.1,
            force_threshold_n: 5.0,
            depth_threshold_m: DEFAULT_DEPTH_THRESHOLD_M,
            max_displacement_m: 0.021,
            align_tolerance_rad: 0.02,
            kp_n_per_m: 10_000.0,
            kd_n_s_per_m: 270.0,
            max_force_n: 8.0,
        }
    }
}

/// Default d_thres (m), from the simulator's default layers (see `docs/control.md`).
pub const DEFAULT_DEPTH_THRESHOLD_M: f64 = 0.015;

impl ProbeConfig {
    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), ControlError> {
        check_pos("probe.approach_height_m", self.approach_height_m)?;
        check_pos("probe.approach_speed_m_s", self.approach_speed_m_s)?;
        check_pos("probe.descend_speed_m_s", self.descend_speed_m_s)?;
        check_pos("probe.indent_speed_m_s", self.indent_speed_m_s)?;
        check_pos("probe.retract_speed_m_s", self.retract_speed_m_s)?;
        check_pos("probe.contact_force_n", self.contact_force_n)?;
        let sigmas = self.contact_noise_sigmas;
        check_in(
            "probe.contact_noise_sigmas",
            sigmas,
            (3.0..=100.0).contains(&sigmas),
            "[3, 100]",
        )?;
        check_in(
            "probe.tare_s",
            self.tare_s,
            (0.005..=10.0).contains(&self.tare_s),
            "[0.005, 10] s",
        )?;
        check_pos("probe.force_threshold_n", self.force_threshold_n)?;
        check_pos("probe.depth_threshold_m", self.depth_threshold_m)?;
        check_pos("probe.max_displacement_m", self.max_displacement_m)?;
        check_pos("probe.align_tolerance_rad", self.align_tolerance_rad)?;
        check_nonneg("probe.kp_n_per_m", self.kp_n_per_m)?;
        check_nonneg("probe.kd_n_s_per_m", self.kd_n_s_per_m)?;
        check_pos("probe.max_force_n", self.max_force_n)?;
        if self.contact_force_n >= self.force_threshold_n {
            return Err(ControlError::config(
                "probe.contact_force_n",
                "contact_force_n must be below force_threshold_n",
            ));
        }
        if self.kp_n_per_m <= 0.0 {
            return Err(ControlError::config(
                "probe.kp_n_per_m",
                "kp_n_per_m must be positive",
            ));
        }
        Ok(())
    }

    /// Checks the probing parameters against the trial's safety limits: the force threshold
    /// must lie below the hard force limit, or the safety stage retracts every indentation
    /// before it can reach the threshold.
    pub fn validate_for(&self, safety: &SafetyLimits) -> Result<(), ControlError> {
        if self.force_threshold_n >= safety.hard_force_limit_n {
            return Err(ControlError::config(
                "probe.force_threshold_n",
                format!(
                    "force_threshold_n = {} N must be below [safety] hard_force_limit_n = {} N, or the safety stage retracts every indentation before it reaches the threshold",
                    self.force_threshold_n, safety.hard_force_limit_n
                ),
            ));
        }
        Ok(())
    }

    fn pd(&self) -> CartesianPd {
        CartesianPd {
            kp_n_per_m: self.kp_n_per_m,
            kd_n_s_per_m: self.kd_n_s_per_m,
            max_force_n: self.max_force_n,
        }
    }
}

/// Contour-following parameters (`[strategy.contour]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContourConfig {
    /// Oscillation amplitude A (m).
    pub amplitude_m: f64,
    /// Period of one back-and-forth oscillation (s).
    pub period_s: f64,
    /// Phase lag of the y oscillation behind the x oscillation, as a fraction of the period.
    pub phase_y: f64,
    /// Rate at which the desired position `p_d = p(t) + Δp_xy(t)` is updated (Hz).
    pub update_hz: f64,
    /// Rate at which trace waypoints are emitted (Hz).
    pub waypoint_hz: f64,
    /// Impedance stiffness K_p (N/m).
    pub kp_n_per_m: f64,
    /// Impedance damping K_d (N·s/m).
    pub kd_n_s_per_m: f64,
    /// Pose-error bound E_thres (m).
    pub e_thres_m: f64,
    /// Depth of the desired position below the tip along `−n`: the steady push (m).
    pub push_m: f64,
    /// Longest contour following before it is ended (s).
    pub timeout_s: f64,
    /// Speed into the contact (against the measured reaction force) above which the law's
    /// push into the contact is dropped (m/s); keep it under the safety stage's limit.
    pub max_press_speed_m_s: f64,
    /// Rim-aware tracing: a waypoint is emitted only where a discrete probe would find tumor
    /// (the hit's loading curve, fitted, predicts `f_thres` before `d_thres` from the tip's
    /// indentation and force there), and the trace ends after `rim_waypoints` waypoint slots
    /// in a row that would not. Off: every slot emits, the trace ends at the boundary test.
    pub rim_aware: bool,
    /// Consecutive off-tumor waypoint slots that end the trace (`rim_aware`).
    pub rim_waypoints: u32,
    /// The calibrated tissue map (`seebelow calibrate-tissue` writes it here as well as in
    /// `[location.map]`): with it the rim test assumes no law; the tip's indentation and force
    /// are inverted to the column under it and compared with the column the discrete probe's
    /// test calls tumor (the one reaching f_thres at d_thres). Without it, the hit's fitted
    /// densifying-layer law predicts the indentation at f_thres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rim_map: Option<seebelow_tissue::TissueMap>,
    /// Reverse the sense in which the tip circles (the y oscillation leads instead of lags,
    /// `1 − phase_y`) on every other palpation: a trace drifts across the tumor with the sense
    /// of its circling, so one fixed sense covers one side of the tumor better than the other.
    pub alternate_rotation: bool,
    /// Once the tip has slid off the tumor's wall, follow the rim around the tumor for this
    /// long (s) instead of ending the trace; 0 ends it there as the paper does. Off the wall
    /// the felt slope (lateral over normal reaction) has fallen below `rim_slope_drop` of the
    /// trace's steepest, which reached at least `rim_min_slope`.
    pub follow_rim_s: f64,
    /// Fraction of the trace's steepest felt slope under which the tip is off the wall, in
    /// (0, 1).
    pub rim_slope_drop: f64,
    /// Smallest steepest felt slope that counts as a wall (lateral over normal force).
    pub rim_min_slope: f64,
    /// Following the rim: the tip steers up the wall while its felt slope is below this
    /// fraction of the trace's steepest, in [`rim_slope_drop`](Self::rim_slope_drop), 1).
    pub rim_hold: f64,
    /// Following the rim: the angle (rad) toward the tumor (up the felt slope) by which the
    /// tip steers off the rim's tangent while it is low on the wall, in (0, π/2].
    pub rim_steer_rad: f64,
    /// Following the rim: speed of the desired position along it (m/s).
    pub rim_speed_m_s: f64,
    /// Following the rim: how long the tip may be off the wall (or too lightly in touch)
    /// before the trace ends (s): it lost the tumor.
    pub rim_lost_s: f64,
    /// Following the rim: the desired position's offset across the normal (m). With `push_m`
    /// along it, it sets how the clamped law's force splits: 6 mm against 2 mm puts 95 % of it
    /// across the normal, enough to climb back up the wall.
    pub rim_reach_m: f64,
}

impl Default for ContourConfig {
    fn default() -> Self {
        Self {
            amplitude_m: 0.001,
            period_s: 0.25,
            phase_y: 0.25,
            update_hz: 80.0,
            waypoint_hz: 80.0,
            kp_n_per_m: 100_000.0,
            kd_n_s_per_m: 40.0,
            e_thres_m: 5e-5,
            push_m: 0.002,
            timeout_s: 7.0,
            max_press_speed_m_s: 0.015,
            rim_aware: true,
            rim_waypoints: 8,
            rim_map: None,
            alternate_rotation: true,
            follow_rim_s: 2.0,
            rim_slope_drop: 0.5,
            rim_min_slope: 0.5,
            rim_hold: 0.9,
            rim_steer_rad: std::f64::consts::FRAC_PI_4,
            rim_speed_m_s: 0.01,
            rim_reach_m: 0.006,
            rim_lost_s: 0.2,
        }
    }
}

impl ContourConfig {
    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), ControlError> {
        check_pos("contour.amplitude_m", self.amplitude_m)?;
        check_pos("contour.period_s", self.period_s)?;
        if !(self.phase_y.is_finite() && (0.0..1.0).contains(&self.phase_y)) {
            return Err(ControlError::config(
                "contour.phase_y",
                "phase_y must be in [0, 1)",
            ));
        }
        check_pos("contour.update_hz", self.update_hz)?;
        check_pos("contour.waypoint_hz", self.waypoint_hz)?;
        check_nonneg("contour.kp_n_per_m", self.kp_n_per_m)?;
        check_nonneg("contour.kd_n_s_per_m", self.kd_n_s_per_m)?;
        check_pos("contour.e_thres_m", self.e_thres_m)?;
        check_nonneg("contour.push_m", self.push_m)?;
        check_pos("contour.timeout_s", self.timeout_s)?;
        check_pos("contour.max_press_speed_m_s", self.max_press_speed_m_s)?;
        if self.rim_waypoints == 0 {
            return Err(ControlError::config(
                "contour.rim_waypoints",
                "rim_waypoints must be at least 1",
            ));
        }
        check_nonneg("contour.follow_rim_s", self.follow_rim_s)?;
        let drop = self.rim_slope_drop;
        check_in(
            "contour.rim_slope_drop",
            drop,
            drop > 0.0 && drop < 1.0,
            "(0, 1)",
        )?;
        check_pos("contour.rim_min_slope", self.rim_min_slope)?;
        let hold = self.rim_hold;
        let ok = hold >= drop && hold < 1.0;
        check_in("contour.rim_hold", hold, ok, "[rim_slope_drop, 1)")?;
        let steer = self.rim_steer_rad;
        let ok = steer > 0.0 && steer <= std::f64::consts::FRAC_PI_2;
        check_in("contour.rim_steer_rad", steer, ok, "(0, π/2]")?;
        check_pos("contour.rim_speed_m_s", self.rim_speed_m_s)?;
        check_pos("contour.rim_reach_m", self.rim_reach_m)?;
        check_pos("contour.rim_lost_s", self.rim_lost_s)?;
        if let Some(map) = &self.rim_map {
            map.validate()
                .map_err(|e| ControlError::config("contour.rim_map", e.to_string()))?;
        }
        Ok(())
    }

    /// The clamped impedance law at control period `period` (s).
    pub fn law(&self, period: f64) -> ClampedImpedance {
        ClampedImpedance {
            kp: self.kp_n_per_m,
            kd: self.kd_n_s_per_m,
            e_thres: self.e_thres_m,
            period,
        }
    }

    /// The admissible force f_adm at control period `period` (s) (N).
    pub fn f_adm(&self, period: f64) -> f64 {
        self.law(period).f_adm()
    }
}

/// Where a palpation is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Phase {
    /// Not started.
    #[default]
    Idle,
    /// Moving above the cell and aligning the tool.
    Approach,
    /// Moving down along `−n` until contact.
    Descend,
    /// Indenting until the force or displacement limit.
    Indent,
    /// Contour following on the tumor.
    Contour,
    /// Backing off along `+n`.
    Retract,
    /// Finished; the outcome is ready.
    Done,
}

/// Why contour following ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContourEnd {
    /// `d_z > d_thres` and `f_z < f_thres`: the tumor–muscle boundary.
    Boundary,
    /// The timeout.
    Timeout,
    /// The tip left the tumor (`rim_aware`), or lost the wall while following the rim.
    Rim,
    /// The rim was followed for `follow_rim_s`.
    Followed,
}

/// How a palpation hands its control laws to the robot (`[strategy] command_mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommandOutput {
    /// A Cartesian force computed here every tick ([`CommandMode::Wrench`]).
    #[default]
    Wrench,
    /// The law's equilibrium, stiffness, damping and feed-forward, for the robot's own
    /// impedance controller to close ([`CommandMode::Impedance`]: deoxys, libfranka).
    Impedance,
}

impl CommandOutput {
    /// The robot command modes this output uses.
    pub fn modes(self) -> ModeSet {
        match self {
            CommandOutput::Wrench => ModeSet::of(&[CommandMode::Wrench]),
            CommandOutput::Impedance => ModeSet::of(&[CommandMode::Impedance]),
        }
    }
}

/// The rim test's force floor, as a fraction of `f_thres`: loading-curve samples below it are
/// not fitted, and waypoint slots below it get no verdict (contact geometry, not the layer,
/// dominates there).
pub const RIM_FIT_FLOOR: f64 = 0.2;

/// Rotational stiffness of impedance commands (N·m/rad): holds the tool's orientation.
pub const ROT_K: f64 = 50.0;
/// Rotational damping of impedance commands (N·m·s/rad).
pub const ROT_D: f64 = 5.0;

/// The control law of one tick, before it becomes a wrench or an impedance command.
#[derive(Clone, Copy, Debug)]
enum Law {
    /// No force.
    Idle,
    /// The operational-space PD toward `p_d` moving at `v_d`.
    Pd {
        p_d: Vector3<f64>,
        v_d: Vector3<f64>,
    },
    /// The clamped impedance law toward `p_d`, with the press-speed limit.
    Contour(ContourLaw),
}

/// One tick of the contact-safe law: desired position and velocity, the measured reaction
/// force (base frame) and the press-speed limit.
#[derive(Clone, Copy, Debug)]
struct ContourLaw {
    p_d: Vector3<f64>,
    v_d: Vector3<f64>,
    reaction: Vector3<f64>,
    max_press_speed: f64,
}

/// One palpation: call [`Palpation::begin`], then [`Palpation::step`] every control tick until
/// it reports done, then read [`Palpation::outcome`].
#[derive(Clone, Debug)]
pub struct Palpation {
    probe: ProbeConfig,
    contour: Option<ContourConfig>,
    phase: Phase,
    t_begin: f64,
    t_phase: f64,
    t_last: f64,
    normal: Vector3<f64>,
    axis_x: Vector3<f64>,
    axis_y: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
    above: Vector3<f64>,
    moves: Vec<Move>,
    move_t0: f64,
    set_point: Vector3<f64>,
    ind: Indentation,
    end_force: f64,
    end_depth: f64,
    hit: bool,
    law: Option<ClampedImpedance>,
    desired: Vector3<f64>,
    next_update: f64,
    next_waypoint: f64,
    contour_end: Option<ContourEnd>,
    waypoints: u32,
    output: CommandOutput,
    loading: Vec<(f64, f64)>,
    fit: Option<LoadingFit>,
    off_tumor: u32,
    begun: u64,
    wall: Wall,
    /// With `rim_map`: the deepest column the tumor test calls tumor, the map's inversion of
    /// `(d_thres, f_thres)` (m), fixed by the configs.
    rim_limit: Option<f64>,
    /// The free-air reading at rest before the descent.
    tare: Tare,
    /// Its mean and standard deviation (N), once measured.
    free_air: Option<(f64, f64)>,
}

/// The free-air reading before a descent: its recent level and its noise, robust to a slow
/// trend (drift, a tool still settling), to a sensor that holds samples between updates and to
/// rare spikes.
#[derive(Clone, Debug, Default)]
struct Tare {
    /// The last reading.
    last: Option<f64>,
    /// Exponential average of the readings (N).
    level: Option<f64>,
    /// |first difference| of every changed reading (N), sized at `begin` so that a tick never
    /// allocates.
    diffs: Vec<f64>,
}

impl Tare {
    /// A tare with room for `ticks` readings.
    fn with_capacity(ticks: usize) -> Self {
        Self {
            diffs: Vec::with_capacity(ticks),
            ..Self::default()
        }
    }

    /// Feeds one valid reading `f` (N); `weight` is the tick's share of the tare window: the
    /// level averages over the last quarter of it.
    fn add(&mut self, f: f64, weight: f64) {
        if !f.is_finite() {
            return;
        }
        if let Some(prev) = self.last
            && f != prev
            && self.diffs.len() < self.diffs.capacity()
        {
            self.diffs.push((f - prev).abs());
        }
        self.last = Some(f);
        let a = (4.0 * weight).clamp(1e-6, 1.0);
        self.level = Some(self.level.map_or(f, |l| l + a * (f - l)));
    }

    /// The level and the noise's standard deviation (N): white noise of deviation σ has
    /// first differences of deviation √2·σ, whose median absolute value is 0.6745·√2·σ; a trend
    /// barely moves them, a spike moves two of them.
    fn level(&mut self) -> (f64, f64) {
        let n = self.diffs.len();
        let sigma = match n {
            0 => 0.0,
            _ => {
                let (_, m, _) = self.diffs.select_nth_unstable_by(n / 2, f64::total_cmp);
                *m / (0.6745 * std::f64::consts::SQRT_2)
            }
        };
        (self.level.unwrap_or(0.0), sigma)
    }
}

/// What a trace has felt of the tumor's wall: the steepest felt slope so far, the last
/// direction up the slope, and since when it follows the rim.
#[derive(Clone, Copy, Debug, Default)]
struct Wall {
    steepest: f64,
    uphill: Option<Vector3<f64>>,
    rim_since: Option<f64>,
    /// Following the rim: since when the tip has been off the wall.
    lost_since: Option<f64>,
}

/// What one tick felt of the wall (all false for too light a touch).
#[derive(Clone, Copy, Debug, Default)]
struct Felt {
    /// The force along the normal reached `RIM_FIT_FLOOR · f_thres`.
    touch: bool,
    /// Slope under `rim_hold` of the steepest: low on the wall.
    low: bool,
    /// Slope under `rim_slope_drop` of the steepest: off the wall.
    off: bool,
}

impl Palpation {
    /// A palpation controller; `contour` enables contour following after hits.
    pub fn new(probe: ProbeConfig, contour: Option<ContourConfig>) -> Result<Self, ControlError> {
        probe.validate()?;
        if let Some(c) = &contour {
            c.validate()?;
        }
        let rim_limit = contour
            .as_ref()
            .and_then(|c| c.rim_map.as_ref())
            .and_then(|m| m.invert(probe.depth_threshold_m, probe.force_threshold_n))
            .map(|i| i.column_m);
        Ok(Self {
            rim_limit,
            probe,
            contour,
            phase: Phase::Idle,
            t_begin: 0.0,
            t_phase: 0.0,
            t_last: 0.0,
            normal: Vector3::z(),
            axis_x: Vector3::x(),
            axis_y: Vector3::y(),
            orientation: UnitQuaternion::identity(),
            above: Vector3::zeros(),
            moves: Vec::new(),
            move_t0: 0.0,
            set_point: Vector3::zeros(),
            ind: Indentation::new(-Vector3::z(), 0.1, Vector3::zeros()),
            end_force: 0.0,
            end_depth: 0.0,
            hit: false,
            law: None,
            desired: Vector3::zeros(),
            next_update: 0.0,
            next_waypoint: 0.0,
            contour_end: None,
            waypoints: 0,
            output: CommandOutput::Wrench,
            loading: Vec::new(),
            fit: None,
            off_tumor: 0,
            begun: 0,
            wall: Wall::default(),
            tare: Tare::default(),
            free_air: None,
        })
    }

    /// The same palpation sending its laws as `output`.
    pub fn with_output(mut self, output: CommandOutput) -> Self {
        self.output = output;
        self
    }

    /// How the laws reach the robot.
    pub fn output(&self) -> CommandOutput {
        self.output
    }

    /// The probing parameters.
    pub fn probe(&self) -> &ProbeConfig {
        &self.probe
    }

    /// The contour-following parameters, when enabled.
    pub fn contour(&self) -> Option<&ContourConfig> {
        self.contour.as_ref()
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Why contour following ended, if it ran.
    pub fn contour_end(&self) -> Option<ContourEnd> {
        self.contour_end
    }

    /// The free-air reading measured before this palpation's descent: its mean and standard
    /// deviation along the tool axis (N), once measured.
    pub fn free_air(&self) -> Option<(f64, f64)> {
        self.free_air
    }

    /// Waypoints emitted in this palpation.
    pub fn waypoints(&self) -> u32 {
        self.waypoints
    }

    /// Starts a palpation of `target` from the state in `input`.
    pub fn begin(&mut self, target: &GridCell, input: &ControlInput) -> Result<(), ControlError> {
        let n = target.normal.na();
        let n = n
            .try_normalize(1e-9)
            .filter(|v| v.iter().all(|c| c.is_finite()))
            .ok_or_else(|| {
                ControlError::input(format!(
                    "cell normal {:?} is not a unit vector",
                    target.normal
                ))
            })?;
        if !target.point.is_finite() {
            return Err(ControlError::input(format!(
                "cell point {:?} is not finite",
                target.point
            )));
        }
        if !input.robot.pose.is_finite() {
            return Err(ControlError::input("robot pose is not finite"));
        }
        if !(input.dt > 0.0 && input.dt.is_finite()) {
            return Err(ControlError::input(format!(
                "control period {} is not positive",
                input.dt
            )));
        }
        let (ax, ay) = tangent_axes(&n);
        self.begun += 1;
        self.normal = n;
        self.axis_x = ax;
        self.axis_y = ay;
        self.orientation = tool_orientation(&input.robot.pose.orientation.na(), &n);
        self.above = target.point.na() + n * self.probe.approach_height_m;
        let p = input.robot.pose.position.na();
        // Lift to the approach plane first when the tip is below it.
        let lift = p + n * (self.above - p).dot(&n).max(0.0);
        let v = self.probe.approach_speed_m_s;
        self.moves = vec![
            Move::with_peak_speed(p, lift, v, 0.0),
            Move::with_peak_speed(lift, self.above, v, 0.05),
        ];
        self.moves.retain(|m| m.duration > 0.0);
        self.t_begin = input.t;
        self.t_phase = input.t;
        self.t_last = input.t;
        self.move_t0 = input.t;
        self.ind = Indentation::new(-n, self.probe.contact_force_n, p);
        self.end_force = 0.0;
        self.end_depth = 0.0;
        self.hit = false;
        self.law = self.contour.as_ref().map(|c| c.law(input.dt));
        self.contour_end = None;
        self.waypoints = 0;
        self.loading.clear();
        self.fit = None;
        self.off_tumor = 0;
        self.wall = Wall::default();
        // Room for every reading of the tare window (with a margin): no tick allocates.
        self.tare = Tare::with_capacity((2.0 * self.probe.tare_s / input.dt).ceil() as usize + 8);
        self.free_air = None;
        self.set_point = p;
        self.phase = Phase::Approach;
        Ok(())
    }

    /// One control tick.
    pub fn step(&mut self, input: &ControlInput) -> StrategyStep {
        let t = input.t;
        self.t_last = t;
        let p = input.robot.pose.position.na();
        let v = input.robot.twist.linear.na();
        let f_z = -input.force.force.z;
        let mut waypoint = None;
        let law = match self.phase {
            Phase::Idle | Phase::Done => Law::Idle,
            Phase::Approach => {
                let (p_d, v_d, finished) = self.track_moves(t);
                let tool_z = input.robot.pose.orientation.na() * Vector3::z();
                let aligned = tool_z.angle(&-self.normal) <= self.probe.align_tolerance_rad;
                let there = (p - self.above).norm() < 1e-3;
                let late = t - self.t_phase > self.total_move_time() + 3.0;
                if finished && ((aligned && there) || late) {
                    self.enter(Phase::Descend, t);
                    self.set_point = self.above;
                }
                Law::Pd { p_d, v_d }
            }
            Phase::Descend if t - self.t_phase < self.probe.tare_s => {
                // At rest in free air: the sensor's level and noise, now.
                if input.force.valid != 0 {
                    self.tare.add(f_z, input.dt / self.probe.tare_s);
                }
                self.set_point = self.above;
                Law::Pd {
                    p_d: self.above,
                    v_d: Vector3::zeros(),
                }
            }
            Phase::Descend => {
                let axis = -self.normal;
                if self.free_air.is_none() {
                    let level = self.tare.level();
                    self.free_air = Some(level);
                    let margin =
                        (self.probe.contact_noise_sigmas * level.1).max(self.probe.contact_force_n);
                    self.ind.contact_force = level.0 + margin;
                }
                let s = self.probe.descend_speed_m_s * (t - self.t_phase - self.probe.tare_s);
                self.set_point = self.above + axis * s;
                let v_d = axis * self.probe.descend_speed_m_s;
                self.ind.update(&p, f_z);
                if self.ind.contact.is_some() {
                    self.enter(Phase::Indent, t);
                } else if s > self.probe.approach_height_m + self.probe.max_displacement_m {
                    // Nothing there: report no contact.
                    self.finish_indent(0.0, 0.0, t, &p);
                }
                Law::Pd {
                    p_d: self.set_point,
                    v_d,
                }
            }
            Phase::Indent => {
                let axis = -self.normal;
                let v_i = self.probe.indent_speed_m_s;
                self.set_point += axis * (v_i * input.dt);
                let d = self.ind.update(&p, f_z);
                self.loading.push((d, f_z));
                let lead = (self.set_point - p).dot(&axis);
                let stalled = lead > self.probe.max_force_n / self.probe.kp_n_per_m + 0.005;
                if f_z >= self.probe.force_threshold_n
                    || d >= self.probe.max_displacement_m
                    || stalled
                {
                    self.finish_indent(f_z, d, t, &p);
                    if self.phase == Phase::Contour {
                        waypoint = Some(p);
                        self.waypoints += 1;
                        self.next_waypoint = t + 1.0 / self.contour_cfg().waypoint_hz;
                    }
                }
                Law::Pd {
                    p_d: self.set_point,
                    v_d: axis * v_i,
                }
            }
            Phase::Contour => {
                let cfg = self.contour_cfg().clone();
                let tc = t - self.t_phase;
                let reaction = input.robot.pose.orientation.na() * input.force.force.na();
                let felt = self.feel_wall(&reaction, t, &cfg);
                let rim = self.rim_direction(felt.low, &cfg);
                if t + 1e-9 >= self.next_update {
                    let lateral = match rim {
                        Some(dir) => dir * cfg.rim_reach_m,
                        None => {
                            let dx = self.osc(&cfg).offset(tc);
                            let dy = self.osc(&cfg).offset(tc + self.lag_y(&cfg) * cfg.period_s);
                            self.axis_x * dx + self.axis_y * dy
                        }
                    };
                    self.desired = p + lateral - self.normal * cfg.push_m;
                    self.next_update += 1.0 / cfg.update_hz;
                }
                let d = self.ind.update(&p, f_z);
                let mut left = false;
                if t + 1e-9 >= self.next_waypoint {
                    self.next_waypoint += 1.0 / cfg.waypoint_hz;
                    // Following the rim, the wall itself is the test: a slot is on it unless
                    // the touch is too light or the felt slope has collapsed (off the wall).
                    let verdict = match self.wall.rim_since {
                        Some(_) => Some(felt.touch && !felt.off),
                        None => self.on_tumor(d, f_z, &cfg),
                    };
                    let following = self.wall.rim_since.is_some();
                    match verdict {
                        Some(true) => {
                            waypoint = Some(p);
                            self.waypoints += 1;
                            self.off_tumor = 0;
                            self.wall.lost_since = None;
                        }
                        Some(false) if following => {
                            let since = *self.wall.lost_since.get_or_insert(t);
                            left = t - since >= cfg.rim_lost_s;
                        }
                        Some(false) => {
                            self.off_tumor += 1;
                            left = self.off_tumor >= cfg.rim_waypoints;
                        }
                        None => {}
                    }
                    // A trace the tumor criterion sees leave (a deep tumor's wall fails it
                    // early) follows the rim instead, once it has felt a wall.
                    if left && self.wall.rim_since.is_none() && self.start_rim(t, &cfg) {
                        left = false;
                        self.off_tumor = 0;
                    }
                }
                let v_d = match rim {
                    Some(dir) => dir * cfg.rim_speed_m_s,
                    None => {
                        let vx = self.osc(&cfg).velocity(tc);
                        let vy = self
                            .osc(&cfg)
                            .velocity(tc + self.lag_y(&cfg) * cfg.period_s);
                        self.axis_x * vx + self.axis_y * vy
                    }
                };
                let followed = self
                    .wall
                    .rim_since
                    .is_some_and(|t0| t - t0 >= cfg.follow_rim_s);
                let end = if d > self.probe.depth_threshold_m && f_z < self.probe.force_threshold_n
                {
                    Some(ContourEnd::Boundary)
                } else if left {
                    Some(ContourEnd::Rim)
                } else if followed {
                    Some(ContourEnd::Followed)
                } else if tc >= cfg.timeout_s {
                    Some(ContourEnd::Timeout)
                } else {
                    None
                };
                let law = Law::Contour(ContourLaw {
                    p_d: self.desired,
                    v_d,
                    reaction,
                    max_press_speed: cfg.max_press_speed_m_s,
                });
                if let Some(end) = end {
                    self.contour_end = Some(end);
                    if waypoint.is_none() && end != ContourEnd::Rim && !cfg.rim_aware {
                        waypoint = Some(p);
                        self.waypoints += 1;
                    }
                    self.start_retract(&p, t);
                }
                law
            }
            Phase::Retract => {
                let (p_d, v_d, finished) = self.track_moves(t);
                let there = (p - p_d).norm() < 1e-3;
                if finished && (there || t - self.t_phase > self.total_move_time() + 1.0) {
                    self.enter(Phase::Done, t);
                }
                Law::Pd { p_d, v_d }
            }
        };
        let command = match self.output {
            CommandOutput::Wrench => {
                let force = self.wrench(&law, &p, &v, input.dt);
                let mut command = RobotCommand::wrench(Vec3::from(force), self.orientation.into());
                command.target.position = Vec3::from(self.set_point);
                command
            }
            CommandOutput::Impedance => self.impedance(&law, &p, &v, input.dt),
        };
        StrategyStep {
            command,
            status: if self.phase == Phase::Done {
                StrategyStatus::Done
            } else {
                StrategyStatus::Running
            },
            emit_waypoint: waypoint.is_some() as u8,
            waypoint: waypoint.map_or(Vec3::ZERO, Vec3::from),
        }
    }

    /// The observation so far (complete once the phase is [`Phase::Done`]); `cell` is 0.
    pub fn outcome(&self) -> Observation {
        let contact = self.ind.contact.unwrap_or(self.ind.deepest);
        Observation {
            cell: 0,
            stiffness: stiffness(self.end_force, self.end_depth),
            hit: self.hit as u8,
            contact: Vec3::from(contact),
            deepest: Vec3::from(self.ind.deepest),
            max_force: self.ind.max_force,
            displacement: self.end_depth,
            duration: self.t_last - self.t_begin,
        }
    }

    /// The force (N) a law commands in wrench mode.
    fn wrench(&self, law: &Law, p: &Vector3<f64>, v: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        match *law {
            Law::Idle => Vector3::zeros(),
            Law::Pd { p_d, v_d } => self.probe.pd().force(p, v, &p_d, &v_d),
            Law::Contour(c) => {
                let law = self.law.unwrap_or_else(|| self.contour_cfg().law(dt));
                limit_press(
                    law.force(&(c.p_d - p), &(c.v_d - v)),
                    v,
                    &c.reaction,
                    c.max_press_speed,
                )
            }
        }
    }

    /// The impedance command (equilibrium, stiffness, damping, feed-forward) that makes the
    /// robot's own controller apply the same law: `K·e + D·(v_d − v)` with `e` the clamped
    /// position error and `D·v_d` as feed-forward.
    fn impedance(&self, law: &Law, p: &Vector3<f64>, v: &Vector3<f64>, dt: f64) -> RobotCommand {
        let target = |e: Vector3<f64>| Pose {
            position: Vec3::from(p + e),
            orientation: self.orientation.into(),
        };
        let gains = |kp: f64, kd: f64| Impedance {
            stiffness_n_per_m: Vec3::new(kp, kp, kp),
            rotational_stiffness_nm_per_rad: Vec3::new(ROT_K, ROT_K, ROT_K),
            damping_n_s_per_m: Vec3::new(kd, kd, kd),
            rotational_damping_nm_s_per_rad: Vec3::new(ROT_D, ROT_D, ROT_D),
            damping_ratio: 0.0,
        };
        match *law {
            Law::Idle => {
                RobotCommand::impedance(target(Vector3::zeros()), gains(0.0, 0.0), Vec3::ZERO)
            }
            Law::Pd { p_d, v_d } => {
                let (kp, kd) = (self.probe.kp_n_per_m, self.probe.kd_n_s_per_m);
                let (e, ff) = (p_d - p, v_d * kd);
                // The same bound as the PD's: |K·e + D·v_d| ≤ max_force.
                let f = (e * kp + ff).norm();
                let s = if f > self.probe.max_force_n {
                    self.probe.max_force_n / f
                } else {
                    1.0
                };
                RobotCommand::impedance(target(e * s), gains(kp, kd), Vec3::from(ff * s))
            }
            Law::Contour(c) => {
                let law = self.law.unwrap_or_else(|| self.contour_cfg().law(dt));
                let mut e = clamp_norm(c.p_d - p, law.e_thres);
                let mut ff = clamp_norm(c.v_d, 2.0 * law.e_thres / law.period) * law.kd;
                // As `limit_press`: moving into the contact too fast drops the push into it.
                if let Some(out) = c.reaction.try_normalize(1e-9)
                    && -v.dot(&out) > c.max_press_speed
                {
                    e += out * (-e.dot(&out)).max(0.0);
                    ff += out * (-ff.dot(&out)).max(0.0);
                }
                RobotCommand::impedance(target(e), gains(law.kp, law.kd), Vec3::from(ff))
            }
        }
    }

    fn contour_cfg(&self) -> &ContourConfig {
        // Only called in the contour phase, which is entered only with a config.
        static DEFAULT: std::sync::OnceLock<ContourConfig> = std::sync::OnceLock::new();
        self.contour
            .as_ref()
            .unwrap_or_else(|| DEFAULT.get_or_init(ContourConfig::default))
    }

    /// The y oscillation's lag behind x (fraction of the period): `phase_y`, or `1 − phase_y`
    /// (the other sense of circling) on every second palpation with `alternate_rotation`.
    fn lag_y(&self, cfg: &ContourConfig) -> f64 {
        match cfg.alternate_rotation && self.begun.is_multiple_of(2) {
            true => (1.0 - cfg.phase_y).rem_euclid(1.0),
            false => cfg.phase_y,
        }
    }

    fn osc(&self, cfg: &ContourConfig) -> Oscillation {
        Oscillation {
            amplitude: cfg.amplitude_m,
            period: cfg.period_s,
        }
    }

    /// Whether a discrete probe at the tip's place would find tumor. With `rim_map`: the
    /// column the map inverts from the indentation since first touch `d` (m) and the force
    /// `f_z` (N) here, against the column that reaches f_thres at d_thres. Without it: from the
    /// hit's fitted loading curve (its half force), `d − s₀` and `f_z` predict the indentation
    /// at `f_thres`, compared with `d_thres`. `None` (no verdict) below the force floor;
    /// always true without `rim_aware` or without a map or fit.
    fn on_tumor(&self, d: f64, f_z: f64, cfg: &ContourConfig) -> Option<bool> {
        let f_t = self.probe.force_threshold_n;
        if let Some(map) = cfg.rim_map.as_ref().filter(|_| cfg.rim_aware) {
            if f_z.is_nan() || f_z < RIM_FIT_FLOOR * f_t {
                return None;
            }
            let here = map.invert(d, f_z)?.column_m;
            return Some(here < self.rim_limit?);
        }
        let Some(fit) = self.fit.filter(|_| cfg.rim_aware) else {
            return Some(true);
        };
        if f_z.is_nan() || f_z < RIM_FIT_FLOOR * f_t {
            return None;
        }
        let delta = d - fit.offset_m;
        let at = indentation_at(delta, f_z, fit.half_force_n, f_t)?;
        Some(at + fit.offset_m < self.probe.depth_threshold_m)
    }

    /// Updates what the trace felt of the wall from the reaction (base frame): the felt slope
    /// `|f − (f·n)n| / f·n` against the steepest so far (a wall once that reached
    /// `rim_min_slope`). Starts following the rim once the tip is off the wall.
    fn feel_wall(&mut self, reaction: &Vector3<f64>, t: f64, cfg: &ContourConfig) -> Felt {
        let along = reaction.dot(&self.normal);
        let none = Felt::default();
        if along.is_nan() || along < RIM_FIT_FLOOR * self.probe.force_threshold_n {
            return none;
        }
        let across = reaction - self.normal * along;
        let slope = felt_slope(reaction, &self.normal);
        if !slope.is_finite() {
            return none;
        }
        if let Some(up) = (-across).try_normalize(1e-3 * along) {
            self.wall.uphill = Some(up);
        }
        self.wall.steepest = self.wall.steepest.max(slope);
        let wall = self.wall.steepest >= cfg.rim_min_slope;
        let felt = Felt {
            touch: true,
            low: wall && slope < cfg.rim_hold * self.wall.steepest,
            off: wall && slope < cfg.rim_slope_drop * self.wall.steepest,
        };
        if felt.off {
            self.start_rim(t, cfg);
        }
        felt
    }

    /// Starts following the rim at `t` when it is enabled, not started yet and the trace has
    /// felt a wall; whether it is following now.
    fn start_rim(&mut self, t: f64, cfg: &ContourConfig) -> bool {
        let can = cfg.follow_rim_s > 0.0 && self.wall.steepest >= cfg.rim_min_slope;
        if can && self.wall.rim_since.is_none() {
            self.wall.rim_since = Some(t);
        }
        self.wall.rim_since.is_some()
    }

    /// While following the rim, the unit direction of the desired motion: along the rim
    /// (`n × up`, in the palpation's sense of circling), turned by `rim_steer_rad` up the felt
    /// slope while the tip is off the wall. `None` before the rim is reached.
    fn rim_direction(&self, low: bool, cfg: &ContourConfig) -> Option<Vector3<f64>> {
        self.wall.rim_since?;
        let up = self.wall.uphill?;
        let sense = match cfg.alternate_rotation && self.begun.is_multiple_of(2) {
            true => -1.0,
            false => 1.0,
        };
        let along = self.normal.cross(&up) * sense;
        let dir = match low {
            true => along * cfg.rim_steer_rad.cos() + up * cfg.rim_steer_rad.sin(),
            false => along,
        };
        dir.try_normalize(1e-9)
    }

    fn enter(&mut self, phase: Phase, t: f64) {
        self.phase = phase;
        self.t_phase = t;
    }

    fn total_move_time(&self) -> f64 {
        self.moves.iter().map(|m| m.duration).sum()
    }

    /// Set point and its velocity along the queued moves, and whether they are all done.
    fn track_moves(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, bool) {
        let mut s = t - self.move_t0;
        for m in &self.moves {
            if s < m.duration {
                return (m.position(s), m.velocity(s), false);
            }
            s -= m.duration;
        }
        match self.moves.last() {
            Some(m) => (m.to, Vector3::zeros(), true),
            None => (self.set_point, Vector3::zeros(), true),
        }
    }

    fn finish_indent(&mut self, f_z: f64, d: f64, t: f64, p: &Vector3<f64>) {
        self.end_force = f_z;
        self.end_depth = d;
        self.hit = self.ind.contact.is_some()
            && is_tumor(
                f_z,
                d,
                self.probe.force_threshold_n,
                self.probe.depth_threshold_m,
            );
        if self.hit && self.contour.as_ref().is_some_and(|c| c.rim_aware) {
            let (d, f): (Vec<f64>, Vec<f64>) = self.loading.iter().copied().unzip();
            self.fit = fit_loading(&d, &f, RIM_FIT_FLOOR * self.probe.force_threshold_n);
        }
        if self.hit && self.contour.is_some() {
            self.enter(Phase::Contour, t);
            self.next_update = t;
            self.next_waypoint = t;
            self.desired = self.set_point;
        } else {
            self.start_retract(p, t);
        }
    }

    fn start_retract(&mut self, p: &Vector3<f64>, t: f64) {
        // Back along +n to the approach height above the contact plane (or the start plane).
        let reference = self
            .ind
            .contact
            .unwrap_or(self.above - self.normal * self.probe.approach_height_m);
        let rise = (reference - p).dot(&self.normal).max(0.0) + self.probe.approach_height_m;
        let to = p + self.normal * rise;
        self.moves = vec![Move::with_peak_speed(
            *p,
            to,
            self.probe.retract_speed_m_s,
            0.05,
        )];
        self.move_t0 = t;
        self.set_point = to;
        self.enter(Phase::Retract, t);
    }
}

/// Drops the part of `f` that pushes into the contact while the tip moves into it faster than
/// `max_speed` (m/s); `reaction` is the measured contact force in the base frame (N). The
/// result is never longer than `f`.
pub fn limit_press(
    f: Vector3<f64>,
    v: &Vector3<f64>,
    reaction: &Vector3<f64>,
    max_speed: f64,
) -> Vector3<f64> {
    let Some(out) = reaction.try_normalize(1e-9) else {
        return f;
    };
    if -v.dot(&out) > max_speed {
        let into = -f.dot(&out);
        if into > 0.0 {
            return f + out * into;
        }
    }
    f
}

/// Tangent axes of a surface with unit normal `n`: the base x and y axes projected onto the
/// tangent plane (Gram–Schmidt), so that they are the grid's axes for an axis-aligned grid.
pub fn tangent_axes(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let x = Vector3::x() - n * n.x;
    let x = x
        .try_normalize(1e-6)
        .unwrap_or_else(|| (Vector3::y() - n * n.y).normalize());
    let y = n.cross(&x);
    (x, y)
}

/// The tool orientation whose z axis is `−n`, reached from `current` by the shortest rotation.
pub fn tool_orientation(current: &UnitQuaternion<f64>, n: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = current * Vector3::z();
    let want = -n;
    let turn = UnitQuaternion::rotation_between(&z, &want).unwrap_or_else(|| {
        // Antiparallel: turn by π about any axis perpendicular to z.
        let (ax, _) = tangent_axes(&z);
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(ax), std::f64::consts::PI)
    });
    turn * current
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_second_palpation_circles_the_other_way() {
        let cfg = ContourConfig::default();
        let mut p = Palpation::new(ProbeConfig::default(), Some(cfg.clone())).unwrap();
        // The signed area the (Δx, Δy) path sweeps over one period: its sign is the sense.
        let sense = |p: &Palpation| {
            let osc = p.osc(&cfg);
            let lag = p.lag_y(&cfg) * cfg.period_s;
            let n = 1000;
            let pt = |k: usize| {
                let t = cfg.period_s * k as f64 / n as f64;
                (osc.offset(t), osc.offset(t + lag))
            };
            (0..n)
                .map(|k| {
                    let (a, b) = (pt(k), pt(k + 1));
                    a.0 * b.1 - b.0 * a.1
                })
                .sum::<f64>()
        };
        p.begun = 1;
        let first = sense(&p);
        p.begun = 2;
        let second = sense(&p);
        p.begun = 3;
        assert!(first.abs() > 1e-7, "{first}");
        assert!(
            (first + second).abs() < 1e-9 * first.abs().max(1.0),
            "{first} {second}"
        );
        assert_eq!(sense(&p), first);
        let fixed = ContourConfig {
            alternate_rotation: false,
            ..cfg.clone()
        };
        p.begun = 2;
        assert_eq!(p.lag_y(&fixed), fixed.phase_y);
    }

    #[test]
    fn the_rim_is_followed_once_the_felt_slope_collapses_and_steered_up_while_low() {
        let cfg = ContourConfig::default();
        let mut p = Palpation::new(ProbeConfig::default(), Some(cfg.clone())).unwrap();
        p.begun = 1;
        // The tumor lies toward −x: the reaction leans +x (down the slope), |across| / along
        // is the felt slope.
        let reaction = |slope: f64| Vector3::new(4.0 * slope, 0.0, 4.0);
        let top = p.feel_wall(&reaction(0.1), 0.0, &cfg);
        assert!(
            top.touch && !top.low && !top.off,
            "the top: no wall felt yet"
        );
        assert!(p.rim_direction(false, &cfg).is_none(), "no rim yet");
        let steep = p.feel_wall(&reaction(1.2), 0.1, &cfg);
        assert!(!steep.low && !steep.off);
        // Under rim_hold (0.9) of the steepest: low on the wall, not yet off it.
        let low = p.feel_wall(&reaction(0.8), 0.2, &cfg);
        assert!(low.low && !low.off);
        assert!(p.wall.rim_since.is_none());
        // Under rim_slope_drop (0.5): off; following starts.
        assert!(p.feel_wall(&reaction(0.4), 0.3, &cfg).off);
        assert_eq!(p.wall.rim_since, Some(0.3));
        let up = -Vector3::x();
        assert!((p.wall.uphill.unwrap() - up).norm() < 1e-12);
        // On the wall: along the rim (n × up). Low: turned up by rim_steer_rad.
        let along = p.rim_direction(false, &cfg).unwrap();
        assert!(
            (along - Vector3::z().cross(&up)).norm() < 1e-12,
            "{along:?}"
        );
        let turned = p.rim_direction(true, &cfg).unwrap();
        assert!(
            (turned.dot(&up) - cfg.rim_steer_rad.sin()).abs() < 1e-12,
            "{turned:?}"
        );
        assert!((turned.dot(&along) - cfg.rim_steer_rad.cos()).abs() < 1e-12);
        // The other sense on every second palpation.
        p.begun = 2;
        assert!((p.rim_direction(false, &cfg).unwrap() + along).norm() < 1e-12);
        // A light touch (under 0.2·f_thres) feels nothing and keeps the last direction up.
        let light = p.feel_wall(&Vector3::new(0.0, 0.5, 0.5), 0.4, &cfg);
        assert!(!light.touch && !light.low && !light.off);
        assert!((p.wall.uphill.unwrap() - up).norm() < 1e-12);
        // follow_rim_s = 0: the slope is felt, the rim never followed (the paper's trace).
        let off = ContourConfig {
            follow_rim_s: 0.0,
            ..cfg.clone()
        };
        let mut q = Palpation::new(ProbeConfig::default(), Some(off.clone())).unwrap();
        for (k, s) in [0.1, 1.2, 0.3].into_iter().enumerate() {
            q.feel_wall(&reaction(s), k as f64, &off);
        }
        assert!(!q.start_rim(3.0, &off));
        assert!(q.wall.rim_since.is_none() && q.rim_direction(true, &off).is_none());
        // A trace that never met a wall (steepest under rim_min_slope) is never low or off,
        // and the tumor criterion's end does not turn into following the rim.
        let mut r = Palpation::new(ProbeConfig::default(), Some(cfg.clone())).unwrap();
        r.feel_wall(&reaction(0.4), 0.0, &cfg);
        let flat = r.feel_wall(&reaction(0.1), 0.1, &cfg);
        assert!(!flat.low && !flat.off);
        assert!(!r.start_rim(0.2, &cfg));
        // Once a wall was felt, it does.
        r.feel_wall(&reaction(0.9), 0.3, &cfg);
        assert!(r.start_rim(0.4, &cfg));
        assert_eq!(r.wall.rim_since, Some(0.4));
    }

    /// Drives one palpation's approach and descent over a spring surface at z = 0 (300 N/m
    /// under it) with an ideal robot (the tip is where the set point was) and a sensor reading
    /// `bias + drift·t + N(0, σ²)`; the tip's height at first contact, `None` without one.
    fn first_contact(
        probe: ProbeConfig,
        bias: f64,
        drift: f64,
        sigma: f64,
        seed: u64,
    ) -> Option<f64> {
        let mut palp = Palpation::new(probe, None).unwrap();
        let cell = GridCell {
            u: 0,
            v: 0,
            point: Vec3::ZERO,
            normal: Vec3::Z,
            valid: 1,
        };
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut gauss = || {
            let (u1, u2) = (uniform().max(1e-300), uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let mut input = ControlInput {
            t: 0.0,
            dt: 1e-3,
            ..Default::default()
        };
        input.robot.pose.position = Vec3::new(0.0, 0.0, 0.03);
        input.robot.pose.orientation =
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0).into();
        palp.begin(&cell, &input).unwrap();
        for _ in 0..20_000 {
            let z = input.robot.pose.position.z;
            let f_z = 300.0 * (-z).max(0.0) + bias + drift * input.t + sigma * gauss();
            input.force.force = Vec3::new(0.0, 0.0, -f_z);
            input.force.valid = 1;
            let step = palp.step(&input);
            if let Some(c) = palp.ind.contact {
                return Some(c.z);
            }
            if palp.phase() == Phase::Done {
                return None;
            }
            input.t += input.dt;
            input.robot.t = input.t;
            input.robot.pose.position = step.command.target.position;
            input.robot.pose.orientation = step.command.target.orientation;
        }
        None
    }

    #[test]
    fn with_a_map_the_rim_test_inverts_the_column_and_assumes_no_law() {
        // A bonded Hertz layer h thick stiffening as it thins: not the densifying law.
        let law = |h: f64, d: f64| {
            let chi = (0.0025 * d).sqrt() / h;
            16.0 / 9.0 * 20e3 * 0.05 * d.powf(1.5) * (1.0 + 1.133 * chi) / (1.0 - d / h).powi(2)
        };
        // Indentation at force f over column h, by bisection.
        let at = |h: f64, f: f64| {
            let (mut lo, mut hi) = (0.0, h * 0.999);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if law(h, mid) < f { lo = mid } else { hi = mid }
            }
            0.5 * (lo + hi)
        };
        let refs: Vec<seebelow_tissue::ReferenceCurve> = [0.006, 0.009, 0.013, 0.018, 0.029]
            .iter()
            .map(|&h| seebelow_tissue::ReferenceCurve {
                depth_m: h,
                samples: (1..=600)
                    .map(|k| {
                        let f = 6.0 * k as f64 / 600.0;
                        (at(h, f), f)
                    })
                    .collect(),
            })
            .collect();
        let map = seebelow_tissue::TissueMap::calibrate(&refs, &Default::default())
            .unwrap()
            .map;
        let probe = ProbeConfig {
            depth_threshold_m: at(0.015, 5.0),
            ..ProbeConfig::default()
        };
        let cfg = ContourConfig {
            rim_map: Some(map),
            ..ContourConfig::default()
        };
        cfg.validate().unwrap();
        let p = Palpation::new(probe, Some(cfg.clone())).unwrap();
        // No fit at all: the map alone decides, at any force over the floor.
        for f in [1.5, 3.0, 5.0] {
            assert_eq!(
                p.on_tumor(at(0.012, f), f, &cfg),
                Some(true),
                "12 mm at {f} N"
            );
            assert_eq!(
                p.on_tumor(at(0.020, f), f, &cfg),
                Some(false),
                "20 mm at {f} N"
            );
        }
        assert_eq!(
            p.on_tumor(at(0.012, 0.5), 0.5, &cfg),
            None,
            "under the floor"
        );
        let off = ContourConfig {
            rim_aware: false,
            ..cfg.clone()
        };
        assert_eq!(p.on_tumor(at(0.020, 3.0), 3.0, &off), Some(true));
        // A map that is not one is refused by key.
        let mut bad = cfg.clone();
        if let Some(m) = bad.rim_map.as_mut() {
            m.depths_m.reverse();
        }
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("contour.rim_map"), "{err}");
    }

    #[test]
    fn the_tare_measures_noise_through_a_trend_and_held_samples() {
        // σ = 0.03 N white noise (a fixed pseudo-random sequence) on a ramp of 0.5 N/s, sampled
        // at half the loop's rate and held between samples, 400 ticks.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut gauss = || {
            let mut u = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let (a, b) = (u().max(1e-300), u());
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        };
        let mut tare = Tare::with_capacity(400);
        let mut held = 0.0;
        for i in 0..400 {
            if i % 2 == 0 {
                held = 0.3 + 0.5 * (i as f64 * 1e-3) + 0.03 * gauss();
            }
            // Two spikes (a glitch of 1.3 N) do not count as noise.
            let spike = if i == 51 || i == 121 { 1.3 } else { 0.0 };
            tare.add(held + spike, 1.0 / 400.0);
        }
        let (level, sigma) = tare.level();
        assert!((sigma - 0.03).abs() < 0.008, "{sigma}");
        // The level is recent: the ramp's end (0.3 + 0.2 N) less the average's lag of a quarter
        // window (0.5 N/s · 0.1 s), not the ramp's mean (0.4 N).
        assert!((level - 0.45).abs() < 0.015, "{level}");
        // A plain standard deviation would have taken the ramp for noise.
        let mut quiet = Tare::default();
        assert_eq!(quiet.level(), (0.0, 0.0));
    }

    #[test]
    fn first_contact_rises_over_the_sensors_own_noise_and_level_measured_at_rest() {
        let probe = ProbeConfig::default();
        // A noisy sensor (0.03 N) whose free-air level is 0.4 N off and drifts: 20 descents,
        // none touches in free air, each within a millimetre of the surface (6σ = 0.18 N
        // over 300 N/m is 0.6 mm, plus the drift over the descent).
        for seed in 0..20 {
            let z = first_contact(probe.clone(), 0.4, 0.03, 0.03, seed).expect("a contact");
            assert!(z <= 0.0 && z > -1e-3, "seed {seed}: contact at {z} m");
        }
        // A quiet sensor: the floor, 0.05 N, i.e. 0.17 mm in.
        let z = first_contact(probe.clone(), 0.0, 0.0, 0.0, 1).unwrap();
        assert!((z + 0.05 / 300.0).abs() < 2e-5, "{z}");
        // A fixed 0.1 N threshold (no tare) fires in free air on that offset sensor.
        let mut palp = Palpation::new(probe, None).unwrap();
        palp.ind.contact_force = 0.1;
        assert!(palp.ind.update(&Vector3::new(0.0, 0.0, 0.02), 0.4) == 0.0);
        assert!(
            palp.ind.contact.is_some(),
            "the old rule: contact 20 mm above the skin"
        );
        // Out-of-range keys are refused by name.
        for (bad, key) in [
            (
                ProbeConfig {
                    contact_noise_sigmas: 1.0,
                    ..Default::default()
                },
                "contact_noise_sigmas",
            ),
            (
                ProbeConfig {
                    tare_s: 0.0,
                    ..Default::default()
                },
                "tare_s",
            ),
        ] {
            let err = bad.validate().unwrap_err().to_string();
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn tool_orientation_points_the_probe_into_the_surface() {
        let q0 = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        for n in [
            Vector3::z(),
            Vector3::new(0.0, 0.3, 1.0).normalize(),
            Vector3::new(-0.2, 0.1, 1.0).normalize(),
            -Vector3::z(),
        ] {
            let q = tool_orientation(&q0, &n);
            assert!((q * Vector3::z() + n).norm() < 1e-9, "{n:?}");
        }
        // already aligned: unchanged
        let q = tool_orientation(&q0, &Vector3::z());
        assert!(q.angle_to(&q0) < 1e-12);
    }

    #[test]
    fn tangent_axes_are_orthonormal_and_follow_the_base_axes() {
        let n = Vector3::new(0.0, 0.2, 1.0).normalize();
        let (x, y) = tangent_axes(&n);
        assert!(x.dot(&n).abs() < 1e-12 && y.dot(&n).abs() < 1e-12 && x.dot(&y).abs() < 1e-12);
        assert!((x.norm() - 1.0).abs() < 1e-12 && (y.norm() - 1.0).abs() < 1e-12);
        assert!((x - Vector3::x()).norm() < 1e-12);
        let (x, y) = tangent_axes(&Vector3::z());
        assert_eq!((x, y), (Vector3::x(), Vector3::y()));
        let (x, _) = tangent_axes(&Vector3::x());
        assert!(x.dot(&Vector3::x()).abs() < 1e-12);
    }

    #[test]
    fn configs_reject_bad_values_by_key() {
        let p = ProbeConfig {
            indent_speed_m_s: 0.0,
            ..Default::default()
        };
        let e = Palpation::new(p, None).unwrap_err();
        assert!(e.to_string().contains("probe.indent_speed_m_s"), "{e}");
        let p = ProbeConfig {
            contact_force_n: 6.0,
            ..Default::default()
        };
        assert!(
            Palpation::new(p, None)
                .unwrap_err()
                .to_string()
                .contains("contact_force_n")
        );
        let c = ContourConfig {
            e_thres_m: f64::NAN,
            ..Default::default()
        };
        let e = Palpation::new(ProbeConfig::default(), Some(c)).unwrap_err();
        assert!(e.to_string().contains("contour.e_thres_m"), "{e}");
        let with = |set: fn(&mut ContourConfig)| {
            let mut c = ContourConfig::default();
            set(&mut c);
            c
        };
        let bad = [
            ("contour.follow_rim_s", with(|c| c.follow_rim_s = -1.0)),
            ("contour.rim_slope_drop", with(|c| c.rim_slope_drop = 1.0)),
            ("contour.rim_min_slope", with(|c| c.rim_min_slope = 0.0)),
            ("contour.rim_hold", with(|c| c.rim_hold = 0.3)),
            ("contour.rim_steer_rad", with(|c| c.rim_steer_rad = 2.0)),
            (
                "contour.rim_speed_m_s",
                with(|c| c.rim_speed_m_s = f64::NAN),
            ),
            ("contour.rim_reach_m", with(|c| c.rim_reach_m = 0.0)),
            ("contour.rim_lost_s", with(|c| c.rim_lost_s = 0.0)),
        ];
        for (key, c) in bad {
            let e = Palpation::new(ProbeConfig::default(), Some(c)).unwrap_err();
            assert!(e.to_string().contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn a_force_threshold_at_or_above_the_hard_force_limit_is_refused() {
        let p = ProbeConfig::default();
        let safety = |hard: f64| SafetyLimits {
            hard_force_limit_n: hard,
            ..SafetyLimits::default()
        };
        assert_eq!(p.validate_for(&safety(5.5)), Ok(()));
        let Err(ControlError::Config { key, message }) = p.validate_for(&safety(5.0)) else {
            panic!("a threshold equal to the limit must be refused");
        };
        assert_eq!(key, "probe.force_threshold_n");
        assert!(
            message.contains("[safety] hard_force_limit_n = 5 N"),
            "{message}"
        );
        assert!(message.contains("force_threshold_n = 5 N"), "{message}");
    }

    #[test]
    fn the_press_limit_only_removes_the_push_into_a_fast_closing_contact() {
        let f = Vector3::new(1.0, 0.0, -5.0);
        let up = Vector3::new(0.0, 0.0, 4.0);
        // slow: unchanged
        assert_eq!(
            limit_press(f, &Vector3::new(0.0, 0.0, -0.01), &up, 0.015),
            f
        );
        // fast into the contact: the −z push goes, the lateral part stays
        let g = limit_press(f, &Vector3::new(0.0, 0.0, -0.02), &up, 0.015);
        assert!((g - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(g.norm() <= f.norm());
        // moving away, or no contact: unchanged
        assert_eq!(limit_press(f, &Vector3::new(0.0, 0.0, 0.05), &up, 0.015), f);
        assert_eq!(
            limit_press(f, &Vector3::new(0.0, 0.0, -0.05), &Vector3::zeros(), 0.015),
            f
        );
    }

    #[test]
    fn default_admissible_force_is_in_the_papers_range() {
        let f = ContourConfig::default().f_adm(1e-3);
        assert!((5.0..=10.0).contains(&f), "{f}");
        assert!(ProbeConfig::default().max_force_n <= f);
    }
}
