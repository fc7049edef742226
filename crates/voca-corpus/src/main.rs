//! `voca-corpus`: writes the synthetic training corpus and its sentence files.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use voca_corpus::text;

#[derive(Parser)]
#[command(name = "voca-corpus", about = "A synthetic VOCASET: TTS voices, an articulatory teacher, eight speaking styles")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
