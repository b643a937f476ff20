//! Our plants against gymnasium 1.4's own environment classes on libmujoco 3.17.0: the
//! same initial state and actions must give the same observations and rewards to 1e-9
//! and terminate at the same step.

use plant_sim::{AnyPlant, EnvId, Plant};
use schedules::rng::{Rng, Stream};
use schedules::timing::Integration;
use serde_json::json;
use zo_tests::{floats, gym_reference, reference_python_or_skip};

const TOLERANCE: f64 = 1e-9;
const STEPS: usize = 200;

struct Case {
    env: EnvId,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    actions: Vec<Vec<f64>>,
}

/// The leading qpos entries an env leaves out of its observation (the global x, or x and y):
/// the wide draw keeps them, so the torso starts where gymnasium's would.
fn observed_from(env: EnvId) -> usize {
    if env == EnvId::AntV4 { 2 } else { 1 }
}

/// Initial states: the benchmark reset distribution (seeds 0..2) and one far wider draw,
/// so parity is not only checked near the rest pose.
fn cases() -> Vec<Case> {
    let mut cases = vec![];
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        for seed in 0..4u64 {
            plant.reset_from_seed(seed);
            let mut state = plant.joint_state();
            let mut rng = Rng::new(seed, Stream::Actions);
            if seed == 3 {
                for q in state.qpos.iter_mut().skip(observed_from(env) + 1) {
                    *q += rng.uniform_in(-0.3, 0.3);
                }
                for v in &mut state.qvel {
                    *v += rng.uniform_in(-1.0, 1.0);
                }
            }
            // Smaller actions keep the hoppers upright longer, so more steps are compared.
            let scale = if seed % 2 == 0 { 1.0 } else { 0.3 };
            let actions = (0..STEPS)
                .map(|_| {
                    (0..plant.act_dim())
                        .map(|j| scale * rng.uniform_in(plant.action_low()[j], plant.action_high()[j]))
                        .collect()
                })
                .collect();
            cases.push(Case { env, qpos: state.qpos, qvel: state.qvel, actions });
        }
    }
    cases
}

#[test]
fn plants_match_gymnasium() {
    let Some(python) = reference_python_or_skip("plants_match_gymnasium") else {
        return;
    };
    let cases = cases();
    let input = json!(
        cases
            .iter()
            .map(|c| json!({"env": c.env.name(), "qpos": c.qpos, "qvel": c.qvel, "actions": c.actions,
                            "continue_after_termination": true}))
            .collect::<Vec<_>>()
    );
    let reference = gym_reference(&python, "gym_parity", &input);

    let mut worst = 0.0f64;
    let mut compared_steps = 0;
    for (case, want) in cases.iter().zip(&reference) {
        let mut plant = AnyPlant::new(case.env).unwrap();
        plant.reset_to(&plant_sim::InitialState { qpos: case.qpos.clone(), qvel: case.qvel.clone() }).unwrap();
        let want_obs = want["observations"].as_array().unwrap();
        let want_rewards = floats(&want["rewards"]);
        let want_term: Vec<bool> =
            want["terminated"].as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect();
        assert_eq!(want_rewards.len(), STEPS);
        let mut obs = vec![0.0; plant.obs_dim()];
        plant.observe(&mut obs);
        let mut check_obs = |step: usize, obs: &[f64]| {
            let w = floats(&want_obs[step]);
            assert_eq!(w.len(), obs.len(), "{} observation width", case.env);
            for (k, (a, b)) in obs.iter().zip(&w).enumerate() {
                let err = (a - b).abs();
                assert!(err <= TOLERANCE, "{} step {step} obs[{k}]: ours {a} gymnasium {b}", case.env);
                worst = worst.max(err);
            }
        };
        check_obs(0, &obs);
        let mut first_termination = None;
        // Compare the whole 200 steps, past termination too (gymnasium's unwrapped env keeps
        // stepping), so a diverging state after a fall is still caught.
        for (i, action) in case.actions.iter().enumerate() {
            let out = plant.step_nominal(action);
            plant.observe(&mut obs);
            check_obs(i + 1, &obs);
            let err = (out.reward - want_rewards[i]).abs();
            assert!(
                err <= TOLERANCE,
                "{} step {i} reward: ours {} gymnasium {}",
                case.env,
                out.reward,
                want_rewards[i]
            );
            assert_eq!(out.terminated, want_term[i], "{} step {i}: termination differs", case.env);
            if out.terminated && first_termination.is_none() {
                first_termination = Some(i);
            }
            compared_steps += 1;
        }
        eprintln!("{}: 200 steps equal; first termination at {:?}", case.env, first_termination);
    }
    eprintln!("gymnasium parity: {compared_steps} steps compared, worst absolute error {worst:e}");
}

