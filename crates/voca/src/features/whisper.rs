//! The Whisper speech encoder: features from a model pretrained on real speech (the role
//! DeepSpeech plays in VOCA), 50 frames per second, 384 dimensions for `tiny.en`.
//!
//! The encoder graph is converted from Whisper's weights by [`super::whisper_convert`]. That
//! one graph is computed directly, layer by layer ([`Runtime::Native`]); any other
//! encoder file with the same inputs and outputs runs in tract ([`Runtime::Tract`]), and
//! the tests hold the two to the same features. Its front end is Whisper's own 80-band log-mel
//! ([`whisper_log_mel`]).
//!
//! # One chunk-and-overlap policy
//! Whisper attends over its whole input, so what a frame looks like depends on the audio around
//! it. Baking, training features, streaming and the conversion check therefore all cut audio
//! the same way, with [`ChunkPolicy::default`]: clips of up to 10 s are encoded whole (no
//! padding to 30 s); longer clips are cut into the fewest chunks of at most 10 s, of one length,
//! that overlap by at least 1 s, and the frames of the overlap are cross-faded linearly from one
//! chunk to the next. Chunks start on frame
//! boundaries (320 samples), so frame `i` of the result always describes the audio around
//! `i / 50` seconds, and a clip of `n` samples gives `n / 320 + 1` frames, like the log-mel
//! encoder.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ndarray::{Array2, s};
use prost::Message;
#[cfg(feature = "tract")]
use tract_onnx::prelude::*;

use super::logmel::{LogMel, LogMelConfig};
use super::whisper_native::NativeWhisper;
use super::{FeatureError, Features, SpeechEncoder, check_clip};
use crate::Runtime;
use crate::audio::AudioClip;
use crate::net::onnx::metadata;

/// Name of the shipped Whisper encoder.
pub const WHISPER_TINY_EN: &str = "whisper-tiny.en";
/// File name of the converted encoder under `assets/encoders/`.
pub const WHISPER_TINY_EN_FILE: &str = "whisper-tiny.en.onnx";
/// Samples per output frame (20 ms at 16 kHz).
pub const SAMPLES_PER_FRAME: usize = 320;
/// Output frame rate.
pub const WHISPER_FPS: f32 = 50.0;

/// How a clip is cut into encoder chunks and joined again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkPolicy {
    /// Frames per chunk (≤ 1499, Whisper's 30 s of position encodings).
    pub chunk_frames: usize,
    /// Frames shared by consecutive chunks, cross-faded.
    pub overlap_frames: usize,
}

impl Default for ChunkPolicy {
    fn default() -> Self {
        ChunkPolicy { chunk_frames: 500, overlap_frames: 50 }
    }
}

/// One chunk of a clip.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Chunk {
    /// Output frames this chunk provides, in clip frames.
    pub frames: Range<usize>,
    /// Samples it is encoded from.
    pub samples: Range<usize>,
}

impl ChunkPolicy {
    /// Output frames for a clip of `n` samples: `n / 320 + 1`.
    pub fn frame_count(n: usize) -> usize {
        n / SAMPLES_PER_FRAME + 1
    }

    /// The chunks covering a clip of `n` samples, in order. Every frame is covered, the first
    /// chunk starts at frame 0, the last ends at the last frame, and consecutive chunks
    /// overlap by at least `overlap_frames`. A clip longer than one chunk gets the fewest
    /// chunks that cover it, all of one length (at most `chunk_frames`) and spread evenly, so
    /// no audio is encoded more than the overlaps need (a 30 s clip: four chunks of 8.3 s, not
    /// four of 10 s of which the last repeats 8 s).
    pub fn plan(&self, n: usize) -> Vec<Chunk> {
        assert!(self.chunk_frames > self.overlap_frames, "chunk must be longer than its overlap");
        let total = Self::frame_count(n);
        let chunk = |a: usize, b: usize| Chunk { frames: a..b, samples: a * SAMPLES_PER_FRAME..(b * SAMPLES_PER_FRAME).min(n) };
        if total <= self.chunk_frames {
            return vec![chunk(0, total)];
        }
        let (overlap, step) = (self.overlap_frames, self.chunk_frames - self.overlap_frames);
        // the fewest chunks: `count · chunk_frames − (count − 1) · overlap ≥ total`
        let count = (total - overlap).div_ceil(step);
        // one length for all (≤ chunk_frames by the count's choice), starts spread evenly: the
        // spacing is at most `len − overlap`, so each overlap is at least `overlap`
        let len = (total + (count - 1) * overlap).div_ceil(count);
        (0..count).map(|i| i * (total - len) / (count - 1)).map(|a| chunk(a, a + len)).collect()
    }

