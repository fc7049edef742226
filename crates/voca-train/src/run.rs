//! The training loop shared by every data source (the synthetic corpus, the VOCASET layout):
//! shuffled passes over the training sequences, Adam, validation with best-model selection,
//! checkpoints that resume exactly, a CSV of losses, a loss plot and a run summary.
//!
//! ## Checkpoints
//! Every `checkpoint_every` (and at the end) the run writes, into its output folder:
//! - `last.onnx`: the weights and batch-norm statistics (a model file like any other);
//! - `optimizer.bpk`: Adam's moments and step count (burn's burnpack format), keyed by the
//!   network's parameter ids, which [`VocaNet::from_weights`] numbers the same way every time;
//! - `state.json`: samples and steps, the best validation loss, and the random streams: the
//!   state of the order generator before the current pass's shuffle, the position in that pass,
//!   the augmentation generator, and the loss accumulated since the last report.
//!
//! So `resume` rebuilds the network, the optimiser, the pass order and the position in it, and
//! the resumed run takes the same batches with the same optimiser state as a run that was never
//! interrupted (the test `a_resumed_run_follows_the_uninterrupted_loss_curve`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, ensure};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use prost::Message;
use serde::{Deserialize, Serialize};
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, SplitMix, VocaWeights};

use crate::VocaNet;

/// One training sequence: `(clip, rendering, first frame)` for the corpus, `(sequence, 0, first
/// frame)` for the VOCASET layout.
pub type Seq = (usize, usize, usize);

/// Where a run stands, saved with each checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Samples (frames) trained on.
    pub samples: u64,
    /// Optimiser steps.
    pub steps: u64,
    /// Best validation loss so far.
    pub best_val: Option<f64>,
    /// Samples at the best validation loss.
    pub best_samples: u64,
    /// Training seconds so far.
    pub seconds: f64,
    /// State of the order generator before the current pass's shuffle.
    #[serde(default)]
    pub order_rng: u64,
    /// Sequences of the current pass already trained on.
    #[serde(default)]
    pub cursor: usize,
    /// Passes over the training sequences begun.
    #[serde(default)]
    pub passes: u64,
    /// State of the augmentation generator.
    #[serde(default)]
    pub augment_rng: u64,
    /// Training loss summed since the last report, and the steps it sums.
    #[serde(default)]
    pub pending_loss: (f64, u64),
    /// Samples at which each segment of the run began (0, then every resume).
    #[serde(default)]
    pub segments: Vec<u64>,
}

impl TrainState {
    /// The state of a run that has not begun, its random streams seeded by `seed`.
    pub fn fresh(seed: u64) -> Self {
        TrainState { order_rng: seed, augment_rng: seed ^ 0xA116_0000, ..Default::default() }
    }
}

/// Output files of a run.
#[derive(Clone, Debug)]
pub struct RunFiles {
    /// The latest checkpoint's weights.
    pub last: PathBuf,
    /// The optimiser's state at that checkpoint.
    pub optimizer: PathBuf,
    /// The run's state at that checkpoint.
    pub state: PathBuf,
    /// The best weights by validation loss.
    pub best: PathBuf,
    /// One line per report: samples, steps, training and validation loss, seconds.
    pub losses: PathBuf,
    /// The loss curves.
    pub plot: PathBuf,
    /// What the run was and what it reached.
    pub summary: PathBuf,
    /// The exported model.
    pub model: PathBuf,
}

impl RunFiles {
    /// The files in `out`.
    pub fn new(out: &Path) -> Self {
        RunFiles {
            last: out.join("last.onnx"),
            optimizer: out.join("optimizer.bpk"),
            state: out.join("state.json"),
            best: out.join("best.onnx"),
            losses: out.join("losses.csv"),
            plot: out.join("losses.png"),
            summary: out.join("summary.json"),
            model: out.join("model.onnx"),
        }
    }
}

/// Where a run starts: weights, state, and the optimiser's saved state when resuming.
pub struct Start {
    /// The weights to start from.
    pub weights: VocaWeights,
    /// The run's state.
    pub state: TrainState,
    /// The saved optimiser state (a resumed run that has one).
    pub optimizer: Option<PathBuf>,
}

