//! `zo bench plant`: figures, never pass/fail.

use crate::output::say;
use plant_sim::EnvId;
use plant_sim::bench::bench_plant;

use adversary::pgd::Pgd;
use adversary::search::{AttackConfig, TimePrior};
use controller::BundlePolicy;
use controller::bundle::Role;
use schedules::protocol::Protocol;

use crate::cli::{BenchAttackArgs, BenchCommand, BenchPlantArgs, BenchPolicyArgs};
use crate::failure::{Classify, CmdResult, bad_input, config_failure};
use crate::policy_io::{BUILTIN, load_bundle};

pub fn run(cmd: BenchCommand) -> CmdResult {
    match cmd {
        BenchCommand::Plant(args) => plant(args),
        BenchCommand::Policy(args) => policy(args),
        BenchCommand::Attack(args) => attack(args),
        BenchCommand::Realtime(args) => crate::bench_realtime::realtime(args),
        BenchCommand::FloorMember(args) => crate::bench_realtime::floor_member(args),
    }
}

fn attack(args: BenchAttackArgs) -> CmdResult {
    if args.partitions == 0 {
        return bad_input("--partitions must be at least 1");
    }
    let plant = crate::failure::build_plant(&args.env)?;
    let policy = args.policy.clone().unwrap_or_else(|| BUILTIN.into());
    let bundle = load_bundle(&policy, &plant, Role::Victim)?;
    let eps = crate::strongest::eps(None, &args.env, args.threat.perturbs_observation())?;
    // The search `zo optimize` runs by default, on one thread, for the given partitions of
    // the given τ (`--tau`, 20 unless given, whatever the victim's default).
    let strongest =
        crate::strongest::Search::strongest(Protocol::Design, &args.env, args.threat, eps, args.tau, args.budget)
            .for_victim(&args.env, bundle.is_recurrent(), true);
    let defaults = strongest.config(0, args.tau * args.partitions, 1);
    let cfg = AttackConfig {
        pgd: Pgd { mode: args.pgd, ..defaults.pgd },
        // The benchmark times the optimizer's own rollouts.
        prior: TimePrior::None,
        robust: (args.robust_draws > 0).then(|| adversary::robust::Robustness {
            replay: args.robust_replay,
            ..adversary::robust::Robustness::measured(args.robust_draws)
        }),
        ..defaults
    };
    cfg.validate().map_err(config_failure)?;
    if !args.json {
        eprintln!(
            "benchmarking {} ({} partitions × {} {} of τ = {}, one thread)…",
            args.env,
            args.partitions,
            args.budget,
            if args.robust_draws > 0 {
                format!("candidates of 1 + {} {} shadow rollouts", args.robust_draws, args.robust_replay)
            } else {
                "rollouts".into()
            },
            args.tau
        );
    }
    let r = adversary::bench::bench_attack(args.env, &BundlePolicy::new(&bundle), &bundle.sha256, &cfg)
        .runtime("attack benchmark failed")?;
    if args.json {
        let report = crate::reports::BenchAttackReport { attack: r, policy: policy.to_path_buf() };
        say!("{}", serde_json::to_string(&report).expect("a report serializes"));
    } else {
        let c = &r.per_rollout_us;
        let unit = if r.robust_draws > 0 { "candidate" } else { "rollout" };
        say!(
            "{} — {}, threat {}, {} {unit}s of {:.1} steps{}",
            r.env,
            policy.display(),
            r.threat,
            r.rollouts,
            r.steps_per_rollout,
            if r.robust_draws > 0 { format!(" (1 + {} shadow rollouts each)", r.robust_draws) } else { String::new() }
        );
        say!(
            "  per {unit} (µs): physics {:.0}, policy {:.0}, PGD {:.0}, optimizer {:.0}, restore {:.1}, other {:.0}",
            c.physics,
            c.policy,
            c.pgd,
            c.optimizer,
            c.restore,
            c.other
        );
        say!("  total {:.0} µs vs bare physics {:.0} µs: ratio {:.3}", c.total, r.bare_physics_us, r.ratio);
    }
    Ok(())
}

fn policy(args: BenchPolicyArgs) -> CmdResult {
    if args.blocks == 0 || args.reps == 0 {
        return bad_input("--blocks and --reps must be at least 1");
    }
    let rows = controller::bench::bench_policies(args.blocks, args.reps).runtime("policy benchmark failed")?;
    if args.json {
        say!("{}", serde_json::to_string(&crate::reports::BenchPolicyReport { policy: rows }).expect("serializes"));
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
    let envs: Vec<plant_sim::EnvRef> =
        if args.env.is_empty() { EnvId::MUJOCO.iter().map(|&e| e.into()).collect() } else { args.env.clone() };
    let mut rows = vec![];
    for env in envs {
        if !args.json {
            eprintln!("benchmarking {env} ({} blocks × {} steps)…", args.blocks, args.steps_per_block);
        }
        rows.push(bench_plant(&env, args.blocks, args.steps_per_block).runtime(format!("benchmark of {env} failed"))?);
    }
    if args.json {
        let report = crate::reports::BenchPlantReport { mujoco: plant_sim::mujoco_version().into(), plant: rows };
        say!("{}", serde_json::to_string(&report).expect("a report serializes"));
    } else {
        let w = rows.iter().map(|r| r.env.len()).max().unwrap_or(0).max(16);
        say!("{:<w$} {:>12} {:>12} {:>10} {:>16}", "env", "steps/s", "raw steps/s", "overhead", "save+restore µs");
        for r in &rows {
            say!(
                "{:<w$} {:>12.0} {:>12.0} {:>9.2}% {:>16.3}",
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
