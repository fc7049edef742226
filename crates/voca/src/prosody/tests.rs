use std::f32::consts::TAU;

use super::*;

const RATE: u32 = 16_000;

/// A voiced signal: harmonics 1–8 of `f0(t)` (phase-continuous) at amplitude `amp(t)`.
fn voiced(secs: f32, rate: u32, f0: impl Fn(f32) -> f32, amp: impl Fn(f32) -> f32) -> Vec<f32> {
    let mut phase = 0.0f32;
    (0..(secs * rate as f32) as usize)
        .map(|i| {
            let t = i as f32 / rate as f32;
            phase = (phase + TAU * f0(t) / rate as f32) % TAU;
            amp(t) * (1..=8).map(|k| (phase * k as f32).sin() / k as f32).sum::<f32>()
        })
        .collect()
}

/// Syllables every 0.25 s (a raised-cosine envelope each, from silence), the ones in `accented`
/// 8 dB louder and 4 semitones higher than the others' 120 Hz.
fn syllables(count: usize, accented: &[usize]) -> Vec<f32> {
    let syl = 0.25;
    let which = |t: f32| ((t / syl) as usize).min(count - 1);
    let stressed = |t: f32| accented.contains(&which(t));
    let env = |t: f32| 0.5 - 0.5 * (TAU * (t / syl).fract()).cos();
    voiced(
        count as f32 * syl,
        RATE,
        |t| if stressed(t) { 120.0 * 2f32.powf(4.0 / 12.0) } else { 120.0 },
        |t| 0.1 * env(t) * if stressed(t) { 2.5 } else { 1.0 },
    )
}

fn still(p: &Prosody) -> bool {
    p.poses.iter().all(|q| *q == ProsodyPose::default())
}

#[test]
fn stressed_syllables_nod_and_raise_the_brows_and_the_others_do_not() {
    let accented = [2, 6, 9];
    let x = syllables(12, &accented);
    let c = ProsodyConfig::default();
    let p = analyse(&AudioClip::new(x, RATE), &c);
    assert_eq!(p.frames(), crate::net::frame_count(3.0));
    let peaks: Vec<f32> = accented.iter().map(|&k| (k as f32 + 0.5) * 0.25).collect();
    let times: Vec<f32> = p.accents.iter().map(|a| a.time).collect();
    assert_eq!(p.accents.len(), accented.len(), "accents at {times:?}, stressed syllables peak at {peaks:?}");
    for (a, peak) in p.accents.iter().zip(&peaks) {
        assert!((a.time - peak).abs() < 0.06, "accent at {} s for the syllable peaking at {peak} s", a.time);
        assert!(a.strength > 0.8 && a.excursion > 3.0 && a.loudness_db > 6.0, "{a:?}");
        let q = p.at(a.time);
        assert!(q.nod > 0.7 * c.nod_radians && q.nod <= c.nod_radians, "{q:?}");
        assert!(q.brow > 0.7 * c.brow && q.brow <= c.brow, "{q:?}");
        assert!(q.yaw.abs() > 0.5 * c.yaw_radians && q.roll.abs() > 0.5 * c.roll_radians, "{q:?}");
    }
    // a bump rises over the attack and falls over the decay, and is zero beyond
    let first = p.accents[0].time;
    assert!(p.at(first - 0.06).nod > 0.0 && p.at(first - 0.06).nod < p.at(first).nod);
    assert!(p.at(first + 0.15).nod > 0.0 && p.at(first + 0.15).nod < p.at(first).nod);
    assert_eq!(p.at(first - c.attack - 0.02), ProsodyPose::default());
    assert_eq!(p.at(first + c.decay + 0.02), ProsodyPose::default());
    // the motion is smooth: no step between frames steeper than the attack's raised cosine
    let steepest = std::f32::consts::PI / (2.0 * c.attack * FPS) * c.nod_radians;
    for w in p.poses.windows(2) {
        assert!((w[1].nod - w[0].nod).abs() <= 1.01 * steepest, "{w:?}");
    }
}

