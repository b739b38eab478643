//! A tiny seeded pseudo-random generator (SplitMix64, Steele, Lea & Flood 2014).
//!
//! Written here rather than taken from `rand` so that a seed means the same image on every
//! platform and every version of the crate: the tests pin images by seed.

/// Golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's output finaliser: a bijective 64-bit mixer (every input bit affects every
/// output bit).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A hash mapped to `[0, 1)` with 53 random bits.
#[inline]
pub fn unit_from_hash(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// SplitMix64: a 64-bit state, one add and one mix per number. Deterministic for a seed.
#[derive(Debug, Clone)]
pub struct SimRng {
    state: u64,
}

impl SimRng {
    /// A generator for `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Self {
        Self { state: mix64(seed) }
    }

    /// An independent stream `stream` of `seed` (e.g. one per image row), so that parallel
    /// work gives the same numbers whatever the thread schedule.
    pub fn stream(seed: u64, stream: u64) -> Self {
        Self::new(mix64(seed) ^ mix64(stream.wrapping_add(GAMMA)))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix64(self.state)
    }

    /// Uniform in `[0, 1)`.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        unit_from_hash(self.next_u64())
    }

    /// Uniform in `[lo, hi)`.
    #[inline]
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (mean 0, standard deviation 1), Box–Muller on two uniforms.
    #[inline]
    pub fn gaussian(&mut self) -> f64 {
        // 1 − u is in (0, 1], so the logarithm is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Two independent standard normals from one Box–Muller transform (half the cost of two
    /// [`SimRng::gaussian`] calls).
    #[inline]
    pub fn gaussian_pair(&mut self) -> (f64, f64) {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (std::f64::consts::TAU * u2).sin_cos();
        (radius * cos, radius * sin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_numbers_and_streams_differ() {
        let a: Vec<u64> = (0..8)
            .scan(SimRng::new(7), |r, _| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..8)
            .scan(SimRng::new(7), |r, _| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        let mut s0 = SimRng::stream(7, 0);
        let mut s1 = SimRng::stream(7, 1);
        assert_ne!(s0.next_u64(), s1.next_u64());
    }

    #[test]
    fn gaussian_has_unit_variance() {
        let mut r = SimRng::new(1);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.gaussian()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "variance {var}");
        assert!(xs.iter().all(|x| x.is_finite()));
        let pairs: Vec<(f64, f64)> = (0..n / 2).map(|_| r.gaussian_pair()).collect();
        let var_a = pairs.iter().map(|p| p.0 * p.0).sum::<f64>() / (n / 2) as f64;
        let var_b = pairs.iter().map(|p| p.1 * p.1).sum::<f64>() / (n / 2) as f64;
        let cov = pairs.iter().map(|p| p.0 * p.1).sum::<f64>() / (n / 2) as f64;
        assert!(
            (var_a - 1.0).abs() < 0.015 && (var_b - 1.0).abs() < 0.015,
            "{var_a} {var_b}"
        );
        assert!(cov.abs() < 0.015, "pair covariance {cov}");
    }

    #[test]
    fn uniform_stays_in_unit_interval() {
        let mut r = SimRng::new(3);
        for _ in 0..10_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
