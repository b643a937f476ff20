//! `zo optimize`: the Zero-One search for one episode, written as a schedule.

use adversary::objective::{
    FailureMargin, Metric, MinSeparation, Reward, RewardFailure, TerminalVelocity, Upright, UprightVelocity,
};
use adversary::pgd::Pgd;
use adversary::robust::Robustness;
use adversary::screen::{Candidate, optimize_screened};
use adversary::search::{AttackConfig, SearchProgress};
use controller::BundlePolicy;
use controller::bundle::Role;
use plant_sim::{AnyPlant, EnvId, EnvRef, Plant};
use schedules::protocol::Protocol;
use std::path::Path;

use crate::cli::{OptimizeArgs, SearchFlags};
use crate::failure::{Classify, CmdResult, Failure, attack_failure, bad_input, config_failure};
use crate::output::say;
use crate::policy_io::load_bundle;
use crate::progress::Progress;
use crate::reports::OptimizeReport;
use crate::strongest::Search;
pub use crate::strongest::Terms;
use adversary::optim::OptimizerKind;
use adversary::robust::ReplayMode;

/// What `zo optimize` searches with, checked: the settings, the cost, the victim.
pub struct Prepared {
    pub plant: AnyPlant,
    pub cfg: AttackConfig,
    /// The objective, or the candidates the screen tries (`--objective auto`'s objectives,
    /// each at τ and at every `--screen-taus`; in order of preference).
    pub candidates: Vec<Candidate>,
    /// Independent screen searches per candidate.
    pub restarts: u32,
    pub victim: BundlePolicy,
    pub policy_sha256: String,
}

/// Checks one search's settings on `env` and loads the victim `policy`, naming the flag at
/// fault: the typed entry point of `zo optimize` and of every `zo report strength` run.
pub fn prepare(
    env: &EnvRef,
    policy: &Path,
    flags: &SearchFlags,
    seed: u64,
    threads: Option<usize>,
) -> Result<Prepared, Failure> {
    // Before the victim loads: a search without its threat is refused first.
    flags.threat()?;
    let plant = crate::failure::build_plant(env)?;
    let bundle = load_bundle(policy, &plant, Role::Victim)?;
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let search = search_of(env, flags, bundle.is_recurrent())?;
    let mut cfg = search.config(seed, flags.steps.unwrap_or_else(|| plant.episode_steps()), threads);
    cfg.robust = robustness(flags)?;
    cfg.validate().map_err(config_failure)?;
    let candidates = candidates(&plant, env, &search)?;
    let victim = match flags.protocol {
        Protocol::Design => BundlePolicy::new(&bundle),
        Protocol::Paper => BundlePolicy::whole_input(&bundle),
    };
    Ok(Prepared { plant, cfg, candidates, restarts: flags.screen_restarts, victim, policy_sha256: bundle.sha256 })
}

