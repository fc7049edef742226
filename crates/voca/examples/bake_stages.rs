//! Where a batch bake spends its time, stage by stage, on one thread: decoding, resampling to
//! 16 kHz, the model's features, its codes for one style (network, gate, seal and labiodental
//! layers), the prosody, and for comparison the codes of all 8 styles.
//!
//! ```sh
//! cargo run --release -p voca-core --example bake_stages -- assets/models/voca-live.onnx lines/*.wav
//! ```
//!
//! (`docs/benchmarks.md`, *Batch bakes*; `tools/make_batch_lines.py` writes the ten-file set.)

use std::process::ExitCode;
use std::time::Instant;

use voca::audio::{AudioClip, AudioOptions};
use voca::net::{FrameWindows, StyleMix, VocaModel};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bake_stages: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let model = args.next().ok_or("usage: bake_stages MODEL.onnx AUDIO…")?;
    let files: Vec<String> = args.collect();
    if files.is_empty() {
        return Err("no audio files given".into());
    }
    let model = VocaModel::load(&model)?;
    let encoder = voca::features::encoder_by_name(&model.meta().encoder)?;
    let style = StyleMix::one_hot(0)?;
    // decode, resample, features, one style, prosody, all 8 styles
    let mut t = [0.0f64; 6];
    let mut seconds = 0.0f64;
    for f in &files {
        // the file's own rate (a WAV's header; other formats are decoded at 16 kHz)
        let rate = hound::WavReader::open(f).map_or(16_000, |r| r.spec().sample_rate);
        let at = Instant::now();
        let raw = AudioClip::load(f, &AudioOptions { target_rate: rate, ..Default::default() })?;
        t[0] += at.elapsed().as_secs_f64();
        let at = Instant::now();
        let clip = AudioClip::new(voca::audio::resample(&raw.samples, raw.sample_rate, 16_000), 16_000);
        t[1] += at.elapsed().as_secs_f64();
        seconds += f64::from(clip.duration());
        let at = Instant::now();
        let windows = FrameWindows::from_features(&encoder.encode(&clip)?);
        t[2] += at.elapsed().as_secs_f64();
        let at = Instant::now();
        let one = model.codes_for_style(&windows, &style)?;
        t[3] += at.elapsed().as_secs_f64();
        let at = Instant::now();
        let prosody = voca::prosody::analyse(&clip, &Default::default());
        t[4] += at.elapsed().as_secs_f64();
        let at = Instant::now();
        let all = model.codes(&windows)?;
        t[5] += at.elapsed().as_secs_f64();
        std::hint::black_box((one, prosody, all));
    }
    println!(
        "{seconds:.1} s of audio in {} files; seconds: decoding {:.3}, resampling {:.3}, features {:.3}, one style's codes {:.3}, \
         prosody {:.3} | all 8 styles' codes {:.3}",
        files.len(),
        t[0],
        t[1],
        t[2],
        t[3],
        t[4],
        t[5]
    );
    Ok(())
}
