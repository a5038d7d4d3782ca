//! The core sensing path: load-cell calibration applied before any strategy sees a force.
//!
//! With `[sensing] gravity_compensation = true` every valid sample goes through the paper's
//! two-step compensation ([`seebelow_control::gravity`]): offset removal, then removal of the
//! tip's weight in the inertial frame using the IMU orientation.

use seebelow_control::gravity::{GravityCompensator, GravityConfig};
use seebelow_sdk::ForceSample;

use crate::config::SensingSection;

/// Load-cell calibration for one trial.
#[derive(Clone, Debug)]
pub struct Sensing {
    compensator: Option<GravityCompensator>,
}

impl Sensing {
    /// Calibration from config; fails naming the `[sensing]` key that is out of range.
    pub fn new(cfg: &SensingSection) -> Result<Self, (String, String)> {
        if !cfg.gravity_compensation {
            return Ok(Self { compensator: None });
        }
        let gc = GravityConfig {
            offset: cfg.offset_n,
            tip_mass: cfg.tip_mass_kg,
            g: cfg.gravity_m_s2,
        };
        let compensator = GravityCompensator::new(gc).map_err(|e| {
            let key = match e.to_string() {
                s if s.contains("tip_mass") => "sensing.tip_mass_kg",
                s if s.contains("offset") => "sensing.offset_n",
                _ => "sensing.gravity_m_s2",
            };
            (key.to_string(), e.to_string())
        })?;
        Ok(Self {
            compensator: Some(compensator),
        })
    }

    /// The calibrated sample (unchanged when compensation is off or the sample is a dropout).
    pub fn apply(&self, raw: &ForceSample) -> ForceSample {
        match &self.compensator {
            Some(c) if raw.valid != 0 => c.compensate(raw),
            _ => *raw,
        }
    }
}
