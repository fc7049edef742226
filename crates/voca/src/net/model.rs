//! Running a VOCA model file.
//!
//! The encoder part (features → code) is computed for all 8 one-hot styles at once on shared
//! features, so a clip keeps its codes `[T, 8, 50]`: directly from the weights by default
//! (`native`), or in tract on the runtime graph [`VocaWeights::to_styles_onnx`] writes
//! ([`Runtime::Tract`], the reference the tests hold the native path to). The decoders (offsets, ARKit weights, jaw) are linear
//! heads on the code; they are read from the same file and applied to the *mixed* code only,
//! which is exact because mixing commutes with a linear map.

use std::path::Path;
use std::sync::Arc;

use ndarray::{Array1, Array2, Array3, ArrayView1, s};
use prost::Message;
use thiserror::Error;
#[cfg(feature = "tract")]
use tract_onnx::prelude::*;

use super::pb;

use super::graph::{LinearLayer, ModelMeta, VocaWeights};
use super::native::{NativeNetwork, is_every_style};
use super::windows::FrameWindows;
use crate::Runtime;
#[cfg(feature = "tract")]
use crate::WINDOW;
use crate::{CODE_DIM, NUM_STYLES};

/// tract's plan for the runtime graph ([`VocaWeights::to_styles_onnx`]).
#[cfg(feature = "tract")]
fn tract_network(w: &VocaWeights) -> Result<Network, String> {
    let graph = w.to_styles_onnx()?;
    let plan = tract_onnx::onnx()
        .model_for_read(&mut graph.as_slice())
        .and_then(|m| {
            let frames = m.symbols.sym("F");
            let d = w.meta.feature_dim as i64;
            m.with_input_fact(
                0,
                f32::fact(ShapeFact::from(&[TDim::from(frames), TDim::from(WINDOW as i64), TDim::from(1), TDim::from(d)])).into(),
            )
        })
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(|e| format!("{e:#}"))?;
    Ok(Network::Tract(plan))
}

#[cfg(not(feature = "tract"))]
fn tract_network(_: &VocaWeights) -> Result<Network, String> {
    Err("the tract runtime was asked for, and this build leaves it out (cargo feature `tract`)".into())
}

/// Frames per network call; each frame is run for all 8 styles.
pub const BATCH_FRAMES: usize = 256;

/// `None` when `styles` is every style in order (the layers' fast case), else `Some(styles)`.
fn some_styles(styles: &[usize]) -> Option<&[usize]> {
    (!is_every_style(styles)).then_some(styles)
}

/// Every style's index.
const ALL_STYLES: [usize; NUM_STYLES] = {
    let mut all = [0; NUM_STYLES];
    let mut k = 0;
    while k < NUM_STYLES {
        all[k] = k;
        k += 1;
    }
    all
};

/// Errors loading or running a model.
#[derive(Debug, Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a VOCA model this library can run.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// tract failed.
    #[error("{path}: inference failed: {reason}")]
    Inference {
        /// The model.
        path: String,
        /// tract's message.
        reason: String,
    },
    /// Features of the wrong dimension for this model.
    #[error("model `{path}` expects {expected}-dimensional `{encoder}` features, got {got}")]
    FeatureDim {
        /// The model.
        path: String,
        /// Encoder the model was trained with.
        encoder: String,
        /// Its dimension.
        expected: usize,
        /// Dimension given.
        got: usize,
    },
}

enum Network {
    Native(Arc<NativeNetwork>),
    #[cfg(feature = "tract")]
    Tract(Arc<TypedRunnableModel>),
}

/// A loaded VOCA model.
pub struct VocaModel {
    meta: ModelMeta,
    name: String,
    network: Network,
    decoder: LinearLayer,
    decoder_fingerprint: u64,
    arkit: LinearLayer,
    jaw: LinearLayer,
    gate: Option<super::SpeechGate>,
    seal: Option<super::SealLayer>,
    tuck: Option<super::SealLayer>,
    emotions: Option<Arc<crate::emotion::EmotionLayer>>,
}

