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
//! clipped to the action bounds by `predict` — or, with gSDE's `squash_output`, squashed by
//! tanh and mapped onto the bounds (`unscale_action`); SAC: `actor.latent_pi` (ReLU by
//! default), then `actor.mu` (with gSDE, followed by Hardtanh(±`clip_mean`)), squashed by tanh
//! and mapped onto the bounds; TD3 and DDPG: `actor.mu`, an MLP ending in Tanh, mapped onto
//! the bounds the same way.
//!
//! The algorithm comes from `data`'s `policy_class` (cross-checked with the state dict's
//! keys), and every setting that changes the deterministic action is read from `data`
//! (`use_sde`, `policy_kwargs`: `squash_output`, `clip_mean`, `activation_fn`, `net_arch`,
//! `features_extractor_class`): each is reproduced, or the model is refused naming it.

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
            Algorithm::Td3 => "TD3/DDPG",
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
    /// The policy's hidden layer sizes (`net_arch`'s, checked against the weights).
    pub hidden: Vec<usize>,
    /// The settings from `data` that shaped the network (gSDE's squash, SAC's clip_mean).
    pub notes: Vec<String>,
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

    let settings = Settings::read(&data).map_err(layout)?;
    let algorithm = algorithm_of(&sd, settings.class.as_ref(), settings.use_sde).map_err(layout)?;
    if sd.keys().any(|k| k.starts_with("mlp_extractor.shared_net")) {
        return Err(layout("shared actor-critic layers (SB3 < 1.8) are not supported".into()));
    }
    settings.check_extractor(&sd).map_err(layout)?;
    let activation = settings.activation(algorithm).map_err(layout)?;

    let (low, high) = check_spaces(&data, env).map_err(layout)?;

    let (layers, notes) = policy_layers(&sd, algorithm, activation, &settings, &low, &high).map_err(layout)?;
    let hidden = settings.hidden_sizes(algorithm).map_err(layout)?;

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
    Ok(Imported { bundle, algorithm, activation, normalized: vecnormalize.is_some(), hidden, notes })
}

/// Which algorithm's actor the state dict holds: `policy_class` names it, and the state
/// dict's keys must agree; a model without `policy_class` is told by its keys alone.
fn algorithm_of(
    sd: &HashMap<String, Tensor>,
    class: Option<&(String, String)>,
    use_sde: bool,
) -> Result<Algorithm, String> {
    let by_keys = if sd.contains_key("mlp_extractor.policy_net.0.weight") || sd.contains_key("action_net.weight") {
        Some(Algorithm::ActorCritic)
    } else if sd.contains_key("actor.latent_pi.0.weight") || sd.contains_key("actor.mu.weight") {
        Some(Algorithm::Sac)
    } else if sd.contains_key("actor.mu.0.weight") {
        // TD3's mu is a Sequential; so is SAC's under gSDE (Linear, Hardtanh), and TD3 has no
        // gSDE.
        Some(if use_sde { Algorithm::Sac } else { Algorithm::Td3 })
    } else {
        None
    };
    let Some((module, name)) = class else {
        return by_keys.ok_or_else(|| "the state dict is none of PPO/A2C, SAC or TD3 with MlpPolicy".to_string());
    };
    let algorithm = match (module.as_str(), name.as_str()) {
        ("stable_baselines3.common.policies", "ActorCriticPolicy") => Algorithm::ActorCritic,
        ("stable_baselines3.sac.policies", "SACPolicy") => Algorithm::Sac,
        ("stable_baselines3.td3.policies", "TD3Policy") => Algorithm::Td3,
        _ => {
            let what = if name.contains("Cnn") {
                " — a CnnPolicy, for image observations"
            } else if name.contains("MultiInput") {
                " — a MultiInputPolicy, for Dict observations"
            } else {
                ""
            };
            return Err(format!(
                "policy_class {module}.{name} is not supported{what} (the MlpPolicy of PPO, A2C, SAC, TD3 and DDPG \
                 is: ActorCriticPolicy, SACPolicy, TD3Policy)"
            ));
        }
    };
    match by_keys {
        Some(keys) if keys == algorithm || (algorithm == Algorithm::Sac && keys == Algorithm::Td3) => Ok(algorithm),
        Some(keys) => Err(format!("policy_class is {name} but the state dict holds a {} actor", keys.name())),
        None => Err(format!("policy_class is {name} but the state dict has none of its actor's weights")),
    }
}

