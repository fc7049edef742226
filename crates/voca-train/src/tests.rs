//! The burn network against the core's ONNX model, the weight conversions, and a training step.

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Gradients;
use ndarray::{Array2, Array3, Axis, s};
use voca::net::onnx::Precision;
use voca::net::{FrameWindows, SplitMix, VocaModel};

use super::*;

fn meta(dim: usize, vertices: usize, arkit: usize, has_jaw: bool) -> ModelMeta {
    ModelMeta {
        encoder: "logmel".into(),
        feature_dim: dim,
        feature_fps: 50.0,
        vertex_count: vertices,
        styles: (0..NUM_STYLES).map(|i| format!("style{i}")).collect(),
        arkit_names: (0..arkit).map(|i| format!("shape{i}")).collect(),
        has_jaw,
        head: "toy".into(),
        description: "test network".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    }
}

fn random_windows(frames: usize, dim: usize, seed: u64) -> FrameWindows {
    let mut rng = SplitMix(seed);
    FrameWindows { frames: Array2::from_shape_fn((frames, dim), |_| 2.0 * rng.uniform()) }
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn burn_forward_matches_the_onnx_model_for_all_styles() {
    let device = Device::flex();
    let (mut worst_code, mut worst_heads, mut worst_valid) = (0f32, 0f32, 0f32);
    for (dim, vertices, seed) in [(16, 25, 11u64), (29, 40, 7)] {
        let w = VocaWeights::random(meta(dim, vertices, 4, true), seed);
        let model = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "random.onnx").unwrap();
        let net = VocaNet::from_weights(&w, &device).unwrap();
        assert_eq!((net.feature_dim(), net.vertex_count()), (dim, vertices));
        // the same weights loaded for training, then switched to inference
        let net_valid = VocaNet::from_weights(&w, &device.clone().autodiff()).unwrap().valid();

        // zero-padded windows at both ends of the clip included
        let windows = random_windows(37, dim, seed + 1);
        let t = windows.len();
        let codes = model.codes(&windows).unwrap();
        let feats = features_tensor(&windows.windows(), &device);
        for k in 0..NUM_STYLES {
            let style = style_one_hot(&vec![k; t], &device);
            let code = net.forward(feats.clone(), style.clone());
            let got = values(code.clone());
            let expected: Vec<f32> = codes.slice(s![.., k, ..]).iter().copied().collect();
            worst_code = worst_code.max(max_abs_diff(&got, &expected));
            worst_valid = worst_valid.max(max_abs_diff(&values(net_valid.forward(feats.clone(), style)), &got));

            // the heads on burn's code agree with the core's decoders on the same code
            let got = Array2::from_shape_vec((t, CODE_DIM), got).unwrap();
            let offsets = values(net.decode(code.clone()));
            let arkit = values(net.decode_arkit(code.clone()).expect("an ARKit head"));
            let jaw = values(net.decode_jaw(code));
            let n3 = vertices * 3;
            for f in [0, t / 2, t - 1] {
                let c = got.row(f);
                let o = model.decode_offsets(c);
                worst_heads = worst_heads.max(max_abs_diff(&offsets[f * n3..(f + 1) * n3], o.as_slice().unwrap()));
                let a = model.decode_arkit(c);
                worst_heads = worst_heads.max(max_abs_diff(&arkit[f * 4..(f + 1) * 4], a.as_slice().unwrap()));
                worst_heads = worst_heads.max(max_abs_diff(&jaw[f * 3..(f + 1) * 3], &model.decode_jaw(c).unwrap()));
            }
        }
    }
    println!("burn vs ONNX model: codes {worst_code:e}, heads {worst_heads:e}, valid() vs plain {worst_valid:e}");
    assert!(worst_code <= 1e-4, "burn and the ONNX model differ by {worst_code} on the codes");
    assert!(worst_heads <= 1e-4, "burn and the ONNX model differ by {worst_heads} on the heads");
    assert!(worst_valid <= 1e-6, "an autodiff model in valid() mode differs by {worst_valid}");
}

#[test]
fn weights_round_trip_exactly() {
    for (m, seed) in [(meta(16, 25, 4, true), 3u64), (meta(29, 7, 0, false), 5)] {
        let random = VocaWeights::random(m.clone(), seed);
        let init = VocaWeights::init(m.clone(), seed);
        for device in [Device::flex(), Device::flex().autodiff()] {
            for w in [&random, &init] {
                let back = VocaNet::from_weights(w, &device).unwrap().to_weights(m.clone()).unwrap();
                assert!(back == *w, "to_weights(from_weights(w)) differs from w");
            }
        }
        let net = VocaNet::init(m.clone(), seed, &Device::flex()).unwrap();
        assert!(net.to_weights(m.clone()).unwrap() == init);
        assert_eq!(net.arkit.is_some(), !m.arkit_names.is_empty());
    }
    // a description that does not fit the layers
    let net = VocaNet::from_weights(&VocaWeights::random(meta(16, 25, 4, true), 1), &Device::flex()).unwrap();
    assert!(net.to_weights(meta(16, 26, 4, true)).is_err());
    assert!(net.to_weights(meta(16, 25, 3, true)).is_err());
    assert!(net.to_weights(meta(20, 25, 4, true)).is_err());
    let mut bad = VocaWeights::random(meta(16, 25, 4, true), 1);
    bad.fc1.bias.pop();
    assert!(VocaNet::from_weights(&bad, &Device::flex()).is_err());
}

