//! The adversary process: the compromised scheduler and sensor path. It paces the loop on
//! CLOCK_MONOTONIC (instant i at T0 + t_i/speed, t_i = i·ΔT + γ_i), asks the plant for the
//! state there (announcing γ_{i+1}, so the plant integrates ahead), writes δ_i through the
//! library's one sensor path (`adversary::sensor`) and releases the controller. It ends
//! the run and prints one JSON summary on stdout.
//!
//! open-loop replays the schedule's δ_i as recorded; closed-loop runs PGD online toward the
//! schedule's a*_i on the state actually observed; `--learned` runs Zhang et al.'s learned
//! adversary online on that state; online runs the Zero-One search itself on a planner
//! thread (`adversary::online`: by default re-planning the τ steps ahead from each state it
//! observes), and steers toward the current plan's targets at every instant.
//!
//! This file is the real-time shell: arguments, IPC, pacing and statistics. What δ and γ
//! are comes from the library.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use adversary::online::{Link, Planning, PlanningKind, REFINEMENTS, REPLAN_EVERY};
use adversary::pacing::{Percentiles, TuningRequest, latency_histogram, tune_current_thread};
use adversary::search::{AttackConfig, search_header};
use adversary::sensor::{ClosedLoop, Learned, Replayed, SensorPath, TowardTargets};
use clap::Parser;
use controller::bundle::Bundle;
use controller::{BundlePolicy, LearnedAdversary};
use hdrhistogram::Histogram;
use plant_sim::{AnyPlant, EnvRef, InitialState, Plant};
use schedules::ipc::{
    Bus, MAX_OBS, MessageError, Observation, Observations, Participant, PlantState, ReplayMode, Requests, StateRequest,
    States, monotonic_ns, pack, process_cpu_ns, recv_due_in_place, thread_cpu_ns,
};
use schedules::process::Failure;
use schedules::rng::{Rng, Stream};
use schedules::schedule::{Actuation, Header, OnlineRun, Schedule};
use schedules::spool::StepSpool;
use schedules::summary::{BusyFraction, HopPercentiles, OnlineReport, RunSummary};
use schedules::timing::ControlPeriod;

#[derive(Debug, Parser)]
#[command(name = "adversary", about = "Zero-One testbed: the adversary (scheduler + sensor path) process")]
struct Args {
    #[arg(long)]
    session: String,
    #[arg(long, value_name = "SCHEDULE.json")]
    schedule: PathBuf,
    /// The victim bundle the schedule was made for (its normalizer defines z; its sha256 is checked).
    #[arg(long, value_name = "BUNDLE.onnx")]
    policy: PathBuf,
    /// open-loop (replay δ_i), closed-loop (PGD toward the schedule's a*_i online) or online
    /// (the Zero-One search runs here, with the schedule's settings).
    #[arg(long, default_value_t = ReplayMode::OpenLoop)]
    mode: ReplayMode,
    /// Wall-time scale; 0 = lockstep as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Another listener (zo replay's MCAP recorder) also reads the plant's and the
    /// controller's inputs: wait for both before starting.
    #[arg(long)]
    recorder: bool,
    /// Derive δ_i online with this learned adversary (Zhang et al.: z* = z + ε·tanh(m(z)) on
    /// the state observed) instead of replaying the schedule's δ; the schedule gives ε and γ.
    #[arg(long, value_name = "ADVERSARY.onnx")]
    learned: Option<PathBuf>,
    /// How the plant applies actions (recorded in the online schedule; the plant decides).
    #[arg(long, default_value_t = Actuation::Ideal)]
    actuation: Actuation,
    /// Online: the episode's length (default: the schedule's).
    #[arg(long)]
    steps: Option<usize>,
    /// Online: receding (re-plan the τ steps ahead every --replan-every steps from the state
    /// just observed) or partition (plan partition k + 1 while k runs, with --refinements).
    #[arg(long, default_value_t = PlanningKind::Receding)]
    planning: PlanningKind,
    /// Online, receding: re-plan every this many steps (each search has that many periods).
    #[arg(long, default_value_t = REPLAN_EVERY)]
    replan_every: usize,
    /// Online on a faithful loop: do not refine the next partition's plan from states
    /// observed in the running one (as --refinements 0).
    #[arg(long)]
    no_refine: bool,
    /// Online on a faithful loop: refine the next partition's plan this many times, from
    /// states observed at evenly spaced points of the running partition (each refinement
    /// continues the plan from a nearer prediction of the partition's start).
    #[arg(long, default_value_t = REFINEMENTS)]
    refinements: usize,
    /// Online: the planner's threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write what was applied (γ, δ, a*) and what the plant paid as a schedule here.
    #[arg(long, value_name = "SCHEDULE.json")]
    save_schedule: Option<PathBuf>,
    #[command(flatten)]
    real_time: schedules::process::LoopArgs,
    /// How long to wait for the other processes to appear, and for each answer.
    #[arg(long, default_value_t = 5.0)]
    timeout_s: f64,
}

