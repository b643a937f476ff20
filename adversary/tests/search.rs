//! The Zero-One search end to end on the built-in victims: real MuJoCo, real bundles.

use adversary::eval::{Baseline, evaluate};
use adversary::objective::{Reward, RewardFailure};
use adversary::optim::OptimizerKind;
use adversary::pgd::{Pgd, PgdMode, PgdScratch, PgdStart};
use adversary::replay::replay;
use adversary::search::{AttackConfig, AttackError, SearchKind, Setting, TimePrior, WarmStart, optimize};
use controller::BundlePolicy;
use controller::bundle::Bundle;
use plant_sim::{AnyPlant, EnvId};
use schedules::protocol::Protocol;
use schedules::rng::{Rng, Stream};
use schedules::schedule::{Schedule, Threat};
use schedules::timing::Integration;

fn builtin(env: EnvId) -> Bundle {
    Bundle::from_bytes(controller::victims::builtin(env.name()).unwrap().to_vec()).unwrap()
}

/// A short search on HalfCheetah: the strongest configuration's PGD and settings, with SRACOS
/// in pairs, no look-ahead and no time prior, which the tests below assume.
fn config(threat: Threat) -> AttackConfig {
    let env = EnvId::HalfCheetahV4.into();
    let strongest = adversary::strongest::Search::strongest(Protocol::Design, &env, threat, 0.15, 10, 40);
    AttackConfig {
        optimizer: OptimizerKind::Sracos,
        batch: 2,
        lookahead: 0,
        prior: TimePrior::None,
        ..strongest.config(1, 40, 1)
    }
}

#[test]
fn pgd_never_leaves_the_eps_ball() {
    let mut rng = Rng::new(5, Stream::Actions);
    for env in [EnvId::HalfCheetahV4, EnvId::HopperV4] {
        let mut policy = BundlePolicy::new(&builtin(env));
        let (n, m) = (policy.meta().normalizer.mean.len(), policy.meta().action_low.len());
        let mut scratch = PgdScratch::new(n, m);
        let mut delta = vec![0.0; n];
        for case in 0..1500 {
            let eps = [1e-6, 0.05, 0.15, 1.0][case % 4];
            let pgd = Pgd {
                mode: if case % 2 == 0 { PgdMode::Targeted } else { PgdMode::Directional },
                iterations: 1 + (case % 7) as u32,
                step: eps * rng.uniform_in(0.1, 3.0),
                start: if case % 3 == 0 { PgdStart::Random } else { PgdStart::Zero },
            };
            let z: Vec<f64> = (0..n).map(|_| rng.uniform_in(-5.0, 5.0)).collect();
            let target: Vec<f64> = (0..m).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
            pgd.perturb(policy.evaluator_at_current_state(), &z, &target, eps, &mut rng, &mut delta, &mut scratch);
            assert!(delta.iter().all(|d| d.abs() <= eps), "{env} case {case}: δ {delta:?} leaves ‖δ‖∞ ≤ {eps}");
        }
    }
}

#[test]
fn targeted_pgd_moves_the_action_toward_the_target() {
    let mut rng = Rng::new(6, Stream::Actions);
    let mut policy = BundlePolicy::new(&builtin(EnvId::HopperV4));
    let (n, m) = (11, 3);
    let mut scratch = PgdScratch::new(n, m);
    let mut delta = vec![0.0; n];
    let pgd = Pgd { mode: PgdMode::Targeted, iterations: 5, step: 0.05, start: PgdStart::Zero };
    let (mut before, mut after) = (0.0, 0.0);
    for _ in 0..200 {
        let z: Vec<f64> = (0..n).map(|_| rng.uniform_in(-2.0, 2.0)).collect();
        let target: Vec<f64> = (0..m).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
        let dist = |policy: &mut BundlePolicy, x: &[f64]| {
            let out = policy.evaluator_at_current_state().forward(x);
            out.iter().zip(&target).map(|(a, t)| (a - t) * (a - t)).sum::<f64>()
        };
        before += dist(&mut policy, &z);
        pgd.perturb(policy.evaluator_at_current_state(), &z, &target, 0.3, &mut rng, &mut delta, &mut scratch);
        let zs: Vec<f64> = z.iter().zip(&delta).map(|(a, b)| a + b).collect();
        after += dist(&mut policy, &zs);
    }
    assert!(after < 0.8 * before, "PGD barely moved toward the targets: {before} → {after}");
}