/// The search `flags` ask for on `env` (a `recurrent` victim's defaults where they differ):
/// the strongest measured, each flag given replacing its value. Flag text in, the typed
/// [`Search`] out; [`crate::strongest::flags`] is the way back.
pub fn search_of(env: &EnvRef, flags: &SearchFlags, recurrent: bool) -> Result<Search, Failure> {
    let threat = flags.threat()?;
    let eps = crate::strongest::eps(flags.eps, env, threat.perturbs_observation())?;
    if flags.eps.is_some() && !threat.perturbs_observation() {
        return bad_input(format!("--eps: the threat {} has no observation budget (use obs or obs+time)", threat));
    }
    // The paper protocol fixes the integration only where time shifts (`cfg.validate`).
    let integration = match flags.timing {
        Some(chosen) if !threat.shifts_time() => chosen,
        Some(chosen) => flags.protocol.integration(Some(chosen)).map_err(|e| Failure::bad(format!("--timing: {e}")))?,
        None => crate::strongest::integration(flags.protocol, threat),
    };
    let mut search =
        Search::strongest(flags.protocol, env, threat, eps, flags.tau.unwrap_or(crate::strongest::TAU), flags.budget)
            .for_victim(env, recurrent, flags.tau.is_some());
    // Each flag given replaces the strongest's value.
    {
        let a = &mut search.attack;
        a.optimizer = flags.optimizer.unwrap_or(a.optimizer);
        a.batch = flags.batch.unwrap_or(a.batch);
        a.tuning = flags.tuning.settings();
        a.warm = flags.warm_start.unwrap_or(a.warm);
        a.lookahead = flags.lookahead.unwrap_or(a.lookahead);
        a.continuation = flags.continuation.unwrap_or(a.continuation);
        a.search = flags.search;
        a.pgd = Pgd {
            mode: flags.pgd.unwrap_or(a.pgd.mode),
            iterations: flags.pgd_iters.unwrap_or(a.pgd.iterations),
            step: flags.pgd_step.unwrap_or(a.pgd.step),
            start: flags.pgd_start.unwrap_or(a.pgd.start),
        };
        a.integration = integration;
        a.prior = flags.time_prior.unwrap_or(a.prior);
        a.time_amplitude = flags.time_amplitude.unwrap_or(a.time_amplitude);
    }
    if flags.time_amplitude.is_some() && !threat.shifts_time() {
        return bad_input(format!("--time-amplitude: the threat {} shifts no instant (use time or obs+time)", threat));
    }
    if let Some(objective) = &flags.objective {
        search.objective = objective.clone();
    }
    search.terms = Terms {
        upright_penalty: flags.upright_penalty,
        velocity_weight: flags.velocity_weight,
        failure_bonus: flags.failure_bonus,
        margin_weight: flags.margin_weight,
    };
    search.screen_restarts = flags.screen_restarts;
    if let Some(crate::cli::ScreenTaus(taus)) = &flags.screen_taus {
        search.screen_taus = screen_taus(taus, search.attack.tau)?;
    }
    Ok(search)
}

/// `--screen-taus` checked against τ: each a partition of at least one step, none repeated,
/// none τ itself (the screen runs τ anyway).
fn screen_taus(given: &[usize], tau: usize) -> Result<Vec<usize>, Failure> {
    for (i, &t) in given.iter().enumerate() {
        if t == 0 {
            return bad_input("--screen-taus 0: a partition needs at least one step");
        }
        if t == tau {
            return bad_input(format!("--screen-taus {t}: τ is {tau} already (the screen tries τ and these)"));
        }
        if given[..i].contains(&t) {
            return bad_input(format!("--screen-taus: {t} is given twice"));
        }
    }
    Ok(given.to_vec())
}

/// The robust scoring `--robust-draws` and `--robust-latency` ask for (`None`: nominal).
fn robustness(flags: &SearchFlags) -> Result<Option<Robustness>, Failure> {
    let draws = flags.robust_draws.unwrap_or(0);
    if draws == 0 {
        if let Some(path) = &flags.robust_latency {
            return bad_input(format!(
                "--robust-latency {}: robust scoring is off (give --robust-draws N ≥ 1)",
                path.display()
            ));
        }
        if let Some(mode) = flags.robust_replay {
            return bad_input(format!("--robust-replay {mode}: robust scoring is off (give --robust-draws N ≥ 1)"));
        }
        return Ok(None);
    }
    let mut robust = Robustness::measured(draws);
    if let Some(path) = &flags.robust_latency {
        robust.latency = crate::latency::from_summary(path)
            .map_err(|e| Failure::bad(format!("--robust-latency {}: {e}", path.display())))?;
        robust.source = path.display().to_string();
    }
    robust.replay = flags.robust_replay.unwrap_or(robust.replay);
    Ok(Some(robust))
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("plant", &self.plant.env_name())
            .field("cfg", &self.cfg)
            .field("candidates", &self.candidates.iter().map(Candidate::label).collect::<Vec<_>>())
            .field("policy_sha256", &self.policy_sha256)
            .finish_non_exhaustive()
    }
}