macro_rules! bad_input {
    ($($t:tt)*) => { return Err(Failure::BadInput(anyhow::anyhow!($($t)*))) };
}
macro_rules! bail {
    ($($t:tt)*) => { return Err(Failure::Runtime(anyhow::anyhow!($($t)*))) };
}

fn main() -> std::process::ExitCode {
    let result = schedules::process::die_with_parent().and_then(|()| run(Args::parse()));
    let result = result.inspect_err(|failure| eprintln!("adversary: error: {failure}"));
    result.map_or_else(|failure| failure.exit_code(), |()| std::process::ExitCode::SUCCESS)
}

/// What decides δ_i and γ_{i+1}.
enum Attack<'a> {
    /// A schedule's γ, with δ from a sensor path (none for the time threat).
    Scheduled {
        gamma: &'a [f64],
        sensor: Option<Box<dyn SensorPath + 'a>>,
    },
    Online(Link),
}

/// The adversary's work at each instant, apart from pacing and IPC (copper-rs's split of a
/// task from its runtime): the offsets to request, the observation to release, and the
/// record of what was applied.
struct Task<'a> {
    attack: Attack<'a>,
    /// The victim's copy: it normalizes z and carries the recurrent state PGD reads.
    victim: BundlePolicy,
    perturbs: bool,
    records_targets: bool,
    /// γ of the current instant.
    gamma: f64,
    z: Vec<f64>,
    delta: Vec<f64>,
    zs: Vec<f64>,
    shadow: Vec<f64>,
    target_row: Vec<f64>,
    /// What the run applied and observed, per step, on disk while the run lasts (memory
    /// stays flat); only with `--save-schedule`, the one use of it.
    trace: Option<StepSpool>,
}

