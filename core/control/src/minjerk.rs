//! Minimum-jerk profiles: the paper's oscillation `Δp(τ) = 2A·(10τ³ − 15τ⁴ + 6τ⁵) − A` and
//! point-to-point moves.
//!
//! `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` rises from 0 to 1 on `τ ∈ [0, 1]` with zero velocity and zero
//! acceleration at both ends (the minimum-jerk blend). Units: positions in metres, times in
//! seconds; `τ` is dimensionless.

use nalgebra::Vector3;

/// The minimum-jerk blend `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, clamped to `τ ∈ [0, 1]`.
pub fn blend(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// `ds/dτ = 30τ² − 60τ³ + 30τ⁴` (zero outside `[0, 1]`).
pub fn blend_rate(tau: f64) -> f64 {
    if !(0.0..=1.0).contains(&tau) {
        return 0.0;
    }
    30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)
}

/// The paper's stroke `Δp(τ) = 2A·s(τ) − A`: from `−A` at `τ = 0` to `+A` at `τ = 1` (m).
pub fn stroke(amplitude: f64, tau: f64) -> f64 {
    2.0 * amplitude * blend(tau) - amplitude
}

/// A back-and-forth oscillation made of the paper's strokes: `−A → +A` during the first half of
/// each period, `+A → −A` during the second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Oscillation {
    /// Amplitude `A` (m).
    pub amplitude: f64,
    /// Period of one back-and-forth cycle (s): two strokes.
    pub period: f64,
}

impl Oscillation {
    /// Offset `Δp` at time `t` (s) since the oscillation started (m).
    pub fn offset(&self, t: f64) -> f64 {
        let (tau, up) = self.phase(t);
        let d = stroke(self.amplitude, tau);
        if up { d } else { -d }
    }

    /// Rate of change of the offset at time `t` (m/s).
    pub fn velocity(&self, t: f64) -> f64 {
        let (tau, up) = self.phase(t);
        let half = 0.5 * self.period;
        let v = 2.0 * self.amplitude * blend_rate(tau) / half;
        if up { v } else { -v }
    }

    /// The stroke's normalised time `τ` and whether it rises (`−A → +A`).
    fn phase(&self, t: f64) -> (f64, bool) {
        if self.period.is_nan() || self.period <= 0.0 || !t.is_finite() {
            return (0.0, true);
        }
        let half = 0.5 * self.period;
        let k = (t / half).floor();
        let tau = t / half - k;
        (tau, (k as i64).rem_euclid(2) == 0)
    }
}

/// A straight minimum-jerk move between two points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Move {
    /// Start point (m).
    pub from: Vector3<f64>,
    /// End point (m).
    pub to: Vector3<f64>,
    /// Duration (s).
    pub duration: f64,
}

impl Move {
    /// Peak speed of a minimum-jerk move over `duration`: `1.875 · distance / duration`.
    pub const PEAK_SPEED_FACTOR: f64 = 1.875;

    /// A move whose peak speed is `speed` (m/s), lasting at least `min_duration` (s).
    pub fn with_peak_speed(
        from: Vector3<f64>,
        to: Vector3<f64>,
        speed: f64,
        min_duration: f64,
    ) -> Self {
        let d = (to - from).norm();
        let duration = if speed > 0.0 {
            (Self::PEAK_SPEED_FACTOR * d / speed).max(min_duration)
        } else {
            min_duration
        };
        Self { from, to, duration }
    }

    /// Position at time `t` (s) since the start (m).
    pub fn position(&self, t: f64) -> Vector3<f64> {
        self.from + (self.to - self.from) * blend(self.tau(t))
    }

    /// Velocity at time `t` (m/s).
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        if self.duration.is_nan() || self.duration <= 0.0 {
            return Vector3::zeros();
        }
        (self.to - self.from) * (blend_rate(self.tau(t)) / self.duration)
    }

    /// True once `t` has reached the end of the move.
    pub fn finished(&self, t: f64) -> bool {
        t >= self.duration
    }

    fn tau(&self, t: f64) -> f64 {
        if self.duration > 0.0 {
            (t / self.duration).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stroke_endpoints_and_midpoint() {
        let a = 0.002;
        assert_eq!(stroke(a, 0.0), -a);
        assert!((stroke(a, 1.0) - a).abs() < 1e-15);
        // s(1/2) = 10/8 − 15/16 + 6/32 = 1/2 → Δp = 0
        assert!(stroke(a, 0.5).abs() < 1e-15);
        // symmetric: s(τ) + s(1 − τ) = 1
        for i in 0..=20 {
            let t = i as f64 / 20.0;
            assert!((blend(t) + blend(1.0 - t) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn blend_velocity_and_acceleration_vanish_at_the_ends() {
        assert_eq!(blend_rate(0.0), 0.0);
        assert_eq!(blend_rate(1.0), 0.0);
        // peak rate 30/16 = 1.875 at τ = 1/2
        assert!((blend_rate(0.5) - 1.875).abs() < 1e-12);
        // finite-difference acceleration at the ends → 0
        let h = 1e-6;
        assert!(((blend_rate(h) - blend_rate(0.0)) / h).abs() < 1e-3);
        assert!(((blend_rate(1.0) - blend_rate(1.0 - h)) / h).abs() < 1e-3);
        // the rate is the derivative of the blend
        for i in 1..20 {
            let t = i as f64 / 20.0;
            let fd = (blend(t + h) - blend(t - h)) / (2.0 * h);
            assert!((fd - blend_rate(t)).abs() < 1e-6);
        }
    }

    #[test]
    fn oscillation_alternates_and_its_velocity_integrates_to_its_offset() {
        let o = Oscillation {
            amplitude: 0.001,
            period: 0.4,
        };
        assert!((o.offset(0.0) + 0.001).abs() < 1e-15);
        assert!((o.offset(0.2 - 1e-12) - 0.001).abs() < 1e-9);
        assert!((o.offset(0.4 - 1e-12) + 0.001).abs() < 1e-9);
        // peak speed of one stroke: 2A · 1.875 / (P/2)
        assert!((o.velocity(0.1) - 2.0 * 0.001 * 1.875 / 0.2).abs() < 1e-12);
        assert!((o.velocity(0.3) + 2.0 * 0.001 * 1.875 / 0.2).abs() < 1e-12);
        // integrate the velocity over 2.5 periods
        let dt = 1e-5;
        let mut x = o.offset(0.0);
        let mut t = 0.0;
        while t < 1.0 {
            x += o.velocity(t + 0.5 * dt) * dt;
            t += dt;
        }
        assert!((x - o.offset(1.0)).abs() < 1e-7, "{x} vs {}", o.offset(1.0));
    }

    #[test]
    fn a_move_reaches_its_end_at_its_peak_speed() {
        let m = Move::with_peak_speed(Vector3::zeros(), Vector3::new(0.03, 0.04, 0.0), 0.05, 0.1);
        // 1.875 · 0.05 m / 0.05 m/s
        assert!((m.duration - 1.875).abs() < 1e-12);
        assert!((m.velocity(m.duration / 2.0).norm() - 0.05).abs() < 1e-12);
        assert_eq!(m.position(0.0), Vector3::zeros());
        assert!((m.position(m.duration) - m.to).norm() < 1e-15);
        assert!(m.velocity(0.0).norm() < 1e-15 && m.velocity(m.duration).norm() < 1e-15);
        assert!(m.finished(2.0) && !m.finished(1.0));
        let short = Move::with_peak_speed(Vector3::zeros(), Vector3::zeros(), 0.05, 0.1);
        assert_eq!(short.duration, 0.1);
    }
}
