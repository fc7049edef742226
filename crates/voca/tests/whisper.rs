//! The Whisper encoder: the CTranslate2 reader, the converted graph against a pure-ndarray
//! forward pass of Whisper's encoder, and the shipped encoder against reference features
//! computed once by CTranslate2 (`tools/whisper/check.sh` reproduces the full check).

use std::path::Path;

use half::f16;
use ndarray::{Array1, Array2, Axis, s};
use prost::Message;
use voca::audio::{AudioClip, AudioOptions};
use voca::features::whisper_convert::{ConvertError, Ct2Model, whisper_dims, whisper_encoder_onnx};
use voca::features::{ChunkPolicy, SpeechEncoder, WHISPER_TINY_EN, WhisperEncoder, default_whisper_path, encoder_by_name};
use voca::net::onnx::Precision;

const REAL_SPEECH: &str = "/usr/share/pocketsphinx/test/data/librivox/sense_and_sensibility_01_austen_64kb-0880.wav";

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
    fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

/// A small Whisper-shaped encoder in CTranslate2's file layout.
struct TinyWhisper {
    width: usize,
    heads: usize,
    layers: usize,
    positions: usize,
    vars: Vec<(String, Vec<usize>, Vec<f32>)>,
}

impl TinyWhisper {
    fn new(width: usize, heads: usize, layers: usize, positions: usize) -> Self {
        let mut r = Rng(42);
        let mut vars = Vec::new();
        let mut add = |name: &str, shape: &[usize], scale: f32, offset: f32| {
            let n = shape.iter().product();
            let v: Vec<f32> = r.vec(n, scale).into_iter().map(|x| x + offset).collect();
            // the file stores f16: keep exactly what it will hold
            let v = v.into_iter().map(|x| f16::from_f32(x).to_f32()).collect();
            vars.push((name.to_string(), shape.to_vec(), v));
        };
        let w = width;
        add("encoder/conv1/weight", &[w, 80, 3], 0.1, 0.0);
        add("encoder/conv1/bias", &[w], 0.1, 0.0);
        add("encoder/conv2/weight", &[w, w, 3], 0.1, 0.0);
        add("encoder/conv2/bias", &[w], 0.1, 0.0);
        add("encoder/position_encodings/encodings", &[positions, w], 1.0, 0.0);
        for l in 0..layers {
            let p = format!("encoder/layer_{l}");
            add(&format!("{p}/self_attention/layer_norm/gamma"), &[w], 0.2, 1.0);
            add(&format!("{p}/self_attention/layer_norm/beta"), &[w], 0.1, 0.0);
            add(&format!("{p}/self_attention/linear_0/weight"), &[3 * w, w], 0.3, 0.0);
            add(&format!("{p}/self_attention/linear_0/bias"), &[3 * w], 0.1, 0.0);
            add(&format!("{p}/self_attention/linear_1/weight"), &[w, w], 0.2, 0.0);
            add(&format!("{p}/self_attention/linear_1/bias"), &[w], 0.1, 0.0);
            add(&format!("{p}/ffn/layer_norm/gamma"), &[w], 0.2, 1.0);
            add(&format!("{p}/ffn/layer_norm/beta"), &[w], 0.1, 0.0);
            add(&format!("{p}/ffn/linear_0/weight"), &[4 * w, w], 0.2, 0.0);
            add(&format!("{p}/ffn/linear_0/bias"), &[4 * w], 0.1, 0.0);
            add(&format!("{p}/ffn/linear_1/weight"), &[w, 4 * w], 0.1, 0.0);
            add(&format!("{p}/ffn/linear_1/bias"), &[w], 0.1, 0.0);
        }
        add("encoder/layer_norm/gamma", &[w], 0.2, 1.0);
        add("encoder/layer_norm/beta", &[w], 0.1, 0.0);
        TinyWhisper { width, heads, layers, positions, vars }
    }

    fn get(&self, name: &str) -> &[f32] {
        &self.vars.iter().find(|v| v.0 == name).unwrap_or_else(|| panic!("{name}")).2
    }

