//! Streamed voice lines: audio that arrives in pieces (a TTS engine, the network) drives a head
//! a fixed delay behind the sound, through the core's [`voca::stream::SpeechStream`].
//!
//! Insert a [`VoiceStream`] on a [`crate::TalkingHead`] (or an
//! [`crate::ArkitFace`]) instead of a [`crate::VoiceLine`], keep a clone, and push
//! mono samples (16 kHz, or the rate set in its [`StreamOptions`]) into it as they come, from
//! any thread; call [`VoiceStream::finish`] after
//! the last. The plugin runs the stream off the main thread. [`crate::SpeechReady`] fires
//! once the first frames are out, [`VoiceStream::delay_s`] after the first audio arrived plus one
//! step's computation. Start the sound then, and hand its instance to [`VoiceStream::follow`]:
//! the head's [`crate::SpeechClock`] follows the sound's position from then on (without a
//! sound instance, set the clock's `running` or its `time` yourself). The frames never
//! move in time, so the face follows the clock and cannot drift from the sound. If the clock
//! runs ahead of the frames (the audio arrives slower than real time), the face holds its last
//! frame, a warning is logged, and it catches up when frames arrive.
//!
//! The stream finds the voice's stressed syllables as it goes (`voca::prosody::ProsodyStream`),
//! so a [`crate::ProsodyLife`] head nods on them too: with the Whisper model's 0.3 s look-ahead
//! where a whole line would, with a live model's 89 ms about 0.2 s after each syllable. The
//! head's first stream sets the speaker's level in its first 0.75 s of speech; its later streams
//! carry the level over, so they nod from their first syllables.
//!
//! Bad samples (NaN or infinite) or a failing model end the line with
//! [`crate::SpeechFailed`] and a neutral face.

use std::sync::{Arc, Mutex, MutexGuard};

use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use ndarray::{Array3, Axis, concatenate};
use voca::FPS;
use voca::anim::CodeClip;
use voca::prosody::ProsodyPose;
use voca::stream::{SpeechStream, StreamOptions};

use super::cache::{ClipCache, cached_encoder};
use super::components::{LineClip, LinePhase, LineState, Plays, Speaker, SpeechClock};
use super::events::{SpeechReady, fail_line};
use super::sound::Playback;
use crate::assets::VocaAssets;
use crate::error::{AssetRole, SpeechError};

/// A voice line that arrives in pieces. Clones share the same stream: keep one to push into.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(opaque, Component, Debug, Default)]
pub struct VoiceStream {
    input: Arc<Mutex<StreamInput>>,
    options: StreamOptions,
    /// The audio the plugin plays itself ([`VoiceStream::with_sound`]).
    #[cfg(feature = "kira")]
    sound: Option<Arc<super::pushed::PushedAudio>>,
}

#[derive(Debug, Default)]
struct StreamInput {
    pending: Vec<f32>,
    received: usize,
    finished: bool,
    instance: Option<Playback>,
    /// The running stream's delay, once a step has run (a live model's is its look-ahead).
    delay: Option<f32>,
}

impl Default for VoiceStream {
    fn default() -> Self {
        Self::new(StreamOptions::default())
    }
}

impl VoiceStream {
    /// A new, empty stream with these options ([`StreamOptions::default`]: 0.5 s behind the
    /// sound).
    pub fn new(options: StreamOptions) -> Self {
        Self {
            input: Arc::default(),
            options,
            #[cfg(feature = "kira")]
            sound: None,
        }
    }

    /// The plugin plays the pushed audio itself (feature `kira`): a kira sound fed from the same
    /// pushes, started with the first frames ([`crate::SpeechReady`]) and followed by the head's
    /// clock, so there is no sound for the game to start or to keep in step. Where the pushes
    /// run dry the sound and the face hold together; taking the stream off the head fades the
    /// sound out within 10 ms. (The plugin opens its own kira output for these sounds, as
    /// bevy_kira_audio plays whole assets only; without an audio device the face runs on game
    /// time.)
    #[cfg(feature = "kira")]
    pub fn with_sound(mut self) -> Self {
        self.sound = Some(super::pushed::PushedAudio::new(self.options.sample_rate));
        self
    }

    /// The audio the plugin plays, for a stream [`VoiceStream::with_sound`].
    #[cfg(feature = "kira")]
    pub fn pushed_audio(&self) -> Option<&Arc<super::pushed::PushedAudio>> {
        self.sound.as_ref()
    }

    fn input(&self) -> MutexGuard<'_, StreamInput> {
        // a thread that panicked while pushing cannot leave the samples half-written
        self.input.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Adds mono samples at the options' [`StreamOptions::sample_rate`] (16 kHz unless set:
    /// `VoiceStream::new(StreamOptions { sample_rate: 22_050, ..default() })` for a 22.05 kHz
    /// synthesiser). Samples pushed after [`VoiceStream::finish`] are ignored with a warning.
    pub fn push(&self, samples: &[f32]) {
        let mut input = self.input();
        if input.finished {
            warn!("voice stream: {} samples pushed after finish() are ignored", samples.len());
            return;
        }
        input.pending.extend_from_slice(samples);
        input.received += samples.len();
        #[cfg(feature = "kira")]
        if let Some(sound) = &self.sound {
            sound.push(samples);
        }
    }