    /// Joins per-chunk features (`[chunk frames, dim]` each, in `plan` order) into one
    /// sequence, cross-fading each overlap linearly.
    pub fn join(&self, chunks: &[Chunk], parts: &[Array2<f32>]) -> Array2<f32> {
        assert_eq!(chunks.len(), parts.len());
        let total = chunks.last().map_or(0, |c| c.frames.end);
        let dim = parts.first().map_or(0, |p| p.ncols());
        let mut out = Array2::zeros((total, dim));
        let mut written = 0usize;
        for (c, p) in chunks.iter().zip(parts) {
            let overlap = written.saturating_sub(c.frames.start);
            for (i, f) in c.frames.clone().enumerate() {
                let row = p.row(i);
                if f < written {
                    let w = (i as f32 + 0.5) / overlap as f32;
                    let mut o = out.row_mut(f);
                    o.zip_mut_with(&row, |a, &b| *a = (1.0 - w) * *a + w * b);
                } else {
                    out.row_mut(f).assign(&row);
                }
            }
            written = c.frames.end;
        }
        out
    }
}

/// Whisper's log-mel front end for one chunk of 16 kHz audio: `[80, n / 160 + 1]`.
///
/// As Whisper (and faster-whisper's feature extractor with its default 160 samples of
/// padding): 160 zeros appended, 400-point periodic-Hann STFT with a 160-sample hop, centred
/// with reflect padding, the last frame dropped, Slaney mel bands, `log10` clamped at 1e-10,
/// floored 8 below the chunk's maximum, then `(x + 4) / 4`.
pub fn whisper_log_mel(mel: &LogMel, samples: &[f32]) -> Array2<f32> {
    let mut padded = Vec::with_capacity(samples.len() + 160);
    padded.extend_from_slice(samples);
    padded.resize(samples.len() + 160, 0.0);
    let e = mel.mel_energies(&padded);
    let frames = e.nrows() - 1;
    let mut l = e.slice(s![..frames, ..]).mapv(|x| x.max(1e-10).log10());
    let max = l.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    l.mapv_inplace(|x| (x.max(max - 8.0) + 4.0) / 4.0);
    l.reversed_axes().as_standard_layout().to_owned()
}

enum Backend {
    Native(Arc<NativeWhisper>),
    #[cfg(feature = "tract")]
    Tract(Arc<TypedRunnableModel>),
}

/// The Whisper encoder: computed directly for the converter's graph, by tract otherwise.
pub struct WhisperEncoder {
    name: String,
    dim: usize,
    n_mels: usize,
    max_frames: usize,
    policy: ChunkPolicy,
    mel: LogMel,
    backend: Backend,
}

impl std::fmt::Debug for WhisperEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WhisperEncoder")
            .field("name", &self.name)
            .field("dim", &self.dim)
            .field("policy", &self.policy)
            .field("runtime", &self.runtime())
            .finish()
    }
}

/// Where the shipped encoder is looked for: `$VOCA_WHISPER_ONNX`, then
/// `assets/encoders/whisper-tiny.en.onnx` under the working directory, then the same path in
/// this source tree.
pub fn default_whisper_path() -> Option<PathBuf> {
    let mut candidates = Vec::new();
    if let Some(p) = std::env::var_os("VOCA_WHISPER_ONNX") {
        candidates.push(PathBuf::from(p));
    }
    candidates.push(Path::new("assets/encoders").join(WHISPER_TINY_EN_FILE));
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/encoders").join(WHISPER_TINY_EN_FILE));
    candidates.into_iter().find(|p| p.is_file())
}

