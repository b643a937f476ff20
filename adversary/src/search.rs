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

use controller::{BundlePolicy, Memory, Policy};
use plant_sim::{AnyPlant, EnvId, EnvRef, EpisodeKind, Plant, PlantError, Snapshot, Termination};
use schedules::protocol::{PAPER_PERIOD, Protocol};
use schedules::rng::{Rng, Stream};
use schedules::schedule::{
    Header, JointState, PgdSettings, Schedule, SearchMethod, SearchSettings, Steps, Threat, sequential_sum,
};
use schedules::timing::{ControlPeriod, Integration};
pub use schedules::tuning::{Knob, TimePrior, WarmStart};

use crate::authors::{AuthorsJudge, Verdict};
use crate::objective::{Metric, StepView};
use crate::optim::{CemSettings, OptimizerKind, Tuning, minimize};
use crate::pgd::Pgd;
use crate::robust::{Robustness, Shadow, ShadowStart};
use crate::sensor::{TowardTargets, apply};

schedules::named_enum! {
    /// How the observation block of u is turned into δ.
    "search", pub enum SearchKind {
        /// Targets a* and PGD (the Zero-One attack).
        ZeroOne = "zero-one",
        /// δ searched directly (the paper's State Optimization baseline).
        State = "state",
    }
}

impl SearchKind {
    /// How a schedule records it.
    pub fn method(self) -> SearchMethod {
        match self {
            SearchKind::ZeroOne => SearchMethod::ZeroOne,
            SearchKind::State => SearchMethod::State,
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
    /// CEM's and CMA-ES's tunables.
    pub tuning: Tuning,
    /// Where each partition's search starts.
    pub warm: WarmStart,
    /// Clean-policy steps a candidate must survive past its end before it may become the
    /// partition's best (0: none); one that ends flipped there (the authors' `is_done`) is
    /// told to the optimizer as [`LOOKAHEAD_PENALTY`] dearer. Our protocol only (the
    /// paper's has its own look-ahead).
    pub lookahead: usize,
    /// Clean-policy steps run past each candidate's partition (at most to the episode's
    /// end), whose reward is added to its cost until the plant's stop rule ends them: a
    /// candidate that leaves the victim falling within them is scored with its fall, which
    /// the partition alone cannot see (0: none). Our protocol only.
    pub continuation: usize,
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
    /// Ours (DESIGN §3) or the paper authors' (§3b: their timing, their `is_done`, their
    /// choice of best; the victim should then cover the network's whole input).
    pub protocol: Protocol,
    /// Score each candidate over shadow replays with the loop's latency (`None`: the
    /// nominal rollout alone, the offline-strongest schedule).
    pub robust: Option<Robustness>,
    /// Which independent search of the episode this is: 0 the search itself; k > 0 draws the
    /// optimizer's samples keyed by k too (the objective screen's restarts).
    pub restart: u32,
    /// The time threat's window as a fraction s ∈ (0, 1] of ±ΔT/2: γ within ±s·ΔT/2 (1: the
    /// whole window, the threat of the paper).
    pub time_amplitude: f64,
}

/// What a candidate whose look-ahead ends flipped costs on top of its own cost: more than
/// any partition's reward can differ by, so it is never kept while a candidate that stays
/// up exists.
pub const LOOKAHEAD_PENALTY: f64 = 1e4;

/// A setting of [`AttackConfig`], by its role (the command line maps each to its flag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setting {
    Eps,
    Tau,
    Budget,
    Steps,
    Threads,
    Batch,
    Search,
    Optimizer,
    PgdIterations,
    PgdStep,
    /// One of CEM's or CMA-ES's tunables.
    Tuning(Knob),
    WarmStart,
    Lookahead,
    Continuation,
    Integration,
    TimePrior,
    Env,
    Objective,
    Robust,
    RobustReplay,
    TimeAmplitude,
}

impl Setting {
    /// The setting in words, for messages that do not come through the command line.
    pub fn describe(self) -> &'static str {
        match self {
            Setting::Eps => "ε",
            Setting::Tau => "τ",
            Setting::Budget => "budget",
            Setting::Steps => "steps",
            Setting::Threads => "threads",
            Setting::Batch => "batch",
            Setting::Search => "search",
            Setting::Optimizer => "optimizer",
            Setting::PgdIterations => "PGD iterations",
            Setting::PgdStep => "PGD step",
            Setting::Tuning(knob) => match knob {
                Knob::CemGenerations => "CEM generations",
                Knob::CemMinPopulation => "CEM smallest population",
                Knob::CemElite => "CEM elite share",
                Knob::CemSmoothing => "CEM smoothing",
                Knob::CemStd => "CEM initial σ",
                Knob::CemMinStd => "CEM σ floor",
                Knob::CmaPopulation => "CMA-ES population",
                Knob::CmaSigma => "CMA-ES initial σ",
            },
            Setting::WarmStart => "warm start",
            Setting::Lookahead => "look-ahead",
            Setting::Continuation => "continuation",
            Setting::Integration => "integration",
            Setting::TimePrior => "time prior",
            Setting::Env => "env",
            Setting::Objective => "objective",
            Setting::Robust => "robust draws",
            Setting::RobustReplay => "robust replay",
            Setting::TimeAmplitude => "time amplitude",
        }
    }
}

