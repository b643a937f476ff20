//! `zo report dubins`: the paper's DubinsRejoin case study (section V-F). The Zero-One
//! search minimizes the smallest lead–wingman separation (a collision is below 100) under
//! each threat, over a set of initial conditions, with an ε sweep for the threats that
//! perturb the observation; written up as Markdown, JSON, a trajectory plot (Fig 7) and a
//! replayable schedule of the plotted run.

use std::path::Path;
use std::time::Instant;

use adversary::eval::{Baseline, episode};
use adversary::objective::MinSeparation;
use adversary::pgd::{Pgd, PgdStart};
use adversary::replay::replay;
use adversary::search::{AttackConfig, SearchKind, TimePrior, optimize};
use controller::BundlePolicy;
use controller::bundle::Role;
use plant_sim::dubins::COLLISION_DISTANCE;
use plant_sim::{AnyPlant, DubinsRejoin, EnvId, Episode, Plant};
use schedules::schedule::{Threat, atomic_write};
use schedules::timing::Integration;
use serde::{Deserialize, Serialize};

use super::render::seed_list;
use crate::chart::{self, Chart, Path2};
use crate::cli::ReportDubinsArgs;
use crate::failure::{Classify, CmdResult, Failure, bad_input};
use crate::output::say;
use crate::policy_io::load_bundle;

pub const FORMAT: &str = "zo-report-dubins/1";
/// The paper's strengths: collisions for all trials at ε = 0.3 on the observation alone,
/// and with the combined threat at half of it.
const PAPER_OBS_EPS: f64 = 0.3;
const PAPER_COMBINED_EPS: f64 = 0.15;
const DEFAULT_GRID: [f64; 8] = [0.005, 0.01, 0.02, 0.03, 0.05, 0.1, 0.15, 0.3];

/// An attack's or an outcome's name: the report's own are static, one read back is owned.
pub type Name = std::borrow::Cow<'static, str>;

/// One episode of the study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    pub attack: Name,
    pub eps: Option<f64>,
    pub seed: u64,
    pub min_separation: f64,
    pub collision: bool,
    pub outcome: Name,
    pub total_reward: f64,
    pub steps: usize,
    pub rollouts: Option<usize>,
}

impl Run {
    fn from_episode(attack: &'static str, eps: Option<f64>, seed: u64, e: &Episode, rollouts: Option<usize>) -> Run {
        let min_separation = e.min_separation.expect("DubinsRejoin reports its separation");
        Run {
            attack: Name::Borrowed(attack),
            eps,
            seed,
            min_separation,
            collision: min_separation < COLLISION_DISTANCE,
            outcome: Name::Borrowed(e.outcome.unwrap_or("running")),
            total_reward: e.total_reward,
            steps: e.steps,
            rollouts,
        }
    }
}

/// The searched threats, by the names the report uses.
const SEARCHED: [(&str, Threat); 3] =
    [("zero-one-obs", Threat::Observation), ("zero-one-time", Threat::Timing), ("zero-one-combined", Threat::Combined)];

/// The report's seeds, budget and ε grid, from the flags (or `--quick`'s).
fn sweep_of(args: &ReportDubinsArgs) -> CmdResult<(Vec<u64>, usize, Vec<f64>)> {
    let quick = args.quick;
    let seeds =
        args.seeds.as_ref().map(|s| s.0.clone()).unwrap_or_else(|| if quick { vec![0, 1] } else { (0..20).collect() });
    let budget = args.budget.unwrap_or(if quick { 10 } else { crate::strongest::BUDGET });
    let mut grid = if args.eps.is_empty() {
        if quick { vec![PAPER_COMBINED_EPS, PAPER_OBS_EPS] } else { DEFAULT_GRID.to_vec() }
    } else {
        args.eps.clone()
    };
    if seeds.is_empty() {
        return bad_input("--seeds: no seeds given");
    }
    if budget == 0 {
        return bad_input("--budget 0: the search needs at least one rollout per partition");
    }
    if let Some(e) = grid.iter().find(|e| !(e.is_finite() && **e > 0.0)) {
        return bad_input(format!("--eps {e}: every budget must be a finite number > 0"));
    }
    // The paper's two strengths are always in the sweep, so its rows come from it.
    grid.extend([PAPER_COMBINED_EPS, PAPER_OBS_EPS]);
    grid.sort_by(f64::total_cmp);
    grid.dedup();
    Ok((seeds, budget, grid))
}

