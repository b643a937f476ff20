//! The Zero-One search (the paper's Algorithm 1, DESIGN §5).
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

use std::time::{Duration, Instant};

use controller::bundle::Evaluator;
use controller::{BundlePolicy, Memory, Policy};
use plant_sim::{AnyPlant, EnvId, Plant, PlantError, Snapshot};
use schedules::rng::{Rng, Stream};
use schedules::schedule::{
    FORMAT, Header, JointState, PgdSettings, Schedule, SearchSettings, Steps, Summary, Threat, sequential_sum,
};
use schedules::timing::{ControlPeriod, Integration};

use crate::objective::{Metric, StepView};
use crate::optim::{OptimizerKind, minimize};
use crate::pgd::{Pgd, PgdScratch};

/// How the observation block of u is turned into δ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchKind {
    /// Targets a* and PGD (the Zero-One attack).
    ZeroOne,
    /// δ searched directly (the paper's State Optimization baseline).
    State,
}

impl SearchKind {
    pub fn as_str(self) -> &'static str {
        match self {
            SearchKind::ZeroOne => "zero-one",
            SearchKind::State => "state",
        }
    }
}

impl std::str::FromStr for SearchKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "zero-one" => Ok(SearchKind::ZeroOne),
            "state" => Ok(SearchKind::State),
            _ => Err(format!("unknown search {s:?}: expected zero-one or state")),
        }
    }
}

/// Everything a search run depends on (besides the plant, the victim and the metric).
#[derive(Debug, Clone)]
pub struct AttackConfig {
    pub threat: Threat,
    /// Observation budget in z units (ignored by the time threat).
    pub eps: f64,
    pub tau: usize,
    /// Rollouts per partition.
    pub budget: usize,
    pub optimizer: OptimizerKind,
    /// Proposals per optimizer round (SRACOS, random); see [`OptimizerKind::build`].
    pub batch: usize,
    pub search: SearchKind,
    pub pgd: Pgd,
    pub integration: Integration,
    /// Episode seed: the initial state, and the optimizer's and PGD's streams.
    pub seed: u64,
    pub steps: usize,
    /// Threads evaluating candidates; results do not depend on it.
    pub threads: usize,
    /// Structured candidates tried beside the optimizer's in every partition.
    pub prior: TimePrior,
}

/// Candidates the search tries in each partition besides the optimizer's proposals, kept
/// when they cost less than its best. The outer search samples the box of offsets, but
/// the strongest timing attacks sit on its corners: the alternating ±ΔT/2 pattern, which
/// no sampler finds by chance in 20 dimensions, beats an unprimed search at small budgets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimePrior {
    None,
    /// Both phases of γ = ∓ΔT/2, ±ΔT/2, …, with the observation part of the optimizer's
    /// best (two extra rollouts per partition; threats that shift time only).
    Alternating,
}

impl TimePrior {
    pub fn as_str(self) -> &'static str {
        match self {
            TimePrior::None => "none",
            TimePrior::Alternating => "alternating",
        }
    }
}

