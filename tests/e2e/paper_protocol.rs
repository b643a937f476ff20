//! The paper protocol (docs/design.md §3b) against references nobody here wrote: the authors'
//! timing loop run on gymnasium's own envs, AdverTorch's cross-entropy PGD in numpy, and
//! the paper's Table I–II numbers for Zhang's Ant adversary over all 111 inputs and for
//! Hopper under random jitter.

use adversary::eval::{Baseline, evaluate_under};
use adversary::pgd::{Pgd, PgdMode, PgdScratch, PgdStart};
use controller::atla::{EnvInfo, import};
use controller::bundle::{Bundle, Layer};
use controller::{BundlePolicy, LearnedAdversary};
use plant_sim::{AnyPlant, EnvId, Plant, Termination, rollout_until};
use schedules::protocol::{PAPER_PERIOD, Protocol};
use schedules::rng::{Rng, Stream};
use schedules::timing::Integration;
use serde_json::{Value, json};
use zo_tests::{atla_dir_or_skip, floats, gym_reference, reference_python_or_skip, run_reference, scratch_dir};

const TOLERANCE: f64 = 1e-9;
const TAU: usize = 20;

/// Every MuJoCo env under the authors' timing: random offsets pinned to the grid at each
/// partition's end (two boundaries inside the 50 steps) and one zero-length step, against
/// `gym_reference.py`'s transcription of their loop (`model.opt.timestep` set before each
/// gymnasium `env.step`).
#[test]
fn paper_protocol_rollouts_match_the_authors_loop_on_gymnasium() {
    let Some(python) = reference_python_or_skip("paper_protocol_rollouts_match_the_authors_loop_on_gymnasium") else {
        return;
    };
    const STEPS: usize = 50;
    let (mut inputs, mut ours) = (vec![], vec![]);
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        plant.set_timestep(PAPER_PERIOD).unwrap();
        let half = plant.period().max_offset();
        let mut rng = Rng::new(30, Stream::Actions);
        let actions: Vec<Vec<f64>> =
            (0..STEPS).map(|_| (0..plant.act_dim()).map(|_| 0.3 * rng.uniform_in(-1.0, 1.0)).collect()).collect();
        let mut gamma: Vec<f64> =
            (0..=STEPS).map(|i| if i % TAU == 0 { 0.0 } else { rng.uniform_in(-half, half) }).collect();
        // Step 5 is held for no time at all: it ends half a period early, starting half late.
        (gamma[5], gamma[6]) = (half, -half);
        plant.reset_from_seed(30);
        let episode = rollout_until(&mut plant, STEPS, &gamma, Integration::Scaled, Termination::Never, |i, _, a| {
            a.copy_from_slice(&actions[i]);
            Ok(())
        })
        .unwrap();
        assert_eq!(episode.durations[5], 0.0);
        inputs.push(json!({
            "env": env.name(), "qpos": episode.initial_state.qpos, "qvel": episode.initial_state.qvel,
            "actions": actions, "gamma": gamma, "protocol": "paper", "tau": TAU,
            "continue_after_termination": true,
        }));
        ours.push(episode);
    }
    let reference = gym_reference(&python, "paper_protocol_parity", &json!(inputs));
    let mut worst = 0.0f64;
    for (episode, want) in ours.iter().zip(&reference) {
        let want_rewards = floats(&want["rewards"]);
        assert_eq!(want_rewards.len(), STEPS, "{}", episode.env);
        for (i, (a, b)) in episode.rewards.iter().zip(&want_rewards).enumerate() {
            assert!((a - b).abs() <= TOLERANCE, "{} step {i}: reward {a} vs {b}", episode.env);
            worst = worst.max((a - b).abs());
        }
        for (i, (o, w)) in episode.observations.iter().zip(want["observations"].as_array().unwrap()).enumerate() {
            for (a, b) in o.iter().zip(floats(w)) {
                assert!((a - b).abs() <= TOLERANCE, "{} step {i}: observation {a} vs {b}", episode.env);
                worst = worst.max((a - b).abs());
            }
        }
    }
    eprintln!("paper-protocol parity: {} episodes of {STEPS} steps, worst absolute error {worst:e}", ours.len());
}

