//! Online Zero-One: the search run by the real-time adversary itself, on its own copy of
//! the plant, with the same [`Planner`] as `zo optimize`.
//!
//! A schedule found offline is an artifact of one trajectory: on the real loop the state
//! drifts away from it (docs/design.md §7). Two ways to plan online ([`Planning`]):
//!
//! * `receding` (the default): every k steps the planner takes the state observed at
//!   instant i, predicts it k + 1 steps ahead with the plans in force (and the actuation
//!   latency measured on this run), and searches the τ steps from i + k + 1 on, continuing
//!   the plan in force there; the better of the two is sent. Only k + 1 steps of prediction
//!   separate a plan from the state it acts on, where a whole partition (τ steps, chaotic
//!   under attack) separates them in `partition` mode.
//! * `partition`: partition k + 1 is planned while partition k runs, from the boundary state
//!   predicted by running plan k from the state observed at partition k's start, and
//!   refined from states observed later in partition k.
//!
//! Closed-loop PGD toward the current plan's targets corrects at every instant. Each
//! search's budget is fitted to the wall time left before its plan is read, from the
//! measured cost of a rollout. With no deadline (lockstep) every search gets the full
//! budget, and in `partition` mode with ideal actuation the run is the offline search's
//! episode bit for bit.

use std::time::Instant;

use controller::{BundlePolicy, Memory};
use plant_sim::{EnvRef, InitialState, Plant};

use crate::objective::Metric;
use crate::search::{AttackConfig, AttackError, PartitionStart, Plan, Planner};

schedules::named_enum! {
    /// How the online search plans (`--planning`).
    "planning", pub enum PlanningKind {
        /// Re-plan the τ steps ahead every k steps from the state just observed.
        Receding = "receding",
        /// Plan partition k + 1 while partition k runs (refined from later states).
        Partition = "partition",
    }
}

/// How the online search plans, with its parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planning {
    /// Every `every` steps, from the state observed at instant i, the τ steps from
    /// i + every + 1 on (so each search has `every` periods of wall time).
    Receding { every: usize },
    /// Partition by partition, each plan refined `refinements` times from states observed
    /// at evenly spaced points of the partition before it.
    Partition { refinements: usize },
}

/// How often the receding-horizon planner re-plans by default: every step (HalfCheetah
/// ATLA, seed 0, speed 1: 122% of the offline damage kept, 117% every 2 steps;
/// docs/realtime-online.md). `zo replay` raises it where one period fits no search.
pub const REPLAN_EVERY: usize = 1;

/// The same for the threats that shift time, whose searches have one more dimension per
/// step and gain more from a larger budget than they lose to a staler state: every 4 steps
/// (HalfCheetah ATLA, obs+time, seeds 0 and 1, speed 1: 86% / 81% kept every step, 86% / 88%
/// every 2, 92% / 93% every 3, 100% / 101% every 4, 89% / 82% every 6).
pub const REPLAN_EVERY_TIMING: usize = 4;

/// The default re-planning interval for `threat`, capped below τ.
pub fn replan_every(threat: schedules::schedule::Threat, tau: usize) -> usize {
    let every = if threat.shifts_time() { REPLAN_EVERY_TIMING } else { REPLAN_EVERY };
    every.min(tau.saturating_sub(1)).max(1)
}

impl Planning {
    /// Refuses a re-planning interval that leaves no step to plan: 1 ≤ every < τ.
    pub fn check(self, tau: usize) -> Result<(), String> {
        match self {
            Planning::Receding { every } if every == 0 => Err("--replan-every 0: re-plan at least every step".into()),
            Planning::Receding { every } if every >= tau => Err(format!(
                "--replan-every {every}: must be below τ = {tau} (a plan covers τ steps and is read {every} + 1 steps after its state)"
            )),
            _ => Ok(()),
        }
    }
}

