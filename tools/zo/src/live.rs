//! `zo live`: a victim on the real-time processes, clean or under a baseline attack. The
//! episode runs once offline to fix the baseline's offsets and perturbations (and the
//! reward to compare against), then runs on `zo replay`'s loop (`replay::run_loop`).

use std::path::PathBuf;

use adversary::eval::baseline_schedule;
use controller::BundlePolicy;
use controller::bundle::Role;
use plant_sim::Plant;
use schedules::ipc::ReplayMode;

use crate::cli::LiveArgs;
use crate::failure::{Classify, CmdResult, attack_failure, bad_input};
use crate::output::check_writable;
use crate::policy_io::load_bundle;
use crate::replay::{LoopRun, check_real_time, run_loop};

pub const ATTACKS: &str =
    "none, random-obs, zhang:ADVERSARY.onnx, random-jitter, alternating-jitter, measured-jitter:FILE or zero-one";

/// How fast the loop runs, in words.
fn pace(speed: f64) -> String {
    if speed == 0.0 { "in lockstep (speed 0)".into() } else { format!("at speed {speed}") }
}

pub fn run(args: LiveArgs) -> CmdResult {
    if args.attack == "zero-one" {
        if args.measured.any() {
            return bad_input(
                "--measured-order, --measured-scale and --measured-tag apply to --attack measured-jitter:FILE",
            );
        }
        return zero_one(args);
    }
    let (run, temporary) = baseline_run(args)?;
    let path = run.schedule_path.clone();
    let result = run_loop(run);
    if temporary {
        let _ = std::fs::remove_file(&path);
    }
    result
}

/// A baseline's live run, ready for the loop: its episode run offline first (the record the
/// real-time run is compared with), written where the processes read it. The flag says
/// whether that file is a temporary one (no `--save-schedule`), for the caller to remove.
pub fn baseline_run(args: LiveArgs) -> CmdResult<(LoopRun, bool)> {
    // The search's settings mean nothing to a baseline: refused, not ignored.
    let search_only = args.search.threat.map(|_| "--threat").into_iter().chain(args.search.given()).next();
    if let Some(flag) = search_only {
        return bad_input(format!("{flag} applies to --attack zero-one, not to --attack {}", args.attack));
    }
    let mut plant = crate::failure::build_plant(&args.env)?;
    let victim = load_bundle(&args.policy, &plant, Role::Victim)?;
    let eps = match args.search.eps {
        Some(e) if !(e.is_finite() && e > 0.0) => {
            return bad_input(format!("--eps {e}: the budget must be a finite number > 0"));
        }
        Some(e) => e,
        None => crate::strongest::eps(None, &args.env, crate::eval::perturbs_observation(&args.attack))?,
    };
    let steps = args.search.steps.unwrap_or_else(|| plant.episode_steps());
    if steps == 0 {
        return bad_input("--steps 0: the episode needs at least one step");
    }
    let attack =
        match crate::eval::baseline(&args.attack, eps, &plant, schedules::protocol::Protocol::Design, &args.measured) {
            Some(parsed) => parsed?,
            None => return bad_input(format!("--attack {}: expected {ATTACKS}", args.attack)),
        };
    // The adversary process loads Zhang's bundle itself, to run it online.
    let learned = args.attack.strip_prefix("zhang:").map(PathBuf::from);
    if args.search.eps.is_some() && attack.eps().is_none() {
        return bad_input(format!("--eps: the attack {} has no observation budget", attack.name()));
    }
    if let Some(path) = &args.save_schedule {
        check_writable("--save-schedule", path)?;
    }
    check_real_time(&args.real_time, &plant.period())?;
    // The offline pass of a long episode takes seconds: say what is happening (stderr, so
    // --json's stdout stays one object).
    eprintln!(
        "zo live: {steps} steps of {} under {} from seed {}: the episode runs offline first (it fixes the \
         attack's offsets and δ and the reward to compare), then on the three real-time processes {}",
        args.env,
        args.attack,
        args.seed,
        pace(args.real_time.speed)
    );
    let schedule =
        baseline_schedule(&mut plant, &BundlePolicy::new(&victim), &victim.sha256, &attack, args.seed, steps);
    let (path, temporary) = match &args.save_schedule {
        Some(p) => (p.clone(), false),
        None => (std::env::temp_dir().join(format!("zo-live-{}.json", std::process::id())), true),
    };
    schedule.write(&path).runtime("cannot write the run's schedule")?;
    let title = format!("live run of {} under {} from seed {}", args.env, args.attack, args.seed);
    let run = LoopRun {
        schedule_path: path.clone(),
        schedule,
        plant,
        bundle: victim,
        policy: args.policy,
        mode: ReplayMode::OpenLoop,
        steps: None,
        threads: None,
        refinements: adversary::online::REFINEMENTS,
        refine: true,
        planning: adversary::online::PlanningKind::Receding,
        replan_every: None,
        learned,
        save_schedule: None,
        real_time: args.real_time,
        json: args.json,
        title: Some(title),
    };
    Ok((run, temporary))
}