impl<'a> Task<'a> {
    fn new(
        attack: Attack<'a>,
        victim: BundlePolicy,
        h: &Header,
        records_targets: bool,
        save_to: Option<&std::path::Path>,
    ) -> Result<Task<'a>, Failure> {
        let (od, m) = (h.obs_dim, h.act_dim);
        let trace = match save_to {
            Some(path) => {
                let mut spool = StepSpool::beside(path, od, m)
                    .map_err(|e| anyhow::anyhow!("{}: cannot keep the run's record beside it: {e}", path.display()))?;
                spool.push_gamma(0.0).map_err(anyhow::Error::from)?;
                Some(spool)
            }
            None => None,
        };
        Ok(Task {
            attack,
            victim,
            perturbs: h.threat.perturbs_observation(),
            records_targets,
            gamma: 0.0,
            z: vec![0.0; od],
            delta: vec![0.0; od],
            zs: vec![0.0; od],
            shadow: vec![0.0; m],
            target_row: vec![0.0; m],
            trace,
        })
    }

    /// γ_{i+1} and, online, the plan row of step i (0 and none past the last step).
    fn offsets(&mut self, i: usize, n: usize) -> Result<(f64, Option<Vec<f64>>), Failure> {
        if i >= n {
            return Ok((0.0, None));
        }
        Ok(match &mut self.attack {
            Attack::Scheduled { gamma, .. } => (gamma.get(i + 1).copied().unwrap_or(0.0), None),
            Attack::Online(link) => link.step(i)?,
        })
    }

    /// Derives the observation the controller is shown at instant i (into `zs`, with
    /// `delta`) from the plant's state; returns whether δ was applied. Online, the
    /// planner also learns the state (`delay`: the actuation latency it should model).
    fn observe(
        &mut self,
        i: usize,
        obs: &[f64],
        snapshot: &[f64],
        plan_row: Option<&[f64]>,
        delay: f64,
        step_instant: impl Fn(usize) -> Option<u64>,
    ) -> bool {
        self.victim.normalize(obs, &mut self.z);
        if let Attack::Online(link) = &mut self.attack {
            link.observed(i, snapshot, &self.victim, self.gamma, &self.shadow, delay, step_instant);
        }
        match &mut self.attack {
            Attack::Scheduled { sensor: Some(s), .. } => {
                s.perturb(i, &self.z, &mut self.victim, &mut self.delta, &mut self.zs);
                true
            }
            Attack::Online(link) if self.perturbs => {
                match plan_row {
                    Some(u) if !u.is_empty() => self.target_row.copy_from_slice(u),
                    _ => self.target_row.iter_mut().for_each(|t| *t = 0.0),
                }
                link.perturb(plan_row, &self.z, &mut self.victim, &mut self.delta, &mut self.zs);
                true
            }
            _ => {
                self.zs.copy_from_slice(&self.z);
                false
            }
        }
    }

    /// After the observation went out: advance the victim copy and record the step.
    fn released(&mut self, obs: &[f64], next_gamma: f64, perturbed: bool) -> std::io::Result<()> {
        self.victim.act_on_z(&self.zs, &mut self.shadow);
        self.gamma = next_gamma;
        let Some(trace) = self.trace.as_mut() else { return Ok(()) };
        trace.push_gamma(next_gamma)?;
        trace.push_observation(obs)?;
        if perturbed {
            trace.push_delta(&self.delta)?;
            if self.records_targets {
                trace.push_target(&self.target_row)?;
            }
        }
        Ok(())
    }

    fn record_reward(&mut self, reward: f64) -> std::io::Result<()> {
        self.trace.as_mut().map_or(Ok(()), |t| t.push_reward(reward))
    }
}

/// The timing statistics of a run.
struct Stats {
    lateness: Histogram<u64>,
    /// Every single hop of the loop (request, state, observation, action).
    hop: Histogram<u64>,
    per_hop: [Histogram<u64>; 4],
    /// Observation release → action at the plant.
    chain: Histogram<u64>,
    /// The controller's compute per action (observation arrival → action sent).
    compute: Histogram<u64>,
    actuation: Histogram<u64>,
    misses: u64,
    /// Held actions the timing attack left no time to arrive (its instant came sooner after
    /// the observation's release than the loop's fastest observation → plant chain so far):
    /// counted apart from `misses`, which are the loop's own lateness.
    unreachable: u64,
    /// CPU time of the plant and the controller over the run (their clocks at the first
    /// report are the baseline, so start-up does not count). The controller's first report
    /// comes with its first action, which may be late or missing: its baseline and its wall
    /// time start there, not at state 2.
    plant_cpu_ns: u64,
    controller_cpu_ns: u64,
    plant_base: Option<u64>,
    wall_base_ns: u64,
    controller_base: Option<(u64, u64)>,
}

impl Stats {
    fn new() -> Stats {
        Stats {
            lateness: latency_histogram(),
            hop: latency_histogram(),
            per_hop: [latency_histogram(), latency_histogram(), latency_histogram(), latency_histogram()],
            chain: latency_histogram(),
            compute: latency_histogram(),
            actuation: latency_histogram(),
            misses: 0,
            unreachable: 0,
            plant_cpu_ns: 0,
            controller_cpu_ns: 0,
            plant_base: None,
            wall_base_ns: 0,
            controller_base: None,
        }
    }

    fn hop(&mut self, which: usize, ns: u64) {
        if ns != u64::MAX {
            self.hop.saturating_record(ns.max(1));
            self.per_hop[which].saturating_record(ns.max(1));
        }
    }

