//! Every engine's phone names are in the tables, and the timings it reports match its audio.
//! Each test skips, with a message, when its engine is not installed.

mod common;

use std::collections::BTreeSet;

use voca_corpus::phones::lookup;
use voca_corpus::{Engine, Phone, PhoneSeg, Prosody, Utterance, voices};

fn unknown_names(engine: Engine, voice_ids: &[&str], texts: &[&str]) -> (BTreeSet<String>, usize) {
    let engines = Engines::detect();
    let scratch = tempfile::tempdir().unwrap();
    let all = voices::catalogue();
    let (mut unknown, mut seen) = (BTreeSet::new(), BTreeSet::new());
    for id in voice_ids {
        let v = all.iter().find(|v| v.id == *id).unwrap_or_else(|| panic!("no voice {id}"));
        assert_eq!(v.engine, engine);
        for t in texts {
            let (_, raw) = engines.speak_raw(v, Prosody::default(), t, scratch.path()).unwrap();
            for r in raw {
                if lookup(engine, &r.name).is_none() {
                    unknown.insert(format!("{id}: `{}`", r.name));
                }
                seen.insert(r.name);
            }
        }
    }
    (unknown, seen.len())
}

use voca_corpus::Engines;

#[test]
fn espeak_names_in_every_language_are_in_the_table() {
    if common::engines_with(Engine::Espeak).is_none() {
        return;
    }
    let en: Vec<String> = voices::ESPEAK_ENGLISH.iter().map(|a| format!("espeak-{a}")).collect();
    let en: Vec<&str> = en.iter().map(String::as_str).collect();
    let (unknown, seen) = unknown_names(Engine::Espeak, &en, &common::ENGLISH);
    assert!(unknown.is_empty(), "unmapped eSpeak NG names: {unknown:?}");
    let mut total = seen;
    for (lang, text) in common::OTHER {
        let voice = voices::catalogue().into_iter().find(|v| v.language == lang && v.engine == Engine::Espeak).unwrap();
        let (unknown, seen) = unknown_names(Engine::Espeak, &[voice.id.as_str()], &[text]);
        assert!(unknown.is_empty(), "{lang}: unmapped eSpeak NG names: {unknown:?}");
        total += seen;
    }
    println!("eSpeak NG: {total} distinct names (per language, summed) all mapped");
}

#[test]
fn flite_names_are_in_the_table() {
    if common::engines_with(Engine::Flite).is_none() {
        return;
    }
    let (unknown, seen) =
        unknown_names(Engine::Flite, &["flite-kal", "flite-kal16", "flite-awb", "flite-rms", "flite-slt"], &common::ENGLISH);
    assert!(unknown.is_empty(), "unmapped flite names: {unknown:?}");
    assert!(seen >= 40, "the test sentences bring out {seen} names");
}

#[test]
fn festival_names_are_in_the_table() {
    if common::engines_with(Engine::Festival).is_none() {
        return;
    }
    let ids = ["festival-kal_diphone", "festival-ked_diphone", "festival-cmu_us_slt_arctic_hts"];
    let (unknown, seen) = unknown_names(Engine::Festival, &ids, &common::ENGLISH[..2]);
    assert!(unknown.is_empty(), "unmapped festival names: {unknown:?}");
    assert!(seen >= 35, "the test sentences bring out {seen} names");
}

/// Mean energy (dB re full scale) over `[a, b]` seconds.
fn level_db(u: &Utterance, a: f64, b: f64) -> f64 {
    let sr = u.audio.sample_rate as f64;
    let (i, j) = ((a * sr) as usize, ((b * sr) as usize).min(u.audio.samples.len()));
    if j <= i {
        return -200.0;
    }
    let e: f64 = u.audio.samples[i..j].iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>() / (j - i) as f64;
    10.0 * (e + 1e-20).log10()
}

