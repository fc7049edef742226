//! `fit-tuck` on a small teacher-rendered corpus with an untrained network: a valid layer whose
//! rows are the decoders' vector from the upper incisor edge to the lower lip, whose detector
//! reads the frame's features, which brings the teacher's tucked frames to the incisors, yields
//! to the seal and travels in the model file. (The shipped model's labiodentals on real speech
//! are checked in `eval_tests`.)

use ndarray::Array1;
use voca::head::{ARKIT_52, FaceParams};
use voca::net::VocaModel;
use voca::net::onnx::Precision;

use crate::tuck::{TuckOptions, fit, tuck_points, tuck_rows};

#[test]
fn a_fitted_labiodental_layer_brings_the_lower_lip_to_the_incisors_where_the_teacher_tucks() {
    let dir = tempfile::tempdir().unwrap();
    let phones: [&[&str]; 4] = [
        &["sil", "f", "aa", "v", "iy", "f", "aa", "sil"],
        &["sil", "v", "ow", "f", "ae", "m", "aa", "sil"],
        &["sil", "f", "uw", "v", "aa", "f", "sil"],
        &["sil", "v", "ae", "f", "iy", "sil"],
    ];
    let (head, w, net) = crate::fixture::layer_fixture(dir.path(), phones, 11);
    let opts = TuckOptions { utterances: 8, held_out: 2, ..Default::default() };
    let f = fit(&w, &net, &head, dir.path(), &opts).unwrap();
    f.layer.validate().unwrap();
    f.layer.validate_features(80, 3).unwrap();
    println!("train {:?}\nheld out {:?}", f.train, f.held_out);
    assert_eq!(f.layer.paths, ["vertices", "arkit"]);
    assert_eq!(f.layer.feature_weight.len(), 80, "the detector reads the frame's log-mel row");
    assert!(f.train.tucked > 10 && f.train.other > 10, "{:?}", f.train);

    // the rows are the decoders': the lower-lip vertex less the incisor edge
    let [lip, edge] = tuck_points(&head).unwrap();
    assert_eq!(f.layer.centre, Some([lip as u32, edge as u32]));
    let (g, g0) = tuck_rows(&w, &head, [lip, edge]).unwrap();
    let code: Vec<f32> = (0..voca::CODE_DIM).map(|k| ((k * 5 % 13) as f32 - 6.0) * 0.1).collect();
    let v = &head.template + &net.decode_offsets(ndarray::ArrayView1::from(&code));
    let arkit = net.decode_arkit(ndarray::ArrayView1::from(&code));
    let expression: Vec<f32> =
        head.expression.names.iter().map(|n| ARKIT_52.iter().position(|a| a == n).map_or(0.0, |k| arkit[k])).collect();
    let va = head.vertices(&FaceParams { expression: &expression, ..Default::default() }).unwrap();
    let gz = g.dot(&Array1::from_iter(code.iter().map(|&x| f64::from(x)))) + &g0;
    for c in 0..3 {
        let (vert, ark) = (f64::from(v[[lip, c]] - v[[edge, c]]) * 1e3, f64::from(va[[lip, c]] - va[[edge, c]]) * 1e3);
        assert!((gz[c] - vert).abs() < 1e-3, "vertex row {c}: {} against the decoder's {vert}", gz[c]);
        assert!((gz[3 + c] - ark).abs() < 1e-3, "ARKit row {c}: {} against the head's {ark}", gz[3 + c]);
    }
    // the lower-lip vertex is the measure's nearest at rest, below and in front of the edge
    let t = &head.template;
    assert!(t[[lip, 1]] < t[[edge, 1]] + 1e-3 && t[[lip, 2]] >= t[[edge, 2]], "lip {lip} edge {edge}");
    // the target: the rest vector at the contact distance
    let target = (f.layer.target[..3].iter().map(|x| x * x).sum::<f32>()).sqrt();
    assert!((target - 1.0).abs() < 1e-4, "target {target} mm");

    // what it detects, it tucks: the teacher's tucked frames come nearer; other frames rarely move
    assert!(f.train.tucked_touched * 2 > f.train.tucked, "{:?}", f.train);
    assert!(f.train.tucked_mm[1] < f.train.tucked_mm[0] - 0.3, "lower lip to incisor edge {:?}", f.train.tucked_mm);
    assert!(f.train.other_touched * 4 < f.train.other, "{:?}", f.train);

    // it travels in the model file, acts after the seal, and yields to it
    let mut with = w.clone();
    with.tuck = Some(f.layer.clone());
    let bytes = with.to_onnx(Precision::F32).unwrap();
    let back = voca::net::VocaWeights::from_onnx_bytes(&bytes).unwrap();
    assert_eq!(back.tuck.as_ref(), Some(&f.layer));
    let tucked = VocaModel::from_bytes(&bytes, "tucked.onnx").unwrap();
    assert!(tucked.tuck().is_some());
    assert!(fit(&with, &tucked, &head, dir.path(), &opts).is_err(), "a fit needs the codes without a labiodental layer");
    let mut wrong = with.clone();
    wrong.tuck.as_mut().unwrap().feature_weight.pop();
    assert!(wrong.to_onnx(Precision::F32).unwrap_err().contains("labiodental layer"), "feature weights of the wrong dimension");
}
