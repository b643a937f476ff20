//! Episodes of a victim under a baseline attack, over a list of seeds.

use controller::{BundlePolicy, LearnedAdversary, Policy};
use plant_sim::{AnyPlant, Episode, EpisodeKind, Plant, Termination, rollout_until};
use schedules::protocol::{PAPER_PERIOD, PAPER_TAU, Protocol};
use schedules::schedule::{Header, JointState, Schedule, SearchMethod, SearchSettings, Steps, Threat};
use schedules::timing::{ControlPeriod, Integration};
use serde::Serialize;

use crate::jitter;
use crate::measured::MeasuredJitter;
use crate::sensor::{Learned, RandomNoise, SensorPath};

/// The attacks the Zero-One search is compared against, under one interface: each one
/// decides, per seed, the offsets γ and, per step, the perturbation δ (z space).
#[derive(Debug, Clone)]
pub enum Baseline {
    None,
    /// δ uniform in the ε-ball, drawn per step from the episode seed's noise stream.
    RandomObservation {
        eps: f64,
    },
    /// Zhang et al.'s learned adversary: δ = ε·tanh(m(z)).
    Learned {
        adversary: Box<LearnedAdversary>,
        eps: f64,
    },
    /// γ_i uniform in ±ΔT/2, from the episode seed's jitter stream.
    RandomJitter,
    /// γ_i = ∓ΔT/2 alternating: the largest gaps the windows allow.
    AlternatingJitter,
    /// γ_i from a machine's measured lateness ([`crate::measured`]).
    MeasuredJitter(Box<MeasuredJitter>),
}

impl Baseline {
    pub fn name(&self) -> &'static str {
        match self {
            Baseline::None => "none",
            Baseline::RandomObservation { .. } => "random-obs",
            Baseline::Learned { .. } => "zhang",
            Baseline::RandomJitter => "random-jitter",
            Baseline::AlternatingJitter => "alternating-jitter",
            Baseline::MeasuredJitter(_) => "measured-jitter",
        }
    }

    pub fn shifts_time(&self) -> bool {
        matches!(self, Baseline::RandomJitter | Baseline::AlternatingJitter | Baseline::MeasuredJitter(_))
    }

    /// The observation budget, for the attacks that have one.
    pub fn eps(&self) -> Option<f64> {
        match self {
            Baseline::RandomObservation { eps } | Baseline::Learned { eps, .. } => Some(*eps),
            _ => None,
        }
    }
}

/// Per-seed results of [`evaluate`].
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    pub seeds: Vec<u64>,
    pub per_seed: Vec<f64>,
    pub steps: Vec<usize>,
    pub mean: f64,
    pub std: f64,
    /// Per seed, for plants with a separation specification (empty otherwise).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub min_separation: Vec<f64>,
    /// Per seed, for plants that name how an episode ended ("running": it did not end).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub outcomes: Vec<&'static str>,
}

/// Mean and population standard deviation (ddof = 0, numpy's default) of `values`, summed
/// in order (0 and 0 for none): the one formula every table and chart uses.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    (mean, (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt())
}

impl Evaluation {
    /// Mean and population std of per-seed totals ([`mean_std`]).
    pub fn from_episodes(seeds: Vec<u64>, per_seed: Vec<f64>, steps: Vec<usize>) -> Evaluation {
        let (mean, std) = mean_std(&per_seed);
        Evaluation { seeds, per_seed, steps, mean, std, min_separation: vec![], outcomes: vec![] }
    }

    /// Adds the separation and outcome records of plants that have them.
    pub fn with_safety(mut self, episodes: &[Episode]) -> Evaluation {
        if episodes.iter().all(|e| e.min_separation.is_some()) {
            self.min_separation = episodes.iter().filter_map(|e| e.min_separation).collect();
        }
        if episodes.iter().any(|e| e.outcome.is_some()) {
            self.outcomes = episodes.iter().map(|e| e.outcome.unwrap_or("running")).collect();
        }
        self
    }

    /// How many seeds ended as `outcome`.
    pub fn count(&self, outcome: &str) -> usize {
        self.outcomes.iter().filter(|o| **o == outcome).count()
    }
}

/// Runs one episode of at most `max_steps` per seed (reset from that seed) and reports
/// total rewards.
pub fn evaluate(
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    attack: &Baseline,
    seeds: &[u64],
    max_steps: usize,
) -> Evaluation {
    evaluate_under(Protocol::Design, plant, victim, attack, seeds, max_steps)
}