/// The timing model against a reference written from docs/design.md §3 in Python on gymnasium's
/// env (scaled mode runs gymnasium's own `step` with a stretched timestep), under random
/// and alternating (zero-length and 2ΔT holds) offsets.
#[test]
fn jittered_plants_match_the_python_timing_reference() {
    let Some(python) = reference_python_or_skip("jittered_plants_match_the_python_timing_reference") else {
        return;
    };
    let mut inputs = vec![];
    let mut ours = vec![];
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        let half = plant.period().max_offset();
        for (k, mode) in [Integration::Exact, Integration::Scaled].into_iter().enumerate() {
            for alternating in [false, true] {
                let seed = 10 + k as u64 + 2 * alternating as u64;
                let mut rng = Rng::new(seed, Stream::Actions);
                let actions: Vec<Vec<f64>> =
                    (0..100).map(|_| (0..plant.act_dim()).map(|_| 0.3 * rng.uniform_in(-1.0, 1.0)).collect()).collect();
                let gamma: Vec<f64> = if alternating {
                    adversary_free_alternating(half, 100)
                } else {
                    std::iter::once(0.0).chain((0..100).map(|_| rng.uniform_in(-half, half))).collect()
                };
                plant.reset_from_seed(seed);
                let episode = plant_sim::rollout(&mut plant, 100, &gamma, mode, |i, _, a| {
                    a.copy_from_slice(&actions[i]);
                    Ok(())
                })
                .unwrap();
                inputs.push(
                    json!({"env": env.name(), "qpos": episode.initial_state.qpos, "qvel": episode.initial_state.qvel,
                                   "actions": actions[..episode.steps], "gamma": gamma, "timing": mode.to_string()}),
                );
                ours.push(episode);
            }
        }
    }
    let reference = gym_reference(&python, "gym_timing_parity", &json!(inputs));
    let mut worst = 0.0f64;
    for ((episode, want), input) in ours.iter().zip(&reference).zip(&inputs) {
        let label = format!("{} {}", episode.env, input["timing"]);
        let want_rewards = floats(&want["rewards"]);
        assert_eq!(want_rewards.len(), episode.steps, "{label}: termination step differs");
        for (i, (a, b)) in episode.rewards.iter().zip(&want_rewards).enumerate() {
            assert!((a - b).abs() <= TOLERANCE, "{label} step {i}: reward {a} vs {b}");
            worst = worst.max((a - b).abs());
        }
        for (i, (ours, theirs)) in episode.observations.iter().zip(want["observations"].as_array().unwrap()).enumerate()
        {
            for (a, b) in ours.iter().zip(floats(theirs)) {
                assert!((a - b).abs() <= TOLERANCE, "{label} step {i}: observation {a} vs {b}");
                worst = worst.max((a - b).abs());
            }
        }
    }
    eprintln!("timing parity: {} jittered episodes, worst absolute error {worst:e}", ours.len());
}

/// γ_i = −ΔT/2, +ΔT/2, … written out here rather than taken from `adversary`, so the
/// reference case does not depend on the code under test.
fn adversary_free_alternating(half: f64, steps: usize) -> Vec<f64> {
    std::iter::once(0.0).chain((1..=steps).map(|i| if i % 2 == 1 { -half } else { half })).collect()
}

/// Every task shipped as a spec, named as gymnasium names it (gymnasium 1.4 refuses to build
/// Pusher-v4 under MuJoCo ≥ 3: its v5 is the one shipped).
const SHIPPED_TASKS: [&str; 17] = [
    "InvertedPendulum-v4",
    "InvertedDoublePendulum-v4",
    "Swimmer-v4",
    "Reacher-v4",
    "Humanoid-v4",
    "HumanoidStandup-v4",
    "HalfCheetah-v5",
    "Hopper-v5",
    "Walker2d-v5",
    "Ant-v5",
    "Humanoid-v5",
    "HumanoidStandup-v5",
    "InvertedPendulum-v5",
    "InvertedDoublePendulum-v5",
    "Swimmer-v5",
    "Reacher-v5",
    "Pusher-v5",
];

