//! The VOCA network: a pure-ndarray reference forward pass against tract, window building,
//! style mixing through the decoder, encoders and model files.

use ndarray::{Array1, Array2, Array3, Axis, s};
use proptest::prelude::*;
use tract_onnx::prelude::*;
use voca::audio::AudioClip;
use voca::features::{Features, LogMel, LogMelConfig, OnnxEncoder, OnnxEncoderConfig, SpeechEncoder};
use voca::head::synthetic::{TOY_EXPRESSIONS, toy_head};
use voca::net::onnx::{Attr, Dim, GraphBuilder, Precision};
use voca::net::{FrameWindows, ModelError, ModelMeta, StyleMix, VocaModel, VocaWeights, frame_count, resample_features};
use voca::pipeline::{Pipeline, PipelineError};
use voca::{CODE_DIM, NUM_STYLES, WINDOW};

fn meta(dim: usize, vertices: usize) -> ModelMeta {
    ModelMeta {
        encoder: LogMel::NAME.into(),
        feature_dim: dim,
        feature_fps: 50.0,
        vertex_count: vertices,
        styles: (0..NUM_STYLES).map(|i| format!("style{i}")).collect(),
        arkit_names: TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(),
        has_jaw: true,
        head: "toy".into(),
        description: "test network".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    }
}

/// The shipped live model's shape: 80-d features, its widths, a window `ahead` rows ahead.
fn live_meta(vertices: usize, ahead: usize) -> ModelMeta {
    ModelMeta { widths: voca::net::Widths { conv: [64, 64, 128, 128], fc1: 256 }, window_ahead: ahead, ..meta(80, vertices) }
}

/// The paper's network written out by hand in ndarray, one window at a time.
fn reference_forward(w: &VocaWeights, window: &Array2<f32>, style: &[f32]) -> (Array1<f32>, Array1<f32>, Array1<f32>, Array1<f32>) {
    let d = w.meta.feature_dim;
    let eps = 1e-5;
    // batch norm, then style concatenated to every time step
    let mut x = Array2::<f32>::zeros((WINDOW, d + NUM_STYLES));
    for t in 0..WINDOW {
        for c in 0..d {
            x[[t, c]] = w.bn_gamma[c] * (window[[t, c]] - w.bn_mean[c]) / (w.bn_var[c] + eps).sqrt() + w.bn_beta[c];
        }
        for k in 0..NUM_STYLES {
            x[[t, d + k]] = style[k];
        }
    }
    // four convolutions, kernel 3 over time, stride 2, SAME padding (one zero row at the end)
    for conv in &w.conv {
        let len = x.nrows();
        let out_len = len.div_ceil(2);
        let mut y = Array2::<f32>::zeros((out_len, conv.out_channels));
        for p in 0..out_len {
            for o in 0..conv.out_channels {
                let mut acc = conv.bias[o];
                for k in 0..3 {
                    let t = 2 * p + k;
                    if t >= len {
                        continue;
                    }
                    for c in 0..conv.in_channels {
                        acc += conv.weight[(o * conv.in_channels + c) * 3 + k] * x[[t, c]];
                    }
                }
                y[[p, o]] = acc.max(0.0);
            }
        }
        x = y;
    }
    assert_eq!(x.nrows(), 1);
    let mut h: Vec<f32> = x.row(0).to_vec();
    h.extend_from_slice(style);
    let dense = |l: &voca::net::LinearLayer, v: &[f32]| -> Vec<f32> {
        (0..l.out_features).map(|o| l.bias[o] + (0..l.in_features).map(|i| l.weight[o * l.in_features + i] * v[i]).sum::<f32>()).collect()
    };
    let fc1: Vec<f32> = dense(&w.fc1, &h).into_iter().map(f32::tanh).collect();
    let code = dense(&w.fc2, &fc1);
    let offsets = dense(&w.decoder, &code);
    let arkit = dense(&w.arkit, &code);
    let jaw = dense(&w.jaw, &code);
    (Array1::from(code), Array1::from(offsets), Array1::from(arkit), Array1::from(jaw))
}

