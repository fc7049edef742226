//! `voca`: bake voice lines into face motion, and inspect models and heads.
#![deny(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ParallelProgressIterator, ProgressBar, ProgressStyle};
use rayon::prelude::*;
use voca::audio::{AudioClip, AudioOptions};
use voca::export::glb::{GlbOptions, MorphTargets, clip_glb};
use voca::export::{BakeSettings, check_topology, clip_json, clip_vertices, vertices_npy, write_file};
use voca::features::encoder_by_name;
use voca::head::HeadModel;
use voca::net::{StyleMix, VocaModel};
use voca::pipeline::Pipeline;
use voca::prosody::{ProsodyConfig, analyse};
use voca::stream::{StreamOptions, StreamStats, stream_clip};

mod whisper_cmd;

/// `println!` for the command's output: a closed pipe (`voca info x --json | head`) ends the
/// command quietly with success, as a reader that has seen enough expects.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($arg)*) {
            $crate::output_failed(e);
        }
    }};
}
pub(crate) use outln;

/// Ends the command after standard output failed: quietly on a closed pipe, else with the error.
pub(crate) fn output_failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("error: writing to standard output: {e}");
    std::process::exit(1);
}

/// An error and its causes, each reason said once: a cause whose text the message already
/// holds (an I/O error a reader quoted) is not repeated.
fn describe(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

/// The shipped default model, encoder and head, built into the binary (the default
/// `embedded-assets` feature, from the `voca-assets` crate), so `voca bake line.wav -o line.glb`
/// works from any folder.
#[cfg(feature = "embedded-assets")]
mod embedded {
    pub use voca_assets::{HEAD, LIVE_MODEL, MODEL, whisper_tiny_en};
}

/// The built-in models by name: `default` (the Whisper model) and `live` (the low-latency
/// model for live speech, `docs/model.md`).
const MODEL_NAMES: [&str; 2] = ["default", "live"];

/// The model: `--model`, else `$VOCA_MODEL`, else the built-in default; and its name for messages.
/// A value that is one of [`MODEL_NAMES`] and no file picks a built-in model.
fn load_model(flag: Option<&Path>) -> Result<(VocaModel, String)> {
    if let Some(path) = flag.map(Path::to_path_buf).or_else(|| std::env::var_os("VOCA_MODEL").map(PathBuf::from)) {
        if let Some(name) = path.to_str().filter(|n| MODEL_NAMES.contains(n) && !path.exists()) {
            return builtin_model(name);
        }
        return Ok((VocaModel::load(&path)?, path.display().to_string()));
    }
    builtin_model("default")
}

/// A built-in model by name.
fn builtin_model(name: &str) -> Result<(VocaModel, String)> {
    #[cfg(feature = "embedded-assets")]
    {
        let (bytes, shown) = if name == "live" {
            (embedded::LIVE_MODEL, "the built-in live model")
        } else {
            (embedded::MODEL, "the built-in default model")
        };
        Ok((VocaModel::from_bytes(bytes, shown)?, shown.to_string()))
    }
    #[cfg(not(feature = "embedded-assets"))]
    bail!("no built-in `{name}` model: pass --model PATH or set VOCA_MODEL (this voca was built without the embedded-assets feature)")
}

/// The head: `--head`, else `$VOCA_HEAD`, else the built-in default head.
fn load_head(flag: Option<&Path>) -> Result<HeadModel> {
    if let Some(path) = flag.map(Path::to_path_buf).or_else(|| std::env::var_os("VOCA_HEAD").map(PathBuf::from)) {
        return Ok(HeadModel::load(&path)?);
    }
    #[cfg(feature = "embedded-assets")]
    {
        Ok(HeadModel::from_bytes(embedded::HEAD, "the built-in default head")?)
    }
    #[cfg(not(feature = "embedded-assets"))]
    bail!("no head: pass --head PATH or set VOCA_HEAD (this voca was built without the embedded-assets feature)")
}

/// The speech encoder called `name`: the built-in Whisper tiny.en encoder unless
/// `$VOCA_WHISPER_ONNX` names another file, else as the core finds it.
fn load_encoder(name: &str) -> Result<Box<dyn voca::features::SpeechEncoder>> {
    #[cfg(feature = "embedded-assets")]
    if name == voca::features::WHISPER_TINY_EN && std::env::var_os("VOCA_WHISPER_ONNX").is_none() {
        let encoder = voca::features::WhisperEncoder::from_bytes(&embedded::whisper_tiny_en(), "the built-in whisper-tiny.en encoder")?;
        return Ok(Box::new(encoder));
    }
    Ok(encoder_by_name(name)?)
}
/// Audio file extensions picked up from folders.
const AUDIO_EXTENSIONS: [&str; 4] = ["wav", "ogg", "mp3", "flac"];

#[derive(Parser)]
#[command(
    name = "voca",
    version,
    about = "Audio-driven 3D face animation (VOCA)",
    after_help = "Exit status: 0 when everything asked for was done (output cut short by a closed pipe \
                  included); 1 when a file could not be read or written, or any voice line of a batch \
                  failed (each failure named on standard error, the other lines still written); 2 for a \
                  usage error."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    /// float32 [frames, N, 3] vertex positions at 60 fps
    Npy,
    /// per frame: time, the 8 style codes, the mixed code, expression weights
    Json,
    /// glTF 2.0 binary: the head with morph targets, a 60 fps `speech` animation and a skin
    Glb,
    /// curve file: the line's weights only (codes, or ARKit weights with --targets arkit), f16
    Vcurve,
    /// Rhubarb Lip Sync's TSV: `start<TAB>shape` per mouth cue (shapes A–F, G, H, X)
    RhubarbTsv,
    /// Rhubarb Lip Sync's JSON: metadata and mouthCues
    RhubarbJson,
    /// Rhubarb Lip Sync's XML: <rhubarbResult>
    RhubarbXml,
    /// Moho switch file (.dat) of Rhubarb's shapes, as Rhubarb writes it
    #[value(alias = "dat", alias = "moho")]
    RhubarbDat,
    /// viseme curves per frame: the 15 OVR visemes, the VRM mouth expressions and blink, Rhubarb's shape
    VisemesJson,
    /// Live Link Face CSV: ARKit-52 weights and head/eye rotations per frame
    #[value(alias = "csv")]
    LiveLinkCsv,
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Npy => "npy",
            Format::Json => "json",
            Format::Glb => "glb",
            Format::Vcurve => "vcurve",
            Format::RhubarbTsv => "tsv",
            Format::RhubarbJson => "json",
            Format::RhubarbXml => "xml",
            Format::RhubarbDat => "dat",
            Format::VisemesJson => "visemes.json",
            Format::LiveLinkCsv => "csv",
        }
    }

    /// The format of an output file's name: `.npy`, `.json`, `.glb`, `.vcurve`, `.tsv`
    /// (Rhubarb), `.xml` (Rhubarb), `.dat` (Moho), `.visemes.json`, `.csv` (Live Link Face).
    fn of_path(path: &Path) -> Option<Format> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        if name.ends_with(".visemes.json") {
            return Some(Format::VisemesJson);
        }
        Some(match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "npy" => Format::Npy,
            "json" => Format::Json,
            "glb" => Format::Glb,
            "vcurve" => Format::Vcurve,
            "tsv" => Format::RhubarbTsv,
            "xml" => Format::RhubarbXml,
            "dat" => Format::RhubarbDat,
            "csv" => Format::LiveLinkCsv,
            _ => return None,
        })
    }
}