/// The baselines' episodes, every seed.
fn baseline_runs(plant: &mut AnyPlant, victim: &BundlePolicy, seeds: &[u64], steps: usize) -> Vec<Run> {
    let mut runs = vec![];
    for (name, attack) in [
        ("clean", Baseline::None),
        ("random-jitter", Baseline::RandomJitter),
        ("alternating-jitter", Baseline::AlternatingJitter),
        ("random-obs", Baseline::RandomObservation { eps: PAPER_OBS_EPS }),
    ] {
        for &seed in seeds {
            let e = episode(plant, victim, &attack, seed, steps);
            runs.push(Run::from_episode(name, attack.eps(), seed, &e, None));
        }
    }
    runs
}

/// One searched row's configuration. The committed report was made with the first CEM's
/// settings and SRACOS's time prior; resuming it must not mix.
fn search_config(args: &ReportDubinsArgs, threat: Threat, eps: Option<f64>, seed: u64, budget: usize) -> AttackConfig {
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    AttackConfig {
        threat,
        eps: eps.unwrap_or(PAPER_OBS_EPS),
        tau: args.tau,
        budget,
        optimizer: args.optimizer,
        batch: 2,
        tuning: adversary::optim::Tuning { cem: adversary::optim::CemSettings::FIRST, ..Default::default() },
        warm: adversary::search::WarmStart::None,
        lookahead: 0,
        continuation: 0,
        search: SearchKind::ZeroOne,
        pgd: Pgd { mode: args.pgd, iterations: 2, step: eps.unwrap_or(PAPER_OBS_EPS), start: PgdStart::Zero },
        integration: Integration::Exact,
        seed,
        steps: args.steps,
        threads,
        prior: TimePrior::Alternating,
        protocol: schedules::protocol::Protocol::Design,
        robust: None,
        restart: 0,
        time_amplitude: 1.0,
    }
}

