//! Prosody of a stream: the same measures, accents and bumps as [`super::analyse`], found as the
//! audio arrives, so a streamed line nods as a whole line does.
//!
//! Every frame is measured once, as soon as the audio it reads is in. What a whole line looks
//! at on both sides, a stream looks at behind it only:
//!
//! - the speech gate's loud level is the 95th percentile of the voiced frames so far;
//! - the speaker's running medians (pitch, loudness) are over the 3 s up to the frame being
//!   decided, and score no peak before they hold 0.75 s of speech (the first syllables of a
//!   stream set the speaker's level, unless an earlier stream of the same speaker carries it
//!   over: [`ProsodyStream::with_speaker`]);
//! - a peak is decided as soon as its energy has fallen by `min_prominence_db` after it (at least
//!   `PEAK_RADIUS` frames later, at most `DIP_RADIUS`), and of two peaks closer than `min_gap`
//!   the later replaces the earlier only while the earlier's bump has not begun to be handed out.
//!
//! A frame's pose is final once the audio `lookahead` seconds after it is in: an accent decided
//! later has its bump begin no earlier than the first frame not yet final, moving its top after
//! the syllable by as much as the stream learns of it too late. With 0.3 s of look-ahead (the
//! Whisper model's stream) the bumps are where a whole line puts them; with the live model's
//! 89 ms they top about 0.2 s after their syllables. All of it depends on the audio alone, not
//! on how it was cut into pushes; and the poses handed out are [`Prosody::from_accents`] of the
//! stream's accents, frame for frame.

use super::pitch::{FrameAnalyser, SILENT_DB};
use super::{
    Accent, DIP_RADIUS, MEDIAN_RADIUS, PEAK_RADIUS, PITCH_RADIUS, Prosody, ProsodyConfig, ProsodyPose, SMOOTH_RADIUS, accent_strength,
    energy_at, is_peak, median, pose_at, prominence, smoothed,
};
use crate::FPS;

/// Speech frames the running medians need before a peak is scored against them (0.75 s): the
/// first syllables of a stream set the speaker's level instead of standing out from it.
const MIN_HISTORY: usize = 45;
/// Bins of the voiced-energy histogram per dB (from [`SILENT_DB`] to 0 dBFS).
const BINS_PER_DB: f32 = 10.0;

/// Prosody of audio that arrives in pieces (module docs).
#[derive(Clone)]
pub struct ProsodyStream {
    config: ProsodyConfig,
    rate: u32,
    /// Seconds of audio after a frame that make its pose final.
    lookahead: f64,
    analyser: FrameAnalyser,
    /// Input samples from `buf_start` on.
    buf: Vec<f32>,
    buf_start: usize,
    received: usize,
    finished: bool,
    energy_db: Vec<f32>,
    f0: Vec<f32>,
    aperiodicity: Vec<f32>,
    speech: Vec<bool>,
    smooth: Vec<f32>,
    /// Histogram of the voiced frames' energy, for the gate's loud level.
    voiced_energy: Vec<u32>,
    voiced_count: usize,
    /// The next frame to be tested as a peak.
    next_peak: usize,
    /// Peaks waiting for their energy to fall.
    pending: Vec<usize>,
    accents: Vec<Accent>,
    /// The energy-peak time of each accent (its `time` may be later).
    syllables: Vec<f32>,
    /// Poses handed out.
    handed: usize,
    /// What earlier streams of the same speaker left ([`ProsodyStream::with_speaker`]).
    speaker: SpeakerLevel,
}

/// What a stream has learnt of its speaker, to carry into the speaker's next stream
/// ([`ProsodyStream::speaker`], [`ProsodyStream::with_speaker`]): the energy of the voiced frames
/// (for the speech gate's loud level) and the pitch and energy of the last 3 s of speech frames
/// (for the running medians), so that the next line's first syllables are scored against the
/// speaker's level instead of setting it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpeakerLevel {
    /// Histogram of the voiced frames' energy ([`BINS_PER_DB`] bins per dB from silence).
    voiced_energy: Vec<u32>,
    /// Pitch (Hz) and smoothed energy (dB) of the last speech frames, oldest first.
    recent: Vec<(f32, f32)>,
}

