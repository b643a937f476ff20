//! Zeroth-order outer optimizers over a box, behind one ask/tell interface.
//!
//! An optimizer proposes a batch of points, the caller evaluates them (in parallel or not:
//! the values depend on the points alone) and tells the values back in the same order. A
//! run's result therefore depends on the seed and the batch sizes the optimizer chooses,
//! never on how many threads evaluated them.

use schedules::rng::Rng;

mod cem;
mod cmaes;
mod random;
mod sracos;

pub use cem::{Cem, CemSettings};
pub use cmaes::{CmaSettings, SepCmaEs};
pub use random::RandomSearch;
pub use sracos::Sracos;

/// A minimizer over the box `[lower, upper]^dim`.
pub trait Optimizer: Send {
    /// Up to `max` (≥ 1) new points to evaluate.
    fn ask(&mut self, max: usize) -> Vec<Vec<f64>>;
    /// The values of the points of the last `ask`, in order.
    fn tell(&mut self, points: Vec<Vec<f64>>, values: &[f64]);
}

schedules::named_enum! {
    /// The outer optimizers `zo optimize --optimizer` offers.
    "optimizer", pub enum OptimizerKind {
        Sracos = "sracos",
        Cem = "cem",
        /// Separable CMA-ES.
        CmaEs = "cma-es",
        Random = "random",
    }
}

impl OptimizerKind {
    /// A fresh optimizer for a `budget`-evaluation run over `[−1, 1]^dim`. `batch` is the
    /// number of proposals per round that SRACOS and random search make (CEM's generation
    /// size follows from the budget); it is part of the algorithm, not of the machine.
    /// `start`, when given, is where CEM and CMA-ES centre their first generation (the
    /// others ignore it).
    pub fn build(
        self,
        dim: usize,
        budget: usize,
        batch: usize,
        tuning: &Tuning,
        start: Option<&[f64]>,
        rng: Rng,
    ) -> Box<dyn Optimizer> {
        match self {
            OptimizerKind::Sracos => Box::new(Sracos::new(dim, -1.0, 1.0, budget, batch, rng)),
            OptimizerKind::Cem => Box::new(Cem::new(dim, budget, tuning.cem, start, rng)),
            OptimizerKind::CmaEs => Box::new(SepCmaEs::new(dim, tuning.cma, start, rng)),
            OptimizerKind::Random => Box::new(RandomSearch::new(dim, -1.0, 1.0, batch, rng)),
        }
    }
}

/// The tunables of the optimizers that have any beyond the budget and batch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tuning {
    pub cem: CemSettings,
    pub cma: CmaSettings,
}

impl Tuning {
    /// Why the settings cannot run, if they cannot.
    pub fn check(&self) -> Result<(), schedules::tuning::TuningError> {
        self.cem.check()?;
        self.cma.check()
    }
}

/// The best point of a run and its value (the first found among equals).
#[derive(Debug, Clone, PartialEq)]
pub struct Best {
    pub point: Vec<f64>,
    pub value: f64,
    /// Its position in evaluation order (0-based).
    pub index: usize,
}

/// Runs `optimizer` for exactly `budget` evaluations of `evaluate(first_index, points)`,
/// which returns one value per point.
pub fn minimize<F>(optimizer: &mut dyn Optimizer, budget: usize, mut evaluate: F) -> Option<Best>
where
    F: FnMut(usize, &[Vec<f64>]) -> Vec<f64>,
{
    let mut best: Option<Best> = None;
    let mut done = 0;
    while done < budget {
        let points = optimizer.ask(budget - done);
        assert!(!points.is_empty() && points.len() <= budget - done, "optimizer asked for a bad batch");
        let values = evaluate(done, &points);
        for (k, (p, &v)) in points.iter().zip(&values).enumerate() {
            if best.as_ref().is_none_or(|b| v < b.value) {
                best = Some(Best { point: p.clone(), value: v, index: done + k });
            }
        }
        done += points.len();
        optimizer.tell(points, &values);
    }
    best
}

/// Where a distribution-based search centres its first generation: `start` (a warm start)
/// or the box's centre.
fn start_point(dim: usize, start: Option<&[f64]>) -> Vec<f64> {
    match start {
        Some(s) => {
            assert_eq!(s.len(), dim, "warm start of the wrong dimension");
            s.to_vec()
        }
        None => vec![0.0; dim],
    }
}

fn uniform_point(rng: &mut Rng, dim: usize, lower: f64, upper: f64) -> Vec<f64> {
    (0..dim).map(|_| rng.uniform_in(lower, upper)).collect()
}

#[cfg(test)]
mod tests {
    use schedules::rng::Stream;
    use schedules::tuning::{CemSettings, CmaSettings};

    use super::*;

    /// The budgets where a run's shape changes: small ones, each population's edges (CEM's
    /// budget/15 and its floors of 10 and 40, CMA-ES's λ), SRACOS's train-size thresholds.
    fn edge_budgets() -> Vec<usize> {
        let mut budgets: Vec<usize> = (1..=130).collect();
        for edge in [150, 200, 400, 600, 601, 1000, 1500] {
            budgets.extend([edge - 1, edge, edge + 1]);
        }
        budgets.sort_unstable();
        budgets.dedup();
        budgets
    }

    /// No optimizer panics, asks for an empty or oversized batch, leaves the box or misses
    /// the budget, at any budget, dimension or tuning `zo optimize` accepts.
    #[test]
    fn every_optimizer_runs_every_budget_to_the_end() {
        let cems = [
            CemSettings::STRONGEST,
            CemSettings::AUTHORS,
            CemSettings::FIRST,
            CemSettings { generations: 1000, min_population: 2, elite_fraction: 1e-9, ..CemSettings::AUTHORS },
        ];
        let cmas = [CmaSettings::default(), CmaSettings { population: Some(2), initial_sigma: 3.0 }];
        let budgets = edge_budgets();
        for kind in [OptimizerKind::Sracos, OptimizerKind::Cem, OptimizerKind::CmaEs, OptimizerKind::Random] {
            for dim in [1, 2, 7, 61] {
                for (t, &budget) in budgets.iter().enumerate() {
                    let tuning = Tuning { cem: cems[t % cems.len()], cma: cmas[t % cmas.len()] };
                    tuning.check().unwrap();
                    let batch = 1 + t % 3;
                    let start = vec![0.9; dim];
                    let start = (t % 2 == 0).then_some(start.as_slice());
                    let rng = Rng::keyed(t as u64, Stream::Optimizer, &[dim as u64]);
                    let mut optimizer = kind.build(dim, budget, batch, &tuning, start, rng);
                    let mut evaluated = 0;
                    let best = minimize(optimizer.as_mut(), budget, |_, points| {
                        evaluated += points.len();
                        for p in points {
                            assert!(p.len() == dim && p.iter().all(|x| (-1.0..=1.0).contains(x)), "{kind:?} {p:?}");
                        }
                        // Ties and a constant stretch exercise the sorts and the elite cut.
                        points.iter().map(|p| (p[0] * 4.0).round()).collect()
                    });
                    assert_eq!(evaluated, budget, "{kind:?}, dim {dim}, budget {budget}");
                    assert!(best.is_some_and(|b| b.index < budget));
                }
            }
        }
    }
}
