//! The VOCA network of the paper's Table 1, as weights and as an ONNX graph.
//!
//! ```text
//! features [B,16,1,D] ─ BatchNorm ─┐
//! style [B,8] ─ tile over time ────┴─ concat ─ Conv 3×1/2 (32) ReLU ─ Conv (32) ReLU
//!   ─ Conv (64) ReLU ─ Conv (64) ReLU ─ flatten ─ concat style ─ FC 128 tanh ─ FC 50 ─► code
//! code ─ FC N·3 ─► offsets [B,N,3]      code ─ FC 52 ─► arkit      code ─ FC 3 ─► jaw
//! ```
//! Convolutions run over time with TensorFlow's `SAME` padding (one zero row at the end for
//! stride 2 and kernel 3), as in the reference implementation.

use serde::{Deserialize, Serialize};

use super::onnx::{Attr, Dim, GraphBuilder, Precision, initializer_f32, metadata};
use crate::{CODE_DIM, NUM_STYLES, WINDOW};

/// Filters of the four time convolutions.
pub const CONV_FILTERS: [usize; 4] = [32, 32, 64, 64];
/// Units of the first fully connected layer.
pub const FC1_UNITS: usize = 128;
/// Layer widths of a network: the four convolutions' filters and the first fully connected
/// layer's units. VOCA's ([`VOCA_WIDTHS`]) unless a model file says otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Widths {
    /// Filters of the four time convolutions.
    pub conv: [usize; 4],
    /// Units of the first fully connected layer.
    pub fc1: usize,
}

/// The paper's widths.
pub const VOCA_WIDTHS: Widths = Widths { conv: CONV_FILTERS, fc1: FC1_UNITS };

fn voca_widths() -> Widths {
    VOCA_WIDTHS
}

/// Epsilon of the input batch normalisation.
pub const BN_EPSILON: f32 = 1e-5;

/// A convolution over time with kernel 3×1 and stride 2: `weight [out, in, 3]`, `bias [out]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvLayer {
    /// Output channels.
    pub out_channels: usize,
    /// Input channels.
    pub in_channels: usize,
    /// `[out, in, 3]`, row-major.
    pub weight: Vec<f32>,
    /// `[out]`.
    pub bias: Vec<f32>,
}

/// A fully connected layer `y = W x + b`: `weight [out, in]`, `bias [out]`.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearLayer {
    /// Output size.
    pub out_features: usize,
    /// Input size.
    pub in_features: usize,
    /// `[out, in]`, row-major.
    pub weight: Vec<f32>,
    /// `[out]`.
    pub bias: Vec<f32>,
}

impl LinearLayer {
    /// A zero layer.
    pub fn zeros(out_features: usize, in_features: usize) -> Self {
        LinearLayer { out_features, in_features, weight: vec![0.0; out_features * in_features], bias: vec![0.0; out_features] }
    }

    /// `y = W x + b` for one vector.
    pub fn apply(&self, x: &[f32], y: &mut [f32]) {
        debug_assert_eq!(x.len(), self.in_features);
        for (o, yo) in y.iter_mut().enumerate() {
            let row = &self.weight[o * self.in_features..(o + 1) * self.in_features];
            *yo = self.bias[o] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f32>();
        }
    }
}

/// What a model file says about itself, stored as JSON in the ONNX `metadata_props` under
/// the key `voca`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    /// Name of the speech encoder the network was trained on (see
    /// [`crate::features::encoder_by_name`]).
    pub encoder: String,
    /// Feature dimension D.
    pub feature_dim: usize,
    /// Feature frame rate of that encoder.
    pub feature_fps: f32,
    /// Number of vertices of the head topology the offsets are for.
    pub vertex_count: usize,
    /// Names of the 8 styles.
    pub styles: Vec<String>,
    /// Names of the ARKit-style expression weights output (may be empty).
    pub arkit_names: Vec<String>,
    /// Whether the model outputs a jaw rotation (axis-angle, radians).
    pub has_jaw: bool,
    /// Name of the head the model was trained for.
    pub head: String,
    /// Free text: data, training, licence.
    pub description: String,
    /// 60 fps feature rows each window reads after its own frame (the window is W = 16 rows):
    /// 7 for VOCA's centred window, fewer for a model that answers live speech sooner. Absent
    /// in older files, which are centred.
    #[serde(default = "centred_ahead")]
    pub window_ahead: usize,
    /// Layer widths (VOCA's in files that do not say).
    #[serde(default = "voca_widths")]
    pub widths: Widths,
}

