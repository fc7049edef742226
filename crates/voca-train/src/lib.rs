//! # voca-train — the VOCA network in burn
//!
//! The network of the paper's Table 1 as a burn [`Module`], with the same layers, layout and
//! padding as the core's ONNX graph ([`voca::net::VocaWeights::to_onnx`]):
//!
//! ```text
//! features [B,16,D] ─ BatchNorm over D ─┐
//! style [B,8] ─ tiled over time ────────┴─ concat ─ Conv 3×1/2 (32) ReLU ─ Conv (32) ReLU
//!   ─ Conv (64) ReLU ─ Conv (64) ReLU ─ flatten ─ concat style ─ FC 128 tanh ─ FC 50 ─► code
//! code ─ FC N·3 ─► offsets      code ─ FC K ─► arkit      code ─ FC 3 ─► jaw
//! ```
//!
//! A model moves between burn and the core through [`VocaWeights`]:
//! [`VocaNet::from_weights`] loads core weights into burn, and [`VocaNet::to_weights`] takes a
//! (trained) burn model back out, to be written with the core's ONNX writer.
//!
//! On an autodiff device (`Device::flex().autodiff()`) the batch norm normalises with the
//! statistics of the batch and updates its running statistics, as in training; on a plain
//! device, or after [`Module::valid`], it uses the running statistics, as the ONNX graph does.
#![deny(unsafe_code)]
#![warn(missing_docs)]

use burn::module::{Module, Param, ParamId, RunningState};
use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, Linear, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use ndarray::Array3;
use voca::net::{BN_EPSILON, ConvLayer, LinearLayer, ModelMeta, VocaWeights};
use voca::{CODE_DIM, NUM_STYLES, WINDOW};

/// Momentum of the running batch-norm statistics (burn's convention: the weight of the new
/// batch, i.e. TensorFlow's `momentum = 0.9`).
pub const BN_MOMENTUM: f64 = 0.1;
/// Weight of the velocity term in the paper's training loss.
pub const VELOCITY_WEIGHT: f32 = 10.0;

/// The VOCA network as a burn module.
#[derive(Module, Debug)]
pub struct VocaNet {
    /// Batch norm over the D feature channels.
    pub bn: BatchNorm,
    /// The four time convolutions, kernel 3×1, stride 2×1, one zero row at the end of time.
    pub conv: [Conv2d; 4],
    /// FC 128 (tanh) on `[conv4 flattened (64), style (8)]`.
    pub fc1: Linear,
    /// FC 50 (linear): the code.
    pub fc2: Linear,
    /// Code → vertex offsets `N·3`.
    pub decoder: Linear,
    /// Code → ARKit-style weights (absent when the model has none).
    pub arkit: Option<Linear>,
    /// Code → jaw rotation (axis-angle).
    pub jaw: Linear,
}

fn tensor1(v: &[f32], device: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), device)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("an f32 tensor")
}

/// `[rows, cols]` row-major → `[cols, rows]` row-major.
fn transposed(v: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut out = vec![0.0; v.len()];
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = v[r * cols + c];
        }
    }
    out
}

fn conv_from_layer(l: &ConvLayer, device: &Device) -> Conv2d {
    let weight = Tensor::from_data(TensorData::new(l.weight.clone(), [l.out_channels, l.in_channels, 3, 1]), device);
    Conv2d {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(tensor1(&l.bias, device))),
        stride: [2, 1],
        kernel_size: [3, 1],
        dilation: [1, 1],
        groups: 1,
        // (top, left, bottom, right): TensorFlow's SAME for stride 2, kernel 3 on an even length
        padding: PaddingConfig2d::Explicit(0, 0, 1, 0),
    }
}

fn conv_to_layer(c: &Conv2d) -> ConvLayer {
    let [out_channels, in_channels, _, _] = c.weight.dims();
    ConvLayer {
        out_channels,
        in_channels,
        weight: values(c.weight.val()),
        bias: c.bias.as_ref().map(|b| values(b.val())).unwrap_or_else(|| vec![0.0; out_channels]),
    }
}

fn linear_from_layer(l: &LinearLayer, device: &Device) -> Linear {
    // burn keeps `[in, out]`, the core `[out, in]`
    let w = transposed(&l.weight, l.out_features, l.in_features);
    let weight = Tensor::from_data(TensorData::new(w, [l.in_features, l.out_features]), device);
    Linear { weight: Param::from_tensor(weight), bias: Some(Param::from_tensor(tensor1(&l.bias, device))) }
}

fn linear_to_layer(l: &Linear) -> LinearLayer {
    let [in_features, out_features] = l.weight.dims();
    LinearLayer {
        out_features,
        in_features,
        weight: transposed(&values(l.weight.val()), in_features, out_features),
        bias: l.bias.as_ref().map(|b| values(b.val())).unwrap_or_else(|| vec![0.0; out_features]),
    }
}

