//! The core sensing stage: load-cell calibration applied before any strategy sees a force.
//!
//! With `[sensing] gravity_compensation = true` every valid sample goes through the paper's
//! two-step compensation ([`seebelow_control::gravity`]): offset removal, then removal of the
//! tip's weight in the inertial frame. The sensor's orientation comes from its IMU when the
//! sample has one (`has_orientation`), else from the robot's tool orientation and the
//! `[calibration]` sensor-to-tool rotation (an ATI Net F/T has no IMU). The result is then
//! expressed in the tool frame. The `[sensing]` table is the control library's
//! [`GravityConfig`], declared once there; the runtime adds only its trust ceilings
//! (`crate::validate`).

use seebelow_control::gravity::{GravityCompensator, GravityConfig, GravityError};
use seebelow_sdk::{ForceSample, Quat, Vec3};

use crate::calibration::Calibration;

/// `[sensing]`: the load-cell calibration (the control library's [`GravityConfig`]).
pub type SensingSection = GravityConfig;

/// Load-cell calibration for one trial.
#[derive(Clone, Debug)]
pub struct Sensing {
    compensator: Option<GravityCompensator>,
    calibration: Calibration,
}

impl Sensing {
    /// Calibration from config; fails naming the `[sensing]` key that is out of range.
    pub fn new(cfg: &SensingSection, calibration: Calibration) -> Result<Self, GravityError> {
        let compensator = match cfg.gravity_compensation {
            true => Some(GravityCompensator::new(*cfg)?),
            false => None,
        };
        Ok(Self {
            compensator,
            calibration,
        })
    }

    /// The sample with its orientation filled in: the IMU's when it has one, else the sensor's
    /// orientation derived from the tool's (`tool`, base frame) as roll, pitch, yaw.
    pub fn oriented(&self, raw: &ForceSample, tool: &Quat) -> ForceSample {
        if raw.has_orientation != 0 {
            return *raw;
        }
        let (r, p, y) = self.calibration.sensor_orientation(tool).euler_angles();
        ForceSample {
            rpy: Vec3::new(r, p, y),
            ..*raw
        }
    }

    /// The calibrated sample in the tool frame, for a tool at orientation `tool` (unchanged
    /// but for the frame when compensation is off; dropouts pass through).
    pub fn apply(&self, raw: &ForceSample, tool: &Quat) -> ForceSample {
        if raw.valid == 0 {
            return *raw;
        }
        let mut s = self.oriented(raw, tool);
        if let Some(c) = &self.compensator {
            let r = seebelow_control::gravity::rotation_from_rpy(s.rpy);
            s.force = c.compensate_rotated(s.force, &r);
        }
        (s.force, s.torque) = self.calibration.to_tool(s.force, s.torque);
        s
    }
}
