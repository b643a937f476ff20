//! Plant behaviour that needs no reference implementation: the timing model's
//! invariants and snapshot/restore. gymnasium parity lives in the workspace `tests/`.

use plant_sim::{AnyPlant, EnvId, InitialState, Plant, PlantError, random_actions, rollout};
use schedules::rng::{Rng, Stream};
use schedules::timing::Integration;

fn random_gamma(plant: &dyn Plant, n: usize, seed: u64) -> Vec<f64> {
    let half = plant.period().max_offset();
    let mut rng = Rng::new(seed, Stream::Jitter);
    std::iter::once(0.0).chain((0..n).map(|_| rng.uniform_in(-half, half))).collect()
}

fn replay(plant: &mut dyn Plant, actions: &[Vec<f64>], gamma: &[f64], mode: Integration) -> plant_sim::Episode {
    rollout(plant, actions.len(), gamma, mode, |i, _, a| {
        a.copy_from_slice(&actions[i]);
        Ok(())
    })
    .unwrap()
}

#[test]
fn zero_gamma_is_bit_identical_to_the_plain_path() {
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        let actions = random_actions(&plant, 200, 1);
        plant.reset_from_seed(4);
        let timed = replay(&mut plant, &actions, &vec![0.0; 201], Integration::Exact);
        let scaled = {
            plant.reset_from_seed(4);
            replay(&mut plant, &actions, &vec![0.0; 201], Integration::Scaled)
        };
        plant.reset_from_seed(4);
        let mut obs = vec![0.0; plant.obs_dim()];
        for (i, a) in actions.iter().enumerate().take(timed.steps) {
            let out = plant.step_nominal(a);
            plant.observe(&mut obs);
            assert_eq!(out.reward.to_bits(), timed.rewards[i].to_bits(), "{env} step {i}");
            assert_eq!(obs, timed.observations[i + 1], "{env} step {i}");
            assert_eq!(out.terminated, timed.terminated && i + 1 == timed.steps);
        }
        assert_eq!(timed, scaled, "{env}: scaled with γ ≡ 0 differs from exact");
    }
}

#[test]
fn durations_sum_to_elapsed_sim_time_and_one_actuation_per_window() {
    for env in EnvId::MUJOCO {
        for mode in [Integration::Exact, Integration::Scaled] {
            let mut plant = AnyPlant::new(env).unwrap();
            let actions = random_actions(&plant, 150, 2);
            let gamma = random_gamma(&plant, 150, 3);
            plant.reset_from_seed(1);
            let ep = replay(&mut plant, &actions, &gamma, mode);
            let dt = plant.period().dt();
            let elapsed: f64 = ep.durations.iter().sum();
            assert!((plant.time() - elapsed).abs() < 1e-9, "{env} {mode}: sim {} vs Σd {elapsed}", plant.time());
            assert!((ep.instants[ep.steps] - elapsed).abs() < 1e-9);
            for (i, t) in ep.instants.iter().enumerate() {
                let centre = i as f64 * dt;
                assert!((t - centre).abs() <= dt / 2.0 + 1e-12, "{env}: instant {i} at {t} outside its window");
            }
            for d in &ep.durations {
                assert!((0.0..=2.0 * dt + 1e-12).contains(d));
            }
        }
    }
}

#[test]
fn window_edges_zero_and_double_holds() {
    let mut plant = AnyPlant::new(EnvId::HalfCheetahV4).unwrap();
    let half = plant.period().max_offset();
    let actions = random_actions(&plant, 4, 5);
    // t_1 = ΔT + ΔT/2, t_2 = 2ΔT − ΔT/2 = t_1: holds of 1.5ΔT, 0, 1.5ΔT, then ΔT on the grid.
    let gamma = [0.0, half, -half, 0.0, 0.0];
    plant.reset_from_seed(0);
    let ep = replay(&mut plant, &actions, &gamma, Integration::Exact);
    let dt = plant.period().dt();
    assert!((ep.durations[0] - 1.5 * dt).abs() < 1e-15);
    assert_eq!(ep.durations[1], 0.0);
    assert_eq!(ep.rewards[1], -0.1 * actions[1].iter().map(|a| a * a).sum::<f64>(), "zero hold: control cost only");
    assert_eq!(ep.observations[1], ep.observations[2], "zero hold must not move the plant");
    assert!((ep.durations[2] - 1.5 * dt).abs() < 1e-15);
    assert_eq!(ep.durations[3], dt);

    // 2ΔT: γ_1 = −ΔT/2 then γ_2 = +ΔT/2.
    let gamma = [0.0, -half, half, 0.0];
    plant.reset_from_seed(0);
    let ep = replay(&mut plant, &actions[..3], &gamma, Integration::Exact);
    assert_eq!(ep.durations[1], 2.0 * dt);
    assert!((plant.time() - 3.0 * dt).abs() < 1e-12);
}

