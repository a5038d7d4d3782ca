//! Control laws and sensing for seebelow: gravity compensation, probing, impedance control.
//!
//! * [`gravity`]: the load cell's offset removal and tip-weight compensation (the paper's
//!   two-step force calibration), plus a least-squares calibration from readings at rest.

pub mod gravity;
