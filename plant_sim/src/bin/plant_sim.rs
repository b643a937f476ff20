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

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use plant_sim::{AnyPlant, EnvRef, InitialState, Plant, StepOutcome};
use schedules::contract::{Arrival, CONTRACT_VERSION, ContractError, Hellos, check_action, check_hello};
use schedules::ipc::{
    Action, Actions, Bus, Inbox, MAX_ACT, MAX_BODIES, MAX_OBS, MAX_SNAPSHOT, Participant, PlantPoses, PlantState,
    Poses, Requests, StateRequest, States, TuningRequest, WaitStrategy, Wakeup, monotonic_ns, pack, process_cpu_ns,
    recv_due, tune_current_thread, wait_until_ns,
};
use schedules::process::Failure;
use schedules::schedule::{Actuation, Schedule};
use schedules::timing::{ControlPeriod, Integration};

#[derive(Debug, Parser)]
#[command(
    name = "plant_sim",
    about = "Zero-One testbed: the MuJoCo plant process (started by `zo replay`, or by hand)"
)]
struct Args {
    /// Session name shared by the three processes.
    #[arg(long)]
    session: String,
    /// The schedule: the env, the initial state and the integration mode come from it.
    #[arg(long, value_name = "SCHEDULE.json")]
    schedule: PathBuf,
    /// ideal (apply action i at t_i) or faithful (at its measured arrival).
    #[arg(long, default_value_t = Actuation::Ideal)]
    actuation: Actuation,
    /// Wall-time scale: sim t ↔ wall T0 + t/speed; 0 = lockstep as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    #[command(flatten)]
    real_time: schedules::process::LoopArgs,
    /// Give up when no request arrives for this long (the adversary died), or the
    /// controller's hello does not.
    #[arg(long, default_value_t = 5.0)]
    timeout_s: f64,
    /// Give up when an action owed does not arrive for this long (the controller hangs or
    /// died). Short in every mode: an observation is answered at once, even online.
    #[arg(long, default_value_t = 5.0)]
    action_timeout_s: f64,
    /// What the run's messages call the controller (`zo replay --controller-cmd` passes its
    /// command line).
    #[arg(long, default_value = "controller")]
    controller_name: String,
}

/// Ends `run` with a runtime failure (exit 1).
macro_rules! bail {
    ($($t:tt)*) => { return Err(Failure::Runtime(anyhow::anyhow!($($t)*))) };
}

fn main() -> std::process::ExitCode {
    let result = schedules::process::die_with_parent().and_then(|()| run(Args::parse()));
    let result = result.inspect_err(|failure| eprintln!("plant_sim: error: {failure}"));
    result.map_or_else(|failure| failure.exit_code(), |()| std::process::ExitCode::SUCCESS)
}

/// The action in force.
#[derive(Clone, Copy)]
struct Held {
    action: [f64; MAX_ACT],
}

/// What the hold of step i produced, reported with state i + 1.
#[derive(Clone, Copy)]
struct StepReport {
    outcome: StepOutcome,
    missed: bool,
    hop_ns: u64,
    actuation_error_ns: u64,
    observation_hop_ns: u64,
    action_hop_ns: u64,
    controller_compute_ns: u64,
    controller_cpu_ns: u64,
}

impl StepReport {
    fn none() -> StepReport {
        StepReport {
            outcome: StepOutcome { reward: 0.0, terminated: false },
            missed: false,
            hop_ns: u64::MAX,
            actuation_error_ns: u64::MAX,
            observation_hop_ns: u64::MAX,
            action_hop_ns: u64::MAX,
            controller_compute_ns: u64::MAX,
            controller_cpu_ns: 0,
        }
    }
}

/// The plant's side of the loop: the simulator and what it must remember between instants.
struct Loop {
    plant: AnyPlant,
    mode: Integration,
    period: ControlPeriod,
    faithful: bool,
    speed: f64,
    obs: Vec<f64>,
    snapshot: plant_sim::Snapshot,
    held: Option<Held>,
    controller_cpu_ns: u64,
}

