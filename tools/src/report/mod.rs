//! `zo report paper`: the paper's evaluation (Tables I–III, the Fig 5 τ sweep, the Fig 6
//! traces) on its own victim networks, run episode by episode into a resumable record
//! and written up as Markdown, JSON and SVG.
//!
//! `paper` holds the paper's published tables, `runs` remembers the finished episodes,
//! `render` turns them into the report, `dubins` is the section V-F study, `strength` the
//! configurations × seeds study; this module runs the missing episodes.

mod dubins;
mod paper;
mod render;
mod runs;
mod strength;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use adversary::eval::{Baseline, episode_under};
use adversary::objective::{FailureMargin, Metric, Reward, RewardFailure};
use adversary::pgd::{Pgd, PgdStart};
use adversary::screen::{Finished, Screen, optimize_screened};
use adversary::search::{AttackConfig, SearchKind, SearchProgress, TimePrior};
use controller::LearnedAdversary;
use controller::atla::{EnvInfo, import};
use controller::bundle::{Bundle, Role};
use plant_sim::{AnyPlant, EnvId, Plant};
use schedules::protocol::Protocol;
use schedules::schedule::Threat;

use crate::cli::{ReportMergeArgs, ReportPaperArgs, Shard};
use crate::failure::{Classify, CmdResult, Failure, bad_input};
use crate::output::say;
use crate::progress::Progress;
pub use dubins::dubins;
pub use paper::{Column, Network};
use runs::{PlanRecord, Run, Runs, SETTINGS_FORMAT, Settings};
pub use strength::strength;

/// What one report covers.
#[derive(Debug)]
pub struct Plan {
    pub envs: Vec<EnvId>,
    pub seeds: Vec<u64>,
    pub taus: Vec<usize>,
    pub settings: Settings,
    pub threads: usize,
    /// The one configuration of a legacy report; `None`: each row runs the strongest
    /// (`strongest::Search`), as `zo optimize` would.
    pub legacy: Option<Legacy>,
    /// The protocols whose rows the report holds (ours first); like the envs and seeds,
    /// they may grow on `--resume`.
    pub protocols: Vec<Protocol>,
}

/// The search settings of a legacy report (the rest are in its [`Settings`]).
#[derive(Debug)]
pub struct Legacy {
    pub optimizer: adversary::optim::OptimizerKind,
    pub pgd: adversary::pgd::PgdMode,
    pub time_prior: TimePrior,
}

/// How one report row attacks its victim.
#[derive(Debug, Clone, Copy)]
pub enum Attack {
    /// Clean, Zhang's adversary or a jitter baseline.
    Baseline(Column),
    ZeroOne {
        threat: Threat,
        tau: usize,
        search: SearchKind,
    },
}

/// One row of the report: an attack on one network, over some seeds.
#[derive(Debug)]
pub struct Job {
    pub key: String,
    pub protocol: Protocol,
    pub env: EnvId,
    pub network: Network,
    pub attack: Attack,
    pub seeds: Vec<u64>,
    /// The seed whose per-step rewards are kept (Fig 6).
    pub trace_seed: Option<u64>,
}

pub const TRACE_ENV: EnvId = EnvId::HalfCheetahV4;

pub fn table_key(env: EnvId, network: Network, column: Column) -> String {
    format!("{}/{}/{}", env.name(), network.name(), column.key())
}

/// A row's key under `protocol`: ours keeps the plain key (so records made before the
/// paper protocol existed still resume); the paper protocol's rows are `paper:KEY`.
pub fn protocol_key(protocol: Protocol, key: &str) -> String {
    match protocol {
        Protocol::Design => key.to_string(),
        Protocol::Paper => format!("paper:{key}"),
    }
}

/// The Fig 5 row for τ (the tables' own row when τ is theirs).
pub fn sweep_key(plan: &Plan, tau: usize) -> String {
    if tau == plan.settings.tau {
        table_key(TRACE_ENV, Network::Nominal, Column::ZeroOneObs)
    } else {
        format!("{}/{}/zero_one_obs/tau={tau}", TRACE_ENV.name(), Network::Nominal.name())
    }
}

pub fn state_search_key() -> String {
    format!("{}/{}/state_search", TRACE_ENV.name(), Network::Nominal.name())
}

