//! The paper's networks, imported by `controller::atla` and run on our plants, must reach
//! the clean rewards an independent evaluator measured for them on MuJoCo 3.17
//! (`../shared/atla/README.md`), and Zhang's learned adversary must break HalfCheetah.
//! Reads `../shared/atla`; skips with a printed reason when it is absent.

use adversary::eval::{Baseline, evaluate};
use controller::atla::{EnvInfo, import};
use controller::bundle::{Bundle, Evaluator, TractPolicy};
use controller::{BundlePolicy, LearnedAdversary};
use plant_sim::{AnyPlant, EnvId, Plant};
use zo_tests::atla_dir_or_skip;

fn env_info(plant: &AnyPlant) -> EnvInfo {
    EnvInfo::new(plant.env_name(), plant.obs_dim(), plant.action_low(), plant.action_high())
}

const ENVS: [(EnvId, &str); 4] = [
    (EnvId::HalfCheetahV4, "halfcheetah"),
    (EnvId::HopperV4, "hopper"),
    (EnvId::Walker2dV4, "walker"),
    (EnvId::AntV4, "ant"),
];

/// (folder, file tag, README clean means per env in ENVS order, tolerance per env).
/// Hopper's MLP victims fall early from some starts (on MuJoCo 2.3.7 too), hence 20%. ATLA-PPO Walker2d gets
/// 25%: it falls early from most starts (over seeds 0..49: 3020 ± 1024, only 19 of 50
/// episodes reach 1000 steps, those average 3954), and which starts fall changes with
/// last-bit differences in the policy's arithmetic, so the README's 3723 ± 350 from five
/// starts is not reproducible to 5% from ten.
const ROWS: [(&str, &str, [f64; 4], [f64; 4]); 3] = [
    ("PPO", "ppo", [7126.0, 1941.0, 4644.0, 5917.0], [0.05, 0.20, 0.05, 0.05]),
    ("ATLA-PPO", "atla-ppo", [5580.0, 1383.0, 3723.0, 4303.0], [0.05, 0.20, 0.25, 0.05]),
    ("ATLA-LSTM-SAPPO", "atla-lstm-sappo", [6692.0, 3629.0, 3998.0, 5432.0], [0.05, 0.05, 0.05, 0.05]),
];

const SEEDS: [u64; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9];

/// tract and the evaluator agree on the imported network along a real trajectory.
fn check_engines_agree(bundle: &Bundle, plant: &mut AnyPlant) {
    let mut tract = TractPolicy::new(bundle).unwrap();
    let mut eval = Evaluator::new(&bundle.network);
    let policy = BundlePolicy::new(bundle);
    let mut obs = vec![0.0; plant.obs_dim()];
    let mut z = vec![0.0; plant.obs_dim()];
    plant.reset_from_seed(0);
    for _ in 0..30 {
        plant.observe(&mut obs);
        policy.normalize(&obs, &mut z);
        if eval.hidden() > 0 {
            let (h, c) = tract.state();
            eval.set_state(
                &h.iter().map(|&v| v as f64).collect::<Vec<_>>(),
                &c.iter().map(|&v| v as f64).collect::<Vec<_>>(),
            );
        }
        let ours = eval.forward(&z).to_vec();
        let theirs = tract.run(&z).unwrap();
        for (a, b) in ours.iter().zip(theirs) {
            assert!((a - b).abs() <= 1e-5, "{}: evaluator {a} vs tract {b}", bundle.meta.source);
        }
        let action: Vec<f64> = ours.iter().map(|m| m.clamp(-1.0, 1.0)).collect();
        plant.step_nominal(&action);
    }
}

#[test]
fn imported_victims_reach_their_clean_rewards() {
    let Some(dir) = atla_dir_or_skip("imported_victims_reach_their_clean_rewards") else { return };
    let mut failures = vec![];
    for (folder, tag, want, tol) in ROWS {
        for (k, (env, name)) in ENVS.iter().enumerate() {
            let mut plant = AnyPlant::new(*env).unwrap();
            let path = dir.join(folder).join(format!("model-{tag}-{name}.model"));
            let bundle = import(&path, &env_info(&plant), None).unwrap_or_else(|e| panic!("{e}"));
            bundle.check_env(plant.env_name(), plant.obs_dim(), plant.act_dim()).unwrap();
            check_engines_agree(&bundle, &mut plant);
            let victim = BundlePolicy::new(&bundle);
            let result = evaluate(&mut plant, &victim, &Baseline::None, &SEEDS, 1000);
            let off = (result.mean - want[k]).abs() / want[k];
            eprintln!(
                "{folder:<16} {env:<15} clean {:>7.1} ± {:>6.1} (README {:>6.0}, {:+.1}%, limit {:.0}%) steps {:?}",
                result.mean,
                result.std,
                want[k],
                100.0 * (result.mean - want[k]) / want[k],
                100.0 * tol[k],
                result.steps
            );
            if off > tol[k] {
                failures.push(format!("{folder} {env}: {:.1} vs {}", result.mean, want[k]));
            }
        }
    }
    assert!(failures.is_empty(), "clean rewards off the README table: {failures:?}");
}

#[test]
fn zhang_adversary_breaks_nominal_halfcheetah() {
    let Some(dir) = atla_dir_or_skip("zhang_adversary_breaks_nominal_halfcheetah") else { return };
    let mut plant = AnyPlant::new(EnvId::HalfCheetahV4).unwrap();
    let info = env_info(&plant);
    let victim = import(&dir.join("PPO/model-ppo-halfcheetah.model"), &info, None).unwrap();
    let adversary = import(&dir.join("PPO/attack-ppo-halfcheetah.model"), &info, None).unwrap();
    let attack = Baseline::Learned { adversary: Box::new(LearnedAdversary::new(&adversary)), eps: 0.15 };
    let result = evaluate(&mut plant, &BundlePolicy::new(&victim), &attack, &SEEDS, 1000);
    eprintln!("Zhang on Nominal HalfCheetah, ε = 0.15: {:.1} ± {:.1} (README -422 ± 310)", result.mean, result.std);
    assert!(result.mean < 0.0, "Zhang's adversary left the victim at {}", result.mean);
}

/// Hopper's adversary is the sensitive case for how the adversary reads the state: fed the
/// victim's z (as ATLA does) it reproduces the README's 589 ± 22 closely; fed the state under
/// the normalizer saved in the attack checkpoint it scored 1050.
#[test]
fn zhang_adversary_on_nominal_hopper_matches_the_readme() {
    let Some(dir) = atla_dir_or_skip("zhang_adversary_on_nominal_hopper_matches_the_readme") else { return };
    let mut plant = AnyPlant::new(EnvId::HopperV4).unwrap();
    let info = env_info(&plant);
    let victim = import(&dir.join("PPO/model-ppo-hopper.model"), &info, None).unwrap();
    let adversary = import(&dir.join("PPO/attack-ppo-hopper.model"), &info, None).unwrap();
    let attack = Baseline::Learned { adversary: Box::new(LearnedAdversary::new(&adversary)), eps: 0.075 };
    let result = evaluate(&mut plant, &BundlePolicy::new(&victim), &attack, &[0, 1, 2, 3, 4], 1000);
    eprintln!("Zhang on Nominal Hopper, ε = 0.075: {:.1} ± {:.1} (README 589 ± 22)", result.mean, result.std);
    assert!((result.mean - 589.0).abs() <= 0.1 * 589.0, "Zhang on Hopper: {} vs the README's 589", result.mean);
}
