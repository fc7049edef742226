//! Audio input: decode a voice line, mix it down to mono and resample it to 16 kHz.
//!
//! ```text
//! bytes ─► sniff (WAV / OGG / FLAC / MP3) ─► decode ─► mono (channel average)
//!   ─► checks (rate, length, NaN/Inf) ─► resample (windowed sinc) ─► AudioClip @ 16 kHz
//! ```
//!
//! * WAV with 8/16/24/32-bit integer or 32-bit float samples is read with `hound`; any other WAV
//!   encoding (64-bit float, μ-law, A-law, IMA/MS ADPCM, unusual extensible layouts) falls back to
//!   `symphonia`.
//! * OGG Vorbis, MP3 and FLAC are read with `symphonia`.
//! * The container is recognised from the first bytes of the data; the file extension (or the
//!   `hint` of [`AudioClip::from_bytes`]) only helps the demuxer.
//!
//! Every failure is an [`AudioError`] that names the file and says what is wrong with it. No input,
//! however malformed, makes these functions panic.

use std::fmt;
use std::fs::File;
use std::io::{self, BufReader, Cursor, Read};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use rubato::{FftFixedInOut, Resampler, SincFixedIn, SincInterpolationParameters, SincInterpolationType, WindowFunction, calculate_cutoff};
use symphonia::core::codecs::audio::AudioDecoderOptions;
use symphonia::core::codecs::audio::well_known::{CODEC_ID_MP1, CODEC_ID_MP2, CODEC_ID_MP3, CODEC_ID_VORBIS};
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::{MediaSource, MediaSourceStream};
use symphonia::core::meta::MetadataOptions;

/// Lowest sample rate accepted from a file or buffer, in Hz.
pub const MIN_SAMPLE_RATE: u32 = 8_000;
/// Highest sample rate accepted from a file or buffer, in Hz.
pub const MAX_SAMPLE_RATE: u32 = 192_000;

/// The name used in errors for audio that does not come from a file.
const MEMORY_SOURCE: &str = "<memory>";

/// A mono clip of `f32` samples in `[-1, 1]`.
///
/// Clips made by [`AudioClip::load`], [`AudioClip::from_bytes`] and
/// [`AudioClip::from_interleaved`] have the sample rate of [`AudioOptions::target_rate`], which is
/// [`crate::SAMPLE_RATE`] (16 kHz) by default.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AudioClip {
    /// Mono samples, nominally in `[-1, 1]`.
    pub samples: Vec<f32>,
    /// Samples per second.
    pub sample_rate: u32,
}

/// Options for loading audio.
#[derive(Clone, Debug)]
pub struct AudioOptions {
    /// Longest accepted clip, in seconds (default 600). Longer input is refused with
    /// [`AudioError::TooLong`] before it is resampled.
    pub max_seconds: f32,
    /// Sample rate of the loaded clip, in Hz (default [`crate::SAMPLE_RATE`], 16 000).
    pub target_rate: u32,
}

impl Default for AudioOptions {
    fn default() -> Self {
        Self { max_seconds: 600.0, target_rate: crate::SAMPLE_RATE }
    }
}

/// Why audio could not be loaded.
///
/// Every variant carries `source`, the path of the file as given (or `"<memory>"` for audio passed
/// as bytes or samples), and its message starts with it, e.g.
/// `voice.wav: audio is 712.0 s long, longer than the maximum of 600.0 s`.
#[derive(Debug)]
pub enum AudioError {
    /// The file could not be opened or read.
    Io {
        /// The file.
        source: String,
        /// The underlying error.
        error: io::Error,
    },
    /// The file is empty (0 bytes).
    Empty {
        /// The file.
        source: String,
    },
    /// The data ends early: the header promises more samples than the file holds, or the stream
    /// stops in the middle of a header or packet.
    Truncated {
        /// The file.
        source: String,
        /// What was cut short.
        reason: String,
    },
    /// Not an audio format this crate reads (unknown container, codec or sample encoding).
    Unsupported {
        /// The file.
        source: String,
        /// Description of what is not supported.
        reason: String,
    },
    /// A decoded sample is NaN or infinite.
    NonFinite {
        /// The file.
        source: String,
        /// Index of the first such sample, in frames (samples per channel) from the start.
        index: usize,
        /// The sample value (NaN, +inf or -inf; the channel average for multichannel audio).
        value: f32,
    },
    /// The file is valid but holds no samples.
    ZeroLength {
        /// The file.
        source: String,
    },
    /// The audio is longer than [`AudioOptions::max_seconds`].
    TooLong {
        /// The file.
        source: String,
        /// Length of the audio in seconds (as declared by the file when it says so, otherwise at
        /// least this much was decoded).
        seconds: f32,
        /// The maximum allowed, in seconds.
        max: f32,
    },
    /// The sample rate is 0 or outside 8 000–192 000 Hz.
    BadRate {
        /// The file.
        source: String,
        /// The offending rate, in Hz.
        rate: u32,
    },
    /// The data is corrupt in some other way.
    Decode {
        /// The file.
        source: String,
        /// What the decoder found.
        reason: String,
    },
}

impl AudioError {
    /// The file the error is about (`"<memory>"` for bytes or samples).
    #[must_use]
    pub fn file(&self) -> &str {
        match self {
            AudioError::Io { source, .. }
            | AudioError::Empty { source }
            | AudioError::Truncated { source, .. }
            | AudioError::Unsupported { source, .. }
            | AudioError::NonFinite { source, .. }
            | AudioError::ZeroLength { source }
            | AudioError::TooLong { source, .. }
            | AudioError::BadRate { source, .. }
            | AudioError::Decode { source, .. } => source,
        }
    }
}

// Display and Error are written by hand: `thiserror` treats a field named `source` as the
// underlying error, and here `source` is the file name.
impl fmt::Display for AudioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AudioError::Io { source, error } => {
                write!(f, "{source}: cannot read the file: {error}")
            }
            AudioError::Empty { source } => write!(f, "{source}: the file is empty (0 bytes)"),
            AudioError::Truncated { source, reason } => {
                write!(f, "{source}: the file is truncated: {reason}")
            }
            AudioError::Unsupported { source, reason } => {
                write!(f, "{source}: unsupported audio: {reason}")
            }
            AudioError::NonFinite { source, index, value } => {
                write!(f, "{source}: sample {index} is not a finite number ({value}); the audio is corrupt")
            }
            AudioError::ZeroLength { source } => {
                write!(f, "{source}: the audio contains no samples")
            }
            AudioError::TooLong { source, seconds, max } => {
                write!(f, "{source}: audio is {seconds:.1} s long, longer than the maximum of {max:.1} s")
            }
            AudioError::BadRate { source, rate } => write!(
                f,
                "{source}: sample rate of {rate} Hz is outside the supported range of \
                 {MIN_SAMPLE_RATE} to {MAX_SAMPLE_RATE} Hz"
            ),
            AudioError::Decode { source, reason } => {
                write!(f, "{source}: corrupt audio data: {reason}")
            }
        }
    }
}

impl std::error::Error for AudioError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            AudioError::Io { error, .. } => Some(error),
            _ => None,
        }
    }
}

impl AudioClip {
    /// Wraps mono samples at `sample_rate` Hz, unchanged.
    #[must_use]
    pub fn new(samples: Vec<f32>, sample_rate: u32) -> Self {
        Self { samples, sample_rate }
    }