/// What the search screens: its objective, or for `auto` the candidates its env screens
/// per victim (`adversary::strongest::screen_candidates`), each at τ and then at every one
/// of `search.screen_taus`. One candidate: the plain search.
pub fn candidates(plant: &AnyPlant, env: &EnvRef, search: &Search) -> Result<Vec<Candidate>, Failure> {
    let (protocol, threat) = (search.attack.protocol, search.attack.threat);
    let names = match search.objective.as_str() {
        adversary::strongest::AUTO => adversary::strongest::screen_candidates(protocol, env, threat),
        one => vec![one],
    };
    if search.screen_taus.is_empty() {
        return names.into_iter().map(|name| Ok(Candidate::new(metric(plant, name, &search.terms)?))).collect();
    }
    let taus = std::iter::once(search.attack.tau).chain(search.screen_taus.iter().copied());
    let mut out = vec![];
    for tau in taus {
        for &name in &names {
            out.push(Candidate { metric: metric(plant, name, &search.terms)?, tau: Some(tau) });
        }
    }
    Ok(out)
}

/// The objective named `objective` (an `--objective` value but `auto`) on `plant`'s env, or
/// bad input naming the flag at fault.
pub fn metric(plant: &AnyPlant, objective: &str, terms: &Terms) -> Result<Box<dyn Metric>, Failure> {
    let env = plant.env();
    let metric: Box<dyn Metric> = match objective {
        "reward+upright" | "reward+velocity" | "reward+upright+velocity" => {
            let upright = objective.contains("upright");
            let velocity = objective.contains("velocity");
            if upright && !(terms.upright_penalty.is_finite() && terms.upright_penalty >= 0.0) {
                return bad_input(format!("--upright-penalty {}: must be a finite number ≥ 0", terms.upright_penalty));
            }
            let name = plant.env_name();
            if upright && env != Some(EnvId::HalfCheetahV4) {
                let why = "is not HalfCheetah-v4 (the flip rule is its own); use reward+failure";
                return bad_input(format!("--objective {objective}: {name} {why}"));
            }
            if velocity && !(terms.velocity_weight.is_finite() && terms.velocity_weight >= 0.0) {
                return bad_input(format!("--velocity-weight {}: must be a finite number ≥ 0", terms.velocity_weight));
            }
            let Some(builtin) = env.filter(|&e| TerminalVelocity::velocity_index(e).is_some() || !velocity) else {
                return bad_input(format!(
                    "--objective {objective}: {name} has no forward velocity at a known place in its observation"
                ));
            };
            let u = Upright { env: builtin, penalty: terms.upright_penalty };
            let v = TerminalVelocity { env: builtin, weight: terms.velocity_weight };
            match (upright, velocity) {
                (true, true) => Box::new(UprightVelocity { upright: u, velocity: v }),
                (true, false) => Box::new(u),
                _ => Box::new(v),
            }
        }
        "reward+failure" => {
            if !terms.failure_bonus.is_finite() {
                return bad_input(format!("--failure-bonus {}: must be a finite number", terms.failure_bonus));
            }
            Box::new(RewardFailure { bonus: terms.failure_bonus })
        }
        "reward+failure+margin" => {
            if !(terms.failure_bonus.is_finite() && terms.margin_weight.is_finite() && terms.margin_weight >= 0.0) {
                return bad_input("--failure-bonus and --margin-weight must be finite (the weight ≥ 0)");
            }
            Box::new(FailureMargin { env: env, bonus: terms.failure_bonus, weight: terms.margin_weight })
        }
        "min-separation" => {
            if plant.separation().is_none() {
                return bad_input(format!(
                    "--objective min-separation: {} has no separation to minimize",
                    plant.env_name()
                ));
            }
            Box::new(MinSeparation)
        }
        adversary::strongest::AUTO => {
            return bad_input("--objective auto is a choice among objectives, not one (`candidates` screens them)");
        }
        _ => Box::new(Reward),
    };
    Ok(metric)
}

