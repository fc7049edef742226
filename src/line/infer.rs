//! Starting lines: inference for new voice lines on the async compute pool, cached clips
//! handed to every head waiting for them, baked lines checked and readied.

use std::sync::Arc;

use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, futures::check_ready};

use super::baked::{BakeFit, baked_line_clip, check_baked};
use super::cache::{ClipCache, ClipKey, compute_clip};
use super::components::{BakedLine, LineClip, LineState, Plays, Speaker, SpeechClock, VoiceLine};
use super::events::{SpeechReady, fail_line};
use super::sound::Sounds;
use crate::assets::{VocaAssets, label};
use crate::error::{AssetRole, SpeechError};
use crate::settings::VocaSettings;

/// A new or replaced voice line (or baked line) starts from the beginning.
pub(crate) fn reset_lines(
    mut commands: Commands,
    mut lines: Query<(Entity, &mut SpeechClock), (With<VoiceLine>, Or<(Changed<VoiceLine>, Changed<BakedLine>)>)>,
) {
    for (entity, mut clock) in &mut lines {
        clock.time = 0.0;
        commands.entity(entity).insert(LineState::default());
    }
}

/// A line taken off its head (its [`VoiceLine`] or [`crate::VoiceStream`] removed) stops: the
/// face blends back to neutral and a stream's running step is dropped. No event is sent: the
/// game stopped it.
pub(crate) fn stop_lines(
    mut commands: Commands,
    mut lines: RemovedComponents<VoiceLine>,
    mut streams: RemovedComponents<super::stream::VoiceStream>,
    heads: Query<(Has<VoiceLine>, Has<super::stream::VoiceStream>), With<LineState>>,
) {
    let streams: Vec<Entity> = streams.read().collect();
    for &entity in &streams {
        if let Ok((_, false)) = heads.get(entity) {
            commands.entity(entity).remove::<super::stream::StreamRun>();
        }
    }
    for entity in lines.read().chain(streams) {
        if let Ok((false, false)) = heads.get(entity) {
            commands.entity(entity).insert(LineState::default());
        }
    }
}

/// Moves finished inference tasks into the cache.
fn collect_finished(cache: &mut ClipCache) {
    let keys: Vec<ClipKey> = cache.pending.keys().copied().collect();
    for key in keys {
        let Some(task) = cache.pending.get_mut(&key) else { continue };
        if let Some(result) = check_ready(task) {
            cache.pending.remove(&key);
            cache.ready.insert(key, result.map(Arc::new).map_err(Arc::new));
        }
    }
}

/// Starts inference for new lines, hands finished clips to the heads waiting for them, and
/// readies baked lines.
pub(crate) fn run_lines(
    mut commands: Commands,
    mut cache: ResMut<ClipCache>,
    settings: Res<VocaSettings>,
    assets: VocaAssets,
    sounds: Sounds,
    mut heads: Query<(Entity, &Speaker, &VoiceLine, Option<&BakedLine>, &mut LineState)>,
) {
    collect_finished(&mut cache);
    for (entity, speaker, line, baked, mut state) in &mut heads {
        if !state.is_waiting() {
            continue;
        }
        // a baked line: no model, no inference
        if let Some(baked) = baked {
            if let Some(e) = assets.not_loaded(AssetRole::BakedLine, &baked.0) {
                fail_line(&mut commands, entity, &mut state, e);
                continue;
            }
            if baked.0.id() == AssetId::default() {
                fail_line(&mut commands, entity, &mut state, SpeechError::NoBakedClip);
                continue;
            }
            let Some(bake) = assets.baked.get(&baked.0) else { continue };
            match check_baked(bake, &label(&baked.0), speaker, &assets) {
                BakeFit::Loading => {}
                BakeFit::Fits => {
                    let clip = cache.baked.entry(baked.0.id()).or_insert_with(|| baked_line_clip(&bake.clip)).clone();
                    commands.trigger(SpeechReady { entity, duration: clip.duration() });
                    *state = LineState::ready(clip);
                }
                BakeFit::Misfit(e) => fail_line(&mut commands, entity, &mut state, e),
            }
            continue;
        }
        if matches!(speaker.plays, Plays::Unknown) {
            continue; // the face's module has not described the face yet
        }
        if let Some(e) = sounds.not_loaded(&line.audio) {
            fail_line(&mut commands, entity, &mut state, e);
            continue;
        }
        let Some(model_handle) = &speaker.model else {
            fail_line(&mut commands, entity, &mut state, SpeechError::NoModel);
            continue;
        };
        if let Some(e) = assets.not_loaded(AssetRole::Model, model_handle) {
            fail_line(&mut commands, entity, &mut state, e);
            continue;
        }
        let key = (line.audio.id(), model_handle.id());
        if let Some(result) = cache.ready.get(&key) {
            match result {
                Ok(clip) => {
                    commands.trigger(SpeechReady { entity, duration: clip.duration });
                    *state = LineState::ready(LineClip::Codes(clip.clone()));
                }
                Err(e) => fail_line(&mut commands, entity, &mut state, e.clone()),
            }
            continue;
        }
        if cache.pending.contains_key(&key) {
            continue;
        }
        let (Some(model), Some(sound)) = (assets.models.get(model_handle), sounds.samples(&line.audio)) else {
            continue; // still loading
        };
        // only the shared samples are handed over: the copy and conversion run on the task
        let model = model.0.clone();
        let encoders = cache.encoders.clone();
        let max = settings.max_line_seconds;
        let task = AsyncComputeTaskPool::get().spawn(async move { compute_clip(sound, max, model, encoders) });
        cache.pending.insert(key, task);
    }
}