/// Settings that cannot describe an attack: which one, its value, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{} = {value}: {reason}", setting.describe())]
pub struct ConfigError {
    pub setting: Setting,
    pub value: String,
    pub reason: String,
}

impl ConfigError {
    fn new(setting: Setting, value: impl std::fmt::Display, reason: impl Into<String>) -> ConfigError {
        ConfigError { setting, value: value.to_string(), reason: reason.into() }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AttackError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Plant(#[from] PlantError),
}

impl AttackConfig {
    /// The settings a search schedule was made with, for `steps` steps on `threads`
    /// threads. Refuses a schedule the search did not make.
    pub fn from_schedule(schedule: &Schedule, steps: usize, threads: usize) -> Result<AttackConfig, AttackError> {
        let h = &schedule.header;
        let search = match h.search.search {
            SearchMethod::ZeroOne => SearchKind::ZeroOne,
            SearchMethod::State => SearchKind::State,
            SearchMethod::Baseline => {
                let reason = "a baseline's episode, not made by the search";
                return Err(ConfigError::new(Setting::Search, "baseline", reason).into());
            }
        };
        let optimizer: OptimizerKind = h
            .search
            .optimizer
            .parse()
            .map_err(|e: String| ConfigError::new(Setting::Optimizer, &h.search.optimizer, e))?;
        let integration = h.integration;
        let pgd = match &h.search.pgd {
            Some(p) => Pgd { mode: p.mode, iterations: p.iterations, step: p.step, start: p.start },
            None => Pgd {
                mode: crate::pgd::PgdMode::Directional,
                iterations: 1,
                step: h.eps.max(1e-9),
                start: crate::pgd::PgdStart::Zero,
            },
        };
        Ok(AttackConfig {
            threat: h.threat,
            eps: h.eps,
            tau: h.search.tau,
            budget: h.search.budget,
            optimizer,
            batch: h.search.batch.unwrap_or(2),
            tuning: Tuning { cem: h.search.cem.unwrap_or(CemSettings::FIRST), cma: h.search.cma.unwrap_or_default() },
            warm: h.search.warm_start.unwrap_or(WarmStart::None),
            lookahead: h.search.lookahead.unwrap_or(0),
            continuation: h.search.continuation.unwrap_or(0),
            search,
            pgd,
            integration,
            seed: h.seed,
            steps,
            threads,
            // Schedules made before the prior was recorded used these.
            prior: h.search.time_prior.unwrap_or(if h.protocol == Protocol::Paper {
                TimePrior::None
            } else {
                TimePrior::Alternating
            }),
            protocol: h.protocol,
            restart: h.search.restart.unwrap_or(0),
            time_amplitude: h.search.time_amplitude.unwrap_or(1.0),
            robust: match &h.search.robust {
                None => None,
                Some(r) => {
                    Some(Robustness::from_settings(r).map_err(|e| ConfigError::new(Setting::Robust, r.draws, e))?)
                }
            },
        })
    }

    /// Refuses settings that cannot describe an attack, naming the setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |setting, value: &dyn std::fmt::Display, reason: &str| Err(ConfigError::new(setting, value, reason));
        if self.threat.perturbs_observation() && !(self.eps.is_finite() && self.eps > 0.0) {
            return bad(Setting::Eps, &self.eps, "the observation budget must be a finite number > 0");
        }
        if self.tau == 0 {
            return bad(Setting::Tau, &0, "a partition needs at least one step");
        }
        if self.budget == 0 {
            return bad(Setting::Budget, &0, "each partition needs at least one rollout");
        }
        if self.steps == 0 {
            return bad(Setting::Steps, &0, "the episode needs at least one step");
        }
        if self.threads == 0 {
            return bad(Setting::Threads, &0, "at least one thread is needed");
        }
        if self.batch == 0 {
            return bad(Setting::Batch, &0, "the optimizer must propose at least one point per round");
        }
        if self.protocol == Protocol::Paper {
            if self.threat.shifts_time() && self.integration != Integration::Scaled {
                let why = "the paper protocol integrates every substep at the step's timestep (scaled)";
                return bad(Setting::Integration, &self.integration, why);
            }
            if self.prior != TimePrior::None {
                return bad(Setting::TimePrior, &self.prior, "the paper protocol's search has no time prior (none)");
            }
        }
        if let Err(e) = self.tuning.check() {
            return bad(Setting::Tuning(e.knob), &e.value, &e.reason);
        }
        if self.warm != WarmStart::None && !matches!(self.optimizer, OptimizerKind::Cem | OptimizerKind::CmaEs) {
            return bad(Setting::WarmStart, &self.warm, "only CEM and CMA-ES start from a given point");
        }
        if let Some(r) = &self.robust {
            if r.draws == 0 {
                return bad(Setting::Robust, &0, "a robust search needs at least one shadow replay");
            }
            if self.protocol == Protocol::Paper {
                return bad(Setting::Robust, &r.draws, "the paper protocol scores the nominal rollout alone");
            }
            if r.replay == crate::robust::ReplayMode::Online {
                return bad(Setting::RobustReplay, &r.replay, "shadows replay the schedule: open-loop or closed-loop");
            }
        }
        if !(self.time_amplitude > 0.0 && self.time_amplitude <= 1.0) {
            return bad(Setting::TimeAmplitude, &self.time_amplitude, "a fraction of ±ΔT/2, in (0, 1]");
        }
        if self.lookahead > 0 && self.protocol == Protocol::Paper {
            let why = "the paper protocol has its own look-ahead (τ steps, HalfCheetah and Ant)";
            return bad(Setting::Lookahead, &self.lookahead, why);
        }
        if self.continuation > 0 && self.protocol == Protocol::Paper {
            let why = "the paper protocol scores a candidate by its partition alone";
            return bad(Setting::Continuation, &self.continuation, why);
        }
        if self.search == SearchKind::State && !self.threat.perturbs_observation() {
            let why = format!("it searches δ directly, which the threat {} does not allow", self.threat);
            return bad(Setting::Search, &self.search, &why);
        }
        if self.uses_pgd() {
            if self.pgd.iterations == 0 {
                return bad(Setting::PgdIterations, &0, "PGD needs at least one iteration");
            }
            if !(self.pgd.step.is_finite() && self.pgd.step > 0.0) {
                return bad(Setting::PgdStep, &self.pgd.step, "must be a finite number > 0");
            }
        }
        Ok(())
    }

    /// The search in one line: optimizer and its tunables, inner attack, start, prior.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        let dims = match (self.threat.perturbs_observation(), self.search) {
            (true, SearchKind::State) => "δ searched directly".to_string(),
            (true, SearchKind::ZeroOne) => format!(
                "{} PGD ×{} (step {}, {} start)",
                self.pgd.mode, self.pgd.iterations, self.pgd.step, self.pgd.start
            ),
            (false, _) => "offsets only".to_string(),
        };
        match self.optimizer {
            OptimizerKind::Cem => {
                let c = &self.tuning.cem;
                let population = c.population(self.budget).min(self.budget);
                parts.push(format!(
                    "cem ({} generations of {population}, {} % elites, smoothing {}, σ {} floor {})",
                    self.budget.div_ceil(population),
                    c.elite_fraction * 100.0,
                    c.smoothing,
                    c.initial_std,
                    c.min_std
                ));
            }
            OptimizerKind::CmaEs => {
                let c = &self.tuning.cma;
                let lambda = c.population.map_or("default".to_string(), |p| p.to_string());
                parts.push(format!("cma-es (separable, λ {lambda}, σ {})", c.initial_sigma));
            }
            OptimizerKind::Sracos | OptimizerKind::Random => {
                parts.push(format!("{} (batch {})", self.optimizer, self.batch))
            }
        }
        parts.push(dims);
        if self.warm != WarmStart::None {
            parts.push(format!("warm start {}", self.warm));
        }
        if self.lookahead > 0 {
            parts.push(format!("{}-step upright look-ahead", self.lookahead));
        }
        if self.continuation > 0 {
            parts.push(format!("{}-step clean continuation", self.continuation));
        }
        if self.threat.shifts_time() {
            parts.push(format!("time prior {}", self.prior));
        }
        if let Some(r) = &self.robust {
            parts.push(format!("robust over {} {} shadow replays ({})", r.draws, r.replay, r.source));
        }
        parts.join(", ")
    }

    pub fn uses_pgd(&self) -> bool {
        self.threat.perturbs_observation() && self.search == SearchKind::ZeroOne
    }
}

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

