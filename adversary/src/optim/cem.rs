//! The cross-entropy method with a diagonal Gaussian.
//!
//! Each generation draws `population` points from N(μ, σ²) (each coordinate clipped to the
//! box: the box is the search space, not user data), keeps the best fraction as elites and
//! moves μ and σ toward the elites' mean and (population) standard deviation, by a
//! smoothing weight. σ never drops below a floor, so the search cannot freeze on a point.
//! [`CemSettings`] holds the tunables; its default is the strongest measured setting
//! (`docs/results/strength/LEDGER.md`), [`CemSettings::AUTHORS`] the paper authors' later
//! CEM (`optimization_attack.py`, `optimizer == "cem"`).

use schedules::rng::Rng;

pub use schedules::tuning::CemSettings;

use super::Optimizer;

#[derive(Debug)]
pub struct Cem {
    lower: f64,
    upper: f64,
    settings: CemSettings,
    population: usize,
    mean: Vec<f64>,
    std: Vec<f64>,
    rng: Rng,
}

impl Cem {
    /// CEM over `[−1, 1]^dim` from μ = `start` (the box's centre when `None`).
    pub fn new(dim: usize, budget: usize, settings: CemSettings, start: Option<&[f64]>, rng: Rng) -> Cem {
        let (lower, upper) = (-1.0, 1.0);
        let mean = super::start_point(dim, start);
        Cem {
            lower,
            upper,
            population: settings.population(budget),
            settings,
            mean,
            std: vec![settings.initial_std; dim],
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
        // At least two elites, so σ learns a spread, except from the one point a budget's
        // remainder can leave for the last generation (its update is then never used).
        let n_points = points.len();
        if n_points == 0 {
            return;
        }
        let elites = ((n_points as f64 * self.settings.elite_fraction).round() as usize).max(2).min(n_points);
        let n = elites as f64;
        let w = self.settings.smoothing;
        for d in 0..self.mean.len() {
            let mean = order[..elites].iter().map(|&i| points[i][d]).sum::<f64>() / n;
            let var = order[..elites].iter().map(|&i| (points[i][d] - mean).powi(2)).sum::<f64>() / n;
            self.mean[d] = w * mean + (1.0 - w) * self.mean[d];
            self.std[d] = (w * var.sqrt() + (1.0 - w) * self.std[d]).max(self.settings.min_std);
        }
    }
}

#[cfg(test)]
mod tests {
    use schedules::rng::Stream;

    use super::*;

    #[test]
    fn the_first_generation_is_centred_on_the_start_and_clipped_to_the_box() {
        let start = [0.9, -0.5, 0.0];
        let settings = CemSettings { initial_std: 0.1, ..CemSettings::AUTHORS };
        let mut cem = Cem::new(3, 15_000, settings, Some(&start), Rng::new(1, Stream::Optimizer));
        let points = cem.ask(usize::MAX);
        assert_eq!(points.len(), 1000);
        for (d, s) in start.iter().enumerate() {
            let mean = points.iter().map(|p| p[d]).sum::<f64>() / points.len() as f64;
            // Clipping at 1 pulls the first coordinate's mean a little below 0.9.
            assert!((mean - s).abs() < 0.02, "coordinate {d}: mean {mean}, start {s}");
        }
        assert!(points.iter().flatten().all(|x| (-1.0..=1.0).contains(x)));
    }

    #[test]
    fn the_update_follows_the_elites_and_keeps_the_floor() {
        let settings = CemSettings {
            generations: 1,
            min_population: 10,
            elite_fraction: 0.2,
            smoothing: 1.0,
            initial_std: 0.5,
            min_std: 0.3,
        };
        let mut cem = Cem::new(1, 10, settings, None, Rng::new(2, Stream::Optimizer));
        let points: Vec<Vec<f64>> = (0..10).map(|k| vec![k as f64 / 10.0]).collect();
        let values: Vec<f64> = (0..10).map(|k| -(k as f64)).collect();
        cem.tell(points, &values);
        // Elites: the two best (0.9 and 0.8); their std 0.05 is under the floor.
        assert!((cem.mean[0] - 0.85).abs() < 1e-12 && cem.std[0] == 0.3);
    }
}
