//! Uniform random search: the control every other optimizer must beat.

use schedules::rng::Rng;

use super::{Optimizer, uniform_point};

#[derive(Debug)]
pub struct RandomSearch {
    dim: usize,
    lower: f64,
    upper: f64,
    batch: usize,
    rng: Rng,
}

impl RandomSearch {
    pub fn new(dim: usize, lower: f64, upper: f64, batch: usize, rng: Rng) -> RandomSearch {
        RandomSearch { dim, lower, upper, batch: batch.max(1), rng }
    }
}

impl Optimizer for RandomSearch {
    fn ask(&mut self, max: usize) -> Vec<Vec<f64>> {
        (0..self.batch.min(max)).map(|_| uniform_point(&mut self.rng, self.dim, self.lower, self.upper)).collect()
    }

    fn tell(&mut self, _points: Vec<Vec<f64>>, _values: &[f64]) {}
}
