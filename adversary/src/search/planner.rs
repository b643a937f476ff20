//! The search of one partition at a time: its start, its best candidate, and the planner
//! that searches and commits it (offline for the whole episode, online from observed states).

use std::time::{Duration, Instant};

use controller::{BundlePolicy, Memory};
use plant_sim::{AnyPlant, EnvId, EnvRef, Plant, Snapshot, Termination};
use schedules::protocol::Protocol;
use schedules::rng::{Rng, Stream};
use schedules::tuning::{TimePrior, WarmStart};

use crate::authors::{AuthorsJudge, Verdict};
use crate::objective::Metric;
use crate::optim::minimize;
use crate::robust::{Robustness, Shadow, ShadowStart};

use super::*;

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

/// The search of one partition at a time, on its own plants: what [`optimize`] runs
/// offline and what the real-time adversary runs online, from the state it observes.
pub struct Planner<'a> {
    pub(super) ctx: Context<'a>,
    pub(super) env: EnvRef,
    pub(super) master: Worker,
    pub(super) workers: Vec<Worker>,
    /// Time in the optimizer's ask/tell (driver thread).
    pub optimizer_time: Duration,
    /// Candidate rollouts evaluated so far.
    pub rollouts: usize,
    /// The last partition's best point (the warm start of the next).
    pub(super) last_point: Option<Vec<f64>>,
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
    pub(super) fn try_alternating(&mut self, start: &PartitionStart, budget: usize, plan: &mut Plan) {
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
    pub(super) fn commit_into(
        &mut self,
        start: &PartitionStart,
        plan: &Plan,
        record: Option<&mut Record>,
    ) -> (f64, bool) {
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
    pub(super) fn advance_shadows(
        &mut self,
        start: &PartitionStart,
        plan: &Plan,
        nominal: f64,
        shadows: &mut [Shadow],
    ) -> f64 {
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
    pub(super) fn new_shadows(&mut self, robust: &Robustness) -> Vec<Shadow> {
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

    pub(super) fn timers(&self) -> Timers {
        let mut timers = Timers::default();
        self.workers.iter().for_each(|w| timers.add(&w.timers));
        timers
    }
}
