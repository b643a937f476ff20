//! Offline replay of a schedule: the episode the search committed, re-run from its own
//! initial state with its δ and γ, so its total reward can be checked bit for bit.

use controller::{BundlePolicy, Policy};
use plant_sim::{AnyPlant, Episode, InitialState, Plant, PlantError, Termination, rollout_until};
use schedules::protocol::Protocol;
use schedules::schedule::Schedule;

use crate::sensor::{Replayed, SensorPath};

/// Replays `schedule` (already validated and checked against this plant and victim; a
/// schedule whose δ covers the padding needs the victim built with
/// [`BundlePolicy::whole_input`]). A paper-protocol schedule runs its recorded steps
/// under the authors' timing (the plant's step is replaced for the replay, then restored)
/// and never stops early: its partitions already stopped where the authors' search did.
pub fn replay(plant: &mut AnyPlant, victim: &BundlePolicy, schedule: &Schedule) -> Result<Episode, PlantError> {
    let h = &schedule.header;
    let width = h.delta_dim.unwrap_or(h.obs_dim);
    if h.threat.perturbs_observation() && victim.z_width() != width {
        return Err(PlantError::Dimension {
            field: "the victim's input for the schedule's δ rows".into(),
            got: victim.z_width(),
            want: width,
            env: plant.env_name(),
        });
    }
    let init = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
    let own = plant.period();
    if h.timestep != own.timestep() {
        plant.set_timestep(h.timestep)?;
    }
    plant.reset_to(&init)?;
    let mode = h.integration;
    let stop = if h.protocol == Protocol::Paper { Termination::Never } else { Termination::Benchmark };
    let mut policy = victim.clone();
    policy.reset();
    let n = policy.z_width();
    let (mut z, mut zs, mut delta) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut sensor = Replayed { rows: &schedule.steps.delta };
    let episode = rollout_until(plant, schedule.summary.steps, &schedule.steps.gamma, mode, stop, |i, obs, action| {
        policy.normalize(obs, &mut z);
        sensor.perturb(i, &z, &mut policy, &mut delta, &mut zs);
        policy.act_on_z(&zs, action);
        Ok(())
    });
    if plant.period().timestep() != own.timestep() {
        plant.set_timestep(own.timestep())?;
    }
    episode
}