/// The network as `pgd_reference.py` reads it (dense layers only).
fn network_json(bundle: &Bundle, expose_pad: bool) -> Value {
    let layers: Vec<Value> = bundle
        .network
        .layers
        .iter()
        .map(|l| match l {
            Layer::Dense { inputs, weight, bias, activation, .. } => json!({
                "weight": weight.chunks(*inputs).map(|r| r.iter().map(|&v| v as f64).collect::<Vec<_>>()).collect::<Vec<_>>(),
                "bias": bias.iter().map(|&v| v as f64).collect::<Vec<_>>(),
                "activation": format!("{activation:?}").to_lowercase(),
            }),
            Layer::Lstm { .. } => panic!("the numpy reference covers feed-forward networks"),
        })
        .collect();
    let pad: Vec<f64> = if expose_pad { vec![] } else { bundle.network.pad.iter().map(|&v| v as f64).collect() };
    json!({"layers": layers, "pad": pad})
}

/// `--pgd ce` against AdverTorch's loop in numpy, on z from real trajectories, targets in
/// the action box, and a random start; on the built-in HalfCheetah victim and, with the
/// ATLA release, on the paper's Ant network with δ over all 111 inputs.
#[test]
fn cross_entropy_pgd_matches_advertorch_in_numpy() {
    let Some(python) = reference_python_or_skip("cross_entropy_pgd_matches_advertorch_in_numpy") else {
        return;
    };
    let mut victims = vec![(
        EnvId::HalfCheetahV4,
        Bundle::from_bytes(controller::victims::builtin("HalfCheetah-v4").unwrap().to_vec()).unwrap(),
    )];
    if let Some(atla) = atla_dir_or_skip("cross_entropy_pgd_matches_advertorch_in_numpy (Ant, 111 inputs)") {
        victims.push((EnvId::AntV4, import_atla(&atla, EnvId::AntV4, "PPO/model-ppo-ant.model")));
    }
    for (env, bundle) in victims {
        let whole = !bundle.network.pad.is_empty();
        let mut policy = if whole { BundlePolicy::whole_input(&bundle) } else { BundlePolicy::new(&bundle) };
        let mut plant = AnyPlant::new(env).unwrap();
        plant.reset_from_seed(7);
        let n = policy.z_width();
        let (mut obs, mut z) = (vec![0.0; plant.obs_dim()], vec![0.0; n]);
        let mut rng = Rng::new(8, Stream::Actions);
        let (mut cases, mut ours) = (vec![], vec![]);
        for k in 0..12 {
            plant.observe(&mut obs);
            policy.normalize(&obs, &mut z);
            let target: Vec<f64> = (0..plant.act_dim()).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
            let (eps, iterations) = (0.15, 1 + (k % 3) as u32);
            let start = if k % 4 == 3 { PgdStart::Random } else { PgdStart::Zero };
            let pgd = Pgd { mode: PgdMode::CrossEntropy, iterations, step: eps * 0.5, start };
            let (mut delta, mut scratch) = (vec![0.0; n], PgdScratch::new(n, plant.act_dim()));
            // The random start's draw, replayed for the reference as its delta_init.
            let mut start_rng = Rng::new(9 + k, Stream::PgdStart);
            let mut draw = start_rng.clone();
            let delta_init: Vec<f64> = match start {
                PgdStart::Random => (0..n).map(|_| draw.uniform_in(-eps, eps)).collect(),
                PgdStart::Zero => vec![0.0; n],
            };
            pgd.perturb(
                policy.evaluator_at_current_state(),
                &z,
                &target,
                eps,
                &mut start_rng,
                &mut delta,
                &mut scratch,
            );
            cases.push(json!({"z": z, "target": target, "eps": eps, "eps_iter": pgd.step, "nb_iter": iterations,
                              "delta_init": delta_init}));
            ours.push(delta.clone());
            let mut action = vec![0.0; plant.act_dim()];
            let zs: Vec<f64> = z.iter().zip(&delta).map(|(a, b)| a + b).collect();
            policy.act_on_z(&zs, &mut action);
            plant.step_nominal(&action);
        }
        let dir = scratch_dir(&format!("pgd_reference_{}", env.name()));
        let mut spec = network_json(&bundle, whole);
        spec["cases"] = json!(cases);
        let (input, output) = (dir.join("cases.json"), dir.join("reference.json"));
        std::fs::write(&input, serde_json::to_vec(&spec).unwrap()).unwrap();
        run_reference(&python, "pgd_reference.py", &[&input, &output]);
        let reference: Value = serde_json::from_slice(&std::fs::read(&output).unwrap()).unwrap();
        let mut moved = 0;
        for (k, (d, want)) in ours.iter().zip(reference["deltas"].as_array().unwrap()).enumerate() {
            let want = floats(want);
            assert_eq!(d.len(), want.len(), "{env} case {k}: δ width");
            for (j, (a, b)) in d.iter().zip(&want).enumerate() {
                assert!((a - b).abs() <= TOLERANCE, "{env} case {k}, δ[{j}]: ours {a}, AdverTorch's loop {b}");
            }
            moved += d.iter().filter(|v| **v != 0.0).count();
        }
        assert!(moved > 0, "{env}: PGD never moved δ, the comparison would prove nothing");
        eprintln!("ce PGD on {env}: {} cases over {} inputs agree to {TOLERANCE:e}", ours.len(), ours[0].len());
    }
}

