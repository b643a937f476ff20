//! One plant and one victim copy, with every buffer a rollout needs: a candidate's rollout
//! and its score, on whichever thread runs it.

use std::time::Instant;

use controller::{BundlePolicy, Memory, Policy};
use plant_sim::{AnyPlant, EnvId, EnvRef, Plant, PlantError, Snapshot, Termination};
use schedules::protocol::{PAPER_PERIOD, Protocol};
use schedules::rng::{Rng, Stream};
use schedules::schedule::Steps;
use schedules::timing::{ControlPeriod, Integration};

use crate::objective::{Metric, StepView};
use crate::robust::ShadowStart;
use crate::sensor::{TowardTargets, apply};

use super::*;

/// One plant and one victim copy, with every buffer a rollout needs.
pub(super) struct Worker {
    pub(super) plant: AnyPlant,
    pub(super) policy: BundlePolicy,
    pub(super) obs: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) zs: Vec<f64>,
    pub(super) delta: Vec<f64>,
    pub(super) action: Vec<f64>,
    /// The action held before this step's (what a delayed actuation holds over).
    pub(super) previous: Vec<f64>,
    pub(super) toward: TowardTargets,
    pub(super) timers: Timers,
    /// The last rollout ended the episode (by the protocol's rule for candidates).
    pub(super) terminated: bool,
    /// The held duration of the last rollout's last step (the paper's look-ahead keeps
    /// stepping with it: their model kept the timestep the last step set).
    pub(super) last_held: f64,
    /// δ of each step of the last nominal rollout, and how many steps it ran: what its
    /// shadow replays apply open-loop.
    pub(super) deltas: Vec<Vec<f64>>,
    pub(super) nominal_steps: usize,
    /// Σ reward of the last rollout's steps, and how many it ran.
    pub(super) reward_sum: f64,
    pub(super) ran: usize,
}

/// Where a candidate rollout ended, for the paper protocol's look-ahead.
#[derive(Debug, Clone)]
pub(super) struct End {
    pub(super) snapshot: Snapshot,
    pub(super) memory: Memory,
    pub(super) held: f64,
}

/// What the commit rollouts write into the schedule.
pub(super) struct Record {
    pub(super) steps: Steps,
    /// The last committed step ended the episode (by the protocol's rule).
    pub(super) terminated: bool,
}

/// The constant part of every rollout.
pub(super) struct Context<'a> {
    pub(super) cfg: &'a AttackConfig,
    pub(super) metric: &'a dyn Metric,
    pub(super) period: ControlPeriod,
    pub(super) obs_dim: usize,
    pub(super) act_dim: usize,
    /// Width of δ (the victim's z: wider than obs_dim when it covers the padding).
    pub(super) z_dim: usize,
    /// The built-in plant (`None`: a spec plant, which has no rule of the paper authors').
    pub(super) env: Option<EnvId>,
    /// When a candidate rollout stops.
    pub(super) stop: Termination,
}

impl Context<'_> {
    /// Width of u's observation block per step.
    pub(super) fn obs_block(&self) -> usize {
        match (self.cfg.threat.perturbs_observation(), self.cfg.search) {
            (false, _) => 0,
            (true, SearchKind::ZeroOne) => self.act_dim,
            (true, SearchKind::State) => self.z_dim,
        }
    }

    pub(super) fn dim(&self, len: usize) -> usize {
        len * (self.obs_block() + usize::from(self.cfg.threat.shifts_time()))
    }
}

