//! `zo replay`: the schedule against the three real-time processes (plant_sim, controller,
//! adversary) over iceoryx2, supervised: any process dying stops the others.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use controller::bundle::{Bundle, Role};
use plant_sim::{AnyPlant, Plant};
use schedules::ipc::{EngineKind, ReplayMode, WaitKind};
use schedules::schedule::Schedule;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use schedules::summary::RunSummary;
use tokio::process::{Child, Command};
use zo_recording::{RecordSpec, record};

use crate::cli::{RealTimeArgs, ReplayArgs};
use crate::failure::{Classify, CmdResult, Failure, bad_input};
use crate::output::say;
use crate::policy_io::load_bundle;

/// Runs longer than this get no ghost of the predicted trajectory.
const GHOST_MAX_STEPS: usize = 100_000;

/// Every body's pose (positions, quaternions) at each instant of the schedule's offline
/// episode: what the recording shows as the predicted trajectory's ghost. The episode is
/// replayed offline, then its actions and holds are applied again from the initial state,
/// which reproduces it bit for bit while the poses can be read between steps.
fn predicted_poses(
    plant: &mut AnyPlant,
    bundle: &Bundle,
    schedule: &Schedule,
) -> anyhow::Result<Vec<(Vec<f64>, Vec<f64>)>> {
    let victim = controller::BundlePolicy::new(bundle);
    let episode = adversary::replay::replay(plant, &victim, schedule)?;
    let h = &schedule.header;
    let init = plant_sim::InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
    plant.reset_to(&init)?;
    let pose = |p: &AnyPlant| {
        let (x, q) = p.body_poses();
        (x.to_vec(), q.to_vec())
    };
    let mut poses = vec![pose(plant)];
    for (action, held) in episode.actions.iter().zip(&episode.durations) {
        plant.step(action, *held, h.integration);
        poses.push(pose(plant));
    }
    Ok(poses)
}

/// The process binaries, beside `zo` itself (cargo builds them into the same folder).
fn binary(name: &str) -> CmdResult<PathBuf> {
    let me = std::env::current_exe().runtime("cannot locate the zo executable")?;
    let path = me.with_file_name(name);
    if !path.is_file() {
        return bad_input(format!(
            "the {name} process binary is missing at {} (build it: cargo build --release -p plant_sim -p controller -p adversary)",
            path.display()
        ));
    }
    Ok(path)
}

/// One run of the real-time loop, loaded: what `zo replay` and `zo live` start. The
/// processes read the schedule from `schedule_path`; `schedule` is its contents.
#[derive(Debug)]
pub struct LoopRun {
    pub schedule_path: PathBuf,
    pub schedule: Schedule,
    pub plant: AnyPlant,
    pub bundle: Bundle,
    /// The victim as the user named it (`builtin` reaches the processes as a temporary file).
    pub policy: PathBuf,
    pub mode: ReplayMode,
    /// Online only: the episode's length and the planner's threads (default: the
    /// schedule's length, all cores), and its refinements of each plan.
    pub steps: Option<usize>,
    pub threads: Option<usize>,
    pub refinements: usize,
    pub refine: bool,
    /// Online: receding horizon (re-planning every `replan_every` steps) or partition.
    pub planning: adversary::online::PlanningKind,
    /// `None`: the smallest interval whose search fits (resolved by the checks).
    pub replan_every: Option<usize>,
    /// Zhang's learned adversary, run online by the adversary process.
    pub learned: Option<PathBuf>,
    pub save_schedule: Option<PathBuf>,
    pub real_time: RealTimeArgs,
    pub json: bool,
    /// The summary's first line (default: "MODE replay of SCHEDULE (ENV)").
    pub title: Option<String>,
}

/// `zo replay`.
pub fn run(args: ReplayArgs) -> CmdResult {
    let schedule = Schedule::read(&args.schedule).bad_input("--schedule")?;
    if schedule.header.protocol != schedules::protocol::Protocol::Design {
        return bad_input(format!(
            "--schedule {}: header.protocol is {}; the real-time loop runs our timing model (docs/design.md §3) only. \
             Replay it offline: zo eval --protocol {} --attack schedule:{}",
            args.schedule.display(),
            schedule.header.protocol,
            schedule.header.protocol,
            args.schedule.display()
        ));
    }
    let env = plant_sim::EnvRef::from_header(&schedule.header)
        .map_err(|e| Failure::bad(format!("--schedule: header.env: {e}")))?;
    let plant = crate::failure::build_plant(&env)?;
    let bundle = load_bundle(&args.policy, &plant, Role::Victim)?;
    if args.mode != ReplayMode::Online && (args.steps.is_some() || args.threads.is_some()) {
        return bad_input("--steps and --threads belong to --mode online (a schedule's replay has its own length)");
    }
    run_loop(LoopRun {
        schedule_path: args.schedule,
        schedule,
        plant,
        bundle,
        policy: args.policy,
        mode: args.mode,
        steps: args.steps,
        threads: args.threads,
        refinements: args.refinements,
        refine: !args.no_refine,
        planning: args.planning,
        replan_every: args.replan_every,
        learned: args.learned,
        save_schedule: args.save_schedule,
        real_time: args.real_time,
        json: args.json,
        title: args.title,
    })
}

