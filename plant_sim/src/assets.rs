//! Where the gymnasium MJCF models are, and the check that they are the pinned ones.

use std::path::PathBuf;

use sha2::{Digest, Sha256};

use crate::{BuiltinModel, PlantError};

/// Runtime override of the models folder (for installs outside the source tree).
pub const MODELS_DIR_VAR: &str = "ZO_MODELS_DIR";

/// The folder holding the MJCF models: `$ZO_MODELS_DIR`, else the `.deps/mujoco/models`
/// that `tools/scripts/setup.sh` filled, as seen when this crate was built.
/// Every MJCF model of the pinned gymnasium 1.4.0 wheel, as `tools/scripts/setup.sh` unpacks them
/// (its `MODELS`; a test keeps the two lists equal).
pub const GYMNASIUM_MODELS: [&str; 14] = [
    "ant.xml",
    "half_cheetah.xml",
    "hopper.xml",
    "humanoid.xml",
    "humanoidstandup.xml",
    "inverted_double_pendulum.xml",
    "inverted_pendulum.xml",
    "point.xml",
    "pusher.xml",
    "pusher_v5.xml",
    "reacher.xml",
    "swimmer.xml",
    "walker2d.xml",
    "walker2d_v5.xml",
];

pub fn models_dir() -> PathBuf {
    match std::env::var_os(MODELS_DIR_VAR) {
        Some(dir) => PathBuf::from(dir),
        None => PathBuf::from(env!("ZO_DEPS_DIR")).join("mujoco").join("models"),
    }
}

/// The verified path of an environment's model file.
pub fn model_path(spec: &BuiltinModel) -> Result<PathBuf, PlantError> {
    let path = models_dir().join(spec.model_file);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(PlantError::ModelMissing { path });
        }
        Err(source) => return Err(PlantError::ModelRead { path, source }),
    };
    let got = hex(&Sha256::digest(&bytes));
    if got != spec.model_sha256 {
        return Err(PlantError::ModelChecksum { path, got, want: spec.model_sha256.to_string() });
    }
    Ok(path)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