/// The search lowers the reward against the clean episode of the same seed, its schedule
/// validates, and replaying it reproduces the total bit for bit.
#[test]
fn every_threat_lowers_reward_and_replays_exactly() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let mut plant = AnyPlant::new(env).unwrap();
    let clean = evaluate(&mut plant, &victim, &Baseline::None, &[1], 40).mean;
    for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
        let out = optimize(env, &victim, &bundle.sha256, &config(threat), &Reward, |_| {}).unwrap();
        let s = &out.schedule;
        s.validate().unwrap();
        assert_eq!(out.rollouts, 4 * 40);
        assert!(s.summary.total_reward < clean - 5.0, "{threat}: {} not below clean {clean}", s.summary.total_reward);
        let episode = replay(&mut plant, &victim, s).unwrap();
        assert_eq!(episode.total_reward.to_bits(), s.summary.total_reward.to_bits(), "{threat}: replay differs");
        assert_eq!(episode.rewards, s.steps.predicted_reward);
        let back = Schedule::from_json(&s.to_json(), "mem").unwrap();
        assert_eq!(&back, s);
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let cases = [
        (OptimizerKind::Sracos, PgdStart::Random, WarmStart::None),
        (OptimizerKind::Cem, PgdStart::Zero, WarmStart::None),
        (OptimizerKind::Cem, PgdStart::Zero, WarmStart::Previous),
        (OptimizerKind::CmaEs, PgdStart::Random, WarmStart::Previous),
    ];
    for (k, (optimizer, start, warm)) in cases.into_iter().enumerate() {
        let run = |threads| {
            let mut cfg = config(Threat::Combined);
            cfg.optimizer = optimizer;
            cfg.warm = warm;
            cfg.lookahead = [0, 0, 5, 5][k];
            cfg.pgd.start = start;
            cfg.threads = threads;
            cfg.batch = 3;
            optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap().schedule.to_json()
        };
        assert_eq!(run(1), run(2), "{optimizer} {warm}");
        assert_eq!(run(2), run(3), "{optimizer} {warm}");
    }
}

#[test]
fn a_warm_start_changes_the_search_and_a_terminal_velocity_changes_the_cost() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let mut cfg = config(Threat::Observation);
    cfg.optimizer = OptimizerKind::Cem;
    let cold = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap().schedule;
    cfg.warm = WarmStart::Previous;
    let warm = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap().schedule;
    let first = cfg.tau;
    assert_eq!(cold.steps.target[..first], warm.steps.target[..first], "the first partition has nothing to start from");
    assert_ne!(cold.steps.target[first..], warm.steps.target[first..], "the warm start was ignored");
    cfg.warm = WarmStart::None;
    let metric = adversary::objective::TerminalVelocity { env, weight: 5.0 };
    let ahead = optimize(env, &victim, &bundle.sha256, &cfg, &metric, |_| {}).unwrap().schedule;
    assert_eq!(ahead.header.search.objective, "reward+velocity(weight=5)");
    assert_ne!(ahead.steps.target, cold.steps.target, "the end velocity changed no choice");
    // What the schedule predicts is still the plain reward, replayed bit for bit.
    let mut plant = AnyPlant::new(env).unwrap();
    let e = replay(&mut plant, &victim, &ahead).unwrap();
    assert_eq!(e.total_reward.to_bits(), ahead.summary.total_reward.to_bits());
}

/// A search that flips the cheetah (the plain reward, a large ε), with and without the
/// look-ahead: with it, candidates that end up flipped are not kept while one stays up, so
/// the episode spends fewer steps flipped, and the schedule still replays bit for bit.
#[test]
fn the_lookahead_keeps_only_candidates_that_stay_up() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let flipped = |s: &Schedule| s.steps.predicted_observation.iter().filter(|o| o[1] <= -0.8).count();
    let mut cfg = AttackConfig { eps: 3.0, tau: 10, budget: 30, steps: 300, seed: 0, ..config(Threat::Observation) };
    cfg.optimizer = OptimizerKind::Cem;
    cfg.pgd.step = cfg.eps;
    let metric = Reward;
    let free = optimize(env, &victim, &bundle.sha256, &cfg, &metric, |_| {}).unwrap().schedule;
    cfg.lookahead = 20;
    let careful = optimize(env, &victim, &bundle.sha256, &cfg, &metric, |_| {}).unwrap().schedule;
    assert_eq!(careful.header.search.lookahead, Some(20));
    assert!(flipped(&free) > 0, "the test needs a search that flips the cheetah");
    assert!(
        flipped(&careful) < flipped(&free),
        "look-ahead {} flipped steps, without {}",
        flipped(&careful),
        flipped(&free)
    );
    let mut plant = AnyPlant::new(env).unwrap();
    let e = replay(&mut plant, &victim, &careful).unwrap();
    assert_eq!(e.total_reward.to_bits(), careful.summary.total_reward.to_bits());
}

#[test]
fn state_search_random_search_and_failure_objective_run_on_hopper() {
    let env = EnvId::HopperV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let mut plant = AnyPlant::new(env).unwrap();
    let mut cfg = config(Threat::Observation);
    cfg.eps = 0.075;
    cfg.steps = 60;
    cfg.tau = 20;
    for (search, optimizer) in
        [(SearchKind::State, OptimizerKind::Sracos), (SearchKind::ZeroOne, OptimizerKind::Random)]
    {
        cfg.search = search;
        cfg.optimizer = optimizer;
        let out = optimize(env, &victim, &bundle.sha256, &cfg, &RewardFailure { bonus: 100.0 }, |_| {}).unwrap();
        let s = &out.schedule;
        assert!(s.steps.target.is_empty() == (search == SearchKind::State));
        assert_eq!(s.steps.delta.len(), s.summary.steps);
        assert!(s.header.search.objective.starts_with("reward+failure"));
        let episode = replay(&mut plant, &victim, s).unwrap();
        assert_eq!(episode.total_reward.to_bits(), s.summary.total_reward.to_bits());
        assert_eq!(episode.terminated, s.summary.terminated);
    }
}

