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
//!     .add_plugins((DefaultPlugins, VocaPlugin::default()))
//!     .run();
//! ```
//!
//! A head talks when it has a [`TalkingHead`](talk::TalkingHead) (model and head assets) and a
//! [`VoiceLine`](talk::VoiceLine) (a bevy_kira_audio sound, and optionally its playing
//! instance): the plugin reads the sound's samples, computes features and the network for all
//! 8 styles on the [`AsyncComputeTaskPool`](bevy::tasks::AsyncComputeTaskPool), caches the clip
//! per sound and model, and drives the face from the playback position.
#![deny(unsafe_code)]
#![warn(missing_docs)]

use bevy::prelude::*;
use serde::{Deserialize, Serialize};

pub mod assets;
pub mod talk;

pub use voca;

/// The types most users touch.
pub mod prelude {
    pub use crate::assets::{HeadAsset, VocaModelAsset};
    pub use crate::talk::{
        ClipCache, FaceCode, FaceShape, SpeechClock, SpeechFailed, SpeechFinished, SpeechReady, SpeechStarted, TalkingHead, VoiceLine,
    };
    pub use crate::{SpeakingStyle, VocaPlugin, VocaSettings};
}

/// Plugin settings: which model and head to use by default.
#[derive(Resource, Reflect, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[reflect(Resource)]
pub struct VocaSettings {
    /// Default model, an asset path (`.onnx`).
    pub model: String,
    /// Default head, an asset path (`.vhead`).
    pub head: String,
    /// Longest voice line accepted, seconds.
    pub max_line_seconds: f32,
}

impl Default for VocaSettings {
    fn default() -> Self {
        VocaSettings { model: "models/voca-default.onnx".into(), head: "heads/default.vhead".into(), max_line_seconds: 600.0 }
    }
}

impl VocaSettings {
    /// Reads settings from RON text.
    pub fn from_ron(text: &str) -> Result<Self, ron::error::SpannedError> {
        ron::from_str(text)
    }
}

/// A speaking style: convex weights over the model's 8 styles. Changing it at run time needs
/// no new inference (clips keep the codes of all 8 styles).
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[reflect(Component)]
pub struct SpeakingStyle {
    /// One non-negative weight per style; normalised when used.
    pub weights: [f32; voca::NUM_STYLES],
}

impl Default for SpeakingStyle {
    fn default() -> Self {
        SpeakingStyle::one_hot(0)
    }
}

impl SpeakingStyle {
    /// Style `k` alone (clamped to the 8 styles).
    pub fn one_hot(k: usize) -> Self {
        let mut weights = [0.0; voca::NUM_STYLES];
        weights[k.min(voca::NUM_STYLES - 1)] = 1.0;
        SpeakingStyle { weights }
    }

    /// The validated convex mix, or the first style (with a warning) if the weights are invalid.
    pub fn mix(&self) -> voca::net::StyleMix {
        voca::net::StyleMix::new(&self.weights).unwrap_or_else(|e| {
            warn!("invalid speaking style {:?}: {e}; using style 0", self.weights);
            voca::net::StyleMix::default()
        })
    }
}

/// Adds bevy_voca's settings and types to an app.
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
        app.register_type::<VocaSettings>()
            .register_type::<SpeakingStyle>()
            .register_type::<talk::TalkingHead>()
            .register_type::<talk::FaceShape>()
            .register_type::<talk::VoiceLine>()
            .register_type::<talk::SpeechClock>()
            .register_type::<talk::FaceCode>()
            .init_asset::<assets::VocaModelAsset>()
            .init_asset::<assets::HeadAsset>()
            .init_asset_loader::<assets::VocaModelLoader>()
            .init_asset_loader::<assets::HeadLoader>()
            .init_resource::<talk::ClipCache>()
            .add_systems(
                Update,
                (talk::reset_lines, talk::run_lines, talk::advance_clocks, talk::sample_faces, talk::build_faces, talk::write_weights)
                    .chain(),
            );
    }
}

#[cfg(test)]
mod tests_talk;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plugin_builds_headless_and_keeps_user_settings() {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, AssetPlugin::default()));
        let custom = VocaSettings { model: "models/mine.onnx".into(), ..Default::default() };
        app.insert_resource(custom.clone());
        app.add_plugins(VocaPlugin::default());
        app.update();
        assert_eq!(app.world().resource::<VocaSettings>(), &custom);
        let e = app.world_mut().spawn(SpeakingStyle::one_hot(3)).id();
        app.update();
        assert_eq!(app.world().get::<SpeakingStyle>(e).unwrap().mix().weights()[3], 1.0);
    }

    #[test]
    fn settings_and_styles_load_from_ron() {
        let s = VocaSettings::from_ron("(model: \"m.onnx\", head: \"h.vhead\", max_line_seconds: 30.0)").unwrap();
        assert_eq!(s.max_line_seconds, 30.0);
        assert!(VocaSettings::from_ron("(model: 3)").is_err());
        let style: SpeakingStyle = ron::from_str("(weights: (0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))").unwrap();
        assert_eq!(style.mix().weights()[1], 0.5);
        // invalid weights fall back to style 0 instead of failing
        assert_eq!(SpeakingStyle { weights: [-1.0; 8] }.mix().weights()[0], 1.0);
    }
}
