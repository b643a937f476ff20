//! Loading policy bundles for a plant, with errors that say which file and why.

use std::path::Path;

use controller::bundle::{Bundle, Role};
use plant_sim::Plant;

use crate::failure::{CmdResult, Failure};

/// Reads a bundle and checks it fits `plant` and has `role`.
pub fn load_bundle(path: &Path, plant: &dyn Plant, role: Role) -> CmdResult<Bundle> {
    let bad = |e: String| Failure::BadInput(anyhow::anyhow!("{e}"));
    let bundle = Bundle::read(path).map_err(|e| bad(e.to_string()))?;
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
