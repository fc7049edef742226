//! A user-supplied ONNX speech encoder, run by tract.
//!
//! Contract: one input, the 16 kHz waveform `[1, samples]` (f32, −1…1); one output
//! `[1, frames, dim]` or `[frames, dim]` at the declared frame rate. The declared rate and
//! dimension are checked against every output.

use std::path::PathBuf;
use std::sync::Arc;

use ndarray::Array2;
use tract_onnx::prelude::*;

use super::{FeatureError, Features, SpeechEncoder, check_clip};
use crate::audio::AudioClip;

/// How to load an ONNX encoder.
#[derive(Clone, Debug, PartialEq)]
pub struct OnnxEncoderConfig {
    /// The `.onnx` file.
    pub path: PathBuf,
    /// Output frames per second.
    pub fps: f32,
    /// Output feature dimension.
    pub dim: usize,
    /// Name recorded in model files; default `onnx:<file stem>`.
    pub name: Option<String>,
}

/// An ONNX encoder taking a waveform.
pub struct OnnxEncoder {
    config: OnnxEncoderConfig,
    name: String,
    plan: Arc<TypedRunnableModel>,
}

impl std::fmt::Debug for OnnxEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxEncoder").field("config", &self.config).finish()
    }
}

impl OnnxEncoder {
    /// Loads and optimises the encoder for waveforms of any length.
    pub fn load(config: OnnxEncoderConfig) -> Result<Self, FeatureError> {
        let name = config
            .name
            .clone()
            .unwrap_or_else(|| format!("onnx:{}", config.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()));
        let err = |e: TractError| FeatureError::Onnx { encoder: config.path.display().to_string(), reason: format!("{e:#}") };
        if !config.path.exists() {
            return Err(FeatureError::Onnx { encoder: config.path.display().to_string(), reason: "file not found".into() });
        }
        let model = tract_onnx::onnx().model_for_path(&config.path).map_err(err)?;
        let n = model.symbols.sym("samples");
        let plan = model
            .with_input_fact(0, f32::fact(ShapeFact::from(&[TDim::from(1), TDim::from(n)])).into())
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(err)?;
        Ok(OnnxEncoder { config, name, plan })
    }
}

impl SpeechEncoder for OnnxEncoder {
    fn name(&self) -> &str {
        &self.name
    }
    fn frame_rate(&self) -> f32 {
        self.config.fps
    }
    fn dim(&self) -> usize {
        self.config.dim
    }
    fn encode(&self, clip: &AudioClip) -> Result<Features, FeatureError> {
        check_clip(&self.name, clip)?;
        let onnx_err = |reason: String| FeatureError::Onnx { encoder: self.name.clone(), reason };
        let input = Tensor::from_shape(&[1, clip.samples.len()], &clip.samples).map_err(|e| onnx_err(format!("{e:#}")))?;
        let out = self.plan.run(tvec![input.into_tvalue()]).map_err(|e| onnx_err(format!("{e:#}")))?;
        let view = out[0].to_plain_array_view::<f32>().map_err(|e| onnx_err(format!("{e:#}")))?;
        let shape = view.shape().to_vec();
        let (frames, dim) = match shape.as_slice() {
            [1, t, d] | [t, d] => (*t, *d),
            _ => {
                return Err(FeatureError::Shape {
                    encoder: self.name.clone(),
                    expected: format!("[1, frames, {}]", self.config.dim),
                    got: format!("{shape:?}"),
                });
            }
        };
        if dim != self.config.dim {
            return Err(FeatureError::Shape {
                encoder: self.name.clone(),
                expected: format!("dimension {}", self.config.dim),
                got: format!("dimension {dim}"),
            });
        }
        // the declared rate must match the output length to within two frames
        let expected = clip.duration() * self.config.fps;
        if (frames as f32 - expected).abs() > 2.0 + 0.01 * expected {
            return Err(FeatureError::Shape {
                encoder: self.name.clone(),
                expected: format!("about {expected:.0} frames at {} fps", self.config.fps),
                got: format!("{frames} frames"),
            });
        }
        let data = Array2::from_shape_vec((frames, dim), view.iter().copied().collect()).expect("size from the view");
        Ok(Features { data, fps: self.config.fps, duration: clip.duration() })
    }
}
