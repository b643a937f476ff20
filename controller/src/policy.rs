//! Bundles as step-by-step policies: normalize, evaluate, clip, with the recurrent state
//! kept per episode and the normalized input exposed, since δ attacks act on z.

use crate::Policy;
use crate::bundle::{Bundle, BundleMeta, Evaluator, Network, Role};

/// An evaluator plus the recurrent state it carries from step to step.
#[derive(Debug, Clone)]
struct Stepper {
    eval: Evaluator,
    h: Vec<f64>,
    c: Vec<f64>,
}

impl Stepper {
    fn new(network: &Network) -> Stepper {
        let eval = Evaluator::new(network);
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

/// The network with its constant padding turned into ordinary inputs, so that z, and an
/// attack's δ, cover the network's whole input (the paper attacked all 111 inputs of the
/// ATLA Ant networks, 84 of them the padding).
fn exposed(network: &Network) -> (Network, Vec<f64>) {
    let pad = network.pad.iter().map(|&v| v as f64).collect();
    (Network { pad: vec![], layers: network.layers.clone() }, pad)
}

/// A victim bundle run by the differentiable evaluator (no allocation per step).
#[derive(Debug, Clone)]
pub struct BundlePolicy {
    meta: BundleMeta,
    stepper: Stepper,
    z: Vec<f64>,
    /// With the padding exposed: its values, which [`BundlePolicy::normalize`] writes after
    /// the observation's z (empty otherwise).
    pad: Vec<f64>,
}

impl BundlePolicy {
    /// Panics if `bundle` is not a victim; callers check [`Bundle::meta`] first.
    pub fn new(bundle: &Bundle) -> BundlePolicy {
        Self::build(bundle, bundle.network.clone(), vec![])
    }

    /// The victim with z as wide as the network's whole input: the observation's entries
    /// followed by the padding's constants, all of them open to δ. Equal to [`Self::new`]
    /// for networks without padding, and on an unperturbed z for any network.
    pub fn whole_input(bundle: &Bundle) -> BundlePolicy {
        let (network, pad) = exposed(&bundle.network);
        Self::build(bundle, network, pad)
    }

    fn build(bundle: &Bundle, network: Network, pad: Vec<f64>) -> BundlePolicy {
        assert_eq!(bundle.meta.role, Role::Victim, "BundlePolicy needs a victim bundle");
        BundlePolicy {
            meta: bundle.meta.clone(),
            stepper: Stepper::new(&network),
            z: vec![0.0; network.input_width()],
            pad,
        }
    }

    pub fn meta(&self) -> &BundleMeta {
        &self.meta
    }

    /// Width of z: the observation's, plus the padding when it is exposed.
    pub fn z_width(&self) -> usize {
        self.z.len()
    }

    /// z of a raw observation (then the exposed padding, if any).
    pub fn normalize(&self, obs: &[f64], z: &mut [f64]) {
        let (head, tail) = z.split_at_mut(z.len() - self.pad.len());
        self.meta.normalizer.apply(obs, head);
        tail.copy_from_slice(&self.pad);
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
        Self::build(bundle, bundle.network.clone())
    }

    /// The adversary reading and perturbing the victim's whole input (with
    /// [`BundlePolicy::whole_input`]): an Ant adversary's 111 outputs all apply.
    pub fn whole_input(bundle: &Bundle) -> LearnedAdversary {
        Self::build(bundle, exposed(&bundle.network).0)
    }

    fn build(bundle: &Bundle, network: Network) -> LearnedAdversary {
        assert_eq!(bundle.meta.role, Role::Adversary, "LearnedAdversary needs an adversary bundle");
        LearnedAdversary { stepper: Stepper::new(&network), z_adv: vec![0.0; network.input_width()] }
    }

    /// Width of the z it reads and perturbs.
    pub fn z_width(&self) -> usize {
        self.z_adv.len()
    }

    pub fn reset(&mut self) {
        self.stepper.reset();
    }

    /// Adds the attack to the victim's `z` in place (first `z.len()` outputs: built with
    /// [`LearnedAdversary::new`], an Ant adversary's outputs for the padding are not applied).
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
