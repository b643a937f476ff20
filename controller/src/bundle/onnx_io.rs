//! ONNX serialisation of a [`Network`] and back. The reader accepts exactly the chain the
//! writer produces (Concat pad → Gemm/activation … → Reshape/LSTM/Reshape → Gemm …) and
//! names anything else, so an unsupported graph fails at load time rather than giving a
//! wrong gradient.

use std::collections::HashMap;

use prost::Message;
use tract_onnx::pb;

use super::BundleError;
use super::network::{Activation, Layer, Network};

pub const INPUT_Z: &str = "z";
pub const INPUT_H: &str = "h_in";
pub const INPUT_C: &str = "c_in";
pub const OUTPUT_MEAN: &str = "mean";
pub const OUTPUT_H: &str = "h_out";
pub const OUTPUT_C: &str = "c_out";
const OPSET: i64 = 13;

fn float_tensor(name: &str, dims: &[usize], data: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: pb::tensor_proto::DataType::Float as i32,
        raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

fn int64_tensor(name: &str, data: &[i64]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: vec![data.len() as i64],
        data_type: pb::tensor_proto::DataType::Int64 as i32,
        raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

fn value_info(name: &str, dims: &[usize]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value as Dim};
    let shape = pb::TensorShapeProto {
        dim: dims.iter().map(|&d| Dimension { value: Some(Dim::DimValue(d as i64)), ..Default::default() }).collect(),
    };
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(shape),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn node(op: &str, inputs: &[&str], output: &[&str], attrs: Vec<pb::AttributeProto>) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        name: format!("{op}_{}", output[0]),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: output.iter().map(|s| s.to_string()).collect(),
        attribute: attrs,
        ..Default::default()
    }
}

fn int_attr(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        i: v,
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        ..Default::default()
    }
}

/// Serialises `net` with `metadata` (key → value) into ONNX bytes.
pub fn write(net: &Network, metadata: &[(String, String)]) -> Vec<u8> {
    let mut g = pb::GraphProto { name: "zo_policy".into(), ..Default::default() };
    let z_width = net.input_width();
    g.input.push(value_info(INPUT_Z, &[1, z_width]));
    let mut current = INPUT_Z.to_string();
    if !net.pad.is_empty() {
        g.initializer.push(float_tensor("pad", &[1, net.pad.len()], &net.pad));
        g.node.push(node("Concat", &[INPUT_Z, "pad"], &["padded"], vec![int_attr("axis", 1)]));
        current = "padded".into();
    }
    let last = net.layers.len() - 1;
    for (k, layer) in net.layers.iter().enumerate() {
        let out_name =
            |stage: &str| if k == last && stage == "final" { OUTPUT_MEAN.to_string() } else { format!("{stage}{k}") };
        match layer {
            Layer::Dense { inputs, outputs, weight, bias, activation } => {
                let (w, b) = (format!("dense{k}.weight"), format!("dense{k}.bias"));
                g.initializer.push(float_tensor(&w, &[*outputs, *inputs], weight));
                g.initializer.push(float_tensor(&b, &[*outputs], bias));
                let gemm_out = if activation.onnx_op().is_none() { out_name("final") } else { format!("gemm{k}") };
                g.node.push(node("Gemm", &[&current, &w, &b], &[&gemm_out], vec![int_attr("transB", 1)]));
                current = gemm_out;
                if let Some(op) = activation.onnx_op() {
                    let act_out = out_name("final");
                    g.node.push(node(op, &[&current], &[&act_out], vec![]));
                    current = act_out;
                }
            }
            Layer::Lstm { inputs, hidden, w, r, b } => {
                let h = *hidden;
                g.input.push(value_info(INPUT_H, &[1, 1, h]));
                g.input.push(value_info(INPUT_C, &[1, 1, h]));
                g.initializer.push(int64_tensor("seq_shape", &[1, 1, *inputs as i64]));
                g.initializer.push(int64_tensor("hidden_shape", &[1, h as i64]));
                g.initializer.push(float_tensor("lstm.W", &[1, 4 * h, *inputs], w));
                g.initializer.push(float_tensor("lstm.R", &[1, 4 * h, h], r));
                g.initializer.push(float_tensor("lstm.B", &[1, 8 * h], b));
                g.node.push(node("Reshape", &[&current, "seq_shape"], &["lstm_x"], vec![]));
                g.node.push(node(
                    "LSTM",
                    &["lstm_x", "lstm.W", "lstm.R", "lstm.B", "", INPUT_H, INPUT_C],
                    &["lstm_y", OUTPUT_H, OUTPUT_C],
                    vec![int_attr("hidden_size", h as i64)],
                ));
                let reshaped = out_name("final");
                g.node.push(node("Reshape", &[OUTPUT_H, "hidden_shape"], &[&reshaped], vec![]));
                current = reshaped;
            }
        }
    }
    g.output.push(value_info(OUTPUT_MEAN, &[1, net.output_width()]));
    if let Some(h) = net.hidden() {
        g.output.push(value_info(OUTPUT_H, &[1, 1, h]));
        g.output.push(value_info(OUTPUT_C, &[1, 1, h]));
    }
    let model = pb::ModelProto {
        ir_version: 7,
        opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: OPSET }],
        producer_name: "zo".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(g),
        metadata_props: metadata
            .iter()
            .map(|(k, v)| pb::StringStringEntryProto { key: k.clone(), value: v.clone() })
            .collect(),
        ..Default::default()
    };
    model.encode_to_vec()
}

