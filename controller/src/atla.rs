//! Importing the ATLA release's checkpoints (the paper's victims and Zhang's learned
//! adversaries) into policy bundles, without torch.

use std::path::Path;

use crate::bundle::{
    Activation, Bundle, BundleError, BundleMeta, Layer, Network, Normalizer, Role, network::torch_gates_to_onnx,
};
use crate::checkpoint::{Checkpoint, CheckpointError, Tensor, Value, numpy_f64};

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("{}: {msg}", path.display())]
    Layout { path: std::path::PathBuf, msg: String },
}

/// What the importer needs to know of the plant.
#[derive(Debug, Clone)]
pub struct EnvInfo {
    pub name: String,
    pub obs_dim: usize,
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
}

impl EnvInfo {
    pub fn new(name: &str, obs_dim: usize, action_low: &[f64], action_high: &[f64]) -> EnvInfo {
        EnvInfo { name: name.into(), obs_dim, action_low: action_low.to_vec(), action_high: action_high.to_vec() }
    }
}

/// A torch `nn.Linear` (`PREFIX.weight` [out, in], `PREFIX.bias` [out]) as a dense layer.
pub(crate) fn dense_layer(prefix: &str, w: &Tensor, b: &Tensor, activation: Activation) -> Result<Layer, String> {
    if w.shape.len() != 2 || b.shape != [w.shape[0]] {
        return Err(format!("{prefix} has weight {:?} and bias {:?}", w.shape, b.shape));
    }
    Ok(Layer::Dense {
        inputs: w.shape[1],
        outputs: w.shape[0],
        weight: w.data.clone(),
        bias: b.data.clone(),
        activation,
    })
}

/// Imports `path`. `role = None` picks the adversary for `attack-*` files, else the victim.
pub fn import(path: &Path, env: &EnvInfo, role: Option<Role>) -> Result<Bundle, ImportError> {
    import_checkpoint(Checkpoint::read(path)?, path, env, role)
}

/// [`import`] of a checkpoint already read (`path` names it, and its file name picks the role
/// when `role` is None).
pub fn import_checkpoint(
    ck: Checkpoint,
    path: &Path,
    env: &EnvInfo,
    role: Option<Role>,
) -> Result<Bundle, ImportError> {
    let layout = |msg: String| ImportError::Layout { path: path.to_path_buf(), msg };
    let is_attack_file = path.file_name().is_some_and(|n| n.to_string_lossy().starts_with("attack-"));
    let role = role.unwrap_or(if is_attack_file { Role::Adversary } else { Role::Victim });
    let key = match role {
        Role::Victim => "policy_model",
        Role::Adversary => "adversary_policy_model",
    };
    let model =
        ck.root.get(key).ok_or_else(|| layout(format!("no '{key}' state dict (is this an ATLA release file?)")))?;
    let sd = ck.state_dict(&model)?;

    let rs = ck
        .root
        .get("envs")
        .and_then(|e| e.index(0))
        .and_then(|e| e.get("state_filter"))
        .and_then(|f| f.get("rs"))
        .ok_or_else(|| layout("no envs[0].state_filter.rs (RunningStat)".into()))?;
    let filter = ck.root.get("envs").and_then(|e| e.index(0)).and_then(|e| e.get("state_filter")).unwrap();
    let clip = filter.get("clip").and_then(|c| c.as_f64()).unwrap_or(10.0);
    let n = rs.get("_n").and_then(|v| v.as_i64()).ok_or_else(|| layout("RunningStat._n missing".into()))? as f64;
    let arr = |v: Option<Value>, what: &str| -> Result<Vec<f64>, ImportError> {
        numpy_f64(&v.ok_or_else(|| layout(format!("RunningStat.{what} missing")))?).map_err(ImportError::from)
    };
    let mean = arr(rs.get("_M"), "_M")?;
    let s = arr(rs.get("_S"), "_S")?;
    // RunningStat.std: sqrt(_S / (_n − 1)), or |_M| with a single sample.
    let std: Vec<f64> =
        s.iter().zip(&mean).map(|(s, m)| if n > 1.0 { (s / (n - 1.0)).sqrt() } else { m.abs() }).collect();
    let eps = 1e-8;

    let width = mean.len();
    if width < env.obs_dim {
        return Err(layout(format!("the normalizer has {width} entries but {} observes {}", env.name, env.obs_dim)));
    }
    // Entries past the env's observation (Ant's 84 contact forces) are raw zeros; their
    // normalized constant is baked into the graph.
    let pad: Vec<f32> =
        (env.obs_dim..width).map(|k| ((0.0 - mean[k]) / (std[k] + eps)).clamp(-clip, clip) as f32).collect();
    let normalizer = Normalizer { mean: mean[..env.obs_dim].to_vec(), std: std[..env.obs_dim].to_vec(), eps, clip };

    let t = |name: &str| -> Result<&Tensor, ImportError> {
        sd.get(name).ok_or_else(|| layout(format!("'{key}' has no {name}")))
    };
    let dense = |prefix: &str, act: Activation| -> Result<Layer, ImportError> {
        dense_layer(prefix, t(&format!("{prefix}.weight"))?, t(&format!("{prefix}.bias"))?, act).map_err(layout)
    };
    let layers = if sd.contains_key("lstm.weight_ih_l0") {
        let (w_ih, w_hh) = (t("lstm.weight_ih_l0")?, t("lstm.weight_hh_l0")?);
        let (b_ih, b_hh) = (t("lstm.bias_ih_l0")?, t("lstm.bias_hh_l0")?);
        let hidden = w_hh.shape[1];
        let embedding = dense("embedding_layer", Activation::Identity)?;
        let mut b = torch_gates_to_onnx(&b_ih.data, hidden);
        b.extend(torch_gates_to_onnx(&b_hh.data, hidden));
        let lstm = Layer::Lstm {
            inputs: w_ih.shape[1],
            hidden,
            w: torch_gates_to_onnx(&w_ih.data, hidden),
            r: torch_gates_to_onnx(&w_hh.data, hidden),
            b,
        };
        vec![embedding, lstm, dense("output_layer", Activation::Identity)?]
    } else {
        let mut layers = vec![];
        let mut k = 0;
        while sd.contains_key(&format!("affine_layers.{k}.weight")) {
            layers.push(dense(&format!("affine_layers.{k}"), Activation::Tanh)?);
            k += 1;
        }
        layers.push(dense("final_mean", Activation::Identity)?);
        layers
    };
    let network = Network { pad, layers };
    if network.layers[0].inputs() != width {
        return Err(layout(format!(
            "the first layer takes {} inputs but the normalizer has {width}",
            network.layers[0].inputs()
        )));
    }
    let (action_low, action_high) = match role {
        Role::Victim => (env.action_low.clone(), env.action_high.clone()),
        Role::Adversary => (vec![], vec![]),
    };
    let source = format!(
        "ATLA release checkpoint {} ({key})",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    );
    let meta = BundleMeta { role, env: env.name.clone(), normalizer, action_low, action_high, source };
    Ok(Bundle::new(meta, network)?)
}
