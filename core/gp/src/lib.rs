//! Gaussian-process regression for seebelow's samplers.
//!
//! * [`gp`]: exact GP regression over a fixed candidate set (a surface grid), with
//!   incremental Cholesky updates and cached per-candidate quantities.
//! * [`kernel`]: squared-exponential and Matérn 5/2 kernels.
//! * [`fit`]: hyper-parameters by maximising the log marginal likelihood (multi-start L-BFGS
//!   in log space, analytic gradients).
//! * [`acquisition`]: normal pdf/cdf and the acquisition functions the sampler plugins share.
//! * [`sampling`]: the sampler-side glue shared by the sampler plugins: observation tracking,
//!   candidate sets, the GP config table and per-cell estimates (stiffness in N/m), the
//!   propose/observe/estimate skeleton ([`sampling::GpSamplerCore`]) and the config keys every
//!   GP sampler shares ([`gp_sampler_config!`]). The samplers themselves (`random`, `bo-ei`,
//!   `bo-ucb`, `lse`, `coverage`, and `rl` on `seebelow-learn`) are the plugin crates in
//!   `plugins/<name>`.
//! * [`fixtures`]: synthetic stiffness fields for the sampler crates' tests and benchmarks.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod acquisition;
pub mod error;
pub mod fit;
pub mod fixtures;
pub mod gp;
pub mod kernel;
pub mod linalg;
pub mod sampling;

pub use error::{GpError, GpResult};
pub use fit::{FitOptions, FitReport, HyperBounds, log_marginal_likelihood};
pub use gp::{Candidates, Gp, Normalisation, Posterior, PriorMean, TargetScale};
pub use kernel::{Hyper, Kernel, KernelKind};
