//! Prosody: the voice's energy and pitch, the stressed syllables they mark, and the small head
//! nods, turns and brow raises that go with them.
//!
//! ```text
//! AudioClip ─► frames at 60 fps: energy (dB), pitch and voicing (YIN, 60–400 Hz)
//!   ─► speech: voiced frames within range_db of the clip's loud level, above floor_db
//!   ─► accents: energy peaks in speech, prominent by min_prominence_db, scored by prominence
//!      and pitch excursion from the speaker's running median, min_gap apart
//!   ─► a bump per accent (attack, then decay) ─► nod, yaw, roll (radians), brow (0..1)
//! ```
//!
//! Motion comes only from accents, and each bump lasts `attack + decay`: away from speech
//! (silence, noise, anything unvoiced or quieter than the gate) every value is exactly zero.
//! A steady tone is voiced but has neither energy peaks nor pitch excursions: it has no accents
//! and gives no motion.
//!
//! ```
//! use voca::audio::AudioClip;
//! use voca::prosody::{ProsodyConfig, analyse};
//!
//! let silence = AudioClip::new(vec![0.0; 16_000], 16_000);
//! let prosody = analyse(&silence, &ProsodyConfig::default());
//! assert!(prosody.accents.is_empty());
//! assert_eq!(prosody.at(0.5).nod, 0.0);
//! ```

mod pitch;
mod stream;

pub use stream::{ProsodyStream, SpeakerLevel};

use serde::{Deserialize, Serialize};

use crate::FPS;
use crate::audio::AudioClip;
use pitch::{FrameAnalyser, FrameMeasure, SILENT_DB};

/// How prosody is analysed and how large the motion it makes is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProsodyConfig {
    /// Lowest pitch looked for, Hz.
    pub min_f0: f32,
    /// Highest pitch looked for, Hz.
    pub max_f0: f32,
    /// YIN aperiodicity under which a frame is voiced (0: perfectly periodic, 1: noise).
    pub voicing_threshold: f32,
    /// Frames quieter than this, dBFS, are not speech.
    pub floor_db: f32,
    /// Frames more than this many dB below the clip's loud level (the 95th percentile of its
    /// voiced frames' energy) are not speech.
    pub range_db: f32,
    /// Smallest rise of an accent's energy over the dips around it, dB.
    pub min_prominence_db: f32,
    /// Loudness over the speaker's running median that counts fully in an accent's strength,
    /// dB.
    pub full_loudness_db: f32,
    /// Pitch excursion from the running median that counts fully in an accent's strength,
    /// semitones.
    pub full_excursion_semitones: f32,
    /// Weakest accent kept (strength 0..1).
    pub min_strength: f32,
    /// Least time between two accents, seconds.
    pub min_gap: f32,
    /// Time a bump rises before its accent, seconds.
    pub attack: f32,
    /// Time a bump falls back to zero after its accent, seconds.
    pub decay: f32,
    /// Largest nod (head pitch, chin down), radians.
    pub nod_radians: f32,
    /// Largest head turn (yaw), radians.
    pub yaw_radians: f32,
    /// Largest head tilt (roll), radians.
    pub roll_radians: f32,
    /// Largest brow raise (0..1).
    pub brow: f32,
}

impl Default for ProsodyConfig {
    fn default() -> Self {
        ProsodyConfig {
            min_f0: 60.0,
            max_f0: 400.0,
            voicing_threshold: 0.45,
            floor_db: -45.0,
            range_db: 30.0,
            min_prominence_db: 3.0,
            full_loudness_db: 8.0,
            full_excursion_semitones: 3.0,
            min_strength: 0.25,
            min_gap: 0.25,
            attack: 0.12,
            decay: 0.3,
            nod_radians: 0.05,
            yaw_radians: 0.015,
            roll_radians: 0.01,
            brow: 0.6,
        }
    }
}

/// The prosodic motion at one moment: head rotation in radians (yaw, pitch as `nod` with the
/// chin going down, roll) and the brow raise, 0 (rest) to 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProsodyPose {
    /// Head pitch, radians; positive tips the chin down.
    pub nod: f32,
    /// Head turn, radians.
    pub yaw: f32,
    /// Head tilt, radians.
    pub roll: f32,
    /// Brow raise, 0..1.
    pub brow: f32,
}

impl ProsodyPose {
    /// This pose with its head rotation times `head` and its brow raise times `brow`.
    pub fn scaled(self, head: f32, brow: f32) -> Self {
        ProsodyPose { nod: self.nod * head, yaw: self.yaw * head, roll: self.roll * head, brow: self.brow * brow }
    }

