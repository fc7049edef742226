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

/// `samples` streamed in pushes of `chunk` with `lookahead`, the poses taken after each push:
/// the stream, and the poses handed out after each push.
fn streamed(samples: &[f32], rate: u32, lookahead: f32, chunk: usize) -> (ProsodyStream, Vec<Vec<ProsodyPose>>) {
    let mut s = ProsodyStream::new(rate, lookahead, ProsodyConfig::default());
    let mut handed = Vec::new();
    for piece in samples.chunks(chunk.max(1)) {
        s.push(piece);
        handed.push(s.take_poses(usize::MAX));
    }
    s.finish();
    handed.push(s.take_poses(usize::MAX));
    (s, handed)
}

#[test]
fn a_stream_with_the_whisper_models_lookahead_nods_where_the_whole_line_does() {
    let x = syllables(16, &[1, 5, 9, 13]);
    let whole = analyse(&AudioClip::new(x.clone(), RATE), &ProsodyConfig::default());
    let (s, handed) = streamed(&x, RATE, 0.3, 1_600);
    let p = s.prosody();
    // the first 0.75 s of speech set the speaker's level; from then on a stream 0.3 s behind
    // the sound has the whole line's bumps
    let times = |a: &[Accent]| a.iter().map(|a| a.time).filter(|t| *t > 1.0).collect::<Vec<_>>();
    assert_eq!(times(&whole.accents).len(), 3);
    assert_eq!(times(&p.accents), times(&whole.accents), "the bumps of a stream 0.3 s behind the sound are the whole line's");
    assert_eq!(p.accents.len(), 3, "{:?}", p.accents);
    assert_eq!(p.frames(), whole.frames());
    assert_eq!(p.energy_db, whole.energy_db, "each frame is measured as in the whole line");
    // the poses handed out are the finished stream's, frame for frame
    let all: Vec<ProsodyPose> = handed.concat();
    assert_eq!(all, p.poses);
    assert_eq!(all, Prosody::from_accents(p.accents.clone(), p.duration, &ProsodyConfig::default()).poses);
    for (a, w) in p.accents.iter().zip(&whole.accents[1..]) {
        assert!((a.strength - w.strength).abs() < 0.2, "{a:?} against the whole line's {w:?}");
    }
}

#[test]
fn a_stream_does_not_depend_on_how_the_audio_is_cut_and_never_changes_a_pose_handed_out() {
    let mut x = syllables(16, &[1, 5, 8, 11, 14]);
    x.extend(std::iter::repeat_n(0.0, RATE as usize / 2));
    for lookahead in [0.073f32, 0.3] {
        let (reference, handed) = streamed(&x, RATE, lookahead, x.len());
        let p = reference.prosody();
        assert!(p.accents.len() >= 3, "{lookahead} s: {:?}", p.accents);
        for chunk in [1usize, 160, 7_919] {
            let (s, handed_here) = streamed(&x, RATE, lookahead, chunk);
            assert_eq!(s.prosody(), p, "{lookahead} s look-ahead, pushes of {chunk} samples");
            // what was handed out, push by push, is the finished stream's, and each push hands
            // out every frame with the look-ahead after it
            let flat: Vec<ProsodyPose> = handed_here.concat();
            assert_eq!(flat, p.poses, "{lookahead} s, {chunk}");
            let mut at = 0usize;
            for (k, poses) in handed_here.iter().enumerate().take(handed_here.len() - 1) {
                at += poses.len();
                let received = ((k + 1) * chunk).min(x.len()) as f64 / f64::from(RATE);
                let due = if received < f64::from(lookahead) { 0 } else { ((received - f64::from(lookahead)) * 60.0).floor() as usize + 1 };
                assert_eq!(at, due.min(p.frames()), "{lookahead} s, {chunk}: push {k}");
            }
        }
        assert_eq!(handed.concat(), p.poses);
    }
}

#[test]
fn a_short_lookahead_moves_the_bumps_after_their_syllables_but_keeps_them() {
    let accented = [1, 5, 9, 13];
    let x = syllables(16, &accented);
    let c = ProsodyConfig::default();
    let (s, _) = streamed(&x, RATE, 0.073, 320);
    let p = s.prosody();
    // all but the first, which comes before 0.75 s of speech have set the speaker's level
    assert_eq!(p.accents.len(), accented.len() - 1, "{:?}", p.accents);
    for (a, k) in p.accents.iter().zip(&accented[1..]) {
        let peak = (*k as f32 + 0.5) * 0.25;
        // decided when its energy has fallen (at least 6 smoothed frames later), then the bump
        // rises from the first frame not yet handed out
        assert!(a.time > peak && a.time < peak + 0.3, "the bump of the syllable at {peak} s tops at {} s", a.time);
        assert!(a.strength > 0.8, "{a:?}");
        assert!(p.at(a.time).nod > 0.7 * c.nod_radians);
    }
}

