//! One phone set for every engine: the 39 ARPAbet phones of the CMU dictionary plus silence, with
//! the tables that map each engine's names onto it.
//!
//! - eSpeak NG reports IPA names ([`from_espeak_ipa`]), in English and in every other language it
//!   speaks; phonemes English lacks map to the English phone of the nearest articulation, judged by
//!   what the face shows (lip rounding, lip closure, jaw opening) rather than by the tongue.
//! - flite and festival use the same radio/CMU phone names ([`from_flite`], [`from_festival`]).
//!
//! A name no table knows is logged once and mapped to [`Phone::AH`], a neutral mid vowel
//! ([`map_or_fallback`]); the tests check that no engine emits such a name on the test sentences.

use std::collections::HashSet;
use std::fmt;
use std::str::FromStr;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

/// A phone of the unified set: ARPAbet without stress, plus silence.
#[expect(missing_docs, reason = "ARPAbet phone names document themselves")]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Phone {
    /// Silence or pause (between phrases, before and after speech).
    Sil,
    AA,
    AE,
    AH,
    AO,
    AW,
    AY,
    EH,
    ER,
    EY,
    IH,
    IY,
    OW,
    OY,
    UH,
    UW,
    B,
    CH,
    D,
    DH,
    F,
    G,
    HH,
    JH,
    K,
    L,
    M,
    N,
    NG,
    P,
    R,
    S,
    SH,
    T,
    TH,
    V,
    W,
    Y,
    Z,
    ZH,
}

/// Where and how a phone is made, as far as the face shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Class {
    /// Silence.
    Silence,
    /// A vowel or diphthong.
    Vowel,
    /// Both lips closed: p b m.
    Bilabial,
    /// Lower lip against the upper teeth: f v.
    Labiodental,
    /// Tongue between the teeth: th dh.
    Dental,
    /// Tongue tip at the ridge behind the upper teeth: t d n s z l.
    Alveolar,
    /// Behind the ridge, lips slightly protruded: sh zh ch jh.
    Postalveolar,
    /// Back of the tongue: k g ng.
    Velar,
    /// Approximants w y r.
    Approximant,
    /// h: the mouth takes the shape of the next vowel.
    Glottal,
}

impl Phone {
    /// Every phone, silence first.
    pub const ALL: [Phone; 40] = [
        Phone::Sil,
        Phone::AA,
        Phone::AE,
        Phone::AH,
        Phone::AO,
        Phone::AW,
        Phone::AY,
        Phone::EH,
        Phone::ER,
        Phone::EY,
        Phone::IH,
        Phone::IY,
        Phone::OW,
        Phone::OY,
        Phone::UH,
        Phone::UW,
        Phone::B,
        Phone::CH,
        Phone::D,
        Phone::DH,
        Phone::F,
        Phone::G,
        Phone::HH,
        Phone::JH,
        Phone::K,
        Phone::L,
        Phone::M,
        Phone::N,
        Phone::NG,
        Phone::P,
        Phone::R,
        Phone::S,
        Phone::SH,
        Phone::T,
        Phone::TH,
        Phone::V,
        Phone::W,
        Phone::Y,
        Phone::Z,
        Phone::ZH,
    ];

