//! The components of a voice line: what a game inserts ([`VoiceLine`], [`BakedLine`]), what it
//! reads or sets ([`SpeechClock`], [`FaceCode`], [`LineState`]), and [`Speaker`], the one
//! component every face kind carries so that the line systems need not know the face.

use std::sync::Arc;

use bevy::prelude::*;
use voca::anim::CodeClip;

use crate::assets::{BakedClip, HeadAsset, VocaModelAsset};
use crate::error::SpeechError;

use super::sound::{LineSound, Playback};

/// The voice line a head speaks. Insert or replace it to start a line; remove it to stop.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_kira_audio::prelude::*;
/// # use bevy_voca::prelude::*;
/// fn speak(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, head: Single<Entity, With<TalkingHead>>) {
///     let sound = assets.load("voice/guard.wav");
///     let playing = audio.play(sound.clone()).handle();
///     commands.entity(*head).insert(VoiceLine::new(sound).following(playing));
/// }
/// ```
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct VoiceLine {
    /// The sound (WAV, OGG, MP3 or FLAC, a bevy_kira_audio or a `bevy_audio` asset).
    pub audio: LineSound,
    /// The playing sound whose position drives the face. Without one the clock follows the
    /// head's own `bevy_audio` sink if it has one, else runs on game time (or is set by hand).
    pub instance: Option<Playback>,
}

impl VoiceLine {
    /// A line of this sound, its clock on game time until it follows a playback.
    pub fn new(audio: impl Into<LineSound>) -> Self {
        VoiceLine { audio: audio.into(), instance: None }
    }

    /// The line follows this playing sound (a kira instance, or a `bevy_audio` sink's entity).
    pub fn following(mut self, playback: impl Into<Playback>) -> Self {
        self.instance = Some(playback.into());
        self
    }
}

/// The baked motion of a head's [`VoiceLine`] (a `.glb` or a `.vcurve` curve file from
/// `voca bake`, loaded as a [`BakedClip`]): with it the line plays from the bake, with no
/// inference. The clock, the events, the blend to neutral, pose and idle life are those of an
/// inferred line.
///
/// A [`crate::TalkingHead`] plays bakes of the model's code targets (`voca bake line.wav -o
/// line.glb`) made on a head of its topology, with no model; code curves (`-o line.vcurve`)
/// play through its model's decoder (the model must be set; it is not run). An
/// [`crate::ArkitFace`] plays bakes and curves made with `--targets arkit`, with no model. A
/// baked line speaks in the style it was baked in ([`crate::SpeakingStyle`] does not change
/// it), except curves baked with `--all-styles`, which keep all 8. Insert or replace it
/// together with the [`VoiceLine`].
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct BakedLine(pub Handle<BakedClip>);

/// Where a head is in its voice line, seconds. Follows the audio instance when there is one.
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct SpeechClock {
    /// Position in the line, seconds.
    pub time: f32,
    /// Whether the clock advances with game time (when no audio instance drives it).
    pub running: bool,
}

/// The code written to the face this frame: the style mix of the clip at the clock time,
/// blended with neutral. Set in [`crate::VocaSystems::Sample`], read in
/// [`crate::VocaSystems::Write`]: a system between the two may edit it.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct FaceCode {
    /// The 50-d code (empty until a line is ready, and for baked ARKit lines).
    pub code: Vec<f32>,
    /// The weights of a baked ARKit line at the clock, in the bake's target order (empty for
    /// lines with codes).
    pub arkit: Vec<f32>,
    /// 0 (neutral) to 1 (speaking).
    pub activity: f32,
    /// The line's prosodic head motion at the clock (yaw, pitch, roll), radians, as analysed
    /// (`voca::prosody`): nods on stressed syllables (of an inferred line, of the accents a
    /// bake carries, or as a stream finds them), zero away from speech, for bakes that carry no
    /// accents and when the face is neutral. Faces scale it by their
    /// [`crate::ProsodyLife`] and fade it with `activity`.
    pub head_motion: Vec3,
    /// The line's brow raise at the clock, 0..1, as analysed; as `head_motion`.
    pub brow: f32,
    /// The style mix in use, moving toward [`crate::SpeakingStyle`] over
    /// [`crate::STYLE_BLEND_SECONDS`] (empty until first used).
    pub style: Vec<f32>,
    /// The emotion in use, moving toward [`crate::Emotion`] (intensities in
    /// [`crate::EmotionKind::ALL`] order without neutral). The code above is already under its
    /// articulation; the face it holds is written by each face kind.
    pub emotion: [f32; crate::emotion::NUM_EMOTIONS],
}

/// Where a head is with its current line: waiting for assets or inference, ready, or failed.
/// Read it; the plugin sets it.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(opaque, Component, Debug, Default)]
pub struct LineState(pub(crate) LinePhase);

