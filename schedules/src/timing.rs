//! The timing model of the threat γ (docs/design.md §3).
//!
//! Step i is actuated at t_i = i·ΔT + γ_i with γ_0 = 0 and γ_i ∈ [−ΔT/2, +ΔT/2], so each
//! window [i·ΔT − ΔT/2, i·ΔT + ΔT/2] holds exactly one actuation. Action i is held on
//! [t_i, t_{i+1}), for d_i = ΔT + γ_{i+1} − γ_i ∈ [0, 2ΔT].
//!
//! A held duration is integrated either `exact`ly (whole model steps, then one shorter
//! step for the remainder, never a step longer than the model's) or `scaled` (the paper's
//! code: all frame_skip substeps stretched to d/frame_skip). γ ≡ 0 takes the model's own
//! step frame_skip times in both modes, which is the benchmark bit for bit.

/// How far a γ may lie outside ±ΔT/2 and still count as on the bound (floating-point
/// slack for offsets computed as sums, not a modelling tolerance).
pub const BOUND_TOLERANCE: f64 = 1e-12;

/// Remainders shorter than this fraction of a model step are rounding noise in d/h, not
/// time to integrate: taking them would add a near-zero step to the nominal path.
const REMAINDER_EPSILON: f64 = 1e-9;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    #[error("the model timestep must be finite and positive, got {0}")]
    BadTimestep(f64),
    #[error("frame_skip must be at least 1")]
    BadFrameSkip,
    #[error("gamma[0] = {0} but the first actuation is the episode start: gamma[0] must be 0")]
    FirstOffsetNonZero(f64),
    #[error("gamma[{index}] = {value} is not a finite number")]
    NonFinite { index: usize, value: f64 },
    #[error("gamma[{index}] = {value} s lies outside the actuation window ±ΔT/2 = ±{bound} s")]
    OutsideWindow { index: usize, value: f64, bound: f64 },
    #[error("a held duration must be finite and in [0, 2ΔT] = [0, {max}] s, got {value}")]
    BadDuration { value: f64, max: f64 },
}

/// The control period ΔT = frame_skip × model timestep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlPeriod {
    timestep: f64,
    frame_skip: u32,
}

impl ControlPeriod {
    pub fn new(timestep: f64, frame_skip: u32) -> Result<Self, TimingError> {
        if !(timestep.is_finite() && timestep > 0.0) {
            return Err(TimingError::BadTimestep(timestep));
        }
        if frame_skip == 0 {
            return Err(TimingError::BadFrameSkip);
        }
        Ok(ControlPeriod { timestep, frame_skip })
    }

    /// The model's integrator step h.
    pub fn timestep(&self) -> f64 {
        self.timestep
    }

    pub fn frame_skip(&self) -> u32 {
        self.frame_skip
    }

    /// ΔT, computed as gymnasium does (`timestep * frame_skip`) so rewards agree bitwise.
    pub fn dt(&self) -> f64 {
        self.timestep * self.frame_skip as f64
    }

    /// ΔT/2, the largest |γ|.
    pub fn max_offset(&self) -> f64 {
        self.dt() / 2.0
    }

    /// Nominal-grid instant of step i plus its offset: t_i = i·ΔT + γ_i.
    pub fn actuation_instant(&self, i: usize, gamma_i: f64) -> f64 {
        i as f64 * self.dt() + gamma_i
    }

    /// d = ΔT + γ_{i+1} − γ_i; rounding below zero (both offsets on opposite bounds) is 0.
    pub fn hold_duration(&self, gamma_i: f64, gamma_next: f64) -> f64 {
        (self.dt() + gamma_next - gamma_i).max(0.0)
    }

    /// Checks one duration against [0, 2ΔT] (with the bound tolerance twice, as it is a
    /// difference of two offsets).
    pub fn check_duration(&self, d: f64) -> Result<(), TimingError> {
        let max = 2.0 * self.dt();
        if d.is_finite() && d >= 0.0 && d <= max + 2.0 * BOUND_TOLERANCE {
            Ok(())
        } else {
            Err(TimingError::BadDuration { value: d, max })
        }
    }
}

