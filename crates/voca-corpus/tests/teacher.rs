//! The teacher on real TTS utterances: closures close, open vowels open, styles differ, the lips
//! lead the sound by 0–50 ms. Lip gaps are measured on the head's vertices.

#[expect(dead_code, reason = "the shared helpers serve several test binaries")]
mod common;

use voca::head::{FaceParams, HeadModel};
use voca_corpus::metrics::{best_lag, openness_curve};
use voca_corpus::styles::default_styles;
use voca_corpus::teacher::{Teacher, Weights, default_head};
use voca_corpus::{Engine, Engines, Phone, Prosody, Utterance, voices};

const TEXTS: [&str; 2] = [
    "Bob and Pam made a map of a big barn. My mom bought plump apples, but Pablo ate them.",
    "A happy puppy jumped above the mop; maybe Bobby will be home by nine.",
];

/// One utterance per installed engine (synthesised once for all tests of this file).
fn utterances() -> &'static [(String, Utterance)] {
    static UTTS: std::sync::OnceLock<Vec<(String, Utterance)>> = std::sync::OnceLock::new();
    UTTS.get_or_init(synthesize)
}

fn synthesize() -> Vec<(String, Utterance)> {
    let e = Engines::detect();
    let dir = tempfile::tempdir().unwrap();
    let mut out = Vec::new();
    for (engine, id, text) in [
        (Engine::Espeak, "espeak-en-us", TEXTS[0]),
        (Engine::Flite, "flite-slt", TEXTS[1]),
        (Engine::Festival, "festival-kal_diphone", TEXTS[0]),
        (Engine::Espeak, "espeak-en+f3", TEXTS[1]),
    ] {
        if common::engines_with(engine).is_none() {
            continue;
        }
        let v = voices::catalogue().into_iter().find(|v| v.id == id).unwrap();
        out.push((id.to_string(), e.synthesize(&v, Prosody::default(), text, dir.path()).unwrap()));
    }
    out
}

fn gap_mm(head: &HeadModel, teacher: &Teacher, w: &Weights) -> f32 {
    let psi = teacher.expression(w, head.expression.len());
    let v = head.vertices(&FaceParams { expression: &psi, ..Default::default() }).unwrap();
    head.lip_gap(&v).unwrap() * 1000.0
}

#[test]
fn closures_close_and_open_vowels_open_in_every_style() {
    let utts = utterances();
    if utts.is_empty() {
        voca::testing::missing("no TTS engine is installed (flite or eSpeak NG)");
        return;
    }
    let head = default_head().unwrap();
    let teacher = Teacher::new(&head).unwrap();
    let styles = default_styles();
    let rest = gap_mm(&head, &teacher, &[0.0; 52]);
    let mut mean_gap = Vec::new();
    for style in &styles {
        let (mut worst_bilabial, mut n_bilabial) = (0.0f32, 0);
        let (mut open_sum, mut n_open) = (0.0f32, 0);
        let (mut gap_sum, mut n_frames) = (0.0f32, 0);
        for (id, u) in utts {
            let frames = teacher.render(&u.phones, u.duration(), style);
            for p in &u.phones {
                let mid = ((p.mid() * 60.0).round() as usize).min(frames.len() - 1);
                if p.phone.is_bilabial() {
                    let g = gap_mm(&head, &teacher, &frames[mid]);
                    assert!(g <= 1.0, "{}: {id}: {} at {:.3} s has a lip gap of {g:.2} mm", style.name, p.phone, p.mid());
                    worst_bilabial = worst_bilabial.max(g);
                    n_bilabial += 1;
                }
                if matches!(p.phone, Phone::AA | Phone::AE | Phone::AH | Phone::AO | Phone::AW | Phone::AY) && p.duration() >= 0.06 {
                    let g = gap_mm(&head, &teacher, &frames[mid]);
                    open_sum += g;
                    n_open += 1;
                }
            }
            // mean opening over speech (frames inside non-silent phones), from the head's linear
            // lip-landmark motion (checked against its vertices by the teacher's unit tests)
            for (i, w) in frames.iter().enumerate() {
                let t = i as f64 / 60.0;
                if u.phones.iter().any(|p| p.phone != Phone::Sil && p.start <= t && t < p.end) {
                    gap_sum += teacher.lip_gap_mm(w);
                    n_frames += 1;
                }
            }
        }
        let open = open_sum / n_open as f32;
        let mean = gap_sum / n_frames as f32;
        println!(
            "{:12} bilabials: {n_bilabial}, worst gap {worst_bilabial:.2} mm; open vowels: {n_open}, mean gap {open:.1} mm; mean speech gap {mean:.1} mm",
            style.name
        );
        assert!(n_bilabial >= 10 && n_open >= 5);
        assert!(open >= 2.0 * rest, "{}: open vowels open only {open:.1} mm (rest {rest:.1} mm)", style.name);
        mean_gap.push(mean);
    }
    let (lo, hi) = mean_gap.iter().fold((f32::MAX, f32::MIN), |(a, b), &g| (a.min(g), b.max(g)));
    println!("style spread of mean lip opening: {:.2}× ({lo:.1} … {hi:.1} mm)", hi / lo);
    assert!(hi / lo >= 1.5, "styles span only {:.2}×", hi / lo);
}

