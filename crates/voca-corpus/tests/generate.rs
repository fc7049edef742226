//! The generator end to end on a few utterances: files, manifest, splits, determinism.

#[expect(dead_code, reason = "the shared helpers serve several test binaries")]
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
        voca::testing::missing("neither flite nor eSpeak NG is installed");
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

#[test]
fn a_generated_subset_exports_to_the_vocaset_layout_and_reads_back_mapped() {
    use voca_corpus::vocaset::{self, Subset, VocaSet};
    let tmp = tempfile::tempdir().unwrap();
    let Some(mut o) = options(&tmp.path().join("corpus"), 5) else { return };
    o.utterances = 3;
    let m = corpus::generate(&o, &sentences()).unwrap();
    assert!(m.failed.is_empty(), "{:?}", m.failed);
    let out = tmp.path().join("vocaset");
    let s = vocaset::export_default_head(&o.out, &out, &Subset::default()).unwrap();
    let renderings: usize = m.utterances.iter().map(|e| e.styles.len()).sum();
    assert_eq!((s.utterances, s.sequences), (3, renderings));
    let v = VocaSet::open(&out).unwrap();
    assert_eq!(v.total_frames(), m.utterances.iter().map(|e| e.frames * e.styles.len()).sum::<usize>());
    let head = voca_corpus::teacher::default_head().unwrap();
    let mut bilabials = 0;
    for e in &m.utterances {
        let phones = timing::load_tsv(&o.out.join(&e.phones)).unwrap();
        for r in &e.styles {
            let f = v.frames(&r.style, &e.id).unwrap();
            assert_eq!(f.dim().0, e.frames);
            // 60 fps against the audio it comes with
            let audio = v.audio(&r.style, &e.id).unwrap();
            assert!((audio.duration() as f64 - e.frames as f64 / vocaset::FPS).abs() < 2.0 / vocaset::FPS, "{}", e.id);
            assert_eq!(v.info(&r.style, &e.id).unwrap().split, e.split);
            // the mapped vertices of real TTS timings: lips shut in the middle of each p b m
            for p in phones.iter().filter(|p| p.phone.is_bilabial() && p.duration() >= 0.04) {
                let k = ((p.mid() * vocaset::FPS).round() as usize).min(e.frames - 1);
                let gap = head.lip_gap(&f.index_axis(ndarray::Axis(0), k).to_owned()).unwrap() * 1000.0;
                assert!(gap < 1.5, "{} {} {:?}: gap {gap} mm", e.id, r.style, p);
                bilabials += 1;
            }
        }
    }
    assert!(bilabials > 0);
    println!("{} sequences, {} frames, {bilabials} bilabials shut", s.sequences, s.frames);
}
