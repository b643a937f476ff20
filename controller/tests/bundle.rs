//! Policy bundles: what tract computes, the differentiable evaluator computes (1e-5), and
//! the evaluator's gradient is the central finite difference (1e-4 relative).

use controller::bundle::{Activation, Bundle, BundleMeta, Evaluator, Layer, Network, Normalizer, Role, TractPolicy};

/// A small deterministic generator so the tests need no RNG crate.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn vec(&mut self, n: usize, scale: f64) -> Vec<f32> {
        (0..n).map(|_| (scale * self.next()) as f32).collect()
    }
}

fn dense(rng: &mut Lcg, inputs: usize, outputs: usize, activation: Activation) -> Layer {
    let scale = 1.5 / (inputs as f64).sqrt();
    Layer::Dense { inputs, outputs, weight: rng.vec(inputs * outputs, scale), bias: rng.vec(outputs, 0.3), activation }
}

fn mlp(rng: &mut Lcg, z: usize, pad: usize, out: usize, act: Activation) -> Network {
    Network {
        pad: rng.vec(pad, 1.0),
        layers: vec![dense(rng, z + pad, 64, act), dense(rng, 64, 64, act), dense(rng, 64, out, Activation::Identity)],
    }
}

fn lstm(rng: &mut Lcg, z: usize, out: usize) -> Network {
    let h = 64;
    Network {
        pad: vec![],
        layers: vec![
            dense(rng, z, 64, Activation::Identity),
            Layer::Lstm {
                inputs: 64,
                hidden: h,
                w: rng.vec(4 * h * 64, 0.2),
                r: rng.vec(4 * h * h, 0.2),
                b: rng.vec(8 * h, 0.2),
            },
            dense(rng, h, out, Activation::Identity),
        ],
    }
}

fn victim(net: Network, z: usize, out: usize) -> Bundle {
    let meta = BundleMeta {
        role: Role::Victim,
        env: "Test-v0".into(),
        normalizer: Normalizer { mean: vec![0.0; z], std: vec![1.0; z], eps: 1e-8, clip: 10.0 },
        action_low: vec![-1.0; out],
        action_high: vec![1.0; out],
        source: "test".into(),
    };
    Bundle::new(meta, net).unwrap()
}

fn kinds() -> Vec<(&'static str, Bundle)> {
    let mut rng = Lcg(7);
    vec![
        ("mlp-tanh", victim(mlp(&mut rng, 17, 0, 6, Activation::Tanh), 17, 6)),
        ("mlp-relu", victim(mlp(&mut rng, 11, 0, 3, Activation::Relu), 11, 3)),
        ("mlp-sigmoid-padded", victim(mlp(&mut rng, 27, 84, 8, Activation::Sigmoid), 27, 8)),
        ("lstm", victim(lstm(&mut rng, 17, 6), 17, 6)),
    ]
}

#[test]
fn evaluator_forward_equals_tract() {
    let mut rng = Lcg(11);
    for (name, bundle) in kinds() {
        let mut tract = TractPolicy::new(&bundle).unwrap();
        let mut eval = Evaluator::new(&bundle.network);
        let mut worst = 0.0f64;
        // Several steps, so an LSTM's carried state is compared too.
        for _ in 0..20 {
            let z: Vec<f64> = (0..eval.input_width()).map(|_| 3.0 * rng.next()).collect();
            let (h, c) = tract.state();
            let (h, c): (Vec<f64>, Vec<f64>) =
                (h.iter().map(|&v| v as f64).collect(), c.iter().map(|&v| v as f64).collect());
            if eval.hidden() > 0 {
                eval.set_state(&h, &c);
            }
            let ours = eval.forward(&z).to_vec();
            let theirs = tract.run(&z).unwrap().to_vec();
            for (a, b) in ours.iter().zip(&theirs) {
                worst = worst.max((a - b).abs());
            }
            if eval.hidden() > 0 {
                let (th, tc) = tract.state();
                let (eh, ec) = eval.next_state();
                for (a, b) in eh.iter().zip(th).chain(ec.iter().zip(tc)) {
                    worst = worst.max((a - *b as f64).abs());
                }
            }
        }
        eprintln!("{name}: worst |evaluator − tract| = {worst:e}");
        assert!(worst <= 1e-5, "{name}: evaluator and tract differ by {worst}");
    }
}

