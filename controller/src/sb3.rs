//! Importing Stable-Baselines3 models (`model.save` zips of PPO, A2C, SAC and TD3 with
//! `MlpPolicy`) into policy bundles, without torch: the bundle computes the action SB3's
//! `model.predict(obs, deterministic=True)` returns.
//!
//! What is read, from SB3 2.x's `save_to_zip_file` layout:
//! - `data` (JSON): the action space's `low`/`high` (numpy's `str()` of the arrays, readable
//!   without unpickling), the observation and action shapes, and `policy_kwargs` — plain
//!   JSON unless it holds a class (`activation_fn`), in which case it is a base64 cloudpickle,
//!   read by our pickle VM without importing anything (classes stay names).
//! - `policy.pth` (a `torch.save` state dict, read by [`crate::checkpoint`]).
//! - optionally `vecnormalize.pkl` (a pickled `VecNormalize`): its observation statistics
//!   become the bundle's normalizer, z = clip((obs − mean)/√(var + ε), ±clip_obs).
//!
//! The deterministic forward passes (SB3's `policies.py`, `sac/policies.py`,
//! `td3/policies.py`): PPO and A2C (`ActorCriticPolicy`): the policy MLP
//! (`mlp_extractor.policy_net`, Tanh by default) then `action_net`, the mean of the Gaussian,
//! clipped to the action bounds by `predict`; SAC: `actor.latent_pi` (ReLU by default), then
//! `actor.mu`, squashed by tanh and mapped onto the bounds (`unscale_action`); TD3:
//! `actor.mu`, an MLP ending in Tanh, mapped onto the bounds the same way.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use base64::Engine;

use crate::atla::EnvInfo;
use crate::bundle::{Activation, Bundle, BundleError, BundleMeta, Layer, Network, Normalizer, Role};
use crate::checkpoint::{Checkpoint, CheckpointError, Tensor, Value, numpy_f64};

#[derive(Debug, thiserror::Error)]
pub enum Sb3Error {
    // The OS error is the source, printed once by whoever prints the chain.
    #[error("cannot read {}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("{}: {msg}", path.display())]
    Layout { path: PathBuf, msg: String },
}

/// Which SB3 policy a zip holds, told by its state dict's keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    /// PPO or A2C (`ActorCriticPolicy`: the same deterministic action).
    ActorCritic,
    Sac,
    Td3,
}

impl Algorithm {
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::ActorCritic => "PPO/A2C",
            Algorithm::Sac => "SAC",
            Algorithm::Td3 => "TD3",
        }
    }

    /// SB3's default `activation_fn` for the policy's hidden layers.
    fn default_activation(self) -> Activation {
        match self {
            Algorithm::ActorCritic => Activation::Tanh,
            Algorithm::Sac | Algorithm::Td3 => Activation::Relu,
        }
    }
}

/// An imported model: the bundle and what was found in the zip.
#[derive(Debug)]
pub struct Imported {
    pub bundle: Bundle,
    pub algorithm: Algorithm,
    pub activation: Activation,
    pub normalized: bool,
}

/// Imports `model` (an SB3 `.zip`), folding `vecnormalize`'s observation statistics into the
/// normalizer when given.
pub fn import(model: &Path, vecnormalize: Option<&Path>, env: &EnvInfo) -> Result<Imported, Sb3Error> {
    let read = |path: &Path| std::fs::read(path).map_err(|source| Sb3Error::Io { path: path.to_path_buf(), source });
    let bytes = read(model)?;
    let statistics = vecnormalize.map(|p| read(p).map(|b| (b, p))).transpose()?;
    import_bytes(&bytes, model, statistics.as_ref().map(|(b, p)| (b.as_slice(), *p)), env)
}

