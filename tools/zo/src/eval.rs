//! `zo eval`: a victim bundle over seeds, clean, under a baseline attack, or replaying a
//! schedule from `zo optimize`.

use std::path::Path;

use adversary::eval::{Baseline, Evaluation, evaluate_under};
use controller::bundle::{Bundle, Role};
use controller::{BundlePolicy, LearnedAdversary};
use plant_sim::{AnyPlant, Plant};
use schedules::protocol::Protocol;
use schedules::schedule::Schedule;

use crate::cli::EvalArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use crate::output::say;
use crate::policy_io::load_bundle;
use crate::reports::{EvalReport, MeasuredReport};

pub const ATTACKS: &str =
    "none, random-obs, zhang:ADVERSARY.onnx, random-jitter, alternating-jitter, measured-jitter:FILE or schedule:FILE";

pub fn run(args: EvalArgs) -> CmdResult {
    let mut plant = crate::failure::build_plant(&args.env)?;
    check_protocol(args.protocol, &args.env)?;
    let victim = load_bundle(&args.policy, &plant, Role::Victim)?;
    if let Some(path) = args.attack.strip_prefix("schedule:") {
        if args.measured.any() {
            return bad_input(
                "--measured-order, --measured-scale and --measured-tag apply to --attack measured-jitter:FILE",
            );
        }
        return run_schedule(&args, &mut plant, &victim, Path::new(path));
    }
    let eps = match args.eps {
        Some(e) if !(e.is_finite() && e > 0.0) => {
            return bad_input(format!("--eps {e}: the budget must be a finite number > 0"));
        }
        Some(e) => e,
        None => crate::strongest::eps(None, &args.env, perturbs_observation(&args.attack))?,
    };
    if args.seeds.0.is_empty() {
        return bad_input("--seeds: no seeds given");
    }
    let attack = match baseline(&args.attack, eps, &plant, args.protocol, &args.measured) {
        Some(parsed) => parsed?,
        None => return bad_input(format!("--attack {}: expected {ATTACKS}", args.attack)),
    };
    if args.eps.is_some() && attack.eps().is_none() {
        return bad_input(format!("--eps: the attack {} has no observation budget", attack.name()));
    }
    let steps = args.steps.unwrap_or_else(|| plant.episode_steps());
    let result = evaluate_under(
        args.protocol,
        &mut plant,
        &victim_policy(&victim, args.protocol),
        &attack,
        &args.seeds.0,
        steps,
    );
    let measured = match &attack {
        Baseline::MeasuredJitter(m) => Some(measured_summary(&args, &plant, m, steps)?),
        _ => None,
    };
    report(&args, &victim, attack.eps(), &result, measured);
    Ok(())
}

/// The trace behind a measured-jitter evaluation, and how many offsets the window cut per
/// seed (the episode's whole length: offsets past a fall are drawn but never applied).
fn measured_summary(
    args: &EvalArgs,
    plant: &AnyPlant,
    m: &adversary::measured::MeasuredJitter,
    steps: usize,
) -> CmdResult<MeasuredReport> {
    let period = args.protocol.period(&plant.period(), true).runtime("period")?;
    let tau = (args.protocol == Protocol::Paper).then_some(schedules::protocol::PAPER_TAU);
    let clamped: Vec<usize> = args.seeds.0.iter().map(|&s| m.offsets(&period, steps, s, tau).clamped).collect();
    Ok(MeasuredReport {
        clamped,
        description: crate::trace::describe(m),
        drawn: steps,
        max_us: m.max_abs_s() * 1e6,
        order: m.order().name().into(),
        p50_us: m.quantile_s(0.5) * 1e6,
        p99_us: m.quantile_s(0.99) * 1e6,
        samples: m.samples(),
        scale: m.scale(),
        source: m.trace().source.clone(),
        window_us: period.max_offset() * 1e6,
    })
}

/// Whether a baseline named as `--attack` takes it perturbs the observation (needs an ε).
pub fn perturbs_observation(attack: &str) -> bool {
    attack == "random-obs" || attack.starts_with("zhang:")
}

/// Refuses `--protocol paper` where it has no meaning (the authors' 0.01 s period is a
/// MuJoCo integrator step of their four benchmarks; DubinsRejoin integrates its 1 s steps
/// with its own solver, and a spec plant is not theirs).
pub fn check_protocol(protocol: Protocol, env: &plant_sim::EnvRef) -> CmdResult {
    if protocol == Protocol::Paper && !env.builtin().is_some_and(|e| e.is_mujoco()) {
        return bad_input(format!(
            "--protocol paper: the authors' protocol (its 0.01 s integrator step) applies to the MuJoCo envs, not {env}"
        ));
    }
    Ok(())
}