    /// Lower-case ARPAbet name (`sil` for silence), as written in phone files.
    pub fn name(self) -> &'static str {
        use Phone::*;
        match self {
            Sil => "sil",
            AA => "aa",
            AE => "ae",
            AH => "ah",
            AO => "ao",
            AW => "aw",
            AY => "ay",
            EH => "eh",
            ER => "er",
            EY => "ey",
            IH => "ih",
            IY => "iy",
            OW => "ow",
            OY => "oy",
            UH => "uh",
            UW => "uw",
            B => "b",
            CH => "ch",
            D => "d",
            DH => "dh",
            F => "f",
            G => "g",
            HH => "hh",
            JH => "jh",
            K => "k",
            L => "l",
            M => "m",
            N => "n",
            NG => "ng",
            P => "p",
            R => "r",
            S => "s",
            SH => "sh",
            T => "t",
            TH => "th",
            V => "v",
            W => "w",
            Y => "y",
            Z => "z",
            ZH => "zh",
        }
    }

    /// Index in [`Phone::ALL`].
    pub fn index(self) -> usize {
        Phone::ALL.iter().position(|&p| p == self).expect("every phone is in ALL")
    }

    /// Articulation class.
    pub fn class(self) -> Class {
        use Phone::*;
        match self {
            Sil => Class::Silence,
            AA | AE | AH | AO | AW | AY | EH | ER | EY | IH | IY | OW | OY | UH | UW => Class::Vowel,
            P | B | M => Class::Bilabial,
            F | V => Class::Labiodental,
            TH | DH => Class::Dental,
            T | D | N | S | Z | L => Class::Alveolar,
            SH | ZH | CH | JH => Class::Postalveolar,
            K | G | NG => Class::Velar,
            W | Y | R => Class::Approximant,
            HH => Class::Glottal,
        }
    }

    /// Whether this is a vowel.
    pub fn is_vowel(self) -> bool {
        self.class() == Class::Vowel
    }

    /// Whether the lips close fully (p b m).
    pub fn is_bilabial(self) -> bool {
        self.class() == Class::Bilabial
    }

    /// Whether the lower lip meets the upper teeth (f v).
    pub fn is_labiodental(self) -> bool {
        self.class() == Class::Labiodental
    }

    /// Whether this is a stop or affricate (a closure followed by a release).
    pub fn is_stop(self) -> bool {
        use Phone::*;
        matches!(self, P | B | T | D | K | G | CH | JH)
    }

    /// Whether this is a voiceless stop or affricate (its closure is silent).
    pub fn is_voiceless_stop(self) -> bool {
        use Phone::*;
        matches!(self, P | T | K | CH)
    }

    /// Openness of the phone, 0 (closed) … 1 (fully open): the table of the project's evaluation
    /// ("How quality is judged"), so that the teacher and the metrics agree on what open means.
    pub fn openness(self) -> f32 {
        use Phone::*;
        match self {
            AA => 1.0,
            AE => 0.9,
            AH => 0.8,
            AO => 0.85,
            AW | AY => 0.9,
            EH => 0.7,
            ER => 0.5,
            EY => 0.6,
            IH => 0.45,
            IY => 0.35,
            OW | OY => 0.6,
            UH => 0.45,
            UW => 0.35,
            P | B | M => 0.0,
            F | V => 0.12,
            W => 0.2,
            R => 0.3,
            L => 0.35,
            Y => 0.3,
            HH => 0.5,
            TH | DH | T | D | N => 0.3,
            S | Z => 0.2,
            SH | ZH | CH | JH => 0.25,
            K | G | NG => 0.35,
            Sil => 0.05,
        }
    }

    /// Spreading (+1, lips wide) or rounding (−1, lips rounded), the evaluation's table.
    pub fn spreading(self) -> f32 {
        use Phone::*;
        match self {
            IY => 1.0,
            IH => 0.7,
            EY => 0.8,
            EH | AE => 0.6,
            AY => 0.4,
            Y => 0.6,
            S | Z => 0.4,
            T | D | N => 0.2,
            UW | W => -1.0,
            OW => -0.9,
            UH | OY => -0.6,
            AW => -0.4,
            R | ER => -0.5,
            SH | ZH | CH | JH => -0.6,
            _ => 0.0,
        }
    }
}

impl fmt::Display for Phone {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not in the unified phone set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a phone of the unified set")]
pub struct UnknownPhone(pub String);

impl FromStr for Phone {
    type Err = UnknownPhone;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Phone::ALL.iter().copied().find(|p| p.name() == s).ok_or_else(|| UnknownPhone(s.to_string()))
    }
}

/// What an engine's phone name stands for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Mapped {
    /// One or more phones of the unified set, sharing the name's time span in order
    /// (`ts` is t then s; a diphthong is one phone).
    Phones(Vec<Phone>),
    /// Not a sound: a marker such as eSpeak NG's language switch `(en)`; its time goes to the
    /// phone before it.
    Skip,
}

/// Which engine a name comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    /// eSpeak NG (IPA phoneme names).
    Espeak,
    /// flite.
    Flite,
    /// festival.
    Festival,
    /// No engine: a recording (audio without phones, such as the real speech a live model is
    /// distilled on, `tools/recordings_corpus.py`).
    Recording,
}

impl Engine {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Espeak => "espeak",
            Engine::Flite => "flite",
            Engine::Festival => "festival",
            Engine::Recording => "recording",
        }
    }
}