#[cfg(test)]
impl ModelMeta {
    /// A live model's description for the crate's tests: 80-d frame-local log-mel features, 8
    /// styles, a head of 4 vertices with no ARKit shapes or jaw.
    pub(crate) fn live_for_tests(window_ahead: usize, widths: Widths) -> ModelMeta {
        ModelMeta {
            encoder: crate::features::LogMel::LIVE.into(),
            feature_dim: 80,
            feature_fps: 100.0,
            vertex_count: 4,
            styles: (0..8).map(|i| format!("s{i}")).collect(),
            arkit_names: Vec::new(),
            has_jaw: false,
            head: "t".into(),
            description: String::new(),
            window_ahead,
            widths,
        }
    }
}

fn centred_ahead() -> usize {
    super::windows::CENTRED_AHEAD
}

/// All parameters of the network, with its batch-norm statistics folded for inference.
#[derive(Clone, Debug, PartialEq)]
pub struct VocaWeights {
    /// Self-description.
    pub meta: ModelMeta,
    /// Batch norm on the input features: running mean `[D]`.
    pub bn_mean: Vec<f32>,
    /// Running variance `[D]`.
    pub bn_var: Vec<f32>,
    /// Scale `[D]`.
    pub bn_gamma: Vec<f32>,
    /// Shift `[D]`.
    pub bn_beta: Vec<f32>,
    /// The four convolutions.
    pub conv: [ConvLayer; 4],
    /// FC 128 (tanh) on `[conv4 flattened (64), style (8)]`.
    pub fc1: LinearLayer,
    /// FC 50 (linear): the code.
    pub fc2: LinearLayer,
    /// Decoder to vertex offsets: `[N·3, 50]`.
    pub decoder: LinearLayer,
    /// ARKit weights head `[K, 50]` (K may be 0).
    pub arkit: LinearLayer,
    /// Jaw rotation head `[3, 50]`.
    pub jaw: LinearLayer,
    /// The speech-presence gate on the codes (silence is rest), when the model has one: JSON in
    /// the file's `voca.gate` metadata, applied by [`crate::net::VocaModel::codes`].
    pub gate: Option<super::SpeechGate>,
    /// The emotions, when the model has them: JSON in the file's `voca.emotions` metadata
    /// ([`crate::emotion`]).
    pub emotions: Option<crate::emotion::EmotionLayer>,
    /// The seal layer on the codes (bilabials that seal), when the model has one: JSON in the
    /// file's `voca.seal` metadata, applied by [`crate::net::VocaModel::codes`] after the gate.
    pub seal: Option<super::SealLayer>,
    /// The labiodental layer on the codes (the lower lip against the upper incisors at /f v/),
    /// when the model has one: a [`super::SealLayer`] whose rows are the vector from the upper
    /// incisor edge to a lower-lip vertex, JSON in the file's `voca.tuck` metadata, applied by
    /// [`crate::net::VocaModel::codes`] after the seal layer.
    pub tuck: Option<super::SealLayer>,
}

/// A small deterministic generator (SplitMix64) so initial weights are reproducible.
#[derive(Clone, Debug)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
}

