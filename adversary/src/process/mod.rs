//! The adversary process: the compromised scheduler and sensor path. It paces the loop on
//! CLOCK_MONOTONIC (instant i at T0 + t_i/speed, t_i = i·ΔT + γ_i), asks the plant for the
//! state there (announcing γ_{i+1}, so the plant integrates ahead), writes δ_i through the
//! library's one sensor path ([`crate::sensor`]) and releases the controller. It ends the
//! run and reports one [`RunSummary`].
//!
//! open-loop replays the schedule's δ_i as recorded; closed-loop runs PGD online toward the
//! schedule's a*_i on the state actually observed; `--learned` runs Zhang et al.'s learned
//! adversary online on that state; online runs the Zero-One search itself on a planner
//! thread ([`crate::online`]: by default re-planning the τ steps ahead from each state it
//! observes), and steers toward the current plan's targets at every instant.
//!
//! The modules split the process as copper-rs splits a task from its runtime: `task` is
//! the work of an instant (offsets, the observation shown, the record), `episode` the
//! paced loop around it, `endpoints` the IPC, `stats` the timing statistics and the
//! summary, `setup` the checked inputs and the saved schedule. `src/bin/adversary.rs` parses and
//! prints.

use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use controller::BundlePolicy;
use schedules::clock::monotonic_ns;
use schedules::ipc::ReplayMode;
use schedules::process::Failure;
use schedules::schedule::Actuation;
use schedules::summary::RunSummary;

use crate::online::{PlanningKind, REFINEMENTS, REPLAN_EVERY};
use crate::pacing::{TuningRequest, tune_current_thread};

macro_rules! bad_input {
    ($($t:tt)*) => { return Err(schedules::process::Failure::BadInput(anyhow::anyhow!($($t)*))) };
}
macro_rules! bail {
    ($($t:tt)*) => { return Err(schedules::process::Failure::Runtime(anyhow::anyhow!($($t)*))) };
}

mod endpoints;
mod episode;
mod setup;
mod stats;
mod task;

use episode::{Episode, Instants};

/// The line the adversary prints on stdout as it stops the run, before its summary: a
/// controller that exits after it has ended with the run, one that exits before it has
/// left early (zo's supervisor reads it).
pub const STOPPING_LINE: &str = "stopping";

#[derive(Debug, Parser)]
#[command(name = "adversary", about = "Zero-One testbed: the adversary (scheduler + sensor path) process")]
pub struct Args {
    #[arg(long)]
    pub session: String,
    #[arg(long, value_name = "SCHEDULE.json")]
    pub schedule: PathBuf,
    /// The victim bundle the schedule was made for (its normalizer defines z; its sha256 is checked).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// open-loop (replay δ_i), closed-loop (PGD toward the schedule's a*_i online) or online
    /// (the Zero-One search runs here, with the schedule's settings).
    #[arg(long, default_value_t = ReplayMode::OpenLoop)]
    pub mode: ReplayMode,
    /// Wall-time scale; 0 = lockstep as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Another listener (zo replay's MCAP recorder) also reads the plant's and the
    /// controller's inputs: wait for both before starting.
    #[arg(long)]
    pub recorder: bool,
    /// Derive δ_i online with this learned adversary (Zhang et al.: z* = z + ε·tanh(m(z)) on
    /// the state observed) instead of replaying the schedule's δ; the schedule gives ε and γ.
    #[arg(long, value_name = "ADVERSARY.onnx")]
    pub learned: Option<PathBuf>,
    /// How the plant applies actions (recorded in the online schedule; the plant decides).
    #[arg(long, default_value_t = Actuation::Ideal)]
    pub actuation: Actuation,
    /// Online: the episode's length (default: the schedule's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Online: receding (re-plan the τ steps ahead every --replan-every steps from the state
    /// just observed) or partition (plan partition k + 1 while k runs, with --refinements).
    #[arg(long, default_value_t = PlanningKind::Receding)]
    pub planning: PlanningKind,
    /// Online, receding: re-plan every this many steps (each search has that many periods).
    #[arg(long, default_value_t = REPLAN_EVERY)]
    pub replan_every: usize,
    /// Online on a faithful loop: do not refine the next partition's plan from states
    /// observed in the running one (as --refinements 0).
    #[arg(long)]
    pub no_refine: bool,
    /// Online on a faithful loop: refine the next partition's plan this many times, from
    /// states observed at evenly spaced points of the running partition (each refinement
    /// continues the plan from a nearer prediction of the partition's start).
    #[arg(long, default_value_t = REFINEMENTS)]
    pub refinements: usize,
    /// Online: the planner's threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write what was applied (γ, δ, a*) and what the plant paid as a schedule here.
    #[arg(long, value_name = "SCHEDULE.json")]
    pub save_schedule: Option<PathBuf>,
    #[command(flatten)]
    pub real_time: schedules::process::LoopArgs,
    /// How long to wait for the other processes to appear, and for each answer.
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
}

/// Runs the whole episode with the plant and the controller of `args.session`. `stopping`
/// is called once the last instant is done and before the stop messages go out (the binary
/// prints [`STOPPING_LINE`] there).
pub fn run(args: &Args, stopping: impl FnOnce() -> std::io::Result<()>) -> Result<RunSummary, Failure> {
    let setup::Checked { schedule, bundle, period, steps: n, env } = setup::check(args)?;
    let wait = args.real_time.wait_strategy();
    let victim = BundlePolicy::new(&bundle);

    // Online: the planner thread plans partition 0 before the run starts. It is spawned
    // before this thread asks for SCHED_FIFO, so it (and the search's worker threads)
    // keep the ordinary policy and the real-time processes preempt them.
    let (attack, cfg_online) = setup::attack_of(args, &schedule, n, &env, &victim)?;

    let timeout = Duration::from_secs_f64(args.timeout_s);
    let endpoints = endpoints::Endpoints::connect(args, timeout)?;
    let tuning = tune_current_thread(&TuningRequest { cpu: args.real_time.cpu, ..TuningRequest::default() });
    // T0 a few ms ahead, so instant 0 is not late by the set-up.
    let clock = Instants { t0: monotonic_ns() + 5_000_000, period, speed: args.speed };
    let records_targets = cfg_online.as_ref().is_some_and(|c| c.uses_pgd());
    let task = task::Task::new(attack, victim, &schedule.header, records_targets, args.save_schedule.as_deref())?;
    let faithful = args.actuation == Actuation::Faithful;
    let mut episode = Episode::new(&endpoints, task, clock, wait, timeout, faithful);
    let totals = episode.play(n)?;
    stopping().map_err(anyhow::Error::from)?;
    endpoints.send_stops(clock.t0)?;

    let Episode { task, stats, .. } = episode;
    let online =
        setup::save_applied(args, &schedule, task.attack, cfg_online, &env, &period, task.trace, totals.terminated)?;
    Ok(stats::summary(args, &schedule, wait, &totals, &stats, online, tuning))
}