/// The start of a run: the checkpoint in `cfg.out` when resuming, else `cfg.init` (fine-tuning,
/// its metadata replaced by `meta`), else `fresh()`.
pub fn start(cfg: &TrainConfig, meta: &ModelMeta, fresh: impl FnOnce() -> anyhow::Result<VocaWeights>) -> anyhow::Result<Start> {
    let files = RunFiles::new(&cfg.out);
    if cfg.resume {
        let weights = read_weights(&files.last).context("resuming needs the checkpoint of an earlier run in the output folder")?;
        ensure!(
            weights.meta.vertex_count == meta.vertex_count && weights.meta.feature_dim == meta.feature_dim,
            "{} holds a model for {} vertices and {}-d features; this run is for {} and {}",
            files.last.display(),
            weights.meta.vertex_count,
            weights.meta.feature_dim,
            meta.vertex_count,
            meta.feature_dim
        );
        let text = std::fs::read_to_string(&files.state).with_context(|| format!("reading {}", files.state.display()))?;
        let mut state: TrainState = serde_json::from_str(&text).with_context(|| format!("parsing {}", files.state.display()))?;
        state.segments.push(state.samples);
        let optimizer = files.optimizer.exists().then(|| files.optimizer.clone());
        if optimizer.is_none() {
            log(cfg, &format!("{} is missing: Adam's moments restart", files.optimizer.display()));
        }
        return Ok(Start { weights, state, optimizer });
    }
    let weights = match &cfg.init {
        Some(init) => {
            let mut w = read_weights(init)?;
            ensure!(
                w.meta.feature_dim == meta.feature_dim && w.meta.vertex_count == meta.vertex_count && w.meta.encoder == meta.encoder,
                "{} was trained for {} ({}-d) on {} vertices, this run is {} ({}-d) on {}",
                init.display(),
                w.meta.encoder,
                w.meta.feature_dim,
                w.meta.vertex_count,
                meta.encoder,
                meta.feature_dim,
                meta.vertex_count
            );
            w.meta = meta.clone();
            log(cfg, &format!("starting from {}", init.display()));
            w
        }
        None => fresh()?,
    };
    // a fresh run replaces what an earlier run left in the folder
    for f in [&files.losses, &files.optimizer, &files.state] {
        if f.exists() {
            std::fs::remove_file(f).with_context(|| format!("removing {}", f.display()))?;
        }
    }
    let mut state = TrainState::fresh(cfg.seed);
    state.segments.push(0);
    Ok(Start { weights, state, optimizer: None })
}

/// Settings of a run.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// Frames per batch (`batch / seq_len` sequences).
    pub batch: usize,
    /// Consecutive frames per sequence (2: the pairs of VOCA's reference code).
    pub seq_len: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// The learning rate at the end of the budget, reached by a cosine decay from `lr` (`None`:
    /// `lr` throughout).
    pub lr_final: Option<f64>,
    /// Training budget in frames (samples) seen.
    pub samples: u64,
    /// Validate every this many samples.
    pub val_every: u64,
    /// At most this many validation sequences (evenly spaced over the split).
    pub val_max_sequences: usize,
    /// Weight of the velocity term.
    pub velocity_weight: f32,
    /// Seed of the initial weights and the sampling order.
    pub seed: u64,
    /// Checkpoint interval.
    pub checkpoint_every: Duration,
    /// Output folder: `last.onnx`, `best.onnx`, `state.json`, `losses.csv`, `model.onnx`.
    pub out: PathBuf,
    /// Continue from `out/last.onnx` and `out/state.json`.
    pub resume: bool,
    /// Training frames the ARKit head is fitted on (a seeded subsample).
    pub arkit_frames: usize,
    /// Scale the PCA decoder's components by their standard deviations.
    pub whiten: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Weight of the lip vertices ([`HeadModel::lip_region`]) in both loss terms, relative to
    /// the other vertices' 1, so that lip closures are not averaged away.
    pub lip_weight: f32,
    /// Chance that a training sequence reads the features of its utterance's augmented copy
    /// (when the dataset has them).
    pub augment_prob: f64,
    /// Weight of the lip-gap term: the squared error of the vector from `lip_lower_inner` to
    /// `lip_upper_inner` (a whole frame's error counts as that many vertices), 0 for none.
    pub gap_weight: f32,
    /// Weight of the closure term: the lip-gap vector's squared error again, on the frames where
    /// the teacher's lips are sealed ([`CLOSED_GAP`]) only, so that /p b m/ closures are not
    /// traded for the average frame; 0 for none.
    pub closure_weight: f32,
    /// Start from this model's weights instead of the PCA initialisation (fine-tuning).
    pub init: Option<PathBuf>,
}