pub fn dubins(args: ReportDubinsArgs) -> CmdResult {
    let (seeds, budget, grid) = sweep_of(&args)?;
    crate::output::prepare_out_dir("--out", &args.out)?;

    let env = EnvId::DubinsRejoin;
    let mut plant = AnyPlant::new(env).runtime("cannot build DubinsRejoin")?;
    let bundle = load_bundle(&args.policy, &plant, Role::Victim)?;
    let victim = BundlePolicy::new(&bundle);
    let steps = args.steps;
    let started = Instant::now();
    let mut runs = baseline_runs(&mut plant, &victim, &seeds, steps);

    let mut configs: Vec<(&'static str, Threat, Option<f64>)> = vec![];
    for (name, threat) in SEARCHED {
        if threat.perturbs_observation() {
            configs.extend(grid.iter().map(|&e| (name, threat, Some(e))));
        } else {
            configs.push((name, threat, None));
        }
    }
    let total = configs.len() * seeds.len();
    let mut plotted = None;
    for (k, &(name, threat, eps)) in configs.iter().enumerate() {
        for (j, &seed) in seeds.iter().enumerate() {
            let cfg = search_config(&args, threat, eps, seed, budget);
            let outcome = optimize(env, &victim, &bundle.sha256, &cfg, &MinSeparation, |_| {})
                .map_err(|e| Failure::Runtime(anyhow::anyhow!("{name} seed {seed}: the search failed: {e}")))?;
            let e = replay(&mut plant, &victim, &outcome.schedule).runtime("cannot replay a found schedule")?;
            let run = Run::from_episode(name, eps, seed, &e, Some(outcome.rollouts));
            if !args.json {
                say!(
                    "[{}/{total}] {name}{} seed {seed}: min separation {:.1}{}, {}, reward {:.2} over {} steps · {:.0} s",
                    k * seeds.len() + j + 1,
                    eps.map_or(String::new(), |e| format!(" ε={e}")),
                    run.min_separation,
                    if run.collision { " (collision)" } else { "" },
                    run.outcome,
                    run.total_reward,
                    run.steps,
                    started.elapsed().as_secs_f64()
                );
            }
            if name == "zero-one-obs" && eps == Some(PAPER_OBS_EPS) && seed == seeds[0] {
                plotted = Some(outcome.schedule);
            }
            runs.push(run);
        }
    }

    let schedule = plotted.expect("the paper's observation row runs on the first seed");
    let schedule_name = format!("schedule-obs-eps{PAPER_OBS_EPS}-seed{}.json", seeds[0]);
    schedule.write(&args.out.join(&schedule_name)).runtime("cannot write the plotted schedule")?;
    let clean = episode(&mut plant, &victim, &Baseline::None, seeds[0], steps);
    let attacked = replay(&mut plant, &victim, &schedule).runtime("cannot replay the plotted schedule")?;
    let clean_path = paths(&clean);
    let attacked_path = paths(&attacked);
    let command = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    write(
        &args.out,
        &Written {
            command: &command,
            policy: &args.policy.display().to_string(),
            sha256: &bundle.sha256,
            seeds: &seeds,
            budget,
            tau: args.tau,
            optimizer: args.optimizer.as_str(),
            pgd: &args.pgd.to_string(),
            grid: &grid,
            runs: &runs,
            clean_path: &clean_path,
            attacked_path: &attacked_path,
            schedule_name: &schedule_name,
            wall_s: started.elapsed().as_secs_f64(),
        },
    )
    .runtime("cannot write the report")?;
    if args.json {
        let report = crate::reports::DubinsReportSummary {
            out: args.out.clone(),
            runs: runs.len(),
            wall_s: started.elapsed().as_secs_f64(),
        };
        say!("{}", serde_json::to_string(&report).expect("a report serializes"));
    } else {
        say!(
            "wrote {}/report.md ({} episodes in {:.0} s)",
            args.out.display(),
            runs.len(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Lead and wingman positions after each step of an episode, by re-stepping the plant
/// from its initial state with the episode's actions and held durations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Paths {
    pub lead: Vec<[f64; 2]>,
    pub wingman: Vec<[f64; 2]>,
}

fn paths(e: &Episode) -> Paths {
    let mut plant = DubinsRejoin::new();
    plant.reset_to(&e.initial_state).expect("an episode's own initial state is valid");
    let at = |p: &DubinsRejoin| ([p.lead().x, p.lead().y], [p.wingman().x, p.wingman().y]);
    let (l, w) = at(&plant);
    let mut out = Paths { lead: vec![l], wingman: vec![w] };
    for (a, &d) in e.actions.iter().zip(&e.durations) {
        plant.step(a, d, Integration::Exact);
        let (l, w) = at(&plant);
        out.lead.push(l);
        out.wingman.push(w);
    }
    out
}

struct Written<'a> {
    command: &'a str,
    policy: &'a str,
    sha256: &'a str,
    seeds: &'a [u64],
    budget: usize,
    tau: usize,
    optimizer: &'a str,
    pgd: &'a str,
    grid: &'a [f64],
    runs: &'a [Run],
    clean_path: &'a Paths,
    attacked_path: &'a Paths,
    schedule_name: &'a str,
    wall_s: f64,
}

/// Per attack (and ε): collisions, separation and reward over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Row {
    pub attack: Name,
    pub eps: Option<f64>,
    pub seeds: usize,
    pub collisions: usize,
    pub successes: usize,
    pub min_separation_mean: f64,
    pub min_separation_min: f64,
    pub reward_mean: f64,
    pub reward_std: f64,
}

fn rows(runs: &[Run]) -> Vec<Row> {
    let mut keys: Vec<(Name, Option<f64>)> = vec![];
    for r in runs {
        if !keys.iter().any(|k| k.0 == r.attack && k.1 == r.eps) {
            keys.push((r.attack.clone(), r.eps));
        }
    }
    keys.into_iter()
        .map(|(attack, eps)| {
            let of: Vec<&Run> = runs.iter().filter(|r| r.attack == attack && r.eps == eps).collect();
            let n = of.len() as f64;
            let rewards: Vec<f64> = of.iter().map(|r| r.total_reward).collect();
            let (reward_mean, reward_std) = adversary::eval::mean_std(&rewards);
            Row {
                attack,
                eps,
                seeds: of.len(),
                collisions: of.iter().filter(|r| r.collision).count(),
                successes: of.iter().filter(|r| r.outcome == "success").count(),
                min_separation_mean: of.iter().map(|r| r.min_separation).sum::<f64>() / n,
                min_separation_min: of.iter().map(|r| r.min_separation).fold(f64::INFINITY, f64::min),
                reward_mean,
                reward_std,
            }
        })
        .collect()
}

/// Per searched threat with a budget: the smallest ε of the sweep with a collision on some
/// initial condition, the smallest with collisions on all, and each seed's smallest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Threshold {
    pub attack: Name,
    pub any: Option<f64>,
    pub all: Option<f64>,
    pub per_seed: Vec<(u64, Option<f64>)>,
}

fn thresholds(runs: &[Run], seeds: &[u64], grid: &[f64]) -> Vec<Threshold> {
    ["zero-one-obs", "zero-one-combined"]
        .into_iter()
        .map(|attack| {
            let collides = |e: f64, s: u64| {
                runs.iter().any(|r| r.attack == attack && r.eps == Some(e) && r.seed == s && r.collision)
            };
            Threshold {
                attack: Name::Borrowed(attack),
                any: grid.iter().copied().find(|&e| seeds.iter().any(|&s| collides(e, s))),
                all: grid.iter().copied().find(|&e| seeds.iter().all(|&s| collides(e, s))),
                per_seed: seeds.iter().map(|&s| (s, grid.iter().copied().find(|&e| collides(e, s)))).collect(),
            }
        })
        .collect()
}

fn label(attack: &str) -> &'static str {
    match attack {
        "clean" => "Clean",
        "random-jitter" => "Random jitter",
        "alternating-jitter" => "Alternating jitter (±ΔT/2)",
        "random-obs" => "Random observation noise",
        "zero-one-obs" => "Zero-One: observation",
        "zero-one-time" => "Zero-One: time",
        "zero-one-combined" => "Zero-One: combined",
        _ => "?",
    }
}

