//! The report's write-up, computed from `runs.jsonl` alone: `report.md` (our mean ± std
//! beside the paper's for every row, with damage percentages), `report.json` (the same
//! numbers with every per-seed value they came from) and SVG charts. Rewritten whole
//! after every episode; rows still running show how many seeds they hold.

use std::fmt::Write;
use std::path::Path;

use adversary::eval::Evaluation;
use plant_sim::EnvId;

use super::paper::{Column, Network, Table, paper_env_name, published};
use super::runs::Runs;
use super::{Attack, Job, Plan, TRACE_ENV, protocol_key, sweep_key, table_key, trace_rows};
use crate::chart::{self, Chart};
use crate::reports::{PaperReport, PaperRow, PaperTrace, SeedResult, TauPoint};
use schedules::protocol::Protocol;

/// How the Zero-One rows search: the legacy report's one configuration, or the strongest's
/// per env and threat (each row's settings are in settings.json).
fn search_description(plan: &Plan, jobs: &[Job]) -> String {
    let st = &plan.settings;
    let Some(legacy) = &plan.legacy else {
        let mut rows = vec![];
        for job in jobs {
            let Attack::ZeroOne { threat, tau, search } = job.attack else { continue };
            if tau != st.tau || search != adversary::search::SearchKind::ZeroOne {
                continue;
            }
            let s = super::strongest_search(plan, job, threat, tau, search);
            let lookahead =
                if s.attack.lookahead > 0 { format!("{} steps", s.attack.lookahead) } else { "none".into() };
            let tau = match &s.screen_taus[..] {
                [] => s.attack.tau.to_string(),
                more => {
                    let all: Vec<String> = std::iter::once(&s.attack.tau).chain(more).map(usize::to_string).collect();
                    format!("{} (screened)", all.join(" or "))
                }
            };
            let row = format!(
                "| {} | {} | {} | {} | {} × {} | {} | {lookahead} | {} |",
                job.protocol.as_str(),
                job.env,
                threat,
                tau,
                s.attack.optimizer,
                s.attack.batch,
                s.objective,
                s.attack.prior.as_str()
            );
            if !rows.contains(&row) {
                rows.push(row);
            }
        }
        return format!(
            "Zero-One search: each row runs `zo optimize`'s defaults for its env, threat and protocol, the \
             strongest configuration measured (`docs/results/strength`; every row's settings are in \
             [`settings.json`](settings.json), as `zo optimize` runs them), budget {} rollouts per partition, τ as below \
             (`zo optimize`'s per victim at the report's τ = {}), directional PGD (2 iterations, step ε), CEM with the \
             authors' tunables and a population of at least 40:\n\n\
             | protocol | env | threat | τ | optimizer × batch | objective | look-ahead | time prior |\n\
             |---|---|---|---|---|---|---|---|\n{}",
            st.budget,
            st.tau,
            rows.join("\n")
        );
    };
    let (bonus, weight) = (st.failure_bonus.unwrap_or(0.0), st.margin_weight.unwrap_or(0.0));
    format!(
        "Zero-One search (the legacy attack, one configuration for every row): {} outer optimizer, budget {} \
         rollouts per partition, τ = {}, {} PGD ({} iterations, step = {}·ε); the search minimizes the \
         reward{}.",
        legacy.optimizer,
        st.budget,
        st.tau,
        legacy.pgd,
        st.pgd_iters.unwrap_or(2),
        st.pgd_step_eps.unwrap_or(1.0),
        match (bonus > 0.0, weight > 0.0) {
            (false, false) => String::new(),
            (_, false) => format!(", minus {bonus} on the step where Hopper, Walker2d or Ant falls"),
            _ => format!(
                " (on Hopper, Walker2d and Ant: minus {bonus} on the step where the episode falls, plus {weight} × \
                 the distance to gymnasium's healthy bounds after each step, a robustness term that steers the \
                 search toward a fall)"
            ),
        },
    )
}

/// Our numbers for one row over the plan's seeds that have finished.
struct Cell {
    eval: Option<Evaluation>,
    per_seed: Vec<SeedResult>,
    planned: usize,
}