    /// Marks the end of the line: the last frames are computed and
    /// [`crate::SpeechFinished`] fires when the clock passes the end.
    pub fn finish(&self) {
        self.input().finished = true;
        #[cfg(feature = "kira")]
        if let Some(sound) = &self.sound {
            sound.finish();
        }
    }

    /// The playing sound whose position drives the head's clock from now on (as a
    /// [`crate::VoiceLine`]'s instance does): set it when the sound starts (a kira instance, or
    /// a `bevy_audio` sink's entity as [`Playback::Sink`]).
    pub fn follow(&self, playback: impl Into<Playback>) {
        self.input().instance = Some(playback.into());
    }

    /// The sound set by [`VoiceStream::follow`].
    pub fn instance(&self) -> Option<Playback> {
        self.input().instance.clone()
    }

    /// Seconds of audio pushed so far.
    pub fn seconds_received(&self) -> f32 {
        (self.input().received as f64 / f64::from(self.options.sample_rate.max(1))) as f32
    }

    /// The options.
    pub fn options(&self) -> StreamOptions {
        self.options
    }

    /// How far behind the sound the frames are handed out, seconds (not counting computation):
    /// once the first step has run, the running stream's (a live model's look-ahead, under
    /// 0.1 s, see `voca::stream::Live`); before, what the options give a Whisper model.
    pub fn delay_s(&self) -> f32 {
        if let Some(d) = self.input().delay {
            return d;
        }
        SpeechStream::new(self.options).map(|s| s.delay_s()).unwrap_or(f32::NAN)
    }
}

type StepResult = Result<(SpeechStream, Array3<f32>, Vec<ProsodyPose>, bool), SpeechError>;

/// The plugin's side of a [`VoiceStream`]: the core stream (on the task while a step runs) and
/// the running step. The frames so far are the line's clip (its [`LineState`]).
#[derive(Component)]
pub(crate) struct StreamRun {
    stream: Option<SpeechStream>,
    task: Option<Task<StepResult>>,
    done: bool,
    starved: bool,
    /// The stream's own sound, once started: stopped when the run is dropped (the stream taken
    /// off, replaced, or the head despawned).
    #[cfg(feature = "kira")]
    pub(crate) sound: Option<Arc<super::pushed::PushedAudio>>,
}

#[cfg(feature = "kira")]
impl Drop for StreamRun {
    fn drop(&mut self) {
        if let Some(sound) = &self.sound {
            sound.stop();
        }
    }
}

impl StreamRun {
    fn new(stream: Option<SpeechStream>) -> Self {
        StreamRun {
            done: stream.is_none(),
            stream,
            task: None,
            starved: false,
            #[cfg(feature = "kira")]
            sound: None,
        }
    }

    /// Whether the stream still runs steps on its model (it has not ended or failed).
    pub(crate) fn needs_model(&self) -> bool {
        !self.done
    }
}

/// What the head's streams have learnt of its voice (for the prosody of its next stream: its first
/// syllables are scored against the speaker's level instead of setting it).
#[derive(Component, Clone, Debug, Default)]
pub(crate) struct StreamSpeaker(voca::prosody::SpeakerLevel);

/// A new or replaced stream starts from the beginning, with what the head's earlier streams
/// learnt of its voice.
pub(crate) fn reset_streams(
    mut commands: Commands,
    mut heads: Query<(Entity, &VoiceStream, &mut SpeechClock, Option<&StreamRun>, Option<&StreamSpeaker>), Changed<VoiceStream>>,
) {
    for (entity, voice, mut clock, old, speaker) in &mut heads {
        clock.time = 0.0;
        // a stream replaced mid-line has learnt something too
        let level = old.and_then(|r| r.stream.as_ref()).and_then(SpeechStream::speaker_level).or_else(|| speaker.map(|s| s.0.clone()));
        let run = match SpeechStream::new(voice.options).map(|s| s.with_speaker(level.unwrap_or_default())) {
            Ok(stream) => {
                commands.entity(entity).insert(LineState::default());
                StreamRun::new(Some(stream))
            }
            Err(e) => {
                let mut state = LineState::default();
                fail_line(&mut commands, entity, &mut state, SpeechError::from(e));
                commands.entity(entity).insert(state);
                StreamRun::new(None)
            }
        };
        commands.entity(entity).insert(run);
    }
}

/// Ends a stream's line with `error`: neutral face, no more steps.
fn fail(commands: &mut Commands, entity: Entity, state: &mut LineState, run: &mut StreamRun, error: SpeechError) {
    run.done = true;
    fail_line(commands, entity, state, error);
}