impl Loop {
    /// Integrates the hold of step i (γ_i of `request`, the request of instant i, →
    /// `gamma_next`) with `fresh` (action i and its arrival time) or, when it did not come,
    /// the action held before it.
    fn hold(
        &mut self,
        request: &StateRequest,
        gamma_next: f64,
        fresh: Option<(Action, u64)>,
        late: bool,
    ) -> StepReport {
        let i = request.seq as usize;
        let m = self.plant.act_dim();
        let mut report = StepReport::none();
        report.controller_cpu_ns = self.controller_cpu_ns;
        let d = self.period.hold_duration(request.gamma, gamma_next);
        let previous = self.held;
        let current = match fresh {
            Some((a, arrival)) => {
                report.hop_ns = arrival.saturating_sub(a.release_ns);
                report.action_hop_ns = arrival.saturating_sub(a.sent_ns);
                report.observation_hop_ns = a.observation_hop_ns;
                report.actuation_error_ns =
                    if self.speed > 0.0 { arrival.saturating_sub(request.planned_ns) } else { report.hop_ns };
                self.controller_cpu_ns = a.cpu_ns;
                report.controller_cpu_ns = a.cpu_ns;
                Held { action: a.action }
            }
            None => previous.unwrap_or(Held { action: [0.0; MAX_ACT] }),
        };
        report.missed = fresh.is_none() || late;
        report.outcome = match (self.faithful, previous, fresh) {
            (true, Some(prev), Some((_, arrival_ns))) => {
                // Action i takes effect at its arrival: hold action i − 1 until then.
                let planned = self.period.actuation_instant(i, request.gamma);
                let arrival = arrival_ns.saturating_sub(request.t0_ns) as f64 * 1e-9 * self.speed;
                let d1 = (arrival - planned).clamp(0.0, d);
                let a = self.plant.step(&prev.action[..m], d1, self.mode);
                let b = self.plant.step(&current.action[..m], d - d1, self.mode);
                let r = if d > 0.0 { (a.reward * d1 + b.reward * (d - d1)) / d } else { b.reward };
                StepOutcome { reward: r, terminated: a.terminated || b.terminated }
            }
            _ => self.plant.step(&current.action[..m], d, self.mode),
        };
        self.held = Some(current);
        report
    }

    fn state(&mut self, seq: u64, report: &StepReport, request_hop_ns: u64) -> PlantState {
        self.plant.observe(&mut self.obs);
        self.plant.save(&mut self.snapshot);
        let snap = self.snapshot.as_slice();
        PlantState {
            seq,
            t_sim: self.plant.time(),
            reward: report.outcome.reward,
            terminated: report.outcome.terminated as u8,
            missed: report.missed as u8,
            obs_len: self.obs.len() as u32,
            obs: pack(&self.obs),
            sent_ns: 0,
            lateness_ns: 0,
            hop_ns: report.hop_ns,
            actuation_error_ns: report.actuation_error_ns,
            request_hop_ns,
            observation_hop_ns: report.observation_hop_ns,
            action_hop_ns: report.action_hop_ns,
            controller_compute_ns: report.controller_compute_ns,
            plant_cpu_ns: process_cpu_ns(),
            controller_cpu_ns: report.controller_cpu_ns,
            snapshot_len: snap.len() as u32,
            snapshot: pack(snap),
        }
    }
}

/// A state's send time, and how late that is after its planned instant (0 in lockstep).
fn stamps(real_time: bool, planned_ns: u64) -> (u64, u64) {
    let now = monotonic_ns();
    (now, if real_time { now.saturating_sub(planned_ns) } else { 0 })
}