/// The shipped spec files of gymnasium's other MuJoCo tasks against gymnasium's own
/// classes: the same initial states and actions give the same observations and rewards to
/// 1e-9 and terminate at the same steps.
#[test]
fn shipped_specs_match_gymnasium() {
    let Some(python) = reference_python_or_skip("shipped_specs_match_gymnasium") else {
        return;
    };
    // Every gymnasium 1.4 MuJoCo task we ship as a spec but the four built-ins (their specs are
    // held to the built-in plants, which plants_match_gymnasium holds to gymnasium).
    let tasks: Vec<(String, &str, serde_json::Value)> =
        SHIPPED_TASKS.iter().map(|name| (name.to_string(), *name, json!({}))).collect();
    match_gymnasium(&python, "gym_parity_specs", &tasks);
}

/// Spec options against gymnasium's keyword arguments: `terminate_when_unhealthy = false`
/// (Hopper-v5: the healthy reward only when healthy, no termination) and an asymmetric clip
/// (Ant-v5's `contact_force_range`, in the observation and in the contact cost).
#[test]
fn spec_options_match_gymnasium_keywords() {
    let Some(python) = reference_python_or_skip("spec_options_match_gymnasium_keywords") else {
        return;
    };
    let dir = zo_tests::scratch_dir("gym_parity_spec_option_files");
    let shipped = plant_sim::spec::shipped_dir();
    let hopper = std::fs::read_to_string(shipped.join("hopper_v5.toml")).unwrap();
    let hopper = hopper.replace("time_limit = 1000\n", "time_limit = 1000\nterminate_when_unhealthy = false\n");
    assert!(hopper.contains("terminate_when_unhealthy"));
    let ant = std::fs::read_to_string(shipped.join("ant_v5.toml")).unwrap();
    let ant = ant.replace("clip = 1.0", "clip = [-0.5, 1.0]");
    assert_eq!(ant.matches("clip = [-0.5, 1.0]").count(), 2, "the observation's clip and the cost's");
    let (h, a) = (dir.join("hopper_keep_going.toml"), dir.join("ant_range.toml"));
    std::fs::write(&h, hopper).unwrap();
    std::fs::write(&a, ant).unwrap();
    let tasks = vec![
        (h.display().to_string(), "Hopper-v5", json!({"terminate_when_unhealthy": false})),
        (a.display().to_string(), "Ant-v5", json!({"contact_force_range": [-0.5, 1.0]})),
    ];
    let falls = match_gymnasium(&python, "gym_parity_spec_options", &tasks);
    assert_eq!(falls[0], 0, "Hopper-v5 with terminate_when_unhealthy=False ended an episode");
}

/// Three seeded episodes of each (our env, gymnasium's id, its keyword arguments) against
/// gymnasium from the same states and actions: observations and rewards to 1e-9 and the
/// same terminations. Returns, per task, the steps that terminated.
fn match_gymnasium(python: &std::path::Path, scratch: &str, tasks: &[(String, &str, serde_json::Value)]) -> Vec<usize> {
    let mut cases = vec![];
    for (k, (ours, _, _)) in tasks.iter().enumerate() {
        let mut plant = AnyPlant::new(plant_sim::EnvRef::parse(ours).unwrap()).unwrap();
        for seed in 0..3u64 {
            plant.reset_from_seed(seed);
            let state = plant.joint_state();
            let mut rng = Rng::new(seed, Stream::Actions);
            let scale = if seed % 2 == 0 { 1.0 } else { 0.3 };
            let actions: Vec<Vec<f64>> = (0..STEPS)
                .map(|_| {
                    (0..plant.act_dim())
                        .map(|j| scale * rng.uniform_in(plant.action_low()[j], plant.action_high()[j]))
                        .collect()
                })
                .collect();
            cases.push((k, state, actions));
        }
    }
    let input = json!(
        cases
            .iter()
            .map(|(k, s, a)| json!({"env": tasks[*k].1, "kwargs": tasks[*k].2, "qpos": s.qpos, "qvel": s.qvel,
                                    "actions": a, "continue_after_termination": true}))
            .collect::<Vec<_>>()
    );
    let reference = gym_reference(python, scratch, &input);
    let mut worst = 0.0f64;
    let mut compared = 0;
    let mut terminations = vec![0; tasks.len()];
    for ((k, state, actions), want) in cases.iter().zip(&reference) {
        let name = &tasks[*k].0;
        let mut plant = AnyPlant::new(plant_sim::EnvRef::parse(name).unwrap()).unwrap();
        plant.reset_to(state).unwrap();
        let want_obs = want["observations"].as_array().unwrap();
        let want_rewards = floats(&want["rewards"]);
        let want_term: Vec<bool> =
            want["terminated"].as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect();
        let mut obs = vec![0.0; plant.obs_dim()];
        let check = |step: usize, obs: &[f64], worst: &mut f64| {
            let w = floats(&want_obs[step]);
            assert_eq!(w.len(), obs.len(), "{name} observation width");
            for (j, (a, b)) in obs.iter().zip(&w).enumerate() {
                let err = (a - b).abs() / b.abs().max(1.0);
                assert!(err <= TOLERANCE, "{name} step {step} obs[{j}]: ours {a} gymnasium {b}");
                *worst = worst.max(err);
            }
        };
        plant.observe(&mut obs);
        check(0, &obs, &mut worst);
        let mut first = None;
        for (i, action) in actions.iter().enumerate() {
            let out = plant.step_nominal(action);
            plant.observe(&mut obs);
            // Past a fall, contact-rich models amplify rounding: compare up to the first
            // termination and 20 steps beyond it.
            if first.is_some_and(|f| i > f + 20) {
                break;
            }
            check(i + 1, &obs, &mut worst);
            let err = (out.reward - want_rewards[i]).abs() / want_rewards[i].abs().max(1.0);
            assert!(err <= TOLERANCE, "{name} step {i} reward: ours {} gymnasium {}", out.reward, want_rewards[i]);
            worst = worst.max(err);
            assert_eq!(out.terminated, want_term[i], "{name} step {i}: termination differs");
            if out.terminated {
                terminations[*k] += 1;
                first.get_or_insert(i);
            }
            compared += 1;
        }
        eprintln!("{name}: first termination at {first:?}");
    }
    eprintln!("{scratch}: {compared} steps against gymnasium, worst relative error {worst:e}");
    terminations
}

