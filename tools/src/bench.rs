//! `zo bench plant`: figures, never pass/fail.

use crate::output::say;
use plant_sim::EnvId;
use plant_sim::bench::bench_plant;
use serde_json::json;

use crate::cli::{BenchCommand, BenchPlantArgs, BenchPolicyArgs};
use crate::failure::{Classify, CmdResult, bad_input};

pub fn run(cmd: BenchCommand) -> CmdResult {
    match cmd {
        BenchCommand::Plant(args) => plant(args),
        BenchCommand::Policy(args) => policy(args),
    }
}

fn policy(args: BenchPolicyArgs) -> CmdResult {
    if args.blocks == 0 || args.reps == 0 {
        return bad_input("--blocks and --reps must be at least 1");
    }
    let rows = controller::bench::bench_policies(args.blocks, args.reps).runtime("policy benchmark failed")?;
    if args.json {
        say!("{}", json!({ "policy": rows }));
    } else {
        say!("{:<16} {:>16} {:>18} {:>22}", "network", "tract fwd µs", "evaluator fwd µs", "evaluator fwd+bwd µs");
        for r in &rows {
            say!(
                "{:<16} {:>16.3} {:>18.3} {:>22.3}",
                r.network,
                r.tract_forward_us,
                r.evaluator_forward_us,
                r.evaluator_forward_backward_us
            );
        }
    }
    Ok(())
}

fn plant(args: BenchPlantArgs) -> CmdResult {
    if args.blocks == 0 || args.steps_per_block == 0 {
        return bad_input("--blocks and --steps-per-block must be at least 1");
    }
    let envs = if args.env.is_empty() { EnvId::ALL.to_vec() } else { args.env.clone() };
    let mut rows = vec![];
    for env in envs {
        if !args.json {
            eprintln!("benchmarking {env} ({} blocks × {} steps)…", args.blocks, args.steps_per_block);
        }
        rows.push(bench_plant(env, args.blocks, args.steps_per_block).runtime(format!("benchmark of {env} failed"))?);
    }
    if args.json {
        say!("{}", json!({ "plant": rows, "mujoco": plant_sim::mujoco_version() }));
    } else {
        say!("{:<16} {:>12} {:>12} {:>10} {:>16}", "env", "steps/s", "raw steps/s", "overhead", "save+restore µs");
        for r in &rows {
            say!(
                "{:<16} {:>12.0} {:>12.0} {:>9.2}% {:>16.3}",
                r.env,
                r.steps_per_s,
                r.raw_steps_per_s,
                100.0 * r.overhead,
                r.snapshot_restore_us
            );
        }
    }
    Ok(())
}
