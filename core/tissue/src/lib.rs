//! Tissue inversion for seebelow: from a contact's indentation and force to the rigid surface
//! under the tip, and its calibration on reference phantoms of known depth.
//!
//! * [`map`]: a calibrated map that assumes no contact law ([`map::TissueMap`]): reference
//!   loading curves over rigid surfaces at three or more known depths, interpolated between
//!   the depths at each force (the interpolation chosen by held-out error); every inversion says
//!   whether it lies inside what was calibrated and carries an uncertainty, and a trial's own
//!   curves say whether they come from the calibrated tissue at all.
//! * [`law`]: the densifying-layer law `δ = ε_m·t·F/(B + F)` fitted to loading curves (the
//!   parametric locator, which inverts the column simulator's own law exactly).
//!
//! Units are SI throughout (m, N).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod law;
pub mod map;

pub use map::{Inverted, MapCalibration, MapError, MapOptions, Quality, ReferenceCurve, TissueMap};
