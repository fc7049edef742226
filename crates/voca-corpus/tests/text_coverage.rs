//! The English sentences cover every phone and most consonant–vowel pairs, judged by eSpeak NG's
//! phonemisation (skips without eSpeak NG).

#[expect(dead_code, reason = "the shared helpers serve several test binaries")]
mod common;

use voca_corpus::text::{self, Coverage};
use voca_corpus::{Engine, Phone};

#[test]
fn english_sentences_cover_every_phone_and_most_diphones() {
    let Some(e) = common::engines_with(Engine::Espeak) else { return };
    let lines = text::load("en").unwrap();
    assert!(lines.len() >= 2000, "{} sentences", lines.len());
    let phonemes = e.espeak_phonemise("en-us", &lines).unwrap();
    let c = Coverage::of(&phonemes);
    let total: usize = c.phones.iter().sum();
    let mut by_count: Vec<(usize, Phone)> = Phone::ALL[1..].iter().map(|&p| (c.phones[p.index()], p)).collect();
    by_count.sort();
    println!("{} sentences, {total} phones; rarest: {:?}", lines.len(), &by_count[..6]);
    println!("{} distinct diphones of {}; consonant–vowel pairs covered: {:.1} %", c.diphones.len(), 39 * 39, 100.0 * c.cv_fraction());
    for &a in &Phone::ALL[1..] {
        let missing: Vec<String> = Phone::ALL[1..]
            .iter()
            .filter(|b| a.is_vowel() != b.is_vowel() && !c.diphones.contains_key(&(a, **b)))
            .map(|b| b.to_string())
            .collect();
        if !missing.is_empty() {
            println!("  not after {a}: {}", missing.join(" "));
        }
    }
    assert!(c.rare(20).is_empty(), "phones seen fewer than 20 times: {:?}", c.rare(20));
    assert!(c.diphones.len() >= 900, "only {} distinct diphones", c.diphones.len());
    assert!(c.cv_fraction() >= 0.8, "consonant–vowel pairs covered: {:.3}", c.cv_fraction());
}

#[test]
fn every_name_espeak_gives_for_the_sentence_files_is_in_the_table() {
    let Some(e) = common::engines_with(Engine::Espeak) else { return };
    let mut report = Vec::new();
    for (lang, voice) in std::iter::once(("en", "en-us")).chain(voca_corpus::voices::OTHER_LANGUAGES) {
        let names = e.espeak_phoneme_names(voice, &text::load(lang).unwrap()).unwrap();
        let distinct: std::collections::BTreeSet<&str> = names.iter().flatten().map(String::as_str).collect();
        let unknown: Vec<&str> = distinct.iter().copied().filter(|n| voca_corpus::phones::lookup(Engine::Espeak, n).is_none()).collect();
        assert!(unknown.is_empty(), "{lang}: unmapped eSpeak NG names {unknown:?}");
        report.push(format!("{lang} {}", distinct.len()));
    }
    println!("distinct eSpeak NG phoneme names per language, all mapped: {}", report.join(", "));
}
