//! `scipy.integrate.solve_ivp(fun, (0, T), y0)` with its defaults (`method="RK45"`,
//! `rtol=1e-3`, `atol=1e-6`, no maximum step), reproduced operation for operation from
//! scipy 1.15's `_ivp/rk.py` and `_ivp/common.py`: the Dormand–Prince 5(4) tableau, the
//! initial step of `select_initial_step`, the RMS error norm and the step-size control
//! (safety 0.9, factors within [0.2, 10], no growth right after a rejection).
//!
//! SafeRL integrates its wingman this way (`BaseODESolverDynamics.step` with
//! `integration_method: RK45`). The loose default tolerances make its answer differ from
//! the exact solution by far more than rounding, so a plant that must equal SafeRL's to
//! 1e-9 takes the same steps rather than a better integrator. The only freedom left is the
//! order of the few additions numpy hands to BLAS (`np.dot` of the stages), which moves
//! results by an ulp or so.

// `RK45.C` (the stages' times) is not needed: the right-hand sides here are autonomous.
/// `RK45.A`, row s holding the weights of stages 0..s.
const A: [[f64; 5]; 6] = [
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
];
/// `RK45.B`: the fifth-order solution's weights.
const B: [f64; 6] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
/// `RK45.E`: the embedded error estimate's weights (the last one on f at the new point).
const E: [f64; 7] =
    [-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0];
const SAFETY: f64 = 0.9;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
const RTOL: f64 = 1e-3;
const ATOL: f64 = 1e-6;
/// `-1 / (error_estimator_order + 1)` with the estimator of order 4.
const ERROR_EXPONENT: f64 = -1.0 / 5.0;

/// scipy's `norm`: the root mean square.
fn rms<const N: usize>(x: &[f64; N]) -> f64 {
    let sum: f64 = x.iter().map(|v| v * v).sum();
    sum.sqrt() / (N as f64).sqrt()
}

/// `select_initial_step` (Hairer, Nørsett & Wanner, II.4) for the interval [0, `t_bound`].
fn initial_step<const N: usize>(
    fun: &impl Fn(&[f64; N]) -> [f64; N],
    y0: &[f64; N],
    f0: &[f64; N],
    t_bound: f64,
) -> f64 {
    let interval = t_bound.abs();
    if interval == 0.0 {
        return 0.0;
    }
    let scale: [f64; N] = std::array::from_fn(|i| ATOL + y0[i].abs() * RTOL);
    let d0 = rms::<N>(&std::array::from_fn(|i| y0[i] / scale[i]));
    let d1 = rms::<N>(&std::array::from_fn(|i| f0[i] / scale[i]));
    let h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
    let h0 = h0.min(interval);
    let y1: [f64; N] = std::array::from_fn(|i| y0[i] + h0 * f0[i]);
    let f1 = fun(&y1);
    let d2 = rms::<N>(&std::array::from_fn(|i| (f1[i] - f0[i]) / scale[i])) / h0;
    let h1 = if d1 <= 1e-15 && d2 <= 1e-15 { (h0 * 1e-3).max(1e-6) } else { (0.01 / d1.max(d2)).powf(1.0 / 5.0) };
    (100.0 * h0).min(h1).min(interval)
}

/// An integration that stopped short (scipy's `TOO_SMALL_STEP`: only non-finite values
/// make the error estimate fail at every step size).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTooSmall<const N: usize> {
    /// The time reached.
    pub t: f64,
    /// The state there: what `solve_ivp` leaves in `sol.y[:, -1]`.
    pub y: [f64; N],
}

/// What one integration did, for tests and benchmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Work {
    /// Accepted steps.
    pub steps: u32,
    /// Evaluations of the right-hand side.
    pub evaluations: u32,
}

