//! Why a voice line, a face or one of bevy_voca's assets could not be used.
//!
//! Every failure is one [`SpeechError`]: it wraps the core's audio, feature, model, head and
//! stream errors, names the asset a load failure is about, and says how a baked line does not
//! fit its head. It travels shared ([`Arc`]) in [`crate::SpeechFailed`], in a line's state, in
//! the clip cache, and as the error of the asset loaders.

use std::fmt;
use std::sync::Arc;

use bevy::asset::{AssetLoadError, AssetPath};
use thiserror::Error;

/// Why a line, a face or an asset could not be used. The face stays neutral and the game goes on.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SpeechError {
    /// An asset could not be loaded (a missing file, bad data).
    #[error("{role} {path} could not be loaded{}", cause(.source))]
    NotLoaded {
        /// Which of the head's assets.
        role: AssetRole,
        /// Its path.
        path: AssetLabel,
        /// Bevy's reason, when the asset server gave one.
        source: Option<Arc<AssetLoadError>>,
    },
    /// An asset a line was made from was removed while the line was in use
    /// (`Assets::remove`); a changed asset restarts the line instead.
    #[error("{role} {path} was removed while in use")]
    Removed {
        /// Which of the head's assets.
        role: AssetRole,
        /// Its path.
        path: AssetLabel,
    },
    /// The line needs inference but the head has no model.
    #[error("the head has no model and the line no BakedLine")]
    NoModel,
    /// A [`crate::VoiceStream`] runs the model, and the head has none.
    #[error("a voice stream needs the head's model")]
    StreamNeedsModel,
    /// A [`crate::BakedLine`] made from `Handle::default()`.
    #[error("the BakedLine names no baked clip")]
    NoBakedClip,
    /// The model does not fit the head (it moves another number of vertices).
    #[error(transparent)]
    Export(#[from] voca::export::ExportError),
    /// A baked line that this face cannot play.
    #[error("{} {path} {misfit}", misfit.noun())]
    BakedLine {
        /// The bake's path.
        path: AssetLabel,
        /// How it does not fit.
        misfit: Box<BakeMisfit>,
    },
    /// Reading a voice line's samples failed.
    #[error(transparent)]
    Audio(#[from] voca::audio::AudioError),
    /// The speech encoder failed.
    #[error(transparent)]
    Features(#[from] voca::features::FeatureError),
    /// The model could not be loaded or run.
    #[error(transparent)]
    Model(#[from] voca::net::ModelError),
    /// The head could not be loaded or shaped.
    #[error(transparent)]
    Head(#[from] voca::head::HeadError),
    /// A streamed line refused its options or samples.
    #[error("voice stream: {0}")]
    Stream(#[from] voca::stream::StreamError),
    /// A `.glb` bake or `.vcurve` file is not a bake this library can read.
    #[error(transparent)]
    Bake(#[from] voca::baked::BakeReadError),
    /// A style preset (`.style.ron`) or ARKit mapping (`.arkit.ron`) that the core's reader
    /// refused: not text, not the file's RON, or weights that are not a convex mix.
    #[error(transparent)]
    Preset(#[from] voca::presets::PresetError),
    /// Reading an asset's bytes failed.
    #[error("reading {path}: {source}")]
    Io {
        /// Asset path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A thread panicked while holding the speech-encoder cache.
    #[error("the speech encoder cache was poisoned by a panic")]
    EncoderCachePoisoned,
}

fn cause(source: &Option<Arc<AssetLoadError>>) -> String {
    source.as_ref().map_or_else(String::new, |e| format!(": {e}"))
}

/// Which of a head's assets a [`SpeechError::NotLoaded`] is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum AssetRole {
    /// The network (`.onnx`).
    Model,
    /// The head (`.vhead`).
    Head,
    /// The voice line's sound.
    Sound,
    /// A baked line (`.glb` or `.vcurve`).
    BakedLine,
}

impl fmt::Display for AssetRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AssetRole::Model => "model",
            AssetRole::Head => "head",
            AssetRole::Sound => "voice line",
            AssetRole::BakedLine => "baked line",
        })
    }
}

/// An asset's path for messages (an asset added in code has none).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct AssetLabel(pub Option<AssetPath<'static>>);

impl fmt::Display for AssetLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.0 {
            Some(p) => write!(f, "`{p}`"),
            None => f.write_str("(added in code)"),
        }
    }
}

/// How a baked line does not fit the face that is to play it.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum BakeMisfit {
    /// A code bake whose target count is not the model's code size.
    CodeTargets {
        /// Targets found.
        found: usize,
    },
    /// A bake of ARKit shapes given to a [`crate::TalkingHead`].
    ArkitOnTalkingHead {
        /// Shapes the bake carries.
        shapes: usize,
    },
    /// A code curve file given to a [`crate::TalkingHead`] without a model.
    CurvesNeedModel,
    /// A bake made on a head of another topology.
    Vertices {
        /// Vertices the bake moves.
        baked: usize,
        /// The head it was baked on.
        baked_head: String,
        /// The head that is to play it.
        head: String,
        /// Vertices that head has.
        head_vertices: usize,
    },
    /// A `.glb` bake whose targets are not the head's model's decoder.
    NotThisModel {
        /// The head's model.
        model: AssetLabel,
    },
    /// A bake of code targets given to an [`crate::ArkitFace`] without a model.
    CodesOnArkitFace,
    /// Code curves whose model (the decoder that plays them) failed to load.
    CurvesModelNotLoaded {
        /// The model.
        model: AssetLabel,
    },
    /// Code curves baked with another model's decoder.
    CurvesOtherModel {
        /// Fingerprint of the decoder the curves were baked with.
        baked: u64,
        /// The head's model.
        model: AssetLabel,
        /// Fingerprint of its decoder.
        decoder: u64,
    },
}

impl BakeMisfit {
    fn noun(&self) -> &'static str {
        match self {
            BakeMisfit::CurvesNeedModel | BakeMisfit::CurvesModelNotLoaded { .. } | BakeMisfit::CurvesOtherModel { .. } => "curve file",
            _ => "baked line",
        }
    }
}

impl fmt::Display for BakeMisfit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BakeMisfit::CodeTargets { found } => write!(f, "has {found} code targets, not the model's {}", voca::CODE_DIM),
            BakeMisfit::ArkitOnTalkingHead { shapes } => write!(
                f,
                "carries {shapes} ARKit shapes; a TalkingHead plays bakes of the model's code targets \
                 (`voca bake` without `--targets arkit`)"
            ),
            BakeMisfit::CurvesNeedModel => f.write_str(
                "carries no morph targets: a TalkingHead plays it through its model's decoder \
                 (set `model`; no inference runs), or bake the line to .glb",
            ),
            BakeMisfit::Vertices { baked, baked_head, head, head_vertices } => {
                write!(f, "moves {baked} vertices (baked on head `{baked_head}`) but head `{head}` has {head_vertices}")
            }
            BakeMisfit::NotThisModel { model } => {
                write!(f, "was not baked with model {model}: its targets are not the model's decoder")
            }
            BakeMisfit::CodesOnArkitFace => {
                f.write_str("carries the model's code targets; an ArkitFace plays bakes made with `--targets arkit` (or needs its model)")
            }
            BakeMisfit::CurvesModelNotLoaded { model } => {
                write!(f, "plays through the model's decoder, but model {model} could not be loaded")
            }
            BakeMisfit::CurvesOtherModel { baked, model, decoder } => {
                write!(f, "was baked with another model (decoder {baked:016x}), not {model} ({decoder:016x})")
            }
        }
    }
}