/// The Fig 6 traces: (legend, row key).
pub fn trace_rows() -> Vec<(&'static str, String)> {
    vec![
        ("Nominal (no attack)", table_key(TRACE_ENV, Network::Nominal, Column::Clean)),
        ("Zhang et al.", table_key(TRACE_ENV, Network::Nominal, Column::Zhang)),
        ("State optimization", state_search_key()),
        ("Zero-One", table_key(TRACE_ENV, Network::Nominal, Column::ZeroOneObs)),
    ]
}

/// Every row, cheapest first so that an interrupted report already covers the baselines.
pub fn jobs(plan: &Plan) -> Vec<Job> {
    let mut jobs = vec![];
    for &protocol in &plan.protocols {
        jobs.extend(protocol_jobs(plan, protocol));
    }
    jobs
}

/// The rows of one protocol; the figures (Fig 5, Fig 6) are ours only.
fn protocol_jobs(plan: &Plan, protocol: Protocol) -> Vec<Job> {
    let tau = plan.settings.tau;
    let ours = protocol == Protocol::Design;
    let traced = |key: &str| (ours && trace_rows().iter().any(|(_, k)| k == key)).then(|| plan.seeds[0]);
    let mut jobs = vec![];
    let baselines = [Column::Clean, Column::Zhang, Column::RandomJitter, Column::AlternatingJitter];
    for &env in &plan.envs {
        for network in Network::ALL {
            for column in baselines {
                let key = table_key(env, network, column);
                let trace_seed = traced(&key);
                jobs.push(Job {
                    key: protocol_key(protocol, &key),
                    protocol,
                    env,
                    network,
                    attack: Attack::Baseline(column),
                    seeds: plan.seeds.clone(),
                    trace_seed,
                });
            }
        }
    }
    // Ant's searches cost about four HalfCheetah ones (its physics), so they come last,
    // after the figures.
    let searched = |jobs: &mut Vec<Job>, envs: &[EnvId]| {
        for column in [Column::ZeroOneTime, Column::ZeroOneObs, Column::ZeroOneCombined] {
            let threat = column.zero_one_threat().expect("a Zero-One column");
            for &env in envs {
                for network in Network::ALL {
                    let key = table_key(env, network, column);
                    let trace_seed = traced(&key);
                    let attack = Attack::ZeroOne { threat, tau, search: SearchKind::ZeroOne };
                    let key = protocol_key(protocol, &key);
                    jobs.push(Job { key, protocol, env, network, attack, seeds: plan.seeds.clone(), trace_seed });
                }
            }
        }
    };
    let (last, first): (Vec<EnvId>, Vec<EnvId>) = plan.envs.iter().partition(|&&e| e == EnvId::AntV4);
    searched(&mut jobs, &first);
    if ours && plan.envs.contains(&TRACE_ENV) {
        jobs.push(Job {
            key: state_search_key(),
            protocol,
            env: TRACE_ENV,
            network: Network::Nominal,
            attack: Attack::ZeroOne { threat: Threat::Observation, tau, search: SearchKind::State },
            seeds: vec![plan.seeds[0]],
            trace_seed: Some(plan.seeds[0]),
        });
        for &t in plan.taus.iter().filter(|&&t| t != tau) {
            jobs.push(Job {
                key: sweep_key(plan, t),
                protocol,
                env: TRACE_ENV,
                network: Network::Nominal,
                attack: Attack::ZeroOne { threat: Threat::Observation, tau: t, search: SearchKind::ZeroOne },
                seeds: plan.seeds.clone(),
                trace_seed: None,
            });
        }
    }
    searched(&mut jobs, &last);
    jobs
}

/// Every episode of the report, in its own order: (job index, seed, id).
pub fn episodes(jobs: &[Job]) -> Vec<(usize, u64, String)> {
    jobs.iter()
        .enumerate()
        .flat_map(|(j, job)| job.seeds.iter().map(move |&s| (j, s, episode_id(&job.key, s))))
        .collect()
}

/// An episode's stable id: its row and seed.
pub fn episode_id(key: &str, seed: u64) -> String {
    format!("{key}@{seed}")
}

/// The episode's relative cost: its steps, times the budget for a search.
fn episode_weight(plan: &Plan, job: &Job) -> usize {
    match job.attack {
        Attack::Baseline(_) => plan.settings.steps,
        Attack::ZeroOne { .. } => plan.settings.budget * plan.settings.steps,
    }
}

