//! `zo import-atla`: an ATLA release checkpoint → a policy bundle.

use crate::output::say;
use controller::atla::{EnvInfo, import};
use controller::bundle::Role;
use plant_sim::{AnyPlant, Plant};
use serde_json::json;

use crate::cli::ImportAtlaArgs;
use crate::failure::{Classify, CmdResult};

pub fn run(args: ImportAtlaArgs) -> CmdResult {
    let plant = AnyPlant::new(args.env).runtime(format!("cannot build {}", args.env))?;
    let info = EnvInfo {
        name: plant.env_name().into(),
        obs_dim: plant.obs_dim(),
        action_low: plant.action_low().to_vec(),
        action_high: plant.action_high().to_vec(),
    };
    let role = args.role.as_deref().map(|r| if r == "victim" { Role::Victim } else { Role::Adversary });
    let bundle = import(&args.checkpoint, &info, role).bad_input("import failed")?;
    bundle
        .check_env(
            plant.env_name(),
            plant.obs_dim(),
            if bundle.meta.role == Role::Victim { plant.act_dim() } else { 0 },
        )
        .bad_input(format!("{} does not fit {}", args.checkpoint.display(), args.env))?;
    bundle.write(&args.out).runtime("cannot write the bundle")?;
    let role = if bundle.meta.role == Role::Victim { "victim" } else { "adversary" };
    let recurrent = bundle.is_recurrent();
    if args.json {
        let out = json!({
            "bundle": args.out, "env": bundle.meta.env, "role": role, "recurrent": recurrent,
            "inputs": bundle.network.input_width(), "input_padding": bundle.network.pad.len(),
            "outputs": bundle.network.output_width(), "sha256": bundle.sha256, "source": bundle.meta.source,
        });
        say!("{out}");
    } else {
        say!(
            "wrote {} — {} {role} for {}, {} inputs{}, {} outputs, sha256 {}",
            args.out.display(),
            if recurrent { "LSTM" } else { "MLP" },
            bundle.meta.env,
            bundle.network.input_width(),
            if bundle.network.pad.is_empty() {
                String::new()
            } else {
                format!(" (+{} constant padding)", bundle.network.pad.len())
            },
            bundle.network.output_width(),
            &bundle.sha256[..16]
        );
    }
    Ok(())
}