fn random_windows(frames: usize, dim: usize, seed: u64) -> FrameWindows {
    let mut rng = voca::net::SplitMix(seed);
    FrameWindows { frames: Array2::from_shape_fn((frames, dim), |_| 2.0 * rng.uniform()) }
}

fn max_rel_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.abs().max(1.0)).fold(0.0, f32::max)
}

#[test]
fn tract_matches_the_reference_forward_pass() {
    let head = toy_head();
    let w = VocaWeights::random(meta(29, head.vertex_count()), 7);
    let bytes = w.to_onnx(Precision::F32).unwrap();
    // the whole graph, all four outputs, for a batch of windows with mixed one-hots
    let batch = 12;
    let windows = random_windows(batch, 29, 3).windows();
    let mut style = Array2::<f32>::zeros((batch, NUM_STYLES));
    for b in 0..batch {
        style[[b, b % NUM_STYLES]] = 1.0;
    }
    let model = tract_onnx::onnx()
        .model_for_read(&mut bytes.as_slice())
        .unwrap()
        .with_input_fact(0, f32::fact([batch, WINDOW, 1, 29]).into())
        .unwrap()
        .with_input_fact(1, f32::fact([batch, NUM_STYLES]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let feats = windows.clone().insert_axis(Axis(2));
    let out = model.run(tvec![Tensor::from(feats).into_tvalue(), Tensor::from(style.clone()).into_tvalue()]).unwrap();
    assert_eq!(out.len(), 4, "code, offsets, arkit, jaw");
    assert_eq!(out[1].shape(), &[batch, head.vertex_count(), 3]);
    let view = |i: usize| out[i].to_plain_array_view::<f32>().unwrap().iter().copied().collect::<Vec<f32>>();
    let (code, offsets, arkit, jaw) = (view(0), view(1), view(2), view(3));
    let mut worst = 0f32;
    for b in 0..batch {
        let win = windows.index_axis(Axis(0), b).to_owned();
        let (rc, ro, ra, rj) = reference_forward(&w, &win, style.row(b).as_slice().unwrap());
        worst = worst.max(max_rel_err(&code[b * CODE_DIM..(b + 1) * CODE_DIM], rc.as_slice().unwrap()));
        let n3 = head.vertex_count() * 3;
        worst = worst.max(max_rel_err(&offsets[b * n3..(b + 1) * n3], ro.as_slice().unwrap()));
        let k = TOY_EXPRESSIONS.len();
        worst = worst.max(max_rel_err(&arkit[b * k..(b + 1) * k], ra.as_slice().unwrap()));
        worst = worst.max(max_rel_err(&jaw[b * 3..(b + 1) * 3], rj.as_slice().unwrap()));
    }
    assert!(worst <= 1e-5, "tract and the reference differ by {worst}");
}

#[test]
fn voca_model_codes_match_reference_for_all_styles() {
    let head = toy_head();
    let w = VocaWeights::random(meta(16, head.vertex_count()), 11);
    let model = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "test.onnx").unwrap();
    // more frames than one batch, not a multiple of it
    let windows = random_windows(45, 16, 5);
    let codes = model.codes(&windows).unwrap();
    assert_eq!(codes.dim(), (45, NUM_STYLES, CODE_DIM));
    let all = windows.windows();
    let mut worst = 0f32;
    for t in [0usize, 1, 7, 31, 32, 44] {
        for k in 0..NUM_STYLES {
            let mut style = [0.0; NUM_STYLES];
            style[k] = 1.0;
            let (rc, ro, ra, rj) = reference_forward(&w, &all.index_axis(Axis(0), t).to_owned(), &style);
            worst = worst.max(max_rel_err(codes.slice(s![t, k, ..]).as_slice().unwrap(), rc.as_slice().unwrap()));
            // the CPU decoders read from the same file agree with the graph's heads
            let c = codes.slice(s![t, k, ..]).to_owned();
            worst = worst.max(max_rel_err(model.decode_offsets(c.view()).as_slice().unwrap(), ro.as_slice().unwrap()));
            worst = worst.max(max_rel_err(model.decode_arkit(c.view()).as_slice().unwrap(), ra.as_slice().unwrap()));
            worst = worst.max(max_rel_err(&model.decode_jaw(c.view()).unwrap(), rj.as_slice().unwrap()));
        }
    }
    assert!(worst <= 1e-5, "VocaModel and the reference differ by {worst}");
}

#[test]
fn a_wider_network_reading_four_rows_ahead_round_trips_and_matches_the_reference() {
    // a live model's shape: other layer widths and a window ending 4 rows after its frame
    let head = toy_head();
    let mut m = meta(12, head.vertex_count());
    m.widths = voca::net::Widths { conv: [48, 40, 96, 80], fc1: 160 };
    m.window_ahead = 4;
    let w = VocaWeights::random(m, 21);
    let bytes = w.to_onnx(Precision::F32).unwrap();
    assert_eq!(VocaWeights::from_onnx_bytes(&bytes).unwrap(), w, "widths and look-ahead travel in the file");
    let model = VocaModel::from_bytes(&bytes, "wide.onnx").unwrap();
    let windows = random_windows(30, 12, 9);
    let codes = model.codes(&windows).unwrap();
    let ahead = windows.windows_ahead(4);
    let mut worst = 0f32;
    for t in [0usize, 5, 13, 26, 29] {
        for k in [0, 3, 7] {
            let mut style = [0.0; NUM_STYLES];
            style[k] = 1.0;
            let (rc, ..) = reference_forward(&w, &ahead.index_axis(Axis(0), t).to_owned(), &style);
            worst = worst.max(max_rel_err(codes.slice(s![t, k, ..]).as_slice().unwrap(), rc.as_slice().unwrap()));
        }
    }
    assert!(worst <= 1e-5, "a wide model and the reference differ by {worst}");
    // window t reads rows t − 11 ..= t + 4
    assert_eq!(ahead.slice(s![20, 15, ..]), windows.frames.row(24));
    assert_eq!(ahead.slice(s![20, 0, ..]), windows.frames.row(9));
    // a model whose window would read past itself is refused
    let mut bad = w.clone();
    bad.meta.window_ahead = WINDOW;
    assert!(bad.validate().unwrap_err().contains("window_ahead"));
}

#[test]
fn the_network_computed_directly_equals_tract_on_every_window() {
    // the default network on 384-d features, and a live model's shape on 80-d ones reading
    // 3 rows ahead; clips shorter than a window, at a window, and longer than a batch
    let head = toy_head();
    for (m, seed) in [(meta(384, head.vertex_count()), 1u64), (live_meta(head.vertex_count(), 3), 2)] {
        let bytes = VocaWeights::random(m.clone(), seed).to_onnx(Precision::F32).unwrap();
        let native = VocaModel::from_bytes(&bytes, "n.onnx").unwrap();
        let tract = VocaModel::from_bytes_with(&bytes, "t.onnx", voca::Runtime::Tract).unwrap();
        for frames in [1usize, 9, 16, 300] {
            let windows = random_windows(frames, m.feature_dim, seed + frames as u64);
            let (a, b) =
                (native.network_codes_range(&windows, 0..frames).unwrap(), tract.network_codes_range(&windows, 0..frames).unwrap());
            let e = max_rel_err(a.as_slice().unwrap(), b.as_slice().unwrap());
            assert!(e <= 1e-5, "{} features, {frames} frames: native and tract differ by {e}", m.feature_dim);
            // a range inside the clip gives those frames' codes of the whole clip
            if frames > 4 {
                let part = native.network_codes_range(&windows, 2..frames - 1).unwrap();
                let e = max_rel_err(part.as_slice().unwrap(), a.slice(s![2..frames - 1, .., ..]).to_owned().as_slice().unwrap());
                assert!(e <= 1e-6, "{frames} frames: a range differs from the whole by {e}");
            }
        }
    }
}

#[test]
fn a_network_whose_convolutions_ignore_the_style_equals_tract() {
    // a live model's shape distilled with the style in FC 1 only: the runtime computes the
    // convolutions once for all 8 styles (exactness within the native path: `net::native`'s
    // unit test)
    let head = toy_head();
    let mut w = VocaWeights::random(live_meta(head.vertex_count(), 4), 3);
    w.clear_conv_style();
    assert!(!w.convs_read_style());
    let bytes = w.to_onnx(Precision::F32).unwrap();
    let native = VocaModel::from_bytes(&bytes, "n.onnx").unwrap();
    let tract = VocaModel::from_bytes_with(&bytes, "t.onnx", voca::Runtime::Tract).unwrap();
    for frames in [1usize, 16, 300] {
        let windows = random_windows(frames, 80, 40 + frames as u64);
        let a = native.network_codes_range(&windows, 0..frames).unwrap();
        let b = tract.network_codes_range(&windows, 0..frames).unwrap();
        let e = max_rel_err(a.as_slice().unwrap(), b.as_slice().unwrap());
        assert!(e <= 1e-5, "{frames} frames: native and tract differ by {e}");
    }
}

#[test]
fn f16_weights_halve_the_file_and_stay_close() {
    let head = toy_head();
    let w = VocaWeights::random(meta(16, head.vertex_count()), 13);
    let b32 = w.to_onnx(Precision::F32).unwrap();
    let b16 = w.to_onnx(Precision::F16).unwrap();
    assert!((b16.len() as f32) < 0.6 * b32.len() as f32, "{} vs {}", b16.len(), b32.len());
    let m32 = VocaModel::from_bytes(&b32, "f32").unwrap();
    let m16 = VocaModel::from_bytes(&b16, "f16").unwrap();
    let win = random_windows(10, 16, 1);
    let (c32, c16) = (m32.codes(&win).unwrap(), m16.codes(&win).unwrap());
    let err = (&c32 - &c16).iter().fold(0f32, |m, x| m.max(x.abs()));
    let scale = c32.iter().fold(0f32, |m, x| m.max(x.abs()));
    assert!(err < 1e-2 * scale.max(1.0), "f16 error {err} at scale {scale}");
}

#[test]
fn a_style_mix_of_codes_is_the_same_mix_of_vertices() {
    let head = toy_head();
    let w = VocaWeights::random(meta(16, head.vertex_count()), 17);
    let model = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "m").unwrap();
    let codes = model.codes(&random_windows(20, 16, 9)).unwrap();
    let mix = StyleMix::new(&[0.2, 0.0, 0.5, 0.0, 0.0, 0.3, 0.0, 0.0]).unwrap();
    let via_codes = model.decode_clip(&mix.mix(codes.view()));
    let mut via_vertices = Array3::<f32>::zeros(via_codes.dim());
    for (k, &wk) in mix.weights().iter().enumerate() {
        if wk > 0.0 {
            via_vertices.scaled_add(wk, &model.decode_clip(&StyleMix::one_hot(k).unwrap().mix(codes.view())));
        }
    }
    let err = (&via_codes - &via_vertices).iter().fold(0f32, |m, x| m.max(x.abs()));
    assert!(err < 1e-6, "mixing codes and mixing vertices differ by {err}");
}

