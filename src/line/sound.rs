//! The sound of a voice line and the playback that drives its clock, through either audio
//! backend: bevy_kira_audio (feature `kira`, the default) or Bevy's own audio (feature
//! `bevy_audio`). The rest of the line systems see only [`LineSound`], [`Playback`] and
//! [`Sounds`].

use std::sync::Arc;

use bevy::asset::UntypedAssetId;
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;

use crate::error::{AssetRole, SpeechError};

/// The sound a [`crate::VoiceLine`] speaks: a WAV, OGG, MP3 or FLAC asset of either audio
/// backend. `VoiceLine::new(handle)` takes either handle.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub enum LineSound {
    /// A bevy_kira_audio sound.
    #[cfg(feature = "kira")]
    Kira(Handle<bevy_kira_audio::AudioSource>),
    /// A sound of Bevy's own audio (`bevy_audio`).
    #[cfg(feature = "bevy_audio")]
    Bevy(Handle<bevy::audio::AudioSource>),
}

#[cfg(feature = "kira")]
impl From<Handle<bevy_kira_audio::AudioSource>> for LineSound {
    fn from(handle: Handle<bevy_kira_audio::AudioSource>) -> Self {
        LineSound::Kira(handle)
    }
}

#[cfg(feature = "bevy_audio")]
impl From<Handle<bevy::audio::AudioSource>> for LineSound {
    fn from(handle: Handle<bevy::audio::AudioSource>) -> Self {
        LineSound::Bevy(handle)
    }
}

impl LineSound {
    /// The sound's path for messages.
    pub(crate) fn label(&self) -> crate::error::AssetLabel {
        match *self {
            #[cfg(feature = "kira")]
            LineSound::Kira(ref h) => crate::assets::label(h),
            #[cfg(feature = "bevy_audio")]
            LineSound::Bevy(ref h) => crate::assets::label(h),
        }
    }

    /// The sound's asset id (the clip cache's key: heads speaking one sound share its clip).
    pub fn id(&self) -> UntypedAssetId {
        match *self {
            #[cfg(feature = "kira")]
            LineSound::Kira(ref h) => h.id().untyped(),
            #[cfg(feature = "bevy_audio")]
            LineSound::Bevy(ref h) => h.id().untyped(),
        }
    }
}

/// The playing sound whose position drives a head's [`crate::SpeechClock`].
#[derive(Clone, Debug, PartialEq, Reflect)]
pub enum Playback {
    /// A bevy_kira_audio instance (`audio.play(sound).handle()`).
    #[cfg(feature = "kira")]
    Kira(Handle<bevy_kira_audio::AudioInstance>),
    /// The entity whose `bevy_audio` [`AudioSink`](bevy::audio::AudioSink) plays the line (the
    /// entity an `AudioPlayer` was spawned on; Bevy adds the sink once the sound starts).
    #[cfg(feature = "bevy_audio")]
    Sink(Entity),
    /// The sound the plugin plays for a [`crate::VoiceStream::with_sound`] stream.
    #[cfg(feature = "kira")]
    Pushed(super::pushed::PushedPlayback),
}

#[cfg(feature = "kira")]
impl From<Handle<bevy_kira_audio::AudioInstance>> for Playback {
    fn from(handle: Handle<bevy_kira_audio::AudioInstance>) -> Self {
        Playback::Kira(handle)
    }
}

/// Where a playing sound is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum PlayState {
    /// Playing (or paused, or fading) at this position, seconds.
    At(f32),
    /// Not started yet.
    Waiting,
    /// Stopped: it ended, was stopped, or its playback is gone.
    Stopped,
}

/// Where a kira instance in this state is (one that is gone has stopped).
#[cfg(feature = "kira")]
pub(crate) fn kira_state(state: &bevy_kira_audio::PlaybackState) -> PlayState {
    match (state.position(), state) {
        (Some(p), _) => PlayState::At(p as f32),
        (None, bevy_kira_audio::PlaybackState::Stopped) => PlayState::Stopped,
        (None, _) => PlayState::Waiting,
    }
}

/// Where a stream's own sound is ([`crate::VoiceStream::with_sound`]).
#[cfg(feature = "kira")]
pub(crate) fn pushed_state(audio: &super::pushed::PushedAudio) -> PlayState {
    match audio.progress() {
        (_, true) => PlayState::Stopped,
        (None, false) => PlayState::Waiting,
        (Some(t), false) => PlayState::At(t),
    }
}

/// The samples of a sound, handed to an inference task (shared, not copied: the copy and the
/// decoding run on the task).
pub(crate) enum SoundSamples {
    /// A kira sound's decoded frames: the frames, the range it plays, its rate.
    #[cfg(feature = "kira")]
    Frames { frames: Arc<[bevy_kira_audio::prelude::Frame]>, range: std::ops::Range<usize>, rate: u32 },
    /// A sound still in its file's bytes (`bevy_audio` decodes as it plays), and its path for
    /// the decoder's format hint.
    #[cfg(feature = "bevy_audio")]
    Encoded { bytes: Arc<[u8]>, path: Option<String> },
}