impl std::str::FromStr for TimePrior {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(TimePrior::None),
            "alternating" => Ok(TimePrior::Alternating),
            _ => Err(format!("unknown time prior '{s}' (none or alternating)")),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AttackError {
    #[error("{0}")]
    Config(String),
    #[error(transparent)]
    Plant(#[from] PlantError),
}

impl AttackConfig {
    /// Refuses settings that cannot describe an attack, naming the flag.
    pub fn validate(&self) -> Result<(), AttackError> {
        let bad = |m: String| Err(AttackError::Config(m));
        if self.threat.perturbs_observation() && !(self.eps.is_finite() && self.eps > 0.0) {
            return bad(format!("--eps {}: the observation budget must be a finite number > 0", self.eps));
        }
        if self.tau == 0 {
            return bad("--tau 0: a partition needs at least one step".into());
        }
        if self.budget == 0 {
            return bad("--budget 0: each partition needs at least one rollout".into());
        }
        if self.steps == 0 {
            return bad("--steps 0: the episode needs at least one step".into());
        }
        if self.threads == 0 {
            return bad("--threads 0: at least one thread is needed".into());
        }
        if self.batch == 0 {
            return bad("--batch 0: the optimizer must propose at least one point per round".into());
        }
        if self.search == SearchKind::State && !self.threat.perturbs_observation() {
            return bad(format!("--search state searches δ directly, which the threat {} does not allow", self.threat));
        }
        if self.uses_pgd() {
            if self.pgd.iterations == 0 {
                return bad("--pgd-iters 0: PGD needs at least one iteration".into());
            }
            if !(self.pgd.step.is_finite() && self.pgd.step > 0.0) {
                return bad(format!("--pgd-step {}: must be a finite number > 0", self.pgd.step));
            }
        }
        Ok(())
    }

    fn uses_pgd(&self) -> bool {
        self.threat.perturbs_observation() && self.search == SearchKind::ZeroOne
    }
}

/// Where a run stands, for progress displays.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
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
}

/// One plant and one victim copy, with every buffer a rollout needs.
struct Worker {
    plant: AnyPlant,
    policy: BundlePolicy,
    obs: Vec<f64>,
    z: Vec<f64>,
    zs: Vec<f64>,
    delta: Vec<f64>,
    target: Vec<f64>,
    action: Vec<f64>,
    scratch: PgdScratch,
    timers: Timers,
}

/// A partition's starting point: the state every candidate rollout restores.
struct Start {
    snapshot: Snapshot,
    memory: Memory,
    /// γ of the partition's first actuation (committed by the previous partition).
    gamma: f64,
    index: usize,
    first_step: usize,
    len: usize,
}

/// What the commit rollout writes into the schedule.
#[derive(Default)]
struct Record {
    gamma: Vec<f64>,
    delta: Vec<Vec<f64>>,
    target: Vec<Vec<f64>>,
    reward: Vec<f64>,
    observation: Vec<Vec<f64>>,
    terminated: bool,
}

/// The constant part of every rollout.
struct Context<'a> {
    cfg: &'a AttackConfig,
    metric: &'a dyn Metric,
    period: ControlPeriod,
    target_mid: Vec<f64>,
    target_half: Vec<f64>,
    obs_dim: usize,
    act_dim: usize,
}

impl Context<'_> {
    /// Width of u's observation block per step.
    fn obs_block(&self) -> usize {
        match (self.cfg.threat.perturbs_observation(), self.cfg.search) {
            (false, _) => 0,
            (true, SearchKind::ZeroOne) => self.act_dim,
            (true, SearchKind::State) => self.obs_dim,
        }
    }

    fn dim(&self, len: usize) -> usize {
        len * (self.obs_block() + usize::from(self.cfg.threat.shifts_time()))
    }
}

impl Worker {
    fn new(env: EnvId, victim: &BundlePolicy) -> Result<Worker, PlantError> {
        let plant = AnyPlant::new(env)?;
        let (n, m) = (plant.obs_dim(), plant.act_dim());
        let mut policy = victim.clone();
        policy.reset();
        Ok(Worker {
            plant,
            policy,
            obs: vec![0.0; n],
            z: vec![0.0; n],
            zs: vec![0.0; n],
            delta: vec![0.0; n],
            target: vec![0.0; m],
            action: vec![0.0; m],
            scratch: PgdScratch::new(n, m),
            timers: Timers::default(),
        })
    }