#[test]
fn model_errors_are_clear() {
    assert!(matches!(VocaModel::from_bytes(b"", "empty.onnx"), Err(ModelError::Format { .. })));
    let e = VocaModel::from_bytes(b"\x08\x01garbage that is not protobuf \xff\xff\xff", "bad.onnx").unwrap_err().to_string();
    assert!(e.contains("bad.onnx"), "{e}");
    // a valid ONNX graph that is not a VOCA model
    let mut g = GraphBuilder::new("other");
    g.input("x", &[Dim::Fixed(2)]);
    g.node("Relu", &["x"], &["y"], vec![]);
    g.output("y", &[Dim::Fixed(2)]);
    let e = VocaModel::from_bytes(&g.to_bytes(&[]), "other.onnx").unwrap_err().to_string();
    assert!(e.contains("not a VOCA model"), "{e}");
    assert!(matches!(VocaModel::load("/no/such/model.onnx"), Err(ModelError::Io { .. })));
    // features of the wrong dimension
    let w = VocaWeights::random(meta(16, 10), 1);
    let m = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "m16.onnx").unwrap();
    assert!(matches!(m.codes(&random_windows(3, 29, 0)), Err(ModelError::FeatureDim { expected: 16, got: 29, .. })));
    // an encoder the model was not trained on
    let w = VocaWeights::random(meta(80, 10), 1);
    let m = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "m80.onnx").unwrap();
    let other = LogMel::new(LogMelConfig { n_mels: 40, ..Default::default() });
    assert!(matches!(Pipeline::new(Box::new(other), m), Err(PipelineError::Mismatch { .. })));
}

