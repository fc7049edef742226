//! Audio augmentation, applied when features are computed (the corpus keeps clean audio):
//! noise at a chosen SNR (white, pink, babble from other utterances, street-like), reverberation
//! through a synthetic room impulse response, gain, a telephone band limit, and speed changes
//! with the phone labels rescaled.
//!
//! SNR is defined as in the project's evaluation: the noise is scaled to the speech RMS (over the
//! whole clip) × 10^(−SNR/20), so `10·log10(P_speech / P_noise)` is exactly the SNR asked for.

use rand::Rng;
use rand::seq::IndexedRandom;
use realfft::RealFftPlanner;
use serde::{Deserialize, Serialize};

use crate::timing::{self, PhoneSeg};

/// Kinds of additive noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Noise {
    /// Flat spectrum.
    White,
    /// 1/f spectrum (−3 dB per octave).
    Pink,
    /// Several other utterances mixed together.
    Babble,
    /// Pink noise with a low rumble, slowly modulated, with passing swells: traffic.
    Street,
}

/// One augmentation: each step is optional; they apply in the order of the fields.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Augment {
    /// Speed factor (1.25 plays 25 % faster; phone times are divided by it).
    pub speed: Option<f32>,
    /// Reverberation time RT60 in seconds.
    pub reverb_rt60: Option<f32>,
    /// Telephone band limit (300–3400 Hz).
    pub telephone: bool,
    /// Additive noise and its SNR in dB.
    pub noise: Option<(Noise, f32)>,
    /// Gain in dB, last.
    pub gain_db: f32,
}

/// RMS of a signal (0 for an empty one).
pub fn rms(x: &[f32]) -> f32 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|&v| f64::from(v) * f64::from(v)).sum::<f64>() / x.len() as f64).sqrt() as f32
}

/// Gaussian white noise, unit variance.
pub fn white(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    // Box–Muller
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random::<f64>());
        let r = (-2.0 * u1.ln()).sqrt();
        out.push((r * (std::f64::consts::TAU * u2).cos()) as f32);
        out.push((r * (std::f64::consts::TAU * u2).sin()) as f32);
    }
    out.truncate(n);
    out
}

/// Pink noise (Paul Kellet's refined filter of white noise), unit RMS.
#[expect(clippy::excessive_precision, reason = "the filter's published coefficients, as printed")]
pub fn pink(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    let w = white(n, rng);
    let mut b = [0.0f32; 7];
    let mut out: Vec<f32> = w
        .iter()
        .map(|&x| {
            b[0] = 0.99886 * b[0] + x * 0.0555179;
            b[1] = 0.99332 * b[1] + x * 0.0750759;
            b[2] = 0.96900 * b[2] + x * 0.1538520;
            b[3] = 0.86650 * b[3] + x * 0.3104856;
            b[4] = 0.55000 * b[4] + x * 0.5329522;
            b[5] = -0.7616 * b[5] - x * 0.0168980;
            let y = b[0] + b[1] + b[2] + b[3] + b[4] + b[5] + b[6] + x * 0.5362;
            b[6] = x * 0.115926;
            y
        })
        .collect();
    normalise(&mut out);
    out
}

