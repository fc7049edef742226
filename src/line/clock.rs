//! Line clocks: a head's [`SpeechClock`] follows its sound's playback position where there is
//! one (so pause, seek and frame drops keep lips and sound together), else game time.

use bevy::prelude::*;

use super::components::{LineState, SpeechClock, VoiceLine};
use super::sound::{PlayState, Sounds};
use super::stream::VoiceStream;

/// Advances the clocks from the sound's playback position, or with game time.
pub(crate) fn advance_clocks(
    time: Res<Time>,
    sounds: Sounds,
    mut heads: Query<(Entity, &mut SpeechClock, Option<&VoiceLine>, Option<&VoiceStream>, Option<&LineState>)>,
) {
    for (entity, mut clock, line, stream, state) in &mut heads {
        let playback = line
            .and_then(|l| l.instance.clone())
            .or_else(|| stream.and_then(|s| s.instance()))
            .or_else(|| if line.is_some() || stream.is_some() { sounds.own_sink(entity) } else { None });
        match playback.as_ref().and_then(|p| sounds.state(p)) {
            Some(playing) => {
                if let Some(t) = clock_from_playback(playing, clock.time, state.and_then(LineState::duration)) {
                    clock.time = t;
                }
            }
            None => {
                if clock.running {
                    clock.time += time.delta_secs();
                }
            }
        }
    }
}

/// The clock time a sound's playback gives: its position while it plays, pauses or fades; once
/// it has stopped after playing (the sound ended, or was stopped), one frame past the end of
/// the line, so the line finishes and the face returns to neutral; nothing while it waits to
/// start, or while a streamed line's end is not known yet.
pub(crate) fn clock_from_playback(playing: PlayState, clock: f32, duration: Option<f32>) -> Option<f32> {
    match playing {
        PlayState::At(position) => Some(position),
        PlayState::Stopped if clock > 0.0 => duration.filter(|d| d.is_finite() && clock <= *d).map(|d| d + 1.0 / voca::FPS),
        _ => None,
    }
}