    fn lerp(self, other: Self, a: f32) -> Self {
        let l = |x: f32, y: f32| x + (y - x) * a;
        ProsodyPose {
            nod: l(self.nod, other.nod),
            yaw: l(self.yaw, other.yaw),
            roll: l(self.roll, other.roll),
            brow: l(self.brow, other.brow),
        }
    }
}

/// A stressed syllable found in the voice.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Accent {
    /// Time of its bump's top, seconds: the syllable's energy peak for a whole line
    /// ([`analyse`]); in a stream ([`ProsodyStream`]) that or, where the stream learns of the
    /// syllable too late for the bump to rise before it, as soon after it as the bump can rise
    /// from a frame not yet handed out.
    pub time: f32,
    /// Strength, 0..1: half from the loudness, half from the pitch excursion.
    pub strength: f32,
    /// Pitch at the peak relative to the speaker's running median, semitones.
    pub excursion: f32,
    /// Energy at the peak relative to the speaker's running median, dB.
    pub loudness_db: f32,
    /// Energy peak over the dips around it, dB.
    pub prominence_db: f32,
}

/// The prosody of a voice line, at 60 fps (frame `i` at `i / 60` s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Prosody {
    /// Frames per second (60).
    pub fps: f32,
    /// Duration of the audio, seconds.
    pub duration: f32,
    /// Energy per frame, dBFS (at least −100).
    pub energy_db: Vec<f32>,
    /// Pitch per frame, Hz; 0 where the frame is not speech.
    pub f0: Vec<f32>,
    /// YIN's aperiodicity per frame at its best lag: near 0 for a voiced sound, near 1 for
    /// noise or silence.
    pub aperiodicity: Vec<f32>,
    /// Whether each frame is speech: voiced and loud enough.
    pub speech: Vec<bool>,
    /// The stressed syllables, in time order.
    pub accents: Vec<Accent>,
    /// The motion per frame.
    pub poses: Vec<ProsodyPose>,
}

/// The prosody of `clip`: its frame measures, accents and motion. Never fails: audio with no
/// speech (or none at all) has no accents and no motion.
pub fn analyse(clip: &AudioClip, config: &ProsodyConfig) -> Prosody {
    let duration = clip.duration();
    if clip.sample_rate == 0 || clip.samples.is_empty() {
        return Prosody { fps: FPS, duration, ..Default::default() };
    }
    let frames = crate::net::frame_count(duration);
    let mut analyser = FrameAnalyser::new(clip.sample_rate, config.min_f0, config.max_f0);
    let per_frame = f64::from(clip.sample_rate) / f64::from(FPS);
    let measures: Vec<FrameMeasure> =
        (0..frames).map(|i| analyser.measure(&clip.samples, 0, (i as f64 * per_frame).round() as usize)).collect();
    from_measures(&measures, duration, config)
}

impl Prosody {
    /// The prosody of a line known by its accents only (as a bake stores them, see
    /// [`crate::curves`]): the motion of `duration` seconds at 60 fps, with no frame measures.
    /// `from_accents(analyse(c).accents, …)` has `analyse(c)`'s motion exactly.
    pub fn from_accents(mut accents: Vec<Accent>, duration: f32, config: &ProsodyConfig) -> Prosody {
        accents.retain(|a| a.time.is_finite() && a.strength.is_finite() && a.excursion.is_finite());
        accents.sort_by(|a, b| a.time.total_cmp(&b.time));
        let duration = if duration.is_finite() { duration.max(0.0) } else { 0.0 };
        let frames = if duration > 0.0 { crate::net::frame_count(duration) } else { 0 };
        let poses = (0..frames).map(|i| pose_at(&accents, i as f32 / FPS, config)).collect();
        Prosody { fps: FPS, duration, accents, poses, ..Default::default() }
    }
}

/// The prosody of frames already measured.
pub(crate) fn from_measures(measures: &[FrameMeasure], duration: f32, config: &ProsodyConfig) -> Prosody {
    let energy_db: Vec<f32> = measures.iter().map(|m| m.energy_db).collect();
    let voiced: Vec<bool> = measures.iter().map(|m| config.voiced(m)).collect();
    // the speech gate: under the clip's loud level by range_db at most, and over the floor
    let mut loud: Vec<f32> = energy_db.iter().zip(&voiced).filter(|(_, v)| **v).map(|(e, _)| *e).collect();
    loud.sort_by(f32::total_cmp);
    let loud_db = loud.get(((loud.len() as f32 * 0.95) as usize).min(loud.len().saturating_sub(1))).copied().unwrap_or(SILENT_DB);
    let gate = config.floor_db.max(loud_db - config.range_db);
    let speech: Vec<bool> = energy_db.iter().zip(&voiced).map(|(e, v)| *v && *e >= gate).collect();
    let f0: Vec<f32> = measures.iter().zip(&speech).map(|(m, s)| if *s { m.f0 } else { 0.0 }).collect();
    let accents = find_accents(&energy_db, &f0, config);
    let poses = (0..measures.len()).map(|i| pose_at(&accents, i as f32 / FPS, config)).collect();
    let aperiodicity = measures.iter().map(|m| m.aperiodicity).collect();
    Prosody { fps: FPS, duration, energy_db, f0, aperiodicity, speech, accents, poses }
}

