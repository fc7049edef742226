//! A tiny end-to-end run: train steps on the written corpus, export, load in tract, compare.

use burn::tensor::Device;
use ndarray::s;
use voca::features::{LogMel, LogMelConfig};
use voca::head::synthetic::toy_head;
use voca::net::VocaModel;
use voca_corpus::corpus::Split;

use crate::data::{Dataset, Targets};
use crate::fixture::write_corpus;
use crate::train::{Batch, TrainConfig, fit_linear, train};
use crate::{NUM_STYLES, VocaNet, features_tensor, style_one_hot};

#[test]
fn least_squares_recovers_a_linear_map() {
    let x = ndarray::Array2::from_shape_fn((40, 3), |(i, j)| ((i * 7 + j * 3) % 11) as f32 / 11.0 + (i * j) as f32 * 0.01);
    let y = ndarray::Array2::from_shape_fn((40, 2), |(i, k)| 0.5 + (k as f32 + 1.0) * x[[i, 0]] - 2.0 * x[[i, 2]] * k as f32 + x[[i, 1]]);
    let (w, b) = fit_linear(&x, &y);
    let expected_w = [1.0, 1.0, 0.0, 2.0, 1.0, -2.0];
    for (g, e) in w.iter().zip(expected_w) {
        assert!((g - e).abs() < 1e-3, "weights {w:?}");
    }
    assert!(b.iter().all(|v| (v - 0.5).abs() < 1e-3), "bias {b:?}");
}