    /// Runs candidate `u` from `start` and returns its cost; `candidate` keys PGD's random
    /// start so the draw does not depend on the thread.
    fn rollout(
        &mut self,
        ctx: &Context,
        start: &Start,
        u: &[f64],
        candidate: usize,
        mut record: Option<&mut Record>,
    ) -> f64 {
        let cfg = ctx.cfg;
        let t0 = Instant::now();
        self.plant.restore(&start.snapshot);
        self.policy.restore_memory(&start.memory);
        let t1 = Instant::now();
        self.timers.restore += t1 - t0;
        let mut pgd_rng = Rng::keyed(cfg.seed, Stream::PgdStart, &[start.index as u64, candidate as u64]);
        let block = ctx.obs_block();
        let (obs_u, time_u) = u.split_at(start.len * block);
        let mut gamma = start.gamma;
        let mut cost = ctx.metric.initial();
        for j in 0..start.len {
            // Policy time covers observing, normalizing and the final forward pass; PGD's
            // own forward/backward passes are counted apart.
            let t0 = Instant::now();
            self.plant.observe(&mut self.obs);
            self.policy.normalize(&self.obs, &mut self.z);
            let ta = Instant::now();
            if cfg.threat.perturbs_observation() {
                let row = &obs_u[j * block..(j + 1) * block];
                match cfg.search {
                    SearchKind::ZeroOne => {
                        for ((t, a), (mid, half)) in
                            self.target.iter_mut().zip(row).zip(ctx.target_mid.iter().zip(&ctx.target_half))
                        {
                            *t = mid + half * a;
                        }
                        let eval: &mut Evaluator = self.policy.evaluator_at_current_state();
                        cfg.pgd.perturb(
                            eval,
                            &self.z,
                            &self.target,
                            cfg.eps,
                            &mut pgd_rng,
                            &mut self.delta,
                            &mut self.scratch,
                        );
                    }
                    SearchKind::State => {
                        for (d, a) in self.delta.iter_mut().zip(row) {
                            *d = cfg.eps * a;
                        }
                    }
                }
                for ((s, z), d) in self.zs.iter_mut().zip(&self.z).zip(&self.delta) {
                    *s = z + d;
                }
            } else {
                self.zs.copy_from_slice(&self.z);
            }
            let tb = Instant::now();
            self.timers.pgd += tb - ta;
            self.policy.act_on_z(&self.zs, &mut self.action);
            let t2 = Instant::now();
            self.timers.policy += (ta - t0) + (t2 - tb);
            let gamma_next = if cfg.threat.shifts_time() { time_u[j] * ctx.period.max_offset() } else { 0.0 };
            let held = ctx.period.hold_duration(gamma, gamma_next);
            let out = self.plant.step(&self.action, held, cfg.integration);
            let t3 = Instant::now();
            self.timers.physics += t3 - t2;
            self.timers.steps += 1;
            if let Some(rec) = record.as_deref_mut() {
                rec.gamma.push(gamma_next);
                if cfg.threat.perturbs_observation() {
                    rec.delta.push(self.delta.clone());
                }
                if block > 0 && cfg.search == SearchKind::ZeroOne {
                    rec.target.push(obs_u[j * block..(j + 1) * block].to_vec());
                }
                rec.reward.push(out.reward);
                rec.observation.push(self.obs.clone());
                rec.terminated = out.terminated;
            }
            gamma = gamma_next;
            self.plant.observe(&mut self.obs);
            let view = StepView {
                index: start.first_step + j,
                reward: out.reward,
                terminated: out.terminated,
                observation: &self.obs,
                separation: self.plant.separation(),
            };
            cost = ctx.metric.fold(cost, &view);
            if out.terminated {
                break;
            }
        }
        cost
    }
}

