//! What several integration tests share: seeded random test data from `rand_chacha`.

// Each test binary that includes the module uses part of it.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A reproducible stream of test data: uniform values in `[-1, 1)` from ChaCha8 with `seed`.
pub struct TestRng(ChaCha8Rng);

impl TestRng {
    /// The stream of `seed`.
    pub fn new(seed: u64) -> Self {
        TestRng(ChaCha8Rng::seed_from_u64(seed))
    }

    /// The next value, uniform in `[-1, 1)`.
    pub fn next(&mut self) -> f64 {
        self.0.gen_range(-1.0..1.0)
    }

    /// An `r x c` matrix of values in `[-scale, scale)`.
    pub fn matrix(&mut self, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| scale * self.next())
    }

    /// A vector of `n` values in `[-scale, scale)`.
    pub fn vector(&mut self, n: usize, scale: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| scale * self.next())
    }
}