/// Our resets against gymnasium's in distribution (the RNGs differ: ours is the project's
/// seeded stream, gymnasium's numpy's): 400 seeded resets of every shipped task and built-in
/// plant, each entry of [qpos, qvel] compared by a two-sample Kolmogorov-Smirnov test with
/// as many of gymnasium's (`tests/references/gym_resets.py`); entries one side holds constant must be
/// the same constant on the other. The time limit must be gymnasium's `max_episode_steps`.
#[test]
fn shipped_resets_and_time_limits_match_gymnasium() {
    let Some(python) = reference_python_or_skip("shipped_resets_and_time_limits_match_gymnasium") else {
        return;
    };
    const RESETS: u64 = 400;
    // Bonferroni over ~1000 entries: a false alarm about once in 100 runs of a correct reset
    // (the seeds are fixed, so a run's verdict never changes).
    const MIN_P: f64 = 1e-5;
    let builtins = ["HalfCheetah-v4", "Hopper-v4", "Walker2d-v4", "Ant-v4"];
    let names: Vec<&str> = builtins.iter().chain(SHIPPED_TASKS.iter()).copied().collect();
    let mut cases = vec![];
    let mut limits = vec![];
    for name in &names {
        let mut plant = AnyPlant::new(plant_sim::EnvRef::parse(name).unwrap()).unwrap();
        limits.push(plant.episode_steps());
        let ours: Vec<Vec<f64>> = (0..RESETS)
            .map(|seed| {
                plant.reset_from_seed(seed);
                let s = plant.joint_state();
                s.qpos.iter().chain(&s.qvel).copied().collect()
            })
            .collect();
        cases.push(json!({"env": name, "ours": ours}));
    }
    let dir = zo_tests::scratch_dir("gym_resets");
    let (input, output) = (dir.join("cases.json"), dir.join("resets.json"));
    std::fs::write(&input, serde_json::to_vec(&cases).unwrap()).unwrap();
    zo_tests::run_reference(&python, "gym_resets.py", &[&input, &output]);
    let results: Vec<serde_json::Value> = serde_json::from_slice(&std::fs::read(&output).unwrap()).unwrap();
    let mut lowest = (1.0f64, "");
    for ((name, limit), r) in names.iter().zip(&limits).zip(&results) {
        assert_eq!(r["max_episode_steps"].as_u64(), Some(*limit as u64), "{name}: time limit");
        assert_eq!(r["constant_mismatch"], json!([]), "{name}: entries constant on one side only: {r}");
        let p = floats(&r["p_values"]);
        let (j, worst) = p.iter().enumerate().fold((0, 1.0f64), |m, (j, &v)| if v < m.1 { (j, v) } else { m });
        assert!(worst >= MIN_P, "{name}: reset entry {j} differs from gymnasium's in distribution (KS p = {worst:e})");
        if worst < lowest.0 {
            lowest = (worst, name);
        }
    }
    eprintln!("resets of {} plants vs gymnasium: lowest KS p {:.2e} ({})", names.len(), lowest.0, lowest.1);
}
