//! Streaming inference: codes from audio that arrives in pieces (a TTS engine or the network),
//! a fixed short delay behind the sound.
//!
//! The speech encoder is not causal (Whisper attends over its whole input) and the network reads
//! W = 16 frames around each output frame, so a frame is final only once some audio after it has
//! arrived. [`SpeechStream`] runs the pipeline in fixed steps of [`StreamOptions::hop_s`] over the
//! last [`StreamOptions::context_s`] seconds of audio and hands out each 60 fps frame once, as
//! soon as [`StreamOptions::lookahead_s`] of audio after it is in:
//!
//! - the frames handed out never change, and frame `j` always describes the audio around
//!   `j / 60` s of the stream: the face cannot drift from the sound, however long the stream;
//! - the steps sit at fixed positions in the stream, so the output does not depend on how the
//!   caller cuts the audio (one sample at a time or a second at a time give the same codes);
//! - [`SpeechStream::finish`] ends the stream and hands out the rest, so a finished stream has
//!   exactly the frames of the whole clip run at once ([`crate::net::frame_count`]).
//!
//! A player that starts the sound [`SpeechStream::delay_s`] after its first samples arrived
//! always has the face's frame for what it plays (plus the time one step takes to compute).
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use voca::prelude::*;
//! use voca::stream::{SpeechStream, StreamOptions};
//!
//! let pipeline = Pipeline::for_model(VocaModel::load("assets/models/voca-default.onnx")?)?;
//! let mut stream = SpeechStream::new(StreamOptions::default())?;
//! # let chunks: Vec<Vec<f32>> = Vec::new();
//! for chunk in chunks {
//!     // mono samples at the options' rate (16 kHz by default), any chunk size
//!     let codes = stream.push(&pipeline, &chunk)?; // [new frames, 8 styles, 50]
//!     # let _ = codes;
//! }
//! let rest = stream.finish(&pipeline)?;
//! # let _ = rest;
//! # Ok(())
//! # }
//! ```

use std::ops::Range;

mod live;
pub use live::{Live, is_live, lookahead_s as live_lookahead_s};

use ndarray::{Array3, Axis, concatenate};
use thiserror::Error;

use crate::audio::{AudioClip, resample};
use crate::features::{FeatureError, SpeechEncoder};
use crate::net::{FrameWindows, ModelError, VocaModel, frame_count};
use crate::pipeline::{Pipeline, PipelineError};
use crate::prosody::{Prosody, ProsodyConfig, ProsodyPose, ProsodyStream, SpeakerLevel};
use crate::{CODE_DIM, FPS, NUM_STYLES, SAMPLE_RATE, WINDOW};

/// How much earlier than the codes a frame's prosodic pose is taken as final, seconds.
const POSE_MARGIN_S: f32 = 0.005;

/// Samples per 0.1 s: the grid on which both the encoder's 50 fps frames and the 60 fps output
/// frames start together, so a step's window starts on it.
const GRID: usize = SAMPLE_RATE as usize / 10;

/// How a [`SpeechStream`] trades delay against agreement with the whole clip run at once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StreamOptions {
    /// Audio between two steps, seconds (rounded to 0.1 s; default 0.2).
    pub hop_s: f32,
    /// Audio before the newest frames that each step re-reads, seconds (default 3.0): the
    /// encoder's view of the past. Each step's cost grows with it.
    pub context_s: f32,
    /// Audio after a frame that must have arrived before the frame is handed out, seconds
    /// (default 0.3; at least the network's half window, 8/60 s).
    pub lookahead_s: f32,
    /// Sample rate of the pushed audio, Hz (default 16 000; any multiple of 10 Hz up to
    /// 384 kHz, e.g. a TTS engine's 22 050 or 24 000). Each step resamples its window to the
    /// model's 16 kHz, so the stream needs no resampler state of its own.
    pub sample_rate: u32,
    /// Whether the stream also finds the voice's prosody (head nods and brow raises on its
    /// stressed syllables, [`crate::prosody::ProsodyStream`]) for the frames it hands out
    /// ([`SpeechStream::take_poses`]; default true).
    pub prosody: bool,
}

