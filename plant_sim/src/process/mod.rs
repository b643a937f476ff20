//! The plant process: owns MuJoCo and simulated time.
//!
//! Each instant i: the adversary's request for t_i arrives ahead of time (right after
//! observation i − 1: the adversary, as the scheduler, has decided γ_i by then); as soon as
//! action i − 1 is in, the plant integrates the hold [t_{i−1}, t_i), then publishes the
//! state at the wall instant T0 + t_i/speed itself (sleep, then spin with yields). The
//! physics and one hop are off the loop's critical path.
//!
//! `ideal` actuation applies action i at t_i (the paper's zero-latency assumption, and the
//! offline search's; it waits for the action, so the result is exact at any speed, and one
//! that arrives after t_{i+1} counts as a deadline miss); `faithful` applies it at its
//! measured arrival, holding action i − 1 until then, and holds i − 1 over the whole window
//! when action i has not arrived by t_{i+1} (a miss), so the machine's real latency acts on
//! the plant.
//!
//! `hold` is the plant's work of an instant (the integration and the state it reports),
//! `controller_inbox` the controller's actions checked against the contract, and this
//! module the served loop between them; `src/bin/plant_sim.rs` parses and reports.

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use schedules::clock::{monotonic_ns, wait_until_ns};
use schedules::ipc::{
    Bus, Inbox, MAX_ACT, MAX_BODIES, MAX_OBS, MAX_SNAPSHOT, Outbox, Participant, PlantPoses, PlantState, Poses,
    Requests, StateRequest, States, TuningRequest, WaitStrategy, Wakeup, pack, recv_due, tune_current_thread,
};
use schedules::process::Failure;
use schedules::schedule::{Actuation, Schedule};

use crate::{AnyPlant, EnvRef, InitialState, Plant};

/// Ends with a runtime failure (exit 1).
macro_rules! bail {
    ($($t:tt)*) => { return Err(schedules::process::Failure::Runtime(anyhow::anyhow!($($t)*))) };
}

mod controller_inbox;
mod hold;

use controller_inbox::ControllerInbox;
use hold::{Loop, StepReport};

#[derive(Debug, Parser)]
#[command(
    name = "plant_sim",
    about = "Zero-One testbed: the MuJoCo plant process (started by `zo replay`, or by hand)"
)]
pub struct Args {
    /// Session name shared by the three processes.
    #[arg(long)]
    pub session: String,
    /// The schedule: the env, the initial state and the integration mode come from it.
    #[arg(long, value_name = "SCHEDULE.json")]
    pub schedule: PathBuf,
    /// ideal (apply action i at t_i) or faithful (at its measured arrival).
    #[arg(long, default_value_t = Actuation::Ideal)]
    pub actuation: Actuation,
    /// Wall-time scale: sim t ↔ wall T0 + t/speed; 0 = lockstep as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    #[command(flatten)]
    pub real_time: schedules::process::LoopArgs,
    /// Give up when no request arrives for this long (the adversary died), or the
    /// controller's hello does not.
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
    /// Give up when an action owed does not arrive for this long (the controller hangs or
    /// died). Short in every mode: an observation is answered at once, even online.
    #[arg(long, default_value_t = 5.0)]
    pub action_timeout_s: f64,
    /// What the run's messages call the controller (`zo replay --controller-cmd` passes its
    /// command line).
    #[arg(long, default_value = "controller")]
    pub controller_name: String,
}

/// Serves the run of `args.session` until the adversary's stop (or a failure).
pub fn run(args: &Args) -> Result<(), Failure> {
    let (mut lp, bodies) = plant_of(args)?;
    let _tuning = tune_current_thread(&TuningRequest { cpu: args.real_time.cpu, ..TuningRequest::default() });
    let bus = Bus::join(&args.session, Participant::Plant)?;
    let wake = bus.wakeup(Participant::Plant)?;
    let mut server = Server {
        to_adversary: bus.outbox::<States>(Participant::Adversary)?,
        to_recorder: bus.outbox::<Poses>(Participant::Recorder)?,
        controller: ControllerInbox {
            actions: bus.inbox::<schedules::ipc::Actions>()?,
            name: args.controller_name.clone(),
            act_width: lp.plant.act_dim(),
            last_seq: None,
            last_heard_ns: 0,
            last_compute_ns: u64::MAX,
        },
        requests: bus.inbox::<Requests>()?,
        wake,
        wait: args.real_time.wait_strategy(),
        args,
        bodies,
    };
    server.controller.await_hello(&bus, &server.wake, lp.obs.len(), args.timeout_s)?;
    server.controller.last_heard_ns = monotonic_ns();
    server.serve(&mut lp)
}

/// The schedule's plant at its initial state, checked against what messages carry; and the
/// number of bodies whose poses go to the recorder.
fn plant_of(args: &Args) -> Result<(Loop, usize), Failure> {
    let schedule = Schedule::read(&args.schedule).map_err(|e| Failure::BadInput(e.into()))?;
    let env = EnvRef::from_header(&schedule.header)
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("schedule header.env: {e}")))?;
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        return Err(Failure::BadInput(anyhow::anyhow!("--speed {}: must be ≥ 0", args.speed)));
    }
    let mut plant = AnyPlant::new(&env).context("cannot build the plant")?;
    let init = InitialState {
        qpos: schedule.header.initial_state.qpos.clone(),
        qvel: schedule.header.initial_state.qvel.clone(),
    };
    plant.reset_to(&init).map_err(|e| Failure::BadInput(e.into()))?;
    let n = plant.obs_dim();
    const _: () = assert!(crate::MAX_OBS_WIDTH == MAX_OBS && crate::MAX_ACT_WIDTH == MAX_ACT);
    if n > MAX_OBS {
        return Err(Failure::Runtime(anyhow::anyhow!("{env} observations are {n} wide, messages carry {MAX_OBS}")));
    }
    let snapshot = plant.new_snapshot();
    if snapshot.as_slice().len() > MAX_SNAPSHOT {
        return Err(Failure::Runtime(anyhow::anyhow!(
            "{env}'s snapshot has {} values, messages carry {MAX_SNAPSHOT}",
            snapshot.as_slice().len()
        )));
    }
    let (period, bodies) = (plant.period(), plant.body_names().len().min(MAX_BODIES));
    let faithful = args.actuation == Actuation::Faithful && args.speed > 0.0;
    Ok((Loop::new(plant, schedule.header.integration, period, faithful, args.speed, snapshot), bodies))
}