    /// Length in seconds (0 when the sample rate is 0).
    #[must_use]
    pub fn duration(&self) -> f32 {
        if self.sample_rate == 0 { 0.0 } else { (self.samples.len() as f64 / f64::from(self.sample_rate)) as f32 }
    }

    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the clip has no samples.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Loads an audio file (WAV, OGG Vorbis, MP3 or FLAC), mixes it down to mono and resamples it
    /// to [`AudioOptions::target_rate`].
    ///
    /// # Errors
    ///
    /// Any [`AudioError`]: the file cannot be read, is empty, truncated, corrupt or not a
    /// supported format, holds NaN/Inf samples or none at all, is longer than
    /// [`AudioOptions::max_seconds`], or has a sample rate outside 8–192 kHz.
    pub fn load(path: impl AsRef<Path>, opts: &AudioOptions) -> Result<AudioClip, AudioError> {
        let path = path.as_ref();
        let source = path.display().to_string();
        let io_err = |error| AudioError::Io { source: source.clone(), error };
        let meta = std::fs::metadata(path).map_err(io_err)?;
        if meta.is_dir() {
            return Err(io_err(io::Error::new(io::ErrorKind::InvalidInput, "this is a directory, not a file")));
        }
        let mut file = File::open(path).map_err(io_err)?;
        let mut head = [0u8; HEAD_LEN];
        let head_len = read_head(&mut file, &mut head).map_err(io_err)?;
        if head_len == 0 {
            return Err(AudioError::Empty { source });
        }
        let hint = path.extension().and_then(|e| e.to_str());
        let input = Input::File { path, len: meta.len() };
        guarded(&source, || decode(&input, &head[..head_len], hint, &source, opts))
    }

    /// Decodes an audio file held in memory. `hint` is the file extension if known (`"wav"`,
    /// `"ogg"`, `".mp3"`, …); the format is recognised from the data itself either way.
    ///
    /// # Errors
    ///
    /// As for [`AudioClip::load`]; errors name the source `"<memory>"`.
    pub fn from_bytes(bytes: &[u8], hint: Option<&str>, opts: &AudioOptions) -> Result<AudioClip, AudioError> {
        let source = MEMORY_SOURCE.to_string();
        if bytes.is_empty() {
            return Err(AudioError::Empty { source });
        }
        let head = &bytes[..bytes.len().min(HEAD_LEN)];
        let input = Input::Memory(bytes);
        guarded(&source, || decode(&input, head, hint, &source, opts))
    }

    /// Builds a clip from interleaved samples with `channels` channels at `sample_rate` Hz: mixes
    /// them down to mono, checks them and resamples them to [`AudioOptions::target_rate`].
    ///
    /// # Errors
    ///
    /// [`AudioError::Unsupported`] for 0 channels, [`AudioError::Decode`] when the length is not
    /// a multiple of `channels`, and otherwise `BadRate`, `NonFinite`, `TooLong` or `ZeroLength`
    /// as for [`AudioClip::load`].
    pub fn from_interleaved(samples: &[f32], channels: usize, sample_rate: u32, opts: &AudioOptions) -> Result<AudioClip, AudioError> {
        let source = MEMORY_SOURCE.to_string();
        if channels == 0 {
            return Err(AudioError::Unsupported { source, reason: "audio with 0 channels".into() });
        }
        if !samples.len().is_multiple_of(channels) {
            return Err(AudioError::Decode {
                source,
                reason: format!("{} interleaved samples do not make whole frames of {channels} channels", samples.len()),
            });
        }
        check_rate(&source, sample_rate)?;
        let frames = (samples.len() / channels) as u64;
        check_length(&source, frames, sample_rate, None, opts)?;
        let mut mono = Vec::with_capacity(samples.len() / channels);
        push_downmixed(&mut mono, samples, channels);
        finish(&source, mono, sample_rate, opts)
    }
}

// ---------------------------------------------------------------------------------------------
// Resampling

/// Length of the interpolation filter, in samples at the lower of the two rates.
const BASE_SINC_LEN: usize = 256;
/// Upper bound on the filter length, in input samples (reached for ratios beyond 16:1).
const MAX_SINC_LEN: usize = 4096;
/// Sub-sample resolution of the filter table.
const OVERSAMPLING: usize = 256;
/// Largest reduced rate numerator/denominator for which the time alignment is made exact.
const EXACT_ALIGN_LIMIT: u64 = 8192;

