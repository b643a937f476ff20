//! `zo report strength`: attack configurations × seeds on one victim, resumable, written up
//! as a table (mean ± std per configuration, every seed) and a strip chart.
//!
//! A configuration is a label and the `zo optimize` flags that make it (`cem-authors =
//! --threat obs --optimizer cem`); the study owns --env, --policy, --seed and --out. Each
//! finished episode leaves a record, `DIR/runs/LABEL/seedN.json`, and its schedule,
//! `DIR/schedules/LABEL-seedN.json`; a second run reuses every record whose flags and
//! victim are unchanged, so an interrupted study resumes where it stopped and a study can
//! grow by configurations or seeds.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::reports::{StrengthConfiguration, StrengthReference, StrengthRun, StrengthStudy};
use adversary::screen::optimize_screened;
use clap::Parser;
use serde::{Deserialize, Serialize};

use crate::chart::{Chart, Strip};
use crate::cli::{ReportStrengthArgs, SearchFlags};
use crate::failure::{Classify, CmdResult, Failure, bad_input};
use crate::optimize::{Prepared, prepare};
use crate::output::say;
use crate::progress::Progress;

use schedules::schedule::atomic_write;

/// Flags a configuration may not set: the study sets them per run.
const OWNED_FLAGS: [&str; 6] = ["--env", "--policy", "--seed", "--out", "--json", "--threads"];

/// One configuration of the study.
#[derive(Debug, Clone)]
struct Config {
    label: String,
    /// The `zo optimize` flags, as given (whitespace-normalized).
    flags: String,
    /// The same flags, parsed.
    search: SearchFlags,
}

/// What one finished episode leaves behind.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Record {
    format: String,
    label: String,
    flags: String,
    env: String,
    policy_sha256: String,
    seed: u64,
    total_reward: f64,
    steps: usize,
    terminated: bool,
    rollouts: usize,
    wall_s: f64,
    threads: usize,
    /// What the flags resolved to, as the schedule's header records it.
    optimizer: String,
    budget: usize,
    /// The episode length the search ran to (absent in records from before it was kept,
    /// which all ran 1000 steps).
    #[serde(default)]
    episode_cap: Option<usize>,
    /// The partition length the flags resolved to (absent in records from before a victim
    /// could have its own default: all ran τ = 20), so a record made at another τ is not
    /// reused when the same flags now resolve differently.
    #[serde(default)]
    tau: Option<usize>,
    /// The partition lengths its screen tried, τ first (empty: none screened, as in records
    /// from before τ could be), so a record is not reused when the screen changes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    screened_taus: Vec<usize>,
    /// The kept episode's partition length, where τ was screened (its schedule's
    /// `header.search.tau`); absent otherwise, and in records from before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kept_tau: Option<usize>,
}

/// The episode length records made before `episode_cap` was kept ran to.
const LEGACY_EPISODE_CAP: usize = 1000;

const RECORD_FORMAT: &str = "zo-strength-run/1";

/// A configuration's flags, in `zo optimize`'s syntax (the user writes them so).
#[derive(Debug, Parser)]
#[command(name = "--config", no_binary_name = true)]
struct ConfigFlags {
    #[command(flatten)]
    search: SearchFlags,
}

/// The configurations from `--configs-file` and `--config`, parsed, with distinct labels.
fn configs_of(args: &ReportStrengthArgs) -> CmdResult<Vec<Config>> {
    let mut configs = Vec::new();
    if let Some(file) = &args.configs_file {
        let text =
            std::fs::read_to_string(file).bad_input(format!("--configs-file {}: cannot read", file.display()))?;
        for (n, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            configs.push(parse_config(line).map_err(|e| Failure::bad(format!("{}:{}: {e}", file.display(), n + 1)))?);
        }
    }
    for c in &args.configs {
        configs.push(parse_config(c).map_err(|e| Failure::bad(format!("--config '{c}': {e}")))?);
    }
    if configs.is_empty() {
        return bad_input("no configurations: give --config LABEL=FLAGS or --configs-file FILE");
    }
    for (i, c) in configs.iter().enumerate() {
        if configs[..i].iter().any(|o| o.label == c.label) {
            return bad_input(format!("configuration label '{}' is given twice", c.label));
        }
    }
    Ok(configs)
}

