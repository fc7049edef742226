//! ARKit mappings: names of a character's morph targets for ARKit shapes that it spells
//! differently, loaded from `.arkit.ron` files.

use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, LoadContext};
use bevy::prelude::*;
use serde::{Deserialize, Serialize};

use crate::assets::read_ron;
use crate::error::SpeechError;

/// Names of a character's morph targets for ARKit shapes that it spells differently, loaded from
/// an `.arkit.ron` file (read by [`voca::presets::ArkitMapping::from_ron`]):
/// `(names: {"jawOpen": "Mouth_Open", "mouthClose": "Lips_Together"})`.
/// Shapes not listed are matched by their ARKit name (ignoring case).
#[derive(Asset, TypePath, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArkitMapping {
    /// ARKit name → the character's morph-target name.
    #[serde(default)]
    pub names: std::collections::BTreeMap<String, String>,
}

/// Loads [`ArkitMapping`] from `.arkit.ron` files.
#[derive(Default, TypePath)]
pub(crate) struct ArkitMappingLoader;

impl AssetLoader for ArkitMappingLoader {
    type Asset = ArkitMapping;
    type Settings = ();
    type Error = SpeechError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<ArkitMapping, SpeechError> {
        let mapping = read_ron(reader, ctx, voca::presets::ArkitMapping::from_ron).await?;
        Ok(ArkitMapping { names: mapping.names })
    }

    fn extensions(&self) -> &[&str] {
        &["arkit.ron", "visemes.ron"]
    }
}

/// Resolves a character's morph-target names to ARKit outputs: through `mapping` first, then
/// by ARKit name ignoring case.
pub(crate) fn resolve(target_names: &[String], arkit_names: &[String], mapping: Option<&ArkitMapping>) -> Vec<Option<usize>> {
    target_names
        .iter()
        .map(|t| {
            let via_map = mapping.and_then(|m| m.names.iter().find(|(_, v)| *v == t).map(|(k, _)| k.as_str()));
            let name = via_map.unwrap_or(t.as_str());
            arkit_names.iter().position(|a| a.eq_ignore_ascii_case(name))
        })
        .collect()
}