/// Checks `run` (exit 2 before anything starts), starts the recorder if asked for, runs
/// the three processes to the end and prints their summary.
pub fn run_loop(mut run: LoopRun) -> CmdResult {
    let Finished { summary, counts, kept } = execute(&mut run)?;
    if run.json {
        let out = crate::reports::ReplayReport {
            run: summary.clone(),
            clean_reward: kept.map(|k| k.clean),
            damage_kept: kept.and_then(|k| k.fraction),
            mcap: run.real_time.mcap.clone(),
            mcap_messages: counts.clone(),
        };
        say!("{}", serde_json::to_string(&out).expect("the report serializes"));
    } else {
        print_summary(&run, &summary, counts.as_ref());
        if let Some(k) = kept {
            match k.fraction {
                Some(f) => say!(
                    "  damage kept: {:.1}% of the offline record's ((clean {:.3} − real time) ÷ (clean − offline))",
                    100.0 * f,
                    k.clean
                ),
                None => say!("  damage kept: undefined (the offline record did no damage: clean {:.3})", k.clean),
            }
        }
    }
    Ok(())
}

/// A finished loop: the adversary's summary, the recorder's message counts, the damage kept.
#[derive(Debug)]
pub struct Finished {
    pub summary: RunSummary,
    pub counts: Option<zo_recording::Counts>,
    kept: Option<Kept>,
}

/// `run_loop` without the printing: checks `run`, runs the three processes (and the
/// recorder) to the end and returns what they measured.
pub fn execute(run: &mut LoopRun) -> CmdResult<Finished> {
    run.check()?;
    let bins = [binary("plant_sim")?, binary("controller")?, binary("adversary")?];
    // A bundle given as `builtin` must reach the processes as a file.
    let builtin = run.policy.as_os_str() == crate::policy_io::BUILTIN;
    let policy_file = if builtin {
        let path = std::env::temp_dir().join(format!("zo-builtin-{}.onnx", std::process::id()));
        run.bundle.write(&path).runtime("cannot write the built-in victim for the processes")?;
        path
    } else {
        run.policy.clone()
    };
    let session = format!("{}-{}", std::process::id(), schedules::ipc::monotonic_ns() % 1_000_000_000);
    let stop = Arc::new(AtomicBool::new(false));
    let recorder = start_recorder(run, &session, &stop)?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().runtime("cannot start tokio")?;
    let result = runtime.block_on(supervise(&run, &bins, &policy_file, &session));
    stop.store(true, Ordering::SeqCst);
    let counts = match recorder {
        Some(h) => Some(
            h.join()
                .map_err(|_| Failure::Runtime(anyhow::anyhow!("the recorder panicked")))?
                .runtime("the recorder (MCAP / Foxglove live view) failed")?,
        ),
        None => None,
    };
    if builtin {
        let _ = std::fs::remove_file(&policy_file);
    }
    let summary = result?;
    let kept = damage_kept(run, &summary).runtime("cannot run the clean episode the damage is measured from")?;
    Ok(Finished { summary, counts, kept })
}

/// The damage a run kept of its schedule's offline record.
#[derive(Debug, Clone, Copy)]
struct Kept {
    /// The victim's clean total from the schedule's initial state, over the run's length.
    clean: f64,
    /// (clean − real time) ÷ (clean − offline); `None` when the offline record did no damage.
    fraction: Option<f64>,
}

/// `None` for a run of the user's own controller (the schedule's record is the built-in
/// victim's, not theirs).
fn damage_kept(run: &mut LoopRun, summary: &RunSummary) -> anyhow::Result<Option<Kept>> {
    if run.real_time.controller_cmd.is_some() {
        return Ok(None);
    }
    let victim = controller::BundlePolicy::new(&run.bundle);
    let h = &run.schedule.header;
    let init = plant_sim::InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
    // A fall ends both episodes early; the clean one runs the episode the run was given.
    let steps = run.steps.unwrap_or(run.schedule.summary.steps).max(summary.steps);
    let steps = if run.schedule.summary.terminated { run.plant.episode_steps().max(steps) } else { steps };
    let clean = adversary::eval::clean_total(&mut run.plant, &victim, &init, steps)?;
    let damage = clean - summary.offline_reward;
    let fraction = (damage.abs() > 1e-9).then(|| (clean - summary.total_reward) / damage);
    Ok(Some(Kept { clean, fraction }))
}