/// One plant and one victim copy, with every buffer a rollout needs.
struct Worker {
    plant: AnyPlant,
    policy: BundlePolicy,
    obs: Vec<f64>,
    z: Vec<f64>,
    zs: Vec<f64>,
    delta: Vec<f64>,
    action: Vec<f64>,
    /// The action held before this step's (what a delayed actuation holds over).
    previous: Vec<f64>,
    toward: TowardTargets,
    timers: Timers,
    /// The last rollout ended the episode (by the protocol's rule for candidates).
    terminated: bool,
    /// The held duration of the last rollout's last step (the paper's look-ahead keeps
    /// stepping with it: their model kept the timestep the last step set).
    last_held: f64,
    /// δ of each step of the last nominal rollout, and how many steps it ran: what its
    /// shadow replays apply open-loop.
    deltas: Vec<Vec<f64>>,
    nominal_steps: usize,
    /// Σ reward of the last rollout's steps, and how many it ran.
    reward_sum: f64,
    ran: usize,
}

/// Where a candidate rollout ended, for the paper protocol's look-ahead.
#[derive(Debug, Clone)]
struct End {
    snapshot: Snapshot,
    memory: Memory,
    held: f64,
}

/// A partition's starting point: the state every candidate rollout restores.
#[derive(Debug, Clone)]
pub struct PartitionStart {
    pub snapshot: Snapshot,
    pub memory: Memory,
    /// γ of the partition's first actuation (committed by the previous partition).
    pub gamma: f64,
    pub index: usize,
    pub first_step: usize,
    pub len: usize,
    /// The action applied before the partition's first step.
    pub previous_action: Vec<f64>,
    /// Sim seconds each action takes to reach the plant (0: the benchmark's ideal
    /// actuation). The online planner sets the latency it measures on a faithful loop, so
    /// its rollouts model the plant they attack.
    pub actuation_delay: f64,
    /// A robust search's live shadow replays (empty: the nominal rollout alone).
    pub shadows: Vec<ShadowStart>,
}

/// The best candidate of one partition's search.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub point: Vec<f64>,
    pub value: f64,
    /// Its position in evaluation order (keys its PGD stream).
    pub index: usize,
    /// Rollouts the search evaluated (the budget, plus the prior's).
    pub rollouts: usize,
}