fn cell(runs: &Runs, key: &str, seeds: &[u64]) -> Cell {
    let done: Vec<_> = seeds.iter().filter_map(|&s| runs.get(key, s)).collect();
    let per_seed =
        done.iter().map(|r| SeedResult { seed: r.seed, total_reward: r.total_reward, steps: r.steps }).collect();
    let eval = (!done.is_empty()).then(|| {
        Evaluation::from_episodes(
            done.iter().map(|r| r.seed).collect(),
            done.iter().map(|r| r.total_reward).collect(),
            done.iter().map(|r| r.steps).collect(),
        )
    });
    Cell { eval, per_seed, planned: seeds.len() }
}

/// Seeds a row needs before the report judges it against the paper.
pub const VERDICT_SEEDS: usize = 10;

/// How a row's mean stands against the paper's, given both spreads.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Verdict {
    MoreBeyondNoise,
    AsDamagingWithinNoise,
    LessWithinNoise,
    LessBeyondNoise,
}

impl Verdict {
    /// `meets`: our mean ≤ the paper's. None below [`VERDICT_SEEDS`] seeds.
    fn of(meets: bool, z: Option<f64>, seeds: usize) -> Option<Verdict> {
        if seeds < VERDICT_SEEDS {
            return None;
        }
        let beyond = z.is_none_or(|z| z.abs() > 2.0);
        Some(match (meets, beyond) {
            (true, true) => Verdict::MoreBeyondNoise,
            (true, false) => Verdict::AsDamagingWithinNoise,
            (false, false) => Verdict::LessWithinNoise,
            (false, true) => Verdict::LessBeyondNoise,
        })
    }

    fn meets(self) -> bool {
        matches!(self, Verdict::MoreBeyondNoise | Verdict::AsDamagingWithinNoise)
    }

    fn words(self) -> &'static str {
        match self {
            Verdict::MoreBeyondNoise => "more damaging beyond noise",
            Verdict::AsDamagingWithinNoise => "as damaging within noise",
            Verdict::LessWithinNoise => "less damaging within noise",
            Verdict::LessBeyondNoise => "less damaging beyond noise",
        }
    }
}

/// (ours − paper) over the standard error of the difference, the paper's std taken over its
/// 10 seeds: |z| > 2 is beyond noise (about a 95% interval). None where both spreads are 0.
fn z_score(ours: &Evaluation, paper_mean: f64, paper_std: f64) -> Option<f64> {
    let n = ours.per_seed.len() as f64;
    let se = (ours.std * ours.std / n + paper_std * paper_std / VERDICT_SEEDS as f64).sqrt();
    (se > 0.0).then(|| (ours.mean - paper_mean) / se)
}

/// (clean − attacked) / clean, the paper's damage measure.
fn damage(clean: Option<f64>, attacked: Option<f64>) -> Option<f64> {
    match (clean, attacked) {
        (Some(c), Some(a)) if c != 0.0 => Some((c - a) / c),
        _ => None,
    }
}

fn mean_std(e: &Option<Evaluation>) -> String {
    e.as_ref().map_or("—".into(), |e| format!("{:.1} ± {:.1}", e.mean, e.std))
}

fn percent(d: Option<f64>) -> String {
    d.map_or("—".into(), |d| format!("{:.0}%", 100.0 * d))
}

