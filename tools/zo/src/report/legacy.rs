//! The budget-200 record's single configuration (`--legacy`): its objective and search
//! settings, kept so that record still resumes bit-identical.

use adversary::objective::{FailureMargin, Metric, Reward, RewardFailure};
use adversary::pgd::{Pgd, PgdStart};
use adversary::search::{AttackConfig, SearchKind, TimePrior};
use plant_sim::EnvId;
use schedules::protocol::Protocol;
use schedules::schedule::Threat;

use runs::Settings;

use super::*;

/// The search settings of a legacy report (the rest are in its [`Settings`]).
#[derive(Debug)]
pub struct Legacy {
    pub optimizer: adversary::optim::OptimizerKind,
    pub pgd: adversary::pgd::PgdMode,
    pub time_prior: TimePrior,
}

/// What a legacy report's Zero-One rows minimize on `env`. HalfCheetah cannot fall: the
/// plain reward. Elsewhere falling ends the episode's reward, so the search is paid for falls
/// and, with a margin weight, for approaching one.
pub(super) fn legacy_objective(env: EnvId, settings: &Settings) -> Box<dyn Metric> {
    let (bonus, weight) = (settings.failure_bonus.unwrap_or(0.0), settings.margin_weight.unwrap_or(0.0));
    if env == EnvId::HalfCheetahV4 || (bonus == 0.0 && weight == 0.0) {
        Box::new(Reward)
    } else if weight == 0.0 {
        Box::new(RewardFailure { bonus })
    } else {
        Box::new(FailureMargin { env: Some(env), bonus, weight })
    }
}

/// A legacy report's search for one Zero-One row: the one configuration of its settings.
pub(super) fn legacy_config(
    plan: &Plan,
    legacy: &Legacy,
    job: &Job,
    seed: u64,
    threat: Threat,
    tau: usize,
    search: SearchKind,
) -> (AttackConfig, Box<dyn Metric>) {
    let st = &plan.settings;
    let eps = adversary::paper_eps(job.env);
    let cfg = AttackConfig {
        threat,
        eps,
        tau,
        budget: st.budget,
        optimizer: legacy.optimizer,
        batch: st.batch.unwrap_or(2),
        // The legacy records were made with the first CEM; resuming one must not mix.
        tuning: adversary::optim::Tuning { cem: adversary::optim::CemSettings::FIRST, ..Default::default() },
        warm: adversary::search::WarmStart::None,
        lookahead: 0,
        continuation: 0,
        search,
        pgd: Pgd {
            mode: legacy.pgd,
            iterations: st.pgd_iters.unwrap_or(2),
            step: st.pgd_step_eps.unwrap_or(1.0) * eps,
            start: PgdStart::Zero,
        },
        integration: crate::strongest::integration(job.protocol, threat),
        seed,
        steps: st.steps,
        threads: plan.threads,
        // The authors' search had no time prior and their own cost function.
        prior: if job.protocol == Protocol::Paper { TimePrior::None } else { legacy.time_prior },
        protocol: job.protocol,
        robust: None,
        restart: 0,
        time_amplitude: 1.0,
    };
    let metric: Box<dyn Metric> =
        if job.protocol == Protocol::Paper { Box::new(Reward) } else { legacy_objective(job.env, st) };
    (cfg, metric)
}
