//! One plant type for every environment, so that tools, the search and the real-time
//! plant process pick the plant by its [`EnvRef`] (a built-in id or a spec file) at run
//! time without boxing.

use schedules::timing::{ControlPeriod, Integration};

use crate::plant::{InitialState, Plant, Snapshot, StepOutcome};
use crate::{DubinsRejoin, EnvId, EnvRef, PlantError, SpecPlant};

/// A MuJoCo plant (a built-in benchmark or a user's spec, both run from a spec) or the
/// native Dubins rejoin.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum AnyPlant {
    Dubins(DubinsRejoin),
    Spec(SpecPlant),
}

/// The episode length of a plant that names none (gymnasium's MuJoCo benchmarks' 1000).
pub const DEFAULT_EPISODE_STEPS: usize = 1000;

impl AnyPlant {
    pub fn new(env: impl Into<EnvRef>) -> Result<AnyPlant, PlantError> {
        match env.into() {
            EnvRef::Builtin(EnvId::DubinsRejoin) => Ok(AnyPlant::Dubins(DubinsRejoin::new())),
            EnvRef::Builtin(env) => Ok(AnyPlant::Spec(SpecPlant::builtin(env)?)),
            EnvRef::Spec(spec) => Ok(AnyPlant::Spec(SpecPlant::new(spec)?)),
        }
    }

    /// The built-in plant this is (`None`: a plant from a spec file).
    pub fn env(&self) -> Option<EnvId> {
        match self {
            AnyPlant::Dubins(_) => Some(EnvId::DubinsRejoin),
            AnyPlant::Spec(p) => p.builtin_env(),
        }
    }

    /// How many steps an episode lasts when nobody asks for another: a spec's `time_limit`
    /// (gymnasium's `max_episode_steps`: Reacher 50, Pusher 100), else 1000.
    pub fn episode_steps(&self) -> usize {
        match self {
            AnyPlant::Spec(p) => p.time_limit().unwrap_or(DEFAULT_EPISODE_STEPS),
            AnyPlant::Dubins(_) => DEFAULT_EPISODE_STEPS,
        }
    }

    /// What this plant was built from, to build it again (other threads, other processes).
    pub fn env_ref(&self) -> EnvRef {
        match self {
            AnyPlant::Dubins(_) => EnvRef::Builtin(EnvId::DubinsRejoin),
            AnyPlant::Spec(p) => p.builtin_env().map_or_else(|| EnvRef::Spec(p.spec().clone()), EnvRef::Builtin),
        }
    }

    /// Positions (3 per body) and orientations (w, x, y, z, 4 per body) of every body
    /// frame, world first, for visualisation.
    pub fn body_poses(&self) -> (&[f64], &[f64]) {
        match self {
            AnyPlant::Dubins(p) => p.body_poses(),
            AnyPlant::Spec(p) => p.body_poses(),
        }
    }

    pub fn body_names(&self) -> Vec<String> {
        match self {
            AnyPlant::Dubins(p) => p.body_names(),
            AnyPlant::Spec(p) => p.body_names(),
        }
    }

    /// The plant's look, part by part, each fixed in one of [`Self::body_names`]'s frames.
    pub fn visuals(&self) -> Vec<crate::scene::Visual> {
        match self {
            AnyPlant::Dubins(p) => p.visuals(),
            AnyPlant::Spec(p) => p.visuals(),
        }
    }
}

macro_rules! delegate {
    ($self:ident, $p:ident => $e:expr) => {
        match $self {
            AnyPlant::Dubins($p) => $e,
            AnyPlant::Spec($p) => $e,
        }
    };
}

impl Plant for AnyPlant {
    fn env_name(&self) -> &'static str {
        delegate!(self, p => p.env_name())
    }
    fn obs_dim(&self) -> usize {
        delegate!(self, p => p.obs_dim())
    }
    fn act_dim(&self) -> usize {
        delegate!(self, p => p.act_dim())
    }
    fn action_low(&self) -> &[f64] {
        delegate!(self, p => p.action_low())
    }
    fn action_high(&self) -> &[f64] {
        delegate!(self, p => p.action_high())
    }
    fn actuator_name(&self, index: usize) -> String {
        delegate!(self, p => p.actuator_name(index))
    }
    fn period(&self) -> ControlPeriod {
        delegate!(self, p => p.period())
    }
    fn set_timestep(&mut self, timestep: f64) -> Result<(), PlantError> {
        delegate!(self, p => p.set_timestep(timestep))
    }
    fn time(&self) -> f64 {
        delegate!(self, p => p.time())
    }
    fn reset_from_seed(&mut self, seed: u64) {
        delegate!(self, p => p.reset_from_seed(seed))
    }
    fn reset_to(&mut self, init: &InitialState) -> Result<(), PlantError> {
        delegate!(self, p => p.reset_to(init))
    }
    fn joint_state(&self) -> InitialState {
        delegate!(self, p => p.joint_state())
    }
    fn observe(&self, out: &mut [f64]) {
        delegate!(self, p => p.observe(out))
    }
    fn step(&mut self, action: &[f64], held: f64, mode: Integration) -> StepOutcome {
        delegate!(self, p => p.step(action, held, mode))
    }
    fn new_snapshot(&self) -> Snapshot {
        delegate!(self, p => p.new_snapshot())
    }
    fn save(&self, into: &mut Snapshot) {
        delegate!(self, p => p.save(into))
    }
    fn restore(&mut self, from: &Snapshot) {
        delegate!(self, p => p.restore(from))
    }
    fn divergences(&self) -> u64 {
        delegate!(self, p => p.divergences())
    }
    fn separation(&self) -> Option<f64> {
        delegate!(self, p => Plant::separation(p))
    }
    fn outcome(&self) -> Option<&'static str> {
        delegate!(self, p => p.outcome())
    }
}