/// Frames on each side of a peak that it must top, 100 ms.
const PEAK_RADIUS: usize = 6;
/// Frames on each side in which a peak's dips are looked for, 250 ms.
const DIP_RADIUS: usize = 15;
/// Frames on each side of a peak whose pitch is its pitch, 50 ms.
const PITCH_RADIUS: usize = 3;
/// Frames on each side whose speech pitch makes the running median, 1.5 s.
const MEDIAN_RADIUS: usize = 90;

/// The accents of a line: peaks of energy in speech, scored and spaced.
fn find_accents(energy_db: &[f32], f0: &[f32], config: &ProsodyConfig) -> Vec<Accent> {
    let n = energy_db.len();
    let smooth: Vec<f32> = (0..n).map(|i| smoothed(energy_db, i)).collect();
    let at = |i: isize| energy_at(&smooth, i);
    let mut found = Vec::new();
    for i in 0..n {
        if f0[i] <= 0.0 || !is_peak(at, i) {
            continue;
        }
        let prominence = prominence(at, i, DIP_RADIUS);
        if prominence < config.min_prominence_db {
            continue;
        }
        let excursion = running_excursion(f0, i, |j| f0[j] > 0.0, |h, m| 12.0 * (h / m).log2());
        let loudness = running_excursion(&smooth, i, |j| f0[j] > 0.0, |h, m| h - m);
        let strength = accent_strength(loudness, excursion, config);
        if strength >= config.min_strength {
            found.push(Accent { time: i as f32 / FPS, strength, excursion, loudness_db: loudness, prominence_db: prominence });
        }
    }
    // the strongest first, each min_gap from those kept
    found.sort_by(|a, b| b.strength.total_cmp(&a.strength).then(a.time.total_cmp(&b.time)));
    let mut kept: Vec<Accent> = Vec::new();
    for a in found {
        if kept.iter().all(|k| (k.time - a.time).abs() >= config.min_gap) {
            kept.push(a);
        }
    }
    kept.sort_by(|a, b| a.time.total_cmp(&b.time));
    kept
}

/// Frames of energy either side of a frame that its smoothed energy averages (5 frames, 83 ms:
/// a syllable's peak, not a glottal pulse's).
const SMOOTH_RADIUS: usize = 2;

impl ProsodyConfig {
    /// Whether a frame is voiced: periodic enough, at a pitch in range.
    fn voiced(&self, m: &FrameMeasure) -> bool {
        m.aperiodicity < self.voicing_threshold && m.f0 >= self.min_f0 * 0.97 && m.f0 <= self.max_f0 * 1.03
    }
}

/// The energy of frame `i` averaged over the frames within [`SMOOTH_RADIUS`] of it (those of
/// `energy_db` there are).
fn smoothed(energy_db: &[f32], i: usize) -> f32 {
    let w = &energy_db[i.saturating_sub(SMOOTH_RADIUS)..(i + SMOOTH_RADIUS + 1).min(energy_db.len())];
    w.iter().sum::<f32>() / w.len() as f32
}

/// Smoothed energy of frame `i`; silence before the start and after the end of `smooth`.
fn energy_at(smooth: &[f32], i: isize) -> f32 {
    if i < 0 { SILENT_DB } else { smooth.get(i as usize).copied().unwrap_or(SILENT_DB) }
}

/// Whether frame `i` of the smoothed energy `at` is a peak: above the frames before it and not
/// below those after, within [`PEAK_RADIUS`].
fn is_peak(at: impl Fn(isize) -> f32, i: usize) -> bool {
    let (ii, e, r) = (i as isize, at(i as isize), PEAK_RADIUS as isize);
    !(1..=r).any(|k| at(ii - k) >= e || at(ii + k) > e)
}

