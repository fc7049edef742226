//! The frame measures of prosody: energy, and pitch with a voicing measure by YIN (de Cheveigné
//! and Kawahara, 2002), its difference function computed through the FFT.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

/// Energy of digital silence, dB (the floor of every energy value).
pub(crate) const SILENT_DB: f32 = -100.0;

/// Length of the energy window, seconds.
const ENERGY_SECONDS: f32 = 0.04;
/// Length of YIN's integration window, seconds (longer than one period at 60 Hz).
const YIN_SECONDS: f32 = 0.025;

/// What one frame of audio measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FrameMeasure {
    /// Mean power, dBFS (a full-scale sine is −3 dB), at least [`SILENT_DB`].
    pub(crate) energy_db: f32,
    /// Fundamental frequency, Hz, at YIN's best lag in the pitch range.
    pub(crate) f0: f32,
    /// YIN's aperiodicity at that lag: near 0 for a periodic sound, near 1 for noise.
    pub(crate) aperiodicity: f32,
}

/// Measures frames of a signal at one sample rate: the windows, lags and FFT plans, made once.
#[derive(Clone)]
pub(crate) struct FrameAnalyser {
    rate: f32,
    energy_len: usize,
    win: usize,
    tau_min: usize,
    tau_max: usize,
    /// Samples a frame's YIN reads: the window and the largest lag (and one more, for the
    /// interpolation).
    span: usize,
    fft: Arc<dyn RealToComplex<f32>>,
    ifft: Arc<dyn ComplexToReal<f32>>,
    a: Vec<f32>,
    b: Vec<f32>,
    spec_a: Vec<Complex<f32>>,
    spec_b: Vec<Complex<f32>>,
    corr: Vec<f32>,
    seg: Vec<f32>,
    cmnd: Vec<f32>,
    /// YIN's difference function and its running sum, per lag (`tau_max + 2`).
    diff: Vec<f64>,
    running: Vec<f64>,
    /// The FFTs' scratch space.
    scratch: Vec<Complex<f32>>,
}

impl FrameAnalyser {
    /// An analyser for audio at `rate` Hz, for pitch between `min_f0` and `max_f0` Hz.
    pub(crate) fn new(rate: u32, min_f0: f32, max_f0: f32) -> Self {
        let rate = rate.max(1) as f32;
        let max_f0 = max_f0.clamp(1.0, rate / 4.0);
        let min_f0 = min_f0.clamp(1.0, max_f0);
        let tau_min = ((rate / max_f0).floor() as usize).max(2);
        let tau_max = ((rate / min_f0).ceil() as usize).max(tau_min + 1);
        let win = ((YIN_SECONDS * rate).round() as usize).max(tau_max / 2).max(4);
        let span = win + tau_max + 2;
        let n = fft_len(span);
        let mut planner = RealFftPlanner::<f32>::new();
        let fft = planner.plan_fft_forward(n);
        let ifft = planner.plan_fft_inverse(n);
        let spec_a = fft.make_output_vec();
        let spec_b = fft.make_output_vec();
        let scratch = vec![Complex::default(); fft.get_scratch_len().max(ifft.get_scratch_len())];
        FrameAnalyser {
            rate,
            energy_len: ((ENERGY_SECONDS * rate).round() as usize).max(1),
            win,
            tau_min,
            tau_max,
            span,
            a: vec![0.0; n],
            b: vec![0.0; n],
            corr: vec![0.0; n],
            spec_a,
            spec_b,
            fft,
            ifft,
            seg: vec![0.0; span],
            cmnd: vec![1.0; tau_max + 2],
            diff: vec![0.0; tau_max + 2],
            running: vec![0.0; tau_max + 2],
            scratch,
        }
    }

    /// Samples after a frame's centre that its measures read.
    pub(crate) fn reach(&self) -> usize {
        (self.span / 2).max(self.energy_len / 2) + 1
    }