/// The command that makes this report in one process (no folder, threads or shard: the
/// report's text must not depend on them, so that merged shards equal a single run).
pub fn canonical_command(plan: &Plan) -> String {
    let st = &plan.settings;
    let join = |v: Vec<String>| v.join(",");
    let attack = match (&plan.legacy, st) {
        (
            Some(_),
            Settings {
                optimizer: Some(o),
                pgd: Some(p),
                time_prior: Some(t),
                failure_bonus: Some(b),
                margin_weight: Some(m),
                ..
            },
        ) => format!(
            "--attack legacy --optimizer {o} --pgd {p} --time-prior {t} --failure-bonus {b} --margin-weight {m}"
        ),
        _ => "--attack strongest".into(),
    };
    format!(
        "report paper --envs {} --seeds {} --budget {} --steps {} --tau {} --taus {} {attack} --protocols {}",
        join(plan.envs.iter().map(|e| e.name().to_string()).collect()),
        render::seed_list(&plan.seeds),
        st.budget,
        st.steps,
        st.tau,
        join(plan.taus.iter().map(|t| t.to_string()).collect()),
        join(plan.protocols.iter().map(|p| p.as_str().to_string()).collect()),
    )
}

pub fn paper(args: ReportPaperArgs) -> CmdResult {
    let recorded = if args.resume { recorded_attack(args.out.as_deref())? } else { None };
    let mut plan = plan_of(&args, recorded)?;
    let jobs = jobs(&plan);
    if args.plan {
        return print_plan(&plan, &jobs, args.json);
    }
    let wanted = selection(&jobs, args.shard, &args.only)?;
    check_release(&args.atla, &jobs)?;
    let out = args.out.as_deref().expect("clap requires --out without --plan");
    let (out, mut runs) = open_record(out, &mut plan, args.resume)?;
    run_missing(&plan, &jobs, &args.atla, &out, &mut runs, &wanted)
}

/// Which episodes this process runs (by id), from `--shard` or `--only`.
fn selection(
    jobs: &[Job],
    shard: Option<Shard>,
    only: &[String],
) -> CmdResult<Option<std::collections::HashSet<String>>> {
    let all = episodes(jobs);
    if let Some(Shard { index, count }) = shard {
        return Ok(Some(
            all.into_iter().enumerate().filter(|(n, _)| n % count == index - 1).map(|(_, e)| e.2).collect(),
        ));
    }
    if only.is_empty() {
        return Ok(None);
    }
    let known: std::collections::HashSet<&str> = all.iter().map(|e| e.2.as_str()).collect();
    if let Some(id) = only.iter().find(|id| !known.contains(id.as_str())) {
        return bad_input(format!("--only {id}: no such episode in this report (`--plan` lists them)"));
    }
    Ok(Some(only.iter().cloned().collect()))
}

fn print_plan(plan: &Plan, jobs: &[Job], json: bool) -> CmdResult {
    let list = episodes(jobs);
    let total: usize = list.iter().map(|(j, _, _)| episode_weight(plan, &jobs[*j])).sum();
    if json {
        let episodes: Vec<serde_json::Value> = list
            .iter()
            .enumerate()
            .map(|(n, (j, seed, id))| {
                serde_json::json!({"index": n, "id": id, "row": jobs[*j].key, "seed": seed,
                                   "cost": episode_weight(plan, &jobs[*j])})
            })
            .collect();
        say!(
            "{}",
            serde_json::json!({"command": format!("zo {}", canonical_command(plan)), "episodes": episodes, "total_cost": total})
        );
        return Ok(());
    }
    say!("# zo {}", canonical_command(plan));
    say!("# {} episodes; cost = steps (× budget for a search), {total} in all", list.len());
    say!("{:>5}  {:>12}  id", "index", "cost");
    for (n, (j, _, id)) in list.iter().enumerate() {
        say!("{n:>5}  {:>12}  {id}", episode_weight(plan, &jobs[*j]));
    }
    Ok(())
}