#[test]
fn silence_noise_and_a_steady_tone_do_not_move() {
    // digital silence
    let p = analyse(&AudioClip::new(vec![0.0; 2 * RATE as usize], RATE), &ProsodyConfig::default());
    assert!(p.accents.is_empty() && still(&p) && p.speech.iter().all(|s| !s));
    assert!(p.energy_db.iter().all(|e| *e == -100.0));
    // white noise at −50 dBFS, and much louder at −20 dBFS: unvoiced
    for db in [-50.0f32, -20.0] {
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let a = 10f32.powf(db / 20.0) * 3f32.sqrt();
        let noise: Vec<f32> = (0..2 * RATE as usize)
            .map(|_| {
                rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((rng >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * a
            })
            .collect();
        let p = analyse(&AudioClip::new(noise, RATE), &ProsodyConfig::default());
        let mean_db = p.energy_db.iter().sum::<f32>() / p.frames() as f32;
        assert!((mean_db - db).abs() < 1.0, "noise at {db} dBFS measured at {mean_db} dB");
        assert!(p.accents.is_empty() && still(&p), "noise at {db} dBFS: {:?}", p.accents);
        assert!(p.speech.iter().filter(|s| **s).count() <= 2, "noise at {db} dBFS taken for speech");
    }
    // a steady 440 Hz tone is pitched (the pitch range stops at 400 Hz: it reads an octave
    // down), but it has neither energy peaks nor pitch excursions: no accents
    let tone: Vec<f32> = (0..2 * RATE as usize).map(|i| 0.5 * (TAU * 440.0 * i as f32 / RATE as f32).sin()).collect();
    let p = analyse(&AudioClip::new(tone, RATE), &ProsodyConfig::default());
    assert!(p.speech.iter().filter(|s| **s).count() > p.frames() / 2);
    assert!(p.accents.is_empty() && still(&p), "{:?}", p.accents);
    // nothing at all
    let p = analyse(&AudioClip::new(Vec::new(), RATE), &ProsodyConfig::default());
    assert_eq!((p.frames(), p.at(0.0)), (0, ProsodyPose::default()));
}

#[test]
fn speech_followed_by_silence_is_still_once_the_last_bump_decays() {
    let mut x = syllables(8, &[3, 7]);
    let speech_end = x.len() as f32 / RATE as f32;
    x.extend(std::iter::repeat_n(0.0, RATE as usize));
    let c = ProsodyConfig::default();
    let p = analyse(&AudioClip::new(x, RATE), &c);
    assert!(!p.accents.is_empty());
    for (i, q) in p.poses.iter().enumerate() {
        let t = i as f32 / p.fps;
        if t > speech_end + c.decay {
            assert_eq!(*q, ProsodyPose::default(), "motion at {t} s, {} s after the speech", t - speech_end);
        }
    }
}

#[test]
fn pitch_is_within_three_percent_on_harmonic_signals() {
    for rate in [RATE, 22_050] {
        for f0 in [120.0f32, 220.0] {
            let x = voiced(1.0, rate, |_| f0, |_| 0.2);
            let p = analyse(&AudioClip::new(x, rate), &ProsodyConfig::default());
            let speech: Vec<f32> = p.f0.iter().copied().filter(|f| *f > 0.0).collect();
            assert!(speech.len() >= p.frames() - 4, "{rate} Hz, {f0} Hz: {} of {} frames voiced", speech.len(), p.frames());
            for f in speech {
                assert!((f / f0 - 1.0).abs() < 0.03, "{rate} Hz audio, {f0} Hz measured as {f} Hz");
            }
        }
    }
}

#[test]
fn sampling_interpolates_and_is_zero_outside_the_clip() {
    let mut p = Prosody { fps: FPS, duration: 2.0 / FPS, ..Default::default() };
    p.poses = vec![ProsodyPose::default(), ProsodyPose { nod: 0.04, yaw: 0.01, roll: -0.01, brow: 0.5 }, ProsodyPose::default()];
    let q = p.at(0.5 / FPS);
    assert!((q.nod - 0.02).abs() < 1e-6 && (q.brow - 0.25).abs() < 1e-6);
    assert_eq!(p.at(-0.1), ProsodyPose::default());
    assert_eq!(p.at(1.0), ProsodyPose::default());
    assert_eq!(p.at(f32::NAN), ProsodyPose::default());
    assert_eq!(p.at(1.0 / FPS).scaled(0.5, 2.0), ProsodyPose { nod: 0.02, yaw: 0.005, roll: -0.005, brow: 1.0 });
}

#[test]
fn prosody_round_trips_through_json() {
    let p = analyse(&AudioClip::new(syllables(4, &[1]), RATE), &ProsodyConfig::default());
    let back: Prosody = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
}