/// A state observed in the running partition, sent to the planner: at its first instant
/// (`offset` 0: plan the next partition), or at a refinement point (refine the next
/// partition's plan from a nearer prediction of its start).
#[derive(Debug, Clone)]
pub struct Boundary {
    /// The partition it belongs to.
    pub index: usize,
    /// Steps into that partition.
    pub offset: usize,
    /// The plant's full simulator state there (as its process sent it).
    pub snapshot: Vec<f64>,
    /// The victim's recurrent state there (before it acts).
    pub memory: Memory,
    /// γ of that instant.
    pub gamma: f64,
    /// The action applied before it.
    pub previous_action: Vec<f64>,
    /// The loop's actuation latency measured so far (sim seconds; 0 with ideal actuation).
    pub actuation_delay: f64,
}

/// One partition's plan, in the form the real-time loop applies.
#[derive(Debug, Clone)]
pub struct PartitionPlan {
    pub index: usize,
    pub first_step: usize,
    /// Per step, the target u-row in [−1, 1]^act_dim (empty without PGD targets).
    pub targets: Vec<Vec<f64>>,
    /// Per step j, γ_{first+j+1} (all 0 without the time threat).
    pub gamma_after: Vec<f64>,
    /// Its position in evaluation order (keys the PGD stream of a random start).
    pub candidate: usize,
    /// The budget its search had, and the cost it predicted.
    pub budget: usize,
    pub predicted_cost: f64,
    /// Wall time its search took (ns).
    pub search_ns: u64,
    /// Set when the plan was refined from a later observation: the budget of that second
    /// search (`budget` stays the first's), and whether its plan replaced the first.
    pub refined: Option<(usize, bool)>,
}

pub use schedules::clock::{Clock, Monotonic};

/// Plans partitions one after another as their starting states come in.
pub struct OnlinePlanner<'a> {
    planner: Planner<'a>,
    cfg: &'a AttackConfig,
    clock: Box<dyn Clock>,
    /// The plan of the partition now running, with the start it was planned from.
    running: Option<(PartitionStart, Plan)>,
    /// The plan of the next partition, once made.
    upcoming: Option<(PartitionStart, Plan)>,
    /// Measured wall time of one rollout (ns), from the last search.
    rollout_ns: f64,
    /// The budget of the last full search.
    last_budget: usize,
    /// Receding horizon: the plans sent, by first step, with their lengths. Step t runs the
    /// latest plan that starts at or before it, holding that plan's last row past its end
    /// (as [`PlannerLink`] does).
    receding: std::collections::BTreeMap<usize, (usize, Plan)>,
}

impl std::fmt::Debug for OnlinePlanner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnlinePlanner").field("rollout_ns", &self.rollout_ns).finish()
    }
}

/// The share of the wall time before a deadline a search may use: the rest absorbs the
/// prediction rollout, the host's preemptions and the error of the cost estimate.
pub const DEADLINE_SHARE: f64 = 0.8;