#[test]
fn pipeline_runs_logmel_and_network_end_to_end() {
    let head = toy_head();
    let w = VocaWeights::random(meta(80, head.vertex_count()), 21);
    let model = VocaModel::from_bytes(&w.to_onnx(Precision::F16).unwrap(), "m").unwrap();
    let p = Pipeline::for_model(model).unwrap();
    let samples: Vec<f32> = (0..16000 * 2 + 123).map(|i| (i as f32 * 0.05).sin() * (i as f32 * 0.0003).sin()).collect();
    let clip = p.run(&AudioClip::new(samples, 16000)).unwrap();
    assert_eq!(clip.frames(), frame_count(2.0 + 123.0 / 16000.0));
    assert_eq!(clip.frames(), 120);
    assert!(clip.codes.iter().all(|x| x.is_finite()));
}

/// A waveform encoder written with the project's ONNX writer: frames of 320 samples
/// (50 fps) projected to 8 dimensions.
fn framing_encoder(path: &std::path::Path, dim: usize) {
    let mut g = GraphBuilder::new("framing");
    g.input("wave", &[Dim::Fixed(1), Dim::Param("samples")]);
    let shape = g.constant_i64("shape", &[1, 1, -1]);
    g.node("Reshape", &["wave", &shape], &["w3"], vec![]);
    let kernel: Vec<f32> = (0..dim * 320).map(|i| ((i * 37 % 101) as f32 / 101.0 - 0.5) * 0.1).collect();
    let k = g.constant_f32("kernel", &[dim, 1, 320], &kernel);
    g.node("Conv", &["w3", &k], &["frames"], vec![("kernel_shape", Attr::Ints(vec![320])), ("strides", Attr::Ints(vec![320]))]);
    g.node("Transpose", &["frames"], &["feat"], vec![("perm", Attr::Ints(vec![0, 2, 1]))]);
    g.output("feat", &[Dim::Fixed(1), Dim::Param("frames"), Dim::Fixed(dim)]);
    std::fs::write(path, g.to_bytes(&[])).unwrap();
}