/// Maps an engine's phone name, or `None` where no table knows it.
pub fn lookup(engine: Engine, name: &str) -> Option<Mapped> {
    match engine {
        Engine::Espeak => from_espeak_ipa(name),
        Engine::Flite => from_flite(name).map(|p| Mapped::Phones(vec![p])),
        Engine::Festival => from_festival(name).map(|p| Mapped::Phones(vec![p])),
        Engine::Recording => None,
    }
}

/// Maps an engine's phone name; an unknown name is logged (once per engine and name) and becomes
/// [`Phone::AH`], a neutral half-open vowel that neither closes nor rounds the lips.
pub fn map_or_fallback(engine: Engine, name: &str) -> Mapped {
    lookup(engine, name).unwrap_or_else(|| {
        static SEEN: Mutex<Option<HashSet<(Engine, String)>>> = Mutex::new(None);
        let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
        if seen.get_or_insert_with(HashSet::new).insert((engine, name.to_string())) {
            log::warn!("{} phone `{name}` is not in the phone tables; using `ah`", engine.name());
        }
        Mapped::Phones(vec![Phone::AH])
    })
}

/// flite's phone names (CMU US phone set with `pau`, `h#` and `brth`) to the unified set.
pub fn from_flite(name: &str) -> Option<Phone> {
    use Phone::*;
    Some(match name {
        "pau" | "h#" | "brth" | "sil" => Sil,
        "aa" => AA,
        "ae" => AE,
        "ah" | "ax" => AH,
        "ao" => AO,
        "aw" => AW,
        "ay" => AY,
        "eh" => EH,
        "er" | "axr" => ER,
        "ey" => EY,
        "ih" | "ix" => IH,
        "iy" => IY,
        "ow" => OW,
        "oy" => OY,
        "uh" => UH,
        "uw" | "ux" => UW,
        "b" => B,
        "ch" => CH,
        "d" | "dx" => D,
        "dh" => DH,
        "f" => F,
        "g" => G,
        "hh" | "hv" => HH,
        "jh" => JH,
        "k" => K,
        "l" | "el" => L,
        "m" | "em" => M,
        "n" | "en" | "nx" => N,
        "ng" => NG,
        "p" => P,
        "r" => R,
        "s" => S,
        "sh" => SH,
        "t" => T,
        "th" => TH,
        "v" => V,
        "w" => W,
        "y" => Y,
        "z" => Z,
        "zh" => ZH,
        _ => return None,
    })
}

/// festival's segment names (the radio phone set of its US voices, and MRPA names of its British
/// lexicons) to the unified set.
pub fn from_festival(name: &str) -> Option<Phone> {
    if let Some(p) = from_flite(name) {
        return Some(p);
    }
    use Phone::*;
    // MRPA (British festival lexicons) names not shared with radio.
    Some(match name {
        "#" | "_" => Sil,
        "a" => AE,
        "aa" => AA,
        "@" => AH,
        "@@" => ER,
        "uh" => AH,
        "o" | "oo" => AO,
        "e" => EH,
        "i" => IH,
        "ii" => IY,
        "u" => UH,
        "uu" => UW,
        "ai" => AY,
        "ei" => EY,
        "oi" => OY,
        "ou" => OW,
        "au" => AW,
        "i@" | "e@" | "u@" => ER,
        "j" => Y,
        _ => return None,
    })
}

/// Diacritics and marks that do not change which phone of the unified set a name is: length,
/// stress, syllabicity, nasality, dental and other place marks, aspiration, palatalisation, tie
/// bars, eSpeak NG's `-` (unstressed variant) and `"` (its own variant mark).
fn is_ignorable_mark(c: char) -> bool {
    matches!(
        c,
        'ː' | 'ˑ'
            | 'ˈ'
            | 'ˌ'
            | '\u{0329}' // syllabic
            | '\u{030D}' // syllabic (above)
            | '\u{0303}' // nasalised
            | '\u{032A}' // dental
            | '\u{031F}' // advanced
            | '\u{0320}' // retracted
            | '\u{0325}' // voiceless
            | '\u{032C}' // voiced
            | '\u{0361}' // tie bar above
            | '\u{035C}' // tie bar below
            | '\u{032F}' // non-syllabic
            | '\u{0306}' // extra short
            | '\u{031E}' // lowered
            | '\u{031D}' // raised
            | '\u{0308}' // centralised
            | '\u{0339}' // more rounded
            | '\u{031C}' // less rounded
            | 'ʰ'
            | 'ʷ'
            | 'ˠ'
            | 'ˤ'
            | '-'
            | '"'
            | '\''
            | ','
            | '.'
            | '!'
            | ':'
            | '#'
            | '`'
            | '^'
            | '\u{FFFD}' // a multi-byte character cut by eSpeak NG's 8-byte name limit
    )
}

