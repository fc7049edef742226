//! Speech features: the [`SpeechEncoder`] trait and its encoders.
//!
//! An encoder turns a 16 kHz [`AudioClip`] into a feature sequence at a declared frame rate
//! and dimension. The network is trained for one encoder; a model file names the encoder it
//! expects, and [`encoder_by_name`] builds it.

mod logmel;
#[cfg(feature = "tract")]
mod onnx;
mod whisper;
pub mod whisper_convert;
mod whisper_native;

use std::fmt;

use ndarray::Array2;
use thiserror::Error;

use crate::audio::AudioClip;
pub use logmel::{LogMel, LogMelConfig, MelFilterbank, MelScratch, Normalization, mel_filterbank, reflect, reflect_index};
#[cfg(feature = "tract")]
pub use onnx::{OnnxEncoder, OnnxEncoderConfig};
pub use whisper::{
    Chunk, ChunkPolicy, SAMPLES_PER_FRAME, WHISPER_FPS, WHISPER_TINY_EN, WHISPER_TINY_EN_FILE, WhisperEncoder, default_whisper_path,
    whisper_log_mel,
};

/// Errors of feature extraction.
#[derive(Debug, Error)]
pub enum FeatureError {
    /// The clip is not at the rate the encoder needs.
    #[error("encoder `{encoder}` needs {expected} Hz audio, got {got} Hz")]
    SampleRate {
        /// Encoder name.
        encoder: String,
        /// Rate it needs.
        expected: u32,
        /// Rate given.
        got: u32,
    },
    /// The clip has no samples.
    #[error("cannot extract features from an empty clip")]
    Empty,
    /// The encoder's output does not have the declared shape.
    #[error("encoder `{encoder}` produced {got}, but declares {expected}")]
    Shape {
        /// Encoder name.
        encoder: String,
        /// What was declared.
        expected: String,
        /// What came out.
        got: String,
    },
    /// An ONNX encoder could not be loaded or run.
    #[error("encoder `{encoder}`: {reason}")]
    Onnx {
        /// Encoder name or path.
        encoder: String,
        /// Why.
        reason: String,
    },
    /// No encoder of that name exists.
    #[error("unknown speech encoder `{0}` (known: logmel80, whisper-tiny.en, whisper:PATH, or onnx:PATH@FPSxDIM)")]
    Unknown(String),
}

/// A feature sequence: `data` is `[frames, dim]` at `fps` frames per second; frame `i`
/// describes the audio around `i / fps` seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct Features {
    /// `[frames, dim]`.
    pub data: Array2<f32>,
    /// Frames per second.
    pub fps: f32,
    /// Duration of the audio the features describe, seconds.
    pub duration: f32,
}

impl Features {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.data.nrows()
    }
    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.data.ncols()
    }
}

/// Turns audio into speech features.
pub trait SpeechEncoder: Send + Sync + fmt::Debug {
    /// A stable name, recorded in model files (`logmel80`, `whisper-tiny.en`, …).
    fn name(&self) -> &str;
    /// Output frames per second.
    fn frame_rate(&self) -> f32;
    /// Output feature dimension.
    fn dim(&self) -> usize;
    /// Extracts features from a 16 kHz mono clip.
    fn encode(&self, clip: &AudioClip) -> Result<Features, FeatureError>;
}

/// Builds an encoder from its name: `logmel80` (the built-in filterbank), `whisper-tiny.en`
/// (the shipped Whisper encoder, found by [`default_whisper_path`]), `whisper:PATH` (a
/// converted Whisper encoder file), or `onnx:PATH@FPSxDIM` for a user-supplied ONNX encoder
/// taking a `[1, samples]` waveform (run by tract: cargo feature `tract`).
pub fn encoder_by_name(name: &str) -> Result<Box<dyn SpeechEncoder>, FeatureError> {
    if name == LogMel::NAME {
        return Ok(Box::new(LogMel::new(LogMelConfig::default())));
    }
    if name == LogMel::LIVE {
        return Ok(Box::new(LogMel::new(LogMelConfig::live())));
    }
    if name == WHISPER_TINY_EN {
        return Ok(Box::new(WhisperEncoder::load_default()?));
    }
    if let Some(path) = name.strip_prefix("whisper:") {
        return Ok(Box::new(WhisperEncoder::load(path)?));
    }
    if let Some(spec) = name.strip_prefix("onnx:") {
        let (path, decl) = spec.rsplit_once('@').ok_or_else(|| FeatureError::Unknown(name.into()))?;
        let (fps, dim) = decl.split_once('x').ok_or_else(|| FeatureError::Unknown(name.into()))?;
        let fps: f32 = fps.parse().map_err(|_| FeatureError::Unknown(name.into()))?;
        let dim: usize = dim.parse().map_err(|_| FeatureError::Unknown(name.into()))?;
        #[cfg(feature = "tract")]
        return Ok(Box::new(OnnxEncoder::load(OnnxEncoderConfig { path: path.into(), fps, dim, name: None })?));
        #[cfg(not(feature = "tract"))]
        return Err(FeatureError::Onnx {
            encoder: path.into(),
            reason: format!("a user ONNX encoder ({fps} fps × {dim}) runs in tract, which this build leaves out (cargo feature `tract`)"),
        });
    }
    Err(FeatureError::Unknown(name.into()))
}

pub(crate) fn check_clip(encoder: &str, clip: &AudioClip) -> Result<(), FeatureError> {
    if clip.sample_rate != crate::SAMPLE_RATE {
        return Err(FeatureError::SampleRate { encoder: encoder.into(), expected: crate::SAMPLE_RATE, got: clip.sample_rate });
    }
    if clip.samples.is_empty() {
        return Err(FeatureError::Empty);
    }
    Ok(())
}