/// A fixed toy batch: `seqs` sequences of `len` consecutive frames of one clip, each spoken
/// in its own style, with smooth target offsets.
struct ToyBatch {
    windows: Array3<f32>,
    styles: Vec<usize>,
    target: Vec<f32>,
    seqs: usize,
    len: usize,
    n3: usize,
}

impl ToyBatch {
    fn new(dim: usize, vertices: usize, seqs: usize, len: usize) -> Self {
        let all = random_windows(seqs * (len + 3), dim, 8).windows();
        let rows: Vec<usize> = (0..seqs).flat_map(|s| (0..len).map(move |f| s * (len + 3) + f)).collect();
        let windows = all.select(Axis(0), &rows);
        let styles = (0..seqs).flat_map(|s| std::iter::repeat_n((3 * s + 2) % NUM_STYLES, len)).collect();
        let n3 = vertices * 3;
        let target = (0..seqs * len * n3).map(|i| 0.05 * ((i / n3) as f32 * 0.7 + (i % n3) as f32 * 0.3).sin()).collect();
        ToyBatch { windows, styles, target, seqs, len, n3 }
    }

    fn loss(&self, net: &VocaNet, device: &Device) -> Tensor<1> {
        let code = net.forward(features_tensor(&self.windows, device), style_one_hot(&self.styles, device));
        let pred = net.decode(code).reshape([self.seqs, self.len, self.n3]);
        let target = Tensor::from_data(TensorData::new(self.target.clone(), [self.seqs, self.len, self.n3]), device);
        reconstruction_loss(pred, target, VELOCITY_WEIGHT)
    }
}

/// Random weights with a decoder large enough for the encoder to matter in the loss.
fn toy_weights(m: ModelMeta) -> VocaWeights {
    let mut w = VocaWeights::random(m, 21);
    let mut rng = SplitMix(99);
    w.decoder.weight.iter_mut().for_each(|x| *x = 0.05 * rng.uniform());
    w
}

#[test]
fn reconstruction_loss_is_position_plus_velocity() {
    let device = Device::flex();
    // one sequence of three frames, two values each
    let pred = Tensor::<3>::from_data(TensorData::new(vec![1.0f32, 0.0, 2.0, 0.0, 4.0, 1.0], [1, 3, 2]), &device);
    let target = Tensor::<3>::zeros([1, 3, 2], &device);
    // position: (1 + 4 + 17) / 3; velocity: diffs (1, 0), (2, 1) → (1 + 5) / 2
    let got = reconstruction_loss(pred, target, 10.0).into_scalar::<f32>();
    let expected = 22.0 / 3.0 + 10.0 * 3.0;
    assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
}

/// The gradient burn computes for one parameter of a layer, in the core's layout.
fn grad<const D: usize>(p: &Param<Tensor<D>>, grads: &Gradients) -> Vec<f32> {
    values(p.grad(grads).expect("a gradient for every parameter"))
}

fn linear_grad(l: &Linear, grads: &Gradients) -> (Vec<f32>, Vec<f32>) {
    let [i, o] = l.weight.dims();
    (transposed(&grad(&l.weight, grads), i, o), grad(l.bias.as_ref().unwrap(), grads))
}

/// The array of `w` a gradient check names.
fn field<'a>(w: &'a mut VocaWeights, name: &str) -> &'a mut Vec<f32> {
    match name {
        "bn.gamma" => &mut w.bn_gamma,
        "bn.beta" => &mut w.bn_beta,
        "conv1.weight" => &mut w.conv[0].weight,
        "conv1.bias" => &mut w.conv[0].bias,
        "conv2.weight" => &mut w.conv[1].weight,
        "conv3.weight" => &mut w.conv[2].weight,
        "conv4.weight" => &mut w.conv[3].weight,
        "conv4.bias" => &mut w.conv[3].bias,
        "fc1.weight" => &mut w.fc1.weight,
        "fc1.bias" => &mut w.fc1.bias,
        "fc2.weight" => &mut w.fc2.weight,
        "fc2.bias" => &mut w.fc2.bias,
        "decoder.weight" => &mut w.decoder.weight,
        "decoder.bias" => &mut w.decoder.bias,
        other => panic!("no array {other}"),
    }
}

