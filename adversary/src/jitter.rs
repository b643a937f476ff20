//! The timing threat's baselines: offsets γ_0..γ_N for an N-step episode.

use schedules::rng::{Rng, Stream};
use schedules::timing::ControlPeriod;

/// γ_i uniform in [−ΔT/2, ΔT/2) for i ≥ 1, drawn from `seed`'s jitter stream.
pub fn random(period: &ControlPeriod, steps: usize, seed: u64) -> Vec<f64> {
    let half = period.max_offset();
    let mut rng = Rng::new(seed, Stream::Jitter);
    std::iter::once(0.0).chain((0..steps).map(|_| rng.uniform_in(-half, half))).collect()
}

/// γ_i = −ΔT/2, +ΔT/2, −ΔT/2, … for i ≥ 1: holds alternate between 0.5ΔT (first), then
/// 2ΔT and 0, the most uneven sampling the window allows.
pub fn alternating(period: &ControlPeriod, steps: usize) -> Vec<f64> {
    let half = period.max_offset();
    std::iter::once(0.0).chain((1..=steps).map(|i| if i % 2 == 1 { -half } else { half })).collect()
}

/// The authors' random jitter (paper protocol, on its 0.01 s period): γ_i uniform in
/// ±ΔT/2 as [`random`] draws them, but 0 at every multiple of `tau` (their
/// `time_attack_reward` returns to the grid at each partition's end).
pub fn random_paper(period: &ControlPeriod, steps: usize, seed: u64, tau: usize) -> Vec<f64> {
    pinned(random(period, steps, seed), tau)
}

/// The authors' alternating jitter: ±0.00499 of their 0.005 bound per substep, i.e.
/// γ_i = +0.998·ΔT/2 on odd instants and −0.998·ΔT/2 on even ones, 0 at multiples of `tau`.
pub fn alternating_paper(period: &ControlPeriod, steps: usize, tau: usize) -> Vec<f64> {
    let edge = 0.998 * period.max_offset();
    let gamma = std::iter::once(0.0).chain((1..=steps).map(|i| if i % 2 == 1 { edge } else { -edge })).collect();
    pinned(gamma, tau)
}

/// γ_i = +ΔT/2 for i ≥ 1: every action applied half a period late (a constant actuation
/// delay; the first instant stays on the grid).
pub fn delay(period: &ControlPeriod, steps: usize) -> Vec<f64> {
    let half = period.max_offset();
    std::iter::once(0.0).chain((1..=steps).map(|_| half)).collect()
}

/// [`delay`] on the authors' terms: their 0.998 of the bound, 0 at multiples of `tau`.
pub fn delay_paper(period: &ControlPeriod, steps: usize, tau: usize) -> Vec<f64> {
    let edge = 0.998 * period.max_offset();
    pinned(std::iter::once(0.0).chain((1..=steps).map(|_| edge)).collect(), tau)
}

/// The shapes of jitter the tolerance study sweeps, each scaled by a fraction s of ±ΔT/2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Uniform in ±s·ΔT/2.
    Random,
    /// ∓s·ΔT/2 alternating.
    Alternating,
    /// A constant actuation delay of s·ΔT/2.
    Delay,
}

impl Shape {
    pub const ALL: [Shape; 3] = [Shape::Random, Shape::Alternating, Shape::Delay];

    pub fn name(self) -> &'static str {
        match self {
            Shape::Random => "random",
            Shape::Alternating => "alternating",
            Shape::Delay => "delay",
        }
    }

    /// The offsets at amplitude `scale` ∈ [0, 1]; `paper_tau` gives the authors' versions.
    pub fn offsets(
        self,
        period: &ControlPeriod,
        steps: usize,
        seed: u64,
        scale: f64,
        paper_tau: Option<usize>,
    ) -> Vec<f64> {
        let full = match (self, paper_tau) {
            (Shape::Random, None) => random(period, steps, seed),
            (Shape::Alternating, None) => alternating(period, steps),
            (Shape::Delay, None) => delay(period, steps),
            (Shape::Random, Some(tau)) => random_paper(period, steps, seed, tau),
            (Shape::Alternating, Some(tau)) => alternating_paper(period, steps, tau),
            (Shape::Delay, Some(tau)) => delay_paper(period, steps, tau),
        };
        full.into_iter().map(|g| g * scale).collect()
    }
}

fn pinned(mut gamma: Vec<f64>, tau: usize) -> Vec<f64> {
    gamma.iter_mut().step_by(tau.max(1)).for_each(|g| *g = 0.0);
    gamma
}

#[cfg(test)]
mod tests {
    use super::*;
    use schedules::timing::validate_offsets;

    #[test]
    fn baselines_stay_in_the_window_and_start_on_the_grid() {
        let p = ControlPeriod::new(0.01, 5).unwrap();
        for g in [random(&p, 500, 1), alternating(&p, 500)] {
            assert_eq!(g.len(), 501);
            validate_offsets(&p, &g).unwrap();
        }
        assert_eq!(random(&p, 50, 2), random(&p, 50, 2));
        assert_ne!(random(&p, 50, 2), random(&p, 50, 3));
    }

    #[test]
    fn scaled_shapes_stay_in_the_window_and_scale_linearly() {
        let p = ControlPeriod::new(0.002, 4).unwrap();
        for shape in Shape::ALL {
            for tau in [None, Some(20)] {
                let full = shape.offsets(&p, 200, 3, 1.0, tau);
                validate_offsets(&p, &full).unwrap();
                let half = shape.offsets(&p, 200, 3, 0.5, tau);
                assert!(full.iter().zip(&half).all(|(f, h)| *h == 0.5 * f), "{shape:?}");
                assert!(shape.offsets(&p, 200, 3, 0.0, tau).iter().all(|g| *g == 0.0));
            }
        }
        assert!(delay(&p, 5)[1..].iter().all(|g| *g == p.max_offset()));
    }

    #[test]
    fn paper_baselines_return_to_the_grid_every_tau() {
        let p = ControlPeriod::new(0.01, 4).unwrap();
        for g in [random_paper(&p, 100, 1, 20), alternating_paper(&p, 100, 20)] {
            validate_offsets(&p, &g).unwrap();
            assert!(g.iter().step_by(20).all(|&v| v == 0.0));
            assert!(g.iter().enumerate().filter(|(i, _)| i % 20 != 0).all(|(_, &v)| v != 0.0));
        }
        assert_eq!(random_paper(&p, 100, 1, 20)[1..20], random(&p, 100, 1)[1..20]);
        assert!((alternating_paper(&p, 3, 20)[1] - 0.00499 * 4.0).abs() < 1e-15);
    }

    #[test]
    fn alternating_holds_are_two_periods_then_zero() {
        let p = ControlPeriod::new(0.01, 5).unwrap();
        let g = alternating(&p, 5);
        let d: Vec<f64> = g.windows(2).map(|w| p.hold_duration(w[0], w[1])).collect();
        assert_eq!(d[1], 2.0 * p.dt());
        assert_eq!(d[2], 0.0);
        assert_eq!(d[3], 2.0 * p.dt());
    }
}