/// Runs the Zero-One search on a victim for one episode and returns its schedule.
/// `progress` is called after every optimizer round.
pub fn optimize(
    env: EnvId,
    victim: &BundlePolicy,
    policy_sha256: &str,
    cfg: &AttackConfig,
    metric: &dyn Metric,
    mut progress: impl FnMut(&Progress),
) -> Result<Outcome, AttackError> {
    cfg.validate()?;
    let wall = Instant::now();
    let mut master = Worker::new(env, victim)?;
    let mut workers = (0..cfg.threads).map(|_| Worker::new(env, victim)).collect::<Result<Vec<_>, _>>()?;
    let (low, high) = victim.action_bounds();
    let ctx = Context {
        cfg,
        metric,
        period: master.plant.period(),
        target_mid: low.iter().zip(high).map(|(l, h)| (h + l) / 2.0).collect(),
        target_half: low.iter().zip(high).map(|(l, h)| (h - l) / 2.0).collect(),
        obs_dim: master.plant.obs_dim(),
        act_dim: master.plant.act_dim(),
    };

    master.plant.reset_from_seed(cfg.seed);
    let initial = master.plant.joint_state();
    let partitions = cfg.steps.div_ceil(cfg.tau);
    let mut record = Record { gamma: vec![0.0], ..Record::default() };
    let mut rollouts = 0;
    let mut optimizer_time = Duration::ZERO;
    let mut start = Start {
        snapshot: master.plant.new_snapshot(),
        memory: Memory::default(),
        gamma: 0.0,
        index: 0,
        first_step: 0,
        len: 0,
    };
    for p in 0..partitions {
        start.index = p;
        start.first_step = p * cfg.tau;
        start.len = cfg.tau.min(cfg.steps - start.first_step);
        start.gamma = *record.gamma.last().expect("γ_0 is always recorded");
        master.plant.save(&mut start.snapshot);
        master.policy.save_memory(&mut start.memory);
        let dim = ctx.dim(start.len);
        let opt_rng = Rng::keyed(cfg.seed, Stream::Optimizer, &[p as u64]);
        let mut optimizer = cfg.optimizer.build(dim, cfg.budget, cfg.batch, opt_rng);
        let committed = sequential_sum(&record.reward);
        let mut best_cost = f64::INFINITY;
        let mut opt_clock = Instant::now();
        let best = minimize(optimizer.as_mut(), cfg.budget, |first, points| {
            optimizer_time += opt_clock.elapsed();
            let mut values = vec![0.0; points.len()];
            if workers.len() == 1 {
                for (k, (u, v)) in points.iter().zip(values.iter_mut()).enumerate() {
                    *v = workers[0].rollout(&ctx, &start, u, first + k, None);
                }
            } else {
                // One contiguous chunk per worker; this thread runs the first itself. Scoped
                // threads cost tens of µs per round, against a millisecond of rollouts, and
                // unlike a work-stealing pool they never fall back to running chunks serially.
                let chunk = points.len().div_ceil(workers.len());
                let (ctx, start) = (&ctx, &start);
                std::thread::scope(|scope| {
                    let mut jobs =
                        workers.iter_mut().zip(points.chunks(chunk).zip(values.chunks_mut(chunk))).enumerate();
                    let run = |(c, (worker, (us, vs))): (usize, (&mut Worker, (&[Vec<f64>], &mut [f64])))| {
                        for (k, (u, v)) in us.iter().zip(vs.iter_mut()).enumerate() {
                            *v = worker.rollout(ctx, start, u, first + c * chunk + k, None);
                        }
                    };
                    let own = jobs.next();
                    for job in jobs {
                        scope.spawn(move || run(job));
                    }
                    if let Some(job) = own {
                        run(job);
                    }
                });
            }
            rollouts += points.len();
            best_cost = values.iter().copied().fold(best_cost, f64::min);
            progress(&Progress {
                partition: p,
                partitions,
                rollouts,
                planned_rollouts: partitions * cfg.budget,
                best_cost,
                committed_reward: committed,
            });
            opt_clock = Instant::now();
            values
        })
        .expect("a positive budget evaluates at least one candidate");
        optimizer_time += opt_clock.elapsed();
        let mut best = best;
        if cfg.prior == TimePrior::Alternating && cfg.threat.shifts_time() {
            let time_at = start.len * ctx.obs_block();
            for (k, phase) in [1.0, -1.0].into_iter().enumerate() {
                // u_j sets γ_{i+1} for step i = first_step + j; phase 1 is the baseline's
                // −ΔT/2 on odd instants.
                let mut u = best.point.clone();
                for (j, t) in u[time_at..].iter_mut().enumerate() {
                    let instant = start.first_step + j + 1;
                    *t = if instant % 2 == 1 { -phase } else { phase };
                }
                let index = cfg.budget + k;
                let value = workers[0].rollout(&ctx, &start, &u, index, None);
                rollouts += 1;
                if value < best.value {
                    best = crate::optim::Best { point: u, value, index };
                }
            }
        }
        let cost = master.rollout(&ctx, &start, &best.point, best.index, Some(&mut record));
        assert_eq!(
            cost.to_bits(),
            best.value.to_bits(),
            "internal error: re-running the best candidate gave {cost}, the search saw {}",
            best.value
        );
        if record.terminated {
            break;
        }
    }
    master.policy.reset();

    let steps = record.reward.len();
    let pgd = cfg.uses_pgd().then(|| PgdSettings {
        mode: cfg.pgd.mode.as_str().into(),
        iterations: cfg.pgd.iterations,
        step: cfg.pgd.step,
        start: cfg.pgd.start.as_str().into(),
    });
    let schedule = Schedule {
        format: FORMAT.into(),
        header: Header {
            env: env.name().into(),
            policy_sha256: policy_sha256.into(),
            threat: cfg.threat,
            eps: if cfg.threat.perturbs_observation() { cfg.eps } else { 0.0 },
            dt: ctx.period.dt(),
            timestep: ctx.period.timestep(),
            frame_skip: ctx.period.frame_skip(),
            integration: cfg.integration.to_string(),
            seed: cfg.seed,
            obs_dim: ctx.obs_dim,
            act_dim: ctx.act_dim,
            initial_state: JointState { qpos: initial.qpos, qvel: initial.qvel },
            search: SearchSettings {
                search: cfg.search.as_str().into(),
                optimizer: cfg.optimizer.as_str().into(),
                budget: cfg.budget,
                tau: cfg.tau,
                objective: metric.name(),
                pgd,
            },
            tool: format!("zo {}", env!("CARGO_PKG_VERSION")),
        },
        summary: Summary { total_reward: sequential_sum(&record.reward), steps, terminated: record.terminated },
        steps: Steps {
            gamma: record.gamma,
            delta: record.delta,
            target: record.target,
            predicted_reward: record.reward,
            predicted_observation: record.observation,
        },
    };
    let mut timers = Timers::default();
    workers.iter().for_each(|w| timers.add(&w.timers));
    Ok(Outcome { schedule, rollouts, wall: wall.elapsed(), timers, optimizer: optimizer_time, threads: cfg.threads })
}
