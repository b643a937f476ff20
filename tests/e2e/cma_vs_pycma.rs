//! Our separable CMA-ES against pycma 4.5.0's (`CMA_diagonal=True`, Python, in the test
//! venv) on the benchmark functions at the attack's size, from x0 = 0 with σ0 = 0.5 and the
//! default population, for exactly 1500 evaluations. The median best value over 30 seeds
//! must be no worse than pycma's by more than 10 %.

use adversary::optim::{CmaSettings, SepCmaEs, minimize};
use schedules::rng::{Rng, Stream};
use serde_json::json;
use zo_tests::{floats, reference_python_or_skip, run_reference, scratch_dir};

use crate::benchmark_functions::{BUDGET, DIM, ackley, median, rastrigin, sphere};

const SIGMA: f64 = 0.5;

#[test]
fn sep_cma_es_matches_pycma_on_sphere_ackley_rastrigin() {
    let Some(python) = reference_python_or_skip("sep_cma_es_matches_pycma_on_sphere_ackley_rastrigin") else {
        return;
    };
    // pycma draws from numpy's global generator, where seed 0 means "from the clock".
    let seeds: Vec<u64> = (1..=30).collect();
    let dir = scratch_dir("cma_vs_pycma");
    let (cases, out) = (dir.join("cases.json"), dir.join("pycma.json"));
    let names = ["sphere", "ackley", "rastrigin"];
    let spec = json!({"functions": names, "dim": DIM, "budget": BUDGET, "sigma": SIGMA, "seeds": seeds});
    std::fs::write(&cases, spec.to_string()).unwrap();
    run_reference(&python, "cma_reference.py", &[&cases, &out]);
    let reference: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(reference["cma"], "4.5.0");

    let functions: [fn(&[f64]) -> f64; 3] = [sphere, ackley, rastrigin];
    let settings = CmaSettings { population: None, initial_sigma: SIGMA };
    let mut failures = vec![];
    for (name, f) in names.iter().zip(functions) {
        let theirs = median(floats(&reference["best"][name]));
        let ours = median(
            seeds
                .iter()
                .map(|&s| {
                    let mut opt = SepCmaEs::new(DIM, settings, None, Rng::new(s, Stream::Optimizer));
                    minimize(&mut opt, BUDGET, |_, pts| pts.iter().map(|p| f(p)).collect()).unwrap().value
                })
                .collect(),
        );
        eprintln!("{name:<10} ours median {ours:10.4}  pycma median {theirs:10.4}  ratio {:.3}", ours / theirs);
        if ours > 1.1 * theirs {
            failures.push(format!("{name}: {ours} > 1.1 × pycma's {theirs}"));
        }
    }
    assert!(failures.is_empty(), "separable CMA-ES worse than pycma: {failures:?}");
}
