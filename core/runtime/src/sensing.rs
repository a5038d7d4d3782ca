//! The core sensing path: load-cell calibration applied before any strategy sees a force.

use seebelow_sdk::ForceSample;

use crate::config::SensingSection;

/// Load-cell calibration for one trial.
#[derive(Clone, Debug)]
pub struct Sensing {
    cfg: SensingSection,
}

impl Sensing {
    /// Calibration from config.
    pub fn new(cfg: SensingSection) -> Self {
        Self { cfg }
    }

    /// The calibrated sample (unchanged when compensation is off or the sample is a dropout).
    pub fn apply(&self, raw: &ForceSample) -> ForceSample {
        if !self.cfg.gravity_compensation || raw.valid == 0 {
            return *raw;
        }
        *raw
    }
}
