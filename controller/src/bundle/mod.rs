//! Policy bundles: one ONNX file per policy (docs/design.md §4).
//!
//! The graph maps the normalized observation z (plus h, c for recurrent policies) to the
//! action mean; `metadata_props` carry what turns a raw observation into z and the mean
//! into an action (normalizer, action bounds), the env id and the role. A bundle is
//! loaded twice over: by tract (the inference engine of record) and into the
//! differentiable [`Evaluator`] (exact ∂/∂z for PGD), both from the same bytes.

mod eval;
pub mod network;
mod onnx_io;
mod tract_runner;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub use eval::Evaluator;
pub use network::{Activation, Layer, Network};
pub use tract_runner::TractPolicy;

/// Written into every bundle; readers refuse other values.
pub const FORMAT: &str = "zo-policy-bundle/1";

#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("cannot read policy bundle {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write policy bundle {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Graph(String),
    #[error("metadata '{key}' {problem}")]
    Metadata { key: String, problem: String },
    #[error("{}: {msg}", path.display())]
    InFile { path: PathBuf, msg: String },
    #[error("policy bundle is for {bundle} but the plant is {plant}")]
    WrongEnv { bundle: String, plant: String },
    #[error("policy {what} width is {bundle} but {env} has {plant}")]
    WrongWidth { what: &'static str, bundle: usize, plant: usize, env: String },
    #[error("tract could not load the bundle: {0}")]
    Tract(String),
}

/// Victim policies output the action mean; adversaries (Zhang's learned attack) output
/// m(z), applied as z + ε·tanh(m(z)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Victim,
    Adversary,
}

impl Role {
    fn as_str(self) -> &'static str {
        match self {
            Role::Victim => "victim",
            Role::Adversary => "adversary",
        }
    }
}

/// z = clip((s − mean) / (std + eps), −clip, clip), over the env's observation entries.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    pub eps: f64,
    pub clip: f64,
}

impl Normalizer {
    pub fn apply(&self, obs: &[f64], z: &mut [f64]) {
        for (((z, s), m), sd) in z.iter_mut().zip(obs).zip(&self.mean).zip(&self.std) {
            *z = ((s - m) / (sd + self.eps)).clamp(-self.clip, self.clip);
        }
    }
}

/// Everything about a bundle but its weights.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleMeta {
    pub role: Role,
    pub env: String,
    pub normalizer: Normalizer,
    /// Victims only: the action is clip(mean, low, high).
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
    /// Free text: where the weights came from.
    pub source: String,
}

/// A loaded, validated bundle.
#[derive(Debug, Clone)]
pub struct Bundle {
    pub meta: BundleMeta,
    pub network: Network,
    /// The file's bytes, for tract and for hashing into schedules.
    pub bytes: Vec<u8>,
    pub sha256: String,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn json_floats(key: &str, v: &[f64]) -> (String, String) {
    (key.to_string(), serde_json::to_string(v).expect("floats serialize"))
}

impl Bundle {
    /// Builds a bundle in memory (validating widths against the metadata).
    pub fn new(meta: BundleMeta, network: Network) -> Result<Bundle, BundleError> {
        let mut metadata = vec![
            ("zo.format".to_string(), FORMAT.to_string()),
            ("zo.role".to_string(), meta.role.as_str().to_string()),
            ("zo.env".to_string(), meta.env.clone()),
            json_floats("zo.obs_mean", &meta.normalizer.mean),
            json_floats("zo.obs_std", &meta.normalizer.std),
            ("zo.obs_eps".to_string(), serde_json::to_string(&meta.normalizer.eps).unwrap()),
            ("zo.obs_clip".to_string(), serde_json::to_string(&meta.normalizer.clip).unwrap()),
            ("zo.input_padding".to_string(), network.pad.len().to_string()),
            ("zo.source".to_string(), meta.source.clone()),
        ];
        if meta.role == Role::Victim {
            metadata.push(json_floats("zo.action_low", &meta.action_low));
            metadata.push(json_floats("zo.action_high", &meta.action_high));
        }
        let bytes = onnx_io::write(&network, &metadata);
        let bundle = Bundle::from_bytes(bytes)?;
        debug_assert_eq!(bundle.network, network);
        Ok(bundle)
    }

    /// Parses and validates ONNX bytes.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Bundle, BundleError> {
        let parsed = onnx_io::read(&bytes)?;
        let meta = parse_meta(&parsed.metadata)?;
        let network = parsed.network;
        let z = network.input_width();
        if meta.normalizer.mean.len() != z || meta.normalizer.std.len() != z {
            return Err(BundleError::Metadata {
                key: "zo.obs_mean".into(),
                problem: format!("has {} entries but the graph input z has {z}", meta.normalizer.mean.len()),
            });
        }
        let pad: usize = parsed.metadata.get("zo.input_padding").and_then(|v| v.parse().ok()).unwrap_or(usize::MAX);
        if pad != network.pad.len() {
            return Err(BundleError::Metadata {
                key: "zo.input_padding".into(),
                problem: format!("says {pad} but the graph pads {}", network.pad.len()),
            });
        }
        if meta.role == Role::Victim
            && (meta.action_low.len() != network.output_width() || meta.action_high.len() != network.output_width())
        {
            return Err(BundleError::Metadata {
                key: "zo.action_low".into(),
                problem: format!(
                    "bounds have {} entries but the graph outputs {}",
                    meta.action_low.len(),
                    network.output_width()
                ),
            });
        }
        if meta.role == Role::Adversary && network.output_width() < z {
            return Err(BundleError::Graph(format!(
                "an adversary must output at least z's {z} entries, got {}",
                network.output_width()
            )));
        }
        let sha256 = hex(&Sha256::digest(&bytes));
        Ok(Bundle { meta, network, bytes, sha256 })
    }