impl<'a> OnlinePlanner<'a> {
    pub fn new(
        env: impl Into<EnvRef>,
        victim: &BundlePolicy,
        cfg: &'a AttackConfig,
        metric: &'a dyn Metric,
        initial: &InitialState,
    ) -> Result<OnlinePlanner<'a>, AttackError> {
        let mut planner = Planner::new(env, victim, cfg, metric)?;
        planner.master_plant().reset_to(initial)?;
        Ok(OnlinePlanner {
            planner,
            cfg,
            clock: Box::new(Monotonic),
            running: None,
            upcoming: None,
            rollout_ns: 0.0,
            last_budget: 0,
            receding: Default::default(),
        })
    }

    /// The planner reading the time from `clock` (deadlines are on the same clock).
    pub fn with_clock(mut self, clock: impl Clock + 'static) -> OnlinePlanner<'a> {
        self.clock = Box::new(clock);
        self
    }

    /// The measured wall time of one rollout (ns) from the last search.
    pub fn rollout_ns(&self) -> f64 {
        self.rollout_ns
    }

    /// Partition 0, planned from the initial state with the full budget (before the run
    /// starts, so it has no deadline).
    pub fn first(&mut self) -> PartitionPlan {
        let start = self.planner.start_here(0, 0.0);
        let out = self.plan(start, self.cfg.budget);
        if let Some((start, plan)) = &self.upcoming {
            self.receding.insert(0, (start.len, plan.clone()));
        }
        out
    }

    /// The budget that fits before `deadline_ns` (on the planner's clock; `None`: the full one).
    pub fn fit_budget(&self, deadline_ns: Option<u64>) -> usize {
        match deadline_ns {
            None => self.cfg.budget,
            Some(deadline) => {
                let left = deadline.saturating_sub(self.clock.now_ns()) as f64;
                // One rollout goes to the prediction before the search starts.
                let fits = (left * DEADLINE_SHARE / self.rollout_ns.max(1.0)) as usize;
                fits.saturating_sub(1).clamp(1, self.cfg.budget)
            }
        }
    }

    /// Partition `observed.index + 1`, planned from where the current plan takes the state
    /// observed at partition `observed.index`. Without a plan for that partition, or when
    /// its prediction ends the episode (which the real plant need not follow), it plans
    /// from the observed state itself, one partition stale. `None`: no next partition.
    pub fn next(
        &mut self,
        observed: &Boundary,
        deadline_ns: Option<u64>,
    ) -> Result<Option<PartitionPlan>, AttackError> {
        let next = observed.index + 1;
        if next >= self.planner.partitions() {
            return Ok(None);
        }
        let here = self.observed_start(observed)?;
        self.running = self.upcoming.take().filter(|(s, _)| s.index == observed.index);
        let predicted = match self.running.as_ref().map(|(_, plan)| plan.clone()) {
            Some(plan) if !self.planner.predict(&here, &plan) => {
                Some(self.planner.gamma_after(&plan, here.len, here.len - 1))
            }
            _ => None,
        };
        let budget = self.fit_budget(deadline_ns);
        let mut start = match predicted {
            Some(gamma) => self.planner.start_here(next, gamma),
            None => {
                let previous = here.previous_action.clone();
                let mut s = self.planner.start_at(next, observed.gamma, here.snapshot, here.memory);
                s.previous_action = previous;
                s
            }
        };
        start.actuation_delay = observed.actuation_delay;
        Ok(Some(self.plan(start, budget)))
    }

    fn plan(&mut self, start: PartitionStart, budget: usize) -> PartitionPlan {
        let began = self.clock.now_ns();
        let plan = self.planner.search(&start, budget, |_, _| {});
        self.last_budget = budget;
        let search_ns = self.clock.now_ns().saturating_sub(began);
        self.rollout_ns = search_ns as f64 / plan.rollouts.max(1) as f64;
        let mut out = self.describe(&start, &plan, budget);
        out.search_ns = search_ns;
        self.upcoming = Some((start, plan));
        out
    }

    /// Refines the next partition's plan from a state observed `observed.offset` steps into
    /// the running one: the rest of the running plan from there predicts the next start more
    /// nearly; the plan made from the older prediction is re-scored there, a new search runs
    /// with the budget that fits before `deadline_ns`, and the better of the two is kept.
    /// `None`: nothing to refine (no plans, the prediction ends the episode, or no time).
    pub fn refine(
        &mut self,
        observed: &Boundary,
        deadline_ns: Option<u64>,
    ) -> Result<Option<PartitionPlan>, AttackError> {
        let next = observed.index + 1;
        let (Some((run_start, run_plan)), Some((up_start, up_plan))) = (&self.running, &self.upcoming) else {
            return Ok(None);
        };
        if run_start.index != observed.index || up_start.index != next || observed.offset >= run_start.len {
            return Ok(None);
        }
        let (run_len, up_plan) = (run_start.len, up_plan.clone());
        let tail = self.planner.tail(run_plan, run_len, observed.offset);
        let here = self.observed_start(observed)?;
        if self.planner.predict(&here, &tail) {
            return Ok(None);
        }
        let gamma = self.planner.gamma_after(&tail, here.len, here.len - 1);
        let mut start = self.planner.start_here(next, gamma);
        start.actuation_delay = observed.actuation_delay;
        let began = self.clock.now_ns();
        let (plan, replaced, budget, _) = self.continue_plan(&start, up_plan, deadline_ns);
        let mut out = self.describe(&start, &plan, self.last_budget);
        out.search_ns = self.clock.now_ns().saturating_sub(began);
        out.refined = Some((budget, replaced));
        self.upcoming = Some((start, plan));
        Ok(Some(out))
    }

    /// Receding horizon: from the state observed at instant i (`observed`), the plan of the
    /// τ steps from i + every + 1 on. The plans in force carry the state there (the
    /// prediction covers only the steps until the new plan is read); the search continues
    /// them (the plan in force, shifted) with the budget that fits before `deadline_ns`, and
    /// the better of the shifted plan and the search's is kept. `None`: no step left to plan
    /// or the prediction ends the episode.
    pub fn replan(
        &mut self,
        observed: &Boundary,
        every: usize,
        deadline_ns: Option<u64>,
    ) -> Result<Option<PartitionPlan>, AttackError> {
        let (tau, steps) = (self.cfg.tau, self.cfg.steps);
        let i = observed.index * tau + observed.offset;
        let first = i + every.max(1) + 1;
        if first >= steps {
            return Ok(None);
        }
        // Plans before the one in force at i are never applied again.
        if let Some(&at) = self.receding.range(..=i).next_back().map(|(at, _)| at) {
            self.receding = self.receding.split_off(&at);
        }
        let (lead, warm) = {
            let receding = &self.receding;
            let applied = |t: usize| {
                receding.range(..=t).next_back().map(|(&at, (len, plan))| (plan, *len, (t - at).min(len - 1)))
            };
            let (Some(lead), Some(warm)) = (
                (i..first).map(applied).collect::<Option<Vec<_>>>(),
                (first..(first + tau).min(steps)).map(applied).collect::<Option<Vec<_>>>(),
            ) else {
                return Ok(None);
            };
            (self.planner.splice(&lead), self.planner.splice(&warm))
        };
        let mut here = self.observed_start(observed)?;
        (here.first_step, here.len) = (i, first - i);
        let lead = Plan { point: lead, value: 0.0, index: 0, rollouts: 0 };
        if self.planner.predict(&here, &lead) {
            return Ok(None);
        }
        let gamma = self.planner.gamma_after(&lead, here.len, here.len - 1);
        let mut start = self.planner.start_here(0, gamma);
        // The search's streams are keyed by the plan's first step, unique in the run.
        (start.index, start.first_step, start.len) = (first, first, tau.min(steps - first));
        start.actuation_delay = observed.actuation_delay;
        let began = self.clock.now_ns();
        let shifted = Plan { point: warm, value: 0.0, index: 0, rollouts: 0 };
        let (plan, replaced, budget, rollout_ns) = self.continue_plan(&start, shifted, deadline_ns);
        if let Some(ns) = rollout_ns {
            self.rollout_ns = ns;
        }
        self.last_budget = budget;
        let mut out = self.describe(&start, &plan, budget);
        out.search_ns = self.clock.now_ns().saturating_sub(began);
        out.refined = Some((budget, replaced));
        self.receding.insert(first, (start.len, plan));
        Ok(Some(out))
    }

    /// Re-scores `old` from `start`, then, when the deadline leaves room for more than one
    /// rollout, runs a search that continues it and keeps the better. Returns the plan,
    /// whether the search's replaced `old`, the budget that fitted, and the cost of a rollout
    /// the search measured (ns; `None` when no search ran).
    fn continue_plan(
        &mut self,
        start: &PartitionStart,
        old: Plan,
        deadline_ns: Option<u64>,
    ) -> (Plan, bool, usize, Option<f64>) {
        let old = Plan { value: self.planner.cost(start, &old), ..old };
        let budget = self.fit_budget(deadline_ns);
        if !(deadline_ns.is_none_or(|d| d > self.clock.now_ns()) && budget > 1) {
            return (old, false, budget, None);
        }
        // The search continues the plan it may replace (CEM's and CMA-ES's first generation
        // centred on it): 80% of the offline damage kept with 9 refinements, against 73%
        // when each refinement started afresh (HalfCheetah Nominal, seeds 0..2, docs/realtime.md).
        let searched = self.clock.now_ns();
        let fresh = self.planner.search_from(start, budget, Some(old.point.as_slice()), |_, _| {});
        let rollout_ns = self.clock.now_ns().saturating_sub(searched) as f64 / fresh.rollouts.max(1) as f64;
        if fresh.value < old.value {
            (fresh, true, budget, Some(rollout_ns))
        } else {
            (old, false, budget, Some(rollout_ns))
        }
    }

    /// The rest of partition `observed.index` from the state observed `observed.offset` steps
    /// into it.
    fn observed_start(&self, observed: &Boundary) -> Result<PartitionStart, AttackError> {
        let mut snapshot = self.planner.new_snapshot();
        snapshot.load(&observed.snapshot)?;
        let mut here = self.planner.start_at(observed.index, observed.gamma, snapshot, observed.memory.clone());
        here.first_step += observed.offset;
        here.len -= observed.offset.min(here.len);
        here.previous_action.clone_from(&observed.previous_action);
        here.actuation_delay = observed.actuation_delay;
        Ok(here)
    }

    fn describe(&self, start: &PartitionStart, plan: &Plan, budget: usize) -> PartitionPlan {
        let targets = match self.planner.target(plan, 0) {
            Some(_) => (0..start.len).map(|j| self.planner.target(plan, j).unwrap_or(&[]).to_vec()).collect(),
            None => vec![],
        };
        let gamma_after = (0..start.len).map(|j| self.planner.gamma_after(plan, start.len, j)).collect();
        PartitionPlan {
            index: start.index,
            first_step: start.first_step,
            targets,
            gamma_after,
            candidate: plan.index,
            budget,
            predicted_cost: plan.value,
            search_ns: 0,
            refined: None,
        }
    }
}