impl VocaWeights {
    /// Glorot-uniform initial weights (zero biases, identity batch norm, zero decoder), as a
    /// trainer starts from. Deterministic for a seed.
    pub fn init(meta: ModelMeta, seed: u64) -> Self {
        let mut rng = SplitMix(seed);
        let d = meta.feature_dim;
        let mut glorot = |fan_in: usize, fan_out: usize, n: usize| -> Vec<f32> {
            let a = (6.0 / (fan_in + fan_out) as f32).sqrt();
            (0..n).map(|_| a * rng.uniform()).collect()
        };
        let mut in_ch = d + NUM_STYLES;
        let widths = meta.widths;
        let conv = widths.conv.map(|out| {
            let l = ConvLayer {
                out_channels: out,
                in_channels: in_ch,
                weight: glorot(in_ch * 3, out * 3, out * in_ch * 3),
                bias: vec![0.0; out],
            };
            in_ch = out;
            l
        });
        let fc1_in = widths.conv[3] + NUM_STYLES;
        let fc1 = LinearLayer {
            out_features: widths.fc1,
            in_features: fc1_in,
            weight: glorot(fc1_in, widths.fc1, widths.fc1 * fc1_in),
            bias: vec![0.0; widths.fc1],
        };
        let fc2 = LinearLayer {
            out_features: CODE_DIM,
            in_features: widths.fc1,
            weight: glorot(widths.fc1, CODE_DIM, CODE_DIM * widths.fc1),
            bias: vec![0.0; CODE_DIM],
        };
        let n3 = meta.vertex_count * 3;
        let k = meta.arkit_names.len();
        VocaWeights {
            bn_mean: vec![0.0; d],
            bn_var: vec![1.0; d],
            bn_gamma: vec![1.0; d],
            bn_beta: vec![0.0; d],
            conv,
            fc1,
            fc2,
            decoder: LinearLayer::zeros(n3, CODE_DIM),
            arkit: LinearLayer::zeros(k, CODE_DIM),
            jaw: LinearLayer::zeros(3, CODE_DIM),
            gate: None,
            emotions: None,
            seal: None,
            tuck: None,
            meta,
        }
    }

    /// Initial weights with every layer random, decoders and batch-norm statistics included:
    /// a small untrained network for tests and benchmarks. Deterministic for a seed.
    pub fn random(meta: ModelMeta, seed: u64) -> Self {
        let mut w = Self::init(meta, seed);
        let mut rng = SplitMix(seed ^ 0x5EED);
        let mut fill = |v: &mut Vec<f32>, scale: f32, offset: f32| v.iter_mut().for_each(|x| *x = offset + scale * rng.uniform());
        fill(&mut w.bn_mean, 0.5, 0.0);
        fill(&mut w.bn_var, 0.5, 1.0);
        fill(&mut w.bn_gamma, 0.2, 1.0);
        fill(&mut w.bn_beta, 0.2, 0.0);
        for c in w.conv.iter_mut() {
            fill(&mut c.bias, 0.1, 0.0);
        }
        fill(&mut w.fc1.bias, 0.1, 0.0);
        fill(&mut w.fc2.bias, 0.1, 0.0);
        fill(&mut w.decoder.weight, 1e-3, 0.0);
        fill(&mut w.decoder.bias, 1e-4, 0.0);
        fill(&mut w.arkit.weight, 0.1, 0.0);
        fill(&mut w.arkit.bias, 0.1, 0.0);
        fill(&mut w.jaw.weight, 0.05, 0.0);
        w
    }

    /// Checks that every array has the size its layer needs.
    pub fn validate(&self) -> Result<(), String> {
        let d = self.meta.feature_dim;
        if self.meta.window_ahead >= WINDOW {
            return Err(format!("window_ahead {} must be below the window's {WINDOW} rows", self.meta.window_ahead));
        }
        for (what, v) in [("bn_mean", &self.bn_mean), ("bn_var", &self.bn_var), ("bn_gamma", &self.bn_gamma), ("bn_beta", &self.bn_beta)] {
            if v.len() != d {
                return Err(format!("{what} has {} values, feature dimension is {d}", v.len()));
            }
        }
        let mut in_ch = d + NUM_STYLES;
        let widths = self.meta.widths;
        if widths.conv.contains(&0) || widths.fc1 == 0 {
            return Err(format!("layer widths {widths:?} must be positive"));
        }
        for (i, (c, &f)) in self.conv.iter().zip(&widths.conv).enumerate() {
            if c.out_channels != f || c.in_channels != in_ch || c.weight.len() != f * in_ch * 3 || c.bias.len() != f {
                return Err(format!("conv{} must be {f}×{in_ch}×3", i + 1));
            }
            in_ch = f;
        }
        let lin = |name: &str, l: &LinearLayer, out: usize, inp: usize| {
            if l.out_features != out || l.in_features != inp || l.weight.len() != out * inp || l.bias.len() != out {
                Err(format!("{name} must be {out}×{inp}, is {}×{} with {} weights", l.out_features, l.in_features, l.weight.len()))
            } else {
                Ok(())
            }
        };
        lin("fc1", &self.fc1, widths.fc1, widths.conv[3] + NUM_STYLES)?;
        lin("fc2", &self.fc2, CODE_DIM, widths.fc1)?;
        lin("decoder", &self.decoder, self.meta.vertex_count * 3, CODE_DIM)?;
        lin("arkit", &self.arkit, self.meta.arkit_names.len(), CODE_DIM)?;
        lin("jaw", &self.jaw, 3, CODE_DIM)?;
        if self.meta.styles.len() != NUM_STYLES {
            return Err(format!("a model has {NUM_STYLES} styles, meta names {}", self.meta.styles.len()));
        }
        if let Some(g) = &self.gate {
            g.validate(d)?;
        }
        if let Some(e) = &self.emotions {
            e.validate()?;
        }
        if let Some(s) = &self.seal {
            s.validate()?;
            s.validate_features(d, self.meta.window_ahead).map_err(|e| format!("seal layer: {e}"))?;
        }
        if let Some(s) = &self.tuck {
            s.validate().and_then(|()| s.validate_features(d, self.meta.window_ahead)).map_err(|e| format!("labiodental layer: {e}"))?;
        }
        Ok(())
    }