impl TrainConfig {
    /// The learning rate as a model's description gives it: `0.001`, or `0.001 decayed to
    /// 0.00001 (cosine)`.
    pub fn lr_text(&self) -> String {
        match self.lr_final {
            Some(end) => format!("{} decayed to {end} (cosine)", self.lr),
            None => self.lr.to_string(),
        }
    }

    /// The learning rate after `samples` of the budget: `lr`, or the cosine decay from it to
    /// `lr_final` over the budget (`lr_final` from the budget's end on).
    pub fn lr_at(&self, samples: u64) -> f64 {
        match self.lr_final {
            None => self.lr,
            Some(end) => {
                let t = (samples as f64 / self.samples.max(1) as f64).min(1.0);
                end + 0.5 * (self.lr - end) * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            batch: 64,
            seq_len: 2,
            lr: 1e-4,
            lr_final: None,
            samples: 100_000,
            val_every: 10_000,
            val_max_sequences: 4096,
            velocity_weight: crate::VELOCITY_WEIGHT,
            seed: 0,
            checkpoint_every: Duration::from_secs(600),
            out: PathBuf::from("runs/voca"),
            resume: false,
            arkit_frames: 20_000,
            whiten: true,
            progress: true,
            lip_weight: 1.0,
            augment_prob: 0.5,
            gap_weight: 0.0,
            closure_weight: 0.0,
            init: None,
        }
    }
}

/// Reads weights from a model file written by [`VocaWeights::to_onnx`].
pub fn read_weights(path: &Path) -> anyhow::Result<VocaWeights> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let proto = voca::net::pb::ModelProto::decode(bytes.as_slice()).with_context(|| format!("{} is not ONNX", path.display()))?;
    VocaWeights::from_onnx(&proto).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// What [`run`] returns.
pub struct RunOutcome {
    /// Final state.
    pub state: TrainState,
    /// This segment's reports: `(samples, mean training loss since the last report, validation loss)`.
    pub curve: Vec<(u64, f64, Option<f64>)>,
    /// The best weights by validation (read back from `best.onnx` when this segment found none
    /// better than an earlier one).
    pub best: VocaWeights,
}

/// The loop. `batch_loss(net, sequences, augment_rng, device)` is the loss of one batch of
/// training sequences on the autodiff device; `val_loss(net)` the validation loss of the
/// network in inference mode (`None` without a validation split).
pub fn run(
    cfg: &TrainConfig,
    meta: &ModelMeta,
    start: Start,
    train_seqs: &[Seq],
    batch_loss: impl Fn(&VocaNet, &[Seq], &mut SplitMix, &Device) -> Tensor<1>,
    val_loss: impl Fn(&VocaNet) -> Option<f64>,
) -> anyhow::Result<RunOutcome> {
    ensure!(cfg.seq_len >= 2, "the velocity term needs sequences of at least 2 frames");
    ensure!(cfg.batch >= cfg.seq_len, "a batch holds at least one sequence");
    ensure!(!train_seqs.is_empty(), "no training sequences");
    ensure!(cfg.val_every > 0, "validation every 0 samples");
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let files = RunFiles::new(&cfg.out);
    let device = Device::flex().autodiff();
    let Start { weights, mut state, optimizer } = start;
    let mut net = VocaNet::from_weights(&weights, &device).map_err(|e| anyhow::anyhow!(e))?;
    let mut optim = AdamConfig::new().init();
    if let Some(path) = &optimizer {
        optim = optim.load(path).map_err(|e| anyhow::anyhow!("{}: {e:?}", path.display()))?;
    }
    let per_batch = (cfg.batch / cfg.seq_len).max(1);
    // the pass order: the canonical order shuffled by the order generator in its saved state
    let mut order_rng = SplitMix(state.order_rng);
    let mut order = train_seqs.to_vec();
    shuffle(&mut order, &mut order_rng);
    if state.passes == 0 {
        state.passes = 1;
    }
    let mut aug_rng = SplitMix(state.augment_rng);

    let mut csv = std::fs::OpenOptions::new().create(true).append(true).open(&files.losses)?;
    if csv.metadata()?.len() == 0 {
        writeln!(csv, "samples,steps,train_loss,val_loss,seconds")?;
    }
    let bar = if cfg.progress { ProgressBar::new(cfg.samples) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} samples {per_sec} eta {eta} {msg}").expect("a template"));
    bar.set_position(state.samples.min(cfg.samples));
    let clock = Instant::now();
    let base_seconds = state.seconds;
    let mut last_ckpt = Instant::now();
    let mut next_val = (state.samples / cfg.val_every + 1) * cfg.val_every;
    let mut curve = Vec::new();
    let mut best: Option<VocaWeights> = None;
    while state.samples < cfg.samples {
        if state.cursor + per_batch > order.len() && state.cursor > 0 {
            // a new pass: remember the generator's state before its shuffle
            state.order_rng = order_rng.0;
            order.copy_from_slice(train_seqs);
            shuffle(&mut order, &mut order_rng);
            state.cursor = 0;
            state.passes += 1;
        }
        let seqs = &order[state.cursor..(state.cursor + per_batch).min(order.len())];
        state.cursor += seqs.len();
        let loss = batch_loss(&net, seqs, &mut aug_rng, &device);
        let value = loss.clone().into_scalar::<f32>() as f64;
        ensure!(value.is_finite(), "the loss diverged at {} samples", state.samples);
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(cfg.lr_at(state.samples), net, grads);
        state.pending_loss.0 += value;
        state.pending_loss.1 += 1;
        let n = (seqs.len() * cfg.seq_len) as u64;
        state.samples += n;
        state.steps += 1;
        bar.inc(n);
        let done = state.samples >= cfg.samples;
        if state.samples >= next_val || done {
            next_val = (state.samples / cfg.val_every + 1) * cfg.val_every;
            let valid = net.valid();
            let val = val_loss(&valid);
            let train_loss = state.pending_loss.0 / state.pending_loss.1.max(1) as f64;
            state.pending_loss = (0.0, 0);
            state.seconds = base_seconds + clock.elapsed().as_secs_f64();
            writeln!(
                csv,
                "{},{},{train_loss:.6e},{},{:.1}",
                state.samples,
                state.steps,
                val.map(|v| format!("{v:.6e}")).unwrap_or_default(),
                state.seconds
            )?;
            csv.flush()?;
            curve.push((state.samples, train_loss, val));
            bar.set_message(format!("train {train_loss:.3e} val {}", val.map(|v| format!("{v:.3e}")).unwrap_or("-".into())));
            let improved = match (val, state.best_val) {
                (Some(v), Some(b)) => v < b,
                (Some(_), None) => true,
                (None, _) => true,
            };
            if improved {
                state.best_val = val.or(state.best_val);
                state.best_samples = state.samples;
                let w = valid.to_weights(meta.clone()).map_err(|e| anyhow::anyhow!(e))?;
                write_weights(&files.best, &w)?;
                best = Some(w);
            }
        }
        if last_ckpt.elapsed() >= cfg.checkpoint_every || done {
            last_ckpt = Instant::now();
            state.seconds = base_seconds + clock.elapsed().as_secs_f64();
            state.augment_rng = aug_rng.0;
            write_weights(&files.last, &net.to_weights(meta.clone()).map_err(|e| anyhow::anyhow!(e))?)?;
            let tmp = files.optimizer.with_extension("bpk.tmp");
            optim.save(&tmp).map_err(|e| anyhow::anyhow!("saving the optimiser state: {e:?}"))?;
            std::fs::rename(&tmp, &files.optimizer)?;
            let tmp = files.state.with_extension("json.tmp");
            std::fs::write(&tmp, serde_json::to_string_pretty(&state)?)?;
            std::fs::rename(&tmp, &files.state)?;
        }
    }
    bar.finish();
    let best = match best {
        Some(w) => w,
        None => read_weights(if files.best.exists() { &files.best } else { &files.last })?,
    };
    Ok(RunOutcome { state, curve, best })
}

/// Writes `w` to `path` (f32) through a temporary file.
pub fn write_weights(path: &Path, w: &VocaWeights) -> anyhow::Result<()> {
    let bytes = w.to_onnx(Precision::F32).map_err(|e| anyhow::anyhow!(e))?;
    let tmp = path.with_extension("onnx.tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// Fisher–Yates with the project's generator.
pub fn shuffle<T>(v: &mut [T], rng: &mut SplitMix) {
    for i in (1..v.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}

/// The rows of a run's `losses.csv`: `(samples, steps, train loss, validation loss, seconds)`.
pub fn read_losses(path: &Path) -> anyhow::Result<Vec<(u64, u64, f64, Option<f64>, f64)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        ensure!(f.len() == 5, "{}:{}: {} fields, expected 5", path.display(), i + 1, f.len());
        let bad = |what: &str| format!("{}:{}: bad {what}", path.display(), i + 1);
        rows.push((
            f[0].parse().with_context(|| bad("samples"))?,
            f[1].parse().with_context(|| bad("steps"))?,
            f[2].parse().with_context(|| bad("training loss"))?,
            if f[3].is_empty() { None } else { Some(f[3].parse().with_context(|| bad("validation loss"))?) },
            f[4].parse().with_context(|| bad("seconds"))?,
        ));
    }
    Ok(rows)
}

/// What a run was and what it reached: `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSummary {
    /// The data, in words.
    pub data: String,
    /// The model's description (its metadata).
    pub description: String,
    /// Settings.
    pub config: ConfigSummary,
    /// Final state.
    pub state: TrainState,
    /// Training sequences per pass.
    pub train_sequences: usize,
    /// The last report's training loss.
    pub final_train_loss: Option<f64>,
    /// The last report's validation loss.
    pub final_val_loss: Option<f64>,
    /// The exported model.
    pub model: PathBuf,
    /// Anything the data source adds (for VOCASET: the protocol and its deviations).
    #[serde(default)]
    pub extra: serde_json::Value,
}

/// The settings in `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ConfigSummary {
    /// Frames per batch.
    pub batch: usize,
    /// Consecutive frames per sequence.
    pub seq_len: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// The learning rate the cosine decay ends at (none: constant).
    #[serde(default)]
    pub lr_final: Option<f64>,
    /// Budget in samples.
    pub samples: u64,
    /// Validation interval in samples.
    pub val_every: u64,
    /// Velocity weight.
    pub velocity_weight: f32,
    /// Seed.
    pub seed: u64,
    /// Lip weight.
    pub lip_weight: f32,
    /// Augmentation probability.
    pub augment_prob: f64,
    /// Gap weight.
    pub gap_weight: f32,
    /// Closure weight.
    pub closure_weight: f32,
    /// PCA components scaled by their standard deviations.
    pub whiten: bool,
    /// The model fine-tuned from.
    pub init: Option<PathBuf>,
}

