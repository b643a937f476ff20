//! `zo import-atla` and `zo import-sb3`: an ATLA release checkpoint or a Stable-Baselines3
//! model → a policy bundle.

use crate::output::say;
use controller::atla::{EnvInfo, import};
use controller::bundle::Role;
use plant_sim::{AnyPlant, Plant};

use crate::cli::{ImportAtlaArgs, ImportSb3Args};
use crate::failure::{Classify, CmdResult};

fn env_info(plant: &AnyPlant) -> EnvInfo {
    EnvInfo::new(plant.env_name(), plant.obs_dim(), plant.action_low(), plant.action_high())
}

pub fn run_sb3(args: ImportSb3Args) -> CmdResult {
    crate::output::check_writable("--out", &args.out)?;
    let plant = crate::failure::build_plant(&args.env)?;
    let imported = controller::sb3::import(&args.model, args.vecnormalize.as_deref(), &env_info(&plant))
        .bad_input("import failed")?;
    let bundle = &imported.bundle;
    bundle.write(&args.out).runtime("cannot write the bundle")?;
    let hidden = &imported.hidden;
    if args.json {
        let out = crate::reports::ImportSb3Report {
            activation: format!("{:?}", imported.activation).to_lowercase(),
            algorithm: imported.algorithm.name().into(),
            bundle: args.out.clone(),
            env: bundle.meta.env.clone(),
            hidden: hidden.clone(),
            inputs: bundle.network.input_width(),
            outputs: bundle.network.output_width(),
            settings: imported.notes.clone(),
            sha256: bundle.sha256.clone(),
            source: bundle.meta.source.clone(),
            vecnormalize: imported.normalized,
        };
        say!("{}", serde_json::to_string(&out).expect("a report serializes"));
    } else {
        say!(
            "wrote {} — SB3 {} victim for {}, {} inputs{}, layers {hidden:?} ({:?}), {} outputs, sha256 {}",
            args.out.display(),
            imported.algorithm.name(),
            bundle.meta.env,
            bundle.network.input_width(),
            if imported.normalized { " (VecNormalize statistics as the normalizer)" } else { "" },
            imported.activation,
            bundle.network.output_width(),
            &bundle.sha256[..16]
        );
        for note in &imported.notes {
            say!("  {note}");
        }
    }
    Ok(())
}

pub fn run(args: ImportAtlaArgs) -> CmdResult {
    crate::output::check_writable("--out", &args.out)?;
    let plant = AnyPlant::new(args.env).runtime(format!("cannot build {}", args.env))?;
    let info = env_info(&plant);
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
        let out = crate::reports::ImportAtlaReport {
            bundle: args.out.clone(),
            env: bundle.meta.env.clone(),
            input_padding: bundle.network.pad.len(),
            inputs: bundle.network.input_width(),
            outputs: bundle.network.output_width(),
            recurrent,
            role: role.into(),
            sha256: bundle.sha256.clone(),
            source: bundle.meta.source.clone(),
        };
        say!("{}", serde_json::to_string(&out).expect("a report serializes"));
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
