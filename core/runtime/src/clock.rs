//! The experiment clock: virtual (simulation, as fast as the CPU allows), real time (paced by
//! sleeping), or device-paced (a real arm's blocking `step` provides the tick).
//!
//! A wall clock keeps a schedule `anchor + k·dt`. It re-anchors at the start of every
//! palpation ([`Clock::anchor`]), so the idle time between palpations (the sampler's refit,
//! the recorder) is neither an overrun nor a burst of unpaced catch-up ticks. A tick more than
//! [`RESYNC_PERIODS`] periods behind its deadline also re-anchors, after counting the overrun.
//! Each tick's lateness (how long after its deadline the tick ended) is kept for the trial's
//! histogram in `timing.json`.

use std::time::{Duration, Instant};

/// A wall-clock tick later than this many periods resets the schedule instead of being caught
/// up by unpaced ticks.
pub const RESYNC_PERIODS: f64 = 10.0;

/// A fixed-step clock driving the control loop.
pub trait Clock: Send {
    /// Current time (s since the start of the trial).
    fn now(&self) -> f64;
    /// The control period (s).
    fn dt(&self) -> f64;
    /// Advances one period; a real-time clock waits for the wall clock to catch up.
    fn tick(&mut self);
    /// Ticks that ended later than their deadline before any wait (always 0 for a virtual
    /// clock).
    fn overruns(&self) -> u64;
    /// Restarts the schedule from now (called at the start of every palpation).
    fn anchor(&mut self) {}
    /// True when ticks follow the wall clock, so that wall-time budgets (the watchdog) apply.
    fn is_wall(&self) -> bool {
        false
    }
    /// The lateness of every tick since the last call (s), moved out.
    fn take_lateness(&mut self) -> Vec<f32> {
        Vec::new()
    }
}

/// The clock of `[experiment] clock` with period `dt` (s).
pub fn for_mode(mode: crate::config::ClockMode, dt: f64) -> Box<dyn Clock> {
    use crate::config::ClockMode;
    match mode {
        ClockMode::Virtual => Box::new(VirtualClock::new(dt)),
        ClockMode::Realtime => Box::new(WallClock::with_pacing(dt, Pacing::Sleep)),
        ClockMode::Device => Box::new(WallClock::with_pacing(dt, Pacing::Device)),
    }
}

/// Simulated time: `now = ticks · dt`, exact and deterministic.
#[derive(Clone, Debug)]
pub struct VirtualClock {
    ticks: u64,
    dt: f64,
}

impl VirtualClock {
    /// A virtual clock with period `dt` (s).
    pub fn new(dt: f64) -> Self {
        Self { ticks: 0, dt }
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> f64 {
        self.ticks as f64 * self.dt
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn tick(&mut self) {
        self.ticks += 1;
    }
    fn overruns(&self) -> u64 {
        0
    }
}

/// How a [`WallClock`] waits for its deadlines.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// Sleep until each deadline (`[experiment] clock = "realtime"`).
    Sleep,
    /// Never sleep: the robot's blocking `step` is the tick (`clock = "device"`); the clock
    /// only measures how late each state arrived.
    Device,
}

/// Wall-clock time on a schedule `anchor + k·dt`, paced by sleeping or by the device.
#[derive(Clone, Debug)]
pub struct WallClock {
    anchor: Instant,
    /// Ticks since the trial started (experiment time is `ticks · dt`).
    ticks: u64,
    /// `ticks` at the anchor.
    anchor_ticks: u64,
    dt: f64,
    pacing: Pacing,
    overruns: u64,
    lateness: Vec<f32>,
}

/// The real-time clock of earlier versions: a wall clock that sleeps.
pub type RealTimeClock = WallClock;

impl WallClock {
    /// A real-time clock with period `dt` (s), starting now.
    pub fn new(dt: f64) -> Self {
        Self::with_pacing(dt, Pacing::Sleep)
    }

    /// A wall clock with period `dt` (s) and the given pacing, starting now.
    pub fn with_pacing(dt: f64, pacing: Pacing) -> Self {
        Self {
            anchor: Instant::now(),
            ticks: 0,
            anchor_ticks: 0,
            dt,
            pacing,
            overruns: 0,
            lateness: Vec::new(),
        }
    }

