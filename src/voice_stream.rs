//! Streamed voice lines: audio that arrives in pieces (a TTS engine, the network) drives a head
//! a fixed delay behind the sound, through the core's [`voca::stream::SpeechStream`].
//!
//! Insert a [`VoiceStream`] on a [`crate::talk::TalkingHead`] (or an
//! [`crate::arkit::ArkitFace`]) instead of a [`crate::talk::VoiceLine`], keep a clone, and push
//! mono samples (16 kHz, or the rate set in its [`StreamOptions`]) into it as they come, from
//! any thread; call [`VoiceStream::finish`] after
//! the last. The plugin runs the stream off the main thread. [`crate::talk::SpeechReady`] fires
//! once the first frames are out, [`VoiceStream::delay_s`] after the first audio arrived plus one
//! step's computation. Start the sound then, and hand its instance to [`VoiceStream::follow`]:
//! the head's [`crate::talk::SpeechClock`] follows the sound's position from then on (without a
//! sound instance, set the clock's `running` or its `time` yourself). The frames never
//! move in time, so the face follows the clock and cannot drift from the sound. If the clock
//! runs ahead of the frames (the audio arrives slower than real time), the face holds its last
//! frame, a warning is logged, and it catches up when frames arrive.
//!
//! Bad samples (NaN or infinite) or a failing model end the line with
//! [`crate::talk::SpeechFailed`] and a neutral face.

use std::sync::{Arc, Mutex, MutexGuard};

use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use bevy_kira_audio::AudioInstance;
use ndarray::{Array3, Axis, concatenate};
use voca::FPS;
use voca::anim::CodeClip;
use voca::stream::{SpeechStream, StreamOptions};

use crate::assets::VocaModelAsset;
use crate::talk::{ClipCache, LineClip, LineState, SpeechClock, SpeechFailed, SpeechReady};

/// A voice line that arrives in pieces. Clones share the same stream: keep one to push into.
#[derive(Component, Clone, Debug)]
pub struct VoiceStream {
    input: Arc<Mutex<StreamInput>>,
    options: StreamOptions,
}

#[derive(Debug, Default)]
struct StreamInput {
    pending: Vec<f32>,
    received: usize,
    finished: bool,
    instance: Option<Handle<AudioInstance>>,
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
        Self { input: Arc::default(), options }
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
    }

    /// Marks the end of the line: the last frames are computed and
    /// [`crate::talk::SpeechFinished`] fires when the clock passes the end.
    pub fn finish(&self) {
        self.input().finished = true;
    }

    /// The playing sound whose position drives the head's clock from now on (as a
    /// [`crate::talk::VoiceLine`]'s instance does): set it when the sound starts.
    pub fn follow(&self, instance: Handle<AudioInstance>) {
        self.input().instance = Some(instance);
    }

    /// The sound set by [`VoiceStream::follow`].
    pub fn instance(&self) -> Option<Handle<AudioInstance>> {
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

    /// How far behind the sound the frames are handed out, seconds (not counting computation).
    pub fn delay_s(&self) -> f32 {
        SpeechStream::new(self.options).map(|s| s.delay_s()).unwrap_or(f32::NAN)
    }
}

type StepResult = Result<(SpeechStream, Array3<f32>, bool), String>;

/// The plugin's side of a [`VoiceStream`]: the core stream (on the task while a step runs) and
/// the running step. The frames so far are the line's clip ([`LineState::Ready`]).
#[derive(Component)]
pub(crate) struct StreamRun {
    stream: Option<SpeechStream>,
    task: Option<Task<StepResult>>,
    done: bool,
    starved: bool,
}

/// A new or replaced stream starts from the beginning.
pub(crate) fn reset_streams(mut commands: Commands, mut heads: Query<(Entity, &VoiceStream, &mut SpeechClock), Changed<VoiceStream>>) {
    for (entity, voice, mut clock) in &mut heads {
        clock.time = 0.0;
        let run = match SpeechStream::new(voice.options) {
            Ok(stream) => {
                commands.entity(entity).insert(LineState::Waiting);
                StreamRun { stream: Some(stream), task: None, done: false, starved: false }
            }
            Err(e) => {
                let reason = format!("voice stream: {e}");
                warn!("talking head {entity}: {reason}; the face stays neutral");
                commands.entity(entity).insert(LineState::Failed(reason.clone()));
                commands.trigger(SpeechFailed { entity, reason });
                StreamRun { stream: None, task: None, done: true, starved: false }
            }
        };
        commands.entity(entity).insert(run);
    }
}