fn floats_of(t: &pb::TensorProto) -> Result<Vec<f32>, BundleError> {
    if t.data_type != pb::tensor_proto::DataType::Float as i32 {
        return Err(BundleError::Graph(format!("initializer '{}' is not float32", t.name)));
    }
    if !t.float_data.is_empty() {
        return Ok(t.float_data.clone());
    }
    if t.raw_data.len() % 4 != 0 {
        return Err(BundleError::Graph(format!("initializer '{}' has a partial float", t.name)));
    }
    Ok(t.raw_data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect())
}

/// What a bundle file holds: its network and metadata.
pub struct Parsed {
    pub network: Network,
    pub metadata: HashMap<String, String>,
}

/// Rebuilds the network from ONNX bytes.
pub fn read(bytes: &[u8]) -> Result<Parsed, BundleError> {
    let model = pb::ModelProto::decode(bytes).map_err(|e| BundleError::Graph(format!("not an ONNX model: {e}")))?;
    let metadata: HashMap<String, String> =
        model.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect();
    let graph = model.graph.ok_or_else(|| BundleError::Graph("ONNX model has no graph".into()))?;
    let init = Initializers(graph.initializer.iter().map(|t| (t.name.as_str(), t)).collect());
    let get = |name: &str| init.get(name);
    let mut current = INPUT_Z.to_string();
    let mut pad = vec![];
    let mut layers: Vec<Layer> = vec![];
    for n in &graph.node {
        let data_in = n.input.first().map(String::as_str).unwrap_or("");
        let chained = data_in == current || (n.op_type == "Reshape" && data_in == OUTPUT_H);
        if !chained {
            return Err(BundleError::Graph(format!(
                "node '{}' ({}) does not continue the chain from '{current}'",
                n.name, n.op_type
            )));
        }
        match n.op_type.as_str() {
            "Concat" if layers.is_empty() && pad.is_empty() => {
                let (_, p) = get(n.input.get(1).map(String::as_str).unwrap_or(""))?;
                pad = p;
            }
            "Gemm" => layers.push(gemm(n, &init)?),
            op if Activation::from_onnx_op(op).is_some() => match layers.last_mut() {
                Some(Layer::Dense { activation: a @ Activation::Identity, .. }) => {
                    *a = Activation::from_onnx_op(op).unwrap()
                }
                _ => return Err(BundleError::Graph(format!("{op} '{}' does not follow a Gemm", n.name))),
            },
            "Reshape" => {}
            "LSTM" => layers.push(lstm(n, &init)?),
            other => {
                return Err(BundleError::Graph(format!(
                    "unsupported ONNX op '{other}' (node '{}'): bundles may use Concat, Gemm, Tanh, Relu, Sigmoid, Reshape, LSTM",
                    n.name
                )));
            }
        }
        current = n
            .output
            .first()
            .cloned()
            .ok_or_else(|| BundleError::Graph(format!("node '{}' ({}) has no output", n.name, n.op_type)))?;
    }
    if current != OUTPUT_MEAN || layers.is_empty() {
        return Err(BundleError::Graph(format!("the chain ends at '{current}', not at output '{OUTPUT_MEAN}'")));
    }
    for pair in layers.windows(2) {
        if pair[0].outputs() != pair[1].inputs() {
            return Err(BundleError::Graph("layer widths do not chain".into()));
        }
    }
    Ok(Parsed { network: Network { pad, layers }, metadata })
}