/// Number of samples [`resample`] returns for `n` input samples: `round(n · to / from)`.
pub fn resampled_len(n: usize, from: u32, to: u32) -> usize {
    if from == 0 {
        return 0;
    }
    let (n, from, to) = (n as u128, u128::from(from), u128::from(to));
    ((2 * n * to + from) / (2 * from)) as usize
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Resamples mono audio from `from` Hz to `to` Hz with a windowed-sinc filter
/// (Blackman–Harris², 256 taps at the lower rate, 256× oversampled table).
///
/// The output has exactly `round(samples.len() · to / from)` samples and is time-aligned with
/// the input: output sample `m` lies at time `m / to`, like input sample `k` at `k / from`.
/// Equal rates return a copy; a rate of 0 returns an empty vector.
#[must_use]
pub fn resample(samples: &[f32], from: u32, to: u32) -> Vec<f32> {
    if from == 0 || to == 0 || samples.is_empty() {
        return Vec::new();
    }
    if from == to {
        return samples.to_vec();
    }
    let expected = resampled_len(samples.len(), from, to);
    if expected == 0 {
        return Vec::new();
    }
    fft_resample(samples, from, to, expected)
        .or_else(|| sinc_resample(samples, from, to, expected))
        .unwrap_or_else(|| linear_resample(samples, from, to, expected))
}

/// Largest reduced rate term for which [`fft_resample`] is used (its blocks are a multiple of it).
const FFT_RATE_TERM_MAX: u64 = 2048;
/// Largest sample magnitude [`fft_resample`] takes (a block's spectrum sums up to 8192 of them).
const FFT_SAMPLE_MAX: f32 = 1e30;
/// Shortest block of the FFT resampler, in input and in output samples (its filter is as long as
/// the input block).
const FFT_BLOCK_MIN: usize = 512;

/// Rubato's `FftFixedInOut`, time-aligned and with the tail flushed: blocks of `k · f` input
/// samples become `k · t` output samples (`f : t` the rates in lowest terms), through a
/// Blackman–Harris² windowed-sinc low-pass as long as a block, applied by overlap-add in the
/// frequency domain. For 22.05 kHz to 16 kHz that is an 882-tap filter (40 ms) at a few dozen
/// operations per sample, against the sinc resampler's two 360-tap products per output sample:
/// it passes 7.6 kHz whole where the sinc resampler passes 0.43 of it, and took an eighth of the
/// time on 510 s of 22.05 kHz audio (0.08–0.12 s against 0.55–0.90 s).
/// `None` for rate pairs whose lowest terms are larger than [`FFT_RATE_TERM_MAX`].
fn fft_resample(samples: &[f32], from: u32, to: u32, expected: usize) -> Option<Vec<f32>> {
    let g = gcd(u64::from(from), u64::from(to));
    let (f, t) = (u64::from(from) / g, u64::from(to) / g);
    // samples so large that a block's spectrum could overflow (corrupt float data) take the
    // sinc resampler, which sums fewer of them
    if f > FFT_RATE_TERM_MAX || t > FFT_RATE_TERM_MAX || samples.iter().any(|x| x.abs() > FFT_SAMPLE_MAX) {
        return None;
    }
    let (f, t) = (f as usize, t as usize);
    // an even number of units, so that both block lengths are even and the filter's delay (half
    // a block) is a whole number of samples on both sides
    // a block of at least FFT_BLOCK_MIN samples on either side: the filter's transition band
    // narrows with the shorter block
    let units = FFT_BLOCK_MIN.div_ceil(f).max(FFT_BLOCK_MIN.div_ceil(t)).next_multiple_of(2);
    let (block_in, block_out) = (units * f, units * t);
    let mut resampler = match take_kept(&FFT_RESAMPLERS, from, to) {
        Some(r) => r,
        None => Box::new(FftFixedInOut::<f32>::new(from as usize, to as usize, block_in, 1).ok()?),
    };
    if resampler.input_frames_next() != block_in || resampler.output_frames_next() != block_out {
        return None;
    }
    // output sample n of the blocks lies at input position n·f/t − block_in/2: dropping the
    // first block_out/2 puts output m at m·f/t
    let skip = block_out / 2;
    let needed = skip + expected;
    // each block gives block_out samples
    let out = run_blocks(resampler.as_mut(), samples, 0, block_in, needed, needed.div_ceil(block_out));
    keep(&FFT_RESAMPLERS, from, to, resampler);
    let mut out = out?;
    out.drain(..skip);
    out.truncate(expected);
    Some(out)
}

/// Rubato's `SincFixedIn`, with the time offset removed and the tail flushed.
fn sinc_resample(samples: &[f32], from: u32, to: u32, expected: usize) -> Option<Vec<f32>> {
    let ratio = f64::from(to) / f64::from(from);
    // Scale the filter with the decimation factor so that it spans the same time at the output
    // rate whether upsampling or downsampling.
    let down = (f64::from(from) / f64::from(to)).max(1.0);
    let sinc_len = ((BASE_SINC_LEN as f64 * down).ceil() as usize).next_multiple_of(8);
    let sinc_len = sinc_len.min(MAX_SINC_LEN);
    let effective_len = ((sinc_len as f64 / down) as usize).max(8);
    let window = WindowFunction::BlackmanHarris2;
    let params = SincInterpolationParameters {
        sinc_len,
        f_cutoff: calculate_cutoff::<f32>(effective_len, window),
        oversampling_factor: OVERSAMPLING,
        interpolation: SincInterpolationType::Linear,
        window,
    };
    let step_in = down.ceil() as usize;
    let chunk = (4 * sinc_len + 4 * step_in).max(1024);
    let mut resampler = match take_kept(&RESAMPLERS, from, to) {
        Some(r) => r,
        None => Box::new(SincFixedIn::<f32>::new(ratio, 1.0, params, chunk, 1).ok()?),
    };

    // `SincFixedIn` (rubato 0.16) puts output sample k at input position (k + 1)·from/to − 1:
    // not the `output_delay()` it reports, but a fraction of a sample off. Prepending `pad` zeros
    // and dropping the first `skip` outputs makes that position land on k·from/to. With the rates
    // reduced to lowest terms (f, t), pad = f − 1 and skip = t − 1 align exactly; for odd rate
    // pairs with huge terms a rounded skip (error ≤ half an output sample) is used instead.
    let g = gcd(u64::from(from), u64::from(to));
    let (f_red, t_red) = (u64::from(from) / g, u64::from(to) / g);
    let pad = if f_red <= EXACT_ALIGN_LIMIT && t_red <= EXACT_ALIGN_LIMIT { (f_red - 1) as usize } else { step_in };
    // skip = round((pad + 1)·to/from − 1), in integers.
    let num = (pad as u128 + 1) * u128::from(to);
    let skip = ((2 * num + u128::from(from)) / (2 * u128::from(from))).saturating_sub(1) as usize;

    let needed = skip + expected;
    let total_in = pad + samples.len();
    // Each call yields about chunk·ratio ≥ 1 samples; the bound only guards against a stall.
    let max_calls = total_in / chunk + needed / ((chunk as f64 * ratio) as usize).max(1) + 16;
    let out = run_blocks(resampler.as_mut(), samples, pad, chunk, needed, max_calls);
    if sinc_len <= CACHED_SINC_LEN_MAX {
        keep(&RESAMPLERS, from, to, resampler);
    }
    let mut out = out?;
    out.drain(..skip);
    out.truncate(expected);
    Some(out)
}

/// Resamplers kept per thread, most recent first, keyed by their rates: building one computes
/// its whole filter table (up to a million windowed-sinc values), which would otherwise be paid
/// by every voice line at 44.1 or 48 kHz and by every step of a stream.
const CACHED_RESAMPLERS: usize = 3;
/// Filters longer than this (in input samples) are not kept: their tables are megabytes.
const CACHED_SINC_LEN_MAX: usize = 1024;

/// Resamplers of one kind kept per thread, with their rates.
type ResamplerCache<R> = std::cell::RefCell<Vec<(u32, u32, Box<R>)>>;

thread_local! {
    static RESAMPLERS: ResamplerCache<SincFixedIn<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    static FFT_RESAMPLERS: ResamplerCache<FftFixedInOut<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A kept resampler for `from` → `to`, taken out of `cache` and reset to its state when new.
fn take_kept<R: Resampler<f32>>(cache: &'static std::thread::LocalKey<ResamplerCache<R>>, from: u32, to: u32) -> Option<Box<R>> {
    cache.with_borrow_mut(|cache| {
        let i = cache.iter().position(|(f, t, _)| (*f, *t) == (from, to))?;
        let (_, _, mut r) = cache.remove(i);
        r.reset();
        Some(r)
    })
}

/// Puts a resampler back in front of `cache` (dropping the least recently used).
fn keep<R>(cache: &'static std::thread::LocalKey<ResamplerCache<R>>, from: u32, to: u32, resampler: Box<R>) {
    cache.with_borrow_mut(|cache| {
        cache.insert(0, (from, to, resampler));
        cache.truncate(CACHED_RESAMPLERS);
    });
}

/// Feeds `resampler` chunks of `chunk` samples of the virtual signal [`pad` zeros, `samples`,
/// zeros …] until it has given `needed` samples, in at most `max_calls` calls (`None` if it
/// has not, or fails).
fn run_blocks<R: Resampler<f32> + ?Sized>(
    resampler: &mut R,
    samples: &[f32],
    pad: usize,
    chunk: usize,
    needed: usize,
    max_calls: usize,
) -> Option<Vec<f32>> {
    let total_in = pad + samples.len();
    let mut out: Vec<f32> = Vec::with_capacity(needed + resampler.output_frames_max());
    let mut input = vec![0f32; chunk];
    let mut output = vec![vec![0f32; resampler.output_frames_max()]];
    let mut pos = 0usize; // position in the padded input
    for _ in 0..max_calls {
        if out.len() >= needed {
            break;
        }
        input.fill(0.0);
        let (lo, hi) = (pos.max(pad), (pos + chunk).min(total_in));
        if lo < hi {
            input[lo - pos..hi - pos].copy_from_slice(&samples[lo - pad..hi - pad]);
        }
        pos += chunk;
        let (_, n) = resampler.process_into_buffer(&[&input[..]], &mut output, None).ok()?;
        out.extend_from_slice(&output[0][..n]);
    }
    (out.len() >= needed).then_some(out)
}

/// Plain linear interpolation, used only if the sinc resampler cannot be built.
fn linear_resample(samples: &[f32], from: u32, to: u32, expected: usize) -> Vec<f32> {
    let step = f64::from(from) / f64::from(to);
    let last = samples.len() - 1;
    (0..expected)
        .map(|m| {
            let t = m as f64 * step;
            let i = (t.floor() as usize).min(last);
            let frac = (t - i as f64) as f32;
            let a = samples[i];
            let b = samples[(i + 1).min(last)];
            a + (b - a) * frac
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Shared checks

fn check_rate(source: &str, rate: u32) -> Result<(), AudioError> {
    if (MIN_SAMPLE_RATE..=MAX_SAMPLE_RATE).contains(&rate) { Ok(()) } else { Err(AudioError::BadRate { source: source.to_string(), rate }) }
}

/// Refuses `frames` at `rate` when longer than `opts.max_seconds`; `declared` is the length the
/// file announces, reported instead when it is longer.
fn check_length(source: &str, frames: u64, rate: u32, declared: Option<u64>, opts: &AudioOptions) -> Result<(), AudioError> {
    if frames > max_frames(opts, rate) {
        let frames = frames.max(declared.unwrap_or(0));
        Err(AudioError::TooLong {
            source: source.to_string(),
            seconds: (frames as f64 / f64::from(rate.max(1))) as f32,
            max: opts.max_seconds,
        })
    } else {
        Ok(())
    }
}

/// The most frames at `rate` that [`AudioOptions::max_seconds`] allows.
fn max_frames(opts: &AudioOptions, rate: u32) -> u64 {
    let max = f64::from(opts.max_seconds);
    if max.is_nan() || max == f64::INFINITY {
        u64::MAX
    } else {
        // Saturating float-to-int conversion; negative limits become 0.
        (max * f64::from(rate)).floor() as u64
    }
}

/// Appends the channel average of each interleaved frame. A trailing partial frame is ignored.
fn push_downmixed(out: &mut Vec<f32>, interleaved: &[f32], channels: usize) {
    match channels {
        0 => {}
        1 => out.extend_from_slice(interleaved),
        _ => {
            let scale = 1.0 / channels as f64;
            out.extend(interleaved.chunks_exact(channels).map(|frame| {
                // Sum in f64: large finite samples must not overflow to infinity.
                (frame.iter().map(|&s| f64::from(s)).sum::<f64>() * scale) as f32
            }));
        }
    }
}

/// Final checks on decoded mono audio, then resampling to the target rate.
fn finish(source: &str, mono: Vec<f32>, rate: u32, opts: &AudioOptions) -> Result<AudioClip, AudioError> {
    check_rate(source, rate)?;
    check_rate(source, opts.target_rate)?;
    if let Some(index) = mono.iter().position(|s| !s.is_finite()) {
        return Err(AudioError::NonFinite { source: source.to_string(), index, value: mono[index] });
    }
    check_length(source, mono.len() as u64, rate, None, opts)?;
    if mono.is_empty() {
        return Err(AudioError::ZeroLength { source: source.to_string() });
    }
    let samples = if rate == opts.target_rate { mono } else { resample(&mono, rate, opts.target_rate) };
    Ok(AudioClip::new(samples, opts.target_rate))
}

// ---------------------------------------------------------------------------------------------
// Decoding

/// How many leading bytes are looked at to recognise the format.
const HEAD_LEN: usize = 16;

/// Where the encoded data lives; opened afresh for each decoder that tries it.
enum Input<'a> {
    File { path: &'a Path, len: u64 },
    Memory(&'a [u8]),
}

impl<'a> Input<'a> {
    fn byte_len(&self) -> u64 {
        match self {
            Input::File { len, .. } => *len,
            Input::Memory(bytes) => bytes.len() as u64,
        }
    }

    fn reader(&self) -> io::Result<Box<dyn Read + 'a>> {
        Ok(match self {
            Input::File { path, .. } => Box::new(BufReader::with_capacity(1 << 16, File::open(path)?)),
            Input::Memory(bytes) => Box::new(Cursor::new(*bytes)),
        })
    }

    /// The first `n` bytes (fewer when the input is shorter or cannot be read): borrowed from
    /// memory, read from a file.
    fn prefix(&self, n: usize) -> std::borrow::Cow<'a, [u8]> {
        match self {
            Input::Memory(bytes) => std::borrow::Cow::Borrowed(&bytes[..bytes.len().min(n)]),
            Input::File { .. } => {
                let mut buf = Vec::new();
                if let Ok(reader) = self.reader() {
                    let _ = reader.take(n as u64).read_to_end(&mut buf);
                }
                std::borrow::Cow::Owned(buf)
            }
        }
    }

    fn media_source(&self) -> io::Result<Box<dyn MediaSource + 'a>> {
        Ok(match self {
            Input::File { path, .. } => Box::new(File::open(path)?),
            Input::Memory(bytes) => Box::new(Cursor::new(*bytes)),
        })
    }
}

fn read_head(file: &mut File, head: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < head.len() {
        match file.read(&mut head[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Runs a decoder, turning a panic inside a third-party decoder into [`AudioError::Decode`].
fn guarded(source: &str, run: impl FnOnce() -> Result<AudioClip, AudioError>) -> Result<AudioClip, AudioError> {
    catch_unwind(AssertUnwindSafe(run))
        .unwrap_or_else(|_| Err(AudioError::Decode { source: source.to_string(), reason: "the decoder failed on malformed data".into() }))
}

/// Container recognised from the first bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Container {
    Wav,
    Ogg,
    Flac,
    Mp3,
}

impl Container {
    fn extension(self) -> &'static str {
        match self {
            Container::Wav => "wav",
            Container::Ogg => "ogg",
            Container::Flac => "flac",
            Container::Mp3 => "mp3",
        }
    }
}

/// What the first bytes say.
#[derive(Debug, PartialEq, Eq)]
enum Sniff {
    Known(Container),
    /// The data is shorter than a WAV header but matches its start.
    ShortWav,
    Unknown,
}

fn sniff(head: &[u8]) -> Sniff {
    const RIFF_TAGS: [&[u8; 4]; 3] = [b"RIFF", b"RIFX", b"RF64"];
    if head.len() >= 12 {
        if RIFF_TAGS.iter().any(|t| &head[..4] == *t) && &head[8..12] == b"WAVE" {
            return Sniff::Known(Container::Wav);
        }
    } else if !head.is_empty() {
        let n = head.len().min(4);
        let riff = RIFF_TAGS.iter().any(|t| head[..n] == t[..n]);
        let wave = head.len() <= 8 || b"WAVE".starts_with(&head[8..]);
        if riff && wave {
            return Sniff::ShortWav;
        }
    }
    if head.starts_with(b"OggS") {
        return Sniff::Known(Container::Ogg);
    }
    if head.starts_with(b"fLaC") {
        return Sniff::Known(Container::Flac);
    }
    if head.starts_with(b"ID3") || is_mpeg_audio_header(head) {
        return Sniff::Known(Container::Mp3);
    }
    Sniff::Unknown
}

/// Whether `head` starts with a plausible MPEG audio frame header.
fn is_mpeg_audio_header(head: &[u8]) -> bool {
    if head.len() < 4 {
        return false;
    }
    let sync = head[0] == 0xFF && head[1] & 0xE0 == 0xE0;
    let version_ok = (head[1] >> 3) & 0b11 != 0b01;
    let layer_ok = (head[1] >> 1) & 0b11 != 0;
    let bitrate_ok = head[2] >> 4 != 0b1111;
    let rate_ok = (head[2] >> 2) & 0b11 != 0b11;
    sync && version_ok && layer_ok && bitrate_ok && rate_ok
}

/// Decoded mono audio before the final checks.
struct Decoded {
    mono: Vec<f32>,
    rate: u32,
}

fn decode(input: &Input<'_>, head: &[u8], hint: Option<&str>, source: &str, opts: &AudioOptions) -> Result<AudioClip, AudioError> {
    let hint = hint.map(|h| h.trim_start_matches('.').to_ascii_lowercase());
    let decoded = match sniff(head) {
        Sniff::Known(Container::Wav) => match decode_wav_hound(input, source, opts)? {
            WavAttempt::Done(decoded) => decoded,
            WavAttempt::Declined(why) => decode_symphonia(input, Container::Wav, source, opts).map_err(|e| match e {
                AudioError::Unsupported { source, reason } => {
                    AudioError::Unsupported { reason: format!("{}: {why}; {reason}", describe_wav_format(input)), source }
                }
                other => other,
            })?,
        },
        Sniff::Known(container) => decode_symphonia(input, container, source, opts).map_err(|e| match e {
            AudioError::Unsupported { source, reason } => {
                AudioError::Unsupported { reason: format!("{} data that cannot be decoded: {reason}", container_name(container)), source }
            }
            other => other,
        })?,
        Sniff::ShortWav => {
            return Err(AudioError::Truncated {
                source: source.to_string(),
                reason: format!("the file ends inside the WAV header ({} bytes)", head.len()),
            });
        }
        Sniff::Unknown => {
            let named = match hint.as_deref() {
                Some(ext) if !ext.is_empty() => format!(" (the name says .{ext})"),
                _ => String::new(),
            };
            return Err(AudioError::Unsupported {
                source: source.to_string(),
                reason: format!("not a recognised audio file{named}; expected WAV, OGG Vorbis, MP3 or FLAC"),
            });
        }
    };
    finish(source, decoded.mono, decoded.rate, opts)
}

fn container_name(container: Container) -> &'static str {
    match container {
        Container::Wav => "WAV",
        Container::Ogg => "OGG",
        Container::Flac => "FLAC",
        Container::Mp3 => "MP3",
    }
}

enum WavAttempt {
    Done(Decoded),
    /// hound cannot read this WAV; the reason is kept for the error message.
    Declined(String),
}

/// Reads a WAV file with hound (integer PCM of 8/16/24/32 bits, 32-bit float).
fn decode_wav_hound(input: &Input<'_>, source: &str, opts: &AudioOptions) -> Result<WavAttempt, AudioError> {
    // hound reads sample by sample: through a reader of a known type those reads inline (through
    // a `Box<dyn Read>` each sample was a call, most of a voice line's load time)
    match input {
        Input::File { path, .. } => {
            let file = File::open(path).map_err(|error| AudioError::Io { source: source.to_string(), error })?;
            decode_wav_hound_from(BufReader::with_capacity(1 << 16, file), input, source, opts)
        }
        Input::Memory(bytes) => decode_wav_hound_from(Cursor::new(*bytes), input, source, opts),
    }
}

fn decode_wav_hound_from<R: Read>(reader: R, input: &Input<'_>, source: &str, opts: &AudioOptions) -> Result<WavAttempt, AudioError> {
    let io_err = |error| AudioError::Io { source: source.to_string(), error };
    let mut wav = match hound::WavReader::new(reader) {
        Ok(wav) => wav,
        Err(hound::Error::IoError(e)) if is_eof(&e, input) => {
            return Err(AudioError::Truncated { source: source.to_string(), reason: "the file ends inside the WAV header".into() });
        }
        Err(hound::Error::IoError(e)) => return Err(io_err(e)),
        Err(e) => return Ok(WavAttempt::Declined(format!("{e}"))),
    };
    let spec = wav.spec();
    check_rate(source, spec.sample_rate)?;
    let channels = usize::from(spec.channels);
    let declared = u64::from(wav.duration());
    let limit = max_frames(opts, spec.sample_rate);
    // Never trust the header for the allocation: each frame takes at least one byte.
    let capacity = declared.min(input.byte_len()).min(limit.saturating_add(1));
    let mut mono = Vec::with_capacity(capacity as usize);

    let read = match (spec.sample_format, spec.bits_per_sample) {
        // the common case in bulk: hound has read the header and stands at the samples
        (hound::SampleFormat::Int, 16) => {
            let samples = u64::from(wav.len());
            read_pcm16(wav.into_inner(), samples, channels, limit, &mut mono)
        }
        (hound::SampleFormat::Int, bits @ (8 | 24 | 32)) => {
            let scale = 1.0 / f64::from(1u32 << (bits - 1));
            let convert = |s: i32| (f64::from(s) * scale) as f32;
            read_hound(wav.samples::<i32>(), channels, limit, &mut mono, convert)
        }
        (hound::SampleFormat::Float, 32) => read_hound(wav.samples::<f32>(), channels, limit, &mut mono, |s| s),
        (format, bits) => {
            return Ok(WavAttempt::Declined(format!(
                "{bits}-bit {} samples",
                if format == hound::SampleFormat::Float { "float" } else { "integer" }
            )));
        }
    };
    match read {
        Ok(()) => {}
        Err(_) if mono.len() as u64 > limit => {
            // Stopped at the length limit (see `read_hound`).
            check_length(source, mono.len() as u64, spec.sample_rate, Some(declared), opts)?;
        }
        Err(hound::Error::IoError(e)) if is_eof(&e, input) => {
            return Err(truncated_frames(source, declared, mono.len() as u64, spec.sample_rate));
        }
        Err(hound::Error::IoError(e)) => return Err(io_err(e)),
        Err(e @ (hound::Error::Unsupported | hound::Error::TooWide)) if mono.is_empty() => {
            return Ok(WavAttempt::Declined(format!("{e}")));
        }
        Err(e) => {
            return Err(AudioError::Decode { source: source.to_string(), reason: e.to_string() });
        }
    }
    if (mono.len() as u64) < declared {
        return Err(truncated_frames(source, declared, mono.len() as u64, spec.sample_rate));
    }
    Ok(WavAttempt::Done(Decoded { mono, rate: spec.sample_rate }))
}

/// Whether an I/O error from hound means "the data ended". hound reports a short read as
/// `ErrorKind::Other`; data in memory cannot fail any other way.
fn is_eof(e: &io::Error, input: &Input<'_>) -> bool {
    e.kind() == io::ErrorKind::UnexpectedEof
        || matches!(input, Input::Memory(_))
        || (e.kind() == io::ErrorKind::Other && e.to_string().contains("read enough bytes"))
}

fn truncated_frames(source: &str, declared: u64, got: u64, rate: u32) -> AudioError {
    let secs = |n: u64| n as f64 / f64::from(rate.max(1));
    AudioError::Truncated {
        source: source.to_string(),
        reason: format!("the header promises {declared} samples ({:.3} s) but only {got} ({:.3} s) are there", secs(declared), secs(got)),
    }
}

/// Drains a hound sample iterator into `mono`, a block at a time. Stops with an error once more
/// than `limit` frames have been read (the caller then reports [`AudioError::TooLong`]).
fn read_hound<S>(
    samples: impl Iterator<Item = hound::Result<S>>,
    channels: usize,
    limit: u64,
    mono: &mut Vec<f32>,
    convert: impl Fn(S) -> f32,
) -> hound::Result<()> {
    let block = 4096 * channels.max(1);
    let mut interleaved = Vec::with_capacity(block);
    for sample in samples {
        let sample = match sample {
            Ok(s) => s,
            Err(e) => {
                push_downmixed(mono, &interleaved, channels);
                return Err(e);
            }
        };
        interleaved.push(convert(sample));
        if interleaved.len() == block {
            push_downmixed(mono, &interleaved, channels);
            interleaved.clear();
            if mono.len() as u64 > limit {
                return Err(hound::Error::FormatError("longer than the length limit"));
            }
        }
    }
    push_downmixed(mono, &interleaved, channels);
    Ok(())
}

/// [`read_hound`] for `samples` 16-bit little-endian samples read in blocks straight from the
/// data chunk, converted exactly as hound's samples are (`s / 32768`), with its errors: an
/// `UnexpectedEof` I/O error where the data ends early (after the whole frames read before it),
/// and the same stop at the length limit.
fn read_pcm16<R: Read>(mut reader: R, samples: u64, channels: usize, limit: u64, mono: &mut Vec<f32>) -> hound::Result<()> {
    let mut buf = vec![0u8; 2 * channels.max(1) * 4096];
    let mut interleaved = Vec::with_capacity(buf.len() / 2);
    let mut left = samples.saturating_mul(2);
    while left > 0 {
        let want = buf.len().min(usize::try_from(left).unwrap_or(usize::MAX));
        let mut got = 0;
        while got < want {
            match reader.read(&mut buf[got..want]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(hound::Error::IoError(e)),
            }
        }
        interleaved.clear();
        interleaved.extend(buf[..got].chunks_exact(2).map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0));
        push_downmixed(mono, &interleaved, channels);
        left -= got as u64;
        if got < want {
            return Err(hound::Error::IoError(io::Error::new(io::ErrorKind::UnexpectedEof, "the data ends early")));
        }
        if mono.len() as u64 > limit {
            return Err(hound::Error::FormatError("longer than the length limit"));
        }
    }
    Ok(())
}

/// How far into a stream symphonia's probe looks for a container's marker (its default).
const PROBE_DEPTH: usize = 1 << 20;

/// The `fmt ` chunks of the RIFF/WAVE header that starts at `pos` in `buf`, in order, before
/// its `data` chunk and within the 4 kB after it (a reader may parse each of them).
fn fmt_chunks_at(buf: &[u8], pos: usize) -> Vec<&[u8]> {
    let buf = &buf[pos..buf.len().min(pos + 4096)];
    let mut found = Vec::new();
    let mut at = 12usize;
    while at + 8 <= buf.len() {
        let len = u32::from_le_bytes([buf[at + 4], buf[at + 5], buf[at + 6], buf[at + 7]]);
        let end = buf.len().min((at + 8).saturating_add(len as usize));
        match &buf[at..at + 4] {
            b"fmt " => found.push(&buf[at + 8..end]),
            b"data" => break,
            _ => {}
        }
        at = at.saturating_add(8).saturating_add(len as usize).saturating_add(len as usize & 1);
    }
    found
}

/// The first `fmt ` chunk of the RIFF/WAVE header at `pos` ([`fmt_chunks_at`]).
fn fmt_chunk_at(buf: &[u8], pos: usize) -> Option<&[u8]> {
    fmt_chunks_at(buf, pos).into_iter().next()
}

/// The first `fmt ` chunk of the input's WAV header (at its start), for error messages.
fn wav_fmt_chunk(input: &Input<'_>) -> Option<Vec<u8>> {
    fmt_chunk_at(&input.prefix(4096), 0).map(<[u8]>::to_vec)
}

/// Refuses a WAV header that the third-party WAV reader cannot take without an arithmetic
/// overflow (a panic in builds with overflow checks, an abort in a game built with
/// `panic = "abort"`; both found by fuzzing), wherever symphonia's probe would find it: at the
/// start, or past other bytes within its probe depth.
/// - a frame (channels × bytes per sample) over 65 535 bytes: multiplied in 16 bits;
/// - an extensible header whose speaker mask names fewer speakers than it has channels, by 32 or
///   more or with the mask's top bit set: the missing speakers are added by a 32-bit shift.
fn wav_fmt_fits(input: &Input<'_>, source: &str) -> Result<(), AudioError> {
    // a voice line in memory (most of them: the plugin's assets) is scanned in place
    let buf = input.prefix(PROBE_DEPTH + 4096);
    let refuse = |reason: String| Err(AudioError::Unsupported { source: source.to_string(), reason });
    let headers =
        (0..buf.len().saturating_sub(11).min(PROBE_DEPTH + 1)).filter(|&p| &buf[p..p + 4] == b"RIFF" && &buf[p + 8..p + 12] == b"WAVE");
    // every `fmt ` chunk of each header: symphonia parses a second one too (found by fuzzing)
    for fmt in headers.flat_map(|p| fmt_chunks_at(&buf, p)).filter(|f| f.len() >= 16) {
        let tag = u16::from_le_bytes([fmt[0], fmt[1]]);
        let channels = u32::from(u16::from_le_bytes([fmt[2], fmt[3]]));
        let bits = u32::from(u16::from_le_bytes([fmt[14], fmt[15]]));
        if channels * (bits / 8) > u32::from(u16::MAX) {
            return refuse(format!("a WAV frame of {channels} channels of {bits} bits is larger than WAV allows (65 535 bytes)"));
        }
        if tag == 0xFFFE && fmt.len() >= 24 {
            let mask = u32::from_le_bytes([fmt[20], fmt[21], fmt[22], fmt[23]]);
            let missing = channels.saturating_sub(mask.count_ones());
            if missing > 0 && (missing >= 32 || mask & 0x8000_0000 != 0) {
                return refuse(format!(
                    "a WAV of {channels} channels whose speaker mask 0x{mask:08X} places only {} of them",
                    mask.count_ones()
                ));
            }
        }
    }
    Ok(())
}

/// A short description of a WAV file's encoding from its `fmt ` chunk, for error messages.
fn describe_wav_format(input: &Input<'_>) -> String {
    match wav_fmt_chunk(input) {
        Some(fmt) if fmt.len() >= 16 => {
            let tag = u16::from_le_bytes([fmt[0], fmt[1]]);
            let bits = u16::from_le_bytes([fmt[14], fmt[15]]);
            let name = match tag {
                0x0001 => "PCM",
                0x0002 => "Microsoft ADPCM",
                0x0003 => "IEEE float",
                0x0006 => "A-law",
                0x0007 => "μ-law",
                0x0011 => "IMA ADPCM",
                0x0050 => "MPEG",
                0x0055 => "MPEG layer 3",
                0xFFFE => "extensible",
                _ => "unknown",
            };
            format!("WAV encoding 0x{tag:04X} ({name}, {bits} bits per sample)")
        }
        _ => "WAV encoding".to_string(),
    }
}

/// Maps a symphonia error met while reading the container.
fn symphonia_error(source: &str, err: SymphoniaError, what: &str) -> AudioError {
    let source = source.to_string();
    match err {
        SymphoniaError::IoError(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
            AudioError::Truncated { source, reason: format!("the data ends unexpectedly in {what}") }
        }
        SymphoniaError::IoError(error) => AudioError::Io { source, error },
        SymphoniaError::Unsupported(feature) => AudioError::Unsupported { source, reason: feature.to_string() },
        other => AudioError::Decode { source, reason: format!("{what}: {other}") },
    }
}

/// Decodes the first audio track with symphonia.
fn decode_symphonia(input: &Input<'_>, container: Container, source: &str, opts: &AudioOptions) -> Result<Decoded, AudioError> {
    // the probe may find a WAV header past the bytes that made this look like another container
    wav_fmt_fits(input, source)?;
    let media = input.media_source().map_err(|error| AudioError::Io { source: source.to_string(), error })?;
    let mss = MediaSourceStream::new(media, Default::default());
    let mut hint = Hint::new();
    hint.with_extension(container.extension());
    let mut format = symphonia::default::get_probe()
        .probe(&hint, mss, FormatOptions::default(), MetadataOptions::default())
        .map_err(|e| symphonia_error(source, e, "the stream headers"))?;

    let track = format
        .default_track(TrackType::Audio)
        .ok_or_else(|| AudioError::Unsupported { source: source.to_string(), reason: "no audio track".into() })?;
    let track_id = track.id;
    let mut declared = track.num_frames;
    let params =
        track.codec_params.as_ref().and_then(|p| p.audio()).cloned().ok_or_else(|| AudioError::Unsupported {
            source: source.to_string(),
            reason: "the audio track has no codec parameters".into(),
        })?;
    let lossy = [CODEC_ID_MP1, CODEC_ID_MP2, CODEC_ID_MP3, CODEC_ID_VORBIS].contains(&params.codec);
    // Lossy streams may only estimate their length (MP3 without a Xing tag: from the bit rate);
    // one that claims more than 64 samples per byte of file is a corrupt header, so ignore it.
    if lossy && declared.is_some_and(|d| d / 64 > input.byte_len()) {
        declared = None;
    }
    if let Some(rate) = params.sample_rate {
        check_rate(source, rate)?;
    }
    let mut decoder =
        symphonia::default::get_codecs().make_audio_decoder(&params, &AudioDecoderOptions::default()).map_err(|e| match e {
            SymphoniaError::Unsupported(feature) => {
                AudioError::Unsupported { source: source.to_string(), reason: format!("codec not supported ({feature})") }
            }
            other => symphonia_error(source, other, "the codec setup"),
        })?;

    let mut rate = params.sample_rate;
    let mut mono: Vec<f32> = Vec::new();
    let mut interleaved: Vec<f32> = Vec::new();
    let mut max_packet_frames = params.max_frames_per_packet.unwrap_or(0);
    // A packet that failed to decode; fatal unless it is the last one (then the file was cut).
    let mut bad_packet: Option<String> = None;
    loop {
        let packet = match format.next_packet() {
            Ok(Some(packet)) => packet,
            Ok(None) | Err(SymphoniaError::ResetRequired) => break,
            Err(e) => {
                let err = symphonia_error(source, e, "a packet");
                return Err(match (err, bad_packet) {
                    (AudioError::Decode { .. }, Some(reason)) => AudioError::Decode { source: source.to_string(), reason },
                    (err, _) => err,
                });
            }
        };
        if packet.track_id != track_id {
            continue;
        }
        if let Some(reason) = bad_packet.take() {
            return Err(AudioError::Decode { source: source.to_string(), reason });
        }
        match decoder.decode(&packet) {
            Ok(buf) => {
                let spec = buf.spec();
                let buf_rate = spec.rate();
                let channels = spec.channels().count();
                match rate {
                    Some(r) if r != buf_rate && !mono.is_empty() => {
                        return Err(AudioError::Unsupported {
                            source: source.to_string(),
                            reason: format!("the sample rate changes from {r} Hz to {buf_rate} Hz mid-stream"),
                        });
                    }
                    _ => rate = Some(buf_rate),
                }
                check_rate(source, buf_rate)?;
                max_packet_frames = max_packet_frames.max(buf.frames() as u64);
                buf.copy_to_vec_interleaved::<f32>(&mut interleaved);
                push_downmixed(&mut mono, &interleaved, channels);
                check_length(source, mono.len() as u64, buf_rate, declared, opts)?;
            }
            Err(SymphoniaError::ResetRequired) => break,
            Err(SymphoniaError::Unsupported(feature)) => {
                return Err(AudioError::Unsupported {
                    source: source.to_string(),
                    reason: format!("codec feature not supported ({feature})"),
                });
            }
            Err(SymphoniaError::IoError(e)) => {
                bad_packet = Some(format!("a packet cannot be decoded ({e})"));
            }
            Err(e) => bad_packet = Some(format!("a packet cannot be decoded ({e})")),
        }
    }

    let rate = rate.unwrap_or(0);
    if bad_packet.is_some() {
        // The last packet was damaged: the stream was cut inside it.
        return Err(AudioError::Truncated { source: source.to_string(), reason: "the data ends unexpectedly in the last packet".into() });
    }
    if let Some(declared) = declared {
        let got = mono.len() as u64;
        // Lossless streams must deliver exactly what the header says. Lossy headers may only
        // estimate the length (e.g. MP3 without a Xing tag), so allow some slack there.
        let slack = if lossy { (declared / 10).max(4 * max_packet_frames.max(1152)) } else { 0 };
        if got.saturating_add(slack) < declared {
            return Err(truncated_frames(source, declared, got, rate));
        }
    }
    Ok(Decoded { mono, rate })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampled_len_rounds() {
        assert_eq!(resampled_len(0, 44_100, 16_000), 0);
        assert_eq!(resampled_len(44_100, 44_100, 16_000), 16_000);
        assert_eq!(resampled_len(3, 44_100, 16_000), 1); // 1.088
        assert_eq!(resampled_len(1, 32_000, 16_000), 1); // 0.5 rounds up
        assert_eq!(resampled_len(7, 8_000, 16_000), 14);
        assert_eq!(resampled_len(10, 0, 16_000), 0);
    }

    #[test]
    fn sniff_recognises_containers() {
        assert_eq!(sniff(b"RIFF\x24\0\0\0WAVEfmt "), Sniff::Known(Container::Wav));
        assert_eq!(sniff(b"OggS\0\x02\0\0\0\0\0\0\0\0\0\0"), Sniff::Known(Container::Ogg));
        assert_eq!(sniff(b"fLaC\0\0\0\x22"), Sniff::Known(Container::Flac));
        assert_eq!(sniff(b"ID3\x04\0\0\0\0\0\0"), Sniff::Known(Container::Mp3));
        assert_eq!(sniff(&[0xFF, 0xFB, 0x90, 0x64]), Sniff::Known(Container::Mp3));
        assert_eq!(sniff(&[0xFF, 0xFB, 0xF0, 0x64]), Sniff::Unknown); // bitrate index 15
        assert_eq!(sniff(b"RIF"), Sniff::ShortWav);
        assert_eq!(sniff(b"RIFF\0\0\0\0WA"), Sniff::ShortWav);
        assert_eq!(sniff(b"RIFF\0\0\0\0AVI LIST"), Sniff::Unknown);
        assert_eq!(sniff(b"hello world, this is text"), Sniff::Unknown);
        assert_eq!(sniff(b""), Sniff::Unknown);
    }

    #[test]
    fn downmix_averages_and_does_not_overflow() {
        let mut out = Vec::new();
        push_downmixed(&mut out, &[1.0, 0.0, 0.5, 0.5, f32::MAX, f32::MAX], 2);
        assert_eq!(out, vec![0.5, 0.5, f32::MAX]);
    }

    #[test]
    fn error_messages_name_the_file() {
        let e = AudioError::TooLong { source: "voice.wav".into(), seconds: 712.0, max: 600.0 };
        assert_eq!(e.to_string(), "voice.wav: audio is 712.0 s long, longer than the maximum of 600.0 s");
        assert_eq!(e.file(), "voice.wav");
        let e = AudioError::BadRate { source: MEMORY_SOURCE.into(), rate: 4000 };
        assert_eq!(e.to_string(), "<memory>: sample rate of 4000 Hz is outside the supported range of 8000 to 192000 Hz");
    }

    #[test]
    fn exact_alignment_for_common_rates() {
        // An impulse at input sample k must come out at k·to/from.
        for (from, to) in [(44_100, 16_000), (48_000, 16_000), (8_000, 16_000), (11_025, 16_000)] {
            let mut x = vec![0f32; 4000];
            x[1234] = 1.0;
            let y = resample(&x, from, to);
            let peak = y.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|p| p.0);
            let want = (1234.0 * f64::from(to) / f64::from(from)).round() as usize;
            let got = peak.unwrap();
            assert!(got.abs_diff(want) <= 1, "{from}->{to}: peak at {got}, want {want}");
        }
    }

    /// An extensible WAV header of `channels` 16-bit channels with speaker mask `mask`.
    fn extensible_wav(channels: u16, mask: u32) -> Vec<u8> {
        let mut fmt = Vec::new();
        fmt.extend_from_slice(&0xFFFEu16.to_le_bytes());
        fmt.extend_from_slice(&channels.to_le_bytes());
        fmt.extend_from_slice(&16_000u32.to_le_bytes());
        fmt.extend_from_slice(&(16_000 * 2 * u32::from(channels)).to_le_bytes());
        fmt.extend_from_slice(&(2 * channels).to_le_bytes());
        fmt.extend_from_slice(&16u16.to_le_bytes());
        fmt.extend_from_slice(&22u16.to_le_bytes());
        fmt.extend_from_slice(&16u16.to_le_bytes());
        fmt.extend_from_slice(&mask.to_le_bytes());
        // KSDATAFORMAT_SUBTYPE_PCM
        fmt.extend_from_slice(&[1, 0, 0, 0, 0, 0, 0x10, 0, 0x80, 0, 0, 0xAA, 0, 0x38, 0x9B, 0x71]);
        let data = vec![0u8; 2 * usize::from(channels) * 64];
        let mut wav = b"RIFF".to_vec();
        wav.extend_from_slice(&((4 + 8 + fmt.len() + 8 + data.len()) as u32).to_le_bytes());
        wav.extend_from_slice(b"WAVEfmt ");
        wav.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
        wav.extend_from_slice(&fmt);
        wav.extend_from_slice(b"data");
        wav.extend_from_slice(&(data.len() as u32).to_le_bytes());
        wav.extend_from_slice(&data);
        wav
    }

    #[test]
    fn a_speaker_mask_the_wav_reader_cannot_widen_is_refused_wherever_the_header_is() {
        // 40 channels, 2 speakers placed: symphonia's WAV reader would shift by 38 bits. At the
        // start of a file hound reads it (no speaker positions needed for a mono mix); past bytes
        // that look like an MP3 frame, symphonia's probe scans on and finds it (the fuzzer's case).
        let opts = AudioOptions::default();
        let bad = extensible_wav(40, 0b11);
        let clip = AudioClip::from_bytes(&bad, Some("wav"), &opts).unwrap();
        assert_eq!(clip.samples.len(), 64);
        let hidden = |wav: &[u8]| [&[0xFF, 0xFF][..], wav].concat();
        match AudioClip::from_bytes(&hidden(&bad), Some("wav"), &opts) {
            Err(AudioError::Unsupported { reason, .. }) => assert!(reason.contains("speaker mask 0x00000003"), "{reason}"),
            other => panic!("{other:?}"),
        }
        // a mask with its top bit set and a speaker missing: the same shift, by 32
        match AudioClip::from_bytes(&hidden(&extensible_wav(3, 0x8000_0001)), Some("wav"), &opts) {
            Err(AudioError::Unsupported { reason, .. }) => assert!(reason.contains("speaker mask 0x80000001"), "{reason}"),
            other => panic!("{other:?}"),
        }
        // masks the reader can widen or narrow are still read
        for (channels, mask) in [(2, 0b11), (4, 0b11), (1, 0b111)] {
            let clip = AudioClip::from_bytes(&extensible_wav(channels, mask), Some("wav"), &opts);
            assert!(clip.is_ok(), "{channels} channels, mask {mask:#b}: {clip:?}");
        }
    }

    /// RMS of `x`.
    fn rms(x: &[f32]) -> f32 {
        (x.iter().map(|v| v * v).sum::<f32>() / x.len().max(1) as f32).sqrt()
    }

    #[test]
    fn the_fft_resampler_passes_the_speech_band_at_least_as_exactly_as_the_sinc_resampler_and_stops_aliases() {
        let tone = |rate: u32, hz: f32, n: usize| -> Vec<f32> {
            (0..n).map(|i| (std::f32::consts::TAU * hz * i as f32 / rate as f32).sin() * 0.25).collect()
        };
        for (from, to) in [(22_050u32, 16_000u32), (44_100, 16_000), (48_000, 16_000), (8_000, 16_000), (32_000, 16_000), (16_000, 22_050)]
        {
            let n = from as usize; // one second
            let expected = resampled_len(n, from, to);
            // away from the clip's edges (where both filters see the zeros outside it)
            let mid = expected / 10..expected - expected / 10;
            let err = |y: &[f32], ideal: &[f32]| {
                let d: Vec<f32> = y[mid.clone()].iter().zip(&ideal[mid.clone()]).map(|(a, b)| a - b).collect();
                rms(&d) / rms(&ideal[mid.clone()])
            };
            // up to 0.44 of the lower rate: 7 kHz for 16 kHz output
            for share in [0.01f32, 0.08, 0.25, 0.44] {
                let hz = share * from.min(to) as f32;
                let (x, ideal) = (tone(from, hz, n), tone(to, hz, expected));
                let fft = fft_resample(&x, from, to, expected).expect("small rate terms");
                let sinc = sinc_resample(&x, from, to, expected).unwrap();
                assert_eq!(fft.len(), expected);
                let (ef, es) = (err(&fft, &ideal), err(&sinc, &ideal));
                assert!(ef < 2e-3 && ef <= es + 1e-4, "{from} -> {to}, {hz} Hz: FFT resampler off by {ef}, sinc by {es}");
            }
            // what lies above the output's Nyquist frequency does not fold back into it
            if from > to {
                let alias = tone(from, 0.56 * to as f32, n);
                let folded = fft_resample(&alias, from, to, expected).unwrap();
                let level = rms(&folded[mid.clone()]) / rms(&alias);
                assert!(level < 1e-3, "{from} -> {to}: a tone at 0.56 of the output rate comes through at {level}");
            }
        }
        // rate pairs whose lowest terms are large go to the sinc resampler
        assert!(fft_resample(&[0.0; 100], 44_101, 16_000, 36).is_none());
        assert_eq!(resample(&[0.5; 100], 44_101, 16_000).len(), resampled_len(100, 44_101, 16_000));
    }

    #[test]
    fn a_kept_resampler_gives_what_a_new_one_gives() {
        // A thread of its own: the cache starts empty, so the first call builds each resampler.
        std::thread::spawn(|| {
            let tone = |n: usize, f: f32| (0..n).map(|i| (i as f32 * f).sin() * 0.5).collect::<Vec<f32>>();
            let (a, b) = (tone(9000, 0.05), tone(4321, 0.21));
            let first = resample(&a, 44_100, 16_000);
            let other = resample(&b, 48_000, 16_000);
            // the same rates again (a kept resampler, reset) and another signal in between
            assert_eq!(resample(&b, 44_100, 16_000).len(), resampled_len(b.len(), 44_100, 16_000));
            assert_eq!(resample(&a, 44_100, 16_000), first);
            assert_eq!(resample(&b, 48_000, 16_000), other);
            // more rates than the cache keeps: the oldest is built anew, with the same output
            for rate in [8_000, 11_025, 22_050, 32_000] {
                assert_eq!(resample(&b, rate, 16_000).len(), resampled_len(b.len(), rate, 16_000));
            }
            assert_eq!(resample(&a, 44_100, 16_000), first);
            RESAMPLERS.with_borrow(|cache| assert!(cache.len() <= CACHED_RESAMPLERS));
            FFT_RESAMPLERS.with_borrow(|cache| assert!(cache.len() <= CACHED_RESAMPLERS));
            // an odd rate pair, through the sinc resampler and its cache
            let odd = resample(&a, 44_101, 16_000);
            assert_eq!(resample(&b, 44_101, 16_000).len(), resampled_len(b.len(), 44_101, 16_000));
            assert_eq!(resample(&a, 44_101, 16_000), odd);
        })
        .join()
        .unwrap();
    }
}