impl VocaNet {
    /// Loads core weights (for example [`VocaWeights::init`] to start training, or weights read
    /// back from a model file) onto `device`. Every parameter is trainable on an autodiff device.
    pub fn from_weights(w: &VocaWeights, device: &Device) -> Result<Self, String> {
        w.validate()?;
        let bn = BatchNorm {
            gamma: Param::from_tensor(tensor1(&w.bn_gamma, device)),
            beta: Param::from_tensor(tensor1(&w.bn_beta, device)),
            training: Param::from_bool(true),
            running_mean: RunningState::new(tensor1(&w.bn_mean, device)),
            running_var: RunningState::new(tensor1(&w.bn_var, device)),
            momentum: BN_MOMENTUM,
            epsilon: BN_EPSILON as f64,
        };
        let mut net = VocaNet {
            bn,
            conv: w.conv.each_ref().map(|c| conv_from_layer(c, device)),
            fc1: linear_from_layer(&w.fc1, device),
            fc2: linear_from_layer(&w.fc2, device),
            decoder: linear_from_layer(&w.decoder, device),
            arkit: (w.arkit.out_features > 0).then(|| linear_from_layer(&w.arkit, device)),
            jaw: linear_from_layer(&w.jaw, device),
        };
        net.number_params();
        Ok(net)
    }

    /// Gives every parameter a fixed id (1, 2, … in layer order), so that an optimiser's state
    /// saved with a checkpoint (keyed by parameter id) finds its parameters again in the network
    /// rebuilt from that checkpoint's weights.
    fn number_params(&mut self) {
        let mut next = 0u64;
        let mut id = || {
            next += 1;
            ParamId::from(next)
        };
        self.bn.gamma.id = id();
        self.bn.beta.id = id();
        let linear = |l: &mut Linear, id: &mut dyn FnMut() -> ParamId| {
            l.weight.id = id();
            if let Some(b) = l.bias.as_mut() {
                b.id = id();
            }
        };
        for c in &mut self.conv {
            c.weight.id = id();
            if let Some(b) = c.bias.as_mut() {
                b.id = id();
            }
        }
        for l in [&mut self.fc1, &mut self.fc2, &mut self.decoder, &mut self.jaw].into_iter().chain(self.arkit.as_mut()) {
            linear(l, &mut id);
        }
    }

    /// Initial weights of a trainer ([`VocaWeights::init`]: Glorot-uniform, zero biases,
    /// identity batch norm, zero decoders), deterministic for a seed.
    pub fn init(meta: ModelMeta, seed: u64, device: &Device) -> Result<Self, String> {
        Self::from_weights(&VocaWeights::init(meta, seed), device)
    }

    /// All parameters and batch-norm running statistics as core weights, described by `meta`
    /// (checked against the layer sizes), ready for [`VocaWeights::to_onnx`].
    pub fn to_weights(&self, meta: ModelMeta) -> Result<VocaWeights, String> {
        let w = VocaWeights {
            bn_mean: values(self.bn.running_mean.value_sync()),
            bn_var: values(self.bn.running_var.value_sync()),
            bn_gamma: values(self.bn.gamma.val()),
            bn_beta: values(self.bn.beta.val()),
            conv: self.conv.each_ref().map(conv_to_layer),
            fc1: linear_to_layer(&self.fc1),
            fc2: linear_to_layer(&self.fc2),
            decoder: linear_to_layer(&self.decoder),
            arkit: self.arkit.as_ref().map(linear_to_layer).unwrap_or_else(|| LinearLayer::zeros(0, CODE_DIM)),
            gate: None,
            emotions: None,
            seal: None,
            tuck: None,
            jaw: linear_to_layer(&self.jaw),
            meta,
        };
        w.validate()?;
        Ok(w)
    }

    /// Feature dimension D the network was built for.
    pub fn feature_dim(&self) -> usize {
        self.bn.gamma.dims()[0]
    }

    /// Number of vertices the decoder outputs offsets for.
    pub fn vertex_count(&self) -> usize {
        self.decoder.weight.dims()[1] / 3
    }

    /// The encoder: `features [B, 16, D]` and `style [B, 8]` (one-hot, or any mix) →
    /// `code [B, 50]`.
    pub fn forward(&self, features: Tensor<3>, style: Tensor<2>) -> Tensor<2> {
        self.forward_with(features, style, true)
    }

