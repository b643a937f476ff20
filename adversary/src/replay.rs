//! Offline replay of a schedule: the episode the search committed, re-run from its own
//! initial state with its δ and γ, so its total reward can be checked bit for bit.

use controller::{BundlePolicy, Policy};
use plant_sim::{AnyPlant, Episode, InitialState, Plant, PlantError, rollout};
use schedules::schedule::Schedule;
use schedules::timing::Integration;

use crate::sensor::{Replayed, SensorPath};

/// Replays `schedule` (already validated and checked against this plant and victim).
pub fn replay(plant: &mut AnyPlant, victim: &BundlePolicy, schedule: &Schedule) -> Result<Episode, PlantError> {
    let h = &schedule.header;
    let init = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
    plant.reset_to(&init)?;
    let mode: Integration = h.integration.parse().expect("validated schedules name a known integration");
    let mut policy = victim.clone();
    policy.reset();
    let n = plant.obs_dim();
    let (mut z, mut zs, mut delta) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut sensor = Replayed { rows: &schedule.steps.delta };
    rollout(plant, schedule.summary.steps, &schedule.steps.gamma, mode, |i, obs, action| {
        policy.normalize(obs, &mut z);
        sensor.perturb(i, &z, &mut policy, &mut delta, &mut zs);
        policy.act_on_z(&zs, action);
        Ok(())
    })
}
