//! One fixed seed for every property test, so a run is repeatable: the same cases on every
//! machine and every run, and a failure seen in CI is the failure seen at a desk; and
//! [`TestRng`], seeded test data (noisy calibration views) from the same generator.

use proptest::prelude::Rng;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};

/// The seed every property test starts from (ASCII "overcam").
pub const SEED: u64 = 0x006f_7665_7263_616d;

/// `cases` cases drawn from [`SEED`] with proptest's ChaCha generator, which is specified and
/// platform-independent.
pub fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(SEED),
        ..Config::default()
    }
}

/// Seeded random numbers for test data: proptest's ChaCha generator (specified and
/// platform-independent), so a seed gives the same numbers everywhere. The unit tests use it
/// instead of the simulator's generator, which lives in the `overcam-sim` crate on top of the
/// library.
pub struct TestRng(proptest::test_runner::TestRng);

impl TestRng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        let mut bytes = [0u8; 32];
        bytes[..8].copy_from_slice(&seed.to_le_bytes());
        Self(proptest::test_runner::TestRng::from_seed(
            RngAlgorithm::ChaCha,
            &bytes,
        ))
    }

    /// Uniform in `[lo, hi)` (53 random bits).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        let unit = (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }

    /// Standard normal (Box–Muller on two uniforms; 1 − u is in (0, 1], so the logarithm is
    /// finite).
    pub fn gaussian(&mut self) -> f64 {
        let radius = (-2.0 * (1.0 - self.range(0.0, 1.0)).ln()).sqrt();
        radius * (std::f64::consts::TAU * self.range(0.0, 1.0)).cos()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_seed_is_fixed() {
        assert_eq!(
            super::config(1).rng_seed,
            super::RngSeed::Fixed(super::SEED)
        );
    }

    #[test]
    fn two_runners_draw_the_same_values() {
        use proptest::strategy::{Strategy, ValueTree};
        use proptest::test_runner::TestRunner;
        let draw = || {
            let mut runner = TestRunner::new(super::config(1));
            (0..8)
                .map(|_| (0u64..u64::MAX).new_tree(&mut runner).map(|t| t.current()))
                .collect::<Result<Vec<_>, _>>()
        };
        assert_eq!(draw(), draw());
    }

    #[test]
    fn test_rng_repeats_its_seed_and_is_standard_normal() {
        let draw = |seed| {
            let mut r = super::TestRng::new(seed);
            (0..4).map(|_| r.range(-1.0, 1.0)).collect::<Vec<_>>()
        };
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7), draw(8));
        let mut r = super::TestRng::new(1);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| r.gaussian()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.015 && (var - 1.0).abs() < 0.015,
            "{mean} {var}"
        );
    }
}
