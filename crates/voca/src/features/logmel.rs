//! Log-mel filterbank features in pure Rust (realfft): the fast speech encoder.
//!
//! 80 mel bands (Slaney scale and area normalisation, as librosa and Whisper use), a 25 ms
//! periodic Hann window, a 20 ms hop (50 fps), centred frames with reflect padding.

use std::sync::Arc;

use ndarray::Array2;
use realfft::{RealFftPlanner, RealToComplex};

use super::{FeatureError, Features, SpeechEncoder, check_clip};
use crate::audio::AudioClip;

/// How the log energies are normalised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Normalization {
    /// Per clip, each band to zero mean and unit variance: robust to gain and channel.
    Utterance,
    /// Whisper's fixed scaling: `(max(log10 e, max − 8) + 4) / 4`.
    Whisper,
    /// Plain `log10` of the band energies.
    None,
}

/// Settings of the filterbank.
#[derive(Clone, Debug, PartialEq)]
pub struct LogMelConfig {
    /// FFT size.
    pub n_fft: usize,
    /// Window length in samples (≤ `n_fft`).
    pub win_length: usize,
    /// Hop in samples.
    pub hop: usize,
    /// Number of mel bands.
    pub n_mels: usize,
    /// Lowest band edge, Hz.
    pub f_min: f32,
    /// Highest band edge, Hz.
    pub f_max: f32,
    /// Normalisation of the log energies.
    pub normalization: Normalization,
}

impl Default for LogMelConfig {
    fn default() -> Self {
        LogMelConfig {
            n_fft: 512,
            win_length: 400,
            hop: 320,
            n_mels: 80,
            f_min: 0.0,
            f_max: 8000.0,
            normalization: Normalization::Utterance,
        }
    }
}

impl LogMelConfig {
    /// The live models' front end ([`LogMel::LIVE`]): Whisper's filterbank (400-point FFT,
    /// 10 ms hop, 100 fps, 80 bands) with plain `log10` energies, so each frame depends on its
    /// own 25 ms of audio only and a stream computes exactly what the whole clip gives.
    pub fn live() -> Self {
        LogMelConfig { normalization: Normalization::None, ..Self::whisper() }
    }

    /// Whisper's front end: 400-point FFT, 10 ms hop (100 fps), 80 bands, fixed scaling.
    pub fn whisper() -> Self {
        LogMelConfig { n_fft: 400, win_length: 400, hop: 160, n_mels: 80, f_min: 0.0, f_max: 8000.0, normalization: Normalization::Whisper }
    }
}

fn hz_to_mel(f: f32) -> f32 {
    // Slaney: linear below 1 kHz, logarithmic above
    let (f_sp, min_log_hz, min_log_mel, logstep) = (200.0 / 3.0, 1000.0, 15.0, (6.4f32).ln() / 27.0);
    if f >= min_log_hz { min_log_mel + (f / min_log_hz).ln() / logstep } else { f / f_sp }
}

fn mel_to_hz(m: f32) -> f32 {
    let (f_sp, min_log_hz, min_log_mel, logstep) = (200.0 / 3.0, 1000.0, 15.0, (6.4f32).ln() / 27.0);
    if m >= min_log_mel { min_log_hz * (logstep * (m - min_log_mel)).exp() } else { f_sp * m }
}

/// A mel filterbank `[n_mels, n_fft / 2 + 1]`.
pub type MelFilterbank = Array2<f32>;

/// Slaney-style mel filterbank with area normalisation (librosa's default).
pub fn mel_filterbank(sample_rate: u32, n_fft: usize, n_mels: usize, f_min: f32, f_max: f32) -> MelFilterbank {
    let n_bins = n_fft / 2 + 1;
    let fft_freqs: Vec<f32> = (0..n_bins).map(|i| i as f32 * sample_rate as f32 / n_fft as f32).collect();
    let (m_lo, m_hi) = (hz_to_mel(f_min), hz_to_mel(f_max));
    let pts: Vec<f32> = (0..n_mels + 2).map(|i| mel_to_hz(m_lo + (m_hi - m_lo) * i as f32 / (n_mels + 1) as f32)).collect();
    let mut fb = Array2::zeros((n_mels, n_bins));
    for m in 0..n_mels {
        let (lo, c, hi) = (pts[m], pts[m + 1], pts[m + 2]);
        let norm = 2.0 / (hi - lo);
        for (k, &f) in fft_freqs.iter().enumerate() {
            let up = (f - lo) / (c - lo);
            let down = (hi - f) / (hi - c);
            fb[[m, k]] = up.min(down).max(0.0) * norm;
        }
    }
    fb
}

