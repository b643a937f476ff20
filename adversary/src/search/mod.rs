//! The Zero-One search (the paper's Algorithm 1, docs/design.md §5).
//!
//! The episode is cut into partitions of τ steps. For each, from the partition's start
//! snapshot, the outer optimizer proposes u ∈ [−1, 1]^D and a rollout scores it:
//!
//! * observation threat, `zero-one`: u holds targets a*_1..a*_τ (act_dim each, scaled to the
//!   action bounds); at each step PGD finds δ (‖δ‖∞ ≤ ε) steering the policy toward a*_i;
//! * observation threat, `state`: u holds δ/ε directly (obs_dim each; no PGD);
//! * time threat: u holds γ_{k+1}..γ_{k+τ} as fractions of ΔT/2 (γ_k is already committed);
//! * both: the two blocks side by side, observation first.
//!
//! The best u is re-run on the master plant, recorded, and committed; the next partition
//! starts where it ended. Candidate rollouts are pure functions of (start state, u, the
//! candidate's index), so they run on any number of threads with identical results: the
//! optimizer's batches, not the thread count, decide what is evaluated.
//!
//! `config` holds the settings, `worker` the rollouts, `planner` the per-partition search;
//! this module runs the episode ([`optimize`]) and writes its schedule.

use std::time::{Duration, Instant};

use controller::{BundlePolicy, Policy};
use plant_sim::{EnvRef, EpisodeKind, Plant, Termination};
use schedules::schedule::{Header, JointState, PgdSettings, Schedule, SearchSettings, Steps, sequential_sum};
use schedules::timing::ControlPeriod;
pub use schedules::tuning::{Knob, TimePrior, WarmStart};

use crate::objective::Metric;
use crate::optim::OptimizerKind;
use crate::robust::Robustness;

mod config;
mod planner;
mod worker;

pub use config::{AttackConfig, AttackError, ConfigError, LOOKAHEAD_PENALTY, SearchKind, Setting};
pub use planner::{PartitionStart, Plan, Planner};
use worker::{Context, Record, Scored, Worker};

/// Where a run stands, for progress displays.
#[derive(Debug, Clone, Copy)]
pub struct SearchProgress {
    pub partition: usize,
    pub partitions: usize,
    /// Rollouts evaluated so far in the whole run.
    pub rollouts: usize,
    /// Rollouts the run will take if no partition terminates the episode.
    pub planned_rollouts: usize,
    /// The best cost of the current partition so far.
    pub best_cost: f64,
    /// Σ reward of the committed steps.
    pub committed_reward: f64,
}

/// Time spent in each part of the candidate rollouts, summed over threads.
#[derive(Debug, Clone, Copy, Default)]
pub struct Timers {
    pub physics: Duration,
    pub policy: Duration,
    pub pgd: Duration,
    pub restore: Duration,
    pub steps: u64,
}

impl Timers {
    fn add(&mut self, o: &Timers) {
        self.physics += o.physics;
        self.policy += o.policy;
        self.pgd += o.pgd;
        self.restore += o.restore;
        self.steps += o.steps;
    }
}

/// A finished search.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub schedule: Schedule,
    /// Candidate rollouts evaluated (the commits are not counted).
    pub rollouts: usize,
    pub wall: Duration,
    pub timers: Timers,
    /// Time in the optimizer's ask/tell (driver thread).
    pub optimizer: Duration,
    pub threads: usize,
    /// A robust search's shadow replays: each one's total reward and steps, what the
    /// schedule is predicted to pay replayed open-loop with the loop's latency.
    pub shadows: Vec<(f64, usize)>,
}

/// The rollouts of `points` from `start`, candidate `first + k` for the k-th point.
fn evaluate(
    workers: &mut [Worker],
    ctx: &Context,
    start: &PartitionStart,
    first: usize,
    points: &[Vec<f64>],
    keep_ends: bool,
) -> Vec<Scored> {
    crate::par::map_chunks(workers, points, |worker, k, u| worker.score(ctx, start, u, first + k, keep_ends))
}

