//! `voca-train`: trains the VOCA network on a corpus written by `voca-corpus`.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use voca::head::HeadModel;
use voca_corpus::corpus::Split;
use voca_train::data::{Dataset, Targets};
use voca_train::pca::Pca;
use voca_train::train::{TrainConfig, train};

#[derive(Parser)]
#[command(name = "voca-train", about = "Trains the VOCA network on a synthetic corpus and exports it as a model file")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct CorpusArgs {
    /// Corpus folder (with `manifest.json`).
    #[arg(long)]
    corpus: Option<PathBuf>,
    /// Speech encoder: `logmel80`, `whisper-tiny.en`, `whisper:PATH`, `onnx:PATH@FPSxDIM`.
    #[arg(long, default_value = "whisper-tiny.en")]
    encoder: String,
    /// Head file (default: the corpus's head, relative to the working folder).
    #[arg(long)]
    head: Option<PathBuf>,
    /// Use at most this many utterances per split.
    #[arg(long)]
    limit: Option<usize>,
    /// Languages left out of training and validation (held out for the evaluation).
    #[arg(long, value_delimiter = ',', default_value = "pl,nl,ru")]
    exclude_languages: Vec<String>,
}

impl CorpusArgs {
    fn dir(&self) -> anyhow::Result<&PathBuf> {
        self.corpus.as_ref().context("--corpus DIR is required")
    }
}

/// The VOCASET path: the data, the split, the paper's protocol and its deviations
/// (`voca_train::vocaset`; docs/vocaset.md).
#[derive(clap::Args)]
struct VocasetArgs {
    /// Train on a folder in the VOCASET layout (the real VOCASET after
    /// `tools/vocaset_from_pickles.py`, or `voca-corpus export`) with the paper's protocol.
    #[arg(long, conflicts_with = "corpus")]
    vocaset: Option<PathBuf>,
    /// Training budget in epochs (every training pair once; VOCA's code: 100), unless --samples.
    #[arg(long)]
    epochs: Option<f64>,
    /// Training subjects, in one-hot order (default: VOCA's eight; for a synthetic export, the
    /// splits it recorded).
    #[arg(long, value_delimiter = ',')]
    train_subjects: Vec<String>,
    /// Validation subjects (default: VOCA's two).
    #[arg(long, value_delimiter = ',')]
    val_subjects: Vec<String>,
    /// Test subjects (default: VOCA's two).
    #[arg(long, value_delimiter = ',')]
    test_subjects: Vec<String>,
    /// Training sentences, `FIRST-LAST` (default 1-40).
    #[arg(long)]
    train_sentences: Option<String>,
    /// Validation sentences (default 21-40).
    #[arg(long)]
    val_sentences: Option<String>,
    /// Test sentences (default 21-40).
    #[arg(long)]
    test_sentences: Option<String>,
    /// Training frames the decoder's PCA is fitted on (evenly spaced).
    #[arg(long, default_value_t = 20_000)]
    pca_frames: usize,
    /// Export the last weights (as VOCA does) instead of the best by validation.
    #[arg(long)]
    last: bool,
    /// Folder of the cached speech features (default: DIR/features).
    #[arg(long)]
    features: Option<PathBuf>,
    /// Lip-vertex mask of the LVE (default: DIR/regions/lve.txt).
    #[arg(long)]
    lip_mask: Option<PathBuf>,
    /// Upper-face mask of the FDD (default: DIR/regions/fdd.txt).
    #[arg(long)]
    upper_mask: Option<PathBuf>,
}

fn sentence_range(arg: &Option<String>, default: std::ops::RangeInclusive<u32>) -> anyhow::Result<Vec<String>> {
    let Some(a) = arg else { return Ok(voca_train::vocaset::sentences(default)) };
    let (lo, hi) = a.split_once('-').unwrap_or((a, a));
    let (lo, hi): (u32, u32) =
        (lo.trim().parse().context("sentence range FIRST-LAST")?, hi.trim().parse().context("sentence range FIRST-LAST")?);
    anyhow::ensure!(lo <= hi, "sentence range {a}: FIRST after LAST");
    Ok(voca_train::vocaset::sentences(lo..=hi))
}