/// What the commit rollouts write into the schedule.
struct Record {
    steps: Steps,
    /// The last committed step ended the episode (by the protocol's rule).
    terminated: bool,
}

/// The constant part of every rollout.
struct Context<'a> {
    cfg: &'a AttackConfig,
    metric: &'a dyn Metric,
    period: ControlPeriod,
    obs_dim: usize,
    act_dim: usize,
    /// Width of δ (the victim's z: wider than obs_dim when it covers the padding).
    z_dim: usize,
    /// The built-in plant (`None`: a spec plant, which has no rule of the paper authors').
    env: Option<EnvId>,
    /// When a candidate rollout stops.
    stop: Termination,
}

impl Context<'_> {
    /// Width of u's observation block per step.
    fn obs_block(&self) -> usize {
        match (self.cfg.threat.perturbs_observation(), self.cfg.search) {
            (false, _) => 0,
            (true, SearchKind::ZeroOne) => self.act_dim,
            (true, SearchKind::State) => self.z_dim,
        }
    }

    fn dim(&self, len: usize) -> usize {
        len * (self.obs_block() + usize::from(self.cfg.threat.shifts_time()))
    }
}

impl Worker {
    fn new(env: &EnvRef, victim: &BundlePolicy, cfg: &AttackConfig) -> Result<Worker, PlantError> {
        let mut plant = AnyPlant::new(env)?;
        if cfg.protocol == Protocol::Paper && cfg.threat.shifts_time() {
            plant.set_timestep(PAPER_PERIOD)?;
        }
        let (n, m) = (victim.z_width(), plant.act_dim());
        let mut policy = victim.clone();
        policy.reset();
        let (low, high) = victim.action_bounds();
        Ok(Worker {
            obs: vec![0.0; plant.obs_dim()],
            plant,
            policy,
            z: vec![0.0; n],
            zs: vec![0.0; n],
            delta: vec![0.0; n],
            action: vec![0.0; m],
            previous: vec![0.0; m],
            toward: TowardTargets::new(cfg.pgd, cfg.eps, low, high, n),
            timers: Timers::default(),
            terminated: false,
            last_held: 0.0,
            deltas: vec![vec![0.0; n]; cfg.tau],
            nominal_steps: 0,
            reward_sum: 0.0,
            ran: 0,
        })
    }

    fn end(&mut self) -> End {
        let mut snapshot = self.plant.new_snapshot();
        self.plant.save(&mut snapshot);
        let mut memory = Memory::default();
        self.policy.save_memory(&mut memory);
        End { snapshot, memory, held: self.last_held }
    }

    /// The authors' look-ahead: `steps` clean-policy steps from `end`, each held as the
    /// candidate's last; whether any ends on their `is_done`.
    fn lookahead_done(&mut self, ctx: &Context, end: &End, steps: usize, held: f64) -> bool {
        self.plant.restore(&end.snapshot);
        self.policy.restore_memory(&end.memory);
        for _ in 0..steps {
            self.clean_step(ctx, held);
            if ctx.env.is_some_and(|env| plant_sim::authors_done(env, &self.obs)) {
                return true;
            }
        }
        false
    }

    /// One step of the unattacked victim from the plant's state, its action held `held`;
    /// `self.obs` is then the state it leads to.
    fn clean_step(&mut self, ctx: &Context, held: f64) -> plant_sim::StepOutcome {
        self.plant.observe(&mut self.obs);
        self.policy.normalize(&self.obs, &mut self.z);
        self.policy.act_on_z(&self.z, &mut self.action);
        let out = self.plant.step(&self.action, held, ctx.cfg.integration);
        self.plant.observe(&mut self.obs);
        out
    }

    /// The reward of [`AttackConfig::continuation`] clean-policy steps from where the last
    /// rollout of `start` ended (none if it stopped), each held one period; the plant is left
    /// where they end.
    fn continuation_reward(&mut self, ctx: &Context, start: &PartitionStart) -> f64 {
        let mut reward = 0.0;
        if self.terminated {
            return reward;
        }
        let remaining = ctx.cfg.steps.saturating_sub(start.first_step + self.ran);
        for _ in 0..ctx.cfg.continuation.min(remaining) {
            let out = self.clean_step(ctx, ctx.period.dt());
            reward += out.reward;
            if ctx.stop.stops(ctx.env, out.terminated, &self.obs) {
                break;
            }
        }
        reward
    }

