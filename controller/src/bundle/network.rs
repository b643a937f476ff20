//! The network inside a policy bundle as plain data: a chain of dense layers and at most
//! one single-step LSTM, which is all the paper's victims and adversaries are.
//!
//! The ONNX writer serialises this, the loader rebuilds it from the ONNX initializers
//! (never from anything but the file), and the differentiable evaluator runs it.

/// Elementwise activation after a dense layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Tanh,
    Relu,
    Sigmoid,
}

impl Activation {
    pub fn onnx_op(self) -> Option<&'static str> {
        match self {
            Activation::Identity => None,
            Activation::Tanh => Some("Tanh"),
            Activation::Relu => Some("Relu"),
            Activation::Sigmoid => Some("Sigmoid"),
        }
    }

    pub fn from_onnx_op(op: &str) -> Option<Activation> {
        match op {
            "Tanh" => Some(Activation::Tanh),
            "Relu" => Some(Activation::Relu),
            "Sigmoid" => Some(Activation::Sigmoid),
            _ => None,
        }
    }
}

/// One stage of the chain. Weights are row-major `[out][in]` like ONNX Gemm with
/// transB = 1 and PyTorch's `nn.Linear`.
#[derive(Debug, Clone, PartialEq)]
pub enum Layer {
    Dense {
        inputs: usize,
        outputs: usize,
        weight: Vec<f32>,
        bias: Vec<f32>,
        activation: Activation,
    },
    /// One LSTM step in ONNX's gate order (i, o, f, c): `w` is `[4H][inputs]`, `r` is
    /// `[4H][H]`, `b` is `[8H]` (input biases, then recurrent biases).
    Lstm {
        inputs: usize,
        hidden: usize,
        w: Vec<f32>,
        r: Vec<f32>,
        b: Vec<f32>,
    },
}

impl Layer {
    pub fn inputs(&self) -> usize {
        match self {
            Layer::Dense { inputs, .. } | Layer::Lstm { inputs, .. } => *inputs,
        }
    }
    pub fn outputs(&self) -> usize {
        match self {
            Layer::Dense { outputs, .. } => *outputs,
            Layer::Lstm { hidden, .. } => *hidden,
        }
    }
}

/// `z` (the env's observation width) → `[z, pad]` → layers → output.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Constant normalized inputs appended after z (Ant ATLA victims: the 84
    /// contact-force entries, whose raw value is 0 but whose normalizer is not trivial).
    pub pad: Vec<f32>,
    pub layers: Vec<Layer>,
}

impl Network {
    pub fn input_width(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs()) - self.pad.len()
    }
    pub fn output_width(&self) -> usize {
        self.layers.last().map_or(0, Layer::outputs)
    }
    /// The LSTM's hidden size, if the network is recurrent.
    pub fn hidden(&self) -> Option<usize> {
        self.layers.iter().find_map(|l| match l {
            Layer::Lstm { hidden, .. } => Some(*hidden),
            _ => None,
        })
    }
}

/// PyTorch LSTM gate blocks (i, f, g, o) reordered to ONNX's (i, o, f, c).
pub fn torch_gates_to_onnx(rows: &[f32], hidden: usize) -> Vec<f32> {
    let block = rows.len() / 4;
    debug_assert_eq!(block % hidden, 0);
    [0, 3, 1, 2].iter().flat_map(|&g| rows[g * block..(g + 1) * block].iter().copied()).collect()
}