/// Options of Rhubarb's formats.
#[derive(Clone, Copy, Debug)]
struct CueOptions {
    extended: voca::visemes::ExtendedShapes,
    dat_frame_rate: u32,
    preston_blair: bool,
}

/// The bytes of a mouth track of `codes` (the model's codes of `audio`, read from `input`).
fn track_bytes(
    format: Format,
    pipeline: &Pipeline,
    head: &HeadModel,
    settings: &BakeSettings,
    codes: &voca::anim::CodeClip,
    audio: &AudioClip,
    input: &Path,
    opts: &CueOptions,
) -> Result<Vec<u8>> {
    use voca::export::tracks::*;
    if format == Format::LiveLinkCsv {
        return Ok(live_link_csv(codes, &pipeline.model, settings)?.into_bytes());
    }
    let track = MouthTrack::new(codes, &pipeline.model, head, settings, Some(audio), &voca::visemes::MouthRules::default())?;
    if format == Format::VisemesJson {
        return Ok(visemes_json(&track)?.into_bytes());
    }
    let cues = track.cues(opts.extended);
    let sound = std::path::absolute(input).unwrap_or_else(|_| input.to_path_buf()).display().to_string();
    Ok(match format {
        Format::RhubarbTsv => rhubarb_tsv(&cues, track.duration),
        Format::RhubarbJson => rhubarb_json(&cues, track.duration, &sound),
        Format::RhubarbXml => rhubarb_xml(&cues, track.duration, &sound),
        _ => moho_dat(&cues, track.duration, opts.dat_frame_rate, opts.preston_blair)?,
    }
    .into_bytes())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Targets {
    /// the model's 50 decoder columns `voca_code_00`…, animated by the mixed code (exact)
    Code,
    /// the head's ARKit-named expression shapes, animated by the model's ARKit weights
    Arkit,
}

#[derive(Subcommand)]
enum Command {
    /// Bake voice lines (files, folders or globs) into face motion.
    Bake {
        /// Audio files, folders (searched recursively for wav/ogg/mp3/flac) or glob patterns.
        #[arg(required = true)]
        inputs: Vec<String>,
        /// Output file (one input; format by extension: .npy, .json, .glb, .vcurve, .tsv, .xml,
        /// .dat, .visemes.json, .csv; --format overrides it) or folder (several inputs).
        #[arg(short, long)]
        output: PathBuf,
        /// Model file (.onnx) or a built-in model's name (`default`, `live`: low latency for live
        /// speech); default: $VOCA_MODEL, else the built-in default model.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Head file; default: $VOCA_HEAD, else the built-in default head.
        #[arg(long)]
        head: Option<PathBuf>,
        /// One speaking style, 0–7.
        #[arg(long, conflicts_with = "style_mix")]
        style: Option<usize>,
        /// A convex mix of the 8 styles: eight comma-separated non-negative weights.
        #[arg(long, value_delimiter = ',')]
        style_mix: Option<Vec<f32>>,
        /// Emotion held over the line, with an intensity: `happy:0.7`, or a mix
        /// `sad:0.5,angry:0.3` (neutral, happy, sad, angry, surprised, disgusted, afraid, relaxed).
        #[arg(long, value_parser = parse_emotion)]
        emotion: Option<voca::emotion::EmotionMix>,
        /// Speech encoder; default: the one the model names.
        #[arg(long)]
        encoder: Option<String>,
        /// Output format [default: by the output's extension; npy when OUT is a folder].
        #[arg(long, value_enum)]
        format: Option<Format>,
        /// Rhubarb formats: which extended shapes to use, any of G, H, X.
        #[arg(long, default_value = "GHX")]
        extended_shapes: String,
        /// Moho .dat: frames per second, 24–100.
        #[arg(long, default_value_t = 24)]
        dat_frame_rate: u32,
        /// Moho .dat: Preston Blair's phoneme names (MBP, etc, E, AI, O, U, FV, L, rest).
        #[arg(long)]
        dat_use_preston_blair: bool,
        /// Morph targets of .glb and .vcurve output [default: code]; for .npy, `arkit` writes the
        /// vertices as the head's ARKit shapes show the model's ARKit weights (what an ARKit
        /// character shows) instead of the decoder's offsets.
        #[arg(long, value_enum)]
        targets: Option<Targets>,
        /// Code curves (.vcurve) of all 8 styles, so the style can be mixed at run time.
        #[arg(long)]
        all_styles: bool,
        /// Leave the line's stressed syllables out of .glb and .vcurve bakes (by default they
        /// carry them, and a player nods the head and raises the brows on them; finding them
        /// reads the audio's pitch and energy once more).
        #[arg(long)]
        no_prosody: bool,
        /// Longest accepted voice line, seconds.
        #[arg(long, default_value_t = 600.0)]
        max_seconds: f32,
        /// Parallel jobs (default: all cores).
        #[arg(short, long)]
        jobs: Option<usize>,
        /// Bake what a live stream shows (the plugin's `VoiceStream`): the line pushed in chunks
        /// through the core's `SpeechStream`, in any output format; prints the look-ahead, the
        /// latency and the CPU time per second of audio.
        #[arg(long)]
        stream: bool,
        /// With --stream: milliseconds of audio per pushed chunk.
        #[arg(long, default_value_t = 20.0, requires = "stream")]
        chunk_ms: f32,
    },
    /// A drop-in for Rhubarb Lip Sync's command line: the mouth cues (shapes A–F, G, H, X) of one
    /// voice line, from the model, in Rhubarb's formats. The track goes to --output or, without
    /// it, to standard output, and nothing else does.
    Rhubarb(RhubarbArgs),
    /// Convert Whisper's encoder from a CTranslate2 model (directory or model.bin) to ONNX.
    WhisperConvert {
        /// CTranslate2 Whisper model directory or its model.bin.
        ct2: PathBuf,
        /// Output .onnx file.
        #[arg(short, long, default_value = "assets/encoders/whisper-tiny.en.onnx")]
        output: PathBuf,
        /// Store weights as f32 instead of f16.
        #[arg(long)]
        f32: bool,
    },
    /// Check the converted Whisper encoder against reference features (tools/whisper/check.sh).
    WhisperCheck {
        #[command(subcommand)]
        step: WhisperCheckStep,
    },
    /// Describe any file the project reads: a model (.onnx), a head (.vhead, or a FLAME .npz), a bake (.glb), a
    /// curve file (.vcurve), a style preset (.style.ron), a mapping (.arkit.ron, .visemes.ron) or a
    /// voice line (.wav, .ogg, .mp3, .flac); each is read by its own reader, as the plugin reads it.
    Info {
        /// The file.
        path: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum RhubarbFormat {
    /// `start<TAB>shape` lines
    Tsv,
    /// metadata and mouthCues
    Json,
    /// <rhubarbResult>
    Xml,
    /// Moho switch file
    Dat,
}

/// Rhubarb Lip Sync's options, spelt as Rhubarb spells them.
#[derive(clap::Args)]
struct RhubarbArgs {
    /// The voice line (any format and sample rate voca reads).
    audio: PathBuf,
    /// Output format.
    #[arg(short = 'f', long = "exportFormat", value_enum, default_value_t = RhubarbFormat::Tsv)]
    export_format: RhubarbFormat,
    /// Output file [default: standard output].
    #[arg(short = 'o', long = "output")]
    output: Option<PathBuf>,
    /// The extended shapes to use: any of G, H and X, or "" for none.
    #[arg(long = "extendedShapes", default_value = "GHX")]
    extended_shapes: String,
    /// Say nothing on standard error but errors.
    #[arg(short = 'q', long = "quiet")]
    quiet: bool,
    /// Progress and results as JSON lines on standard error.
    #[arg(long = "machineReadable")]
    machine_readable: bool,
    /// The line's text. Accepted for compatibility; the model hears the audio alone, in any
    /// language, so the text changes nothing.
    #[arg(short = 'd', long = "dialogFile")]
    dialog_file: Option<PathBuf>,
    /// Rhubarb's recognizer (pocketSphinx or phonetic). Accepted for compatibility; voca has one.
    #[arg(short = 'r', long = "recognizer")]
    recognizer: Option<String>,
    /// Moho .dat: frames per second, 24–100.
    #[arg(long = "datFrameRate", default_value_t = 24)]
    dat_frame_rate: u32,
    /// Moho .dat: Preston Blair's phoneme names.
    #[arg(long = "datUsePrestonBlair")]
    dat_use_preston_blair: bool,
    /// Model file (.onnx) or a built-in model's name (`default`, `live`); default: $VOCA_MODEL,
    /// else the built-in default model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Head file of the model's topology; default: $VOCA_HEAD, else the built-in default head.
    #[arg(long)]
    head: Option<PathBuf>,
}

#[derive(Subcommand)]
enum WhisperCheckStep {
    /// Cut audio files into encoder chunks (the shipped chunk policy) as chunk_NNN.audio.npy.
    Chunks {
        /// Audio files.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Folder to write the chunks to.
        #[arg(short, long)]
        out: PathBuf,
    },
    /// Compare log-mel and features of every chunk with the reference files next to it.
    Compare {
        /// Folder with chunks and reference files.
        dir: PathBuf,
        /// Converted encoder.
        #[arg(long, default_value = "assets/encoders/whisper-tiny.en.onnx")]
        encoder: PathBuf,
        /// Largest accepted relative error.
        #[arg(long, default_value_t = 1e-3)]
        tolerance: f64,
    },
}

/// Keeps freed memory for reuse instead of returning it to the system at once. A bake allocates
/// and frees arrays of megabytes per file; glibc's allocator maps the largest afresh and trims its
/// heap after them, so that each page of each is a new page fault (in a ten-file batch bake with
/// the live model, system time 0.13 s of 0.6 s; with these settings 0.04 s). Arrays up to 32 MB
/// (the largest threshold glibc takes) come from the heap, which keeps up to 512 MB free.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_memory() {
    // SAFETY: mallopt sets two of the allocator's parameters, which glibc documents as safe to
    // change at any time; it is called once, before any other thread is started.
    #[allow(unsafe_code)]
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}

fn main() -> ExitCode {
    keep_freed_memory();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bake {
            inputs,
            output,
            model,
            head,
            style,
            style_mix,
            emotion,
            encoder,
            format,
            extended_shapes,
            dat_frame_rate,
            dat_use_preston_blair,
            targets,
            all_styles,
            no_prosody,
            max_seconds,
            jobs,
            stream,
            chunk_ms,
        } => {
            let style = match (style, style_mix) {
                (Some(k), _) => StyleMix::one_hot(k).map_err(|e| anyhow!(e)),
                (None, Some(w)) => StyleMix::new(&w).map_err(|e| anyhow!(e)),
                (None, None) => Ok(StyleMix::default()),
            };
            let cue_opts = extended_shapes.parse().map_err(|e: String| anyhow!(e)).and_then(|extended| {
                if !voca::export::tracks::DAT_FRAME_RATES.contains(&dat_frame_rate) {
                    bail!("--dat-frame-rate must be 24 to 100, not {dat_frame_rate}");
                }
                Ok(CueOptions { extended, dat_frame_rate, preston_blair: dat_use_preston_blair })
            });
            style.and_then(|style| {
                let cue_opts = cue_opts?;
                bake(BakeArgs {
                    inputs,
                    output,
                    model,
                    head,
                    style,
                    emotion: emotion.unwrap_or_default(),
                    encoder,
                    format,
                    cue_opts,
                    targets,
                    all_styles,
                    prosody: !no_prosody,
                    opts: AudioOptions { max_seconds, ..Default::default() },
                    jobs,
                    stream: stream.then_some(chunk_ms),
                })
            })
        }
        Command::Info { path, json } => info(&path, json).map(|_| true),
        Command::Rhubarb(args) => return rhubarb(args),
        Command::WhisperConvert { ct2, output, f32 } => whisper_cmd::convert(&ct2, &output, f32).map(|_| true),
        Command::WhisperCheck { step: WhisperCheckStep::Chunks { inputs, out } } => whisper_cmd::write_chunks(&inputs, &out).map(|_| true),
        Command::WhisperCheck { step: WhisperCheckStep::Compare { dir, encoder, tolerance } } => {
            whisper_cmd::compare(&dir, &encoder, tolerance).map(|_| true)
        }
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {}", describe(&e));
            ExitCode::FAILURE
        }
    }
}

