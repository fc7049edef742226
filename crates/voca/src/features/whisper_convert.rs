//! Converting Whisper's encoder from a CTranslate2 model file to an ONNX graph tract runs.
//!
//! A CTranslate2 `model.bin` is a flat list of named tensors: `u32` binary version, the spec
//! name, `u32` revision, `u32` variable count, then per variable its name, `u8` rank, `u32` per
//! dimension, `u8` dtype code, `u32` byte count and the raw little-endian bytes; strings are a
//! `u16` length and bytes padded with NUL. Only the encoder's variables are used.
//!
//! The graph written is Whisper's encoder exactly: two GELU convolutions over the 80-band
//! log-mel (the second with stride 2, so 100 mel frames per second become 50 feature frames),
//! sinusoidal position encodings, four pre-norm transformer blocks (6-head self-attention,
//! 1536-wide GELU MLP), a final layer norm. Input `mel` is `[1, 80, M]` for any `M ≤ 3000`;
//! output `features` is `[1, ceil(M / 2), 384]`.

use std::collections::BTreeMap;
use std::path::Path;

use half::f16;

use crate::net::onnx::{Attr, Dim, GraphBuilder, Precision};

/// Errors reading a CTranslate2 file or converting it.
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    /// Reading the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a CTranslate2 model this reader understands.
    #[error("{path}: not a CTranslate2 model file ({reason})")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A tensor the encoder needs is missing or has another shape.
    #[error("{path}: {reason}")]
    Variable {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// Element type of a CTranslate2 variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ct2Type {
    /// 32-bit float (code 0).
    F32,
    /// 8-bit integer (code 1).
    I8,
    /// 16-bit integer (code 2).
    I16,
    /// 32-bit integer (code 3).
    I32,
    /// 16-bit float (code 4).
    F16,
    /// bfloat16 (code 5).
    BF16,
}

impl Ct2Type {
    fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0 => Ct2Type::F32,
            1 => Ct2Type::I8,
            2 => Ct2Type::I16,
            3 => Ct2Type::I32,
            4 => Ct2Type::F16,
            5 => Ct2Type::BF16,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ct2Type::I8 => 1,
            Ct2Type::I16 | Ct2Type::F16 | Ct2Type::BF16 => 2,
            Ct2Type::F32 | Ct2Type::I32 => 4,
        }
    }
}

/// One named tensor of a CTranslate2 file.
#[derive(Clone, Debug)]
pub struct Ct2Variable {
    /// Shape.
    pub shape: Vec<usize>,
    /// Element type.
    pub dtype: Ct2Type,
    /// Raw little-endian bytes.
    pub bytes: Vec<u8>,
}

impl Ct2Variable {
    /// The values as f32 (floats converted, integers cast).
    pub fn to_f32(&self) -> Vec<f32> {
        let b = &self.bytes;
        match self.dtype {
            Ct2Type::F32 => b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
            Ct2Type::F16 => b.chunks_exact(2).map(|c| f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
            Ct2Type::BF16 => b.chunks_exact(2).map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
            Ct2Type::I8 => b.iter().map(|&x| x as i8 as f32).collect(),
            Ct2Type::I16 => b.chunks_exact(2).map(|c| i16::from_le_bytes([c[0], c[1]]) as f32).collect(),
            Ct2Type::I32 => b.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32).collect(),
        }
    }
}

/// The tensors of a CTranslate2 model file.
#[derive(Clone, Debug)]
pub struct Ct2Model {
    /// Spec name, e.g. `WhisperSpec`.
    pub spec: String,
    /// Spec revision.
    pub revision: u32,
    /// Variables by name.
    pub variables: BTreeMap<String, Ct2Variable>,
    path: String,
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or("file ends early")?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, String> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Result<u32, String> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn string(&mut self) -> Result<String, String> {
        let n = self.u16()? as usize;
        let b = self.take(n)?;
        let b = b.split(|&c| c == 0).next().unwrap_or(&[]);
        String::from_utf8(b.to_vec()).map_err(|_| "a name is not UTF-8".to_string())
    }
}

