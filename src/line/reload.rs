//! What lines are made from, changed or gone: a model or a bake that changed (a reload from
//! disk, `Assets::get_mut`) drops its cached clips and restarts the lines that used it (a
//! stream goes on with the new model: its audio so far is not kept). One
//! removed while in use (`Assets::remove`) drops its clips and fails the lines that still need
//! it (waiting for it, or a stream still running on the model); a line that is ready keeps its
//! motion and plays on. A sound that is gone (its last handle dropped, or removed) drops its
//! clips, so a game that speaks a new generated line every minute does not keep every clip it
//! ever computed.

use bevy::ecs::message::MessageCursor;
use bevy::prelude::*;

use super::cache::ClipCache;
use super::components::VoiceLine;
use super::components::{BakedLine, LineState, Speaker};
use super::events::fail_line;
use super::stream::StreamRun;
use crate::assets::{BakedClip, VocaModelAsset, label};
use crate::error::{AssetRole, SpeechError};

/// The asset of a `Modified` event.
pub(crate) fn modified<A: Asset>(e: &AssetEvent<A>) -> Option<AssetId<A>> {
    match e {
        AssetEvent::Modified { id } => Some(*id),
        _ => None,
    }
}

/// The asset of a `Removed` event (removed by hand, or its last handle dropped).
pub(crate) fn removed<A: Asset>(e: &AssetEvent<A>) -> Option<AssetId<A>> {
    match e {
        AssetEvent::Removed { id } => Some(*id),
        _ => None,
    }
}

/// Splits asset events into the changed and the removed assets.
pub(crate) fn changed_and_removed<A: Asset>(events: &mut MessageReader<AssetEvent<A>>) -> (Vec<AssetId<A>>, Vec<AssetId<A>>) {
    let events: Vec<AssetEvent<A>> = events.read().cloned().collect();
    (events.iter().filter_map(modified).collect(), events.iter().filter_map(removed).collect())
}

/// Drops the clips of changed and removed models and bakes; restarts the lines that used a
/// changed one and fails the lines that still need a removed one.
pub(crate) fn reload_lines(
    mut commands: Commands,
    mut model_events: MessageReader<AssetEvent<VocaModelAsset>>,
    mut baked_events: MessageReader<AssetEvent<BakedClip>>,
    mut cache: ResMut<ClipCache>,
    mut heads: Query<(Entity, &Speaker, Option<&BakedLine>, Option<&StreamRun>, &mut LineState)>,
) {
    let (models, models_gone) = changed_and_removed(&mut model_events);
    let (bakes, bakes_gone) = changed_and_removed(&mut baked_events);
    if models.is_empty() && bakes.is_empty() && models_gone.is_empty() && bakes_gone.is_empty() {
        return;
    }
    for m in models.iter().chain(&models_gone) {
        cache.ready.retain(|k, _| k.1 != *m);
        cache.pending.retain(|k, _| k.1 != *m);
    }
    for b in bakes.iter().chain(&bakes_gone) {
        cache.baked.remove(b);
    }
    for (entity, speaker, baked, stream, mut state) in &mut heads {
        let uses = |ids: &[AssetId<VocaModelAsset>]| speaker.model.as_ref().is_some_and(|m| ids.contains(&m.id()));
        let uses_bake = |ids: &[AssetId<BakedClip>]| baked.is_some_and(|b| ids.contains(&b.0.id()));
        // a baked line plays without its head's model; a stream needs it to its end
        let needs_model = state.is_waiting() || stream.is_some_and(StreamRun::needs_model);
        let gone = match baked {
            Some(b) if uses_bake(&bakes_gone) && state.is_waiting() => Some((AssetRole::BakedLine, label(&b.0))),
            None if uses(&models_gone) && needs_model => speaker.model.as_ref().map(|m| (AssetRole::Model, label(m))),
            _ => None,
        };
        if let Some((role, path)) = gone {
            if state.error().is_none() {
                fail_line(&mut commands, entity, &mut state, SpeechError::Removed { role, path });
            }
        } else if (uses(&models) && stream.is_none()) || uses_bake(&bakes) {
            // a stream's audio so far is gone: it goes on with the new model from its next step
            commands.entity(entity).insert(LineState::default());
        }
    }
}

/// Drops the clips computed from sounds of type `A` that are gone, and fails the lines still
/// waiting for one. The sound types are those of the enabled audio backends; a backend whose
/// asset the game never registered sends nothing.
pub(crate) fn forget_sounds<A: Asset>(
    mut commands: Commands,
    events: Option<Res<Messages<AssetEvent<A>>>>,
    mut cursor: Local<MessageCursor<AssetEvent<A>>>,
    mut cache: ResMut<ClipCache>,
    mut lines: Query<(Entity, &VoiceLine, &mut LineState), Without<BakedLine>>,
) {
    let Some(events) = events else { return };
    let gone: Vec<_> = cursor.read(&events).filter_map(removed).map(AssetId::untyped).collect();
    if gone.is_empty() {
        return;
    }
    cache.ready.retain(|k, _| !gone.contains(&k.0));
    cache.pending.retain(|k, _| !gone.contains(&k.0));
    for (entity, line, mut state) in &mut lines {
        if state.is_waiting() && gone.contains(&line.audio.id()) {
            fail_line(&mut commands, entity, &mut state, SpeechError::Removed { role: AssetRole::Sound, path: line.audio.label() });
        }
    }
}