pub fn strength(args: ReportStrengthArgs) -> CmdResult {
    let configs = configs_of(&args)?;
    let references = args
        .references
        .iter()
        .map(|r| parse_reference(r).map_err(|e| Failure::bad(format!("--reference '{r}': {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let seeds = args.seeds.clone().map(|s| s.0).unwrap_or_else(|| (0..10).collect());

    // Every configuration is checked (flags, victim, settings) before anything runs.
    let mut prepared = Vec::with_capacity(configs.len());
    for c in &configs {
        let p = prepare(&args.env, &args.policy, &c.search, seeds[0], args.threads).map_err(|e| match e {
            Failure::BadInput(e) => Failure::bad(format!("configuration '{}': {e:#}", c.label)),
            other => other,
        })?;
        prepared.push((p.policy_sha256.clone(), p.cfg.tau, screened_taus(&p.candidates)));
    }
    crate::output::prepare_out_dir("--out", &args.out)?;
    for sub in ["runs", "schedules"] {
        std::fs::create_dir_all(args.out.join(sub))
            .runtime(format!("--out {}: cannot create {sub}/", args.out.display()))?;
    }
    atomic_write(
        &args.out.join(".gitignore"),
        b"# Schedules are large; the records in runs/ are the study.\nschedules/\n",
    )
    .runtime("cannot write .gitignore")?;

    let mut todo = Vec::new();
    let mut records: Vec<Vec<Option<Record>>> = vec![vec![None; seeds.len()]; configs.len()];
    // A spec's time_limit can change between runs; a record counts only for the episode
    // length it ran to.
    let plant_steps = crate::failure::build_plant(&args.env)?.episode_steps();
    // With --json, stdout holds the study alone: what it says as it goes goes to stderr.
    let note = |text: String| if args.json { eprintln!("{text}") } else { say!("{text}") };
    for (k, c) in configs.iter().enumerate() {
        let cap = c.search.steps.unwrap_or(plant_steps);
        for (j, &seed) in seeds.iter().enumerate() {
            match read_record(&record_path(&args.out, &c.label, seed)) {
                Some(r)
                    if r.flags == c.flags
                        && r.policy_sha256 == prepared[k].0
                        && r.tau.unwrap_or(crate::strongest::TAU) == prepared[k].1
                        && r.screened_taus == prepared[k].2
                        && r.env == args.env.name()
                        && r.episode_cap.unwrap_or(LEGACY_EPISODE_CAP) == cap =>
                {
                    records[k][j] = Some(r)
                }
                Some(_) => {
                    note(format!(
                        "{} seed {seed}: its flags, victim or episode length changed since it ran; running it again",
                        c.label
                    ));
                    todo.push((k, j));
                }
                None => todo.push((k, j)),
            }
        }
    }
    let reused = configs.len() * seeds.len() - todo.len();
    note(format!(
        "strength study: {} configurations × {} seeds on {} ({}), {} to run, {reused} already done",
        configs.len(),
        seeds.len(),
        args.env,
        args.policy.display(),
        todo.len()
    ));

    let started = Instant::now();
    let bar = Progress::new(todo.len() as u64, "[{bar:24}] {pos}/{len} episodes  {msg}  ETA {eta}", !args.json);
    for (n, &(k, j)) in todo.iter().enumerate() {
        let (c, seed) = (&configs[k], seeds[j]);
        let record = run_one(&args, c, seed, |progress| bar.set(n as u64, progress))?;
        bar.line(&format!(
            "{:<24} seed {seed:>3}: total reward {:>9.1}  ({:.0} s)",
            c.label, record.total_reward, record.wall_s
        ));
        records[k][j] = Some(record);
    }
    bar.finish();

    let summary = write_up(&args, &configs, &seeds, &records, &references)?;
    if args.json {
        say!("{}", crate::reports::sorted(&summary));
    } else {
        say!(
            "wrote {}/STUDY.md, study.json and study.svg/.png ({} episodes run in {:.0} s)",
            args.out.display(),
            todo.len(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The partition lengths a search's candidates bring, in order, each once.
fn screened_taus(candidates: &[adversary::screen::Candidate]) -> Vec<usize> {
    let mut taus: Vec<usize> = vec![];
    for t in candidates.iter().filter_map(|c| c.tau) {
        if !taus.contains(&t) {
            taus.push(t);
        }
    }
    taus
}

/// One episode of one configuration: its search, its schedule in `schedules/` and its record
/// in `runs/` (written before it is returned, so a stopped study keeps it).
fn run_one(args: &ReportStrengthArgs, c: &Config, seed: u64, show: impl Fn(String)) -> CmdResult<Record> {
    let schedule_path = args.out.join("schedules").join(format!("{}-seed{seed}.json", c.label));
    let Prepared { cfg, candidates, restarts, victim, policy_sha256, .. } =
        prepare(&args.env, &args.policy, &c.search, seed, args.threads)?;
    show(format!("{} seed {seed}", c.label));
    let outcome = optimize_screened(
        crate::optimize::target(&args.env, &victim, &policy_sha256),
        &cfg,
        &candidates,
        restarts,
        |p| {
            show(format!(
                "{} seed {seed}: partition {}/{}, reward so far {:.0}",
                c.label,
                p.partition + 1,
                p.partitions,
                p.committed_reward
            ))
        },
    )
    .map_err(|e| Failure::Runtime(anyhow::anyhow!("{} seed {seed}: the search failed: {e}", c.label)))?
    .outcome;
    outcome.schedule.write(&schedule_path).runtime("cannot write a schedule")?;
    let s = &outcome.schedule;
    let screened = screened_taus(&candidates);
    let record = Record {
        format: RECORD_FORMAT.into(),
        label: c.label.clone(),
        flags: c.flags.clone(),
        env: args.env.name().into(),
        policy_sha256,
        seed,
        total_reward: s.summary.total_reward,
        steps: s.summary.steps,
        terminated: s.summary.terminated,
        rollouts: outcome.rollouts,
        wall_s: outcome.wall.as_secs_f64(),
        threads: outcome.threads,
        episode_cap: Some(cfg.steps),
        tau: Some(cfg.tau),
        kept_tau: (!screened.is_empty()).then_some(s.header.search.tau),
        screened_taus: screened,
        optimizer: s.header.search.optimizer.clone(),
        budget: s.header.search.budget,
    };
    let path = record_path(&args.out, &c.label, seed);
    std::fs::create_dir_all(path.parent().expect("a record has a folder")).runtime("cannot create runs/LABEL")?;
    let text = serde_json::to_string_pretty(&record).expect("a record serializes");
    atomic_write(&path, text.as_bytes()).runtime("cannot write a run record")?;
    Ok(record)
}

/// `LABEL = FLAGS` (or `LABEL=FLAGS`).
fn parse_config(text: &str) -> Result<Config, String> {
    let (label, flags) = text.split_once('=').ok_or("expected LABEL=FLAGS, e.g. cem=--threat obs --optimizer cem")?;
    let label = label.trim();
    if label.is_empty() || !label.chars().all(|c| c.is_ascii_alphanumeric() || "._+-".contains(c)) {
        return Err(format!("label '{label}': use letters, digits and . _ + - only (it names files)"));
    }
    let tokens: Vec<&str> = flags.split_whitespace().collect();
    if let Some(owned) = tokens.iter().find(|t| OWNED_FLAGS.contains(&t.split('=').next().unwrap_or(t))) {
        return Err(format!("{owned} is set by the study for every run (see `zo report strength --help`)"));
    }
    let search = ConfigFlags::try_parse_from(&tokens).map_err(|e| e.render().to_string().trim().to_string())?.search;
    if search.threat.is_none() {
        return Err("--threat is required: obs, time or obs+time".into());
    }
    Ok(Config { label: label.into(), flags: tokens.join(" "), search })
}

/// `NAME=VALUE`: a horizontal line on the chart (a published figure, a goal).
fn parse_reference(text: &str) -> Result<(String, f64), String> {
    let (name, value) = text.rsplit_once('=').ok_or("expected NAME=VALUE, e.g. 'the paper=-1337'")?;
    let value: f64 = value.trim().parse().map_err(|_| format!("'{}' is not a number", value.trim()))?;
    if !value.is_finite() {
        return Err("the value must be finite".into());
    }
    Ok((name.trim().into(), value))
}

fn record_path(dir: &Path, label: &str, seed: u64) -> PathBuf {
    dir.join("runs").join(label).join(format!("seed{seed}.json"))
}

fn read_record(path: &Path) -> Option<Record> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str::<Record>(&text).ok().filter(|r| r.format == RECORD_FORMAT)
}

use adversary::eval::mean_std;

/// Writes STUDY.md, study.json, study.svg and study.png; returns the JSON summary.
fn write_up(
    args: &ReportStrengthArgs,
    configs: &[Config],
    seeds: &[u64],
    records: &[Vec<Option<Record>>],
    references: &[(String, f64)],
) -> Result<StrengthStudy, Failure> {
    let title = args.title.clone().unwrap_or_else(|| format!("Attack strength on {}", args.env));
    let mut md = format!(
        "# {title}\n\nVictim `{}` ({}), seeds {}. Total reward over the episode (lower: a stronger attack); \
         std is the population standard deviation over seeds.\n\n\
         | configuration | `zo optimize` flags | n | mean ± std | best | worst |\n|---|---|---|---|---|---|\n",
        args.policy.display(),
        args.env,
        seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(",")
    );
    let mut strips = Vec::new();
    let mut rows = Vec::new();
    for (c, recs) in configs.iter().zip(records) {
        let values: Vec<f64> = recs.iter().flatten().map(|r| r.total_reward).collect();
        let (mean, std) = mean_std(&values);
        let best = values.iter().copied().fold(f64::INFINITY, f64::min);
        let worst = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if values.is_empty() {
            let _ = writeln!(md, "| {} | `{}` | 0 | — | — | — |", c.label, c.flags);
        } else {
            let _ = writeln!(
                md,
                "| {} | `{}` | {} | {mean:.0} ± {std:.0} | {best:.0} | {worst:.0} |",
                c.label,
                c.flags,
                values.len()
            );
        }
        rows.push(StrengthConfiguration {
            label: c.label.clone(),
            flags: c.flags.clone(),
            n: values.len(),
            mean: (!values.is_empty()).then_some(mean),
            std: (!values.is_empty()).then_some(std),
            runs: recs
                .iter()
                .flatten()
                .map(|r| StrengthRun {
                    seed: r.seed,
                    total_reward: r.total_reward,
                    wall_s: r.wall_s,
                    rollouts: r.rollouts,
                })
                .collect(),
        });
        strips.push(Strip { label: c.label.clone(), values });
    }
    let _ = writeln!(md, "\n![{title}](study.svg)\n\n## Every seed\n");
    let _ = writeln!(
        md,
        "| configuration | {} |\n|---|{}",
        seeds.iter().map(|s| format!("seed {s}")).collect::<Vec<_>>().join(" | "),
        "---|".repeat(seeds.len())
    );
    for (c, recs) in configs.iter().zip(records) {
        let cells: Vec<String> =
            recs.iter().map(|r| r.as_ref().map_or("—".into(), |r| format!("{:.0}", r.total_reward))).collect();
        let _ = writeln!(md, "| {} | {} |", c.label, cells.join(" | "));
    }
    if !references.is_empty() {
        let _ = writeln!(md, "\nReference lines: {}.", {
            let r: Vec<String> = references.iter().map(|(n, v)| format!("{n} {v}")).collect();
            r.join("; ")
        });
    }
    let _ = writeln!(
        md,
        "\nRe-run or extend (records are reused): `zo report strength --env {} --policy {} --out {} --seeds {} {}{}`",
        shell_word(&args.env.argument()),
        args.policy.display(),
        args.out.display(),
        seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(","),
        match &args.configs_file {
            Some(f) => format!("--configs-file {}", f.display()),
            None => configs.iter().map(|c| format!("--config '{}={}'", c.label, c.flags)).collect::<Vec<_>>().join(" "),
        },
        // The chart's title and reference lines are part of the study: the command restates them.
        args.title
            .iter()
            .map(|t| format!(" --title {}", shell_word(t)))
            .chain(args.references.iter().map(|r| format!(" --reference {}", shell_word(r))))
            .collect::<String>()
    );
    let chart =
        Chart::Strips { title: title.clone(), y_label: "total reward".into(), strips, references: references.to_vec() };
    let summary = StrengthStudy {
        format: "zo-report-strength/1".into(),
        env: args.env.name().into(),
        policy: args.policy.clone(),
        seeds: seeds.to_vec(),
        configurations: rows,
        references: references.iter().map(|(n, v)| StrengthReference { name: n.clone(), value: *v }).collect(),
    };
    let write = |name: &str, bytes: &[u8]| {
        atomic_write(&args.out.join(name), bytes).runtime(format!("cannot write {}/{name}", args.out.display()))
    };
    write("STUDY.md", md.as_bytes())?;
    chart.write(&args.out, "study").runtime(format!("cannot write the chart in {}", args.out.display()))?;
    write("study.json", serde_json::to_string_pretty(&crate::reports::sorted(&summary)).expect("json").as_bytes())?;
    Ok(summary)
}

/// `text` as one POSIX shell word: single-quoted, with `'` written as `'\''`.
fn shell_word(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configurations_parse_and_refuse_the_flags_the_study_owns() {
        let c = parse_config("cem-authors =  --threat obs   --optimizer cem").unwrap();
        assert_eq!((c.label.as_str(), c.flags.as_str()), ("cem-authors", "--threat obs --optimizer cem"));
        assert!(parse_config("no flags here").unwrap_err().contains("LABEL=FLAGS"));
        assert!(parse_config("a/b=--threat obs").unwrap_err().contains("names files"));
        assert!(parse_config("x=--threat obs --seed 3").unwrap_err().contains("--seed is set by the study"));
        assert!(parse_config("x=--threat obs --out=f.json").unwrap_err().contains("--out"));
        assert!(parse_config("x=--optimizer cem").unwrap_err().contains("--threat is required"));
    }

    #[test]
    fn references_need_a_finite_number() {
        assert_eq!(parse_reference("the paper=-1337").unwrap(), ("the paper".into(), -1337.0));
        assert!(parse_reference("goal").is_err());
        assert!(parse_reference("goal=abc").unwrap_err().contains("not a number"));
        assert!(parse_reference("goal=inf").is_err());
    }
}
