//! Control laws and sensing for seebelow: gravity compensation, probing, impedance control.
//!
//! * [`gravity`]: the load cell's offset removal and tip-weight compensation (the paper's
//!   two-step force calibration), plus a least-squares calibration from readings at rest.
//! * [`minjerk`]: the minimum-jerk blend, the paper's oscillation `Δp_xy` and point-to-point
//!   moves.
//! * [`impedance`]: the operational-space Cartesian PD and the contact-safe clamped impedance
//!   law with its admissible force `f_adm`.
//! * [`probe`]: contact detection, displacement `d_z`, stiffness `k = f_z / d_z`, tumor test.
//! * [`tissue`]: the densifying-layer law fitted to loading curves, and the tissue left under
//!   the tip (how far the rigid surface lies below it).
//! * [`palpation`]: one palpation as a state machine (approach → descend → indent →
//!   [contour] → retract → done), reused by the `discrete` and `contour-following` strategies.
//!
//! Units are SI throughout (m, N, s, rad, N/m); the equations are in `docs/control.md`.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod gravity;
pub mod impedance;
pub mod minjerk;
pub mod palpation;
pub mod probe;
/// The tissue law and its inversion, from [`seebelow_tissue`] (where they live).
pub use seebelow_tissue::law as tissue;

use thiserror::Error;

/// What can go wrong in the control stage.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ControlError {
    /// A parameter is out of range.
    #[error("`{key}`: {message}")]
    Config {
        /// The offending key, dotted (`probe.indent_speed_m_s`).
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// An input (target cell, robot state) cannot be used.
    #[error("{0}")]
    Input(String),
}

impl ControlError {
    /// A config error for `key`.
    pub fn config(key: &str, message: impl Into<String>) -> Self {
        Self::Config {
            key: key.to_string(),
            message: message.into(),
        }
    }
    /// An input error.
    pub fn input(message: impl Into<String>) -> Self {
        Self::Input(message.into())
    }
}

/// Fails unless `value` is finite and positive.
pub(crate) fn check_pos(key: &str, value: f64) -> Result<(), ControlError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ControlError::config(
            key,
            format!("must be finite and positive, got {value}"),
        ))
    }
}

/// Fails unless `ok` (the range test on `value`), naming `key` and the range, e.g. `(0, 1)`.
pub(crate) fn check_in(key: &str, value: f64, ok: bool, range: &str) -> Result<(), ControlError> {
    match ok && value.is_finite() {
        true => Ok(()),
        false => Err(ControlError::config(
            key,
            format!("must be in {range}, got {value}"),
        )),
    }
}

/// Fails unless `value` is finite and not negative.
pub(crate) fn check_nonneg(key: &str, value: f64) -> Result<(), ControlError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ControlError::config(
            key,
            format!("must be finite and non-negative, got {value}"),
        ))
    }
}
