//! Fitting a model's speech gate (`voca-train fit-gate`): silence, quiet noise and steady tones
//! give the rest face.
//!
//! The gate ([`voca::net::SpeechGate`]) is a logistic speech detector on the encoder's 60 fps
//! feature rows and the rest code. Its data: the corpus's utterances (speech frames: inside a
//! phone other than a pause), each placed in a clip between stretches of non-speech (digital
//! silence, white, pink and brown noise from −80 to −30 dBFS, steady and swept tones, mains hum;
//! non-speech frames: the stretches, at least 150 ms from speech), a noise bed under the whole
//! clip at random, the speech at a random level; and clips of non-speech alone. The encoder
//! hears each clip whole, as it hears a voice line. Pauses inside an utterance are not labelled:
//! the gate may keep or rest a face there. The rest code is the least-squares code of zero vertex
//! offsets (the decoder is linear).

use std::path::Path;

use anyhow::{Context, ensure};
use ndarray::{Array1, Array2, Axis};
use voca::audio::{AudioClip, AudioOptions};
use voca::features::SpeechEncoder;
use voca::net::{FrameWindows, SpeechGate, SplitMix, VocaWeights};
use voca::{CODE_DIM, FPS, SAMPLE_RATE};
use voca_corpus::Phone;
use voca_corpus::corpus::{Manifest, Split};
use voca_corpus::timing::load_tsv;

use crate::pca::floored_inverse;

/// Presence at and below which the face rests.
pub const LOW: f32 = 0.2;
/// Presence at and above which the codes pass unchanged.
pub const HIGH: f32 = 0.8;
/// Non-speech frames nearer than this to speech are not labelled, seconds.
const MARGIN_S: f64 = 0.15;

/// Kinds of non-speech.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Noise {
    /// Digital silence.
    Silence,
    /// White noise.
    White,
    /// Pink noise (−3 dB per octave).
    Pink,
    /// Brown noise (−6 dB per octave).
    Brown,
    /// A steady sine.
    Tone,
    /// A sine sweeping over an octave or two.
    Sweep,
    /// Mains hum: 50 or 60 Hz and its harmonics.
    Hum,
}

/// Every kind, in order.
pub const NOISES: [Noise; 7] = [Noise::Silence, Noise::White, Noise::Pink, Noise::Brown, Noise::Tone, Noise::Sweep, Noise::Hum];

/// Uniform in [0, 1).
fn unit(rng: &mut SplitMix) -> f32 {
    0.5 * (rng.uniform() + 1.0)
}

