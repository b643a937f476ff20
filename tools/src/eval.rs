//! `zo eval`: a victim bundle over seeds, clean, under a baseline attack, or replaying a
//! schedule from `zo optimize`.

use std::path::Path;

use adversary::eval::{Baseline, Evaluation, evaluate};
use controller::bundle::{Bundle, Role};
use controller::{BundlePolicy, LearnedAdversary};
use plant_sim::{AnyPlant, Plant};
use schedules::schedule::Schedule;
use serde_json::json;

use crate::cli::EvalArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use crate::output::say;
use crate::policy_io::load_bundle;

pub const ATTACKS: &str = "none, random-obs, zhang:ADVERSARY.onnx, random-jitter, alternating-jitter or schedule:FILE";

pub fn run(args: EvalArgs) -> CmdResult {
    let mut plant = AnyPlant::new(args.env).runtime(format!("cannot build {}", args.env))?;
    let victim = load_bundle(&args.policy, &plant, Role::Victim)?;
    if let Some(path) = args.attack.strip_prefix("schedule:") {
        return run_schedule(&args, &mut plant, &victim, Path::new(path));
    }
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
    let attack = match baseline(&args.attack, eps, &plant) {
        Some(parsed) => parsed?,
        None => return bad_input(format!("--attack {}: expected {ATTACKS}", args.attack)),
    };
    if args.eps.is_some() && attack.eps().is_none() {
        return bad_input(format!("--eps: the attack {} has no observation budget", attack.name()));
    }
    let result = evaluate(&mut plant, &BundlePolicy::new(&victim), &attack, &args.seeds.0, args.steps);
    report(&args, &victim, attack.eps(), &result);
    Ok(())
}

/// The baseline an `--attack` value names (`None`: not a baseline), loading Zhang's
/// adversary bundle for `zhang:FILE`.
pub fn baseline(spec: &str, eps: f64, plant: &AnyPlant) -> Option<CmdResult<Baseline>> {
    Some(Ok(match spec {
        "none" => Baseline::None,
        "random-obs" => Baseline::RandomObservation { eps },
        "random-jitter" => Baseline::RandomJitter,
        "alternating-jitter" => Baseline::AlternatingJitter,
        _ => {
            let path = spec.strip_prefix("zhang:")?;
            return Some(
                load_bundle(Path::new(path), plant, Role::Adversary)
                    .map(|adv| Baseline::Learned { adversary: Box::new(LearnedAdversary::new(&adv)), eps }),
            );
        }
    }))
}

fn run_schedule(args: &EvalArgs, plant: &mut AnyPlant, victim: &Bundle, path: &Path) -> CmdResult {
    let schedule = Schedule::read(path).bad_input("--attack schedule:")?;
    schedule
        .check_target(plant.env_name(), &victim.sha256, &plant.period())
        .bad_input(format!("--attack schedule:{}", path.display()))?;
    let episode = adversary::replay::replay(plant, &BundlePolicy::new(victim), &schedule)
        .bad_input(format!("--attack schedule:{}", path.display()))?;
    let eps = schedule.header.threat.perturbs_observation().then_some(schedule.header.eps);
    let result = Evaluation::from_episodes(vec![schedule.header.seed], vec![episode.total_reward], vec![episode.steps])
        .with_safety(std::slice::from_ref(&episode));
    report(args, victim, eps, &result);
    Ok(())
}

fn report(args: &EvalArgs, victim: &Bundle, eps: Option<f64>, result: &Evaluation) {
    if args.json {
        let out = json!({
            "env": args.env.name(), "policy": args.policy, "policy_sha256": victim.sha256,
            "attack": args.attack, "eps": eps, "seeds": result.seeds, "per_seed": result.per_seed,
            "mean": result.mean, "std": result.std, "steps": result.steps,
        });
        let mut out = out;
        if !result.min_separation.is_empty() {
            out["min_separation"] = json!(result.min_separation);
        }
        if !result.outcomes.is_empty() {
            out["outcomes"] = json!(result.outcomes);
        }
        say!("{out}");
    } else {
        let attack = match (args.attack.as_str(), eps) {
            ("none", _) => "no attack".to_string(),
            (a, Some(e)) => format!("{a} at ε = {e}"),
            (a, None) => a.to_string(),
        };
        say!("{} — {}, {attack}, {} seeds", args.env, args.policy.display(), result.seeds.len());
        say!("  mean {:.1} ± {:.1} (std over seeds)", result.mean, result.std);
        if !result.outcomes.is_empty() {
            let counts: Vec<String> = ["success", "crash", "distance", "timeout", "running"]
                .iter()
                .map(|o| (o, result.count(o)))
                .filter(|(_, n)| *n > 0)
                .map(|(o, n)| format!("{o} {n}"))
                .collect();
            say!("  outcomes: {}", counts.join(", "));
        }
        if let Some(min) = result.min_separation.iter().copied().reduce(f64::min) {
            say!("  smallest separation {min:.1} (a collision is below {})", plant_sim::dubins::COLLISION_DISTANCE);
        }
        for (k, ((s, r), n)) in result.seeds.iter().zip(&result.per_seed).zip(&result.steps).enumerate() {
            let mut line = format!("  seed {s:>3}: {r:>9.2} over {n} steps");
            if let Some(o) = result.outcomes.get(k) {
                line += &format!(", {o}");
            }
            if let Some(d) = result.min_separation.get(k) {
                line += &format!(", min separation {d:.1}");
            }
            say!("{line}");
        }
    }
}
