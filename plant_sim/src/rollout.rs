//! One episode under the timing model: the policy sees the state at t_i, its action is
//! held until t_{i+1}, the reward uses the held duration.

use schedules::timing::{ControlPeriod, Integration, validate_offsets};
use serde::Serialize;

use crate::protocol::Termination;
use crate::{EnvId, InitialState, Plant, PlantError};

/// Everything an episode produced. `observations[0]` is the initial one, so there are
/// `steps + 1` rows; `instants[i]` is t_i and `durations[i]` is d_i.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Episode {
    pub env: &'static str,
    pub steps: usize,
    pub terminated: bool,
    pub total_reward: f64,
    pub rewards: Vec<f64>,
    pub observations: Vec<Vec<f64>>,
    pub actions: Vec<Vec<f64>>,
    pub instants: Vec<f64>,
    pub durations: Vec<f64>,
    pub initial_state: InitialState,
    /// Times MuJoCo reported an unstable state (and reset it) during the episode.
    pub divergences: u64,
    /// The smallest [`Plant::separation`] over the initial state and every step's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_separation: Option<f64>,
    /// [`Plant::outcome`] at the end.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<&'static str>,
}

/// The offset γ_i of instant i, after [`check_offsets`] accepted `gamma` for `steps`.
fn offset(gamma: &[f64], i: usize) -> f64 {
    gamma.get(i).copied().unwrap_or(0.0)
}

/// Accepts no offsets (γ ≡ 0), `steps` offsets (γ_N = 0: the episode ends on the grid)
/// or `steps + 1`, each inside ±ΔT/2 with γ_0 = 0.
pub fn check_offsets(period: &ControlPeriod, gamma: &[f64], steps: usize) -> Result<(), PlantError> {
    if !gamma.is_empty() && gamma.len() != steps && gamma.len() != steps + 1 {
        return Err(PlantError::GammaLength { got: gamma.len(), steps });
    }
    validate_offsets(period, gamma)?;
    Ok(())
}

/// Runs up to `steps` steps from the plant's current state, stopping early when the
/// benchmark terminates. `policy(i, observation, action)` writes action i; each action is
/// checked against the plant's bounds (field `actions[i]`) and never clamped.
pub fn rollout<F>(
    plant: &mut dyn Plant,
    steps: usize,
    gamma: &[f64],
    mode: Integration,
    policy: F,
) -> Result<Episode, PlantError>
where
    F: FnMut(usize, &[f64], &mut [f64]) -> Result<(), PlantError>,
{
    rollout_until(plant, steps, gamma, mode, Termination::Benchmark, policy)
}

/// [`rollout`], stopping early where `stop` says (the paper protocol's rules differ from
/// gymnasium's); `Episode::terminated` then records that `stop` fired.
pub fn rollout_until<F>(
    plant: &mut dyn Plant,
    steps: usize,
    gamma: &[f64],
    mode: Integration,
    stop: Termination,
    mut policy: F,
) -> Result<Episode, PlantError>
where
    F: FnMut(usize, &[f64], &mut [f64]) -> Result<(), PlantError>,
{
    // A plant from a spec file has no EnvId (and no rule of the authors').
    let env: Option<EnvId> = plant.env_name().parse().ok();
    let period = plant.period();
    check_offsets(&period, gamma, steps)?;
    let initial_state = plant.joint_state();
    let mut obs = vec![0.0; plant.obs_dim()];
    plant.observe(&mut obs);
    let mut episode = Episode {
        env: plant.env_name(),
        steps: 0,
        terminated: false,
        total_reward: 0.0,
        rewards: Vec::with_capacity(steps),
        observations: vec![obs.clone()],
        actions: Vec::with_capacity(steps),
        instants: vec![0.0],
        durations: Vec::with_capacity(steps),
        initial_state,
        divergences: 0,
        min_separation: plant.separation(),
        outcome: None,
    };
    let mut action = vec![0.0; plant.act_dim()];
    for i in 0..steps {
        policy(i, &obs, &mut action)?;
        plant.check_action(&format!("actions[{i}]"), &action)?;
        let held = period.hold_duration(offset(gamma, i), offset(gamma, i + 1));
        let out = plant.step(&action, held, mode);
        plant.observe(&mut obs);
        episode.steps += 1;
        episode.total_reward += out.reward;
        episode.rewards.push(out.reward);
        episode.observations.push(obs.clone());
        episode.actions.push(action.clone());
        episode.instants.push(period.actuation_instant(i + 1, offset(gamma, i + 1)));
        episode.durations.push(held);
        if let (Some(seen), Some(now)) = (episode.min_separation, plant.separation()) {
            episode.min_separation = Some(seen.min(now));
        }
        if stop.stops(env, out.terminated, &obs) {
            episode.terminated = true;
            break;
        }
    }
    episode.divergences = plant.divergences();
    episode.outcome = plant.outcome();
    Ok(episode)
}