impl Ct2Model {
    /// Reads `model.bin` (or a directory holding it).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConvertError> {
        let mut path = path.as_ref().to_path_buf();
        if path.is_dir() {
            path.push("model.bin");
        }
        let shown = path.display().to_string();
        let data = std::fs::read(&path).map_err(|source| ConvertError::Io { path: shown.clone(), source })?;
        Self::from_bytes(&data, &shown)
    }

    /// Parses the bytes of a `model.bin`; `path` names it in errors.
    pub fn from_bytes(data: &[u8], path: &str) -> Result<Self, ConvertError> {
        let fmt = |reason: String| ConvertError::Format { path: path.into(), reason };
        let mut r = Reader { data, pos: 0 };
        let version = r.u32().map_err(fmt)?;
        if !(5..=6).contains(&version) {
            return Err(fmt(format!("binary version {version}, expected 5 or 6")));
        }
        let spec = r.string().map_err(fmt)?;
        let revision = r.u32().map_err(fmt)?;
        let count = r.u32().map_err(fmt)? as usize;
        if count > 100_000 {
            return Err(fmt(format!("{count} variables")));
        }
        let mut variables = BTreeMap::new();
        for _ in 0..count {
            let name = r.string().map_err(fmt)?;
            let rank = r.u8().map_err(fmt)? as usize;
            let shape = (0..rank).map(|_| r.u32().map(|d| d as usize)).collect::<Result<Vec<_>, _>>().map_err(fmt)?;
            let code = r.u8().map_err(fmt)?;
            let dtype = Ct2Type::from_code(code).ok_or_else(|| fmt(format!("`{name}` has unknown type code {code}")))?;
            let nbytes = r.u32().map_err(fmt)? as usize;
            let expected = shape.iter().product::<usize>() * dtype.size();
            if nbytes != expected {
                return Err(fmt(format!("`{name}` has {nbytes} bytes, its shape {shape:?} needs {expected}")));
            }
            let bytes = r.take(nbytes).map_err(fmt)?.to_vec();
            variables.insert(name, Ct2Variable { shape, dtype, bytes });
        }
        Ok(Ct2Model { spec, revision, variables, path: path.into() })
    }

    fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, ConvertError> {
        let v = self
            .variables
            .get(name)
            .ok_or_else(|| ConvertError::Variable { path: self.path.clone(), reason: format!("variable `{name}` is missing") })?;
        if v.shape != shape {
            return Err(ConvertError::Variable {
                path: self.path.clone(),
                reason: format!("variable `{name}` has shape {:?}, expected {shape:?}", v.shape),
            });
        }
        Ok(v.to_f32())
    }
}

/// Sizes of a Whisper encoder, read from the variables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WhisperDims {
    /// Mel bands (80).
    pub n_mels: usize,
    /// Model width (384 for tiny).
    pub width: usize,
    /// Attention heads (6 for tiny).
    pub heads: usize,
    /// Transformer blocks (4 for tiny).
    pub layers: usize,
    /// Position encodings, the longest output (1500).
    pub positions: usize,
}

/// Reads the encoder's sizes from a CTranslate2 Whisper model.
pub fn whisper_dims(model: &Ct2Model) -> Result<WhisperDims, ConvertError> {
    let bad = |reason: String| ConvertError::Variable { path: model.path.clone(), reason };
    if model.spec != "WhisperSpec" {
        return Err(bad(format!("spec is `{}`, not WhisperSpec", model.spec)));
    }
    let conv1 = model.variables.get("encoder/conv1/weight").ok_or_else(|| bad("no encoder/conv1/weight".into()))?;
    let [width, n_mels, 3] = conv1.shape[..] else {
        return Err(bad(format!("encoder/conv1/weight has shape {:?}", conv1.shape)));
    };
    let heads = model.variables.get("encoder/num_heads").map(|v| v.to_f32()[0] as usize).unwrap_or(width / 64);
    let layers = (0..).take_while(|i| model.variables.contains_key(&format!("encoder/layer_{i}/ffn/linear_0/weight"))).count();
    let pos = model.variables.get("encoder/position_encodings/encodings").ok_or_else(|| bad("no position encodings".into()))?;
    if layers == 0 || heads == 0 || width % heads != 0 || pos.shape.len() != 2 || pos.shape[1] != width {
        return Err(bad(format!("inconsistent encoder: width {width}, heads {heads}, layers {layers}, positions {:?}", pos.shape)));
    }
    Ok(WhisperDims { n_mels, width, heads, layers, positions: pos.shape[0] })
}

fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0.0; w.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = w[r * cols + c];
        }
    }
    t
}