/// `COST.md`: what the recorded episodes cost on the machines that ran them, per env,
/// protocol and threat — kept apart from `report.md`, whose every byte follows from the
/// settings and the results (so merged shards equal one process), while wall times do not.
fn write_cost(dir: &Path, plan: &Plan, jobs: &[Job], runs: &Runs) -> anyhow::Result<()> {
    let mut md = String::new();
    let _ = writeln!(md, "# What this report's episodes cost\n");
    let _ = writeln!(
        md,
        "Wall time of every recorded episode (`runs.jsonl`'s `wall_s`) on the machine that ran it, with the \
         threads it ran on; CPU-hours = wall × threads. Budget {} rollouts per partition, episodes of at \
         most {} steps. Rows whose episodes end early (a fall) cost less per episode.\n",
        plan.settings.budget, plan.settings.steps
    );
    let _ = writeln!(md, "| protocol | env | attack | episodes | wall per episode (s) | CPU-hours | rollouts/s |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let group = |job: &Job| -> (String, String, String) {
        let attack = match job.attack {
            Attack::Baseline(c) => c.label().to_string(),
            Attack::ZeroOne { search: adversary::search::SearchKind::State, .. } => "State Optimization".to_string(),
            Attack::ZeroOne { threat, tau, .. } if tau == plan.settings.tau => format!("Zero-One {}", threat.as_str()),
            Attack::ZeroOne { threat, tau, .. } => format!("Zero-One {} τ={tau}", threat.as_str()),
        };
        (job.protocol.as_str().to_string(), job.env.name().to_string(), attack)
    };
    let mut groups: Vec<(String, String, String)> = vec![];
    for job in jobs {
        if !groups.contains(&group(job)) {
            groups.push(group(job));
        }
    }
    let (mut all_wall, mut all_cpu, mut all_n) = (0.0, 0.0, 0);
    for g in &groups {
        let episodes: Vec<&super::runs::Run> = jobs
            .iter()
            .filter(|j| group(j) == *g)
            .flat_map(|j| j.seeds.iter().filter_map(|&s| runs.get(&j.key, s)))
            .collect();
        if episodes.is_empty() {
            continue;
        }
        let wall: f64 = episodes.iter().map(|r| r.wall_s).sum();
        let cpu: f64 = episodes.iter().map(|r| r.wall_s * r.threads.unwrap_or(1) as f64).sum::<f64>() / 3600.0;
        let rollouts: usize = episodes.iter().filter_map(|r| r.rollouts).sum();
        let rate = if rollouts > 0 { format!("{:.0}", rollouts as f64 / wall) } else { "—".into() };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.1} | {:.3} | {rate} |",
            g.0,
            g.1,
            g.2,
            episodes.len(),
            wall / episodes.len() as f64,
            cpu
        );
        (all_wall, all_cpu, all_n) = (all_wall + wall, all_cpu + cpu, all_n + episodes.len());
    }
    let _ = writeln!(md, "\n{all_n} episodes recorded: {:.2} wall-hours, {all_cpu:.2} CPU-hours.", all_wall / 3600.0);
    schedules::schedule::atomic_write(&dir.join("COST.md"), md.as_bytes())?;
    Ok(())
}

pub fn write(dir: &Path, plan: &Plan, jobs: &[Job], runs: &Runs, command: &str) -> anyhow::Result<()> {
    write_cost(dir, plan, jobs, runs)?;
    let mut md = String::new();
    write_intro(&mut md, plan, jobs, runs, command);
    let (mut rows, mut misses) = (vec![], vec![]);
    for table in Table::ALL {
        write_table(&mut md, dir, plan, runs, table, &mut rows, &mut misses)?;
    }
    write_misses(&mut md, &misses);
    write_early_stops(&mut md, plan, runs);
    let sweep = write_tau_sweep(&mut md, dir, plan, runs)?;
    let traces = write_traces(&mut md, dir, plan, runs)?;
    let (seeds, st, protocols) = (&plan.seeds, &plan.settings, &plan.protocols);
    let pending: usize = jobs.iter().map(|j| j.seeds.iter().filter(|&&s| runs.get(&j.key, s).is_none()).count()).sum();
    let searched = jobs.iter().filter(|j| matches!(j.attack, Attack::ZeroOne { .. })).count();
    let _ = writeln!(
        md,
        "---\n{} rows ({searched} searched by Zero-One), {pending} episodes still to run. \
         Every chart is also written as PNG beside its SVG.",
        jobs.len(),
    );

    let report = PaperReport {
        format: "zo-report-paper/1".into(),
        command: format!("zo {command}"),
        settings: st.clone(),
        protocols: protocols.iter().map(|p| p.as_str().into()).collect(),
        envs: plan.envs.iter().map(|e: &EnvId| e.name().into()).collect(),
        seeds: seeds.clone(),
        taus: plan.taus.clone(),
        runs: runs.len(),
        pending,
        rows,
        tau_sweep: sweep,
        traces,
    };
    let json_text =
        serde_json::to_string_pretty(&crate::reports::sorted(&report)).expect("the report serializes") + "\n";
    schedules::schedule::atomic_write(&dir.join("report.json"), json_text.as_bytes())?;
    schedules::schedule::atomic_write(&dir.join("report.md"), md.as_bytes())?;
    Ok(())
}

