//! The clip cache: inferred clips per (sound, model), shared by every head speaking the same
//! line, the inference tasks still running, and the speech encoders they share.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bevy::asset::UntypedAssetId;
use bevy::prelude::*;
use bevy::tasks::Task;
use voca::anim::CodeClip;
use voca::audio::AudioOptions;
use voca::features::{SpeechEncoder, encoder_by_name};
use voca::net::FrameWindows;

use super::components::LineClip;
use super::sound::SoundSamples;
use crate::assets::{BakedClip, VocaModelAsset};
use crate::error::SpeechError;

/// A clip's key: the sound and the model that runs it.
pub(crate) type ClipKey = (UntypedAssetId, AssetId<VocaModelAsset>);

/// The speech encoders loaded so far, by name, shared by the inference tasks.
pub(crate) type EncoderCache = Arc<Mutex<HashMap<String, Arc<dyn SpeechEncoder>>>>;

/// Computed clips per (sound, model), shared by every head speaking the same line, and the
/// inference tasks still running. Entries of a model or bake are dropped when it changes.
#[derive(Resource, Default)]
pub struct ClipCache {
    pub(crate) ready: HashMap<ClipKey, Result<Arc<CodeClip>, Arc<SpeechError>>>,
    pub(crate) pending: HashMap<ClipKey, Task<Result<CodeClip, SpeechError>>>,
    /// Baked lines as played, per baked clip.
    pub(crate) baked: HashMap<AssetId<BakedClip>, LineClip>,
    pub(crate) encoders: EncoderCache,
}

impl ClipCache {
    /// Number of clips computed (or failed).
    pub fn len(&self) -> usize {
        self.ready.len()
    }

    /// Whether nothing has been computed.
    pub fn is_empty(&self) -> bool {
        self.ready.is_empty()
    }

    /// Number of inference tasks running.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

/// The encoder called `name`, loaded once (on the task that first needs it) and shared after.
pub(crate) fn cached_encoder(encoders: &EncoderCache, name: &str) -> Result<Arc<dyn SpeechEncoder>, SpeechError> {
    let cached = encoders.lock().map_err(|_| SpeechError::EncoderCachePoisoned)?.get(name).cloned();
    if let Some(e) = cached {
        return Ok(e);
    }
    let e: Arc<dyn SpeechEncoder> = Arc::from(load_encoder(name)?);
    encoders.lock().map_err(|_| SpeechError::EncoderCachePoisoned)?.insert(name.to_string(), e.clone());
    Ok(e)
}

/// The encoder called `name`: with the `embedded-assets` feature, the built-in Whisper tiny.en
/// unless `$VOCA_WHISPER_ONNX` names another file; else as the core finds it.
fn load_encoder(name: &str) -> Result<Box<dyn SpeechEncoder>, SpeechError> {
    #[cfg(feature = "embedded-assets")]
    if name == voca::features::WHISPER_TINY_EN && std::env::var_os("VOCA_WHISPER_ONNX").is_none() {
        let bytes = voca_assets::whisper_tiny_en();
        return Ok(Box::new(voca::features::WhisperEncoder::from_bytes(&bytes, "the built-in whisper-tiny.en encoder")?));
    }
    Ok(encoder_by_name(name)?)
}

/// A line's codes for all 8 styles and its prosody: decoded, encoded by the model's speech
/// encoder, run through the network, its pitch and energy analysed (on a task; the copy and
/// the conversion happen here too).
pub(crate) fn compute_clip(
    sound: SoundSamples,
    max_seconds: f32,
    model: Arc<voca::net::VocaModel>,
    encoders: EncoderCache,
) -> Result<CodeClip, SpeechError> {
    let opts = AudioOptions { max_seconds, ..Default::default() };
    let clip = sound.decode(&opts)?;
    let encoder = cached_encoder(&encoders, &model.meta().encoder)?;
    let features = encoder.encode(&clip)?;
    let windows = FrameWindows::from_features(&features);
    let codes = model.codes(&windows)?;
    let prosody = voca::prosody::analyse(&clip, &voca::prosody::ProsodyConfig::default());
    Ok(CodeClip::new(codes, clip.duration()).with_prosody(prosody))
}
