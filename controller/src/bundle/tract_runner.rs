//! tract inference on a bundle: the engine of record that the differentiable evaluator is
//! checked against, and what the real-time controller process runs.

use tract_onnx::prelude::*;

use super::{Bundle, BundleError, onnx_io};

/// A bundle compiled by tract, with its recurrent state.
#[derive(Debug)]
pub struct TractPolicy {
    state: TypedSimpleState,
    z_width: usize,
    hidden: usize,
    h: Vec<f32>,
    c: Vec<f32>,
    output: Vec<f64>,
}

fn tract_err(e: impl std::fmt::Display) -> BundleError {
    BundleError::Tract(format!("{e:#}"))
}

impl TractPolicy {
    pub fn new(bundle: &Bundle) -> Result<TractPolicy, BundleError> {
        let plan = tract_onnx::onnx()
            .model_for_read(&mut &bundle.bytes[..])
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(tract_err)?;
        let state = plan.spawn().map_err(tract_err)?;
        let hidden = bundle.network.hidden().unwrap_or(0);
        Ok(TractPolicy {
            state,
            z_width: bundle.network.input_width(),
            hidden,
            h: vec![0.0; hidden],
            c: vec![0.0; hidden],
            output: vec![0.0; bundle.network.output_width()],
        })
    }

    /// Zeroes the recurrent state (episode start).
    pub fn reset(&mut self) {
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.c.iter_mut().for_each(|v| *v = 0.0);
    }

    pub fn state(&self) -> (&[f32], &[f32]) {
        (&self.h, &self.c)
    }

    /// Runs one step on z, advancing the recurrent state; returns the graph's `mean`.
    pub fn run(&mut self, z: &[f64]) -> Result<&[f64], BundleError> {
        assert_eq!(z.len(), self.z_width);
        let z32: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let mut inputs: TVec<TValue> = tvec![Tensor::from_shape(&[1, self.z_width], &z32).map_err(tract_err)?.into()];
        if self.hidden > 0 {
            inputs.push(Tensor::from_shape(&[1, 1, self.hidden], &self.h).map_err(tract_err)?.into());
            inputs.push(Tensor::from_shape(&[1, 1, self.hidden], &self.c).map_err(tract_err)?.into());
        }
        let outputs = self.state.run(inputs).map_err(tract_err);
        clear_upper_vector_state();
        let outputs = outputs?;
        let mean = outputs[0].to_plain_array_view::<f32>().map_err(tract_err)?;
        for (o, m) in self.output.iter_mut().zip(mean.iter()) {
            *o = *m as f64;
        }
        if self.hidden > 0 {
            // Outputs come in the graph's declared order: mean, h_out, c_out.
            debug_assert_eq!(onnx_io::OUTPUT_H, "h_out");
            let (h, c) = (
                outputs[1].to_plain_array_view::<f32>().map_err(tract_err)?,
                outputs[2].to_plain_array_view::<f32>().map_err(tract_err)?,
            );
            self.h.iter_mut().zip(h.iter()).for_each(|(d, s)| *d = *s);
            self.c.iter_mut().zip(c.iter()).for_each(|(d, s)| *d = *s);
        }
        Ok(&self.output)
    }
}

/// tract's AVX kernels return with the upper halves of the YMM registers dirty; on Intel
/// CPUs every later SSE-encoded instruction (all of our baseline-x86-64 code, the
/// evaluator included) then pays a state-transition penalty, measured here as a 7×
/// slowdown of the evaluator. `vzeroupper` after each call restores full speed.
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU supports AVX, so VZEROUPPER exists; it only zeroes the upper
        // register halves, which no live Rust value occupies between statements.
        unsafe { std::arch::x86_64::_mm256_zeroupper() };
    }
}