/// IPA symbols and symbol sequences (after removing [`is_ignorable_mark`]s), longest first where
/// one is a prefix of another. Each stands for one or more phones of the unified set.
const IPA_TABLE: &[(&str, &[Phone])] = {
    use Phone::*;
    &[
        // English diphthongs and rhotic vowels, and other languages' diphthongs
        ("aɪə", &[AY, AH]),
        ("aɪɚ", &[AY, ER]),
        ("aʊə", &[AW, AH]),
        ("ɐ̃ʊ̃", &[AW]),
        ("aɪ", &[AY]),
        ("ai", &[AY]),
        ("ɑɪ", &[AY]),
        ("ɐɪ", &[AY]),
        ("ʌɪ", &[AY]),
        ("aʊ", &[AW]),
        ("au", &[AW]),
        ("ɐʊ", &[AW]),
        ("æʊ", &[AW]),
        ("aʏ", &[AW]),
        ("eɪ", &[EY]),
        ("ei", &[EY]),
        ("ɛɪ", &[EY]),
        ("ɛi", &[EY]),
        ("ej", &[EY]),
        ("oʊ", &[OW]),
        ("ou", &[OW]),
        ("əʊ", &[OW]),
        ("əu", &[OW]),
        ("ʌʊ", &[OW]),
        ("ʌʉ", &[OW]),
        ("ɔʊ", &[OW]),
        ("ɔɪ", &[OY]),
        ("ɔi", &[OY]),
        ("oɪ", &[OY]),
        ("oi", &[OY]),
        ("ɔø", &[OY]),
        ("ɔʏ", &[OY]),
        ("ɔy", &[OY]),
        ("œy", &[OW, UW]),
        ("œʏ", &[OW, UW]),
        ("eʊ", &[EH, UW]),
        ("ɛʊ", &[EH, UW]),
        ("eu", &[EH, UW]),
        ("iʊ", &[IY, UH]),
        ("iu", &[IY, UW]),
        ("ui", &[UW, IY]),
        ("uɪ", &[UW, IH]),
        ("eə", &[EH, AH]),
        ("ɛə", &[EH, AH]),
        ("iə", &[IY, AH]),
        ("ɪə", &[IH, AH]),
        ("ʊə", &[UH, AH]),
        ("oə", &[OW, AH]),
        ("ɑə", &[AA, AH]),
        ("əɹ", &[ER]),
        ("ɜɹ", &[ER]),
        ("əl", &[AH, L]),
        ("ja", &[Y, AA]),
        ("je", &[Y, EH]),
        ("jo", &[Y, OW]),
        ("ju", &[Y, UW]),
        // affricates
        ("tʃ", &[CH]),
        ("dʒ", &[JH]),
        ("tɕ", &[CH]),
        ("dʑ", &[JH]),
        ("ʈʂ", &[CH]),
        ("ɖʐ", &[JH]),
        ("ts", &[T, S]),
        ("dz", &[D, Z]),
        ("pf", &[P, F]),
        ("kx", &[K]),
        // vowels
        ("i", &[IY]),
        ("y", &[UW]), // close front rounded: the lips round as for u
        ("ɪ", &[IH]),
        ("ʏ", &[UH]),
        ("ᵻ", &[IH]),
        ("ɨ", &[IH]),
        ("ʉ", &[UW]),
        ("ɯ", &[UH]),
        ("u", &[UW]),
        ("ʊ", &[UH]),
        ("e", &[EY]),
        ("ø", &[OW]), // close-mid front rounded
        ("ɘ", &[AH]),
        ("ɵ", &[UH]),
        ("ɤ", &[AH]),
        ("o", &[OW]),
        ("ə", &[AH]),
        ("ɚ", &[ER]),
        ("ɝ", &[ER]),
        ("ɛ", &[EH]),
        ("œ", &[AO]), // open-mid front rounded
        ("ɜ", &[ER]),
        ("ɞ", &[AO]),
        ("ʌ", &[AH]),
        ("ɔ", &[AO]),
        ("æ", &[AE]),
        ("ɐ", &[AH]),
        ("a", &[AA]),
        ("ɶ", &[AO]),
        ("ɑ", &[AA]),
        ("ɒ", &[AO]),
        // consonants: labial
        ("p", &[P]),
        ("b", &[B]),
        ("m", &[M]),
        ("ɱ", &[M]),
        ("ɸ", &[F]),
        ("β", &[B]), // bilabial fricative/approximant: the lips come together
        ("f", &[F]),
        ("v", &[V]),
        ("ʋ", &[V]),
        ("w", &[W]),
        ("ʍ", &[W]),
        ("ɥ", &[W]), // labial-palatal: rounded
        // dental and alveolar
        ("θ", &[TH]),
        ("ð", &[DH]),
        ("t", &[T]),
        ("d", &[D]),
        ("n", &[N]),
        ("s", &[S]),
        ("z", &[Z]),
        ("l", &[L]),
        ("ɫ", &[L]),
        ("ɬ", &[L]),
        ("ɮ", &[L]),
        ("ɾ", &[D]), // tap: a brief alveolar contact, unrounded
        ("r", &[R]),
        ("ɹ", &[R]),
        ("ɻ", &[R]),
        ("ɽ", &[D]),
        ("ʈ", &[T]),
        ("ɖ", &[D]),
        ("ɳ", &[N]),
        ("ɭ", &[L]),
        // postalveolar, palatal
        ("ʃ", &[SH]),
        ("ʒ", &[ZH]),
        ("ɕ", &[SH]),
        ("ʑ", &[ZH]),
        ("ʂ", &[SH]),
        ("ʐ", &[ZH]),
        ("j", &[Y]),
        ("ʝ", &[Y]),
        ("ç", &[HH]),
        ("ʎ", &[L]),
        ("ɲ", &[N]),
        ("c", &[K]),
        ("ɟ", &[G]),
        // velar, uvular, glottal
        ("k", &[K]),
        ("ɡ", &[G]),
        ("g", &[G]),
        ("ŋ", &[NG]),
        ("x", &[K]),
        ("ɣ", &[G]),
        ("ɰ", &[G]),
        ("χ", &[K]),
        ("q", &[K]),
        ("ɢ", &[G]),
        ("ʁ", &[R]),
        ("ʀ", &[R]),
        ("h", &[HH]),
        ("ɦ", &[HH]),
        ("ħ", &[HH]),
        ("ʕ", &[HH]),
        ("ʔ", &[T]), // glottal stop: in English mostly a t; the mouth does not move for it
    ]
};

