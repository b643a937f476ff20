//! The functions ZOOpt's examples minimize, at the Zero-One attack's size (dimension 120:
//! HalfCheetah's 6 actions × τ = 20; budget 1500), shifted so the minimum (0) sits at
//! x = 0.2 in every coordinate, inside the box [−1, 1]^dim. `tests/references/zoopt_reference.py`
//! defines the same functions for the Python references.

pub const DIM: usize = 120;
pub const BUDGET: usize = 1500;
pub const SHIFT: f64 = 0.2;

pub fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| (v - SHIFT) * (v - SHIFT)).sum()
}

pub fn ackley(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let sq: f64 = x.iter().map(|v| (v - SHIFT) * (v - SHIFT)).sum();
    let cs: f64 = x.iter().map(|v| (2.0 * std::f64::consts::PI * (v - SHIFT)).cos()).sum();
    -20.0 * (-0.2 * (sq / n).sqrt()).exp() - (cs / n).exp() + 20.0 + std::f64::consts::E
}

pub fn rastrigin(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    10.0 * n
        + x.iter()
            .map(|v| (v - SHIFT) * (v - SHIFT) - 10.0 * (2.0 * std::f64::consts::PI * (v - SHIFT)).cos())
            .sum::<f64>()
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
}
