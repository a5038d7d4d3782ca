//! Gravity compensation of the tool's tri-axial load cell (the paper's force calibration).
//!
//! Conventions (see `seebelow_sdk::types`): the base frame has z up; a load-cell reading is
//! the force the environment exerts on the tip, in the tool frame; the IMU gives the tool's
//! roll, pitch, yaw as ZYX Euler angles, so a tool-frame vector `v` is `R·v` in the base
//! frame with `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
//!
//! The tip (mass `m`) hangs on the cell, so at rest with no contact the cell reads the tip's
//! weight as if the environment pulled the tip down: `f = o + Rᵀ·(m·g⃗)` with
//! `g⃗ = [0, 0, −g]` and `o` the cell's offset (the paper's z-axis "voltage offset" plus any
//! bias). The compensation undoes both, in the paper's two steps:
//!
//! 1. offset removal `f₁ = f − o`;
//! 2. weight removal in the inertial frame, `f_c = R⁻¹·(R·f₁ − m·g⃗)`.
//!
//! With `g⃗ = [0, 0, −g]` step 2 is the paper's `R⁻¹(R·f − [0, 0, M_L])` with the tip's weight
//! counted positive along the reading's inertial z, which is how the weight shows up under the
//! conventions above (a hanging tip reads as tension along the probe axis).

use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3, Vector4};
use seebelow_sdk::types::{ForceSample, Vec3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Standard gravity (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// What can go wrong when building a compensator or calibrating one.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum GravityError {
    /// A config value is out of range or not finite.
    #[error("gravity compensation `{key}`: {message}")]
    Config {
        /// The offending key.
        key: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// Too few valid samples to calibrate.
    #[error("calibration needs at least {needed} valid samples, got {got}")]
    TooFewSamples {
        /// Minimum number of valid samples.
        needed: usize,
        /// Valid samples given.
        got: usize,
    },
    /// The samples do not separate the offset from the tip's weight.
    #[error(
        "calibration samples are degenerate: rest the tool in at least two clearly different orientations"
    )]
    Degenerate,
}

/// The load-cell calibration: whether to compensate, the cell's offset and the tip's mass. This
/// is the `[sensing]` table of an experiment file, key for key (SI units in the names).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GravityConfig {
    /// Apply the compensation to every valid sample (off: forces pass through as read).
    pub gravity_compensation: bool,
    /// Load-cell offset in the tool frame (N): bias plus the z-axis "voltage offset".
    pub offset_n: [f64; 3],
    /// Mass of the palpation tip hanging on the cell (kg).
    pub tip_mass_kg: f64,
    /// Gravitational acceleration (m/s²).
    pub gravity_m_s2: f64,
}

impl Default for GravityConfig {
    fn default() -> Self {
        Self {
            gravity_compensation: false,
            offset_n: [0.0; 3],
            tip_mass_kg: 0.0,
            gravity_m_s2: STANDARD_GRAVITY,
        }
    }
}

impl GravityConfig {
    /// Checks that every value is finite and in range; errors name the key.
    pub fn validate(&self) -> Result<(), GravityError> {
        if !self.offset_n.iter().all(|v| v.is_finite()) {
            return Err(GravityError::Config {
                key: "offset_n",
                message: "must be finite".into(),
            });
        }
        if !(self.tip_mass_kg.is_finite() && self.tip_mass_kg >= 0.0) {
            return Err(GravityError::Config {
                key: "tip_mass_kg",
                message: format!("must be a finite mass ≥ 0 kg, got {}", self.tip_mass_kg),
            });
        }
        if !(self.gravity_m_s2.is_finite() && self.gravity_m_s2 > 0.0) {
            return Err(GravityError::Config {
                key: "gravity_m_s2",
                message: format!(
                    "must be a finite acceleration > 0 m/s², got {}",
                    self.gravity_m_s2
                ),
            });
        }
        Ok(())
    }
}

/// The rotation tool → base for IMU roll, pitch, yaw (rad, ZYX Euler): `Rz(yaw)·Ry(pitch)·Rx(roll)`.
pub fn rotation_from_rpy(rpy: Vec3) -> Matrix3<f64> {
    Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z).into_inner()
}

/// Removes the load cell's offset and the tip's weight from raw readings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GravityCompensator {
    offset: Vector3<f64>,
    weight: Vector3<f64>,
    config: GravityConfig,
}