/// An empty `net_arch` list.
static EMPTY: serde_json::Value = serde_json::Value::Array(Vec::new());

/// What `data` says about the policy beyond its weights.
#[derive(Debug, Default)]
struct Settings {
    /// `policy_class` as (module, name), when readable.
    class: Option<(String, String)>,
    use_sde: bool,
    /// `policy_kwargs`, as JSON (a pickled one converted: classes become `{":class:": "m.n"}`).
    kwargs: serde_json::Value,
}

impl Settings {
    fn read(data: &serde_json::Value) -> Result<Settings, String> {
        let class = match data["policy_class"].get(":serialized:").and_then(|s| s.as_str()) {
            Some(serialized) => match unpickle_base64(serialized).map_err(|e| format!("policy_class: {e}"))? {
                Value::Global(module, name) => Some((module, name)),
                other => return Err(format!("policy_class is {}, not a class", other.kind())),
            },
            None => None,
        };
        let use_sde = match &data["use_sde"] {
            serde_json::Value::Null => false,
            v => v.as_bool().ok_or_else(|| format!("use_sde is {v}, not a boolean"))?,
        };
        let kwargs = &data["policy_kwargs"];
        let kwargs = match kwargs.get(":serialized:").and_then(|s| s.as_str()) {
            Some(serialized) => to_json(&unpickle_base64(serialized).map_err(|e| format!("policy_kwargs: {e}"))?),
            None => kwargs.clone(),
        };
        Ok(Settings { class, use_sde, kwargs })
    }

    fn kwarg_bool(&self, name: &str) -> Result<Option<bool>, String> {
        match &self.kwargs[name] {
            serde_json::Value::Null => Ok(None),
            v => v.as_bool().map(Some).ok_or_else(|| format!("policy_kwargs.{name} is {v}, not a boolean")),
        }
    }

    fn class_kwarg(&self, name: &str) -> Option<String> {
        self.kwargs[name][":class:"].as_str().map(str::to_string)
    }

    /// `activation_fn`, or the algorithm's default.
    fn activation(&self, algorithm: Algorithm) -> Result<Activation, String> {
        match self.class_kwarg("activation_fn").as_deref() {
            None if self.kwargs["activation_fn"].is_null() => Ok(algorithm.default_activation()),
            None => Err(format!("policy_kwargs.activation_fn is {}, not a class", self.kwargs["activation_fn"])),
            Some("torch.nn.modules.activation.Tanh") => Ok(Activation::Tanh),
            Some("torch.nn.modules.activation.ReLU") => Ok(Activation::Relu),
            Some("torch.nn.modules.activation.Sigmoid") => Ok(Activation::Sigmoid),
            Some(other) => Err(format!("activation_fn {other} is not supported (Tanh, ReLU, Sigmoid are)")),
        }
    }

    /// Only MlpPolicy's FlattenExtractor (no weights) passes the observation on unchanged.
    fn check_extractor(&self, sd: &HashMap<String, Tensor>) -> Result<(), String> {
        const FLATTEN: &str = "stable_baselines3.common.torch_layers.FlattenExtractor";
        match self.class_kwarg("features_extractor_class") {
            Some(class) if class != FLATTEN => {
                return Err(format!(
                    "policy_kwargs.features_extractor_class = {class} is not supported (only MlpPolicy's \
                     FlattenExtractor: its layers would sit before the policy network, which a bundle cannot hold)"
                ));
            }
            None if !self.kwargs["features_extractor_class"].is_null() => {
                return Err(format!(
                    "policy_kwargs.features_extractor_class is {}, not a class",
                    self.kwargs["features_extractor_class"]
                ));
            }
            _ => {}
        }
        let mut weights: Vec<&String> = sd.keys().filter(|k| k.contains("features_extractor.")).collect();
        weights.sort();
        match weights.first() {
            Some(key) => Err(format!("the features extractor has weights ({key}): only FlattenExtractor is supported")),
            None => Ok(()),
        }
    }