/// Sample `i` of `samples`, reflected at both ends (numpy's `reflect` padding); 0 for no
/// samples.
pub fn reflect(samples: &[f32], i: isize) -> f32 {
    reflect_index(i, samples.len()).map_or(0.0, |j| samples[j])
}

/// The sample that position `i` reads in a clip of `n` samples reflected at both ends (`None`
/// for no samples).
pub fn reflect_index(i: isize, n: usize) -> Option<usize> {
    let n = n as isize;
    if i >= 0 && i < n {
        return Some(i as usize);
    }
    if n <= 1 {
        return (n == 1).then_some(0);
    }
    let period = 2 * (n - 1);
    let mut j = i.rem_euclid(period);
    if j >= n {
        j = period - j;
    }
    Some(j as usize)
}

/// FFT buffers of one [`LogMel`], reused from frame to frame.
#[derive(Clone)]
pub struct MelScratch {
    input: Vec<f32>,
    spectrum: Vec<realfft::num_complex::Complex<f32>>,
    scratch: Vec<realfft::num_complex::Complex<f32>>,
    power: Vec<f32>,
}

/// The log-mel filterbank encoder.
pub struct LogMel {
    config: LogMelConfig,
    name: String,
    window: Vec<f32>,
    /// Non-zero bin range of each band (the filters are triangles).
    ranges: Vec<(usize, usize)>,
    /// Each band's weights over its range, contiguous.
    weights: Vec<Vec<f32>>,
    fft: Arc<dyn RealToComplex<f32>>,
}

impl std::fmt::Debug for LogMel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogMel").field("config", &self.config).finish()
    }
}

impl LogMel {
    /// Name of the default configuration.
    pub const NAME: &'static str = "logmel80";
    /// Name of [`LogMelConfig::live`].
    pub const LIVE: &'static str = "logmel80-live";

    /// Builds the encoder.
    pub fn new(config: LogMelConfig) -> Self {
        assert!(config.win_length <= config.n_fft && config.hop > 0, "invalid log-mel configuration");
        let name = if config == LogMelConfig::default() {
            Self::NAME.to_string()
        } else if config == LogMelConfig::live() {
            Self::LIVE.to_string()
        } else {
            format!("logmel{}-fft{}-hop{}", config.n_mels, config.n_fft, config.hop)
        };
        // periodic Hann of win_length, centred in n_fft
        let off = (config.n_fft - config.win_length) / 2;
        let mut window = vec![0.0; config.n_fft];
        for i in 0..config.win_length {
            window[off + i] = 0.5 - 0.5 * (std::f32::consts::TAU * i as f32 / config.win_length as f32).cos();
        }
        let filters = mel_filterbank(crate::SAMPLE_RATE, config.n_fft, config.n_mels, config.f_min, config.f_max);
        let ranges = filters
            .rows()
            .into_iter()
            .map(|r| {
                let first = r.iter().position(|&x| x > 0.0).unwrap_or(0);
                let last = r.iter().rposition(|&x| x > 0.0).map_or(first, |l| l + 1);
                (first, last)
            })
            .collect();
        let weights = filters.rows().into_iter().zip(&ranges).map(|(r, &(a, b))| r.slice(ndarray::s![a..b]).to_vec()).collect();
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(config.n_fft);
        LogMel { config, name, window, ranges, weights, fft }
    }

    /// The configuration.
    pub fn config(&self) -> &LogMelConfig {
        &self.config
    }