fn parse_emotion(s: &str) -> Result<voca::emotion::EmotionMix, String> {
    s.parse().map_err(|e: voca::emotion::EmotionError| e.to_string())
}

struct BakeArgs {
    inputs: Vec<String>,
    output: PathBuf,
    model: Option<PathBuf>,
    head: Option<PathBuf>,
    style: StyleMix,
    emotion: voca::emotion::EmotionMix,
    encoder: Option<String>,
    format: Option<Format>,
    cue_opts: CueOptions,
    targets: Option<Targets>,
    all_styles: bool,
    /// Whether .glb and .vcurve bakes carry the line's accents.
    prosody: bool,
    opts: AudioOptions,
    jobs: Option<usize>,
    /// Stream each line in chunks of this many milliseconds.
    stream: Option<f32>,
}

/// One audio file to bake, with the path of its output relative to the output folder.
struct Job {
    input: PathBuf,
    relative: PathBuf,
}

fn is_audio(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| AUDIO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

fn walk(dir: &Path, base: &Path, out: &mut Vec<Job>) -> Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("reading folder {}", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(&p, base, out)?;
        } else if is_audio(&p) {
            out.push(Job { relative: p.strip_prefix(base).unwrap_or(&p).to_path_buf(), input: p });
        }
    }
    Ok(())
}

