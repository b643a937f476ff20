//! When an episode stops, under our protocol and the paper authors' (docs/design.md §3b).
//!
//! Under `design` an episode stops where gymnasium's termination rule fires. The authors'
//! code instead decides per kind of run: their own `is_done` (a copy of the gym-v2 healthy
//! ranges with small differences: Ant's height bound is 1.1, HalfCheetah is "done" when it
//! flips) stops the Zero-One search's candidate rollouts everywhere, the clean and
//! learned-adversary baselines on Hopper and Walker2d only, the committed Zero-One episode
//! on Hopper only (their Walker2d check compares against a misspelled name), and never
//! the jitter baselines (their `done` is never updated).

use schedules::protocol::Protocol;

use crate::EnvId;

/// The rule that ends an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// gymnasium's termination (the plant's own `StepOutcome::terminated`).
    Benchmark,
    /// The authors' `is_done` on the observation after the step ([`authors_done`]).
    Authors,
    /// Run to the step cap whatever happens.
    Never,
}

/// What kind of episode a rule is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeKind {
    /// The policy alone or with an observation baseline (clean, Zhang's adversary, random δ).
    Baseline,
    /// The random and alternating jitter baselines.
    Jitter,
    /// A committed Zero-One episode (its candidate rollouts always stop at `Authors`).
    ZeroOne,
}

impl Termination {
    /// The rule `protocol` applies to an episode of `kind` on `env` (`None`: a plant from a
    /// spec file, which only our protocol applies to).
    pub fn of(protocol: Protocol, env: Option<EnvId>, kind: EpisodeKind) -> Termination {
        let Some(env) = env.filter(|_| protocol == Protocol::Paper) else {
            return Termination::Benchmark;
        };
        match (kind, env) {
            (EpisodeKind::Jitter, _) => Termination::Never,
            (EpisodeKind::Baseline, EnvId::HopperV4 | EnvId::Walker2dV4) => Termination::Authors,
            (EpisodeKind::ZeroOne, EnvId::HopperV4) => Termination::Authors,
            _ => Termination::Never,
        }
    }

    /// Whether the episode ends after a step whose plant outcome was `terminated` and
    /// whose next observation is `obs`.
    pub fn stops(self, env: Option<EnvId>, terminated: bool, obs: &[f64]) -> bool {
        match self {
            Termination::Benchmark => terminated,
            Termination::Authors => env.is_some_and(|env| authors_done(env, obs)),
            Termination::Never => false,
        }
    }
}

/// The authors' `is_done` (`custom_env.py`) on a gymnasium v4 observation, whose leading
/// entries are the same as gym v2's: Hopper and Walker2d (height, angle), HalfCheetah
/// (z, pitch), Ant (height). DubinsRejoin has no such rule.
pub fn authors_done(env: EnvId, obs: &[f64]) -> bool {
    match env {
        EnvId::HopperV4 => {
            let (height, angle) = (obs[0], obs[1]);
            !(height > 0.7 && angle.abs() < 0.2)
        }
        EnvId::Walker2dV4 => {
            let (height, angle) = (obs[0], obs[1]);
            !(height > 0.8 && height < 2.0 && angle > -1.0 && angle < 1.0)
        }
        EnvId::HalfCheetahV4 => !(obs[1] > -0.8),
        EnvId::AntV4 => !(obs[0] > 0.2 && obs[0] < 1.1),
        EnvId::DubinsRejoin => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_authors_rules_per_kind() {
        use EpisodeKind::*;
        let of = |env, kind| Termination::of(Protocol::Paper, Some(env), kind);
        assert_eq!(of(EnvId::HopperV4, ZeroOne), Termination::Authors);
        assert_eq!(of(EnvId::Walker2dV4, ZeroOne), Termination::Never);
        assert_eq!(of(EnvId::Walker2dV4, Baseline), Termination::Authors);
        assert_eq!(of(EnvId::AntV4, Baseline), Termination::Never);
        assert_eq!(of(EnvId::HopperV4, Jitter), Termination::Never);
        assert_eq!(Termination::of(Protocol::Design, Some(EnvId::HopperV4), Jitter), Termination::Benchmark);
        assert_eq!(Termination::of(Protocol::Paper, None, Baseline), Termination::Benchmark);
    }

    #[test]
    fn is_done_matches_custom_env() {
        assert!(!authors_done(EnvId::HopperV4, &[1.25, 0.1]));
        assert!(authors_done(EnvId::HopperV4, &[1.25, -0.2]));
        assert!(authors_done(EnvId::HopperV4, &[0.7, 0.0]));
        assert!(authors_done(EnvId::HalfCheetahV4, &[0.0, -0.8]));
        assert!(!authors_done(EnvId::HalfCheetahV4, &[0.0, -0.79]));
        assert!(!authors_done(EnvId::AntV4, &[1.05]));
        assert!(authors_done(EnvId::AntV4, &[1.1]));
        assert!(authors_done(EnvId::Walker2dV4, &[2.0, 0.0]));
    }
}