    /// Reads the weights from the bytes of a model file written by [`VocaWeights::to_onnx`].
    pub fn from_onnx_bytes(bytes: &[u8]) -> Result<Self, String> {
        use prost::Message;
        let proto = super::pb::ModelProto::decode(bytes).map_err(|e| format!("not an ONNX model: {e}"))?;
        Self::from_onnx(&proto)
    }

    /// Reads the weights back from a model file written by [`VocaWeights::to_onnx`].
    pub fn from_onnx(proto: &super::pb::ModelProto) -> Result<Self, String> {
        let meta_json = metadata(proto)
            .find(|(k, _)| *k == "voca")
            .map(|(_, v)| v.to_string())
            .ok_or("ONNX model without `voca` metadata: not a VOCA model")?;
        let meta: ModelMeta = serde_json::from_str(&meta_json).map_err(|e| format!("bad `voca` metadata: {e}"))?;
        let get = |name: &str| initializer_f32(proto, name).map(|(_, v)| v).ok_or_else(|| format!("no `{name}` initializer"));
        let d = meta.feature_dim;
        let mut in_ch = d + NUM_STYLES;
        let mut conv = Vec::new();
        for (i, &out) in meta.widths.conv.iter().enumerate() {
            conv.push(ConvLayer {
                out_channels: out,
                in_channels: in_ch,
                weight: get(&format!("conv{}.weight", i + 1))?,
                bias: get(&format!("conv{}.bias", i + 1))?,
            });
            in_ch = out;
        }
        let lin = |name: &str, out: usize, inp: usize| -> Result<LinearLayer, String> {
            if out == 0 {
                return Ok(LinearLayer::zeros(0, inp));
            }
            Ok(LinearLayer {
                out_features: out,
                in_features: inp,
                weight: get(&format!("{name}.weight"))?,
                bias: get(&format!("{name}.bias"))?,
            })
        };
        let w = VocaWeights {
            bn_mean: get("bn.mean")?,
            bn_var: get("bn.var")?,
            bn_gamma: get("bn.gamma")?,
            bn_beta: get("bn.beta")?,
            conv: conv.try_into().expect("four layers"),
            fc1: lin("fc1", meta.widths.fc1, meta.widths.conv[3] + NUM_STYLES)?,
            fc2: lin("fc2", CODE_DIM, meta.widths.fc1)?,
            decoder: lin("decoder", meta.vertex_count * 3, CODE_DIM)?,
            arkit: lin("arkit", meta.arkit_names.len(), CODE_DIM)?,
            jaw: if meta.has_jaw { lin("jaw", 3, CODE_DIM)? } else { LinearLayer::zeros(3, CODE_DIM) },
            gate: match metadata(proto).find(|(k, _)| *k == "voca.gate") {
                Some((_, v)) => Some(serde_json::from_str(v).map_err(|e| format!("bad `voca.gate` metadata: {e}"))?),
                None => None,
            },
            emotions: match metadata(proto).find(|(k, _)| *k == "voca.emotions") {
                Some((_, v)) => Some(serde_json::from_str(v).map_err(|e| format!("bad `voca.emotions` metadata: {e}"))?),
                None => None,
            },
            seal: match metadata(proto).find(|(k, _)| *k == "voca.seal") {
                Some((_, v)) => Some(serde_json::from_str(v).map_err(|e| format!("bad `voca.seal` metadata: {e}"))?),
                None => None,
            },
            tuck: match metadata(proto).find(|(k, _)| *k == "voca.tuck") {
                Some((_, v)) => Some(serde_json::from_str(v).map_err(|e| format!("bad `voca.tuck` metadata: {e}"))?),
                None => None,
            },
            meta,
        };
        w.validate()?;
        Ok(w)
    }