fn normal(rng: &mut SplitMix) -> f32 {
    let (u, v) = (unit(rng).max(1e-7), unit(rng));
    (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
}

fn set_rms(x: &mut [f32], dbfs: f32) {
    let rms = (x.iter().map(|v| v * v).sum::<f32>() / x.len().max(1) as f32).sqrt();
    if rms > 0.0 {
        let g = 10f32.powf(dbfs / 20.0) / rms;
        x.iter_mut().for_each(|v| *v *= g);
    }
}

/// `n` samples of non-speech at 16 kHz, at `dbfs` RMS (digital silence ignores it).
pub fn noise(kind: Noise, n: usize, dbfs: f32, rng: &mut SplitMix) -> Vec<f32> {
    let sr = SAMPLE_RATE as f32;
    let mut x: Vec<f32> = match kind {
        Noise::Silence => return vec![0.0; n],
        Noise::White => (0..n).map(|_| normal(rng)).collect(),
        Noise::Pink => {
            // Paul Kellet's economy filter on white noise
            let (mut b0, mut b1, mut b2) = (0.0f32, 0.0f32, 0.0f32);
            (0..n)
                .map(|_| {
                    let w = normal(rng);
                    b0 = 0.99765 * b0 + w * 0.0990460;
                    b1 = 0.96300 * b1 + w * 0.2965164;
                    b2 = 0.57000 * b2 + w * 1.0526913;
                    b0 + b1 + b2 + w * 0.1848
                })
                .collect()
        }
        Noise::Brown => {
            let mut y = 0.0f32;
            (0..n)
                .map(|_| {
                    y = 0.995 * y + normal(rng);
                    y
                })
                .collect()
        }
        Noise::Tone => {
            let f = 60.0 * (4000.0f32 / 60.0).powf(unit(rng));
            (0..n).map(|i| (std::f32::consts::TAU * f * i as f32 / sr).sin()).collect()
        }
        Noise::Sweep => {
            let (f0, octaves) = (100.0 * 20f32.powf(unit(rng)), 1.0 + unit(rng));
            let dur = n as f32 / sr;
            let mut phase = 0.0f32;
            (0..n)
                .map(|i| {
                    phase += std::f32::consts::TAU * f0 * 2f32.powf(octaves * i as f32 / sr / dur) / sr;
                    phase.sin()
                })
                .collect()
        }
        Noise::Hum => {
            let f = if unit(rng) < 0.5 { 50.0 } else { 60.0 };
            (0..n).map(|i| (1..8).map(|k| (std::f32::consts::TAU * f * k as f32 * i as f32 / sr).sin() / k as f32).sum()).collect()
        }
    };
    set_rms(&mut x, dbfs);
    x
}

/// A level for a kind: noise −80…−30 dBFS, tones and hum −40…−6 dBFS.
fn level(kind: Noise, rng: &mut SplitMix) -> f32 {
    match kind {
        Noise::Tone | Noise::Sweep | Noise::Hum => -40.0 + 34.0 * unit(rng),
        _ => -80.0 + 50.0 * unit(rng),
    }
}

/// One labelled clip: audio at 16 kHz and a label per 60 fps frame (1 speech, 0 not, −1 unknown).
#[derive(Clone, Debug)]
pub struct GateClip {
    /// What it is, for reports.
    pub name: String,
    /// Samples at 16 kHz.
    pub samples: Vec<f32>,
    /// Label per 60 fps frame.
    pub labels: Vec<i8>,
}

fn frames_of(n_samples: usize) -> usize {
    voca::net::frame_count(n_samples as f32 / SAMPLE_RATE as f32)
}

/// An utterance between stretches of non-speech (see the module documentation).
pub fn padded_clip(name: &str, speech: &[f32], phones: &[voca_corpus::timing::PhoneSeg], rng: &mut SplitMix) -> GateClip {
    let sr = SAMPLE_RATE as f64;
    let (before, after) = ((sr * (0.3 + 1.2 * unit(rng) as f64)) as usize, (sr * (0.3 + 1.2 * unit(rng) as f64)) as usize);
    let total = before + speech.len() + after;
    let pad = |rng: &mut SplitMix, n: usize| {
        let kind = NOISES[(rng.next_u64() % NOISES.len() as u64) as usize];
        let l = level(kind, rng);
        noise(kind, n, l, rng)
    };
    let mut speech = speech.to_vec();
    set_rms(&mut speech, -32.0 + 24.0 * unit(rng));
    let mut samples = pad(rng, before);
    samples.extend_from_slice(&speech);
    samples.extend(pad(rng, after));
    // a noise bed under everything, half the time
    if unit(rng) < 0.5 {
        let kind = [Noise::White, Noise::Pink, Noise::Brown][(rng.next_u64() % 3) as usize];
        let l = -80.0 + 35.0 * unit(rng);
        for (s, b) in samples.iter_mut().zip(noise(kind, total, l, rng)) {
            *s += b;
        }
    }
    let offset = before as f64 / sr;
    let speaking: Vec<(f64, f64)> = phones.iter().filter(|p| p.phone != Phone::Sil).map(|p| (p.start + offset, p.end + offset)).collect();
    let (first, last) = (offset, offset + speech.len() as f64 / sr);
    let labels = (0..frames_of(total))
        .map(|j| {
            let t = j as f64 / FPS as f64;
            if speaking.iter().any(|&(a, b)| t >= a && t < b) {
                1
            } else if t < first - MARGIN_S || t > last + MARGIN_S {
                0
            } else {
                -1
            }
        })
        .collect();
    GateClip { name: name.into(), samples, labels }
}

/// A clip of non-speech alone, 1–4 s.
pub fn nonspeech_clip(kind: Noise, rng: &mut SplitMix) -> GateClip {
    let n = (SAMPLE_RATE as f32 * (1.0 + 3.0 * unit(rng))) as usize;
    let l = level(kind, rng);
    GateClip { name: format!("{kind:?} at {l:.0} dBFS"), samples: noise(kind, n, l, rng), labels: vec![0; frames_of(n)] }
}

/// The clips of a split of a corpus: each utterance padded, and `alone` non-speech clips.
pub fn clips(corpus: &Path, split: Split, alone: usize, seed: u64) -> anyhow::Result<Vec<GateClip>> {
    let manifest = Manifest::load(corpus)?;
    let mut rng = SplitMix(seed ^ 0x6A7E);
    let mut out = Vec::new();
    for e in manifest.utterances.iter().filter(|e| e.split == split) {
        let audio = AudioClip::load(corpus.join(&e.audio), &AudioOptions::default()).with_context(|| format!("utterance {}", e.id))?;
        let phones = load_tsv(&corpus.join(&e.phones))?;
        out.push(padded_clip(&e.id, &audio.samples, &phones, &mut rng));
    }
    for i in 0..alone {
        out.push(nonspeech_clip(NOISES[i % NOISES.len()], &mut rng));
    }
    Ok(out)
}

/// Encoder features (60 fps rows) of each clip.
pub fn features(encoder: &dyn SpeechEncoder, clips: &[GateClip]) -> anyhow::Result<Vec<FrameWindows>> {
    clips
        .iter()
        .map(|c| {
            let f = encoder
                .encode(&AudioClip::new(c.samples.clone(), SAMPLE_RATE))
                .with_context(|| format!("clip {} ({} samples)", c.name, c.samples.len()))?;
            Ok(FrameWindows::from_features(&f))
        })
        .collect()
}

/// Labelled rows of all clips: `(features [rows, D], labels)`.
pub fn rows(windows: &[FrameWindows], clips: &[GateClip]) -> (Array2<f32>, Vec<f32>) {
    let d = windows.first().map_or(0, FrameWindows::dim);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for (w, c) in windows.iter().zip(clips) {
        for (row, &l) in w.frames.outer_iter().zip(&c.labels) {
            if l >= 0 {
                x.extend(row.iter().copied());
                y.push(f32::from(l));
            }
        }
    }
    (Array2::from_shape_vec((y.len(), d), x).expect("rows × D"), y)
}

/// Logistic regression with balanced classes and an L2 penalty, by Adam on standardised
/// features; the standardisation folded into the returned `(weight, bias)`.
pub fn fit_logistic(x: &Array2<f32>, y: &[f32], l2: f32, steps: usize) -> (Vec<f32>, f32) {
    let (n, d) = x.dim();
    let mean = x.mean_axis(Axis(0)).unwrap_or_else(|| Array1::zeros(d));
    let std = x.std_axis(Axis(0), 0.0).mapv(|s| s.max(1e-6));
    let z = (x - &mean) / &std;
    let pos = y.iter().filter(|&&v| v > 0.5).count().max(1) as f32;
    let neg = (n as f32 - pos).max(1.0);
    let sample_w: Array1<f32> = y.iter().map(|&v| if v > 0.5 { 0.5 / pos } else { 0.5 / neg }).collect();
    let y = Array1::from(y.to_vec());
    let (mut w, mut b) = (Array1::<f32>::zeros(d), 0.0f32);
    let (mut mw, mut vw, mut mb, mut vb) = (Array1::<f32>::zeros(d), Array1::<f32>::zeros(d), 0.0f32, 0.0f32);
    let (lr, b1, b2) = (0.05f32, 0.9f32, 0.999f32);
    for step in 1..=steps {
        let logits = z.dot(&w) + b;
        let p = logits.mapv(|l| 1.0 / (1.0 + (-l).exp()));
        let r = (&p - &y) * &sample_w;
        let gw = z.t().dot(&r) + &w * l2;
        let gb = r.sum();
        mw = &mw * b1 + &gw * (1.0 - b1);
        vw = &vw * b2 + &(&gw * &gw) * (1.0 - b2);
        mb = mb * b1 + gb * (1.0 - b1);
        vb = vb * b2 + gb * gb * (1.0 - b2);
        let (c1, c2) = (1.0 - b1.powi(step as i32), 1.0 - b2.powi(step as i32));
        w = &w - &((&mw / c1) / ((&vw / c2).mapv(f32::sqrt) + 1e-8) * lr);
        b -= lr * (mb / c1) / ((vb / c2).sqrt() + 1e-8);
    }
    // logit = w · (x − mean) / std + b
    let weight = &w / &std;
    let bias = b - weight.dot(&mean);
    (weight.to_vec(), bias)
}

/// The code whose decoded offsets are nearest to zero: `argmin |W c + b|²` over the decoder.
pub fn rest_code(w: &VocaWeights) -> Vec<f32> {
    let (m, c) = (w.decoder.out_features, w.decoder.in_features);
    let a = Array2::from_shape_vec((m, c), w.decoder.weight.iter().map(|&x| f64::from(x)).collect()).expect("decoder size");
    let b = Array1::from(w.decoder.bias.iter().map(|&x| f64::from(x)).collect::<Vec<_>>());
    let inv = floored_inverse(&a.t().dot(&a));
    (-inv.dot(&a.t().dot(&b))).iter().map(|&x| x as f32).collect()
}

/// How well a gate separates labelled rows: the share of speech rows whose presence reaches
/// [`HIGH`] and of non-speech rows whose presence stays at or below [`LOW`], frame by frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GateScore {
    /// Speech frames kept whole.
    pub speech_kept: f64,
    /// Speech frames.
    pub speech: usize,
    /// Non-speech frames at rest.
    pub rest: f64,
    /// Non-speech frames.
    pub nonspeech: usize,
}

