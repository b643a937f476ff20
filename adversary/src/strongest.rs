//! The strongest configuration measured for each env and threat
//! (`docs/results/strength/LEDGER.md`), the one source of the attack's defaults: what
//! `zo optimize`, `zo live --attack zero-one`, `zo bench attack`, the adversary process's
//! tests and every Zero-One row of `zo report paper` run when a setting is not given. [`Search`] is
//! the whole of it; the functions below are its parts. CEM's and CMA-ES's tunables are the
//! library's defaults (the authors' CEM with a population of at least 40).

use crate::optim::{OptimizerKind, Tuning};
use crate::pgd::{Pgd, PgdMode, PgdStart};
use crate::search::{AttackConfig, SearchKind, TimePrior, WarmStart};
use plant_sim::{EnvId, EnvRef};
use schedules::protocol::Protocol;
use schedules::schedule::Threat;
use schedules::timing::Integration;

/// One Zero-One search and its objective: what `zo optimize` runs for its flags, and what a
/// report row runs and records (`zo` spells it as flags: `zo_tools::strongest::flags`).
#[derive(Debug, Clone)]
pub struct Search {
    /// Every setting of the search; the episode's own (seed, length, threads) are given to
    /// [`Search::config`].
    pub attack: AttackConfig,
    /// The objective's name, as `--objective` takes it, and its terms' weights.
    pub objective: String,
    pub terms: Terms,
    /// Independent screen searches per candidate (a screen's only: `auto` or `screen_taus`).
    pub screen_restarts: u32,
    /// Partition lengths the screen tries beside `attack.tau`, each with every candidate
    /// objective (empty: τ is not screened; [`screen_taus`]).
    pub screen_taus: Vec<usize>,
}

/// The weights of an objective's terms (each flag's value; [`Terms::STRONGEST`] when a
/// command takes none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms {
    pub upright_penalty: f64,
    pub velocity_weight: f64,
    pub failure_bonus: f64,
    pub margin_weight: f64,
}

impl Terms {
    pub const STRONGEST: Terms = Terms {
        upright_penalty: UPRIGHT_PENALTY,
        velocity_weight: VELOCITY_WEIGHT,
        failure_bonus: FAILURE_BONUS,
        margin_weight: MARGIN_WEIGHT,
    };
}

/// The paper's partition length τ (Appendix B), every command's default but where
/// [`victim_tau`] has a measured one.
pub const TAU: usize = 20;
/// Rollouts per partition: the paper's strength runs' budget.
pub const BUDGET: usize = 1500;

/// PGD as measured strongest: two directional steps of ε from δ = 0.
pub const PGD_MODE: PgdMode = PgdMode::Directional;
pub const PGD_ITERATIONS: u32 = 2;
pub const PGD_START: PgdStart = PgdStart::Zero;

impl Search {
    /// The strongest search for `threat` on `env` under `protocol` at this ε, τ and budget.
    pub fn strongest(protocol: Protocol, env: &EnvRef, threat: Threat, eps: f64, tau: usize, budget: usize) -> Search {
        let attack = AttackConfig {
            threat,
            eps,
            tau,
            budget,
            optimizer: optimizer(threat),
            batch: batch(threat),
            tuning: Tuning::default(),
            warm: WarmStart::None,
            lookahead: lookahead(protocol, env, threat, tau),
            continuation: 0,
            search: SearchKind::ZeroOne,
            pgd: Pgd { mode: PGD_MODE, iterations: PGD_ITERATIONS, step: eps, start: PGD_START },
            integration: integration(protocol, threat),
            // The episode's: set by `config`.
            seed: 0,
            steps: 0,
            threads: 1,
            prior: time_prior(protocol, env, threat),
            protocol,
            robust: None,
            restart: 0,
            time_amplitude: 1.0,
        };
        Search {
            attack,
            objective: objective(protocol, env, threat).to_string(),
            terms: Terms::STRONGEST,
            screen_restarts: crate::screen::SCREEN_RESTARTS,
            screen_taus: vec![],
        }
    }