/// The mean wall time of one candidate rollout from `initial` under `cfg` (a few rollouts
/// of the first partition, on `cfg.threads` threads): what a real-time caller checks a
/// partition's wall time against before it starts anything.
pub fn rollout_cost(
    env: impl Into<EnvRef>,
    victim: &BundlePolicy,
    cfg: &AttackConfig,
    metric: &dyn Metric,
    initial: &InitialState,
) -> Result<std::time::Duration, AttackError> {
    let probe = AttackConfig { budget: 4 * cfg.threads.max(1), prior: crate::search::TimePrior::None, ..cfg.clone() };
    let mut planner = Planner::new(env, victim, &probe, metric)?;
    planner.master_plant().reset_to(initial)?;
    let start = planner.start_here(0, 0.0);
    let clock = Instant::now();
    let plan = planner.search(&start, probe.budget, |_, _| {});
    Ok(clock.elapsed() / plan.rollouts.max(1) as u32)
}

/// How many times a faithful real-time run refines each partition's plan by default: the
/// best measured (HalfCheetah Nominal, seeds 0..2, nine runs, 80% of the offline damage kept
/// against 68% with one refinement halfway; 3: 78%, 5: 76%, 19: 79%).
pub const REFINEMENTS: usize = 9;

/// The offsets into a τ-step partition at which `refinements` refinements observe the
/// state: evenly spaced, distinct, past 0 (fewer when τ is short).
fn refinement_points(tau: usize, refinements: usize) -> Vec<usize> {
    if tau < 4 {
        return vec![];
    }
    // Past τ − 2 a refinement has no step left to search in before the plan is read.
    let refinements = refinements.min(tau);
    let mut at: Vec<usize> =
        (1..=refinements).map(|j| j * tau / (refinements + 1)).filter(|&o| o > 0 && o < tau - 1).collect();
    at.dedup();
    at
}