impl SpeakerLevel {
    /// Whether it knows nothing yet.
    pub fn is_empty(&self) -> bool {
        self.recent.is_empty() && self.voiced_energy.iter().all(|n| *n == 0)
    }
}

impl std::fmt::Debug for ProsodyStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ProsodyStream")
            .field("rate", &self.rate)
            .field("lookahead", &self.lookahead)
            .field("received", &self.received)
            .field("frames", &self.energy_db.len())
            .field("accents", &self.accents.len())
            .field("handed", &self.handed)
            .field("finished", &self.finished)
            .finish()
    }
}

impl ProsodyStream {
    /// A stream of mono audio at `rate` Hz whose poses become final `lookahead` seconds of audio
    /// after their frames (use the face's own look-ahead, e.g.
    /// [`crate::stream::SpeechStream::lookahead_s`]).
    pub fn new(rate: u32, lookahead: f32, config: ProsodyConfig) -> Self {
        let analyser = FrameAnalyser::new(rate, config.min_f0, config.max_f0);
        let bins = (-SILENT_DB * BINS_PER_DB) as usize + 1;
        ProsodyStream {
            rate: rate.max(1),
            lookahead: if lookahead.is_finite() { f64::from(lookahead.max(0.0)) } else { 0.0 },
            analyser,
            config,
            buf: Vec::new(),
            buf_start: 0,
            received: 0,
            finished: false,
            energy_db: Vec::new(),
            f0: Vec::new(),
            aperiodicity: Vec::new(),
            speech: Vec::new(),
            smooth: Vec::new(),
            voiced_energy: vec![0; bins],
            voiced_count: 0,
            next_peak: 0,
            pending: Vec::new(),
            accents: Vec::new(),
            syllables: Vec::new(),
            handed: 0,
            speaker: SpeakerLevel::default(),
        }
    }

    /// The same stream, starting from what an earlier stream learnt of the speaker
    /// ([`ProsodyStream::speaker`]): its loud level and the last 3 s of its speech frames count as
    /// heard before this stream's first sample. Call it before the first push.
    pub fn with_speaker(mut self, speaker: SpeakerLevel) -> Self {
        if speaker.voiced_energy.len() == self.voiced_energy.len() {
            self.voiced_count = speaker.voiced_energy.iter().map(|n| *n as usize).sum();
            self.voiced_energy.clone_from(&speaker.voiced_energy);
        }
        self.speaker = speaker;
        self
    }

    /// What this stream (and those it carried on from) has learnt of its speaker so far.
    pub fn speaker(&self) -> SpeakerLevel {
        let keep = 2 * MEDIAN_RADIUS;
        let mut own: Vec<(f32, f32)> =
            (0..self.smooth.len()).rev().filter(|&j| self.f0[j] > 0.0).take(keep).map(|j| (self.f0[j], self.smooth[j])).collect();
        own.reverse();
        let carried = &self.speaker.recent[self.speaker.recent.len().saturating_sub(keep - own.len())..];
        SpeakerLevel { voiced_energy: self.voiced_energy.clone(), recent: carried.iter().copied().chain(own).collect() }
    }

    /// The sample rate, Hz.
    pub fn sample_rate(&self) -> u32 {
        self.rate
    }

    /// The stressed syllables found so far, in time order (the last may still be replaced by a
    /// stronger one within `min_gap`, until its bump begins).
    pub fn accents(&self) -> &[Accent] {
        &self.accents
    }

    /// Frames measured so far.
    pub fn frames_measured(&self) -> usize {
        self.energy_db.len()
    }

    /// Frames whose pose is final: those with `lookahead` of audio after them, all of them once
    /// the stream is finished.
    pub fn frames_final(&self) -> usize {
        if self.finished {
            return self.energy_db.len();
        }
        self.final_at(self.received)
    }

    /// Frames final when `samples` have arrived: those at or before `samples / rate − lookahead`.
    fn final_at(&self, samples: usize) -> usize {
        let t = samples as f64 / f64::from(self.rate) - self.lookahead;
        if t < 0.0 { 0 } else { (t * f64::from(FPS)).floor() as usize + 1 }
    }

    /// The input sample at the centre of frame `i` (as [`super::analyse`] places it).
    fn centre(&self, i: usize) -> usize {
        (i as f64 * f64::from(self.rate) / f64::from(FPS)).round() as usize
    }

