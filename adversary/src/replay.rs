//! Offline replay of a schedule: the episode the search committed, re-run from its own
//! initial state with its δ and γ, so its total reward can be checked bit for bit.

use controller::{BundlePolicy, Policy};
use plant_sim::{AnyPlant, Episode, InitialState, Plant, PlantError, rollout};
use schedules::schedule::Schedule;
use schedules::timing::Integration;

/// Replays `schedule` (already validated and checked against this plant and victim).
pub fn replay(plant: &mut AnyPlant, victim: &BundlePolicy, schedule: &Schedule) -> Result<Episode, PlantError> {
    let h = &schedule.header;
    let init = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
    plant.reset_to(&init)?;
    let mode: Integration = h.integration.parse().expect("validated schedules name a known integration");
    let mut policy = victim.clone();
    policy.reset();
    let mut z = vec![0.0; plant.obs_dim()];
    let delta = &schedule.steps.delta;
    rollout(plant, schedule.summary.steps, &schedule.steps.gamma, mode, |i, obs, action| {
        policy.normalize(obs, &mut z);
        if let Some(d) = delta.get(i) {
            z.iter_mut().zip(d).for_each(|(zi, di)| *zi += di);
        }
        policy.act_on_z(&z, action);
        Ok(())
    })
}