    /// The encoder factorised for running the 8 one-hot styles on shared features, exactly
    /// equal to the paper's graph: `features [F,16,1,D]` → `code [F,8,50]`.
    ///
    /// The style one-hot enters the network only through linear maps (the first convolution and
    /// the first fully connected layer), so its contribution is a per-style bias: the first
    /// convolution over the features runs once per frame instead of once per style, and no
    /// style input is needed. Convolutions are written as matrix products over time-major
    /// data (taps 0 and 1 of output `p` are input rows `2p, 2p+1`, a reshape; tap 2 is row
    /// `2p+2`, the `SAME` padding row for the last output), which tract runs faster than
    /// its convolution path for these 1-pixel-wide images.
    pub fn to_styles_onnx(&self) -> Result<Vec<u8>, String> {
        self.validate()?;
        let d = self.meta.feature_dim;
        let f = Dim::Param("F");
        let c1 = &self.conv[0];
        let (o1, cin) = (c1.out_channels, c1.in_channels);
        let l1 = WINDOW / 2; // positions after the first convolution
        let mut g = GraphBuilder::new("voca_styles");
        g.input("features", &[f, Dim::Fixed(WINDOW), Dim::Fixed(1), Dim::Fixed(d)]);
        let shape3 = g.constant_i64("features.shape3", &[-1, WINDOW as i64, d as i64]);
        g.node("Reshape", &["features", &shape3], &["x"], vec![]);
        // batch norm as a per-feature affine map
        let (scale, shift) = self.bn_affine();
        let sc = g.constant_f32("bn.scale", &[d], &scale);
        let sh = g.constant_f32("bn.shift", &[d], &shift);
        g.node("Mul", &["x", &sc], &["x_scaled"], vec![]);
        g.node("Add", &["x_scaled", &sh], &["x_bn"], vec![]);
        // first convolution over the feature channels only
        let conv_x = ConvLayer {
            out_channels: o1,
            in_channels: d,
            weight: (0..o1).flat_map(|o| c1.weight[o * cin * 3..(o * cin + d) * 3].iter().copied()).collect(),
            bias: vec![0.0; o1],
        };
        time_conv(&mut g, "conv1x", &conv_x, "x_bn", WINDOW, "c1x");
        let table = self.conv1_style_table();
        let table = g.constant_f32("conv1.style_table", &[1, NUM_STYLES, l1, o1], &table);
        let shape4 = g.constant_i64("c1x.shape4", &[-1, 1, l1 as i64, o1 as i64]);
        g.node("Reshape", &["c1x", &shape4], &["c1x4"], vec![]);
        g.node("Add", &["c1x4", &table], &["c1s"], vec![]);
        let rows = g.constant_i64("c1.rows", &[-1, l1 as i64, o1 as i64]);
        g.node("Reshape", &["c1s", &rows], &["conv1_pre"], vec![]);
        g.node("Relu", &["conv1_pre"], &["conv1"], vec![]);
        let mut prev = "conv1".to_string();
        let mut len = l1;
        for (i, c) in self.conv.iter().enumerate().skip(1) {
            let pre = format!("conv{}_pre", i + 1);
            time_conv(&mut g, &format!("conv{}", i + 1), c, &prev, len, &pre);
            let out = format!("conv{}", i + 1);
            g.node("Relu", &[&pre], &[&out], vec![]);
            prev = out;
            len = len.div_ceil(2);
        }
        // FC 128 on [conv4, style]: the style part is a per-style bias
        let (c4, fc1_units) = (self.meta.widths.conv[3], self.meta.widths.fc1);
        let shape3 = g.constant_i64("conv4.shape3", &[-1, NUM_STYLES as i64, c4 as i64]);
        g.node("Reshape", &[&prev, &shape3], &["h"], vec![]);
        let fin = self.fc1.in_features;
        let w1t: Vec<f32> = (0..c4).flat_map(|i| (0..fc1_units).map(move |o| (o, i))).map(|(o, i)| self.fc1.weight[o * fin + i]).collect();
        let w1t = g.constant_f32("fc1h.weight_t", &[c4, fc1_units], &w1t);
        g.node("MatMul", &["h", &w1t], &["fc1h"], vec![]);
        let t1: Vec<f32> = (0..NUM_STYLES)
            .flat_map(|k| (0..fc1_units).map(move |o| (k, o)))
            .map(|(k, o)| self.fc1.bias[o] + self.fc1.weight[o * fin + c4 + k])
            .collect();
        let t1 = g.constant_f32("fc1.style_table", &[1, NUM_STYLES, fc1_units], &t1);
        g.node("Add", &["fc1h", &t1], &["fc1_pre"], vec![]);
        g.node("Tanh", &["fc1_pre"], &["fc1"], vec![]);
        let w2t: Vec<f32> =
            (0..fc1_units).flat_map(|i| (0..CODE_DIM).map(move |o| (o, i))).map(|(o, i)| self.fc2.weight[o * fc1_units + i]).collect();
        let w2t = g.constant_f32("fc2.weight_t", &[fc1_units, CODE_DIM], &w2t);
        g.node("MatMul", &["fc1", &w2t], &["fc2"], vec![]);
        let b2 = g.constant_f32("fc2.bias", &[CODE_DIM], &self.fc2.bias);
        g.node("Add", &["fc2", &b2], &["code"], vec![]);
        g.output("code", &[f, Dim::Fixed(NUM_STYLES), Dim::Fixed(CODE_DIM)]);
        Ok(g.to_bytes(&[]))
    }

