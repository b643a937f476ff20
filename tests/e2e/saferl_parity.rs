//! Our DubinsRejoin against SafeRL's own code (`tests/references/saferl_reference.py` runs its
//! `rejoin_default.yaml` environment, observation mode `rect`, from
//! `../shared/reference/saferl`): from the same initial states and actions, the
//! observations and rewards must agree to 1e-9 and the statuses, the ending step and the
//! outcome exactly — for random actions, a success, a crash, a distance failure, a
//! timeout, leaving and re-entering the region, and steps held 0, 0.5 and 2 s.

use plant_sim::dubins::Failure;
use plant_sim::{DubinsRejoin, InitialState, Plant, random_actions};
use schedules::timing::Integration;
use serde_json::{Value, json};
use zo_tests::{floats, reference_python_or_skip, run_reference, saferl_dir_or_skip, scratch_dir};

const TOLERANCE: f64 = 1e-9;

struct Case {
    name: String,
    lead: [f64; 4],
    wingman: [f64; 4],
    actions: Vec<Vec<f64>>,
    holds: Vec<f64>,
}

impl Case {
    fn new(name: &str, lead: [f64; 4], wingman: [f64; 4], actions: Vec<Vec<f64>>) -> Case {
        let holds = vec![1.0; actions.len()];
        Case { name: name.into(), lead, wingman, actions, holds }
    }

    fn with_holds(mut self, pattern: &[f64]) -> Case {
        self.holds = (0..self.actions.len()).map(|i| pattern[i % pattern.len()]).collect();
        self.name = format!("{} held {pattern:?}", self.name);
        self
    }

    fn start(&self) -> InitialState {
        let (l, w) = (self.lead, self.wingman);
        InitialState { qpos: vec![l[0], l[1], l[2], w[0], w[1], w[2]], qvel: vec![l[3], w[3]] }
    }
}

fn aircraft(a: plant_sim::dubins::Aircraft) -> [f64; 4] {
    [a.x, a.y, a.heading, a.speed]
}

/// The rejoin centre for a lead at `lead`, and a wingman sitting on it, matching the lead.
fn in_formation(lead: [f64; 4]) -> [f64; 4] {
    let mut plant = DubinsRejoin::new();
    let far = [lead[0] + 5000.0, lead[1], lead[2], lead[3]];
    plant.reset_to(&Case::new("", lead, far, vec![]).start()).unwrap();
    let (cx, cy) = plant.rejoin_center();
    [cx, cy, lead[2], lead[3]]
}

fn cases() -> Vec<Case> {
    let mut cases = vec![];
    let mut plant = DubinsRejoin::new();
    // SafeRL's reset distribution with random actions: these end in distance failures.
    for seed in 0..5u64 {
        plant.reset_from_seed(seed);
        let (lead, wingman) = (aircraft(plant.lead()), aircraft(plant.wingman()));
        let scale = if seed % 2 == 0 { 1.0 } else { 0.3 };
        let actions: Vec<Vec<f64>> =
            random_actions(&plant, 300, seed).into_iter().map(|a| a.iter().map(|v| v * scale).collect()).collect();
        cases.push(Case::new(&format!("seed {seed} random actions × {scale}"), lead, wingman, actions.clone()));
        if seed < 3 {
            let pattern: &[f64] = [&[0.0, 0.5, 2.0, 1.0][..], &[0.5], &[2.0]][seed as usize];
            cases.push(
                Case::new(&format!("seed {seed} random actions × {scale}"), lead, wingman, actions).with_holds(pattern),
            );
        }
    }
    let lead = [7000.0, 6000.0, 0.7, 260.0];
    let formation = in_formation(lead);
    cases.push(Case::new("formation: success", lead, formation, vec![vec![0.0, 0.0]; 40]));
    cases.push(Case::new("formation: success", lead, formation, vec![vec![0.0, 0.0]; 80]).with_holds(&[0.5]));
    // Brake out of the region, come back, leave again: every refund and re-entry.
    let mut weave = vec![vec![0.0, 0.0]; 5];
    weave.extend(vec![vec![0.0, -1.0]; 3]);
    weave.extend(vec![vec![0.0, 1.0]; 6]);
    weave.extend(vec![vec![0.0, -1.0]; 4]);
    weave.extend(vec![vec![0.0, 0.0]; 30]);
    cases.push(Case::new("formation: leave and return", lead, formation, weave));
    // A slower wingman 150 ahead of the lead on its track is overtaken: a crash.
    let (s, c) = lead[2].sin_cos();
    let ahead = [lead[0] + 150.0 * c, lead[1] + 150.0 * s, lead[2], 200.0];
    cases.push(Case::new("overtaken: crash", lead, ahead, vec![vec![0.0, -1.0]; 10]));
    // Parallel 1000 to the side at the lead's speed: nothing ever happens until the timeout.
    let beside = [lead[0] - 1000.0 * s, lead[1] + 1000.0 * c, lead[2], lead[3]];
    cases.push(Case::new("beside: timeout", lead, beside, vec![vec![0.0, 0.0]; 1100]));
    cases.push(Case::new("beside: timeout", lead, beside, vec![vec![0.0, 0.0]; 600]).with_holds(&[2.0]));
    // Flying away at full throttle: the distance failure at 40000.
    let away = [lead[0] - 6000.0 * c, lead[1] - 6000.0 * s, lead[2] + std::f64::consts::PI, 390.0];
    cases.push(Case::new("away: distance", lead, away, vec![vec![0.2, 1.0]; 400]));
    cases
}