#[test]
fn exact_and_scaled_differ_only_off_the_grid() {
    let mut plant = AnyPlant::new(EnvId::HopperV4).unwrap();
    let actions = random_actions(&plant, 50, 6);
    let gamma = random_gamma(&plant, 50, 7);
    plant.reset_from_seed(2);
    let exact = replay(&mut plant, &actions, &gamma, Integration::Exact);
    plant.reset_from_seed(2);
    let scaled = replay(&mut plant, &actions, &gamma, Integration::Scaled);
    assert_eq!(exact.durations, scaled.durations);
    assert_ne!(exact.observations, scaled.observations, "different integrators, same observations?");
    // Both integrate the same total time.
    assert!((exact.instants.last().unwrap() - scaled.instants.last().unwrap()).abs() < 1e-12);
}

#[test]
fn snapshot_restore_replays_bit_for_bit() {
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        let actions = random_actions(&plant, 60, 8);
        let gamma = random_gamma(&plant, 60, 9);
        plant.reset_from_seed(3);
        replay(&mut plant, &actions[..20], &gamma[..21], Integration::Exact);
        let mut snap = plant.new_snapshot();
        plant.save(&mut snap);
        let tail_gamma: Vec<f64> = std::iter::once(0.0).chain(gamma[21..].iter().copied()).collect();
        let first = replay(&mut plant, &actions[20..], &tail_gamma, Integration::Exact);
        // Wander off, then come back.
        plant.reset_from_seed(99);
        replay(&mut plant, &actions[..10], &[], Integration::Exact);
        plant.restore(&snap);
        let second = replay(&mut plant, &actions[20..], &tail_gamma, Integration::Exact);
        assert_eq!(first.rewards, second.rewards, "{env}");
        assert_eq!(first.observations, second.observations, "{env}");
    }
}

#[test]
fn a_zero_length_hold_right_after_a_restore_does_not_depend_on_what_ran_before() {
    // A partition that starts with γ = +ΔT/2 followed by −ΔT/2 holds its first action for
    // 0 s; the reward must not read derived data left over from another rollout.
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        let actions = random_actions(&plant, 30, 4);
        plant.reset_from_seed(5);
        for a in &actions[..10] {
            plant.step_nominal(a);
        }
        let mut snap = plant.new_snapshot();
        plant.save(&mut snap);
        let mut outcomes = vec![];
        for detour in [0usize, 7, 19] {
            plant.restore(&snap);
            for a in &actions[10..10 + detour] {
                plant.step_nominal(a);
            }
            plant.restore(&snap);
            let zero = plant.step(&actions[10], 0.0, Integration::Exact);
            let next = plant.step(&actions[11], plant.period().dt() * 2.0, Integration::Exact);
            outcomes.push((zero.reward.to_bits(), next.reward.to_bits()));
        }
        assert!(outcomes.windows(2).all(|w| w[0] == w[1]), "{env}: {outcomes:?}");
    }
}

#[test]
fn seeds_are_reproducible_and_distinct() {
    for env in EnvId::MUJOCO {
        let mut plant = AnyPlant::new(env).unwrap();
        plant.reset_from_seed(5);
        let a = plant.joint_state();
        plant.reset_from_seed(5);
        assert_eq!(a, plant.joint_state());
        plant.reset_from_seed(6);
        assert_ne!(a, plant.joint_state());
    }
}

#[test]
fn bad_states_and_actions_are_refused_with_names() {
    let mut plant = AnyPlant::new(EnvId::HopperV4).unwrap();
    let good = plant.joint_state();
    let err = plant.reset_to(&InitialState { qpos: vec![0.0; 5], qvel: good.qvel.clone() }).unwrap_err();
    assert!(matches!(err, PlantError::Dimension { ref field, got: 5, want: 6, .. } if field == "qpos"), "{err}");
    let mut qvel = good.qvel.clone();
    qvel[2] = f64::INFINITY;
    let err = plant.reset_to(&InitialState { qpos: good.qpos.clone(), qvel }).unwrap_err();
    assert_eq!(err.to_string(), "qvel[2] = inf is not a finite number");
    let err = plant.check_action("actions[7]", &[0.0, 1.5, 0.0]).unwrap_err();
    assert!(err.to_string().contains("actions[7][1] = 1.5 is outside the control range [-1, 1]"), "{err}");
    let err = plant.check_action("a", &[0.0; 4]).unwrap_err();
    assert!(err.to_string().contains("a has 4 entries but Hopper-v4 needs 3"), "{err}");
    let gamma = [0.0, 0.0, 0.0041];
    let err = rollout(&mut plant, 2, &gamma, Integration::Exact, |_, _, _| Ok(())).unwrap_err();
    assert!(err.to_string().contains("gamma[2] = 0.0041"), "{err}");
}