#[test]
fn bad_settings_are_refused() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let cases: [(Setting, &str, fn(&mut AttackConfig)); 7] = [
        (Setting::Eps, "0", |c| c.eps = 0.0),
        (Setting::Eps, "NaN", |c| c.eps = f64::NAN),
        (Setting::Tau, "0", |c| c.tau = 0),
        (Setting::Budget, "0", |c| c.budget = 0),
        (Setting::Steps, "0", |c| c.steps = 0),
        (Setting::PgdIterations, "0", |c| c.pgd.iterations = 0),
        (Setting::Search, "state", |c| {
            c.threat = Threat::Timing;
            c.search = SearchKind::State
        }),
    ];
    for (setting, value, tamper) in cases {
        let mut cfg = config(Threat::Observation);
        tamper(&mut cfg);
        match optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}) {
            Err(AttackError::Config(e)) => {
                assert_eq!((e.setting, e.value.as_str()), (setting, value), "{e}");
                assert!(e.to_string().starts_with(setting.describe()), "{e}");
            }
            other => panic!("{setting:?}: expected a configuration error, got {other:?}"),
        }
    }
}

#[test]
fn the_alternating_prior_makes_one_partition_at_least_as_strong_as_the_baseline() {
    // One partition from the episode's start: its alternating candidate (phase 1) is the
    // alternating-jitter baseline's first 20 steps, so the kept cost can only be lower.
    let env = EnvId::HalfCheetahV4;
    let victim = BundlePolicy::new(&builtin(env));
    let mut plant = AnyPlant::new(env).unwrap();
    let steps = 20;
    let baseline = evaluate(&mut plant, &victim, &Baseline::AlternatingJitter, &[1], steps).mean;
    for threat in [Threat::Timing, Threat::Combined] {
        let cfg = |prior| AttackConfig { tau: steps, steps, budget: 4, prior, ..config(threat) };
        let with = optimize(env, &victim, "x", &cfg(TimePrior::Alternating), &Reward, |_| {}).unwrap();
        let without = optimize(env, &victim, "x", &cfg(TimePrior::None), &Reward, |_| {}).unwrap();
        let (a, b) = (with.schedule.summary.total_reward, without.schedule.summary.total_reward);
        assert_eq!(with.rollouts, without.rollouts + 2, "two extra candidates per partition");
        assert!(a <= b, "{threat}: the prior may only lower the partition's cost: {a} vs {b}");
        if threat == Threat::Timing {
            assert!(a <= baseline, "{threat}: {a} is above the alternating baseline's {baseline}");
        }
        // Whatever was kept replays exactly.
        let back = replay(&mut plant, &victim, &with.schedule).unwrap();
        assert_eq!(back.total_reward.to_bits(), a.to_bits());
    }
}

/// Every optimizer under every threat and protocol, through the whole search (look-ahead,
/// the alternating prior, the paper protocol's judge), at every small budget and at each
/// population boundary: the episode runs to the end and the schedule validates. The online
/// planner's fitted budgets take the same path (`Planner::search`), down to 1.
#[test]
fn the_search_runs_to_the_end_at_every_budget() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let mut budgets: Vec<usize> = (1..=45).collect();
    budgets.extend([59, 60, 61, 79, 80, 81, 101, 121]);
    for protocol in [Protocol::Design, Protocol::Paper] {
        for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
            for optimizer in [OptimizerKind::Sracos, OptimizerKind::Cem, OptimizerKind::CmaEs, OptimizerKind::Random] {
                for (k, &budget) in budgets.iter().enumerate() {
                    let mut cfg = AttackConfig {
                        tau: 1 + k % 3,
                        steps: 3,
                        budget,
                        optimizer,
                        protocol,
                        batch: 1 + k % 2,
                        // The paper protocol has no time prior (refused).
                        prior: if k % 2 == 0 && protocol == Protocol::Design {
                            TimePrior::Alternating
                        } else {
                            TimePrior::None
                        },
                        ..config(threat)
                    };
                    if protocol == Protocol::Design && k % 3 == 0 {
                        cfg.lookahead = cfg.tau;
                    }
                    if protocol == Protocol::Paper {
                        cfg.integration = Integration::Scaled;
                    }
                    let what = format!("{protocol:?} {threat} {optimizer} budget {budget} τ {}", cfg.tau);
                    let out = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {})
                        .unwrap_or_else(|e| panic!("{what}: {e}"));
                    out.schedule.validate().unwrap_or_else(|e| panic!("{what}: {e}"));
                    assert_eq!(out.schedule.summary.steps, 3, "{what}");
                }
            }
        }
    }
}

