//! Hot reload of what lines are made from: a model or a bake that changed (a reload from
//! disk, `Assets::get_mut`) drops its cached clips and restarts the lines that used it.

use bevy::prelude::*;

use super::cache::ClipCache;
use super::components::{BakedLine, LineState, Speaker};
use crate::assets::{BakedClip, VocaModelAsset};

/// The asset of a `Modified` event.
pub(crate) fn modified<A: Asset>(e: &AssetEvent<A>) -> Option<AssetId<A>> {
    match e {
        AssetEvent::Modified { id } => Some(*id),
        _ => None,
    }
}

/// Drops the clips of changed models and bakes, and restarts the lines that used them.
pub(crate) fn reload_lines(
    mut commands: Commands,
    mut model_events: MessageReader<AssetEvent<VocaModelAsset>>,
    mut baked_events: MessageReader<AssetEvent<BakedClip>>,
    mut cache: ResMut<ClipCache>,
    heads: Query<(Entity, &Speaker, Option<&BakedLine>), With<LineState>>,
) {
    let models: Vec<AssetId<VocaModelAsset>> = model_events.read().filter_map(modified).collect();
    let bakes: Vec<AssetId<BakedClip>> = baked_events.read().filter_map(modified).collect();
    if models.is_empty() && bakes.is_empty() {
        return;
    }
    for m in &models {
        cache.ready.retain(|k, _| k.1 != *m);
        cache.pending.retain(|k, _| k.1 != *m);
    }
    for b in &bakes {
        cache.baked.remove(b);
    }
    for (entity, speaker, baked) in &heads {
        let model_changed = speaker.model.as_ref().is_some_and(|m| models.contains(&m.id()));
        let bake_changed = baked.is_some_and(|b| bakes.contains(&b.0.id()));
        if model_changed || bake_changed {
            commands.entity(entity).insert(LineState::default());
        }
    }
}
