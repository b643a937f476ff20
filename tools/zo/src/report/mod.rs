//! `zo report paper`: the paper's evaluation (Tables I–III, the Fig 5 τ sweep, the Fig 6
//! traces) on its own victim networks, run episode by episode into a resumable record
//! and written up as Markdown, JSON and SVG.
//!
//! `paper` holds the paper's published tables, `runs` remembers the finished episodes,
//! `render` turns them into the report, `dubins` is the section V-F study, `strength` the
//! configurations × seeds study; `plan` is what a report covers, `run` runs its missing
//! episodes, `legacy` keeps the budget-200 record's configuration, `merge` joins shards;
//! this module is the command.

pub mod dubins;
mod legacy;
mod merge;
mod paper;
mod plan;
mod render;
mod run;
mod runs;
mod strength;

use crate::cli::{ReportPaperArgs, Shard};
use crate::failure::{CmdResult, bad_input};
use crate::output::say;
pub use dubins::dubins;
use legacy::*;
pub use merge::merge;
pub use paper::{Column, Network};
pub use plan::*;
use run::*;
pub use runs::Settings;
pub use strength::strength;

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
        let episodes = list
            .iter()
            .enumerate()
            .map(|(n, (j, seed, id))| crate::reports::PlannedEpisode {
                cost: episode_weight(plan, &jobs[*j]),
                id: id.clone(),
                index: n,
                row: jobs[*j].key.clone(),
                seed: *seed,
            })
            .collect();
        let report = crate::reports::ReportPlan {
            command: format!("zo {}", canonical_command(plan)),
            episodes,
            total_cost: total,
        };
        say!("{}", serde_json::to_string(&report).expect("a report serializes"));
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