    /// [`VocaNet::forward`], the convolutions given the style (VOCA's design) or not: with
    /// `style_in_convs` false they read zeros in its place, so their style weights get no
    /// gradient and, zero from the start, stay zero. The style then acts through FC 1 alone and
    /// every style shares the convolutions' work (`voca::net` computes them once for all 8).
    pub fn forward_with(&self, features: Tensor<3>, style: Tensor<2>, style_in_convs: bool) -> Tensor<2> {
        let [b, t, d] = features.dims();
        assert_eq!(t, WINDOW, "windows of {WINDOW} feature frames");
        assert_eq!(d, self.feature_dim(), "feature dimension");
        assert_eq!(style.dims(), [b, NUM_STYLES], "one style vector per window");
        // [B, T, D] → [B, D, T]: batch norm over the D channels
        let x = self.bn.forward(features.swap_dims(1, 2));
        let conv_style = if style_in_convs { style.clone() } else { style.zeros_like() };
        let tiled = conv_style.unsqueeze_dim::<3>(2).repeat_dim(2, t);
        // NCHW with time as height: [B, D+8, T, 1]
        let mut x: Tensor<4> = Tensor::cat(vec![x, tiled], 1).unsqueeze_dim(3);
        for conv in &self.conv {
            x = relu(conv.forward(x));
        }
        let [_, c, len, w] = x.dims();
        debug_assert_eq!((len, w), (1, 1));
        let h: Tensor<2> = x.reshape([b, c * len * w]);
        let h = self.fc1.forward(Tensor::cat(vec![h, style], 1)).tanh();
        self.fc2.forward(h)
    }

    /// Vertex offsets `[B, N·3]` (vertex-major, x y z) for codes `[B, 50]`.
    pub fn decode(&self, code: Tensor<2>) -> Tensor<2> {
        self.decoder.forward(code)
    }

    /// ARKit-style expression weights `[B, K]`, when the model has that head.
    pub fn decode_arkit(&self, code: Tensor<2>) -> Option<Tensor<2>> {
        self.arkit.as_ref().map(|l| l.forward(code))
    }

    /// Jaw rotation `[B, 3]` (axis-angle, radians).
    pub fn decode_jaw(&self, code: Tensor<2>) -> Tensor<2> {
        self.jaw.forward(code)
    }
}

/// Windows `[B, 16, D]` (as [`voca::net::FrameWindows::windows`] builds them) as a tensor.
pub fn features_tensor(windows: &Array3<f32>, device: &Device) -> Tensor<3> {
    let (b, t, d) = windows.dim();
    let data: Vec<f32> = windows.iter().copied().collect();
    Tensor::from_data(TensorData::new(data, [b, t, d]), device)
}

/// One-hot style vectors `[B, 8]`, one row per style index.
pub fn style_one_hot(styles: &[usize], device: &Device) -> Tensor<2> {
    let mut data = vec![0.0f32; styles.len() * NUM_STYLES];
    for (row, &k) in styles.iter().enumerate() {
        assert!(k < NUM_STYLES, "style {k} out of range");
        data[row * NUM_STYLES + k] = 1.0;
    }
    Tensor::from_data(TensorData::new(data, [styles.len(), NUM_STYLES]), device)
}

/// The paper's reconstruction loss on `[S, T, F]` outputs: S sequences of T ≥ 2 consecutive
/// frames, F values per frame (vertex offsets flattened). Position term: squared error summed
/// over a frame, averaged over frames; velocity term: the same on the differences of
/// consecutive frames (`(ŷ_t − ŷ_{t−1}) − (y_t − y_{t−1})`), weighted by `velocity_weight`
/// (the paper's is [`VELOCITY_WEIGHT`]).
pub fn reconstruction_loss(pred: Tensor<3>, target: Tensor<3>, velocity_weight: f32) -> Tensor<1> {
    let [_, t, _] = pred.dims();
    assert!(t >= 2, "the velocity term needs at least two consecutive frames");
    let diff = pred - target;
    let position = diff.clone().square().sum_dim(2).mean();
    let velocity = (diff.clone().narrow(1, 1, t - 1) - diff.narrow(1, 0, t - 1)).square().sum_dim(2).mean();
    position + velocity.mul_scalar(velocity_weight)
}

pub mod data;
pub mod distil;
pub mod emotion;
pub mod eval;
pub mod gate;
pub mod jaw;
pub mod pca;
pub mod plot;
pub mod run;
pub mod seal;
pub mod train;
pub mod tuck;
pub mod visemes;
pub mod vocaset;

#[cfg(test)]
mod data_tests;
#[cfg(test)]
mod distil_tests;
#[cfg(test)]
mod emotion_tests;
#[cfg(test)]
mod eval_tests;
#[cfg(test)]
mod fixture;
#[cfg(test)]
mod flame_tests;
#[cfg(test)]
mod gate_tests;
#[cfg(test)]
mod jaw_tests;
#[cfg(test)]
mod seal_tests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod train_tests;
#[cfg(test)]
mod tuck_tests;
#[cfg(test)]
mod vocaset_tests;