/// Expands files, folders and globs; the bool says whether the output is a folder.
fn collect_jobs(inputs: &[String]) -> Result<(Vec<Job>, bool)> {
    let mut jobs = Vec::new();
    let mut many = inputs.len() > 1;
    for arg in inputs {
        let p = PathBuf::from(arg);
        if p.is_dir() {
            many = true;
            walk(&p, &p, &mut jobs)?;
        } else if p.exists() {
            jobs.push(Job { relative: PathBuf::from(p.file_name().unwrap_or_default()), input: p });
        } else if arg.contains(['*', '?', '[']) {
            many = true;
            let mut found: Vec<PathBuf> =
                glob::glob(arg).with_context(|| format!("bad pattern {arg}"))?.filter_map(|r| r.ok()).filter(|p| p.is_file()).collect();
            found.sort();
            jobs.extend(found.into_iter().map(|p| Job { relative: PathBuf::from(p.file_name().unwrap_or_default()), input: p }));
        } else {
            // a missing file is a failure of that line, reported with the others
            jobs.push(Job { relative: PathBuf::from(p.file_name().unwrap_or_default()), input: p });
        }
    }
    if jobs.is_empty() {
        bail!("no audio files found in {}", inputs.join(" "));
    }
    Ok((jobs, many))
}

