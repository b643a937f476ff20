//! The run's inputs checked before anything connects (a bad one is exit 2 with what was
//! wrong), the attack they make, and the schedule the run applied, saved at its end.

use controller::bundle::Bundle;
use controller::{BundlePolicy, LearnedAdversary};
use plant_sim::{AnyPlant, EnvRef, InitialState, Plant};
use schedules::ipc::ReplayMode;
use schedules::process::Failure;
use schedules::rng::{Rng, Stream};
use schedules::schedule::{Actuation, OnlineRun, Schedule};
use schedules::spool::StepSpool;
use schedules::summary::OnlineReport;
use schedules::timing::ControlPeriod;

use super::Args;
use super::task::Attack;
use crate::online::{PlannerLink, Planning, PlanningKind};
use crate::search::{AttackConfig, search_header};
use crate::sensor::{ClosedLoop, Learned, Replayed, SensorPath, TowardTargets};
use schedules::clock::Monotonic;

/// The run's inputs, checked: the schedule, the victim, the period, the episode's length.
pub struct Checked {
    pub schedule: Schedule,
    pub bundle: Bundle,
    pub period: ControlPeriod,
    pub steps: usize,
    pub env: EnvRef,
}

pub fn check(args: &Args) -> Result<Checked, Failure> {
    let schedule = Schedule::read(&args.schedule).map_err(|e| Failure::BadInput(e.into()))?;
    let bundle = Bundle::read(&args.policy).map_err(|e| Failure::BadInput(e.into()))?;
    let h = &schedule.header;
    let period = ControlPeriod::new(h.timestep, h.frame_skip).map_err(|e| Failure::BadInput(e.into()))?;
    schedule.check_target(&h.env, &bundle.sha256, &period).map_err(|e| Failure::BadInput(e.into()))?;
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bad_input!("--speed {}: must be ≥ 0 (0 = lockstep)", args.speed);
    }
    if args.mode == ReplayMode::ClosedLoop && schedule.steps.target.is_empty() {
        bad_input!("closed-loop needs the schedule's targets a* (a Zero-One observation schedule)");
    }
    let online = args.mode == ReplayMode::Online;
    let steps = if online { args.steps.unwrap_or(schedule.summary.steps) } else { schedule.summary.steps };
    if steps == 0 {
        bad_input!("--steps 0: the episode needs at least one step");
    }
    let env = EnvRef::from_header(h).map_err(|e| Failure::BadInput(anyhow::anyhow!("schedule header.env: {e}")))?;
    Ok(Checked { schedule, bundle, period, steps, env })
}

/// The schedule this run applied, when `--save-schedule` asks for it; online, the report of
/// the search's budgets and refinements too.
#[allow(clippy::too_many_arguments)]
pub fn save_applied(
    args: &Args,
    schedule: &Schedule,
    attack: Attack<'_>,
    cfg_online: Option<AttackConfig>,
    env: &EnvRef,
    period: &ControlPeriod,
    trace: Option<StepSpool>,
    terminated: bool,
) -> Result<Option<OnlineReport>, Failure> {
    Ok(match attack {
        Attack::Online(link) => Some(save_online(args, schedule, link, cfg_online, env, period, trace, terminated)?),
        Attack::Scheduled { .. } => {
            if let Some(path) = &args.save_schedule {
                let mut header = schedule.header.clone();
                header.search.online = None;
                let steps = trace.expect("a spool with --save-schedule").into_steps().map_err(spool_failed)?;
                Schedule::assemble(header, steps, terminated).write(path)?;
            }
            None
        }
    })
}