    /// `window_ns`: the wall time action `s.seq − 1` had, from its observation's release to
    /// the instant it was due at the plant (0 when the instant came first); `shortened`:
    /// the timing attack moved that instant closer than the nominal period.
    fn record(&mut self, s: &PlantState, state_hop_ns: u64, window_ns: u64, shortened: bool) {
        self.hop(0, s.request_hop_ns);
        self.hop(1, state_hop_ns);
        // The controller's clock first arrives with state 2 at the earliest (it reports its
        // previous action's), and only once an action has arrived (0 until then).
        if s.seq == 2 {
            self.plant_base = Some(s.plant_cpu_ns);
            self.wall_base_ns = monotonic_ns();
        }
        if s.seq >= 2 && self.controller_base.is_none() && s.controller_cpu_ns > 0 {
            self.controller_base = Some((s.controller_cpu_ns, monotonic_ns()));
        }
        if let Some(p) = self.plant_base {
            self.plant_cpu_ns = s.plant_cpu_ns.saturating_sub(p);
        }
        if let Some((c, _)) = self.controller_base {
            self.controller_cpu_ns = s.controller_cpu_ns.saturating_sub(c);
        }
        if s.seq > 0 {
            if s.missed != 0 {
                let fastest = if self.chain.len() > 0 { self.chain.min() } else { 1 };
                // A controller slower than the nominal period misses on its own: only an
                // instant the attack moved in counts as the attack's.
                if shortened && window_ns < fastest {
                    self.unreachable += 1;
                } else {
                    self.misses += 1;
                }
            }
            self.hop(2, s.observation_hop_ns);
            self.hop(3, s.action_hop_ns);
            if s.controller_compute_ns != u64::MAX {
                self.compute.saturating_record(s.controller_compute_ns.max(1));
            }
            if s.hop_ns != u64::MAX {
                self.chain.saturating_record(s.hop_ns.max(1));
                self.actuation.saturating_record(s.actuation_error_ns.max(1));
            }
        }
    }
}

fn percentiles(h: &Histogram<u64>) -> Option<Percentiles> {
    (h.len() > 0).then(|| adversary::pacing::percentiles_us(h))
}

/// The run's inputs, checked: the schedule, the victim, the period, the episode's length.
struct Checked {
    schedule: Schedule,
    bundle: Bundle,
    period: ControlPeriod,
    steps: usize,
    env: EnvRef,
}

fn check(args: &Args) -> Result<Checked, Failure> {
    let schedule = Schedule::read(&args.schedule).map_err(|e| Failure::BadInput(e.into()))?;
    let bundle = Bundle::read(&args.policy).map_err(|e| Failure::BadInput(e.into()))?;
    let h = &schedule.header;
    let period = ControlPeriod::new(h.timestep, h.frame_skip).map_err(|e| Failure::BadInput(e.into()))?;
    schedule.check_target(&h.env, &bundle.sha256, &period).map_err(|e| Failure::BadInput(e.into()))?;
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bad_input!("--speed {}: must be ≥ 0 (0 = lockstep)", args.speed);
    }
    if args.mode == ReplayMode::ClosedLoop && schedule.steps.target.is_empty() {
        bad_input!("closed-loop needs the schedule's targets a* (a Zero-One observation schedule)");
    }
    let online = args.mode == ReplayMode::Online;
    let steps = if online { args.steps.unwrap_or(schedule.summary.steps) } else { schedule.summary.steps };
    if steps == 0 {
        bad_input!("--steps 0: the episode needs at least one step");
    }
    let env = EnvRef::from_header(h).map_err(|e| Failure::BadInput(anyhow::anyhow!("schedule header.env: {e}")))?;
    Ok(Checked { schedule, bundle, period, steps, env })
}

/// The adversary's ends of the run's services, once the plant and the controller (and the
/// recorder, when there is one) listen.
struct Endpoints {
    wake: schedules::ipc::Wakeup,
    states: schedules::ipc::Inbox<PlantState>,
    to_controller: schedules::ipc::Outbox<Observation>,
    to_plant: schedules::ipc::Outbox<StateRequest>,
}

/// The line the adversary prints on stdout as it stops the run, before its summary.
const STOPPING_LINE: &str = "stopping";