    /// Adds mono samples (non-finite ones count as silence) and measures every frame whose
    /// audio is now in.
    pub fn push(&mut self, samples: &[f32]) {
        if self.finished {
            return;
        }
        self.buf.extend(samples.iter().map(|s| if s.is_finite() { *s } else { 0.0 }));
        self.received += samples.len();
        let reach = self.analyser.reach();
        loop {
            let m = self.energy_db.len();
            let needs = self.centre(m) + reach;
            if needs > self.received {
                break;
            }
            self.measure(m);
            self.advance(needs, false);
        }
        self.forget();
    }

    /// Ends the stream: the last frames (of [`crate::net::frame_count`] for the audio received)
    /// are measured with silence after the end, and every peak left is decided.
    pub fn finish(&mut self) {
        if self.finished {
            return;
        }
        let total = if self.received == 0 { 0 } else { crate::net::frame_count((self.received as f64 / f64::from(self.rate)) as f32) };
        while self.energy_db.len() < total {
            let m = self.energy_db.len();
            self.measure(m);
        }
        self.finished = true;
        self.advance(self.received, true);
    }

    /// Poses of the frames from the last one handed out up to `upto` (at most the final
    /// ones), computed from the accents found so far.
    pub fn take_poses(&mut self, upto: usize) -> Vec<ProsodyPose> {
        let to = upto.min(self.frames_final());
        let from = self.handed.min(to);
        self.handed = self.handed.max(to);
        (from..to).map(|i| pose_at(&self.accents, i as f32 / FPS, &self.config)).collect()
    }

    /// What the stream knows: measures of the frames so far, its accents and the poses of its
    /// final frames (after [`ProsodyStream::finish`], the whole line's prosody as streamed).
    pub fn prosody(&self) -> Prosody {
        let frames = self.frames_final();
        Prosody {
            fps: FPS,
            duration: (self.received as f64 / f64::from(self.rate)) as f32,
            energy_db: self.energy_db.clone(),
            f0: self.f0.clone(),
            aperiodicity: self.aperiodicity.clone(),
            speech: self.speech.clone(),
            accents: self.accents.clone(),
            poses: (0..frames).map(|i| pose_at(&self.accents, i as f32 / FPS, &self.config)).collect(),
        }
    }

    /// Measures frame `m` (the next one) and gates it as speech.
    fn measure(&mut self, m: usize) {
        let centre = self.centre(m);
        let mm = self.analyser.measure(&self.buf, self.buf_start, centre);
        let c = &self.config;
        let voiced = c.voiced(&mm);
        if voiced {
            let bin = ((mm.energy_db - SILENT_DB) * BINS_PER_DB).round().clamp(0.0, (self.voiced_energy.len() - 1) as f32) as usize;
            self.voiced_energy[bin] += 1;
            self.voiced_count += 1;
        }
        let gate = c.floor_db.max(self.loud_db() - c.range_db);
        let speech = voiced && mm.energy_db >= gate;
        self.energy_db.push(mm.energy_db);
        self.f0.push(if speech { mm.f0 } else { 0.0 });
        self.aperiodicity.push(mm.aperiodicity);
        self.speech.push(speech);
    }

    /// The 95th percentile of the voiced frames' energy so far, dB.
    fn loud_db(&self) -> f32 {
        if self.voiced_count == 0 {
            return SILENT_DB;
        }
        let rank = ((self.voiced_count as f32 * 0.95) as usize).min(self.voiced_count - 1);
        let mut seen = 0usize;
        for (bin, n) in self.voiced_energy.iter().enumerate() {
            seen += *n as usize;
            if seen > rank {
                return SILENT_DB + bin as f32 / BINS_PER_DB;
            }
        }
        0.0
    }