/// Integrates the autonomous ODE y' = `fun`(y) from `y0` over [0, `t_bound`] and returns
/// the state at `t_bound` (`sol.y[:, -1]`), as `solve_ivp` does. `t_bound` = 0 returns
/// `y0` unchanged (scipy finishes without a step).
pub fn solve<const N: usize>(
    fun: impl Fn(&[f64; N]) -> [f64; N],
    y0: [f64; N],
    t_bound: f64,
) -> Result<([f64; N], Work), StepTooSmall<N>> {
    let evaluations = std::cell::Cell::new(0u32);
    let fun = |y: &[f64; N]| {
        evaluations.set(evaluations.get() + 1);
        fun(y)
    };
    let mut steps = 0;
    let mut t = 0.0f64;
    let mut y = y0;
    let mut f = fun(&y);
    let mut h_abs = initial_step(&fun, &y, &f, t_bound);
    while t != t_bound {
        // `_step_impl`, integrating forwards (scipy's direction is +1 for t_bound ≥ 0).
        let min_step = 10.0 * (t.next_up() - t).abs();
        let mut h = h_abs.max(min_step);
        let mut rejected = false;
        let (t_new, y_new, f_new) = loop {
            if h < min_step {
                return Err(StepTooSmall { t, y });
            }
            let t_new = if t + h - t_bound > 0.0 { t_bound } else { t + h };
            let step = t_new - t;
            h = step.abs();
            let mut k = [[0.0; N]; 7];
            k[0] = f;
            for s in 1..6 {
                let stage: [f64; N] = std::array::from_fn(|i| {
                    let mut dot = 0.0;
                    for (j, kj) in k.iter().enumerate().take(s) {
                        dot += kj[i] * A[s][j];
                    }
                    y[i] + dot * step
                });
                k[s] = fun(&stage);
            }
            let y_new: [f64; N] = std::array::from_fn(|i| {
                let mut dot = 0.0;
                for (j, kj) in k.iter().enumerate().take(6) {
                    dot += kj[i] * B[j];
                }
                y[i] + step * dot
            });
            let f_new = fun(&y_new);
            k[6] = f_new;
            let scaled: [f64; N] = std::array::from_fn(|i| {
                let mut dot = 0.0;
                for (j, kj) in k.iter().enumerate() {
                    dot += kj[i] * E[j];
                }
                let scale = ATOL + y[i].abs().max(y_new[i].abs()) * RTOL;
                dot * step / scale
            });
            let error = rms(&scaled);
            if error < 1.0 {
                let mut factor =
                    if error == 0.0 { MAX_FACTOR } else { MAX_FACTOR.min(SAFETY * error.powf(ERROR_EXPONENT)) };
                if rejected {
                    factor = factor.min(1.0);
                }
                h *= factor;
                break (t_new, y_new, f_new);
            }
            h *= MIN_FACTOR.max(SAFETY * error.powf(ERROR_EXPONENT));
            rejected = true;
        };
        t = t_new;
        y = y_new;
        f = f_new;
        h_abs = h;
        steps += 1;
        if t - t_bound >= 0.0 {
            break;
        }
    }
    Ok((y, Work { steps, evaluations: evaluations.get() }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_on_a_linear_ode_and_converges_on_an_exponential() {
        // y' = 1: every Runge–Kutta step is exact.
        let (y, work) = solve(|_: &[f64; 1]| [1.0], [2.0], 3.0).unwrap();
        assert!((y[0] - 5.0).abs() < 1e-12, "{y:?}");
        assert!(work.steps >= 1);
        // y' = y over 1: within the default tolerances of e.
        let (y, _) = solve(|y: &[f64; 1]| [y[0]], [1.0], 1.0).unwrap();
        assert!((y[0] - std::f64::consts::E).abs() < 1e-3 * std::f64::consts::E, "{y:?}");
    }

    #[test]
    fn a_zero_interval_returns_the_start() {
        let (y, work) = solve(|y: &[f64; 2]| [y[1], -y[0]], [0.3, -0.7], 0.0).unwrap();
        assert_eq!(y, [0.3, -0.7]);
        assert_eq!(work.steps, 0);
    }
}
