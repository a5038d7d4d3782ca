//! The experiment clock: virtual (simulation, as fast as the CPU allows) or real time.

use std::time::{Duration, Instant};

/// A fixed-step clock driving the control loop.
pub trait Clock: Send {
    /// Current time (s since the start of the trial).
    fn now(&self) -> f64;
    /// The control period (s).
    fn dt(&self) -> f64;
    /// Advances one period; a real-time clock waits for the wall clock to catch up.
    fn tick(&mut self);
    /// Ticks that started later than their deadline (always 0 for a virtual clock).
    fn overruns(&self) -> u64;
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

/// Wall-clock pacing: tick `k` ends no earlier than `start + k·dt`; late ticks are overruns.
#[derive(Clone, Debug)]
pub struct RealTimeClock {
    start: Instant,
    ticks: u64,
    dt: f64,
    overruns: u64,
}

impl RealTimeClock {
    /// A real-time clock with period `dt` (s), starting now.
    pub fn new(dt: f64) -> Self {
        Self {
            start: Instant::now(),
            ticks: 0,
            dt,
            overruns: 0,
        }
    }
}

impl Clock for RealTimeClock {
    fn now(&self) -> f64 {
        self.ticks as f64 * self.dt
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn tick(&mut self) {
        self.ticks += 1;
        let deadline = self.start + Duration::from_secs_f64(self.ticks as f64 * self.dt);
        let now = Instant::now();
        if now > deadline {
            self.overruns += 1;
        } else {
            std::thread::sleep(deadline - now);
        }
    }
    fn overruns(&self) -> u64 {
        self.overruns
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
    }
}
