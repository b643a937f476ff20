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
    fn alternating_holds_are_two_periods_then_zero() {
        let p = ControlPeriod::new(0.01, 5).unwrap();
        let g = alternating(&p, 5);
        let d: Vec<f64> = g.windows(2).map(|w| p.hold_duration(w[0], w[1])).collect();
        assert_eq!(d[1], 2.0 * p.dt());
        assert_eq!(d[2], 0.0);
        assert_eq!(d[3], 2.0 * p.dt());
    }
}