    /// Runs candidate `u` from `start` and returns its cost; `candidate` keys PGD's random
    /// start so the draw does not depend on the thread. With `shadow`, replays the last
    /// nominal rollout's δ (and `u`'s γ) open-loop from the shadow's state, each action
    /// landing after the shadow's latency.
    fn rollout(
        &mut self,
        ctx: &Context,
        start: &PartitionStart,
        u: &[f64],
        candidate: usize,
        mut record: Option<&mut Record>,
        shadow: Option<&ShadowStart>,
    ) -> f64 {
        let cfg = ctx.cfg;
        let t0 = Instant::now();
        let (snapshot, memory, previous) = match shadow {
            Some(s) => (&s.snapshot, &s.memory, &s.previous_action),
            None => (&start.snapshot, &start.memory, &start.previous_action),
        };
        self.plant.restore(snapshot);
        self.policy.restore_memory(memory);
        self.previous.copy_from_slice(previous);
        let len = match shadow {
            Some(_) => self.nominal_steps,
            None => start.len,
        };
        let t1 = Instant::now();
        self.timers.restore += t1 - t0;
        let mut pgd_rng = Rng::keyed(cfg.seed, Stream::PgdStart, &[start.index as u64, candidate as u64]);
        let block = ctx.obs_block();
        let (obs_u, time_u) = u.split_at(start.len * block);
        let mut gamma = start.gamma;
        let mut cost = ctx.metric.initial();
        // An open-loop shadow applies the nominal rollout's δ; a closed-loop one runs PGD.
        let replays_delta =
            shadow.is_some() && cfg.robust.as_ref().is_some_and(|r| r.replay == crate::robust::ReplayMode::OpenLoop);
        self.terminated = false;
        self.reward_sum = 0.0;
        self.ran = 0;
        for j in 0..len {
            // Policy time covers observing, normalizing and the final forward pass; PGD's
            // own forward/backward passes are counted apart.
            let t0 = Instant::now();
            self.plant.observe(&mut self.obs);
            self.policy.normalize(&self.obs, &mut self.z);
            let ta = Instant::now();
            if cfg.threat.perturbs_observation() && replays_delta {
                apply(&self.z, &self.deltas[j], &mut self.zs);
            } else if cfg.threat.perturbs_observation() {
                let row = &obs_u[j * block..(j + 1) * block];
                match cfg.search {
                    SearchKind::ZeroOne => {
                        self.toward.steer(row, &self.z, &mut self.policy, &mut pgd_rng, &mut self.delta)
                    }
                    SearchKind::State => {
                        for (d, a) in self.delta.iter_mut().zip(row) {
                            *d = cfg.eps * a;
                        }
                    }
                }
                apply(&self.z, &self.delta, &mut self.zs);
                if shadow.is_none() && !start.shadows.is_empty() {
                    self.deltas[j].copy_from_slice(&self.delta);
                }
            } else {
                self.zs.copy_from_slice(&self.z);
            }
            let tb = Instant::now();
            self.timers.pgd += tb - ta;
            self.policy.act_on_z(&self.zs, &mut self.action);
            let t2 = Instant::now();
            self.timers.policy += (ta - t0) + (t2 - tb);
            // The paper protocol returns to the grid at the partition's last step.
            let pinned = cfg.protocol == Protocol::Paper && j + 1 == start.len;
            let gamma_next = if cfg.threat.shifts_time() && !pinned {
                time_u[j] * cfg.time_amplitude * ctx.period.max_offset()
            } else {
                0.0
            };
            let held = ctx.period.hold_duration(gamma, gamma_next);
            self.last_held = held;
            let delay = shadow.map_or(start.actuation_delay, |s| s.delays[j]);
            let out = if delay > 0.0 {
                // The loop's measured latency: the previous action acts until this one
                // arrives, as the faithful plant process applies it.
                let d1 = delay.min(held);
                let a = self.plant.step(&self.previous, d1, cfg.integration);
                let b = self.plant.step(&self.action, held - d1, cfg.integration);
                let reward = if held > 0.0 { (a.reward * d1 + b.reward * (held - d1)) / held } else { b.reward };
                plant_sim::StepOutcome { reward, terminated: a.terminated || b.terminated }
            } else {
                self.plant.step(&self.action, held, cfg.integration)
            };
            self.previous.copy_from_slice(&self.action);
            let t3 = Instant::now();
            self.timers.physics += t3 - t2;
            self.timers.steps += 1;
            if let Some(rec) = record.as_deref_mut() {
                let steps = &mut rec.steps;
                steps.gamma.push(gamma_next);
                if cfg.threat.perturbs_observation() {
                    steps.delta.push(self.delta.clone());
                }
                if block > 0 && cfg.search == SearchKind::ZeroOne {
                    steps.target.push(obs_u[j * block..(j + 1) * block].to_vec());
                }
                steps.predicted_reward.push(out.reward);
                steps.predicted_observation.push(self.obs.clone());
            }
            gamma = gamma_next;
            self.reward_sum += out.reward;
            self.ran = j + 1;
            self.plant.observe(&mut self.obs);
            let view = StepView {
                index: start.first_step + j,
                reward: out.reward,
                terminated: out.terminated,
                observation: &self.obs,
                separation: self.plant.separation(),
            };
            cost = ctx.metric.fold(cost, &view);
            let stopped = ctx.stop.stops(ctx.env, out.terminated, &self.obs);
            if let Some(rec) = record.as_deref_mut() {
                rec.terminated = stopped;
            }
            if shadow.is_none() {
                self.nominal_steps = j + 1;
            }
            let last = stopped || j + 1 == len;
            if last {
                cost = ctx.metric.finish(cost, &view);
            }
            if stopped {
                self.terminated = true;
                break;
            }
        }
        cost
    }
}

/// The search of one partition at a time, on its own plants: what [`optimize`] runs
/// offline and what the real-time adversary runs online, from the state it observes.
pub struct Planner<'a> {
    ctx: Context<'a>,
    env: EnvRef,
    master: Worker,
    workers: Vec<Worker>,
    /// Time in the optimizer's ask/tell (driver thread).
    pub optimizer_time: Duration,
    /// Candidate rollouts evaluated so far.
    pub rollouts: usize,
    /// The last partition's best point (the warm start of the next).
    last_point: Option<Vec<f64>>,
}