impl SoundSamples {
    /// The line's audio at 16 kHz mono.
    pub(crate) fn decode(self, opts: &voca::audio::AudioOptions) -> Result<voca::audio::AudioClip, SpeechError> {
        match self {
            #[cfg(feature = "kira")]
            SoundSamples::Frames { frames, range, rate } => {
                let interleaved: Vec<f32> = frames[range].iter().flat_map(|f| [f.left, f.right]).collect();
                Ok(voca::audio::AudioClip::from_interleaved(&interleaved, 2, rate, opts)?)
            }
            #[cfg(feature = "bevy_audio")]
            SoundSamples::Encoded { bytes, path } => {
                let hint = path.as_deref().and_then(|p| std::path::Path::new(p).extension()).and_then(|e| e.to_str());
                Ok(voca::audio::AudioClip::from_bytes(&bytes, hint, opts)?)
            }
        }
    }
}

/// The sounds and playbacks of both backends, as the line systems read them.
#[derive(SystemParam)]
pub(crate) struct Sounds<'w, 's> {
    server: Res<'w, AssetServer>,
    #[cfg(feature = "kira")]
    kira: Option<Res<'w, Assets<bevy_kira_audio::AudioSource>>>,
    #[cfg(feature = "kira")]
    instances: Option<Res<'w, Assets<bevy_kira_audio::AudioInstance>>>,
    #[cfg(feature = "bevy_audio")]
    bevy: Option<Res<'w, Assets<bevy::audio::AudioSource>>>,
    #[cfg(feature = "bevy_audio")]
    sinks: Query<'w, 's, &'static bevy::audio::AudioSink>,
    #[cfg(not(feature = "bevy_audio"))]
    _unused: std::marker::PhantomData<&'s ()>,
}

impl Sounds<'_, '_> {
    /// The error of a sound whose load failed, naming it.
    pub(crate) fn not_loaded(&self, sound: &LineSound) -> Option<SpeechError> {
        let (id, path) = (sound.id(), sound.label());
        match self.server.get_load_state(id) {
            Some(bevy::asset::LoadState::Failed(source)) => {
                Some(SpeechError::NotLoaded { role: AssetRole::Sound, path, source: Some(source) })
            }
            _ => None,
        }
    }

    /// The samples of a loaded sound (`None` while it loads).
    pub(crate) fn samples(&self, sound: &LineSound) -> Option<SoundSamples> {
        match *sound {
            #[cfg(feature = "kira")]
            LineSound::Kira(ref h) => {
                let data = &self.kira.as_ref()?.get(h)?.sound;
                let n = data.frames.len();
                let range = data.slice.map_or(0..n, |(a, b)| a.min(n)..b.min(n));
                Some(SoundSamples::Frames { frames: data.frames.clone(), range, rate: data.sample_rate })
            }
            #[cfg(feature = "bevy_audio")]
            LineSound::Bevy(ref h) => {
                let source = self.bevy.as_ref()?.get(h)?;
                Some(SoundSamples::Encoded { bytes: source.bytes.clone(), path: h.path().map(|p| p.path().display().to_string()) })
            }
        }
    }

    /// The playback of a head with none set: its own `bevy_audio` sink, if it has one (a head
    /// spawned with an `AudioPlayer`).
    pub(crate) fn own_sink(&self, _entity: Entity) -> Option<Playback> {
        #[cfg(feature = "bevy_audio")]
        if self.sinks.contains(_entity) {
            return Some(Playback::Sink(_entity));
        }
        None
    }

    /// Where a playback is: `None` when its backend's assets are not in the app (then the
    /// clock runs on game time).
    pub(crate) fn state(&self, playback: &Playback) -> Option<PlayState> {
        match *playback {
            #[cfg(feature = "kira")]
            Playback::Kira(ref h) => {
                let instances = self.instances.as_ref()?;
                Some(instances.get(h).map_or(PlayState::Stopped, |i| kira_state(&i.state())))
            }
            #[cfg(feature = "kira")]
            Playback::Pushed(ref p) => Some(pushed_state(&p.0)),
            #[cfg(feature = "bevy_audio")]
            Playback::Sink(entity) => Some(match self.sinks.get(entity) {
                // a sink with nothing left to play has ended (or was stopped)
                Ok(sink) if sink.empty() => PlayState::Stopped,
                Ok(sink) => PlayState::At(bevy::audio::AudioSinkPlayback::position(sink).as_secs_f32()),
                // no sink: not started yet, or removed or despawned when it ended (the
                // clock tells which)
                Err(_) => PlayState::Stopped,
            }),
        }
    }
}