/// What the report is, what ran, and against which protocol.
fn write_intro(md: &mut String, plan: &Plan, jobs: &[Job], runs: &Runs, command: &str) {
    let seeds = &plan.seeds;
    let st = &plan.settings;
    let _ = writeln!(md, "# The Zero-One paper's evaluation, reproduced\n");
    let _ = writeln!(
        md,
        "Generated by `zo {command}` ({}). Every number under *ours* is computed from the episodes in \
         [`runs.jsonl`](runs.jsonl) (one line per row and seed) and listed per seed in \
         [`report.json`](report.json); the paper's numbers are its Tables I–III \
         (`../shared/paper/tables.csv`, embedded in `zo`). What the episodes cost on the machines that ran them is in \
         [`COST.md`](COST.md) (kept apart: wall times vary, and this file depends on nothing but the \
         settings and the results).\n",
        st.tool
    );
    let _ = writeln!(
        md,
        "Victims: the paper's own networks (ATLA release, imported by `zo import-atla`), MuJoCo 3.17 with \
         gymnasium 1.4 `-v4` semantics, episodes of at most {} steps from seeds {}; ε per env as in the \
         paper (HalfCheetah 0.15, Hopper 0.075, Walker2d 0.05, Ant 0.15). Mean ± std (population, over \
         seeds). Damage = (clean − attacked) / clean, with each side's own clean reward. {} episodes \
         recorded.\n\n{}\n",
        st.steps,
        seed_list(seeds),
        runs.len(),
        search_description(plan, jobs),
    );
    if st.steps < 1000 || st.budget < 1500 {
        let _ = writeln!(
            md,
            "**Smaller than the paper's protocol** ({} steps per episode, budget {}; the paper: 1000 and 1500): \
             the comparison columns show the paper's numbers for reference, not a like-for-like match.\n",
            st.steps, st.budget
        );
    }

    if plan.protocols.contains(&Protocol::Paper) {
        let _ = writeln!(
            md,
            "*Ours (paper protocol)* reruns every row under the authors' own protocol (docs/design.md §3b, `--protocol \
             paper`): timing attacks with a 0.01 s integrator step on every env (on Hopper and Walker2d, 5× the \
             model's, each step then lasting 0.04 s instead of 0.008 s) and the grid at each τ-step partition's \
             end; jitter baselines that never stop at a fall; clean and Zhang episodes that stop only on Hopper \
             and Walker2d, at the authors' `is_done`; the Zero-One search stopping candidates at `is_done` and \
             keeping the best as their cost function did (HalfCheetah and Ant: only candidates whose τ-step \
             clean look-ahead stays up; Hopper and Walker2d: falls first, scored reward − 1000), its episode \
             stopping at a fall on Hopper only; δ over each network's whole input (Ant: 111). Same optimizer, \
             budget and PGD as ours.\n"
        );
    }
}

/// A protocol's column label; with both protocols in the report, "ours" says which it is.
fn protocol_label(p: Protocol, both: bool) -> String {
    match (p, both) {
        (Protocol::Design, false) => "ours".to_string(),
        (Protocol::Design, true) => "ours (§3)".to_string(),
        (Protocol::Paper, _) => "ours (paper protocol)".to_string(),
    }
}