impl Default for StreamOptions {
    fn default() -> Self {
        Self { hop_s: 0.2, context_s: 3.0, lookahead_s: 0.3, sample_rate: SAMPLE_RATE, prosody: true }
    }
}

/// Why a stream refused its input or its options.
#[derive(Debug, Error)]
pub enum StreamError {
    /// The options cannot work.
    #[error("stream options: {0}")]
    Options(String),
    /// A sample is NaN or infinite.
    #[error("stream input: sample {index} of the stream is {value}, not a finite number")]
    NotFinite {
        /// Index of the sample in the whole stream.
        index: usize,
        /// The value.
        value: f32,
    },
    /// Audio after [`SpeechStream::finish`].
    #[error("stream input: the stream is finished; start a new one")]
    Finished,
    /// The pipeline failed on a step.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

impl From<FeatureError> for StreamError {
    fn from(e: FeatureError) -> Self {
        StreamError::Pipeline(e.into())
    }
}

impl From<ModelError> for StreamError {
    fn from(e: ModelError) -> Self {
        StreamError::Pipeline(e.into())
    }
}

/// Codes of a stream of mono audio, frame by frame as they become final (module docs).
#[derive(Clone, Debug)]
pub struct SpeechStream {
    hop: usize,
    context: usize,
    lookahead: usize,
    /// Sample rate of the input.
    rate: u32,
    /// The input samples from `buf_start` (a 16 kHz position on the 0.1 s grid) on.
    buf: Vec<f32>,
    buf_start: usize,
    /// Input samples received.
    received: usize,
    /// End of the next step, samples.
    next_step: usize,
    /// Frames handed out.
    emitted: usize,
    finished: bool,
    /// The incremental state, for a live model ([`is_live`]).
    live: Option<Box<Live>>,
    /// A live model's look-ahead, seconds.
    live_lookahead: f32,
    /// Whether to find the prosody ([`StreamOptions::prosody`]).
    with_prosody: bool,
    /// The prosody, from the first push on.
    prosody: Option<Box<ProsodyStream>>,
    /// What an earlier stream learnt of the speaker, for the prosody ([`SpeechStream::with_speaker`]).
    speaker: Option<SpeakerLevel>,
}

impl SpeechStream {
    /// A new stream.
    pub fn new(opts: StreamOptions) -> Result<Self, StreamError> {
        let sr = SAMPLE_RATE as f32;
        let finite = [opts.hop_s, opts.context_s, opts.lookahead_s].iter().all(|v| v.is_finite());
        if !finite {
            return Err(StreamError::Options(format!("{opts:?} has a value that is not a number")));
        }
        let hop = ((opts.hop_s * 10.0).round().max(1.0) as usize) * GRID;
        let lookahead = (opts.lookahead_s * sr).round() as usize;
        let context = (opts.context_s * sr).round() as usize;
        let half_window = (WINDOW / 2) as f32 / FPS;
        if opts.lookahead_s < half_window {
            return Err(StreamError::Options(format!(
                "lookahead {} s is shorter than the network's half window ({half_window:.3} s)",
                opts.lookahead_s
            )));
        }
        let rate = opts.sample_rate;
        if rate == 0 || !rate.is_multiple_of(10) || rate > 384_000 {
            return Err(StreamError::Options(format!("sample rate {rate} Hz: expected a multiple of 10 Hz up to 384 kHz")));
        }
        if context < hop + lookahead + GRID * 5 {
            return Err(StreamError::Options(format!(
                "context {} s must exceed hop + lookahead + 0.5 s ({:.1} s)",
                opts.context_s,
                (hop + lookahead) as f32 / sr + 0.5
            )));
        }
        Ok(Self {
            hop,
            context,
            lookahead,
            rate,
            buf: Vec::new(),
            buf_start: 0,
            received: 0,
            next_step: hop,
            emitted: 0,
            finished: false,
            live: None,
            live_lookahead: 0.0,
            with_prosody: opts.prosody,
            prosody: None,
            speaker: None,
        })
    }