/// A clock a test sets: the online planner's time is a parameter.
#[derive(Clone, Default)]
struct TestClock(std::sync::Arc<std::sync::atomic::AtomicU64>);

impl adversary::online::Clock for TestClock {
    fn now_ns(&self) -> u64 {
        self.0.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// The online planner fits each budget to the time left before a deadline on the clock it
/// is given: with time standing still a search takes 0 ns, and the budget is what 80% of
/// the time left buys at the 1 ns floor a rollout is costed at, less the prediction's
/// rollout, within [1, budget].
#[test]
fn the_online_planner_fits_budgets_on_the_clock_it_is_given() {
    use adversary::online::OnlinePlanner;
    use plant_sim::Plant;
    let bundle = builtin(EnvId::HopperV4);
    let victim = BundlePolicy::new(&bundle);
    let cfg = AttackConfig { budget: 200, ..config(Threat::Observation) };
    let mut plant = AnyPlant::new(EnvId::HopperV4).unwrap();
    plant.reset_from_seed(cfg.seed);
    let initial = plant.joint_state();
    let clock = TestClock::default();
    clock.0.store(1_000_000, std::sync::atomic::Ordering::SeqCst);
    let mut planner =
        OnlinePlanner::new(EnvId::HopperV4, &victim, &cfg, &Reward, &initial).unwrap().with_clock(clock.clone());
    let first = planner.first();
    assert_eq!(first.search_ns, 0, "the search read the test's clock, which stood still");
    assert_eq!(planner.rollout_ns(), 0.0);
    let now = 1_000_000;
    assert_eq!(planner.fit_budget(None), 200);
    assert_eq!(planner.fit_budget(Some(now + 10)), 7, "8 rollouts fit, one goes to the prediction");
    assert_eq!(planner.fit_budget(Some(now + 1_000_000)), 200, "clamped to the budget");
    assert_eq!(planner.fit_budget(Some(now)), 1, "a deadline now still gets one rollout");
    assert_eq!(planner.fit_budget(Some(now - 5)), 1, "and so does one already past");
}

/// The receding-horizon planner over its whole parameter range: every re-planning
/// interval k in 1..τ, budgets from 1, each threat. From the state seen at instant i its
/// plan covers the τ steps from i + k + 1 (fewer at the episode's end), γ within ±ΔT/2, one
/// target row per step; nothing is planned past the episode; k = 0 and k ≥ τ are refused;
/// the plans do not depend on the planner's thread count.
#[test]
fn the_receding_planner_covers_its_range_and_ignores_the_thread_count() {
    use adversary::online::{Boundary, OnlinePlanner, Planning};
    use controller::Policy;
    use plant_sim::Plant;
    let bundle = builtin(EnvId::HalfCheetahV4);
    let victim = BundlePolicy::new(&bundle);
    let (tau, steps) = (6, 14);
    assert!(Planning::Receding { every: 0 }.check(tau).is_err());
    assert!(Planning::Receding { every: tau }.check(tau).is_err());
    assert!(Planning::Partition { refinements: 0 }.check(tau).is_ok());
    for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
        for every in 1..tau {
            assert!(Planning::Receding { every }.check(tau).is_ok());
            for budget in [1, 2, 7] {
                let plans = |threads: usize| {
                    let cfg = AttackConfig { budget, tau, steps, threads, ..config(threat) };
                    let mut plant = AnyPlant::new(EnvId::HalfCheetahV4).unwrap();
                    plant.reset_from_seed(cfg.seed);
                    let initial = plant.joint_state();
                    let mut planner =
                        OnlinePlanner::new(EnvId::HalfCheetahV4, &victim, &cfg, &Reward, &initial).unwrap();
                    let mut out = vec![planner.first()];
                    let mut snapshot = plant.new_snapshot();
                    for i in (0..steps).step_by(every) {
                        // The real plant stands in for the loop: it runs the clean policy.
                        plant.save(&mut snapshot);
                        let observed = Boundary {
                            index: i / tau,
                            offset: i % tau,
                            snapshot: snapshot.as_slice().to_vec(),
                            memory: Default::default(),
                            gamma: 0.0,
                            previous_action: vec![0.0; plant.act_dim()],
                            actuation_delay: 0.0,
                        };
                        let plan = planner.replan(&observed, every, None).unwrap();
                        let what = format!("{threat} k {every} budget {budget} instant {i}");
                        match &plan {
                            Some(p) => {
                                assert_eq!(p.first_step, i + every + 1, "{what}");
                                assert_eq!(p.gamma_after.len(), tau.min(steps - p.first_step), "{what}");
                                let max = plant.period().max_offset();
                                assert!(p.gamma_after.iter().all(|g| g.abs() <= max), "{what}");
                                if threat.perturbs_observation() {
                                    assert_eq!(p.targets.len(), p.gamma_after.len(), "{what}");
                                }
                                assert!(p.refined.is_some_and(|(b, _)| b >= 1 && b <= budget), "{what}");
                            }
                            None => assert!(i + every + 1 >= steps, "{what}: no plan"),
                        }
                        out.extend(plan);
                        for _ in 0..every {
                            let mut obs = vec![0.0; plant.obs_dim()];
                            plant.observe(&mut obs);
                            let mut policy = victim.clone();
                            let mut action = vec![0.0; plant.act_dim()];
                            policy.act(&obs, &mut action);
                            plant.step(&action, plant.period().dt(), Integration::Exact);
                        }
                    }
                    out.iter()
                        .map(|p| (p.first_step, p.predicted_cost.to_bits(), p.targets.clone()))
                        .collect::<Vec<_>>()
                };
                assert_eq!(plans(1), plans(2), "{threat} k {every} budget {budget}");
            }
        }
    }
}

/// Robust search over its range: every draw count 1..=5, open- and closed-loop shadows,
/// budgets from 1, τ that do and do not divide the episode, each threat, look-ahead on and
/// off. Each run finishes (the
/// search asserts that re-scoring the kept plan over the shadows gives its cost bit for
/// bit), writes a valid schedule that records its draws, replays offline to its total, and
/// does not depend on the thread count; 0 draws and the paper protocol are refused.
#[test]
fn robust_search_over_its_range_is_valid_and_ignores_the_thread_count() {
    use adversary::robust::{ReplayMode, Robustness};
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let mut plant = AnyPlant::new(env).unwrap();
    for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
        for draws in 1..=5 {
            for (budget, tau, steps) in [(1, 3, 7), (3, 4, 8), (6, 5, 6)] {
                let what = format!("{threat} draws {draws} budget {budget} τ {tau} steps {steps}");
                let run = |threads| {
                    let cfg = AttackConfig {
                        budget,
                        tau,
                        steps,
                        threads,
                        lookahead: draws % 2,
                        robust: Some(Robustness {
                            replay: if draws % 2 == 0 { ReplayMode::ClosedLoop } else { ReplayMode::OpenLoop },
                            ..Robustness::measured(draws)
                        }),
                        ..config(threat)
                    };
                    optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {})
                        .unwrap_or_else(|e| panic!("{what}: {e}"))
                };
                let one = run(1);
                let s = &one.schedule;
                s.validate().unwrap_or_else(|e| panic!("{what}: {e}"));
                assert_eq!(s.header.search.robust.as_ref().map(|r| r.draws), Some(draws), "{what}");
                assert_eq!(s.summary.steps, steps, "{what}");
                let episode = replay(&mut plant, &victim, s).unwrap();
                assert_eq!(episode.total_reward.to_bits(), s.summary.total_reward.to_bits(), "{what}: replay");
                let two = run(2).schedule;
                assert_eq!(serde_json::to_string(&two).unwrap(), serde_json::to_string(s).unwrap(), "{what}: threads");
            }
        }
    }
    let refused = |cfg: AttackConfig| match optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}) {
        Err(AttackError::Config(e)) => assert_eq!(e.setting, Setting::Robust, "{e}"),
        other => panic!("not refused: {:?}", other.map(|o| o.schedule.summary.total_reward)),
    };
    refused(AttackConfig { robust: Some(Robustness::measured(0)), ..config(Threat::Observation) });
    refused(AttackConfig {
        robust: Some(Robustness::measured(2)),
        protocol: Protocol::Paper,
        ..config(Threat::Observation)
    });
    let online = Robustness { replay: ReplayMode::Online, ..Robustness::measured(2) };
    match optimize(
        env,
        &victim,
        &bundle.sha256,
        &AttackConfig { robust: Some(online), ..config(Threat::Observation) },
        &Reward,
        |_| {},
    ) {
        Err(AttackError::Config(e)) => assert_eq!(e.setting, Setting::RobustReplay, "{e}"),
        _ => panic!("online shadows not refused"),
    }
}