    /// The measures of the frame centred at sample `centre` of `samples` (whose first sample
    /// is sample `offset` of the signal; samples outside it are zero).
    pub(crate) fn measure(&mut self, samples: &[f32], offset: usize, centre: usize) -> FrameMeasure {
        let at = |i: isize| -> f32 {
            let k = i - offset as isize;
            if k < 0 { 0.0 } else { samples.get(k as usize).copied().filter(|x| x.is_finite()).unwrap_or(0.0) }
        };
        let c = centre as isize;
        // the samples in [start, start + len) of the signal, from the slice where it holds them all
        let inside = |start: isize, len: usize| -> Option<&[f32]> {
            let k = usize::try_from(start - offset as isize).ok()?;
            samples.get(k..k.checked_add(len)?)
        };
        let finite = |x: f32| if x.is_finite() { x } else { 0.0 };
        let e0 = c - (self.energy_len / 2) as isize;
        let sum = match inside(e0, self.energy_len) {
            Some(s) => sum_squares(s),
            None => (0..self.energy_len as isize).map(|j| f64::from(at(e0 + j)).powi(2)).sum::<f64>(),
        };
        let power = sum / self.energy_len as f64;
        let energy_db = ((10.0 * (power + 1e-10).log10()) as f32).max(SILENT_DB);
        let s0 = c - (self.span / 2) as isize;
        match inside(s0, self.span) {
            Some(s) => self.seg.iter_mut().zip(s).for_each(|(x, &v)| *x = finite(v)),
            None => {
                for (j, x) in self.seg.iter_mut().enumerate() {
                    *x = at(s0 + j as isize);
                }
            }
        }
        let (f0, aperiodicity) = self.yin();
        FrameMeasure { energy_db, f0, aperiodicity }
    }

    /// YIN on the segment: the best lag's frequency and aperiodicity.
    fn yin(&mut self) -> (f32, f32) {
        let (win, tau_max) = (self.win, self.tau_max);
        let n = self.a.len();
        self.a.fill(0.0);
        self.b.fill(0.0);
        self.a[..win].copy_from_slice(&self.seg[..win]);
        self.b[..self.span].copy_from_slice(&self.seg);
        // the plans fit the buffers they were made with: these calls cannot fail
        if self.fft.process_with_scratch(&mut self.a, &mut self.spec_a, &mut self.scratch).is_err()
            || self.fft.process_with_scratch(&mut self.b, &mut self.spec_b, &mut self.scratch).is_err()
        {
            return (0.0, 1.0);
        }
        for (x, y) in self.spec_a.iter_mut().zip(&self.spec_b) {
            *x = x.conj() * y;
        }
        if self.ifft.process_with_scratch(&mut self.spec_a, &mut self.corr, &mut self.scratch).is_err() {
            return (0.0, 1.0);
        }
        // d(τ) = Σ_{j<W} (x_j − x_{j+τ})² from the correlation and the window's energy at each
        // lag (slid along the segment), then d(τ) · τ / Σ_{t≤τ} d(t) in a second pass (the
        // divisions off the running sums' chain)
        let seg = &self.seg;
        let e0 = sum_squares(&seg[..win]);
        let scale = 1.0 / n as f64;
        let (mut energy, mut running) = (e0, 0.0f64);
        for tau in 1..=tau_max + 1 {
            let (leaving, entering) = (f64::from(seg[tau - 1]), f64::from(seg[tau + win - 1]));
            energy += entering * entering - leaving * leaving;
            let d = (e0 + energy - 2.0 * scale * f64::from(self.corr[tau])).max(0.0);
            running += d;
            self.diff[tau] = d;
            self.running[tau] = running;
        }
        self.cmnd[0] = 1.0;
        for (tau, ((c, &d), &r)) in self.cmnd.iter_mut().zip(&self.diff).zip(&self.running).enumerate().take(tau_max + 2).skip(1) {
            *c = if r > 1e-12 { (d * tau as f64 / r) as f32 } else { 1.0 };
        }
        // the first dip under the threshold, followed to its minimum; else the deepest dip
        let range = self.tau_min..=tau_max;
        let mut best = range.clone().find(|&t| self.cmnd[t] < YIN_THRESHOLD);
        if let Some(t) = best.as_mut() {
            while *t < tau_max && self.cmnd[*t + 1] < self.cmnd[*t] {
                *t += 1;
            }
        }
        let tau = best.unwrap_or_else(|| range.min_by(|&x, &y| self.cmnd[x].total_cmp(&self.cmnd[y])).unwrap_or(self.tau_min));
        // parabolic interpolation around the lag
        let (l, m, r) = (self.cmnd[tau - 1], self.cmnd[tau], self.cmnd[tau + 1]);
        let den = l - 2.0 * m + r;
        let shift = if den > 1e-9 { (0.5 * (l - r) / den).clamp(-0.5, 0.5) } else { 0.0 };
        let lag = tau as f32 + shift;
        (self.rate / lag, m.clamp(0.0, 1.0))
    }
}