#[test]
fn a_short_run_trains_exports_and_runs_in_tract_as_in_burn() {
    let dir = tempfile::tempdir().unwrap();
    write_corpus(dir.path(), [3, 1, 0]);
    let ds = Dataset::load(dir.path(), &LogMel::new(LogMelConfig::default()), &[Split::Train, Split::Val], None).unwrap();
    let head = toy_head();
    let targets = Targets::new(&head, &ds.manifest.arkit_names, 0.0).unwrap();
    let out = dir.path().join("run");
    let cfg = TrainConfig { samples: 64 * 12, val_every: 64 * 4, lr: 1e-3, out: out.clone(), progress: false, ..TrainConfig::default() };
    let report = train(&ds, &head, &targets, &cfg).unwrap();
    println!("curve {:?}", report.curve);
    assert_eq!(report.curve.len(), 3);
    assert!(report.curve.iter().all(|(_, t, v)| t.is_finite() && v.is_some_and(f64::is_finite)));
    assert!(report.curve[2].1 < report.curve[0].1, "training loss did not fall: {:?}", report.curve);
    for f in ["model.onnx", "best.onnx", "last.onnx", "state.json", "losses.csv"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("losses.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);

    // the exported model in tract against burn on the same weights
    let model = VocaModel::load(&report.model).unwrap();
    assert_eq!(model.meta().vertex_count, head.vertex_count());
    assert_eq!(model.meta().styles.len(), NUM_STYLES);
    let device = Device::flex();
    let net = VocaNet::from_weights(&report.weights, &device).unwrap();
    let clip = &ds.clips[0];
    let codes = model.codes(&clip.windows).unwrap();
    let feats = features_tensor(&clip.windows.windows(), &device);
    let mut worst = 0f32;
    for k in 0..NUM_STYLES {
        let code = net.forward(feats.clone(), style_one_hot(&vec![k; clip.frames()], &device));
        let offsets = net.decode(code.clone()).into_data().try_into_vec::<f32>().unwrap();
        let arkit = net.decode_arkit(code.clone()).unwrap().into_data().try_into_vec::<f32>().unwrap();
        let got = code.into_data().try_into_vec::<f32>().unwrap();
        let expected = codes.slice(s![.., k, ..]);
        worst = got.iter().zip(expected.iter()).map(|(a, b)| (a - b).abs()).fold(worst, f32::max);
        let n3 = head.vertex_count() * 3;
        let na = ds.manifest.arkit_names.len();
        for f in [0, clip.frames() / 2, clip.frames() - 1] {
            let c = codes.slice(s![f, k, ..]);
            let o = model.decode_offsets(c);
            worst = o.iter().zip(&offsets[f * n3..(f + 1) * n3]).map(|(a, b)| (a - b).abs()).fold(worst, f32::max);
            let a = model.decode_arkit(c);
            worst = a.iter().zip(&arkit[f * na..(f + 1) * na]).map(|(a, b)| (a - b).abs()).fold(worst, f32::max);
        }
    }
    println!("exported model vs burn: {worst:e}");
    assert!(worst <= 1e-4, "tract and burn differ by {worst}");
    // the same comparison as `voca-train check-export` makes on a corpus's validation split
    let check = crate::train::check_export(&report.model, &ds, 1).unwrap();
    assert_eq!(check.clips, ds.clips.len());
    assert!(check.worst() <= 1e-4 && check.worst() >= worst * 0.5, "{check:?} against {worst}");

    // the ARKit head was fitted: it predicts the teacher's weights better than their mean
    let frames: Vec<_> = ds.sequences(Split::Train, 1);
    let b = Batch::gather(&ds, &frames, 1);
    let c = crate::train::codes(&net, &ds, &frames, &device);
    let pred = c
        .dot(&ndarray::Array2::from_shape_vec((ds.manifest.arkit_names.len(), 50), report.weights.arkit.weight.clone()).unwrap().t())
        + &ndarray::Array1::from(report.weights.arkit.bias.clone());
    let mean = b.weights.mean_axis(ndarray::Axis(0)).unwrap();
    let err: f32 = (&pred - &b.weights).mapv(|x| x * x).sum();
    let base: f32 = (&b.weights - &mean).mapv(|x| x * x).sum();
    println!("ARKit head: residual {err:.4} vs variance {base:.4}");
    assert!(err < base);

    // resuming continues from the checkpoint
    let more = TrainConfig { samples: 64 * 16, resume: true, ..cfg };
    let report2 = train(&ds, &head, &targets, &more).unwrap();
    assert_eq!(report2.state.samples, 64 * 16);
    assert_eq!(report2.curve.len(), 1);
}

#[test]
fn the_closure_term_weighs_the_gap_error_on_sealed_teacher_frames_only() {
    use crate::train::{CLOSED_GAP, LossFn};
    let dir = tempfile::tempdir().unwrap();
    write_corpus(dir.path(), [2, 1, 0]);
    let ds = Dataset::load(dir.path(), &LogMel::new(LogMelConfig::default()), &[Split::Train, Split::Val], None).unwrap();
    let head = toy_head();
    let targets = Targets::new(&head, &ds.manifest.arkit_names, 0.0).unwrap();
    let device = Device::flex();
    let meta = crate::train::model_meta(&ds, &head, "closure test");
    let net = VocaNet::init(meta, 7, &device).unwrap();
    let mut batch = Batch::gather(&ds, &ds.sequences(Split::Train, 2)[..16], 2);
    // every other sequence sealed: mouthClose 1 brings the toy head's inner lips together
    let close = ds.manifest.arkit_names.iter().position(|n| n == "mouthClose").unwrap();
    for r in 0..batch.weights.nrows() {
        if (r / 2) % 2 == 0 {
            batch.weights.row_mut(r).fill(0.0);
            batch.weights[[r, close]] = 1.0;
        }
    }
    let plain = LossFn::new(&targets, 10.0).loss(&net, &batch, &device).into_scalar::<f32>();
    let weight = 1000.0;
    let with = LossFn::new(&targets, 10.0).with_closure(&targets, &head, weight).unwrap().loss(&net, &batch, &device).into_scalar::<f32>();

    // the same term by hand: absolute gap vectors of the teacher and of the network
    let (u, l) = (head.landmark("lip_upper_inner").unwrap(), head.landmark("lip_lower_inner").unwrap());
    let offsets = net
        .decode(net.forward(features_tensor(&batch.windows, &device), style_one_hot(&batch.styles, &device)))
        .into_data()
        .try_into_vec::<f32>()
        .unwrap();
    let n3 = head.vertex_count() * 3;
    let full = targets.basis.clone();
    let mut sum = 0f64;
    let mut sealed = 0;
    for r in 0..batch.weights.nrows() {
        let teacher = batch.weights.row(r).dot(&full);
        let at = |v: usize, c: usize| targets.moving.iter().position(|&m| m == v).map(|p| teacher[p * 3 + c]).unwrap_or(0.0);
        let gap_t: Vec<f32> = (0..3).map(|c| head.template[[u, c]] - head.template[[l, c]] + at(u, c) - at(l, c)).collect();
        let gap_p: Vec<f32> = (0..3)
            .map(|c| head.template[[u, c]] - head.template[[l, c]] + offsets[r * n3 + u * 3 + c] - offsets[r * n3 + l * 3 + c])
            .collect();
        if gap_t.iter().map(|x| x * x).sum::<f32>() < CLOSED_GAP * CLOSED_GAP {
            sealed += 1;
            sum += gap_t.iter().zip(&gap_p).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>();
        }
    }
    assert_eq!(sealed, batch.weights.nrows() / 2, "only the sealed rows count");
    let expected = weight as f64 * sum / batch.weights.nrows() as f64;
    println!("closure term {} expected {expected}", with - plain);
    assert!(expected > 0.0);
    assert!(((with - plain) as f64 - expected).abs() <= 1e-3 * expected, "closure term {} against {expected}", with - plain);
}

#[test]
fn the_learning_rate_decays_along_a_cosine_to_its_final_value() {
    let cfg = TrainConfig { lr: 1e-3, lr_final: Some(1e-5), samples: 1000, ..TrainConfig::default() };
    assert_eq!(cfg.lr_at(0), 1e-3);
    assert!((cfg.lr_at(500) - (1e-3 + 1e-5) / 2.0).abs() < 1e-12);
    assert!((cfg.lr_at(1000) - 1e-5).abs() < 1e-15 && cfg.lr_at(5000) == cfg.lr_at(1000));
    let rates: Vec<f64> = (0..=10).map(|k| cfg.lr_at(k * 100)).collect();
    assert!(rates.windows(2).all(|w| w[1] < w[0]), "{rates:?}");
    assert_eq!(cfg.lr_text(), "0.001 decayed to 0.00001 (cosine)");
    let constant = TrainConfig { lr_final: None, ..cfg };
    assert!((0..=10).all(|k| constant.lr_at(k * 100) == 1e-3));
    assert_eq!(constant.lr_text(), "0.001");
}
