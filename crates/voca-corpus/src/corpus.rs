//! The corpus generator: plans utterances from a seed, speaks them, renders the teacher in one or
//! two styles each, and writes everything with a manifest.
//!
//! ## Layout of a corpus folder
//! ```text
//! manifest.json              every utterance, its voice, split, files; the styles; the ARKit names
//! audio/<id>.wav             16 kHz mono, 16-bit PCM
//! phones/<id>.tsv            start_s  end_s  phone   (the unified phone set, covering the audio)
//! arkit/<id>.<style>.npy     float32 [frames, 52]: the teacher's ARKit weights at 60 fps
//! ```
//! Frame `i` is at `i / 60` s and there are `voca::net::frame_count(duration)` frames.
//!
//! Vertices are not stored: on the head the weights were made for (`manifest.head`, the default
//! head) they are its linear function `v = T + Σ_k w_k · E_k`, i.e. `HeadModel::vertices` with the
//! weights as expression coefficients and the jaw joint at rest, so a trainer computes them (or
//! their PCA coefficients) on the fly and the corpus stays small.
//! [`crate::vocaset::export`] writes them out, in the VOCASET layout, for any subset.
//!
//! ## Styles and splits
//! Each utterance is rendered in one or two of the eight styles, drawn by the seeded generator
//! independently of its voice, so style is crossed with voice, not confounded with it. Splits hold
//! out whole speakers ([`crate::tts::Voice::speaker`]): no speaker of the validation or test split
//! speaks in the training split.
//!
//! The plan and every file are a function of the options alone: the same seed gives the same corpus
//! byte for byte, however many threads write it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::phones::Engine;
use crate::styles::Style;
use crate::teacher::{FPS, NUM_WEIGHTS, Teacher};
use crate::timing;
use crate::tts::{Engines, Prosody, Voice};

/// Name of the format in manifests.
pub const FORMAT: &str = "voca-corpus";
/// Version of the layout.
pub const FORMAT_VERSION: u32 = 1;
/// Speakers held out for validation unless told otherwise.
pub const DEFAULT_VAL_SPEAKERS: [&str; 3] = ["ked", "espeak-f2", "espeak-klatt2"];
/// Speakers held out for testing unless told otherwise.
pub const DEFAULT_TEST_SPEAKERS: [&str; 3] = ["rms", "espeak-m3", "espeak-f4"];
/// Range of the per-utterance speed factor.
pub const RATE_RANGE: (f32, f32) = (0.85, 1.2);
/// Range of the per-utterance pitch factor.
pub const PITCH_RANGE: (f32, f32) = (0.85, 1.2);

/// What to generate.
#[derive(Clone, Debug)]
pub struct Options {
    /// Output folder.
    pub out: PathBuf,
    /// Number of utterances (one sentence each).
    pub utterances: usize,
    /// Voices to speak with.
    pub voices: Vec<Voice>,
    /// Seed of the plan.
    pub seed: u64,
    /// The speaking styles (normally the eight shipped ones).
    pub styles: Vec<Style>,
    /// Speakers of the validation split.
    pub val_speakers: Vec<String>,
    /// Speakers of the test split.
    pub test_speakers: Vec<String>,
    /// Most styles an utterance is rendered in (1 or 2).
    pub max_styles_per_utterance: usize,
    /// Show a progress bar.
    pub progress: bool,
}

/// Which part of the corpus an utterance belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training.
    Train,
    /// Validation (held-out speakers).
    Val,
    /// Test (other held-out speakers).
    Test,
}

/// One planned utterance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Planned {
    /// Identifier, also the file stem.
    pub id: String,
    /// The sentence.
    pub text: String,
    /// The voice.
    pub voice: Voice,
    /// Speed and pitch.
    pub prosody: Prosody,
    /// Indices of the styles it is rendered in.
    pub styles: Vec<usize>,
    /// Its split (by speaker).
    pub split: Split,
}

/// A style rendering of an utterance, in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rendering {
    /// Style name.
    pub style: String,
    /// Style index (the network's one-hot position).
    pub index: usize,
    /// The weights file, relative to the corpus folder.
    pub weights: String,
}