impl LoopRun {
    /// Everything that can be refused before a process starts, naming the flag at fault.
    fn check(&mut self) -> CmdResult {
        let period = self.plant.period();
        self.schedule.check_target(self.plant.env_name(), &self.bundle.sha256, &period).bad_input("--schedule")?;
        check_real_time(&self.real_time, &period)?;
        if self.mode == ReplayMode::ClosedLoop && self.schedule.steps.target.is_empty() {
            return bad_input(
                "--mode closed-loop needs a Zero-One observation schedule (it steers toward its targets a*)",
            );
        }
        if self.mode == ReplayMode::Online {
            check_online(self, &period)?;
        }
        if let Some(path) = &self.save_schedule {
            crate::output::check_writable("--save-schedule", path)?;
        }
        Ok(())
    }
}

/// The real-time flags on their own (a command may check them before its offline work):
/// the speed, the wait, the recording's file and address.
pub fn check_real_time(rt: &RealTimeArgs, period: &schedules::timing::ControlPeriod) -> CmdResult {
    if !(rt.speed.is_finite() && rt.speed >= 0.0) {
        return bad_input(format!("--speed {}: must be ≥ 0 (0 = lockstep as fast as possible)", rt.speed));
    }
    if !(rt.scene_hz.is_finite() && rt.scene_hz >= 0.0) {
        return bad_input(format!("--scene-hz {}: a rate per second ≥ 0 (0 = every step)", rt.scene_hz));
    }
    check_wait(rt, period)?;
    if let Some(cmd) = &rt.controller_cmd {
        if cmd.trim().is_empty() {
            return bad_input("--controller-cmd: an empty command line");
        }
        if rt.engine.is_some() {
            return bad_input(
                "--engine chooses the built-in controller's engine; --controller-cmd replaces that controller (give one of them)",
            );
        }
    }
    if let Some(path) = &rt.mcap {
        crate::output::check_writable("--mcap", path)?;
    }
    if let Some(addr) = &rt.foxglove {
        zo_recording::live::parse_addr(addr).map_err(|e| Failure::BadInput(anyhow::anyhow!(e)))?;
    }
    Ok(())
}

