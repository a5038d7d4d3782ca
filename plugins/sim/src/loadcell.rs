//! The simulated tri-axial load cell and IMU on the tool (or, with `imu = false`, a force
//! sensor without one).

use std::sync::Arc;

use nalgebra::Vector3;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use seebelow_sdk::{Context, ForceSample, ForceSensor, Plugin, PluginError, PluginResult, Vec3};

use crate::config::LoadCellConfig;
use crate::world::{SimWorld, world_from};

/// The load cell: contact force plus tip weight, offset, bias and noise, sampled and held.
pub struct SimLoadCell {
    world: Arc<SimWorld>,
    cfg: LoadCellConfig,
    rng: ChaCha8Rng,
    /// Index of the last sample period, and the sample itself.
    last: Option<(i64, ForceSample)>,
    /// The bias drift's generator: the load cell's stream, far from where the noise draws.
    drift_rng: ChaCha8Rng,
    /// The bias's random-walk offset (N, tool frame) and the sample period it was last
    /// advanced to.
    drift: (Vector3<f64>, Option<i64>),
}

impl SimLoadCell {
    fn validate(c: &LoadCellConfig) -> PluginResult<()> {
        let bad = |key: &str, msg: &str| Err(PluginError::config(key, msg.to_string()));
        if !(c.rate.is_finite() && c.rate > 0.0) {
            return bad("rate", "must be a finite rate > 0 Hz");
        }
        if !(c.noise.is_finite() && c.noise >= 0.0) {
            return bad("noise", "must be finite and ≥ 0 N");
        }
        if !c.bias.iter().all(|v| v.is_finite()) {
            return bad("bias", "must be finite");
        }
        if !c.z_offset.is_finite() {
            return bad("z_offset", "must be finite");
        }
        if !(c.tip_mass.is_finite() && c.tip_mass >= 0.0) {
            return bad("tip_mass", "must be finite and ≥ 0 kg");
        }
        if !(c.gravity.is_finite() && c.gravity > 0.0) {
            return bad("gravity", "must be finite and > 0 m/s²");
        }
        if !c.imu_noise.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return bad("imu_noise", "must be finite and ≥ 0 rad");
        }
        if !(0.0..=1.0).contains(&c.dropout) {
            return bad("dropout", "must be a probability in [0, 1]");
        }
        if !(c.drift_n_per_sqrt_s.is_finite() && c.drift_n_per_sqrt_s >= 0.0) {
            return bad("drift_n_per_sqrt_s", "must be finite and ≥ 0 N/√s");
        }
        Ok(())
    }

    /// The reading this cell would give without noise, dropouts or sampling, for `force`
    /// (environment on tip, base frame) with the tool at the world's current orientation.
    fn ideal(&self, force_base: &Vector3<f64>, r_t: &nalgebra::Matrix3<f64>) -> Vector3<f64> {
        let c = &self.cfg;
        let weight = Vector3::new(0.0, 0.0, -c.tip_mass * c.gravity);
        r_t * (force_base + weight) + Vector3::from(c.bias) + Vector3::new(0.0, 0.0, c.z_offset)
    }
}

impl SimLoadCell {
    /// Advances the bias's random walk to sample period `period` and returns it (N): over
    /// Δt = (periods elapsed)/rate each axis moves by 𝒩(0, drift²·Δt). Nothing is drawn with a
    /// zero drift.
    fn advance_drift(&mut self, period: i64) -> Vector3<f64> {
        let sigma = self.cfg.drift_n_per_sqrt_s;
        if sigma == 0.0 {
            return Vector3::zeros();
        }
        let (mut d, last) = self.drift;
        if let Some(last) = last {
            let steps = (period - last).max(0) as f64;
            if steps > 0.0 {
                let s = sigma * (steps / self.cfg.rate).sqrt();
                let mut n = || -> f64 { StandardNormal.sample(&mut self.drift_rng) };
                d += Vector3::new(n(), n(), n()) * s;
            }
        }
        self.drift = (d, Some(period.max(last.unwrap_or(period))));
        d
    }
}

impl Plugin for SimLoadCell {
    type Config = LoadCellConfig;
    const NAME: &'static str = "sim-loadcell";
    const DESCRIPTION: &'static str = "Simulated tri-axial load cell + IMU on the tool: noise, bias, z offset, tip weight, dropouts";

    fn new(cfg: LoadCellConfig, ctx: &Context) -> PluginResult<Self> {
        Self::validate(&cfg)?;
        let world = world_from(ctx, Self::NAME)?;
        Ok(Self {
            world,
            cfg,
            rng: crate::rng(ctx.seed, crate::STREAM_LOADCELL),
            last: None,
            drift_rng: {
                let mut r = crate::rng(ctx.seed, crate::STREAM_LOADCELL);
                r.set_word_pos(DRIFT_WORD_POS);
                r
            },
            drift: (Vector3::zeros(), None),
        })
    }
}

/// Where on the load cell's stream the drift's draws start (32-bit words): 2⁶⁴, far past
/// anything the noise will use, so drift and noise are independent and a zero drift leaves the
/// noise sequence as it was.
const DRIFT_WORD_POS: u128 = 1 << 64;

/// Wraps an angle to (−π, π].
fn wrap(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let mut x = a.rem_euclid(tau);
    if x > std::f64::consts::PI {
        x -= tau;
    }
    x
}

impl ForceSensor for SimLoadCell {
    fn read(&mut self, t: f64) -> PluginResult<ForceSample> {
        if !t.is_finite() {
            return Err(PluginError::input(format!(
                "read: time must be finite, got {t}"
            )));
        }
        let period = (t * self.cfg.rate + 1e-9).floor() as i64;
        if let Some((p, sample)) = self.last
            && p == period
        {
            return Ok(sample);
        }
        let s = self.world.snapshot()?;
        let r_t = s.orientation.to_rotation_matrix().into_inner().transpose();
        let ideal = self.ideal(&s.contact.force, &r_t) + self.advance_drift(period);
        let sn = self.cfg.noise;
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        let noise = Vector3::new(n(), n(), n()) * sn;
        let (roll, pitch, yaw) = s.orientation.euler_angles();
        let [nr, np, ny] = self.cfg.imu_noise;
        let rpy = Vec3::new(
            wrap(roll + nr * n()),
            wrap(pitch + np * n()),
            wrap(yaw + ny * n()),
        );
        let dropout = self.cfg.dropout > 0.0 && self.rng.random_bool(self.cfg.dropout);
        let sample = if dropout {
            // A dropout repeats the previous values, flagged invalid.
            let prev = self.last.map(|(_, p)| p).unwrap_or_default();
            ForceSample {
                t,
                valid: 0,
                ..prev
            }
        } else {
            let mut sample = ForceSample::with_imu(t, Vec3::from(ideal + noise), rpy);
            if !self.cfg.imu {
                (sample.rpy, sample.has_orientation) = (Vec3::ZERO, 0);
            }
            sample
        };
        let sample = ForceSample {
            sequence: period.max(0) as u64,
            ..sample
        };
        self.last = Some((period, sample));
        Ok(sample)
    }
}
