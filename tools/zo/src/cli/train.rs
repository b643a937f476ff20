//! `zo train`: the built-in victims' trainer.

use std::path::PathBuf;

use clap::Args;
use plant_sim::EnvRef;

use super::*;

#[derive(Debug, Args)]
#[command(after_long_help = "Examples (the shipped default victims):\n  \
    zo train --env HalfCheetah-v4 --seed 0 --iterations 400 --out victims/halfcheetah.onnx\n  \
    zo train --env Hopper-v4 --seed 0 --iterations 400 --directions 8 --top 4 --step-size 0.01 --noise 0.025 --out victims/hopper.onnx\n\n\
    The same seed gives the same bundle for any --threads.")]
pub struct TrainArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// ARS iterations (each runs 2 × --directions episodes).
    #[arg(long, default_value_t = 300)]
    pub iterations: usize,
    /// Random directions per iteration (N).
    #[arg(long, default_value_t = 32)]
    pub directions: usize,
    /// Best directions used in the update (b).
    #[arg(long, default_value_t = 4)]
    pub top: usize,
    /// Step size α.
    #[arg(long, default_value_t = 0.02)]
    pub step_size: f64,
    /// Exploration noise ν.
    #[arg(long, default_value_t = 0.03)]
    pub noise: f64,
    /// Hidden tanh layer widths (none: a linear policy, as in ARS).
    #[arg(long, num_args = 0.., value_delimiter = ',')]
    pub hidden: Vec<usize>,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Start from this linear policy bundle (its normalizer too), lifted into the --hidden
    /// network: one tanh layer whose first units carry the linear map at a small scale, so
    /// training starts at the linear policy's behavior.
    #[arg(long, value_name = "LINEAR.onnx")]
    pub init: Option<PathBuf>,
    /// Every K iterations, score the current policy on --select-seeds and keep the best
    /// one seen (0: keep the last iterate, as ARS does).
    #[arg(long, default_value_t = 0, value_name = "K")]
    pub select_every: usize,
    /// Held-out starting states for --select-every (keep them apart from evaluation seeds).
    #[arg(long, default_value = "1000..1004", value_parser = parse_seeds)]
    pub select_seeds: Seeds,
    /// Fold the trained normalizer into the first layer and ship an identity normalizer,
    /// so the network reads the env's observation itself and an attack's ε is measured in
    /// it (for envs whose observation is already normalized, as SafeRL's DubinsRejoin).
    #[arg(long)]
    pub fold_normalizer: bool,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}