/// Checks γ_0 = 0, finiteness and |γ_i| ≤ ΔT/2 (within [`BOUND_TOLERANCE`]). Never clamps.
pub fn validate_offsets(period: &ControlPeriod, gamma: &[f64]) -> Result<(), TimingError> {
    let bound = period.max_offset();
    for (index, &value) in gamma.iter().enumerate() {
        if !value.is_finite() {
            return Err(TimingError::NonFinite { index, value });
        }
        if index == 0 && value != 0.0 {
            return Err(TimingError::FirstOffsetNonZero(value));
        }
        if value.abs() > bound + BOUND_TOLERANCE {
            return Err(TimingError::OutsideWindow { index, value, bound });
        }
    }
    Ok(())
}

/// The held durations d_0..d_{n−2} of offsets γ_0..γ_{n−1}, after validating them.
pub fn hold_durations(period: &ControlPeriod, gamma: &[f64]) -> Result<Vec<f64>, TimingError> {
    validate_offsets(period, gamma)?;
    Ok(gamma.windows(2).map(|w| period.hold_duration(w[0], w[1])).collect())
}

crate::named_enum! {
    /// How a held duration is integrated.
    #[derive(Default)]
    "timing mode", pub enum Integration {
        /// Whole model steps, then one step of the remainder (never longer than the model's).
        #[default]
        Exact = "exact",
        /// All frame_skip substeps of length d/frame_skip (the paper's code).
        Scaled = "scaled",
    }
}

/// The integrator steps that realise one held duration: `steps` steps of `step` seconds,
/// then, if `remainder > 0`, one step of `remainder` seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubstepPlan {
    pub steps: u32,
    pub step: f64,
    pub remainder: f64,
}

impl SubstepPlan {
    /// Seconds this plan integrates (up to rounding of the sum).
    pub fn duration(&self) -> f64 {
        self.steps as f64 * self.step + self.remainder
    }

    /// Whether it is exactly the benchmark's frame_skip steps of the model timestep.
    pub fn is_nominal(&self, period: &ControlPeriod) -> bool {
        self.steps == period.frame_skip && self.step == period.timestep && self.remainder == 0.0
    }
}