/// [`import`] of bytes already read: the zip (`model` names it in errors) and the
/// VecNormalize pickle with its name.
pub fn import_bytes(
    bytes: &[u8],
    model: &Path,
    vecnormalize: Option<(&[u8], &Path)>,
    env: &EnvInfo,
) -> Result<Imported, Sb3Error> {
    let layout = |msg: String| Sb3Error::Layout { path: model.to_path_buf(), msg };
    let entries = crate::checkpoint::zip_entries(bytes).map_err(|e| {
        // It starts as a zip but has no end record: cut short (a copy or download stopped).
        if bytes.starts_with(b"PK\x03\x04") && !bytes.windows(4).any(|w| w == b"PK\x05\x06") {
            layout(format!(
                "the zip is truncated: it has no end record ({} bytes); copy the model file again",
                bytes.len()
            ))
        } else {
            layout(e.to_string())
        }
    })?;
    let entry = |name: &str| -> Result<&[u8], Sb3Error> {
        entries.iter().find(|(n, _)| n == name).map(|(_, b)| b.as_slice()).ok_or_else(|| {
            // A zip cut short loses its end record; the last one left is the inner torch
            // archive's (policy.pth is itself a zip), so its entries are all that is seen.
            let inner = entries.iter().any(|(n, _)| n.ends_with("/data.pkl"));
            layout(if inner {
                "the zip is truncated: its end record is missing (only the torch archive stored inside it \
                     was found); copy the model file again"
                    .to_string()
            } else {
                format!("no `{name}` in the zip (is this a Stable-Baselines3 model.save file?)")
            })
        })
    };
    let data: serde_json::Value =
        serde_json::from_slice(entry("data")?).map_err(|e| layout(format!("`data` is not JSON: {e}")))?;
    let policy = Checkpoint::from_bytes(entry("policy.pth")?, &model.join("policy.pth"))?;
    let sd = policy.state_dict(&policy.root)?;

    let algorithm = algorithm_of(&sd).map_err(layout)?;
    if sd.keys().any(|k| k.starts_with("mlp_extractor.shared_net")) {
        return Err(layout("shared actor-critic layers (SB3 < 1.8) are not supported".into()));
    }
    let activation = activation(&data, algorithm).map_err(layout)?;

    let (low, high) = check_spaces(&data, env).map_err(layout)?;

    let layers = policy_layers(&sd, algorithm, activation, &low, &high).map_err(layout)?;

    let normalizer = match vecnormalize {
        Some((bytes, path)) => vec_normalizer(bytes, path, env.obs_dim)?,
        None => Normalizer { mean: vec![0.0; env.obs_dim], std: vec![1.0; env.obs_dim], eps: 0.0, clip: f64::MAX },
    };
    let source = format!(
        "Stable-Baselines3 {} model {}{}",
        algorithm.name(),
        model.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        vecnormalize
            .map(|(_, p)| format!(
                " with {}",
                p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
            ))
            .unwrap_or_default()
    );
    let meta = BundleMeta {
        role: Role::Victim,
        env: env.name.clone(),
        normalizer,
        action_low: env.action_low.clone(),
        action_high: env.action_high.clone(),
        source,
    };
    let network = Network { pad: vec![], layers };
    let bundle = Bundle::new(meta, network)?;
    Ok(Imported { bundle, algorithm, activation, normalized: vecnormalize.is_some() })
}

/// Which algorithm's actor the state dict holds, from its keys.
fn algorithm_of(sd: &HashMap<String, Tensor>) -> Result<Algorithm, String> {
    Ok(if sd.contains_key("mlp_extractor.policy_net.0.weight") || sd.contains_key("action_net.weight") {
        Algorithm::ActorCritic
    } else if sd.contains_key("actor.latent_pi.0.weight") || sd.contains_key("actor.mu.weight") {
        Algorithm::Sac
    } else if sd.contains_key("actor.mu.0.weight") {
        Algorithm::Td3
    } else {
        return Err("the state dict is none of PPO/A2C, SAC or TD3 with MlpPolicy".into());
    })
}

/// The model's spaces, from `data`'s readable fields, against the env's: its action bounds.
fn check_spaces(data: &serde_json::Value, env: &EnvInfo) -> Result<(Vec<f64>, Vec<f64>), String> {
    // Only flat Box spaces map onto a plant's observation and action vectors: say which
    // space a model has when it has another.
    let kind = |space: &str| data[space][":type:"].as_str().unwrap_or("").to_string();
    for (space, what) in [("observation_space", "observations"), ("action_space", "actions")] {
        let t = kind(space);
        if let Some(other) =
            ["Discrete", "MultiDiscrete", "MultiBinary", "Dict", "Tuple"].iter().find(|k| t.contains(&format!(".{k}'")))
        {
            return Err(format!("{space}: {other} {what} are not supported (only continuous Box spaces are)"));
        }
    }
    // The spaces, from their readable fields.
    let obs_shape = shape(&data["observation_space"]).map_err(|m| format!("observation_space: {m}"))?;
    let (low, high) = action_bounds(&data["action_space"]).map_err(|m| format!("action_space: {m}"))?;
    if obs_shape.len() > 1 {
        return Err(format!(
            "observation_space: shape {obs_shape:?} is an image (CnnPolicy): only flat vector observations are supported"
        ));
    }
    if obs_shape != [env.obs_dim] {
        return Err(format!("the model observes shape {obs_shape:?} but {} observes {}", env.name, env.obs_dim));
    }
    if low.len() != env.action_low.len() {
        return Err(format!(
            "the model acts with {} actions but {} takes {}",
            low.len(),
            env.name,
            env.action_low.len()
        ));
    }
    if let Some(i) = (0..low.len()).find(|&i| low[i] != env.action_low[i] || high[i] != env.action_high[i]) {
        return Err(format!(
            "action {i}: the model's bounds [{}, {}] are not {}'s [{}, {}]",
            low[i], high[i], env.name, env.action_low[i], env.action_high[i]
        ));
    }
    Ok((low, high))
}