/// Street-like noise at `sample_rate`: pink noise plus a low rumble (< 120 Hz), slowly modulated
/// (0.1–0.4 Hz), with a few passing swells of a few seconds; unit RMS.
pub fn street(n: usize, sample_rate: u32, rng: &mut impl Rng) -> Vec<f32> {
    let sr = sample_rate as f32;
    let p = pink(n, rng);
    let brown = {
        let w = white(n, rng);
        let a = (-std::f32::consts::TAU * 120.0 / sr).exp();
        let (mut y1, mut y2) = (0.0f32, 0.0f32);
        let mut r: Vec<f32> = w
            .iter()
            .map(|&x| {
                y1 = a * y1 + (1.0 - a) * x;
                y2 = a * y2 + (1.0 - a) * y1;
                y2
            })
            .collect();
        normalise(&mut r);
        r
    };
    let f_mod = rng.random_range(0.1..0.4f32);
    let phase = rng.random_range(0.0..std::f32::consts::TAU);
    let swells: Vec<(f32, f32)> =
        (0..rng.random_range(1..4)).map(|_| (rng.random_range(0.0..n as f32 / sr), rng.random_range(1.0..3.0f32))).collect();
    let mut out: Vec<f32> = (0..n)
        .map(|i| {
            let t = i as f32 / sr;
            let m = 0.75 + 0.25 * (std::f32::consts::TAU * f_mod * t + phase).sin();
            let s: f32 = swells.iter().map(|&(c, w)| (-((t - c) / w).powi(2)).exp()).sum();
            (0.6 * p[i] + 0.8 * brown[i]) * m * (1.0 + 1.5 * s)
        })
        .collect();
    normalise(&mut out);
    out
}

/// Babble: 3–6 of `others` (other utterances), each from a random offset and looped, summed;
/// unit RMS. Falls back to pink noise when there are no others.
pub fn babble(n: usize, others: &[&[f32]], rng: &mut impl Rng) -> Vec<f32> {
    let others: Vec<&[f32]> = others.iter().copied().filter(|o| !o.is_empty()).collect();
    if others.is_empty() {
        return pink(n, rng);
    }
    let mut out = vec![0.0f32; n];
    for _ in 0..rng.random_range(3..=6) {
        let o = *others.choose(rng).expect("not empty");
        let g = 1.0 / rms(o).max(1e-6);
        let off = rng.random_range(0..o.len());
        for (i, y) in out.iter_mut().enumerate() {
            *y += g * o[(off + i) % o.len()];
        }
    }
    normalise(&mut out);
    out
}

fn normalise(x: &mut [f32]) {
    let r = rms(x);
    if r > 0.0 {
        x.iter_mut().for_each(|v| *v /= r);
    }
}

/// Adds `noise` (looped if shorter) to `speech` so that the SNR is `snr_db`.
pub fn add_noise(speech: &[f32], noise: &[f32], snr_db: f32) -> Vec<f32> {
    let (rs, rn) = (rms(speech), rms(noise));
    if rn == 0.0 || noise.is_empty() {
        return speech.to_vec();
    }
    let g = rs * 10f32.powf(-snr_db / 20.0) / rn;
    speech.iter().enumerate().map(|(i, &s)| s + g * noise[i % noise.len()]).collect()
}

/// A synthetic room impulse response: the direct sound at lag 0, a few early reflections within
/// 5–40 ms, and an exponentially decaying noise tail reaching −60 dB at `rt60` seconds.
pub fn room_impulse(rt60: f32, sample_rate: u32, rng: &mut impl Rng) -> Vec<f32> {
    let sr = sample_rate as f32;
    let len = ((rt60 * sr) as usize).max(16);
    let decay = 6.9078 / (rt60 * sr); // ln(1000): amplitude −60 dB at rt60
    let mut h: Vec<f32> = white(len, rng).into_iter().enumerate().map(|(i, x)| 0.3 * x * (-decay * i as f32).exp()).collect();
    h[0] = 1.0;
    for _ in 0..6 {
        let lag = rng.random_range((0.005 * sr) as usize..(0.04 * sr) as usize).min(len - 1);
        h[lag] += rng.random_range(-0.6..0.6f32);
    }
    // keep the direct path dominant in the first 2 ms so the timing does not shift
    let e = (0.002 * sr) as usize;
    for x in h.iter_mut().take(e).skip(1) {
        *x *= 0.1;
    }
    h
}