impl WhisperEncoder {
    /// Loads a converted encoder file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FeatureError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path)
            .map_err(|e| FeatureError::Onnx { encoder: path.display().to_string(), reason: format!("cannot read the encoder: {e}") })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Loads the shipped encoder from [`default_whisper_path`].
    pub fn load_default() -> Result<Self, FeatureError> {
        let path = default_whisper_path().ok_or_else(|| FeatureError::Onnx {
            encoder: WHISPER_TINY_EN.into(),
            reason: format!(
                "encoder file not found: set VOCA_WHISPER_ONNX or put {WHISPER_TINY_EN_FILE} in assets/encoders \
                 (`voca whisper-convert` writes it)"
            ),
        })?;
        Self::load(path)
    }

    /// Loads an encoder from the bytes of its ONNX file; `source` names it in errors. A graph
    /// written by `voca whisper-convert` is computed directly ([`Runtime::Native`]),
    /// any other by tract.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self, FeatureError> {
        Self::from_bytes_with(bytes, source, None)
    }

    /// As [`from_bytes`](Self::from_bytes) with the runtime chosen: `Some(Native)` fails, with
    /// the reason, on a graph it cannot compute; `None` picks as `from_bytes` does.
    pub fn from_bytes_with(bytes: &[u8], source: &str, runtime: Option<Runtime>) -> Result<Self, FeatureError> {
        let proto = crate::net::pb::ModelProto::decode(bytes)
            .map_err(|e| FeatureError::Onnx { encoder: source.into(), reason: format!("not an ONNX model: {e}") })?;
        let meta: std::collections::BTreeMap<String, String> = metadata(&proto).map(|(k, v)| (k.to_string(), v.to_string())).collect();
        let name = meta.get("voca.encoder").cloned().unwrap_or_else(|| WHISPER_TINY_EN.to_string());
        let dim: usize = meta.get("voca.encoder.dim").and_then(|d| d.parse().ok()).ok_or_else(|| FeatureError::Onnx {
            encoder: source.into(),
            reason: "not a converted Whisper encoder (no voca.encoder.dim metadata)".into(),
        })?;
        let n_mels = 80;
        let native = match runtime {
            Some(Runtime::Tract) => Err("tract was asked for".to_string()),
            _ => match NativeWhisper::from_proto(&proto, &meta) {
                Ok(n) if n.n_mels() == n_mels => Ok(n),
                Ok(n) => Err(format!("reads {} mel bands, not {n_mels}", n.n_mels())),
                Err(reason) => Err(format!("not the converter's graph: {reason}")),
            },
        };
        let backend = match native {
            Ok(n) => Backend::Native(Arc::new(n)),
            Err(reason) if runtime == Some(Runtime::Native) => return Err(FeatureError::Onnx { encoder: source.into(), reason }),
            Err(reason) => tract_backend(bytes, source, n_mels, &reason)?,
        };
        Ok(WhisperEncoder {
            name,
            dim,
            n_mels,
            max_frames: 1499,
            policy: ChunkPolicy::default(),
            mel: LogMel::new(LogMelConfig::whisper()),
            backend,
        })
    }

    /// What computes this encoder.
    pub fn runtime(&self) -> Runtime {
        match self.backend {
            Backend::Native(_) => Runtime::Native,
            #[cfg(feature = "tract")]
            Backend::Tract(_) => Runtime::Tract,
        }
    }

    /// The chunk policy in use.
    pub fn policy(&self) -> ChunkPolicy {
        self.policy
    }

    /// Uses another chunk policy (for experiments; models are trained with the default).
    pub fn with_policy(mut self, policy: ChunkPolicy) -> Self {
        assert!(policy.chunk_frames <= self.max_frames, "chunks longer than Whisper's 30 s");
        self.policy = policy;
        self
    }

    /// Whisper's log-mel of a chunk, `[80, frames]`.
    pub fn log_mel(&self, samples: &[f32]) -> Array2<f32> {
        whisper_log_mel(&self.mel, samples)
    }

    /// Runs the encoder on a log-mel `[80, M]`: `[ceil(M / 2), dim]`.
    pub fn encode_mel(&self, mel: &Array2<f32>) -> Result<Array2<f32>, FeatureError> {
        let onnx_err = |reason: String| FeatureError::Onnx { encoder: self.name.clone(), reason };
        if mel.nrows() != self.n_mels || mel.ncols() == 0 || mel.ncols() > 2 * (self.max_frames + 1) {
            return Err(onnx_err(format!("log-mel of shape {:?} does not fit the encoder", mel.dim())));
        }
        let out = match &self.backend {
            Backend::Native(n) => {
                if mel.ncols().div_ceil(2) > n.positions() {
                    return Err(onnx_err(format!("{} log-mel frames are more than its {} positions", mel.ncols(), n.positions())));
                }
                n.encode(mel)
            }
            #[cfg(feature = "tract")]
            Backend::Tract(plan) => tract_encode(plan, mel, self.n_mels).map_err(onnx_err)?,
        };
        let (t, d) = out.dim();
        if d != self.dim || t != mel.ncols().div_ceil(2) {
            return Err(FeatureError::Shape {
                encoder: self.name.clone(),
                expected: format!("[1, {}, {}]", mel.ncols().div_ceil(2), self.dim),
                got: format!("[1, {t}, {d}]"),
            });
        }
        Ok(out)
    }

    /// Features of one chunk of samples: `[frames, dim]` with `frames` output frames kept.
    pub fn encode_chunk(&self, samples: &[f32], frames: usize) -> Result<Array2<f32>, FeatureError> {
        let f = self.encode_mel(&self.log_mel(samples))?;
        if f.nrows() < frames {
            return Err(FeatureError::Shape {
                encoder: self.name.clone(),
                expected: format!("{frames} frames"),
                got: format!("{} frames", f.nrows()),
            });
        }
        Ok(f.slice(s![..frames, ..]).to_owned())
    }
}