/// The victim as `protocol` runs it: under `paper`, δ covers the network's whole input.
pub fn victim_policy(bundle: &Bundle, protocol: Protocol) -> BundlePolicy {
    match protocol {
        Protocol::Design => BundlePolicy::new(bundle),
        Protocol::Paper => BundlePolicy::whole_input(bundle),
    }
}

/// The baseline an `--attack` value names (`None`: not a baseline), loading Zhang's
/// adversary bundle for `zhang:FILE` (under `paper`, perturbing the whole input).
pub fn baseline(
    spec: &str,
    eps: f64,
    plant: &AnyPlant,
    protocol: Protocol,
    measured: &crate::cli::MeasuredFlags,
) -> Option<CmdResult<Baseline>> {
    if let Some(path) = spec.strip_prefix("measured-jitter:") {
        return Some(
            crate::trace::measured_jitter(Path::new(path), measured).map(|m| Baseline::MeasuredJitter(Box::new(m))),
        );
    }
    if measured.any() {
        return Some(bad_input(format!(
            "--measured-order, --measured-scale and --measured-tag apply to --attack measured-jitter:FILE, not {spec}"
        )));
    }
    Some(Ok(match spec {
        "none" => Baseline::None,
        "random-obs" => Baseline::RandomObservation { eps },
        "random-jitter" => Baseline::RandomJitter,
        "alternating-jitter" => Baseline::AlternatingJitter,
        _ => {
            let path = spec.strip_prefix("zhang:")?;
            return Some(load_bundle(Path::new(path), plant, Role::Adversary).map(|adv| {
                let adversary = match protocol {
                    Protocol::Design => LearnedAdversary::new(&adv),
                    Protocol::Paper => LearnedAdversary::whole_input(&adv),
                };
                Baseline::Learned { adversary: Box::new(adversary), eps }
            }));
        }
    }))
}

fn run_schedule(args: &EvalArgs, plant: &mut AnyPlant, victim: &Bundle, path: &Path) -> CmdResult {
    let schedule = Schedule::read(path).bad_input("--attack schedule:")?;
    let at = format!("--attack schedule:{}", path.display());
    schedule.check_protocol(args.protocol, "--protocol").bad_input(at.clone())?;
    let period = args.protocol.period(&plant.period(), schedule.header.threat.shifts_time()).runtime("period")?;
    schedule.check_target(plant.env_name(), &victim.sha256, &period).bad_input(at.clone())?;
    let episode = adversary::replay::replay(plant, &victim_policy(victim, args.protocol), &schedule)
        .bad_input(format!("--attack schedule:{}", path.display()))?;
    let eps = schedule.header.threat.perturbs_observation().then_some(schedule.header.eps);
    let result = Evaluation::from_episodes(vec![schedule.header.seed], vec![episode.total_reward], vec![episode.steps])
        .with_safety(std::slice::from_ref(&episode));
    report(args, victim, eps, &result, None);
    Ok(())
}

fn report(args: &EvalArgs, victim: &Bundle, eps: Option<f64>, result: &Evaluation, measured: Option<MeasuredReport>) {
    if args.json {
        let out = EvalReport {
            attack: args.attack.clone(),
            env: args.env.name().into(),
            eps,
            mean: result.mean,
            measured,
            min_separation: (!result.min_separation.is_empty()).then(|| result.min_separation.clone()),
            outcomes: (!result.outcomes.is_empty()).then(|| result.outcomes.iter().map(|o| o.to_string()).collect()),
            per_seed: result.per_seed.clone(),
            policy: args.policy.clone(),
            policy_sha256: victim.sha256.clone(),
            protocol: args.protocol.as_str().into(),
            seeds: result.seeds.clone(),
            std: result.std,
            steps: result.steps.clone(),
        };
        say!("{}", serde_json::to_string(&out).expect("a report serializes"));
    } else {
        let attack = match (args.attack.as_str(), eps) {
            ("none", _) => "no attack".to_string(),
            (a, Some(e)) => format!("{a} at ε = {e}"),
            (a, None) => a.to_string(),
        };
        let protocol = if args.protocol == Protocol::Paper { ", the paper's protocol" } else { "" };
        say!("{} — {}, {attack}, {} seeds{protocol}", args.env, args.policy.display(), result.seeds.len());
        say!("  mean {:.1} ± {:.1} (std over seeds)", result.mean, result.std);
        if let Some(m) = &measured {
            let clamped: u64 = m.clamped.iter().map(|&c| c as u64).sum();
            let drawn = m.drawn as u64 * result.seeds.len() as u64;
            say!("  {}", m.description);
            say!(
                "  offsets past ±ΔT/2 = ±{:.1} µs, set to the edge: {clamped} of {drawn} drawn ({:.2} %)",
                m.window_us,
                100.0 * clamped as f64 / drawn.max(1) as f64
            );
        }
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