    /// A stream for `model`: incremental ([`Live`]) when it is a live model, whose delay is its
    /// look-ahead and whose options other than the sample rate do not apply; otherwise
    /// [`SpeechStream::new`]. A stream made by `new` becomes live at its first push of a live
    /// model.
    pub fn for_model(opts: StreamOptions, model: &VocaModel) -> Result<Self, StreamError> {
        let mut s = Self::new(opts)?;
        if is_live(model) {
            s.go_live(model);
        }
        Ok(s)
    }

    /// Runs the stream incrementally from now on, for the live model `model`.
    fn go_live(&mut self, model: &VocaModel) {
        self.live = Some(Box::new(Live::new(model, self.rate)));
        self.live_lookahead = live::lookahead_s(model);
    }

    /// Whether the stream runs incrementally (a live model).
    pub fn is_live(&self) -> bool {
        self.live.is_some()
    }

    /// Audio after a frame needed before the frame is handed out, seconds.
    pub fn lookahead_s(&self) -> f32 {
        if self.live.is_some() { self.live_lookahead } else { self.lookahead as f32 / SAMPLE_RATE as f32 }
    }

    /// The longest time between a sample arriving and the frame that shows it being handed out,
    /// seconds, not counting computation: a step's hop plus the lookahead.
    pub fn delay_s(&self) -> f32 {
        if self.live.is_some() {
            return self.live_lookahead;
        }
        (self.hop + self.lookahead) as f32 / SAMPLE_RATE as f32
    }

    /// Frames handed out so far; the next frame handed out is this one.
    pub fn frames_emitted(&self) -> usize {
        self.live.as_ref().map_or(self.emitted, |l| l.emitted())
    }

    /// The prosodic poses (head nods, brow raises) of the frames handed out since the last call,
    /// one per frame in order; empty without [`StreamOptions::prosody`]. Together with the codes
    /// they are the face: a pose handed out never changes, and a finished stream's poses are
    /// [`crate::prosody::Prosody::from_accents`] of its accents.
    pub fn take_poses(&mut self) -> Vec<ProsodyPose> {
        let upto = self.frames_emitted();
        self.prosody.as_mut().map(|p| p.take_poses(upto)).unwrap_or_default()
    }

    /// The stream's prosody starts from what an earlier stream of the same speaker learnt
    /// ([`SpeechStream::speaker_level`] of that stream): its first syllables are scored against the
    /// speaker's level instead of setting it (`voca::prosody::ProsodyStream::with_speaker`).
    pub fn with_speaker(mut self, level: SpeakerLevel) -> Self {
        self.speaker = Some(level);
        self
    }

    /// What the stream's prosody has learnt of its speaker so far, to carry into the speaker's
    /// next stream; `None` without [`StreamOptions::prosody`].
    pub fn speaker_level(&self) -> Option<SpeakerLevel> {
        match &self.prosody {
            Some(p) => Some(p.speaker()),
            None => self.with_prosody.then(|| self.speaker.clone().unwrap_or_default()),
        }
    }

    /// What the stream knows of the voice's prosody so far (after [`SpeechStream::finish`], the
    /// whole line's as streamed); `None` without [`StreamOptions::prosody`] or before the first
    /// push.
    pub fn prosody(&self) -> Option<Prosody> {
        self.prosody.as_ref().map(|p| p.prosody())
    }

    /// Seconds of audio received.
    pub fn seconds_received(&self) -> f32 {
        (self.received as f64 / f64::from(self.rate)) as f32
    }

    /// The input sample at a 16 kHz position on the 0.1 s grid (exact: the rate is a multiple
    /// of 10 Hz).
    fn input_index(&self, at: usize) -> usize {
        (at as u64 * u64::from(self.rate) / u64::from(SAMPLE_RATE)) as usize
    }

    /// Input received, as 16 kHz samples.
    fn received_16k(&self) -> usize {
        (self.received as u64 * u64::from(SAMPLE_RATE) / u64::from(self.rate)) as usize
    }