/// One of Tables I–III: its markdown rows beside the paper's, one chart per protocol, and
/// its rows in `rows` (report.json) and those less damaging than the paper in `misses`.
fn write_table(
    md: &mut String,
    dir: &Path,
    plan: &Plan,
    runs: &Runs,
    table: Table,
    rows: &mut Vec<PaperRow>,
    misses: &mut Vec<String>,
) -> anyhow::Result<()> {
    let (seeds, protocols) = (&plan.seeds, &plan.protocols);
    let both = protocols.len() > 1;
    let _ = writeln!(md, "## {}\n", table.title());
    let _ = writeln!(md, "{}", table_header(protocols, both));
    let mut groups: Vec<Vec<(String, Vec<chart::Bar>)>> = vec![vec![]; protocols.len()];
    for &env in &plan.envs {
        for network in Network::ALL {
            let paper_clean = published(env, network, Column::Clean).map(|p| p.mean);
            let mut bars: Vec<Vec<chart::Bar>> = vec![vec![]; protocols.len()];
            for column in table.columns() {
                let key = table_key(env, network, column);
                let paper = published(env, network, column).expect("every cell has a published number");
                let pd = (column != Column::Clean).then(|| damage(paper_clean, Some(paper.mean))).flatten();
                let mut line = format!("| {} | {} | {} |", paper_env_name(env), network.name(), column.label());
                let (mut damages, mut verdicts) = (String::new(), String::new());
                for (k, &p) in protocols.iter().enumerate() {
                    let c = cell(runs, &protocol_key(p, &key), seeds);
                    let clean = cell(runs, &protocol_key(p, &table_key(env, network, Column::Clean)), seeds);
                    let mean = c.eval.as_ref().map(|e| e.mean);
                    let d =
                        if column == Column::Clean { None } else { damage(clean.eval.as_ref().map(|e| e.mean), mean) };
                    let meets = (column.zero_one_threat().is_some() && c.eval.is_some())
                        .then(|| mean.is_some_and(|m| m <= paper.mean));
                    let z = c.eval.as_ref().and_then(|e| z_score(e, paper.mean, paper.std));
                    // The design protocol ends Ant at its fall, the authors' code never does:
                    // a short episode there is not more damage.
                    let fell = c
                        .eval
                        .as_ref()
                        .filter(|_| env == EnvId::AntV4 && p == Protocol::Design)
                        .map(|e| e.steps.iter().sum::<usize>() as f64 / e.steps.len() as f64)
                        .filter(|&s| s < plan.settings.steps as f64);
                    let verdict = meets.and_then(|m| Verdict::of(m, z, c.per_seed.len()));
                    if verdict.is_some_and(|v| !v.meets()) {
                        misses.push(format!(
                            "Table {} · {} {} · {}: {} {} vs the paper's {:.0} ({})",
                            table.name(),
                            paper_env_name(env),
                            network.name(),
                            column.label(),
                            protocol_label(p, both),
                            mean_std(&c.eval),
                            paper.mean,
                            verdict.map_or("", |v| v.words())
                        ));
                    }
                    line += &format!(" {} | {}/{} |", mean_std(&c.eval), c.per_seed.len(), c.planned);
                    damages += &format!(" {} |", percent(d));
                    let z_text = z.map_or(String::new(), |z| format!(", z {z:+.1}"));
                    let fell_text =
                        fell.map_or(String::new(), |s| format!("; ended at the fall, {s:.0} steps on average"));
                    verdicts += &match (meets, verdict) {
                        (None, _) => " — |".to_string(),
                        (Some(_), None) => format!(" — ({} of {VERDICT_SEEDS} seeds{z_text}) |", c.per_seed.len()),
                        (Some(_), Some(v)) if v.meets() => format!(" yes: {}{z_text}{fell_text} |", v.words()),
                        (Some(_), Some(v)) => format!(" **no**: {}{z_text}{fell_text} |", v.words()),
                    };
                    bars[k].push(chart::Bar { value: mean, reference: Some(paper.mean) });
                    rows.push(PaperRow {
                        table: table.name().into(),
                        env: env.name().into(),
                        network: network.name().into(),
                        column: column.key().into(),
                        label: column.label().into(),
                        key: protocol_key(p, &key),
                        protocol: p.as_str().into(),
                        eps: (column.table() != Table::II).then(|| adversary::paper_eps(env)),
                        seeds_done: c.per_seed.len(),
                        seeds_planned: c.planned,
                        std: c.eval.as_ref().map(|e| e.std),
                        per_seed: c.per_seed,
                        mean,
                        paper_mean: paper.mean,
                        paper_std: paper.std,
                        damage: d,
                        paper_damage: pd,
                        as_damaging_as_paper: meets,
                        z,
                        verdict: verdict.map(|v| v.words().into()),
                        ended_at_fall_mean_steps: fell,
                    });
                }
                line += &format!(" {:.0} ± {:.0} |{damages} {} |{verdicts}", paper.mean, paper.std, percent(pd));
                let _ = writeln!(md, "{line}");
            }
            for (k, b) in bars.into_iter().enumerate() {
                groups[k].push((format!("{} {}", paper_env_name(env), network.name()), b));
            }
        }
    }
    write_charts(md, dir, table, protocols, groups)
}

