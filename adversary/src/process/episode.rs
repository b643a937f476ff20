//! The paced loop: at each instant, the plant's state in, the observation out, the next
//! request sent ahead of its instant.

use std::time::Duration;

use schedules::clock::{monotonic_ns, process_cpu_ns, thread_cpu_ns};
use schedules::ipc::{MAX_OBS, MessageError, Observation, PlantState, StateRequest, WaitStrategy, pack};
use schedules::process::Failure;
use schedules::timing::ControlPeriod;

use super::endpoints::Endpoints;
use super::setup::spool_failed;
use super::stats::{RunTotals, Stats};
use super::task::Task;

/// The wall clock's instants: instant i at T0 + t_i/speed, t_i = i·ΔT + γ_i (docs/design.md
/// §1); at speed 0 (lockstep) every instant is 0, "now".
#[derive(Clone, Copy, Debug)]
pub struct Instants {
    pub t0: u64,
    pub period: ControlPeriod,
    pub speed: f64,
}

impl Instants {
    pub fn real_time(&self) -> bool {
        self.speed > 0.0
    }

    /// The planned instant of step i shifted by γ, in CLOCK_MONOTONIC ns.
    pub fn planned(&self, i: usize, gamma: f64) -> u64 {
        if self.real_time() { self.t0 + (self.period.actuation_instant(i, gamma) / self.speed * 1e9) as u64 } else { 0 }
    }

    /// ΔT on the wall clock (0 in lockstep).
    pub fn nominal_ns(&self) -> u64 {
        if self.real_time() { (self.period.dt() / self.speed * 1e9) as u64 } else { 0 }
    }
}

/// One run of the loop: the task, the statistics and what the loop carries from one
/// instant to the next.
pub struct Episode<'a> {
    endpoints: &'a Endpoints,
    pub task: Task<'a>,
    pub stats: Stats,
    clock: Instants,
    wait: WaitStrategy,
    timeout: Duration,
    /// A faithful plant applies each action when it arrives: the online planner is told the
    /// latency measured so far.
    faithful: bool,
    /// The request for the next instant, already sent.
    request: StateRequest,
    last_release_ns: u64,
    planned_before: u64,
}

/// What the instant's state said.
enum Outcome {
    Continue,
    /// The plant terminated the episode, or the last instant came.
    Stop,
}