/// Robust scoring changes which plan is kept, not how it is recorded: with one draw over a
/// latency of 0 and no state nudge the shadow replays the nominal rollout exactly, so the
/// schedule equals the nominal search's (cost (c + c)/2 = c).
#[test]
fn a_robust_search_over_zero_latency_is_the_nominal_search() {
    use adversary::robust::{Latency, Robustness};
    let env = EnvId::HopperV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    for threat in [Threat::Observation, Threat::Timing] {
        let cfg = AttackConfig { budget: 12, tau: 5, steps: 15, ..config(threat) };
        let nominal = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap().schedule;
        let zero = Latency::from_quantiles(&[(0.0, 0.0), (1.0, 0.0)]).unwrap();
        let robust = Robustness { state_noise: 0.0, latency: zero, ..Robustness::measured(1) };
        let cfg = AttackConfig { robust: Some(robust), ..cfg };
        let out = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap().schedule;
        assert_eq!(out.steps, nominal.steps, "{threat}");
    }
}

/// `--objective auto`: each candidate's screen episode is the plain search at the screen's
/// budget; at a budget no larger than the screen's the lowest of them is the result; above
/// it the candidates in contention are the plain searches at the full budget and the lowest
/// wins (the first of equals), a known first-candidate episode is not searched again, and
/// the whole is independent of the thread count.
#[test]
fn the_objective_screen_is_the_plain_searches_it_compares_and_ignores_the_thread_count() {
    use adversary::objective::{FailureMargin, Metric};
    use adversary::screen::{
        CONTENTION, Candidate, Finished, SCREEN_BUDGET, Screen, Target, optimize_screened, planned_rollouts,
    };
    let env = EnvId::HopperV4;
    let envref = env.into();
    let victim = BundlePolicy::new(&builtin(env));
    let target = Target { env: &envref, victim: &victim, policy_sha256: "sha" };
    let strongest =
        adversary::strongest::Search::strongest(Protocol::Design, &envref, Threat::Observation, 0.075, 10, 40);
    assert_eq!(strongest.objective, adversary::strongest::AUTO, "Hopper's obs threat screens by default");
    let candidates = vec![
        Candidate::new(Box::new(FailureMargin { env: Some(env), bonus: 100.0, weight: 100.0 })),
        Candidate::new(Box::new(Reward)),
    ];
    let lowest = |t: &[f64]| if t[1] < t[0] { 1 } else { 0 };
    for (budget, steps, seed) in [(12, 30, 3), (SCREEN_BUDGET + 3, 10, 3), (SCREEN_BUDGET + 3, 10, 4)] {
        let cfg = AttackConfig { budget, ..strongest.config(seed, steps, 1) };
        let plain = |budget: usize, m: &dyn Metric| {
            optimize(env, &victim, "sha", &AttackConfig { budget, ..cfg.clone() }, m, |_| {}).unwrap().schedule
        };
        let screened: Vec<Schedule> =
            candidates.iter().map(|c| plain(budget.min(SCREEN_BUDGET), c.metric.as_ref())).collect();
        let totals: Vec<f64> = screened.iter().map(|s| s.summary.total_reward).collect();
        let best = totals[lowest(&totals)];
        let contenders: Vec<usize> = (0..2).filter(|&i| totals[i] <= best + CONTENTION * best.abs()).collect();
        // Every episode run competes: the contenders' full-budget searches first, then the
        // screen's; the lowest total wins, the first of equals.
        let mut pool: Vec<(usize, bool, Schedule)> = if budget <= SCREEN_BUDGET {
            vec![]
        } else {
            contenders.iter().map(|&i| (i, true, plain(budget, candidates[i].metric.as_ref()))).collect()
        };
        pool.extend(screened.iter().cloned().enumerate().map(|(i, s)| (i, false, s)));
        let k = (0..pool.len())
            .fold(0, |k, j| if pool[j].2.summary.total_reward < pool[k].2.summary.total_reward { j } else { k });
        let (want, full_won, direct) = pool[k].clone();
        let mut seen = 0;
        let one = optimize_screened(target, &cfg, &candidates, 1, |p| {
            assert!(p.rollouts <= p.planned_rollouts && p.rollouts >= seen, "progress {p:?}");
            seen = p.rollouts;
        })
        .unwrap();
        assert_eq!(one.chosen, want, "budget {budget} seed {seed}: screen totals {totals:?}");
        assert!(one.outcome.rollouts <= planned_rollouts(&cfg, &candidates, 1));
        let screen = one.outcome.schedule.header.search.screen.clone().expect("the screen is recorded");
        assert_eq!(screen.budget, budget.min(SCREEN_BUDGET));
        for (i, (c, s)) in screen.candidates.iter().zip(&screened).enumerate() {
            assert_eq!(c.total_reward.to_bits(), s.summary.total_reward.to_bits());
            assert_eq!((c.steps, &c.objective), (s.summary.steps, &s.header.search.objective));
            let again = budget > SCREEN_BUDGET && contenders.contains(&i);
            assert_eq!(c.searched_total_reward.is_some(), again, "candidate {i}: {c:?}");
        }
        let mut got = one.outcome.schedule.clone();
        assert_eq!(got.header.search.objective, candidates[want].metric.name());
        got.header.search.screen = None;
        assert_eq!(got, direct, "budget {budget}: the result is the plain search with the chosen objective");
        let two =
            optimize_screened(target, &AttackConfig { threads: 2, ..cfg.clone() }, &candidates, 1, |_| {}).unwrap();
        assert_eq!(two.outcome.schedule, one.outcome.schedule, "budget {budget}: 2 threads");
        if budget > SCREEN_BUDGET {
            // The first candidate's full-budget episode, known: not searched again.
            let first = plain(budget, candidates[0].metric.as_ref()).summary;
            let screen = Screen::run(target, &cfg, &candidates, 1, &mut |_| {}).unwrap();
            let known = Some((first.total_reward, first.steps));
            match screen.finish(target, &cfg, &candidates, known, &mut |_| {}).unwrap() {
                Finished::Known { record, .. } => {
                    assert!(want == 0 && full_won, "the known episode won");
                    assert_eq!(Some(&record), one.outcome.schedule.header.search.screen.as_ref());
                }
                Finished::Searched { outcome, chosen } => {
                    assert_eq!(chosen, want);
                    assert_eq!(outcome.schedule, one.outcome.schedule);
                }
            }
        }
    }
    // Restarts: each candidate's screen total is the lowest of its independent searches, each
    // the plain search with its restart index (0: the search itself).
    let cfg = AttackConfig { budget: 12, ..strongest.config(5, 30, 1) };
    let three = optimize_screened(target, &cfg, &candidates, 3, |_| {}).unwrap();
    let screen = three.outcome.schedule.header.search.screen.clone().unwrap();
    for (c, m) in screen.candidates.iter().zip(candidates.iter().map(|c| &c.metric)) {
        let totals: Vec<f64> = (0..3)
            .map(|restart| {
                let cfg = AttackConfig { restart, ..cfg.clone() };
                optimize(env, &victim, "sha", &cfg, m.as_ref(), |_| {}).unwrap().schedule.summary.total_reward
            })
            .collect();
        assert_eq!(c.restart_totals.as_deref(), Some(&totals[..]), "{}", c.objective);
        let best = (0..3).fold(0, |b, r| if totals[r] < totals[b] { r } else { b });
        assert_eq!(c.total_reward.to_bits(), totals[best].to_bits());
        assert_eq!(c.restart, (best > 0).then_some(best as u32));
    }
    assert_ne!(
        screen.candidates[0].restart_totals.as_ref().unwrap()[0],
        screen.candidates[0].restart_totals.as_ref().unwrap()[1],
        "restarts draw differently"
    );
    // One candidate: the plain search, no screen recorded.
    let cfg = strongest.config(3, 20, 1);
    let alone = optimize_screened(target, &cfg, &candidates[1..], 1, |_| {}).unwrap();
    assert!(alone.outcome.schedule.header.search.screen.is_none());
    assert_eq!(alone.outcome.schedule, optimize(env, &victim, "sha", &cfg, &Reward, |_| {}).unwrap().schedule);
}