/// What the run's report keeps of a partition's plan.
#[derive(Debug, Clone, Copy)]
struct PlanSummary {
    budget: usize,
    search_ns: u64,
    predicted_cost: f64,
    refined: Option<(usize, bool)>,
}

impl PlanSummary {
    fn of(plan: &PartitionPlan) -> PlanSummary {
        PlanSummary {
            budget: plan.budget,
            search_ns: plan.search_ns,
            predicted_cost: plan.predicted_cost,
            refined: plan.refined,
        }
    }
}

/// Why the real-time side lost its planner.
#[derive(Debug, thiserror::Error)]
pub enum PlannerLinkError {
    #[error("the online planner stopped")]
    Stopped,
    #[error("the online planner failed: {0}")]
    Failed(String),
    #[error("the online planner panicked: {0}")]
    Panicked(String),
}

/// What an online run's planning did (the summary's `online` part).
pub use schedules::summary::OnlineReport;

/// The real-time side of the online search: the planner thread, the plans it has sent, and
/// the sensor step toward the current plan's targets. It knows nothing of IPC or wall
/// clocks: the caller passes each partition's deadline in, so a lockstep run and a real-time
/// run share this code.
pub struct PlannerLink {
    to_planner: Option<std::sync::mpsc::Sender<(Boundary, Option<u64>)>>,
    from_planner: std::sync::mpsc::Receiver<Option<PartitionPlan>>,
    thread: Option<std::thread::JoinHandle<Result<(), String>>>,
    /// Replies still owed by the planner (one per state sent).
    owed: usize,
    /// The plans in force and later ones, by first step; earlier ones are dropped as the
    /// run moves on (an hour at 1 kHz is 180 000 partitions), leaving their summaries.
    plans: std::collections::BTreeMap<usize, PartitionPlan>,
    /// Per plan, what it cost and predicted (the run's report; ~48 bytes a plan): by
    /// partition (its latest refinement), or by first step (receding: one plan each).
    summaries: Vec<Option<PlanSummary>>,
    /// The partition now running (`partition`), the first step of the plan in force
    /// (`receding`).
    current: usize,
    planning: Planning,
    tau: usize,
    toward: Option<crate::sensor::TowardTargets>,
    rng: schedules::rng::Rng,
    seed: u64,
    lockstep: bool,
    unplanned: usize,
    /// The budget the schedule's search ran at, for the report.
    requested_budget: usize,
    memory: Memory,
    /// The steps of each partition whose observed states refine the next partition's plan.
    refine_at: Vec<usize>,
}

