//! `zo eval` and `zo rollout`: a victim under a baseline or a schedule, and a bare episode.

use std::path::PathBuf;

use clap::Args;
use plant_sim::EnvRef;
use schedules::protocol::Protocol;
use schedules::timing::Integration;

use super::*;

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx --attack zhang:cheetah-zhang.onnx --eps 0.15 --json\n  \
    zo eval --env Hopper-v4 --policy hopper.onnx --attack random-obs --seeds 0..99\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx --attack alternating-jitter\n  \
    zo eval --env HalfCheetah-v4 --policy cheetah.onnx --attack schedule:attack.json --json\n  \
    zo timing --wait sleep --fifo off --hdr-log idle.hlog && \\\n      \
    zo eval --env HalfCheetah-v4 --policy builtin --attack measured-jitter:idle.hlog --measured-scale 10\n\n\
    measured-jitter:FILE takes a zo timing --hdr-log interval log, a cyclictest -h histogram,\n\
    a recording (.mcap: its measured actuation errors) or a plain trace (first line lateness_us,\n\
    then one value per line): each lateness L becomes γ = k·L (k: --measured-scale), values past\n\
    ±ΔT/2 set to the edge and counted (docs/timing.md).\n\n\
    ε is in normalized-observation (z) units; its default is the paper's for the env\n\
    (HalfCheetah 0.15, Hopper 0.075, Walker2d 0.05, Ant 0.15).\n\n\
    A schedule (from `zo optimize`) carries its own start state: --attack schedule:FILE runs that\n\
    one episode (--seeds and --steps do not apply) and its mean is the episode's total reward,\n\
    equal bit for bit to the total_reward `zo optimize` printed.")]
pub struct EvalArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim policy bundle (`builtin`: the default victim compiled into zo: HalfCheetah, Hopper and DubinsRejoin).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// Seeds, inclusive range or list (10 starting states = 0..9).
    #[arg(long, default_value = "0..9", value_parser = parse_seeds)]
    pub seeds: Seeds,
    /// none, random-obs (δ uniform in the ε-ball), zhang:ADVERSARY.onnx, random-jitter
    /// (γ_i uniform in ±ΔT/2), alternating-jitter (γ_i = ∓ΔT/2), measured-jitter:FILE (γ from
    /// a machine's measured lateness) or schedule:SCHEDULE.json.
    #[arg(long, default_value = "none")]
    pub attack: String,
    /// Attack budget ‖δ‖∞ ≤ ε in z units (default: the paper's ε for the env).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    #[arg(long, default_value = "design", help = PROTOCOL_HELP)]
    pub protocol: Protocol,
    #[command(flatten)]
    pub measured: MeasuredFlags,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo rollout --env HalfCheetah-v4 --seed 0 --random-actions 1 --steps 1000\n  \
    zo rollout --env Hopper-v4 --init init.json --actions actions.json --gamma gamma.json --json\n  \
    zo rollout --env Walker2d-v4 --seed 3 --random-actions 0 --gamma alternating\n\n\
    File formats:\n  \
    INIT.json     {\"qpos\": [..nq..], \"qvel\": [..nv..]}\n  \
    ACTIONS.json  [[..act_dim..], ...]   one action per step, inside the actuators' control range\n  \
    GAMMA.json    [0.0, γ_1, ..., γ_N]   seconds; γ_0 = 0 and |γ_i| ≤ ΔT/2. N entries are also\n                accepted (then γ_N = 0: the episode ends on the grid).")]
pub struct RolloutArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// Start from the benchmark's reset distribution drawn with this seed.
    #[arg(long, conflicts_with = "init", required_unless_present = "init")]
    pub seed: Option<u64>,
    /// Start from the joint state in this file.
    #[arg(long, value_name = "INIT.json")]
    pub init: Option<PathBuf>,
    /// Actions to apply, one per step.
    #[arg(
        long,
        value_name = "ACTIONS.json",
        conflicts_with_all = ["random_actions", "policy"],
        required_unless_present_any = ["random_actions", "policy"]
    )]
    pub actions: Option<PathBuf>,
    /// Instead of actions: a victim policy bundle closing the loop (`builtin`: the default victim).
    #[arg(long, value_name = "BUNDLE.onnx", conflicts_with = "random_actions")]
    pub policy: Option<PathBuf>,
    /// Instead of a file: uniformly random actions in the control range from this seed.
    #[arg(long, value_name = "SEED")]
    pub random_actions: Option<u64>,
    /// Actuation offsets γ: a GAMMA.json file, `alternating` (±ΔT/2), `random:SEED`, or
    /// `measured:FILE` (a measured lateness record, drawn from --seed or 0; see zo eval --help).
    /// Default: none (γ ≡ 0, the benchmark).
    #[arg(long, value_name = "GAMMA")]
    pub gamma: Option<String>,
    #[command(flatten)]
    pub measured: MeasuredFlags,
    /// How a held duration is integrated: `exact` (model steps, then one shorter step) or
    /// `scaled` (all frame_skip substeps of d/frame_skip, as the paper's code did)
    /// [default: exact; scaled under --protocol paper].
    #[arg(long)]
    pub timing: Option<Integration>,
    /// With --protocol paper and --gamma, offsets live in the authors' period (each step's
    /// integrator step is 0.01 s + γ_{i+1}/frame_skip − γ_i/frame_skip) and the episode never
    /// stops at a fall, as their jitter runs; `alternating` and `random:SEED` return to the
    /// grid every 20 instants.
    #[arg(long, default_value = "design", help = PROTOCOL_HELP)]
    pub protocol: Protocol,
    /// Steps to run (at most; the episode stops at termination). Default: the number of
    /// actions, or the plant's episode length with --random-actions or --policy (its spec's time_limit, else 1000).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}
