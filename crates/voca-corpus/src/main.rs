//! `voca-corpus`: writes the synthetic training corpus and its sentence files.
#![forbid(unsafe_code)]

use std::path::PathBuf;

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, Subcommand};
use voca_corpus::corpus::{self, Split};
use voca_corpus::{styles, text, vocaset, voices};

#[derive(Parser)]
#[command(name = "voca-corpus", about = "A synthetic VOCASET: TTS voices, an articulatory teacher, eight speaking styles")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generates a corpus: audio, phones and teacher weights per utterance, and a manifest.
    Generate {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Number of utterances (one sentence each).
        #[arg(long, default_value_t = 100)]
        sentences: usize,
        /// Voices: comma-separated engines (`flite`), languages (`lang:de`), speakers
        /// (`speaker:slt`), voice ids (`espeak-en-us+f3`) or `all`; default every English voice.
        #[arg(long, default_value = "")]
        voices: String,
        /// Seed of the plan: the same seed gives the same corpus.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Styles file (RON); default the eight shipped styles.
        #[arg(long)]
        styles: Option<PathBuf>,
        /// Most styles per utterance (1 or 2).
        #[arg(long, default_value_t = 2)]
        styles_per_utterance: usize,
        /// Speakers held out for validation (comma-separated).
        #[arg(long)]
        val_speakers: Option<String>,
        /// Speakers held out for testing (comma-separated).
        #[arg(long)]
        test_speakers: Option<String>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Lists the voice catalogue (or the voices a pattern selects).
    Voices {
        /// Pattern as for `generate --voices`.
        #[arg(default_value = "all")]
        pattern: String,
    },
    /// Writes the inner-lip gap (mm) of one utterance rendered in every style, one row per frame
    /// (CSV), and its phones next to it (`<out>.phones.tsv`).
    Lipcurve {
        /// Corpus folder.
        #[arg(long)]
        corpus: PathBuf,
        /// Utterance id.
        #[arg(long)]
        utt: String,
        /// CSV to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Renders the teacher again over a corpus into a new folder (audio, phones and cached
    /// features linked, not remade), after a change of the teacher.
    Reteach {
        /// Source corpus folder.
        #[arg(long)]
        corpus: PathBuf,
        /// New corpus folder.
        #[arg(long)]
        out: PathBuf,
        /// Seal every bilabial for at least this many seconds (default: as the phone allows).
        #[arg(long, default_value_t = 0.0)]
        min_bilabial_seal: f64,
    },
    /// Exports a subset of a corpus to the VOCASET layout (vertices at 60 fps, audio, templates,
    /// (subject, sentence) → frame range; subject = style).
    Export {
        /// Corpus folder.
        #[arg(long)]
        corpus: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Splits to keep (comma-separated: train, val, test; default all).
        #[arg(long, default_value = "")]
        splits: String,
        /// Styles to keep (comma-separated; default all).
        #[arg(long, default_value = "")]
        styles: String,
        /// Speakers to keep (comma-separated; default all).
        #[arg(long, default_value = "")]
        speakers: String,
        /// Languages to keep (comma-separated; default all).
        #[arg(long, default_value = "")]
        languages: String,
        /// At most this many utterances.
        #[arg(long)]
        limit: Option<usize>,
    },
    /// Summarises a VOCASET-layout folder (an export, or a converted VOCASET).
    Inspect {
        /// The folder.
        dir: PathBuf,
    },
    /// Speaks lines with one voice into one WAV (16 kHz) with its phones (`<out>.phones.tsv`),
    /// the lines joined by pauses: how the bundled demo voice line is made.
    Say {
        /// Voice id (see `voices`), e.g. `flite-slt`.
        #[arg(long)]
        voice: String,
        /// Pause between lines, seconds.
        #[arg(long, default_value_t = 0.6)]
        pause: f64,
        /// Output WAV.
        #[arg(long, short)]
        out: PathBuf,
        /// The lines.
        #[arg(required = true)]
        lines: Vec<String>,
    },
    /// Writes the sentence files (`data/<lang>_sentences.txt`) from the crate's templates.
    Sentences {
        /// Folder to write them to (default: the crate's `data/`).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
}

fn main() -> anyhow::Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match Cli::parse().command {
        Command::Generate { out, sentences, voices, seed, styles, styles_per_utterance, val_speakers, test_speakers, jobs } => {
            if let Some(j) = jobs {
                rayon::ThreadPoolBuilder::new().num_threads(j).build_global()?;
            }
            let list = |s: Option<String>, default: &[&str]| -> Vec<String> {
                match s {
                    Some(s) => s.split(',').map(str::trim).filter(|x| !x.is_empty()).map(String::from).collect(),
                    None => default.iter().map(|x| x.to_string()).collect(),
                }
            };
            let voices = voices::select(&voices)?;
            let styles = match styles {
                Some(p) => styles::load(&p)?,
                None => styles::default_styles(),
            };
            let mut texts = BTreeMap::new();
            for lang in voices.iter().map(|v| v.language.clone()).collect::<std::collections::BTreeSet<_>>() {
                texts.insert(lang.clone(), text::load(&lang)?);
            }
            let opts = corpus::Options {
                out: out.clone(),
                utterances: sentences,
                voices,
                seed,
                styles,
                val_speakers: list(val_speakers, &corpus::DEFAULT_VAL_SPEAKERS),
                test_speakers: list(test_speakers, &corpus::DEFAULT_TEST_SPEAKERS),
                max_styles_per_utterance: styles_per_utterance,
                progress: true,
            };
            let start = Instant::now();
            let m = corpus::generate(&opts, &texts)?;
            let secs = start.elapsed().as_secs_f64();
            let audio: f64 = m.utterances.iter().map(|u| u.duration_s).sum();
            let count = |s: Split| m.utterances.iter().filter(|u| u.split == s).count();
            println!(
                "{}: {} utterances ({} train, {} val, {} test), {:.1} min of audio, {} renderings, {} failed; {:.1} s, {:.0} utterances per minute",
                out.display(),
                m.utterances.len(),
                count(Split::Train),
                count(Split::Val),
                count(Split::Test),
                audio / 60.0,
                m.utterances.iter().map(|u| u.styles.len()).sum::<usize>(),
                m.failed.len(),
                secs,
                m.utterances.len() as f64 / secs * 60.0
            );
            for f in m.failed.iter().take(5) {
                println!("  failed {} ({}): {}", f.id, f.voice, f.reason);
            }
        }
        Command::Lipcurve { corpus, utt, out } => {
            let head = voca_corpus::teacher::default_head()?;
            let c = voca_corpus::curves::LipCurves::from_corpus(&head, &corpus, &utt)?;
            std::fs::write(&out, c.to_csv()).with_context(|| format!("writing {}", out.display()))?;
            let phones = out.with_extension("phones.tsv");
            std::fs::write(&phones, voca_corpus::timing::to_tsv(&c.phones))?;
            println!("{}: {} frames × {} styles; {}", out.display(), c.gap_mm[0].len(), c.styles.len(), phones.display());
        }
        Command::Reteach { corpus, out, min_bilabial_seal } => {
            let t = std::time::Instant::now();
            let teacher =
                voca_corpus::teacher::Teacher::new(&voca_corpus::teacher::default_head()?)?.with_min_bilabial_seal(min_bilabial_seal);
            let m = voca_corpus::corpus::reteach(&corpus, &out, &teacher)?;
            let renderings: usize = m.utterances.iter().map(|u| u.styles.len()).sum();
            println!(
                "{}: {} utterances, {renderings} renderings taught again in {:.1} s",
                out.display(),
                m.utterances.len(),
                t.elapsed().as_secs_f64()
            );
        }
        Command::Export { corpus, out, splits, styles, speakers, languages, limit } => {
            let items = |s: &str| -> Vec<String> { s.split(',').map(str::trim).filter(|x| !x.is_empty()).map(String::from).collect() };
            let splits = items(&splits)
                .iter()
                .map(|s| serde_json::from_value(serde_json::Value::String(s.clone())).with_context(|| format!("unknown split `{s}`")))
                .collect::<anyhow::Result<Vec<Split>>>()?;
            let subset =
                vocaset::Subset { splits, styles: items(&styles), speakers: items(&speakers), languages: items(&languages), limit };
            let start = Instant::now();
            let s = vocaset::export_default_head(&corpus, &out, &subset)?;
            println!(
                "{}: {} utterances, {} sequences, {} frames × {} vertices; {:.1} s",
                out.display(),
                s.utterances,
                s.sequences,
                s.frames,
                s.vertices,
                start.elapsed().as_secs_f64()
            );
        }
        Command::Inspect { dir } => {
            let v = vocaset::VocaSet::open(&dir)?;
            println!("{}: {} frames × {} vertices, {} subjects", dir.display(), v.total_frames(), v.vertex_count(), v.index.subjects.len());
            for s in v.subjects() {
                let n: Vec<_> = v.sentences(s).collect();
                let frames: usize = n.iter().filter_map(|q| v.range(s, q)).map(|r| r.frames).sum();
                println!("  {s}: {} sentences, {} frames ({:.1} min)", n.len(), frames, frames as f64 / vocaset::FPS / 60.0);
            }
        }
        Command::Voices { pattern } => {
            for v in voices::select(&pattern)? {
                println!("{:36} {:9} {:28} {:3} {}", v.id, v.engine.name(), v.name, v.language, v.speaker);
            }
        }
        Command::Say { voice, pause, out, lines } => {
            let v = voices::select(&voice)?.into_iter().next().with_context(|| format!("no voice `{voice}`"))?;
            let scratch = tempfile::tempdir()?;
            let engines = voca_corpus::Engines::detect();
            let (mut samples, mut phones) = (Vec::<f32>::new(), Vec::<voca_corpus::PhoneSeg>::new());
            let rate = 16_000u32;
            for (i, line) in lines.iter().enumerate() {
                let u = engines.synthesize(&v, voca_corpus::Prosody::default(), line, scratch.path())?;
                anyhow::ensure!(u.audio.sample_rate == rate, "{} speaks at {} Hz", v.id, u.audio.sample_rate);
                let at = samples.len() as f64 / rate as f64;
                if i > 0 {
                    // the pause: silence, labelled as such
                    let gap = (pause * rate as f64).round() as usize;
                    let start = phones.last().map(|p| p.end).unwrap_or(0.0);
                    samples.extend(std::iter::repeat_n(0.0, gap));
                    phones.push(voca_corpus::PhoneSeg { start, end: at + gap as f64 / rate as f64, phone: voca_corpus::Phone::Sil });
                }
                let at = samples.len() as f64 / rate as f64;
                samples.extend_from_slice(&u.audio.samples);
                phones.extend(u.phones.iter().map(|p| voca_corpus::PhoneSeg { start: p.start + at, end: p.end + at, phone: p.phone }));
            }
            if let Some(dir) = out.parent() {
                std::fs::create_dir_all(dir)?;
            }
            corpus::write_wav(&out, &samples, rate)?;
            let ph = out.with_extension("phones.tsv");
            std::fs::write(&ph, voca_corpus::timing::to_tsv(&phones))?;
            println!("{}: {:.2} s, {} phones ({})", out.display(), samples.len() as f64 / rate as f64, phones.len(), ph.display());
        }
        Command::Sentences { dir } => {
            let dir = dir.unwrap_or_else(|| text::sentence_file("en").parent().expect("data folder").to_path_buf());
            std::fs::create_dir_all(&dir)?;
            for code in std::iter::once("en").chain(text::OTHER_LANGUAGES) {
                let path = dir.join(format!("{code}_sentences.txt"));
                let body = text::file_text(code);
                std::fs::write(&path, &body).with_context(|| format!("writing {}", path.display()))?;
                println!("{}: {} sentences", path.display(), body.lines().count());
            }
        }
    }
    Ok(())
}
