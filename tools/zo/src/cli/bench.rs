//! `zo bench`: the benchmarks.

use std::path::PathBuf;

use crate::strongest;
use adversary::pgd::PgdMode;
use clap::{Args, Subcommand};
use plant_sim::EnvRef;
use schedules::schedule::Threat;

use super::*;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Plant stepping against bare mj_step, and snapshot+restore cost, per environment.
    Plant(BenchPlantArgs),
    /// Policy forward and forward+backward latency: tract against the differentiable evaluator.
    Policy(BenchPolicyArgs),
    /// Cost of one Zero-One candidate rollout, split into physics, policy, PGD, optimizer and
    /// restore, against bare MuJoCo stepping measured in the same run.
    Attack(BenchAttackArgs),
    /// The real-time loop's hops and actuation error at 1 kHz, 125 Hz and 20 Hz, each beside
    /// the machine's floor for the same design measured in the same minute.
    Realtime(BenchRealtimeArgs),
    /// One member of a floor ring (`zo bench realtime` starts three).
    #[command(hide = true)]
    FloorMember(BenchFloorMemberArgs),
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo bench realtime            # ~3 minutes: 1 kHz × 5000, 125 Hz × 1000, 20 Hz × 1000 instants\n  \
    zo bench realtime --quick    # seconds: the same runs, short\n  \
    zo bench realtime --rates 1000 --json\n\n\
    Per rate, in the same minute: a ring of three processes passing a token with the loop's waits\n\
    (sleep to 100 µs before the due instant, then poll, yielding) over plain shared memory, the\n\
    same ring over iceoryx2 with the loop's message types (loaned and read in place, no event),\n\
    then the loop (`zo live`, built-in victim, clean, faithful actuation). Ratios loop ÷ floor:\n\
    hops against hops, the loop's actuation error against the ring's chain of three hops.\n\
    Goal: ≤ 1.5 at p50 and ≤ 2 at p99. Run it on an idle machine: anything beside it moves both.")]
pub struct BenchRealtimeArgs {
    /// Only these rates (Hz; of 1000, 125, 20).
    #[arg(long, value_delimiter = ',', value_name = "HZ,...")]
    pub rates: Option<Vec<u32>>,
    /// Instants per run (default per rate: 5000 at 1 kHz, 1000 at 125 and 20 Hz).
    #[arg(long)]
    pub instants: Option<usize>,
    /// Short runs (300, 60 and 20 instants): checks the bench runs, measures little.
    #[arg(long)]
    pub quick: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchFloorMemberArgs {
    #[arg(long)]
    pub transport: schedules::floor::Transport,
    #[arg(long)]
    pub session: String,
    #[arg(long)]
    pub period_ns: u64,
    #[arg(long)]
    pub instants: u64,
    #[arg(long)]
    pub t0_ns: u64,
    #[arg(long)]
    pub member: usize,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Example:\n  \
    zo bench attack --env HalfCheetah-v4 --policy nominal.onnx --json\n\n\
    ratio = (wall time per rollout) ÷ (bare mj_step time for the same number of control steps);\n\
    1.0 would mean the attack costs nothing beyond the physics. Runs on one thread.")]
pub struct BenchAttackArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, default_value = "HalfCheetah-v4", value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim (default: the shipped default victim for the env).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: Option<PathBuf>,
    #[arg(long, default_value = "obs")]
    pub threat: Threat,
    #[arg(long, default_value_t = strongest::TAU)]
    pub tau: usize,
    /// Rollouts per partition.
    #[arg(long, default_value_t = 300)]
    pub budget: usize,
    /// Partitions to run (the episode is partitions × tau steps long).
    #[arg(long, default_value_t = 3)]
    pub partitions: usize,
    /// The PGD loss [default: the strongest, directional; targeted is the cheaper inner step
    /// the figures of docs/figures.md were first measured with].
    #[arg(long, default_value_t = strongest::PGD_MODE)]
    pub pgd: PgdMode,
    /// Time a robust search (`zo optimize --robust-draws`): each candidate then runs its
    /// nominal rollout and N shadow replays, and the figures are per candidate.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub robust_draws: usize,
    /// The robust search's shadows: open-loop or closed-loop (`zo optimize --robust-replay`).
    #[arg(long, value_name = "MODE", default_value = "open-loop")]
    pub robust_replay: schedules::ipc::ReplayMode,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchPolicyArgs {
    /// Timed blocks (the median over them is reported).
    #[arg(long, default_value_t = 21)]
    pub blocks: usize,
    /// Calls per block.
    #[arg(long, default_value_t = 2000)]
    pub reps: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchPlantArgs {
    /// Alternating raw/wrapped blocks per environment (the median over them is reported).
    #[arg(long, default_value_t = 21)]
    pub blocks: usize,
    /// Control steps per block.
    #[arg(long, default_value_t = 1000)]
    pub steps_per_block: usize,
    /// Only these environments (default: all four).
    #[arg(long, num_args = 1.., value_parser = parse_env, value_name = "ENV")]
    pub env: Vec<EnvRef>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}