    /// The policy's hidden sizes `net_arch` declares (SB3's defaults when it is absent).
    fn hidden_sizes(&self, algorithm: Algorithm) -> Result<Vec<usize>, String> {
        let arch = &self.kwargs["net_arch"];
        let list = match arch {
            serde_json::Value::Null => {
                return Ok(match algorithm {
                    Algorithm::ActorCritic => vec![64, 64],
                    Algorithm::Sac => vec![256, 256],
                    Algorithm::Td3 => vec![400, 300],
                });
            }
            // dict(pi=…, vf=…/qf=…); SB3 takes a missing `pi` as no hidden layer.
            serde_json::Value::Object(m) => m.get("pi").unwrap_or(&EMPTY),
            // SB3 < 1.8's [dict(pi=…, vf=…)], which SB3 2.x still reads as its first entry.
            serde_json::Value::Array(items) if items.len() == 1 && items[0].is_object() => {
                items[0].get("pi").unwrap_or(&EMPTY)
            }
            other => other,
        };
        list.as_array()
            .ok_or_else(|| format!("policy_kwargs.net_arch is {arch}, not a list of sizes"))?
            .iter()
            .map(|v| {
                v.as_u64().map(|v| v as usize).ok_or_else(|| format!("policy_kwargs.net_arch entry {v} is not a size"))
            })
            .collect()
    }
}

fn unpickle_base64(serialized: &str) -> Result<Value, String> {
    let bytes =
        base64::engine::general_purpose::STANDARD.decode(serialized.trim()).map_err(|e| format!("bad base64: {e}"))?;
    crate::checkpoint::unpickle(&bytes).map_err(|e| e.to_string())
}