/// The graph's constant tensors by name.
struct Initializers<'a>(HashMap<&'a str, &'a pb::TensorProto>);

impl Initializers<'_> {
    /// A constant's dims and values. Both come from the file: negative dims, or data that is
    /// not their product, are errors here rather than a panic in the evaluator.
    fn get(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>), BundleError> {
        let t = self.0.get(name).ok_or_else(|| {
            BundleError::Graph(format!("'{name}' is not an initializer (only constant weights are supported)"))
        })?;
        let dims: Vec<usize> = t
            .dims
            .iter()
            .map(|&d| usize::try_from(d))
            .collect::<Result<_, _>>()
            .map_err(|_| BundleError::Graph(format!("'{name}' has a negative dimension {:?}", t.dims)))?;
        let data = floats_of(t)?;
        if dims.iter().try_fold(1usize, |n, d| n.checked_mul(*d)) != Some(data.len()) {
            return Err(BundleError::Graph(format!("'{name}' has dims {dims:?} but {} values", data.len())));
        }
        Ok((dims, data))
    }
}

/// A node's `k`-th input name ("" when absent).
fn input(n: &pb::NodeProto, k: usize) -> String {
    n.input.get(k).map(String::as_str).unwrap_or("").to_string()
}

/// A Gemm node as a dense layer: x·Wᵀ + b only.
fn gemm(n: &pb::NodeProto, init: &Initializers) -> Result<Layer, BundleError> {
    let trans_b = n.attribute.iter().find(|a| a.name == "transB").map_or(0, |a| a.i);
    let other = n.attribute.iter().find(|a| matches!(a.name.as_str(), "alpha" | "beta" | "transA"));
    if trans_b != 1 || other.is_some_and(|a| (a.name == "transA" && a.i != 0) || (a.name != "transA" && a.f != 1.0)) {
        return Err(BundleError::Graph(format!("Gemm '{}' must be x·Wᵀ + b (transB = 1, alpha = beta = 1)", n.name)));
    }
    let (wd, weight) = init.get(&input(n, 1))?;
    let (_, bias) =
        init.get(n.input.get(2).ok_or_else(|| BundleError::Graph(format!("Gemm '{}' has no bias", n.name)))?)?;
    if wd.len() != 2 || bias.len() != wd[0] {
        return Err(BundleError::Graph(format!("Gemm '{}' weight {wd:?} and bias {} disagree", n.name, bias.len())));
    }
    Ok(Layer::Dense { inputs: wd[1], outputs: wd[0], weight, bias, activation: Activation::Identity })
}

/// An LSTM node as the evaluator's one forward layer (no peepholes, default activations).
fn lstm(n: &pb::NodeProto, init: &Initializers) -> Result<Layer, BundleError> {
    let (wd, w) = init.get(&input(n, 1))?;
    let (_, r) = init.get(&input(n, 2))?;
    let (_, b) = init.get(n.input.get(3).map(String::as_str).unwrap_or(""))?;
    let hidden = n
        .attribute
        .iter()
        .find(|a| a.name == "hidden_size")
        .and_then(|a| usize::try_from(a.i).ok())
        .filter(|&h| h <= 1 << 16)
        .unwrap_or(0);
    if wd.len() != 3
        || wd[0] != 1
        || wd[1] != 4 * hidden
        || w.len() != 4 * hidden * wd[2]
        || r.len() != 4 * hidden * hidden
        || b.len() != 8 * hidden
    {
        return Err(BundleError::Graph(format!(
            "LSTM '{}' must be one forward layer with hidden_size {hidden}",
            n.name
        )));
    }
    if n.attribute.iter().any(|a| matches!(a.name.as_str(), "activations" | "clip" | "input_forget" | "direction")) {
        return Err(BundleError::Graph(format!("LSTM '{}' uses attributes the evaluator does not support", n.name)));
    }
    Ok(Layer::Lstm { inputs: wd[2], hidden, w, r, b })
}