    pub fn read(path: &Path) -> Result<Bundle, BundleError> {
        let bytes = std::fs::read(path).map_err(|source| BundleError::Read { path: path.to_path_buf(), source })?;
        Bundle::from_bytes(bytes).map_err(|e| BundleError::InFile { path: path.to_path_buf(), msg: e.to_string() })
    }

    /// Writes atomically: a temporary file beside `path`, then a rename.
    pub fn write(&self, path: &Path) -> Result<(), BundleError> {
        let err = |source| BundleError::Write { path: path.to_path_buf(), source };
        let name = path.file_name().ok_or_else(|| err(std::io::Error::other("no file name")))?;
        let tmp = path.with_file_name(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
        std::fs::write(&tmp, &self.bytes).map_err(err)?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(e)
        })
    }

    /// Checks the bundle fits a plant: env id and observation/action widths.
    pub fn check_env(&self, env: &str, obs_dim: usize, act_dim: usize) -> Result<(), BundleError> {
        if self.meta.env != env {
            return Err(BundleError::WrongEnv { bundle: self.meta.env.clone(), plant: env.into() });
        }
        let z = self.network.input_width();
        if z != obs_dim {
            return Err(BundleError::WrongWidth { what: "input", bundle: z, plant: obs_dim, env: env.into() });
        }
        let out = self.network.output_width();
        match self.meta.role {
            Role::Victim if out != act_dim => {
                Err(BundleError::WrongWidth { what: "output", bundle: out, plant: act_dim, env: env.into() })
            }
            _ => Ok(()),
        }
    }

    pub fn is_recurrent(&self) -> bool {
        self.network.hidden().is_some()
    }
}

fn parse_meta(m: &HashMap<String, String>) -> Result<BundleMeta, BundleError> {
    let get = |key: &str| {
        m.get(key).ok_or_else(|| BundleError::Metadata {
            key: key.into(),
            problem: "is missing (not a zo policy bundle?)".into(),
        })
    };
    let floats = |key: &str| -> Result<Vec<f64>, BundleError> {
        let v: Vec<f64> = serde_json::from_str(get(key)?).map_err(|e| BundleError::Metadata {
            key: key.into(),
            problem: format!("is not a list of numbers: {e}"),
        })?;
        if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(BundleError::Metadata { key: key.into(), problem: format!("entry {i} = {x} is not finite") });
        }
        Ok(v)
    };
    let number = |key: &str| -> Result<f64, BundleError> {
        get(key)?
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| BundleError::Metadata { key: key.into(), problem: "is not a finite number".into() })
    };
    let format = get("zo.format")?;
    if format != FORMAT {
        return Err(BundleError::Metadata {
            key: "zo.format".into(),
            problem: format!("is '{format}', this build reads '{FORMAT}'"),
        });
    }
    let role = match get("zo.role")?.as_str() {
        "victim" => Role::Victim,
        "adversary" => Role::Adversary,
        other => {
            return Err(BundleError::Metadata {
                key: "zo.role".into(),
                problem: format!("is '{other}' (expected victim or adversary)"),
            });
        }
    };
    let normalizer = Normalizer {
        mean: floats("zo.obs_mean")?,
        std: floats("zo.obs_std")?,
        eps: number("zo.obs_eps")?,
        clip: number("zo.obs_clip")?,
    };
    if normalizer.std.iter().any(|s| *s < 0.0) || normalizer.clip <= 0.0 || normalizer.eps < 0.0 {
        return Err(BundleError::Metadata {
            key: "zo.obs_std".into(),
            problem: "std, eps must be ≥ 0 and clip > 0".into(),
        });
    }
    let (action_low, action_high) = match role {
        Role::Victim => {
            let (low, high) = (floats("zo.action_low")?, floats("zo.action_high")?);
            if low.len() != high.len() || low.iter().zip(&high).any(|(l, h)| l > h) {
                return Err(BundleError::Metadata {
                    key: "zo.action_low".into(),
                    problem: "and zo.action_high do not form ranges".into(),
                });
            }
            (low, high)
        }
        Role::Adversary => (vec![], vec![]),
    };
    Ok(BundleMeta {
        role,
        env: get("zo.env")?.clone(),
        normalizer,
        action_low,
        action_high,
        source: m.get("zo.source").cloned().unwrap_or_default(),
    })
}
