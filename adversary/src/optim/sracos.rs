//! Sequential RACOS (Hu, Qian & Yu, AAAI 2017), as ZOOpt 0.4.2 implements it for
//! continuous dimensions (`SRacos.opt` with the default `WR` replacement).
//!
//! Parameters follow ZOOpt's automatic choice: the training set (`train_size`, of which
//! `positive_size` are positives) grows with the budget (≤ 50: 4/1, ≤ 100: 6/1,
//! ≤ 1000: 12/2, else 22/2); the exploitation probability is 0.99; the number of
//! "uncertain bits" (coordinates resampled per proposal) is 1 up to 100 dimensions,
//! 2 up to 1000, else 3.
//!
//! One round: pick a random positive x⁺; shrink the sampling box coordinate by coordinate
//! (random coordinate k, random surviving negative x⁻, cut at a uniform point between
//! x⁺_k and x⁻_k) until it excludes every negative; copy x⁺ and resample `ub` random
//! coordinates inside the box. With probability 0.01 the proposal is uniform instead.
//! The evaluated point enters the sorted positives if it beats one (pushing the worst
//! positive out), and whatever leaves replaces the worst negative if better.
//!
//! Extension: `batch` proposals per round, all drawn from the same sets, then inserted in
//! order. `batch = 1` is ZOOpt's algorithm; larger batches let the rollouts run in
//! parallel (ZOOpt's asynchronous ASRACOS does the same with its `server_num`). ZOOpt
//! also rejects a proposal equal to an evaluated point; for continuous coordinates drawn
//! from a uniform generator that cannot happen in practice, so the check is left out.

use schedules::rng::Rng;

use super::{Optimizer, uniform_point};

#[derive(Debug, Clone)]
struct Solution {
    x: Vec<f64>,
    value: f64,
}

/// SRACOS over `[lower, upper]^dim`.
#[derive(Debug)]
pub struct Sracos {
    dim: usize,
    lower: f64,
    upper: f64,
    train_size: usize,
    positive_size: usize,
    uncertain_bits: usize,
    probability: f64,
    batch: usize,
    rng: Rng,
    /// The initial uniform samples, until `train_size` of them are evaluated.
    initial: Vec<Solution>,
    /// Sorted ascending by value.
    positive: Vec<Solution>,
    negative: Vec<Solution>,
    region: Vec<(f64, f64)>,
}

impl Sracos {
    pub fn new(dim: usize, lower: f64, upper: f64, budget: usize, batch: usize, rng: Rng) -> Sracos {
        let (train_size, positive_size) = match budget {
            0..=50 => (4, 1),
            51..=100 => (6, 1),
            101..=1000 => (12, 2),
            _ => (22, 2),
        };
        let uncertain_bits = match dim {
            0..=100 => 1,
            101..=1000 => 2,
            _ => 3,
        };
        Sracos {
            dim,
            lower,
            upper,
            train_size,
            positive_size,
            uncertain_bits,
            probability: 0.99,
            batch: batch.max(1),
            rng,
            initial: vec![],
            positive: vec![],
            negative: vec![],
            region: vec![(lower, upper); dim],
        }
    }

    fn initialized(&self) -> bool {
        !self.positive.is_empty()
    }

    /// ZOOpt's `RacosClassification.mixed_classification` + `rand_sample` (continuous).
    fn classifier_sample(&mut self) -> Vec<f64> {
        let rng = &mut self.rng;
        for r in self.region.iter_mut() {
            *r = (self.lower, self.upper);
        }
        let x_pos = self.positive[rng.below(self.positive.len())].x.clone();
        let mut live = self.negative.len();
        while live > 0 {
            let k = rng.below(self.dim);
            let pos_k = x_pos[k];
            let neg_k = self.negative[rng.below(live)].x[k];
            if pos_k < neg_k {
                let r = rng.uniform_in(pos_k, neg_k);
                if r < self.region[k].1 {
                    self.region[k].1 = r;
                    let mut i = 0;
                    while i < live {
                        if self.negative[i].x[k] >= r {
                            live -= 1;
                            self.negative.swap(i, live);
                        } else {
                            i += 1;
                        }
                    }
                }
            } else {
                let r = rng.uniform_in(neg_k, pos_k);
                if r > self.region[k].0 {
                    self.region[k].0 = r;
                    let mut i = 0;
                    while i < live {
                        if self.negative[i].x[k] <= r {
                            live -= 1;
                            self.negative.swap(i, live);
                        } else {
                            i += 1;
                        }
                    }
                }
            }
        }
        // np.random.choice(index_set, ub, replace=False): a partial Fisher–Yates shuffle.
        let mut index: Vec<usize> = (0..self.dim).collect();
        let ub = self.uncertain_bits.min(self.dim);
        let mut x = x_pos;
        for j in 0..ub {
            let pick = j + rng.below(self.dim - j);
            index.swap(j, pick);
            let k = index[j];
            x[k] = rng.uniform_in(self.region[k].0, self.region[k].1);
        }
        x
    }