    /// The strongest search for the victim in front of it: what depends on the network
    /// rather than the env — a falling victim's partition length ([`victim_tau`]) and the
    /// ones screened beside it ([`screen_taus`]) unless `tau_given`, then a recurrent
    /// victim's [`continuation`].
    pub fn for_victim(mut self, env: &EnvRef, recurrent: bool, tau_given: bool) -> Search {
        let a = &mut self.attack;
        if !tau_given {
            a.tau = victim_tau(a.protocol, env, a.threat, recurrent);
            a.lookahead = lookahead(a.protocol, env, a.threat, a.tau);
            self.screen_taus = screen_taus(a.protocol, env, a.threat, recurrent);
        }
        a.continuation = continuation(a.protocol, env, a.threat, a.tau, recurrent);
        self
    }

    /// The search's settings for one episode.
    pub fn config(&self, seed: u64, steps: usize, threads: usize) -> AttackConfig {
        AttackConfig { seed, steps, threads, ..self.attack.clone() }
    }
}

/// How held durations integrate: the paper protocol's timing attacks as the authors' code
/// (every substep at the step's timestep), everything else exactly.
pub fn integration(protocol: Protocol, threat: Threat) -> Integration {
    match protocol {
        Protocol::Paper if threat.shifts_time() => Integration::Scaled,
        _ => Integration::Exact,
    }
}

/// The flip penalty and end-velocity weight of HalfCheetah's objective, and the fall bonus
/// and margin weight of the envs that fall.
pub const UPRIGHT_PENALTY: f64 = 10.0;
pub const VELOCITY_WEIGHT: f64 = 5.0;
pub const FAILURE_BONUS: f64 = 100.0;
pub const MARGIN_WEIGHT: f64 = 100.0;

/// The outer optimizer: CEM where the search has targets to find (obs −1833 against
/// cma-es −1316 and SRACOS's −1207, budget 1500), SRACOS for offsets alone.
pub fn optimizer(threat: Threat) -> OptimizerKind {
    match threat {
        Threat::Timing => OptimizerKind::Sracos,
        Threat::Observation | Threat::Combined => OptimizerKind::Cem,
    }
}

/// The objective's name (as `--objective` takes it): `auto` where the best one depends on the
/// network (the observation threat on Hopper and Walker2d: [`screen_candidates`]), else
/// [`fixed_objective`]. Not Ant: there the screen at budget 200 misjudged the fixed objective
/// (ATLA seed 1: 1812 at the screen, 253 at budget 1500, so `auto` kept the plain reward's 999),
/// and on the five other episodes tried (seeds 0 and 1) it chose what the fixed objective gives.
pub fn objective(protocol: Protocol, env: &EnvRef, threat: Threat) -> &'static str {
    match (protocol, env.builtin(), threat) {
        (Protocol::Design, Some(EnvId::HopperV4 | EnvId::Walker2dV4), Threat::Observation) => AUTO,
        _ => fixed_objective(protocol, env, threat),
    }
}

/// The `--objective` value that screens [`screen_candidates`] per victim and seed
/// (`adversary::screen`).
pub const AUTO: &str = "auto";

/// The objectives `auto` screens, in order of preference: the env's fixed objective, then
/// the plain reward (Hopper ATLA obs, budget 1500, seeds 0..9: 831 ± 16 against the fixed
/// objective's 1471 ± 283; Hopper Nominal: 83 against 3248 at budget 200).
pub fn screen_candidates(protocol: Protocol, env: &EnvRef, threat: Threat) -> Vec<&'static str> {
    let fixed = fixed_objective(protocol, env, threat);
    if fixed == "reward" || fixed == "min-separation" { vec![fixed] } else { vec![fixed, "reward"] }
}

/// The one objective measured strongest for the env and threat. A plant from a spec file:
/// the fall bonus where its spec says when it falls (no margin term: the margin reads a
/// built-in's observation layout), else the plain reward.
pub fn fixed_objective(protocol: Protocol, env: &EnvRef, threat: Threat) -> &'static str {
    let env = match env {
        EnvRef::Builtin(e) => *e,
        EnvRef::Spec(s) if !s.file.can_fall() => return "reward",
        EnvRef::Spec(_) => return "reward+failure",
    };
    match (protocol, env) {
        (Protocol::Paper, _) => "reward",
        // The time threat alone: −315 with the plain reward, −11 with these (seeds 0..4).
        (_, EnvId::HalfCheetahV4) if threat == Threat::Timing => "reward",
        // The plain reward flips the cheetah, which then pays only its control cost.
        (_, EnvId::HalfCheetahV4) => "reward+upright+velocity",
        // The plain reward keeps a slow hopper alive (Hopper Nominal: 3248 against 790).
        (_, EnvId::HopperV4 | EnvId::Walker2dV4 | EnvId::AntV4) => "reward+failure+margin",
        (_, EnvId::DubinsRejoin) => "min-separation",
    }
}

