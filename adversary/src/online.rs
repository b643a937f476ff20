//! Online Zero-One: the search run by the real-time adversary itself, on its own copy of
//! the plant, with the same [`Planner`] as `zo optimize`.
//!
//! A schedule found offline is an artifact of one trajectory: on the real loop the state
//! drifts away from it (DESIGN §7). Online, partition k + 1 is planned while partition k
//! runs, from the boundary state predicted by running plan k from the state actually
//! observed at partition k's start; closed-loop PGD toward the current plan's targets then
//! corrects at every instant. Each search's budget is fitted to the wall time left before
//! its partition starts, from the measured cost of a rollout. With no deadline (lockstep)
//! every partition gets the full budget, and with ideal actuation the run is the offline
//! search's episode bit for bit.

use std::time::Instant;

use controller::{BundlePolicy, Memory};
use plant_sim::{EnvId, InitialState, Plant};

use crate::objective::Metric;
use crate::search::{AttackConfig, AttackError, PartitionStart, Plan, Planner};

/// A state observed in the running partition, sent to the planner: at its first instant
/// (`offset` 0: plan the next partition), or later (refine the next partition's plan from a
/// nearer prediction of its start).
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

/// Plans partitions one after another as their starting states come in.
pub struct OnlinePlanner<'a> {
    planner: Planner<'a>,
    cfg: &'a AttackConfig,
    /// The plan of the partition now running, with the start it was planned from.
    running: Option<(PartitionStart, Plan)>,
    /// The plan of the next partition, once made.
    upcoming: Option<(PartitionStart, Plan)>,
    /// Measured wall time of one rollout (ns), from the last search.
    rollout_ns: f64,
    /// The budget of the last full search.
    last_budget: usize,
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
        env: EnvId,
        victim: &BundlePolicy,
        cfg: &'a AttackConfig,
        metric: &'a dyn Metric,
        initial: &InitialState,
    ) -> Result<OnlinePlanner<'a>, AttackError> {
        let mut planner = Planner::new(env, victim, cfg, metric)?;
        planner.master_plant().reset_to(initial)?;
        Ok(OnlinePlanner { planner, cfg, running: None, upcoming: None, rollout_ns: 0.0, last_budget: 0 })
    }

    /// Partition 0, planned from the initial state with the full budget (before the run
    /// starts, so it has no deadline).
    pub fn first(&mut self) -> PartitionPlan {
        let start = self.planner.start_here(0, 0.0);
        self.plan(start, self.cfg.budget)
    }

    /// The wall time one rollout has taken (ns, 0 before the first search).
    pub fn rollout_ns(&self) -> f64 {
        self.rollout_ns
    }

    /// The budget that fits before `deadline_ns` (CLOCK_MONOTONIC; `None`: the full one).
    pub fn fit_budget(&self, deadline_ns: Option<u64>) -> usize {
        match deadline_ns {
            None => self.cfg.budget,
            Some(deadline) => {
                let left = deadline.saturating_sub(schedules::ipc::monotonic_ns()) as f64;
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
    pub fn next(&mut self, observed: &Boundary, deadline_ns: Option<u64>) -> Result<Option<PartitionPlan>, AttackError> {
        let next = observed.index + 1;
        if next >= self.planner.partitions() {
            return Ok(None);
        }
        let mut snapshot = self.planner.new_snapshot();
        snapshot.load(&observed.snapshot)?;
        let mut here = self.planner.start_at(observed.index, observed.gamma, snapshot, observed.memory.clone());
        here.previous_action.clone_from(&observed.previous_action);
        here.actuation_delay = observed.actuation_delay;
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
        let clock = Instant::now();
        let plan = self.planner.search(&start, budget, |_, _| {});
        self.last_budget = budget;
        let search_ns = clock.elapsed().as_nanos() as u64;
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
    pub fn refine(&mut self, observed: &Boundary, deadline_ns: Option<u64>) -> Result<Option<PartitionPlan>, AttackError> {
        let next = observed.index + 1;
        let (Some((run_start, run_plan)), Some((up_start, up_plan))) = (&self.running, &self.upcoming) else {
            return Ok(None);
        };
        if run_start.index != observed.index || up_start.index != next || observed.offset >= run_start.len {
            return Ok(None);
        }
        let (run_len, up_plan) = (run_start.len, up_plan.clone());
        let tail = self.planner.tail(run_plan, run_len, observed.offset);
        let mut snapshot = self.planner.new_snapshot();
        snapshot.load(&observed.snapshot)?;
        let mut here = self.planner.start_at(observed.index, observed.gamma, snapshot, observed.memory.clone());
        here.first_step += observed.offset;
        here.len = run_len - observed.offset;
        here.previous_action.clone_from(&observed.previous_action);
        here.actuation_delay = observed.actuation_delay;
        if self.planner.predict(&here, &tail) {
            return Ok(None);
        }
        let gamma = self.planner.gamma_after(&tail, here.len, here.len - 1);
        let mut start = self.planner.start_here(next, gamma);
        start.actuation_delay = observed.actuation_delay;
        let clock = Instant::now();
        let old = Plan { value: self.planner.cost(&start, &up_plan), ..up_plan };
        let budget = self.fit_budget(deadline_ns);
        let rescored = clock.elapsed().as_nanos() as u64;
        let (plan, replaced) = if deadline_ns.is_none_or(|d| d > schedules::ipc::monotonic_ns()) && budget > 1 {
            let fresh = self.planner.search(&start, budget, |_, _| {});
            if fresh.value < old.value { (fresh, true) } else { (old, false) }
        } else {
            (old, false)
        };
        let mut out = self.describe(&start, &plan, self.last_budget);
        out.search_ns = clock.elapsed().as_nanos() as u64 + rescored;
        out.refined = Some((budget, replaced));
        self.upcoming = Some((start, plan));
        Ok(Some(out))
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
    env: EnvId,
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
