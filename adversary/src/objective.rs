//! What the attacker minimizes over a partition's rollout.
//!
//! A [`Metric`] folds the rollout step by step into one cost (lower is better for the
//! attacker), so a metric can be a sum (reward), a sum with a bonus (reward + failure) or
//! an extremum (a minimum distance) without the search knowing which.

/// One step of a rollout as a metric sees it.
#[derive(Debug, Clone, Copy)]
pub struct StepView<'a> {
    /// The step's index in the episode.
    pub index: usize,
    pub reward: f64,
    /// The benchmark's termination rule fired on this step.
    pub terminated: bool,
    /// The raw observation after the step.
    pub observation: &'a [f64],
}

/// A cost over a rollout: `fold(…fold(initial(), step_0)…, step_k)`.
pub trait Metric: Send + Sync + std::fmt::Debug {
    /// The name schedules and reports record.
    fn name(&self) -> String;
    fn initial(&self) -> f64 {
        0.0
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64;
}

/// The benchmark reward: the attacker minimizes the victim's return (the paper's objective).
#[derive(Debug, Clone, Copy, Default)]
pub struct Reward;

impl Metric for Reward {
    fn name(&self) -> String {
        "reward".into()
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        cost + step.reward
    }
}

/// Reward minus a bonus when the plant terminates (falls), as the paper's code rewarded the
/// attacker for ending Hopper, Walker2d and Ant episodes early.
#[derive(Debug, Clone, Copy)]
pub struct RewardFailure {
    pub bonus: f64,
}

impl Metric for RewardFailure {
    fn name(&self) -> String {
        format!("reward+failure(bonus={})", self.bonus)
    }
    fn fold(&self, cost: f64, step: &StepView) -> f64 {
        cost + step.reward - if step.terminated { self.bonus } else { 0.0 }
    }
}
