//! What a paper report covers: its rows (jobs) and episodes, their keys in the record, and
//! the plan read from the flags (or from the record being resumed).

use std::path::Path;

use adversary::search::{SearchKind, TimePrior};
use plant_sim::EnvId;
use schedules::protocol::Protocol;
use schedules::schedule::Threat;

use crate::cli::ReportPaperArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use runs::{PlanRecord, SETTINGS_FORMAT, Settings};

use super::*;
use crate::strongest::SearchRecord;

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
pub(super) fn protocol_jobs(plan: &Plan, protocol: Protocol) -> Vec<Job> {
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
pub(super) fn episode_weight(plan: &Plan, job: &Job) -> usize {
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

/// `settings.json` and `plan.json`: what the record's episodes depend on, and which rows
/// and seeds it covers.
pub(super) fn write_plan_files(out: &Path, plan: &Plan) -> CmdResult {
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
pub(super) fn recorded_attack(out: Option<&Path>) -> CmdResult<Option<String>> {
    let Some(path) = out.map(|o| o.join("settings.json")).filter(|p| p.exists()) else {
        return Ok(None);
    };
    let text = std::fs::read_to_string(&path).bad_input(format!("--resume: cannot read {}", path.display()))?;
    let settings: Settings = serde_json::from_str(&text).bad_input(format!("--resume: {}", path.display()))?;
    Ok(Some(settings.attack))
}

/// The plan `args` ask for, with the defaults (`--quick`'s and the paper's) filled in and
/// every value checked.
/// The report's envs, in the paper's order whatever order --envs gave (MuJoCo's only).
fn envs_of(args: &ReportPaperArgs) -> CmdResult<Vec<EnvId>> {
    let mut envs = args.envs.clone();
    if envs.is_empty() {
        envs = if args.quick { vec![EnvId::HalfCheetahV4] } else { paper::ENVS.to_vec() };
    }
    if let Some(env) = envs.iter().find(|e| !e.is_mujoco()) {
        return bad_input(format!(
            "--envs {env}: the paper's Tables I-III cover its MuJoCo benchmarks only; \
             {env} has its own case study: `zo report dubins`"
        ));
    }
    envs.sort_by_key(|e| paper::ENVS.iter().position(|p| p == e));
    envs.dedup();
    Ok(envs)
}

pub(super) fn plan_of(args: &ReportPaperArgs, recorded: Option<String>) -> CmdResult<Plan> {
    let quick = args.quick;
    let seeds = args.seeds.clone().map(|s| s.0).unwrap_or_else(|| if quick { vec![0, 1] } else { (0..=9).collect() });
    let budget = args.budget.unwrap_or(if quick { 4 } else { crate::strongest::BUDGET });
    let steps = args.steps.unwrap_or(if quick { 40 } else { 1000 });
    let envs = envs_of(args)?;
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
                    Some((job.key.clone(), SearchRecord::of(&strongest_search(&plan, job, threat, tau, search))))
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
    // At the default τ a row takes `zo optimize`'s τ for its victim, as it takes the rest of
    // its defaults; any other τ (the sweep's, or the report's --tau) is given.
    let mut s = crate::strongest::Search::strongest(job.protocol, &env, threat, eps, tau, plan.settings.budget)
        .for_victim(&env, job.network == Network::AtlaLstmSa, tau != crate::strongest::TAU);
    s.attack.search = search;
    s
}