/// Starts the MCAP / Foxglove recorder when one is asked for, and waits until it listens;
/// a recorder that cannot start (a port in use, an unwritable file) stops the run first.
fn start_recorder(
    run: &mut LoopRun,
    session: &str,
    stop: &Arc<AtomicBool>,
) -> CmdResult<Option<std::thread::JoinHandle<anyhow::Result<zo_recording::Counts>>>> {
    if run.real_time.mcap.is_none() && run.real_time.foxglove.is_none() {
        return Ok(None);
    }
    let metadata: BTreeMap<String, String> = [
        ("env", run.plant.env_name().to_string()),
        ("schedule", run.schedule_path.display().to_string()),
        ("policy_sha256", run.bundle.sha256.clone()),
        ("mode", run.mode.to_string()),
        ("actuation", run.real_time.actuation.to_string()),
        ("speed", run.real_time.speed.to_string()),
        ("controller", controller_label(&run.real_time)),
        (
            "engine",
            match run.real_time.controller_cmd {
                Some(_) => "external".to_string(),
                None => run.real_time.engine.unwrap_or(EngineKind::Evaluator).to_string(),
            },
        ),
        ("threat", run.schedule.header.threat.to_string()),
        ("tool", format!("zo {}", env!("CARGO_PKG_VERSION"))),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    // The ghost keeps every instant's poses in memory (~300 bytes a step on Hopper): drawn
    // for episodes, not for soak-length runs.
    let predicted = if run.schedule.summary.steps <= GHOST_MAX_STEPS {
        predicted_poses(&mut run.plant, &run.bundle, &run.schedule)
            .runtime("cannot replay the schedule offline for the predicted trajectory")?
    } else {
        vec![]
    };
    let spec = RecordSpec {
        path: run.real_time.mcap.clone(),
        live: run.real_time.foxglove.clone(),
        predicted,
        session: session.to_string(),
        body_names: run.plant.body_names(),
        visuals: run.plant.visuals(),
        metadata,
        schedule_json: std::fs::read(&run.schedule_path).runtime("cannot read the schedule")?,
        policy_sha256: run.bundle.sha256.clone(),
        scene_hz: run.real_time.scene_hz,
    };
    let ready = Arc::new(AtomicBool::new(false));
    let (stop2, ready2) = (stop.clone(), ready.clone());
    let handle = std::thread::spawn(move || record(spec, stop2, ready2));
    while !ready.load(Ordering::SeqCst) && !handle.is_finished() {
        std::thread::sleep(Duration::from_millis(1));
    }
    if !ready.load(Ordering::SeqCst) {
        let failed = handle.join().map_err(|_| Failure::Runtime(anyhow::anyhow!("the recorder panicked")))?;
        let err = failed.err().unwrap_or_else(|| anyhow::anyhow!("the recorder ended at start"));
        return Err(Failure::Runtime(err.context("cannot start the recorder")));
    }
    Ok(Some(handle))
}

fn print_summary(args: &LoopRun, s: &RunSummary, counts: Option<&zo_recording::Counts>) {
    let title = args
        .title
        .clone()
        .unwrap_or_else(|| format!("{} replay of {} ({})", s.mode, args.schedule_path.display(), s.env));
    say!("{title}, {} actuation, speed {}:", args.real_time.actuation, args.real_time.speed);
    // The schedule's offline total is its own victim's: a user's controller has none.
    let offline = match &args.real_time.controller_cmd {
        None => format!("offline {:.3}, bit-identical: {}", s.offline_reward, s.bit_identical),
        Some(_) => "no offline total for your controller: the schedule's is its own victim's".into(),
    };
    say!(
        "  total reward {:.3} ({offline}) over {} steps; deadline misses {}, \
         instants the timing attack moved before an action could arrive {}",
        s.total_reward,
        s.steps,
        s.deadline_misses,
        s.unreachable_instants
    );
    if let (Some(path), Some(c)) = (&args.real_time.mcap, counts) {
        say!(
            "  MCAP: {} ({} messages, the robot on /scene); open it in Foxglove with the layout docs/foxglove/zo-layout.json",
            path.display(),
            c.values().sum::<u64>()
        );
    }
    for (key, p) in [
        ("publish_lateness_us", s.publish_lateness_us),
        ("hop_latency_us", s.hop_latency_us),
        ("controller_compute_us", s.controller_compute_us),
        ("actuation_error_us", s.actuation_error_us),
    ] {
        if let Some(p) = p {
            say!("  {key}: p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1}", p.p50, p.p99, p.p999, p.max);
        }
    }
    if let Some(on) = &s.online {
        let b = &on.budgets;
        say!(
            "  online search ({}): {} plans, budget {}–{} of {} (fitted to the wall time), {} steps unplanned",
            match online_planning(args) {
                adversary::online::Planning::Receding { every } => format!("receding, every {every} step(s)"),
                adversary::online::Planning::Partition { .. } => "partition by partition".to_string(),
            },
            b.len(),
            b.iter().min().unwrap_or(&0),
            b.iter().max().unwrap_or(&0),
            on.requested_budget,
            on.unplanned_steps
        );
    }
    let busy = &s.busy_fraction;
    let share = |f: Option<f64>| f.map_or("—".to_string(), |f| format!("{f:.4}"));
    say!(
        "  {} wait; busy: adversary loop {:.4}, plant {}, controller {} of a CPU",
        s.wait,
        busy.adversary_loop,
        share(busy.plant),
        share(busy.controller)
    );
}

/// A polling window must be shorter than the wall period (or the next message is due
/// before the last one's wait has ended).
fn check_wait(rt: &RealTimeArgs, period: &schedules::timing::ControlPeriod) -> CmdResult {
    if !(rt.poll_window_us.is_finite() && rt.poll_window_us >= 0.0) {
        return bad_input(format!("--poll-window-us {}: must be a finite number ≥ 0", rt.poll_window_us));
    }
    if rt.pin != "none" {
        let cpus: Vec<Option<usize>> = rt.pin.split(',').map(|c| c.trim().parse().ok()).collect();
        if cpus.len() != 3 || cpus.iter().any(Option::is_none) {
            return bad_input(format!(
                "--pin {}: expected three CPU numbers PLANT,ADVERSARY,CONTROLLER or none",
                rt.pin
            ));
        }
    }
    if rt.wait == WaitKind::Poll && rt.speed > 0.0 {
        let wall_period_us = period.dt() / rt.speed * 1e6;
        if rt.poll_window_us >= wall_period_us {
            return bad_input(format!(
                "--poll-window-us {}: must be shorter than the wall period ΔT/speed = {wall_period_us:.1} µs",
                rt.poll_window_us
            ));
        }
    }
    Ok(())
}

/// The online search must fit: at least one rollout per partition in the wall time a
/// partition lasts (τ·ΔT/speed), measured here before anything starts.
fn check_online(args: &mut LoopRun, period: &schedules::timing::ControlPeriod) -> CmdResult {
    let (schedule, bundle) = (&args.schedule, &args.bundle);
    let h = &schedule.header;
    if args.learned.is_some() {
        return bad_input("--mode online runs the Zero-One search; it does not take a learned adversary");
    }
    if h.search.search == schedules::schedule::SearchMethod::Baseline {
        return bad_input(format!(
            "--mode online: the schedule was made by `{}`, not by the Zero-One search (run `zo optimize` first)",
            h.search.search
        ));
    }
    if args.steps == Some(0) {
        return bad_input("--steps 0: the episode needs at least one step");
    }
    if args.threads == Some(0) {
        return bad_input("--threads 0: the planner needs at least one thread");
    }
    let steps = args.steps.unwrap_or(schedule.summary.steps);
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let cfg = adversary::search::AttackConfig::from_schedule(schedule, steps, threads).bad_input("--schedule")?;
    cfg.validate().bad_input("--schedule")?;
    let planning = online_planning(args);
    planning.check(cfg.tau).map_err(|e| Failure::bad(e))?;
    if args.real_time.speed == 0.0 {
        return Ok(());
    }
    let env = plant_sim::EnvRef::from_header(h).map_err(|e| Failure::bad(format!("--schedule: header.env: {e}")))?;
    let metric = adversary::objective::from_name(env.builtin(), &h.search.objective)
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("--schedule: header.search.objective: {e}")))?;
    let initial = plant_sim::InitialState { qpos: h.initial_state.qpos.clone(), qvel: h.initial_state.qvel.clone() };
    let victim = controller::BundlePolicy::new(bundle);
    let rollout = adversary::online::rollout_cost(&env, &victim, &cfg, metric.as_ref(), &initial)
        .runtime("cannot measure a rollout")?
        .as_secs_f64();
    let speed = args.real_time.speed;
    let fits = |every: usize| rollout * 2.0 <= every as f64 * period.dt() / speed * adversary::online::DEADLINE_SHARE;
    if args.planning == adversary::online::PlanningKind::Receding && args.replan_every.is_none() {
        // The smallest interval from the threat's default whose search fits two rollouts
        // (the largest refused below).
        let floor = adversary::online::replan_every(cfg.threat, cfg.tau);
        args.replan_every = Some((floor..cfg.tau).find(|&k| fits(k)).unwrap_or(cfg.tau.saturating_sub(1).max(1)));
    }
    let planning = online_planning(args);
    // The wall time each search has: k periods (receding), a partition (partition).
    let (search_s, what, fix) = match planning {
        adversary::online::Planning::Receding { every } => (
            every as f64 * period.dt() / args.real_time.speed,
            format!("a re-plan every {every} step(s) has"),
            "raise --replan-every, use --planning partition, lower --speed, or use 0 for lockstep",
        ),
        adversary::online::Planning::Partition { .. } => (
            cfg.tau as f64 * period.dt() / args.real_time.speed,
            "a partition lasts".to_string(),
            "lower --speed, or use 0 for lockstep",
        ),
    };
    if rollout * 2.0 > search_s * adversary::online::DEADLINE_SHARE {
        return bad_input(format!(
            "--speed {}: {what} {:.2} ms of wall time, and one rollout of the search takes {:.2} ms here: \
             not even one rollout per search fits ({fix})",
            args.real_time.speed,
            search_s * 1e3,
            rollout * 1e3
        ));
    }
    Ok(())
}