    fn ct2_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        let string = |b: &mut Vec<u8>, s: &str| {
            b.extend_from_slice(&((s.len() + 1) as u16).to_le_bytes());
            b.extend_from_slice(s.as_bytes());
            b.push(0);
        };
        b.extend_from_slice(&6u32.to_le_bytes());
        string(&mut b, "WhisperSpec");
        b.extend_from_slice(&3u32.to_le_bytes());
        b.extend_from_slice(&((self.vars.len() + 1) as u32).to_le_bytes());
        for (name, shape, data) in &self.vars {
            string(&mut b, name);
            b.push(shape.len() as u8);
            shape.iter().for_each(|&d| b.extend_from_slice(&(d as u32).to_le_bytes()));
            b.push(4);
            b.extend_from_slice(&((data.len() * 2) as u32).to_le_bytes());
            data.iter().for_each(|x| b.extend_from_slice(&f16::from_f32(*x).to_le_bytes()));
        }
        string(&mut b, "encoder/num_heads");
        b.push(0);
        b.push(2);
        b.extend_from_slice(&2u32.to_le_bytes());
        b.extend_from_slice(&(self.heads as i16).to_le_bytes());
        b
    }

    /// Whisper's encoder, written out plainly: `mel [80, M]` → `[ceil(M/2), width]`.
    fn forward(&self, mel: &Array2<f32>) -> Array2<f32> {
        let w = self.width;
        let conv = |x: &Array2<f32>, wt: &[f32], b: &[f32], cin: usize, stride: usize| -> Array2<f32> {
            let m = x.ncols();
            let out_len = (m + 2 - 3) / stride + 1;
            Array2::from_shape_fn((w, out_len), |(o, t)| {
                let mut acc = b[o] as f64;
                for c in 0..cin {
                    for k in 0..3 {
                        let i = (t * stride + k) as isize - 1;
                        if i >= 0 && (i as usize) < m {
                            acc += wt[(o * cin + c) * 3 + k] as f64 * x[[c, i as usize]] as f64;
                        }
                    }
                }
                gelu(acc as f32)
            })
        };
        let h = conv(mel, self.get("encoder/conv1/weight"), self.get("encoder/conv1/bias"), 80, 1);
        let h = conv(&h, self.get("encoder/conv2/weight"), self.get("encoder/conv2/bias"), w, 2);
        let t = h.ncols();
        let pos = Array2::from_shape_vec((self.positions, w), self.get("encoder/position_encodings/encodings").to_vec()).unwrap();
        let mut x = h.t().to_owned() + pos.slice(s![..t, ..]);
        let linear = |x: &Array2<f32>, name: &str, n_in: usize, n_out: usize| -> Array2<f32> {
            let wt = Array2::from_shape_vec((n_out, n_in), self.get(&format!("{name}/weight")).to_vec()).unwrap();
            let b = Array1::from_vec(self.get(&format!("{name}/bias")).to_vec());
            x.dot(&wt.t()) + &b
        };
        let ln = |x: &Array2<f32>, name: &str| -> Array2<f32> {
            let g = self.get(&format!("{name}/gamma"));
            let b = self.get(&format!("{name}/beta"));
            let mut y = x.clone();
            for mut row in y.rows_mut() {
                let mean = row.mean().unwrap();
                let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / row.len() as f32;
                let inv = 1.0 / (var + 1e-5).sqrt();
                for (j, v) in row.iter_mut().enumerate() {
                    *v = (*v - mean) * inv * g[j] + b[j];
                }
            }
            y
        };
        let dh = w / self.heads;
        for l in 0..self.layers {
            let p = format!("encoder/layer_{l}");
            let h = ln(&x, &format!("{p}/self_attention/layer_norm"));
            let qkv = linear(&h, &format!("{p}/self_attention/linear_0"), w, 3 * w);
            let mut ctx = Array2::<f32>::zeros((t, w));
            for hd in 0..self.heads {
                let q = qkv.slice(s![.., hd * dh..(hd + 1) * dh]).to_owned();
                let k = qkv.slice(s![.., w + hd * dh..w + (hd + 1) * dh]).to_owned();
                let v = qkv.slice(s![.., 2 * w + hd * dh..2 * w + (hd + 1) * dh]).to_owned();
                let mut sc = q.dot(&k.t()) / (dh as f32).sqrt();
                for mut row in sc.rows_mut() {
                    let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    row.mapv_inplace(|v| (v - m).exp());
                    let sum = row.sum();
                    row.mapv_inplace(|v| v / sum);
                }
                ctx.slice_mut(s![.., hd * dh..(hd + 1) * dh]).assign(&sc.dot(&v));
            }
            x = x + linear(&ctx, &format!("{p}/self_attention/linear_1"), w, w);
            let h = ln(&x, &format!("{p}/ffn/layer_norm"));
            let h = linear(&h, &format!("{p}/ffn/linear_0"), w, 4 * w).mapv(gelu);
            x = x + linear(&h, &format!("{p}/ffn/linear_1"), 4 * w, w);
        }
        ln(&x, "encoder/layer_norm")
    }
}