/// tract's plan for an encoder graph the native path does not compute (`why` says why not).
#[cfg(feature = "tract")]
fn tract_backend(bytes: &[u8], source: &str, n_mels: usize, why: &str) -> Result<Backend, FeatureError> {
    let err = |e: TractError| FeatureError::Onnx { encoder: source.into(), reason: format!("{e:#} (run by tract: {why})") };
    let model = tract_onnx::onnx().model_for_read(&mut &bytes[..]).map_err(err)?;
    let m = model.symbols.sym("M");
    let plan = model
        .with_input_fact(0, f32::fact(ShapeFact::from(&[TDim::from(1), TDim::from(n_mels), TDim::from(m)])).into())
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(err)?;
    Ok(Backend::Tract(plan))
}

#[cfg(not(feature = "tract"))]
fn tract_backend(_: &[u8], source: &str, _: usize, why: &str) -> Result<Backend, FeatureError> {
    Err(FeatureError::Onnx {
        encoder: source.into(),
        reason: format!("{why}; other encoder graphs run in tract, which this build leaves out (cargo feature `tract`)"),
    })
}

/// Runs tract's plan on a log-mel `[80, M]`: `[T, dim]`.
#[cfg(feature = "tract")]
fn tract_encode(plan: &Arc<TypedRunnableModel>, mel: &Array2<f32>, n_mels: usize) -> Result<Array2<f32>, String> {
    let input = Tensor::from_shape(&[1, n_mels, mel.ncols()], mel.as_standard_layout().as_slice().expect("standard layout"))
        .map_err(|e| format!("{e:#}"))?;
    let out = plan.run(tvec![input.into_tvalue()]).map_err(|e| format!("{e:#}"))?;
    let view = out[0].to_plain_array_view::<f32>().map_err(|e| format!("{e:#}"))?;
    let shape = view.shape().to_vec();
    let [1, t, d] = shape[..] else {
        return Err(format!("output of shape {shape:?}, not [1, T, dim]"));
    };
    Ok(Array2::from_shape_vec((t, d), view.iter().copied().collect()).expect("size from the view"))
}

