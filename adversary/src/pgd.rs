//! The inner first-order attack: projected gradient descent on δ in z space (L∞ ball),
//! steering the policy's action toward a target a* (Appendix B of the paper).
//!
//! Each iteration takes a signed-gradient step and projects back onto ‖δ‖∞ ≤ ε by clamping
//! each entry to [−ε, ε], the projection AdverTorch's `LinfPGDAttack` uses. The clamp is
//! the whole projection, so no iterate, and no returned δ, can leave the ball.

use controller::bundle::Evaluator;
use schedules::rng::Rng;
pub use schedules::schedule::{PgdMode, PgdStart};

/// PGD settings. `step` is in z units; the paper's code used 2 iterations of step ε.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pgd {
    pub mode: PgdMode,
    pub iterations: u32,
    pub step: f64,
    pub start: PgdStart,
}

/// Buffers PGD reuses from call to call (no allocation per step).
#[derive(Debug, Clone)]
pub struct PgdScratch {
    zs: Vec<f64>,
    d_out: Vec<f64>,
}

impl PgdScratch {
    pub fn new(z_width: usize, act_width: usize) -> PgdScratch {
        PgdScratch { zs: vec![0.0; z_width], d_out: vec![0.0; act_width] }
    }
}

impl Pgd {
    /// Writes into `delta` the perturbation (‖δ‖∞ ≤ ε) that moves `eval`'s output at `z`
    /// toward `target` (action units). `eval` must hold the policy's current recurrent
    /// state; PGD never advances it. `rng` is drawn from only for a random start.
    pub fn perturb(
        &self,
        eval: &mut Evaluator,
        z: &[f64],
        target: &[f64],
        eps: f64,
        rng: &mut Rng,
        delta: &mut [f64],
        scratch: &mut PgdScratch,
    ) {
        match self.start {
            PgdStart::Zero => delta.iter_mut().for_each(|d| *d = 0.0),
            PgdStart::Random => delta.iter_mut().for_each(|d| *d = rng.uniform_in(-eps, eps)),
        }
        for _ in 0..self.iterations {
            for ((s, zi), di) in scratch.zs.iter_mut().zip(z).zip(delta.iter()) {
                *s = zi + di;
            }
            let mean = eval.forward(&scratch.zs);
            match self.mode {
                PgdMode::Targeted => {
                    for ((g, m), t) in scratch.d_out.iter_mut().zip(mean).zip(target) {
                        *g = 2.0 * (m - t);
                    }
                }
                PgdMode::Directional => {
                    for (g, t) in scratch.d_out.iter_mut().zip(target) {
                        *g = -sign(*t);
                    }
                }
                PgdMode::CrossEntropy => {
                    // δ descends −L: ∂(−L)/∂π_j = a*_j − softmax_j · Σ a*.
                    let top = mean.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let norm: f64 = mean.iter().map(|m| (m - top).exp()).sum();
                    let mass: f64 = target.iter().sum();
                    for ((g, m), t) in scratch.d_out.iter_mut().zip(mean).zip(target) {
                        *g = t - (m - top).exp() / norm * mass;
                    }
                }
            }
            let grad = eval.backward(&scratch.d_out);
            for (d, g) in delta.iter_mut().zip(grad) {
                *d = (*d - self.step * sign(*g)).clamp(-eps, eps);
            }
        }
    }
}

/// numpy's sign: 0 at 0, so a flat coordinate does not move.
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}