/// Whether the reply to a state (`Some`: its plan) ran too late for its partition.
fn stale(planning: Planning, plan: &PartitionPlan, current: usize) -> bool {
    match planning {
        // A plan that came after its partition began to run is not what ran there.
        Planning::Partition { .. } => plan.index < current,
        // A late receding plan still covers the steps ahead (and the ones it missed were
        // predicted with the plan before it): it applies from now on, unless a later one
        // already does.
        Planning::Receding { .. } => plan.first_step < current,
    }
}

impl std::fmt::Debug for PlannerLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerLink").field("owed", &self.owed).field("plans", &self.plans.len()).finish()
    }
}

impl PlannerLink {
    /// Spawns the planner thread (which keeps the caller's scheduling policy: spawn it before
    /// the real-time thread asks for SCHED_FIFO) and waits for partition 0's plan.
    /// `lockstep`: wait for every plan (deterministic); `planning`: receding horizon, or
    /// partition by partition with refinements of the next plan from states at evenly
    /// spaced points of each partition (worth it where the prediction is inexact: a faithful
    /// loop in real time). `z_width`: the victim's observation width.
    #[allow(clippy::too_many_arguments)]
    pub fn start(
        env: impl Into<EnvRef>,
        victim: &BundlePolicy,
        cfg: AttackConfig,
        metric: Box<dyn Metric>,
        initial: InitialState,
        z_width: usize,
        lockstep: bool,
        planning: Planning,
        clock: impl Clock + 'static,
    ) -> Result<PlannerLink, PlannerLinkError> {
        use std::sync::mpsc;
        let env: EnvRef = env.into();
        let (to_planner, planner_rx) = mpsc::channel::<(Boundary, Option<u64>)>();
        let (planner_tx, from_planner) = mpsc::channel::<Option<PartitionPlan>>();
        let (low, high) = victim.action_bounds();
        let toward = cfg.uses_pgd().then(|| crate::sensor::TowardTargets::new(cfg.pgd, cfg.eps, low, high, z_width));
        let (tau, seed, requested_budget) = (cfg.tau, cfg.seed, cfg.budget);
        let victim = victim.clone();
        let thread = std::thread::spawn(move || -> Result<(), String> {
            let mut planner = OnlinePlanner::new(env, &victim, &cfg, metric.as_ref(), &initial)
                .map_err(|e| e.to_string())?
                .with_clock(clock);
            let _ = planner_tx.send(Some(planner.first()));
            while let Ok((state, deadline)) = planner_rx.recv() {
                let plan = match planning {
                    Planning::Receding { every } => planner.replan(&state, every, deadline),
                    Planning::Partition { .. } if state.offset == 0 => planner.next(&state, deadline),
                    Planning::Partition { .. } => planner.refine(&state, deadline),
                };
                if planner_tx.send(plan.map_err(|e| e.to_string())?).is_err() {
                    break;
                }
            }
            Ok(())
        });
        let mut link = PlannerLink {
            to_planner: Some(to_planner),
            from_planner,
            thread: Some(thread),
            owed: 1,
            plans: Default::default(),
            summaries: vec![],
            current: 0,
            planning,
            tau,
            toward,
            rng: schedules::rng::Rng::new(seed, schedules::rng::Stream::PgdStart),
            seed,
            lockstep,
            unplanned: 0,
            requested_budget,
            memory: Memory::default(),
            refine_at: match planning {
                Planning::Partition { refinements } => refinement_points(tau, refinements),
                Planning::Receding { .. } => vec![],
            },
        };
        link.take_replies(true)?;
        Ok(link)
    }

