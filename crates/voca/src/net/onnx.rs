//! A small ONNX graph writer on the project's ONNX protobuf types ([`super::pb`]).
//!
//! ```
//! use voca::net::onnx::{Dim, GraphBuilder};
//! let mut g = GraphBuilder::new("double");
//! g.input("x", &[Dim::Param("B"), Dim::Fixed(3)]);
//! let two = g.constant_f32("two", &[1], &[2.0]);
//! g.node("Mul", &["x", &two], &["y"], vec![]);
//! g.output("y", &[Dim::Param("B"), Dim::Fixed(3)]);
//! let bytes = g.to_bytes(&[("purpose", "doc test")]);
//! assert!(!bytes.is_empty());
//! ```

use super::pb;
use half::f16;
use prost::Message;

/// ONNX opset the project writes.
pub const OPSET: i64 = 17;
/// ONNX IR version the project writes.
pub const IR_VERSION: i64 = 8;

/// A tensor dimension in a graph signature.
#[derive(Clone, Copy, Debug)]
pub enum Dim<'a> {
    /// A fixed size.
    Fixed(usize),
    /// A named free size, such as the batch.
    Param(&'a str),
}

/// How weights are stored in the file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// 32-bit floats.
    #[default]
    F32,
    /// 16-bit floats, cast to 32-bit when the graph is loaded (half the file size).
    F16,
}

/// An attribute value.
pub enum Attr {
    /// One integer.
    Int(i64),
    /// Integers.
    Ints(Vec<i64>),
    /// One float.
    Float(f32),
}

/// Builds an ONNX `ModelProto` node by node.
pub struct GraphBuilder {
    graph: pb::GraphProto,
    counter: usize,
}

fn value_info(name: &str, dims: &[Dim]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value};
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Dim::Fixed(n) => Value::DimValue(*n as i64),
                Dim::Param(p) => Value::DimParam(p.to_string()),
            }),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

impl GraphBuilder {
    /// Starts a graph.
    pub fn new(name: &str) -> Self {
        GraphBuilder { graph: pb::GraphProto { name: name.into(), ..Default::default() }, counter: 0 }
    }

    /// A fresh tensor name with a readable prefix.
    pub fn fresh(&mut self, prefix: &str) -> String {
        self.counter += 1;
        format!("{prefix}_{}", self.counter)
    }

    /// Declares a float input.
    pub fn input(&mut self, name: &str, dims: &[Dim]) {
        self.graph.input.push(value_info(name, dims));
    }

    /// Declares a float output.
    pub fn output(&mut self, name: &str, dims: &[Dim]) {
        self.graph.output.push(value_info(name, dims));
    }

    /// Adds a node.
    pub fn node(&mut self, op: &str, inputs: &[&str], outputs: &[&str], attrs: Vec<(&str, Attr)>) {
        use pb::attribute_proto::AttributeType as T;
        let attribute = attrs
            .into_iter()
            .map(|(name, a)| {
                let mut p = pb::AttributeProto { name: name.into(), ..Default::default() };
                match a {
                    Attr::Int(i) => {
                        p.i = i;
                        p.r#type = T::Int as i32;
                    }
                    Attr::Ints(v) => {
                        p.ints = v;
                        p.r#type = T::Ints as i32;
                    }
                    Attr::Float(f) => {
                        p.f = f;
                        p.r#type = T::Float as i32;
                    }
                }
                p
            })
            .collect();
        let name = self.fresh(op);
        self.graph.node.push(pb::NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: outputs.iter().map(|s| s.to_string()).collect(),
            name,
            op_type: op.into(),
            attribute,
            ..Default::default()
        });
    }

    /// Adds a float initializer stored at `precision`; returns the name of the f32 tensor
    /// (after a `Cast` when stored as f16).
    pub fn weight(&mut self, name: &str, shape: &[usize], data: &[f32], precision: Precision) -> String {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "weight `{name}`: shape does not match data");
        let dims = shape.iter().map(|&d| d as i64).collect();
        match precision {
            Precision::F32 => {
                self.graph.initializer.push(pb::TensorProto {
                    name: name.into(),
                    dims,
                    data_type: pb::tensor_proto::DataType::Float as i32,
                    raw_data: data.iter().flat_map(|x| x.to_le_bytes()).collect(),
                    ..Default::default()
                });
                name.into()
            }
            Precision::F16 => {
                let stored = format!("{name}.f16");
                self.graph.initializer.push(pb::TensorProto {
                    name: stored.clone(),
                    dims,
                    data_type: pb::tensor_proto::DataType::Float16 as i32,
                    raw_data: data.iter().flat_map(|x| f16::from_f32(*x).to_le_bytes()).collect(),
                    ..Default::default()
                });
                self.node("Cast", &[&stored], &[name], vec![("to", Attr::Int(pb::tensor_proto::DataType::Float as i64))]);
                name.into()
            }
        }
    }

    /// Adds a float constant (always f32).
    pub fn constant_f32(&mut self, name: &str, shape: &[usize], data: &[f32]) -> String {
        self.weight(name, shape, data, Precision::F32)
    }

    /// Adds an int64 constant, such as a shape for `Reshape`.
    pub fn constant_i64(&mut self, name: &str, data: &[i64]) -> String {
        self.graph.initializer.push(pb::TensorProto {
            name: name.into(),
            dims: vec![data.len() as i64],
            data_type: pb::tensor_proto::DataType::Int64 as i32,
            raw_data: data.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ..Default::default()
        });
        name.into()
    }

    /// Finishes the model with `metadata_props`.
    pub fn build(self, metadata: &[(&str, &str)]) -> pb::ModelProto {
        pb::ModelProto {
            ir_version: IR_VERSION,
            opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: OPSET }],
            producer_name: "voca".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            graph: Some(self.graph),
            metadata_props: metadata.iter().map(|(k, v)| pb::StringStringEntryProto { key: k.to_string(), value: v.to_string() }).collect(),
            ..Default::default()
        }
    }

    /// Finishes the model and encodes it as an `.onnx` file.
    pub fn to_bytes(self, metadata: &[(&str, &str)]) -> Vec<u8> {
        self.build(metadata).encode_to_vec()
    }
}

