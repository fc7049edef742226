//! Speaking styles: convex weights over the model's 8 styles, set directly or from a preset
//! asset (`.style.ron`).

use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, LoadContext};
use bevy::prelude::*;
use serde::{Deserialize, Serialize};

use crate::assets::read_ron;
use crate::error::SpeechError;
use crate::schedule::VocaSystems;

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

/// A named speaking-style preset, loaded from a `.style.ron` file (read and checked by
/// [`voca::presets::StylePreset::from_ron`]):
/// `(name: "calm", weights: (0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0))`.
#[derive(Asset, TypePath, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StylePreset {
    /// Display name.
    pub name: String,
    /// Weights over the model's 8 styles (normalised when used).
    pub weights: [f32; voca::NUM_STYLES],
}

/// Loads [`StylePreset`] from `.style.ron` files.
#[derive(Default, TypePath)]
pub(crate) struct StylePresetLoader;

impl AssetLoader for StylePresetLoader {
    type Asset = StylePreset;
    type Settings = ();
    type Error = SpeechError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<StylePreset, SpeechError> {
        let preset = read_ron(reader, ctx, voca::presets::StylePreset::from_ron).await?;
        Ok(StylePreset { name: preset.name, weights: preset.weights })
    }

    fn extensions(&self) -> &[&str] {
        &["style.ron"]
    }
}

/// Sets a head's [`SpeakingStyle`] from a preset asset once it has loaded (and again whenever
/// the handle changes).
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct StyleFromPreset(pub Handle<StylePreset>);

fn apply_style_presets(presets: Res<Assets<StylePreset>>, mut heads: Query<(&StyleFromPreset, &mut SpeakingStyle)>) {
    for (preset, mut style) in &mut heads {
        if let Some(p) = presets.get(&preset.0)
            && style.weights != p.weights
        {
            style.weights = p.weights;
        }
    }
}

/// Style presets: the asset, its loader, and the system that applies them before lines are sampled.
pub(crate) fn plugin(app: &mut App) {
    app.init_asset::<StylePreset>()
        .init_asset_loader::<StylePresetLoader>()
        .add_systems(PostUpdate, apply_style_presets.in_set(VocaSystems::Lines));
}
