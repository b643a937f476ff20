//! Bundles as step-by-step policies: normalize, evaluate, clip, with the recurrent state
//! kept per episode and the normalized input exposed, since δ attacks act on z.

use crate::Policy;
use crate::bundle::{Bundle, BundleMeta, Evaluator, Role};

/// An evaluator plus the recurrent state it carries from step to step.
#[derive(Debug, Clone)]
struct Stepper {
    eval: Evaluator,
    h: Vec<f64>,
    c: Vec<f64>,
}

impl Stepper {
    fn new(bundle: &Bundle) -> Stepper {
        let eval = Evaluator::new(&bundle.network);
        let hidden = eval.hidden();
        Stepper { eval, h: vec![0.0; hidden], c: vec![0.0; hidden] }
    }

    /// Loads the current recurrent state into the evaluator.
    fn at_current_state(&mut self) -> &mut Evaluator {
        if !self.h.is_empty() {
            self.eval.set_state(&self.h, &self.c);
        }
        &mut self.eval
    }

    /// Evaluates z and advances the recurrent state.
    fn step(&mut self, z: &[f64]) -> &[f64] {
        self.at_current_state().forward(z);
        if !self.h.is_empty() {
            let (h, c) = self.eval.next_state();
            self.h.copy_from_slice(h);
            self.c.copy_from_slice(c);
        }
        self.eval.output()
    }

    fn reset(&mut self) {
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.c.iter_mut().for_each(|v| *v = 0.0);
    }
}

/// A policy's per-episode memory (the LSTM's h and c; empty for feed-forward policies),
/// saved at a partition start and restored before every candidate rollout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Memory {
    h: Vec<f64>,
    c: Vec<f64>,
}

/// A victim bundle run by the differentiable evaluator (no allocation per step).
#[derive(Debug, Clone)]
pub struct BundlePolicy {
    meta: BundleMeta,
    stepper: Stepper,
    z: Vec<f64>,
}

impl BundlePolicy {
    /// Panics if `bundle` is not a victim; callers check [`Bundle::meta`] first.
    pub fn new(bundle: &Bundle) -> BundlePolicy {
        assert_eq!(bundle.meta.role, Role::Victim, "BundlePolicy needs a victim bundle");
        BundlePolicy {
            meta: bundle.meta.clone(),
            stepper: Stepper::new(bundle),
            z: vec![0.0; bundle.network.input_width()],
        }
    }

    pub fn meta(&self) -> &BundleMeta {
        &self.meta
    }

    /// z of a raw observation.
    pub fn normalize(&self, obs: &[f64], z: &mut [f64]) {
        self.meta.normalizer.apply(obs, z);
    }

    /// The action for a (possibly perturbed) z, advancing the recurrent state.
    pub fn act_on_z(&mut self, z: &[f64], action: &mut [f64]) {
        let mean = self.stepper.step(z);
        for (((a, m), lo), hi) in action.iter_mut().zip(mean).zip(&self.meta.action_low).zip(&self.meta.action_high) {
            *a = m.clamp(*lo, *hi);
        }
    }

    /// The evaluator with the current recurrent state loaded, for gradient work that must
    /// not advance the episode (PGD evaluates many candidate z at one step).
    pub fn evaluator_at_current_state(&mut self) -> &mut Evaluator {
        self.stepper.at_current_state()
    }

    /// Copies the recurrent state into `into` (reusing its buffers).
    pub fn save_memory(&self, into: &mut Memory) {
        into.h.clone_from(&self.stepper.h);
        into.c.clone_from(&self.stepper.c);
    }

    /// Restores a state saved by [`BundlePolicy::save_memory`] of the same policy.
    pub fn restore_memory(&mut self, from: &Memory) {
        self.stepper.h.copy_from_slice(&from.h);
        self.stepper.c.copy_from_slice(&from.c);
    }

    /// The action bounds the policy clips to.
    pub fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&self.meta.action_low, &self.meta.action_high)
    }
}

impl Policy for BundlePolicy {
    fn act(&mut self, observation: &[f64], action: &mut [f64]) {
        let mut z = std::mem::take(&mut self.z);
        self.meta.normalizer.apply(observation, &mut z);
        self.act_on_z(&z, action);
        self.z = z;
    }

    fn reset(&mut self) {
        self.stepper.reset();
    }
}

/// Zhang et al.'s learned adversary: z* = z + ε·tanh(m(z)), with z the victim's
/// normalized observation.
#[derive(Debug, Clone)]
pub struct LearnedAdversary {
    stepper: Stepper,
    z_adv: Vec<f64>,
}

impl LearnedAdversary {
    /// Panics if `bundle` is not an adversary; callers check [`Bundle::meta`] first.
    pub fn new(bundle: &Bundle) -> LearnedAdversary {
        assert_eq!(bundle.meta.role, Role::Adversary, "LearnedAdversary needs an adversary bundle");
        LearnedAdversary { stepper: Stepper::new(bundle), z_adv: vec![0.0; bundle.network.input_width()] }
    }

    pub fn reset(&mut self) {
        self.stepper.reset();
    }

    /// Adds the attack to the victim's `z` in place (first `z.len()` outputs; an Ant
    /// adversary's outputs for the constant padding are not applied).
    pub fn perturb(&mut self, eps: f64, z: &mut [f64]) {
        // The adversary reads the victim's own z (ATLA: z* = z + ε·tanh(m(z))); the
        // normalizer saved with the attack checkpoint kept updating during its training
        // and is not what it saw at test time (with it, Hopper Nominal scored 1050, not 589).
        self.z_adv.copy_from_slice(z);
        let m = self.stepper.step(&self.z_adv);
        for (zi, mi) in z.iter_mut().zip(m) {
            *zi += eps * mi.tanh();
        }
    }
}