#[test]
fn user_onnx_encoder_runs_and_checks_its_declaration() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("framing.onnx");
    framing_encoder(&path, 8);
    let enc = OnnxEncoder::load(OnnxEncoderConfig { path: path.clone(), fps: 50.0, dim: 8, name: None }).unwrap();
    assert_eq!(enc.name(), "onnx:framing");
    for secs in [0.5f32, 1.3] {
        let n = (secs * 16000.0) as usize;
        let f = enc.encode(&AudioClip::new(vec![0.1; n], 16000)).unwrap();
        assert_eq!(f.dim(), 8);
        assert_eq!(f.frames(), n / 320);
    }
    // a declaration that does not match the output
    let wrong = OnnxEncoder::load(OnnxEncoderConfig { path: path.clone(), fps: 50.0, dim: 16, name: None }).unwrap();
    assert!(wrong.encode(&AudioClip::new(vec![0.1; 16000], 16000)).is_err());
    let wrong_rate = OnnxEncoder::load(OnnxEncoderConfig { path, fps: 100.0, dim: 8, name: None }).unwrap();
    assert!(wrong_rate.encode(&AudioClip::new(vec![0.1; 16000], 16000)).is_err());
    assert!(OnnxEncoder::load(OnnxEncoderConfig { path: dir.path().join("missing.onnx"), fps: 50.0, dim: 8, name: None }).is_err());
    // selectable by name
    let spec = format!("onnx:{}@50x8", dir.path().join("framing.onnx").display());
    assert_eq!(voca::features::encoder_by_name(&spec).unwrap().dim(), 8);
    assert!(voca::features::encoder_by_name("deepspeech").is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// round(60 T) frames, whatever the encoder rate and clip length.
    #[test]
    fn window_frame_count(secs in 0.01f32..20.0, fps in prop::sample::select(vec![50.0f32, 100.0, 31.25, 60.0])) {
        let frames_in = ((secs * fps).floor() as usize).max(1);
        let f = Features { data: Array2::zeros((frames_in, 3)), fps, duration: secs };
        let w = FrameWindows::from_features(&f);
        prop_assert_eq!(w.len(), ((60.0 * secs).round() as usize).max(1));
        prop_assert_eq!(w.windows().dim(), (w.len(), WINDOW, 3));
    }

    /// Windows hold exactly frames j−8 … j+7 and zeros outside the clip.
    #[test]
    fn window_padding(frames in 1usize..80, j_frac in 0.0f64..1.0) {
        let w = FrameWindows { frames: Array2::from_shape_fn((frames, 2), |(i, c)| 1.0 + i as f32 + 1000.0 * c as f32) };
        let j = ((frames - 1) as f64 * j_frac) as usize;
        let all = w.windows();
        for k in 0..WINDOW {
            let src = j as isize - 8 + k as isize;
            let expect = if src < 0 || src >= frames as isize { [0.0, 0.0] } else { [1.0 + src as f32, 1001.0 + src as f32] };
            prop_assert_eq!([all[[j, k, 0]], all[[j, k, 1]]], expect);
        }
    }

    /// Linear resampling of increasing features keeps them increasing (time is monotone).
    #[test]
    fn resampling_is_monotone(n in 2usize..200, fps_in in 10.0f32..120.0, fps_out in 10.0f32..120.0) {
        let data = Array2::from_shape_fn((n, 1), |(i, _)| (i as f32).powf(1.3));
        let frames_out = ((n as f32 / fps_in) * fps_out).round() as usize;
        let r = resample_features(&data, fps_in, fps_out, frames_out);
        for j in 1..frames_out {
            prop_assert!(r[[j, 0]] >= r[[j - 1, 0]] - 1e-4);
        }
        if frames_out > 0 {
            prop_assert!((r[[0, 0]] - data[[0, 0]]).abs() < 1e-6);
        }
    }
}

