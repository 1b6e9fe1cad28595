//! Deterministic noise sources: one independent ChaCha stream per sensor,
//! derived from the rig's seed, so adding a sensor never shifts the noise of
//! another and a seed always reproduces the same run.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Stream ids, one per noise consumer.
pub mod stream {
    /// Uniaxial quadriceps load cell.
    pub const QUAD_CELL: u64 = 1;
    /// Triaxial P-F cell (three consecutive ids).
    pub const PF_CELL: u64 = 2;
    /// Tibial load cell (six consecutive ids).
    pub const TIBIAL_CELL: u64 = 8;
    /// Tracker (one per body, three consecutive ids).
    pub const TRACKER: u64 = 16;
}

/// A Gaussian noise source with its own reproducible stream.
#[derive(Debug, Clone)]
pub struct Gaussian {
    rng: ChaCha8Rng,
}

impl Gaussian {
    /// The stream `stream` of the rig seeded with `seed`.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Gaussian { rng }
    }

    /// One standard-normal draw times `sigma`.
    pub fn sample(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            return 0.0;
        }
        let z: f64 = StandardNormal.sample(&mut self.rng);
        z * sigma
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_repeats() {
        let mut a = Gaussian::new(7, stream::QUAD_CELL);
        let mut b = Gaussian::new(7, stream::QUAD_CELL);
        for _ in 0..100 {
            assert_eq!(a.sample(1.0).to_bits(), b.sample(1.0).to_bits());
        }
    }

    #[test]
    fn streams_differ_and_have_unit_variance() {
        let mut a = Gaussian::new(7, stream::QUAD_CELL);
        let mut b = Gaussian::new(7, stream::PF_CELL);
        assert_ne!(a.sample(1.0), b.sample(1.0));
        let n = 20_000;
        let var: f64 = (0..n).map(|_| a.sample(2.0).powi(2)).sum::<f64>() / n as f64;
        assert!((var - 4.0).abs() < 0.2, "variance {var}");
    }
}