    fn deadline(&self) -> Instant {
        let k = (self.ticks - self.anchor_ticks) as f64;
        self.anchor + Duration::from_secs_f64(k * self.dt)
    }
}

impl Clock for WallClock {
    fn now(&self) -> f64 {
        self.ticks as f64 * self.dt
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn tick(&mut self) {
        self.ticks += 1;
        let deadline = self.deadline();
        let mut now = Instant::now();
        if now > deadline {
            self.overruns += 1;
        } else if self.pacing == Pacing::Sleep {
            std::thread::sleep(deadline - now);
            now = Instant::now();
        }
        let late = now.saturating_duration_since(deadline).as_secs_f64();
        self.lateness.push(late as f32);
        if late > RESYNC_PERIODS * self.dt {
            self.anchor = now;
            self.anchor_ticks = self.ticks;
        }
    }
    fn overruns(&self) -> u64 {
        self.overruns
    }
    fn anchor(&mut self) {
        self.anchor = Instant::now();
        self.anchor_ticks = self.ticks;
    }
    fn is_wall(&self) -> bool {
        true
    }
    fn take_lateness(&mut self) -> Vec<f32> {
        std::mem::take(&mut self.lateness)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn virtual_time_is_exact_multiples_of_dt() {
        let mut c = VirtualClock::new(0.001);
        for _ in 0..2500 {
            c.tick();
        }
        assert_eq!(c.now(), 2500.0 * 0.001);
        assert_eq!(c.overruns(), 0);
        assert!(!c.is_wall());
    }

    #[test]
    fn realtime_clock_never_runs_ahead_of_the_wall_clock() {
        let start = Instant::now();
        let mut c = RealTimeClock::new(0.002);
        for _ in 0..10 {
            c.tick();
        }
        assert!(start.elapsed() >= Duration::from_millis(20));
        assert!((c.now() - 0.02).abs() < 1e-12);
        let late = c.take_lateness();
        assert_eq!(late.len(), 10);
        assert!(late.iter().all(|l| *l >= 0.0));
        assert!(c.take_lateness().is_empty());
    }

    #[test]
    fn an_idle_gap_before_an_anchor_is_no_overrun() {
        // Long periods, so that a loaded test machine's scheduling delays are not overruns.
        let dt = 0.02;
        let mut c = RealTimeClock::new(dt);
        for _ in 0..3 {
            c.tick();
        }
        // The pause between two palpations: 300 ms, fifteen periods.
        std::thread::sleep(Duration::from_millis(300));
        c.anchor();
        let resumed = Instant::now();
        for _ in 0..3 {
            c.tick();
        }
        assert_eq!(c.overruns(), 0, "the gap was counted as late");
        // And the ticks after the gap were paced again, not run back to back.
        assert!(resumed.elapsed() >= Duration::from_millis(60));
        assert_eq!(c.now(), 6.0 * dt);
    }

    #[test]
    fn without_an_anchor_a_gap_is_one_overrun_and_the_schedule_resyncs() {
        let dt = 0.02;
        let mut c = RealTimeClock::new(dt);
        c.tick();
        std::thread::sleep(Duration::from_millis(400));
        c.tick();
        assert_eq!(c.overruns(), 1);
        // Re-anchored by the late tick: the next ticks are on time again.
        let t = Instant::now();
        for _ in 0..3 {
            c.tick();
        }
        assert_eq!(c.overruns(), 1);
        assert!(t.elapsed() >= Duration::from_millis(55));
    }

    #[test]
    fn a_device_paced_clock_never_sleeps_and_measures_late_states() {
        let dt = 0.001;
        let mut c = WallClock::with_pacing(dt, Pacing::Device);
        // A device that answers at once: ticks run ahead of the schedule, never late.
        let start = Instant::now();
        for _ in 0..100 {
            c.tick();
        }
        assert!(start.elapsed() < Duration::from_millis(100));
        assert_eq!(c.overruns(), 0);
        assert!(c.take_lateness().iter().all(|l| *l == 0.0));
        // A device whose state arrives 3 ms late: one overrun, lateness ≥ 3 ms − dt.
        c.anchor();
        std::thread::sleep(Duration::from_millis(3));
        c.tick();
        assert_eq!(c.overruns(), 1);
        assert!(c.take_lateness()[0] >= 0.002);
    }
}