/// The controller as the plant hears it: its actions, checked against the contract
/// (`schedules::contract`), and when it was last heard from.
struct ControllerInbox {
    actions: Inbox<Action>,
    name: String,
    act_width: usize,
    last_seq: Option<u64>,
    last_heard_ns: u64,
    /// The compute of the latest action received, applied or late (`u64::MAX`: none since
    /// the last report): a controller too slow for the period still shows its compute.
    last_compute_ns: u64,
}

impl ControllerInbox {
    fn broke(&self, e: ContractError) -> Failure {
        Failure::Runtime(anyhow::anyhow!("the controller `{}` broke the contract: {e}", self.name))
    }

    /// Waits for action `seq` until `give_up_ns`; an earlier observation's answer arriving
    /// late is dropped (faithful actuation already held the action before it).
    fn await_action(
        &mut self,
        wake: &Wakeup,
        wait: WaitStrategy,
        seq: u64,
        give_up_ns: u64,
    ) -> Result<Option<(Action, u64)>, Failure> {
        while let Some(a) = recv_due(&self.actions, wake, wait, 0, give_up_ns)? {
            let arrived = monotonic_ns();
            let verdict = check_action(&a, self.act_width, self.last_seq, seq).map_err(|e| self.broke(e))?;
            self.last_seq = Some(a.seq);
            self.last_heard_ns = arrived;
            self.last_compute_ns = match a.observation_hop_ns {
                0 => u64::MAX,
                hop => a.sent_ns.saturating_sub(a.release_ns.saturating_add(hop)),
            };
            if verdict == Arrival::Current {
                return Ok(Some((a, arrived)));
            }
        }
        Ok(None)
    }

