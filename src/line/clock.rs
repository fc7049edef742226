//! Line clocks: a head's [`SpeechClock`] follows its sound's playback position where there is
//! one (so pause, seek and frame drops keep lips and sound together), else game time.

use bevy::prelude::*;
use bevy_kira_audio::{AudioInstance, PlaybackState};

use super::components::{LineState, SpeechClock, VoiceLine};
use super::stream::VoiceStream;

/// Advances the clocks from the audio instance's playback position, or with game time.
pub(crate) fn advance_clocks(
    time: Res<Time>,
    instances: Option<Res<Assets<AudioInstance>>>,
    mut heads: Query<(&mut SpeechClock, Option<&VoiceLine>, Option<&VoiceStream>, Option<&LineState>)>,
) {
    for (mut clock, line, stream, state) in &mut heads {
        let instance = line.and_then(|l| l.instance.clone()).or_else(|| stream.and_then(|s| s.instance()));
        match (instance.as_ref(), instances.as_ref()) {
            (Some(h), Some(instances)) => {
                let playback = instances.get(h).map_or(PlaybackState::Stopped, |i| i.state());
                if let Some(t) = clock_from_playback(&playback, clock.time, state.and_then(LineState::duration)) {
                    clock.time = t;
                }
            }
            _ => {
                if clock.running {
                    clock.time += time.delta_secs();
                }
            }
        }
    }
}

/// The clock time a sound's playback state gives: its position while it plays, pauses or fades;
/// once it has stopped after playing (the sound ended, or was stopped), one frame past the end
/// of the line, so the line finishes and the face returns to neutral; nothing while it waits
/// to start, or while a streamed line's end is not known yet.
pub(crate) fn clock_from_playback(playback: &PlaybackState, clock: f32, duration: Option<f32>) -> Option<f32> {
    if let Some(position) = playback.position() {
        return Some(position as f32);
    }
    match playback {
        PlaybackState::Stopped if clock > 0.0 => duration.filter(|d| d.is_finite() && clock <= *d).map(|d| d + 1.0 / voca::FPS),
        _ => None,
    }
}