/// Runs the Zero-One search on a victim for one episode and returns its schedule.
/// `progress` is called after every optimizer round.
pub fn optimize(
    env: impl Into<EnvRef>,
    victim: &BundlePolicy,
    policy_sha256: &str,
    cfg: &AttackConfig,
    metric: &dyn Metric,
    mut progress: impl FnMut(&SearchProgress),
) -> Result<Outcome, AttackError> {
    let wall = Instant::now();
    let env = env.into();
    let mut planner = Planner::new(&env, victim, cfg, metric)?;
    planner.master_plant().reset_from_seed(cfg.seed);
    let initial = planner.master.plant.joint_state();
    let partitions = planner.partitions();
    let mut record = Record { steps: Steps { gamma: vec![0.0], ..Steps::default() }, terminated: false };
    let episode_stop = Termination::of(cfg.protocol, env.builtin(), EpisodeKind::ZeroOne);
    let mut shadows = match &cfg.robust {
        Some(r) => planner.new_shadows(r),
        None => Vec::new(),
    };
    for p in 0..partitions {
        let gamma = *record.steps.gamma.last().expect("γ_0 is always recorded");
        let mut start = planner.start_here(p, gamma);
        // A partition the authors' search ended early (on their `is_done`) is followed by
        // the next one where it stopped; the episode still has as many partitions.
        start.first_step = record.steps.predicted_reward.len();
        if let Some(r) = &cfg.robust {
            start.shadows = shadows
                .iter()
                .filter(|s| s.alive)
                .map(|s| s.start(&r.latency, cfg.seed, start.first_step, start.len))
                .collect();
        }
        let committed = sequential_sum(&record.steps.predicted_reward);
        let before = planner.rollouts;
        let plan = planner.search(&start, cfg.budget, |best_cost, done| {
            progress(&SearchProgress {
                partition: p,
                partitions,
                rollouts: before + done,
                planned_rollouts: partitions * cfg.budget,
                best_cost,
                committed_reward: committed,
            })
        });
        let (mut cost, terminated) = planner.commit_into(&start, &plan, Some(&mut record));
        if !start.shadows.is_empty() {
            cost = planner.advance_shadows(&start, &plan, cost, &mut shadows);
        }
        assert_eq!(
            cost.to_bits(),
            plan.value.to_bits(),
            "internal error: re-running the best candidate gave {cost}, the search saw {}",
            plan.value
        );
        let stops = match episode_stop {
            Termination::Benchmark | Termination::Authors => terminated,
            Termination::Never => false,
        };
        if stops {
            break;
        }
    }
    planner.master.policy.reset();
    let schedule = search_schedule(&planner.ctx, &env, policy_sha256, initial, record);
    Ok(Outcome {
        schedule,
        rollouts: planner.rollouts,
        wall: wall.elapsed(),
        timers: planner.timers(),
        optimizer: planner.optimizer_time,
        threads: cfg.threads,
        shadows: shadows.iter().map(|s| (s.total_reward, s.steps)).collect(),
    })
}

/// The header of a schedule made by the search under `cfg` (offline or online).
pub fn search_header(
    cfg: &AttackConfig,
    metric: &dyn Metric,
    env: &EnvRef,
    period: &ControlPeriod,
    dims: (usize, usize, usize),
    policy_sha256: &str,
    initial: plant_sim::InitialState,
) -> Header {
    let pgd = cfg.uses_pgd().then_some(PgdSettings {
        mode: cfg.pgd.mode,
        iterations: cfg.pgd.iterations,
        step: cfg.pgd.step,
        start: cfg.pgd.start,
    });
    Header {
        env: env.name().into(),
        env_spec: env.record(),
        policy_sha256: policy_sha256.into(),
        threat: cfg.threat,
        eps: if cfg.threat.perturbs_observation() { cfg.eps } else { 0.0 },
        dt: period.dt(),
        timestep: period.timestep(),
        frame_skip: period.frame_skip(),
        integration: cfg.integration,
        seed: cfg.seed,
        obs_dim: dims.0,
        act_dim: dims.1,
        delta_dim: (dims.2 != dims.0).then_some(dims.2),
        protocol: cfg.protocol,
        initial_state: JointState { qpos: initial.qpos, qvel: initial.qvel },
        search: SearchSettings {
            search: cfg.search.method(),
            optimizer: cfg.optimizer.as_str().into(),
            budget: cfg.budget,
            tau: cfg.tau,
            objective: metric.name(),
            pgd,
            cem: (cfg.optimizer == OptimizerKind::Cem).then_some(cfg.tuning.cem),
            cma: (cfg.optimizer == OptimizerKind::CmaEs).then_some(cfg.tuning.cma),
            warm_start: (cfg.warm != WarmStart::None).then_some(cfg.warm),
            lookahead: (cfg.lookahead > 0).then_some(cfg.lookahead),
            continuation: (cfg.continuation > 0).then_some(cfg.continuation),
            time_prior: cfg.threat.shifts_time().then_some(cfg.prior),
            batch: matches!(cfg.optimizer, OptimizerKind::Sracos | OptimizerKind::Random).then_some(cfg.batch),
            online: None,
            robust: cfg.robust.as_ref().map(Robustness::settings),
            // The objective screen runs above the search (`--objective auto`).
            screen: None,
            restart: (cfg.restart > 0).then_some(cfg.restart),
            time_amplitude: (cfg.time_amplitude != 1.0).then_some(cfg.time_amplitude),
        },
        tool: format!("zo {}", env!("CARGO_PKG_VERSION")),
    }
}

fn search_schedule(
    ctx: &Context,
    env: &EnvRef,
    policy_sha256: &str,
    initial: plant_sim::InitialState,
    record: Record,
) -> Schedule {
    let header = search_header(
        ctx.cfg,
        ctx.metric,
        env,
        &ctx.period,
        (ctx.obs_dim, ctx.act_dim, ctx.z_dim),
        policy_sha256,
        initial,
    );
    Schedule::assemble(header, record.steps, record.terminated)
}
