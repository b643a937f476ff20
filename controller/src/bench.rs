//! Measurements behind `zo bench policy`: forward and forward+backward latency of the
//! paper's two architectures (64×64 tanh MLP, 64-unit LSTM), tract against the
//! differentiable evaluator, on networks with seeded random weights.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::bundle::{
    Activation, Bundle, BundleError, BundleMeta, Evaluator, Layer, Network, Normalizer, Role, TractPolicy,
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyBench {
    pub network: String,
    /// Median µs per call over `reps` calls, in blocks.
    pub tract_forward_us: f64,
    pub evaluator_forward_us: f64,
    pub evaluator_forward_backward_us: f64,
    pub reps: usize,
}

struct Weights(u64);
impl Weights {
    fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n)
            .map(|_| {
                self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((self.0 >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
            })
            .collect()
    }
}

fn dense(w: &mut Weights, inputs: usize, outputs: usize, activation: Activation) -> Layer {
    Layer::Dense { inputs, outputs, weight: w.vec(inputs * outputs, 0.2), bias: w.vec(outputs, 0.1), activation }
}

/// The paper's HalfCheetah shapes: 17 observations, 6 actions.
pub fn paper_network(lstm: bool) -> Network {
    let mut w = Weights(1);
    let layers = if lstm {
        vec![
            dense(&mut w, 17, 64, Activation::Identity),
            Layer::Lstm {
                inputs: 64,
                hidden: 64,
                w: w.vec(256 * 64, 0.2),
                r: w.vec(256 * 64, 0.2),
                b: w.vec(512, 0.1),
            },
            dense(&mut w, 64, 6, Activation::Identity),
        ]
    } else {
        vec![
            dense(&mut w, 17, 64, Activation::Tanh),
            dense(&mut w, 64, 64, Activation::Tanh),
            dense(&mut w, 64, 6, Activation::Identity),
        ]
    };
    Network { pad: vec![], layers }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_us(blocks: usize, reps: usize, mut f: impl FnMut(usize)) -> f64 {
    median(
        (0..blocks)
            .map(|_| {
                let t = Instant::now();
                for i in 0..reps {
                    f(i);
                }
                t.elapsed().as_secs_f64() * 1e6 / reps as f64
            })
            .collect(),
    )
}

pub fn bench_policies(blocks: usize, reps: usize) -> Result<Vec<PolicyBench>, BundleError> {
    let mut rows = vec![];
    for (name, lstm) in [("mlp-64x64-tanh", false), ("lstm-64", true)] {
        let net = paper_network(lstm);
        let meta = BundleMeta {
            role: Role::Victim,
            env: "HalfCheetah-v4".into(),
            normalizer: Normalizer { mean: vec![0.0; 17], std: vec![1.0; 17], eps: 1e-8, clip: 10.0 },
            action_low: vec![-1.0; 6],
            action_high: vec![1.0; 6],
            source: "benchmark".into(),
        };
        let bundle = Bundle::new(meta, net)?;
        let inputs: Vec<Vec<f64>> =
            (0..64).map(|k| (0..17).map(|j| ((k * 17 + j) as f64 * 0.37).sin()).collect()).collect();
        let mut sink = 0.0;
        let mut eval = Evaluator::new(&bundle.network);
        let evaluator_forward_us = time_us(blocks, reps, |i| sink += eval.forward(&inputs[i % 64])[0]);
        let d_out = [1.0, -0.5, 0.25, 0.0, 0.5, -1.0];
        let evaluator_forward_backward_us = time_us(blocks, reps, |i| {
            sink += eval.forward(&inputs[i % 64])[0];
            sink += eval.backward(&d_out)[0];
        });
        let mut tract = TractPolicy::new(&bundle)?;
        let tract_forward_us = time_us(blocks, reps, |i| sink += tract.run(&inputs[i % 64]).expect("tract runs")[0]);
        std::hint::black_box(sink);
        rows.push(PolicyBench {
            network: name.to_string(),
            tract_forward_us,
            evaluator_forward_us,
            evaluator_forward_backward_us,
            reps,
        });
    }
    Ok(rows)
}