/// The online planning a run asks for (refinements only count on a faithful loop in real
/// time, as the adversary process applies them).
fn online_planning(args: &LoopRun) -> adversary::online::Planning {
    use adversary::online::{Planning, PlanningKind};
    let h = &args.schedule.header;
    let default = adversary::online::replan_every(h.threat, h.search.tau);
    match args.planning {
        PlanningKind::Receding => Planning::Receding { every: args.replan_every.unwrap_or(default) },
        PlanningKind::Partition => Planning::Partition { refinements: if args.refine { args.refinements } else { 0 } },
    }
}

/// The flags each process gets: plant_sim, controller, adversary (the processes' own CLI,
/// `plant_sim --help` and so on). Each holds `String`s so the caller can borrow them.
struct ProcessArgs {
    plant: Vec<String>,
    controller: Vec<String>,
    adversary: Vec<String>,
}

impl ProcessArgs {
    fn new(args: &LoopRun, policy: &Path) -> ProcessArgs {
        let rt = &args.real_time;
        let s = |v: &str| v.to_string();
        let speed = rt.speed.to_string();
        let schedule = args.schedule_path.to_string_lossy().to_string();
        let policy = policy.to_string_lossy().to_string();
        let pins: Vec<String> = match rt.pin.as_str() {
            "none" => vec![],
            list => list.split(',').map(str::to_string).collect(),
        };
        let wait = [s("--wait"), s(rt.wait.as_str()), s("--poll-window-us"), rt.poll_window_us.to_string()];
        // Online, the run waits for partition 0's search before it starts (and in lockstep for
        // every partition's), which can take longer than the processes' default 5 s silence
        // limit; a dead process is caught by the supervisor anyway.
        let patient: &[String] = if args.mode == ReplayMode::Online { &[s("--timeout-s"), s("3600")] } else { &[] };
        let pin = |k: usize| pins.get(k).map(|cpu| vec![s("--cpu"), cpu.clone()]).unwrap_or_default();

        let mut plant = vec![s("--schedule"), schedule.clone(), s("--actuation"), s(rt.actuation.as_str())];
        plant.extend([s("--speed"), speed.clone()]);
        plant.extend(wait.iter().cloned().chain(patient.iter().cloned()).chain(pin(0)));

        let engine = rt.engine.unwrap_or(EngineKind::Evaluator);
        let mut controller = vec![s("--policy"), policy.clone(), s("--engine"), s(engine.as_str())];
        controller.extend(wait.iter().cloned().chain(patient.iter().cloned()).chain(pin(2)));
        if args.mode != ReplayMode::Online {
            controller.extend([s("--timeout-s"), CONTROLLER_TIMEOUT_S.to_string()]);
        }
        plant.extend([s("--controller-name"), controller_label(rt)]);

        let mut adversary = vec![s("--schedule"), schedule, s("--policy"), policy, s("--mode"), s(args.mode.as_str())];
        adversary.extend([s("--speed"), speed, s("--actuation"), s(rt.actuation.as_str())]);
        adversary.extend(wait.iter().cloned());
        // The adversary waits on the plant, the plant on the controller: the adversary's
        // silence limit is longer, so that a silent controller is named by the plant first.
        let adversary_timeout = if args.mode == ReplayMode::Online { 3602.0 } else { DEFAULT_TIMEOUT_S + 2.0 };
        adversary.extend([s("--timeout-s"), adversary_timeout.to_string()]);
        if !args.refine {
            adversary.push(s("--no-refine"));
        }
        adversary.extend([s("--refinements"), args.refinements.to_string()]);
        adversary.extend([s("--planning"), s(args.planning.as_str())]);
        if let adversary::online::Planning::Receding { every } = online_planning(args) {
            adversary.extend([s("--replan-every"), every.to_string()]);
        }
        if rt.mcap.is_some() || rt.foxglove.is_some() {
            // The recorder subscribes to the adversary's services too: without this, a recorder
            // that connected first would count as the controller and observation 0 could go out
            // before the controller listens (the run then stalls on a lost first action).
            adversary.push(s("--recorder"));
        }
        adversary.extend(pin(1));
        let optional = [
            ("--learned", args.learned.as_ref().map(|p| p.to_string_lossy().to_string())),
            ("--steps", args.steps.map(|n| n.to_string())),
            ("--threads", args.threads.map(|n| n.to_string())),
            ("--save-schedule", args.save_schedule.as_ref().map(|p| p.to_string_lossy().to_string())),
        ];
        for (flag, value) in optional {
            if let Some(v) = value {
                adversary.extend([s(flag), v]);
            }
        }
        ProcessArgs { plant, controller, adversary }
    }
}