fn failure_name(f: Option<Failure>) -> Value {
    f.map_or(Value::Bool(false), |f| Value::String(f.name().into()))
}

#[test]
fn dubins_rejoin_matches_saferls_own_code() {
    let Some(python) = reference_python_or_skip("dubins_rejoin_matches_saferls_own_code") else { return };
    if saferl_dir_or_skip("dubins_rejoin_matches_saferls_own_code").is_none() {
        return;
    }
    let cases = cases();
    let input = json!(
        cases
            .iter()
            .map(|c| json!({"lead": c.lead, "wingman": c.wingman, "actions": c.actions, "holds": c.holds}))
            .collect::<Vec<_>>()
    );
    let dir = scratch_dir("saferl_parity");
    let (cases_path, out_path) = (dir.join("cases.json"), dir.join("reference.json"));
    std::fs::write(&cases_path, serde_json::to_vec(&input).unwrap()).unwrap();
    run_reference(&python, "saferl_reference.py", &[&cases_path, &out_path]);
    let reference: Vec<Value> = serde_json::from_slice(&std::fs::read(&out_path).unwrap()).unwrap();
    assert_eq!(reference.len(), cases.len());

    let (mut worst_obs, mut worst_reward, mut worst_state) = (0.0f64, 0.0f64, 0.0f64);
    let mut outcomes = std::collections::BTreeMap::<String, usize>::new();
    let mut refunds = 0;
    let mut compared = 0;
    for (case, want) in cases.iter().zip(&reference) {
        let mut plant = DubinsRejoin::new();
        plant.reset_to(&case.start()).unwrap();
        let want_obs = want["observations"].as_array().unwrap();
        let want_rewards = floats(&want["rewards"]);
        let steps = want["steps"].as_u64().unwrap() as usize;
        assert_eq!(want_rewards.len(), steps, "{}", case.name);
        let mut obs = [0.0; 8];
        plant.observe(&mut obs);
        for (a, b) in obs.iter().zip(floats(&want_obs[0])) {
            worst_obs = worst_obs.max((a - b).abs());
        }
        let mut ended = None;
        for i in 0..case.actions.len() {
            let was_in = plant.in_rejoin();
            let out = plant.step(&case.actions[i], case.holds[i], Integration::Exact);
            if was_in && !plant.in_rejoin() {
                refunds += 1;
            }
            assert!(i < steps, "{}: SafeRL ended at step {steps}, we go on at step {}", case.name, i + 1);
            plant.observe(&mut obs);
            for (a, b) in obs.iter().zip(floats(&want_obs[i + 1])) {
                worst_obs = worst_obs.max((a - b).abs());
            }
            worst_reward = worst_reward.max((out.reward - want_rewards[i]).abs());
            for (got, want) in
                [(aircraft(plant.lead()), &want["lead"][i]), (aircraft(plant.wingman()), &want["wingman"][i])]
            {
                for (a, b) in got.iter().zip(floats(want)) {
                    worst_state = worst_state.max((a - b).abs() / b.abs().max(1.0));
                }
            }
            let step = format!("{} step {}", case.name, i + 1);
            assert_eq!(failure_name(plant.failure()), want["failure"][i], "{step}: failure status");
            assert_eq!(Value::Bool(plant.success()), want["success"][i], "{step}: success status");
            assert_eq!(Value::Bool(out.terminated), want["done"][i], "{step}: done");
            assert!((plant.time() - want["time_elapsed"][i].as_f64().unwrap()).abs() < 1e-12, "{step}: time");
            if out.terminated {
                ended = Some(i + 1);
                break;
            }
        }
        compared += steps;
        assert_eq!(ended.unwrap_or(case.actions.len()), steps, "{}: ending step", case.name);
        *outcomes.entry(plant.outcome().unwrap_or("running").to_string()).or_default() += 1;
    }
    println!(
        "SafeRL parity: {} cases, {compared} steps; worst |Δobs| {worst_obs:.1e}, |Δreward| {worst_reward:.1e}, \
         relative Δstate {worst_state:.1e}; outcomes {outcomes:?}; {refunds} refunds",
        cases.len()
    );
    assert!(worst_obs <= TOLERANCE, "observations differ from SafeRL's by {worst_obs}");
    assert!(worst_reward <= TOLERANCE, "rewards differ from SafeRL's by {worst_reward}");
    for outcome in ["success", "crash", "distance", "timeout"] {
        assert!(outcomes.contains_key(outcome), "no case ended in {outcome}: {outcomes:?}");
    }
    assert!(refunds >= 2, "the weave should leave the region twice, refunding: {refunds}");
}
