//! One fixed seed for every property test, so a run is repeatable: the same cases on every
//! machine and every run, and a failure seen in CI is the failure seen at a desk.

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
}