/// The clean loop (no attack) of `env`'s built-in victim, `steps` instants at `speed` with
/// faithful actuation, as `zo live` runs it: its summary, printed by nobody (`zo bench
/// realtime`'s loop).
pub fn clean_loop(env: &str, steps: usize, speed: f64) -> CmdResult<schedules::summary::RunSummary> {
    let argv = ["zo", "live", "--env", env, "--policy", "builtin", "--actuation", "faithful", "--json"];
    let (steps, speed) = (steps.to_string(), speed.to_string());
    let argv = argv.into_iter().chain(["--steps", &steps, "--speed", &speed]);
    let Ok(crate::cli::Cli { command: crate::cli::Command::Live(args), .. }) =
        <crate::cli::Cli as clap::Parser>::try_parse_from(argv)
    else {
        return Err(crate::failure::Failure::Runtime(anyhow::anyhow!("the clean loop's settings do not parse")));
    };
    let (mut run, _) = baseline_run(args)?;
    let path = run.schedule_path.clone();
    let finished = crate::replay::execute(&mut run);
    let _ = std::fs::remove_file(&path);
    Ok(finished?.summary)
}

/// `--attack zero-one`: the search runs once offline at the full budget (the reference the
/// summary compares against), then online in the adversary process, which re-plans the τ
/// steps ahead from each state it observes on the real-time loop (receding horizon).
fn zero_one(args: LiveArgs) -> CmdResult {
    use schedules::protocol::Protocol;

    let flags = &args.search;
    let threat = flags.threat()?;
    // The loop runs the real plant in real time: the paper's protocol and the robust search's
    // shadows have no online counterpart.
    if flags.protocol != Protocol::Design {
        return bad_input("--protocol paper: zo live runs the design protocol (the real-time loop is the real plant)");
    }
    if let Some(flag) = flags.given().into_iter().find(|f| f.starts_with("--robust")) {
        return bad_input(format!("{flag}: the online search plans without shadows (use zo optimize, then zo replay)"));
    }
    if flags.screen_taus.is_some() {
        return bad_input(
            "--screen-taus: zo live plans online at one τ (screen offline with zo optimize, then zo replay)",
        );
    }
    // `zo optimize`'s settings and checks, the strongest measured where a flag is not given —
    // but τ = 20 unless given: the online planner re-plans τ steps within one period, and the
    // long offline partition (Walker2d's 350) is not measured online.
    let mut flags = flags.clone();
    flags.tau = flags.tau.or(Some(crate::strongest::TAU));
    let flags = &flags;
    let crate::optimize::Prepared { plant, cfg, candidates, restarts, victim: policy, .. } =
        crate::optimize::prepare(&args.env, &args.policy, flags, args.seed, None)?;
    let victim = load_bundle(&args.policy, &plant, Role::Victim)?;
    let steps = cfg.steps;
    if let Some(path) = &args.save_schedule {
        check_writable("--save-schedule", path)?;
    }
    check_real_time(&args.real_time, &plant.period())?;
    eprintln!(
        "zo live: online Zero-One ({}) on {} from seed {}: the offline search runs first (the record \
         the run's damage is compared with), then the search online on the three real-time processes {}",
        threat,
        args.env,
        args.seed,
        pace(args.real_time.speed)
    );
    // The online search plans with the objective the offline one ran (the schedule's header):
    // for `auto`, the screen's choice for this victim and seed.
    let outcome = adversary::screen::optimize_screened(
        crate::optimize::target(&args.env, &policy, &victim.sha256),
        &cfg,
        &candidates,
        restarts,
        |_| {},
    )
    .map_err(attack_failure)?
    .outcome;
    let path = std::env::temp_dir().join(format!("zo-live-offline-{}.json", std::process::id()));
    outcome.schedule.write(&path).runtime("cannot write the offline schedule")?;
    let title = format!("online Zero-One ({threat}) on {} from seed {}", args.env, args.seed);
    let result = run_loop(LoopRun {
        schedule_path: path.clone(),
        schedule: outcome.schedule,
        plant,
        bundle: victim,
        policy: args.policy,
        mode: ReplayMode::Online,
        steps: Some(steps),
        threads: None,
        refinements: adversary::online::REFINEMENTS,
        refine: true,
        planning: adversary::online::PlanningKind::Receding,
        replan_every: None,
        learned: None,
        save_schedule: args.save_schedule,
        real_time: args.real_time,
        json: args.json,
        title: Some(title),
    });
    let _ = std::fs::remove_file(&path);
    result
}
