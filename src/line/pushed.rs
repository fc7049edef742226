//! The sound of a streamed line, played by the plugin (feature `kira`): a kira sound fed from the
//! same pushes as the face, so a game that gets its audio in pieces (a TTS engine, voice chat)
//! hands each piece to one place and the lips and the sound cannot part.
//!
//! [`crate::VoiceStream::with_sound`] asks for it. When the stream's first frames are out
//! ([`crate::SpeechReady`]) the plugin starts the sound and the head's clock follows its position
//! ([`Playback::Pushed`]). Where the pushes run dry, the sound holds in silence rather than skip,
//! and the face holds with it; each sample is played once, at its place in the line, resampled to
//! the output's rate. Taking the stream off its head, replacing it or despawning the head fades
//! the sound out in [`STOP_FADE_S`].
//!
//! bevy_kira_audio plays decoded assets only, so these sounds go through the plugin's own kira
//! audio manager, opened when the first of them plays. Where no output device opens, the line
//! runs on game time and a warning says why.

use std::sync::{Arc, Mutex, MutexGuard};

use bevy::reflect::Reflect;
use kira::info::Info;
use kira::sound::{Sound, SoundData};
use kira::{AudioManager, AudioManagerSettings, DefaultBackend, Frame};

/// How long a stopped stream's sound takes to fade out, seconds (no click, well inside the
/// 0.1 s in which a stopped line's face is neutral).
pub const STOP_FADE_S: f64 = 0.01;

/// Played samples kept behind the play position (older ones are dropped as the line goes on).
pub(crate) const KEEP_PLAYED: usize = 4096;

#[derive(Debug, Default)]
pub(crate) struct Buffer {
    /// Samples not yet dropped, from sample `base` of the line.
    pub(crate) samples: Vec<f32>,
    base: usize,
    finished: bool,
    stop: bool,
    /// Samples of the line played so far (fractional where the output's rate differs).
    pub(crate) position: f64,
    started: bool,
    ended: bool,
}

impl Buffer {
    fn len(&self) -> usize {
        self.base + self.samples.len()
    }

    fn at(&self, i: usize) -> f32 {
        self.samples[i - self.base]
    }
}

/// The audio of a stream that plays itself: written by its pushes, read by its sound.
#[derive(Debug)]
pub struct PushedAudio {
    rate: u32,
    buffer: Mutex<Buffer>,
}

