//! The core sensing stage: load-cell calibration applied before any strategy sees a force.
//!
//! With `[sensing] gravity_compensation = true` every valid sample goes through the paper's
//! two-step compensation ([`seebelow_control::gravity`]): offset removal, then removal of the
//! tip's weight in the inertial frame using the IMU orientation. The `[sensing]` table is that
//! module's [`GravityConfig`], declared once there; the runtime adds only its trust ceilings
//! (`crate::validate`).

use seebelow_control::gravity::{GravityCompensator, GravityConfig, GravityError};
use seebelow_sdk::ForceSample;

/// `[sensing]`: the load-cell calibration (the control library's [`GravityConfig`]).
pub type SensingSection = GravityConfig;

/// Load-cell calibration for one trial.
#[derive(Clone, Debug)]
pub struct Sensing {
    compensator: Option<GravityCompensator>,
}

impl Sensing {
    /// Calibration from config; fails naming the `[sensing]` key that is out of range.
    pub fn new(cfg: &SensingSection) -> Result<Self, GravityError> {
        let compensator = match cfg.gravity_compensation {
            true => Some(GravityCompensator::new(*cfg)?),
            false => None,
        };
        Ok(Self { compensator })
    }

    /// The calibrated sample (unchanged when compensation is off or the sample is a dropout).
    pub fn apply(&self, raw: &ForceSample) -> ForceSample {
        match &self.compensator {
            Some(c) if raw.valid != 0 => c.compensate(raw),
            _ => *raw,
        }
    }
}
