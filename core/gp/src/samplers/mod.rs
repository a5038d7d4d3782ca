//! The sampler implementations behind the sampler plugin crates (`plugins/<name>`), each a
//! [`seebelow_sdk::Sampler`] with its config.

pub mod bo_ei;
pub mod bo_ucb;
pub mod coverage;
pub mod lse;
pub mod random;