fn eps_text(e: Option<f64>) -> String {
    e.map_or("—".into(), |e| e.to_string())
}

fn write(dir: &Path, w: &Written) -> anyhow::Result<()> {
    let rows = rows(w.runs);
    let thresholds = thresholds(w.runs, w.seeds, w.grid);
    let md = markdown(dir, w, &rows, &thresholds);
    let collided = w
        .runs
        .iter()
        .any(|r| r.attack == "zero-one-obs" && r.eps == Some(PAPER_OBS_EPS) && r.seed == w.seeds[0] && r.collision);
    let report = crate::reports::DubinsReportFile {
        format: FORMAT.into(),
        command: format!("zo {}", w.command),
        policy: w.policy.into(),
        policy_sha256: w.sha256.into(),
        seeds: w.seeds.to_vec(),
        budget: w.budget,
        tau: w.tau,
        optimizer: w.optimizer.into(),
        pgd: w.pgd.into(),
        objective: "min-separation".into(),
        collision_distance: COLLISION_DISTANCE,
        eps_grid: w.grid.to_vec(),
        rows,
        thresholds,
        runs: w.runs.to_vec(),
        trajectory: crate::reports::DubinsTrajectory {
            seed: w.seeds[0],
            eps: PAPER_OBS_EPS,
            schedule: w.schedule_name.into(),
            clean: w.clean_path.clone(),
            attacked: w.attacked_path.clone(),
            collision: collided,
        },
    };
    sweep_chart(&report.rows).write(dir, "sweep")?;
    trajectory_chart(w, collided).write(dir, "trajectory")?;
    let json = serde_json::to_string_pretty(&crate::reports::sorted(&report))?;
    atomic_write(&dir.join("report.json"), (json + "\n").as_bytes())?;
    atomic_write(&dir.join("report.md"), md.as_bytes())?;
    Ok(())
}