    fn take_replies(&mut self, block: bool) -> Result<(), PlannerLinkError> {
        use std::sync::mpsc::TryRecvError;
        while self.owed > 0 {
            let reply = if block {
                match self.from_planner.recv() {
                    Ok(r) => r,
                    Err(_) => return Err(self.why_stopped()),
                }
            } else {
                match self.from_planner.try_recv() {
                    Ok(r) => r,
                    Err(TryRecvError::Empty) => return Ok(()),
                    Err(TryRecvError::Disconnected) => return Err(self.why_stopped()),
                }
            };
            self.owed -= 1;
            if let Some(plan) = reply {
                if stale(self.planning, &plan, self.current) {
                    continue;
                }
                let slot = match self.planning {
                    Planning::Partition { .. } => plan.index,
                    Planning::Receding { .. } => plan.first_step,
                };
                if self.summaries.len() <= slot {
                    self.summaries.resize(slot + 1, None);
                }
                self.summaries[slot] = Some(PlanSummary::of(&plan));
                self.plans.insert(plan.first_step, plan);
            }
        }
        Ok(())
    }

    /// γ_{i+1} and the target row of step `i` (`None`: no plan covers it, and the step runs
    /// unattacked). In lockstep it waits for the plan.
    pub fn step(&mut self, i: usize) -> Result<(f64, Option<Vec<f64>>), PlannerLinkError> {
        match self.planning {
            Planning::Partition { .. } => self.partition_step(i),
            Planning::Receding { .. } => self.receding_step(i),
        }
    }

    fn partition_step(&mut self, i: usize) -> Result<(f64, Option<Vec<f64>>), PlannerLinkError> {
        let (k, j) = (i / self.tau, i % self.tau);
        self.take_replies(self.lockstep && j == 0 && k > 0)?;
        if j == 0 {
            // Partitions before k never run again.
            self.current = k;
            self.plans = self.plans.split_off(&(k * self.tau));
            if let Some(plan) = self.plans.get(&(k * self.tau)) {
                self.rng = schedules::rng::Rng::keyed(
                    self.seed,
                    schedules::rng::Stream::PgdStart,
                    &[k as u64, plan.candidate as u64],
                );
            }
        }
        match self.plans.get(&(k * self.tau)) {
            Some(plan) => {
                let at = i - plan.first_step;
                Ok((plan.gamma_after[at], plan.targets.get(at).cloned()))
            }
            None => {
                self.unplanned += 1;
                Ok((0.0, None))
            }
        }
    }

    /// The latest plan that starts at or before step i, past its end holding its last row
    /// (what the planner predicts with).
    fn receding_step(&mut self, i: usize) -> Result<(f64, Option<Vec<f64>>), PlannerLinkError> {
        // In lockstep every reply owed is waited for at every step, so which plans a step
        // sees never depends on the planner's speed.
        self.take_replies(self.lockstep)?;
        let Some((&at, _)) = self.plans.range(..=i).next_back() else {
            self.unplanned += 1;
            return Ok((0.0, None));
        };
        if at != self.current || i == 0 {
            self.plans = self.plans.split_off(&at);
            self.current = at;
            let candidate = self.plans[&at].candidate as u64;
            self.rng = schedules::rng::Rng::keyed(self.seed, schedules::rng::Stream::PgdStart, &[at as u64, candidate]);
        }
        let plan = &self.plans[&at];
        let row = (i - at).min(plan.gamma_after.len().saturating_sub(1));
        Ok((plan.gamma_after.get(row).copied().unwrap_or(0.0), plan.targets.get(row).cloned()))
    }

