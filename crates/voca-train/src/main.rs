//! `voca-train`: trains the VOCA network on a corpus written by `voca-corpus`.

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
    corpus: PathBuf,
    /// Speech encoder: `logmel80`, `whisper-tiny.en`, `whisper:PATH`, `onnx:PATH@FPSxDIM`.
    #[arg(long, default_value = "whisper-tiny.en")]
    encoder: String,
    /// Head file (default: the corpus's head, relative to the working folder).
    #[arg(long)]
    head: Option<PathBuf>,
    /// Use at most this many utterances per split.
    #[arg(long)]
    limit: Option<usize>,
}

#[derive(Subcommand)]
enum Command {
    /// Trains and exports `OUT/model.onnx` (best by validation, with the ARKit head fitted).
    Train {
        #[command(flatten)]
        corpus: CorpusArgs,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Training budget in samples (frames).
        #[arg(long, default_value_t = 1_000_000)]
        samples: u64,
        /// Frames per batch.
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Consecutive frames per sequence (for the velocity term).
        #[arg(long, default_value_t = 2)]
        seq_len: usize,
        /// Adam learning rate.
        #[arg(long, default_value_t = 1e-4)]
        lr: f64,
        /// Weight of the velocity term.
        #[arg(long, default_value_t = voca_train::VELOCITY_WEIGHT)]
        velocity_weight: f32,
        /// Validate every this many samples.
        #[arg(long, default_value_t = 20_000)]
        val_every: u64,
        /// At most this many validation sequences.
        #[arg(long, default_value_t = 4096)]
        val_max: usize,
        /// Minutes between checkpoints.
        #[arg(long, default_value_t = 10.0)]
        checkpoint_minutes: f64,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Continue from `OUT/last.onnx` and `OUT/state.json` (Adam's moments restart).
        #[arg(long)]
        resume: bool,
        /// Training frames for the least-squares ARKit head.
        #[arg(long, default_value_t = 20_000)]
        arkit_frames: usize,
        /// Keep the PCA components at unit norm (default: scaled by their standard deviations).
        #[arg(long)]
        unit_pca: bool,
    },
    /// Reports the PCA reconstruction error of the training displacements.
    Pca {
        #[command(flatten)]
        corpus: CorpusArgs,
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

fn load(c: &CorpusArgs, splits: &[Split]) -> anyhow::Result<(Dataset, HeadModel, Targets)> {
    let t = std::time::Instant::now();
    let ds = Dataset::load_named(&c.corpus, &c.encoder, splits, c.limit)?;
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

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Train {
            corpus,
            out,
            samples,
            batch,
            seq_len,
            lr,
            velocity_weight,
            val_every,
            val_max,
            checkpoint_minutes,
            seed,
            resume,
            arkit_frames,
            unit_pca,
        } => {
            let (ds, head, targets) = load(&corpus, &[Split::Train, Split::Val])?;
            let cfg = TrainConfig {
                batch,
                seq_len,
                lr,
                samples,
                val_every,
                val_max_sequences: val_max,
                velocity_weight,
                seed,
                checkpoint_every: Duration::from_secs_f64(checkpoint_minutes * 60.0),
                out,
                resume,
                arkit_frames,
                whiten: !unit_pca,
                progress: true,
            };
            let report = train(&ds, &head, &targets, &cfg)?;
            for (s, tl, vl) in &report.curve {
                println!("{s:>10} samples  train {tl:.4e}  val {}", vl.map(|v| format!("{v:.4e}")).unwrap_or("-".into()));
            }
            let st = &report.state;
            println!(
                "{} samples in {:.1} s ({:.2} s per 1000); best val {} at {} samples; model {}",
                st.samples,
                st.seconds,
                1000.0 * st.seconds / st.samples.max(1) as f64,
                st.best_val.map(|v| format!("{v:.4e}")).unwrap_or("-".into()),
                st.best_samples,
                report.model.display()
            );
        }
        Command::Pca { corpus } => {
            let (ds, _head, targets) = load(&corpus, &[Split::Train, Split::Val])?;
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
