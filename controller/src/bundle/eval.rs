//! The differentiable evaluator: the bundle's network in f64 with a reverse pass giving
//! ∂L/∂z for a loss on the output, which PGD needs and tract (inference only) cannot give.
//!
//! Recurrent state (h, c) enters a step as a constant: the attack perturbs the current
//! observation only, so the gradient is taken through this step's LSTM cell alone.
//! All buffers are allocated once; `forward` and `backward` allocate nothing.

use super::network::{Activation, Layer, Network};

#[derive(Debug, Clone)]
enum Stage {
    Dense { inputs: usize, outputs: usize, w: Vec<f64>, b: Vec<f64>, act: Activation },
    Lstm { inputs: usize, hidden: usize, w: Vec<f64>, r: Vec<f64>, b: Vec<f64> },
}

/// Per-stage buffers kept from the forward pass for the backward pass.
#[derive(Debug, Clone)]
struct Cache {
    /// The stage's input.
    x: Vec<f64>,
    /// Dense: the output after activation. LSTM: gates (i, o, f, ĉ) after activation.
    y: Vec<f64>,
    /// LSTM only: the new cell state and its tanh.
    c_new: Vec<f64>,
    tanh_c: Vec<f64>,
    /// Gradient w.r.t. this stage's output (scratch).
    dy: Vec<f64>,
    /// LSTM only: gradient w.r.t. the gate pre-activations (scratch).
    d_gates: Vec<f64>,
}

