//! Zeroth-order outer optimizers over a box, behind one ask/tell interface.
//!
//! An optimizer proposes a batch of points, the caller evaluates them (in parallel or not:
//! the values depend on the points alone) and tells the values back in the same order. A
//! run's result therefore depends on the seed and the batch sizes the optimizer chooses,
//! never on how many threads evaluated them.

use std::fmt;
use std::str::FromStr;

use schedules::rng::Rng;

mod cem;
mod random;
mod sracos;

pub use cem::Cem;
pub use random::RandomSearch;
pub use sracos::Sracos;

/// A minimizer over the box `[lower, upper]^dim`.
pub trait Optimizer: Send {
    /// Up to `max` (≥ 1) new points to evaluate.
    fn ask(&mut self, max: usize) -> Vec<Vec<f64>>;
    /// The values of the points of the last `ask`, in order.
    fn tell(&mut self, points: Vec<Vec<f64>>, values: &[f64]);
}

/// The outer optimizers `zo optimize --optimizer` offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OptimizerKind {
    Sracos,
    Cem,
    Random,
}

impl OptimizerKind {
    pub fn as_str(self) -> &'static str {
        match self {
            OptimizerKind::Sracos => "sracos",
            OptimizerKind::Cem => "cem",
            OptimizerKind::Random => "random",
        }
    }

    /// A fresh optimizer for a `budget`-evaluation run. `batch` is the number of proposals
    /// per round that SRACOS and random search make (CEM's generation size follows from the
    /// budget); it is part of the algorithm, not of the machine.
    pub fn build(self, dim: usize, budget: usize, batch: usize, rng: Rng) -> Box<dyn Optimizer> {
        match self {
            OptimizerKind::Sracos => Box::new(Sracos::new(dim, -1.0, 1.0, budget, batch, rng)),
            OptimizerKind::Cem => Box::new(Cem::new(dim, -1.0, 1.0, budget, rng)),
            OptimizerKind::Random => Box::new(RandomSearch::new(dim, -1.0, 1.0, batch, rng)),
        }
    }
}

impl fmt::Display for OptimizerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for OptimizerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sracos" => Ok(OptimizerKind::Sracos),
            "cem" => Ok(OptimizerKind::Cem),
            "random" => Ok(OptimizerKind::Random),
            _ => Err(format!("unknown optimizer {s:?}: expected sracos, cem or random")),
        }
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

fn uniform_point(rng: &mut Rng, dim: usize, lower: f64, upper: f64) -> Vec<f64> {
    (0..dim).map(|_| rng.uniform_in(lower, upper)).collect()
}