/// erf by Abramowitz & Stegun 7.1.26 (absolute error below 1.5e-7).
fn erf(x: f32) -> f32 {
    let x = x as f64;
    let t = 1.0 / (1.0 + 0.3275911 * x.abs());
    let y = 1.0 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592) * t * (-x * x).exp();
    y.copysign(x) as f32
}

fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x / std::f32::consts::SQRT_2))
}

fn rel_error(a: &Array2<f32>, b: &Array2<f32>) -> f32 {
    let num: f32 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let den: f32 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

#[test]
fn converted_graph_matches_a_plain_forward_pass() {
    let tiny = TinyWhisper::new(32, 4, 2, 64);
    let ct2 = Ct2Model::from_bytes(&tiny.ct2_bytes(), "tiny.bin").unwrap();
    let dims = whisper_dims(&ct2).unwrap();
    assert_eq!((dims.n_mels, dims.width, dims.heads, dims.layers, dims.positions), (80, 32, 4, 2, 64));
    for precision in [Precision::F32, Precision::F16] {
        let onnx = whisper_encoder_onnx(&ct2, precision, "tiny").unwrap();
        // the converter's graph is computed directly by default; tract runs the same file
        let enc = WhisperEncoder::from_bytes(&onnx, "tiny.onnx").unwrap();
        assert_eq!(enc.runtime(), voca::Runtime::Native);
        let tract = WhisperEncoder::from_bytes_with(&onnx, "tiny.onnx", Some(voca::Runtime::Tract)).unwrap();
        assert_eq!(tract.runtime(), voca::Runtime::Tract);
        assert_eq!(enc.dim(), 32);
        let mut r = Rng(7);
        // odd and even mel lengths: the stride-2 convolution rounds up
        for m in [1usize, 2, 20, 21, 100, 127, 128] {
            let mel = Array2::from_shape_vec((80, m), r.vec(80 * m, 1.0)).unwrap();
            let reference = tiny.forward(&mel);
            for e in [&enc, &tract] {
                let ours = e.encode_mel(&mel).unwrap();
                assert_eq!(ours.dim(), (m.div_ceil(2), 32));
                let err = rel_error(&ours, &reference);
                assert!(err < 1e-4, "{precision:?}, {:?}, {m} mel frames: relative error {err}", e.runtime());
            }
        }
        // past the position encodings: an error, not a panic
        let mel = Array2::from_shape_vec((80, 130), r.vec(80 * 130, 1.0)).unwrap();
        let e = enc.encode_mel(&mel).unwrap_err();
        assert!(e.to_string().contains("positions"), "{e}");
    }
    // a graph the native path does not know is run by tract, or refused by name when forced
    let onnx = whisper_encoder_onnx(&ct2, Precision::F32, "tiny").unwrap();
    let mut proto = tract_onnx::pb::ModelProto::decode(&onnx[..]).unwrap();
    for t in &mut proto.graph.as_mut().unwrap().initializer {
        if t.name == "l1.fc2.b" {
            t.name = "renamed".into();
        }
    }
    for n in &mut proto.graph.as_mut().unwrap().node {
        for i in &mut n.input {
            if i == "l1.fc2.b" {
                *i = "renamed".into();
            }
        }
    }
    let renamed = proto.encode_to_vec();
    let enc = WhisperEncoder::from_bytes(&renamed, "renamed.onnx").unwrap();
    assert_eq!(enc.runtime(), voca::Runtime::Tract);
    let e = WhisperEncoder::from_bytes_with(&renamed, "renamed.onnx", Some(voca::Runtime::Native)).unwrap_err();
    assert!(e.to_string().contains("renamed.onnx") && e.to_string().contains("l1.fc2.b"), "{e}");
}

#[test]
fn ct2_reader_errors_are_clear() {
    let bytes = TinyWhisper::new(8, 2, 1, 16).ct2_bytes();
    for cut in [0, 3, 10, bytes.len() / 2, bytes.len() - 1] {
        let e = Ct2Model::from_bytes(&bytes[..cut], "cut.bin").unwrap_err();
        assert!(matches!(e, ConvertError::Format { .. }), "{cut}: {e}");
        assert!(e.to_string().starts_with("cut.bin:"), "{e}");
    }
    let mut wrong = bytes.clone();
    wrong[0] = 9;
    assert!(Ct2Model::from_bytes(&wrong, "v.bin").unwrap_err().to_string().contains("binary version 9"));
    // a model that is not Whisper, or lacks a tensor, is refused by name
    let mut not_whisper = TinyWhisper::new(8, 2, 1, 16);
    not_whisper.vars.retain(|v| v.0 != "encoder/layer_0/ffn/linear_1/bias");
    let ct2 = Ct2Model::from_bytes(&not_whisper.ct2_bytes(), "m.bin").unwrap();
    let e = whisper_encoder_onnx(&ct2, Precision::F32, "m").unwrap_err();
    assert!(e.to_string().contains("encoder/layer_0/ffn/linear_1/bias"), "{e}");
    assert!(matches!(Ct2Model::load("/nonexistent/model.bin"), Err(ConvertError::Io { .. })));
}

fn shipped() -> WhisperEncoder {
    let path = default_whisper_path().expect("assets/encoders/whisper-tiny.en.onnx is shipped");
    WhisperEncoder::load(path).expect("shipped encoder loads")
}

#[test]
fn shipped_encoder_matches_reference_features_on_real_speech() {
    if !Path::new(REAL_SPEECH).exists() {
        voca::testing::missing(format!("{REAL_SPEECH} not found (Debian package pocketsphinx-testdata)"));
        return;
    }
    let enc = shipped();
    assert_eq!((enc.name(), enc.frame_rate(), enc.dim()), (WHISPER_TINY_EN, 50.0, 384));
    let clip = AudioClip::load(REAL_SPEECH, &AudioOptions::default()).unwrap();
    let f = enc.encode(&clip).unwrap();
    assert_eq!(f.frames(), clip.samples.len() / 320 + 1);
    // frames 0, 50, 100, 149 and the mean, from CTranslate2's Whisper encoder on faster-whisper's log-mel
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/whisper_ref_0880.npy")).unwrap();
    let reference: Array2<f32> = voca::npy::decode(&bytes).unwrap().to_f32().into_dimensionality().unwrap();
    let mut ours = Array2::zeros((5, 384));
    for (i, &fr) in [0usize, 50, 100, 149].iter().enumerate() {
        ours.row_mut(i).assign(&f.data.row(fr));
    }
    ours.row_mut(4).assign(&f.data.mean_axis(Axis(0)).unwrap());
    let e = rel_error(&ours, &reference);
    assert!(e < 1e-3, "relative error {e} against the reference");
}

#[test]
fn shipped_encoder_computed_directly_equals_tract() {
    let path = default_whisper_path().expect("assets/encoders/whisper-tiny.en.onnx is shipped");
    let bytes = std::fs::read(path).unwrap();
    let native = WhisperEncoder::from_bytes(&bytes, "shipped").unwrap();
    let tract = WhisperEncoder::from_bytes_with(&bytes, "shipped", Some(voca::Runtime::Tract)).unwrap();
    assert_eq!((native.runtime(), tract.runtime()), (voca::Runtime::Native, voca::Runtime::Tract));
    // speech-like audio of 0.3, 2 and 10 s (the longest chunk), and real speech where it is installed
    let mut clips: Vec<Vec<f32>> = [0.3f32, 2.0, 10.0]
        .iter()
        .map(|&secs| {
            (0..(secs * 16000.0) as usize)
                .map(|i| {
                    let t = i as f32 / 16000.0;
                    let env = (0.5 + 0.5 * (std::f32::consts::TAU * 4.0 * t).sin()).powi(2);
                    env * 0.2 * ((std::f32::consts::TAU * 140.0 * t).sin() + 0.4 * (std::f32::consts::TAU * (600.0 + 300.0 * t) * t).sin())
                })
                .collect()
        })
        .collect();
    if Path::new(REAL_SPEECH).exists() {
        clips.push(AudioClip::load(REAL_SPEECH, &AudioOptions::default()).unwrap().samples);
    } else {
        voca::testing::missing(format!("{REAL_SPEECH} not found (Debian package pocketsphinx-testdata)"));
    }
    for samples in &clips {
        let mel = native.log_mel(samples);
        let (a, b) = (native.encode_mel(&mel).unwrap(), tract.encode_mel(&mel).unwrap());
        assert_eq!(a.dim(), b.dim());
        let e = rel_error(&a, &b);
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(e < 1e-5 && worst < 1e-3, "{} samples: relative error {e}, largest difference {worst}", samples.len());
    }
}

#[test]
fn long_clips_are_chunked_and_joined_smoothly() {
    let enc = shipped();
    // 23 s of a vowel-like buzz with syllable rhythm: three chunks
    let n = 23 * 16000 + 123;
    let samples: Vec<f32> = (0..n)
        .map(|i| {
            let t = i as f32 / 16000.0;
            let env = (0.5 + 0.5 * (std::f32::consts::TAU * 3.0 * t).sin()).powi(2);
            env * 0.3 * ((std::f32::consts::TAU * 130.0 * t).sin() + 0.5 * (std::f32::consts::TAU * 700.0 * t).sin())
        })
        .collect();
    let clip = AudioClip::new(samples.clone(), 16000);
    let chunks = ChunkPolicy::default().plan(n);
    assert_eq!(chunks.len(), 3);
    let f = enc.encode(&clip).unwrap();
    assert_eq!(f.frames(), n / 320 + 1);
    assert!(f.data.iter().all(|x| x.is_finite()));
    // away from the overlaps the result is the chunk's own encoding
    let first = enc.encode_chunk(&samples[chunks[0].samples.clone()], chunks[0].frames.len()).unwrap();
    let own = chunks[1].frames.start;
    assert!(own > 300, "{chunks:?}");
    let a = f.data.slice(s![100..own, ..]).to_owned();
    let b = first.slice(s![100..own, ..]).to_owned();
    assert!(rel_error(&a, &b) < 1e-5);
    // the joins do not jump more than the signal moves from frame to frame
    let step = |i: usize| (&f.data.row(i + 1) - &f.data.row(i)).mapv(|x| x * x).sum().sqrt();
    let typical: f32 = (10..own).map(step).sum::<f32>() / (own - 10) as f32;
    for c in &chunks[1..] {
        for i in c.frames.start.saturating_sub(2)..c.frames.start + 52 {
            assert!(step(i) < 4.0 * typical, "frame {i}: step {} vs typical {typical}", step(i));
        }
    }
}

#[test]
fn whisper_is_selectable_by_name_and_rejects_bad_input() {
    let enc = encoder_by_name(WHISPER_TINY_EN).unwrap();
    assert_eq!((enc.frame_rate(), enc.dim()), (50.0, 384));
    let f = enc.encode(&AudioClip::new(vec![0.0; 800], 16000)).unwrap();
    assert_eq!(f.frames(), 3);
    assert!(enc.encode(&AudioClip::new(vec![], 16000)).is_err());
    assert!(enc.encode(&AudioClip::new(vec![0.0; 800], 8000)).is_err());
    let e = encoder_by_name("whisper:/nonexistent.onnx").unwrap_err();
    assert!(e.to_string().contains("/nonexistent.onnx"), "{e}");
    let e = WhisperEncoder::from_bytes(b"garbage", "g.onnx").unwrap_err();
    assert!(e.to_string().contains("g.onnx"), "{e}");
}