/// Runs one step at a time per stream off the main thread, and hands the frames to the head.
pub(crate) fn run_streams(
    mut commands: Commands,
    cache: Res<ClipCache>,
    assets: VocaAssets,
    mut heads: Query<(Entity, &Speaker, &VoiceStream, &mut StreamRun, &mut LineState, &SpeechClock)>,
) {
    for (entity, speaker, voice, mut run, mut state, clock) in &mut heads {
        if state.error().is_some() {
            continue;
        }
        // a finished step: its frames join the line
        if let Some(task) = run.task.as_mut()
            && let Some(result) = check_ready(task)
        {
            run.task = None;
            match result {
                Ok((stream, new, poses, finished)) => {
                    voice.input().delay = Some(stream.delay_s());
                    if finished && let Some(level) = stream.speaker_level() {
                        commands.entity(entity).insert(StreamSpeaker(level));
                    }
                    run.stream = Some(stream);
                    run.done = finished;
                    if new.len_of(Axis(0)) > 0 || finished {
                        let so_far = state.codes();
                        let codes = match so_far {
                            Some(so_far) => {
                                concatenate(Axis(0), &[so_far.codes.view(), new.view()]).expect("code blocks share their shape")
                            }
                            None => new,
                        };
                        let duration = if finished { codes.len_of(Axis(0)) as f32 / FPS } else { f32::INFINITY };
                        // the nods of the frames so far; an unfinished stream holds its last one
                        let mut prosody = so_far.and_then(|c| c.prosody.as_deref().cloned()).unwrap_or_default();
                        prosody.fps = FPS;
                        prosody.duration = duration;
                        prosody.poses.extend(poses);
                        let clip = LineClip::Codes(Arc::new(CodeClip::new(codes, duration).with_prosody(prosody)));
                        match &mut state.0 {
                            LinePhase::Ready { clip: c, .. } => *c = clip,
                            _ => {
                                commands.trigger(SpeechReady { entity, duration });
                                *state = LineState::ready(clip);
                            }
                        }
                    }
                }
                Err(e) => {
                    fail(&mut commands, entity, &mut state, &mut run, e);
                    continue;
                }
            }
        }
        // the clock ahead of the frames: say so once
        let have = state.frames() as f32 / FPS;
        if !run.done && !run.starved && clock.time > have + 0.1 {
            run.starved = true;
            warn!("talking head {entity}: the voice stream is {:.2} s behind the clock; the face holds its last frame", clock.time - have);
        }
        if run.task.is_some() || run.done {
            continue;
        }
        // the next step, when there is new audio or the end
        if matches!(speaker.plays, Plays::Unknown) {
            continue; // the face's module has not described the face yet
        }
        let Some(model_handle) = &speaker.model else {
            fail(&mut commands, entity, &mut state, &mut run, SpeechError::StreamNeedsModel);
            continue;
        };
        if let Some(e) = assets.not_loaded(AssetRole::Model, model_handle) {
            fail(&mut commands, entity, &mut state, &mut run, e);
            continue;
        }
        let Some(model) = assets.models.get(model_handle) else { continue };
        let (samples, finished) = {
            let mut input = voice.input();
            (std::mem::take(&mut input.pending), input.finished)
        };
        if samples.is_empty() && !finished {
            continue;
        }
        let Some(mut stream) = run.stream.take() else { continue };
        let model = model.0.clone();
        let encoders = cache.encoders.clone();
        run.task = Some(AsyncComputeTaskPool::get().spawn(async move {
            // the encoder loads on the task, as an inferred line's does, not in the frame
            let encoder = cached_encoder(&encoders, &model.meta().encoder)?;
            let out = stream.push_with(&*encoder, &model, &samples)?;
            let out = if finished {
                let rest = stream.finish_with(&*encoder, &model)?;
                voca::stream::join(&[out, rest])
            } else {
                out
            };
            let poses = stream.take_poses();
            Ok((stream, out, poses, finished))
        }));
    }
}

/// Starts the sound of each stream that plays itself once its first frames are out, and has the
/// head's clock follow it (on game time where it cannot play).
#[cfg(feature = "kira")]
pub(crate) fn play_pushed_sounds(
    mut output: NonSendMut<super::pushed::PushedOutput>,
    mut heads: Query<(Entity, &VoiceStream, &mut StreamRun, &LineState, &mut SpeechClock)>,
) {
    for (entity, voice, mut run, state, mut clock) in &mut heads {
        let Some(audio) = voice.pushed_audio() else { continue };
        if run.sound.is_some() || !matches!(state.0, LinePhase::Ready { .. }) {
            continue;
        }
        run.sound = Some(audio.clone());
        match output.play(audio) {
            Ok(()) => voice.follow(Playback::Pushed(super::pushed::PushedPlayback(audio.clone()))),
            Err(why) => {
                warn!("talking head {entity}: the voice stream's sound cannot play ({why}); the face runs on game time");
                clock.running = true;
            }
        }
    }
}
