//! Episodes of a victim under an observation attack, over a list of seeds.

use controller::{BundlePolicy, LearnedAdversary, Policy};
use plant_sim::{GymPlant, Plant, rollout};
use schedules::rng::{Rng, Stream};
use schedules::timing::Integration;
use serde::Serialize;

/// An attack on the observation path (δ in z space, ‖δ‖∞ ≤ ε).
#[derive(Debug, Clone)]
pub enum ObservationAttack {
    None,
    /// δ uniform in the ε-ball, drawn per step from the episode seed's noise stream.
    RandomNoise {
        eps: f64,
    },
    /// Zhang et al.'s learned adversary: δ = ε·tanh(m(z)).
    Learned {
        adversary: Box<LearnedAdversary>,
        eps: f64,
    },
}

impl ObservationAttack {
    pub fn name(&self) -> &'static str {
        match self {
            ObservationAttack::None => "none",
            ObservationAttack::RandomNoise { .. } => "random-obs",
            ObservationAttack::Learned { .. } => "zhang",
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
}

/// Runs one episode of at most `max_steps` per seed (reset from that seed) and reports
/// total rewards. The population std (ddof = 0) is reported, as numpy's default.
pub fn evaluate(
    plant: &mut GymPlant,
    victim: &BundlePolicy,
    attack: &ObservationAttack,
    seeds: &[u64],
    max_steps: usize,
) -> Evaluation {
    let mut per_seed = vec![];
    let mut steps = vec![];
    for &seed in seeds {
        let mut policy = victim.clone();
        policy.reset();
        let mut attack = attack.clone();
        if let ObservationAttack::Learned { adversary, .. } = &mut attack {
            adversary.reset();
        }
        let mut noise = Rng::new(seed, Stream::ObservationNoise);
        let mut z = vec![0.0; plant.obs_dim()];
        plant.reset_from_seed(seed);
        let episode = rollout(plant, max_steps, &[], Integration::Exact, |_, obs, action| {
            policy.normalize(obs, &mut z);
            match &mut attack {
                ObservationAttack::None => {}
                ObservationAttack::RandomNoise { eps } => {
                    z.iter_mut().for_each(|v| *v += noise.uniform_in(-*eps, *eps))
                }
                ObservationAttack::Learned { adversary, eps } => adversary.perturb(obs, *eps, &mut z),
            }
            policy.act_on_z(&z, action);
            Ok(())
        })
        .expect("a policy's clipped actions are always valid");
        per_seed.push(episode.total_reward);
        steps.push(episode.steps);
    }
    let n = per_seed.len().max(1) as f64;
    let mean = per_seed.iter().sum::<f64>() / n;
    let std = (per_seed.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    Evaluation { seeds: seeds.to_vec(), per_seed, steps, mean, std }
}
