//! Seeds: every trial and every plugin instance gets its own, derived from the experiment's.

/// SplitMix64: derives independent seeds from one.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of trial `trial`.
pub fn trial_seed(experiment_seed: u64, trial: u32) -> u64 {
    derive_seed(experiment_seed, 1 + trial as u64)
}
