//! The evaluation's definitions on hand-made curves, the baselines on the toy head, and the
//! shipped model on the real recordings (when Debian's `pocketsphinx-testdata`, `codec2-examples` and
//! `alsa-utils` are installed).

use std::path::PathBuf;

use ndarray::Array3;
use voca::audio::AudioClip;
use voca::head::HeadModel;
use voca::head::synthetic::toy_head;
use voca_corpus::Phone;
use voca_corpus::augment::rms;
use voca_corpus::timing::PhoneSeg;

use crate::eval::*;

fn seg(start: f64, end: f64, phone: Phone) -> PhoneSeg {
    PhoneSeg { start, end, phone }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn a_closure_is_hit_only_when_the_gap_dips_inside_the_bilabial() {
    // 60 frames; an /m/ over frames 24–36 (0.4–0.6 s) and a 20 ms /b/ that does not count
    let phones = vec![seg(0.0, 0.4, Phone::AA), seg(0.4, 0.6, Phone::M), seg(0.6, 0.8, Phone::AA), seg(0.8, 0.82, Phone::B)];
    let open = vec![0.010f32; 60];
    assert_eq!(closure_hits(&open, &phones), (0, 1), "a face that never closes hits nothing");
    let mut dip = open.clone();
    dip[30] = 0.002; // 20 % of the 95th percentile
    assert_eq!(closure_hits(&dip, &phones), (1, 1));
    let mut shallow = open.clone();
    shallow[30] = 0.004; // 40 %
    assert_eq!(closure_hits(&shallow, &phones), (0, 1));
    let mut outside = open;
    outside[10] = 0.0; // a closure during the vowel does not count
    assert_eq!(closure_hits(&outside, &phones), (0, 1));
    // ±1 frame: a dip one frame after the /m/ ends still counts
    let mut late = vec![0.010f32; 60];
    late[37] = 0.001;
    assert_eq!(closure_hits(&late, &phones), (1, 1));
    // the shares say how near each bilabial came: 20 % and 40 % of the 95th percentile
    let near = |g: &[f32]| bilabial_shares(g, &phones).iter().map(|s| (s * 100.0).round()).collect::<Vec<_>>();
    assert_eq!(near(&dip), [20.0]);
    assert_eq!(near(&shallow), [40.0]);
}

#[test]
fn a_seal_is_the_narrowest_absolute_gap_of_each_bilabial() {
    let phones = vec![seg(0.0, 0.4, Phone::AA), seg(0.4, 0.6, Phone::M), seg(0.6, 1.0, Phone::AA), seg(1.0, 1.2, Phone::P)];
    let mut gap = vec![0.010f32; 80];
    gap[30] = 0.0004; // the /m/ sealed: 0.4 mm
    gap[62] = 0.0025; // the /p/ (frames 60–72) comes to 2.5 mm: a closure by share, not a seal
    gap[45] = 0.0; // a touch during the vowel does not count
    let seals = bilabial_seals(&gap, &phones);
    assert_eq!(seals.iter().map(|g| (g * 1e4).round() / 10.0).collect::<Vec<_>>(), [0.4, 2.5]);
    assert_eq!(seals.iter().filter(|&&g| g <= SEAL_GAP).count(), 1);
    assert_eq!(closure_hits(&gap, &phones), (2, 2), "both are closures by the relative measure");
    // pooled over clips: the share sealed and the distribution
    let c = |gaps: Vec<f32>| Curves { gap: gaps, width: vec![0.05; 80], labio: Vec::new() };
    let a = score("a", "en", &c(gap.clone()), &phones);
    assert_eq!(a.seals_mm.len(), 2);
    let s = summarize(&[a.clone(), a]);
    assert_eq!(s.seals, (2, 4));
    assert!((s.seal_mm[1] - 0.4).abs() < 1e-3 || (s.seal_mm[1] - 2.5).abs() < 1e-3, "{:?}", s.seal_mm);
    assert!(s.seal_mm[0] <= s.seal_mm[1] && s.seal_mm[1] <= s.seal_mm[2]);
}

#[test]
fn headerless_raw_recordings_are_read_as_16_khz_mono() {
    // pocketsphinx's test recordings: 16 kHz little-endian 16-bit samples, no header
    let dir = tempfile::tempdir().unwrap();
    let pcm: Vec<u8> = (0..16_000).flat_map(|i| (((i as f32 * 0.05).sin() * 8000.0) as i16).to_le_bytes()).collect();
    std::fs::write(dir.path().join("tone.raw"), &pcm).unwrap();
    std::fs::write(dir.path().join("tone.phones.tsv"), "start_s\tend_s\tphone\n0.00\t1.00\taa\n").unwrap();
    let list = format!("tone\t{}\tah\n", dir.path().join("tone.raw").display());
    std::fs::write(dir.path().join("clips.tsv"), list).unwrap();
    let (clips, missing) = load_real(dir.path()).unwrap();
    assert!(missing.is_empty());
    assert_eq!(clips[0].audio.sample_rate, 16_000);
    assert!((clips[0].audio.duration() - 1.0).abs() < 1e-3, "{}", clips[0].audio.duration());
    assert!((clips[0].audio.samples[20] - (1.0f32).sin() * 8000.0 / 32768.0).abs() < 1e-3);
    // an odd byte count is a clear error, not a shifted signal
    std::fs::write(dir.path().join("tone.raw"), &pcm[..101]).unwrap();
    let err = load_real(dir.path()).unwrap_err().to_string();
    assert!(err.contains("odd byte count"), "{err}");
}

#[test]
fn lve_is_the_worst_lip_vertex_per_frame_and_fdd_has_the_codetalker_sign() {
    let mut truth = Array3::<f32>::zeros((4, 3, 3));
    let pred = Array3::<f32>::zeros((4, 3, 3));
    for f in 0..4 {
        truth[[f, 0, 1]] = 0.001 * f as f32; // lip vertex 0 moves 0, 1, 2, 3 mm
        truth[[f, 1, 0]] = 0.0005; // lip vertex 1 constant 0.5 mm
        truth[[f, 2, 2]] = if f % 2 == 0 { 0.002 } else { 0.0 }; // an upper-face vertex flickers
    }
    // per frame the worse of the two lip vertices: max(f², 0.25) mm² → 0.25, 1, 4, 9
    let lve = lve_mm2(&pred, &truth, &[0, 1]);
    assert!((lve - (0.25 + 1.0 + 4.0 + 9.0) / 4.0).abs() < 1e-6, "{lve}");
    // the teacher's upper face moves (std 1 mm), the prediction does not: FDD = +1 mm
    let fdd = fdd_mm(&pred, &truth, &[2]);
    assert!((fdd - 1.0).abs() < 1e-6, "{fdd}");
    assert!(fdd_mm(&truth, &truth, &[2]).abs() < 1e-9);
}

#[test]
fn loudness_envelope_follows_the_rms_and_noise_has_the_asked_level() {
    let sr = 16_000;
    let samples: Vec<f32> = (0..sr).map(|i| if i < sr / 2 { 0.0 } else { 0.3 * (i as f32 * 0.2).sin() }).collect();
    let clip = AudioClip::new(samples, sr as u32);
    let env = loudness_envelope(&clip, 60);
    assert!(env[..25].iter().all(|&e| e < 1e-6), "silence is closed: {:?}", &env[..25]);
    assert!(env[35..].iter().all(|&e| e > 0.95 && e <= 1.0), "speech is open");
    for level in NOISE_LEVELS_DB {
        let noisy = with_street_noise(&clip, level, 7);
        let noise: Vec<f32> = noisy.samples.iter().zip(&clip.samples).map(|(a, b)| a - b).collect();
        let db = 20.0 * (rms(&clip.samples) / rms(&noise)).log10();
        assert!((db - level).abs() < 0.01, "asked {level} dB, got {db}");
    }
}

#[test]
fn baselines_on_the_toy_head_behave_as_their_names_say() {
    let head = toy_head();
    let sr = 16_000u32;
    // loud, silent, loud: an /aa/ – /m/ – /aa/
    let samples: Vec<f32> =
        (0..sr as usize).map(|i| if (6000..10000).contains(&i) { 0.0 } else { 0.3 * (i as f32 * 0.05).sin() }).collect();
    let phones = vec![seg(0.0, 0.375, Phone::AA), seg(0.375, 0.625, Phone::M), seg(0.625, 1.0, Phone::AA)];
    let clip = PhonedClip { name: "toy".into(), language: "en".into(), audio: AudioClip::new(samples, sr), phones };
    let template = evaluate_face(&Face::Template, &head, &[], std::slice::from_ref(&clip), &[]).unwrap();
    assert_eq!(template.real.closures, (0, 1));
    assert_eq!(template.real.openness_r, 0.0, "a still face correlates with nothing");
    let loud = evaluate_face(&Face::Loudness { scale: 0.8 }, &head, &[], std::slice::from_ref(&clip), &[]).unwrap();
    assert_eq!(loud.real.closures.1, 1);
    assert!(loud.real.openness_r > 0.8, "openness r {}", loud.real.openness_r);
    let gap = curves(&head, &displacements(&Face::Loudness { scale: 0.8 }, &head, &clip.audio, &Default::default()).unwrap()).unwrap().gap;
    assert!(gap[30] < gap[10] - 1e-3, "the jaw shuts in the silent /m/: {} vs {}", gap[30], gap[10]);
}

/// The real recordings, when installed (CI installs them).
fn real_clips() -> Option<Vec<PhonedClip>> {
    let (clips, missing) = load_real(&root().join("eval/real")).unwrap();
    if !missing.is_empty() {
        voca::testing::missing(format!(
            "real recordings not installed (apt-get install pocketsphinx-testdata codec2-examples alsa-utils): {missing:?}"
        ));
        return None;
    }
    Some(clips)
}

#[test]
fn forced_alignments_of_the_real_clips_are_complete_and_plausible() {
    let Some(clips) = real_clips() else { return };
    assert_eq!(clips.len(), 26);
    let bilabials: usize = clips.iter().map(|c| counted_bilabials(&c.phones).count()).sum();
    assert_eq!(bilabials, 43, "bilabials of at least 30 ms in the aligned phones");
    // three sources at three rates: 16 kHz (and pocketsphinx's headerless .raw), 8 kHz, 48 kHz
    for (prefix, n) in [("librivox-", 5), ("cards-", 5), ("pocketsphinx-", 2), ("codec2-", 6), ("alsa-", 8)] {
        assert_eq!(clips.iter().filter(|c| c.name.starts_with(prefix)).count(), n, "{prefix} clips");
    }
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    for c in &clips {
        let last = c.phones.last().unwrap().end;
        assert!((last - c.audio.duration() as f64).abs() < 0.1, "{}: phones end at {last}, audio at {}", c.name, c.audio.duration());
        assert!(c.phones.windows(2).all(|w| w[0].end <= w[1].start + 1e-9), "{}: phones in order", c.name);
    }
    // a loudness jaw already follows the aligned openness: the timings match the audio
    let loud = evaluate_face(&Face::Loudness { scale: 0.25 }, &head, &[], &clips, &[]).unwrap();
    assert!(loud.real.openness_r > 0.5, "loudness openness r {} on the aligned clips", loud.real.openness_r);
}

#[test]
fn the_shipped_model_lip_syncs_real_speech_better_than_loudness() {
    let Some(clips) = real_clips() else { return };
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let p = pipeline(&root().join("assets/models/voca-default.onnx")).unwrap();
    let model = evaluate_face(&Face::Model(&p), &head, &[], &clips, &[]).unwrap();
    let loud = evaluate_face(&Face::Loudness { scale: 0.25 }, &head, &[], &clips, &[]).unwrap();
    let (m, l) = (&model.real, &loud.real);
    println!("model {m:?}\nloudness {l:?}");
    assert!(m.openness_r >= 0.75, "openness r {}", m.openness_r);
    assert!(m.width_r >= 0.6, "width r {}", m.width_r);
    // the face one frame later than the network's own (`voca-train delay`): lag −1 (it was −2)
    assert!((-1.0..=1.0).contains(&m.openness_lag), "lag {}", m.openness_lag);
    assert!(m.openness_r >= 0.85 && m.width_r >= 0.75, "openness r {}, width r {}", m.openness_r, m.width_r);
    assert!(m.openness_r > l.openness_r + 0.05 && m.width_r > l.width_r + 0.1);
    assert!(m.closure_rate > l.closure_rate, "closures {:?} vs {:?}", m.closures, l.closures);
    // the acceptance target on the 43 bilabials (measured 41/43; the nearest hit is at 0.24 of
    // the 0.25 threshold, far above any float difference between machines)
    assert!(m.closure_rate >= 0.95, "closures {:?}", m.closures);
    // seals a player sees (the seal layer): ≤ 1 mm at ≥ 90 % of them (measured 41/43, the two
    // misses the /b/ of "clubs" that no path closes)
    assert!(m.seals.0 as f64 >= 0.9 * m.seals.1 as f64, "sealed ≤ 1 mm: {:?}", m.seals);
    // labiodentals (the labiodental layer): the lower lip within 2 mm of the upper incisor edge
    // at ≥ 85 % of the 32 /f v/ (measured 28/32; 0/32 before the layer)
    assert_eq!(m.labiodentals.1, 32, "the 32 /f v/ of the set");
    assert!(m.labiodentals.0 as f64 >= 0.85 * m.labiodentals.1 as f64, "labiodentals {:?}", m.labiodentals);
}

#[test]
fn the_shipped_models_streamed_face_seals_and_tucks_as_its_whole_line_face() {
    // the face a live stream shows (`voca bake --stream`, the plugin's `VoiceStream`)
    let Some(clips) = real_clips() else { return };
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let p = pipeline(&root().join("assets/models/voca-default.onnx")).unwrap();
    let s = evaluate_face(&Face::Streamed(&p, voca::stream::StreamOptions::default()), &head, &[], &clips, &[]).unwrap().real;
    println!("streamed {s:?}");
    // measured: closures 41/43, sealed ≤ 1 mm 39/43, labiodentals 28/32, openness r 0.852
    assert!(s.closure_rate >= 0.95, "closures {:?}", s.closures);
    assert!(s.seals.0 as f64 >= 0.9 * s.seals.1 as f64, "sealed ≤ 1 mm: {:?}", s.seals);
    assert!(s.labiodentals.0 as f64 >= 0.85 * s.labiodentals.1 as f64, "labiodentals {:?}", s.labiodentals);
    assert!(s.openness_r >= 0.85 && s.width_r >= 0.75, "openness r {}, width r {}", s.openness_r, s.width_r);
    assert!((-1.0..=1.0).contains(&s.openness_lag), "lag {}", s.openness_lag);
}

#[test]
fn the_shipped_models_arkit_output_lip_syncs_real_speech_too() {
    // what a character driven by ARKit names shows (the plugin's ArkitFace, `--targets arkit`)
    let Some(clips) = real_clips() else { return };
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let p = pipeline(&root().join("assets/models/voca-default.onnx")).unwrap();
    let arkit = evaluate_face(&Face::Arkit(&p), &head, &[], &clips, &[]).unwrap();
    let loud = evaluate_face(&Face::Loudness { scale: 0.25 }, &head, &[], &clips, &[]).unwrap();
    let (a, l) = (&arkit.real, &loud.real);
    println!("ARKit output {a:?}");
    assert!(a.openness_r >= 0.75 && a.width_r >= 0.6, "{a:?}");
    assert!((-1.0..=1.0).contains(&a.openness_lag), "lag {}", a.openness_lag);
    assert!(a.closure_rate > l.closure_rate, "closures {:?}", a.closures);
    // the seal layer seals the ARKit head too (measured: closures and seals 41/43, as the
    // vertex output; before it, 39/43 and 20/43)
    assert!(a.closure_rate >= 0.95, "closures {:?}", a.closures);
    assert!(a.seals.0 as f64 >= 0.9 * a.seals.1 as f64, "sealed ≤ 1 mm: {:?}", a.seals);
}

#[test]
fn the_viseme_track_closes_on_bilabials_and_opens_on_open_vowels_of_real_speech() {
    // issue targets: shape A within each /p b m/ ≥ 30 ms (±1 frame) ≥ 95 %, the middle half of
    // each open vowel ≥ 50 ms shown as C, D or E ≥ 85 %, per frame and in `voca rhubarb`'s cues
    let Some(clips) = real_clips() else { return };
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let p = pipeline(&root().join("assets/models/voca-default.onnx")).unwrap();
    let r = crate::visemes::evaluate(&p, &head, &clips, &voca::visemes::MouthRules::default()).unwrap();
    println!("{}", crate::visemes::markdown(&r));
    for (name, s) in [("per frame", &r.frames), ("cues", &r.cues)] {
        assert_eq!(s.bilabial.total, 43, "the 43 bilabials of the closure metric");
        assert!(s.bilabial.share() >= 0.95, "{name}: bilabial {:?}", s.bilabial);
        assert!(s.open.share() >= 0.85, "{name}: open {:?}", s.open);
        // reported classes, guarded against regressions (measured 94 % and 88–94 %)
        assert!(s.rounded.share() >= 0.8, "{name}: rounded {:?}", s.rounded);
        assert!(s.labiodental.share() >= 0.7, "{name}: labiodental {:?}", s.labiodental);
    }
}

#[test]
fn labiodentals_measure_the_lower_lip_against_the_upper_incisor_edge() {
    let phones = vec![seg(0.0, 0.4, Phone::AA), seg(0.4, 0.6, Phone::F), seg(0.6, 1.0, Phone::AA), seg(1.0, 1.01, Phone::V)];
    let mut labio = vec![0.008f32; 70];
    labio[30] = 0.0015; // the /f/ (frames 24–36) meets the teeth; the 10 ms /v/ does not count
    assert_eq!(labiodental_contacts(&labio, &phones).iter().map(|g| (g * 1e4).round() / 10.0).collect::<Vec<_>>(), [1.5]);
    assert!(labiodental_contacts(&[], &phones).is_empty(), "a head without teeth has no measure");
    // the points on the shipped head: the incisor edge below the upper lip, in front of the
    // mouth's interior, near the midline; the lower lip below the mouth's line
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let (edge, lower) = labiodental_points(&head).unwrap().unwrap();
    let t = &head.template;
    let (ui, li) = (head.landmark("lip_upper_inner").unwrap(), head.landmark("lip_lower_inner").unwrap());
    assert!(t[[edge, 1]] < t[[ui, 1]], "the incisor edge sits below the upper lip's inner edge");
    assert!(t[[edge, 2]] < t[[ui, 2]], "and behind the lips");
    assert!(lower.contains(&li) && !lower.contains(&ui));
    let rest = lower.iter().map(|&l| (&t.row(l) - &t.row(edge)).mapv(|x| x * x).sum().sqrt()).fold(f32::INFINITY, f32::min);
    println!("incisor edge {edge}, {} lower-lip vertices, {:.2} mm apart at rest", lower.len(), rest * 1e3);
    assert!(rest > 5e-4 && rest < 1.5e-2, "at rest the lower lip is near, not on, the incisors: {rest}");
    assert!(labiodental_points(&toy_head()).unwrap().is_none(), "the toy head has no teeth");
}

#[test]
fn the_labiodental_measure_can_be_met_on_the_shipped_head() {
    let head = HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let (edge, lower) = labiodental_points(&head).unwrap().unwrap();
    let dist = |k: usize| {
        let v = &head.template + &head.expression.data.index_axis(ndarray::Axis(0), k);
        lower.iter().map(|&l| (&v.row(l) - &v.row(edge)).mapv(|x| x * x).sum().sqrt()).fold(f32::INFINITY, f32::min)
    };
    let mut all: Vec<(f32, &str)> = (0..head.expression.len()).map(|k| (dist(k), head.expression.names[k].as_str())).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("nearest approach by ARKit shape at weight 1: {:?}", &all[..6]);
    assert!(all[0].0 <= LABIODENTAL_GAP, "no shape of the head reaches the measure: {:?}", &all[..3]);
}