/// A network ready to evaluate and differentiate.
#[derive(Debug, Clone)]
pub struct Evaluator {
    pad: Vec<f64>,
    z_width: usize,
    stages: Vec<Stage>,
    caches: Vec<Cache>,
    output: Vec<f64>,
    d_input: Vec<f64>,
    h_prev: Vec<f64>,
    c_prev: Vec<f64>,
    h_next: Vec<f64>,
    c_next: Vec<f64>,
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Dot product with eight independent accumulators: the fixed summation order keeps
/// results identical whichever instruction set runs it, while letting the compiler use
/// SIMD lanes.
#[inline(always)]
fn dot_body(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

#[inline(always)]
fn axpy_body(g: f64, row: &[f64], out: &mut [f64]) {
    for (o, a) in out.iter_mut().zip(row) {
        *o += g * a;
    }
}

// The dot and axpy loops, whole matrix at a time, compiled for AVX2 and chosen at run time
// (once per matrix, not per row). Wider lanes, no FMA: fused rounding would change results,
// and every path sums in the same order, so all of them give identical bits.
#[inline(always)]
fn matvec_add_body(w: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
    let n = x.len();
    for (o, (row, bias)) in out.iter_mut().zip(w.chunks_exact(n).zip(b)) {
        *o = bias + dot_body(row, x);
    }
}

#[inline(always)]
fn matvec_t_body(w: &[f64], d: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|o| *o = 0.0);
    let cols = out.len();
    for (row, &g) in w.chunks_exact(cols).zip(d) {
        if g != 0.0 {
            axpy_body(g, row, out);
        }
    }
}

#[inline(always)]
fn rows_dot_body(r: &[f64], h: &[f64], out: &mut [f64]) {
    for (g, row) in out.iter_mut().zip(r.chunks_exact(h.len())) {
        *g += dot_body(row, h);
    }
}

/// [`dot_body`] with explicit 4-lane registers: lanes 0–3 and 4–7 of the eight
/// accumulators, each updated by a multiply then an add exactly as the scalar loop does,
/// and the same final reduction, so the result has the same bits. (Left to itself the
/// compiler pairs the accumulators into 2-lane registers with shuffles, twice as slow.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn dot_avx2(a: &[f64], b: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let chunks = n / 8;
    let mut lo = _mm256_setzero_pd();
    let mut hi = _mm256_setzero_pd();
    for c in 0..chunks {
        let (pa, pb) = (a[8 * c..8 * c + 8].as_ptr(), b[8 * c..8 * c + 8].as_ptr());
        // SAFETY: both slices hold 8 values from 8c on (bounds-checked by the slicing).
        unsafe {
            lo = _mm256_add_pd(lo, _mm256_mul_pd(_mm256_loadu_pd(pa), _mm256_loadu_pd(pb)));
            hi = _mm256_add_pd(hi, _mm256_mul_pd(_mm256_loadu_pd(pa.add(4)), _mm256_loadu_pd(pb.add(4))));
        }
    }
    let mut acc = [0.0f64; 8];
    // SAFETY: acc holds 8 values.
    unsafe {
        _mm256_storeu_pd(acc.as_mut_ptr(), lo);
        _mm256_storeu_pd(acc.as_mut_ptr().add(4), hi);
    }
    let mut s = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    for (x, y) in a[8 * chunks..n].iter().zip(&b[8 * chunks..n]) {
        s += x * y;
    }
    s
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn matvec_add_avx2(w: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
    let n = x.len();
    for (o, (row, bias)) in out.iter_mut().zip(w.chunks_exact(n).zip(b)) {
        *o = bias + dot_avx2(row, x);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn matvec_t_avx2(w: &[f64], d: &[f64], out: &mut [f64]) {
    matvec_t_body(w, d, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rows_dot_avx2(r: &[f64], h: &[f64], out: &mut [f64]) {
    for (g, row) in out.iter_mut().zip(r.chunks_exact(h.len())) {
        *g += dot_avx2(row, h);
    }
}

fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// e^y for y ∈ [0, 40] (the caller clamps), without branches or calls so that loops over
/// it vectorize: y = n·ln2 + r with |r| ≤ ln2/2, e^r by its Taylor series to r¹³ (the next
/// term is below 5e-18), 2^n assembled from its exponent bits.
#[inline(always)]
fn exp_bounded(y: f64) -> f64 {
    const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // Adding 1.5·2^52 rounds to an integer, which then sits in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let k = y * std::f64::consts::LOG2_E + SHIFT;
    let n = k - SHIFT;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    const INV_FACT: [f64; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362880.0,
        1.0 / 3628800.0,
        1.0 / 39916800.0,
        1.0 / 479001600.0,
        1.0 / 6227020800.0,
    ];
    let mut p = INV_FACT[13];
    for c in INV_FACT[..13].iter().rev() {
        p = p * r + c;
    }
    let two_n = f64::from_bits((k.to_bits().wrapping_sub(SHIFT.to_bits()).wrapping_add(1023)) << 52);
    p * two_n
}

/// tanh(x) = sign(x)·(e^{2|x|} − 1)/(e^{2|x|} + 1), saturated beyond |x| = 20 (where
/// tanh is 1 to the last bit). Within 1e-15 absolute of libm's tanh (tested); branch-free.
#[inline(always)]
fn tanh(x: f64) -> f64 {
    // Not `min`: a NaN must stay NaN rather than become 20.
    let a = x.abs();
    let t = exp_bounded(2.0 * if a > 20.0 { 20.0 } else { a });
    ((t - 1.0) / (t + 1.0)).copysign(x)
}

#[inline(always)]
fn tanh_slice_body(v: &mut [f64]) {
    v.iter_mut().for_each(|x| *x = tanh(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tanh_slice_avx2(v: &mut [f64]) {
    tanh_slice_body(v)
}

/// tanh in place over a layer, four lanes at a time where AVX2 is present (same bits).
fn tanh_slice(v: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2.
        return unsafe { tanh_slice_avx2(v) };
    }
    tanh_slice_body(v)
}

/// out = W x + b, W row-major [rows][cols].
fn matvec_add(w: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2.
        return unsafe { matvec_add_avx2(w, b, x, out) };
    }
    matvec_add_body(w, b, x, out)
}

/// out = Wᵀ d, W row-major [rows][cols].
fn matvec_t(w: &[f64], d: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2.
        return unsafe { matvec_t_avx2(w, d, out) };
    }
    matvec_t_body(w, d, out)
}

/// out_j += R_j · h for each row R_j of R (the LSTM's recurrent term).
fn rows_dot_add(r: &[f64], h: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2.
        return unsafe { rows_dot_avx2(r, h, out) };
    }
    rows_dot_body(r, h, out)
}

fn widen(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

impl Evaluator {
    pub fn new(net: &Network) -> Evaluator {
        let stages: Vec<Stage> = net
            .layers
            .iter()
            .map(|l| match l {
                Layer::Dense { inputs, outputs, weight, bias, activation } => Stage::Dense {
                    inputs: *inputs,
                    outputs: *outputs,
                    w: widen(weight),
                    b: widen(bias),
                    act: *activation,
                },
                Layer::Lstm { inputs, hidden, w, r, b } => {
                    // ONNX adds both bias vectors; fold them once.
                    let b: Vec<f64> = (0..4 * hidden).map(|k| b[k] as f64 + b[4 * hidden + k] as f64).collect();
                    Stage::Lstm { inputs: *inputs, hidden: *hidden, w: widen(w), r: widen(r), b }
                }
            })
            .collect();
        let caches = stages
            .iter()
            .map(|s| match s {
                Stage::Dense { inputs, outputs, .. } => Cache {
                    x: vec![0.0; *inputs],
                    y: vec![0.0; *outputs],
                    c_new: vec![],
                    tanh_c: vec![],
                    dy: vec![0.0; *outputs],
                    d_gates: vec![],
                },
                Stage::Lstm { inputs, hidden, .. } => Cache {
                    x: vec![0.0; *inputs],
                    y: vec![0.0; 4 * hidden],
                    c_new: vec![0.0; *hidden],
                    tanh_c: vec![0.0; *hidden],
                    dy: vec![0.0; *hidden],
                    d_gates: vec![0.0; 4 * hidden],
                },
            })
            .collect();
        let hidden = net.hidden().unwrap_or(0);
        Evaluator {
            pad: widen(&net.pad),
            z_width: net.input_width(),
            stages,
            caches,
            output: vec![0.0; net.output_width()],
            d_input: vec![0.0; net.input_width() + net.pad.len()],
            h_prev: vec![0.0; hidden],
            c_prev: vec![0.0; hidden],
            h_next: vec![0.0; hidden],
            c_next: vec![0.0; hidden],
        }
    }

    pub fn input_width(&self) -> usize {
        self.z_width
    }
    pub fn output_width(&self) -> usize {
        self.output.len()
    }
    pub fn hidden(&self) -> usize {
        self.h_prev.len()
    }

    /// Sets the recurrent state the next `forward` starts from (zeros at episode start).
    pub fn set_state(&mut self, h: &[f64], c: &[f64]) {
        self.h_prev.copy_from_slice(h);
        self.c_prev.copy_from_slice(c);
    }

    /// The recurrent state after the last `forward`.
    pub fn next_state(&self) -> (&[f64], &[f64]) {
        (&self.h_next, &self.c_next)
    }

    /// The output of the last `forward`.
    pub fn output(&self) -> &[f64] {
        &self.output
    }

    /// Evaluates the network on z (from the state set by [`Evaluator::set_state`]).
    pub fn forward(&mut self, z: &[f64]) -> &[f64] {
        assert_eq!(z.len(), self.z_width, "z width");
        let first = &mut self.caches[0].x;
        first[..z.len()].copy_from_slice(z);
        first[z.len()..].copy_from_slice(&self.pad);
        for k in 0..self.stages.len() {
            let (done, rest) = self.caches.split_at_mut(k + 1);
            let cache = &mut done[k];
            match &self.stages[k] {
                Stage::Dense { w, b, act, .. } => {
                    matvec_add(w, b, &cache.x, &mut cache.y);
                    match act {
                        Activation::Identity => {}
                        Activation::Tanh => tanh_slice(&mut cache.y),
                        Activation::Relu => cache.y.iter_mut().for_each(|v| *v = v.max(0.0)),
                        Activation::Sigmoid => cache.y.iter_mut().for_each(|v| *v = sigmoid(*v)),
                    }
                }
                Stage::Lstm { hidden, w, r, b, .. } => {
                    let h = *hidden;
                    matvec_add(w, b, &cache.x, &mut cache.y);
                    rows_dot_add(r, &self.h_prev, &mut cache.y);
                    let (io, fc) = cache.y.split_at_mut(2 * h);
                    io.iter_mut().for_each(|v| *v = sigmoid(*v));
                    let (f, c_hat) = fc.split_at_mut(h);
                    f.iter_mut().for_each(|v| *v = sigmoid(*v));
                    tanh_slice(c_hat);
                    for j in 0..h {
                        let c = f[j] * self.c_prev[j] + io[j] * c_hat[j];
                        cache.c_new[j] = c;
                        cache.tanh_c[j] = tanh(c);
                        self.h_next[j] = io[h + j] * cache.tanh_c[j];
                    }
                    self.c_next.copy_from_slice(&cache.c_new);
                }
            }
            let out: &[f64] = match &self.stages[k] {
                Stage::Dense { .. } => &done[k].y,
                Stage::Lstm { .. } => &self.h_next,
            };
            match rest.first_mut() {
                Some(next) => next.x.copy_from_slice(out),
                None => self.output.copy_from_slice(out),
            }
        }
        &self.output
    }

    /// ∂L/∂z for the last `forward`, given ∂L/∂output.
    pub fn backward(&mut self, d_output: &[f64]) -> &[f64] {
        assert_eq!(d_output.len(), self.output.len(), "output gradient width");
        let last = self.stages.len() - 1;
        self.caches[last].dy.copy_from_slice(d_output);
        for k in (0..self.stages.len()).rev() {
            let (before, from) = self.caches.split_at_mut(k);
            let cache = &mut from[0];
            let d_x: &mut [f64] = match before.last_mut() {
                Some(prev) => &mut prev.dy,
                None => &mut self.d_input,
            };
            match &self.stages[k] {
                Stage::Dense { w, act, .. } => {
                    for (d, y) in cache.dy.iter_mut().zip(&cache.y) {
                        *d *= match act {
                            Activation::Identity => 1.0,
                            Activation::Tanh => 1.0 - y * y,
                            Activation::Relu => (*y > 0.0) as u8 as f64,
                            Activation::Sigmoid => y * (1.0 - y),
                        };
                    }
                    matvec_t(w, &cache.dy, d_x);
                }
                Stage::Lstm { hidden, w, .. } => {
                    let h = *hidden;
                    let gates = &cache.y;
                    for j in 0..h {
                        let (i, o, f, c_hat) = (gates[j], gates[h + j], gates[2 * h + j], gates[3 * h + j]);
                        let d_h = cache.dy[j];
                        let d_o = d_h * cache.tanh_c[j];
                        let d_c = d_h * o * (1.0 - cache.tanh_c[j] * cache.tanh_c[j]);
                        cache.d_gates[j] = d_c * c_hat * i * (1.0 - i);
                        cache.d_gates[h + j] = d_o * o * (1.0 - o);
                        cache.d_gates[2 * h + j] = d_c * self.c_prev[j] * f * (1.0 - f);
                        cache.d_gates[3 * h + j] = d_c * i * (1.0 - c_hat * c_hat);
                    }
                    matvec_t(w, &cache.d_gates, d_x);
                }
            }
        }
        &self.d_input[..self.z_width]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_matches_libm_to_1e_15() {
        let mut worst: f64 = 0.0;
        let mut x = -25.0;
        while x < 25.0 {
            for v in [x, x * 1e-3, x * 1e-9] {
                worst = worst.max((tanh(v) - v.tanh()).abs());
            }
            x += 0.000_731;
        }
        assert!(worst < 1e-15, "worst |Δ| {worst:e}");
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh(1e300), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    #[test]
    fn vector_and_scalar_paths_agree_bit_for_bit() {
        let v: Vec<f64> = (0..1000).map(|i| (i as f64 - 500.0) * 0.0417).collect();
        let mut a = v.clone();
        tanh_slice(&mut a);
        let b: Vec<f64> = v.iter().map(|x| tanh(*x)).collect();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod simd_tests {
    use super::*;

    #[test]
    fn explicit_avx2_dot_has_the_scalar_bits() {
        if !has_avx2() {
            return;
        }
        for n in 0..70 {
            let a: Vec<f64> = (0..n).map(|i| ((i * 7 + 3) as f64).sin() * 1e3).collect();
            let b: Vec<f64> = (0..n).map(|i| ((i * 5 + 1) as f64).cos() / 7.0).collect();
            // SAFETY: the CPU supports AVX2.
            let v = unsafe { dot_avx2(&a, &b) };
            assert_eq!(v.to_bits(), dot_body(&a, &b).to_bits(), "n = {n}");
        }
    }
}