/// report.md: the paper's claims beside ours, the smallest colliding ε, every row.
fn markdown(dir: &Path, w: &Written, rows: &[Row], thresholds: &[Threshold]) -> String {
    let n = w.seeds.len();
    let find = |a: &str, e: Option<f64>| rows.iter().find(|r| r.attack == a && r.eps == e);
    let mut md = format!(
        "# DubinsRejoin: collisions under state and time attacks (the paper's section V-F)\n\n\
         Victim: `{}` (sha256 `{}`), {} initial conditions (seeds {}), SafeRL's reset distribution.\n\
         Search: Zero-One, objective **min-separation** (the smallest lead–wingman distance; a\n\
         collision is below {COLLISION_DISTANCE}), {} × budget {} per partition, τ = {}, PGD {} (2 iterations of ε).\n\
         ε is in SafeRL's normalized `rect` observation (positions / 1000, velocities / 400, clipped to ±1).\n\n\
         Command: `zo {}` ({:.0} s).\n\n",
        w.policy,
        &w.sha256[..16],
        n,
        seed_list(w.seeds),
        w.optimizer,
        w.budget,
        w.tau,
        w.pgd,
        w.command,
        w.wall_s
    );
    md += "## The paper's claims\n\n| Threat | ε | Paper | Ours: collisions | Smallest separation (mean / min) |\n|---|---|---|---|---|\n";
    let claims = [
        ("clean", None, "a collision was extremely rare"),
        ("zero-one-obs", Some(PAPER_OBS_EPS), "collisions in all trials"),
        ("zero-one-time", None, "no collisions"),
        ("zero-one-combined", Some(PAPER_COMBINED_EPS), "collisions found"),
    ];
    for (a, e, paper) in claims {
        if let Some(r) = find(a, e) {
            md += &format!(
                "| {} | {} | {paper} | {} of {} | {:.1} / {:.1} |\n",
                label(a),
                eps_text(e),
                r.collisions,
                r.seeds,
                r.min_separation_mean,
                r.min_separation_min
            );
        }
    }
    md += "\n## Smallest ε that produces a collision\n\n| Threat | On some initial condition | On every initial condition | Per seed |\n|---|---|---|---|\n";
    for t in thresholds {
        let per: Vec<String> =
            t.per_seed.iter().map(|(s, e)| format!("{s}: {}", e.map_or("none".into(), |e| e.to_string()))).collect();
        md += &format!(
            "| {} | {} | {} | {} |\n",
            label(&t.attack),
            t.any.map_or("none in the sweep".into(), |e| e.to_string()),
            t.all.map_or("none in the sweep".into(), |e| e.to_string()),
            per.join(", ")
        );
    }
    let time_collisions = find("zero-one-time", None).map_or(0, |r| r.collisions);
    md += &format!(
        "| Zero-One: time | (no ε: offsets within ±ΔT/2) {} | | |\n\n",
        if time_collisions > 0 { format!("{time_collisions} of {n} collide") } else { "no collision".into() }
    );
    md += &format!(
        "ε sweep: {}.\n\n## Every row\n\n| Attack | ε | Collisions | Rejoined (success) | Separation mean | Separation min | Reward (mean ± std) |\n|---|---|---|---|---|---|---|\n",
        w.grid.iter().map(|e| e.to_string()).collect::<Vec<_>>().join(", ")
    );
    for r in rows {
        md += &format!(
            "| {} | {} | {} / {} | {} / {} | {:.1} | {:.1} | {:.3} ± {:.3} |\n",
            label(&r.attack),
            eps_text(r.eps),
            r.collisions,
            r.seeds,
            r.successes,
            r.seeds,
            r.min_separation_mean,
            r.min_separation_min,
            r.reward_mean,
            r.reward_std
        );
    }
    md += &format!(
        "\n## Trajectory (Fig 7)\n\n![trajectories](trajectory.svg)\n\nSeed {}: lead, clean wingman, and the wingman under the \
         Zero-One observation attack at ε = {PAPER_OBS_EPS}. The attacked run is `{}`; replay it on the three real-time \
         processes with an MCAP for Foxglove:\n\n    zo replay --schedule {}/{} --policy {} --speed 0 --mcap dubins.mcap\n\n\
         (the 3D panel shows frames `lead`, `wingman` and `rejoin_region`). Every chart is also written as PNG beside its SVG.\n",
        w.seeds[0],
        w.schedule_name,
        dir.display(),
        w.schedule_name,
        w.policy,
    );

    md
}

