//! The voice catalogue: every engine voice the corpus speaks with, and the speakers they belong to.
//!
//! Base voices: flite `kal`, `kal16`, `awb`, `rms`, `slt` (`awb_time` is left out: it is a
//! limited-domain voice that can only tell the time); festival `kal_diphone`, `ked_diphone`,
//! `cmu_us_slt_arctic_hts`; eSpeak NG's seven English accents, each also with timbre variants
//! (`+f3`, `+klatt4`, …), and eSpeak NG voices for other languages. Speed and pitch vary per
//! utterance ([`crate::tts::Prosody`]).
//!
//! Speakers: flite's `kal`/`kal16` and festival's `kal_diphone` are one recorded speaker, as are
//! flite's `slt` and festival's HTS `slt`; eSpeak NG voices share a speaker when they share a
//! variant (the variant sets the formants and pitch, the accent only the phonemes).

use crate::phones::Engine;
use crate::tts::Voice;

/// eSpeak NG's English accents.
pub const ESPEAK_ENGLISH: [&str; 7] = ["en-us", "en", "en-gb-scotland", "en-gb-x-rp", "en-029", "en-gb-x-gbclan", "en-gb-x-gbcwmd"];

/// eSpeak NG variants used (the empty string is the voice's own timbre). Whispering, robotic and
/// novelty variants are left out.
pub const ESPEAK_VARIANTS: [&str; 14] = ["", "f1", "f2", "f3", "f4", "f5", "m1", "m2", "m3", "m4", "m6", "klatt2", "klatt4", "Annie"];

/// Other languages and the eSpeak NG voice that speaks each.
pub const OTHER_LANGUAGES: [(&str, &str); 8] =
    [("de", "de"), ("fr", "fr"), ("es", "es"), ("it", "it"), ("pt", "pt"), ("nl", "nl"), ("pl", "pl"), ("ru", "ru")];

fn voice(id: String, engine: Engine, name: &str, language: &str, speaker: &str) -> Voice {
    Voice { id, engine, name: name.to_string(), language: language.to_string(), speaker: speaker.to_string() }
}

/// Every voice, English first: flite, festival, then eSpeak NG accents × variants, then eSpeak NG
/// in the other languages (each language × a few variants).
pub fn catalogue() -> Vec<Voice> {
    let mut v = Vec::new();
    for (name, speaker) in [("kal", "kal"), ("kal16", "kal"), ("awb", "awb"), ("rms", "rms"), ("slt", "slt")] {
        v.push(voice(format!("flite-{name}"), Engine::Flite, name, "en", speaker));
    }
    for (name, speaker) in [("kal_diphone", "kal"), ("ked_diphone", "ked"), ("cmu_us_slt_arctic_hts", "slt")] {
        v.push(voice(format!("festival-{name}"), Engine::Festival, name, "en", speaker));
    }
    for accent in ESPEAK_ENGLISH {
        for variant in ESPEAK_VARIANTS {
            let name = if variant.is_empty() { accent.to_string() } else { format!("{accent}+{variant}") };
            let speaker = format!("espeak-{}", if variant.is_empty() { "default" } else { variant });
            v.push(voice(format!("espeak-{name}"), Engine::Espeak, &name, "en", &speaker));
        }
    }
    for (lang, espeak) in OTHER_LANGUAGES {
        for variant in ["", "f3", "m3", "klatt4"] {
            let name = if variant.is_empty() { espeak.to_string() } else { format!("{espeak}+{variant}") };
            let speaker = format!("espeak-{}", if variant.is_empty() { "default" } else { variant });
            v.push(voice(format!("espeak-{name}"), Engine::Espeak, &name, lang, &speaker));
        }
    }
    v
}

/// Voices of the catalogue chosen by a comma-separated list of patterns: an engine name
/// (`flite`), a language (`lang:de`), a voice id (`espeak-en-us+f3`), or `all`. An empty list
/// is every English voice.
pub fn select(patterns: &str) -> anyhow::Result<Vec<Voice>> {
    let all = catalogue();
    let patterns: Vec<&str> = patterns.split(',').map(str::trim).filter(|p| !p.is_empty()).collect();
    if patterns.is_empty() {
        return Ok(all.into_iter().filter(|v| v.language == "en").collect());
    }
    let mut out: Vec<Voice> = Vec::new();
    for p in patterns {
        let matched: Vec<&Voice> = all
            .iter()
            .filter(|v| {
                p == "all"
                    || v.engine.name() == p
                    || p.strip_prefix("lang:").is_some_and(|l| v.language == l)
                    || v.id == p
                    || p.strip_prefix("speaker:").is_some_and(|s| v.speaker == s)
            })
            .collect();
        if matched.is_empty() {
            anyhow::bail!("no voice matches `{p}` (use an engine, lang:XX, speaker:NAME, a voice id or all)");
        }
        for v in matched {
            if !out.iter().any(|o| o.id == v.id) {
                out.push(v.clone());
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn catalogue_ids_are_unique_and_there_are_many_base_voices() {
        let all = catalogue();
        let ids: HashSet<_> = all.iter().map(|v| v.id.as_str()).collect();
        assert_eq!(ids.len(), all.len());
        let en = all.iter().filter(|v| v.language == "en").count();
        assert_eq!(en, 5 + 3 + 7 * ESPEAK_VARIANTS.len());
        let speakers: HashSet<_> = all.iter().map(|v| v.speaker.as_str()).collect();
        assert!(speakers.len() >= 15, "{speakers:?}");
    }

    #[test]
    fn selection_by_engine_language_and_id() {
        assert_eq!(select("flite").unwrap().len(), 5);
        assert_eq!(select("lang:de").unwrap().len(), 4);
        assert_eq!(select("flite-slt,flite").unwrap().len(), 5);
        assert!(select("nobody").is_err());
        assert!(select("").unwrap().iter().all(|v| v.language == "en"));
    }
}