/// A pickled value as JSON: what `data` would hold had it not needed pickling.
fn to_json(v: &Value) -> serde_json::Value {
    use serde_json::Value as J;
    match v {
        Value::None => J::Null,
        Value::Bool(b) => J::Bool(*b),
        Value::Int(i) => J::from(*i),
        Value::Float(f) => serde_json::Number::from_f64(*f).map_or(J::Null, J::Number),
        Value::Str(s) => J::String(s.clone()),
        Value::Tuple(items) => J::Array(items.iter().map(to_json).collect()),
        Value::List(items) => J::Array(items.borrow().iter().map(to_json).collect()),
        Value::Dict(entries) => J::Object(
            entries
                .borrow()
                .iter()
                .map(|(k, v)| (k.as_str().map_or_else(|| k.kind(), str::to_string), to_json(v)))
                .collect(),
        ),
        Value::Global(module, name) => serde_json::json!({ ":class:": format!("{module}.{name}") }),
        other => J::String(other.kind()),
    }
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
/// SAC, TD3 and squashed gSDE the affine map of [−1, 1] onto the action bounds; with what
/// of `settings` shaped them.
fn policy_layers(
    sd: &HashMap<String, Tensor>,
    algorithm: Algorithm,
    activation: Activation,
    settings: &Settings,
    low: &[f64],
    high: &[f64],
) -> Result<(Vec<Layer>, Vec<String>), String> {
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
    let mut notes = vec![];
    let squash_output = settings.kwarg_bool("squash_output")?.unwrap_or(false);
    if squash_output && !(algorithm == Algorithm::ActorCritic && settings.use_sde) {
        return Err("policy_kwargs.squash_output without use_sde (SB3 itself refuses it)".into());
    }
    let (hidden, mut layers) = match algorithm {
        Algorithm::ActorCritic => {
            let hidden = sequential("mlp_extractor.policy_net", activation)?;
            // gSDE's squash: the mean through tanh (SB3's TanhBijector), then onto the bounds.
            let out = if squash_output { Activation::Tanh } else { Activation::Identity };
            if squash_output {
                notes.push("use_sde with squash_output: the mean through tanh, then onto the bounds".into());
            }
            (hidden, vec![dense("action_net", out)?])
        }
        Algorithm::Sac => {
            let hidden = sequential("actor.latent_pi", activation)?;
            let clip_mean = match &settings.kwargs["clip_mean"] {
                serde_json::Value::Null => 2.0,
                v => v.as_f64().ok_or_else(|| format!("policy_kwargs.clip_mean is {v}, not a number"))?,
            };
            let out = if settings.use_sde && clip_mean > 0.0 {
                // gSDE: mu = Sequential(Linear, Hardtanh(±clip_mean)), then tanh.
                notes.push(format!("use_sde: the mean clipped to ±{clip_mean} (clip_mean), then tanh"));
                let mu = dense("actor.mu.0", Activation::Identity)?;
                let width = mu.outputs();
                let mut l = vec![mu];
                l.extend(hardtanh_then_tanh(width, clip_mean));
                l
            } else {
                vec![dense("actor.mu", Activation::Tanh)?]
            };
            (hidden, out)
        }
        Algorithm::Td3 => {
            let mut l = sequential("actor.mu", activation)?;
            // The last Linear is followed by Tanh, not the hidden activation.
            let last = l.pop().ok_or("the policy network has no layers")?;
            let Layer::Dense { inputs, outputs, weight, bias, .. } = last else { unreachable!("dense layers only") };
            (l, vec![Layer::Dense { inputs, outputs, weight, bias, activation: Activation::Tanh }])
        }
    };
    let sizes: Vec<usize> = hidden.iter().map(Layer::outputs).collect();
    let declared = settings.hidden_sizes(algorithm)?;
    if sizes != declared {
        return Err(format!(
            "policy_kwargs.net_arch declares the policy's hidden layers {declared:?}, the state dict holds {sizes:?}"
        ));
    }
    layers.splice(0..0, hidden);
    // Squashed actions land in [−1, 1] and `unscale_action` maps that onto the bounds:
    // low + ½(a + 1)(high − low), a diagonal affine layer (left out for [−1, 1] itself).
    let squashed = algorithm != Algorithm::ActorCritic || squash_output;
    if squashed && (low.iter().any(|&l| l != -1.0) || high.iter().any(|&h| h != 1.0)) {
        let n = low.len();
        let mut weight = vec![0.0f32; n * n];
        for i in 0..n {
            weight[i * n + i] = (0.5 * (high[i] - low[i])) as f32;
        }
        let bias = (0..n).map(|i| (low[i] + 0.5 * (high[i] - low[i])) as f32).collect();
        layers.push(Layer::Dense { inputs: n, outputs: n, weight, bias, activation: Activation::Identity });
    }
    Ok((layers, notes))
}

/// Hardtanh(±c) then tanh as two dense layers a bundle holds: [x + c, x − c] through ReLU,
/// then relu(x + c) − relu(x − c) − c (= clamp(x, −c, c), to the rounding of x + c) through
/// tanh. Bundles have no clip operation, and this keeps PGD's gradient exact (0 outside).
fn hardtanh_then_tanh(n: usize, c: f64) -> [Layer; 2] {
    let mut spread = vec![0.0f32; 2 * n * n];
    let mut combine = vec![0.0f32; 2 * n * n];
    for i in 0..n {
        spread[i * n + i] = 1.0;
        spread[(n + i) * n + i] = 1.0;
        combine[i * 2 * n + i] = 1.0;
        combine[i * 2 * n + n + i] = -1.0;
    }
    let c32 = c as f32;
    let shifts = (0..2 * n).map(|k| if k < n { c32 } else { -c32 }).collect();
    [
        Layer::Dense { inputs: n, outputs: 2 * n, weight: spread, bias: shifts, activation: Activation::Relu },
        Layer::Dense { inputs: 2 * n, outputs: n, weight: combine, bias: vec![-c32; n], activation: Activation::Tanh },
    ]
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