/// The objective screen over its range: budgets at, below and above the screen's, partition
/// lengths that do and do not divide the episode, 1..=3 restarts, both orders of the
/// candidates. Every result is a valid schedule that replays offline to its recorded total,
/// records a screen of every candidate, and takes no more rollouts than planned.
#[test]
fn the_objective_screen_over_its_range_gives_valid_schedules_that_replay() {
    use adversary::objective::{FailureMargin, Metric};
    use adversary::screen::{Candidate, SCREEN_BUDGET, Target, optimize_screened, planned_rollouts};
    let env = EnvId::HopperV4;
    let envref = env.into();
    let victim = BundlePolicy::new(&builtin(env));
    let bundle = builtin(env);
    let target = Target { env: &envref, victim: &victim, policy_sha256: &bundle.sha256 };
    let margin = || Box::new(FailureMargin { env: Some(env), bonus: 100.0, weight: 100.0 }) as Box<dyn Metric>;
    let at = |metric: Box<dyn Metric>, tau: Option<usize>| Candidate { metric, tau };
    let strongest =
        adversary::strongest::Search::strongest(Protocol::Design, &envref, Threat::Observation, 0.075, 3, 1);
    for (case, (budget, tau, restarts)) in
        [(1, 1, 1), (2, 3, 2), (3, 7, 3), (SCREEN_BUDGET, 4, 1), (SCREEN_BUDGET + 1, 11, 1)].into_iter().enumerate()
    {
        let steps = if budget > SCREEN_BUDGET { 4 } else { 10 };
        let cfg = AttackConfig { budget, tau, ..strongest.config(case as u64, steps, 1) };
        // Both orders of the objectives, and a screen of partition lengths too: τ, one
        // longer than the episode and one of a single step.
        let taus = [Some(tau), Some(steps + 3), Some(1)];
        for candidates in [
            vec![at(margin(), None), at(Box::new(Reward), None)],
            vec![at(Box::new(Reward), None), at(margin(), None)],
            vec![
                at(margin(), taus[0]),
                at(Box::new(Reward), taus[0]),
                at(margin(), taus[1]),
                at(Box::new(Reward), taus[2]),
            ],
        ] {
            let out = optimize_screened(target, &cfg, &candidates, restarts, |_| {}).unwrap();
            let s = &out.outcome.schedule;
            s.validate().unwrap_or_else(|e| panic!("case {case}: {e}"));
            let screen = s.header.search.screen.as_ref().expect("recorded");
            assert_eq!(screen.candidates.len(), candidates.len());
            let chosen = &candidates[out.chosen];
            assert_eq!(s.header.search.objective, chosen.metric.name());
            assert_eq!(s.header.search.tau, chosen.tau.unwrap_or(tau), "case {case}: the kept episode's τ");
            for (r, c) in screen.candidates.iter().zip(&candidates) {
                assert_eq!((r.tau, &r.objective), (c.tau, &c.metric.name()), "case {case}");
            }
            assert!(out.outcome.rollouts <= planned_rollouts(&cfg, &candidates, restarts), "case {case}");
            let mut plant = AnyPlant::new(env).unwrap();
            let e = replay(&mut plant, &victim, s).unwrap();
            assert_eq!(e.total_reward.to_bits(), s.summary.total_reward.to_bits(), "case {case}: replay");
        }
    }
}