/// Scores `gate` on clips and their features, by the presence of each output frame (windows
/// ending `ahead` rows after their frame, as the model reads them).
pub fn score(gate: &SpeechGate, windows: &[FrameWindows], clips: &[GateClip], ahead: usize) -> GateScore {
    let (mut kept, mut speech, mut rest, mut non) = (0usize, 0usize, 0usize, 0usize);
    for (w, c) in windows.iter().zip(clips) {
        for (p, &l) in gate.presence(w, 0..w.len(), ahead).iter().zip(&c.labels) {
            match l {
                1 => {
                    speech += 1;
                    kept += usize::from(*p >= gate.high);
                }
                0 => {
                    non += 1;
                    rest += usize::from(*p <= gate.low);
                }
                _ => {}
            }
        }
    }
    let share = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    GateScore { speech_kept: share(kept, speech), speech, rest: share(rest, non), nonspeech: non }
}

/// Fits the gate of `w` on training clips; returns it (not yet set on `w`).
pub fn fit_gate(w: &VocaWeights, windows: &[FrameWindows], clips: &[GateClip], description: &str) -> anyhow::Result<SpeechGate> {
    let (x, y) = rows(windows, clips);
    ensure!(x.nrows() > 0 && y.iter().any(|&v| v > 0.5) && y.iter().any(|&v| v < 0.5), "the gate needs speech and non-speech frames");
    ensure!(x.ncols() == w.meta.feature_dim, "features are {}-d, the model's {}-d", x.ncols(), w.meta.feature_dim);
    let (weight, bias) = fit_logistic(&x, &y, 1e-3, 600);
    let rest = rest_code(w);
    ensure!(rest.len() == CODE_DIM, "rest code");
    let gate = SpeechGate { weight, bias, rest, low: LOW, high: HIGH, description: description.into() };
    gate.validate(w.meta.feature_dim).map_err(|e| anyhow::anyhow!(e))?;
    Ok(gate)
}