#[test]
fn a_stream_of_silence_noise_or_a_tone_does_not_move() {
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let noise: Vec<f32> = (0..2 * RATE as usize)
        .map(|_| {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((rng >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * 0.05
        })
        .collect();
    let tone: Vec<f32> = (0..2 * RATE as usize).map(|i| 0.5 * (TAU * 440.0 * i as f32 / RATE as f32).sin()).collect();
    for (what, x) in [("silence", vec![0.0; 2 * RATE as usize]), ("noise", noise), ("a tone", tone), ("nothing", Vec::new())] {
        let (s, handed) = streamed(&x, RATE, 0.073, 640);
        let p = s.prosody();
        assert!(p.accents.is_empty() && still(&p), "{what}: {:?}", p.accents);
        assert_eq!(
            handed.concat().len(),
            crate::net::frame_count(x.len() as f32 / RATE as f32).min(if x.is_empty() { 0 } else { usize::MAX }),
            "{what}"
        );
    }
    // non-finite samples count as silence
    let (s, _) = streamed(&[f32::NAN; 3_200], RATE, 0.073, 100);
    assert!(s.prosody().accents.is_empty() && still(&s.prosody()));
}

#[test]
fn a_stream_at_a_synthesisers_rate_finds_the_same_accents() {
    let x16 = syllables(16, &[1, 5, 9, 13]);
    let x22 = crate::audio::resample(&x16, RATE, 22_050);
    let (a, _) = streamed(&x16, RATE, 0.1, 1_000);
    let (b, _) = streamed(&x22, 22_050, 0.1, 1_000);
    let (a, b) = (a.prosody(), b.prosody());
    assert_eq!(a.accents.len(), b.accents.len(), "{:?} against {:?}", a.accents, b.accents);
    for (x, y) in a.accents.iter().zip(&b.accents) {
        assert!((x.time - y.time).abs() <= 1.5 / FPS, "{x:?} against {y:?}");
    }
}

#[test]
fn a_bakes_accents_give_back_the_whole_lines_motion() {
    let p = analyse(&AudioClip::new(syllables(16, &[1, 5, 9, 13]), RATE), &ProsodyConfig::default());
    let back = Prosody::from_accents(p.accents.clone(), p.duration, &ProsodyConfig::default());
    assert_eq!(back.poses, p.poses);
    assert_eq!(back.at(p.accents[1].time), p.at(p.accents[1].time));
    // accents out of order, or not numbers, are sorted and dropped
    let mut shuffled = p.accents.clone();
    shuffled.reverse();
    shuffled.push(Accent { time: f32::NAN, ..p.accents[0] });
    assert_eq!(Prosody::from_accents(shuffled, p.duration, &ProsodyConfig::default()).poses, p.poses);
    assert_eq!(Prosody::from_accents(Vec::new(), f32::INFINITY, &ProsodyConfig::default()).frames(), 0);
}

#[test]
fn a_stream_that_carries_its_speakers_level_nods_from_its_first_syllables() {
    let x = syllables(16, &[1, 5, 9, 13]);
    let c = ProsodyConfig::default();
    // the speaker's first line sets the level: its first stressed syllable gets no nod
    let (first, _) = streamed(&x, RATE, 0.3, 1_600);
    let level = first.speaker();
    assert!(!level.is_empty());
    assert!(first.prosody().accents.iter().all(|a| a.time > 1.0), "{:?}", first.prosody().accents);
    // the next line of the same speaker, carried on: its first stressed syllable nods too, where
    // the whole line puts it
    let mut next = ProsodyStream::new(RATE, 0.3, c.clone()).with_speaker(level);
    for piece in x.chunks(1_600) {
        next.push(piece);
    }
    next.finish();
    let whole = analyse(&AudioClip::new(x.clone(), RATE), &c);
    let times = |a: &[Accent]| a.iter().map(|a| a.time).collect::<Vec<_>>();
    assert_eq!(times(&next.prosody().accents), times(&whole.accents), "the carried stream nods where the whole line does");
    // an empty level changes nothing
    let (again, _) = streamed(&x, RATE, 0.3, 1_600);
    let mut empty = ProsodyStream::new(RATE, 0.3, c).with_speaker(SpeakerLevel::default());
    for piece in x.chunks(1_600) {
        empty.push(piece);
    }
    empty.finish();
    assert_eq!(empty.prosody(), again.prosody());
}