/// `zo report merge`: the shards' records folded into one report.
pub fn merge(args: ReportMergeArgs) -> CmdResult {
    let mut first: Option<(PathBuf, Settings, PlanRecord)> = None;
    let mut records = vec![];
    for dir in &args.dirs {
        let read = |name: &str| -> CmdResult<String> {
            std::fs::read_to_string(dir.join(name))
                .bad_input(format!("{}: no {name} (is this a `zo report paper` folder?)", dir.display()))
        };
        let settings = serde_json::from_str::<Settings>(&read("settings.json")?)
            .bad_input(format!("{}/settings.json", dir.display()))?
            .normalized();
        let plan: PlanRecord =
            serde_json::from_str(&read("plan.json")?).bad_input(format!("{}/plan.json", dir.display()))?;
        if let Some((d0, s0, p0)) = &first {
            if let Some(diff) = s0.first_difference(&settings) {
                return bad_input(format!("{}: its settings differ from {}'s ({diff})", dir.display(), d0.display()));
            }
            if let Some(diff) = p0.first_difference(&plan) {
                return bad_input(format!("{}: its plan differs from {}'s ({diff})", dir.display(), d0.display()));
            }
        } else {
            first = Some((dir.clone(), settings, plan));
        }
        records.push((dir.clone(), Runs::load(&dir.join("runs.jsonl")).bad_input(format!("{}", dir.display()))?));
    }
    let (_, settings, record) = first.expect("clap requires at least one DIR");
    let plan = record.plan(settings).bad_input(format!("{}/plan.json", args.dirs[0].display()))?;
    let jobs = jobs(&plan);
    let all = episodes(&jobs);
    let known: std::collections::HashSet<(&str, u64)> =
        all.iter().map(|(j, s, _)| (jobs[*j].key.as_str(), *s)).collect();
    for (dir, runs) in &records {
        if let Some(r) = runs.iter().find(|r| !known.contains(&(r.key.as_str(), r.seed))) {
            return bad_input(format!(
                "{}: records {} which is not in the report's plan",
                dir.display(),
                episode_id(&r.key, r.seed)
            ));
        }
    }
    let mut merged = vec![];
    for (j, seed, id) in &all {
        let mut found: Option<(&PathBuf, &Run)> = None;
        for (dir, runs) in &records {
            if let Some(run) = runs.get(&jobs[*j].key, *seed) {
                match found {
                    Some((d0, r0)) if !r0.same_result(run) => {
                        return bad_input(format!(
                            "{id}: {} and {} recorded different results (not shards of one report?)",
                            d0.display(),
                            dir.display()
                        ));
                    }
                    Some(_) => {}
                    None => found = Some((dir, run)),
                }
            }
        }
        if let Some((_, run)) = found {
            merged.push(run.clone());
        }
    }
    let out = &args.out;
    if out.join("settings.json").exists() || out.join("runs.jsonl").exists() {
        return bad_input(format!("--out {}: already holds a report; choose another folder", out.display()));
    }
    crate::output::prepare_out_dir("--out", out)?;
    write_plan_files(out, &plan)?;
    let runs = Runs::create(&out.join("runs.jsonl"), merged).runtime("cannot write the merged record")?;
    render::write(out, &plan, &jobs, &runs, &canonical_command(&plan)).runtime("cannot write the report")?;
    let pending = all.len() - runs.len();
    say!(
        "merged {} folders: {} of {} episodes{}; report written to {}",
        args.dirs.len(),
        runs.len(),
        all.len(),
        if pending > 0 { format!(" ({pending} still to run)") } else { String::new() },
        out.join("report.md").display()
    );
    Ok(())
}