/// `a,b,c,d,e`: four convolution widths and the first fully connected layer's.
fn parse_widths(s: &str) -> Result<voca::net::Widths, String> {
    let v: Vec<usize> = s.split(',').map(|x| x.trim().parse::<usize>().map_err(|e| format!("`{x}`: {e}"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        &[a, b, c, d, e] if v.iter().all(|&x| x > 0) => Ok(voca::net::Widths { conv: [a, b, c, d], fc1: e }),
        _ => Err(format!("`{s}`: expected five positive widths, e.g. 32,32,64,64,128")),
    }
}

impl VocasetArgs {
    /// The protocol: the set's default with the flags' changes.
    fn protocol(&self, set: &voca_corpus::vocaset::VocaSet) -> anyhow::Result<voca_train::vocaset::Protocol> {
        use voca_train::vocaset::Protocol;
        let changed = !(self.train_subjects.is_empty()
            && self.val_subjects.is_empty()
            && self.test_subjects.is_empty()
            && self.train_sentences.is_none()
            && self.val_sentences.is_none()
            && self.test_sentences.is_none());
        let base = Protocol::default_for(set);
        if !changed {
            return Ok(base);
        }
        let mut lists = Protocol::paper().lists.expect("the paper's lists");
        let pick = |given: &[String], into: &mut Vec<String>| {
            if !given.is_empty() {
                *into = given.to_vec();
            }
        };
        pick(&self.train_subjects, &mut lists.train_subjects);
        pick(&self.val_subjects, &mut lists.val_subjects);
        pick(&self.test_subjects, &mut lists.test_subjects);
        lists.train_sentences = sentence_range(&self.train_sentences, 1..=40)?;
        lists.val_sentences = sentence_range(&self.val_sentences, 21..=40)?;
        lists.test_sentences = sentence_range(&self.test_sentences, 21..=40)?;
        Ok(Protocol { name: "VOCA's protocol with the split given on the command line".into(), lists: Some(lists) })
    }
}

/// Loads a VOCASET-layout folder with the flags' protocol.
fn load_vocaset(dir: &std::path::Path, encoder: &str, v: &VocasetArgs) -> anyhow::Result<voca_train::vocaset::VocaSetData> {
    let t = std::time::Instant::now();
    let set = voca_train::vocaset::VocaSetData::open(dir)?;
    let protocol = v.protocol(&set)?;
    let enc = voca::features::encoder_by_name(encoder)?;
    let data = voca_train::vocaset::VocaSetData::from_set(set, enc.as_ref(), &protocol, v.features.as_deref())?;
    let count = |s: Split| data.seqs.iter().filter(|q| q.split == s).count();
    eprintln!(
        "{}: {} vertices; {} training, {} validation, {} test sequences; conditions {:?}; {}; loaded in {:.1} s",
        dir.display(),
        data.vertex_count(),
        count(Split::Train),
        count(Split::Val),
        count(Split::Test),
        data.train_subjects,
        protocol.name,
        t.elapsed().as_secs_f64()
    );
    Ok(data)
}

/// Evaluates models on a VOCASET-layout split and prints the table; returns it.
fn vocaset_eval(
    models: &[PathBuf],
    data: &voca_train::vocaset::VocaSetData,
    v: &VocasetArgs,
    split: Split,
) -> anyhow::Result<(String, Vec<(String, voca_train::vocaset::VocaSetEval)>)> {
    use voca_train::vocaset::{Masks, evaluate, evaluate_template, table};
    let masks = Masks::load(&data.set, v.lip_mask.as_deref(), v.upper_mask.as_deref())?;
    let mut rows = vec![("template (no motion)".to_string(), evaluate_template(data, split, &masks)?)];
    for m in models {
        let model = voca::net::VocaModel::load(m).with_context(|| format!("loading {}", m.display()))?;
        let e = evaluate(&model, data, split, &masks)?;
        rows.push((m.display().to_string(), e));
    }
    let real = data.set.index.source != "voca-corpus";
    let md = format!(
        "## {split:?} split of {} ({} lip and {} upper-face vertices; a training subject's sequences in its own condition, an unseen subject's in each of the {} training conditions)\n\n{}",
        data.set.dir().display(),
        masks.lips.len(),
        masks.upper.len(),
        data.train_subjects.len(),
        table(&rows, real)
    );
    Ok((md, rows))
}

/// What fitting a layer of the seal's kind (`fit-seal`, `fit-tuck`) reads and writes.
#[derive(clap::Args)]
struct LayerFit {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// A corpus folder (`voca-corpus generate`): its train and validation utterances.
    #[arg(long)]
    corpus: PathBuf,
    /// Head file (the model's topology, with the ARKit shapes its teacher used).
    #[arg(long, default_value = "assets/heads/default.vhead")]
    head: PathBuf,
    /// Training utterances to fit on.
    #[arg(long, default_value_t = 600)]
    utterances: usize,
    /// Detector probability at and below which codes pass unchanged.
    #[arg(long, default_value_t = 0.5)]
    low: f32,
    /// Detector probability at and above which the layer acts fully.
    #[arg(long, default_value_t = 0.85)]
    high: f32,
    /// Where to write the model with its layer (may be the input).
    #[arg(long)]
    out: PathBuf,
    /// Write f16 weights (the live model ships so).
    #[arg(long)]
    f16: bool,
}

impl LayerFit {
    /// The model's weights and the head.
    fn read(&self) -> anyhow::Result<(voca::net::VocaWeights, HeadModel)> {
        let bytes = std::fs::read(&self.model).with_context(|| format!("reading {}", self.model.display()))?;
        let w = voca::net::VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", self.model.display()))?;
        Ok((w, HeadModel::load(&self.head)?))
    }

    /// The weights as a model to run (the codes the layer is fitted on).
    fn network(&self, w: &voca::net::VocaWeights) -> anyhow::Result<voca::net::VocaModel> {
        let plain = w.to_onnx(voca::net::onnx::Precision::F32).map_err(|e| anyhow::anyhow!(e))?;
        Ok(voca::net::VocaModel::from_bytes(&plain, &self.model.display().to_string())?)
    }

    /// The corpus folder's name, for the layer's description.
    fn corpus_name(&self) -> String {
        self.corpus.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    }

    /// Writes the model with its new layer.
    fn write(&self, w: &voca::net::VocaWeights, what: &str) -> anyhow::Result<()> {
        let precision = if self.f16 { voca::net::onnx::Precision::F16 } else { voca::net::onnx::Precision::F32 };
        let onnx = w.to_onnx(precision).map_err(|e| anyhow::anyhow!(e))?;
        std::fs::write(&self.out, onnx).with_context(|| format!("writing {}", self.out.display()))?;
        println!("wrote {} with {what}", self.out.display());
        Ok(())
    }
}

#[derive(Subcommand)]
enum Command {
    /// Trains and exports `OUT/model.onnx` (best by validation, with the ARKit head fitted).
    Train {
        #[command(flatten)]
        corpus: CorpusArgs,
        #[command(flatten)]
        vocaset: VocasetArgs,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Training budget in samples (frames) [corpus: 1 000 000; VOCASET: --epochs].
        #[arg(long)]
        samples: Option<u64>,
        /// Frames per batch [corpus: 64; VOCASET: 128, VOCA's 64 pairs].
        #[arg(long)]
        batch: Option<usize>,
        /// Consecutive frames per sequence (for the velocity term).
        #[arg(long, default_value_t = 2)]
        seq_len: usize,
        /// Adam learning rate.
        #[arg(long, default_value_t = 1e-4)]
        lr: f64,
        /// Decay the learning rate to this by the end of the budget (a cosine; default: constant).
        #[arg(long)]
        lr_final: Option<f64>,
        /// Weight of the velocity term.
        #[arg(long, default_value_t = voca_train::VELOCITY_WEIGHT)]
        velocity_weight: f32,
        /// Validate every this many samples [corpus: 20 000; VOCASET: a twentieth of the budget].
        #[arg(long)]
        val_every: Option<u64>,
        /// At most this many validation sequences.
        #[arg(long, default_value_t = 4096)]
        val_max: usize,
        /// Minutes between checkpoints.
        #[arg(long, default_value_t = 10.0)]
        checkpoint_minutes: f64,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Continue from the checkpoint in OUT (`last.onnx`, `optimizer.bpk`, `state.json`): the
        /// same weights, optimiser state and data order as if the run had not stopped.
        #[arg(long)]
        resume: bool,
        /// Training frames for the least-squares ARKit head.
        #[arg(long, default_value_t = 20_000)]
        arkit_frames: usize,
        /// Keep the PCA components at unit norm (default: scaled by their standard deviations).
        #[arg(long)]
        unit_pca: bool,
        /// Weight of the lip vertices in the loss (the other vertices weigh 1) [corpus: 10; not on
        /// the VOCASET path].
        #[arg(long)]
        lip_weight: Option<f32>,
        /// Train half the sequences on an augmented copy of their audio (noise, reverberation,
        /// telephone band, gain), computed once and cached; 0 turns augmentation off [corpus:
        /// 0.5; not on the VOCASET path].
        #[arg(long)]
        augment: Option<f64>,
        /// Weight of the lip-gap term (the inner-lip gap vector's squared error, counted as
        /// this many vertices).
        #[arg(long, default_value_t = 0.0)]
        gap_weight: f32,
        /// Weight of the closure term (the gap vector's squared error in metres on the frames
        /// where the teacher's lips are sealed, averaged over all frames).
        #[arg(long, default_value_t = 0.0)]
        closure_weight: f32,
        /// Start from this model's weights (fine-tuning) instead of the PCA initialisation.
        #[arg(long)]
        init: Option<PathBuf>,
    },
    /// Runs a model file in tract and its weights in burn on a corpus split (every frame, all
    /// styles) and reports the largest differences of codes, offsets and ARKit weights.
    CheckExport {
        #[command(flatten)]
        corpus: CorpusArgs,
        /// The model file.
        #[arg(long)]
        model: PathBuf,
        /// Split: `train`, `val` or `test`.
        #[arg(long, default_value = "val")]
        split: String,
        /// Decode offsets and ARKit weights on every this many frames (codes on all).
        #[arg(long, default_value_t = 10)]
        every: usize,
    },
    /// Evaluates models against the template and loudness baselines on real speech (with
    /// forced-aligned phones) and on the corpus's held-out voices; prints a markdown report.
    Eval {
        /// Model files (the first is the candidate for noise and style tables).
        #[arg(long, required = true)]
        model: Vec<PathBuf>,
        /// Head file.
        #[arg(long, default_value = "assets/heads/default.vhead")]
        head: PathBuf,
        /// Folder with `clips.tsv` and the phone files of the real recordings.
        #[arg(long, default_value = "eval/real")]
        real: PathBuf,
        /// Corpus whose test split gives the held-out synthetic voices.
        #[arg(long)]
        corpus: Option<PathBuf>,
        /// At most this many held-out synthetic utterances (spread over the split).
        #[arg(long, default_value_t = 120)]
        synthetic: usize,
        /// Also write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Speech encoder of the VOCASET path's features (the models' own).
        #[arg(long, default_value = "whisper-tiny.en")]
        encoder: String,
        /// Split of the VOCASET path: `test` or `val`.
        #[arg(long, default_value = "test")]
        split: String,
        /// The models' faces under an emotion (`happy:1`, a mix `sad:0.5,angry:0.5`); the
        /// baselines stay as they are.
        #[arg(long)]
        emotion: Option<String>,
        #[command(flatten)]
        vocaset: VocasetArgs,
    },
    /// Reports the PCA reconstruction error of the training displacements.
    Pca {
        #[command(flatten)]
        corpus: CorpusArgs,
    },
    /// Scores the viseme and mouth-shape outputs (`voca::visemes`, what `voca rhubarb` writes)
    /// of a model on speech with aligned phones, per class; prints a markdown table.
    Visemes {
        /// The model file.
        #[arg(long, default_value = "assets/models/voca-default.onnx")]
        model: PathBuf,
        /// Head file (the model's topology).
        #[arg(long, default_value = "assets/heads/default.vhead")]
        head: PathBuf,
        /// Folder with `clips.tsv` and the phone files.
        #[arg(long, default_value = "eval/real")]
        real: PathBuf,
        /// Also write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Gives a trained model its jaw-rotation output (for rigs that open the mouth with a bone):
    /// each of the head's shapes that moves the lower teeth is fitted with a rotation about the
    /// jaw joint, and the jaw head is the ARKit head composed with them, the least-squares fit of
    /// the teacher's jaw rotation (see `voca_train::jaw`). Codes, offsets and ARKit weights are
    /// written back unchanged.
    FitJaw {
        /// The model file.
        #[arg(long)]
        model: PathBuf,
        /// Head file (the model's topology, with the ARKit shapes its teacher used).
        #[arg(long, default_value = "assets/heads/default.vhead")]
        head: PathBuf,
        /// Where to write the model with its jaw output (may be the input).
        #[arg(long)]
        out: PathBuf,
    },
    /// Gives a model its emotions (`voca_train::emotion`): per emotion, an articulation map of
    /// the code fitted on the teacher's emotional faces of a corpus's training utterances, and
    /// the face it holds. The network and decoders are untouched.
    FitEmotions {
        /// The model file.
        #[arg(long)]
        model: PathBuf,
        /// A corpus folder (`voca-corpus generate`): the phones of its training utterances.
        #[arg(long)]
        corpus: PathBuf,
        /// Head file (the model's topology, with the ARKit shapes its teacher used).
        #[arg(long, default_value = "assets/heads/default.vhead")]
        head: PathBuf,
        /// Training utterances to fit on.
        #[arg(long, default_value_t = 400)]
        utterances: usize,
        /// Weight of frames where the neutral teacher seals the lips.
        #[arg(long, default_value_t = 20.0)]
        seal_weight: f32,
        /// Where to write the model with its emotions (may be the input).
        #[arg(long)]
        out: PathBuf,
        /// Write f16 weights (the live model ships so).
        #[arg(long)]
        f16: bool,
    },
    /// Gives a model its seal layer (`voca_train::seal`): a detector of sealed lips on the code
    /// and the code change that seals the vertex and ARKit paths, fitted on a corpus's training
    /// utterances heard by the model's network against the teacher's faces. Replaces a seal
    /// layer the model has; the network and decoders are untouched.
    FitSeal {
        #[command(flatten)]
        layer: LayerFit,
        /// How firmly the correction holds the ARKit weights still (0: not at all).
        #[arg(long, default_value_t = 10.0)]
        arkit_stiffness: f64,
        /// The detector reads the frame's features as well as its code.
        #[arg(long)]
        features: bool,
        /// The feature rows the detector reads, as offsets from the frame's own (`-2,0,3`; at
        /// most the model's look-ahead rows after it); implies --features [default: 0].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        feature_rows: Vec<i32>,
        /// Units of a hidden layer in the detector (0: linear), trained beside it on the same
        /// inputs; needs the feature rows.
        #[arg(long, default_value_t = 0)]
        hidden: usize,
    },
    /// Fits a model's labiodental layer on a corpus: at /f v/ the lower lip comes to the upper
    /// incisors (a detector of the teacher's tuck on the codes, and the most likely code change
    /// that brings the lower lip to the incisor edge), after the seal layer.
    FitTuck {
        #[command(flatten)]
        layer: LayerFit,
        /// Distance (mm) from the incisor edge the lower lip is brought to.
        #[arg(long, default_value_t = 1.0)]
        contact_mm: f64,
        /// Leave the ARKit output as the network gives it.
        #[arg(long)]
        no_arkit: bool,
        /// The detector reads the code alone, not the frame's features as well.
        #[arg(long)]
        code_only: bool,
        /// The layer's reach, `FULL,NONE` (mm of lower lip to incisor edge): full strength up
        /// to the first, none from the second.
        #[arg(long, value_delimiter = ',')]
        reach_mm: Vec<f32>,
    },
    /// Delays a model's face by whole frames: its window reads that many rows less ahead, so
    /// each frame gets the code the frame before had (the speech gate and seal layer follow);
    /// look-ahead and latency fall by as much. The network and decoders are untouched.
    Delay {
        /// The model file.
        #[arg(long)]
        model: PathBuf,
        /// Frames (60 fps) to delay by.
        #[arg(long, default_value_t = 1)]
        frames: usize,
        /// Where to write the delayed model (may be the input).
        #[arg(long)]
        out: PathBuf,
        /// Write f16 weights (the live model ships so).
        #[arg(long)]
        f16: bool,
    },
    /// Distils a live model (`voca_train::distil`): the network on frame-local log-mel features
    /// with a window that reads `--ahead` rows after its frame, trained to give the teacher's
    /// codes; the teacher's decoders are copied. Writes `OUT/model.onnx` (no speech gate yet:
    /// run `fit-gate` on it).
    Distil {
        /// The teacher model (the Whisper model).
        #[arg(long, default_value = "assets/models/voca-default.onnx")]
        teacher: PathBuf,
        /// Corpus folders (`voca-corpus generate`); their train and validation splits.
        #[arg(long, required = true, num_args = 1..)]
        corpus: Vec<PathBuf>,
        /// The head the teacher's decoder is for.
        #[arg(long, default_value = "assets/heads/default.vhead")]
        head: PathBuf,
        /// 60 fps rows the window reads after its frame (7 is VOCA's centred window).
        #[arg(long, default_value_t = 4)]
        ahead: usize,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Training budget in samples (frames).
        #[arg(long, default_value_t = 2_000_000)]
        samples: u64,
        /// Frames per batch.
        #[arg(long, default_value_t = 128)]
        batch: usize,
        /// Consecutive frames per sequence (for the velocity term).
        #[arg(long, default_value_t = 4)]
        seq_len: usize,
        /// Learning rate (Adam).
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        /// Decay the learning rate to this by the end of the budget (a cosine; default: constant).
        #[arg(long)]
        lr_final: Option<f64>,
        /// Start from this live model's network instead of fresh weights (its widths, window
        /// and style placement must be the run's).
        #[arg(long)]
        init: Option<PathBuf>,
        /// Velocity term weight.
        #[arg(long, default_value_t = 10.0)]
        velocity_weight: f32,
        /// Extra weight of the inner lips' gap vector.
        #[arg(long, default_value_t = 200.0)]
        gap_weight: f32,
        /// Weight of the lip region's vertices (the others weigh 1).
        #[arg(long, default_value_t = 1.0)]
        lip_weight: f32,
        /// Layer widths: the four convolutions' filters and the first fully connected layer's
        /// units (VOCA's: 32,32,64,64,128).
        #[arg(long, default_value = "32,32,64,64,128", value_parser = parse_widths)]
        widths: voca::net::Widths,
        /// The style enters FC 1 only, not the convolutions as in VOCA: all 8 styles share the
        /// convolutions' work, so the codes of all 8 cost little more than one style's.
        #[arg(long)]
        style_at_fc1: bool,
        /// Share of training sequences read from the augmented audio.
        #[arg(long, default_value_t = 0.5)]
        augment: f64,
        /// Validation every this many samples.
        #[arg(long, default_value_t = 100_000)]
        val_every: u64,
        /// Minutes between checkpoints.
        #[arg(long, default_value_t = 5.0)]
        checkpoint_minutes: f64,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Resumes the run in `OUT`.
        #[arg(long)]
        resume: bool,
    },
    /// Gives a model its speech gate (silence is rest, see `voca_train::gate`): a linear speech
    /// detector on the encoder's features, fitted on a corpus's training utterances between
    /// stretches of silence, noise and tones, and scored on its test utterances.
    FitGate {
        /// The model file.
        #[arg(long)]
        model: PathBuf,
        /// A corpus folder (`voca-corpus generate`): its train and test utterances.
        #[arg(long)]
        corpus: PathBuf,
        /// Clips of non-speech alone added to each split's padded utterances.
        #[arg(long, default_value_t = 140)]
        alone: usize,
        /// Seed of the padding.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Where to write the model with its gate (may be the input).
        #[arg(long)]
        out: PathBuf,
        /// Write f16 weights (half the file; the live model ships so).
        #[arg(long)]
        f16: bool,
    },
    /// Lip-gap range of baked vertices (`[frames, N, 3]` .npy) or of teacher weights
    /// (`[frames, K]` .npy in the head's ARKit order, rendered in zero pose).
    LipGap {
        /// Head file.
        #[arg(long)]
        head: PathBuf,
        /// Manifest whose ARKit names order teacher weights (needed for weights files).
        #[arg(long)]
        corpus: Option<PathBuf>,
        /// The .npy files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

fn lip_gaps(head: &HeadModel, corpus: Option<&PathBuf>, file: &PathBuf) -> anyhow::Result<Vec<f32>> {
    let raw = voca::npy::decode(&std::fs::read(file)?)?;
    let a = raw.to_f32();
    let n = head.vertex_count();
    let shape = a.shape().to_vec();
    match shape.as_slice() {
        [f, v, 3] if *v == n => {
            let a = a.into_shape_with_order((*f, n, 3))?;
            a.outer_iter().map(|fr| Ok(head.lip_gap(&fr.to_owned())?)).collect()
        }
        [f, k] => {
            let dir = corpus.context("teacher weights need --corpus for the ARKit names")?;
            let m = voca_corpus::corpus::Manifest::load(dir)?;
            anyhow::ensure!(m.arkit_names.len() == *k, "{k} weights, the manifest names {}", m.arkit_names.len());
            let idx: Vec<usize> = m
                .arkit_names
                .iter()
                .map(|nm| head.expression.index(nm).with_context(|| format!("no expression {nm}")))
                .collect::<anyhow::Result<_>>()?;
            let mut out = Vec::new();
            for r in 0..*f {
                let mut e = vec![0.0; head.expression.len()];
                for (j, &i) in idx.iter().enumerate() {
                    e[i] = a[[r, j]];
                }
                let v = head.vertices(&voca::head::FaceParams { shape: &[], expression: &e, offsets: None, pose: Default::default() })?;
                out.push(head.lip_gap(&v)?);
            }
            Ok(out)
        }
        s => anyhow::bail!("{}: shape {s:?} is neither [frames, {n}, 3] nor [frames, K]", file.display()),
    }
}

fn load(c: &CorpusArgs, splits: &[Split], augment: &[Split]) -> anyhow::Result<(Dataset, HeadModel, Targets)> {
    let t = std::time::Instant::now();
    let ds = Dataset::load_named_with(c.dir()?, &c.encoder, splits, c.limit, augment, &c.exclude_languages)?;
    let head_path = c.head.clone().unwrap_or_else(|| PathBuf::from(&ds.manifest.head));
    let head = HeadModel::load(&head_path).with_context(|| format!("loading the head {}", head_path.display()))?;
    let targets = Targets::new(&head, &ds.manifest.arkit_names, 0.0)?;
    let frames: usize = ds.clips.iter().map(|c| c.frames() * c.renderings.len()).sum();
    eprintln!(
        "{} utterances, {frames} frames × renderings, {} of {} vertices move; loaded in {:.1} s",
        ds.clips.len(),
        targets.moving.len(),
        targets.vertex_count,
        t.elapsed().as_secs_f64()
    );
    Ok((ds, head, targets))
}

fn eval_command(
    models: &[PathBuf],
    head_path: &std::path::Path,
    real_dir: &std::path::Path,
    corpus: Option<&std::path::Path>,
    synthetic: usize,
    json: Option<&std::path::Path>,
    emotion: Option<voca::emotion::EmotionMix>,
) -> anyhow::Result<()> {
    use voca_train::eval::*;
    // a model's face, under the emotion when one is asked for
    fn felt(f: voca_train::eval::Face<'_>, emotion: Option<voca::emotion::EmotionMix>) -> voca_train::eval::Face<'_> {
        match emotion {
            Some(mix) if !mix.is_neutral() => voca_train::eval::Face::Emotional(Box::new(f), mix),
            _ => f,
        }
    }
    let head = HeadModel::load(head_path).with_context(|| format!("loading {}", head_path.display()))?;
    let (real, missing) = load_real(real_dir)?;
    for m in &missing {
        eprintln!("skipped {m}: audio not installed");
    }
    anyhow::ensure!(!real.is_empty(), "no real recordings found through {}", real_dir.join("clips.tsv").display());
    let (names, synth) = match corpus {
        Some(dir) => {
            let (m, s) = load_synthetic(dir, synthetic)?;
            (m.arkit_names, s)
        }
        None => (Vec::new(), Vec::new()),
    };
    let (scale, scale_from) = if synth.is_empty() {
        (0.5, "fixed: no corpus to fit it on; the baseline's figures vary with it")
    } else {
        (fit_loudness_scale(&names, &synth), "least squares against the teacher's jawOpen")
    };
    let real_s: f32 = real.iter().map(|c| c.audio.duration()).sum();
    let bilabials: usize = real.iter().map(|c| counted_bilabials(&c.phones).count()).sum();
    println!("# Evaluation\n");
    if let Some(mix) = &emotion {
        println!("Models' faces under the emotion `{mix}`.\n");
    }
    println!(
        "Real speech: {} clips, {real_s:.1} s, {bilabials} bilabials of ≥ 30 ms; held-out synthetic: {} utterances; head `{}`; loudness jaw scale {scale:.3} ({scale_from}).\n",
        real.len(),
        synth.len(),
        head.name
    );
    let pipes: Vec<_> =
        models.iter().map(|m| pipeline(m).with_context(|| format!("loading {}", m.display()))).collect::<anyhow::Result<_>>()?;
    let timed = |face: &Face, name: String| -> anyhow::Result<FaceReport> {
        let t = std::time::Instant::now();
        let mut r = evaluate_face(face, &head, &names, &real, &synth)?;
        r.face = name;
        eprintln!("evaluated {} in {:.1} s", r.face, t.elapsed().as_secs_f64());
        Ok(r)
    };
    let mut reports = Vec::new();
    for (m, p) in models.iter().zip(&pipes) {
        let stem = m.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        reports.push(timed(&felt(Face::Model(p), emotion), format!("{stem} ({})", p.model.meta().encoder))?);
    }
    let first = reports[0].face.clone();
    if !pipes[0].model.meta().arkit_names.is_empty() {
        reports.push(timed(&felt(Face::Arkit(&pipes[0]), emotion), format!("{first}, ARKit output"))?);
    }
    let opts = voca::stream::StreamOptions::default();
    let delay = voca::stream::SpeechStream::for_model(opts, &pipes[0].model)?.delay_s();
    reports.push(timed(
        &felt(Face::Streamed(&pipes[0], opts), emotion),
        format!("{first}, streamed ({:.0} ms behind the sound)", delay * 1000.0),
    )?);
    reports.push(evaluate_face(&Face::Loudness { scale }, &head, &names, &real, &synth)?);
    reports.push(evaluate_face(&Face::Template, &head, &names, &real, &synth)?);
    let teacher = (!synth.is_empty()).then(|| evaluate_teacher(&head, &names, &synth)).transpose()?;
    println!("## Real speech (neutral style)\n");
    println!(
        "| face | closure hit rate | sealed ≤ 1 mm | seal p10 / p50 / p90 mm | /f v/ lip at incisors ≤ 2 mm | p10 / p50 / p90 mm | openness r | lag | width r | lag |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in reports.iter() {
        let s = &r.real;
        println!(
            "| {} | {:.1} % ({}/{}) | {:.1} % ({}/{}) | {:.2} / {:.2} / {:.2} | {:.1} % ({}/{}) | {:.2} / {:.2} / {:.2} | {:.3} | {:+.1} | {:.3} | {:+.1} |",
            r.face,
            100.0 * s.closure_rate,
            s.closures.0,
            s.closures.1,
            100.0 * s.seals.0 as f64 / s.seals.1.max(1) as f64,
            s.seals.0,
            s.seals.1,
            s.seal_mm[0],
            s.seal_mm[1],
            s.seal_mm[2],
            100.0 * s.labiodentals.0 as f64 / s.labiodentals.1.max(1) as f64,
            s.labiodentals.0,
            s.labiodentals.1,
            s.labiodental_mm[0],
            s.labiodental_mm[1],
            s.labiodental_mm[2],
            s.openness_r,
            s.openness_lag,
            s.width_r,
            s.width_lag
        );
    }
    if !synth.is_empty() {
        println!("\n## Held-out synthetic voices (their own styles)\n");
        println!("| face | language | LVE mm² | FDD mm | closure hit rate | openness r | width r |\n|---|---|---|---|---|---|---|");
        for r in reports.iter().chain(teacher.iter()) {
            for (lang, s) in r.synthetic.iter().filter(|(l, _)| r.face != "teacher" || l == "all") {
                println!(
                    "| {} | {lang} ({} renderings) | {:.3} | {:+.4} | {:.1} % | {:.3} | {:.3} |",
                    r.face,
                    s.clips,
                    s.lve_mm2.unwrap_or(f64::NAN),
                    s.fdd_mm.unwrap_or(f64::NAN),
                    100.0 * s.closure_rate,
                    s.openness_r,
                    s.width_r
                );
            }
        }
    }
    let noise = noise_rows(&pipes[0], &head, &real)?;
    println!("\n## Street-like noise ({}, real speech)\n", reports[0].face);
    println!(
        "| noise level | amplitude vs clean | r vs clean | openness r | lowest clip amplitude | lowest clip r |\n|---|---|---|---|---|---|"
    );
    for n in &noise {
        println!(
            "| −{:.0} dB | {:.1} % | {:.3} | {:.3} | {:.1} % ({}) | {:.3} ({}) |",
            n.level_db,
            100.0 * n.amplitude,
            n.r_vs_clean,
            n.openness_r,
            100.0 * n.worst_amplitude.0,
            n.worst_amplitude.1,
            n.worst_r.0,
            n.worst_r.1
        );
    }
    let (per, (lo, hi, mix)) = style_range(&pipes[0], &head, &real)?;
    let names_s = &pipes[0].model.meta().styles;
    println!("\n## Styles ({}, mean lip gap on real speech)\n", reports[0].face);
    println!("| style | mean lip gap mm |\n|---|---|");
    for (k, g) in per.iter().enumerate() {
        println!("| {} | {g:.2} |", names_s.get(k).map(String::as_str).unwrap_or("?"));
    }
    let ratio = per[hi] / per[lo].max(1e-9);
    println!(
        "| 50/50 mix of {} and {} | {mix:.2} |\n\nWidest / narrowest: {ratio:.2}×; the mix lies {} its parts.",
        names_s.get(lo).map(String::as_str).unwrap_or("?"),
        names_s.get(hi).map(String::as_str).unwrap_or("?"),
        if (per[lo]..=per[hi]).contains(&mix) { "between" } else { "OUTSIDE" }
    );
    println!("\n## Per real clip ({})\n", reports[0].face);
    println!(
        "| clip | closures | narrowest gap / p95 at each bilabial (hit ≤ 0.25) | openness r | lag | width r | lag |\n|---|---|---|---|---|---|---|"
    );
    for c in &reports[0].real_clips {
        let shares: Vec<String> = c.bilabial_shares.iter().map(|s| format!("{s:.2}")).collect();
        println!(
            "| {} | {}/{} | {} | {:.3} | {:+} | {:.3} | {:+} |",
            c.name,
            c.closures_hit,
            c.closures,
            if shares.is_empty() { "—".to_string() } else { shares.join(" ") },
            c.openness_r,
            c.openness_lag,
            c.width_r,
            c.width_lag
        );
    }
    if let Some(path) = json {
        #[derive(serde::Serialize)]
        struct All<'a> {
            faces: &'a [FaceReport],
            noise: &'a [NoiseRow],
            styles_mean_gap_mm: &'a [f64],
            mix: (usize, usize, f64),
            loudness_scale: f32,
        }
        let all = All { faces: &reports, noise: &noise, styles_mean_gap_mm: &per, mix: (lo, hi, mix), loudness_scale: scale };
        std::fs::write(path, serde_json::to_string_pretty(&all)?)?;
    }
    Ok(())
}

fn print_run(curve: &[(u64, f64, Option<f64>)], st: &voca_train::train::TrainState, model: &std::path::Path) {
    for (s, tl, vl) in curve {
        println!("{s:>10} samples  train {tl:.4e}  val {}", vl.map(|v| format!("{v:.4e}")).unwrap_or("-".into()));
    }
    println!(
        "{} samples in {:.1} s ({:.2} s per 1000); best val {} at {} samples; model {}",
        st.samples,
        st.seconds,
        1000.0 * st.seconds / st.samples.max(1) as f64,
        st.best_val.map(|v| format!("{v:.4e}")).unwrap_or("-".into()),
        st.best_samples,
        model.display()
    );
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Train {
            corpus,
            vocaset,
            out,
            samples,
            batch,
            seq_len,
            lr,
            lr_final,
            velocity_weight,
            val_every,
            val_max,
            checkpoint_minutes,
            seed,
            resume,
            arkit_frames,
            unit_pca,
            lip_weight,
            augment,
            gap_weight,
            closure_weight,
            init,
        } => {
            let mut cfg = TrainConfig {
                batch: batch.unwrap_or(64),
                seq_len,
                lr,
                lr_final,
                samples: samples.unwrap_or(1_000_000),
                val_every: val_every.unwrap_or(20_000),
                val_max_sequences: val_max,
                velocity_weight,
                seed,
                checkpoint_every: Duration::from_secs_f64(checkpoint_minutes * 60.0),
                out,
                resume,
                arkit_frames,
                whiten: !unit_pca,
                progress: true,
                lip_weight: lip_weight.unwrap_or(10.0),
                augment_prob: augment.unwrap_or(0.5),
                gap_weight,
                closure_weight,
                init,
            };
            if let Some(dir) = &vocaset.vocaset {
                anyhow::ensure!(
                    lip_weight.is_none() && augment.is_none() && gap_weight == 0.0 && closure_weight == 0.0,
                    "--lip-weight, --augment, --gap-weight and --closure-weight belong to the corpus path; the VOCASET path trains VOCA's loss"
                );
                let data = load_vocaset(dir, &corpus.encoder, &vocaset)?;
                cfg.lip_weight = 1.0;
                cfg.augment_prob = 0.0;
                cfg.batch = batch.unwrap_or(voca_train::vocaset::PAPER_BATCH);
                cfg.samples = samples.unwrap_or_else(|| {
                    voca_train::vocaset::epoch_samples(&data, seq_len, vocaset.epochs.unwrap_or(voca_train::vocaset::PAPER_EPOCHS))
                });
                cfg.val_every = val_every.unwrap_or((cfg.samples / 20).max(1));
                let vcfg = voca_train::vocaset::VocaSetConfig { pca_frames: vocaset.pca_frames, last: vocaset.last };
                let report = voca_train::vocaset::train(&data, &cfg, &vcfg)?;
                print_run(&report.outcome.curve, &report.outcome.state, &report.model);
                let (md, rows) = vocaset_eval(std::slice::from_ref(&report.model), &data, &vocaset, Split::Test)?;
                println!("\n{md}");
                std::fs::write(cfg.out.join("eval.md"), &md)?;
                std::fs::write(cfg.out.join("eval.json"), serde_json::to_string_pretty(&rows)? + "\n")?;
                return Ok(());
            }
            anyhow::ensure!(vocaset.epochs.is_none(), "--epochs belongs to the VOCASET path; give --samples");
            let aug: &[Split] = if cfg.augment_prob > 0.0 { &[Split::Train] } else { &[] };
            let (ds, head, targets) = load(&corpus, &[Split::Train, Split::Val], aug)?;
            let report = train(&ds, &head, &targets, &cfg)?;
            print_run(&report.curve, &report.state, &report.model);
        }
        Command::CheckExport { corpus, model, split, every } => {
            let split = match split.as_str() {
                "train" => Split::Train,
                "val" => Split::Val,
                "test" => Split::Test,
                other => anyhow::bail!("unknown split `{other}` (train, val or test)"),
            };
            let (ds, _head, _targets) = load(&corpus, &[split], &[])?;
            let t = std::time::Instant::now();
            let c = voca_train::train::check_export(&model, &ds, every)?;
            println!(
                "{}: tract vs burn on {} {split:?} clips, {} frames × 8 styles ({:.1} s): codes {:.2e}, offsets {:.2e} m, ARKit {:.2e} (offsets and ARKit on every {}th frame); {}",
                model.display(),
                c.clips,
                c.frames,
                t.elapsed().as_secs_f64(),
                c.codes,
                c.offsets,
                c.arkit,
                c.every,
                if c.worst() <= 1e-4 { "within 1e-4" } else { "NOT within 1e-4" }
            );
        }
        Command::Eval { model, head, real, corpus, synthetic, json, encoder, split, emotion, vocaset } => match &vocaset.vocaset {
            Some(dir) => {
                let split = match split.as_str() {
                    "test" => Split::Test,
                    "val" => Split::Val,
                    other => anyhow::bail!("unknown split `{other}` (test or val)"),
                };
                let data = load_vocaset(dir, &encoder, &vocaset)?;
                let (md, rows) = vocaset_eval(&model, &data, &vocaset, split)?;
                println!("{md}");
                if let Some(j) = json {
                    std::fs::write(&j, serde_json::to_string_pretty(&rows)? + "\n").with_context(|| format!("writing {}", j.display()))?;
                }
            }
            None => {
                let emotion = emotion
                    .as_deref()
                    .map(str::parse)
                    .transpose()
                    .map_err(|e: voca::emotion::EmotionError| anyhow::anyhow!("--emotion: {e}"))?;
                eval_command(&model, &head, &real, corpus.as_deref(), synthetic, json.as_deref(), emotion)?
            }
        },
        Command::Pca { corpus } => {
            let (ds, _head, targets) = load(&corpus, &[Split::Train, Split::Val], &[])?;
            let w = ds.weight_rows(Split::Train);
            let pca = Pca::fit(&w, &targets.basis, voca::CODE_DIM);
            let d = targets.render(&w);
            let dv = targets.render(&ds.weight_rows(Split::Val));
            println!("{} training frames, {} components", w.nrows(), pca.components.ncols());
            for c in [0, 1, 2, 5, 10, 20, 30, 40, 50] {
                let c = c.min(pca.components.ncols());
                let val = if dv.nrows() > 0 { format!("{:.5}", pca.relative_error(&dv, c)) } else { "-".into() };
                println!("{c:>3} components: relative error train {:.5}  val {val}", pca.relative_error(&d, c));
            }
        }
        Command::Visemes { model, head, real, json } => {
            let head = HeadModel::load(&head).with_context(|| format!("loading {}", head.display()))?;
            let (clips, missing) = voca_train::eval::load_real(&real)?;
            for m in &missing {
                eprintln!("skipped {m}: audio not installed");
            }
            anyhow::ensure!(!clips.is_empty(), "no recordings found through {}", real.join("clips.tsv").display());
            let p = voca_train::eval::pipeline(&model).with_context(|| format!("loading {}", model.display()))?;
            let r = voca_train::visemes::evaluate(&p, &head, &clips, &voca::visemes::MouthRules::default())?;
            let secs: f32 = clips.iter().map(|c| c.audio.duration()).sum();
            println!("# Visemes of `{}` on {} clips ({secs:.1} s)\n", model.display(), clips.len());
            print!("{}", voca_train::visemes::markdown(&r));
            if let Some(j) = json {
                std::fs::write(&j, serde_json::to_string_pretty(&r)?).with_context(|| format!("writing {}", j.display()))?;
            }
        }
        Command::FitEmotions { model, corpus, head, utterances, seal_weight, out, f16 } => {
            let bytes = std::fs::read(&model).with_context(|| format!("reading {}", model.display()))?;
            let mut w = voca::net::VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
            let head = HeadModel::load(&head)?;
            let t0 = std::time::Instant::now();
            let opts = voca_train::emotion::FitOptions { utterances, seal_weight, ..Default::default() };
            let net = voca::net::VocaModel::from_bytes(&bytes, &model.display().to_string())?;
            let fit = voca_train::emotion::fit(&w, &net, &head, &corpus, &opts)?;
            println!("{} frames of teacher speech, fitted in {:.0} s", fit.frames, t0.elapsed().as_secs_f64());
            println!(
                "emotion     map error   gap at the teacher's seals (mm): teacher / network neutral / network emotional   at open frames"
            );
            for r in &fit.reports {
                println!(
                    "{:<10} {:>9.3}   {:>6.2} / {:>5.2} / {:>5.2}   {:>6.2} / {:>5.2} / {:>5.2}",
                    r.emotion.name(),
                    r.relative_error,
                    r.sealed_gap_mm[0],
                    r.sealed_gap_mm[1],
                    r.sealed_gap_mm[2],
                    r.open_gap_mm[0],
                    r.open_gap_mm[1],
                    r.open_gap_mm[2]
                );
            }
            let name = corpus.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let mut layer = fit.layer;
            layer.description = format!(
                "fitted by voca-train fit-emotions on the teacher's emotions over {} frames of corpus {name} (seal weight {seal_weight})",
                fit.frames
            );
            w.emotions = Some(layer);
            let precision = if f16 { voca::net::onnx::Precision::F16 } else { voca::net::onnx::Precision::F32 };
            let onnx = w.to_onnx(precision).map_err(|e| anyhow::anyhow!(e))?;
            std::fs::write(&out, onnx).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {} with {} emotions", out.display(), voca::emotion::NUM_EMOTIONS);
        }
        Command::FitSeal { layer: args, arkit_stiffness, features, feature_rows, hidden } => {
            let features = features || !feature_rows.is_empty();
            let (mut w, head) = args.read()?;
            w.seal = None;
            if w.tuck.take().is_some() {
                println!("the labiodental layer was fitted on the old seal's codes: left out (fit it again with fit-tuck)");
            }
            let t0 = std::time::Instant::now();
            let (utterances, low, high) = (args.utterances, args.low, args.high);
            let opts = voca_train::seal::SealOptions {
                utterances,
                low,
                high,
                arkit_stiffness,
                features,
                feature_rows,
                hidden_units: hidden,
                ..Default::default()
            };
            let net = args.network(&w)?;
            let fit = voca_train::seal::fit(&w, &net, &head, &args.corpus, &opts)?;
            println!("fitted in {:.0} s", t0.elapsed().as_secs_f64());
            for (what, r) in [("train", &fit.train), ("held out", &fit.held_out)] {
                println!(
                    "{what}: {} frames; teacher sealed {}: sealed fully {:.1} %, touched {:.1} %; gap {:.2} → {:.2} mm (ARKit {:.2} → {:.2}), \
                     widest along the seam {:.2} → {:.2} mm (teacher {:.2}); teacher open {}: touched {:.1} %",
                    r.frames,
                    r.sealed,
                    100.0 * r.sealed_full as f64 / r.sealed.max(1) as f64,
                    100.0 * r.sealed_touched as f64 / r.sealed.max(1) as f64,
                    r.sealed_gap_mm[0],
                    r.sealed_gap_mm[1],
                    r.sealed_arkit_gap_mm[0],
                    r.sealed_arkit_gap_mm[1],
                    r.sealed_seam_mm[0],
                    r.sealed_seam_mm[1],
                    r.teacher_seam_mm,
                    r.open,
                    100.0 * r.open_touched as f64 / r.open.max(1) as f64
                );
            }
            let name = args.corpus_name();
            let mut layer = fit.layer;
            let h = &fit.held_out;
            layer.description = format!(
                "fitted by voca-train fit-seal on {} frames of corpus {name}; held out: {:.1} % of the teacher's sealed frames sealed, \
                 {:.1} % of its open frames touched",
                fit.train.frames,
                100.0 * h.sealed_full as f64 / h.sealed.max(1) as f64,
                100.0 * h.open_touched as f64 / h.open.max(1) as f64
            );
            w.seal = Some(layer);
            args.write(&w, "a seal layer")?;
        }
        Command::FitTuck { layer: args, contact_mm, no_arkit, code_only, reach_mm } => {
            let (mut w, head) = args.read()?;
            w.tuck = None;
            let t0 = std::time::Instant::now();
            let reach_mm = match reach_mm[..] {
                [] => None,
                [a, b] => Some([a, b]),
                _ => anyhow::bail!("--reach-mm takes two distances, FULL,NONE"),
            };
            let opts = voca_train::tuck::TuckOptions {
                utterances: args.utterances,
                low: args.low,
                high: args.high,
                contact_mm,
                arkit: !no_arkit,
                features: !code_only,
                reach_mm,
                ..Default::default()
            };
            let net = args.network(&w)?;
            let fit = voca_train::tuck::fit(&w, &net, &head, &args.corpus, &opts)?;
            println!("fitted in {:.0} s", t0.elapsed().as_secs_f64());
            for (what, r) in [("train", &fit.train), ("held out", &fit.held_out)] {
                println!(
                    "{what}: {} frames; teacher tucked {}: tucked fully {:.1} %, touched {:.1} %; lower lip to incisor edge {:.2} → {:.2} mm \
                     (ARKit {:.2} → {:.2}), inner lips {:.2} → {:.2} mm (teacher {:.2}); other frames {}: touched {:.1} %",
                    r.frames,
                    r.tucked,
                    100.0 * r.tucked_full as f64 / r.tucked.max(1) as f64,
                    100.0 * r.tucked_touched as f64 / r.tucked.max(1) as f64,
                    r.tucked_mm[0],
                    r.tucked_mm[1],
                    r.tucked_arkit_mm[0],
                    r.tucked_arkit_mm[1],
                    r.tucked_lip_gap_mm[0],
                    r.tucked_lip_gap_mm[1],
                    r.tucked_lip_gap_mm[2],
                    r.other,
                    100.0 * r.other_touched as f64 / r.other.max(1) as f64
                );
            }
            let name = args.corpus_name();
            let mut layer = fit.layer;
            let h = &fit.held_out;
            layer.description = format!(
                "fitted by voca-train fit-tuck on {} frames of corpus {name} (detector on the code{}; contact at {contact_mm} mm{}); held \
                 out: at the teacher's tucked frames the lower lip {:.2} → {:.2} mm from the upper incisor edge ({:.1} % touched, {:.1} % \
                 fully), {:.1} % of its other frames touched",
                fit.train.frames,
                if code_only { "" } else { " and the frame's features" },
                reach_mm.map(|[a, b]| format!(", reach {a}–{b} mm")).unwrap_or_default(),
                h.tucked_mm[0],
                h.tucked_mm[1],
                100.0 * h.tucked_touched as f64 / h.tucked.max(1) as f64,
                100.0 * h.tucked_full as f64 / h.tucked.max(1) as f64,
                100.0 * h.other_touched as f64 / h.other.max(1) as f64
            );
            w.tuck = Some(layer);
            args.write(&w, "a labiodental layer")?;
        }
        Command::Delay { model, frames, out, f16 } => {
            let bytes = std::fs::read(&model).with_context(|| format!("reading {}", model.display()))?;
            let mut w = voca::net::VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
            let ahead = w.meta.window_ahead;
            anyhow::ensure!(frames <= ahead, "{}: its window reads {ahead} rows ahead, it cannot be delayed by {frames}", model.display());
            w.meta.window_ahead = ahead - frames;
            let precision = if f16 { voca::net::onnx::Precision::F16 } else { voca::net::onnx::Precision::F32 };
            let onnx = w.to_onnx(precision).map_err(|e| anyhow::anyhow!(e))?;
            std::fs::write(&out, onnx).with_context(|| format!("writing {}", out.display()))?;
            println!(
                "wrote {}: its window reads {} rows ahead (was {ahead}), the face {frames} frame{} later",
                out.display(),
                ahead - frames,
                if frames == 1 { "" } else { "s" }
            );
        }
        Command::FitJaw { model, head, out } => {
            let bytes = std::fs::read(&model).with_context(|| format!("reading {}", model.display()))?;
            let mut w = voca::net::VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
            let head = HeadModel::load(&head)?;
            let shapes = voca_train::jaw::fill_jaw_head(&mut w, &head)?;
            for s in &shapes {
                let [x, y, z] = s.rotation;
                println!(
                    "{:<12} {:>6.2}° about ({:+.3} {:+.3} {:+.3}); lower teeth moved {:.2} mm RMS, fitted to {:.3} mm RMS ({:.0} % explained){}",
                    s.name,
                    glam::Vec3::from(s.rotation).length().to_degrees(),
                    x / glam::Vec3::from(s.rotation).length(),
                    y / glam::Vec3::from(s.rotation).length(),
                    z / glam::Vec3::from(s.rotation).length(),
                    s.displacement_rms * 1e3,
                    s.residual_rms * 1e3,
                    100.0 * s.explained(),
                    if s.is_jaw() { "" } else { "; left out" }
                );
            }
            let onnx = w.to_onnx(voca::net::onnx::Precision::F32).map_err(|e| anyhow::anyhow!(e))?;
            std::fs::write(&out, onnx).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {} with a jaw output", out.display());
        }
        Command::Distil {
            teacher,
            corpus,
            head,
            ahead,
            out,
            samples,
            batch,
            seq_len,
            lr,
            lr_final,
            init,
            velocity_weight,
            gap_weight,
            lip_weight,
            widths,
            style_at_fc1,
            augment,
            val_every,
            checkpoint_minutes,
            seed,
            resume,
        } => {
            let cfg = TrainConfig {
                batch,
                seq_len,
                lr,
                lr_final,
                samples,
                val_every,
                val_max_sequences: 4000,
                velocity_weight,
                seed,
                checkpoint_every: std::time::Duration::from_secs_f64(checkpoint_minutes.max(0.1) * 60.0),
                out: out.clone(),
                resume,
                augment_prob: augment,
                progress: true,
                init,
                ..TrainConfig::default()
            };
            let dc = voca_train::distil::DistilConfig {
                teacher,
                corpora: corpus,
                head,
                ahead,
                gap_weight,
                lip_weight,
                widths,
                style_in_convs: !style_at_fc1,
            };
            voca_train::distil::distil(&dc, &cfg)?;
            println!("wrote {}", out.join("model.onnx").display());
        }
        Command::FitGate { model, corpus, alone, seed, out, f16 } => {
            use voca_train::gate;
            let bytes = std::fs::read(&model).with_context(|| format!("reading {}", model.display()))?;
            let mut w = voca::net::VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
            let encoder = voca::features::encoder_by_name(&w.meta.encoder)?;
            let t0 = std::time::Instant::now();
            let train = gate::clips(&corpus, Split::Train, alone, seed)?;
            let test = gate::clips(&corpus, Split::Test, alone / 2, seed + 1)?;
            let (train_f, test_f) = (gate::features(encoder.as_ref(), &train)?, gate::features(encoder.as_ref(), &test)?);
            eprintln!("{} training and {} test clips encoded in {:.0} s", train.len(), test.len(), t0.elapsed().as_secs_f64());
            let name = corpus.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let mut g = gate::fit_gate(&w, &train_f, &train, "")?;
            let ahead = w.meta.window_ahead;
            let (a, b) = (gate::score(&g, &train_f, &train, ahead), gate::score(&g, &test_f, &test, ahead));
            let line = |what: &str, s: &gate::GateScore| {
                format!(
                    "{what}: speech frames kept {:.1} % of {}, non-speech frames at rest {:.1} % of {}",
                    100.0 * s.speech_kept,
                    s.speech,
                    100.0 * s.rest,
                    s.nonspeech
                )
            };
            println!("{}\n{}", line("training clips", &a), line("test clips (unseen voices)", &b));
            let mut offsets = vec![0.0; w.decoder.out_features];
            w.decoder.apply(&g.rest, &mut offsets);
            let worst = offsets.chunks(3).map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).fold(0.0f32, f32::max);
            println!("rest code: the largest vertex offset it decodes to is {:.3} mm", worst * 1e3);
            g.description = format!(
                "fitted on corpus {name} ({} training utterances between silence, noise and tones, {} non-speech clips); test: speech kept {:.1} %, non-speech at rest {:.1} %",
                train.len() - alone,
                alone,
                100.0 * b.speech_kept,
                100.0 * b.rest
            );
            w.gate = Some(g);
            let precision = if f16 { voca::net::onnx::Precision::F16 } else { voca::net::onnx::Precision::F32 };
            let onnx = w.to_onnx(precision).map_err(|e| anyhow::anyhow!(e))?;
            std::fs::write(&out, onnx).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {} with a speech gate", out.display());
        }
        Command::LipGap { head, corpus, files } => {
            let head = HeadModel::load(&head)?;
            for f in &files {
                let g = lip_gaps(&head, corpus.as_ref(), f)?;
                let (lo, hi) = g.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
                let mean = g.iter().sum::<f32>() / g.len().max(1) as f32;
                println!("{}: {} frames, lip gap {:.2}–{:.2} mm (mean {:.2} mm)", f.display(), g.len(), lo * 1e3, hi * 1e3, mean * 1e3);
            }
        }
    }
    Ok(())
}
