//! Silence is rest: the shipped model's speech gate on silence, noise and tones, whole, as ARKit
//! weights and streamed, alone and around a voice line; and the gate's fitting on toy data.

use std::path::PathBuf;

use ndarray::{Array2, Axis};
use voca::audio::{AudioClip, AudioOptions};
use voca::head::HeadModel;
use voca::net::{FrameWindows, SplitMix, StyleMix};
use voca::pipeline::Pipeline;
use voca::stream::StreamOptions;

use crate::eval::{Face, displacements, pipeline};
use crate::gate::*;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shipped() -> (Pipeline, HeadModel) {
    (
        pipeline(&root().join("assets/models/voca-default.onnx")).unwrap(),
        HeadModel::load(root().join("assets/heads/default.vhead")).unwrap(),
    )
}

/// The inner-lip gap (mm) per frame of each face path.
fn gaps(p: &Pipeline, head: &HeadModel, audio: &AudioClip) -> Vec<(&'static str, Vec<f32>)> {
    let faces = [("vertices", Face::Model(p)), ("ARKit", Face::Arkit(p)), ("streamed", Face::Streamed(p, StreamOptions::default()))];
    faces
        .into_iter()
        .map(|(name, face)| {
            let d = displacements(&face, head, audio, &StyleMix::default()).unwrap();
            let g = d.outer_iter().map(|f| head.lip_gap(&(&head.template + &f)).unwrap() * 1e3).collect();
            (name, g)
        })
        .collect()
}

fn sine(freq: f32, dbfs: f32, seconds: f32) -> Vec<f32> {
    let a = 10f32.powf(dbfs / 20.0) * std::f32::consts::SQRT_2;
    (0..(16_000.0 * seconds) as usize).map(|i| a * (std::f32::consts::TAU * freq * i as f32 / 16_000.0).sin()).collect()
}

fn white(dbfs: f32, seconds: f32, seed: u64) -> Vec<f32> {
    // uniform noise of that RMS (√3 × RMS at the peak)
    let mut rng = SplitMix(seed);
    let a = 10f32.powf(dbfs / 20.0) * 3f32.sqrt();
    (0..(16_000.0 * seconds) as usize).map(|_| a * rng.uniform()).collect()
}

#[test]
fn silence_noise_and_tones_give_the_rest_face_on_every_path() {
    let (p, head) = shipped();
    assert!(p.model.gate().is_some(), "the shipped model has a speech gate");
    let rest = head.lip_gap(&head.template).unwrap() * 1e3;
    let clips = [
        ("2 s of digital silence", vec![0.0; 32_000]),
        ("white noise at −50 dBFS", white(-50.0, 2.0, 1)),
        ("pink noise at −45 dBFS", noise(Noise::Pink, 32_000, -45.0, &mut SplitMix(9))),
        ("a 440 Hz tone at −20 dBFS", sine(440.0, -20.0, 2.0)),
        ("a 1 kHz tone at −6 dBFS", sine(1000.0, -6.0, 2.0)),
        ("50 Hz hum at −20 dBFS", noise(Noise::Hum, 32_000, -20.0, &mut SplitMix(3))),
    ];
    for (what, samples) in clips {
        for (path, g) in gaps(&p, &head, &AudioClip::new(samples.clone(), 16_000)) {
            let worst = g.iter().map(|x| (x - rest).abs()).fold(0.0f32, f32::max);
            println!("{what}, {path}: the gap stays within {worst:.2} mm of rest ({rest:.2} mm)");
            assert!(worst <= 0.5, "{what}, {path}: the gap strays {worst:.2} mm from rest {rest:.2} mm");
        }
    }
}