pub fn run(args: OptimizeArgs) -> CmdResult {
    let Prepared { plant, cfg, candidates, restarts, victim, policy_sha256 } =
        prepare(&args.env, &args.policy, &args.flags, args.seed, args.threads)?;
    crate::output::check_writable("--out", &args.out)?;
    if !args.json {
        let note = if args.flags.uses_defaults() {
            " — the defaults: the strongest measured (docs/results/strength)"
        } else {
            ""
        };
        say!("search: {}, objective {}{note}", cfg.describe(), objective_line(&candidates, &cfg));
    }
    let planned = adversary::screen::planned_rollouts(&cfg, &candidates, restarts) as u64;
    let bar = progress_bar(!args.json, planned);
    let screened = optimize_screened(target(&args.env, &victim, &policy_sha256), &cfg, &candidates, restarts, |p| {
        show_progress(&bar, p)
    })
    .map_err(attack_failure)?;
    // The kept episode's settings: a screen may have kept another τ (and with it a look-ahead or
    // continuation) than the search's own.
    let kept = candidates[screened.chosen].config(&cfg);
    let outcome = screened.outcome;
    bar.finish();
    outcome.schedule.write(&args.out).runtime("cannot write the schedule")?;
    // The safety record (separation, how the episode ended) is the replayed episode's.
    let (min_separation, ended) = if plant.separation().is_some() {
        let mut plant = plant;
        let e =
            adversary::replay::replay(&mut plant, &victim, &outcome.schedule).runtime("cannot replay the schedule")?;
        (e.min_separation, e.outcome)
    } else {
        (None, None)
    };

    let s = &outcome.schedule;
    let wall = outcome.wall.as_secs_f64();
    let report = OptimizeReport {
        budget: args.flags.budget,
        configuration: kept.describe(),
        env: args.env.name().to_string(),
        eps: s.header.eps,
        min_separation,
        objective: s.header.search.objective.clone(),
        optimizer: cfg.optimizer.as_str().into(),
        outcome: ended.map(String::from),
        pgd: s.header.search.pgd.as_ref().map(|p| p.mode),
        physics_fraction: outcome.timers.physics.as_secs_f64() / (wall * outcome.threads as f64),
        policy: args.policy.clone(),
        policy_sha256,
        protocol: args.flags.protocol.as_str().into(),
        robust_draws: cfg.robust.as_ref().map(|r| r.draws),
        rollouts: outcome.rollouts,
        rollouts_per_s: outcome.rollouts as f64 / wall,
        schedule: args.out.clone(),
        screen: s.header.search.screen.clone(),
        search: args.flags.search.as_str().into(),
        seed: args.seed,
        shadow_totals: outcome.shadows.iter().map(|s| s.0).collect(),
        steps: s.summary.steps,
        // The kept episode's: a screen may have chosen another τ than the search's.
        tau: s.header.search.tau,
        terminated: s.summary.terminated,
        threads: outcome.threads,
        threat: s.header.threat.as_str().into(),
        total_reward: s.summary.total_reward,
        wall_s: wall,
    };
    if args.json {
        say!("{}", serde_json::to_string(&report).expect("a report serializes"));
    } else {
        let replay = cfg.robust.as_ref().map_or(adversary::robust::ReplayMode::OpenLoop, |r| r.replay);
        print_summary(&report, &args, cfg.optimizer, replay);
    }
    Ok(())
}

