//! The attack defaults `zo` uses: the library's strongest measured configuration
//! ([`adversary::strongest`], re-exported), and the observation budget's rule worded with
//! its flag.

pub use adversary::strongest::*;
use plant_sim::EnvRef;

/// `--eps` as given, else [`default_eps`]; a threat that perturbs no observation needs
/// none (0). A spec plant without `[attack] eps` asks for the flag.
pub fn eps(given: Option<f64>, env: &EnvRef, perturbs_observation: bool) -> crate::failure::CmdResult<f64> {
    match (given, default_eps(env)) {
        (Some(e), _) | (None, Some(e)) => Ok(e),
        (None, None) if !perturbs_observation => Ok(0.0),
        (None, None) => crate::failure::bad_input(format!(
            "--eps: {env} has no default observation budget (its spec sets no [attack] eps); give --eps"
        )),
    }
}