#[test]
fn a_line_rests_in_silence_and_noise_before_within_and_after_it_and_talks_as_before() {
    let (p, head) = shipped();
    let rest = head.lip_gap(&head.template).unwrap() * 1e3;
    let demo = AudioClip::load(root().join("assets/voice/demo.wav"), &AudioOptions::default()).unwrap().samples;
    let mid = (2.75 * 16_000.0) as usize; // inside the pause after "please"
    for (pad_name, pad) in [("digital silence", vec![0.0; 16_000]), ("white noise at −50 dBFS", white(-50.0, 1.0, 2))] {
        for (place, at) in [("before", 0), ("within", mid), ("after", demo.len())] {
            let mut samples = demo[..at].to_vec();
            samples.extend_from_slice(&pad);
            samples.extend_from_slice(&demo[at..]);
            // the pad's frames, 150 ms clear of the speech either side
            let first = (at as f32 / 16_000.0 * 60.0).ceil() as usize + 9;
            for (path, g) in gaps(&p, &head, &AudioClip::new(samples, 16_000)) {
                let worst = g[first..first + 42].iter().map(|x| (x - rest).abs()).fold(0.0f32, f32::max);
                assert!(worst <= 0.5, "1 s of {pad_name} {place} the line, {path}: the gap strays {worst:.2} mm from rest");
            }
        }
    }
    // on the line itself every speech frame passes the gate unchanged
    let gate = p.model.gate().unwrap();
    let windows = FrameWindows::from_features(&p.encoder.encode(&AudioClip::new(demo, 16_000)).unwrap());
    let presence = gate.presence(&windows, 0..windows.len(), p.model.meta().window_ahead);
    let phones = voca_corpus::timing::load_tsv(&root().join("assets/voice/demo.phones.tsv")).unwrap();
    let mut speech = 0;
    for seg in phones.iter().filter(|s| s.phone != voca_corpus::Phone::Sil) {
        let (a, b) = ((seg.start * 60.0).ceil() as usize, ((seg.end * 60.0).floor() as usize).min(presence.len()));
        for (j, p) in presence.iter().enumerate().take(b).skip(a) {
            assert!(*p >= gate.high, "frame {j} ({}) of the demo line: presence {p}", seg.phone);
            speech += 1;
        }
    }
    assert!(speech > 200, "{speech} speech frames checked");
}

#[test]
fn the_logistic_fit_separates_what_a_line_can_separate() {
    // two 4-d clouds apart along a direction the fit must find; the rest code of a decoder
    // with a reachable zero decodes to zero
    let mut rng = SplitMix(5);
    let x = Array2::from_shape_fn((400, 4), |(i, k)| rng.uniform() + if k == 2 && i % 2 == 0 { 3.0 } else { 0.0 });
    let y: Vec<f32> = (0..400).map(|i| if i % 2 == 0 { 1.0 } else { 0.0 }).collect();
    let (w, b) = fit_logistic(&x, &y, 1e-3, 300);
    let wv = ndarray::Array1::from(w.clone());
    let right = x.axis_iter(Axis(0)).zip(&y).filter(|(r, l)| (r.dot(&wv) + b > 0.0) == (**l > 0.5)).count();
    assert_eq!(right, 400, "weights {w:?}, bias {b}");
    assert!(w[2].abs() > 5.0 * w[0].abs().max(w[1].abs()).max(w[3].abs()), "the separating feature: {w:?}");
    let mut m = voca::net::VocaWeights::random(
        voca::net::ModelMeta {
            encoder: "x".into(),
            feature_dim: 4,
            feature_fps: 50.0,
            vertex_count: 60,
            styles: (0..8).map(|i| i.to_string()).collect(),
            arkit_names: vec![],
            has_jaw: false,
            head: "toy".into(),
            description: String::new(),
            window_ahead: voca::net::CENTRED_AHEAD,
            widths: voca::net::VOCA_WIDTHS,
        },
        1,
    );
    let code: Vec<f32> = (0..voca::CODE_DIM).map(|i| (i as f32 * 0.1).sin()).collect();
    let mut offsets = vec![0.0; m.decoder.out_features];
    m.decoder.bias.iter_mut().for_each(|b| *b = 0.0);
    m.decoder.apply(&code, &mut offsets);
    m.decoder.bias = offsets.iter().map(|o| -o).collect();
    let rest = rest_code(&m);
    m.decoder.apply(&rest, &mut offsets);
    assert!(offsets.iter().all(|o| o.abs() < 1e-4), "the rest code decodes to zero: {:?}", &offsets[..6]);
}

#[test]
fn the_noise_generators_give_the_level_asked() {
    let mut rng = SplitMix(2);
    for kind in NOISES {
        let x = noise(kind, 16_000, -30.0, &mut rng);
        let rms = (x.iter().map(|v| v * v).sum::<f32>() / x.len() as f32).sqrt();
        let want = if kind == Noise::Silence { 0.0 } else { 10f32.powf(-1.5) };
        assert!((rms - want).abs() <= 1e-3 * want.max(1.0), "{kind:?}: RMS {rms}, asked {want}");
    }
}