/// A state's send time, and how late that is after its planned instant (0 in lockstep).
fn stamps(real_time: bool, planned_ns: u64) -> (u64, u64) {
    let now = monotonic_ns();
    (now, if real_time { now.saturating_sub(planned_ns) } else { 0 })
}

/// The plant's ends of the run's services.
struct Server<'a> {
    to_adversary: Outbox<PlantState>,
    to_recorder: Outbox<PlantPoses>,
    controller: ControllerInbox,
    requests: Inbox<StateRequest>,
    wake: Wakeup,
    wait: WaitStrategy,
    args: &'a Args,
    bodies: usize,
}

impl Server<'_> {
    fn real_time(&self) -> bool {
        self.args.speed > 0.0
    }

    /// Answers the adversary's requests, one instant each, until its stop.
    fn serve(&mut self, lp: &mut Loop) -> Result<(), Failure> {
        let mut expected = 0u64;
        let mut report = StepReport::none();
        let mut last_state: Option<PlantState> = None;
        let mut previous: Option<StateRequest> = None;
        loop {
            let due = previous.map_or(0, |r| r.planned_ns);
            let timeout_ns = (self.args.timeout_s * 1e9) as u64;
            let Some(request) = recv_due(&self.requests, &self.wake, self.wait, due, monotonic_ns() + timeout_ns)?
            else {
                bail!("no request from the adversary for {:.1} s: it has stopped or died", self.args.timeout_s);
            };
            let arrived = monotonic_ns();
            if request.stop != 0 {
                return Ok(());
            }
            if let Some(last) = last_state.filter(|s| s.seq == request.seq) {
                // The adversary asked again (its first request may race the connection).
                self.to_adversary.send(last)?;
                continue;
            }
            if request.seq != expected {
                bail!("protocol error: expected a request for instant {expected}, got {}", request.seq);
            }
            if let Some(prev) = previous {
                report = self.hold(lp, &prev, &request)?;
            }
            last_state = Some(self.publish(lp, &request, &report, arrived)?);
            previous = Some(request);
            expected = request.seq + 1;
        }
    }

    /// Action i − 1 (`prev`'s), then its hold up to `request`'s instant. Ideal actuation
    /// waits for the action however late (exact at any speed); faithful until t_i, then
    /// holds the action before it over the window.
    fn hold(&mut self, lp: &mut Loop, prev: &StateRequest, request: &StateRequest) -> Result<StepReport, Failure> {
        let action_timeout_ns = (self.args.action_timeout_s * 1e9) as u64;
        if prev.seq == 0 {
            // The first action is owed from now (online, the search before the run may
            // have taken minutes since the hello).
            self.controller.last_heard_ns = monotonic_ns();
        }
        let give_up = if lp.faithful { request.planned_ns } else { monotonic_ns() + action_timeout_ns };
        let fresh = self.controller.await_action(&self.wake, self.wait, prev.seq, give_up)?;
        // Faithful actuation holds the last action through a miss, but not forever.
        let silent = monotonic_ns().saturating_sub(self.controller.last_heard_ns) > action_timeout_ns;
        if fresh.is_none() && (!lp.faithful || silent) {
            bail!(
                "no action from the controller `{}` for {:.1} s: it hangs, or has stopped",
                self.controller.name,
                self.args.action_timeout_s
            );
        }
        let late = self.real_time() && fresh.is_some_and(|(_, t)| t > request.planned_ns);
        let mut report = lp.hold(prev, request.gamma, fresh, late);
        report.controller_compute_ns = std::mem::replace(&mut self.controller.last_compute_ns, u64::MAX);
        Ok(report)
    }

    /// State i to the adversary at its planned instant, then the bodies' poses to the
    /// recorder; returns the state as sent (for a repeated request).
    fn publish(
        &mut self,
        lp: &mut Loop,
        request: &StateRequest,
        report: &StepReport,
        arrived: u64,
    ) -> Result<PlantState, Failure> {
        let real_time = self.real_time();
        // Written into shared memory before the wait: only the stamps go in after it.
        let mut state = lp.state(request.seq, report, arrived.saturating_sub(request.sent_ns));
        let mut loan = self.to_adversary.loan(state)?;
        if real_time {
            wait_until_ns(request.planned_ns, 100_000);
        }
        (loan.sent_ns, loan.lateness_ns) = stamps(real_time, request.planned_ns);
        let (sent_ns, lateness_ns) = (loan.sent_ns, loan.lateness_ns);
        loan.send()?;
        (state.sent_ns, state.lateness_ns) = (sent_ns, lateness_ns);
        self.wake.drain_now_and_then()?;
        let (pos, quat) = lp.plant.body_poses();
        let bodies = self.bodies;
        self.to_recorder.send(PlantPoses {
            seq: request.seq,
            t_sim: lp.plant.time(),
            bodies: bodies as u32,
            pos: pack(&pos[..3 * bodies]),
            quat: pack(&quat[..4 * bodies]),
        })?;
        Ok(state)
    }
}
