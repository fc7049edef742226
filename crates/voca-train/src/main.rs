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
    },
    /// Reports the PCA reconstruction error of the training displacements.
    Pca {
        #[command(flatten)]
        corpus: CorpusArgs,
    },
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
    }
    Ok(())
}