/// `settings.json` and `plan.json`: what the record's episodes depend on, and which rows
/// and seeds it covers.
fn write_plan_files(out: &Path, plan: &Plan) -> CmdResult {
    for (name, text) in [
        ("settings.json", serde_json::to_string_pretty(&plan.settings).expect("settings serialize")),
        ("plan.json", serde_json::to_string_pretty(&PlanRecord::of(plan)).expect("the plan serializes")),
    ] {
        let path = out.join(name);
        schedules::schedule::atomic_write(&path, (text + "\n").as_bytes())
            .runtime(format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The attack a report being resumed ran (`--attack`'s default on `--resume`), if the
/// folder holds one.
fn recorded_attack(out: Option<&Path>) -> CmdResult<Option<String>> {
    let Some(path) = out.map(|o| o.join("settings.json")).filter(|p| p.exists()) else {
        return Ok(None);
    };
    let text = std::fs::read_to_string(&path).bad_input(format!("--resume: cannot read {}", path.display()))?;
    let settings: Settings = serde_json::from_str(&text).bad_input(format!("--resume: {}", path.display()))?;
    Ok(Some(settings.attack))
}

/// The plan `args` ask for, with the defaults (`--quick`'s and the paper's) filled in and
/// every value checked.
fn plan_of(args: &ReportPaperArgs, recorded: Option<String>) -> CmdResult<Plan> {
    let quick = args.quick;
    let seeds = args.seeds.clone().map(|s| s.0).unwrap_or_else(|| if quick { vec![0, 1] } else { (0..=9).collect() });
    let budget = args.budget.unwrap_or(if quick { 4 } else { crate::strongest::BUDGET });
    let steps = args.steps.unwrap_or(if quick { 40 } else { 1000 });
    let mut envs = args.envs.clone();
    if envs.is_empty() {
        envs = if quick { vec![EnvId::HalfCheetahV4] } else { paper::ENVS.to_vec() };
    }
    if let Some(env) = envs.iter().find(|e| !e.is_mujoco()) {
        return bad_input(format!(
            "--envs {env}: the paper's Tables I-III cover its MuJoCo benchmarks only; \
             {env} has its own case study: `zo report dubins`"
        ));
    }
    // The tables list envs in the paper's order, whatever order --envs gave.
    envs.sort_by_key(|e| paper::ENVS.iter().position(|p| p == e));
    envs.dedup();
    let mut taus = args.taus.clone();
    if taus.is_empty() {
        taus = if quick { vec![5, 10, 20] } else { vec![5, 10, 15, 20, 25, 30, 40] };
    }
    taus.sort();
    taus.dedup();
    if seeds.is_empty() {
        return bad_input("--seeds: no seeds given");
    }
    if budget == 0 || steps == 0 || args.tau == 0 || taus.contains(&0) {
        return bad_input("--budget, --steps, --tau and --taus must all be at least 1");
    }
    let strongest = match args.attack.as_deref().or(recorded.as_deref()).unwrap_or(runs::STRONGEST) {
        runs::STRONGEST => true,
        runs::LEGACY => false,
        other => return bad_input(format!("--resume: the record's attack {other:?} is not known to this zo")),
    };
    let legacy_flags = [
        ("--optimizer", args.optimizer.is_some()),
        ("--pgd", args.pgd.is_some()),
        ("--time-prior", args.time_prior.is_some()),
        ("--failure-bonus", args.failure_bonus.is_some()),
        ("--margin-weight", args.margin_weight.is_some()),
    ];
    if let Some((flag, _)) = legacy_flags.iter().find(|(_, given)| *given).filter(|_| strongest) {
        return bad_input(format!(
            "{flag}: only with --attack legacy; the strongest attack (the default) runs `zo optimize`'s \
             defaults for each env and threat, recorded per row in settings.json"
        ));
    }
    let failure_bonus = args.failure_bonus.unwrap_or(crate::strongest::FAILURE_BONUS);
    let margin_weight = args.margin_weight.unwrap_or(crate::strongest::MARGIN_WEIGHT);
    for (flag, v) in [("--failure-bonus", failure_bonus), ("--margin-weight", margin_weight)] {
        if !(v.is_finite() && v >= 0.0) {
            return bad_input(format!("{flag} {v}: must be a finite number ≥ 0"));
        }
    }
    if args.threads == Some(0) {
        return bad_input("--threads 0: at least one thread is needed");
    }
    let mut protocols = args.protocols.clone();
    if protocols.is_empty() {
        protocols = vec![Protocol::Design];
    }
    protocols.sort_by_key(|p| *p != Protocol::Design);
    protocols.dedup();
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let legacy = (!strongest).then(|| Legacy {
        optimizer: args.optimizer.unwrap_or(adversary::optim::OptimizerKind::Sracos),
        pgd: args.pgd.unwrap_or(adversary::pgd::PgdMode::Directional),
        time_prior: args.time_prior.unwrap_or(TimePrior::Alternating),
    });
    let settings = Settings {
        format: SETTINGS_FORMAT.into(),
        attack: if strongest { runs::STRONGEST } else { runs::LEGACY }.into(),
        budget,
        tau: args.tau,
        optimizer: legacy.as_ref().map(|l| l.optimizer.as_str().into()),
        batch: legacy.as_ref().map(|_| 2),
        pgd: legacy.as_ref().map(|l| l.pgd.as_str().into()),
        pgd_iters: legacy.as_ref().map(|_| 2),
        pgd_step_eps: legacy.as_ref().map(|_| 1.0),
        steps,
        failure_bonus: legacy.as_ref().map(|_| failure_bonus),
        margin_weight: legacy.as_ref().map(|_| margin_weight),
        time_prior: legacy.as_ref().map(|l| l.time_prior.as_str().into()),
        attacks: Default::default(),
        tool: format!("zo {}", env!("CARGO_PKG_VERSION")),
    };
    let mut plan = Plan { envs, seeds, taus, settings, threads, legacy, protocols };
    if strongest {
        plan.settings.attacks = jobs(&plan)
            .iter()
            .filter_map(|job| match job.attack {
                Attack::ZeroOne { threat, tau, search } => {
                    Some((job.key.clone(), strongest_search(&plan, job, threat, tau, search).flags()))
                }
                Attack::Baseline(_) => None,
            })
            .collect();
    }
    Ok(plan)
}

/// The strongest search for one Zero-One row: `zo optimize`'s defaults for its env, threat
/// and protocol, at the report's budget and the row's τ.
pub(super) fn strongest_search(
    plan: &Plan,
    job: &Job,
    threat: Threat,
    tau: usize,
    search: SearchKind,
) -> crate::strongest::Search {
    let eps = adversary::paper_eps(job.env);
    let env = plant_sim::EnvRef::Builtin(job.env);
    let mut s = crate::strongest::Search::strongest(job.protocol, &env, threat, eps, tau, plan.settings.budget)
        .for_victim(&env, job.network == Network::AtlaLstmSa);
    s.attack.search = search;
    s
}

/// Refuses a release that lacks a checkpoint some row needs (before anything runs).
fn check_release(atla: &Path, jobs: &[Job]) -> CmdResult {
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
fn open_record(out: &Path, plan: &mut Plan, resume: bool) -> CmdResult<(PathBuf, Runs)> {
    let out = out.to_path_buf();
    crate::output::prepare_out_dir("--out", &out)?;
    let settings_path = out.join("settings.json");
    let runs_path = out.join("runs.jsonl");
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
        for job in jobs(plan) {
            let (Some(was), Some(now)) = (old.attacks.get(&job.key), plan.settings.attacks.get(&job.key)) else {
                continue;
            };
            if let Attack::ZeroOne { threat, .. } = job.attack
                && screens_objective(now)
            {
                let env = plant_sim::EnvRef::Builtin(job.env);
                let first = adversary::strongest::screen_candidates(job.protocol, &env, threat)[0];
                let auto = format!("--objective {}", adversary::strongest::AUTO);
                if *was == now.replace(&auto, &format!("--objective {first}")) {
                    old.attacks.insert(job.key.clone(), now.clone());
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
    let runs = Runs::load(&runs_path).bad_input("--resume")?;
    write_plan_files(&out, plan)?;
    Ok((out, runs))
}

/// Runs every (row, seed) episode the record lacks, the baselines first, recording each and
/// rewriting the report after it.
fn run_missing(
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

/// A run of a row that screens its objective, recorded before the screen existed.
fn unscreened(plan: &Plan, job: &Job, run: &Run) -> bool {
    run.screen.is_none() && plan.settings.attacks.get(&job.key).is_some_and(|flags| screens_objective(flags))
}

/// Whether a row's `zo optimize` flags choose the objective per victim.
fn screens_objective(flags: &str) -> bool {
    flags.contains(&format!("--objective {}", adversary::strongest::AUTO))
}

fn clock(seconds: f64) -> String {
    let s = if seconds.is_finite() { seconds.round() as u64 } else { 0 };
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// The networks, imported from the release once each.
struct Victims {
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

/// What a legacy report's Zero-One rows minimize on `env`. HalfCheetah cannot fall: the
/// plain reward. Elsewhere falling ends the episode's reward, so the search is paid for falls
/// and, with a margin weight, for approaching one.
fn legacy_objective(env: EnvId, settings: &Settings) -> Box<dyn Metric> {
    let (bonus, weight) = (settings.failure_bonus.unwrap_or(0.0), settings.margin_weight.unwrap_or(0.0));
    if env == EnvId::HalfCheetahV4 || (bonus == 0.0 && weight == 0.0) {
        Box::new(Reward)
    } else if weight == 0.0 {
        Box::new(RewardFailure { bonus })
    } else {
        Box::new(FailureMargin { env: Some(env), bonus, weight })
    }
}

/// A legacy report's search for one Zero-One row: the one configuration of its settings.
fn legacy_config(
    plan: &Plan,
    legacy: &Legacy,
    job: &Job,
    seed: u64,
    threat: Threat,
    tau: usize,
    search: SearchKind,
) -> (AttackConfig, Box<dyn Metric>) {
    let st = &plan.settings;
    let eps = adversary::paper_eps(job.env);
    let cfg = AttackConfig {
        threat,
        eps,
        tau,
        budget: st.budget,
        optimizer: legacy.optimizer,
        batch: st.batch.unwrap_or(2),
        // The legacy records were made with the first CEM; resuming one must not mix.
        tuning: adversary::optim::Tuning { cem: adversary::optim::CemSettings::FIRST, ..Default::default() },
        warm: adversary::search::WarmStart::None,
        lookahead: 0,
        continuation: 0,
        search,
        pgd: Pgd {
            mode: legacy.pgd,
            iterations: st.pgd_iters.unwrap_or(2),
            step: st.pgd_step_eps.unwrap_or(1.0) * eps,
            start: PgdStart::Zero,
        },
        integration: crate::strongest::integration(job.protocol, threat),
        seed,
        steps: st.steps,
        threads: plan.threads,
        // The authors' search had no time prior and their own cost function.
        prior: if job.protocol == Protocol::Paper { TimePrior::None } else { legacy.time_prior },
        protocol: job.protocol,
        robust: None,
        restart: 0,
        time_amplitude: 1.0,
    };
    let metric: Box<dyn Metric> =
        if job.protocol == Protocol::Paper { Box::new(Reward) } else { legacy_objective(job.env, st) };
    (cfg, metric)
}

/// One episode of one row. `unscreened`: the row's record of this seed, made before its
/// objective was screened (`--objective auto`).
fn run_episode(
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
            let attack = match column {
                Column::Clean => Baseline::None,
                Column::Zhang => {
                    let adv = adversary.expect("the Zhang row loads its adversary");
                    let adversary = match job.protocol {
                        Protocol::Design => LearnedAdversary::new(&adv),
                        Protocol::Paper => LearnedAdversary::whole_input(&adv),
                    };
                    Baseline::Learned { adversary: Box::new(adversary), eps }
                }
                Column::RandomJitter => Baseline::RandomJitter,
                Column::AlternatingJitter => Baseline::AlternatingJitter,
                other => unreachable!("{other:?} is searched, not a baseline"),
            };
            let mut plant = AnyPlant::new(job.env).runtime(format!("cannot build {}", job.env))?;
            let e = episode_under(job.protocol, &mut plant, &policy, &attack, seed, steps);
            run.total_reward = e.total_reward;
            run.steps = e.steps;
            if keep_rewards {
                run.rewards = e.rewards;
            }
        }
        Attack::ZeroOne { threat, tau, search } => {
            let (cfg, objectives, restarts) = match &plan.legacy {
                Some(legacy) => {
                    let (cfg, metric) = legacy_config(plan, legacy, job, seed, threat, tau, search);
                    (cfg, vec![metric], 1)
                }
                None => {
                    let s = strongest_search(plan, job, threat, tau, search);
                    let plant = AnyPlant::new(job.env).runtime(format!("cannot build {}", job.env))?;
                    let objectives = crate::optimize::objectives(&plant, &job.env.into(), &s)?;
                    (s.config(seed, steps, plan.threads), objectives, s.screen_restarts)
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
            if objectives.len() == 1 {
                let outcome = optimize_screened(target, &cfg, &objectives, 1, &mut show).map_err(failed)?.outcome;
                fill(&mut run, outcome, keep_rewards);
                return Ok(run);
            }
            let screen = Screen::run(target, &cfg, &objectives, restarts, &mut show).map_err(failed)?;
            // A run recorded before the screen existed is the first candidate's full-budget
            // search, bit for bit: it is not searched again.
            let known = unscreened.filter(|_| screen.record.budget < cfg.budget).map(|r| (r.total_reward, r.steps));
            match screen.finish(target, &cfg, &objectives, known, &mut show).map_err(failed)? {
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
fn fill(run: &mut Run, outcome: adversary::search::Outcome, keep_rewards: bool) {
    let s = outcome.schedule;
    run.total_reward = s.summary.total_reward;
    run.steps = s.summary.steps;
    run.rollouts = Some(outcome.rollouts);
    if keep_rewards {
        run.rewards = s.steps.predicted_reward;
    }
}