impl SpeechEncoder for WhisperEncoder {
    fn name(&self) -> &str {
        &self.name
    }
    fn frame_rate(&self) -> f32 {
        WHISPER_FPS
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn encode(&self, clip: &AudioClip) -> Result<Features, FeatureError> {
        check_clip(&self.name, clip)?;
        let chunks = self.policy.plan(clip.samples.len());
        let parts =
            chunks.iter().map(|c| self.encode_chunk(&clip.samples[c.samples.clone()], c.frames.len())).collect::<Result<Vec<_>, _>>()?;
        Ok(Features { data: self.policy.join(&chunks, &parts), fps: WHISPER_FPS, duration: clip.duration() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_clips_are_one_chunk_without_padding() {
        let p = ChunkPolicy::default();
        assert_eq!(p.plan(1), vec![Chunk { frames: 0..1, samples: 0..1 }]);
        assert_eq!(p.plan(16000), vec![Chunk { frames: 0..51, samples: 0..16000 }]);
        let ten = 499 * SAMPLES_PER_FRAME;
        assert_eq!(p.plan(ten).len(), 1);
    }

    #[test]
    fn long_clips_overlap_and_cover_every_frame() {
        let p = ChunkPolicy::default();
        for n in [160_000usize, 160_321, 480_000, 1_234_567] {
            let chunks = p.plan(n);
            let total = ChunkPolicy::frame_count(n);
            assert_eq!(chunks[0].frames.start, 0);
            assert_eq!(chunks.last().unwrap().frames.end, total);
            assert_eq!(chunks.last().unwrap().samples.end, n);
            // the fewest chunks, of one length
            assert_eq!(chunks.len(), (total - p.overlap_frames).div_ceil(p.chunk_frames - p.overlap_frames));
            let len = chunks[0].frames.len();
            // no frame is encoded more often than the overlaps need
            assert!(len <= p.chunk_frames && chunks.len() * len < total + chunks.len() * (p.overlap_frames + 1), "{chunks:?}");
            for c in &chunks {
                assert_eq!(c.frames.len(), len);
                assert_eq!(c.samples.start, c.frames.start * SAMPLES_PER_FRAME);
                // a chunk's own frame count is what it provides (the last) or one more
                let own = ChunkPolicy::frame_count(c.samples.len());
                assert!(own == c.frames.len() || own == c.frames.len() + 1, "{c:?}: {own}");
            }
            for w in chunks.windows(2) {
                assert!(w[1].frames.start > w[0].frames.start);
                assert!(w[0].frames.end >= w[1].frames.start + p.overlap_frames, "{w:?}");
            }
        }
    }

    #[test]
    fn a_30_s_clip_is_four_even_chunks() {
        let chunks = ChunkPolicy::default().plan(480_000);
        let starts: Vec<usize> = chunks.iter().map(|c| c.frames.start).collect();
        assert_eq!(starts, [0, 362, 725, 1088]);
        assert!(chunks.iter().all(|c| c.frames.len() == 413));
    }

    #[test]
    fn join_cross_fades_and_keeps_constant_signals() {
        let p = ChunkPolicy { chunk_frames: 10, overlap_frames: 4 };
        let n = 23 * SAMPLES_PER_FRAME;
        let chunks = p.plan(n);
        // each chunk carries the clip frame index: the join must give it back exactly
        let parts: Vec<Array2<f32>> =
            chunks.iter().map(|c| Array2::from_shape_fn((c.frames.len(), 2), |(i, j)| (c.frames.start + i) as f32 + j as f32)).collect();
        let joined = p.join(&chunks, &parts);
        assert_eq!(joined.nrows(), ChunkPolicy::frame_count(n));
        for (f, row) in joined.rows().into_iter().enumerate() {
            assert!((row[0] - f as f32).abs() < 1e-5 && (row[1] - f as f32 - 1.0).abs() < 1e-5);
        }
        // two different chunk values blend monotonically across the overlap
        let parts: Vec<Array2<f32>> = chunks.iter().enumerate().map(|(k, c)| Array2::from_elem((c.frames.len(), 1), k as f32)).collect();
        let joined = p.join(&chunks, &parts);
        let col: Vec<f32> = joined.column(0).to_vec();
        assert!(col.windows(2).all(|w| w[1] >= w[0] - 1e-6), "{col:?}");
        assert_eq!(col[0], 0.0);
        assert_eq!(*col.last().unwrap(), (chunks.len() - 1) as f32);
    }

    #[test]
    fn log_mel_has_whisper_frame_count_and_range() {
        let mel = LogMel::new(LogMelConfig::whisper());
        let tone: Vec<f32> = (0..16000).map(|i| (i as f32 * 0.2).sin() * 0.3).collect();
        let l = whisper_log_mel(&mel, &tone);
        assert_eq!(l.dim(), (80, 101));
        let max = l.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let min = l.iter().copied().fold(f32::INFINITY, f32::min);
        assert!((max - min) <= 2.0 + 1e-6, "floor 8 below the max, scaled by 1/4");
    }
}