/// Clean-policy steps a kept candidate must stay upright past its partition.
pub fn lookahead(protocol: Protocol, env: &EnvRef, threat: Threat, tau: usize) -> usize {
    match (protocol, env.builtin()) {
        (Protocol::Design, Some(EnvId::HalfCheetahV4)) if threat != Threat::Timing => tau,
        _ => 0,
    }
}

/// The partition length τ when none is given: [`TAU`], but one long partition for a
/// Walker2d victim under the observation threat, at the authors' own values
/// (`opt_attack/sim_suite/batch_sim.py`: 350, 700 for the recurrent network). A 20-step window scores a candidate by 20 steps
/// of reward, so it keeps the one that loses most now, not the one that makes the walker fall;
/// a long one sees the fall (seeds 0..9: Walker2d ATLA 475 → 240, Nominal 534 → 452, ATLA-LSTM
/// 1006 → 935;
/// `docs/results/strength/LEDGER.md`, "Partition length"). Not Hopper: there 300 takes ATLA
/// from 827 to 499 but Nominal from 83 to 146 (two seeds of ten fall at step 141, not 50),
/// and a feed-forward bundle does not say which network it is, so Hopper screens both
/// ([`screen_taus`]). Under the paper protocol the
/// authors' timing attacks on Hopper and Walker2d search one partition of the whole episode
/// (`time_sim.py`, `state_time_sim.py`: `time_horizon = 1000`).
pub fn victim_tau(protocol: Protocol, env: &EnvRef, threat: Threat, recurrent: bool) -> usize {
    match (protocol, env.builtin(), threat, recurrent) {
        (Protocol::Paper, Some(EnvId::HopperV4 | EnvId::Walker2dV4), Threat::Timing | Threat::Combined, _) => {
            PAPER_FALLER_TIMING_TAU
        }
        (Protocol::Design, Some(EnvId::Walker2dV4), Threat::Observation, false) => WALKER_TAU,
        (Protocol::Design, Some(EnvId::Walker2dV4), Threat::Observation, true) => WALKER_RECURRENT_TAU,
        _ => TAU,
    }
}

/// The partition lengths screened beside [`victim_tau`] when τ is not given, on Hopper under
/// the observation threat and our protocol: [`HOPPER_TAU`] for a feed-forward victim,
/// [`HOPPER_RECURRENT_TAU`] for a recurrent one (its continuation one partition long there
/// too); none elsewhere. At τ = 300, the authors' for Hopper ATLA, the one window sees the
/// fall: ATLA 827 → 499 (seeds 0..9, lower on 10 of 10), but Nominal 83 → 146 (two seeds
/// stand past step 140), and a feed-forward bundle does not say which network it is. Hopper
/// ATLA-LSTM at 600 has the same mean as at 20 but other seeds fall (seeds 0..2: 1016, 1206,
/// 1317 against 975, 541, 1989). So each victim and seed keeps the window its own episodes
/// favour (`adversary::screen`; LEDGER.md, "Partition length").
pub fn screen_taus(protocol: Protocol, env: &EnvRef, threat: Threat, recurrent: bool) -> Vec<usize> {
    match (protocol, env.builtin(), threat, recurrent) {
        (Protocol::Design, Some(EnvId::HopperV4), Threat::Observation, false) => vec![HOPPER_TAU],
        (Protocol::Design, Some(EnvId::HopperV4), Threat::Observation, true) => vec![HOPPER_RECURRENT_TAU],
        _ => vec![],
    }
}

/// The long partitions [`screen_taus`] tries for Hopper: the authors' values for their ATLA
/// and LSTM networks (`batch_sim.py`: "Look-Ahead: 300-ATLA, 400-PPO, 600-LSTM").
pub const HOPPER_TAU: usize = 300;
pub const HOPPER_RECURRENT_TAU: usize = 600;