#[derive(Clone, Debug, Default)]
pub(crate) enum LinePhase {
    /// Waiting for assets or inference.
    #[default]
    Waiting,
    /// The line's motion is ready.
    Ready {
        clip: LineClip,
        /// Whether `SpeechStarted` was sent.
        started: bool,
        /// Whether `SpeechFinished` was sent.
        finished: bool,
    },
    /// The line cannot be spoken; the face stays neutral.
    Failed(Arc<SpeechError>),
}

impl LineState {
    /// A line ready to play `clip`.
    pub(crate) fn ready(clip: LineClip) -> Self {
        LineState(LinePhase::Ready { clip, started: false, finished: false })
    }

    /// A line that failed.
    pub(crate) fn failed(error: Arc<SpeechError>) -> Self {
        LineState(LinePhase::Failed(error))
    }

    /// Whether the line waits for its assets or its inference.
    pub fn is_waiting(&self) -> bool {
        matches!(self.0, LinePhase::Waiting)
    }

    /// Whether the line's motion is ready (a streamed line: its first frames).
    pub fn is_ready(&self) -> bool {
        matches!(self.0, LinePhase::Ready { .. })
    }

    /// Whether the line was spoken to its end ([`crate::SpeechFinished`] was sent).
    pub fn is_finished(&self) -> bool {
        matches!(self.0, LinePhase::Ready { finished: true, .. })
    }

    /// Why the line failed, if it did.
    pub fn error(&self) -> Option<&Arc<SpeechError>> {
        match &self.0 {
            LinePhase::Failed(e) => Some(e),
            _ => None,
        }
    }

    /// Length of a ready line, seconds (infinite while a streamed line's end is not known).
    pub fn duration(&self) -> Option<f32> {
        self.clip().map(LineClip::duration)
    }

    /// 60 fps frames of motion ready so far (0 until the line is ready).
    pub fn frames(&self) -> usize {
        match self.clip() {
            Some(LineClip::Codes(c)) => c.frames(),
            Some(LineClip::Arkit(b, _)) => b.frames(),
            None => 0,
        }
    }

    /// The motion of a ready line.
    pub(crate) fn clip(&self) -> Option<&LineClip> {
        match &self.0 {
            LinePhase::Ready { clip, .. } => Some(clip),
            _ => None,
        }
    }

    /// The codes of a ready line that has them.
    pub(crate) fn codes(&self) -> Option<&Arc<CodeClip>> {
        self.clip().and_then(LineClip::codes)
    }
}

/// The motion of a line that is ready to be spoken.
#[derive(Clone, Debug)]
pub(crate) enum LineClip {
    /// Codes of all 8 styles (inferred, or a baked line of the model's code targets, whose
    /// styles are all the baked mix).
    Codes(Arc<CodeClip>),
    /// A baked line of ARKit weights, for an [`crate::ArkitFace`], with the prosody of the
    /// accents it carries.
    Arkit(Arc<voca::baked::BakedClip>, Option<Arc<voca::prosody::Prosody>>),
}

impl LineClip {
    /// Length of the line, seconds.
    pub(crate) fn duration(&self) -> f32 {
        match self {
            LineClip::Codes(c) => c.duration,
            LineClip::Arkit(b, _) => b.duration,
        }
    }

    /// The codes, for lines that have them.
    pub(crate) fn codes(&self) -> Option<&Arc<CodeClip>> {
        match self {
            LineClip::Codes(c) => Some(c),
            LineClip::Arkit(..) => None,
        }
    }

    /// The line's prosody (head nods and brow raises), when it has one.
    pub(crate) fn prosody(&self) -> Option<&voca::prosody::Prosody> {
        match self {
            LineClip::Codes(c) => c.prosody.as_deref(),
            LineClip::Arkit(_, p) => p.as_deref(),
        }
    }
}

/// What the line systems need to know of a face, whatever its kind: the model that runs its
/// lines and what its baked lines must fit. Required by every face component
/// ([`crate::TalkingHead`], [`crate::ArkitFace`]) and kept up to date by that face's module, so
/// lines depend on no face kind.
#[derive(Component, Clone, Debug, Default)]
pub(crate) struct Speaker {
    /// The network that runs inferred and streamed lines (`None`: baked lines only).
    pub(crate) model: Option<Handle<VocaModelAsset>>,
    /// What kind of motion the face plays.
    pub(crate) plays: Plays,
}

/// The motion a face can play.
#[derive(Clone, Debug, Default)]
pub(crate) enum Plays {
    /// Not known yet (the face's module has not filled in its [`Speaker`]).
    #[default]
    Unknown,
    /// The model's 50 code targets on this head's vertices ([`crate::TalkingHead`]).
    Codes(Handle<HeadAsset>),
    /// ARKit shapes by name ([`crate::ArkitFace`]).
    Arkit,
}
