//! Training and evaluating the learned sampler `rl` (`docs/samplers.md`, "Learned sampler";
//! `docs/experiments.md`, "Training the rl sampler").
//!
//! * [`config`]: the training file (`configs/train/*.toml`).
//! * [`phantom`]: random phantoms (tumor shape, size, position, yaw; layers and moduli).
//! * [`bench`]: episodes as real simulated trials through `seebelow-runtime`.
//! * [`cem`]: the cross-entropy method over the policy's weights, common random numbers.
//! * [`heldout`]: the comparison with the other samplers on held-out phantoms.
//! * [`report`]: weights file, learning curve, training report.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod bench;
pub mod cem;
pub mod config;
pub mod error;
pub mod heldout;
pub mod phantom;
pub mod report;

pub use config::{LoadedConfig, TrainConfig};
pub use error::{TrainError, TrainResult};
