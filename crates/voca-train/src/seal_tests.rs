//! `fit-seal` on a small teacher-rendered corpus with an untrained network: a valid layer for
//! the vertex and ARKit paths whose gap rows are the decoders' own, which seals the frames it
//! detects and travels in the model file. (The shipped model's seals on real speech are checked
//! in `eval_tests`.)

use ndarray::Array1;
use voca::head::{ARKIT_52, FaceParams};
use voca::net::onnx::Precision;
use voca::net::{VocaModel, VocaWeights};

use crate::seal::{SealOptions, fit, gap_rows, seam_pairs};

/// Four utterances full of bilabials, rendered by the teacher, with an untrained network.
fn bilabial_fixture(dir: &std::path::Path) -> (voca::head::HeadModel, VocaWeights, VocaModel) {
    let phones: [&[&str]; 4] = [
        &["sil", "m", "aa", "p", "aa", "b", "iy", "sil"],
        &["sil", "b", "ow", "m", "ae", "p", "sil"],
        &["sil", "p", "aa", "m", "uw", "b", "sil"],
        &["sil", "m", "ae", "b", "iy", "sil"],
    ];
    crate::fixture::layer_fixture(dir, phones, 7)
}

#[test]
fn a_fitted_seal_layer_reads_the_decoders_gaps_and_seals_what_it_detects() {
    let dir = tempfile::tempdir().unwrap();
    let (head, w, net) = bilabial_fixture(dir.path());
    let f = fit(&w, &net, &head, dir.path(), &SealOptions { utterances: 8, held_out: 2, ..Default::default() }).unwrap();
    f.layer.validate().unwrap();
    assert_eq!(f.layer.paths, ["vertices", "arkit"]);
    println!("train {:?}\nheld out {:?}", f.train, f.held_out);
    assert!(f.train.sealed > 10 && f.held_out.frames > 30, "{:?} {:?}", f.train, f.held_out);

    // the gap rows are the decoders': a code's vertex gap, and its ARKit weights' gap on the head
    let pairs = seam_pairs(&head, 4).unwrap();
    assert_eq!(pairs, f.layer.pairs);
    let (g, g0) = gap_rows(&w, &head, &pairs).unwrap();
    let (u, l) = (head.landmark("lip_upper_inner").unwrap(), head.landmark("lip_lower_inner").unwrap());
    let code: Vec<f32> = (0..voca::CODE_DIM).map(|k| ((k * 7 % 11) as f32 - 5.0) * 0.1).collect();
    let v = &head.template + &net.decode_offsets(ndarray::ArrayView1::from(&code));
    let arkit = net.decode_arkit(ndarray::ArrayView1::from(&code));
    let expression: Vec<f32> =
        head.expression.names.iter().map(|n| ARKIT_52.iter().position(|a| a == n).map_or(0.0, |k| arkit[k])).collect();
    let va = head.vertices(&FaceParams { expression: &expression, ..Default::default() }).unwrap();
    let gz = g.dot(&Array1::from_iter(code.iter().map(|&x| f64::from(x)))) + &g0;
    // rows per path: the centre's 3, then one per pair
    let r = g.nrows() / 2;
    assert_eq!(r, 3 + pairs.len());
    for c in 0..3 {
        let (vert, ark) = (f64::from(v[[u, c]] - v[[l, c]]) * 1e3, f64::from(va[[u, c]] - va[[l, c]]) * 1e3);
        assert!((gz[c] - vert).abs() < 1e-3, "vertex gap {c}: rows {} against the decoder's {vert}", gz[c]);
        assert!((gz[r + c] - ark).abs() < 1e-3, "ARKit gap {c}: rows {} against the head's {ark}", gz[r + c]);
    }
    for (i, p) in pairs.iter().enumerate() {
        let (a, b) = (p[0] as usize, p[1] as usize);
        let vert = f64::from(v[[a, 1]] - v[[b, 1]]) * 1e3;
        assert!((gz[3 + i] - vert).abs() < 1e-3, "pair {i}: rows {} against the decoder's {vert}", gz[3 + i]);
        // the upper vertex above the lower at rest, either side of the centre
        assert!(head.template[[a, 1]] > head.template[[b, 1]], "pair {i} {p:?}");
    }
    let centre = head.template[[u, 0]];
    assert_eq!(pairs.iter().filter(|p| head.template[[p[0] as usize, 0]] > centre).count(), 4, "four pairs each side");

    // what it detects, it seals: the teacher's sealed frames come nearer on both paths
    assert!(f.train.sealed_touched > 0, "{:?}", f.train);
    assert!(f.train.sealed_gap_mm[1] < f.train.sealed_gap_mm[0] - 0.1, "vertex gap {:?}", f.train.sealed_gap_mm);
    assert!(f.train.sealed_arkit_gap_mm[1] < f.train.sealed_arkit_gap_mm[0] - 0.1, "ARKit gap {:?}", f.train.sealed_arkit_gap_mm);
    // and the layer travels in the model file
    let mut with = w.clone();
    with.seal = Some(f.layer.clone());
    let back = VocaWeights::from_onnx_bytes(&with.to_onnx(Precision::F32).unwrap()).unwrap();
    assert_eq!(back.seal.as_ref(), Some(&f.layer));
    let sealed = VocaModel::from_bytes(&with.to_onnx(Precision::F32).unwrap(), "sealed.onnx").unwrap();
    assert!(fit(&with, &sealed, &head, dir.path(), &SealOptions::default()).is_err(), "a fit needs the network's own codes");
}

