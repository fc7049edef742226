//! `voca whisper-convert` and `voca whisper-check`: writing the Whisper encoder from its
//! CTranslate2 weights and proving the conversion against an independent reference.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ndarray::{Array2, ArrayView2};
use voca::audio::{AudioClip, AudioOptions};
use voca::features::whisper_convert::{Ct2Model, whisper_dims, whisper_encoder_onnx};
use voca::features::{ChunkPolicy, SpeechEncoder, WHISPER_TINY_EN, WhisperEncoder};
use voca::net::onnx::Precision;
use voca::npy;

use crate::outln;

/// Converts a CTranslate2 Whisper model (directory or `model.bin`) to an ONNX encoder.
pub fn convert(ct2: &Path, output: &Path, f32_weights: bool) -> Result<()> {
    let model = Ct2Model::load(ct2)?;
    let dims = whisper_dims(&model)?;
    let precision = if f32_weights { Precision::F32 } else { Precision::F16 };
    let bytes = whisper_encoder_onnx(&model, precision, WHISPER_TINY_EN)?;
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(output, &bytes).with_context(|| format!("writing {}", output.display()))?;
    // load it back: the file must run
    let enc = WhisperEncoder::from_bytes(&bytes, &output.display().to_string())?;
    let probe = enc.encode(&AudioClip::new(vec![0.0; 16000], 16000))?;
    outln!(
        "wrote {} ({:.1} MB, {:?} weights): {} mel bands, width {}, {} heads, {} layers; 1 s of silence -> {} x {} features",
        output.display(),
        bytes.len() as f64 / 1e6,
        precision,
        dims.n_mels,
        dims.width,
        dims.heads,
        dims.layers,
        probe.frames(),
        probe.dim()
    );
    Ok(())
}

/// Cuts audio files into encoder chunks with the shipped chunk policy and writes each chunk's
/// samples as `chunk_NNN.audio.npy` for the reference script.
pub fn write_chunks(inputs: &[PathBuf], dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let policy = ChunkPolicy::default();
    let mut k = 0;
    for input in inputs {
        let clip = AudioClip::load(input, &AudioOptions::default())?;
        for c in policy.plan(clip.samples.len()) {
            let s = &clip.samples[c.samples.clone()];
            let path = dir.join(format!("chunk_{k:03}.audio.npy"));
            std::fs::write(&path, npy::encode(&[s.len()], s)).with_context(|| format!("writing {}", path.display()))?;
            outln!("chunk_{k:03}: {} frames {:?} of {}", c.frames.len(), c.frames, input.display());
            k += 1;
        }
    }
    Ok(())
}

fn load2(path: &Path) -> Result<Array2<f32>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let a = npy::decode(&bytes)?.to_f32();
    a.into_dimensionality().with_context(|| format!("{}: not a 2-d array", path.display()))
}

/// Relative error ‖a − b‖ / ‖b‖ and the largest absolute difference.
fn errors(a: ArrayView2<f32>, b: ArrayView2<f32>) -> (f64, f64) {
    let (mut num, mut den, mut max) = (0f64, 0f64, 0f64);
    for (x, y) in a.iter().zip(b.iter()) {
        let d = (*x as f64) - (*y as f64);
        num += d * d;
        den += (*y as f64) * (*y as f64);
        max = max.max(d.abs());
    }
    ((num / den.max(1e-30)).sqrt(), max)
}

/// Compares this project's log-mel and encoder output with the reference files of every
/// chunk in `dir`; fails if any relative error exceeds `tolerance`.
pub fn compare(dir: &Path, encoder: &Path, tolerance: f64) -> Result<()> {
    let enc = WhisperEncoder::load(encoder)?;
    let mut chunks: Vec<PathBuf> =
        std::fs::read_dir(dir)?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.to_string_lossy().ends_with(".audio.npy")).collect();
    chunks.sort();
    if chunks.is_empty() {
        bail!("no chunk_*.audio.npy in {}", dir.display());
    }
    let mut worst = (0f64, 0f64);
    outln!("{:<10} {:>8} {:>12} {:>12} {:>12} {:>12}", "chunk", "frames", "mel rel", "mel max", "feat rel", "feat max");
    for audio in chunks {
        let base = audio.to_string_lossy().trim_end_matches(".audio.npy").to_string();
        let samples = npy::decode(&std::fs::read(&audio)?)?.to_f32().into_iter().collect::<Vec<f32>>();
        let ref_mel = load2(Path::new(&format!("{base}.ref_mel.npy")))?;
        let ref_feat = load2(Path::new(&format!("{base}.ref_features.npy")))?;
        let mel = enc.log_mel(&samples);
        if mel.dim() != ref_mel.dim() {
            bail!("{base}: log-mel {:?}, reference {:?}", mel.dim(), ref_mel.dim());
        }
        let feat = enc.encode_mel(&mel)?;
        if feat.dim() != ref_feat.dim() {
            bail!("{base}: features {:?}, reference {:?}", feat.dim(), ref_feat.dim());
        }
        let (mel_rel, mel_max) = errors(mel.view(), ref_mel.view());
        let (feat_rel, feat_max) = errors(feat.view(), ref_feat.view());
        let name = Path::new(&base).file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        outln!("{name:<10} {:>8} {mel_rel:>12.2e} {mel_max:>12.2e} {feat_rel:>12.2e} {feat_max:>12.2e}", feat.nrows());
        worst = (worst.0.max(mel_rel), worst.1.max(feat_rel));
    }
    outln!("worst relative error: log-mel {:.2e}, features {:.2e} (tolerance {tolerance:.0e})", worst.0, worst.1);
    if worst.0 > tolerance || worst.1 > tolerance {
        bail!("the conversion does not match the reference");
    }
    Ok(())
}
