//! A tiny corpus written by the tests: synthetic audio, smooth teacher weights on the toy head's
//! ARKit shapes, a manifest in the generator's schema.

use std::collections::BTreeMap;
use std::path::Path;

use voca::head::synthetic::TOY_EXPRESSIONS;
use voca::net::frame_count;
use voca_corpus::corpus::{Entry, FORMAT, FORMAT_VERSION, Manifest, Rendering, Split, write_wav};
use voca_corpus::phones::Engine;
use voca_corpus::styles::default_styles;

/// Writes a corpus of `per_split` utterances in each split into `dir` and returns its manifest.
pub fn write_corpus(dir: &Path, per_split: [usize; 3]) -> Manifest {
    let styles = default_styles();
    std::fs::create_dir_all(dir.join("audio")).unwrap();
    std::fs::create_dir_all(dir.join("arkit")).unwrap();
    let mut utterances = Vec::new();
    let mut i = 0usize;
    for (split, count) in [Split::Train, Split::Val, Split::Test].into_iter().zip(per_split) {
        for _ in 0..count {
            let id = format!("u{i:06}");
            let duration = 0.6 + 0.15 * (i % 4) as f64;
            let n = (duration * 16_000.0) as usize;
            let duration = n as f64 / 16_000.0;
            // a syllable rate of 4 Hz: voiced bursts whose loudness the mouth follows
            let env = |t: f64| (0.5 - 0.5 * (2.0 * std::f64::consts::PI * 4.0 * t + i as f64).cos()).powi(2);
            let samples: Vec<f32> = (0..n)
                .map(|s| {
                    let t = s as f64 / 16_000.0;
                    (0.3 * env(t)
                        * ((2.0 * std::f64::consts::PI * (140.0 + 10.0 * i as f64) * t).sin()
                            + 0.3 * (2.0 * std::f64::consts::PI * 700.0 * t).sin())) as f32
                })
                .collect();
            write_wav(&dir.join(format!("audio/{id}.wav")), &samples, 16_000).unwrap();
            let frames = frame_count(duration as f32);
            let mut renderings = Vec::new();
            for style in [i % 8, (i + 3) % 8] {
                let mut w = Vec::with_capacity(frames * TOY_EXPRESSIONS.len());
                for f in 0..frames {
                    let t = f as f64 / 60.0;
                    let open = (env(t) * (0.6 + 0.05 * style as f64)) as f32;
                    let smile = 0.1 * style as f32 / 7.0;
                    w.extend_from_slice(&[open, 0.2 * (1.0 - open), 0.3 * open * open, smile, smile, 0.0]);
                }
                let name = &styles[style].name;
                let file = format!("arkit/{id}.{name}.npy");
                std::fs::write(dir.join(&file), voca::npy::encode(&[frames, TOY_EXPRESSIONS.len()], &w)).unwrap();
                renderings.push(Rendering { style: name.clone(), index: style, weights: file });
            }
            utterances.push(Entry {
                id: id.clone(),
                text: "test".into(),
                voice: format!("voice{}", i % 3),
                engine: Engine::Espeak,
                engine_voice: "test".into(),
                language: "en".into(),
                speaker: format!("{split:?}-{}", i % 2),
                rate: 1.0,
                pitch: 1.0,
                split,
                duration_s: duration,
                frames,
                audio: format!("audio/{id}.wav"),
                phones: format!("phones/{id}.tsv"),
                styles: renderings,
            });
            i += 1;
        }
    }
    let manifest = Manifest {
        format: FORMAT.into(),
        version: FORMAT_VERSION,
        seed: 0,
        fps: 60.0,
        sample_rate: 16_000,
        head: "toy".into(),
        arkit_names: TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(),
        styles,
        splits: BTreeMap::new(),
        utterances,
        failed: Vec::new(),
    };
    std::fs::write(dir.join("manifest.json"), serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    manifest
}

/// An untrained network for `head` on 80-d log-mel features with the ARKit-52 output (the
/// fitting tests' model): its weights and the model tract runs.
pub fn untrained_model(head: &voca::head::HeadModel, seed: u64) -> (voca::net::VocaWeights, voca::net::VocaModel) {
    let meta = voca::net::ModelMeta {
        encoder: voca::features::LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: head.vertex_count(),
        styles: (0..8).map(|i| format!("s{i}")).collect(),
        arkit_names: voca::head::ARKIT_52.iter().map(|s| s.to_string()).collect(),
        has_jaw: false,
        head: "default".into(),
        description: String::new(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    let w = voca::net::VocaWeights::random(meta, seed);
    let net = voca::net::VocaModel::from_bytes(&w.to_onnx(voca::net::onnx::Precision::F32).unwrap(), "random.onnx").unwrap();
    (w, net)
}

/// The shipped default head, a teacher-rendered corpus in `dir` of four utterances of these
/// phones (three for training, the last held out; eSpeak NG and flite voices) and an untrained
/// network of `seed` on it: the material the layers' fits are tested on.
pub fn layer_fixture(dir: &Path, phones: [&[&str]; 4], seed: u64) -> (voca::head::HeadModel, voca::net::VocaWeights, voca::net::VocaModel) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let head = voca::head::HeadModel::load(root.join("assets/heads/default.vhead")).unwrap();
    let specs: [voca_corpus::fixture::Spec<'_>; 4] = [
        ("u000000", phones[0], &[0], Split::Train, "espeak-"),
        ("u000001", phones[1], &[3], Split::Train, "espeak-"),
        ("u000002", phones[2], &[5], Split::Train, "flite-"),
        ("u000003", phones[3], &[0], Split::Val, "flite-"),
    ];
    voca_corpus::fixture::tone_corpus(dir, &head, &specs).unwrap();
    let (w, net) = untrained_model(&head, seed);
    (head, w, net)
}