/// `Σ x²` of the finite values of `x` (others count as zero), in f64, summed in eight lanes.
fn sum_squares(x: &[f32]) -> f64 {
    let sq = |v: f32| if v.is_finite() { f64::from(v) * f64::from(v) } else { 0.0 };
    let mut lanes = [0.0f64; 8];
    let mut chunks = x.chunks_exact(8);
    for c in &mut chunks {
        for (l, &v) in lanes.iter_mut().zip(c) {
            *l += sq(v);
        }
    }
    lanes.iter().sum::<f64>() + chunks.remainder().iter().map(|&v| sq(v)).sum::<f64>()
}

/// The FFT length for a segment of `span` samples: the smallest even length of at least
/// `span` whose prime factors are 2, 3 and 5 (the correlation's lags up to the largest are then
/// free of wrap-around, as at any length of at least `span`; 720 for 16 kHz instead of 1024).
fn fft_len(span: usize) -> usize {
    let smooth = |mut n: usize| {
        for p in [2, 3, 5] {
            while n.is_multiple_of(p) {
                n /= p;
            }
        }
        n == 1
    };
    (span.max(2)..).find(|&n| n.is_multiple_of(2) && smooth(n)).expect("a 5-smooth number above any span")
}

/// YIN's absolute threshold: the first lag whose aperiodicity is under it is the period.
const YIN_THRESHOLD: f32 = 0.15;

#[cfg(test)]
mod tests {
    use super::*;

    fn harmonic(f0: f32, rate: u32, secs: f32) -> Vec<f32> {
        (0..(secs * rate as f32) as usize)
            .map(|i| {
                let t = i as f32 / rate as f32;
                (1..=6).map(|k| (std::f32::consts::TAU * f0 * k as f32 * t).sin() * 0.3 / k as f32).sum()
            })
            .collect()
    }

    #[test]
    fn yin_finds_the_period_of_a_harmonic_signal() {
        for f0 in [65.0, 120.0, 220.0, 380.0] {
            let x = harmonic(f0, 16_000, 0.3);
            let mut a = FrameAnalyser::new(16_000, 60.0, 400.0);
            let m = a.measure(&x, 0, 2400);
            assert!((m.f0 / f0 - 1.0).abs() < 0.01, "{f0} Hz measured as {} Hz", m.f0);
            assert!(m.aperiodicity < 0.05, "{f0} Hz: aperiodicity {}", m.aperiodicity);
        }
    }

    #[test]
    fn the_fft_length_is_even_five_smooth_and_covers_the_segment() {
        assert_eq!(fft_len(669), 720);
        assert_eq!(fft_len(1), 2);
        for span in 1..5000 {
            let n = fft_len(span);
            assert!(n >= span && n.is_multiple_of(2) && n < span * 2 + 2, "{span} → {n}");
        }
    }

    #[test]
    fn energy_is_in_dbfs_and_silence_is_the_floor() {
        let x: Vec<f32> = (0..4800).map(|i| (i as f32 * 0.1).sin()).collect();
        let mut a = FrameAnalyser::new(16_000, 60.0, 400.0);
        assert!((a.measure(&x, 0, 2400).energy_db + 3.01).abs() < 0.1);
        let m = a.measure(&[0.0; 4800], 0, 2400);
        assert_eq!(m.energy_db, SILENT_DB);
        assert_eq!(m.aperiodicity, 1.0);
        // samples outside the slice are zero; an offset shifts the slice
        assert_eq!(a.measure(&x, 100_000, 2400).energy_db, SILENT_DB);
    }
}