#[test]
fn a_detector_with_feature_rows_and_a_hidden_layer_travels_in_the_model_file_and_seals() {
    let dir = tempfile::tempdir().unwrap();
    let (head, w, net) = bilabial_fixture(dir.path());
    let ahead = w.meta.window_ahead as i32;
    let opts = SealOptions {
        utterances: 8,
        held_out: 2,
        features: true,
        feature_rows: vec![-2, ahead],
        hidden_units: 4,
        hidden_epochs: 8,
        ..Default::default()
    };
    let f = fit(&w, &net, &head, dir.path(), &opts).unwrap();
    let d = w.meta.feature_dim;
    assert_eq!(f.layer.feature_rows, [-2, ahead]);
    assert_eq!(f.layer.feature_weight.len(), 2 * d, "two rows of features");
    let h = f.layer.hidden.as_ref().expect("a hidden layer");
    assert_eq!((h.bias.len(), h.weight.len()), (4, 4 * (voca::CODE_DIM + 2 * d)));
    f.layer.validate_features(d, w.meta.window_ahead).unwrap();
    assert!(f.train.sealed_gap_mm[1] < f.train.sealed_gap_mm[0] - 0.1, "vertex gap {:?}", f.train.sealed_gap_mm);
    // a row past the model's window is refused at the fit
    let past = SealOptions { feature_rows: vec![ahead + 1], ..opts.clone() };
    assert!(fit(&w, &net, &head, dir.path(), &past).is_err());
    // the model file keeps it, and a model loaded from the file runs it
    let mut with = w.clone();
    with.seal = Some(f.layer.clone());
    let bytes = with.to_onnx(Precision::F32).unwrap();
    assert_eq!(VocaWeights::from_onnx_bytes(&bytes).unwrap().seal.as_ref(), Some(&f.layer));
    assert_eq!(VocaModel::from_bytes(&bytes, "hidden.onnx").unwrap().seal(), Some(&f.layer));
}

#[test]
fn a_wide_feature_vector_is_fitted_by_the_hidden_layers_training_and_seals() {
    // past `newton_max_features`, the linear detector starts from the code's alone and Adam
    // fits its feature weights with the hidden layer (Newton's method is cubic in the inputs)
    let dir = tempfile::tempdir().unwrap();
    let (head, w, net) = bilabial_fixture(dir.path());
    let opts = SealOptions {
        utterances: 8,
        held_out: 2,
        features: true,
        feature_rows: vec![-1, 0, 1],
        hidden_units: 4,
        hidden_epochs: 8,
        newton_max_features: 0,
        ..Default::default()
    };
    // without a hidden layer, so wide a linear detector is refused before the corpus is read
    let linear = SealOptions { hidden_units: 0, ..opts.clone() };
    let e = fit(&w, &net, &head, dir.path(), &linear).unwrap_err().to_string();
    assert!(e.contains("Newton") && e.contains("--hidden"), "{e}");
    let f = fit(&w, &net, &head, dir.path(), &opts).unwrap();
    assert_eq!(f.layer.feature_weight.len(), 3 * w.meta.feature_dim);
    assert!(f.layer.feature_weight.iter().any(|&x| x != 0.0), "the feature weights were trained");
    f.layer.validate_features(w.meta.feature_dim, w.meta.window_ahead).unwrap();
    assert!(f.train.sealed_gap_mm[1] < f.train.sealed_gap_mm[0] - 0.1, "vertex gap {:?}", f.train.sealed_gap_mm);
}