/// Convolves with `h` by FFT, keeping the input length (the tail past the end is cut), and
/// rescales to the input RMS.
pub fn convolve(x: &[f32], h: &[f32]) -> Vec<f32> {
    if x.is_empty() || h.is_empty() {
        return x.to_vec();
    }
    let n = (x.len() + h.len()).next_power_of_two();
    let mut planner = RealFftPlanner::<f32>::new();
    let (fwd, inv) = (planner.plan_fft_forward(n), planner.plan_fft_inverse(n));
    let spectrum = |v: &[f32]| {
        let mut buf = vec![0.0f32; n];
        buf[..v.len()].copy_from_slice(v);
        let mut out = fwd.make_output_vec();
        fwd.process(&mut buf, &mut out).expect("sizes match");
        out
    };
    let (a, b) = (spectrum(x), spectrum(h));
    let mut prod: Vec<_> = a.iter().zip(&b).map(|(p, q)| p * q).collect();
    let mut y = inv.make_output_vec();
    inv.process(&mut prod, &mut y).expect("sizes match");
    let mut y: Vec<f32> = y[..x.len()].iter().map(|v| v / n as f32).collect();
    let (rx, ry) = (rms(x), rms(&y));
    if ry > 0.0 {
        y.iter_mut().for_each(|v| *v *= rx / ry);
    }
    y
}

/// A second-order (biquad) filter section.
#[derive(Clone, Copy, Debug)]
struct Biquad {
    b: [f32; 3],
    a: [f32; 2],
}

impl Biquad {
    /// Butterworth-Q high-pass or low-pass at `f0` Hz (RBJ cookbook).
    fn new(f0: f32, sample_rate: u32, high: bool) -> Self {
        let w = std::f32::consts::TAU * f0 / sample_rate as f32;
        let (cw, alpha) = (w.cos(), w.sin() / (2.0 * std::f32::consts::FRAC_1_SQRT_2));
        let a0 = 1.0 + alpha;
        let b = if high { [(1.0 + cw) / 2.0, -(1.0 + cw), (1.0 + cw) / 2.0] } else { [(1.0 - cw) / 2.0, 1.0 - cw, (1.0 - cw) / 2.0] };
        Biquad { b: [b[0] / a0, b[1] / a0, b[2] / a0], a: [-2.0 * cw / a0, (1.0 - alpha) / a0] }
    }

    fn run(&self, x: &[f32]) -> Vec<f32> {
        let (mut x1, mut x2, mut y1, mut y2) = (0.0f32, 0.0, 0.0, 0.0);
        x.iter()
            .map(|&x0| {
                let y0 = self.b[0] * x0 + self.b[1] * x1 + self.b[2] * x2 - self.a[0] * y1 - self.a[1] * y2;
                (x2, x1, y2, y1) = (x1, x0, y1, y0);
                y0
            })
            .collect()
    }
}

/// Telephone band: 300–3400 Hz, two Butterworth sections on each side (−24 dB per octave).
pub fn telephone(x: &[f32], sample_rate: u32) -> Vec<f32> {
    let mut y = x.to_vec();
    for _ in 0..2 {
        y = Biquad::new(300.0, sample_rate, true).run(&y);
        y = Biquad::new(3400.0, sample_rate, false).run(&y);
    }
    y
}

/// Changes speed by `factor` (pitch moves with it, as a tape played faster): the audio is
/// resampled so it lasts `1 / factor` as long, and every phone time is divided by `factor`.
pub fn speed(samples: &[f32], sample_rate: u32, phones: &[PhoneSeg], factor: f32) -> (Vec<f32>, Vec<PhoneSeg>) {
    let from = (sample_rate as f64 * f64::from(factor)).round() as u32;
    let out = voca::audio::resample(samples, from, sample_rate);
    let duration = out.len() as f64 / f64::from(sample_rate);
    let mut p = timing::scale(phones, f64::from(sample_rate) / f64::from(from));
    // the last phone ends exactly with the audio
    if let Some(last) = p.last_mut() {
        last.end = duration;
    }
    (out, p)
}