impl GravityCompensator {
    /// Builds a compensator, rejecting non-finite or negative parameters.
    pub fn new(config: GravityConfig) -> Result<Self, GravityError> {
        config.validate()?;
        Ok(Self {
            offset: Vector3::from(config.offset_n),
            weight: Vector3::new(0.0, 0.0, -config.tip_mass_kg * config.gravity_m_s2),
            config,
        })
    }

    /// The parameters in use.
    pub fn config(&self) -> &GravityConfig {
        &self.config
    }

    /// Compensates one tool-frame force (N) read with the tool at IMU attitude `rpy` (rad).
    pub fn compensate_force(&self, force: Vec3, rpy: Vec3) -> Vec3 {
        self.compensate_rotated(force, &rotation_from_rpy(rpy))
    }

    /// Compensates one sensor-frame force (N) read with the sensor at orientation `r`
    /// (sensor → base), however that orientation is known (IMU or robot pose).
    pub fn compensate_rotated(&self, force: Vec3, r: &Matrix3<f64>) -> Vec3 {
        // Step (a): offset removal.
        let f1 = force.na() - self.offset;
        // Step (b): to the inertial frame, remove the weight, back to the tool frame.
        let inertial = r * f1 - self.weight;
        Vec3::from(r.transpose() * inertial)
    }

    /// Compensates a whole sample; dropouts (`valid = 0`) pass through unchanged.
    pub fn compensate(&self, sample: &ForceSample) -> ForceSample {
        if sample.valid == 0 {
            return *sample;
        }
        ForceSample {
            force: self.compensate_force(sample.force, sample.rpy),
            ..*sample
        }
    }
}

/// Estimates the offset and tip mass from readings taken at rest, out of contact.
///
/// Each valid sample gives three equations `f = o + m·Rᵀ·[0, 0, −g]`, linear in the four
/// unknowns `(o, m)`; they are solved by least squares (normal equations). The tool must
/// rest in at least two clearly different orientations, otherwise the offset and the weight
/// cannot be told apart ([`GravityError::Degenerate`]). Invalid samples are skipped.
pub fn calibrate(samples: &[ForceSample], g: f64) -> Result<GravityConfig, GravityError> {
    if !(g.is_finite() && g > 0.0) {
        return Err(GravityError::Config {
            key: "g",
            message: format!("must be a finite acceleration > 0 m/s², got {g}"),
        });
    }
    let mut ata = Matrix4::<f64>::zeros();
    let mut atb = Vector4::<f64>::zeros();
    let mut count = 0usize;
    for s in samples
        .iter()
        .filter(|s| s.valid != 0 && s.force.is_finite() && s.rpy.is_finite())
    {
        // Column of the mass unknown: Rᵀ·[0, 0, −g] (gravity per kg in the tool frame).
        let a = rotation_from_rpy(s.rpy).transpose() * Vector3::new(0.0, 0.0, -g);
        let f = s.force.na();
        for row in 0..3 {
            let mut r = Vector4::zeros();
            r[row] = 1.0;
            r[3] = a[row];
            ata += r * r.transpose();
            atb += r * f[row];
        }
        count += 1;
    }
    if count < 2 {
        return Err(GravityError::TooFewSamples {
            needed: 2,
            got: count,
        });
    }
    // The mass is identifiable only if the gravity direction in the tool frame varies:
    // the Schur complement of the offset block is Σ|a|² − |Σa|²/n = n·g²·(1 − |mean dir|²).
    let n = count as f64;
    let schur = ata[(3, 3)] - atb_offset_norm2(&ata) / n;
    if schur <= 1e-3 * n * g * g {
        return Err(GravityError::Degenerate);
    }
    let x = ata.cholesky().ok_or(GravityError::Degenerate)?.solve(&atb);
    Ok(GravityConfig {
        gravity_compensation: true,
        offset_n: [x[0], x[1], x[2]],
        tip_mass_kg: x[3],
        gravity_m_s2: g,
    })
}

