//! The components of a head in the model's topology: what a game spawns ([`TalkingHead`],
//! [`FaceShape`]) and what the plugin records of the face it built ([`FaceBuilt`]).

use bevy::prelude::*;

use crate::assets::{HeadAsset, VocaModelAsset};
use crate::line::{FaceCode, Speaker, SpeechClock};
use crate::style::SpeakingStyle;

use super::pose::HeadPose;

/// A head that talks: which model and head to use. Spawning it alone is enough; the other
/// components are filled in.
///
/// [`TalkingHead::builtin`] is the shipped model and head (the `embedded-assets` feature). A
/// head that speaks only baked `.glb` lines ([`crate::BakedLine`]) needs no model
/// ([`TalkingHead::without_model`]): its face is built from the bake's own morph targets.
/// Curve files need the model for its decoder.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(SpeakingStyle, FaceShape, SpeechClock, FaceCode, HeadPose, Speaker, Transform, Visibility)]
pub struct TalkingHead {
    /// The network (`None`: a head that speaks only baked lines).
    pub model: Option<Handle<VocaModelAsset>>,
    /// The head (must be in the model's topology).
    pub head: Handle<HeadAsset>,
}

impl TalkingHead {
    /// A head whose lines run through `model`.
    pub fn new(model: Handle<VocaModelAsset>, head: Handle<HeadAsset>) -> Self {
        TalkingHead { model: Some(model), head }
    }

    /// The built-in default model and head ([`crate::embedded`]): no asset file needed.
    #[cfg(feature = "embedded-assets")]
    pub fn builtin(assets: &AssetServer) -> Self {
        TalkingHead::new(assets.load(crate::embedded::MODEL), assets.load(crate::embedded::HEAD))
    }

    /// A head with no model, for baked lines only.
    pub fn without_model(head: Handle<HeadAsset>) -> Self {
        TalkingHead { model: None, head }
    }
}

/// Identity coefficients of the head's shape basis (missing ones are zero).
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct FaceShape {
    /// One coefficient per identity component.
    pub coefficients: Vec<f32>,
}

/// Marks a head whose face meshes have been built (or could not be: then it has no parts and
/// the head stays without a face). Removed and rebuilt when the model, head or bake changes.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(opaque, Component, Debug, Default)]
pub struct FaceBuilt {
    /// Morph targets per mesh: 50 code columns, the decoder bias, identity shapes, blinks, the
    /// brow raise.
    pub(crate) targets: usize,
    /// Identity components that are morph targets.
    pub(crate) identity: usize,
    /// Index of the left-eye blink target (the right eye's follows), if the head has them.
    pub(crate) blink: Option<usize>,
    /// Index of the brow-raise target, if the head has its ARKit brow shapes.
    pub(crate) brow: Option<usize>,
    /// Index of the first of the seven emotion targets (the faces the model's emotions hold, in
    /// [`crate::EmotionKind::ALL`] order without neutral), if the model has emotions.
    pub(crate) emotion: Option<usize>,
    /// Where the face's code targets came from (`None`: no face could be built).
    pub(crate) source: Option<FaceSource>,
    /// The face's mesh entities.
    pub(crate) parts: Vec<Entity>,
}

impl FaceBuilt {
    /// The face's mesh entities, one per part (skin, eyes, teeth…); empty when no face could
    /// be built, or in an app without a renderer.
    pub fn parts(&self) -> &[Entity] {
        &self.parts
    }

    /// Morph targets on each of the face's meshes (0 when no face could be built).
    pub fn target_count(&self) -> usize {
        self.targets
    }

    /// Identity components the face carries as morph targets (the first ones of the head's
    /// shape basis: Bevy's morph-target budget per mesh may not hold them all); the
    /// [`FaceShape`] coefficients beyond them have no effect.
    pub fn identity_count(&self) -> usize {
        self.identity
    }
}

/// Where a face's 50 code targets and bias come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum FaceSource {
    /// The model's decoder.
    Model(AssetId<VocaModelAsset>),
    /// The morph targets of a baked line (by [`crate::BakedClip::fingerprint`]), for a head
    /// without a model.
    Baked(u64),
    /// No decoder could be had (no model, and the baked line is broken or does not fit): the
    /// head's neutral face, rebuilt once a baked line that fits arrives.
    Neutral,
}