/// Cuts a held duration `d` (assumed checked by [`ControlPeriod::check_duration`]) into
/// integrator steps.
pub fn plan_substeps(period: &ControlPeriod, d: f64, mode: Integration) -> SubstepPlan {
    let h = period.timestep;
    match mode {
        // The paper's code ran its frame_skip substeps whatever the timestep, 0 included:
        // MuJoCo's step then moves nothing but refreshes the derived quantities (Ant's
        // reward reads one), so a zero-length hold is frame_skip steps of 0 s.
        Integration::Scaled if d <= 0.0 => return SubstepPlan { steps: period.frame_skip, step: 0.0, remainder: 0.0 },
        _ if d <= 0.0 => return SubstepPlan { steps: 0, step: h, remainder: 0.0 },
        _ => {}
    }
    match mode {
        Integration::Exact => {
            let whole = (d / h + REMAINDER_EPSILON).floor();
            let mut remainder = d - whole * h;
            if remainder < REMAINDER_EPSILON * h {
                remainder = 0.0;
            }
            // floor() ≥ the true quotient's floor, so the remainder is below h; min() only
            // guards the last ulp.
            SubstepPlan { steps: whole as u32, step: h, remainder: remainder.min(h) }
        }
        Integration::Scaled => {
            // A nominal hold keeps the model's own step even where d/frame_skip would round
            // to a neighbouring float.
            let step = if d == period.dt() { h } else { d / period.frame_skip as f64 };
            SubstepPlan { steps: period.frame_skip, step, remainder: 0.0 }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cheetah() -> ControlPeriod {
        ControlPeriod::new(0.01, 5).unwrap()
    }
    fn hopper() -> ControlPeriod {
        ControlPeriod::new(0.002, 4).unwrap()
    }

    #[test]
    fn nominal_hold_is_frame_skip_model_steps_in_both_modes() {
        for p in [cheetah(), hopper()] {
            for mode in [Integration::Exact, Integration::Scaled] {
                let plan = plan_substeps(&p, p.hold_duration(0.0, 0.0), mode);
                assert!(plan.is_nominal(&p), "{p:?} {mode}: {plan:?}");
            }
        }
    }

    #[test]
    fn exact_never_steps_longer_than_the_model() {
        let p = hopper();
        let mut g = 0.0f64;
        let mut rng = crate::rng::Rng::new(1, crate::rng::Stream::Jitter);
        for _ in 0..100_000 {
            let next = rng.uniform_in(-p.max_offset(), p.max_offset());
            let d = p.hold_duration(g, next);
            let plan = plan_substeps(&p, d, Integration::Exact);
            assert!(plan.step <= p.timestep() && plan.remainder <= p.timestep());
            assert!(plan.remainder >= 0.0);
            assert!((plan.duration() - d).abs() <= 1e-9 * p.timestep() + 1e-15, "{d} {plan:?}");
            g = next;
        }
    }

    #[test]
    fn window_edges_give_zero_and_double_holds() {
        let p = cheetah();
        let half = p.max_offset();
        assert_eq!(p.hold_duration(half, -half), 0.0);
        let plan = plan_substeps(&p, 0.0, Integration::Exact);
        assert_eq!((plan.steps, plan.remainder), (0, 0.0));
        let plan = plan_substeps(&p, 0.0, Integration::Scaled);
        assert_eq!(plan.duration(), 0.0);
        let d = p.hold_duration(-half, half);
        assert_eq!(d, 2.0 * p.dt());
        let plan = plan_substeps(&p, d, Integration::Exact);
        assert_eq!((plan.steps, plan.remainder), (10, 0.0));
        assert!(p.check_duration(d).is_ok());
    }

    #[test]
    fn scaled_stretches_every_substep() {
        let p = cheetah();
        let d = p.hold_duration(0.0, 0.0125);
        let plan = plan_substeps(&p, d, Integration::Scaled);
        assert_eq!(plan.steps, 5);
        assert_eq!(plan.step, d / 5.0);
        assert_eq!(plan.remainder, 0.0);
    }

    #[test]
    fn exact_splits_a_fractional_hold() {
        let p = cheetah();
        let plan = plan_substeps(&p, 0.0625, Integration::Exact);
        assert_eq!(plan.steps, 6);
        assert!((plan.remainder - 0.0025).abs() < 1e-15);
    }

    #[test]
    fn offsets_are_validated_not_clamped() {
        let p = cheetah();
        assert!(validate_offsets(&p, &[0.0, 0.025, -0.025]).is_ok());
        assert_eq!(validate_offsets(&p, &[0.01]), Err(TimingError::FirstOffsetNonZero(0.01)));
        assert!(matches!(validate_offsets(&p, &[0.0, 0.0250001]), Err(TimingError::OutsideWindow { index: 1, .. })));
        assert!(matches!(validate_offsets(&p, &[0.0, f64::NAN]), Err(TimingError::NonFinite { index: 1, .. })));
        let msg = validate_offsets(&p, &[0.0, 0.0, 0.03]).unwrap_err().to_string();
        assert!(msg.contains("gamma[2]") && msg.contains("0.025"), "{msg}");
    }

    #[test]
    fn durations_sum_to_the_last_instant() {
        let p = cheetah();
        let mut rng = crate::rng::Rng::new(2, crate::rng::Stream::Jitter);
        let mut gamma = vec![0.0];
        gamma.extend((0..1000).map(|_| rng.uniform_in(-p.max_offset(), p.max_offset())));
        let d = hold_durations(&p, &gamma).unwrap();
        let total: f64 = d.iter().sum();
        let last = p.actuation_instant(1000, gamma[1000]);
        assert!((total - last).abs() < 1e-10, "{total} vs {last}");
    }
}