/// The processes' silence limit (their `--timeout-s` default): how long one waits for
/// the message it is owed before it names the peer and stops the run.
const DEFAULT_TIMEOUT_S: f64 = 5.0;

/// The controller's silence limit: past the plant's (5 s) and the adversary's (7 s), so
/// that when a peer hangs the one that noticed first names it.
const CONTROLLER_TIMEOUT_S: f64 = 9.0;

/// What the run's messages call the controller: its command line, or ours.
fn controller_label(rt: &RealTimeArgs) -> String {
    rt.controller_cmd.clone().unwrap_or_else(|| "controller".to_string())
}

/// A started process: its name in messages, and the last line it wrote to stderr (each
/// line is passed on to ours as it comes).
struct Proc {
    name: String,
    child: Child,
    last_line: Arc<std::sync::Mutex<String>>,
}

impl Proc {
    fn spawn(name: String, mut command: Command) -> CmdResult<Proc> {
        command.kill_on_drop(true).stdin(Stdio::null()).stderr(Stdio::piped());
        let mut child = command.spawn().runtime(format!("cannot start {name}"))?;
        let last_line = Arc::new(std::sync::Mutex::new(String::new()));
        let (err, last) = (child.stderr.take().expect("piped stderr"), last_line.clone());
        tokio::spawn(async move {
            use tokio::io::AsyncBufReadExt;
            let mut lines = tokio::io::BufReader::new(err).lines();
            while let Ok(Some(line)) = lines.next_line().await {
                eprintln!("{line}");
                if !line.trim().is_empty() {
                    *last.lock().expect("stderr line") = line;
                }
            }
        });
        Ok(Proc { name, child, last_line })
    }