impl From<&TrainConfig> for ConfigSummary {
    fn from(c: &TrainConfig) -> Self {
        ConfigSummary {
            batch: c.batch,
            seq_len: c.seq_len,
            lr: c.lr,
            lr_final: c.lr_final,
            samples: c.samples,
            val_every: c.val_every,
            velocity_weight: c.velocity_weight,
            seed: c.seed,
            lip_weight: c.lip_weight,
            augment_prob: c.augment_prob,
            gap_weight: c.gap_weight,
            closure_weight: c.closure_weight,
            whiten: c.whiten,
            init: c.init.clone(),
        }
    }
}

/// Exports `best` as the run's model, plots the whole `losses.csv` (every segment) and writes
/// `summary.json`.
pub fn finish(
    cfg: &TrainConfig,
    data: &str,
    best: &VocaWeights,
    outcome: &RunOutcome,
    train_sequences: usize,
    extra: serde_json::Value,
) -> anyhow::Result<PathBuf> {
    let files = RunFiles::new(&cfg.out);
    write_weights(&files.model, best)?;
    let rows = read_losses(&files.losses)?;
    crate::plot::loss_plot(&rows, &outcome.state.segments, &format!("{data}: {}", cfg.out.display()), &files.plot)?;
    let last = rows.last();
    let summary = RunSummary {
        data: data.into(),
        description: best.meta.description.clone(),
        config: cfg.into(),
        state: outcome.state.clone(),
        train_sequences,
        final_train_loss: last.map(|r| r.2),
        final_val_loss: last.and_then(|r| r.3),
        model: files.model.clone(),
        extra,
    };
    std::fs::write(&files.summary, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", files.summary.display()))?;
    Ok(files.model)
}

pub(crate) fn log(cfg: &TrainConfig, msg: &str) {
    if cfg.progress {
        eprintln!("{msg}");
    }
}
