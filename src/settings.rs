//! The plugin's settings.

use bevy::prelude::*;
use serde::{Deserialize, Serialize};

/// Plugin settings, a resource (insert your own before adding [`crate::VocaPlugin`], or set
/// [`crate::VocaPlugin::settings`]).
#[derive(Resource, Reflect, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[reflect(Resource)]
#[serde(default)]
pub struct VocaSettings {
    /// Longest voice line accepted for inference, seconds; a longer one fails with
    /// [`voca::audio::AudioError`] instead of tying up a core.
    pub max_line_seconds: f32,
}

impl Default for VocaSettings {
    fn default() -> Self {
        VocaSettings { max_line_seconds: 600.0 }
    }
}

impl VocaSettings {
    /// Reads settings from RON text: `(max_line_seconds: 30.0)`.
    pub fn from_ron(text: &str) -> Result<Self, ron::error::SpannedError> {
        ron::from_str(text)
    }
}