/// The rise of peak `i` over the lower of the deepest dips on either side, within
/// [`DIP_RADIUS`] before it and `right` frames after it.
fn prominence(at: impl Fn(isize) -> f32, i: usize, right: usize) -> f32 {
    let (ii, e) = (i as isize, at(i as isize));
    let left = (1..=DIP_RADIUS as isize).map(|k| at(ii - k)).fold(e, f32::min);
    let right = (1..=right as isize).map(|k| at(ii + k)).fold(e, f32::min);
    e - left.max(right)
}

/// A track around frame `i` (the median of its speech frames within [`PITCH_RADIUS`]) against
/// the speaker's running median (speech frames within [`MEDIAN_RADIUS`]), as `compare(here,
/// median)`; 0 when there is no speech to compare. `speech(j)` says whether frame `j` is speech.
fn running_excursion(track: &[f32], i: usize, speech: impl Fn(usize) -> bool, compare: impl Fn(f32, f32) -> f32) -> f32 {
    let values =
        |r: usize| -> Vec<f32> { (i.saturating_sub(r)..(i + r + 1).min(track.len())).filter(|&j| speech(j)).map(|j| track[j]).collect() };
    match (median(values(PITCH_RADIUS)), median(values(MEDIAN_RADIUS))) {
        (Some(h), Some(m)) => compare(h, m),
        _ => 0.0,
    }
}

/// An accent's strength, 0..1, from its loudness and its pitch excursion over the speaker's
/// running medians.
fn accent_strength(loudness_db: f32, excursion: f32, config: &ProsodyConfig) -> f32 {
    let loud = (loudness_db / config.full_loudness_db.max(1e-3)).clamp(0.0, 1.0);
    let pitch = (excursion.abs() / config.full_excursion_semitones.max(1e-3)).clamp(0.0, 1.0);
    (0.5 * loud + 0.5 * pitch).clamp(0.0, 1.0)
}

fn median(mut v: Vec<f32>) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[v.len() / 2])
}

/// A bump's shape around its accent at `x` seconds from it: a raised cosine up over `attack`,
/// one down over `decay`; 1 at the accent, 0 outside.
fn bump(x: f32, attack: f32, decay: f32) -> f32 {
    use std::f32::consts::PI;
    if x < 0.0 && x > -attack {
        0.5 + 0.5 * (PI * x / attack).cos()
    } else if x >= 0.0 && x < decay {
        0.5 + 0.5 * (PI * x / decay).cos()
    } else {
        0.0
    }
}

/// A soft limit: the identity up to 0.8, then easing toward ±1.
fn limit(x: f32) -> f32 {
    let a = x.abs();
    let y = if a <= 0.8 { a } else { 0.8 + 0.2 * ((a - 0.8) / 0.2).tanh() };
    y.copysign(x)
}

/// A sign per accent, from its index and a salt: the turns and tilts that go with the nods
/// vary without a pattern.
fn sign(k: usize, salt: u64) -> f32 {
    let h = crate::fingerprint([k as u32, salt as u32]);
    if h & 1 == 0 { 1.0 } else { -1.0 }
}

/// The motion at `t` seconds: the sum of the accents' bumps (`accents` in time order), limited.
fn pose_at(accents: &[Accent], t: f32, config: &ProsodyConfig) -> ProsodyPose {
    let (mut nod, mut yaw, mut roll, mut brow) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    // the accents are in time order: only those within a bump of t can reach it
    let first = accents.partition_point(|a| a.time <= t - config.decay);
    for (k, a) in accents.iter().enumerate().skip(first) {
        if a.time >= t + config.attack {
            break;
        }
        let b = bump(t - a.time, config.attack, config.decay);
        if b == 0.0 {
            continue;
        }
        let w = a.strength * b;
        nod += w;
        yaw += w * sign(k, 1);
        roll += w * sign(k, 2);
        // brows go up more on a rise in pitch
        let rise = (a.excursion / config.full_excursion_semitones.max(1e-3)).clamp(0.0, 1.0);
        brow += w * (0.4 + 0.6 * rise);
    }
    ProsodyPose {
        nod: config.nod_radians * limit(nod),
        yaw: config.yaw_radians * limit(yaw),
        roll: config.roll_radians * limit(roll),
        brow: config.brow * limit(brow),
    }
}

impl Prosody {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.poses.len()
    }

    /// The motion at `t` seconds, linearly interpolated between frames; zero before the start,
    /// after the end and for a time that is not finite.
    pub fn at(&self, t: f32) -> ProsodyPose {
        match crate::frame_pair(t, self.fps, self.duration, self.frames()) {
            Some((i0, i1, a)) => self.poses[i0].lerp(self.poses[i1], a),
            None => ProsodyPose::default(),
        }
    }
}

#[cfg(test)]
mod tests;
