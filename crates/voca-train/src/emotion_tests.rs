//! The shipped model's emotions on the demo line: each keeps the bilabials sealed as the
//! neutral face does, and changes articulation as its recipe says (sad opens less, surprised
//! more, happy spreads the lips).

use std::path::PathBuf;

use voca::audio::{AudioClip, AudioOptions};
use voca::emotion::{EmotionKind, EmotionMix};
use voca::head::HeadModel;
use voca::net::StyleMix;

use crate::eval::{Face, counted_bilabials, curves, displacements, pipeline};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn p95(x: &[f32]) -> f32 {
    crate::eval::percentile(x, 0.95)
}

#[test]
fn the_shipped_emotions_keep_the_seals_and_change_articulation_as_described() {
    let p = pipeline(&root().join("assets/models/voca-default.onnx")).unwrap();
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let layer = p.model.emotions().expect("the shipped model has emotions");
    assert_eq!(layer.kinds().count(), voca::emotion::NUM_EMOTIONS);
    let audio = AudioClip::load(root().join("assets/voice/demo.wav"), &AudioOptions::default()).unwrap();
    let text = std::fs::read_to_string(root().join("assets/voice/demo.phones.tsv")).unwrap();
    let phones = voca_corpus::timing::from_tsv(&text).unwrap();
    let style = StyleMix::default();
    let neutral = curves(&head, &displacements(&Face::Model(&p), &head, &audio, &style).unwrap()).unwrap();
    let narrowest = |gap: &[f32], s: &voca_corpus::PhoneSeg| {
        let (a, b) = (((s.start * 60.0) as usize).saturating_sub(1), ((s.end * 60.0).ceil() as usize + 1).min(gap.len() - 1));
        gap[a..=b].iter().copied().fold(f32::MAX, f32::min)
    };
    let bilabials: Vec<_> = counted_bilabials(&phones).collect();
    assert!(bilabials.len() >= 4, "the demo line has its bilabials");
    let mean = |x: &[f32]| x.iter().sum::<f32>() / x.len() as f32;
    for kind in &EmotionKind::ALL[1..] {
        let face = Face::Emotional(Box::new(Face::Model(&p)), EmotionMix::one(*kind, 1.0));
        let c = curves(&head, &displacements(&face, &head, &audio, &style).unwrap()).unwrap();
        for s in &bilabials {
            let (e, n) = (narrowest(&c.gap, s) * 1e3, narrowest(&neutral.gap, s) * 1e3);
            println!("{kind}: {:?} at {:.2} s: narrowest {e:.2} mm (neutral {n:.2})", s.phone, s.start);
            assert!(e <= n + 0.6, "{kind}: the {:?} at {:.2} s is {e:.2} mm open, neutral {n:.2} mm", s.phone, s.start);
        }
        let (pe, pn) = (p95(&c.gap), p95(&neutral.gap));
        let (we, wn) = (mean(&c.width), mean(&neutral.width));
        println!("{kind}: gap p95 {:.1} mm (neutral {:.1}), mean width {:.1} mm (neutral {:.1})", pe * 1e3, pn * 1e3, we * 1e3, wn * 1e3);
        match kind {
            EmotionKind::Sad => assert!(pe < 0.85 * pn, "sad opens less: {pe} against {pn}"),
            EmotionKind::Surprised => assert!(pe > 1.1 * pn, "surprised opens more: {pe} against {pn}"),
            EmotionKind::Happy => assert!(we > wn + 0.005, "happy spreads the lips: {we} against {wn}"),
            _ => assert!(pe > 0.6 * pn, "{kind} still opens: {pe} against {pn}"),
        }
    }
    // intensity 0 is the model's own face, exactly
    let zero = Face::Emotional(Box::new(Face::Model(&p)), EmotionMix::one(EmotionKind::Happy, 0.0));
    assert_eq!(curves(&head, &displacements(&zero, &head, &audio, &style).unwrap()).unwrap().gap, neutral.gap);
}

/// `fit-emotions` on a small teacher-rendered corpus with an untrained network: a valid layer of all seven
/// emotions, whose held faces part no lips and whose maps explain more of the teacher's change
/// than leaving the codes as they are.
#[test]
fn a_fitted_layer_is_complete_and_beats_no_map() {
    use voca::net::VocaWeights;
    use voca::net::onnx::Precision;

    use crate::emotion::{FitOptions, fit};

    use voca_corpus::corpus::Split;
    let dir = tempfile::tempdir().unwrap();
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    // hand-timed phones rendered by the teacher, with audio that follows them
    let specs: [voca_corpus::fixture::Spec<'_>; 3] = [
        ("u000000", &["sil", "m", "aa", "p", "aa", "b", "iy", "sil"], &[0], Split::Train, "espeak-"),
        ("u000001", &["sil", "f", "ow", "m", "ae", "p", "sil"], &[3], Split::Train, "espeak-"),
        ("u000002", &["sil", "b", "aa", "m", "uw", "sil"], &[5], Split::Train, "flite-"),
    ];
    voca_corpus::fixture::tone_corpus(dir.path(), &head, &specs).unwrap();
    let (w, net) = crate::fixture::untrained_model(&head, 5);
    let f = fit(&w, &net, &head, dir.path(), &FitOptions { utterances: 6, ..Default::default() }).unwrap();
    assert!(f.frames > 60, "{} frames", f.frames);
    f.layer.validate().unwrap();
    assert_eq!(f.layer.kinds().collect::<Vec<_>>(), EmotionKind::ALL[1..].to_vec());
    for (name, _) in EmotionKind::ALL[1..].iter().flat_map(|k| f.layer.face_of(*k)) {
        assert!(!voca_corpus::teacher::LIP_PARTING.contains(&name), "a held face parts the lips with `{name}`");
    }
    assert!(f.layer.face_of(EmotionKind::Sad).iter().any(|(n, w)| *n == "browInnerUp" && *w > 0.5));
    for r in &f.reports {
        println!("{}: map error {:.3}", r.emotion, r.relative_error);
        assert!(r.relative_error < 0.95, "{}: the map explains too little ({})", r.emotion, r.relative_error);
    }
    // the layer travels in the model file
    let mut with = w.clone();
    with.emotions = Some(f.layer.clone());
    let back = VocaWeights::from_onnx_bytes(&with.to_onnx(Precision::F32).unwrap()).unwrap();
    assert_eq!(back.emotions.as_ref(), Some(&f.layer));
}
