//! Voice lines: what a head says and where it is in it.
//!
//! ```text
//!  VoiceLine ──► reset_lines ──► run_lines ──────────────► LineState::ready ──► advance_clocks ──► sample_faces ──► FaceCode
//!  (+ BakedLine)                  │ cache hit / bake fits      ▲                  (sound position       (clip at the clock,
//!                                 └─► inference task ──────────┘                   or game time)         style, blend)
//!  VoiceStream ─► reset_streams ─► run_streams (one step at a time on a task) ─┘
//! ```
//!
//! Lines depend on no face kind: every face component requires [`Speaker`], which its module
//! fills in (the model, and what its baked lines must fit).

mod baked;
mod cache;
mod clock;
mod components;
mod cull;
mod events;
mod infer;
#[cfg(feature = "kira")]
mod pushed;
mod reload;
mod sample;
mod sound;
mod stream;

use bevy::prelude::*;

pub use cache::ClipCache;
pub use components::{BakedLine, FaceCode, LineState, SpeechClock, VoiceLine};
pub(crate) use components::{LineClip, Plays, Speaker};
pub use cull::Unseen;
pub(crate) use events::report;
pub use events::{SpeechFailed, SpeechFinished, SpeechReady, SpeechStarted};
#[cfg(feature = "kira")]
pub use pushed::{PlayPushed, PushedAudio, PushedOutput, PushedPlayback, PushedSoundData, STOP_FADE_S};
pub(crate) use reload::{changed_and_removed, modified};
pub(crate) use sample::sample_faces;
pub use sample::{BLEND_SECONDS, STOP_BLEND_SECONDS, STYLE_BLEND_SECONDS};
pub use sound::{LineSound, Playback};
pub use stream::VoiceStream;

use crate::schedule::VocaSystems;

/// The systems that read a face's [`Speaker`]: a face module fills it in before them.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub(crate) struct LineSystems;

/// Voice lines, baked lines and streams: their state, inference, clocks and sampling.
pub(crate) fn plugin(app: &mut App) {
    app.init_resource::<ClipCache>()
        .configure_sets(PostUpdate, LineSystems.in_set(VocaSystems::Lines))
        .add_systems(
            PostUpdate,
            (
                reload::reload_lines,
                infer::stop_lines,
                infer::reset_lines,
                stream::reset_streams,
                infer::run_lines,
                stream::run_streams,
                clock::advance_clocks,
            )
                .chain()
                .in_set(LineSystems),
        )
        .add_systems(PostUpdate, (cull::mark_unseen, sample::sample_faces).chain().in_set(VocaSystems::Sample));
    // clips of sounds that are gone are dropped, for each enabled audio backend
    // a stream that plays its own sound starts it with its first frames, before the clocks read it
    #[cfg(feature = "kira")]
    app.init_non_send::<pushed::PushedOutput>()
        .add_systems(PostUpdate, stream::play_pushed_sounds.in_set(LineSystems).after(stream::run_streams).before(clock::advance_clocks));
    #[cfg(feature = "kira")]
    app.add_systems(PostUpdate, reload::forget_sounds::<bevy_kira_audio::AudioSource>.in_set(LineSystems).before(reload::reload_lines));
    #[cfg(feature = "bevy_audio")]
    app.add_systems(PostUpdate, reload::forget_sounds::<bevy::audio::AudioSource>.in_set(LineSystems).before(reload::reload_lines));
}

#[cfg(test)]
mod tests;