#[test]
fn gradient_equals_central_differences() {
    let mut rng = Lcg(13);
    for (name, bundle) in kinds() {
        let mut eval = Evaluator::new(&bundle.network);
        let hidden = eval.hidden();
        let (h, c): (Vec<f64>, Vec<f64>) =
            ((0..hidden).map(|_| 0.5 * rng.next()).collect(), (0..hidden).map(|_| rng.next()).collect());
        let z: Vec<f64> = (0..eval.input_width()).map(|_| 2.0 * rng.next()).collect();
        let w: Vec<f64> = (0..eval.output_width()).map(|_| rng.next()).collect();
        // L = w·out + ½‖out‖²: exercises both linear and quadratic terms.
        let loss = |eval: &mut Evaluator, z: &[f64]| {
            if hidden > 0 {
                eval.set_state(&h, &c);
            }
            let out = eval.forward(z);
            out.iter().zip(&w).map(|(o, w)| w * o + 0.5 * o * o).sum::<f64>()
        };
        loss(&mut eval, &z);
        let out = eval.forward(&z).to_vec();
        let d_out: Vec<f64> = out.iter().zip(&w).map(|(o, w)| w + o).collect();
        let grad = eval.backward(&d_out).to_vec();
        let mut worst = 0.0f64;
        for k in 0..z.len() {
            let step = 1e-6;
            let (mut up, mut down) = (z.clone(), z.clone());
            up[k] += step;
            down[k] -= step;
            let fd = (loss(&mut eval, &up) - loss(&mut eval, &down)) / (2.0 * step);
            let rel = (grad[k] - fd).abs() / fd.abs().max(grad[k].abs()).max(1e-3);
            worst = worst.max(rel);
        }
        eprintln!("{name}: worst relative gradient error {worst:e}");
        assert!(worst <= 1e-4, "{name}: gradient differs from finite differences by {worst}");
    }
}

#[test]
fn bundles_round_trip_and_write_atomically() {
    let dir = std::env::temp_dir().join(format!("zo-bundle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bundle) in kinds() {
        let path = dir.join(format!("{name}.onnx"));
        bundle.write(&path).unwrap();
        let back = Bundle::read(&path).unwrap();
        assert_eq!(back.network, bundle.network, "{name}");
        assert_eq!(back.meta, bundle.meta, "{name}");
        assert_eq!(back.sha256, bundle.sha256);
        assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp")));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_bundles_are_refused_with_reasons() {
    let (_, good) = kinds().remove(0);
    let err = Bundle::from_bytes(b"not onnx at all".to_vec()).unwrap_err().to_string();
    assert!(err.contains("not an ONNX model"), "{err}");
    let err = Bundle::from_bytes(good.bytes[..good.bytes.len() / 2].to_vec()).unwrap_err().to_string();
    assert!(err.contains("not an ONNX model"), "{err}");
    let err = good.check_env("HalfCheetah-v4", 17, 6).unwrap_err().to_string();
    assert!(err.contains("bundle is for Test-v0 but the plant is HalfCheetah-v4"), "{err}");
    let err = good.check_env("Test-v0", 11, 6).unwrap_err().to_string();
    assert!(err.contains("input width is 17 but Test-v0 has 11"), "{err}");
    // Missing metadata: a bare network with no zo.* keys.
    let mut meta = good.meta.clone();
    meta.normalizer.mean.pop();
    let err = Bundle::new(meta, good.network.clone()).unwrap_err().to_string();
    assert!(err.contains("zo.obs_mean") && err.contains("16 entries"), "{err}");
    let err = Bundle::read(std::path::Path::new("/nonexistent/x.onnx")).unwrap_err().to_string();
    assert!(err.contains("cannot read policy bundle"), "{err}");
}
