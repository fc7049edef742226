//! The generator end to end on a few utterances: files, manifest, splits, determinism.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use voca_corpus::corpus::{self, Manifest, Split};
use voca_corpus::styles::default_styles;
use voca_corpus::{Engine, timing, voices};

fn options(out: &Path, seed: u64) -> Option<corpus::Options> {
    let e = voca_corpus::Engines::detect();
    let mut ids = Vec::new();
    if e.has(Engine::Flite) {
        ids.extend(["flite-slt", "flite-rms"]);
    }
    if e.has(Engine::Espeak) {
        ids.extend(["espeak-en-us", "espeak-en-us+f2"]);
    }
    if ids.is_empty() {
        println!("skipping: neither flite nor eSpeak NG is installed");
        return None;
    }
    Some(corpus::Options {
        out: out.to_path_buf(),
        utterances: 6,
        voices: voices::select(&ids.join(",")).unwrap(),
        seed,
        styles: default_styles(),
        val_speakers: vec!["espeak-f2".into()],
        test_speakers: vec!["rms".into()],
        max_styles_per_utterance: 2,
        progress: false,
    })
}

fn sentences() -> BTreeMap<String, Vec<String>> {
    let mut m = BTreeMap::new();
    m.insert("en".to_string(), voca_corpus::text::load("en").unwrap()[..40].to_vec());
    m
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    for sub in ["audio", "phones", "arkit"] {
        for e in std::fs::read_dir(dir.join(sub)).unwrap() {
            let p = e.unwrap().path();
            out.insert(format!("{sub}/{}", p.file_name().unwrap().to_string_lossy()), std::fs::read(&p).unwrap());
        }
    }
    out.insert("manifest.json".into(), std::fs::read(dir.join("manifest.json")).unwrap());
    out
}

#[test]
fn generates_a_complete_deterministic_corpus() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let Some(oa) = options(a.path(), 11) else { return };
    let ob = options(b.path(), 11).unwrap();
    let m = corpus::generate(&oa, &sentences()).unwrap();
    assert!(m.failed.is_empty(), "{:?}", m.failed);
    assert_eq!(m.utterances.len(), 6);
    let back = Manifest::load(a.path()).unwrap();
    assert_eq!(back, m);
    for u in &m.utterances {
        let clip = voca::audio::AudioClip::load(a.path().join(&u.audio), &Default::default()).unwrap();
        assert_eq!(clip.sample_rate, 16_000);
        assert!((clip.duration() as f64 - u.duration_s).abs() < 1e-3);
        let phones = timing::load_tsv(&a.path().join(&u.phones)).unwrap();
        timing::check_coverage(&phones, u.duration_s).map_err(|e| format!("{}: {e}", u.id)).unwrap();
        assert_eq!(u.frames, voca::net::frame_count(u.duration_s as f32));
        assert!((1..=2).contains(&u.styles.len()));
        for r in &u.styles {
            let raw = voca::npy::decode(&std::fs::read(a.path().join(&r.weights)).unwrap()).unwrap();
            let w = raw.to_f32();
            assert_eq!(w.shape(), [u.frames, 52]);
            assert!(w.iter().all(|x| (0.0..=1.0).contains(x)));
            assert!(w.iter().any(|&x| x > 0.2), "{}: the face moves", r.weights);
        }
        let expected = match u.speaker.as_str() {
            "rms" => Split::Test,
            "espeak-f2" => Split::Val,
            _ => Split::Train,
        };
        assert_eq!(u.split, expected);
    }
    // the same seed gives the same bytes; another seed another corpus
    corpus::generate(&ob, &sentences()).unwrap();
    let (fa, fb) = (files(a.path()), files(b.path()));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(v == &fb[k], "{k} differs between two runs with one seed");
    }
    let c = tempfile::tempdir().unwrap();
    let mc = corpus::generate(&options(c.path(), 12).unwrap(), &sentences()).unwrap();
    assert_ne!(mc.utterances.iter().map(|u| &u.text).collect::<Vec<_>>(), m.utterances.iter().map(|u| &u.text).collect::<Vec<_>>());
}