#[test]
fn a_speech_gate_travels_in_the_model_file_and_rests_the_codes_it_rejects() {
    let mut w = VocaWeights::random(meta(16, 30), 3);
    let plain = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "plain.onnx").unwrap();
    assert!(plain.gate().is_none());
    // speech where feature 0 is positive
    let mut weight = vec![0.0; 16];
    weight[0] = 5.0;
    w.gate = Some(voca::net::SpeechGate { weight, bias: 0.0, rest: vec![0.25; CODE_DIM], low: 0.2, high: 0.8, description: "test".into() });
    let bytes = w.to_onnx(Precision::F32).unwrap();
    assert_eq!(VocaWeights::from_onnx_bytes(&bytes).unwrap().gate, w.gate, "the gate reads back as written");
    let gated = VocaModel::from_bytes(&bytes, "gated.onnx").unwrap();
    let mut windows = random_windows(80, 16, 4);
    for (j, mut row) in windows.frames.outer_iter_mut().enumerate() {
        row[0] = if (30..50).contains(&j) { 2.0 } else { -2.0 };
    }
    let (raw, codes) = (gated.network_codes_range(&windows, 0..80).unwrap(), gated.codes(&windows).unwrap());
    assert_eq!(raw, plain.codes(&windows).unwrap(), "the network is the same with or without a gate");
    assert!(codes.slice(s![..20, .., ..]).iter().all(|&c| c == 0.25), "far from speech: the rest code");
    assert_eq!(codes.slice(s![24..56, .., ..]), raw.slice(s![24..56, .., ..]), "speech passes unchanged");
    // a range gives the frames of the whole (streams ask for ranges)
    assert_eq!(gated.codes_range(&windows, 10..40).unwrap(), codes.slice(s![10..40, .., ..]));
    // a gate of the wrong size is refused at load
    let mut bad = w.clone();
    bad.gate.as_mut().unwrap().weight.pop();
    assert!(bad.to_onnx(Precision::F32).unwrap_err().contains("speech gate"));
}

