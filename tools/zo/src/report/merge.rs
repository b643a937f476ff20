//! `zo report merge`: shards of one report into one record.

use std::path::PathBuf;

use crate::cli::ReportMergeArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use crate::output::say;
use runs::{PlanRecord, Run, Runs, Settings};

use super::*;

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