    /// Adds mono samples (at [`StreamOptions::sample_rate`]) and returns the codes `[n, 8, 50]`
    /// of the frames that became final (often none). Non-finite samples are refused and the
    /// stream is left as it was.
    pub fn push(&mut self, pipeline: &Pipeline, samples: &[f32]) -> Result<Array3<f32>, StreamError> {
        self.push_with(&*pipeline.encoder, &pipeline.model, samples)
    }

    /// [`SpeechStream::push`] with an encoder and a model held apart (they must agree, as
    /// [`Pipeline::new`] checks).
    pub fn push_with(&mut self, encoder: &dyn SpeechEncoder, model: &VocaModel, samples: &[f32]) -> Result<Array3<f32>, StreamError> {
        if self.finished {
            return Err(StreamError::Finished);
        }
        if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
            return Err(StreamError::NotFinite { index: self.received + i, value: samples[i] });
        }
        if self.live.is_none() && self.received == 0 && is_live(model) {
            self.go_live(model);
        }
        if self.with_prosody {
            // a frame's pose is final once the frame's codes can be: at the stream's look-ahead
            // (less a little, so the poses are never behind the codes)
            let lookahead = (self.lookahead_s() - POSE_MARGIN_S).max(0.0);
            let (rate, speaker) = (self.rate, &mut self.speaker);
            self.prosody
                .get_or_insert_with(|| {
                    Box::new(ProsodyStream::new(rate, lookahead, ProsodyConfig::default()).with_speaker(speaker.take().unwrap_or_default()))
                })
                .push(samples);
        }
        if let Some(live) = &mut self.live {
            self.received += samples.len();
            return Ok(live.push(model, samples)?);
        }
        self.buf.extend_from_slice(samples);
        self.received += samples.len();
        let mut out = Vec::new();
        while self.next_step + self.lookahead <= self.received_16k() {
            let end = self.next_step + self.lookahead;
            let last = ((self.next_step as f32 / SAMPLE_RATE as f32) * FPS).floor() as usize;
            let end_in = self.input_index(end);
            out.push(self.step(encoder, model, end, end_in, last)?);
            self.next_step += self.hop;
            self.forget();
        }
        Ok(join(&out))
    }

    /// Ends the stream: the codes of every frame not yet handed out, up to the frame count of
    /// the whole clip ([`frame_count`]).
    pub fn finish(&mut self, pipeline: &Pipeline) -> Result<Array3<f32>, StreamError> {
        self.finish_with(&*pipeline.encoder, &pipeline.model)
    }

    /// [`SpeechStream::finish`] with an encoder and a model held apart.
    pub fn finish_with(&mut self, encoder: &dyn SpeechEncoder, model: &VocaModel) -> Result<Array3<f32>, StreamError> {
        if self.finished {
            return Err(StreamError::Finished);
        }
        self.finished = true;
        if let Some(p) = &mut self.prosody {
            p.finish();
        }
        if self.received == 0 {
            return Ok(no_codes());
        }
        if let Some(live) = &mut self.live {
            return Ok(live.finish(model)?);
        }
        let total = frame_count(self.seconds_received());
        if self.emitted >= total {
            return Ok(no_codes());
        }
        self.step(encoder, model, self.received_16k(), self.received, total)
    }

    /// One step: encodes the audio from `end − context` (16 kHz positions, the start on the
    /// 0.1 s grid) to `end` (input sample `end_in`) and returns the codes of frames
    /// `emitted..last`.
    fn step(
        &mut self,
        encoder: &dyn SpeechEncoder,
        model: &VocaModel,
        end: usize,
        end_in: usize,
        last: usize,
    ) -> Result<Array3<f32>, StreamError> {
        let start = (end.saturating_sub(self.context) / GRID * GRID).max(self.buf_start);
        let (from, base) = (self.input_index(start), self.input_index(self.buf_start));
        let window = &self.buf[from - base..end_in - base];
        let samples = if self.rate == SAMPLE_RATE { window.to_vec() } else { resample(window, self.rate, SAMPLE_RATE) };
        let clip = AudioClip::new(samples, SAMPLE_RATE);
        let features = encoder.encode(&clip)?;
        let windows = FrameWindows::from_features(&features);
        let first = start / GRID * 6; // 60 fps frames per 0.1 s
        let last = last.min(first + windows.len());
        if last <= self.emitted {
            return Ok(no_codes());
        }
        let local: Range<usize> = self.emitted - first..last - first;
        let codes = model.codes_range(&windows, local)?;
        self.emitted = last;
        Ok(codes)
    }