#[test]
fn a_seal_layer_travels_in_the_model_file_and_seals_the_codes_it_detects() {
    let mut w = VocaWeights::random(meta(16, 30), 5);
    let plain = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "plain.onnx").unwrap();
    assert!(plain.seal().is_none());
    let windows = random_windows(40, 16, 6);
    let raw = plain.codes(&windows).unwrap();
    // the detector reads code 0 (sure where it is above its median); one path whose y gap is
    // code 1 + 2 mm, corrected through code 1 alone
    let mut c0: Vec<f32> = raw.slice(s![.., .., 0]).iter().copied().collect();
    c0.sort_by(f32::total_cmp);
    let median = c0[c0.len() / 2];
    let mut weight = vec![0.0; CODE_DIM];
    weight[0] = 1e4;
    let mut gap = vec![0.0; 3 * CODE_DIM];
    gap[CODE_DIM + 1] = 1.0;
    let mut correction = vec![0.0; CODE_DIM * 3];
    correction[3 + 1] = 1.0;
    w.seal = Some(voca::net::SealLayer {
        weight,
        feature_weight: Vec::new(),
        feature_rows: Vec::new(),
        hidden: None,
        bias: -1e4 * median,
        low: 0.5,
        high: 0.9,
        paths: vec!["vertices".into()],
        gap,
        gap_offset: vec![0.0, 2.0, 0.0],
        target: vec![0.0, 0.1, 0.0],
        correction,
        pairs: Vec::new(),
        reach_mm: None,
        centre: None,
        description: "test".into(),
    });
    let bytes = w.to_onnx(Precision::F32).unwrap();
    assert_eq!(VocaWeights::from_onnx_bytes(&bytes).unwrap().seal, w.seal, "the layer reads back as written");
    let sealed = VocaModel::from_bytes(&bytes, "sealed.onnx").unwrap();
    let codes = sealed.codes(&windows).unwrap();
    assert_eq!(sealed.network_codes_range(&windows, 0..40).unwrap(), raw, "the network is the same with or without a seal layer");
    let (mut touched, mut kept) = (0, 0);
    for t in 0..40usize {
        for k in 0..NUM_STYLES {
            let (r, c) = (raw.slice(s![t, k, ..]), codes.slice(s![t, k, ..]));
            if r[0] > median + 1e-3 {
                assert!((c[1] + 2.0 - 0.1).abs() < 1e-4, "a detected code seals to the target: {} → {}", r[1], c[1]);
                touched += 1;
            } else if r[0] < median - 1e-3 {
                assert_eq!(r, c, "an undetected code passes unchanged");
                kept += 1;
            }
            assert_eq!(r.slice(s![2..]), c.slice(s![2..]), "only the correction's code moves");
        }
    }
    assert!(touched > 100 && kept > 100, "{touched} sealed, {kept} kept");
    assert_eq!(sealed.codes_range(&windows, 10..30).unwrap(), codes.slice(s![10..30, .., ..]), "a range seals as the whole");
    let mut bad = w.clone();
    bad.seal.as_mut().unwrap().gap_offset.pop();
    assert!(bad.to_onnx(Precision::F32).unwrap_err().contains("seal layer"));
}