/// |Σa|² from the normal matrix (its off-diagonal block holds Σa).
fn atb_offset_norm2(ata: &Matrix4<f64>) -> f64 {
    ata[(0, 3)].powi(2) + ata[(1, 3)].powi(2) + ata[(2, 3)].powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn rz(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }
    fn ry(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    }
    fn rx(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }

    #[test]
    fn rpy_is_zyx() {
        let rpy = Vec3::new(0.3, -0.7, 2.1);
        let expect = rz(rpy.z) * ry(rpy.y) * rx(rpy.x);
        assert!((rotation_from_rpy(rpy) - expect).norm() < 1e-12);
    }

    /// What a resting cell reads: offset plus the weight, as derived by hand.
    fn reading(offset: Vector3<f64>, m: f64, rpy: Vec3, contact_base: Vector3<f64>) -> Vec3 {
        let r = rz(rpy.z) * ry(rpy.y) * rx(rpy.x);
        Vec3::from(offset + r.transpose() * (contact_base + Vector3::new(0.0, 0.0, -m * 9.81)))
    }

    #[test]
    fn probe_pointing_down_reads_tension() {
        // Tool z = −base z (roll π): the weight pulls along +tool z, i.e. f_z = −force.z < 0.
        let rpy = Vec3::new(std::f64::consts::PI, 0.0, 0.0);
        let f = reading(Vector3::zeros(), 0.05, rpy, Vector3::zeros());
        assert!((f.z - 0.05 * 9.81).abs() < 1e-12, "{f:?}");
    }

    #[test]
    fn compensation_recovers_contact_force_exactly() {
        let offset = Vector3::new(0.03, -0.02, 0.8);
        let comp = GravityCompensator::new(GravityConfig {
            gravity_compensation: true,
            offset_n: offset.into(),
            tip_mass_kg: 0.05,
            gravity_m_s2: 9.81,
        })
        .unwrap();
        for (i, rpy) in [
            Vec3::new(3.0, 0.2, -1.0),
            Vec3::new(0.1, 0.4, 0.5),
            Vec3::new(-2.0, -1.2, 3.0),
        ]
        .into_iter()
        .enumerate()
        {
            let contact = Vector3::new(0.5 * i as f64, -1.0, 4.0);
            let raw = reading(offset, 0.05, rpy, contact);
            let got = comp.compensate_force(raw, rpy);
            let r = rz(rpy.z) * ry(rpy.y) * rx(rpy.x);
            let expect = r.transpose() * contact;
            assert!((got.na() - expect).norm() < 1e-12, "{got:?} vs {expect:?}");
        }
    }

    #[test]
    fn dropouts_pass_through() {
        let comp = GravityCompensator::new(GravityConfig {
            gravity_compensation: true,
            offset_n: [1.0, 1.0, 1.0],
            tip_mass_kg: 0.1,
            gravity_m_s2: 9.81,
        })
        .unwrap();
        let s = ForceSample {
            valid: 0,
            ..ForceSample::with_imu(1.0, Vec3::new(5.0, 6.0, 7.0), Vec3::ZERO)
        };
        assert_eq!(comp.compensate(&s), s);
    }

    #[test]
    fn calibration_recovers_parameters_from_exact_data() {
        let offset = Vector3::new(0.03, -0.02, 0.8);
        let m = 0.047;
        let samples: Vec<ForceSample> = [
            Vec3::new(3.1, 0.0, 0.0),
            Vec3::new(2.5, 0.4, 1.0),
            Vec3::new(2.7, -0.5, -2.0),
            Vec3::new(1.2, 0.3, 0.4),
        ]
        .into_iter()
        .map(|rpy| ForceSample::with_imu(0.0, reading(offset, m, rpy, Vector3::zeros()), rpy))
        .collect();
        let cfg = calibrate(&samples, 9.81).unwrap();
        assert!((cfg.tip_mass_kg - m).abs() < 1e-12, "{cfg:?}");
        assert!(
            (Vector3::from(cfg.offset_n) - offset).norm() < 1e-12,
            "{cfg:?}"
        );
    }

    #[test]
    fn calibration_rejects_a_single_orientation() {
        let q = UnitQuaternion::from_euler_angles(3.0, 0.1, 0.0);
        let (r, p, y) = q.euler_angles();
        let rpy = Vec3::new(r, p, y);
        let s = ForceSample::with_imu(
            0.0,
            reading(Vector3::zeros(), 0.05, rpy, Vector3::zeros()),
            rpy,
        );
        assert_eq!(calibrate(&[s; 10], 9.81), Err(GravityError::Degenerate));
        assert!(matches!(
            calibrate(&[s], 9.81),
            Err(GravityError::TooFewSamples { .. })
        ));
    }

    #[test]
    fn bad_config_is_rejected() {
        let err = GravityCompensator::new(GravityConfig {
            tip_mass_kg: -1.0,
            ..GravityConfig::default()
        })
        .unwrap_err();
        assert!(matches!(
            err,
            GravityError::Config {
                key: "tip_mass_kg",
                ..
            }
        ));
    }
}