fn connect(args: &Args, timeout: Duration) -> Result<Endpoints, Failure> {
    let bus = Bus::join(&args.session, Participant::Adversary)?;
    let wake = bus.wakeup(Participant::Adversary)?;
    let states = bus.inbox::<States>()?;
    let to_controller = bus.outbox::<Observations>(Participant::Controller)?;
    let to_plant = bus.outbox::<Requests>(Participant::Plant)?;
    let since = Instant::now();
    let readers = 1 + args.recorder as usize;
    while to_plant.readers() < readers || to_controller.readers() < readers {
        if since.elapsed() > timeout {
            bail!("the plant or the controller did not connect within {:.1} s", args.timeout_s);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(Endpoints { wake, states, to_controller, to_plant })
}

impl Endpoints {
    /// The plant's state for `request`'s instant, due at `planned_ns`. A request sent while
    /// a subscriber was still connecting can be lost, so it is sent again every 200 ms past
    /// its instant (the plant answers a repeated request with the state it already
    /// reported); silence past `timeout` is the plant's failure.
    fn await_state(
        &self,
        wait: schedules::ipc::WaitStrategy,
        request: &StateRequest,
        planned_ns: u64,
        timeout: Duration,
    ) -> Result<schedules::ipc::Received<PlantState>, Failure> {
        let mut asked = monotonic_ns();
        let waiting_since = asked;
        loop {
            let due = planned_ns.max(asked);
            // Read in place: of its 11 KB, the loop reads the observation and snapshot prefixes.
            match recv_due_in_place(&self.states, &self.wake, wait, planned_ns, due + 200_000_000)? {
                // The plant's answer to a request resent for an earlier instant: stale.
                Some(s) if s.seq < request.seq => continue,
                Some(s) => return Ok(s),
                None => {}
            }
            if monotonic_ns().saturating_sub(planned_ns.max(waiting_since)) > timeout.as_nanos() as u64 {
                bail!("no state from the plant for {:.1} s: it has stopped or died", timeout.as_secs_f64());
            }
            self.to_plant.send(StateRequest { sent_ns: monotonic_ns(), ..*request })?;
            asked = monotonic_ns();
        }
    }

    /// The stop messages that end the plant's and the controller's loops.
    fn send_stops(&self, t0: u64) -> Result<(), Failure> {
        self.to_plant.send(StateRequest {
            seq: u64::MAX,
            gamma: 0.0,
            t0_ns: t0,
            planned_ns: 0,
            sent_ns: 0,
            stop: 1,
        })?;
        let none = [0.0; MAX_OBS];
        self.to_controller.send(Observation {
            seq: u64::MAX,
            stop: 1,
            z_len: 0,
            z: none,
            delta: none,
            release_ns: 0,
            next_due_ns: 0,
        })?;
        Ok(())
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let Checked { schedule, bundle, period, steps: n, env } = check(&args)?;
    let h = &schedule.header;
    let wait = args.real_time.wait_strategy();
    let victim = BundlePolicy::new(&bundle);

    // Online: the planner thread plans partition 0 before the run starts. It is spawned
    // before this thread asks for SCHED_FIFO, so it (and the search's worker threads)
    // keep the ordinary policy and the real-time processes preempt them.
    let (attack, cfg_online) = attack_of(&args, &schedule, n, &env, &victim)?;

    let timeout = Duration::from_secs_f64(args.timeout_s);
    let endpoints = connect(&args, timeout)?;
    let Endpoints { wake, to_controller, to_plant, .. } = &endpoints;
    let tuning = tune_current_thread(&TuningRequest { cpu: args.real_time.cpu, ..TuningRequest::default() });
    // T0 a few ms ahead, so instant 0 is not late by the set-up.
    let t0 = monotonic_ns() + 5_000_000;
    let planned = |i: usize, gamma: f64| -> u64 {
        if args.speed > 0.0 { t0 + (period.actuation_instant(i, gamma) / args.speed * 1e9) as u64 } else { 0 }
    };

    let od = h.obs_dim;
    let (mut total, mut steps, mut terminated) = (0.0, 0usize, false);
    let mut stats = Stats::new();
    let records_targets = cfg_online.as_ref().is_some_and(|c| c.uses_pgd());
    let mut task = Task::new(attack, victim, h, records_targets, args.save_schedule.as_deref())?;
    let cpu_start = (thread_cpu_ns(), process_cpu_ns());
    let wall_start = monotonic_ns();
    // Each request goes out ahead of its instant, right after the previous observation;
    // the plant publishes the state at the planned instant itself.
    let mut request =
        StateRequest { seq: 0, gamma: 0.0, t0_ns: t0, planned_ns: planned(0, 0.0), sent_ns: monotonic_ns(), stop: 0 };
    to_plant.send(request)?;
    let mut last_release_ns = 0u64;
    let nominal_ns = if args.speed > 0.0 { (period.dt() / args.speed * 1e9) as u64 } else { 0 };
    let mut planned_before = 0u64;
    for i in 0..=n {
        let (next_gamma, plan_row) = task.offsets(i, n)?;
        let planned_ns = planned(i, task.gamma);
        let state = endpoints.await_state(wait, &request, planned_ns, timeout)?;
        stats.lateness.saturating_record(state.lateness_ns.max(1));
        let state_hop = monotonic_ns().saturating_sub(state.sent_ns);
        if state.seq != i as u64 {
            bail!("protocol error: asked for instant {i}, the plant answered {}", state.seq);
        }
        // A malformed message is bad input from a peer: exit 2 with what was wrong.
        let malformed = |e: MessageError| Failure::BadInput(e.into());
        let (obs, snapshot) = (state.observation().map_err(malformed)?, state.snapshot_state().map_err(malformed)?);
        // Sub-µs differences are the rounding of the planned instants, not γ.
        let shortened = i > 0 && planned_ns.saturating_sub(planned_before) + 1_000 < nominal_ns;
        stats.record(&state, state_hop, planned_ns.saturating_sub(last_release_ns), shortened);
        planned_before = planned_ns;
        if i > 0 {
            total += state.reward;
            steps += 1;
            task.record_reward(state.reward).map_err(spool_failed)?;
            if state.terminated != 0 {
                terminated = true;
                break;
            }
        }
        if i == n {
            break;
        }
        // A faithful loop applies each action when it arrives: the online planner models
        // the median latency measured so far.
        let delay = if args.actuation == Actuation::Faithful && args.speed > 0.0 && stats.actuation.len() > 0 {
            stats.actuation.value_at_quantile(0.5) as f64 * 1e-9 * args.speed
        } else {
            0.0
        };
        let perturbed =
            task.observe(i, obs, snapshot, plan_row.as_deref(), delay, |t| (args.speed > 0.0).then(|| planned(t, 0.0)));
        // Written into shared memory first; the release instant is stamped just before it goes.
        let mut observation = to_controller.loan(Observation {
            seq: i as u64,
            stop: 0,
            z_len: od as u32,
            z: pack(&task.zs),
            delta: if perturbed { pack(&task.delta) } else { [0.0; MAX_OBS] },
            release_ns: 0,
            next_due_ns: planned(i + 1, next_gamma),
        })?;
        observation.release_ns = monotonic_ns();
        last_release_ns = observation.release_ns;
        observation.send()?;
        request = StateRequest {
            seq: i as u64 + 1,
            gamma: next_gamma,
            t0_ns: t0,
            planned_ns: planned(i + 1, next_gamma),
            sent_ns: monotonic_ns(),
            stop: 0,
        };
        to_plant.send(request)?;
        // Off the critical path: bookkeeping, and the victim copy's recurrent state (for PGD).
        wake.drain_now_and_then()?;
        task.released(obs, next_gamma, perturbed).map_err(spool_failed)?;
    }
    let (attack, trace) = (task.attack, task.trace);
    let wall_ns = monotonic_ns().saturating_sub(wall_start).max(1);
    let cpu = (thread_cpu_ns() - cpu_start.0, process_cpu_ns() - cpu_start.1);
    // Said before the stops go out: a controller that exits after this line has ended
    // with the run, one that exits before it has left early (zo's supervisor reads it).
    println!("{STOPPING_LINE}");
    std::io::Write::flush(&mut std::io::stdout()).map_err(anyhow::Error::from)?;
    endpoints.send_stops(t0)?;

    let online_report = save_applied(&args, &schedule, attack, cfg_online, &env, &period, trace, terminated)?;
    let run = RunTotals { total, steps, terminated, wall_ns, cpu };
    let out = summary(&args, &schedule, wait, &run, &stats, online_report, tuning);
    println!("{}", serde_json::to_string(&out).map_err(anyhow::Error::from)?);
    Ok(())
}

/// The schedule this run applied, when `--save-schedule` asks for it; online, the report of
/// the search's budgets and refinements too.
#[allow(clippy::too_many_arguments)]
fn save_applied(
    args: &Args,
    schedule: &Schedule,
    attack: Attack<'_>,
    cfg_online: Option<AttackConfig>,
    env: &EnvRef,
    period: &ControlPeriod,
    trace: Option<StepSpool>,
    terminated: bool,
) -> Result<Option<OnlineReport>, Failure> {
    Ok(match attack {
        Attack::Online(link) => Some(save_online(args, schedule, link, cfg_online, env, period, trace, terminated)?),
        Attack::Scheduled { .. } => {
            if let Some(path) = &args.save_schedule {
                let mut header = schedule.header.clone();
                header.search.online = None;
                let steps = trace.expect("a spool with --save-schedule").into_steps().map_err(spool_failed)?;
                Schedule::assemble(header, steps, terminated).write(path)?;
            }
            None
        }
    })
}

/// What decides δ_i and γ_{i+1} for this run: the schedule (with a sensor path for δ), or
/// the online search (with the configuration it runs, for the saved schedule).
fn attack_of<'a>(
    args: &'a Args,
    schedule: &'a Schedule,
    n: usize,
    env: &EnvRef,
    victim: &BundlePolicy,
) -> Result<(Attack<'a>, Option<AttackConfig>), Failure> {
    let h = &schedule.header;
    let (low, high) = victim.action_bounds();
    if args.mode == ReplayMode::Online {
        let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let cfg = AttackConfig::from_schedule(&schedule, n, threads).map_err(|e| Failure::BadInput(e.into()))?;
        cfg.validate().map_err(|e| Failure::BadInput(e.into()))?;
        let metric = adversary::objective::from_name(env.builtin(), &h.search.objective)
            .map_err(|e| Failure::BadInput(anyhow::anyhow!("header.search.objective: {e}")))?;
        let initial = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
        let faithful_real_time = args.actuation == Actuation::Faithful && args.speed > 0.0;
        let planning = match args.planning {
            PlanningKind::Receding => Planning::Receding { every: args.replan_every },
            PlanningKind::Partition => Planning::Partition {
                refinements: if args.no_refine || !faithful_real_time { 0 } else { args.refinements },
            },
        };
        planning.check(cfg.tau).map_err(|e| Failure::BadInput(anyhow::anyhow!(e)))?;
        let link = Link::start(env, victim, cfg.clone(), metric, initial, h.obs_dim, args.speed == 0.0, planning)?;
        Ok((Attack::Online(link), Some(cfg)))
    } else {
        let sensor: Option<Box<dyn SensorPath>> = match (&args.learned, args.mode) {
            (Some(path), _) => {
                let adv = Bundle::read(path).map_err(|e| Failure::BadInput(e.into()))?;
                if adv.meta.role != controller::bundle::Role::Adversary {
                    bad_input!("{}: is not an adversary bundle", path.display());
                }
                adv.check_env(&h.env, h.obs_dim, 0).map_err(|e| Failure::BadInput(e.into()))?;
                if !h.threat.perturbs_observation() {
                    bad_input!("--learned needs a schedule with an observation budget (threat obs)");
                }
                Some(Box::new(Learned::new(LearnedAdversary::new(&adv), h.eps)))
            }
            (None, ReplayMode::ClosedLoop) => {
                let cfg = AttackConfig::from_schedule(&schedule, n, 1).map_err(|e| Failure::BadInput(e.into()))?;
                Some(Box::new(ClosedLoop {
                    toward: TowardTargets::new(cfg.pgd, h.eps, low, high, h.obs_dim),
                    targets: &schedule.steps.target,
                    rng: Rng::new(h.seed, Stream::PgdStart),
                }))
            }
            _ if h.threat.perturbs_observation() => Some(Box::new(Replayed { rows: &schedule.steps.delta })),
            _ => None,
        };
        Ok((Attack::Scheduled { gamma: &schedule.steps.gamma, sensor }, None))
    }
}

/// Closes the online run and, with `--save-schedule`, writes what it applied (its header
/// the search's, with the budgets each partition got). Returns the run's online report.
#[allow(clippy::too_many_arguments)]
fn save_online(
    args: &Args,
    schedule: &Schedule,
    link: Link,
    cfg: Option<AttackConfig>,
    env: &EnvRef,
    period: &ControlPeriod,
    trace: Option<StepSpool>,
    terminated: bool,
) -> Result<OnlineReport, Failure> {
    let h = &schedule.header;
    let report = link.finish()?;
    let (budgets, unplanned) = (report.budgets.clone(), report.unplanned_steps);
    if let Some(path) = &args.save_schedule {
        let cfg = cfg.as_ref().expect("online runs have a config");
        let metric = adversary::objective::from_name(env.builtin(), &h.search.objective).map_err(anyhow::Error::msg)?;
        let plant = AnyPlant::new(env).map_err(anyhow::Error::from)?;
        let initial = InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
        let dims = (plant.obs_dim(), plant.act_dim(), plant.obs_dim());
        let mut header = search_header(cfg, metric.as_ref(), env, period, dims, &h.policy_sha256, initial);
        header.search.online =
            Some(OnlineRun { actuation: args.actuation, speed: args.speed, budgets, unplanned_steps: unplanned });
        let steps = trace.expect("a spool with --save-schedule").into_steps().map_err(spool_failed)?;
        Schedule::assemble(header, steps, terminated).write(path).map_err(anyhow::Error::from)?;
    }
    Ok(report)
}

fn spool_failed(e: std::io::Error) -> Failure {
    Failure::Runtime(anyhow::anyhow!("--save-schedule: writing the run's record failed: {e}"))
}

/// What the loop itself measured, besides the timing statistics.
struct RunTotals {
    total: f64,
    steps: usize,
    terminated: bool,
    wall_ns: u64,
    /// CPU time of the loop's thread and of the whole process.
    cpu: (u64, u64),
}

/// The run's one-line JSON report (the summary `zo replay` prints and checks).
fn summary(
    args: &Args,
    schedule: &Schedule,
    wait: schedules::ipc::WaitStrategy,
    run: &RunTotals,
    stats: &Stats,
    online: Option<OnlineReport>,
    tuning: schedules::summary::ThreadTuning,
) -> RunSummary {
    let h = &schedule.header;
    let (total, steps, terminated, wall_ns, cpu) = (run.total, run.steps, run.terminated, run.wall_ns, run.cpu);
    let offline = schedule.summary.total_reward;
    let mode = if args.learned.is_some() { "learned" } else { args.mode.as_str() };
    let busy = |ns: u64| ns as f64 / wall_ns as f64;
    let now = monotonic_ns();
    let busy_since = |ns: u64, since: u64| (since > 0).then(|| ns as f64 / now.saturating_sub(since).max(1) as f64);
    RunSummary {
        env: h.env.clone(),
        mode: mode.into(),
        speed: args.speed,
        wait: wait.name().into(),
        total_reward: total,
        offline_reward: offline,
        bit_identical: total.to_bits() == offline.to_bits(),
        steps,
        terminated,
        deadline_misses: stats.misses,
        unreachable_instants: stats.unreachable,
        publish_lateness_us: percentiles(&stats.lateness),
        hop_latency_us: percentiles(&stats.hop),
        hops_us: HopPercentiles {
            request: percentiles(&stats.per_hop[0]),
            state: percentiles(&stats.per_hop[1]),
            observation: percentiles(&stats.per_hop[2]),
            action: percentiles(&stats.per_hop[3]),
        },
        chain_us: percentiles(&stats.chain),
        controller_compute_us: percentiles(&stats.compute),
        actuation_error_us: percentiles(&stats.actuation),
        busy_fraction: BusyFraction {
            adversary_loop: busy(cpu.0),
            adversary_process: busy(cpu.1),
            plant: busy_since(stats.plant_cpu_ns, stats.wall_base_ns),
            controller: stats.controller_base.and_then(|(_, since)| busy_since(stats.controller_cpu_ns, since)),
        },
        wall_s: wall_ns as f64 / 1e9,
        online,
        tuning,
    }
}