fn bake(args: BakeArgs) -> Result<bool> {
    let (model, model_name) = load_model(args.model.as_deref())?;
    let head = load_head(args.head.as_deref())?;
    check_topology(&model, &head).map_err(|e| anyhow!(e))?;
    let encoder = load_encoder(args.encoder.as_deref().unwrap_or(&model.meta().encoder))?;
    let pipeline = Pipeline::new(encoder, model)?;
    let (jobs, many) = collect_jobs(&args.inputs)?;
    let single_format = if many {
        std::fs::create_dir_all(&args.output).with_context(|| format!("creating {}", args.output.display()))?;
        args.format.unwrap_or(Format::Npy)
    } else {
        match args.format.or_else(|| Format::of_path(&args.output)) {
            Some(f) => f,
            None => bail!(
                "cannot tell the output format from {}: use .npy, .json, .glb, .vcurve, .tsv, .xml, .dat, .visemes.json \
                 or .csv, or --format",
                args.output.display()
            ),
        }
    };
    let ext = single_format.extension();
    if args.targets.is_some() && !matches!(single_format, Format::Glb | Format::Vcurve | Format::Npy) {
        bail!("--targets applies to .glb, .vcurve and .npy output, not .{ext}");
    }
    if args.all_styles && (single_format != Format::Vcurve || args.targets == Some(Targets::Arkit)) {
        bail!("--all-styles applies to code curves (.vcurve without --targets arkit)");
    }
    let glb = GlbOptions {
        targets: match args.targets {
            Some(Targets::Arkit) => MorphTargets::Arkit,
            Some(Targets::Code) | None => MorphTargets::Code,
        },
        ..Default::default()
    };
    if glb.targets == MorphTargets::Arkit && pipeline.model.meta().arkit_names.is_empty() {
        bail!("--targets arkit needs a model with ARKit expression output; {model_name} has none");
    }
    let settings = BakeSettings { style: args.style, emotion: args.emotion, ..Default::default() };
    settings.emotion_layer(&pipeline.model)?;
    if let Some(ms) = args.stream
        && !(ms.is_finite() && ms > 0.0)
    {
        bail!("--chunk-ms must be a positive number of milliseconds, not {ms}");
    }
    // the formats that carry accents ask for them
    let with_prosody = args.prosody && matches!(single_format, Format::Glb | Format::Vcurve);
    let failures = Mutex::new(Vec::<(PathBuf, String)>::new());
    let streamed = Mutex::new(Vec::<StreamStats>::new());
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} {elapsed_precise} eta {eta} {msg}").expect("valid template"));
    if jobs.len() == 1 {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.jobs.unwrap_or(0)).build()?;
    let run_one = |job: &Job| -> Result<PathBuf> {
        let out = if many { args.output.join(&job.relative).with_extension(ext) } else { args.output.clone() };
        let clip = AudioClip::load(&job.input, &args.opts)?;
        let codes = match args.stream {
            Some(ms) => {
                let chunk = ((ms / 1000.0 * clip.sample_rate as f32).round() as usize).max(1);
                let opts = StreamOptions { prosody: with_prosody, ..Default::default() };
                let (codes, stats) = stream_clip(&pipeline, &clip, chunk, opts)?;
                streamed.lock().expect("no panics hold the lock").push(stats);
                codes
            }
            None => {
                // one style's bake runs the network for that style alone
                let codes = if args.all_styles { pipeline.run(&clip)? } else { pipeline.run_style(&clip, &settings.style)? };
                if with_prosody { codes.with_prosody(analyse(&clip, &ProsodyConfig::default())) } else { codes }
            }
        };
        let bytes = match single_format {
            Format::Npy if glb.targets == MorphTargets::Arkit => {
                vertices_npy(&voca::export::clip_arkit_vertices(&codes, &pipeline.model, &head, &settings)?)
            }
            Format::Npy => vertices_npy(&clip_vertices(&codes, &pipeline.model, &head, &settings)?),
            Format::Json => clip_json(&codes, &pipeline.model, &settings)?.into_bytes(),
            Format::Glb => clip_glb(&codes, &pipeline.model, &head, &settings, &glb)?,
            Format::Vcurve => voca::curves::clip_curves(&codes, &pipeline.model, &settings, glb.targets, args.all_styles)?,
            f => track_bytes(f, &pipeline, &head, &settings, &codes, &clip, &job.input, &args.cue_opts)?,
        };
        write_file(&out, &bytes)?;
        Ok(out)
    };
    pool.install(|| {
        jobs.par_iter().progress_with(bar.clone()).for_each(|job| match run_one(job) {
            Ok(out) => {
                if !many {
                    outln!("{} -> {}", job.input.display(), out.display());
                }
            }
            Err(e) => failures.lock().expect("no panics hold the lock").push((job.input.clone(), describe(&e))),
        })
    });
    bar.finish_and_clear();
    let streamed = streamed.into_inner().expect("no panics hold the lock");
    if let Some(first) = streamed.first() {
        let slowest = streamed.iter().map(StreamStats::latency_s).fold(0.0, f64::max);
        let step = streamed.iter().map(|s| s.slowest_push_s).fold(0.0, f64::max);
        let cpu = streamed.iter().map(|s| s.cpu_per_audio_s).sum::<f64>() / streamed.len() as f64;
        outln!("look-ahead: {:.0} ms", first.lookahead_s * 1000.0);
        outln!(
            "latency: {:.0} ms ({:.0} ms behind the sound, the slowest step {:.0} ms)",
            slowest * 1000.0,
            first.delay_s * 1000.0,
            step * 1000.0
        );
        outln!("CPU per audio second: {:.0} ms", cpu * 1000.0);
    }
    let mut failures = failures.into_inner().expect("no panics hold the lock");
    failures.sort();
    let ok = jobs.len() - failures.len();
    if many {
        outln!("baked {ok} of {} voice lines into {}", jobs.len(), args.output.display());
    }
    if !failures.is_empty() {
        eprintln!("{} failed:", failures.len());
        for (p, e) in &failures {
            // most errors already start with the file's name
            let shown = p.display().to_string();
            if e.starts_with(&shown) { eprintln!("  {e}") } else { eprintln!("  {shown}: {e}") }
        }
    }
    Ok(failures.is_empty())
}

