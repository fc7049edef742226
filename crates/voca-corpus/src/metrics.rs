//! The project's evaluation curves ("How quality is judged"): phone-derived openness and
//! spreading curves at 60 fps, and the lagged correlation between a face curve and a phone curve.

use crate::phones::Phone;
use crate::teacher::FPS;
use crate::timing::PhoneSeg;

/// Gaussian width of the phone curves, seconds.
pub const CURVE_SIGMA_S: f64 = 0.040;
/// Largest lag searched, frames.
pub const MAX_LAG: i32 = 10;

/// A per-frame curve from a per-phone value, held over each phone, then smoothed by a Gaussian of
/// `sigma_s` seconds. Frame `i` samples time `i / 60`.
pub fn phone_curve(phones: &[PhoneSeg], frames: usize, value: impl Fn(Phone) -> f32, sigma_s: f64) -> Vec<f32> {
    let mut held = vec![value(Phone::Sil); frames];
    let mut k = 0;
    for (i, h) in held.iter_mut().enumerate() {
        let t = i as f64 / FPS;
        while k + 1 < phones.len() && phones[k].end <= t {
            k += 1;
        }
        if let Some(p) = phones.get(k)
            && t >= p.start
            && t < p.end
        {
            *h = value(p.phone);
        }
    }
    gaussian(&held, sigma_s * FPS)
}

/// The openness curve of the evaluation (σ = 40 ms).
pub fn openness_curve(phones: &[PhoneSeg], frames: usize) -> Vec<f32> {
    phone_curve(phones, frames, Phone::openness, CURVE_SIGMA_S)
}

/// The spreading curve of the evaluation (σ = 40 ms).
pub fn spreading_curve(phones: &[PhoneSeg], frames: usize) -> Vec<f32> {
    phone_curve(phones, frames, Phone::spreading, CURVE_SIGMA_S)
}

/// Gaussian smoothing with edge values held.
pub fn gaussian(x: &[f32], sigma_frames: f64) -> Vec<f32> {
    if sigma_frames <= 0.0 || x.is_empty() {
        return x.to_vec();
    }
    let r = (3.0 * sigma_frames).ceil() as isize;
    let kernel: Vec<f64> = (-r..=r).map(|k| (-(k as f64).powi(2) / (2.0 * sigma_frames * sigma_frames)).exp()).collect();
    let n = x.len() as isize;
    (0..n)
        .map(|i| {
            let (mut s, mut w) = (0.0, 0.0);
            for (j, &kv) in (-r..=r).zip(&kernel) {
                let idx = (i + j).clamp(0, n - 1) as usize;
                s += kv * f64::from(x[idx]);
                w += kv;
            }
            (s / w) as f32
        })
        .collect()
}

/// Pearson correlation of two equally long series (0 when either is constant).
pub fn pearson(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let ma = a[..n].iter().map(|&x| f64::from(x)).sum::<f64>() / n as f64;
    let mb = b[..n].iter().map(|&x| f64::from(x)).sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (da, db) = (f64::from(a[i]) - ma, f64::from(b[i]) - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    if saa <= 0.0 || sbb <= 0.0 { 0.0 } else { sab / (saa * sbb).sqrt() }
}

/// The highest correlation between `face` and `phones_curve` over lags of −[`MAX_LAG`] …
/// +[`MAX_LAG`] frames, and that lag: positive means the face is late (`face[i + lag]` goes with
/// `phones_curve[i]`).
pub fn best_lag(face: &[f32], phones_curve: &[f32]) -> (i32, f64) {
    let n = face.len().min(phones_curve.len()) as i32;
    let mut best = (0, f64::MIN);
    for lag in -MAX_LAG..=MAX_LAG {
        let (f, p): (Vec<f32>, Vec<f32>) =
            (0..n).filter(|&i| i + lag >= 0 && i + lag < n).map(|i| (face[(i + lag) as usize], phones_curve[i as usize])).unzip();
        let r = pearson(&f, &p);
        if r > best.1 {
            best = (lag, r);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_is_found_with_its_sign() {
        let p: Vec<f32> = (0..200).map(|i| ((i as f32) * 0.13).sin() + ((i as f32) * 0.031).cos()).collect();
        let late: Vec<f32> = (0..200).map(|i| if i >= 3 { p[i - 3] } else { p[0] }).collect();
        let (lag, r) = best_lag(&late, &p);
        assert_eq!(lag, 3);
        assert!(r > 0.99);
        let early: Vec<f32> = (0..200).map(|i| p[(i + 2).min(199)]).collect();
        assert_eq!(best_lag(&early, &p).0, -2);
    }

    #[test]
    fn curves_follow_the_tables() {
        let phones = vec![PhoneSeg { start: 0.0, end: 0.5, phone: Phone::AA }, PhoneSeg { start: 0.5, end: 1.0, phone: Phone::M }];
        let c = openness_curve(&phones, 60);
        assert!((c[10] - 1.0).abs() < 1e-3 && c[55].abs() < 1e-3);
        assert!(c[30] > 0.3 && c[30] < 0.7);
        assert_eq!(pearson(&[1.0, 1.0], &[0.0, 1.0]), 0.0);
    }
}
