//! Gaussian-process regression for seebelow's samplers.