/// A JSON line of `--machineReadable` on standard error, in Rhubarb's event layout.
fn machine_event(kind: &str, file: &Path, extra: serde_json::Value) {
    let mut v = serde_json::json!({"type": kind, "file": file.display().to_string()});
    if let (Some(m), serde_json::Value::Object(e)) = (v.as_object_mut(), extra) {
        m.extend(e);
    }
    eprintln!("{v}");
}

fn rhubarb(args: RhubarbArgs) -> ExitCode {
    let report = |kind: &str, extra: serde_json::Value| {
        if args.machine_readable {
            machine_event(kind, &args.audio, extra);
        }
    };
    report(
        "start",
        serde_json::json!({"log": {"level": "Info", "message": format!("Application startup. Input file: {}", args.audio.display())}}),
    );
    let run = || -> Result<()> {
        let extended = args.extended_shapes.parse().map_err(|e: String| anyhow!("--extendedShapes: {e}"))?;
        if !voca::export::tracks::DAT_FRAME_RATES.contains(&args.dat_frame_rate) {
            bail!("--datFrameRate must be 24 to 100, not {}", args.dat_frame_rate);
        }
        if let Some(d) = &args.dialog_file {
            std::fs::metadata(d).with_context(|| format!("reading the dialog file {}", d.display()))?;
        }
        if let Some(r) = &args.recognizer
            && !matches!(r.as_str(), "pocketSphinx" | "phonetic")
        {
            bail!("--recognizer: `{r}` is not pocketSphinx or phonetic");
        }
        let (model, _) = load_model(args.model.as_deref())?;
        let head = load_head(args.head.as_deref())?;
        check_topology(&model, &head).map_err(|e| anyhow!(e))?;
        let encoder = load_encoder(&model.meta().encoder)?;
        let pipeline = Pipeline::new(encoder, model)?;
        let audio = AudioClip::load(&args.audio, &AudioOptions::default())?;
        report("progress", serde_json::json!({"value": 0.1}));
        if !args.quiet && !args.machine_readable {
            eprintln!("Generating lip sync data for {}.", args.audio.display());
        }
        let codes = pipeline.run_style(&audio, &BakeSettings::default().style)?;
        report("progress", serde_json::json!({"value": 0.9}));
        let format = match args.export_format {
            RhubarbFormat::Tsv => Format::RhubarbTsv,
            RhubarbFormat::Json => Format::RhubarbJson,
            RhubarbFormat::Xml => Format::RhubarbXml,
            RhubarbFormat::Dat => Format::RhubarbDat,
        };
        let opts = CueOptions { extended, dat_frame_rate: args.dat_frame_rate, preston_blair: args.dat_use_preston_blair };
        let bytes = track_bytes(format, &pipeline, &head, &BakeSettings::default(), &codes, &audio, &args.audio, &opts)?;
        match &args.output {
            Some(out) => write_file(out, &bytes)?,
            None => {
                use std::io::Write as _;
                let mut o = std::io::stdout().lock();
                if let Err(e) = o.write_all(&bytes).and_then(|()| o.flush()) {
                    output_failed(e);
                }
            }
        }
        report("progress", serde_json::json!({"value": 1.0}));
        Ok(())
    };
    match run() {
        Ok(()) => {
            report("success", serde_json::json!({"log": {"level": "Info", "message": "Done."}}));
            if !args.quiet && !args.machine_readable {
                eprintln!("Done.");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            let msg = describe(&e);
            report("failure", serde_json::json!({"reason": msg, "log": {"level": "Fatal", "message": msg}}));
            if !args.machine_readable {
                eprintln!("error: {msg}");
            }
            ExitCode::FAILURE
        }
    }
}

/// The kinds of file `voca info` describes, by the end of the file's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum FileKind {
    Model,
    Head,
    Bake,
    Curves,
    StylePreset,
    ArkitMapping,
    Audio,
}

