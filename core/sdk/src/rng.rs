//! Seeded random numbers for plugins: a run is reproducible when every random choice a plugin
//! makes comes from a generator seeded by its `ctx.seed` ([`crate::Context::rng`]).
//! Draw with the methods of [`rand::RngExt`] (re-exported as `seebelow_sdk::rand`):
//! `ctx.rng().random_range(0..n)`.

use rand::SeedableRng;

/// The generator the SDK hands out: ChaCha8, portable and stable across platforms and releases
/// of `rand_chacha`'s 0.10 series.
pub type SeededRng = rand_chacha::ChaCha8Rng;

/// A generator seeded by `seed`.
pub fn seeded(seed: u64) -> SeededRng {
    SeededRng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use rand::RngExt;

    #[test]
    fn the_same_seed_gives_the_same_stream_and_another_seed_another() {
        let draw = |seed| {
            let mut r = super::seeded(seed);
            (0..8).map(|_| r.random::<u64>()).collect::<Vec<_>>()
        };
        assert_eq!(draw(3), draw(3));
        assert_ne!(draw(3), draw(4));
        let ctx = crate::Context::new(3, 0);
        let mut r = ctx.rng();
        assert_eq!(r.random::<u64>(), draw(3)[0]);
    }
}
