//! The paper's Nominal HalfCheetah victim, read by our checkpoint reader and run on our
//! plant, must reach the clean reward measured for it on MuJoCo 3.17 by an independent
//! evaluator (shared/atla/README.md: 7126 ± 168 over 5 seeds). A deliberately plain f64
//! forward pass stands in for the ONNX bundles that the controller issue brings.

use std::collections::HashMap;
use std::path::PathBuf;

use controller::checkpoint::{Checkpoint, Tensor, numpy_f64};
use plant_sim::{EnvId, GymPlant, Plant};

fn linear(t: &HashMap<String, Tensor>, name: &str, x: &[f64]) -> Vec<f64> {
    let (w, b) = (&t[&format!("{name}.weight")], &t[&format!("{name}.bias")]);
    let (rows, cols) = (w.shape[0], w.shape[1]);
    (0..rows)
        .map(|r| {
            b.data[r] as f64
                + (0..cols)
                    .map(|c| w.data[r * cols + c] as f64 * x[c])
                    .sum::<f64>()
        })
        .collect()
}

#[test]
fn nominal_halfcheetah_reaches_its_clean_reward() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/atla");
    if !dir.is_dir() {
        eprintln!(
            "SKIP nominal_halfcheetah_reaches_its_clean_reward: no {}",
            dir.display()
        );
        return;
    }
    let ck = Checkpoint::read(&dir.join("PPO/model-ppo-halfcheetah.model")).unwrap();
    let policy = ck
        .state_dict(&ck.root.get("policy_model").unwrap())
        .unwrap();
    let rs = ck
        .root
        .get("envs")
        .and_then(|e| e.index(0))
        .and_then(|e| e.get("state_filter"))
        .and_then(|f| f.get("rs"))
        .unwrap();
    let n = rs.get("_n").unwrap().as_i64().unwrap() as f64;
    let mean = numpy_f64(&rs.get("_M").unwrap()).unwrap();
    let std: Vec<f64> = numpy_f64(&rs.get("_S").unwrap())
        .unwrap()
        .iter()
        .map(|s| (s / (n - 1.0)).sqrt())
        .collect();

    let mut plant = GymPlant::new(EnvId::HalfCheetahV4).unwrap();
    let mut obs = vec![0.0; plant.obs_dim()];
    let mut totals = vec![];
    for seed in 0..10 {
        plant.reset_from_seed(seed);
        let mut total = 0.0;
        for _ in 0..1000 {
            plant.observe(&mut obs);
            let z: Vec<f64> = obs
                .iter()
                .zip(&mean)
                .zip(&std)
                .map(|((s, m), sd)| ((s - m) / (sd + 1e-8)).clamp(-10.0, 10.0))
                .collect();
            let h1: Vec<f64> = linear(&policy, "affine_layers.0", &z)
                .into_iter()
                .map(f64::tanh)
                .collect();
            let h2: Vec<f64> = linear(&policy, "affine_layers.1", &h1)
                .into_iter()
                .map(f64::tanh)
                .collect();
            let action: Vec<f64> = linear(&policy, "final_mean", &h2)
                .into_iter()
                .map(|a| a.clamp(-1.0, 1.0))
                .collect();
            total += plant.step_nominal(&action).reward;
        }
        totals.push(total);
    }
    let mean_reward = totals.iter().sum::<f64>() / totals.len() as f64;
    eprintln!(
        "Nominal HalfCheetah clean reward over seeds 0..9: {mean_reward:.1} {totals:.1?} (README: 7126 ± 168)"
    );
    assert!(
        (mean_reward - 7126.0).abs() <= 0.05 * 7126.0,
        "clean reward {mean_reward} is not within 5% of 7126"
    );
}
