//! Audio to codes: a speech encoder and a model that agree on their features.

use thiserror::Error;

use crate::anim::CodeClip;
use crate::audio::AudioClip;
use crate::features::{FeatureError, SpeechEncoder, encoder_by_name};
use crate::net::{FrameWindows, ModelError, StyleMix, VocaModel};

/// Errors of inference on a clip.
#[derive(Debug, Error)]
pub enum PipelineError {
    /// Feature extraction failed.
    #[error(transparent)]
    Features(#[from] FeatureError),
    /// The network failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The encoder is not the one the model was trained on.
    #[error("model was trained on `{model}` features ({model_dim}-d) but the encoder is `{encoder}` ({encoder_dim}-d)")]
    Mismatch {
        /// Encoder the model names.
        model: String,
        /// Its dimension.
        model_dim: usize,
        /// Encoder given.
        encoder: String,
        /// Its dimension.
        encoder_dim: usize,
    },
}

/// A speech encoder and a VOCA model.
#[derive(Debug)]
pub struct Pipeline {
    /// The encoder.
    pub encoder: Box<dyn SpeechEncoder>,
    /// The model.
    pub model: VocaModel,
}

impl Pipeline {
    /// Pairs an encoder with a model, checking that the model was trained on its features.
    pub fn new(encoder: Box<dyn SpeechEncoder>, model: VocaModel) -> Result<Self, PipelineError> {
        let m = model.meta();
        if encoder.name() != m.encoder || encoder.dim() != m.feature_dim {
            return Err(PipelineError::Mismatch {
                model: m.encoder.clone(),
                model_dim: m.feature_dim,
                encoder: encoder.name().into(),
                encoder_dim: encoder.dim(),
            });
        }
        Ok(Pipeline { encoder, model })
    }

    /// The model with the encoder its file names.
    pub fn for_model(model: VocaModel) -> Result<Self, PipelineError> {
        let encoder = encoder_by_name(&model.meta().encoder)?;
        Self::new(encoder, model)
    }

    /// Features, windows and the network for all 8 styles.
    pub fn run(&self, clip: &AudioClip) -> Result<CodeClip, PipelineError> {
        let codes = self.model.codes(&self.windows(clip)?)?;
        Ok(CodeClip::new(codes, clip.duration()))
    }

    /// [`Pipeline::run`] for one style mix: the network runs for the styles the mix weighs only,
    /// and the clip's other styles are the neutral face ([`VocaModel::codes_for_style`]). What a
    /// bake of one style needs, at a fraction of the cost; a clip whose style changes as it plays
    /// needs [`Pipeline::run`].
    pub fn run_style(&self, clip: &AudioClip, style: &StyleMix) -> Result<CodeClip, PipelineError> {
        let codes = self.model.codes_for_style(&self.windows(clip)?, style)?;
        Ok(CodeClip::new(codes, clip.duration()))
    }

    /// The clip's features as the network's windows.
    fn windows(&self, clip: &AudioClip) -> Result<FrameWindows, PipelineError> {
        Ok(FrameWindows::from_features(&self.encoder.encode(clip)?))
    }
}