    /// The failure of a process that ended with `status` while the run needed it, with
    /// the last thing it said: a process of ours that stopped the run says why in its
    /// error line (`plant_sim: error: the controller … broke the contract: …`).
    async fn failed(&self, status: std::process::ExitStatus, what: &str) -> Failure {
        // The stderr forwarder may be a line behind the exit.
        tokio::time::sleep(Duration::from_millis(50)).await;
        let said = self.last_line.lock().expect("stderr line").clone();
        let reason = said.split_once(": error: ").map(|(_, why)| why.to_string());
        Failure::Runtime(match reason {
            Some(why) if status.code() == Some(1) => {
                anyhow::anyhow!("the {} stopped the run: {why}; the others were stopped", self.name)
            }
            _ if said.is_empty() => anyhow::anyhow!("the {} {what} ({status}); the others were stopped", self.name),
            _ => {
                anyhow::anyhow!("the {} {what} ({status}); the others were stopped. Its last words: {said}", self.name)
            }
        })
    }
}

/// The controller process: the built-in binary, or the user's program run by /bin/sh
/// with the contract's environment (`schedules::contract`).
fn controller_command(args: &LoopRun, bin: &Path, argv: &[String], policy: &Path, session: &str) -> Command {
    use schedules::contract as c;
    let rt = &args.real_time;
    let Some(cmd) = &rt.controller_cmd else {
        let mut command = Command::new(bin);
        // Its own process group, as the other built-in processes (see `supervise`).
        command.args(["--session", session]).args(argv).process_group(0);
        return command;
    };
    let mut command = Command::new("/bin/sh");
    // exec: the program itself is the supervised child (its exit status, its pid).
    command.arg("-c").arg(format!("exec {cmd}"));
    let pins: Vec<&str> = rt.pin.split(',').collect();
    let vars = [
        (c::ENV_SESSION, session.to_string()),
        (c::ENV_CONTRACT_VERSION, c::CONTRACT_VERSION.to_string()),
        (c::ENV_OBS_WIDTH, args.plant.obs_dim().to_string()),
        (c::ENV_ACT_WIDTH, args.plant.act_dim().to_string()),
        (c::ENV_POLICY, policy.display().to_string()),
        (c::ENV_WAIT, rt.wait.as_str().to_string()),
        (c::ENV_POLL_WINDOW_US, rt.poll_window_us.to_string()),
        // Longer than the plant's action limit, so that a hung plant is named by the
        // adversary, not blamed on the controller.
        (c::ENV_TIMEOUT_S, if args.mode == ReplayMode::Online { 3600.0 } else { CONTROLLER_TIMEOUT_S }.to_string()),
        (c::ENV_CONTROLLER_NAME, cmd.clone()),
    ];
    command.envs(vars);
    match pins.get(2) {
        Some(cpu) if rt.pin != "none" => command.env(c::ENV_CPU, cpu.trim()),
        _ => command.env_remove(c::ENV_CPU),
    };
    // Its own process group, so that the whole of it (a pipeline too) ends with the run.
    command.process_group(0);
    // SAFETY: prctl is async-signal-safe; the closure touches nothing else.
    unsafe {
        command.pre_exec(|| {
            // As the built-in processes do: the controller ends with zo, even on SIGKILL.
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0);
            Ok(())
        });
    }
    command
}

async fn supervise(args: &LoopRun, bins: &[PathBuf; 3], policy: &Path, session: &str) -> CmdResult<RunSummary> {
    // Watched from before the first process starts, so no stop signal ends zo before it has
    // stopped them and finished the recording.
    let mut stops = Stops::new()?;
    let argv = ProcessArgs::new(args, policy);
    let own = |bin: &PathBuf, extra: &[String]| {
        let mut c = Command::new(bin);
        c.args(["--session", session]).args(extra);
        // Their own process group: a terminal's Ctrl-C reaches zo alone, which stops them
        // and finishes the recording (they still end with zo: PR_SET_PDEATHSIG).
        c.process_group(0);
        c
    };
    let plant = Proc::spawn("plant_sim process".into(), own(&bins[0], &argv.plant))?;
    let controller_name = match &args.real_time.controller_cmd {
        Some(cmd) => format!("controller `{cmd}`"),
        None => "controller process".to_string(),
    };
    let controller =
        Proc::spawn(controller_name, controller_command(args, &bins[1], &argv.controller, policy, session))?;
    let mut group =
        ControllerGroup { pgid: args.real_time.controller_cmd.as_ref().and(controller.child.id()), ok: false };
    let mut adversary_cmd = own(&bins[2], &argv.adversary);
    adversary_cmd.stdout(Stdio::piped());
    let mut adversary = Proc::spawn("adversary process".into(), adversary_cmd)?;
    let out = adversary.child.stdout.take().expect("piped stdout");
    let stopping = Arc::new(AtomicBool::new(false));
    let seen = stopping.clone();
    let reader = tokio::spawn(async move {
        use tokio::io::AsyncBufReadExt;
        let mut lines = tokio::io::BufReader::new(out).lines();
        let mut summary = String::new();
        while let Ok(Some(line)) = lines.next_line().await {
            if line == "stopping" {
                seen.store(true, Ordering::SeqCst);
            } else {
                summary = line;
            }
        }
        summary
    });
    let mut procs = [plant, controller, adversary];
    let result = run_to_the_end(&mut procs, &stopping, &mut stops).await;
    // Every child is waited for on every path, so none outlives zo as a zombie.
    for p in &mut procs {
        if matches!(p.child.try_wait(), Ok(None)) {
            let _ = p.child.start_kill();
        }
        let _ = tokio::time::timeout(Duration::from_secs(5), p.child.wait()).await;
    }
    result?;
    group.ok = true;
    let text = reader.await.runtime("adversary output")?;
    serde_json::from_str(text.trim()).runtime("the adversary's summary does not read as one")
}

