//! # bevy_voca
//!
//! Audio-driven 3D face animation for Bevy, after VOCA (Cudeiro et al., CVPR 2019).
//!
//! This crate is the thin ECS layer; the algorithms live in the engine-agnostic [`voca`]
//! core (audio decoding, speech features, the network, the FLAME-format head model), which
//! is re-exported here.
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_voca::prelude::*;
//!
//! App::new()
//!     .add_plugins((DefaultPlugins, bevy_kira_audio::AudioPlugin, VocaPlugin::default()))
//!     .add_systems(Startup, |mut commands: Commands, assets: Res<AssetServer>| {
//!         let line: Handle<bevy_kira_audio::AudioSource> = assets.load(bevy_voca::embedded::DEMO_LINE);
//!         commands.spawn((TalkingHead::builtin(&assets), VoiceLine::new(line), SpeechClock { time: 0.0, running: true }));
//!     })
//!     .run();
//! ```
//!
//! A head talks when it has a [`TalkingHead`] (model and head assets; [`TalkingHead::builtin`]
//! for the embedded defaults) and a [`VoiceLine`] (a sound of bevy_kira_audio or of Bevy's own
//! audio, and optionally its playback, [`Playback`]): the plugin reads the sound's
//! samples, computes features and the network for all 8 styles on the
//! [`AsyncComputeTaskPool`](bevy::tasks::AsyncComputeTaskPool), caches the clip per sound and
//! model, and drives the face from the playback position. A [`BakedLine`] plays a bake instead
//! of inferring; a [`VoiceStream`] takes audio as it arrives. An [`ArkitFace`] drives any glTF
//! character with ARKit-named morph targets the same way; a [`VisemeFace`] a rig with viseme
//! shapes (OVR, VRM or Rhubarb names), a [`SpriteMouth`] a 2D mouth's atlas frame, a
//! [`JawBone`] a jaw joint, all through the [`MouthState`] read from the code each frame; with
//! the feature `vrm`, a `VrmFace` a VRM 1.0 avatar's expressions (`docs/characters.md`).
//!
//! ## How it fits together
//!
//! ```text
//!  components the game sets          systems, in PostUpdate (VocaSystems::…)                   what they write
//!  ─────────────────────────         ───────────────────────────────────────────────────      ──────────────────────
//!  VoiceLine / BakedLine ─┐   Lines:  reset_lines, run_lines ──► inference task (ClipCache) ─┐
//!  VoiceStream ───────────┤           reset_streams, run_streams ──► stream step task ───────┤► LineState
//!  TalkingHead/ArkitFace ─┤           describe_* ──► Speaker (model, what bakes must fit)    │
//!  SpeechClock ◄──────────┴─────────  advance_clocks (sound position or game time) ◄─────────┘
//!  SpeakingStyle ─────────────Sample: sample_faces (clip at the clock, style, blend) ─────────► FaceCode
//!  IdleLife, ProsodyLife ─────        idle_life (blinks, saccades, head motion, the voice's nods) ► IdleState
//!  FaceShape ─────────────────Write:  build_faces (meshes shared per model × head, 5 joints) ─► FaceBuilt, FaceJoints
//!                                     write_weights ─────────────────────────────────────────► MorphWeights
//!                                     bind_arkit, write_arkit (by morph-target name) ────────► character's MorphWeights
//!  HeadPose ──────────────────        apply_pose (global, neck, jaw, gaze) ──────────────────► joint Transforms
//! ```
//!
//! Modules depend one way: `line` (voice lines, baked lines, streams, clocks, events, the clip
//! cache and inference) knows no face; `face` (talking heads' meshes, weights, pose, idle life)
//! and `arkit` (ARKit characters) build on it; `assets`, `style`, `settings`, `schedule` and
//! `error` are leaves. Every failure is a [`SpeechError`], sent in [`SpeechFailed`]; the face
//! stays neutral and the game goes on.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use bevy::prelude::*;