    /// Number of frames for `n` samples: one per hop, centred, `1 + n / hop`.
    pub fn frame_count(&self, n: usize) -> usize {
        1 + n / self.config.hop
    }

    /// Whether each frame's features depend on its own samples only (no per-clip
    /// normalisation), so that frames can be computed as audio arrives.
    pub fn is_frame_local(&self) -> bool {
        self.config.normalization == Normalization::None
    }

    /// Buffers for [`LogMel::frame_energies`].
    pub fn scratch(&self) -> MelScratch {
        MelScratch {
            input: self.fft.make_input_vec(),
            spectrum: self.fft.make_output_vec(),
            scratch: self.fft.make_scratch_vec(),
            power: vec![0.0; self.config.n_fft / 2 + 1],
        }
    }

    /// The mel band energies of frame `t` (centred on sample `t · hop`) into `out` (`n_mels`),
    /// reading sample `i` (which may lie outside the clip) through `sample(i)`.
    pub fn frame_energies(&self, t: usize, sample: impl Fn(isize) -> f32, buf: &mut MelScratch, out: &mut [f32]) {
        let c = &self.config;
        let start = (t * c.hop) as isize - (c.n_fft / 2) as isize;
        for (k, x) in buf.input.iter_mut().enumerate() {
            *x = sample(start + k as isize) * self.window[k];
        }
        self.finish_frame(buf, out);
    }

    /// [`LogMel::frame_energies`] of a clip's samples (reflected at both ends), read straight
    /// from the slice where the frame lies inside it.
    pub fn frame_energies_of(&self, t: usize, samples: &[f32], buf: &mut MelScratch, out: &mut [f32]) {
        let c = &self.config;
        let start = (t * c.hop).checked_sub(c.n_fft / 2);
        match start.and_then(|s| samples.get(s..s + c.n_fft)) {
            Some(frame) => {
                for ((x, &v), &w) in buf.input.iter_mut().zip(frame).zip(&self.window) {
                    *x = v * w;
                }
                self.finish_frame(buf, out);
            }
            None => self.frame_energies(t, |i| reflect(samples, i), buf, out),
        }
    }

    /// The band energies of the windowed frame in `buf.input`.
    fn finish_frame(&self, buf: &mut MelScratch, out: &mut [f32]) {
        self.fft.process_with_scratch(&mut buf.input, &mut buf.spectrum, &mut buf.scratch).expect("fft buffer sizes are fixed");
        for (p, z) in buf.power.iter_mut().zip(&buf.spectrum) {
            *p = z.norm_sqr();
        }
        for ((r, &(a, b)), w) in out.iter_mut().zip(&self.ranges).zip(&self.weights) {
            *r = w.iter().zip(&buf.power[a..b]).map(|(w, p)| w * p).sum();
        }
    }

    /// The logarithm every normalisation starts from, in place.
    pub fn log_floor(e: &mut [f32]) {
        for x in e {
            *x = x.max(1e-10).log10();
        }
    }

    /// Mel band energies `[frames, n_mels]` before the logarithm.
    pub fn mel_energies(&self, samples: &[f32]) -> Array2<f32> {
        let c = &self.config;
        let frames = self.frame_count(samples.len());
        let mut buf = self.scratch();
        let mut out = Array2::zeros((frames, c.n_mels));
        for t in 0..frames {
            let row = out.row_mut(t).into_slice().expect("rows of a standard array are contiguous");
            self.frame_energies_of(t, samples, &mut buf, row);
        }
        out
    }

    /// Normalised log-mel features `[frames, n_mels]`.
    pub fn log_mel(&self, samples: &[f32]) -> Array2<f32> {
        let mut e = self.mel_energies(samples);
        Self::log_floor(e.as_slice_mut().expect("a standard array is contiguous"));
        match self.config.normalization {
            Normalization::None => {}
            Normalization::Whisper => {
                let max = e.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                e.mapv_inplace(|x| (x.max(max - 8.0) + 4.0) / 4.0);
            }
            Normalization::Utterance => {
                let frames = e.nrows() as f32;
                for mut col in e.columns_mut() {
                    let mean = col.sum() / frames;
                    let var = col.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / frames;
                    let inv = 1.0 / (var.sqrt() + 1e-3);
                    col.mapv_inplace(|x| (x - mean) * inv);
                }
            }
        }
        e
    }
}