    /// Batch norm as a per-feature affine map `x · scale + shift`.
    pub(crate) fn bn_affine(&self) -> (Vec<f32>, Vec<f32>) {
        let d = self.meta.feature_dim;
        let scale: Vec<f32> = (0..d).map(|i| self.bn_gamma[i] / (self.bn_var[i] + BN_EPSILON).sqrt()).collect();
        let shift: Vec<f32> = (0..d).map(|i| self.bn_beta[i] - self.bn_mean[i] * scale[i]).collect();
        (scale, shift)
    }

    /// Whether the convolutions read the style: false when the first convolution's style
    /// weights are all zero (a network distilled with the style in FC 1 only), so that every
    /// style's convolutions compute the same and the runtime computes them once for all 8.
    pub fn convs_read_style(&self) -> bool {
        let c1 = &self.conv[0];
        (0..c1.out_channels).any(|o| c1.weight[self.conv1_style_weights(o)].iter().any(|&x| x != 0.0))
    }

    /// Sets the first convolution's style weights to zero: the style then acts through FC 1
    /// alone ([`VocaWeights::convs_read_style`] is false).
    pub fn clear_conv_style(&mut self) {
        for o in 0..self.conv[0].out_channels {
            let at = self.conv1_style_weights(o);
            self.conv[0].weight[at].fill(0.0);
        }
    }

    /// Where the first convolution's weights on the style channels lie for output `o`: its
    /// inputs after the `feature_dim` features, 3 taps each (`[out, in, 3]`).
    fn conv1_style_weights(&self, o: usize) -> std::ops::Range<usize> {
        let (d, cin) = (self.meta.feature_dim, self.conv[0].in_channels);
        (o * cin + d) * 3..(o + 1) * cin * 3
    }

    /// The first convolution's style part `[style, position, filters]`: per style and position
    /// (of the 8 after the convolution), its bias plus the style channel's taps that fall inside
    /// the window.
    pub(crate) fn conv1_style_table(&self) -> Vec<f32> {
        let (d, c1, l1) = (self.meta.feature_dim, &self.conv[0], WINDOW / 2);
        let (o1, cin) = (c1.out_channels, c1.in_channels);
        let mut table = vec![0.0f32; NUM_STYLES * l1 * o1];
        for k in 0..NUM_STYLES {
            for p in 0..l1 {
                for o in 0..o1 {
                    let mut v = c1.bias[o];
                    for tap in 0..3 {
                        if 2 * p + tap < WINDOW {
                            v += c1.weight[(o * cin + d + k) * 3 + tap];
                        }
                    }
                    table[(k * l1 + p) * o1 + o] = v;
                }
            }
        }
        table
    }