mod arkit;
mod assets;
#[cfg(feature = "embedded-assets")]
pub mod embedded;
mod emotion;
mod error;
mod face;
#[cfg(feature = "inspector")]
mod inspector;
mod line;
mod mouth;
mod schedule;
mod settings;
mod style;
#[cfg(feature = "vrm")]
mod vrm;

#[cfg(test)]
mod tests;

/// The README's code, compiled as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

pub use arkit::{ArkitBinding, ArkitFace, ArkitMapping};
pub use assets::{BakedClip, HeadAsset, VocaModelAsset};
pub use emotion::{EMOTION_BLEND_SECONDS, Emotion, EmotionKind, EmotionMix};
pub use error::{AssetLabel, AssetRole, BakeMisfit, SpeechError};
pub use face::{FaceBuilt, FaceJoints, FaceShape, HeadPose, IdleLife, MAX_GAZE_RADIANS, ProsodyLife, TalkingHead};
#[cfg(feature = "inspector")]
pub use inspector::{Inspected, VocaInspectorPlugin};
pub use line::{
    BLEND_SECONDS, BakedLine, ClipCache, FaceCode, LineSound, LineState, Playback, STOP_BLEND_SECONDS, STYLE_BLEND_SECONDS, SpeechClock,
    SpeechFailed, SpeechFinished, SpeechReady, SpeechStarted, Unseen, VoiceLine, VoiceStream,
};
#[cfg(feature = "kira")]
pub use line::{PlayPushed, PushedAudio, PushedOutput, PushedPlayback, PushedSoundData, STOP_FADE_S};
pub use mouth::{CharacterJoints, JawBone, MouthState, SpriteMouth, VisemeBinding, VisemeFace, VisemeSet};
pub use schedule::VocaSystems;
pub use settings::VocaSettings;
pub use style::{SpeakingStyle, StyleFromPreset, StylePreset};
pub use voca;
pub use voca::stream::StreamOptions;
#[cfg(feature = "vrm")]
pub use vrm::{VRM_LABEL, VrmAsset, VrmBinding, VrmFace, VrmLoadError};

/// The types most users touch.
pub mod prelude {
    pub use crate::{
        ArkitBinding, ArkitFace, ArkitMapping, BakedClip, BakedLine, CharacterJoints, Emotion, EmotionKind, FaceCode, FaceShape, HeadAsset,
        HeadPose, IdleLife, JawBone, LineSound, LineState, MouthState, Playback, ProsodyLife, SpeakingStyle, SpeechClock, SpeechError,
        SpeechFailed, SpeechFinished, SpeechReady, SpeechStarted, SpriteMouth, StreamOptions, StyleFromPreset, StylePreset, TalkingHead,
        VisemeBinding, VisemeFace, VisemeSet, VocaModelAsset, VocaPlugin, VocaSettings, VocaSystems, VoiceLine, VoiceStream,
    };
    #[cfg(feature = "inspector")]
    pub use crate::{Inspected, VocaInspectorPlugin};
    #[cfg(feature = "vrm")]
    pub use crate::{VrmAsset, VrmBinding, VrmFace};
}

/// Adds bevy_voca to an app: its assets and loaders, and the line, face and ARKit systems in
/// the [`VocaSystems`] phases.
#[derive(Default)]
pub struct VocaPlugin {
    /// Settings inserted as a resource (unless the app already has one).
    pub settings: VocaSettings,
}

impl Plugin for VocaPlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<VocaSettings>() {
            app.insert_resource(self.settings.clone());
        }
        schedule::configure(app);
        assets::plugin(app);
        #[cfg(feature = "embedded-assets")]
        embedded::plugin(app);
        style::plugin(app);
        line::plugin(app);
        face::plugin(app);
        arkit::plugin(app);
        mouth::plugin(app);
        #[cfg(feature = "vrm")]
        vrm::plugin(app);
    }

    fn finish(&self, app: &mut App) {
        #[cfg(feature = "vrm")]
        vrm::finish(app);
        let _ = app;
    }
}