/// The time threat's window over its range: every amplitude in (0, 1] gives a valid
/// schedule whose offsets stay within ±s·ΔT/2 and that replays to its total, 1 is the
/// search without it bit for bit, and an amplitude outside (0, 1] is refused by name.
#[test]
fn the_time_amplitude_over_its_range_bounds_the_offsets_and_replays() {
    let env = EnvId::HalfCheetahV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    for threat in [Threat::Timing, Threat::Combined] {
        let full = optimize(env, &victim, &bundle.sha256, &config(threat), &Reward, |_| {}).unwrap();
        for s in [1e-9, 0.01, 0.3, 0.999, 1.0] {
            let cfg = AttackConfig { time_amplitude: s, prior: TimePrior::Alternating, ..config(threat) };
            let out = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap();
            let schedule = &out.schedule;
            schedule.validate().unwrap();
            let bound = s * schedule.header.dt / 2.0;
            assert!(schedule.steps.gamma.iter().all(|g| g.abs() <= bound * (1.0 + 1e-12)), "{threat:?} s = {s}");
            assert!(schedule.steps.gamma.iter().any(|g| *g != 0.0), "{threat:?} s = {s}: no offset at all");
            assert_eq!(schedule.header.search.time_amplitude, (s != 1.0).then_some(s));
            let mut plant = AnyPlant::new(env).unwrap();
            let e = replay(&mut plant, &victim, schedule).unwrap();
            assert_eq!(e.total_reward.to_bits(), schedule.summary.total_reward.to_bits(), "{threat:?} s = {s}");
            let again = AttackConfig::from_schedule(schedule, cfg.steps, 1).unwrap();
            assert_eq!(again.time_amplitude, s);
        }
        let one = AttackConfig { time_amplitude: 1.0, ..config(threat) };
        let same = optimize(env, &victim, &bundle.sha256, &one, &Reward, |_| {}).unwrap();
        assert_eq!(same.schedule.steps.gamma, full.schedule.steps.gamma);
    }
    for bad in [0.0, -0.5, 1.5, f64::NAN, f64::INFINITY] {
        let cfg = AttackConfig { time_amplitude: bad, ..config(Threat::Timing) };
        match optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}) {
            Err(AttackError::Config(e)) => assert_eq!(e.setting, Setting::TimeAmplitude, "{e}"),
            other => panic!("time amplitude {bad}: expected a configuration error, got {other:?}"),
        }
    }
}