    /// After a frame was measured, with `now` samples in (the frame's audio, or the end): the
    /// smoothed energy that can be computed, the peaks that can be tested and decided.
    fn advance(&mut self, now: usize, end: bool) {
        let n = self.energy_db.len();
        // smoothed energy of frame i needs frame i + SMOOTH_RADIUS (or the end)
        let smooth_upto = if end { n } else { n.saturating_sub(SMOOTH_RADIUS) };
        while self.smooth.len() < smooth_upto {
            let i = self.smooth.len();
            self.smooth.push(smoothed(&self.energy_db, i));
        }
        let s = self.smooth.len();
        // a peak needs PEAK_RADIUS smoothed frames after it (or the end)
        let test_upto = if end { s } else { s.saturating_sub(PEAK_RADIUS) };
        while self.next_peak < test_upto {
            let i = self.next_peak;
            self.next_peak += 1;
            if self.f0[i] > 0.0 && is_peak(|k| energy_at(&self.smooth, k), i) {
                self.pending.push(i);
            }
        }
        let pending = std::mem::take(&mut self.pending);
        for i in pending {
            // the dips after it as far as they are known (silence after the end)
            let right = if end { DIP_RADIUS } else { (s - 1 - i).min(DIP_RADIUS) };
            let p = prominence(|k| energy_at(&self.smooth, k), i, right);
            if p >= self.config.min_prominence_db {
                self.accept(i, p, now);
            } else if !end && s <= i + DIP_RADIUS {
                self.pending.push(i); // its energy may still fall
            }
        }
    }

    /// Peak `i` is prominent: scores it against the speaker's medians so far and keeps it (the
    /// spacing rule of the module docs), decided with `now` samples in.
    fn accept(&mut self, i: usize, prominence: f32, now: usize) {
        let known = self.smooth.len();
        let back = i.saturating_sub(2 * MEDIAN_RADIUS);
        let speech = |j: usize| self.f0[j] > 0.0;
        let pick = |track: &[f32], from: usize, to: usize| -> Vec<f32> {
            (from..to.min(track.len())).filter(|&j| speech(j)).map(|j| track[j]).collect()
        };
        // the speaker's frames before this stream (what an earlier line left), as far as the
        // 3 s reach back past its start
        let before = (2 * MEDIAN_RADIUS).saturating_sub(i).min(self.speaker.recent.len());
        let earlier = &self.speaker.recent[self.speaker.recent.len() - before..];
        let with_earlier = |mut v: Vec<f32>, pitch: bool| {
            v.extend(earlier.iter().map(|&(f0, e)| if pitch { f0 } else { e }));
            v
        };
        if (back..known).filter(|&j| speech(j)).count() + earlier.len() < MIN_HISTORY {
            return;
        }
        let near = (i.saturating_sub(PITCH_RADIUS), i + PITCH_RADIUS + 1);
        let excursion = match (median(pick(&self.f0, near.0, near.1)), median(with_earlier(pick(&self.f0, back, known), true))) {
            (Some(h), Some(m)) => 12.0 * (h / m).log2(),
            _ => 0.0,
        };
        let loudness = match (median(pick(&self.smooth, near.0, near.1)), median(with_earlier(pick(&self.smooth, back, known), false))) {
            (Some(h), Some(m)) => h - m,
            _ => 0.0,
        };
        let strength = accent_strength(loudness, excursion, &self.config);
        if strength < self.config.min_strength {
            return;
        }
        let syllable = i as f32 / FPS;
        // the bump rises from the first frame not yet final, at the earliest
        let first_open = self.final_at(now).max(self.handed);
        let time = syllable.max(first_open as f32 / FPS + self.config.attack);
        let accent = Accent { time, strength, excursion, loudness_db: loudness, prominence_db: prominence };
        let open = |a: &Accent| a.time - self.config.attack >= first_open as f32 / FPS;
        match (self.accents.last(), self.syllables.last()) {
            (Some(last), Some(&at)) if syllable - at < self.config.min_gap => {
                if strength > last.strength && open(last) {
                    let k = self.accents.len() - 1;
                    self.accents[k] = accent;
                    self.syllables[k] = syllable;
                }
            }
            _ => {
                self.accents.push(accent);
                self.syllables.push(syllable);
            }
        }
    }

    /// Drops the samples no frame still to be measured reads.
    fn forget(&mut self) {
        let next = self.centre(self.energy_db.len());
        let keep_from = next.saturating_sub(self.analyser.reach() + 1);
        if keep_from > self.buf_start + self.rate as usize {
            self.buf.drain(..keep_from - self.buf_start);
            self.buf_start = keep_from;
        }
    }
}