#[test]
fn lips_lead_the_sound_by_at_most_50_ms() {
    let utts = utterances();
    if utts.is_empty() {
        voca::testing::missing("no TTS engine is installed (flite or eSpeak NG)");
        return;
    }
    let teacher = Teacher::for_default_head().unwrap();
    for style in default_styles() {
        let (mut face, mut phones) = (Vec::new(), Vec::new());
        for (_, u) in utts {
            let frames = teacher.render(&u.phones, u.duration(), &style);
            phones.extend(openness_curve(&u.phones, frames.len()));
            face.extend(frames.iter().map(|w| teacher.lip_gap_mm(w)));
        }
        let (lag, r) = best_lag(&face, &phones);
        println!("{:12} lag {lag:+} frames, r {r:.3} (lead {} ms)", style.name, style.lead_s * 1000.0);
        assert!((-3..=0).contains(&lag), "{}: lag {lag} frames", style.name);
        assert!(r > 0.6, "{}: the lip gap follows the openness curve with r = {r:.3} only", style.name);
    }
}

#[test]
fn rounded_phones_narrow_and_spread_phones_widen_the_mouth() {
    let utts = utterances();
    if utts.is_empty() {
        voca::testing::missing("no TTS engine is installed (flite or eSpeak NG)");
        return;
    }
    let head = default_head().unwrap();
    let teacher = Teacher::new(&head).unwrap();
    let width = |w: &Weights| {
        let psi = teacher.expression(w, head.expression.len());
        let v = head.vertices(&FaceParams { expression: &psi, ..Default::default() }).unwrap();
        head.mouth_width(&v).unwrap() * 1000.0
    };
    for style in default_styles() {
        let (mut spread, mut round) = (Vec::new(), Vec::new());
        for (_, u) in utts {
            let frames = teacher.render(&u.phones, u.duration(), &style);
            for p in u.phones.iter().filter(|p| p.duration() >= 0.05) {
                let w = &frames[((p.mid() * 60.0).round() as usize).min(frames.len() - 1)];
                match p.phone {
                    Phone::IY | Phone::IH | Phone::EY => spread.push(width(w)),
                    Phone::UW | Phone::OW | Phone::W => round.push(width(w)),
                    _ => {}
                }
            }
        }
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        let (s, r) = (mean(&spread), mean(&round));
        println!("{:12} mouth width: spread vowels {s:.1} mm ({}), rounded {r:.1} mm ({})", style.name, spread.len(), round.len());
        assert!(spread.len() >= 3 && round.len() >= 3);
        assert!(s > r + 2.0, "{}: spread {s:.1} mm vs rounded {r:.1} mm", style.name);
    }
}