impl SpeechEncoder for LogMel {
    fn name(&self) -> &str {
        &self.name
    }
    fn frame_rate(&self) -> f32 {
        crate::SAMPLE_RATE as f32 / self.config.hop as f32
    }
    fn dim(&self) -> usize {
        self.config.n_mels
    }
    fn encode(&self, clip: &AudioClip) -> Result<Features, FeatureError> {
        check_clip(&self.name, clip)?;
        Ok(Features { data: self.log_mel(&clip.samples), fps: self.frame_rate(), duration: clip.duration() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(freq: f32, secs: f32) -> Vec<f32> {
        (0..(secs * 16000.0) as usize).map(|i| (std::f32::consts::TAU * freq * i as f32 / 16000.0).sin()).collect()
    }

    #[test]
    fn filterbank_matches_librosa_shape_and_area() {
        let fb = mel_filterbank(16000, 512, 80, 0.0, 8000.0);
        assert_eq!(fb.dim(), (80, 257));
        // every band has some weight and bands are ordered by centre frequency
        let centres: Vec<usize> =
            fb.rows().into_iter().map(|r| r.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0).collect();
        assert!(fb.rows().into_iter().all(|r| r.sum() > 0.0));
        assert!(centres.windows(2).all(|w| w[0] <= w[1]));
        // Slaney mel scale: 1 kHz is mel 15
        assert!((hz_to_mel(1000.0) - 15.0).abs() < 1e-4);
        assert!((mel_to_hz(hz_to_mel(3456.0)) - 3456.0).abs() < 1e-2);
    }

    #[test]
    fn frames_at_50_fps_and_tone_lands_in_its_band() {
        let enc = LogMel::new(LogMelConfig::default());
        assert_eq!(enc.frame_rate(), 50.0);
        let clip = AudioClip::new(tone(1000.0, 1.0), 16000);
        let f = enc.encode(&clip).unwrap();
        assert_eq!(f.frames(), 51);
        assert_eq!(f.dim(), 80);
        let e = enc.mel_energies(&clip.samples);
        let mid = e.row(25);
        let peak = mid.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
        let fb = mel_filterbank(16000, 512, 80, 0.0, 8000.0);
        let bin_1k = (1000.0 * 512.0 / 16000.0f32).round() as usize;
        let best = (0..80).max_by(|&a, &b| fb[[a, bin_1k]].total_cmp(&fb[[b, bin_1k]])).unwrap();
        assert_eq!(peak, best);
    }

    #[test]
    fn utterance_normalisation_is_gain_invariant() {
        let enc = LogMel::new(LogMelConfig::default());
        // a modulated tone over broadband noise, so no band sits at the energy floor
        let mut seed = 1u32;
        let s = tone(440.0, 0.5)
            .iter()
            .enumerate()
            .map(|(i, x)| {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                x * (1.0 + (i as f32 / 800.0).sin()) + 0.05 * ((seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5)
            })
            .collect::<Vec<_>>();
        let a = enc.log_mel(&s);
        let b = enc.log_mel(&s.iter().map(|x| x * 0.1).collect::<Vec<_>>());
        let d = (&a - &b).iter().fold(0f32, |m, x| m.max(x.abs()));
        assert!(d < 1e-2, "max difference {d}");
    }

    #[test]
    fn short_and_wrong_rate_clips() {
        let enc = LogMel::new(LogMelConfig::default());
        assert_eq!(enc.encode(&AudioClip::new(vec![0.1], 16000)).unwrap().frames(), 1);
        assert!(matches!(enc.encode(&AudioClip::new(vec![], 16000)), Err(FeatureError::Empty)));
        assert!(matches!(enc.encode(&AudioClip::new(vec![0.0; 100], 8000)), Err(FeatureError::SampleRate { .. })));
    }
}