impl PushedAudio {
    /// An empty line of mono audio at `rate` Hz.
    pub(crate) fn new(rate: u32) -> Arc<Self> {
        Arc::new(PushedAudio { rate: rate.max(1), buffer: Mutex::default() })
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, Buffer> {
        // the audio thread and the pushers only copy samples under the lock
        self.buffer.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Adds samples (a sample that is not finite plays as silence; the face's stream reports it).
    pub(crate) fn push(&self, samples: &[f32]) {
        let mut b = self.lock();
        if !b.finished {
            b.samples.extend(samples.iter().map(|&s| if s.is_finite() { s.clamp(-1.0, 1.0) } else { 0.0 }));
        }
    }

    /// No samples follow: the sound ends after the last.
    pub(crate) fn finish(&self) {
        self.lock().finished = true;
    }

    /// Fades the sound out and ends it.
    pub(crate) fn stop(&self) {
        self.lock().stop = true;
    }

    /// Whether [`PushedAudio::stop`] was called.
    pub fn is_stopped(&self) -> bool {
        self.lock().stop
    }

    /// Where the sound is: `None` until the output first asks for it, then its position in
    /// seconds (held while the pushes run dry), and whether it has ended.
    pub(crate) fn progress(&self) -> (Option<f32>, bool) {
        let b = self.lock();
        (b.started.then(|| (b.position / f64::from(self.rate)) as f32), b.ended)
    }
}

/// The playing sound of a stream that plays itself ([`Playback::Pushed`]): clones name the same
/// sound.
#[derive(Clone, Debug, Reflect)]
#[reflect(opaque, Debug, PartialEq)]
pub struct PushedPlayback(pub(crate) Arc<PushedAudio>);

impl PartialEq for PushedPlayback {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl PushedPlayback {
    /// The audio it plays.
    pub fn audio(&self) -> &PushedAudio {
        &self.0
    }
}

/// What kira plays for a stream that plays itself: its audio from the first sample (an
/// output given to [`PushedOutput::with`] receives these).
pub struct PushedSoundData(pub(crate) Arc<PushedAudio>);

impl SoundData for PushedSoundData {
    type Error = std::convert::Infallible;
    type Handle = ();

    fn into_sound(self) -> Result<(Box<dyn Sound>, Self::Handle), Self::Error> {
        Ok((Box::new(PushedSound { audio: self.0, gain: 1.0 }), ()))
    }
}

struct PushedSound {
    audio: Arc<PushedAudio>,
    /// 1 while playing, falling to 0 over [`STOP_FADE_S`] once stopped.
    gain: f64,
}

impl Sound for PushedSound {
    fn process(&mut self, out: &mut [Frame], dt: f64, _info: &Info) {
        let rate = f64::from(self.audio.rate);
        let mut b = self.audio.lock();
        b.started = true;
        let step = dt * rate;
        for frame in out.iter_mut() {
            if b.stop {
                self.gain -= dt / STOP_FADE_S;
            }
            let i = b.position.floor() as usize;
            if self.gain <= 0.0 || (b.finished && i >= b.len()) {
                b.ended = true;
                *frame = Frame::ZERO;
                continue;
            }
            let value = if i + 1 < b.len() {
                let t = (b.position - i as f64) as f32;
                b.at(i) + t * (b.at(i + 1) - b.at(i))
            } else if b.finished {
                b.at(i) // the last sample
            } else {
                // the pushes have run dry: hold, in silence, until more arrive
                *frame = Frame::ZERO;
                continue;
            };
            *frame = Frame::from_mono(value * self.gain as f32);
            b.position += step;
        }
        let played = (b.position.floor() as usize).saturating_sub(b.base);
        if played > 2 * KEEP_PLAYED {
            let drop = played - KEEP_PLAYED;
            b.samples.drain(..drop);
            b.base += drop;
        }
    }

    // kira's "finished" is the buffer's `ended` (its `finished` means: no more pushes)
    #[allow(clippy::misnamed_getters)]
    fn finished(&self) -> bool {
        self.audio.lock().ended
    }
}

/// Where pushed sounds are played: the plugin's own kira audio manager, opened on first use
/// (any other output, as a test's mock backend, through [`PushedOutput::with`]).
#[derive(Default)]
pub struct PushedOutput {
    output: Option<Box<dyn PlayPushed>>,
    failed: Option<String>,
}

/// An output that can play a pushed sound.
pub trait PlayPushed: std::any::Any {
    /// Starts playing `audio`.
    fn play(&mut self, audio: PushedSoundData) -> Result<(), String>;
}

impl<B: kira::backend::Backend + 'static> PlayPushed for AudioManager<B> {
    fn play(&mut self, audio: PushedSoundData) -> Result<(), String> {
        AudioManager::play(self, audio).map(|_| ()).map_err(|e| e.to_string())
    }
}

impl PushedOutput {
    /// Plays pushed sounds through `output` (a kira manager on another backend).
    pub fn with(output: impl PlayPushed) -> Self {
        PushedOutput { output: Some(Box::new(output)), failed: None }
    }

    /// The output, when it is one of type `T`.
    pub fn get_mut<T: PlayPushed>(&mut self) -> Option<&mut T> {
        let out: &mut dyn std::any::Any = self.output.as_deref_mut()?;
        out.downcast_mut::<T>()
    }

    pub(crate) fn play(&mut self, audio: &Arc<PushedAudio>) -> Result<(), String> {
        if let Some(why) = &self.failed {
            return Err(why.clone());
        }
        if self.output.is_none() {
            match AudioManager::<DefaultBackend>::new(AudioManagerSettings::default()) {
                Ok(manager) => self.output = Some(Box::new(manager)),
                Err(e) => {
                    let why = format!("no audio output: {e}");
                    self.failed = Some(why.clone());
                    return Err(why);
                }
            }
        }
        self.output.as_mut().expect("opened above").play(PushedSoundData(audio.clone()))
    }
}
