//! Running the missing episodes of a plan into the record, each with its victim and attack.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use adversary::eval::{Baseline, episode_under};
use adversary::screen::{Candidate, Finished, Screen, optimize_screened};
use adversary::search::SearchProgress;
use controller::LearnedAdversary;
use controller::atla::{EnvInfo, import};
use controller::bundle::{Bundle, Role};
use plant_sim::{AnyPlant, EnvId, Plant};
use schedules::protocol::Protocol;

use crate::failure::{Classify, CmdResult, Failure, bad_input};
use crate::output::say;
use crate::progress::Progress;
use runs::{Run, Runs, Settings};

use super::*;
use crate::strongest::SearchRecord;

/// Refuses a release that lacks a checkpoint some row needs (before anything runs).
pub(super) fn check_release(atla: &Path, jobs: &[Job]) -> CmdResult {
    let missing: Vec<String> = jobs
        .iter()
        .flat_map(|j| {
            let adversary = matches!(j.attack, Attack::Baseline(Column::Zhang));
            [Some(j.network.checkpoint(j.env, false)), adversary.then(|| j.network.checkpoint(j.env, true))]
        })
        .flatten()
        .map(|rel| atla.join(rel))
        .filter(|p| !p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    if !missing.is_empty() {
        return bad_input(format!(
            "--atla {}: the ATLA release is incomplete; missing {} (and {} more)",
            atla.display(),
            missing[0],
            missing.len() - 1
        ));
    }
    Ok(())
}

/// The report folder and its record: created, or (with `resume`) reopened after checking
/// that its settings are this plan's; the plan's settings are written back.
pub(super) fn open_record(out: &Path, plan: &mut Plan, resume: bool) -> CmdResult<(PathBuf, Runs)> {
    let out = out.to_path_buf();
    crate::output::prepare_out_dir("--out", &out)?;
    let settings_path = out.join("settings.json");
    let runs_path = out.join("runs.jsonl");
    let mut rerun: Vec<String> = vec![];
    if settings_path.exists() || runs_path.exists() {
        if !resume {
            return bad_input(format!(
                "--out {}: already holds a report; pass --resume to continue it, or choose another folder",
                out.display()
            ));
        }
        let text = std::fs::read_to_string(&settings_path)
            .bad_input(format!("--resume: {} is missing or unreadable", settings_path.display()))?;
        let mut old: Settings = serde_json::from_str::<Settings>(&text)
            .bad_input(format!("--resume: {}", settings_path.display()))?
            .normalized();
        // A row whose objective is now screened keeps its runs: they ran the first candidate.
        // A row whose partition length is now screened too runs again: its runs screened
        // only τ, and the screen's other episodes would have to be run anyway.
        for job in jobs(plan) {
            let (Some(was), Some(now)) = (old.attacks.get(&job.key), plan.settings.attacks.get(&job.key)) else {
                continue;
            };
            let Attack::ZeroOne { threat, .. } = job.attack else { continue };
            let env = plant_sim::EnvRef::Builtin(job.env);
            let first = adversary::strongest::screen_candidates(job.protocol, &env, threat)[0];
            let unscreened_tau = SearchRecord { screen_taus: vec![], ..now.clone() };
            let unscreened = SearchRecord { objective: first.into(), ..unscreened_tau.clone() };
            if !now.screen_taus.is_empty() && (*was == unscreened_tau || *was == unscreened) {
                old.attacks.insert(job.key.clone(), now.clone());
                rerun.push(job.key.clone());
            } else if now.objective == adversary::strongest::AUTO
                && *was == (SearchRecord { objective: first.into(), ..now.clone() })
            {
                old.attacks.insert(job.key.clone(), now.clone());
                // Runs of one objective screened over τ already: they never screened the others.
                if !now.screen_taus.is_empty() {
                    rerun.push(job.key.clone());
                }
            }
        }
        if let Some(diff) = old.first_difference(&plan.settings) {
            return bad_input(format!(
                "--resume: the report in {} was made with other settings ({diff}); use its settings or another --out",
                out.display()
            ));
        }
        // Rows this run does not cover keep the attack they were recorded with.
        for (row, flags) in old.attacks {
            plan.settings.attacks.entry(row).or_insert(flags);
        }
    }
    let mut runs = Runs::load(&runs_path).bad_input("--resume")?;
    for key in &rerun {
        let dropped = runs.discard(key).runtime(format!("cannot rewrite {}", runs_path.display()))?;
        if dropped == 0 {
            continue;
        }
        let row = &plan.settings.attacks[key];
        let taus: Vec<String> = std::iter::once(&row.tau).chain(&row.screen_taus).map(usize::to_string).collect();
        eprintln!(
            "zo report: {key} now screens {} at τ = {}, more than its runs did: its {dropped} runs are run again",
            if row.objective == adversary::strongest::AUTO { "its objectives" } else { "its objective" },
            taus.join(", ")
        );
    }
    write_plan_files(&out, plan)?;
    Ok((out, runs))
}

/// Runs every (row, seed) episode the record lacks, the baselines first, recording each and
/// rewriting the report after it.
pub(super) fn run_missing(
    plan: &Plan,
    jobs: &[Job],
    atla: &Path,
    out: &Path,
    runs: &mut Runs,
    wanted: &Option<std::collections::HashSet<String>>,
) -> CmdResult {
    let runs_path = out.join("runs.jsonl");
    let command = canonical_command(plan);
    let mut victims = Victims::new(atla);
    let todo: Vec<(usize, u64)> = jobs
        .iter()
        .enumerate()
        .flat_map(|(j, job)| job.seeds.iter().map(move |&s| (j, s)))
        .filter(|&(j, s)| runs.get(&jobs[j].key, s).is_none_or(|r| unscreened(plan, &jobs[j], r)))
        .filter(|&(j, s)| wanted.as_ref().is_none_or(|w| w.contains(&episode_id(&jobs[j].key, s))))
        .collect();
    // The baselines first, then the searches seed by seed: a report stopped part way holds
    // the same seeds of every row, which it can already compare.
    let mut todo = todo;
    todo.sort_by_key(|&(j, seed)| (matches!(jobs[j].attack, Attack::ZeroOne { .. }), seed, j));
    let weight = |j: usize| match jobs[j].attack {
        Attack::Baseline(_) => plan.settings.steps as f64,
        Attack::ZeroOne { .. } => (plan.settings.budget * plan.settings.steps) as f64,
    };
    let total_weight: f64 = todo.iter().map(|&(j, _)| weight(j)).sum();
    eprintln!(
        "zo report: {} rows, {} episodes to run ({} already in {}), {} threads",
        jobs.len(),
        todo.len(),
        runs.len(),
        runs_path.display(),
        plan.threads
    );
    render::write(&out, &plan, &jobs, &runs, &command).runtime("cannot write the report")?;
    let started = Instant::now();
    let mut done_weight = 0.0;
    let bar = Progress::new(total_weight as u64, "{msg}  [{elapsed_precise}, ETA {eta_precise}]", true);
    for (n, &(j, seed)) in todo.iter().enumerate() {
        let job = &jobs[j];
        let (victim, adversary) = victims.get(job)?;
        let t = Instant::now();
        let at = |fraction: f64, message: String| bar.set((done_weight + fraction * weight(j)) as u64, message);
        let old = runs.get(&job.key, seed).filter(|r| unscreened(plan, job, r));
        let mut run = run_episode(plan, job, seed, victim, adversary, old, &at)?;
        // A kept run's wall time is its search's and its screen's.
        if run.wall_s == 0.0 {
            run.wall_s = t.elapsed().as_secs_f64();
        }
        let (total, len) = (run.total_reward, run.steps);
        runs.push(run).runtime("cannot record the episode")?;
        render::write(&out, &plan, &jobs, &runs, &command).runtime("cannot write the report")?;
        done_weight += weight(j);
        let elapsed = started.elapsed().as_secs_f64();
        let eta = elapsed / done_weight * (total_weight - done_weight);
        bar.line(&format!(
            "[{}/{}] {} seed {seed}: {total:.1} over {len} steps in {:.1} s · elapsed {} · ETA {}",
            n + 1,
            todo.len(),
            job.key,
            t.elapsed().as_secs_f64(),
            clock(elapsed),
            clock(eta)
        ));
    }
    bar.finish();
    say!("report written to {} ({} episodes in {})", out.join("report.md").display(), runs.len(), runs_path.display());
    Ok(())
}

/// A run of a row that screens (its objective, τ or both), recorded before the screen existed.
pub(super) fn unscreened(plan: &Plan, job: &Job, run: &Run) -> bool {
    run.screen.is_none() && plan.settings.attacks.get(&job.key).is_some_and(screens_per_victim)
}

/// Whether a row's `zo optimize` flags screen per victim (the objective, τ or both).
pub(super) fn screens_per_victim(row: &SearchRecord) -> bool {
    row.objective == adversary::strongest::AUTO || !row.screen_taus.is_empty()
}

pub(super) fn clock(seconds: f64) -> String {
    let s = if seconds.is_finite() { seconds.round() as u64 } else { 0 };
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// The networks, imported from the release once each.
pub(super) struct Victims {
    atla: PathBuf,
    bundles: HashMap<PathBuf, Bundle>,
}

impl Victims {
    fn new(atla: &Path) -> Victims {
        Victims { atla: atla.to_path_buf(), bundles: HashMap::new() }
    }

    fn load(&mut self, env: EnvId, rel: PathBuf) -> CmdResult<&Bundle> {
        if !self.bundles.contains_key(&rel) {
            let plant = AnyPlant::new(env).runtime(format!("cannot build {env}"))?;
            let info = EnvInfo {
                name: plant.env_name().into(),
                obs_dim: plant.obs_dim(),
                action_low: plant.action_low().to_vec(),
                action_high: plant.action_high().to_vec(),
            };
            let path = self.atla.join(&rel);
            let bundle = import(&path, &info, None).bad_input(format!("cannot import {}", path.display()))?;
            let act = if bundle.meta.role == Role::Victim { plant.act_dim() } else { 0 };
            bundle
                .check_env(plant.env_name(), plant.obs_dim(), act)
                .bad_input(format!("{} does not fit {env}", path.display()))?;
            self.bundles.insert(rel.clone(), bundle);
        }
        Ok(&self.bundles[&rel])
    }

    fn get(&mut self, job: &Job) -> CmdResult<(Bundle, Option<Bundle>)> {
        let victim = self.load(job.env, job.network.checkpoint(job.env, false))?.clone();
        let adversary = match job.attack {
            Attack::Baseline(Column::Zhang) => Some(self.load(job.env, job.network.checkpoint(job.env, true))?.clone()),
            _ => None,
        };
        Ok((victim, adversary))
    }
}

/// One episode of one row. `unscreened`: the row's record of this seed, made before its
/// objective was screened (`--objective auto`).
/// The baseline a row's column runs (Zhang's adversary reads its whole input under the
/// paper's protocol).
fn baseline_of(column: Column, protocol: Protocol, adversary: Option<Bundle>, eps: f64) -> Baseline {
    match column {
        Column::Clean => Baseline::None,
        Column::Zhang => {
            let adv = adversary.expect("the Zhang row loads its adversary");
            let adversary = match protocol {
                Protocol::Design => LearnedAdversary::new(&adv),
                Protocol::Paper => LearnedAdversary::whole_input(&adv),
            };
            Baseline::Learned { adversary: Box::new(adversary), eps }
        }
        Column::RandomJitter => Baseline::RandomJitter,
        Column::AlternatingJitter => Baseline::AlternatingJitter,
        other => unreachable!("{other:?} is searched, not a baseline"),
    }
}

pub(super) fn run_episode(
    plan: &Plan,
    job: &Job,
    seed: u64,
    victim: Bundle,
    adversary: Option<Bundle>,
    unscreened: Option<&Run>,
    progress: &dyn Fn(f64, String),
) -> CmdResult<Run> {
    let eps = adversary::paper_eps(job.env);
    let steps = plan.settings.steps;
    let keep_rewards = job.trace_seed == Some(seed);
    let policy = crate::eval::victim_policy(&victim, job.protocol);
    let mut run = Run {
        key: job.key.clone(),
        seed,
        policy_sha256: victim.sha256.clone(),
        total_reward: 0.0,
        steps: 0,
        wall_s: 0.0,
        threads: Some(plan.threads),
        rollouts: None,
        rewards: vec![],
        screen: None,
    };
    match job.attack {
        Attack::Baseline(column) => {
            let attack = baseline_of(column, job.protocol, adversary, eps);
            let mut plant = AnyPlant::new(job.env).runtime(format!("cannot build {}", job.env))?;
            let e = episode_under(job.protocol, &mut plant, &policy, &attack, seed, steps);
            run.total_reward = e.total_reward;
            run.steps = e.steps;
            if keep_rewards {
                run.rewards = e.rewards;
            }
        }
        Attack::ZeroOne { threat, tau, search } => {
            let (cfg, candidates, restarts) = match &plan.legacy {
                Some(legacy) => {
                    let (cfg, metric) = legacy_config(plan, legacy, job, seed, threat, tau, search);
                    (cfg, vec![Candidate::new(metric)], 1)
                }
                None => {
                    let s = strongest_search(plan, job, threat, tau, search);
                    let plant = AnyPlant::new(job.env).runtime(format!("cannot build {}", job.env))?;
                    let candidates = crate::optimize::candidates(&plant, &job.env.into(), &s)?;
                    (s.config(seed, steps, plan.threads), candidates, s.screen_restarts)
                }
            };
            let env: plant_sim::EnvRef = job.env.into();
            let mut show = |p: &SearchProgress| {
                let message = format!(
                    "{} seed {seed}: partition {}/{}, committed reward {:.1}",
                    job.key,
                    p.partition + 1,
                    p.partitions,
                    p.committed_reward
                );
                progress(p.rollouts as f64 / p.planned_rollouts.max(1) as f64, message);
            };
            let failed = |e| Failure::Runtime(anyhow::anyhow!("{}: the search failed: {e}", job.key));
            let target = crate::optimize::target(&env, &policy, &victim.sha256);
            if candidates.len() == 1 {
                let outcome = optimize_screened(target, &cfg, &candidates, 1, &mut show).map_err(failed)?.outcome;
                fill(&mut run, outcome, keep_rewards);
                return Ok(run);
            }
            let screen = Screen::run(target, &cfg, &candidates, restarts, &mut show).map_err(failed)?;
            // A run recorded before the screen existed is the first candidate's full-budget
            // search, bit for bit: it is not searched again.
            let known = unscreened.filter(|_| screen.record.budget < cfg.budget).map(|r| (r.total_reward, r.steps));
            match screen.finish(target, &cfg, &candidates, known, &mut show).map_err(failed)? {
                Finished::Searched { outcome, .. } => {
                    run.screen = outcome.schedule.header.search.screen.clone();
                    fill(&mut run, outcome, keep_rewards);
                }
                Finished::Known { record, rollouts, wall } => {
                    let old = unscreened.expect("a known episode is an older run");
                    let mut kept = old.clone();
                    kept.rollouts = Some(old.rollouts.unwrap_or(0) + rollouts);
                    kept.wall_s = old.wall_s + wall.as_secs_f64();
                    kept.threads = Some(plan.threads);
                    kept.screen = Some(record);
                    return Ok(kept);
                }
            }
        }
    }
    Ok(run)
}

/// A Zero-One episode's result in its run record (the wall time is the caller's).
pub(super) fn fill(run: &mut Run, outcome: adversary::search::Outcome, keep_rewards: bool) {
    let s = outcome.schedule;
    run.total_reward = s.summary.total_reward;
    run.steps = s.summary.steps;
    run.rollouts = Some(outcome.rollouts);
    if keep_rewards {
        run.rewards = s.steps.predicted_reward;
    }
}
