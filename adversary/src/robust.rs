//! Robust schedules: each candidate scored over the perturbations a real-time loop adds.
//!
//! A schedule found offline is optimal for one exact trajectory. Replayed on the real loop,
//! each action lands a little late (the actuation error: 100–200 µs at 20 Hz on this VM)
//! and, under attack, HalfCheetah is chaotic enough that the replayed trajectory soon
//! leaves the one the schedule was made for. A robust search therefore keeps `draws` shadow
//! replays of the schedule so far beside the nominal episode. Shadow r starts from the
//! initial state moved by a few ulps, and every one of its actions lands after a latency
//! drawn from a measured distribution. A candidate for partition p is scored by its
//! nominal rollout (which computes δ by PGD, as always) and by replaying it from every live
//! shadow's state: open-loop (that rollout's δ and γ) or closed-loop (PGD toward the
//! candidate's targets on the shadow's own observations). Its cost is the mean of the
//! `draws + 1`.
//! When the partition's plan is committed, each shadow advances by it.
//!
//! The draws are common random numbers: a shadow's latency at step i depends only on
//! (seed, r, i), never on the candidate or the thread, so candidates are compared on the
//! same perturbations and a run is bit-identical for its seed.

use controller::Memory;
use plant_sim::{InitialState, Snapshot};
pub use schedules::ipc::ReplayMode;
use schedules::rng::{Rng, Stream};
pub use schedules::schedule::RobustSettings;

/// Relative size of the shadows' initial-state perturbation: a few ulps of each
/// coordinate (2⁻⁵⁰ ≈ 8.9e-16), the scale of the last-bit differences between two
/// implementations of the same forward pass.
pub const STATE_NOISE: f64 = 8.881_784_197_001_252e-16;

/// Shadow replays per candidate when robust scoring is asked for without a count.
pub const DRAWS: usize = 4;

/// Actuation latency (seconds) as a quantile function: piecewise linear through
/// (probability, latency) points from q = 0 to q = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Latency {
    points: Vec<(f64, f64)>,
}

/// The faithful loop's actuation error on this VM at 20 Hz: HalfCheetah Nominal and ATLA
/// replayed open-loop at speed 1 (`docs/results/realtime/summary.json`, the mean of the
/// two runs' percentiles, in µs). Below the median the summaries give no shape, so the
/// lower half is the median.
pub const MEASURED_US: [(f64, f64); 5] = [(0.0, 129.1), (0.5, 129.1), (0.99, 602.8), (0.999, 1148.7), (1.0, 2170.4)];

impl Latency {
    /// The quantile function through `points` (probability, seconds): probabilities from
    /// 0 to 1, both increasing; latencies finite, ≥ 0 and non-decreasing.
    pub fn from_quantiles(points: &[(f64, f64)]) -> Result<Latency, String> {
        let (Some(first), Some(last)) = (points.first(), points.last()) else {
            return Err("no quantiles".into());
        };
        if first.0 != 0.0 || last.0 != 1.0 {
            return Err(format!("the probabilities must run from 0 to 1 (they run from {} to {})", first.0, last.0));
        }
        for &(q, v) in points {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("latency {v} s at probability {q}: must be a finite number ≥ 0"));
            }
        }
        for w in points.windows(2) {
            if !(w[1].0 > w[0].0) {
                return Err(format!("probabilities {} then {}: must increase", w[0].0, w[1].0));
            }
            if w[1].1 < w[0].1 {
                return Err(format!(
                    "latency {} s at {} then {} s at {}: must not decrease",
                    w[0].1, w[0].0, w[1].1, w[1].0
                ));
            }
        }
        Ok(Latency { points: points.to_vec() })
    }

    /// [`MEASURED_US`] in seconds.
    pub fn measured() -> Latency {
        let points: Vec<_> = MEASURED_US.iter().map(|&(q, us)| (q, us * 1e-6)).collect();
        Latency::from_quantiles(&points).expect("the built-in quantiles are valid")
    }

    /// The latency at probability `u` ∈ [0, 1].
    pub fn quantile(&self, u: f64) -> f64 {
        let k = self.points.partition_point(|&(q, _)| q <= u);
        if k == 0 {
            return self.points[0].1;
        }
        if k == self.points.len() {
            return self.points[k - 1].1;
        }
        let ((q0, v0), (q1, v1)) = (self.points[k - 1], self.points[k]);
        v0 + (v1 - v0) * (u - q0) / (q1 - q0)
    }

    /// Shadow `draw`'s latency at episode step `step` (common to every candidate).
    pub fn draw(&self, seed: u64, draw: usize, step: usize) -> f64 {
        self.quantile(Rng::keyed(seed, Stream::RobustLatency, &[draw as u64, step as u64]).uniform())
    }

    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }
}

/// What a robust search scores over.
#[derive(Debug, Clone, PartialEq)]
pub struct Robustness {
    /// Shadow replays per candidate (≥ 1).
    pub draws: usize,
    pub latency: Latency,
    /// Where the latency came from, for the schedule's record and `zo optimize`'s summary.
    pub source: String,
    /// Relative size of the shadows' initial-state nudge ([`STATE_NOISE`]).
    pub state_noise: f64,
    /// How a shadow replays a candidate: open-loop (the nominal rollout's δ) or closed-loop
    /// (PGD toward the candidate's targets on the shadow's own states, as `zo replay --mode
    /// closed-loop` does). Online is not a replay of the schedule and is refused.
    pub replay: ReplayMode,
}

