//! `zo import-atla` and `zo import-sb3`: bundles from other tools' checkpoints.

use std::path::PathBuf;

use clap::Args;
use plant_sim::{EnvId, EnvRef};

use super::*;

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo import-atla ../shared/atla/PPO/model-ppo-halfcheetah.model --env HalfCheetah-v4 --out cheetah.onnx\n  \
    zo import-atla ../shared/atla/PPO/attack-ppo-halfcheetah.model --env HalfCheetah-v4 --out cheetah-zhang.onnx\n\n\
    Files named attack-* import Zhang's adversary (its output m(z) is applied as z + ε·tanh(m(z)));\n\
    others import the victim. torch is not needed: both torch.save formats are read natively.")]
pub struct ImportAtlaArgs {
    /// The `.model` checkpoint from the ATLA release.
    #[arg(value_name = "CHECKPOINT")]
    pub checkpoint: PathBuf,
    /// The plant the policy was trained on.
    #[arg(long, ignore_case = true)]
    pub env: EnvId,
    /// Where to write the ONNX bundle (written atomically).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub out: PathBuf,
    /// Import the victim or the adversary regardless of the file name.
    #[arg(long, value_parser = ["victim", "adversary"])]
    pub role: Option<String>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
    zo import-sb3 ppo_hopper.zip --env Hopper-v4 --out hopper-ppo.onnx\n  \
    zo import-sb3 ppo_hopper.zip --vecnormalize vecnormalize.pkl --env Hopper-v4 --out hopper-ppo.onnx\n\n\
    The bundle computes SB3's model.predict(obs, deterministic=True): PPO and A2C the Gaussian's\n\
    mean clipped to the action bounds, SAC the tanh-squashed mean and TD3 its actor, both mapped\n\
    onto the bounds. torch and SB3 are not needed: the zip's policy.pth, its data JSON and the\n\
    VecNormalize pickle are read natively, without importing anything they name.")]
pub struct ImportSb3Args {
    /// The zip that SB3's `model.save` wrote.
    #[arg(value_name = "MODEL.zip")]
    pub model: PathBuf,
    /// The plant the policy was trained on (its observation width and action bounds must match).
    #[arg(long, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The `VecNormalize.save` pickle the model was trained under: its observation mean and
    /// variance become the bundle's normalizer (reward normalization does not affect actions).
    #[arg(long, value_name = "vecnormalize.pkl")]
    pub vecnormalize: Option<PathBuf>,
    /// Where to write the ONNX bundle (written atomically).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub out: PathBuf,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}