impl std::fmt::Debug for VocaModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VocaModel").field("name", &self.name).field("meta", &self.meta).finish()
    }
}

impl VocaModel {
    /// Loads a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<VocaModel, ModelError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io { path: shown.clone(), source })?;
        Self::from_bytes(&bytes, &shown)
    }

    /// Loads a model from the bytes of an `.onnx` file; `name` appears in errors.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<VocaModel, ModelError> {
        Self::from_bytes_with(bytes, name, Runtime::Native)
    }

    /// As [`from_bytes`](Self::from_bytes), with the network computed by `runtime`.
    pub fn from_bytes_with(bytes: &[u8], name: &str, runtime: Runtime) -> Result<VocaModel, ModelError> {
        let fmt = |r: String| ModelError::Format { path: name.into(), reason: r };
        if bytes.is_empty() {
            return Err(fmt("file is empty".into()));
        }
        let proto = pb::ModelProto::decode(bytes).map_err(|e| fmt(format!("not an ONNX model: {e}")))?;
        let w = VocaWeights::from_onnx(&proto).map_err(fmt)?;
        let network = match runtime {
            Runtime::Native => {
                w.validate().map_err(fmt)?;
                Network::Native(Arc::new(NativeNetwork::new(&w)))
            }
            Runtime::Tract => tract_network(&w).map_err(fmt)?,
        };
        let VocaWeights { meta, decoder, arkit, jaw, gate, emotions, seal, tuck, .. } = w;
        let emotions = emotions.map(Arc::new);
        let jaw = if meta.has_jaw { jaw } else { LinearLayer::zeros(0, CODE_DIM) };
        let decoder_fingerprint = fingerprint(&decoder);
        Ok(VocaModel { meta, name: name.into(), network, decoder, decoder_fingerprint, arkit, jaw, gate, seal, tuck, emotions })
    }

    /// What the model says about itself.
    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    /// Runs the encoder on all windows for all 8 styles: codes `[T, 8, 50]`, through the
    /// model's speech gate and seal layer when it has them.
    pub fn codes(&self, windows: &FrameWindows) -> Result<Array3<f32>, ModelError> {
        self.codes_range(windows, 0..windows.len())
    }

    /// Codes `[frames.len(), 8, 50]` of the windows centred on `frames` only (each window still
    /// reads its neighbours): what streaming needs from a window of audio. Through the model's
    /// speech gate ([`crate::net::SpeechGate`]), when it has one, which reads the same windows,
    /// then its seal layer ([`crate::net::SealLayer`]) and its labiodental layer (the same kind),
    /// which read each frame's code alone.
    ///
    /// # Panics
    /// If `frames` reaches past the windows.
    pub fn codes_range(&self, windows: &FrameWindows, frames: std::ops::Range<usize>) -> Result<Array3<f32>, ModelError> {
        self.codes_range_styles(windows, frames, &ALL_STYLES)
    }

    /// The codes `[T, 8, 50]` of [`VocaModel::codes`] for the styles `style` weighs only, the
    /// network run for those alone (a one-style bake costs an eighth of the later layers); the
    /// other styles' codes are zero, the neutral face, and never written (a long line's unused
    /// styles cost no memory traffic). `style.mix` of the result, or a mix of the styles it
    /// weighs, is exactly what it is of [`VocaModel::codes`]; a mix of the other styles is not.
    pub fn codes_for_style(&self, windows: &FrameWindows, style: &super::StyleMix) -> Result<Array3<f32>, ModelError> {
        let used: Vec<usize> = (0..NUM_STYLES).filter(|&k| style.weights()[k] > 0.0).collect();
        self.codes_range_styles(windows, 0..windows.len(), &used)
    }

    /// [`VocaModel::codes_range`] for the styles in `styles` only (the others' codes zero).
    fn codes_range_styles(
        &self,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
        styles: &[usize],
    ) -> Result<Array3<f32>, ModelError> {
        let (mut codes, sealed) = self.sealed_codes_styles(windows, frames.clone(), styles)?;
        if let Some(tuck) = &self.tuck {
            tuck.apply_styles(&mut codes, windows, frames, sealed.as_ref(), some_styles(styles));
        }
        Ok(codes)
    }

    /// The codes of [`VocaModel::codes_range`] before the labiodental layer, and the seal
    /// layer's strength `[frames.len(), 8]` at each (`None` without a seal layer): what the
    /// labiodental layer reads and yields to (its fitting uses them).
    ///
    /// # Panics
    /// If `frames` reaches past the windows.
    pub fn sealed_codes_range(
        &self,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
    ) -> Result<(Array3<f32>, Option<ndarray::Array2<f32>>), ModelError> {
        self.sealed_codes_styles(windows, frames, &ALL_STYLES)
    }

    fn sealed_codes_styles(
        &self,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
        styles: &[usize],
    ) -> Result<(Array3<f32>, Option<ndarray::Array2<f32>>), ModelError> {
        let mut codes = self.network_codes_styles(windows, frames.clone(), styles)?;
        if let Some(gate) = &self.gate {
            gate.apply_styles(windows, frames.clone(), self.meta.window_ahead, &mut codes, some_styles(styles));
        }
        let sealed = self.seal.as_ref().map(|seal| seal.apply_styles(&mut codes, windows, frames, None, some_styles(styles)));
        Ok((codes, sealed))
    }

    /// The speech gate, when the model has one.
    pub fn gate(&self) -> Option<&super::SpeechGate> {
        self.gate.as_ref()
    }

    /// The seal layer, when the model has one.
    pub fn seal(&self) -> Option<&super::SealLayer> {
        self.seal.as_ref()
    }

    /// The labiodental layer (the lower lip to the upper incisors at /f v/), when the model has
    /// one: a [`super::SealLayer`] on the incisor edge's vector to the lower lip.
    pub fn tuck(&self) -> Option<&super::SealLayer> {
        self.tuck.as_ref()
    }

    /// The emotions, when the model has them ([`crate::emotion`]).
    pub fn emotions(&self) -> Option<&Arc<crate::emotion::EmotionLayer>> {
        self.emotions.as_ref()
    }

    /// The network's own codes for `frames`, without the speech gate or seal layer (what the ONNX graph's
    /// `code` output gives; the trainer compares its weights with these).
    ///
    /// # Panics
    /// If `frames` reaches past the windows.
    pub fn network_codes_range(&self, windows: &FrameWindows, frames: std::ops::Range<usize>) -> Result<Array3<f32>, ModelError> {
        self.network_codes_styles(windows, frames, &ALL_STYLES)
    }

    /// [`VocaModel::network_codes_range`] for the styles in `styles` (ascending indices below 8)
    /// only; the other styles' codes are zero (the ONNX runtime computes them all the same).
    fn network_codes_styles(
        &self,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
        styles: &[usize],
    ) -> Result<Array3<f32>, ModelError> {
        assert!(frames.end <= windows.len(), "frames {frames:?} past the {} windows", windows.len());
        let d = self.meta.feature_dim;
        if windows.dim() != d {
            return Err(ModelError::FeatureDim {
                path: self.name.clone(),
                encoder: self.meta.encoder.clone(),
                expected: d,
                got: windows.dim(),
            });
        }
        match &self.network {
            Network::Native(n) => {
                // in pieces, so that a long clip's intermediate buffers stay small
                let mut codes = Array3::zeros((frames.len(), NUM_STYLES, CODE_DIM));
                for start in (frames.start..frames.end).step_by(BATCH_FRAMES) {
                    let end = (start + BATCH_FRAMES).min(frames.end);
                    let part = n.codes(windows, start..end, styles);
                    let rows = start - frames.start..end - frames.start;
                    if some_styles(styles).is_none() {
                        codes.slice_mut(s![rows, .., ..]).assign(&part);
                    } else {
                        // the styles computed only: the others' zero pages stay untouched
                        for &k in styles {
                            codes.slice_mut(s![rows.clone(), k, ..]).assign(&part.slice(s![.., k, ..]));
                        }
                    }
                }
                Ok(codes)
            }
            #[cfg(feature = "tract")]
            Network::Tract(plan) => self.tract_codes(plan, windows, frames),
        }
    }

    #[cfg(feature = "tract")]
    fn tract_codes(
        &self,
        plan: &Arc<TypedRunnableModel>,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
    ) -> Result<Array3<f32>, ModelError> {
        let d = self.meta.feature_dim;
        let (first, t) = (frames.start, frames.len());
        let mut codes = Array3::zeros((t, NUM_STYLES, CODE_DIM));
        for start in (0..t).step_by(BATCH_FRAMES) {
            let count = BATCH_FRAMES.min(t - start);
            let mut feats = ndarray::Array4::<f32>::zeros((count, WINDOW, 1, d));
            for f in 0..count {
                windows.window_into_ahead(first + start + f, self.meta.window_ahead, feats.slice_mut(s![f, .., 0, ..]));
            }
            let out = plan
                .run(tvec![Tensor::from(feats).into_tvalue()])
                .map_err(|e| ModelError::Inference { path: self.name.clone(), reason: format!("{e:#}") })?;
            let view = out[0]
                .to_plain_array_view::<f32>()
                .map_err(|e| ModelError::Inference { path: self.name.clone(), reason: format!("{e:#}") })?;
            let view = view.into_shape_with_order((count, NUM_STYLES, CODE_DIM)).map_err(|e| ModelError::Inference {
                path: self.name.clone(),
                reason: format!("code output has an unexpected shape: {e}"),
            })?;
            codes.slice_mut(s![start..start + count, .., ..]).assign(&view.slice(s![..count, .., ..]));
        }
        Ok(codes)
    }

    /// Vertex offsets `[N, 3]` for one (mixed) code.
    pub fn decode_offsets(&self, code: ArrayView1<f32>) -> Array2<f32> {
        let mut out = vec![0.0; self.decoder.out_features];
        self.decoder.apply(code.as_slice().expect("contiguous code"), &mut out);
        Array2::from_shape_vec((self.meta.vertex_count, 3), out).expect("decoder size checked at load")
    }

    /// Vertex offsets `[T, N, 3]` for a clip of mixed codes `[T, 50]`.
    pub fn decode_clip(&self, codes: &Array2<f32>) -> Array3<f32> {
        let n = self.meta.vertex_count;
        let w = ndarray::ArrayView2::from_shape((n * 3, CODE_DIM), &self.decoder.weight).expect("decoder size checked at load");
        let b = ArrayView1::from(&self.decoder.bias);
        let flat = codes.dot(&w.t()) + b;
        flat.into_shape_with_order((codes.nrows(), n, 3)).expect("size is T × N·3")
    }

    /// ARKit-style expression weights for one code (empty when the model has none).
    pub fn decode_arkit(&self, code: ArrayView1<f32>) -> Array1<f32> {
        let mut out = vec![0.0; self.arkit.out_features];
        self.arkit.apply(code.as_slice().expect("contiguous code"), &mut out);
        Array1::from(out)
    }

    /// Jaw rotation (axis-angle, radians) for one code, when the model has that head.
    pub fn decode_jaw(&self, code: ArrayView1<f32>) -> Option<[f32; 3]> {
        if self.jaw.out_features != 3 {
            return None;
        }
        let mut out = [0.0; 3];
        self.jaw.apply(code.as_slice().expect("contiguous code"), &mut out);
        Some(out)
    }

    /// The decoder as `[N·3, 50]` weights and `[N·3]` bias, for baking morph targets.
    pub fn decoder(&self) -> &LinearLayer {
        &self.decoder
    }

    /// A 64-bit fingerprint of the decoder (FNV-1a over the bits of its shape, weights and
    /// bias), computed at load: curve files ([`crate::curves`]) name the decoder they need.
    pub fn decoder_fingerprint(&self) -> u64 {
        self.decoder_fingerprint
    }
}

fn fingerprint(layer: &LinearLayer) -> u64 {
    let shape = [layer.in_features as u32, layer.out_features as u32];
    crate::fingerprint(shape.into_iter().chain(layer.weight.iter().chain(&layer.bias).map(|x| x.to_bits())))
}
