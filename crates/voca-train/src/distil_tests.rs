//! Distillation end to end on the written corpus: a student on live features learns a teacher's
//! codes, keeps its decoders and exports a live model that streams.

use voca::features::LogMel;
use voca::head::synthetic::{TOY_EXPRESSIONS, toy_head};
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, VocaModel, VocaWeights, Widths};
use voca_corpus::corpus::Split;

use crate::distil::{DistilConfig, DistilData, distil};
use crate::fixture::write_corpus;
use crate::train::TrainConfig;

/// Mean squared difference of a model's codes from the teacher's over the training clips.
fn code_error(model: &VocaModel, data: &DistilData) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for c in data.clips.iter().filter(|c| c.split == Split::Train) {
        let codes = model.codes(&c.clean).unwrap();
        sum += (&codes - &c.codes).mapv(|v| f64::from(v * v)).sum();
        n += codes.len();
    }
    sum / n as f64
}

#[test]
fn a_student_learns_the_teachers_codes_and_keeps_its_decoders() {
    let dir = tempfile::tempdir().unwrap();
    write_corpus(dir.path(), [4, 1, 0]);
    let head = toy_head();
    let head_file = dir.path().join("toy.vhead");
    head.save(&head_file).unwrap();
    // a teacher on the 50 fps log-mel encoder (random weights: any codes will do)
    let meta = ModelMeta {
        encoder: LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: head.vertex_count(),
        styles: (0..8).map(|i| format!("s{i}")).collect(),
        arkit_names: TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(),
        has_jaw: true,
        head: "toy".into(),
        description: String::new(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    let teacher_w = VocaWeights::random(meta, 5);
    let teacher_file = dir.path().join("teacher.onnx");
    std::fs::write(&teacher_file, teacher_w.to_onnx(Precision::F32).unwrap()).unwrap();
    let teacher = VocaModel::load(&teacher_file).unwrap();

    let widths = Widths { conv: [16, 16, 24, 24], fc1: 48 };
    let dc = DistilConfig {
        teacher: teacher_file.clone(),
        corpora: vec![dir.path().to_path_buf()],
        head: head_file,
        ahead: 2,
        gap_weight: 10.0,
        lip_weight: 2.0,
        widths,
        style_in_convs: true,
    };
    let out = dir.path().join("run");
    let cfg = TrainConfig {
        samples: 128 * 40,
        batch: 128,
        seq_len: 4,
        val_every: 128 * 20,
        lr: 3e-3,
        out: out.clone(),
        progress: false,
        ..TrainConfig::default()
    };
    let student_w = distil(&dc, &cfg).unwrap();

    // the student's file: a live model with the teacher's decoders
    let student = VocaModel::load(out.join("model.onnx")).unwrap();
    assert!(voca::stream::is_live(&student));
    assert_eq!((student.meta().window_ahead, student.meta().widths), (2, widths));
    assert_eq!(student_w.decoder, teacher_w.decoder);
    assert_eq!((student_w.arkit.clone(), student_w.jaw.clone()), (teacher_w.arkit.clone(), teacher_w.jaw.clone()));
    assert!(student_w.gate.is_none(), "the gate is fitted afterwards (fit-gate)");
    // it learnt: closer to the teacher's codes than where it started
    let data = DistilData::load(&[dir.path().to_path_buf()], &teacher).unwrap();
    let mut start_meta = student.meta().clone();
    start_meta.description.clear();
    let start = VocaModel::from_bytes(&VocaWeights::init(start_meta, cfg.seed).to_onnx(Precision::F32).unwrap(), "start.onnx").unwrap();
    let (before, after) = (code_error(&start, &data), code_error(&student, &data));
    assert!(after < 0.7 * before, "code error {before} at the start, {after} after");
    let losses = std::fs::read_to_string(out.join("losses.csv")).unwrap();
    assert_eq!(losses.lines().count(), 3, "{losses}");

    // with the style in FC 1 only, the convolutions' style weights stay zero through training
    // (the runtime then shares them between the styles), and the styles still differ
    let shared = DistilConfig { style_in_convs: false, ..dc };
    let out = dir.path().join("run-shared");
    let cfg = TrainConfig { samples: 128 * 20, out: out.clone(), ..cfg };
    let w = distil(&shared, &cfg).unwrap();
    assert!(!w.convs_read_style(), "the convolutions' style weights moved");
    assert_ne!(w.fc1, student_w.fc1);
    let model = VocaModel::load(out.join("model.onnx")).unwrap();
    let codes = model.codes(&data.clips[0].clean).unwrap();
    let spread = (&codes.slice(ndarray::s![.., 0, ..]) - &codes.slice(ndarray::s![.., 3, ..])).iter().fold(0f32, |m, x| m.max(x.abs()));
    assert!(spread > 1e-4, "the styles give the same codes ({spread})");
    let after_shared = code_error(&model, &data);
    assert!(after_shared < 0.8 * before, "code error {before} at the start, {after_shared} after (style in FC 1 only)");

    // fine-tuning starts from a file's network: from the first student (whose convolutions
    // read the style) with the style in FC 1 only, its convolutions' style weights are cleared;
    // at a vanishing learning rate the rest stays the file's
    let tuned_out = dir.path().join("run-tuned");
    let cfg = TrainConfig {
        samples: 128 * 4,
        lr: 1e-9,
        lr_final: Some(1e-12),
        init: Some(out.parent().unwrap().join("run").join("model.onnx")),
        out: tuned_out,
        ..cfg
    };
    let tuned = distil(&shared, &cfg).unwrap();
    assert!(!tuned.convs_read_style(), "the file's convolution style weights were kept");
    let moved = tuned.fc1.weight.iter().zip(&student_w.fc1.weight).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(moved < 1e-4, "FC 1 moved by {moved} from the file's");
    let moved = tuned.conv[3].weight.iter().zip(&student_w.conv[3].weight).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(moved < 1e-4, "the last convolution moved by {moved} from the file's");
}