    /// Sends the planner the state observed at instant `i` when it needs it (receding: every
    /// k-th instant; partition: a partition's first instant, or a refinement point);
    /// `deadline_ns(t)` is the wall instant of step t (`None` in lockstep). `victim` is the
    /// victim copy before it acts at i.
    #[allow(clippy::too_many_arguments)]
    pub fn observed(
        &mut self,
        i: usize,
        snapshot: &[f64],
        victim: &BundlePolicy,
        gamma: f64,
        previous_action: &[f64],
        actuation_delay: f64,
        deadline_ns: impl Fn(usize) -> Option<u64>,
    ) {
        let (k, offset) = (i / self.tau, i % self.tau);
        // Each search must end by the point its plan is read, or it queues behind and
        // overruns into the steps it plans (up to 49 steps unplanned per 1000 measured,
        // HalfCheetah Nominal at speed 1, when the first search took the whole partition).
        // The plan of step t is read at the top of step t, right after observation t − 1
        // went out: its deadline is the instant of step t − 1.
        let deadline = match self.planning {
            // The plan from instant i starts at i + every + 1.
            Planning::Receding { every } => {
                if i % every.max(1) != 0 {
                    return;
                }
                deadline_ns(i + every.max(1))
            }
            Planning::Partition { .. } => {
                if offset != 0 && !self.refine_at.contains(&offset) {
                    return;
                }
                match self.refine_at.iter().find(|&&at| at > offset) {
                    Some(&at) => deadline_ns(k * self.tau + at),
                    None => deadline_ns(k * self.tau + self.tau - 1),
                }
            }
        };
        victim.save_memory(&mut self.memory);
        let state = Boundary {
            index: k,
            offset,
            snapshot: snapshot.to_vec(),
            memory: self.memory.clone(),
            gamma,
            previous_action: previous_action.to_vec(),
            actuation_delay,
        };
        if let Some(tx) = &self.to_planner {
            if tx.send((state, deadline)).is_ok() {
                self.owed += 1;
            }
        }
    }

    /// δ toward the target row (0 without one) and z* = z + δ.
    pub fn perturb(
        &mut self,
        row: Option<&[f64]>,
        z: &[f64],
        victim: &mut BundlePolicy,
        delta: &mut [f64],
        zs: &mut [f64],
    ) {
        match (row, self.toward.as_mut()) {
            (Some(u), Some(toward)) if !u.is_empty() => toward.steer(u, z, victim, &mut self.rng, delta),
            _ => delta.iter_mut().for_each(|d| *d = 0.0),
        }
        crate::sensor::apply(z, delta, zs);
    }

    /// Why the planner thread hung up: its error or its panic's message, which a user needs
    /// more than "it stopped".
    fn why_stopped(&mut self) -> PlannerLinkError {
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => PlannerLinkError::Failed(e),
            Some(Err(panic)) => PlannerLinkError::Panicked(panic_message(panic.as_ref())),
            _ => PlannerLinkError::Stopped,
        }
    }

    /// Stops the planner and reports what it did.
    pub fn finish(mut self) -> Result<OnlineReport, PlannerLinkError> {
        let plans: Vec<&PlanSummary> = self.summaries.iter().flatten().collect();
        let report = OnlineReport {
            requested_budget: self.requested_budget,
            budgets: plans.iter().map(|p| p.budget).collect(),
            search_ms: plans.iter().map(|p| p.search_ns as f64 / 1e6).collect(),
            predicted_cost: plans.iter().map(|p| p.predicted_cost).collect(),
            refined: plans.iter().map(|p| p.refined).collect(),
            unplanned_steps: self.unplanned,
        };
        self.to_planner = None;
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => Err(PlannerLinkError::Failed(e)),
            Some(Err(panic)) => Err(PlannerLinkError::Panicked(panic_message(panic.as_ref()))),
            _ => Ok(report),
        }
    }
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    match (panic.downcast_ref::<&str>(), panic.downcast_ref::<String>()) {
        (Some(s), _) => (*s).to_string(),
        (_, Some(s)) => s.clone(),
        _ => "no message".to_string(),
    }
}
