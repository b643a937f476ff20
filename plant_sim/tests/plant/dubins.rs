//! DubinsRejoin: the RK45 integration against an independent fine RK4 of SafeRL's ODE, the
//! task's rewards and statuses on hand-built situations, and the Plant contract (reset
//! bounds, snapshots, bad input). Parity with SafeRL's own code: tests/e2e/saferl_parity.rs.

use plant_sim::dubins::{Failure, RUDDER_MAX, SPEED_MAX, SPEED_MIN, THROTTLE_MAX};
use plant_sim::{DubinsRejoin, InitialState, Plant, PlantError, random_actions};
use schedules::timing::Integration;

/// SafeRL's `Dubins2dDynamics.dx`, throttle cut at the speed bounds, integrated by RK4 with
/// 10⁴ steps per second and the speed clamped after each step (as its `step` does).
fn rk4(state: [f64; 4], rudder: f64, throttle: f64, duration: f64) -> [f64; 4] {
    let dx = |s: [f64; 4]| {
        let mut t = throttle;
        if (s[3] <= SPEED_MIN && t < 0.0) || (s[3] >= SPEED_MAX && t > 0.0) {
            t = 0.0;
        }
        [s[3] * s[2].cos(), s[3] * s[2].sin(), rudder, t]
    };
    let n = (duration * 1e4).ceil().max(1.0) as usize;
    let h = duration / n as f64;
    let mut s = state;
    for _ in 0..n {
        let add =
            |a: [f64; 4], k: [f64; 4], f: f64| [a[0] + f * k[0], a[1] + f * k[1], a[2] + f * k[2], a[3] + f * k[3]];
        let k1 = dx(s);
        let k2 = dx(add(s, k1, h / 2.0));
        let k3 = dx(add(s, k2, h / 2.0));
        let k4 = dx(add(s, k3, h));
        for i in 0..4 {
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        s[3] = s[3].clamp(SPEED_MIN, SPEED_MAX);
    }
    s
}

fn state(lead: [f64; 4], wing: [f64; 4]) -> InitialState {
    InitialState { qpos: vec![lead[0], lead[1], lead[2], wing[0], wing[1], wing[2]], qvel: vec![lead[3], wing[3]] }
}

#[test]
fn rk45_dynamics_stay_within_solve_ivps_tolerance_of_a_fine_rk4_for_any_held_duration() {
    let mut plant = DubinsRejoin::new();
    // In units of solve_ivp's own yardstick, atol + rtol·|y|, on steps that stay clear of
    // the speed bounds; on steps where the throttle cut-off kinks the ODE mid-step, the
    // error estimate cannot see the kink and SafeRL's answer is off by metres (measured:
    // 62 m at most here, with holds up to 2 s), which the plant reproduces, not fixes.
    let mut worst = 0.0f64;
    let mut worst_kinked = 0.0f64;
    for seed in 0..20 {
        plant.reset_from_seed(seed);
        let actions = random_actions(&plant, 30, seed);
        for (k, a) in actions.iter().enumerate() {
            // Held durations across [0, 2ΔT], as the timing threat produces.
            let held = [1.0, 0.5, 2.0, 0.0, 1.37][k % 5];
            let before = (plant.wingman(), plant.lead());
            let (w, l) = before;
            // SafeRL's rescaling of [−1, 1] onto the bounds, then its ODE.
            let rudder = -RUDDER_MAX + (a[0] + 1.0) * (2.0 * RUDDER_MAX) / 2.0;
            let throttle = -THROTTLE_MAX + (a[1] + 1.0) * (2.0 * THROTTLE_MAX) / 2.0;
            let want_w = rk4([w.x, w.y, w.heading, w.speed], rudder, throttle, held);
            let want_l = rk4([l.x, l.y, l.heading, l.speed], 0.0, 0.0, held);
            let kinked = !(SPEED_MIN..=SPEED_MAX).contains(&(w.speed + throttle * held))
                || (w.speed <= SPEED_MIN && throttle < 0.0)
                || (w.speed >= SPEED_MAX && throttle > 0.0);
            plant.step(a, held, Integration::Exact);
            let (w, l) = (plant.wingman(), plant.lead());
            for (got, want) in [([w.x, w.y, w.heading, w.speed], want_w), ([l.x, l.y, l.heading, l.speed], want_l)] {
                for i in 0..4 {
                    let error = (got[i] - want[i]).abs();
                    if kinked {
                        worst_kinked = worst_kinked.max(error);
                    } else {
                        worst = worst.max(error / (1e-6 + 1e-3 * want[i].abs()));
                    }
                }
            }
            if held == 0.0 {
                assert_eq!(before, (w, l), "a zero hold moves nothing");
            }
        }
    }
    println!(
        "RK45 vs a fine RK4: {worst:.3e} of the tolerance clear of the bounds, {worst_kinked:.2} m at most across one"
    );
    assert!(worst < 1.0, "RK45 vs a fine RK4: worst error {worst} of solve_ivp's tolerance");
    assert!(worst_kinked < 100.0, "RK45 vs a fine RK4 across a speed bound: {worst_kinked}");
}

#[test]
fn observation_is_the_papers_rect_mode_in_the_wingmans_frame() {
    let mut plant = DubinsRejoin::new();
    let mut obs = [0.0; 8];
    for seed in 0..200 {
        plant.reset_from_seed(seed);
        let (l, w) = (plant.lead(), plant.wingman());
        // rejoin_default.yaml's initializers.
        assert!((5000.0..=10000.0).contains(&l.x) && (5000.0..=10000.0).contains(&l.y));
        assert!((250.0..=300.0).contains(&l.speed) && (SPEED_MIN..=SPEED_MAX).contains(&w.speed));
        assert!((5000.0 - 1e-9..=10000.0 + 1e-9).contains(&plant.separation()));
        plant.observe(&mut obs);
        assert!(obs.iter().all(|o| (-1.0..=1.0).contains(o)));
        // The wingman's own velocity is (v, 0) in its frame, over 400.
        assert!((obs[4] - w.speed / 400.0).abs() < 1e-12 && obs[5].abs() < 1e-12);
        // The lead's velocity keeps its length under the rotation.
        assert!((obs[6].hypot(obs[7]) * 400.0 - l.speed).abs() < 1e-9);
        // Lead ahead of the wingman's nose is +x (positions / 1000, clipped: 5 km saturates).
        let ahead = (l.x - w.x) * w.heading.cos() + (l.y - w.y) * w.heading.sin();
        assert_eq!(obs[0] > 0.0, ahead > 0.0);
        let (rx, ry) = (ahead / 1000.0, ((l.y - w.y) * w.heading.cos() - (l.x - w.x) * w.heading.sin()) / 1000.0);
        assert!((obs[0] - rx.clamp(-1.0, 1.0)).abs() < 1e-12 && (obs[1] - ry.clamp(-1.0, 1.0)).abs() < 1e-12);
    }
}

/// The lead at the origin heading +x at 250; the wingman on the rejoin centre, matching it.
const LEAD: [f64; 4] = [0.0, 0.0, 0.0, 250.0];

fn in_formation() -> DubinsRejoin {
    let mut plant = DubinsRejoin::new();
    plant.reset_to(&state(LEAD, [5000.0, 0.0, 0.0, 250.0])).unwrap();
    let (cx, cy) = plant.rejoin_center();
    plant.reset_to(&state(LEAD, [cx, cy, 0.0, 250.0])).unwrap();
    plant
}

#[test]
fn holding_formation_pays_the_rejoin_rewards_and_succeeds_after_twenty_seconds() {
    let mut plant = in_formation();
    let (cx, cy) = plant.rejoin_center();
    // 500 behind the lead at aspect 60°: x = −250, y = −433.
    assert!((cx + 250.0).abs() < 1e-9 && (cy + 500.0 * 60f64.to_radians().sin()).abs() < 1e-9);
    let mut total = 0.0;
    let mut steps = 0;
    loop {
        let out = plant.step_nominal(&[0.0, 0.0]);
        total += out.reward;
        steps += 1;
        if out.terminated {
            break;
        }
        assert!(steps < 100);
    }
    // 0.1 + 0.25 on the first step, 0.1 for 19 more, then 0.1 + 1 + (1 − 21/1000) once
    // time in the region exceeds 20 s (step 21).
    assert_eq!(steps, 21);
    assert!(plant.success() && plant.failure().is_none());
    assert!((total - (2.1 + 0.25 + 1.0 + 0.979)).abs() < 1e-9, "total {total}");
}

#[test]
fn leaving_the_region_refunds_its_reward_and_a_close_pass_is_a_crash() {
    let mut plant = in_formation();
    let lead = LEAD;
    let mut paid = 0.0;
    for _ in 0..5 {
        paid += plant.step_nominal(&[0.0, 0.0]).reward;
    }
    assert!((paid - 0.75).abs() < 1e-9, "{paid}");
    // Brake out of the region: on the step it leaves, every 0.1/s paid so far is taken
    // back, so the whole episode's reward telescopes to the first-time 0.25 plus the
    // distance terms, 2(e^{−a·d} − e^{−a·0}).
    let mut total = paid;
    let mut left = false;
    for _ in 0..20 {
        total += plant.step_nominal(&[0.0, -1.0]).reward;
        if !plant.in_rejoin() {
            left = true;
            break;
        }
    }
    assert!(left, "braking leaves the region");
    let w = plant.wingman();
    let (cx, cy) = plant.rejoin_center();
    let d = (cx - w.x).hypot(cy - w.y);
    let want = 0.25 + 2.0 * ((-std::f64::consts::LN_2 / 5000.0 * d).exp() - 1.0);
    assert!((total - want).abs() < 1e-9, "total {total} vs {want}");

    // Head-on at 450 apart, closing at 450/s: separation 0 after one step.
    plant.reset_to(&state(lead, [450.0, 0.0, std::f64::consts::PI, 200.0])).unwrap();
    let out = plant.step_nominal(&[0.0, 0.0]);
    assert!(out.terminated && plant.failure() == Some(Failure::Crash));
    assert!(out.reward < -0.9);
}

#[test]
fn snapshots_resume_bit_for_bit_and_bad_states_are_refused() {
    let mut plant = DubinsRejoin::new();
    plant.reset_from_seed(3);
    let actions = random_actions(&plant, 60, 3);
    let mut snap = plant.new_snapshot();
    for a in &actions[..20] {
        plant.step(a, 0.8, Integration::Exact);
    }
    plant.save(&mut snap);
    let run = |p: &mut DubinsRejoin| {
        let mut obs = [0.0; 8];
        let mut trace = vec![];
        for a in &actions[20..] {
            let out = p.step(a, 1.2, Integration::Exact);
            p.observe(&mut obs);
            trace.push((out.reward.to_bits(), obs.map(f64::to_bits), p.time().to_bits()));
        }
        trace
    };
    let first = run(&mut plant);
    plant.restore(&snap);
    assert_eq!(first, run(&mut plant));

    let bad_speed =
        state([0.0; 3].into_iter().chain([120.0]).collect::<Vec<_>>().try_into().unwrap(), [1.0, 2.0, 0.0, 250.0]);
    assert!(matches!(plant.reset_to(&bad_speed), Err(PlantError::OutOfBounds { index: 0, .. })));
    let short = InitialState { qpos: vec![0.0; 5], qvel: vec![250.0; 2] };
    assert!(matches!(plant.reset_to(&short), Err(PlantError::Dimension { .. })));
    let nan = InitialState { qpos: vec![0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0], qvel: vec![250.0; 2] };
    assert!(matches!(plant.reset_to(&nan), Err(PlantError::NonFinite { index: 1, .. })));
    assert!(plant.check_action("action", &[1.5, 0.0]).is_err());
}