    /// The network as an ONNX graph (`features [B,16,1,D]`, `style [B,8]` →
    /// `code [B,50]`, `offsets [B,N,3]`, `arkit [B,K]`, `jaw [B,3]`).
    pub fn to_onnx(&self, precision: Precision) -> Result<Vec<u8>, String> {
        self.validate()?;
        let d = self.meta.feature_dim;
        let n = self.meta.vertex_count;
        let b = Dim::Param("B");
        let mut g = GraphBuilder::new("voca");
        g.input("features", &[b, Dim::Fixed(WINDOW), Dim::Fixed(1), Dim::Fixed(d)]);
        g.input("style", &[b, Dim::Fixed(NUM_STYLES)]);

        // NHWC [B,16,1,D] -> NCHW [B,D,16,1], batch norm over D
        g.node("Transpose", &["features"], &["x_nchw"], vec![("perm", Attr::Ints(vec![0, 3, 1, 2]))]);
        let f32w = |g: &mut GraphBuilder, name: &str, v: &[f32]| g.constant_f32(name, &[v.len()], v);
        let (gm, bt, mn, vr) = (
            f32w(&mut g, "bn.gamma", &self.bn_gamma),
            f32w(&mut g, "bn.beta", &self.bn_beta),
            f32w(&mut g, "bn.mean", &self.bn_mean),
            f32w(&mut g, "bn.var", &self.bn_var),
        );
        g.node("BatchNormalization", &["x_nchw", &gm, &bt, &mn, &vr], &["x_bn"], vec![("epsilon", Attr::Float(BN_EPSILON))]);

        // style [B,8] -> [B,8,1,1] -> tiled over time [B,8,16,1]
        let shape4 = g.constant_i64("style.shape4", &[-1, NUM_STYLES as i64, 1, 1]);
        g.node("Reshape", &["style", &shape4], &["style4"], vec![]);
        let ones = g.constant_f32("style.ones", &[1, 1, WINDOW, 1], &[1.0; WINDOW]);
        g.node("Mul", &["style4", &ones], &["style_tiled"], vec![]);
        g.node("Concat", &["x_bn", "style_tiled"], &["conv0"], vec![("axis", Attr::Int(1))]);

        let mut prev = "conv0".to_string();
        for (i, c) in self.conv.iter().enumerate() {
            let w = g.weight(&format!("conv{}.weight", i + 1), &[c.out_channels, c.in_channels, 3, 1], &c.weight, precision);
            let bias = g.constant_f32(&format!("conv{}.bias", i + 1), &[c.out_channels], &c.bias);
            let pre = format!("conv{}_pre", i + 1);
            g.node(
                "Conv",
                &[&prev, &w, &bias],
                &[&pre],
                vec![("kernel_shape", Attr::Ints(vec![3, 1])), ("strides", Attr::Ints(vec![2, 1])), ("pads", Attr::Ints(vec![0, 0, 1, 0]))],
            );
            let out = format!("conv{}", i + 1);
            g.node("Relu", &[&pre], &[&out], vec![]);
            prev = out;
        }
        g.node("Flatten", &[&prev], &["conv_flat"], vec![("axis", Attr::Int(1))]);
        g.node("Concat", &["conv_flat", "style"], &["fc1_in"], vec![("axis", Attr::Int(1))]);
        let gemm = |g: &mut GraphBuilder, name: &str, l: &LinearLayer, input: &str, output: &str| {
            let w = g.weight(&format!("{name}.weight"), &[l.out_features, l.in_features], &l.weight, precision);
            let bias = g.constant_f32(&format!("{name}.bias"), &[l.out_features], &l.bias);
            g.node("Gemm", &[input, &w, &bias], &[output], vec![("transB", Attr::Int(1))]);
        };
        gemm(&mut g, "fc1", &self.fc1, "fc1_in", "fc1_pre");
        g.node("Tanh", &["fc1_pre"], &["fc1"], vec![]);
        gemm(&mut g, "fc2", &self.fc2, "fc1", "code");
        gemm(&mut g, "decoder", &self.decoder, "code", "offsets_flat");
        let shape3 = g.constant_i64("offsets.shape", &[-1, n as i64, 3]);
        g.node("Reshape", &["offsets_flat", &shape3], &["offsets"], vec![]);
        g.output("code", &[b, Dim::Fixed(CODE_DIM)]);
        g.output("offsets", &[b, Dim::Fixed(n), Dim::Fixed(3)]);
        if !self.meta.arkit_names.is_empty() {
            gemm(&mut g, "arkit", &self.arkit, "code", "arkit");
            g.output("arkit", &[b, Dim::Fixed(self.meta.arkit_names.len())]);
        }
        if self.meta.has_jaw {
            gemm(&mut g, "jaw", &self.jaw, "code", "jaw");
            g.output("jaw", &[b, Dim::Fixed(3)]);
        }
        let meta = serde_json::to_string(&self.meta).map_err(|e| e.to_string())?;
        let gate = self.gate.as_ref().map(serde_json::to_string).transpose().map_err(|e| e.to_string())?;
        let emotions = self.emotions.as_ref().map(serde_json::to_string).transpose().map_err(|e| e.to_string())?;
        let seal = self.seal.as_ref().map(serde_json::to_string).transpose().map_err(|e| e.to_string())?;
        let tuck = self.tuck.as_ref().map(serde_json::to_string).transpose().map_err(|e| e.to_string())?;
        let mut props = vec![("voca", meta.as_str())];
        if let Some(gate) = &gate {
            props.push(("voca.gate", gate));
        }
        if let Some(emotions) = &emotions {
            props.push(("voca.emotions", emotions));
        }
        if let Some(seal) = &seal {
            props.push(("voca.seal", seal));
        }
        if let Some(tuck) = &tuck {
            props.push(("voca.tuck", tuck));
        }
        Ok(g.to_bytes(&props))
    }
}

