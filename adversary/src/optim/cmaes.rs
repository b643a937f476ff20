//! Separable CMA-ES (Ros & Hansen, PPSN 2008): CMA-ES with a diagonal covariance, whose
//! learning rates are raised by (n + 2)/3 because only n variances are learned.
//!
//! A full covariance cannot be learned at the attack's size: 120 dimensions and 1500
//! evaluations are about 80 generations, while the rank-μ rate of full CMA-ES is
//! O(μ_eff/n²) per generation. The diagonal version adapts per-coordinate scales at O(1/n).
//! The constants are Hansen's tutorial defaults (arXiv:1604.00772, Table 1): λ = 4 +
//! ⌊3 ln n⌋, μ = ⌊λ/2⌋ log-weights, cumulation c_σ and c_c, damping d_σ, the h_σ stall.
//!
//! The box: a sample is clipped to [−1, 1] before it is evaluated, and the update uses the
//! clipped point (its step y = (x − m)/σ), so the distribution only learns from points it
//! actually scored.

use schedules::rng::Rng;

pub use schedules::tuning::CmaSettings;

use super::Optimizer;

#[derive(Debug)]
pub struct SepCmaEs {
    lambda: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    /// E‖N(0, I)‖.
    chi_n: f64,
    mean: Vec<f64>,
    sigma: f64,
    /// √diag(C).
    scale: Vec<f64>,
    p_sigma: Vec<f64>,
    p_c: Vec<f64>,
    generation: u32,
    rng: Rng,
}

impl SepCmaEs {
    /// sep-CMA-ES over `[−1, 1]^dim` from m = `start` (the box's centre when `None`).
    pub fn new(dim: usize, settings: CmaSettings, start: Option<&[f64]>, rng: Rng) -> SepCmaEs {
        let n = dim as f64;
        let lambda = settings.population.unwrap_or(4 + (3.0 * n.ln()).floor() as usize).max(2);
        let mu = (lambda / 2).max(1);
        let raw: Vec<f64> = (1..=mu).map(|i| (mu as f64 + 0.5).ln() - (i as f64).ln()).collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (n + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (n + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / n) / (n + 4.0 + 2.0 * mu_eff / n);
        let sep = (n + 2.0) / 3.0;
        let c_1 = (sep * 2.0 / ((n + 1.3).powi(2) + mu_eff)).min(1.0);
        let c_mu = (sep * 2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((n + 2.0).powi(2) + mu_eff)).min(1.0 - c_1);
        let chi_n = n.sqrt() * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n));
        let mean = super::start_point(dim, start);
        SepCmaEs {
            lambda,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            mean,
            sigma: settings.initial_sigma,
            scale: vec![1.0; dim],
            p_sigma: vec![0.0; dim],
            p_c: vec![0.0; dim],
            generation: 0,
            rng,
        }
    }
}

impl Optimizer for SepCmaEs {
    fn ask(&mut self, max: usize) -> Vec<Vec<f64>> {
        (0..self.lambda.min(max))
            .map(|_| {
                self.mean
                    .iter()
                    .zip(&self.scale)
                    .map(|(m, d)| (m + self.sigma * d * self.rng.standard_normal()).clamp(-1.0, 1.0))
                    .collect()
            })
            .collect()
    }

    fn tell(&mut self, points: Vec<Vec<f64>>, values: &[f64]) {
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        // A short last batch (the budget's remainder) weighs what it has.
        let mu = self.weights.len().min(points.len());
        let total: f64 = self.weights[..mu].iter().sum();
        let weights: Vec<f64> = self.weights[..mu].iter().map(|w| w / total).collect();
        let n = self.mean.len();
        let steps: Vec<Vec<f64>> = order[..mu]
            .iter()
            .map(|&i| points[i].iter().zip(&self.mean).map(|(x, m)| (x - m) / self.sigma).collect())
            .collect();
        let mut y_w = vec![0.0; n];
        for (w, y) in weights.iter().zip(&steps) {
            for (acc, v) in y_w.iter_mut().zip(y) {
                *acc += w * v;
            }
        }
        for (m, y) in self.mean.iter_mut().zip(&y_w) {
            *m += self.sigma * y;
        }
        let cs = (self.c_sigma * (2.0 - self.c_sigma) * self.mu_eff).sqrt();
        for ((p, y), d) in self.p_sigma.iter_mut().zip(&y_w).zip(&self.scale) {
            *p = (1.0 - self.c_sigma) * *p + cs * y / d;
        }
        self.generation += 1;
        let norm = self.p_sigma.iter().map(|p| p * p).sum::<f64>().sqrt();
        let decay = (1.0 - (1.0 - self.c_sigma).powi(2 * self.generation as i32)).sqrt();
        let stalled = norm / decay >= (1.4 + 2.0 / (n as f64 + 1.0)) * self.chi_n;
        let h_sigma = if stalled { 0.0 } else { 1.0 };
        let cc = (self.c_c * (2.0 - self.c_c) * self.mu_eff).sqrt();
        for (p, y) in self.p_c.iter_mut().zip(&y_w) {
            *p = (1.0 - self.c_c) * *p + h_sigma * cc * y;
        }
        let keep = 1.0 - self.c_1 - self.c_mu + (1.0 - h_sigma) * self.c_1 * self.c_c * (2.0 - self.c_c);
        for d in 0..n {
            let rank_mu: f64 = weights.iter().zip(&steps).map(|(w, y)| w * y[d] * y[d]).sum();
            let var = keep * self.scale[d].powi(2) + self.c_1 * self.p_c[d].powi(2) + self.c_mu * rank_mu;
            self.scale[d] = var.max(1e-300).sqrt();
        }
        self.sigma *= ((self.c_sigma / self.d_sigma) * (norm / self.chi_n - 1.0)).exp();
        // A σ that outgrows the box only produces clipped corners.
        self.sigma = self.sigma.min(4.0);
    }
}

#[cfg(test)]
mod tests {
    use schedules::rng::Stream;

    use super::super::minimize;
    use super::*;

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 0.3).powi(2)).sum()
    }

    #[test]
    fn it_converges_on_a_small_sphere_and_repeats_itself() {
        let run = |budget| {
            let mut es = SepCmaEs::new(10, CmaSettings::default(), None, Rng::new(7, Stream::Optimizer));
            minimize(&mut es, budget, |_, pts| pts.iter().map(|p| sphere(p)).collect()).unwrap()
        };
        let best = run(3000);
        assert!(best.value < 1e-8, "sphere after 3000 evaluations: {}", best.value);
        // A budget that ends mid-generation (the last batch is short) is still deterministic.
        assert_eq!(run(1003), run(1003));
    }
}