/// Reads a float initializer (f32 or f16, raw or typed storage) from a model, by name. A
/// name written at [`Precision::F16`] is found through its `.f16` twin.
pub fn initializer_f32(model: &pb::ModelProto, name: &str) -> Option<(Vec<usize>, Vec<f32>)> {
    let graph = model.graph.as_ref()?;
    let half_name = format!("{name}.f16");
    let t = graph.initializer.iter().find(|t| t.name == name || t.name == half_name)?;
    // dimensions that are negative or whose product overflows (a corrupt file) find nothing
    let shape: Vec<usize> = t.dims.iter().map(|&d| usize::try_from(d).ok()).collect::<Option<_>>()?;
    let n = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d))?;
    let data: Vec<f32> = match pb::tensor_proto::DataType::try_from(t.data_type).ok()? {
        pb::tensor_proto::DataType::Float if !t.raw_data.is_empty() => {
            t.raw_data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        }
        pb::tensor_proto::DataType::Float => t.float_data.clone(),
        pb::tensor_proto::DataType::Float16 if !t.raw_data.is_empty() => {
            t.raw_data.chunks_exact(2).map(|c| f16::from_le_bytes([c[0], c[1]]).to_f32()).collect()
        }
        // typed f16 storage keeps the bit patterns in int32_data
        pb::tensor_proto::DataType::Float16 => t.int32_data.iter().map(|&b| f16::from_bits(b as u16).to_f32()).collect(),
        _ => return None,
    };
    (data.len() == n).then_some((shape, data))
}

/// The `metadata_props` of a model as pairs.
pub fn metadata(model: &pb::ModelProto) -> impl Iterator<Item = (&str, &str)> {
    model.metadata_props.iter().map(|e| (e.key.as_str(), e.value.as_str()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model_with(dims: Vec<i64>, values: Vec<f32>) -> pb::ModelProto {
        let tensor = pb::TensorProto {
            name: "w".into(),
            dims,
            data_type: pb::tensor_proto::DataType::Float as i32,
            float_data: values,
            ..Default::default()
        };
        pb::ModelProto { graph: Some(pb::GraphProto { initializer: vec![tensor], ..Default::default() }), ..Default::default() }
    }

    #[test]
    fn initializers_with_impossible_dimensions_are_not_found() {
        assert_eq!(initializer_f32(&model_with(vec![2, 2], vec![1.0; 4]), "w"), Some((vec![2, 2], vec![1.0; 4])));
        // a product that overflows (found by fuzzing: a panic in builds with overflow checks)
        assert_eq!(initializer_f32(&model_with(vec![i64::MAX, 4], vec![1.0; 4]), "w"), None);
        assert_eq!(initializer_f32(&model_with(vec![1 << 40, 1 << 40], vec![]), "w"), None);
        // negative dimensions
        assert_eq!(initializer_f32(&model_with(vec![-1, -4], vec![1.0; 4]), "w"), None);
        assert_eq!(initializer_f32(&model_with(vec![2, 2], vec![1.0; 3]), "w"), None);
    }
}