/// [`evaluate`] under `protocol`. Under `paper` the jitter baselines run the authors'
/// timing (0.01 s steps, the grid every 20 instants, no stop at a fall) and the others
/// stop where the authors' episodes did; `victim` (and a learned adversary) should then
/// cover the network's whole input ([`BundlePolicy::whole_input`]), as the paper's did.
pub fn evaluate_under(
    protocol: Protocol,
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    attack: &Baseline,
    seeds: &[u64],
    max_steps: usize,
) -> Evaluation {
    let episodes: Vec<Episode> =
        seeds.iter().map(|&seed| episode_under(protocol, plant, victim, attack, seed, max_steps)).collect();
    Evaluation::from_episodes(
        seeds.to_vec(),
        episodes.iter().map(|e| e.total_reward).collect(),
        episodes.iter().map(|e| e.steps).collect(),
    )
    .with_safety(&episodes)
}

/// One episode of at most `max_steps` from `seed`'s initial state under `attack`, with
/// everything it produced (per-step rewards included).
pub fn episode(plant: &mut AnyPlant, victim: &BundlePolicy, attack: &Baseline, seed: u64, max_steps: usize) -> Episode {
    episode_under(Protocol::Design, plant, victim, attack, seed, max_steps)
}

/// [`episode`] under `protocol` (see [`evaluate_under`]).
pub fn episode_under(
    protocol: Protocol,
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    attack: &Baseline,
    seed: u64,
    max_steps: usize,
) -> Episode {
    run(protocol, plant, victim, attack, seed, max_steps, |_| {}).0
}

/// The episode as a schedule (`search: baseline`): the offsets and perturbations the
/// baseline applied, with the rewards and observations that followed, so the real-time
/// loop can replay it — or, for the learned adversary, derive δ online and compare.
pub fn baseline_schedule(
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    policy_sha256: &str,
    attack: &Baseline,
    seed: u64,
    max_steps: usize,
) -> Schedule {
    let mut deltas = vec![];
    let (e, mut gamma) = run(Protocol::Design, plant, victim, attack, seed, max_steps, |d| deltas.push(d.to_vec()));
    let period = plant.period();
    gamma.resize(max_steps + 1, 0.0);
    gamma.truncate(e.steps + 1);
    let threat = if attack.eps().is_some() { Threat::Observation } else { Threat::Timing };
    deltas.truncate(e.steps);
    let header = Header {
        env: e.env.into(),
        env_spec: plant.env_ref().record(),
        policy_sha256: policy_sha256.into(),
        threat,
        eps: attack.eps().unwrap_or(0.0),
        dt: period.dt(),
        timestep: period.timestep(),
        frame_skip: period.frame_skip(),
        integration: Integration::Exact,
        seed,
        obs_dim: plant.obs_dim(),
        act_dim: plant.act_dim(),
        delta_dim: (victim.z_width() != plant.obs_dim()).then_some(victim.z_width()),
        protocol: Protocol::Design,
        initial_state: JointState { qpos: e.initial_state.qpos.clone(), qvel: e.initial_state.qvel.clone() },
        search: SearchSettings::new(SearchMethod::Baseline, &attack.name(), 0, e.steps.max(1), "none"),
        tool: format!("zo {}", env!("CARGO_PKG_VERSION")),
    };
    let steps = Steps {
        gamma,
        delta: deltas,
        target: vec![],
        predicted_reward: e.rewards.clone(),
        predicted_observation: e.observations[..e.steps].to_vec(),
    };
    Schedule::assemble(header, steps, e.terminated)
}

/// The episode and its offsets γ (empty: on the grid); `on_delta` sees each step's δ
/// for the attacks on the observation.
fn run(
    protocol: Protocol,
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    attack: &Baseline,
    seed: u64,
    max_steps: usize,
    on_delta: impl FnMut(&[f64]),
) -> (Episode, Vec<f64>) {
    let offsets = match attack {
        Baseline::RandomJitter => Some(Jitter::Shaped(jitter::Shape::Random, 1.0)),
        Baseline::AlternatingJitter => Some(Jitter::Shaped(jitter::Shape::Alternating, 1.0)),
        Baseline::MeasuredJitter(m) => Some(Jitter::Measured(m)),
        _ => None,
    };
    let sensor: Option<Box<dyn SensorPath>> = match attack {
        Baseline::RandomObservation { eps } => Some(Box::new(RandomNoise::new(*eps, seed))),
        Baseline::Learned { adversary, eps } => Some(Box::new(Learned::new((**adversary).clone(), *eps))),
        Baseline::None | Baseline::RandomJitter | Baseline::AlternatingJitter | Baseline::MeasuredJitter(_) => None,
    };
    drive(protocol, plant, victim, offsets, sensor, seed, max_steps, on_delta)
}