    /// Waits for the controller's hello and checks it against the plant's widths.
    fn await_hello(&self, bus: &Bus, wake: &Wakeup, obs_width: usize, timeout_s: f64) -> Result<(), Failure> {
        let hellos = bus.inbox::<Hellos>()?;
        let give_up = monotonic_ns() + (timeout_s * 1e9) as u64;
        let Some(hello) = recv_due(&hellos, wake, WaitStrategy::Event, 0, give_up)? else {
            bail!(
                "the controller `{}` did not connect within {timeout_s:.1} s (no hello; contract version {CONTRACT_VERSION}, schedules/IPC.md)",
                self.name
            );
        };
        check_hello(&hello, obs_width, self.act_width).map_err(|e| self.broke(e))
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let schedule = Schedule::read(&args.schedule).map_err(|e| Failure::BadInput(e.into()))?;
    let env = EnvRef::from_header(&schedule.header)
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("schedule header.env: {e}")))?;
    let mode: Integration = schedule.header.integration;
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        return Err(Failure::BadInput(anyhow::anyhow!("--speed {}: must be ≥ 0", args.speed)));
    }
    let wait = args.real_time.wait_strategy();
    let mut plant = AnyPlant::new(&env).context("cannot build the plant")?;
    let init = InitialState {
        qpos: schedule.header.initial_state.qpos.clone(),
        qvel: schedule.header.initial_state.qvel.clone(),
    };
    plant.reset_to(&init).map_err(|e| Failure::BadInput(e.into()))?;
    let n = plant.obs_dim();
    const _: () = assert!(plant_sim::MAX_OBS_WIDTH == MAX_OBS && plant_sim::MAX_ACT_WIDTH == MAX_ACT);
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
    let period = plant.period();
    let bodies = plant.body_names().len().min(MAX_BODIES);
    let mut lp = Loop {
        plant,
        mode,
        period,
        faithful: args.actuation == Actuation::Faithful && args.speed > 0.0,
        speed: args.speed,
        obs: vec![0.0; n],
        snapshot,
        held: None,
        controller_cpu_ns: 0,
    };

    let _tuning = tune_current_thread(&TuningRequest { cpu: args.real_time.cpu, ..TuningRequest::default() });
    let bus = Bus::join(&args.session, Participant::Plant)?;
    let wake = bus.wakeup(Participant::Plant)?;
    let to_adversary = bus.outbox::<States>(Participant::Adversary)?;
    let to_recorder = bus.outbox::<Poses>(Participant::Recorder)?;
    let mut controller = ControllerInbox {
        actions: bus.inbox::<Actions>()?,
        name: args.controller_name.clone(),
        act_width: lp.plant.act_dim(),
        last_seq: None,
        last_heard_ns: 0,
        last_compute_ns: u64::MAX,
    };
    let requests = bus.inbox::<Requests>()?;
    let timeout_ns = (args.timeout_s * 1e9) as u64;
    let action_timeout_ns = (args.action_timeout_s * 1e9) as u64;
    controller.await_hello(&bus, &wake, n, args.timeout_s)?;
    controller.last_heard_ns = monotonic_ns();

    let mut expected = 0u64;
    let mut report = StepReport::none();
    let mut last_state: Option<PlantState> = None;
    let mut previous: Option<StateRequest> = None;
    let real_time = args.speed > 0.0;
    loop {
        let due = previous.map_or(0, |r| r.planned_ns);
        let Some(request) = recv_due(&requests, &wake, wait, due, monotonic_ns() + timeout_ns)? else {
            bail!("no request from the adversary for {:.1} s: it has stopped or died", args.timeout_s);
        };
        let arrived = monotonic_ns();
        if request.stop != 0 {
            return Ok(());
        }
        if let Some(last) = last_state.filter(|s| s.seq == request.seq) {
            // The adversary asked again (its first request may race the connection).
            to_adversary.send(last)?;
            continue;
        }
        if request.seq != expected {
            bail!("protocol error: expected a request for instant {expected}, got {}", request.seq);
        }
        if let Some(prev) = previous {
            // Action i − 1: ideal waits for it however late (exact at any speed); faithful
            // until t_i, then holds the action before it over the window.
            if prev.seq == 0 {
                // The first action is owed from now (online, the search before the run may
                // have taken minutes since the hello).
                controller.last_heard_ns = monotonic_ns();
            }
            let give_up = if lp.faithful { request.planned_ns } else { monotonic_ns() + action_timeout_ns };
            let fresh = controller.await_action(&wake, wait, prev.seq, give_up)?;
            // Faithful actuation holds the last action through a miss, but not forever.
            let silent = monotonic_ns().saturating_sub(controller.last_heard_ns) > action_timeout_ns;
            if fresh.is_none() && (!lp.faithful || silent) {
                bail!(
                    "no action from the controller `{}` for {:.1} s: it hangs, or has stopped",
                    controller.name,
                    args.action_timeout_s
                );
            }
            let late = real_time && fresh.is_some_and(|(_, t)| t > request.planned_ns);
            report = lp.hold(&prev, request.gamma, fresh, late);
            report.controller_compute_ns = std::mem::replace(&mut controller.last_compute_ns, u64::MAX);
        }
        // Written into shared memory before the wait: only the stamps go in after it.
        let mut state = lp.state(request.seq, &report, arrived.saturating_sub(request.sent_ns));
        let mut loan = to_adversary.loan(state)?;
        if real_time {
            wait_until_ns(request.planned_ns, 100_000);
        }
        (loan.sent_ns, loan.lateness_ns) = stamps(real_time, request.planned_ns);
        let (sent_ns, lateness_ns) = (loan.sent_ns, loan.lateness_ns);
        loan.send()?;
        (state.sent_ns, state.lateness_ns) = (sent_ns, lateness_ns);
        last_state = Some(state);
        wake.drain_now_and_then()?;
        let (pos, quat) = lp.plant.body_poses();
        to_recorder.send(PlantPoses {
            seq: request.seq,
            t_sim: lp.plant.time(),
            bodies: bodies as u32,
            pos: pack(&pos[..3 * bodies]),
            quat: pack(&quat[..4 * bodies]),
        })?;
        previous = Some(request);
        expected = request.seq + 1;
    }
}
