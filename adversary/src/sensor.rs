//! The sensor path: one step that, given the instant, the victim's normalized observation z
//! and its recurrent state, writes the perturbation δ (z* = z + δ, ‖δ‖∞ ≤ ε).
//!
//! Every place that perturbs an observation goes through it: the baselines' episodes
//! (`eval`), the search's rollouts and commit (`search`), the offline replay and the
//! real-time adversary process, which therefore cannot drift apart. The implementations:
//! a schedule's recorded δ ([`Replayed`]), PGD toward targets a* ([`TowardTargets`], used
//! by closed-loop replay, by the search and by the online Zero-One plan), Zhang et al.'s
//! learned adversary ([`Learned`]) and uniform noise ([`RandomNoise`]).

use controller::{BundlePolicy, LearnedAdversary};
use schedules::rng::{Rng, Stream};

use crate::pgd::{Pgd, PgdScratch};

/// Writes δ for one instant.
pub trait SensorPath {
    /// The perturbation for instant `i` of the observation whose normalized form is `z`,
    /// into `delta`, and the observation the victim is shown, into `zs` (z + δ, see
    /// [`apply`]). `victim` holds the victim's recurrent state at instant i;
    /// implementations may read it (PGD does) but never advance it.
    fn perturb(&mut self, i: usize, z: &[f64], victim: &mut BundlePolicy, delta: &mut [f64], zs: &mut [f64]);
}

/// z* = z + δ: the one way a perturbation is applied.
pub fn apply(z: &[f64], delta: &[f64], out: &mut [f64]) {
    for ((s, zi), di) in out.iter_mut().zip(z).zip(delta) {
        *s = zi + di;
    }
}

/// A schedule's δ_i as recorded (zero past its last row).
#[derive(Debug, Clone, Copy)]
pub struct Replayed<'a> {
    pub rows: &'a [Vec<f64>],
}

impl SensorPath for Replayed<'_> {
    fn perturb(&mut self, i: usize, z: &[f64], _victim: &mut BundlePolicy, delta: &mut [f64], zs: &mut [f64]) {
        match self.rows.get(i) {
            Some(d) => delta.copy_from_slice(d),
            None => delta.iter_mut().for_each(|d| *d = 0.0),
        }
        apply(z, delta, zs);
    }
}

/// δ uniform in the ε-ball, drawn per step from the episode seed's noise stream.
#[derive(Debug, Clone)]
pub struct RandomNoise {
    pub eps: f64,
    pub rng: Rng,
}

impl RandomNoise {
    pub fn new(eps: f64, seed: u64) -> RandomNoise {
        RandomNoise { eps, rng: Rng::new(seed, Stream::ObservationNoise) }
    }
}

impl SensorPath for RandomNoise {
    fn perturb(&mut self, _i: usize, z: &[f64], _victim: &mut BundlePolicy, delta: &mut [f64], zs: &mut [f64]) {
        for d in delta.iter_mut() {
            *d = self.rng.uniform_in(-self.eps, self.eps);
        }
        apply(z, delta, zs);
    }
}

/// Zhang et al.'s learned adversary: z* = z + ε·tanh(m(z)), on the state it is shown.
/// The victim is shown the adversary's own z* (bit for bit as ATLA computes it), and δ is
/// recorded as z* − z.
#[derive(Debug, Clone)]
pub struct Learned {
    pub adversary: LearnedAdversary,
    pub eps: f64,
}

impl Learned {
    pub fn new(mut adversary: LearnedAdversary, eps: f64) -> Learned {
        adversary.reset();
        Learned { adversary, eps }
    }
}

impl SensorPath for Learned {
    fn perturb(&mut self, _i: usize, z: &[f64], _victim: &mut BundlePolicy, delta: &mut [f64], zs: &mut [f64]) {
        zs.copy_from_slice(z);
        self.adversary.perturb(self.eps, zs);
        for ((d, s), zi) in delta.iter_mut().zip(zs.iter()).zip(z) {
            *d = s - zi;
        }
    }
}

/// PGD toward a target action a*, given as u ∈ [−1, 1]^act_dim (the search's box) and
/// scaled to the action bounds here, once for every caller.
#[derive(Debug, Clone)]
pub struct TowardTargets {
    pub pgd: Pgd,
    pub eps: f64,
    mid: Vec<f64>,
    half: Vec<f64>,
    target: Vec<f64>,
    scratch: PgdScratch,
}

impl TowardTargets {
    pub fn new(pgd: Pgd, eps: f64, low: &[f64], high: &[f64], z_width: usize) -> TowardTargets {
        TowardTargets {
            pgd,
            eps,
            mid: low.iter().zip(high).map(|(l, h)| (h + l) / 2.0).collect(),
            half: low.iter().zip(high).map(|(l, h)| (h - l) / 2.0).collect(),
            target: vec![0.0; low.len()],
            scratch: PgdScratch::new(z_width, low.len()),
        }
    }

    /// δ steering the victim at z toward the target `u` (box units); `rng` feeds a random
    /// PGD start only.
    pub fn steer(&mut self, u: &[f64], z: &[f64], victim: &mut BundlePolicy, rng: &mut Rng, delta: &mut [f64]) {
        for ((t, a), (mid, half)) in self.target.iter_mut().zip(u).zip(self.mid.iter().zip(&self.half)) {
            *t = mid + half * a;
        }
        let eval = victim.evaluator_at_current_state();
        self.pgd.perturb(eval, z, &self.target, self.eps, rng, delta, &mut self.scratch);
    }
}

/// Closed-loop replay: PGD online toward a schedule's a*_i on the state actually observed.
#[derive(Debug, Clone)]
pub struct ClosedLoop<'a> {
    pub toward: TowardTargets,
    pub targets: &'a [Vec<f64>],
    pub rng: Rng,
}

impl SensorPath for ClosedLoop<'_> {
    fn perturb(&mut self, i: usize, z: &[f64], victim: &mut BundlePolicy, delta: &mut [f64], zs: &mut [f64]) {
        match self.targets.get(i) {
            Some(u) => self.toward.steer(u, z, victim, &mut self.rng, delta),
            None => delta.iter_mut().for_each(|d| *d = 0.0),
        }
        apply(z, delta, zs);
    }
}