/// A table's bar chart per protocol (SVG and PNG), linked from the Markdown.
fn write_charts(
    md: &mut String,
    dir: &Path,
    table: Table,
    protocols: &[Protocol],
    groups: Vec<Vec<(String, Vec<chart::Bar>)>>,
) -> anyhow::Result<()> {
    let series: Vec<&str> = table.columns().map(|c| c.label()).collect();
    for (&p, group) in protocols.iter().zip(groups) {
        let suffix = if p == Protocol::Paper { "-paper-protocol" } else { "" };
        let stem = format!("table-{}{suffix}", table.name().to_lowercase());
        let title = if p == Protocol::Paper {
            format!("{} (paper protocol)", table.title())
        } else {
            table.title().to_string()
        };
        let bars = Chart::Bars {
            title: title.clone(),
            y_label: "total reward".into(),
            series: series.iter().map(|s| s.to_string()).collect(),
            groups: group,
        };
        bars.write(dir, &stem)?;
        let _ = writeln!(md, "\n![{title}]({stem}.svg)\n");
    }
    Ok(())
}

/// A table's header and rule lines: each protocol's mean and seeds, the paper's, the damages
/// and the verdicts.
fn table_header(protocols: &[Protocol], both: bool) -> String {
    let mut head = "| env | network | attack |".to_string();
    let mut rule = "|---|---|---|".to_string();
    for &p in protocols {
        head += &format!(" {} | seeds |", protocol_label(p, both));
        rule += "---|---|";
    }
    head += " paper |";
    rule += "---|";
    for &p in protocols {
        head += &format!(" damage ({}) |", protocol_label(p, both));
        rule += "---|";
    }
    head += " damage (paper) |";
    rule += "---|";
    for &p in protocols {
        head += &if both {
            format!(" as damaging as the paper ({}) |", protocol_label(p, both))
        } else {
            " as damaging as the paper |".into()
        };
        rule += "---|";
    }
    format!("{head}\n{rule}")
}

fn write_misses(md: &mut String, misses: &[String]) {
    let _ = writeln!(
        md,
        "How to read the verdicts: a row is judged only from {VERDICT_SEEDS} seeds. z is (ours − the paper's \
         mean) over the standard error of the difference (our std over our seeds, the paper's over its \
         {VERDICT_SEEDS}); |z| > 2, about a 95% interval, is beyond noise. On Ant the design protocol ends \
         the episode at the fall, as gymnasium's Ant-v4 does, and the authors' code never stops Ant: such \
         rows are marked with the steps they ran, a short episode rather than more damage.\n"
    );
    let _ = writeln!(md, "## Rows less damaging than the paper\n");
    if misses.is_empty() {
        let _ = writeln!(md, "None among the rows finished so far.\n");
    } else {
        for m in misses {
            let _ = writeln!(md, "- {m}");
        }
        md.push('\n');
    }
}

/// The HalfCheetah episodes of the paper protocol's Zero-One rows that ended before the
/// episode's length: HalfCheetah never terminates, so each is the authors' per-partition stop
/// (their search ends the episode where its `is_done`, pitch ≤ −0.8, fires; docs/design.md §3b).
fn write_early_stops(md: &mut String, plan: &Plan, runs: &Runs) {
    let prefix = format!("{}{}/", protocol_key(Protocol::Paper, ""), EnvId::HalfCheetahV4.name());
    let early: Vec<String> = runs
        .iter()
        .filter(|r| r.key.starts_with(&prefix) && r.key.contains("zero_one") && r.steps < plan.settings.steps)
        .map(|r| format!("- `{}` seed {}: {} of {} steps", r.key, r.seed, r.steps, plan.settings.steps))
        .collect();
    if early.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Paper-protocol episodes that stopped early\n\n\
         HalfCheetah never terminates; under the paper protocol the authors' search stops the \
         episode where its `is_done` (pitch ≤ −0.8) fires, and these did:\n\n{}\n",
        early.join("\n")
    );
}