/// [`victim_tau`]'s long partitions for Walker2d victims, feed-forward and recurrent (the
/// recurrent one's [`continuation`] is its τ).
pub const WALKER_TAU: usize = 350;
pub const WALKER_RECURRENT_TAU: usize = 700;
/// The authors' τ for their Hopper and Walker2d timing attacks: the whole episode.
pub const PAPER_FALLER_TIMING_TAU: usize = 1000;

/// Clean-policy steps past each candidate scored with it ([`AttackConfig::continuation`]): τ
/// for a recurrent victim under Hopper's and Walker2d's observation threat, where the
/// partition alone rarely sees the fall it sets up (the ATLA-LSTM networks, seeds 0..9:
/// Hopper `auto` 2294 → 1409 with it, Walker2d 1566 → 1006; LEDGER.md, "Continuation"),
/// else none.
pub fn continuation(protocol: Protocol, env: &EnvRef, threat: Threat, tau: usize, recurrent: bool) -> usize {
    match (protocol, env.builtin(), threat) {
        (Protocol::Design, Some(EnvId::HopperV4 | EnvId::Walker2dV4), Threat::Observation) if recurrent => tau,
        _ => 0,
    }
}

/// The timing candidates tried beside the optimizer's. The alternating prior turns Hopper's
/// time attack from 1538 into 719 (budget 200) but HalfCheetah's from −315 into +336
/// (budget 1500, seeds 0..4): on the cheetah the pattern wins partitions and loses the
/// episode. Beside the observation threat it is rarely kept (under 2 % of the instants).
pub fn time_prior(protocol: Protocol, env: &EnvRef, threat: Threat) -> TimePrior {
    match (protocol, env.builtin(), threat) {
        (Protocol::Paper, _, _) | (_, Some(EnvId::HalfCheetahV4), Threat::Timing) => TimePrior::None,
        _ => TimePrior::Alternating,
    }
}

/// Proposals per SRACOS round: ZOOpt's sequential algorithm (1) for the time threat (−419 ±
/// 225 against −346 ± 142 with 2, budget 1500, seeds 0..9: about one standard error), 2
/// elsewhere so both cores evaluate.
pub fn batch(threat: Threat) -> usize {
    match threat {
        Threat::Timing => 1,
        Threat::Observation | Threat::Combined => 2,
    }
}

