//! The two evaluation protocols: ours (docs/design.md §3) and the paper authors' (docs/design.md §3b).
//!
//! `design` is the physically consistent model every tool defaults to: γ shifts the
//! actuation instant inside ±ΔT/2 of the env's own control period, and a held duration is
//! integrated with the model's own step. `paper` reproduces what the authors' code did, so
//! their tables can be compared like for like: under a timing attack every env runs with a
//! 0.01 s integrator step (`model.opt.timestep = time_step` before each `env.step`), all
//! frame_skip substeps stretched alike, and the offset returns to the grid at the end of
//! every τ-step partition. On HalfCheetah and Ant (own step 0.01 s) that is `scaled`
//! integration; on Hopper and Walker2d (own step 0.002 s) each timing-attacked step lasts
//! 4 × 0.01 s instead of 0.008 s, which is why the paper's robots fall there with no
//! offsets at all. Clean and observation-only runs keep the model's own step under both.
//!
//! The env-specific rules of the paper protocol (its `is_done`, when an episode stops)
//! live with the plants (`plant_sim::protocol`); this module holds what schedules record.

use crate::timing::{ControlPeriod, Integration, TimingError};

/// The authors' `period`: the integrator step of every timing-attacked env step.
pub const PAPER_PERIOD: f64 = 0.01;

/// The authors' `time_horizon` (τ), at whose multiples their jitter baselines return the
/// offset to the grid as their Zero-One search does.
pub const PAPER_TAU: usize = 20;

crate::named_enum! {
    /// Which evaluation protocol a run follows.
    #[derive(Default)]
    "protocol", pub enum Protocol {
        /// docs/design.md §3: the env's own period and integrator step (the default everywhere).
        #[default]
        Design = "design",
        /// docs/design.md §3b: the paper authors' code, reproduced to compare with their tables.
        Paper = "paper",
    }
}

impl Protocol {
    pub fn is_design(&self) -> bool {
        *self == Protocol::Design
    }

    /// The control period a run with this protocol integrates under: `own` (the model's)
    /// unless the paper protocol shifts time, where the step is [`PAPER_PERIOD`].
    pub fn period(self, own: &ControlPeriod, shifts_time: bool) -> Result<ControlPeriod, TimingError> {
        match (self, shifts_time) {
            (Protocol::Paper, true) => ControlPeriod::new(PAPER_PERIOD, own.frame_skip()),
            _ => Ok(*own),
        }
    }

    /// The integration of held durations: the paper's code stretched every substep alike
    /// (`scaled`); `chosen` (a user's `--timing`) must agree with that under `paper`.
    pub fn integration(self, chosen: Option<Integration>) -> Result<Integration, String> {
        match (self, chosen) {
            (Protocol::Design, chosen) => Ok(chosen.unwrap_or_default()),
            (Protocol::Paper, None | Some(Integration::Scaled)) => Ok(Integration::Scaled),
            (Protocol::Paper, Some(other)) => Err(format!(
                "{other} under the paper protocol, which integrates every substep at the step's timestep (scaled)"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_timing_runs_every_env_at_the_authors_step() {
        let hopper = ControlPeriod::new(0.002, 4).unwrap();
        let p = Protocol::Paper.period(&hopper, true).unwrap();
        assert_eq!((p.timestep(), p.frame_skip()), (0.01, 4));
        assert_eq!(Protocol::Paper.period(&hopper, false).unwrap(), hopper);
        assert_eq!(Protocol::Design.period(&hopper, true).unwrap(), hopper);
    }

    #[test]
    fn paper_integration_is_scaled_and_refuses_exact() {
        assert_eq!(Protocol::Paper.integration(None), Ok(Integration::Scaled));
        let msg = Protocol::Paper.integration(Some(Integration::Exact)).unwrap_err();
        assert!(msg.contains("exact") && msg.contains("scaled"), "{msg}");
        assert_eq!(Protocol::Design.integration(None), Ok(Integration::Exact));
    }

    #[test]
    fn names_round_trip_and_unknown_is_refused() {
        for p in [Protocol::Design, Protocol::Paper] {
            assert_eq!(p.as_str().parse::<Protocol>(), Ok(p));
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{p}\""));
        }
        assert!("papers".parse::<Protocol>().unwrap_err().contains("design, paper"));
    }
}