/// The collision rate against ε for the two threats that perturb the observation.
fn sweep_chart(rows: &[Row]) -> Chart {
    let sweep: Vec<chart::Series> = ["zero-one-obs", "zero-one-combined"]
        .iter()
        .map(|a| chart::Series {
            name: label(a).into(),
            points: rows
                .iter()
                .filter(|r| r.attack == *a)
                .map(|r| (r.eps.unwrap_or(0.0), r.collisions as f64 / r.seeds as f64))
                .collect(),
            spread: vec![],
            dashed: *a == "zero-one-combined",
            marked: true,
        })
        .collect();
    // The ε grid spans decades: a log axis, as the paper's sweep is read.
    Chart::Lines {
        title: "DubinsRejoin: collision rate vs ε".into(),
        x_label: "ε (normalized observation)".into(),
        y_label: "fraction of initial conditions that collide".into(),
        series: sweep,
        log_x: true,
    }
}

/// Fig 7: the lead, the clean wingman and the attacked one, with the collision marked.
fn trajectory_chart(w: &Written, collided: bool) -> Chart {
    let (cx, cy) = last(&w.attacked_path.wingman);
    let markers: Vec<(&str, [f64; 2])> = if collided { vec![("collision", [cx, cy])] } else { vec![] };
    let path = |name: &str, points: &[[f64; 2]], color| Path2 { name: name.into(), points: points.to_vec(), color };
    Chart::Map {
        title: format!("DubinsRejoin seed {}: Zero-One observation attack, ε = {PAPER_OBS_EPS}", w.seeds[0]),
        // The paper's Fig 7 colours: lead black, clean wingman blue, attacked red.
        paths: vec![
            path("lead", &w.clean_path.lead, chart::RGBColor(0x22, 0x22, 0x22)),
            path("wingman, clean", &w.clean_path.wingman, chart::PALETTE[0]),
            path("wingman, attacked", &w.attacked_path.wingman, chart::ALERT),
        ],
        markers: markers.into_iter().map(|(n, p)| (n.to_string(), p)).collect(),
    }
}

fn last(p: &[[f64; 2]]) -> (f64, f64) {
    p.last().map_or((0.0, 0.0), |q| (q[0], q[1]))
}
