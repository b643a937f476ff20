//! The cross-entropy method with a diagonal Gaussian.
//!
//! Each generation draws `population` points from N(μ, σ²) (each coordinate clipped to the
//! box: the box is the search space, not user data), keeps the best 10 % as elites and
//! moves μ and σ toward the elites' mean and standard deviation with smoothing 0.7. The
//! population is a fifteenth of the budget (at least 10), so a run has about fifteen
//! generations whatever its budget; σ starts at half the box's half-width and never drops
//! below 1 % of it, so the search cannot freeze on a point.

use schedules::rng::Rng;

use super::Optimizer;

const GENERATIONS: usize = 15;
const ELITE_FRACTION: f64 = 0.1;
const SMOOTHING: f64 = 0.7;

#[derive(Debug)]
pub struct Cem {
    lower: f64,
    upper: f64,
    population: usize,
    mean: Vec<f64>,
    std: Vec<f64>,
    min_std: f64,
    rng: Rng,
}

impl Cem {
    pub fn new(dim: usize, lower: f64, upper: f64, budget: usize, rng: Rng) -> Cem {
        let half = (upper - lower) / 2.0;
        Cem {
            lower,
            upper,
            population: (budget / GENERATIONS).max(10),
            mean: vec![lower + half; dim],
            std: vec![half / 2.0; dim],
            min_std: half / 100.0,
            rng,
        }
    }
}

impl Optimizer for Cem {
    fn ask(&mut self, max: usize) -> Vec<Vec<f64>> {
        (0..self.population.min(max))
            .map(|_| {
                self.mean
                    .iter()
                    .zip(&self.std)
                    .map(|(m, s)| (m + s * self.rng.standard_normal()).clamp(self.lower, self.upper))
                    .collect()
            })
            .collect()
    }

    fn tell(&mut self, points: Vec<Vec<f64>>, values: &[f64]) {
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let elites = ((points.len() as f64 * ELITE_FRACTION).ceil() as usize).max(1);
        let n = elites as f64;
        for d in 0..self.mean.len() {
            let mean = order[..elites].iter().map(|&i| points[i][d]).sum::<f64>() / n;
            let var = order[..elites].iter().map(|&i| (points[i][d] - mean).powi(2)).sum::<f64>() / n;
            self.mean[d] = SMOOTHING * mean + (1.0 - SMOOTHING) * self.mean[d];
            self.std[d] = (SMOOTHING * var.sqrt() + (1.0 - SMOOTHING) * self.std[d]).max(self.min_std);
        }
    }
}