impl Augment {
    /// A random augmentation for training: speed 0.9–1.1 (half the time), reverb RT60 0.2–0.8 s
    /// (a third), telephone band (a tenth), noise of each kind at 0–30 dB SNR (three quarters),
    /// gain −12…+6 dB.
    pub fn random(rng: &mut impl Rng) -> Augment {
        Augment {
            speed: rng.random_bool(0.5).then(|| rng.random_range(0.9..1.1)),
            reverb_rt60: rng.random_bool(0.33).then(|| rng.random_range(0.2..0.8)),
            telephone: rng.random_bool(0.1),
            noise: rng.random_bool(0.75).then(|| {
                (*[Noise::White, Noise::Pink, Noise::Babble, Noise::Street].choose(rng).expect("not empty"), rng.random_range(0.0..30.0))
            }),
            gain_db: rng.random_range(-12.0..6.0),
        }
    }

    /// Applies the augmentation to 16 kHz (or any rate) audio and its phones; `others` are other
    /// utterances for babble.
    pub fn apply(
        &self,
        samples: &[f32],
        sample_rate: u32,
        phones: &[PhoneSeg],
        others: &[&[f32]],
        rng: &mut impl Rng,
    ) -> (Vec<f32>, Vec<PhoneSeg>) {
        let (mut x, p) = match self.speed {
            Some(f) if (f - 1.0).abs() > 1e-6 => speed(samples, sample_rate, phones, f),
            _ => (samples.to_vec(), phones.to_vec()),
        };
        if let Some(rt60) = self.reverb_rt60 {
            x = convolve(&x, &room_impulse(rt60, sample_rate, rng));
        }
        if self.telephone {
            x = telephone(&x, sample_rate);
        }
        if let Some((kind, snr)) = self.noise {
            let n = match kind {
                Noise::White => white(x.len(), rng),
                Noise::Pink => pink(x.len(), rng),
                Noise::Babble => babble(x.len(), others, rng),
                Noise::Street => street(x.len(), sample_rate, rng),
            };
            x = add_noise(&x, &n, snr);
        }
        if self.gain_db != 0.0 {
            let g = 10f32.powf(self.gain_db / 20.0);
            x.iter_mut().for_each(|v| *v *= g);
        }
        (x, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Phone;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn speechlike(n: usize) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let t = i as f32 / 16000.0;
                let env = (std::f32::consts::TAU * 3.0 * t).sin().abs();
                env * (0.3 * (std::f32::consts::TAU * 220.0 * t).sin() + 0.1 * (std::f32::consts::TAU * 1800.0 * t).sin())
            })
            .collect()
    }

    fn snr(clean: &[f32], noisy: &[f32]) -> f32 {
        let noise: Vec<f32> = noisy.iter().zip(clean).map(|(y, s)| y - s).collect();
        20.0 * (rms(clean) / rms(&noise)).log10()
    }

    /// Power in a frequency band, dB.
    fn band_db(x: &[f32], lo: f32, hi: f32) -> f32 {
        let n = x.len().next_power_of_two();
        let mut planner = RealFftPlanner::<f32>::new();
        let fft = planner.plan_fft_forward(n);
        let mut buf = vec![0.0; n];
        buf[..x.len()].copy_from_slice(x);
        let mut out = fft.make_output_vec();
        fft.process(&mut buf, &mut out).unwrap();
        let hz = 16000.0 / n as f32;
        let p: f32 =
            out.iter().enumerate().filter(|(k, _)| (*k as f32 * hz) >= lo && (*k as f32 * hz) < hi).map(|(_, c)| c.norm_sqr()).sum();
        10.0 * (p + 1e-20).log10()
    }

    #[test]
    fn noise_is_added_at_the_snr_asked_for() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = speechlike(32000);
        let other: Vec<f32> = speechlike(20000).iter().map(|v| v * 0.7).collect();
        for kind in [Noise::White, Noise::Pink, Noise::Babble, Noise::Street] {
            for target in [-12.0f32, 0.0, 12.0, 24.0, 36.0] {
                let a = Augment { noise: Some((kind, target)), ..Default::default() };
                let (y, _) = a.apply(&s, 16000, &[], &[&other], &mut rng);
                let got = snr(&s, &y);
                assert!((got - target).abs() < 0.01, "{kind:?} at {target} dB: measured {got:.3} dB");
            }
        }
    }

    #[test]
    fn noise_colours_differ() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let tilt = |x: &[f32]| band_db(x, 4000.0, 8000.0) - band_db(x, 100.0, 500.0);
        let (w, p, st) = (white(32000, &mut rng), pink(32000, &mut rng), street(32000, 16000, &mut rng));
        assert!(tilt(&w) > 5.0, "white is flat: more power in the wide high band");
        assert!(tilt(&p) < tilt(&w) - 8.0, "pink falls with frequency");
        assert!(
            band_db(&st, 20.0, 120.0) - band_db(&st, 2000.0, 2100.0) > band_db(&p, 20.0, 120.0) - band_db(&p, 2000.0, 2100.0) + 5.0,
            "street has a rumble"
        );
    }

    #[test]
    fn telephone_band_limits() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let w = white(32000, &mut rng);
        let y = telephone(&w, 16000);
        let pass = band_db(&y, 800.0, 2500.0) - band_db(&w, 800.0, 2500.0);
        let high = band_db(&y, 5000.0, 8000.0) - band_db(&w, 5000.0, 8000.0);
        let low = band_db(&y, 20.0, 120.0) - band_db(&w, 20.0, 120.0);
        assert!(pass.abs() < 1.0 && high < -20.0 && low < -20.0, "pass {pass:.1}, high {high:.1}, low {low:.1} dB");
    }

    #[test]
    fn reverb_spreads_energy_in_time_and_keeps_timing() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut x = vec![0.0f32; 16000];
        x[1000] = 1.0;
        let y = convolve(&x, &room_impulse(0.5, 16000, &mut rng));
        assert_eq!(y.len(), x.len());
        let peak = y.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).unwrap().0;
        assert_eq!(peak, 1000, "the direct sound stays in place");
        let tail = rms(&y[1000 + 1600..1000 + 3200]);
        let late = rms(&y[1000 + 7000..1000 + 8000]);
        assert!(tail > 1e-3 && late < tail, "a decaying tail: {tail} then {late}");
    }

    #[test]
    fn speed_rescales_audio_and_labels() {
        let s = speechlike(16000);
        let p = vec![PhoneSeg { start: 0.0, end: 0.4, phone: Phone::AA }, PhoneSeg { start: 0.4, end: 1.0, phone: Phone::M }];
        let (y, q) = speed(&s, 16000, &p, 1.25);
        assert_eq!(y.len(), 12800);
        assert!((q[0].end - 0.32).abs() < 1e-6);
        timing::check_coverage(&q, 0.8).unwrap();
        let (y2, _) = speed(&s, 16000, &p, 0.8);
        assert_eq!(y2.len(), 20000);
    }

    #[test]
    fn gain_is_in_db() {
        let s = speechlike(8000);
        let (y, _) = Augment { gain_db: -6.0, ..Default::default() }.apply(&s, 16000, &[], &[], &mut ChaCha8Rng::seed_from_u64(5));
        assert!((20.0 * (rms(&y) / rms(&s)).log10() + 6.0).abs() < 1e-3);
    }

    #[test]
    fn random_policies_vary() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let a: Vec<Augment> = (0..50).map(|_| Augment::random(&mut rng)).collect();
        assert!(a.iter().any(|x| x.noise.is_some()) && a.iter().any(|x| x.noise.is_none()));
        assert!(a.iter().any(|x| x.reverb_rt60.is_some()) && a.iter().any(|x| x.speed.is_some()));
    }
}