/// The signals that stop a run: SIGINT (Ctrl-C), SIGTERM (`kill`, `timeout`, systemd,
/// `docker stop`) and SIGHUP (a closed terminal).
struct Stops {
    interrupt: tokio::signal::unix::Signal,
    term: tokio::signal::unix::Signal,
    hangup: tokio::signal::unix::Signal,
}

impl Stops {
    fn new() -> CmdResult<Stops> {
        use tokio::signal::unix::{SignalKind, signal};
        Ok(Stops {
            interrupt: signal(SignalKind::interrupt()).runtime("cannot watch for SIGINT")?,
            term: signal(SignalKind::terminate()).runtime("cannot watch for SIGTERM")?,
            hangup: signal(SignalKind::hangup()).runtime("cannot watch for SIGHUP")?,
        })
    }

    /// The name of the first stop signal to arrive.
    async fn next(&mut self) -> &'static str {
        tokio::select! {
            _ = self.interrupt.recv() => "SIGINT",
            _ = self.term.recv() => "SIGTERM",
            _ = self.hangup.recv() => "SIGHUP",
        }
    }
}

/// Waits for the run's end: the adversary's exit, with the plant and the controller done
/// on its stop messages. A stop signal ends the run (exit 1 and, with --mcap, a finished
/// recording); so does any process that exits otherwise.
async fn run_to_the_end(procs: &mut [Proc; 3], stopping: &AtomicBool, stops: &mut Stops) -> CmdResult {
    let mut done = [false; 3];
    // A process that exits 0 after the adversary has said it is stopping is done (the plant
    // and the controller end on its stop messages, possibly before it has exited); any
    // other exit stops the rest (kill_on_drop).
    while !done[2] {
        let [p, c, a] = &mut *procs;
        let (k, status) = tokio::select! {
            s = a.child.wait(), if !done[2] => (2, s),
            s = p.child.wait(), if !done[0] => (0, s),
            s = c.child.wait(), if !done[1] => (1, s),
            name = stops.next() => {
                return Err(Failure::Runtime(anyhow::anyhow!("interrupted by {name}; all three processes were stopped")));
            }
        };
        let status = status.runtime(procs[k].name.clone())?;
        if !status.success() {
            return Err(procs[k].failed(status, "exited early").await);
        }
        if k != 2 && !stopped(stopping).await {
            return Err(procs[k].failed(status, "exited before the run's end").await);
        }
        done[k] = true;
    }
    for k in 0..2 {
        if done[k] {
            continue;
        }
        match tokio::time::timeout(Duration::from_secs(2), procs[k].child.wait()).await {
            Ok(Ok(s)) if s.success() => {}
            Ok(Ok(s)) => return Err(procs[k].failed(s, "failed at the run's end").await),
            _ => {
                let _ = procs[k].child.kill().await;
                return Err(Failure::Runtime(anyhow::anyhow!("the {} did not stop after the run", procs[k].name)));
            }
        }
    }
    Ok(())
}

/// The user's controller's process group, ended with the run: SIGTERM after a run that
/// ended well (a pipeline's other programs finish their output), SIGKILL otherwise.
struct ControllerGroup {
    pgid: Option<u32>,
    ok: bool,
}

impl Drop for ControllerGroup {
    fn drop(&mut self) {
        if let Some(pgid) = self.pgid.and_then(|p| i32::try_from(p).ok()) {
            let signal = if self.ok { libc::SIGTERM } else { libc::SIGKILL };
            // SAFETY: kill has no memory preconditions; a group that is gone gives ESRCH.
            unsafe { libc::kill(-pgid, signal) };
        }
    }
}

/// Whether the adversary has said it is stopping the run, allowing its stdout line a
/// moment to be read (a process it stopped can exit before the line is through the pipe).
async fn stopped(stopping: &AtomicBool) -> bool {
    for _ in 0..20 {
        if stopping.load(Ordering::SeqCst) {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    false
}
