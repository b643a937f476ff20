//! `zo live`: a victim on the real-time processes, clean or under a baseline attack. The
//! episode runs once offline to fix the baseline's offsets and perturbations (and the
//! reward to compare against), then goes through `zo replay`'s machinery.

use std::path::PathBuf;

use adversary::eval::baseline_schedule;
use controller::BundlePolicy;
use controller::bundle::Role;
use plant_sim::AnyPlant;

use crate::cli::{LiveArgs, ReplayArgs};
use crate::failure::{Classify, CmdResult, bad_input};
use crate::optimize::check_writable;
use crate::policy_io::load_bundle;

pub const ATTACKS: &str = "none, random-obs, zhang:ADVERSARY.onnx, random-jitter or alternating-jitter";

pub fn run(args: LiveArgs) -> CmdResult {
    let mut plant = AnyPlant::new(args.env).runtime(format!("cannot build {}", args.env))?;
    let victim = load_bundle(&args.policy, &plant, Role::Victim)?;
    let eps = match args.eps {
        Some(e) if !(e.is_finite() && e > 0.0) => {
            return bad_input(format!("--eps {e}: the budget must be a finite number > 0"));
        }
        Some(e) => e,
        None => adversary::paper_eps(args.env),
    };
    if args.steps == 0 {
        return bad_input("--steps 0: the episode needs at least one step");
    }
    let attack = match crate::eval::baseline(&args.attack, eps, &plant) {
        Some(parsed) => parsed?,
        None => return bad_input(format!("--attack {}: expected {ATTACKS}", args.attack)),
    };
    // The adversary process loads Zhang's bundle itself, to run it online.
    let learned = args.attack.strip_prefix("zhang:").map(PathBuf::from);
    if args.eps.is_some() && attack.eps().is_none() {
        return bad_input(format!("--eps: the attack {} has no observation budget", attack.name()));
    }
    if let Some(path) = &args.save_schedule {
        check_writable("--save-schedule", path)?;
    }
    let schedule =
        baseline_schedule(&mut plant, &BundlePolicy::new(&victim), &victim.sha256, &attack, args.seed, args.steps);
    let (path, temporary) = match &args.save_schedule {
        Some(p) => (p.clone(), false),
        None => (std::env::temp_dir().join(format!("zo-live-{}.json", std::process::id())), true),
    };
    schedule.write(&path).runtime("cannot write the run's schedule")?;
    let env = args.env;
    let result = crate::replay::run(ReplayArgs {
        schedule: path.clone(),
        policy: args.policy,
        mode: "open-loop".into(),
        steps: None,
        threads: None,
        save_schedule: None,
        real_time: args.real_time,
        json: args.json,
        learned,
        title: Some(format!("live run of {env} under {} from seed {}", args.attack, args.seed)),
    });
    if temporary {
        let _ = std::fs::remove_file(&path);
    }
    result
}