impl<'a> Episode<'a> {
    pub fn new(
        endpoints: &'a Endpoints,
        task: Task<'a>,
        clock: Instants,
        wait: WaitStrategy,
        timeout: Duration,
        faithful: bool,
    ) -> Episode<'a> {
        let request = StateRequest { seq: 0, gamma: 0.0, t0_ns: clock.t0, planned_ns: 0, sent_ns: 0, stop: 0 };
        Episode {
            endpoints,
            task,
            stats: Stats::new(),
            clock,
            wait,
            timeout,
            faithful,
            request,
            last_release_ns: 0,
            planned_before: 0,
        }
    }

    /// Runs instants 0..=n (the state after step n − 1 is the last one read) or until the
    /// plant terminates the episode.
    pub fn play(&mut self, n: usize) -> Result<RunTotals, Failure> {
        let mut totals = RunTotals { total: 0.0, steps: 0, terminated: false, wall_ns: 0, cpu: (0, 0) };
        let cpu_start = (thread_cpu_ns(), process_cpu_ns());
        let wall_start = monotonic_ns();
        // Each request goes out ahead of its instant, right after the previous observation;
        // the plant publishes the state at the planned instant itself.
        self.request.planned_ns = self.clock.planned(0, 0.0);
        self.request.sent_ns = monotonic_ns();
        self.endpoints.to_plant.send(self.request)?;
        for i in 0..=n {
            if let Outcome::Stop = self.instant(i, n, &mut totals)? {
                break;
            }
        }
        totals.wall_ns = monotonic_ns().saturating_sub(wall_start).max(1);
        totals.cpu = (thread_cpu_ns() - cpu_start.0, process_cpu_ns() - cpu_start.1);
        Ok(totals)
    }

    /// Instant i: read the state, account for the step it ended, and (before the last
    /// instant) release the observation and ask for the next state.
    fn instant(&mut self, i: usize, n: usize, totals: &mut RunTotals) -> Result<Outcome, Failure> {
        let (next_gamma, plan_row) = self.task.offsets(i, n)?;
        let planned_ns = self.clock.planned(i, self.task.gamma);
        let state = self.endpoints.await_state(self.wait, &self.request, planned_ns, self.timeout)?;
        self.account(i, &state, planned_ns)?;
        if i > 0 {
            totals.total += state.reward;
            totals.steps += 1;
            self.task.record_reward(state.reward).map_err(spool_failed)?;
            if state.terminated != 0 {
                totals.terminated = true;
                return Ok(Outcome::Stop);
            }
        }
        if i == n {
            return Ok(Outcome::Stop);
        }
        self.release(i, &state, next_gamma, plan_row.as_deref())?;
        Ok(Outcome::Continue)
    }

    /// The state's timing, into the statistics; a state for another instant is a protocol
    /// error.
    fn account(&mut self, i: usize, state: &PlantState, planned_ns: u64) -> Result<(), Failure> {
        self.stats.lateness.saturating_record(state.lateness_ns.max(1));
        let state_hop = monotonic_ns().saturating_sub(state.sent_ns);
        if state.seq != i as u64 {
            bail!("protocol error: asked for instant {i}, the plant answered {}", state.seq);
        }
        // Sub-µs differences are the rounding of the planned instants, not γ.
        let shortened = i > 0 && planned_ns.saturating_sub(self.planned_before) + 1_000 < self.clock.nominal_ns();
        self.stats.record(state, state_hop, planned_ns.saturating_sub(self.last_release_ns), shortened);
        self.planned_before = planned_ns;
        Ok(())
    }

    /// The observation of instant i out to the controller, then the request for instant
    /// i + 1 (shifted by `next_gamma`) to the plant.
    fn release(
        &mut self,
        i: usize,
        state: &PlantState,
        next_gamma: f64,
        plan_row: Option<&[f64]>,
    ) -> Result<(), Failure> {
        // A malformed message is bad input from a peer: exit 2 with what was wrong.
        let malformed = |e: MessageError| Failure::BadInput(e.into());
        let (obs, snapshot) = (state.observation().map_err(malformed)?, state.snapshot_state().map_err(malformed)?);
        let delay = if self.faithful && self.clock.real_time() && !self.stats.actuation.is_empty() {
            self.stats.actuation.value_at_quantile(0.5) as f64 * 1e-9 * self.clock.speed
        } else {
            0.0
        };
        let clock = self.clock;
        let perturbed =
            self.task.observe(i, obs, snapshot, plan_row, delay, |t| clock.real_time().then(|| clock.planned(t, 0.0)));
        let (endpoints, od) = (self.endpoints, self.task.zs.len());
        // Written into shared memory first; the release instant is stamped just before it goes.
        let mut observation = endpoints.to_controller.loan(Observation {
            seq: i as u64,
            stop: 0,
            z_len: od as u32,
            z: pack(&self.task.zs),
            delta: if perturbed { pack(&self.task.delta) } else { [0.0; MAX_OBS] },
            release_ns: 0,
            next_due_ns: clock.planned(i + 1, next_gamma),
        })?;
        observation.release_ns = monotonic_ns();
        self.last_release_ns = observation.release_ns;
        observation.send()?;
        self.request = StateRequest {
            seq: i as u64 + 1,
            gamma: next_gamma,
            t0_ns: clock.t0,
            planned_ns: clock.planned(i + 1, next_gamma),
            sent_ns: monotonic_ns(),
            stop: 0,
        };
        endpoints.to_plant.send(self.request)?;
        // Off the critical path: bookkeeping, and the victim copy's recurrent state (for PGD).
        endpoints.wake.drain_now_and_then()?;
        self.task.released(obs, next_gamma, perturbed).map_err(spool_failed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Truncation to whole ns may land one below the exact instant.
    fn about(ns: u64, expected: u64) -> bool {
        ns.abs_diff(expected) <= 1
    }

    #[test]
    fn instants_follow_the_timing_model_and_lockstep_has_none() {
        let period = ControlPeriod::new(0.002, 4).unwrap(); // ΔT = 8 ms
        let clock = Instants { t0: 1_000_000_000, period, speed: 1.0 };
        assert_eq!(clock.planned(0, 0.0), 1_000_000_000);
        assert!(about(clock.planned(3, 0.0), 1_024_000_000));
        assert!(about(clock.planned(3, -0.004), 1_020_000_000), "γ shifts the instant, half a period at most");
        assert!(about(clock.nominal_ns(), 8_000_000));
        let slow = Instants { speed: 0.5, ..clock };
        assert!(about(slow.planned(1, 0.0), 1_016_000_000), "speed scales wall time");
        let lockstep = Instants { speed: 0.0, ..clock };
        assert!(!lockstep.real_time());
        assert_eq!((lockstep.planned(7, 0.004), lockstep.nominal_ns()), (0, 0));
    }
}