    /// ZOOpt's `strategy_wr`: insert into the sorted positives, then let whatever falls out
    /// replace the worst negative if it is better.
    fn insert(&mut self, solution: Solution) {
        // ZOOpt's binary search: before the first positive ≥ the value, except that a tie
        // with the worst positive goes after it.
        let (first, last) = (self.positive[0].value, self.positive[self.positive.len() - 1].value);
        let at = if solution.value > first && solution.value >= last {
            self.positive.len()
        } else {
            self.positive.partition_point(|p| p.value < solution.value)
        };
        let out = if at < self.positive.len() {
            self.positive.insert(at, solution);
            self.positive.pop().expect("positives are not empty")
        } else {
            solution
        };
        let worst = (0..self.negative.len()).fold(None::<usize>, |w, i| match w {
            Some(j) if self.negative[j].value >= self.negative[i].value => Some(j),
            _ => Some(i),
        });
        if let Some(w) = worst
            && self.negative[w].value > out.value
        {
            self.negative[w] = out;
        }
    }
}

impl Optimizer for Sracos {
    fn ask(&mut self, max: usize) -> Vec<Vec<f64>> {
        if !self.initialized() {
            let n = (self.train_size - self.initial.len()).min(max);
            return (0..n).map(|_| uniform_point(&mut self.rng, self.dim, self.lower, self.upper)).collect();
        }
        (0..self.batch.min(max))
            .map(|_| {
                if self.rng.uniform() < self.probability {
                    self.classifier_sample()
                } else {
                    uniform_point(&mut self.rng, self.dim, self.lower, self.upper)
                }
            })
            .collect()
    }

    fn tell(&mut self, points: Vec<Vec<f64>>, values: &[f64]) {
        let solutions = points.into_iter().zip(values).map(|(x, &value)| Solution { x, value });
        if self.initialized() {
            solutions.for_each(|s| self.insert(s));
            return;
        }
        self.initial.extend(solutions);
        if self.initial.len() >= self.train_size {
            // ZOOpt's `selection`: a stable sort, the best `positive_size` become positives.
            let mut data = std::mem::take(&mut self.initial);
            data.sort_by(|a, b| a.value.total_cmp(&b.value));
            self.negative = data.split_off(self.positive_size.min(data.len()));
            self.positive = data;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::minimize;
    use schedules::rng::Stream;

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 0.2) * (v - 0.2)).sum()
    }

    #[test]
    fn improves_on_random_sampling_and_stays_in_the_box() {
        let dim = 20;
        let mut opt = Sracos::new(dim, -1.0, 1.0, 600, 1, Rng::new(1, Stream::Optimizer));
        let mut outside = 0;
        let best = minimize(&mut opt, 600, |_, pts| {
            outside += pts.iter().flatten().filter(|v| !(-1.0..=1.0).contains(*v)).count();
            pts.iter().map(|p| sphere(p)).collect()
        })
        .unwrap();
        assert_eq!(outside, 0);
        // Uniform points have E[sphere] = dim·(1/3 + 0.04) ≈ 7.5; SRACOS should get far below.
        assert!(best.value < 1.0, "best {}", best.value);
    }

    #[test]
    fn batches_are_deterministic_and_respect_the_budget() {
        let run = |batch| {
            let mut opt = Sracos::new(30, -1.0, 1.0, 333, batch, Rng::new(7, Stream::Optimizer));
            let mut count = 0;
            let best = minimize(&mut opt, 333, |_, pts| {
                count += pts.len();
                pts.iter().map(|p| sphere(p)).collect()
            })
            .unwrap();
            (best, count)
        };
        assert_eq!(run(3), run(3));
        assert_eq!(run(3).1, 333);
        assert_eq!(run(1).1, 333);
    }
}
