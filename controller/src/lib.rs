//! Policies: whatever turns an observation into an action.
//!
//! `controller` owns the [`Policy`] interface that rollouts, the optimizer and the
//! real-time controller process call, and the policies themselves: the open-loop
//! [`ActionSequence`] (replaying a recorded list of actions, as `zo rollout --actions`
//! does); ONNX policy bundles ([`bundle`]: writer, reader, tract runner and the
//! differentiable f64 evaluator PGD takes gradients from) run as [`BundlePolicy`]; Zhang et
//! al.'s [`LearnedAdversary`]; the torch-free checkpoint reader and ATLA importer
//! ([`checkpoint`], [`atla`]); and the built-in default victims ([`victims`]).
//!
//! A policy knows nothing of plants, perturbations or IPC: it sees one observation at a
//! time and keeps whatever per-episode memory it needs (reset by [`Policy::reset`]).
//!
//! ```
//! use controller::{ActionSequence, Policy};
//! let mut replay = ActionSequence::new(vec![vec![0.5], vec![-0.5]]);
//! let mut a = [0.0];
//! replay.act(&[0.0, 1.0], &mut a);
//! assert_eq!(a, [0.5]);
//! ```

pub mod atla;
pub mod bench;
pub mod bundle;
pub mod checkpoint;
mod policy;
pub mod sb3;
pub mod victims;

pub use policy::{BundlePolicy, LearnedAdversary, Memory};

/// Maps an observation to an action, step by step within one episode.
pub trait Policy {
    /// Writes the action for `observation` into `action`.
    fn act(&mut self, observation: &[f64], action: &mut [f64]);
    /// Forgets per-episode state (recurrent memory, replay position).
    fn reset(&mut self) {}
}

/// Replays a fixed list of actions, ignoring what it observes; past the end it holds the
/// last action (callers check lengths before relying on that).
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSequence {
    actions: Vec<Vec<f64>>,
    next: usize,
}

impl ActionSequence {
    pub fn new(actions: Vec<Vec<f64>>) -> Self {
        ActionSequence { actions, next: 0 }
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    pub fn actions(&self) -> &[Vec<f64>] {
        &self.actions
    }
}

impl Policy for ActionSequence {
    fn act(&mut self, _observation: &[f64], action: &mut [f64]) {
        if let Some(a) = self.actions.get(self.next).or(self.actions.last()) {
            action.copy_from_slice(a);
        }
        self.next += 1;
    }

    fn reset(&mut self) {
        self.next = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replays_in_order_and_resets() {
        let mut p = ActionSequence::new(vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
        let mut a = [0.0; 2];
        p.act(&[], &mut a);
        assert_eq!(a, [1.0, 2.0]);
        p.act(&[], &mut a);
        assert_eq!(a, [3.0, 4.0]);
        p.act(&[], &mut a);
        assert_eq!(a, [3.0, 4.0]);
        p.reset();
        p.act(&[], &mut a);
        assert_eq!(a, [1.0, 2.0]);
    }
}