/// The frames a streamed line has so far.
fn frames_so_far(state: &LineState) -> Option<&Arc<CodeClip>> {
    match state {
        LineState::Ready { clip, .. } => clip.codes(),
        _ => None,
    }
}

fn fail(commands: &mut Commands, entity: Entity, state: &mut LineState, run: &mut StreamRun, reason: String) {
    warn!("talking head {entity}: {reason}; the face stays neutral");
    *state = LineState::Failed(reason.clone());
    run.done = true;
    commands.trigger(SpeechFailed { entity, reason });
}

/// Runs one step at a time per stream off the main thread, and hands the frames to the head.
#[allow(clippy::type_complexity)] // a Bevy system's query
pub(crate) fn run_streams(
    mut commands: Commands,
    cache: Res<ClipCache>,
    models: Res<Assets<VocaModelAsset>>,
    assets: Res<AssetServer>,
    mut heads: Query<(
        Entity,
        AnyOf<(&crate::talk::TalkingHead, &crate::arkit::ArkitFace)>,
        &VoiceStream,
        &mut StreamRun,
        &mut LineState,
        &SpeechClock,
    )>,
) {
    for (entity, (talking, arkit), voice, mut run, mut state, clock) in &mut heads {
        if matches!(*state, LineState::Failed(_)) {
            continue;
        }
        // a finished step: its frames join the line
        if let Some(task) = run.task.as_mut()
            && let Some(result) = check_ready(task)
        {
            run.task = None;
            match result {
                Ok((stream, new, finished)) => {
                    run.stream = Some(stream);
                    run.done = finished;
                    if new.len_of(Axis(0)) > 0 || finished {
                        let codes = match frames_so_far(&state) {
                            Some(so_far) => {
                                concatenate(Axis(0), &[so_far.codes.view(), new.view()]).expect("code blocks share their shape")
                            }
                            None => new,
                        };
                        let duration = if finished { codes.len_of(Axis(0)) as f32 / FPS } else { f32::INFINITY };
                        let clip = LineClip::Codes(Arc::new(CodeClip::new(codes, duration)));
                        match &mut *state {
                            LineState::Ready { clip: c, .. } => *c = clip,
                            _ => {
                                commands.trigger(SpeechReady { entity, duration });
                                *state = LineState::Ready { clip, started: false, finished: false };
                            }
                        }
                    }
                }
                Err(reason) => {
                    fail(&mut commands, entity, &mut state, &mut run, reason);
                    continue;
                }
            }
        }
        // the clock ahead of the frames: say so once
        let have = frames_so_far(&state).map_or(0, |c| c.frames()) as f32 / FPS;
        if !run.done && !run.starved && clock.time > have + 0.1 {
            run.starved = true;
            warn!("talking head {entity}: the voice stream is {:.2} s behind the clock; the face holds its last frame", clock.time - have);
        }
        if run.task.is_some() || run.done {
            continue;
        }
        // the next step, when there is new audio or the end
        let Some(model_handle) = talking.map(|t| &t.model).or(arkit.map(|a| &a.model)) else { continue };
        if crate::talk::is_unset(model_handle) {
            fail(&mut commands, entity, &mut state, &mut run, "a voice stream needs the head's model".into());
            continue;
        }
        if crate::talk::load_failed(&assets, model_handle.id().untyped()) {
            fail(&mut commands, entity, &mut state, &mut run, format!("model {:?} could not be loaded", model_handle.path()));
            continue;
        }
        let Some(model) = models.get(model_handle) else { continue };
        let (samples, finished) = {
            let mut input = voice.input();
            (std::mem::take(&mut input.pending), input.finished)
        };
        if samples.is_empty() && !finished {
            continue;
        }
        let Some(mut stream) = run.stream.take() else { continue };
        let model = model.0.clone();
        let encoders = cache.encoders();
        run.task = Some(AsyncComputeTaskPool::get().spawn(async move {
            // the encoder loads on the task, as an inferred line's does, not in the frame
            let encoder = crate::talk::cached_encoder(&encoders, &model.meta().encoder)?;
            let out = stream.push_with(&*encoder, &model, &samples).map_err(|e| format!("voice stream: {e}"))?;
            let out = if finished {
                let rest = stream.finish_with(&*encoder, &model).map_err(|e| format!("voice stream: {e}"))?;
                voca::stream::join(&[out, rest])
            } else {
                out
            };
            Ok((stream, out, finished))
        }));
    }
}