/// An utterance in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Identifier.
    pub id: String,
    /// The sentence.
    pub text: String,
    /// Voice id.
    pub voice: String,
    /// Engine.
    pub engine: Engine,
    /// The engine's voice name.
    pub engine_voice: String,
    /// Language tag.
    pub language: String,
    /// Speaker (the unit the splits hold out).
    pub speaker: String,
    /// Speed factor.
    pub rate: f32,
    /// Pitch factor.
    pub pitch: f32,
    /// Split.
    pub split: Split,
    /// Audio length, seconds.
    pub duration_s: f64,
    /// Number of 60 fps frames.
    pub frames: usize,
    /// Audio file, relative.
    pub audio: String,
    /// Phone file, relative.
    pub phones: String,
    /// The styles it was rendered in.
    pub styles: Vec<Rendering>,
}

/// An utterance that could not be made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Identifier.
    pub id: String,
    /// Voice id.
    pub voice: String,
    /// Why.
    pub reason: String,
}

/// The corpus index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// Seed of the plan.
    pub seed: u64,
    /// Frames per second of the weights.
    pub fps: f64,
    /// Sample rate of the audio.
    pub sample_rate: u32,
    /// The head the weights are for (relative to the repository).
    pub head: String,
    /// Names of the 52 weight columns.
    pub arkit_names: Vec<String>,
    /// The styles, in index order.
    pub styles: Vec<Style>,
    /// Speakers of each split (of the voices used).
    pub splits: BTreeMap<Split, Vec<String>>,
    /// The utterances, by id.
    pub utterances: Vec<Entry>,
    /// Utterances that failed.
    pub failed: Vec<Failure>,
}

impl Manifest {
    /// Reads a corpus manifest.
    pub fn load(dir: &Path) -> anyhow::Result<Manifest> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }
}

/// The split of a speaker.
pub fn split_of(speaker: &str, val: &[String], test: &[String]) -> Split {
    if test.iter().any(|s| s == speaker) {
        Split::Test
    } else if val.iter().any(|s| s == speaker) {
        Split::Val
    } else {
        Split::Train
    }
}

/// Plans the utterances: voices balanced over engines, then speakers, then voices; sentences of
/// each voice's language in a shuffled order (repeating only when a language runs out); speed,
/// pitch and one or two styles drawn for each.
pub fn plan(opts: &Options, sentences: &BTreeMap<String, Vec<String>>) -> anyhow::Result<Vec<Planned>> {
    anyhow::ensure!(!opts.voices.is_empty(), "no voices to speak with");
    anyhow::ensure!(!opts.styles.is_empty(), "no styles");
    anyhow::ensure!((1..=2).contains(&opts.max_styles_per_utterance), "styles per utterance must be 1 or 2");
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    // engine → speaker → voices, in a fixed order
    let mut tree: BTreeMap<Engine, BTreeMap<&str, Vec<&Voice>>> = BTreeMap::new();
    for v in &opts.voices {
        tree.entry(v.engine).or_default().entry(v.speaker.as_str()).or_default().push(v);
    }
    let mut order: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    let mut cursor: BTreeMap<String, usize> = BTreeMap::new();
    for lang in opts.voices.iter().map(|v| v.language.as_str()).collect::<BTreeSet<_>>() {
        let list = sentences.get(lang).with_context(|| format!("no sentences for language `{lang}`"))?;
        anyhow::ensure!(!list.is_empty(), "no sentences for language `{lang}`");
        let mut idx: Vec<usize> = (0..list.len()).collect();
        idx.shuffle(&mut rng);
        order.insert(lang.to_string(), idx);
    }
    let engines: Vec<Engine> = tree.keys().copied().collect();
    let mut out = Vec::with_capacity(opts.utterances);
    for i in 0..opts.utterances {
        let engine = engines[i % engines.len()];
        let speakers: Vec<&&str> = tree[&engine].keys().collect();
        let speaker = **speakers.choose(&mut rng).expect("an engine has speakers");
        let voice = (*tree[&engine][speaker].choose(&mut rng).expect("a speaker has voices")).clone();
        let lang = &voice.language;
        let c = cursor.entry(lang.clone()).or_default();
        let idx = order[lang][*c % order[lang].len()];
        *c += 1;
        let text = sentences[lang][idx].clone();
        let prosody =
            Prosody { rate: rng.random_range(RATE_RANGE.0..=RATE_RANGE.1), pitch: rng.random_range(PITCH_RANGE.0..=PITCH_RANGE.1) };
        let n_styles = if opts.max_styles_per_utterance == 2 && opts.styles.len() > 1 && rng.random_bool(0.5) { 2 } else { 1 };
        let mut styles: Vec<usize> = rand::seq::index::sample(&mut rng, opts.styles.len(), n_styles).into_vec();
        styles.sort_unstable();
        let split = split_of(&voice.speaker, &opts.val_speakers, &opts.test_speakers);
        out.push(Planned { id: format!("u{i:06}"), text, voice, prosody, styles, split });
    }
    Ok(out)
}

