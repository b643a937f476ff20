//! `zo replay`, `zo live` and `zo recover`: the real-time loop's flags.

use std::path::PathBuf;

use clap::Args;
use plant_sim::EnvRef;
use schedules::ipc::{EngineKind, ReplayMode, WaitKind};
use schedules::schedule::Actuation;

use super::*;

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
    zo recover run.mcap.part             # writes run.mcap\n  \
    zo recover run.mcap.part saved.mcap\n\n\
    A run stopped by Ctrl-C, SIGTERM or SIGHUP finishes its file itself. One killed outright\n\
    (SIGKILL, the OOM killer, a power cut) leaves RUN.mcap.part: every chunk closed before the\n\
    kill (they close at least every 100 ms), perhaps half a chunk, and no summary, which\n\
    Foxglove and the indexed readers need. This keeps every message of every complete chunk\n\
    (a torn one is dropped whole), the metadata and attachments, with the same channel ids,\n\
    sequence numbers and times, and writes them with a summary and indexes. The .part file is\n\
    left as it was. Exit 2: not an MCAP file, nothing complete in it, or OUT exists.")]
pub struct RecoverArgs {
    /// The unfinished recording.
    #[arg(value_name = "PART")]
    pub part: PathBuf,
    /// Where to write the recording [default: PART without its `.part`].
    #[arg(value_name = "OUT")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo replay --schedule attack.json --policy builtin --speed 0          # lockstep, as fast as possible\n  \
    zo replay --schedule attack.json --policy nominal.onnx --speed 1 --actuation faithful --json\n  \
    zo replay --schedule attack.json --policy nominal.onnx --mode online --actuation faithful --save-schedule applied.json\n\n\
    Three processes talk over iceoryx2 shared memory: the adversary (the scheduler) decides γ_i and\n\
    sends plant_sim the request for instant i ahead; plant_sim integrates up to t_i as soon as\n\
    action i − 1 is in and publishes the state at T0 + t_i/speed; the adversary adds δ_i to the\n\
    normalized observation and releases the controller, whose action plant_sim applies at t_i\n\
    (ideal) or at its measured arrival (faithful). open-loop + ideal reproduces the offline total\n\
    reward bit for bit, and so does online + ideal in lockstep with --planning partition. Online,\n\
    each search's budget is fitted to the wall time it has (reported); a speed at which not even\n\
    one rollout fits is refused (exit 2). The summary gives the damage kept: (clean − real time) ÷\n\
    (clean − offline). If any process dies the others are stopped and zo exits 1 naming it.")]
pub struct ReplayArgs {
    /// The schedule from `zo optimize`.
    #[arg(long, value_name = "SCHEDULE.json")]
    pub schedule: PathBuf,
    /// The victim bundle the schedule was made for (`builtin`: the default victim).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// open-loop (replay δ_i), closed-loop (PGD online toward the schedule's a*_i) or online
    /// (the adversary process runs the Zero-One search itself with the schedule's settings,
    /// re-planning the τ steps ahead from each state it observes: with faithful actuation at
    /// speed 1 it kept 98% / 107% of the offline damage (obs, five seeds; obs+time 100% /
    /// 99%) on the paper's HalfCheetah Nominal / ATLA networks, against 48% / 4% open-loop and
    /// 65% / 11% closed-loop; docs/realtime.md's table).
    #[arg(long, default_value_t = ReplayMode::OpenLoop)]
    pub mode: ReplayMode,
    /// Online: the episode's length (default: the schedule's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Online: how the adversary process plans. receding (the default): every
    /// --replan-every steps it re-plans the τ steps ahead from the state it just observed,
    /// continuing the plan in force (each plan acts within a few steps of the state it was
    /// made from). partition: plans partition k + 1 while partition k runs, from a state
    /// predicted a whole partition ahead (--refinements correct it). Measured in docs/realtime.md's
    /// real-time table (docs/results/realtime).
    #[arg(long, default_value_t = adversary::online::PlanningKind::Receding)]
    pub planning: adversary::online::PlanningKind,
    /// Online, receding: re-plan every this many steps, 1 ≤ k < τ. The plan made from the
    /// state at instant i is read at step i + k + 1, so each search has k control periods of
    /// wall time (a larger k buys a larger budget per search with a staler state). Default:
    /// the smallest k from the threat's own whose wall time fits two rollouts of the search,
    /// measured before the run. The threat's own is 1 for obs (HalfCheetah ATLA: 122% of the
    /// damage kept, 117% every 2 steps) and 4 for the threats that shift time (HalfCheetah
    /// ATLA obs+time, seeds 0 and 1: 86% / 81% every step, 92% / 93% every 3, 100% / 101%
    /// every 4, 89% / 82% every 6). So obs gets 1 on HalfCheetah at speed 1 and 2 on Walker2d,
    /// whose rollouts take ~4 ms of its 8 ms period; in lockstep, the threat's own.
    #[arg(long)]
    pub replan_every: Option<usize>,
    /// Online on a faithful loop, partition planning: do not refine the next partition's
    /// plan from states observed in the running one (as --refinements 0; see --refinements).
    #[arg(long)]
    pub no_refine: bool,
    /// Online on a faithful loop, partition planning: how many times to refine the next partition's plan, from
    /// states observed at evenly spaced points of the running one; each refinement predicts
    /// the partition's start from a nearer state and continues the plan from there, keeping
    /// the better. Measured on HalfCheetah Nominal (seeds 0..2, speed 1): 9 (every 2 steps of
    /// τ = 20) kept 80% of the offline damage over nine runs, 3 kept 78%, 1 (halfway) 68%, 19 79%.
    #[arg(long, default_value_t = adversary::online::REFINEMENTS)]
    pub refinements: usize,
    /// Online: the planner's threads (default: all cores; the real-time processes preempt them).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write what the run applied (γ, δ, a*) and the rewards the plant paid, as a schedule
    /// (`zo eval --attack schedule:` replays it offline).
    #[arg(long, value_name = "SCHEDULE.json")]
    pub save_schedule: Option<PathBuf>,
    #[command(flatten)]
    pub real_time: RealTimeArgs,
    #[arg(long)]
    pub json: bool,
    /// Set by `zo live --attack zhang:`: the adversary process derives δ online with it.
    #[arg(skip)]
    pub learned: Option<PathBuf>,
    /// Set by `zo live`: what the summary calls the run (default: the schedule's replay).
    #[arg(skip)]
    pub title: Option<String>,
}

/// How the three real-time processes run (shared by `zo replay` and `zo live`).
#[derive(Debug, Clone, Args)]
pub struct RealTimeArgs {
    /// ideal (action i applied at t_i) or faithful (at its measured arrival).
    #[arg(long, default_value_t = Actuation::Ideal)]
    pub actuation: Actuation,
    /// Wall-time scale (50: HalfCheetah's 50 ms period takes 1 ms); 0 = lockstep, as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// The built-in controller's engine: evaluator (f64, the offline arithmetic; the default)
    /// or tract (f32 ONNX runtime).
    #[arg(long)]
    pub engine: Option<EngineKind>,
    /// Run this program as the controller instead of the built-in one: a command line (run
    /// by /bin/sh, so quotes work) whose process keeps the contract in schedules/IPC.md. It
    /// gets the session and the widths in ZO_* environment variables and is supervised like
    /// the built-in controller: exiting before the run's end, hanging past the silence limit
    /// or sending a malformed action stops the run (exit 1) naming it. Examples:
    /// examples/controllers/python and examples/controllers/c.
    #[arg(long, value_name = "'PROGRAM ARGS…'")]
    pub controller_cmd: Option<String>,
    /// Record every message and timing sample to this MCAP file (open it in Foxglove).
    #[arg(long, value_name = "OUT.mcap")]
    pub mcap: Option<PathBuf>,
    /// Serve the run live over Foxglove's WebSocket protocol while it runs (in Foxglove: Open
    /// connection → Foxglove WebSocket); the address defaults to 127.0.0.1:8765, port 0 picks
    /// a free one (printed). The same topics as the MCAP; both can be asked for at once.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = zo_recording::live::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    /// How often the robot's pose (`/plant/transforms`, its trails) is recorded and served, per
    /// second of wall time: a viewer draws at display rate, and the full state of every step is
    /// in /plant/state. 0: every step (at 1 kHz the poses were most of a recording's size).
    /// The last pose of the run is always written.
    #[arg(long, default_value_t = zo_recording::recorder::SCENE_HZ, value_name = "HZ", allow_negative_numbers = true)]
    pub scene_hz: f64,
    /// How each process waits for a message it knows is due: poll (sleep until 100 µs
    /// before it, then poll shared memory, yielding between polls: measured here ~22 µs a hop
    /// p50 at speed 1 and ~5 µs in lockstep, at 0.2–0.5% of a CPU per process) or event
    /// (block on iceoryx2's wake-up event: no CPU while waiting, but a process wake-up per
    /// hop, ~85 µs p50 here; kept to measure the difference).
    #[arg(long, default_value_t = WaitKind::Poll)]
    pub wait: WaitKind,
    /// With --wait poll: how long past its due instant a message is polled for before the
    /// process blocks on the event (bounds the CPU a late message costs; < the period).
    #[arg(long, default_value_t = 200.0)]
    pub poll_window_us: f64,
    /// Pin the processes' real-time threads: PLANT,ADVERSARY,CONTROLLER CPU numbers (e.g.
    /// 0,1,1), or none (the default: on this project's 2-vCPU VM pinning measured no better,
    /// since a switch between two processes sharing a vCPU costs tens of µs either way).
    #[arg(long, default_value = "none")]
    pub pin: String,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo live --env HalfCheetah-v4 --policy builtin --attack alternating-jitter --speed 5\n  \
    zo live --env HalfCheetah-v4 --policy nominal.onnx --attack zhang:nominal-zhang.onnx --actuation faithful --json\n  \
    zo live --env Hopper-v4 --policy builtin --speed 1 --mcap clean.mcap\n  \
    zo live --env HalfCheetah-v4 --policy nominal.onnx --attack zero-one --threat obs+time --actuation faithful\n\n\
    The same three processes as `zo replay`, for an attack with no schedule: the episode from\n\
    --seed's start runs once offline to fix the baseline's γ and δ (and the reference reward),\n\
    then in real time. Jitter and random δ do not depend on the state, so the processes replay\n\
    them; Zhang's adversary runs online in the adversary process on the state it observes.\n\
    zero-one runs the search offline at the full budget (the reference), then online in the\n\
    adversary process (as `zo replay --mode online`). With ideal actuation the real-time total\n\
    equals the offline one bit for bit (zero-one: in lockstep).")]
pub struct LiveArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim bundle (`builtin`: the default victim compiled into zo: HalfCheetah, Hopper and DubinsRejoin).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// none, random-obs, zhang:ADVERSARY.onnx, random-jitter, alternating-jitter,
    /// measured-jitter:FILE (see zo eval --help) or zero-one (the Zero-One search run online by
    /// the adversary process; see --threat, --budget).
    #[arg(long, default_value = "none")]
    pub attack: String,
    #[command(flatten)]
    pub measured: MeasuredFlags,
    /// zero-one: the search's settings, as `zo optimize` takes them (`--threat` required;
    /// online, each re-plan's budget is fitted down to the wall time it has, and the offline
    /// reference runs the full budget). The design protocol only: the real-time loop is the
    /// real plant.
    #[command(flatten, next_help_heading = "Zero-One search (--attack zero-one)")]
    pub search: SearchFlags,
    /// The episode's starting state (and the random baselines' stream).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub real_time: RealTimeArgs,
    /// Keep the schedule the run was derived from (zo-schedule/1, `search: baseline`); for
    /// zero-one, the schedule of what the online attack applied.
    #[arg(long, value_name = "SCHEDULE.json")]
    pub save_schedule: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}