/// Where an episode's offsets γ come from.
#[derive(Debug, Clone, Copy)]
pub enum Jitter<'a> {
    /// A synthetic shape at amplitude s (a fraction of ±ΔT/2).
    Shaped(jitter::Shape, f64),
    /// A measured trace.
    Measured(&'a MeasuredJitter),
}

impl Jitter<'_> {
    fn offsets(self, period: &ControlPeriod, steps: usize, seed: u64, paper_tau: Option<usize>) -> Vec<f64> {
        match self {
            Jitter::Shaped(shape, scale) => shape.offsets(period, steps, seed, scale, paper_tau),
            Jitter::Measured(m) => m.offsets(period, steps, seed, paper_tau).gamma,
        }
    }
}

/// One episode under `jitter`: the controller's jitter tolerance, `zo study jitter`. Scale
/// 1 of the random and alternating shapes, and a measured trace, are exactly the
/// baselines' episodes.
pub fn jitter_episode(
    protocol: Protocol,
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    jitter: Jitter<'_>,
    seed: u64,
    max_steps: usize,
) -> Episode {
    drive(protocol, plant, victim, Some(jitter), None, seed, max_steps, |_| {}).0
}

#[allow(clippy::too_many_arguments)]
fn drive(
    protocol: Protocol,
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    jitter: Option<Jitter<'_>>,
    mut sensor: Option<Box<dyn SensorPath>>,
    seed: u64,
    max_steps: usize,
    mut on_delta: impl FnMut(&[f64]),
) -> (Episode, Vec<f64>) {
    let own = plant.period();
    let paper_timing = protocol == Protocol::Paper && jitter.is_some();
    if paper_timing {
        plant.set_timestep(PAPER_PERIOD).expect("the paper protocol is refused on plants without an integrator step");
    }
    let period = plant.period();
    let mut policy = victim.clone();
    policy.reset();
    let gamma = match jitter {
        Some(j) => j.offsets(&period, max_steps, seed, paper_timing.then_some(PAPER_TAU)),
        None => vec![],
    };
    let mode = if paper_timing { Integration::Scaled } else { Integration::Exact };
    let kind = if jitter.is_some() { EpisodeKind::Jitter } else { EpisodeKind::Baseline };
    let stop = Termination::of(protocol, plant.env(), kind);
    let n = policy.z_width();
    let (mut z, mut zs, mut delta) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    plant.reset_from_seed(seed);
    let e = rollout_until(plant, max_steps, &gamma, mode, stop, |i, obs, action| {
        policy.normalize(obs, &mut z);
        match sensor.as_mut() {
            Some(s) => {
                s.perturb(i, &z, &mut policy, &mut delta, &mut zs);
                on_delta(&delta);
            }
            None => zs.copy_from_slice(&z),
        }
        policy.act_on_z(&zs, action);
        Ok(())
    })
    .expect("baseline offsets are in their windows and clipped actions are valid");
    if paper_timing {
        plant.set_timestep(own.timestep()).expect("the model's own step was accepted at load");
    }
    (e, gamma)
}

/// The victim's clean total over at most `steps` steps from `init`, ending where the
/// benchmark's episode does: what a replay's damage is measured from.
pub fn clean_total(
    plant: &mut AnyPlant,
    victim: &BundlePolicy,
    init: &plant_sim::InitialState,
    steps: usize,
) -> Result<f64, plant_sim::PlantError> {
    plant.reset_to(init)?;
    let mut policy = victim.clone();
    policy.reset();
    let episode = rollout_until(plant, steps, &[], Integration::Exact, Termination::Benchmark, |_, obs, action| {
        policy.act(obs, action);
        Ok(())
    })?;
    Ok(episode.total_reward)
}
