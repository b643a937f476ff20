//! Loading policy bundles for a plant, with errors that say which file and why.

use std::path::Path;

use controller::bundle::{Bundle, Role};
use plant_sim::Plant;

use crate::failure::{CmdResult, Failure};

/// The `--policy` value naming the victim compiled into `zo` (see `controller::victims`).
pub const BUILTIN: &str = "builtin";

/// Reads a bundle (or the built-in victim) and checks it fits `plant` and has `role`.
pub fn load_bundle(path: &Path, plant: &dyn Plant, role: Role) -> CmdResult<Bundle> {
    let bad = |e: String| Failure::BadInput(anyhow::anyhow!("{e}"));
    let bundle = if path.as_os_str() == BUILTIN && role == Role::Victim {
        let bytes = controller::victims::builtin(plant.env_name()).ok_or_else(|| {
            bad(format!(
                "--policy builtin: no victim is built in for {} (there are HalfCheetah-v4, Hopper-v4 and DubinsRejoin)",
                plant.env_name()
            ))
        })?;
        Bundle::from_bytes(bytes.to_vec()).map_err(|e| bad(format!("the built-in victim: {e}")))?
    } else {
        Bundle::read(path).map_err(|e| bad(e.to_string()))?
    };
    if bundle.meta.role != role {
        return Err(bad(format!(
            "{}: is a{} bundle; this needs a{}",
            path.display(),
            if bundle.meta.role == Role::Victim { " victim" } else { "n adversary" },
            if role == Role::Victim { " victim policy" } else { "n adversary (zhang:) bundle" }
        )));
    }
    let act = if role == Role::Victim { plant.act_dim() } else { 0 };
    bundle.check_env(plant.env_name(), plant.obs_dim(), act).map_err(|e| bad(format!("{}: {e}", path.display())))?;
    Ok(bundle)
}