/// The actor as dense layers: the hidden stack, the output layer with its squash, and for
/// SAC and TD3 the affine map of [−1, 1] onto the action bounds.
fn policy_layers(
    sd: &HashMap<String, Tensor>,
    algorithm: Algorithm,
    activation: Activation,
    low: &[f64],
    high: &[f64],
) -> Result<Vec<Layer>, String> {
    let tensor =
        |name: &str| -> Result<&Tensor, String> { sd.get(name).ok_or_else(|| format!("the state dict has no {name}")) };
    let dense = |prefix: &str, activation: Activation| -> Result<Layer, String> {
        let (w, b) = (tensor(&format!("{prefix}.weight"))?, tensor(&format!("{prefix}.bias"))?);
        crate::atla::dense_layer(prefix, w, b, activation)
    };
    // nn.Sequential numbering: Linear at 0, activation at 1, Linear at 2, ...
    let sequential = |prefix: &str, activation: Activation| -> Result<Vec<Layer>, String> {
        let mut layers = vec![];
        let mut k = 0;
        while sd.contains_key(&format!("{prefix}.{k}.weight")) {
            layers.push(dense(&format!("{prefix}.{k}"), activation)?);
            k += 2;
        }
        Ok(layers)
    };
    let mut layers = match algorithm {
        Algorithm::ActorCritic => {
            let mut l = sequential("mlp_extractor.policy_net", activation)?;
            l.push(dense("action_net", Activation::Identity)?);
            l
        }
        Algorithm::Sac => {
            let mut l = sequential("actor.latent_pi", activation)?;
            l.push(dense("actor.mu", Activation::Tanh)?);
            l
        }
        Algorithm::Td3 => {
            let mut l = sequential("actor.mu", activation)?;
            // The last Linear is followed by Tanh, not the hidden activation.
            if let Some(Layer::Dense { activation: a, .. }) = l.last_mut() {
                *a = Activation::Tanh;
            }
            l
        }
    };
    if layers.is_empty() {
        return Err("the policy network has no layers".into());
    }
    // SAC and TD3 squash into [−1, 1] and `unscale_action` maps that onto the bounds:
    // low + ½(a + 1)(high − low), a diagonal affine layer (left out for [−1, 1] itself).
    if algorithm != Algorithm::ActorCritic && (low.iter().any(|&l| l != -1.0) || high.iter().any(|&h| h != 1.0)) {
        let n = low.len();
        let mut weight = vec![0.0f32; n * n];
        for i in 0..n {
            weight[i * n + i] = (0.5 * (high[i] - low[i])) as f32;
        }
        let bias = (0..n).map(|i| (low[i] + 0.5 * (high[i] - low[i])) as f32).collect();
        layers.push(Layer::Dense { inputs: n, outputs: n, weight, bias, activation: Activation::Identity });
    }
    Ok(layers)
}