#[test]
fn a_labiodental_layer_reads_the_frames_features_acts_after_the_seal_and_yields_to_it() {
    let mut w = VocaWeights::random(meta(16, 30), 9);
    let windows = random_windows(40, 16, 4);
    let plain = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "plain.onnx").unwrap();
    let raw = plain.codes(&windows).unwrap();
    // the seal fires on code 0 above its median and moves code 1; the tuck's detector reads
    // feature 3 alone (sure where it is positive) and moves code 2 to its target
    let mut c0: Vec<f32> = raw.slice(s![.., .., 0]).iter().copied().collect();
    c0.sort_by(f32::total_cmp);
    let median = c0[c0.len() / 2];
    let layer = |weight: Vec<f32>, feature_weight: Vec<f32>, bias: f32, code: usize, target: f32| {
        let mut gap = vec![0.0; 3 * CODE_DIM];
        gap[CODE_DIM + code] = 1.0;
        let mut correction = vec![0.0; CODE_DIM * 3];
        correction[code * 3 + 1] = 1.0;
        voca::net::SealLayer {
            weight,
            feature_weight,
            feature_rows: Vec::new(),
            hidden: None,
            bias,
            low: 0.5,
            high: 0.9,
            paths: vec!["vertices".into()],
            gap,
            gap_offset: vec![0.0; 3],
            target: vec![0.0, target, 0.0],
            correction,
            pairs: Vec::new(),
            reach_mm: None,
            centre: Some([1, 2]),
            description: "test".into(),
        }
    };
    let mut seal_w = vec![0.0; CODE_DIM];
    seal_w[0] = 1e4;
    w.seal = Some(layer(seal_w, Vec::new(), -1e4 * median, 1, 5.0));
    let mut feat = vec![0.0; 16];
    feat[3] = 1e4;
    w.tuck = Some(layer(vec![0.0; CODE_DIM], feat, 0.0, 2, -3.0));
    let bytes = w.to_onnx(Precision::F32).unwrap();
    let back = VocaWeights::from_onnx_bytes(&bytes).unwrap();
    assert_eq!((&back.seal, &back.tuck), (&w.seal, &w.tuck), "both layers read back as written");
    let m = VocaModel::from_bytes(&bytes, "tucked.onnx").unwrap();
    let codes = m.codes(&windows).unwrap();
    let (sealed_only, strengths) = m.sealed_codes_range(&windows, 0..40).unwrap();
    let strengths = strengths.unwrap();
    let (mut tucked, mut yielded, mut kept) = (0, 0, 0);
    for t in 0..40usize {
        let x = windows.frames[[t, 3]];
        for k in 0..NUM_STYLES {
            let (r, c) = (raw.slice(s![t, k, ..]), codes.slice(s![t, k, ..]));
            assert_eq!(c[1], sealed_only[[t, k, 1]], "the tuck leaves the seal's code alone");
            let sealed = strengths[[t, k]];
            if x > 1e-3 && sealed == 0.0 {
                assert!((c[2] + 3.0).abs() < 1e-4, "a frame whose feature fires is tucked: {} → {}", r[2], c[2]);
                tucked += 1;
            } else if sealed >= 1.0 {
                assert_eq!(c[2], r[2], "a sealed code is not tucked");
                yielded += 1;
            } else if x < -1e-3 {
                assert_eq!(c[2], r[2], "a frame whose feature does not fire is not tucked");
                kept += 1;
            }
        }
    }
    assert!(tucked > 20 && yielded > 20 && kept > 20, "{tucked} tucked, {yielded} sealed, {kept} kept");
    assert_eq!(m.codes_range(&windows, 10..30).unwrap(), codes.slice(s![10..30, .., ..]), "a range tucks as the whole");
    let mut bad = w.clone();
    bad.tuck.as_mut().unwrap().feature_weight.push(0.0);
    assert!(bad.to_onnx(Precision::F32).unwrap_err().contains("labiodental layer"));
    bad.tuck.as_mut().unwrap().feature_weight.pop();
    bad.tuck.as_mut().unwrap().reach_mm = Some([3.0, 2.0]);
    assert!(bad.to_onnx(Precision::F32).unwrap_err().contains("reach"));
}

#[test]
fn a_model_whose_window_reads_one_row_less_ahead_gives_each_frame_the_code_before() {
    let mut w = VocaWeights::random(meta(12, 30), 8);
    let on_time = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "on_time.onnx").unwrap();
    w.meta.window_ahead -= 1;
    let late = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "late.onnx").unwrap();
    let windows = random_windows(40, 12, 2);
    let (a, b) = (on_time.codes(&windows).unwrap(), late.codes(&windows).unwrap());
    // away from the clip's start and end, where windows are padded
    for t in WINDOW..40 - WINDOW {
        let worst = (&b.slice(s![t, .., ..]) - &a.slice(s![t - 1, .., ..])).mapv(f32::abs).fold(0.0f32, |m, &x| m.max(x));
        assert!(worst < 1e-5, "frame {t}: {worst}");
    }
}