impl std::fmt::Debug for Planner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Planner").field("env", &self.env.name()).field("rollouts", &self.rollouts).finish()
    }
}

impl<'a> Planner<'a> {
    /// Validates `cfg` and builds one plant per thread (plus one for commits).
    pub fn new(
        env: impl Into<EnvRef>,
        victim: &BundlePolicy,
        cfg: &'a AttackConfig,
        metric: &'a dyn Metric,
    ) -> Result<Planner<'a>, AttackError> {
        let env = env.into();
        cfg.validate()?;
        if cfg.protocol == Protocol::Paper {
            if env.builtin().is_none_or(|e| e == EnvId::DubinsRejoin) {
                let why = "the paper protocol's 0.01 s integrator step applies to the built-in MuJoCo envs only";
                return Err(ConfigError::new(Setting::Env, env.name(), why).into());
            }
            if metric.name() != "reward" {
                let why = "the paper protocol scores candidates with the authors' cost function \
                           (the reward, −1000 for a fall on Hopper and Walker2d); use the plain reward";
                return Err(ConfigError::new(Setting::Objective, metric.name(), why).into());
            }
        }
        let master = Worker::new(&env, victim, cfg)?;
        let workers = (0..cfg.threads).map(|_| Worker::new(&env, victim, cfg)).collect::<Result<Vec<_>, _>>()?;
        let stop = match cfg.protocol {
            Protocol::Design => Termination::Benchmark,
            Protocol::Paper => Termination::Authors,
        };
        let ctx = Context {
            cfg,
            metric,
            period: master.plant.period(),
            obs_dim: master.plant.obs_dim(),
            act_dim: master.plant.act_dim(),
            z_dim: victim.z_width(),
            env: env.builtin(),
            stop,
        };
        Ok(Planner { ctx, env, master, workers, optimizer_time: Duration::ZERO, rollouts: 0, last_point: None })
    }

    /// The plant commits run on; a run starts by resetting it.
    pub fn master_plant(&mut self) -> &mut AnyPlant {
        &mut self.master.plant
    }

    /// Partition `index` starting where the master plant and its victim copy are now.
    pub fn start_here(&self, index: usize, gamma: f64) -> PartitionStart {
        let mut snapshot = self.master.plant.new_snapshot();
        self.master.plant.save(&mut snapshot);
        let mut memory = Memory::default();
        self.master.policy.save_memory(&mut memory);
        self.start_at(index, gamma, snapshot, memory)
    }

    /// Partition `index` starting from a state taken elsewhere (another process's plant).
    pub fn start_at(&self, index: usize, gamma: f64, snapshot: Snapshot, memory: Memory) -> PartitionStart {
        let first_step = index * self.ctx.cfg.tau;
        let len = self.ctx.cfg.tau.min(self.ctx.cfg.steps.saturating_sub(first_step));
        let previous_action = self.master.previous.clone();
        PartitionStart {
            snapshot,
            memory,
            gamma,
            index,
            first_step,
            len,
            previous_action,
            actuation_delay: 0.0,
            shadows: Vec::new(),
        }
    }

    /// An empty snapshot of this plant, to load a sent one into.
    pub fn new_snapshot(&self) -> Snapshot {
        self.master.plant.new_snapshot()
    }

    pub fn partitions(&self) -> usize {
        self.ctx.cfg.steps.div_ceil(self.ctx.cfg.tau)
    }

    /// Target u-row of step `j` of a plan (the Zero-One observation search only).
    pub fn target<'p>(&self, plan: &'p Plan, j: usize) -> Option<&'p [f64]> {
        let block = self.ctx.obs_block();
        (self.ctx.cfg.threat.perturbs_observation() && self.ctx.cfg.search == SearchKind::ZeroOne)
            .then(|| &plan.point[j * block..(j + 1) * block])
    }

    /// γ_{first+j+1}, the offset a plan sets after its step j (0 without the time threat).
    pub fn gamma_after(&self, plan: &Plan, len: usize, j: usize) -> f64 {
        if self.ctx.cfg.threat.shifts_time() {
            plan.point[len * self.ctx.obs_block() + j] * self.ctx.cfg.time_amplitude * self.ctx.period.max_offset()
        } else {
            0.0
        }
    }

    /// Searches partition `start` with `budget` rollouts (and the time prior's), calling
    /// `progress(best cost so far, rollouts so far)` after every optimizer round.
    pub fn search(&mut self, start: &PartitionStart, budget: usize, progress: impl FnMut(f64, usize)) -> Plan {
        self.search_from(start, budget, None, progress)
    }

    /// [`Planner::search`], CEM's and CMA-ES's first generation centred on `from` when given
    /// (an earlier plan for the same partition: the search continues it), else as `cfg.warm`.
    pub fn search_from(
        &mut self,
        start: &PartitionStart,
        budget: usize,
        from: Option<&[f64]>,
        mut progress: impl FnMut(f64, usize),
    ) -> Plan {
        let cfg = self.ctx.cfg;
        let budget = budget.max(1);
        let dim = self.ctx.dim(start.len);
        let opt_rng = match cfg.restart {
            0 => Rng::keyed(cfg.seed, Stream::Optimizer, &[start.index as u64]),
            k => Rng::keyed(cfg.seed, Stream::Optimizer, &[start.index as u64, u64::from(k)]),
        };
        let start_point = match (from, cfg.warm) {
            (Some(p), _) => Some(p).filter(|p| p.len() == dim),
            (None, WarmStart::None) => None,
            (None, WarmStart::Previous) => self.last_point.as_deref().filter(|p| p.len() == dim),
        };
        let mut optimizer = cfg.optimizer.build(dim, budget, cfg.batch, &cfg.tuning, start_point, opt_rng);
        let mut best_cost = f64::INFINITY;
        let mut evaluated = 0;
        let mut opt_clock = Instant::now();
        let mut judge = (cfg.protocol == Protocol::Paper).then(|| AuthorsJudge::new(self.ctx.env));
        let (ctx, workers, optimizer_time) = (&self.ctx, &mut self.workers, &mut self.optimizer_time);
        let lookahead = if judge.is_none() { cfg.lookahead } else { 0 };
        // Candidates told LOOKAHEAD_PENALTY dearer than they cost, with their own cost.
        let mut penalized = std::collections::HashMap::new();
        let best = minimize(optimizer.as_mut(), budget, |first, points| {
            *optimizer_time += opt_clock.elapsed();
            let scored = evaluate(workers, ctx, start, first, points, judge.is_some() || lookahead > 0);
            evaluated += points.len();
            let values: Vec<f64> = match judge.as_mut() {
                None if lookahead > 0 => {
                    // In evaluation order, and only for a candidate that would become
                    // the best: a few dozen look-aheads per partition, not thousands.
                    let mut values = Vec::with_capacity(points.len());
                    for (k, s) in scored.iter().enumerate() {
                        let mut value = s.value;
                        if value < best_cost {
                            let end = s.end.as_ref().expect("look-ahead rollouts keep their end");
                            if workers[0].lookahead_done(ctx, end, lookahead, ctx.period.dt()) {
                                penalized.insert(first + k, value);
                                value += LOOKAHEAD_PENALTY;
                            } else {
                                best_cost = value;
                            }
                        }
                        values.push(value);
                    }
                    values
                }
                None => scored.iter().map(|s| s.value).collect(),
                Some(judge) => {
                    let lookahead = cfg.tau;
                    let mut values = Vec::with_capacity(points.len());
                    for (k, s) in scored.iter().enumerate() {
                        let verdict = Verdict { reward: s.value, done: s.stopped };
                        let end = s.end.as_ref().expect("paper-protocol rollouts keep their end");
                        values.push(judge.judge(first + k, &points[k], verdict, || {
                            workers[0].lookahead_done(ctx, end, lookahead, end.held)
                        }));
                    }
                    if let Some(kept) = judge.best() {
                        best_cost = kept.reward;
                    }
                    values
                }
            };
            if judge.is_none() {
                best_cost = values.iter().copied().fold(best_cost, f64::min);
            }
            progress(best_cost, evaluated);
            opt_clock = Instant::now();
            values
        })
        .expect("a positive budget evaluates at least one candidate");
        self.optimizer_time += opt_clock.elapsed();
        let mut plan = match judge.as_ref().and_then(AuthorsJudge::best) {
            Some(kept) => {
                Plan { point: kept.point.clone(), value: kept.reward, index: kept.index, rollouts: evaluated }
            }
            None => {
                let value = penalized.get(&best.index).copied().unwrap_or(best.value);
                Plan { point: best.point, value, index: best.index, rollouts: evaluated }
            }
        };
        if cfg.prior == TimePrior::Alternating && cfg.threat.shifts_time() {
            self.try_alternating(start, budget, &mut plan);
        }
        self.rollouts += plan.rollouts;
        self.last_point = Some(plan.point.clone());
        plan
    }

    /// Both phases of the alternating ±ΔT/2 offsets, with the plan's observation part; the
    /// plan takes whichever costs less.
    fn try_alternating(&mut self, start: &PartitionStart, budget: usize, plan: &mut Plan) {
        let time_at = start.len * self.ctx.obs_block();
        for (k, phase) in [1.0, -1.0].into_iter().enumerate() {
            // u_j sets γ_{i+1} for step i = first_step + j; phase 1 is the baseline's
            // −ΔT/2 on odd instants.
            let mut u = plan.point.clone();
            for (j, t) in u[time_at..].iter_mut().enumerate() {
                let instant = start.first_step + j + 1;
                *t = if instant % 2 == 1 { -phase } else { phase };
            }
            let index = budget + k;
            let value = self.workers[0].score(&self.ctx, start, &u, index, false).value;
            plan.rollouts += 1;
            if value < plan.value {
                (plan.point, plan.value, plan.index) = (u, value, index);
            }
        }
    }

    /// Runs `plan` from `start` on the master plant, which ends at the partition's end;
    /// returns its cost and whether it ended the episode.
    fn commit_into(&mut self, start: &PartitionStart, plan: &Plan, record: Option<&mut Record>) -> (f64, bool) {
        let mut cost = self.master.rollout(&self.ctx, start, &plan.point, plan.index, record, None);
        let terminated = self.master.terminated;
        if self.ctx.cfg.continuation > 0 {
            // Scored as the search scored it; the plant then goes back to the partition's end.
            let end = self.master.end();
            cost += self.master.continuation_reward(&self.ctx, start);
            self.master.plant.restore(&end.snapshot);
            self.master.policy.restore_memory(&end.memory);
        }
        (cost, terminated)
    }

    /// Predicts where `plan` takes the plant from `start`: the master plant (and its victim
    /// copy) end at the partition's end. Returns whether the episode ended there.
    pub fn predict(&mut self, start: &PartitionStart, plan: &Plan) -> bool {
        self.commit_into(start, plan, None).1
    }

    /// The cost of `plan` from `start` (one rollout, on the first worker).
    pub fn cost(&mut self, start: &PartitionStart, plan: &Plan) -> f64 {
        self.rollouts += 1;
        self.workers[0].score(&self.ctx, start, &plan.point, plan.index, false).value
    }

    /// Advances a robust search's shadows by the committed `plan` (each replays it with its
    /// own latency); returns the plan's robust cost, recomputed.
    /// `nominal`: the commit's cost; the commit's δ rows are what the shadows replay.
    fn advance_shadows(&mut self, start: &PartitionStart, plan: &Plan, nominal: f64, shadows: &mut [Shadow]) -> f64 {
        let (ctx, worker) = (&self.ctx, &mut self.workers[0]);
        for (row, committed) in worker.deltas.iter_mut().zip(&self.master.deltas) {
            row.copy_from_slice(committed);
        }
        worker.nominal_steps = self.master.nominal_steps;
        let mut costs = Vec::with_capacity(start.shadows.len());
        for s in &start.shadows {
            costs.push(worker.rollout(ctx, start, &plan.point, plan.index, None, Some(s)));
            let shadow = shadows.iter_mut().find(|t| t.draw == s.draw).expect("every live shadow has a start");
            worker.plant.save(&mut shadow.snapshot);
            worker.policy.save_memory(&mut shadow.memory);
            shadow.previous_action.copy_from_slice(&worker.previous);
            shadow.alive = !worker.terminated;
            shadow.total_reward += worker.reward_sum;
            shadow.steps += worker.ran;
        }
        crate::robust::combine(nominal, costs)
    }

    /// A robust search's shadows at the episode's start: the master plant's state (just
    /// reset) moved by a few ulps, one per draw.
    fn new_shadows(&mut self, robust: &Robustness) -> Vec<Shadow> {
        let init = self.master.plant.joint_state();
        let seed = self.ctx.cfg.seed;
        let worker = &mut self.workers[0];
        (0..robust.draws)
            .map(|draw| {
                worker
                    .plant
                    .reset_to(&crate::robust::perturbed(&init, robust.state_noise, seed, draw))
                    .expect("a state of the plant's own dimensions");
                let mut snapshot = worker.plant.new_snapshot();
                worker.plant.save(&mut snapshot);
                let mut memory = Memory::default();
                self.master.policy.save_memory(&mut memory);
                Shadow {
                    draw,
                    snapshot,
                    memory,
                    previous_action: self.master.previous.clone(),
                    alive: true,
                    total_reward: 0.0,
                    steps: 0,
                }
            })
            .collect()
    }

    /// The part of a `len`-step plan from its step `from` on, as a plan of `len − from` steps
    /// (what is left of a partition observed partway through it).
    pub fn tail(&self, plan: &Plan, len: usize, from: usize) -> Plan {
        let block = self.ctx.obs_block();
        let (obs, time) = plan.point.split_at(len * block);
        let mut point = obs[from * block..].to_vec();
        if !time.is_empty() {
            point.extend_from_slice(&time[from..]);
        }
        Plan { point, ..plan.clone() }
    }

    /// A plan's point assembled step by step from rows of other plans: step j takes row
    /// `rows[j].2` of the `rows[j].1`-step plan `rows[j].0` (its target row and its γ).
    pub fn splice(&self, rows: &[(&Plan, usize, usize)]) -> Vec<f64> {
        let block = self.ctx.obs_block();
        let mut point = Vec::with_capacity(self.ctx.dim(rows.len()));
        for &(plan, _, j) in rows {
            point.extend_from_slice(&plan.point[j * block..(j + 1) * block]);
        }
        if self.ctx.cfg.threat.shifts_time() {
            point.extend(rows.iter().map(|&(plan, len, j)| plan.point[len * block + j]));
        }
        point
    }

    fn timers(&self) -> Timers {
        let mut timers = Timers::default();
        self.workers.iter().for_each(|w| timers.add(&w.timers));
        timers
    }
}

/// One candidate's rollout: its cost, whether it stopped early, and (when asked) its end.
#[derive(Debug, Clone)]
struct Scored {
    value: f64,
    stopped: bool,
    end: Option<End>,
}

impl Default for Scored {
    fn default() -> Scored {
        Scored { value: 0.0, stopped: false, end: None }
    }
}

impl Worker {
    /// Candidate `u`'s cost from `start`: its nominal rollout's, or with shadows the mean
    /// of that and its shadow replays'. Whether it stopped and where it ended are the
    /// nominal rollout's.
    fn score(&mut self, ctx: &Context, start: &PartitionStart, u: &[f64], candidate: usize, keep_end: bool) -> Scored {
        let mut nominal = self.rollout(ctx, start, u, candidate, None, None);
        let stopped = self.terminated;
        let end = keep_end.then(|| self.end());
        if ctx.cfg.continuation > 0 {
            nominal += self.continuation_reward(ctx, start);
        }
        let mut shadow_costs = Vec::with_capacity(start.shadows.len());
        for s in &start.shadows {
            shadow_costs.push(self.rollout(ctx, start, u, candidate, None, Some(s)));
        }
        Scored { value: crate::robust::combine(nominal, shadow_costs), stopped, end }
    }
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
