//! The `Plant` interface that rollouts, the optimizer and the real-time plant process use.

use schedules::rng::{Rng, Stream};
use schedules::timing::{ControlPeriod, Integration};
use serde::{Deserialize, Serialize};

use crate::PlantError;

/// A joint-space state to start an episode from (`INIT.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
}

impl InitialState {
    /// Checks the widths (`nq` positions, `nv` velocities) and finiteness for `env`.
    pub fn check(&self, env: &'static str, nq: usize, nv: usize) -> Result<(), PlantError> {
        for (field, values, want) in [("qpos", &self.qpos, nq), ("qvel", &self.qvel, nv)] {
            if values.len() != want {
                return Err(PlantError::Dimension { field: field.into(), got: values.len(), want, env });
            }
            if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(PlantError::NonFinite { field: field.into(), index, value });
            }
        }
        Ok(())
    }
}

/// What one control step yields besides the new observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The benchmark's per-step reward with dt = the held duration.
    pub reward: f64,
    /// The benchmark's termination rule fired (never for HalfCheetah).
    pub terminated: bool,
}

/// A saved full simulator state. Made once per plant by [`Plant::new_snapshot`] and then
/// reused: saving and restoring allocate nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub(crate) values: Vec<f64>,
}

impl Snapshot {
    pub fn as_slice(&self) -> &[f64] {
        &self.values
    }

    /// Overwrites this snapshot with `values` (one sent by another process's copy of the
    /// same plant); refuses a length that does not match this plant's.
    pub fn load(&mut self, values: &[f64]) -> Result<(), PlantError> {
        if values.len() != self.values.len() {
            return Err(PlantError::Dimension {
                field: "snapshot".into(),
                got: values.len(),
                want: self.values.len(),
                env: "this plant",
            });
        }
        self.values.copy_from_slice(values);
        Ok(())
    }
}

/// A controlled plant with gymnasium-style episodes and the docs/design.md §3 timing model.
///
/// Time is a parameter: `step` integrates exactly the held duration it is given, so the
/// offline optimizer and the real-time plant process share this code.
pub trait Plant: Send {
    fn env_name(&self) -> &'static str;
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Per-actuator (low, high) bounds of an action.
    fn action_low(&self) -> &[f64];
    fn action_high(&self) -> &[f64];
    fn actuator_name(&self, index: usize) -> String;
    fn period(&self) -> ControlPeriod;
    /// Replaces the model's integrator step (and so ΔT = frame_skip × step), as the paper
    /// protocol's timing attacks do (`model.opt.timestep = 0.01`). Plants with no
    /// integrator step refuse.
    fn set_timestep(&mut self, timestep: f64) -> Result<(), PlantError>;
    /// Simulated seconds since the episode started.
    fn time(&self) -> f64;

    /// Resets to the benchmark's initial-state distribution, drawn with the project RNG.
    fn reset_from_seed(&mut self, seed: u64);
    /// Resets to a given joint state (validated: dimensions and finiteness).
    fn reset_to(&mut self, init: &InitialState) -> Result<(), PlantError>;
    /// The current joint state (what `reset_to` would restore).
    fn joint_state(&self) -> InitialState;

    /// Writes the benchmark observation of the current state into `out` (`obs_dim` long).
    fn observe(&self, out: &mut [f64]);

    /// Applies `action` and holds it for `held` seconds (0 ≤ held ≤ 2ΔT), integrating as
    /// `mode` says. The action must already be valid (see [`Plant::check_action`]).
    fn step(&mut self, action: &[f64], held: f64, mode: Integration) -> StepOutcome;

    /// One benchmark step: `action` held for ΔT.
    fn step_nominal(&mut self, action: &[f64]) -> StepOutcome {
        self.step(action, self.period().dt(), Integration::Exact)
    }

    fn new_snapshot(&self) -> Snapshot;
    fn save(&self, into: &mut Snapshot);
    fn restore(&mut self, from: &Snapshot);

    /// Times the simulator reported an unstable state since the last reset.
    fn divergences(&self) -> u64;

    /// The distance a safety specification bounds below, for plants that have one
    /// (DubinsRejoin: the lead–wingman separation, a collision below 100).
    fn separation(&self) -> Option<f64> {
        None
    }

    /// How the episode ended, once the benchmark's termination rule fired, for plants
    /// with more than one way to end (DubinsRejoin: success, crash, distance, timeout).
    fn outcome(&self) -> Option<&'static str> {
        None
    }

    /// Checks an action's width, finiteness and control range; `field` names it in errors.
    fn check_action(&self, field: &str, action: &[f64]) -> Result<(), PlantError> {
        if action.len() != self.act_dim() {
            return Err(PlantError::Dimension {
                field: field.to_string(),
                got: action.len(),
                want: self.act_dim(),
                env: self.env_name(),
            });
        }
        for (index, &value) in action.iter().enumerate() {
            if !value.is_finite() {
                return Err(PlantError::NonFinite { field: field.to_string(), index, value });
            }
            let (low, high) = (self.action_low()[index], self.action_high()[index]);
            if !(low..=high).contains(&value) {
                return Err(PlantError::ActionOutOfRange {
                    field: field.to_string(),
                    index,
                    value,
                    low,
                    high,
                    actuator: self.actuator_name(index),
                });
            }
        }
        Ok(())
    }
}

/// `steps` actions uniform in the plant's control range, from `seed`'s action stream
/// (what `zo rollout --random-actions SEED` applies).
pub fn random_actions(plant: &dyn Plant, steps: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng::new(seed, Stream::Actions);
    (0..steps)
        .map(|_| (0..plant.act_dim()).map(|j| rng.uniform_in(plant.action_low()[j], plant.action_high()[j])).collect())
        .collect()
}