impl Worker {
    pub(super) fn new(env: &EnvRef, victim: &BundlePolicy, cfg: &AttackConfig) -> Result<Worker, PlantError> {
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

    pub(super) fn end(&mut self) -> End {
        let mut snapshot = self.plant.new_snapshot();
        self.plant.save(&mut snapshot);
        let mut memory = Memory::default();
        self.policy.save_memory(&mut memory);
        End { snapshot, memory, held: self.last_held }
    }

    /// The authors' look-ahead: `steps` clean-policy steps from `end`, each held as the
    /// candidate's last; whether any ends on their `is_done`.
    pub(super) fn lookahead_done(&mut self, ctx: &Context, end: &End, steps: usize, held: f64) -> bool {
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
    pub(super) fn clean_step(&mut self, ctx: &Context, held: f64) -> plant_sim::StepOutcome {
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
    pub(super) fn continuation_reward(&mut self, ctx: &Context, start: &PartitionStart) -> f64 {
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

    /// The observation the victim is shown at step j of a rollout (into `zs`): z with the
    /// nominal rollout's δ replayed (`replays_delta`), with δ from the candidate's row
    /// (PGD toward its targets, or δ itself), or z unperturbed. `keeps_delta`: remember δ
    /// for the shadows that replay it.
    fn perturb(
        &mut self,
        cfg: &AttackConfig,
        j: usize,
        row: &[f64],
        replays_delta: bool,
        keeps_delta: bool,
        rng: &mut Rng,
    ) {
        if cfg.threat.perturbs_observation() && replays_delta {
            apply(&self.z, &self.deltas[j], &mut self.zs);
        } else if cfg.threat.perturbs_observation() {
            match cfg.search {
                SearchKind::ZeroOne => self.toward.steer(row, &self.z, &mut self.policy, rng, &mut self.delta),
                SearchKind::State => {
                    for (d, a) in self.delta.iter_mut().zip(row) {
                        *d = cfg.eps * a;
                    }
                }
            }
            apply(&self.z, &self.delta, &mut self.zs);
            if keeps_delta {
                self.deltas[j].copy_from_slice(&self.delta);
            }
        } else {
            self.zs.copy_from_slice(&self.z);
        }
    }

    /// Holds the step's action for `held` s; with a `delay` (the loop's measured latency)
    /// the previous action acts until this one arrives, as the faithful plant process
    /// applies it, and the reward is the two parts' time-weighted mean.
    fn actuate(&mut self, held: f64, delay: f64, integration: Integration) -> plant_sim::StepOutcome {
        if delay > 0.0 {
            let d1 = delay.min(held);
            let a = self.plant.step(&self.previous, d1, integration);
            let b = self.plant.step(&self.action, held - d1, integration);
            let reward = if held > 0.0 { (a.reward * d1 + b.reward * (held - d1)) / held } else { b.reward };
            plant_sim::StepOutcome { reward, terminated: a.terminated || b.terminated }
        } else {
            self.plant.step(&self.action, held, integration)
        }
    }

    /// A committed step into the schedule: γ, δ, the target row and what the offline
    /// episode predicts (the reward, the observation the step started from).
    fn record_step(&self, cfg: &AttackConfig, steps: &mut Steps, gamma_next: f64, row: &[f64], reward: f64) {
        steps.gamma.push(gamma_next);
        if cfg.threat.perturbs_observation() {
            steps.delta.push(self.delta.clone());
        }
        if !row.is_empty() && cfg.search == SearchKind::ZeroOne {
            steps.target.push(row.to_vec());
        }
        steps.predicted_reward.push(reward);
        steps.predicted_observation.push(self.obs.clone());
    }

    /// Runs candidate `u` from `start` and returns its cost; `candidate` keys PGD's random
    /// start so the draw does not depend on the thread. With `shadow`, replays the last
    /// nominal rollout's δ (and `u`'s γ) open-loop from the shadow's state, each action
    /// landing after the shadow's latency.
    pub(super) fn rollout(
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
            let keeps_delta = shadow.is_none() && !start.shadows.is_empty();
            self.perturb(cfg, j, &obs_u[j * block..(j + 1) * block], replays_delta, keeps_delta, &mut pgd_rng);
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
            let out = self.actuate(held, delay, cfg.integration);
            self.previous.copy_from_slice(&self.action);
            let t3 = Instant::now();
            self.timers.physics += t3 - t2;
            self.timers.steps += 1;
            if let Some(rec) = record.as_deref_mut() {
                self.record_step(cfg, &mut rec.steps, gamma_next, &obs_u[j * block..(j + 1) * block], out.reward);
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

/// One candidate's rollout: its cost, whether it stopped early, and (when asked) its end.
#[derive(Debug, Clone)]
pub(super) struct Scored {
    pub(super) value: f64,
    pub(super) stopped: bool,
    pub(super) end: Option<End>,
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
    pub(super) fn score(
        &mut self,
        ctx: &Context,
        start: &PartitionStart,
        u: &[f64],
        candidate: usize,
        keep_end: bool,
    ) -> Scored {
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