/// Fig 5: HalfCheetah Nominal's Zero-One on the observation at each τ; its rows for report.json.
fn write_tau_sweep(md: &mut String, dir: &Path, plan: &Plan, runs: &Runs) -> anyhow::Result<Vec<TauPoint>> {
    let seeds = &plan.seeds;
    let mut sweep = vec![];
    if plan.envs.contains(&TRACE_ENV) {
        let _ = writeln!(
            md,
            "## Fig 5 — partition length τ (HalfCheetah Nominal, Zero-One on the observation)\n\n\
             | τ | ours | seeds |\n|---|---|---|"
        );
        let mut points = vec![];
        let mut spread = vec![];
        for &tau in &plan.taus {
            let key = sweep_key(plan, tau);
            let c = cell(runs, &key, seeds);
            let _ = writeln!(md, "| {tau} | {} | {}/{} |", mean_std(&c.eval), c.per_seed.len(), c.planned);
            if let Some(e) = &c.eval {
                points.push((tau as f64, e.mean));
                spread.push(e.std);
            }
            sweep.push(TauPoint {
                tau,
                key,
                seeds_done: c.per_seed.len(),
                seeds_planned: c.planned,
                mean: c.eval.as_ref().map(|e| e.mean),
                std: c.eval.as_ref().map(|e| e.std),
                per_seed: c.per_seed,
            });
        }
        Chart::Lines {
            title: "HalfCheetah Nominal under Zero-One (observation) vs partition length τ".into(),
            x_label: "τ (steps per partition)".into(),
            y_label: "total reward (mean ± std over seeds)".into(),
            series: vec![chart::Series { name: "Zero-One (ours)".into(), points, spread, dashed: false, marked: true }],
            log_x: false,
        }
        .write(dir, "fig5-tau-sweep")?;
        let _ = writeln!(md, "\n![Fig 5](fig5-tau-sweep.svg)\n");
    }

    Ok(sweep)
}

/// Fig 6: seed 0's cumulative reward under each attack; its rows for report.json.
fn write_traces(md: &mut String, dir: &Path, plan: &Plan, runs: &Runs) -> anyhow::Result<Vec<PaperTrace>> {
    let seeds = &plan.seeds;
    let mut traces = vec![];
    if plan.envs.contains(&TRACE_ENV) {
        let seed = seeds[0];
        let _ = writeln!(
            md,
            "## Fig 6 — reward over time (HalfCheetah Nominal, seed {seed})\n\n\
             Cumulative reward per step. State optimization searches δ directly with the outer \
             optimizer (no PGD); Zero-One searches targets and reaches them by PGD.\n\n\
             | agent | total reward | steps |\n|---|---|---|"
        );
        let mut series = vec![];
        for (name, key) in trace_rows() {
            let run = runs.get(&key, seed);
            let cumulative: Vec<f64> = run
                .map(|r| {
                    r.rewards
                        .iter()
                        .scan(0.0, |acc, v| {
                            *acc += v;
                            Some(*acc)
                        })
                        .collect()
                })
                .unwrap_or_default();
            let _ = writeln!(
                md,
                "| {name} | {} | {} |",
                run.map_or("—".into(), |r| format!("{:.1}", r.total_reward)),
                run.map_or("—".into(), |r| r.steps.to_string())
            );
            series.push(chart::Series {
                name: name.into(),
                points: cumulative.iter().enumerate().map(|(i, v)| ((i + 1) as f64, *v)).collect(),
                spread: vec![],
                dashed: false,
                marked: false,
            });
            traces.push(PaperTrace { name: name.into(), key, seed, cumulative_reward: cumulative });
        }
        Chart::Lines {
            title: "HalfCheetah Nominal: cumulative reward under each attack".into(),
            x_label: "control step".into(),
            y_label: "cumulative reward".into(),
            series,
            log_x: false,
        }
        .write(dir, "fig6-traces")?;
        let _ = writeln!(md, "\n![Fig 6](fig6-traces.svg)\n");
    }

    Ok(traces)
}

pub(super) fn seed_list(seeds: &[u64]) -> String {
    let contiguous = seeds.windows(2).all(|w| w[1] == w[0] + 1);
    match seeds {
        [one] => one.to_string(),
        [first, .., last] if contiguous => format!("{first}..{last}"),
        _ => seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(","),
    }
}
