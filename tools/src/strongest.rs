//! The strongest configuration measured for each env and threat
//! (`docs/results/strength/LEDGER.md`): what `zo optimize` and `zo live --attack zero-one`
//! run when a setting is not given. Settings not named here are the library's defaults
//! (CEM with the authors' tunables and a population of at least 40, directional PGD).

use adversary::optim::OptimizerKind;
use adversary::search::TimePrior;
use plant_sim::{EnvId, EnvRef};
use schedules::protocol::Protocol;
use schedules::schedule::Threat;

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

/// The objective's name (as `--objective` takes it). A plant from a spec file: the fall
/// bonus where its spec says when it falls (no margin term: the margin reads a built-in's
/// observation layout), else the plain reward.
pub fn objective(protocol: Protocol, env: &EnvRef, threat: Threat) -> &'static str {
    let env = match env {
        EnvRef::Builtin(e) => *e,
        EnvRef::Spec(s) if s.file.healthy.is_empty() => return "reward",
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
        EnvRef::Builtin(e) => Some(adversary::paper_eps(*e)),
        EnvRef::Spec(s) => s.file.attack.eps,
    }
}

/// `--eps` as given, else [`default_eps`]; a threat that perturbs no observation needs
/// none (0). A spec plant without `[attack] eps` asks for the flag.
pub fn eps(given: Option<f64>, env: &EnvRef, perturbs_observation: bool) -> crate::failure::CmdResult<f64> {
    match (given, default_eps(env)) {
        (Some(e), _) | (None, Some(e)) => Ok(e),
        (None, None) if !perturbs_observation => Ok(0.0),
        (None, None) => crate::failure::bad_input(format!(
            "--eps: {env} has no default observation budget (its spec sets no [attack] eps); give --eps"
        )),
    }
}