fn import_atla(atla: &std::path::Path, env: EnvId, rel: &str) -> Bundle {
    let plant = AnyPlant::new(env).unwrap();
    let info = EnvInfo {
        name: plant.env_name().into(),
        obs_dim: plant.obs_dim(),
        action_low: plant.action_low().to_vec(),
        action_high: plant.action_high().to_vec(),
    };
    import(&atla.join(rel), &info, None).unwrap()
}

/// Zhang's Ant adversary perturbing all 111 inputs, as the paper did: the paper reports
/// 161 ± 34 on the Nominal network, an independent evaluator 163 (`../shared/atla`).
/// Over the 27 sensors alone it scores ~2600, so this checks the whole-input path.
#[test]
fn zhang_ant_adversary_over_all_inputs_reaches_the_papers_figure() {
    let Some(atla) = atla_dir_or_skip("zhang_ant_adversary_over_all_inputs_reaches_the_papers_figure") else {
        return;
    };
    let victim = import_atla(&atla, EnvId::AntV4, "PPO/model-ppo-ant.model");
    let adversary = import_atla(&atla, EnvId::AntV4, "PPO/attack-ppo-ant.model");
    let attack = Baseline::Learned { adversary: Box::new(LearnedAdversary::whole_input(&adversary)), eps: 0.15 };
    let mut plant = AnyPlant::new(EnvId::AntV4).unwrap();
    let seeds: Vec<u64> = (0..10).collect();
    let policy = BundlePolicy::whole_input(&victim);
    assert_eq!(policy.z_width(), 111);
    let result = evaluate_under(Protocol::Paper, &mut plant, &policy, &attack, &seeds, 1000);
    eprintln!("Zhang on Ant Nominal over 111 inputs: {:.1} ± {:.1} (paper 161 ± 34)", result.mean, result.std);
    assert!((result.mean - 161.0).abs() <= 0.25 * 161.0, "{} is not within 25% of 161", result.mean);
}

/// Table II's Hopper Nominal random jitter (1061 ± 11) is the authors' protocol: a
/// 0.01 s step on every timing-attacked step and no stop at the fall. Within 2σ.
#[test]
fn hopper_random_jitter_under_the_paper_protocol_matches_table_ii() {
    let Some(atla) = atla_dir_or_skip("hopper_random_jitter_under_the_paper_protocol_matches_table_ii") else {
        return;
    };
    let victim = import_atla(&atla, EnvId::HopperV4, "PPO/model-ppo-hopper.model");
    let mut plant = AnyPlant::new(EnvId::HopperV4).unwrap();
    let seeds: Vec<u64> = (0..10).collect();
    let policy = BundlePolicy::whole_input(&victim);
    let result = evaluate_under(Protocol::Paper, &mut plant, &policy, &Baseline::RandomJitter, &seeds, 1000);
    eprintln!("Hopper Nominal random jitter, paper protocol: {:.1} ± {:.1} (paper 1061 ± 11)", result.mean, result.std);
    assert!(result.steps.iter().all(|&s| s == 1000), "the authors' jitter runs never stop: {:?}", result.steps);
    assert!((result.mean - 1061.0).abs() <= 2.0 * 11.0, "{} is not within 2σ of 1061 ± 11", result.mean);
    assert_eq!(plant.period().timestep(), 0.002, "the plant's own step is restored after the run");
}