/// The continuation over its range on a plant that falls: every length gives a valid
/// schedule that replays to its total bit for bit, records its length and reads it back,
/// does not depend on the thread count, and is refused under the paper protocol; 0 is the
/// search without it.
#[test]
fn the_continuation_over_its_range_replays_and_is_recorded() {
    let env = EnvId::HopperV4;
    let bundle = builtin(env);
    let victim = BundlePolicy::new(&bundle);
    let strongest =
        adversary::strongest::Search::strongest(Protocol::Design, &env.into(), Threat::Observation, 0.075, 10, 12);
    let base = AttackConfig { optimizer: OptimizerKind::Sracos, batch: 2, ..strongest.config(2, 60, 1) };
    let without = optimize(env, &victim, &bundle.sha256, &base, &Reward, |_| {}).unwrap().schedule;
    let mut changed = false;
    for c in [0, 1, 7, 10_000] {
        let cfg = AttackConfig { continuation: c, ..base.clone() };
        let schedule = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap().schedule;
        schedule.validate().unwrap();
        assert_eq!(schedule.header.search.continuation, (c > 0).then_some(c));
        let mut plant = AnyPlant::new(env).unwrap();
        let e = replay(&mut plant, &victim, &schedule).unwrap();
        assert_eq!(e.total_reward.to_bits(), schedule.summary.total_reward.to_bits(), "continuation {c}");
        assert_eq!(AttackConfig::from_schedule(&schedule, cfg.steps, 1).unwrap().continuation, c);
        let two = AttackConfig { threads: 2, ..cfg.clone() };
        let again = optimize(env, &victim, &bundle.sha256, &two, &Reward, |_| {}).unwrap().schedule;
        assert_eq!(again.steps.delta, schedule.steps.delta, "continuation {c}: threads changed the search");
        if c == 0 {
            assert_eq!(schedule.steps.delta, without.steps.delta);
        }
        changed |= schedule.steps.delta != without.steps.delta;
    }
    assert!(changed, "no continuation changed a single δ");
    let paper = AttackConfig { continuation: 5, protocol: Protocol::Paper, prior: TimePrior::None, ..base };
    match optimize(env, &victim, &bundle.sha256, &paper, &Reward, |_| {}) {
        Err(AttackError::Config(e)) => assert_eq!(e.setting, Setting::Continuation, "{e}"),
        other => panic!("a continuation under the paper protocol: expected a configuration error, got {other:?}"),
    }
}
