//! Errors of training and evaluation.

use std::path::PathBuf;

use thiserror::Error;

/// What can go wrong while training or evaluating the `rl` sampler.
#[derive(Debug, Error)]
pub enum TrainError {
    /// A file cannot be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What happened.
        message: String,
    },
    /// The training file is invalid.
    #[error("training config {path}: {message}")]
    Config {
        /// The training file.
        path: PathBuf,
        /// What is wrong (names the key).
        message: String,
    },
    /// The base experiment or an episode's experiment cannot be set up.
    #[error("experiment: {0}")]
    Experiment(String),
    /// A policy or weights file is invalid.
    #[error(transparent)]
    Policy(#[from] seebelow_learn::PolicyError),
    /// Too many episodes failed to run.
    #[error("{failed} of {total} episodes failed; first failure: {first}")]
    Episodes {
        /// Failed episodes.
        failed: usize,
        /// Episodes run.
        total: usize,
        /// The first failure's message.
        first: String,
    },
    /// A plot could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
}

/// Result of training and evaluation.
pub type TrainResult<T> = Result<T, TrainError>;