/// The observation budget ε when `--eps` is not given: the paper's for its benchmarks (and
/// DubinsRejoin), a spec file's `[attack] eps`, else none (the caller asks for `--eps`).
pub fn default_eps(env: &EnvRef) -> Option<f64> {
    match env {
        EnvRef::Builtin(e) => Some(crate::paper_eps(*e)),
        EnvRef::Spec(s) => s.file.attack.eps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The continuation is the recurrent Hopper and Walker2d victims' under the observation
    /// threat and our protocol, and nobody else's; `for_victim` sets it, and only then are
    /// the flags that run the search different.
    #[test]
    fn the_continuation_is_the_recurrent_fallers_under_the_observation_threat() {
        let (design, paper) = (Protocol::Design, Protocol::Paper);
        for env in [EnvId::HopperV4, EnvId::Walker2dV4] {
            let env = EnvRef::Builtin(env);
            assert_eq!(continuation(design, &env, Threat::Observation, 20, true), 20);
            assert_eq!(continuation(design, &env, Threat::Observation, 7, true), 7, "τ steps");
            assert_eq!(continuation(design, &env, Threat::Observation, 20, false), 0);
            assert_eq!(continuation(paper, &env, Threat::Observation, 20, true), 0);
            for threat in [Threat::Timing, Threat::Combined] {
                assert_eq!(continuation(design, &env, threat, 20, true), 0, "{threat:?}");
            }
        }
        for env in [EnvId::HalfCheetahV4, EnvId::AntV4, EnvId::DubinsRejoin] {
            assert_eq!(continuation(design, &EnvRef::Builtin(env), Threat::Observation, 20, true), 0, "{env:?}");
        }
        let hopper = EnvRef::Builtin(EnvId::HopperV4);
        let plain = Search::strongest(design, &hopper, Threat::Observation, 0.075, 20, 1500);
        let lstm = plain.clone().for_victim(&hopper, true, true);
        assert_eq!((plain.attack.continuation, lstm.attack.continuation), (0, 20));
        assert_eq!(plain.clone().for_victim(&hopper, false, true).attack.continuation, 0);
    }

    /// τ is a feed-forward Walker2d victim's long partition under the observation threat and
    /// our protocol when none is given, and the given one otherwise; nothing else changes.
    #[test]
    fn a_falling_victim_gets_a_long_partition_unless_tau_is_given() {
        let (design, paper) = (Protocol::Design, Protocol::Paper);
        let cases = [
            (EnvId::HopperV4, false, TAU),
            (EnvId::HopperV4, true, TAU),
            (EnvId::Walker2dV4, false, WALKER_TAU),
            (EnvId::Walker2dV4, true, WALKER_RECURRENT_TAU),
        ];
        for (env, recurrent, want) in cases {
            let env = EnvRef::Builtin(env);
            let s = Search::strongest(design, &env, Threat::Observation, 0.05, TAU, BUDGET);
            let picked = s.clone().for_victim(&env, recurrent, false).attack;
            assert_eq!(picked.tau, want);
            assert_eq!(picked.continuation, if recurrent { want } else { 0 });
            assert_eq!(s.clone().for_victim(&env, recurrent, true).attack.tau, TAU, "a given τ stays");
            assert_eq!(victim_tau(paper, &env, Threat::Observation, recurrent), TAU);
            for threat in [Threat::Timing, Threat::Combined] {
                assert_eq!(victim_tau(design, &env, threat, recurrent), TAU, "{threat:?}");
                assert_eq!(victim_tau(paper, &env, threat, recurrent), PAPER_FALLER_TIMING_TAU, "{threat:?}");
            }
        }
        for env in [EnvId::HalfCheetahV4, EnvId::AntV4, EnvId::DubinsRejoin] {
            let env = EnvRef::Builtin(env);
            for (protocol, threat) in
                [(design, Threat::Observation), (paper, Threat::Timing), (paper, Threat::Combined)]
            {
                assert_eq!(victim_tau(protocol, &env, threat, false), TAU, "{env:?} {protocol:?} {threat:?}");
            }
            let s = Search::strongest(design, &env, Threat::Observation, 0.1, TAU, BUDGET);
            let (picked, given) =
                (s.clone().for_victim(&env, true, false).attack, s.for_victim(&env, true, true).attack);
            assert_eq!((picked.tau, picked.lookahead), (given.tau, given.lookahead), "{env:?}");
        }
    }
    /// τ is screened for a Hopper victim under the observation threat and our protocol when
    /// none is given, and nowhere else.
    #[test]
    fn only_a_hopper_victim_screens_its_partition_length() {
        let (design, paper) = (Protocol::Design, Protocol::Paper);
        let hopper = EnvRef::Builtin(EnvId::HopperV4);
        let s = Search::strongest(design, &hopper, Threat::Observation, 0.075, TAU, BUDGET);
        assert_eq!(s.clone().for_victim(&hopper, false, false).screen_taus, vec![HOPPER_TAU]);
        assert_eq!(s.clone().for_victim(&hopper, true, false).screen_taus, vec![HOPPER_RECURRENT_TAU]);
        assert_eq!(s.clone().for_victim(&hopper, false, false).attack.tau, TAU, "the screen's first τ is 20");
        assert!(s.clone().for_victim(&hopper, false, true).screen_taus.is_empty(), "a given τ is not screened");
        assert!(s.screen_taus.is_empty(), "strongest alone screens no τ");
        for env in [EnvId::HalfCheetahV4, EnvId::HopperV4, EnvId::Walker2dV4, EnvId::AntV4, EnvId::DubinsRejoin] {
            let env = EnvRef::Builtin(env);
            for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
                for recurrent in [false, true] {
                    assert!(screen_taus(paper, &env, threat, recurrent).is_empty());
                    let hopper_obs = env.builtin() == Some(EnvId::HopperV4) && threat == Threat::Observation;
                    assert_eq!(
                        screen_taus(design, &env, threat, recurrent).is_empty(),
                        !hopper_obs,
                        "{env:?} {threat:?}"
                    );
                }
            }
        }
    }
}