/// `zo optimize`'s summary in words.
fn print_summary(r: &OptimizeReport, args: &OptimizeArgs, optimizer: OptimizerKind, replay: ReplayMode) {
    let budget = if r.threat != "time" { format!(" (ε = {})", r.eps) } else { String::new() };
    say!(
        "{} — {}, threat {}{budget}, τ = {}, budget {} × {optimizer}, seed {}{}",
        args.env,
        args.policy.display(),
        r.threat,
        r.tau,
        r.budget,
        r.seed,
        if args.flags.protocol == Protocol::Paper { ", the paper's protocol" } else { "" }
    );
    say!(
        "  attacked total reward {:.1} over {} steps{}",
        r.total_reward,
        r.steps,
        if r.terminated { " (terminated)" } else { "" }
    );
    if let Some(screen) = &r.screen {
        let each: Vec<String> = screen
            .candidates
            .iter()
            .map(|c| {
                let full = match (c.searched_total_reward, c.searched_steps) {
                    (Some(t), Some(n)) => format!(", at the full budget {t:.1} over {n}"),
                    _ => String::new(),
                };
                let at = c.tau.map(|t| format!(" at τ = {t}")).unwrap_or_default();
                format!("{}{at} {:.1} over {} steps{full}", c.objective, c.total_reward, c.steps)
            })
            .collect();
        let at = if screen.candidates.iter().any(|c| c.tau.is_some()) {
            format!(" at τ = {}", r.tau)
        } else {
            String::new()
        };
        say!("  objective screen at budget {}: {} — kept {}{at}", screen.budget, each.join("; "), r.objective);
    }
    if !r.shadow_totals.is_empty() {
        let totals = &r.shadow_totals;
        let mean = totals.iter().sum::<f64>() / totals.len() as f64;
        let (lo, hi) = totals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| (a.min(t), b.max(t)));
        say!(
            "  its {} shadow replays ({replay}, the loop's latency): total reward {mean:.1} on average ({lo:.1} to {hi:.1})",
            totals.len()
        );
    }
    if let Some(d) = r.min_separation {
        say!(
            "  smallest separation {d:.1}{}, episode ended: {}",
            if d < plant_sim::dubins::COLLISION_DISTANCE { " — a collision" } else { "" },
            r.outcome.as_deref().unwrap_or("running")
        );
    }
    say!(
        "  {} rollouts in {:.1} s ({:.0}/s on {} threads, {:.0}% of it in MuJoCo)",
        r.rollouts,
        r.wall_s,
        r.rollouts_per_s,
        r.threads,
        100.0 * r.physics_fraction
    );
    say!("  schedule written to {}", args.out.display());
}

/// The victim a search attacks.
pub fn target<'a>(env: &'a EnvRef, victim: &'a BundlePolicy, policy_sha256: &'a str) -> adversary::screen::Target<'a> {
    adversary::screen::Target { env, victim, policy_sha256 }
}

/// The objective as the header line names it: the screen's candidates for `auto`.
fn objective_line(candidates: &[Candidate], cfg: &AttackConfig) -> String {
    let [first, ..] = candidates else { return String::new() };
    if candidates.len() == 1 {
        return first.metric.name();
    }
    let names: Vec<String> = candidates.iter().map(Candidate::label).collect();
    let at = cfg.budget.min(adversary::screen::SCREEN_BUDGET);
    // `Candidate::config`: what is one partition long stays so at another τ.
    let scaled = candidates.iter().any(|c| c.tau.is_some_and(|t| t != cfg.tau))
        && (cfg.lookahead == cfg.tau || cfg.continuation == cfg.tau);
    let one_objective = candidates.iter().all(|c| c.metric.name() == first.metric.name());
    format!(
        "{} (screening {} at budget {at}{}; the best of each τ and those within {:.0}% of it searched at the full budget, the lowest kept)",
        if one_objective { first.metric.name() } else { adversary::strongest::AUTO.to_string() },
        names.join(", "),
        if scaled { ", each with its look-ahead or continuation one partition long" } else { "" },
        100.0 * adversary::screen::CONTENTION
    )
}

/// The search's progress: rollouts against the planned total, the partition, the reward
/// committed so far and the partition's best cost.
fn progress_bar(show: bool, planned: u64) -> Progress {
    Progress::new(planned, "[{bar:24}] {msg}  ETA {eta_precise}", show)
}

fn show_progress(bar: &Progress, p: &SearchProgress) {
    bar.set(
        p.rollouts as u64,
        format!(
            "partition {}/{}  rollouts {}  committed reward {:.1}  partition best {:.2}",
            p.partition + 1,
            p.partitions,
            p.rollouts,
            p.committed_reward,
            p.best_cost
        ),
    );
}