impl FileKind {
    fn of(path: &Path) -> Result<FileKind> {
        let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        let kinds = [
            (".style.ron", FileKind::StylePreset),
            (".arkit.ron", FileKind::ArkitMapping),
            (".visemes.ron", FileKind::ArkitMapping),
            (".onnx", FileKind::Model),
            (".vhead", FileKind::Head),
            // a FLAME model converted by tools/flame_to_npz.py
            (".npz", FileKind::Head),
            (".glb", FileKind::Bake),
            (".vcurve", FileKind::Curves),
        ];
        if let Some(&(_, kind)) = kinds.iter().find(|(end, _)| name.ends_with(end)) {
            return Ok(kind);
        }
        if is_audio(path) {
            return Ok(FileKind::Audio);
        }
        bail!(
            "{}: cannot tell what this file is from its name: voca info reads .onnx, .vhead, .npz (FLAME), .glb, .vcurve, \
             .style.ron, .arkit.ron, .visemes.ron, .wav, .ogg, .mp3 and .flac",
            path.display()
        )
    }
}

fn info(path: &Path, json: bool) -> Result<()> {
    let kind = FileKind::of(path)?;
    let shown = path.display().to_string();
    let read = || std::fs::read(path).with_context(|| format!("reading {shown}"));
    let value = match kind {
        FileKind::Model => model_info(path)?,
        FileKind::Head => head_info(path)?,
        FileKind::Bake | FileKind::Curves => {
            let bytes = read()?;
            let clip = if kind == FileKind::Bake {
                voca::baked::BakedClip::from_glb(&bytes, &shown)?
            } else {
                voca::curves::read_curves(&bytes, &shown)?
            };
            serde_json::json!({
                "kind": if kind == FileKind::Bake { "bake" } else { "curves" },
                "path": shown,
                "targets": format!("{:?}", clip.targets).to_lowercase(),
                "target_names": clip.names,
                "has_targets": clip.has_targets(),
                "vertex_count": if clip.has_targets() { serde_json::json!(clip.vertex_count()) } else { serde_json::Value::Null },
                "frames": clip.frames(),
                "fps": clip.fps,
                "duration_s": clip.duration,
                "style_weights": clip.style_weights,
                "all_styles": clip.styles.is_some(),
                "shape": clip.shape,
                "head": clip.head,
                "decoder": clip.decoder.map(|d| format!("{d:016x}")),
                "accents": clip.accents.len(),
            })
        }
        FileKind::StylePreset => {
            let p = voca::presets::StylePreset::from_ron(&read()?, &shown)?;
            let mix = p.mix()?;
            serde_json::json!({"kind": "style preset", "path": shown, "name": p.name, "weights": p.weights, "mix": mix.weights()})
        }
        FileKind::ArkitMapping => {
            let m = voca::presets::ArkitMapping::from_ron(&read()?, &shown)?;
            let kind = if shown.to_ascii_lowercase().ends_with(".visemes.ron") { "viseme mapping" } else { "arkit mapping" };
            serde_json::json!({"kind": kind, "path": shown, "names": m.names})
        }
        FileKind::Audio => {
            let clip = AudioClip::load(path, &AudioOptions::default())?;
            let peak = clip.samples.iter().fold(0.0f32, |m, s| m.max(s.abs()));
            serde_json::json!({
                "kind": "audio",
                "path": shown,
                "duration_s": clip.duration(),
                "sample_rate": clip.sample_rate,
                "samples": clip.samples.len(),
                "peak": peak,
            })
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print_human(&value, 0);
    }
    Ok(())
}

fn model_info(path: &Path) -> Result<serde_json::Value> {
    let m = VocaModel::load(path)?;
    let meta = m.meta();
    Ok(serde_json::json!({
        "kind": "model",
        "path": path.display().to_string(),
        "inputs": {"features": ["B", voca::WINDOW, 1, meta.feature_dim], "style": ["B", voca::NUM_STYLES]},
        "outputs": {
            "code": ["B", voca::CODE_DIM],
            "offsets": ["B", meta.vertex_count, 3],
            "arkit": if meta.arkit_names.is_empty() { serde_json::Value::Null } else { serde_json::json!(["B", meta.arkit_names.len()]) },
            "jaw": if meta.has_jaw { serde_json::json!(["B", 3]) } else { serde_json::Value::Null },
        },
        "encoder": meta.encoder,
        "feature_dim": meta.feature_dim,
        "feature_fps": meta.feature_fps,
        "vertex_count": meta.vertex_count,
        "styles": meta.styles,
        "arkit_names": meta.arkit_names,
        "head": meta.head,
        "description": meta.description,
        // silence is rest: the speech detector on the codes (`voca.gate` metadata), if any
        "speech_gate": m.gate().map(|g| g.description.clone()),
        "seal_layer": m.seal().map(|s| s.description.clone()),
        "labiodental_layer": m.tuck().map(|s| s.description.clone()),
        // the emotions `--emotion` can set (`voca.emotions` metadata), if any
        "emotions": m.emotions().map(|l| l.kinds().map(|e| e.name()).collect::<Vec<_>>()),
    }))
}

fn head_info(path: &Path) -> Result<serde_json::Value> {
    let h = HeadModel::load(path)?;
    Ok(serde_json::json!({
        "kind": "head",
        "path": path.display().to_string(),
        "name": h.name,
        "vertex_count": h.vertex_count(),
        "original_vertex_count": h.original_vertex_count(),
        "face_count": h.faces.len(),
        "has_uv": h.uvs.is_some(),
        "joints": voca::head::JOINT_NAMES,
        "joint_parents": voca::head::JOINT_PARENTS,
        "shape_components": h.shape.names,
        "expression_shapes": h.expression.names,
        "pose_correctives": h.pose_correctives.is_some(),
        "landmarks": h.landmarks,
        "parts": h.parts.iter().map(|p| serde_json::json!({"name": p.name, "faces": p.face_count})).collect::<Vec<_>>(),
        "materials": h.parts.iter().map(|p| {
            let m = h.material(&p.name);
            serde_json::json!({
                "part": p.name, "base_color": m.base_color, "roughness": m.roughness, "texture": m.texture,
                "alpha_cutoff": m.alpha_cutoff, "double_sided": m.double_sided,
            })
        }).collect::<Vec<_>>(),
        "textures": h.textures.iter().map(|(name, png)| serde_json::json!({"name": name, "bytes": png.len()})).collect::<Vec<_>>(),
        "source": h.source,
        "license": h.license,
    }))
}

fn print_human(v: &serde_json::Value, indent: usize) {
    let pad = "  ".repeat(indent);
    if let serde_json::Value::Object(map) = v {
        for (k, v) in map {
            match v {
                serde_json::Value::Object(_) => {
                    outln!("{pad}{k}:");
                    print_human(v, indent + 1);
                }
                serde_json::Value::Array(a) if a.len() > 8 && a.iter().all(|x| x.is_string()) => {
                    outln!("{pad}{k} ({}): {}", a.len(), a.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join(", "));
                }
                _ => outln!("{pad}{k}: {v}"),
            }
        }
    }
}