/// Writes Whisper's encoder as ONNX; weights stored at `precision` (f16 halves the file and,
/// for weights that were f16 to begin with, loses nothing).
pub fn whisper_encoder_onnx(model: &Ct2Model, precision: Precision, name: &str) -> Result<Vec<u8>, ConvertError> {
    let d = whisper_dims(model)?;
    let w = d.width;
    let mut g = GraphBuilder::new("whisper_encoder");
    g.input("mel", &[Dim::Fixed(1), Dim::Fixed(d.n_mels), Dim::Param("M")]);

    let gelu = |g: &mut GraphBuilder, x: &str| -> String {
        // exact GELU: 0.5·x·(1 + erf(x / √2))
        let (n1, n2, n3) = (g.fresh("inv_sqrt2"), g.fresh("half"), g.fresh("one"));
        let inv_sqrt2 = g.constant_f32(&n1, &[], &[std::f32::consts::FRAC_1_SQRT_2]);
        let half = g.constant_f32(&n2, &[], &[0.5]);
        let one = g.constant_f32(&n3, &[], &[1.0]);
        let (a, b, c, e, y) = (g.fresh("gelu_a"), g.fresh("gelu_b"), g.fresh("gelu_c"), g.fresh("gelu_e"), g.fresh("gelu"));
        g.node("Mul", &[x, &inv_sqrt2], &[&a], vec![]);
        g.node("Erf", &[&a], &[&b], vec![]);
        g.node("Add", &[&b, &one], &[&c], vec![]);
        g.node("Mul", &[x, &c], &[&e], vec![]);
        g.node("Mul", &[&e, &half], &[&y], vec![]);
        y
    };

    // convolutions over time
    let c1w = g.weight("conv1.w", &[w, d.n_mels, 3], &model.get("encoder/conv1/weight", &[w, d.n_mels, 3])?, precision);
    let c1b = g.weight("conv1.b", &[w], &model.get("encoder/conv1/bias", &[w])?, precision);
    g.node("Conv", &["mel", &c1w, &c1b], &["conv1"], vec![("kernel_shape", Attr::Ints(vec![3])), ("pads", Attr::Ints(vec![1, 1]))]);
    let h1 = gelu(&mut g, "conv1");
    let c2w = g.weight("conv2.w", &[w, w, 3], &model.get("encoder/conv2/weight", &[w, w, 3])?, precision);
    let c2b = g.weight("conv2.b", &[w], &model.get("encoder/conv2/bias", &[w])?, precision);
    g.node(
        "Conv",
        &[&h1, &c2w, &c2b],
        &["conv2"],
        vec![("kernel_shape", Attr::Ints(vec![3])), ("pads", Attr::Ints(vec![1, 1])), ("strides", Attr::Ints(vec![2]))],
    );
    let h2 = gelu(&mut g, "conv2");
    g.node("Transpose", &[&h2], &["tokens"], vec![("perm", Attr::Ints(vec![0, 2, 1]))]);

    // position encodings [positions, width], sliced to the sequence length
    let pos = g.weight("positions", &[d.positions, w], &model.get("encoder/position_encodings/encodings", &[d.positions, w])?, precision);
    g.node("Shape", &["tokens"], &["tokens_shape"], vec![]);
    let one_idx = g.constant_i64("idx_1", &[1]);
    g.node("Gather", &["tokens_shape", &one_idx], &["seq_len"], vec![("axis", Attr::Int(0))]);
    let zero = g.constant_i64("zero", &[0]);
    let axis0 = g.constant_i64("axis0", &[0]);
    g.node("Slice", &[&pos, &zero, "seq_len", &axis0], &["pos_used"], vec![]);
    g.node("Add", &["tokens", "pos_used"], &["x_0"], vec![]);

    let layer_norm = |g: &mut GraphBuilder, x: &str, prefix: &str, out: &str| -> Result<(), ConvertError> {
        let gamma = g.weight(&format!("{out}.gamma"), &[w], &model.get(&format!("{prefix}/gamma"), &[w])?, precision);
        let beta = g.weight(&format!("{out}.beta"), &[w], &model.get(&format!("{prefix}/beta"), &[w])?, precision);
        g.node("LayerNormalization", &[x, &gamma, &beta], &[out], vec![("axis", Attr::Int(-1)), ("epsilon", Attr::Float(1e-5))]);
        Ok(())
    };
    // x·Wᵀ + b for a CTranslate2 linear layer `weight [out, in]`
    let linear = |g: &mut GraphBuilder, x: &str, wt: &[f32], b: &[f32], n_in: usize, n_out: usize, out: &str| {
        let wn = g.weight(&format!("{out}.w"), &[n_in, n_out], &transpose(wt, n_out, n_in), precision);
        let bn = g.weight(&format!("{out}.b"), &[n_out], b, precision);
        let mm = format!("{out}.mm");
        g.node("MatMul", &[x, &wn], &[&mm], vec![]);
        g.node("Add", &[&mm, &bn], &[out], vec![]);
    };

    let dh = w / d.heads;
    let scale = 1.0 / (dh as f32).sqrt();
    let split_heads = g.constant_i64("split_heads", &[0, 0, d.heads as i64, dh as i64]);
    let merge_heads = g.constant_i64("merge_heads", &[0, 0, w as i64]);
    let mut x = "x_0".to_string();
    for l in 0..d.layers {
        let p = format!("encoder/layer_{l}");
        let n = format!("l{l}");
        // self-attention
        layer_norm(&mut g, &x, &format!("{p}/self_attention/layer_norm"), &format!("{n}.ln1"))?;
        let qkv_w = model.get(&format!("{p}/self_attention/linear_0/weight"), &[3 * w, w])?;
        let qkv_b = model.get(&format!("{p}/self_attention/linear_0/bias"), &[3 * w])?;
        // fused [q; k; v] rows; the 1/√d scale is folded into the query projection
        let mut q_w = qkv_w[..w * w].to_vec();
        let mut q_b = qkv_b[..w].to_vec();
        q_w.iter_mut().chain(q_b.iter_mut()).for_each(|v| *v *= scale);
        let ln1 = format!("{n}.ln1");
        linear(&mut g, &ln1, &q_w, &q_b, w, w, &format!("{n}.q"));
        linear(&mut g, &ln1, &qkv_w[w * w..2 * w * w], &qkv_b[w..2 * w], w, w, &format!("{n}.k"));
        linear(&mut g, &ln1, &qkv_w[2 * w * w..], &qkv_b[2 * w..], w, w, &format!("{n}.v"));
        for t in ["q", "k", "v"] {
            g.node("Reshape", &[&format!("{n}.{t}"), &split_heads], &[&format!("{n}.{t}h")], vec![]);
        }
        g.node("Transpose", &[&format!("{n}.qh")], &[&format!("{n}.qt")], vec![("perm", Attr::Ints(vec![0, 2, 1, 3]))]);
        g.node("Transpose", &[&format!("{n}.kh")], &[&format!("{n}.kt")], vec![("perm", Attr::Ints(vec![0, 2, 3, 1]))]);
        g.node("Transpose", &[&format!("{n}.vh")], &[&format!("{n}.vt")], vec![("perm", Attr::Ints(vec![0, 2, 1, 3]))]);
        g.node("MatMul", &[&format!("{n}.qt"), &format!("{n}.kt")], &[&format!("{n}.scores")], vec![]);
        g.node("Softmax", &[&format!("{n}.scores")], &[&format!("{n}.attn")], vec![("axis", Attr::Int(-1))]);
        g.node("MatMul", &[&format!("{n}.attn"), &format!("{n}.vt")], &[&format!("{n}.ctx")], vec![]);
        g.node("Transpose", &[&format!("{n}.ctx")], &[&format!("{n}.ctx_t")], vec![("perm", Attr::Ints(vec![0, 2, 1, 3]))]);
        g.node("Reshape", &[&format!("{n}.ctx_t"), &merge_heads], &[&format!("{n}.ctx_m")], vec![]);
        let o_w = model.get(&format!("{p}/self_attention/linear_1/weight"), &[w, w])?;
        let o_b = model.get(&format!("{p}/self_attention/linear_1/bias"), &[w])?;
        linear(&mut g, &format!("{n}.ctx_m"), &o_w, &o_b, w, w, &format!("{n}.attn_out"));
        let x1 = format!("{n}.x1");
        g.node("Add", &[&x, &format!("{n}.attn_out")], &[&x1], vec![]);
        // MLP
        layer_norm(&mut g, &x1, &format!("{p}/ffn/layer_norm"), &format!("{n}.ln2"))?;
        let f0_w = model.get(&format!("{p}/ffn/linear_0/weight"), &[4 * w, w])?;
        let f0_b = model.get(&format!("{p}/ffn/linear_0/bias"), &[4 * w])?;
        linear(&mut g, &format!("{n}.ln2"), &f0_w, &f0_b, w, 4 * w, &format!("{n}.fc1"));
        let act = gelu(&mut g, &format!("{n}.fc1"));
        let f1_w = model.get(&format!("{p}/ffn/linear_1/weight"), &[w, 4 * w])?;
        let f1_b = model.get(&format!("{p}/ffn/linear_1/bias"), &[w])?;
        linear(&mut g, &act, &f1_w, &f1_b, 4 * w, w, &format!("{n}.fc2"));
        let x2 = format!("{n}.x2");
        g.node("Add", &[&x1, &format!("{n}.fc2")], &[&x2], vec![]);
        x = x2;
    }
    layer_norm(&mut g, &x, "encoder/layer_norm", "features")?;
    g.output("features", &[Dim::Fixed(1), Dim::Param("T"), Dim::Fixed(w)]);
    let (width, heads, layers) = (w.to_string(), d.heads.to_string(), d.layers.to_string());
    Ok(g.to_bytes(&[
        ("voca.encoder", name),
        ("voca.encoder.fps", "50"),
        ("voca.encoder.dim", &width),
        ("voca.encoder.heads", &heads),
        ("voca.encoder.layers", &layers),
        ("voca.encoder.source", "Whisper (MIT licence), converted from a CTranslate2 model file"),
    ]))
}