/// Writes 16 kHz mono 16-bit PCM.
pub fn write_wav(path: &Path, samples: &[f32], sample_rate: u32) -> anyhow::Result<()> {
    let spec = hound::WavSpec { channels: 1, sample_rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
    let mut w = hound::WavWriter::create(path, spec).with_context(|| format!("creating {}", path.display()))?;
    for &s in samples {
        w.write_sample((s.clamp(-1.0, 1.0) * 32767.0).round() as i16)?;
    }
    w.finalize()?;
    Ok(())
}

/// Makes one planned utterance: speaks it, writes audio, phones and each style's weights.
fn make(p: &Planned, opts: &Options, engines: &Engines, teacher: &Teacher) -> anyhow::Result<Entry> {
    let scratch = tempfile::tempdir()?;
    let u = engines.synthesize(&p.voice, p.prosody, &p.text, scratch.path())?;
    let duration = u.duration();
    let audio = format!("audio/{}.wav", p.id);
    let phones = format!("phones/{}.tsv", p.id);
    write_wav(&opts.out.join(&audio), &u.audio.samples, u.audio.sample_rate)?;
    std::fs::write(opts.out.join(&phones), timing::to_tsv(&u.phones))?;
    let mut styles = Vec::new();
    let mut frames = 0;
    for &si in &p.styles {
        let style = &opts.styles[si];
        let w = teacher.render(&u.phones, duration, style);
        frames = w.len();
        let flat: Vec<f32> = w.iter().flatten().copied().collect();
        let rel = format!("arkit/{}.{}.npy", p.id, style.name);
        std::fs::write(opts.out.join(&rel), voca::npy::encode(&[w.len(), NUM_WEIGHTS], &flat))?;
        styles.push(Rendering { style: style.name.clone(), index: si, weights: rel });
    }
    Ok(Entry {
        id: p.id.clone(),
        text: p.text.clone(),
        voice: p.voice.id.clone(),
        engine: p.voice.engine,
        engine_voice: p.voice.name.clone(),
        language: p.voice.language.clone(),
        speaker: p.voice.speaker.clone(),
        rate: p.prosody.rate,
        pitch: p.prosody.pitch,
        split: p.split,
        duration_s: duration,
        frames,
        audio,
        phones,
        styles,
    })
}

/// Generates a corpus: plans, makes every utterance in parallel, writes the manifest.
/// Utterances whose engine is missing or fails are listed in `manifest.failed`.
pub fn generate(opts: &Options, sentences: &BTreeMap<String, Vec<String>>) -> anyhow::Result<Manifest> {
    let plan = plan(opts, sentences)?;
    let engines = Engines::detect();
    for e in opts.voices.iter().map(|v| v.engine).collect::<BTreeSet<_>>() {
        if !engines.has(e) {
            log::warn!("{} is not available: its utterances will fail ({})", e.name(), engines.missing.join("; "));
        }
    }
    let teacher = Teacher::for_default_head()?;
    for sub in ["audio", "phones", "arkit"] {
        std::fs::create_dir_all(opts.out.join(sub)).with_context(|| format!("creating {}", opts.out.join(sub).display()))?;
    }
    let bar = if opts.progress { ProgressBar::new(plan.len() as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} utterances, {per_sec}, eta {eta}").expect("valid template"),
    );
    let results: Vec<Result<Entry, Failure>> = plan
        .par_iter()
        .map(|p| {
            let r = make(p, opts, engines, &teacher).map_err(|e| Failure {
                id: p.id.clone(),
                voice: p.voice.id.clone(),
                reason: format!("{e:#}"),
            });
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let (mut utterances, mut failed) = (Vec::new(), Vec::new());
    for r in results {
        match r {
            Ok(e) => utterances.push(e),
            Err(f) => failed.push(f),
        }
    }
    let mut splits: BTreeMap<Split, Vec<String>> = BTreeMap::new();
    for v in &opts.voices {
        let list = splits.entry(split_of(&v.speaker, &opts.val_speakers, &opts.test_speakers)).or_default();
        if !list.contains(&v.speaker) {
            list.push(v.speaker.clone());
        }
    }
    for list in splits.values_mut() {
        list.sort();
    }
    let manifest = Manifest {
        format: FORMAT.into(),
        version: FORMAT_VERSION,
        seed: opts.seed,
        fps: FPS,
        sample_rate: voca::SAMPLE_RATE,
        head: "assets/heads/default.vhead".into(),
        arkit_names: voca::head::ARKIT_52.iter().map(|s| s.to_string()).collect(),
        styles: opts.styles.clone(),
        splits,
        utterances,
        failed,
    };
    let path = opts.out.join("manifest.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    Ok(manifest)
}

/// Renders the teacher again over an existing corpus: the same utterances, audio, phones and
/// cached features (hard-linked, or copied where links cannot be made) in `out`, with new
/// weights from `teacher` for every rendering. For a change of the teacher alone, this skips
/// the speech synthesis and the feature extraction.
pub fn reteach(src: &Path, out: &Path, teacher: &Teacher) -> anyhow::Result<Manifest> {
    let manifest = Manifest::load(src)?;
    anyhow::ensure!(
        src.canonicalize()? != out.canonicalize().unwrap_or_else(|_| out.to_path_buf()),
        "reteach writes a new corpus: OUT must differ from the source"
    );
    // every file but the weights and the manifest, linked into place
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        std::fs::create_dir_all(out.join(&rel))?;
        for e in std::fs::read_dir(src.join(&rel)).with_context(|| format!("reading {}", src.join(&rel).display()))? {
            let e = e?;
            let r = rel.join(e.file_name());
            if r == Path::new("arkit") || r == Path::new("manifest.json") {
                continue;
            }
            if e.file_type()?.is_dir() {
                stack.push(r);
            } else if !out.join(&r).exists() && std::fs::hard_link(e.path(), out.join(&r)).is_err() {
                std::fs::copy(e.path(), out.join(&r)).with_context(|| format!("copying {}", r.display()))?;
            }
        }
    }
    std::fs::create_dir_all(out.join("arkit"))?;
    manifest.utterances.par_iter().try_for_each(|u| -> anyhow::Result<()> {
        let text = std::fs::read_to_string(src.join(&u.phones)).with_context(|| format!("reading {}", u.phones))?;
        let phones = timing::from_tsv(&text)?;
        for r in &u.styles {
            let style = manifest.styles.get(r.index).with_context(|| format!("{}: style {} not in the manifest", u.id, r.index))?;
            let w = teacher.render(&phones, u.duration_s, style);
            anyhow::ensure!(w.len() == u.frames, "{}: {} frames rendered, the manifest says {}", u.id, w.len(), u.frames);
            let flat: Vec<f32> = w.iter().flatten().copied().collect();
            std::fs::write(out.join(&r.weights), voca::npy::encode(&[w.len(), NUM_WEIGHTS], &flat))?;
        }
        Ok(())
    })?;
    std::fs::write(out.join("manifest.json"), serde_json::to_string_pretty(&manifest)?)?;
    Ok(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::styles::default_styles;
    use crate::voices;

    #[test]
    fn a_recording_without_phones_or_renderings_reads_as_an_entry() {
        // what tools/recordings_corpus.py writes for each piece of a recording
        let json = r#"{"id": "r-vk5qi-00-0", "text": "", "voice": "recording-vk5qi", "engine": "recording",
            "engine_voice": "", "language": "en", "speaker": "recording-vk5qi", "rate": 1.0, "pitch": 1.0,
            "split": "train", "duration_s": 8.0, "frames": 480, "audio": "audio/r-vk5qi-00-0.wav",
            "phones": "phones/r-vk5qi-00-0.tsv", "styles": []}"#;
        let e: Entry = serde_json::from_str(json).unwrap();
        assert_eq!((e.engine, e.engine.name(), e.frames), (Engine::Recording, "recording", 480));
        assert!(e.styles.is_empty());
        assert_eq!(crate::phones::lookup(Engine::Recording, "m"), None, "a recording has no phone table");
    }

    fn opts(voices: Vec<Voice>, n: usize, seed: u64) -> Options {
        Options {
            out: PathBuf::from("/nonexistent"),
            utterances: n,
            voices,
            seed,
            styles: default_styles(),
            val_speakers: DEFAULT_VAL_SPEAKERS.iter().map(|s| s.to_string()).collect(),
            test_speakers: DEFAULT_TEST_SPEAKERS.iter().map(|s| s.to_string()).collect(),
            max_styles_per_utterance: 2,
            progress: false,
        }
    }

    fn sentences() -> BTreeMap<String, Vec<String>> {
        let mut m = BTreeMap::new();
        m.insert("en".to_string(), (0..50).map(|i| format!("Sentence number {i}.")).collect());
        m
    }

    #[test]
    fn plan_is_deterministic_balanced_and_crosses_style_with_voice() {
        let o = opts(voices::select("").unwrap(), 600, 7);
        let a = plan(&o, &sentences()).unwrap();
        assert_eq!(a, plan(&o, &sentences()).unwrap());
        assert_ne!(a, plan(&opts(voices::select("").unwrap(), 600, 8), &sentences()).unwrap());
        // engines take turns
        let per_engine = |e: Engine| a.iter().filter(|p| p.voice.engine == e).count();
        assert_eq!(per_engine(Engine::Flite), 200);
        assert_eq!(per_engine(Engine::Festival), 200);
        // one or two styles, both kinds common
        assert!(a.iter().all(|p| (1..=2).contains(&p.styles.len())));
        let two = a.iter().filter(|p| p.styles.len() == 2).count();
        assert!(two > 200 && two < 400, "{two}");
        // every style is spoken by many speakers: style is not voice
        for s in 0..8 {
            let speakers: BTreeSet<_> = a.iter().filter(|p| p.styles.contains(&s)).map(|p| p.voice.speaker.as_str()).collect();
            assert!(speakers.len() >= 10, "style {s}: {speakers:?}");
        }
        // sentences are used once before any repeats
        let first: BTreeSet<_> = a[..50].iter().map(|p| p.text.as_str()).collect();
        assert_eq!(first.len(), 50);
    }

    #[test]
    fn splits_hold_out_whole_speakers() {
        let a = plan(&opts(voices::select("").unwrap(), 900, 3), &sentences()).unwrap();
        let speakers = |s: Split| a.iter().filter(|p| p.split == s).map(|p| p.voice.speaker.clone()).collect::<BTreeSet<_>>();
        let (tr, va, te) = (speakers(Split::Train), speakers(Split::Val), speakers(Split::Test));
        assert!(!tr.is_empty() && !va.is_empty() && !te.is_empty());
        assert!(tr.is_disjoint(&va) && tr.is_disjoint(&te) && va.is_disjoint(&te));
        // and so whole voices: no voice id in two splits
        let voices = |s: Split| a.iter().filter(|p| p.split == s).map(|p| p.voice.id.clone()).collect::<BTreeSet<_>>();
        assert!(voices(Split::Train).is_disjoint(&voices(Split::Test)));
    }

    #[test]
    fn wav_round_trips_through_voca_audio() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.wav");
        let s: Vec<f32> = (0..1600).map(|i| (i as f32 * 0.05).sin() * 0.5).collect();
        write_wav(&path, &s, 16000).unwrap();
        let back = voca::audio::AudioClip::load(&path, &Default::default()).unwrap();
        assert_eq!(back.samples.len(), 1600);
        assert!(back.samples.iter().zip(&s).all(|(a, b)| (a - b).abs() < 1e-3));
    }
}
