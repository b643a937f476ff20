//! The victims shipped in `controller/victims/` (trained by `tools/scripts/train_default_victims.sh`)
//! must keep the rewards the README reports over seeds 0..9 (HalfCheetah 6001, Hopper 3205;
//! the floors are the targets, 5000 and 2000), and tract must agree with the
//! evaluator that produced them.

use std::path::PathBuf;

use adversary::eval::{Baseline, evaluate};
use controller::BundlePolicy;
use controller::bundle::{Bundle, Evaluator, TractPolicy};
use plant_sim::{AnyPlant, EnvId, Plant};

fn shipped(name: &str) -> Bundle {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../controller/victims").join(name);
    Bundle::read(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn shipped_victims_reach_their_rewards() {
    for (env, file, floor) in
        [(EnvId::HalfCheetahV4, "halfcheetah.onnx", 5000.0), (EnvId::HopperV4, "hopper.onnx", 2000.0)]
    {
        let bundle = shipped(file);
        let mut plant = AnyPlant::new(env).unwrap();
        bundle.check_env(plant.env_name(), plant.obs_dim(), plant.act_dim()).unwrap();
        let seeds: Vec<u64> = (0..10).collect();
        let result = evaluate(&mut plant, &BundlePolicy::new(&bundle), &Baseline::None, &seeds, 1000);
        eprintln!("{env}: {:.1} ± {:.1} over seeds 0..9 (floor {floor})", result.mean, result.std);
        assert!(result.mean >= floor, "{env}: {} < {floor}", result.mean);

        let mut tract = TractPolicy::new(&bundle).unwrap();
        let mut eval = Evaluator::new(&bundle.network);
        let policy = BundlePolicy::new(&bundle);
        let (mut obs, mut z) = (vec![0.0; plant.obs_dim()], vec![0.0; plant.obs_dim()]);
        plant.reset_from_seed(0);
        for _ in 0..50 {
            plant.observe(&mut obs);
            policy.normalize(&obs, &mut z);
            let ours = eval.forward(&z).to_vec();
            for (a, b) in ours.iter().zip(tract.run(&z).unwrap()) {
                assert!((a - b).abs() <= 1e-5, "{env}: evaluator {a} vs tract {b}");
            }
            let action: Vec<f64> = ours.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
            plant.step_nominal(&action);
        }
    }
}