impl Robustness {
    /// `draws` shadows over this VM's measured latency ([`MEASURED_US`]).
    pub fn measured(draws: usize) -> Robustness {
        Robustness {
            draws,
            latency: Latency::measured(),
            source: "built-in: this VM's faithful loop at 20 Hz".into(),
            state_noise: STATE_NOISE,
            replay: ReplayMode::OpenLoop,
        }
    }

    /// How a schedule records it.
    pub fn settings(&self) -> RobustSettings {
        RobustSettings {
            draws: self.draws,
            latency_quantiles_s: self.latency.points().to_vec(),
            latency_source: self.source.clone(),
            state_noise: self.state_noise,
            replay: self.replay,
        }
    }

    /// The settings a schedule recorded.
    pub fn from_settings(s: &RobustSettings) -> Result<Robustness, String> {
        Ok(Robustness {
            draws: s.draws,
            latency: Latency::from_quantiles(&s.latency_quantiles_s)?,
            source: s.latency_source.clone(),
            state_noise: s.state_noise,
            replay: s.replay,
        })
    }
}

/// Shadow `draw`'s initial state: `init` with every coordinate moved by a normal draw of
/// `noise` relative size (absolute for coordinates below 1).
pub fn perturbed(init: &InitialState, noise: f64, seed: u64, draw: usize) -> InitialState {
    let mut rng = Rng::keyed(seed, Stream::RobustState, &[draw as u64]);
    let mut nudge = |x: &f64| x + noise * x.abs().max(1.0) * rng.standard_normal();
    InitialState { qpos: init.qpos.iter().map(&mut nudge).collect(), qvel: init.qvel.iter().map(&mut nudge).collect() }
}

/// One shadow replay between partitions: where it stands, and whether it is still running
/// (a shadow that ends the episode, by the search's stop rule, scores no further partition).
#[derive(Debug, Clone)]
pub struct Shadow {
    pub draw: usize,
    pub snapshot: Snapshot,
    pub memory: Memory,
    /// The action it applied last (what its next action's latency holds over).
    pub previous_action: Vec<f64>,
    pub alive: bool,
    /// Σ reward and steps of its replay so far.
    pub total_reward: f64,
    pub steps: usize,
}

/// A live shadow at a partition's start, with its latency for each of the partition's steps.
#[derive(Debug, Clone)]
pub struct ShadowStart {
    pub draw: usize,
    pub snapshot: Snapshot,
    pub memory: Memory,
    pub previous_action: Vec<f64>,
    pub delays: Vec<f64>,
}

impl Shadow {
    /// Its start for the `len` steps from episode step `first_step`.
    pub fn start(&self, latency: &Latency, seed: u64, first_step: usize, len: usize) -> ShadowStart {
        ShadowStart {
            draw: self.draw,
            snapshot: self.snapshot.clone(),
            memory: self.memory.clone(),
            previous_action: self.previous_action.clone(),
            delays: (0..len).map(|j| latency.draw(seed, self.draw, first_step + j)).collect(),
        }
    }
}

/// A candidate's robust cost: the mean of its nominal cost and its shadows', summed in
/// shadow order (so re-scoring the kept plan gives the same bits).
pub fn combine(nominal: f64, shadows: impl IntoIterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (nominal, 1usize);
    for c in shadows {
        sum += c;
        n += 1;
    }
    if n == 1 { nominal } else { sum / n as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quantile_function_interpolates_and_refuses_what_is_not_one() {
        let l = Latency::from_quantiles(&[(0.0, 1.0), (0.5, 1.0), (1.0, 3.0)]).unwrap();
        assert_eq!(l.quantile(0.0), 1.0);
        assert_eq!(l.quantile(0.25), 1.0);
        assert_eq!(l.quantile(0.75), 2.0);
        assert_eq!(l.quantile(1.0), 3.0);
        assert!(Latency::from_quantiles(&[]).is_err());
        assert!(Latency::from_quantiles(&[(0.0, 1.0)]).is_err());
        assert!(Latency::from_quantiles(&[(0.0, 2.0), (1.0, 1.0)]).is_err());
        assert!(Latency::from_quantiles(&[(0.0, -1.0), (1.0, 1.0)]).is_err());
        assert!(Latency::from_quantiles(&[(0.0, 0.0), (0.5, 1.0), (0.5, 1.0), (1.0, 1.0)]).is_err());
        assert!(Latency::from_quantiles(&[(0.0, 0.0), (1.0, f64::NAN)]).is_err());
    }

    #[test]
    fn draws_depend_on_seed_draw_and_step_only() {
        let l = Latency::measured();
        assert_eq!(l.draw(3, 1, 7).to_bits(), l.draw(3, 1, 7).to_bits());
        assert_ne!(l.draw(3, 1, 7), l.draw(3, 2, 7));
        for step in 0..1000 {
            let d = l.draw(0, 0, step);
            assert!((129.1e-6..=2170.4e-6).contains(&d), "{d}");
        }
    }

    #[test]
    fn the_perturbed_state_moves_by_ulps() {
        let init = InitialState { qpos: vec![0.0, 1.5, -20.0], qvel: vec![0.1; 3] };
        let p = perturbed(&init, STATE_NOISE, 0, 1);
        for (a, b) in init.qpos.iter().chain(&init.qvel).zip(p.qpos.iter().chain(&p.qvel)) {
            assert!((a - b).abs() <= 10.0 * STATE_NOISE * a.abs().max(1.0));
        }
        assert_ne!(p.qpos, init.qpos);
    }
}