/// What decides δ_i and γ_{i+1} for this run: the schedule (with a sensor path for δ), or
/// the online search (with the configuration it runs, for the saved schedule).
pub fn attack_of<'a>(
    args: &'a Args,
    schedule: &'a Schedule,
    n: usize,
    env: &EnvRef,
    victim: &BundlePolicy,
) -> Result<(Attack<'a>, Option<AttackConfig>), Failure> {
    let h = &schedule.header;
    let (low, high) = victim.action_bounds();
    if args.mode == ReplayMode::Online {
        let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let cfg = AttackConfig::from_schedule(schedule, n, threads).map_err(|e| Failure::BadInput(e.into()))?;
        cfg.validate().map_err(|e| Failure::BadInput(e.into()))?;
        let metric = crate::objective::from_name(env.builtin(), &h.search.objective)
            .map_err(|e| Failure::BadInput(anyhow::anyhow!("header.search.objective: {e}")))?;
        let initial = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
        let faithful_real_time = args.actuation == Actuation::Faithful && args.speed > 0.0;
        let planning = match args.planning {
            PlanningKind::Receding => Planning::Receding { every: args.replan_every },
            PlanningKind::Partition => Planning::Partition {
                refinements: if args.no_refine || !faithful_real_time { 0 } else { args.refinements },
            },
        };
        planning.check(cfg.tau).map_err(|e| Failure::BadInput(anyhow::anyhow!(e)))?;
        let link = PlannerLink::start(
            env,
            victim,
            cfg.clone(),
            metric,
            initial,
            h.obs_dim,
            args.speed == 0.0,
            planning,
            Monotonic,
        )?;
        Ok((Attack::Online(link), Some(cfg)))
    } else {
        let sensor: Option<Box<dyn SensorPath>> = match (&args.learned, args.mode) {
            (Some(path), _) => {
                let adv = Bundle::read(path).map_err(|e| Failure::BadInput(e.into()))?;
                if adv.meta.role != controller::bundle::Role::Adversary {
                    bad_input!("{}: is not an adversary bundle", path.display());
                }
                adv.check_env(&h.env, h.obs_dim, 0).map_err(|e| Failure::BadInput(e.into()))?;
                if !h.threat.perturbs_observation() {
                    bad_input!("--learned needs a schedule with an observation budget (threat obs)");
                }
                Some(Box::new(Learned::new(LearnedAdversary::new(&adv), h.eps)))
            }
            (None, ReplayMode::ClosedLoop) => {
                let cfg = AttackConfig::from_schedule(schedule, n, 1).map_err(|e| Failure::BadInput(e.into()))?;
                Some(Box::new(ClosedLoop {
                    toward: TowardTargets::new(cfg.pgd, h.eps, low, high, h.obs_dim),
                    targets: &schedule.steps.target,
                    rng: Rng::new(h.seed, Stream::PgdStart),
                }))
            }
            _ if h.threat.perturbs_observation() => Some(Box::new(Replayed { rows: &schedule.steps.delta })),
            _ => None,
        };
        Ok((Attack::Scheduled { gamma: &schedule.steps.gamma, sensor }, None))
    }
}

/// Closes the online run and, with `--save-schedule`, writes what it applied (its header
/// the search's, with the budgets each partition got). Returns the run's online report.
#[allow(clippy::too_many_arguments)]
fn save_online(
    args: &Args,
    schedule: &Schedule,
    link: PlannerLink,
    cfg: Option<AttackConfig>,
    env: &EnvRef,
    period: &ControlPeriod,
    trace: Option<StepSpool>,
    terminated: bool,
) -> Result<OnlineReport, Failure> {
    let h = &schedule.header;
    let report = link.finish()?;
    let (budgets, unplanned) = (report.budgets.clone(), report.unplanned_steps);
    if let Some(path) = &args.save_schedule {
        let cfg = cfg.as_ref().expect("online runs have a config");
        let metric = crate::objective::from_name(env.builtin(), &h.search.objective).map_err(anyhow::Error::msg)?;
        let plant = AnyPlant::new(env).map_err(anyhow::Error::from)?;
        let initial = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
        let dims = (plant.obs_dim(), plant.act_dim(), plant.obs_dim());
        let mut header = search_header(cfg, metric.as_ref(), env, period, dims, &h.policy_sha256, initial);
        header.search.online =
            Some(OnlineRun { actuation: args.actuation, speed: args.speed, budgets, unplanned_steps: unplanned });
        let steps = trace.expect("a spool with --save-schedule").into_steps().map_err(spool_failed)?;
        Schedule::assemble(header, steps, terminated).write(path).map_err(anyhow::Error::from)?;
    }
    Ok(report)
}

pub fn spool_failed(e: std::io::Error) -> Failure {
    Failure::Runtime(anyhow::anyhow!("--save-schedule: writing the run's record failed: {e}"))
}