/// A kernel-3, stride-2 convolution over time with `SAME` padding, as matrix products:
/// `input [R, len, C]` → `output [R, ceil(len/2), O]`. `len` must be even.
fn time_conv(g: &mut GraphBuilder, name: &str, c: &ConvLayer, input: &str, len: usize, output: &str) {
    let (o, ci) = (c.out_channels, c.in_channels);
    let half = len / 2;
    debug_assert_eq!(len % 2, 0);
    // taps 0 and 1: rows (2p, 2p+1) side by side, [R, half, 2C] · [2C, O]
    let w01: Vec<f32> = (0..2)
        .flat_map(|tap| (0..ci).map(move |i| (tap, i)))
        .flat_map(|(tap, i)| (0..o).map(move |oo| c.weight[(oo * ci + i) * 3 + tap]))
        .collect();
    let pairs_shape = g.constant_i64(&format!("{name}.pairs"), &[-1, half as i64, 2 * ci as i64]);
    let pairs = g.fresh(&format!("{name}_pairs"));
    g.node("Reshape", &[input, &pairs_shape], &[&pairs], vec![]);
    let w01 = g.constant_f32(&format!("{name}.w01"), &[2 * ci, o], &w01);
    let y01 = g.fresh(&format!("{name}_y01"));
    g.node("MatMul", &[&pairs, &w01], &[&y01], vec![]);
    let bias = g.constant_f32(&format!("{name}.bias"), &[o], &c.bias);
    if half == 1 {
        // the only output's third tap is the padding row
        g.node("Add", &[&y01, &bias], &[output], vec![]);
        return;
    }
    // tap 2: rows 2, 4, …, len−2, then the zero padding row
    let starts = g.constant_i64(&format!("{name}.starts"), &[2]);
    let ends = g.constant_i64(&format!("{name}.ends"), &[len as i64]);
    let axes = g.constant_i64(&format!("{name}.axes"), &[1]);
    let steps = g.constant_i64(&format!("{name}.steps"), &[2]);
    let next = g.fresh(&format!("{name}_next"));
    g.node("Slice", &[input, &starts, &ends, &axes, &steps], &[&next], vec![]);
    let pads = g.constant_i64(&format!("{name}.pads"), &[0, 0, 0, 0, 1, 0]);
    let padded = g.fresh(&format!("{name}_next_padded"));
    g.node("Pad", &[&next, &pads], &[&padded], vec![]);
    let w2: Vec<f32> = (0..ci).flat_map(|i| (0..o).map(move |oo| c.weight[(oo * ci + i) * 3 + 2])).collect();
    let w2 = g.constant_f32(&format!("{name}.w2"), &[ci, o], &w2);
    let y2 = g.fresh(&format!("{name}_y2"));
    g.node("MatMul", &[&padded, &w2], &[&y2], vec![]);
    let sum = g.fresh(&format!("{name}_sum"));
    g.node("Add", &[&y01, &y2], &[&sum], vec![]);
    g.node("Add", &[&sum, &bias], &[output], vec![]);
}
