//! `zo eval`: a victim bundle over seeds, clean or under an observation attack.

use crate::output::say;
use std::path::Path;

use adversary::eval::{ObservationAttack, evaluate};
use controller::bundle::Role;
use controller::{BundlePolicy, LearnedAdversary};
use plant_sim::GymPlant;
use serde_json::json;

use crate::cli::EvalArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use crate::policy_io::load_bundle;

pub fn run(args: EvalArgs) -> CmdResult {
    let mut plant = GymPlant::new(args.env).runtime(format!("cannot build {}", args.env))?;
    let victim = load_bundle(&args.policy, &plant, Role::Victim)?;
    let eps = match args.eps {
        Some(e) if !(e.is_finite() && e > 0.0) => {
            return bad_input(format!("--eps {e}: the budget must be a finite number > 0"));
        }
        Some(e) => e,
        None => adversary::paper_eps(args.env),
    };
    if args.seeds.0.is_empty() {
        return bad_input("--seeds: no seeds given");
    }
    let attack = match args.attack.as_str() {
        "none" => ObservationAttack::None,
        "random-obs" => ObservationAttack::RandomNoise { eps },
        spec if spec.starts_with("zhang:") => {
            let adv = load_bundle(Path::new(&spec["zhang:".len()..]), &plant, Role::Adversary)?;
            ObservationAttack::Learned { adversary: Box::new(LearnedAdversary::new(&adv)), eps }
        }
        other => return bad_input(format!("--attack {other}: expected none, random-obs or zhang:ADVERSARY.onnx")),
    };
    let result = evaluate(&mut plant, &BundlePolicy::new(&victim), &attack, &args.seeds.0, args.steps);
    let eps_out = if matches!(attack, ObservationAttack::None) { None } else { Some(eps) };
    if args.json {
        let out = json!({
            "env": args.env.name(), "policy": args.policy, "policy_sha256": victim.sha256,
            "attack": args.attack, "eps": eps_out, "seeds": result.seeds, "per_seed": result.per_seed,
            "mean": result.mean, "std": result.std, "steps": result.steps,
        });
        say!("{out}");
    } else {
        let attack = match eps_out {
            Some(e) => format!("{} at ε = {e}", args.attack),
            None => "no attack".into(),
        };
        say!("{} — {}, {attack}, {} seeds", args.env, args.policy.display(), result.seeds.len());
        say!("  mean {:.1} ± {:.1} (std over seeds)", result.mean, result.std);
        for ((s, r), n) in result.seeds.iter().zip(&result.per_seed).zip(&result.steps) {
            say!("  seed {s:>3}: {r:>9.1} over {n} steps");
        }
    }
    Ok(())
}
