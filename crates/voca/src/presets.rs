//! The project's small text files, in RON: speaking-style presets (`.style.ron`) and ARKit
//! mappings (`.arkit.ron`). Each has one reader here, with its checks, so every engine (the
//! Bevy plugin's asset loaders, the `voca` command) reads them the same way.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::NUM_STYLES;
use crate::net::{StyleError, StyleMix};

/// Why a preset or mapping file could not be read.
#[derive(Debug, Error)]
pub enum PresetError {
    /// The file is not UTF-8 text.
    #[error("{path}: not UTF-8 text")]
    NotText {
        /// The file.
        path: String,
    },
    /// The text does not parse as the file's RON.
    #[error("{path}: {source}")]
    Ron {
        /// The file.
        path: String,
        /// Why, with the line and column.
        source: Box<ron::error::SpannedError>,
    },
    /// A style preset's weights are not a convex mix.
    #[error("{path}: {source}")]
    Style {
        /// The file.
        path: String,
        /// Why.
        source: StyleError,
    },
}

/// A named speaking-style preset (`.style.ron`):
/// `(name: "calm", weights: (0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0))`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StylePreset {
    /// Display name.
    pub name: String,
    /// Weights over the model's 8 styles (non-negative, not all zero; normalised when used).
    pub weights: [f32; NUM_STYLES],
}

impl StylePreset {
    /// Reads a `.style.ron` file; `path` names it in errors. The weights must make a convex mix.
    pub fn from_ron(bytes: &[u8], path: &str) -> Result<StylePreset, PresetError> {
        let preset: StylePreset = parse(bytes, path)?;
        StyleMix::new(&preset.weights).map_err(|source| PresetError::Style { path: path.to_string(), source })?;
        Ok(preset)
    }

    /// The preset's convex mix.
    pub fn mix(&self) -> Result<StyleMix, StyleError> {
        StyleMix::new(&self.weights)
    }
}

/// Names of a character's morph targets for ARKit shapes that it spells differently
/// (`.arkit.ron`): `(names: {"jawOpen": "Mouth_Open", "mouthClose": "Lips_Together"})`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArkitMapping {
    /// ARKit name → the character's morph-target name.
    #[serde(default)]
    pub names: BTreeMap<String, String>,
}

impl ArkitMapping {
    /// Reads an `.arkit.ron` file; `path` names it in errors.
    pub fn from_ron(bytes: &[u8], path: &str) -> Result<ArkitMapping, PresetError> {
        parse(bytes, path)
    }
}

/// Parses RON text into `T` (ron's own limit on nesting depth keeps deep input off the stack).
fn parse<T: serde::de::DeserializeOwned>(bytes: &[u8], path: &str) -> Result<T, PresetError> {
    let text = std::str::from_utf8(bytes).map_err(|_| PresetError::NotText { path: path.to_string() })?;
    ron::from_str(text).map_err(|source| PresetError::Ron { path: path.to_string(), source: Box::new(source) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preset_reads_and_its_weights_are_checked() {
        let p = StylePreset::from_ron(b"(name: \"calm\", weights: (0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0))", "calm.style.ron").unwrap();
        assert_eq!(p.name, "calm");
        assert_eq!(p.mix().unwrap().weights()[3], 0.5);
        let e = StylePreset::from_ron(b"(name: \"x\", weights: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))", "x.style.ron").unwrap_err();
        assert_eq!(e.to_string(), "x.style.ron: style weights sum to zero");
        let e = StylePreset::from_ron(b"(name: \"x\", weights: (1.0, 2.0))", "short.style.ron").unwrap_err();
        assert!(matches!(e, PresetError::Ron { .. }) && e.to_string().starts_with("short.style.ron: 1:"), "{e}");
        let e = StylePreset::from_ron(b"(name: \"\xff\")", "bin.style.ron").unwrap_err();
        assert_eq!(e.to_string(), "bin.style.ron: not UTF-8 text");
    }

    #[test]
    fn a_mapping_reads_and_deep_nesting_is_an_error_not_a_stack_overflow() {
        let m = ArkitMapping::from_ron(br#"(names: {"jawOpen": "Mouth_Open"})"#, "a.arkit.ron").unwrap();
        assert_eq!(m.names["jawOpen"], "Mouth_Open");
        assert_eq!(ArkitMapping::from_ron(b"()", "empty.arkit.ron").unwrap(), ArkitMapping::default());
        let deep = format!("(names: {}{})", "[".repeat(100_000), "]".repeat(100_000));
        assert!(ArkitMapping::from_ron(deep.as_bytes(), "deep.arkit.ron").is_err());
        let deep = format!("{}{}", "(".repeat(100_000), ")".repeat(100_000));
        assert!(StylePreset::from_ron(deep.as_bytes(), "deep.style.ron").is_err());
    }
}
