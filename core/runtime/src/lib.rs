//! The seebelow runtime: experiment config, plugin loading, the actor graph of one trial,
//! the fixed-step control loop with its safety stage, the clock and the recorder.
//!
//! The entry points are [`config::Experiment::load`], [`experiment::run`] and
//! [`experiment::check`]; `docs/architecture.md` explains how the pieces fit.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod actors;
pub mod calibrate;
pub mod calibration;
pub mod clock;
pub mod config;
pub mod control;
pub mod error;
pub mod experiment;
pub mod interrupt;
pub mod loader;
pub mod locate;
pub mod plugin;
pub mod pool;
pub mod provenance;
pub mod recorder;
pub mod records;
pub mod resolve;
pub mod rundir;
pub mod safety;
pub mod seeds;
pub mod sensing;
pub mod sweep;
pub mod trial;
pub mod validate;

pub use config::Experiment;
pub use error::{CallError, ConfigError, LoadError, RuntimeError};
pub use experiment::{RunOptions, RunSummary, check, run};