    /// Drops samples no future step reads.
    fn forget(&mut self) {
        let keep_from = (self.next_step + self.lookahead).saturating_sub(self.context) / GRID * GRID;
        if keep_from > self.buf_start + self.context {
            let drop = self.input_index(keep_from) - self.input_index(self.buf_start);
            self.buf.drain(..drop);
            self.buf_start = keep_from;
        }
    }
}

/// Codes `[frames, 8, 50]` of no frames.
pub fn no_codes() -> Array3<f32> {
    Array3::zeros((0, NUM_STYLES, CODE_DIM))
}

/// The code blocks a stream handed out, one after the other: `[Σ frames, 8, 50]`.
pub fn join(parts: &[Array3<f32>]) -> Array3<f32> {
    if parts.is_empty() {
        return no_codes();
    }
    let views: Vec<_> = parts.iter().map(|p| p.view()).collect();
    concatenate(Axis(0), &views).expect("code blocks share their shape")
}

/// What streaming a whole clip cost ([`stream_clip`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StreamStats {
    /// Audio after a frame needed before the frame is handed out, seconds.
    pub lookahead_s: f32,
    /// The stream's delay behind the sound, not counting computation ([`SpeechStream::delay_s`]).
    pub delay_s: f32,
    /// The slowest `push` (one step at the most, for chunks up to a hop), seconds.
    pub slowest_push_s: f64,
    /// All `push` and `finish` time per second of audio, seconds.
    pub cpu_per_audio_s: f64,
    /// Chunks pushed.
    pub chunks: usize,
}

impl StreamStats {
    /// From a sample's arrival to its frame being available, at the slowest step: the delay
    /// plus the slowest push, seconds.
    pub fn latency_s(&self) -> f64 {
        f64::from(self.delay_s) + self.slowest_push_s
    }
}

/// A whole clip streamed as a game streams it: its samples pushed `chunk` at a time (at the
/// options' sample rate), then [`SpeechStream::finish`]: the frames a live stream shows (with
/// the prosody it found, [`StreamOptions::prosody`]), and what computing them cost. The clip
/// must be at the options' rate.
pub fn stream_clip(
    pipeline: &Pipeline,
    clip: &AudioClip,
    chunk: usize,
    opts: StreamOptions,
) -> Result<(crate::anim::CodeClip, StreamStats), StreamError> {
    if clip.sample_rate != opts.sample_rate {
        return Err(StreamError::Options(format!("a clip at {} Hz streamed at {} Hz", clip.sample_rate, opts.sample_rate)));
    }
    let mut stream = SpeechStream::for_model(opts, &pipeline.model)?;
    let mut parts = Vec::new();
    let mut stats = StreamStats { lookahead_s: stream.lookahead_s(), delay_s: stream.delay_s(), ..Default::default() };
    let mut total = 0.0;
    for piece in clip.samples.chunks(chunk.max(1)) {
        let t = std::time::Instant::now();
        parts.push(stream.push(pipeline, piece)?);
        let s = t.elapsed().as_secs_f64();
        total += s;
        stats.slowest_push_s = stats.slowest_push_s.max(s);
        stats.chunks += 1;
    }
    let t = std::time::Instant::now();
    parts.push(stream.finish(pipeline)?);
    total += t.elapsed().as_secs_f64();
    stats.cpu_per_audio_s = total / f64::from(clip.duration()).max(1e-9);
    let mut out = crate::anim::CodeClip::new(join(&parts), clip.duration());
    out.prosody = stream.prosody().map(std::sync::Arc::new);
    Ok((out, stats))
}