/// eSpeak NG's IPA phoneme names (any language) to the unified set.
///
/// Whole names are looked up first (`ʲ` alone is a palatal glide, `_` and the empty name are
/// pauses, `(en)` is a language switch); otherwise the name is stripped of marks that do not change
/// the phone (length, stress, nasality, palatalisation, …) and split greedily into the longest
/// symbols of the IPA table. Repeated phones (`ss`, a long consonant) collapse into one.
pub fn from_espeak_ipa(name: &str) -> Option<Mapped> {
    let name = name.trim();
    if name.is_empty() || name.chars().all(|c| c == '_' || c == '|' || c == ':' || c == '!') {
        return Some(Mapped::Phones(vec![Phone::Sil]));
    }
    if name.starts_with('(') && name.ends_with(')') {
        return Some(Mapped::Skip);
    }
    if name == "ʲ" || name == "ʲ\u{FFFD}" {
        return Some(Mapped::Phones(vec![Phone::Y]));
    }
    let stripped: String = name.chars().filter(|&c| !is_ignorable_mark(c) && c != 'ʲ').collect();
    if stripped.is_empty() {
        return None;
    }
    let mut phones: Vec<Phone> = Vec::new();
    let mut rest = stripped.as_str();
    'outer: while !rest.is_empty() {
        // the table is short; a linear scan for the longest match is fast enough
        let mut best: Option<(&str, &[Phone])> = None;
        for &(sym, ph) in IPA_TABLE {
            let sym_plain: String = sym.chars().filter(|&c| !is_ignorable_mark(c)).collect();
            if rest.starts_with(sym_plain.as_str()) && best.is_none_or(|(b, _)| sym_plain.len() > b.len()) {
                best = Some((sym, ph));
                if sym_plain.len() == rest.len() {
                    break;
                }
            }
        }
        match best {
            Some((sym, ph)) => {
                let len: usize = sym.chars().filter(|&c| !is_ignorable_mark(c)).map(char::len_utf8).sum();
                for &p in ph {
                    if phones.last() != Some(&p) {
                        phones.push(p);
                    }
                }
                rest = &rest[len..];
                continue 'outer;
            }
            None => return None,
        }
    }
    Some(Mapped::Phones(phones))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for p in Phone::ALL {
            assert_eq!(p.name().parse::<Phone>().unwrap(), p);
            assert_eq!(Phone::ALL[p.index()], p);
        }
        assert!("ax".parse::<Phone>().is_err());
        let names: HashSet<_> = Phone::ALL.iter().map(|p| p.name()).collect();
        assert_eq!(names.len(), 40);
    }

    #[test]
    fn flite_and_festival_names_cover_the_phone_set() {
        let radio = [
            "aa", "ae", "ah", "ao", "aw", "ay", "b", "ch", "d", "dh", "eh", "er", "ey", "f", "g", "hh", "ih", "iy", "jh", "k", "l", "m",
            "n", "ng", "ow", "oy", "p", "pau", "r", "s", "sh", "t", "th", "uh", "uw", "v", "w", "y", "z", "zh",
        ];
        let mapped: HashSet<Phone> = radio.iter().map(|n| from_flite(n).unwrap()).collect();
        assert_eq!(mapped.len(), 40, "the radio phone names reach every phone of the set");
        assert_eq!(from_flite("ax"), Some(Phone::AH));
        assert_eq!(from_festival("pau"), Some(Phone::Sil));
        assert_eq!(from_flite("xx"), None);
    }

    fn ipa(name: &str) -> Vec<Phone> {
        match from_espeak_ipa(name) {
            Some(Mapped::Phones(p)) => p,
            other => panic!("{name}: {other:?}"),
        }
    }

    #[test]
    fn ipa_names_map_to_the_nearest_articulation() {
        use Phone::*;
        assert_eq!(ipa("ɑː"), [AA]);
        assert_eq!(ipa("aʊ"), [AW]);
        assert_eq!(ipa("oːɹ"), [OW, R]);
        assert_eq!(ipa("aɪɚ"), [AY, ER]);
        assert_eq!(ipa("əl"), [AH, L]);
        assert_eq!(ipa("n̩"), [N]);
        assert_eq!(ipa("t̪"), [T]);
        assert_eq!(ipa("tʃʲ"), [CH]);
        assert_eq!(ipa("dʲ"), [D]);
        assert_eq!(ipa("ʲ"), [Y]);
        assert_eq!(ipa("ss"), [S]);
        assert_eq!(ipa("ts"), [T, S]);
        assert_eq!(ipa("pf"), [P, F]);
        assert_eq!(ipa("y"), [UW], "front rounded vowels round the lips");
        assert_eq!(ipa("ɔ̃"), [AO]);
        assert_eq!(ipa("ɐ̃ʊ̃"), [AW]);
        assert_eq!(ipa("ə-"), [AH]);
        assert_eq!(ipa("u\""), [UW]);
        assert_eq!(ipa(""), [Sil]);
        assert_eq!(ipa("_"), [Sil]);
        assert_eq!(from_espeak_ipa("(en)"), Some(Mapped::Skip));
        assert_eq!(from_espeak_ipa("☃"), None);
    }

    #[test]
    fn unknown_names_fall_back_to_a_neutral_vowel() {
        assert_eq!(map_or_fallback(Engine::Flite, "qq"), Mapped::Phones(vec![Phone::AH]));
        assert_eq!(map_or_fallback(Engine::Espeak, "☃"), Mapped::Phones(vec![Phone::AH]));
        assert_eq!(map_or_fallback(Engine::Festival, "m"), Mapped::Phones(vec![Phone::M]));
    }

    #[test]
    fn tables_agree_with_the_evaluation() {
        assert!(Phone::ALL.iter().filter(|p| p.is_bilabial()).all(|p| p.openness() == 0.0));
        assert_eq!(Phone::AA.openness(), 1.0);
        assert_eq!(Phone::UW.spreading(), -1.0);
        assert_eq!(Phone::IY.spreading(), 1.0);
    }
}