/// Pauses are quiet, vowels are loud, and a p's closure (its first part) is quiet: the timings
/// line up with the audio.
fn check_timings(u: &Utterance, what: &str) {
    let vowels: Vec<&PhoneSeg> = u.phones.iter().filter(|p| p.phone.is_vowel() && p.duration() > 0.05).collect();
    assert!(!vowels.is_empty(), "{what}: no vowels");
    let speech_db =
        vowels.iter().map(|p| level_db(u, p.start + 0.3 * p.duration(), p.end - 0.3 * p.duration())).sum::<f64>() / vowels.len() as f64;
    let mut pauses = 0;
    for p in u.phones.iter().filter(|p| p.phone == Phone::Sil && p.duration() > 0.1) {
        let db = level_db(u, p.start + 0.03, p.end - 0.03);
        assert!(db < speech_db - 30.0, "{what}: silence {:.3}..{:.3} s is at {db:.1} dB, speech at {speech_db:.1} dB", p.start, p.end);
        pauses += 1;
    }
    assert!(pauses >= 2, "{what}: expected pauses before, between and after the sentences, found {pauses}");
    let mut quiet_vowels = 0;
    for p in &vowels {
        let db = level_db(u, p.start + 0.3 * p.duration(), p.end - 0.3 * p.duration());
        if db < speech_db - 20.0 {
            quiet_vowels += 1;
        }
    }
    assert!(quiet_vowels * 10 <= vowels.len(), "{what}: {quiet_vowels} of {} vowels are quiet in their middle", vowels.len());
    let mut closures = 0;
    for w in u.phones.windows(2) {
        if w[1].phone == Phone::P && w[0].phone.is_vowel() && w[1].duration() > 0.04 {
            let p = w[1];
            // the quietest 10 ms of the first 60 % of the p is a closure
            let mut min_db = f64::MAX;
            let mut t = p.start;
            while t + 0.01 <= p.start + 0.6 * p.duration() {
                min_db = min_db.min(level_db(u, t, t + 0.01));
                t += 0.005;
            }
            assert!(min_db < speech_db - 25.0, "{what}: the p at {:.3} s has no closure in its first part ({min_db:.1} dB)", p.start);
            closures += 1;
        }
    }
    assert!(closures >= 2, "{what}: only {closures} p after a vowel");
}

const TIMING_TEXT: &str = "A happy upper apple. Keep the paper, Pippa; happy people pay.";

#[test]
fn espeak_timings_match_the_audio() {
    let Some(e) = common::engines_with(Engine::Espeak) else { return };
    let dir = tempfile::tempdir().unwrap();
    for id in ["espeak-en-us", "espeak-en+f3"] {
        let v = voices::catalogue().into_iter().find(|v| v.id == id).unwrap();
        let u = e.synthesize(&v, Prosody::default(), TIMING_TEXT, dir.path()).unwrap();
        assert_eq!(u.audio.sample_rate, 16_000);
        check_timings(&u, id);
        // faster speech: the engine's own timings still fit its audio
        let fast = e.synthesize(&v, Prosody { rate: 1.3, pitch: 1.2 }, TIMING_TEXT, dir.path()).unwrap();
        assert!(fast.duration() < u.duration() * 0.9, "{id}: rate 1.3 lasts {} s vs {} s", fast.duration(), u.duration());
        check_timings(&fast, &format!("{id} fast"));
    }
}

#[test]
fn flite_timings_match_the_audio() {
    let Some(e) = common::engines_with(Engine::Flite) else { return };
    let dir = tempfile::tempdir().unwrap();
    for id in ["flite-slt", "flite-kal16"] {
        let v = voices::catalogue().into_iter().find(|v| v.id == id).unwrap();
        let u = e.synthesize(&v, Prosody::default(), TIMING_TEXT, dir.path()).unwrap();
        check_timings(&u, id);
        let slow = e.synthesize(&v, Prosody { rate: 0.8, pitch: 0.9 }, TIMING_TEXT, dir.path()).unwrap();
        assert!(slow.duration() > u.duration() * 1.1);
        check_timings(&slow, &format!("{id} slow"));
    }
}

#[test]
fn festival_timings_match_the_audio() {
    let Some(e) = common::engines_with(Engine::Festival) else { return };
    let dir = tempfile::tempdir().unwrap();
    for id in ["festival-ked_diphone", "festival-cmu_us_slt_arctic_hts"] {
        let v = voices::catalogue().into_iter().find(|v| v.id == id).unwrap();
        let u = e.synthesize(&v, Prosody::default(), TIMING_TEXT, dir.path()).unwrap();
        check_timings(&u, id);
        let fast = e.synthesize(&v, Prosody { rate: 1.25, pitch: 1.1 }, TIMING_TEXT, dir.path()).unwrap();
        assert!(fast.duration() < u.duration() * 0.92, "{id}: {} vs {}", fast.duration(), u.duration());
        check_timings(&fast, &format!("{id} fast"));
    }
}