/// `policy_kwargs["activation_fn"]`, or the algorithm's default.
fn activation(data: &serde_json::Value, algorithm: Algorithm) -> Result<Activation, String> {
    let kwargs = &data["policy_kwargs"];
    let Some(serialized) = kwargs.get(":serialized:").and_then(|s| s.as_str()) else {
        return Ok(algorithm.default_activation());
    };
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(serialized.trim())
        .map_err(|e| format!("policy_kwargs: bad base64: {e}"))?;
    let value = crate::checkpoint::unpickle(&bytes).map_err(|e| format!("policy_kwargs: {e}"))?;
    match value.get("activation_fn") {
        None => Ok(algorithm.default_activation()),
        Some(Value::Global(module, name)) => match (module.as_str(), name.as_str()) {
            ("torch.nn.modules.activation", "Tanh") => Ok(Activation::Tanh),
            ("torch.nn.modules.activation", "ReLU") => Ok(Activation::Relu),
            ("torch.nn.modules.activation", "Sigmoid") => Ok(Activation::Sigmoid),
            _ => Err(format!("activation_fn {module}.{name} is not supported (Tanh, ReLU, Sigmoid are)")),
        },
        Some(other) => Err(format!("activation_fn is {}, not a class", other.kind())),
    }
}

/// A space's `_shape` field.
fn shape(space: &serde_json::Value) -> Result<Vec<usize>, String> {
    space["_shape"]
        .as_array()
        .ok_or("no _shape (only Box spaces are supported)")?
        .iter()
        .map(|d| d.as_u64().map(|d| d as usize).ok_or_else(|| format!("_shape entry {d} is not a size")))
        .collect()
}

/// A Box space's bounds from numpy's `str()` of them (`"[-1. -1.  1.]"`).
fn action_bounds(space: &serde_json::Value) -> Result<(Vec<f64>, Vec<f64>), String> {
    let parse = |key: &str| -> Result<Vec<f64>, String> {
        let text = space[key].as_str().ok_or_else(|| format!("no readable `{key}`"))?;
        text.trim()
            .trim_start_matches('[')
            .trim_end_matches(']')
            .split_whitespace()
            .map(|t| t.parse::<f64>().map_err(|_| format!("`{key}` entry {t:?} is not a number")))
            .collect()
    };
    let (low, high) = (parse("low")?, parse("high")?);
    let n: usize = shape(space)?.iter().product();
    if low.len() != n || high.len() != n {
        return Err(format!("{} low and {} high entries for shape of {n}", low.len(), high.len()));
    }
    if let Some(i) = (0..n).find(|&i| !(low[i].is_finite() && high[i].is_finite() && low[i] < high[i])) {
        return Err(format!("bounds [{}, {}] of action {i} are not a finite range", low[i], high[i]));
    }
    Ok((low, high))
}

/// A `VecNormalize` pickle's observation statistics as a normalizer.
fn vec_normalizer(bytes: &[u8], path: &Path, obs_dim: usize) -> Result<Normalizer, Sb3Error> {
    let layout = |msg: String| Sb3Error::Layout { path: path.to_path_buf(), msg };
    let root = crate::checkpoint::unpickle(bytes).map_err(|e| layout(e.to_string()))?;
    if root.class_name().is_none_or(|c| !c.ends_with("VecNormalize")) {
        return Err(layout(format!("expected a pickled VecNormalize, found {}", root.kind())));
    }
    let number = |key: &str| root.get(key).and_then(|v| v.as_f64()).ok_or_else(|| layout(format!("no {key}")));
    if root.get("norm_obs").and_then(|v| v.as_i64()) == Some(0) {
        return Ok(Normalizer { mean: vec![0.0; obs_dim], std: vec![1.0; obs_dim], eps: 0.0, clip: f64::MAX });
    }
    let (epsilon, clip) = (number("epsilon")?, number("clip_obs")?);
    let rms = root.get("obs_rms").ok_or_else(|| layout("no obs_rms".into()))?;
    let array = |key: &str| -> Result<Vec<f64>, Sb3Error> {
        let v = rms.get(key).ok_or_else(|| layout(format!("obs_rms has no {key}")))?;
        numpy_f64(&v).map_err(|e| layout(format!("obs_rms.{key}: {e}")))
    };
    let (mean, var) = (array("mean")?, array("var")?);
    if mean.len() != obs_dim || var.len() != obs_dim {
        return Err(layout(format!("statistics of {} observations, the plant has {obs_dim}", mean.len())));
    }
    if let Some(i) = (0..obs_dim).find(|&i| !(mean[i].is_finite() && var[i].is_finite() && var[i] >= 0.0)) {
        return Err(layout(format!("obs_rms entry {i}: mean {} and var {} are not statistics", mean[i], var[i])));
    }
    // SB3 divides by √(var + ε); the bundle by (std + eps): carry √(var + ε) as the std.
    let std = var.iter().map(|v| (v + epsilon).sqrt()).collect();
    Ok(Normalizer { mean, std, eps: 0.0, clip })
}
