//! Errors of the GP library.

use thiserror::Error;

/// What can go wrong in GP regression.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum GpError {
    /// A hyper-parameter is not a finite positive number.
    #[error("hyper-parameter `{name}` must be finite and positive, got {value}")]
    InvalidHyper {
        /// Which hyper-parameter (`signal_var`, `length_scale`, `noise_var`).
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A bound pair is not `0 < lo <= hi < inf`.
    #[error("bounds for `{name}` must satisfy 0 < lo <= hi < inf, got [{lo}, {hi}]")]
    InvalidBounds {
        /// Which hyper-parameter.
        name: &'static str,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// An input coordinate or target is NaN or infinite.
    #[error("non-finite {what}: {value}")]
    NonFinite {
        /// What was not finite (`target`, `input`, `candidate` …).
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A candidate index is out of range.
    #[error("candidate index {index} out of range (there are {len} candidates)")]
    BadIndex {
        /// The index given.
        index: usize,
        /// The number of candidates.
        len: usize,
    },
    /// A lattice with zero cells or a non-positive spacing.
    #[error("invalid lattice: {0}")]
    InvalidLattice(String),
    /// The covariance matrix could not be factored even with the largest jitter.
    #[error("covariance matrix is not positive definite even with jitter {jitter}")]
    NotPositiveDefinite {
        /// The largest diagonal jitter tried.
        jitter: f64,
    },
    /// Fitting needs at least this many observations.
    #[error("hyper-parameter fitting needs at least {needed} observations, have {have}")]
    TooFewObservations {
        /// The minimum.
        needed: usize,
        /// How many there are.
        have: usize,
    },
}

/// Result of a GP operation.
pub type GpResult<T> = Result<T, GpError>;
