//! Our SRACOS against ZOOpt 0.4.2's own (Python, in the test venv) on the functions
//! ZOOpt's examples use, at the Zero-One attack's size: dimension 120 (HalfCheetah's
//! 6 actions × τ = 20), budget 1500. The median best value must be no worse than ZOOpt's by
//! more than 10 %, for ZOOpt's sequential algorithm (batch 1) and for the batch of 2 that
//! `zo optimize` uses by default.
//!
//! 30 seeds, not 10: the seed-to-seed spread of the best value (sphere: std 0.40 around 3.7)
//! makes a 10-seed median uncertain by about ±0.16, as large as the margin tested. With
//! seeds 0..9 our sphere median was 4.05 against ZOOpt's 3.63 (ratio 1.12); over 60 other
//! seeds the two medians were 3.85 and 3.79 (means 3.78 and 3.83).

use adversary::optim::{Sracos, minimize};
use schedules::rng::{Rng, Stream};
use serde_json::json;
use zo_tests::{floats, reference_python_or_skip, run_reference, scratch_dir};

use crate::benchmark_functions::{BUDGET, DIM, ackley, median, rastrigin, sphere};

#[test]
fn sracos_matches_zoopt_on_sphere_ackley_rastrigin() {
    let Some(python) = reference_python_or_skip("sracos_matches_zoopt_on_sphere_ackley_rastrigin") else {
        return;
    };
    let seeds: Vec<u64> = (0..30).collect();
    let dir = scratch_dir("sracos_vs_zoopt");
    let (cases, out) = (dir.join("cases.json"), dir.join("zoopt.json"));
    let names = ["sphere", "ackley", "rastrigin"];
    let spec = json!({"functions": names, "dim": DIM, "budget": BUDGET, "seeds": seeds});
    std::fs::write(&cases, spec.to_string()).unwrap();
    run_reference(&python, "zoopt_reference.py", &[&cases, &out]);
    let reference: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(reference["zoopt"], "0.4.2");

    let functions: [fn(&[f64]) -> f64; 3] = [sphere, ackley, rastrigin];
    let mut failures = vec![];
    for (name, f) in names.iter().zip(functions) {
        let theirs = median(floats(&reference["best"][name]));
        for batch in [1, 2] {
            let ours = median(
                seeds
                    .iter()
                    .map(|&s| {
                        let mut opt = Sracos::new(DIM, -1.0, 1.0, BUDGET, batch, Rng::new(s, Stream::Optimizer));
                        minimize(&mut opt, BUDGET, |_, pts| pts.iter().map(|p| f(p)).collect()).unwrap().value
                    })
                    .collect(),
            );
            eprintln!(
                "{name:<10} batch {batch}: ours median {ours:10.4}  ZOOpt median {theirs:10.4}  ratio {:.3}",
                ours / theirs
            );
            if ours > 1.1 * theirs {
                failures.push(format!("{name} batch {batch}: {ours} > 1.1 × ZOOpt's {theirs}"));
            }
        }
    }
    assert!(failures.is_empty(), "SRACOS worse than ZOOpt: {failures:?}");
}
