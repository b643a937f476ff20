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