#[test]
fn gradients_match_finite_differences() {
    let device = Device::flex().autodiff();
    let m = meta(8, 12, 3, true);
    let w = toy_weights(m);
    let batch = ToyBatch::new(8, 12, 2, 3);
    let net = VocaNet::from_weights(&w, &device).unwrap();
    let grads = batch.loss(&net, &device).backward();

    // (array in VocaWeights, autodiff gradient in that array's layout)
    let (fc1_w, fc1_b) = linear_grad(&net.fc1, &grads);
    let (fc2_w, fc2_b) = linear_grad(&net.fc2, &grads);
    let (dec_w, dec_b) = linear_grad(&net.decoder, &grads);
    let conv = |i: usize| (grad(&net.conv[i].weight, &grads), grad(net.conv[i].bias.as_ref().unwrap(), &grads));
    let checks: Vec<(&str, Vec<f32>)> = vec![
        ("bn.gamma", grad(&net.bn.gamma, &grads)),
        ("bn.beta", grad(&net.bn.beta, &grads)),
        ("conv1.weight", conv(0).0),
        ("conv1.bias", conv(0).1),
        ("conv2.weight", conv(1).0),
        ("conv3.weight", conv(2).0),
        ("conv4.weight", conv(3).0),
        ("conv4.bias", conv(3).1),
        ("fc1.weight", fc1_w),
        ("fc1.bias", fc1_b),
        ("fc2.weight", fc2_w),
        ("fc2.bias", fc2_b),
        ("decoder.weight", dec_w),
        ("decoder.bias", dec_b),
    ];
    let loss_at = |w: &VocaWeights| batch.loss(&VocaNet::from_weights(w, &device).unwrap(), &device).into_scalar::<f32>() as f64;
    let loss = loss_at(&w);
    // small enough not to cross the ReLU kinks much, large enough for f32
    let h = 1e-3f32;
    // what f32 rounding of the loss alone can make of a central difference
    let noise = 4.0 * f32::EPSILON as f64 * loss / h as f64;
    let mut worst = 0f64;
    for (name, g) in checks {
        // the element with the largest gradient, and one from the middle of the array
        let (big, _) = g.iter().enumerate().fold((0, 0f32), |(bi, bv), (i, v)| if v.abs() > bv { (i, v.abs()) } else { (bi, bv) });
        for idx in [big, g.len() / 2] {
            let (mut plus, mut minus) = (w.clone(), w.clone());
            field(&mut plus, name)[idx] += h;
            field(&mut minus, name)[idx] -= h;
            let fd = (loss_at(&plus) - loss_at(&minus)) / (2.0 * h as f64);
            let ad = g[idx] as f64;
            let scale = fd.abs().max(ad.abs());
            println!("{name}[{idx}]: autodiff {ad:+.6e}, finite difference {fd:+.6e}");
            if scale > 10.0 * noise {
                worst = worst.max((fd - ad).abs() / scale);
            }
            assert!((fd - ad).abs() <= 2e-2 * scale + noise, "{name}[{idx}]: autodiff {ad} vs finite difference {fd}");
        }
    }
    println!("gradient check at loss {loss:.4}: worst relative error {worst:e} (noise floor {noise:e})");
}

#[test]
fn adam_reduces_the_position_velocity_loss_and_exports() {
    let device = Device::flex().autodiff();
    let m = meta(8, 12, 3, true);
    let w = toy_weights(m.clone());
    let batch = ToyBatch::new(8, 12, 2, 4);
    let mut net = VocaNet::from_weights(&w, &device).unwrap();
    let mut optim = AdamConfig::new().init();
    let mut losses = Vec::new();
    for _ in 0..20 {
        let loss = batch.loss(&net, &device);
        losses.push(loss.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(1e-4, net, grads);
    }
    let last = batch.loss(&net, &device).into_scalar::<f32>();
    println!("loss over 20 Adam steps: {:?} → {last}", losses);
    assert!(losses.iter().all(|l| l.is_finite()));
    assert!(last < 0.95 * losses[0], "20 steps took the loss from {} to {last}", losses[0]);
    let rises = losses.windows(2).filter(|p| p[1] > p[0]).count();
    assert!(rises <= 2, "the loss rose in {rises} of 19 steps: {losses:?}");

    // the trained model goes out through the core's ONNX writer and runs there as in burn
    let trained = net.to_weights(m).unwrap();
    assert!(trained.conv[0].weight != w.conv[0].weight && trained.decoder.bias != w.decoder.bias);
    assert!(trained.bn_mean != w.bn_mean, "training updates the running statistics");
    let model = VocaModel::from_bytes(&trained.to_onnx(Precision::F32).unwrap(), "trained.onnx").unwrap();
    let windows = random_windows(20, 8, 4);
    let codes = model.codes(&windows).unwrap();
    let plain = Device::flex();
    let net = net.valid();
    let feats = features_tensor(&windows.windows(), &plain);
    let mut worst = 0f32;
    for k in 0..NUM_STYLES {
        let got = values(net.forward(feats.clone(), style_one_hot(&vec![k; windows.len()], &plain)));
        let expected: Vec<f32> = codes.slice(s![.., k, ..]).iter().copied().collect();
        worst = worst.max(max_abs_diff(&got, &expected));
    }
    println!("trained model, burn vs exported ONNX: codes {worst:e}");
    assert!(worst <= 1e-4, "the exported model differs from burn by {worst}");
}
