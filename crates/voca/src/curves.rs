//! Per-line curve files (`.vcurve`): a baked voice line as weights only, for games that bake
//! every line. A `.glb` bake carries the head's geometry and the model's 50 decoder columns
//! (3.8 MB for the default head, the same in every file); a curve file carries only what
//! changes from line to line, tens of kilobytes:
//!
//! - **code curves** (`targets: code`): the 50-d code of every frame, in the style the line
//!   was baked in, or (`all_styles`) the codes of all 8 styles, so the style can still be mixed
//!   at run time. They play on a head of the model's topology through the model's decoder (the
//!   model file is loaded, no inference runs: no features, no network). The file records the
//!   decoder's fingerprint, so a curve of another model is refused, never played wrongly.
//! - **ARKit curves** (`targets: arkit`): the model's ARKit-52 weights of every frame by name,
//!   for any character with ARKit shapes; nothing else is needed at run time.
//!
//! The file is an `.npz` archive: `meta.json` and `weights.npy` (f16, `[T, S, K]`: frames,
//! 1 or 8 styles, targets). Written deterministically.

use half::f16;
use ndarray::{Array2, Array3, Axis};
use serde::{Deserialize, Serialize};

use crate::anim::CodeClip;
use crate::baked::{BakeReadError, BakedClip};
use crate::export::{BakeSettings, ExportError, MorphTargets};
use crate::net::{StyleMix, VocaModel};
use crate::npy::{Npz, NpzWriter};

/// The `format` field of a curve file's metadata.
pub const FORMAT: &str = "voca-curves";
/// The version this code writes and reads.
pub const VERSION: u32 = 1;

/// What a curve file says about itself (`meta.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveMeta {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// `code` or `arkit`.
    pub targets: String,
    /// Target names: `voca_code_00` … or ARKit names.
    pub names: Vec<String>,
    /// Frames per second.
    pub fps: f32,
    /// Frames.
    pub frames: usize,
    /// Length of the line, seconds.
    pub duration: f32,
    /// The model's style names.
    pub styles: Vec<String>,
    /// The style mix the line was baked in.
    pub style_weights: Vec<f32>,
    /// Whether the weights hold all 8 styles (code curves only).
    pub all_styles: bool,
    /// Identity coefficients the line was baked for (code curves; empty: none).
    pub shape: Vec<f32>,
    /// The model's description.
    pub model: String,
    /// The model's speech encoder.
    pub encoder: String,
    /// Vertex count of the model's head (code curves).
    pub vertex_count: usize,
    /// [`VocaModel::decoder_fingerprint`] as 16 hex digits (code curves; JSON numbers cannot
    /// hold 64 bits).
    pub decoder: String,
    /// The line's stressed syllables ([`crate::prosody::Accent`]), from which a player makes
    /// its head nods and brow raises (empty in files written before them, or with none found).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub accents: Vec<crate::prosody::Accent>,
}

/// The curve file of a line: `clip`'s codes through `model`, in `settings.style` (or all 8
/// styles with `all_styles`, code curves only) as `targets`.
pub fn clip_curves(
    clip: &CodeClip,
    model: &VocaModel,
    settings: &BakeSettings,
    targets: MorphTargets,
    all_styles: bool,
) -> Result<Vec<u8>, ExportError> {
    let meta = model.meta();
    let frames = clip.frames();
    if frames == 0 {
        return Err(ExportError::EmptyClip);
    }
    let mixed = settings.codes(clip, model)?;
    let (names, weights): (Vec<String>, Array3<f32>) = match targets {
        MorphTargets::Code => {
            if settings.emotion_layer(model)?.is_some() {
                return Err(ExportError::Emotion(
                    "code curves hold no face for the emotion to add: bake ARKit curves, .glb or .npy, or give the head an emotion at run time".into(),
                ));
            }
            let names = (0..crate::CODE_DIM).map(|j| format!("voca_code_{j:02}")).collect();
            let w = if all_styles { settings.style_codes(clip, model)? } else { mixed.insert_axis(Axis(1)) };
            (names, w)
        }
        MorphTargets::Arkit => {
            if all_styles {
                return Err(ExportError::Gltf("ARKit curves hold the baked style only (all_styles is for code curves)".into()));
            }
            if meta.arkit_names.is_empty() {
                return Err(ExportError::NoExpressions("the model has no ARKit expression output".into()));
            }
            let k = meta.arkit_names.len();
            let face = settings.emotion_face(model, &meta.arkit_names)?;
            let with_face = settings.emotion_layer(model)?.is_some();
            let mut w = Array3::zeros((frames, 1, k));
            for (t, code) in mixed.outer_iter().enumerate() {
                let a = model.decode_arkit(code.as_standard_layout().view());
                for j in 0..k {
                    w[[t, 0, j]] = if with_face { (a[j] + face[j]).clamp(0.0, 1.0) } else { a[j] };
                }
            }
            (meta.arkit_names.clone(), w)
        }
    };
    let code = targets == MorphTargets::Code;
    let m = CurveMeta {
        format: FORMAT.into(),
        version: VERSION,
        targets: targets.name().into(),
        names,
        fps: clip.fps,
        frames,
        duration: clip.duration,
        styles: meta.styles.clone(),
        style_weights: settings.style.weights().to_vec(),
        all_styles: code && all_styles,
        shape: if code { settings.shape.clone() } else { Vec::new() },
        model: meta.description.clone(),
        encoder: meta.encoder.clone(),
        vertex_count: if code { meta.vertex_count } else { 0 },
        decoder: if code { format!("{:016x}", model.decoder_fingerprint()) } else { String::new() },
        accents: clip.prosody.as_ref().map(|p| p.accents.clone()).unwrap_or_default(),
    };
    let json = serde_json::to_vec_pretty(&m).map_err(|e| ExportError::Json(e.to_string()))?;
    let io = |e: crate::npy::NpyError| ExportError::Gltf(format!("writing the curve file: {e}"));
    let mut w = NpzWriter::fast(std::io::Cursor::new(Vec::new()));
    w.add_file("meta.json", &json).map_err(io)?;
    let data: Vec<f16> = weights.iter().map(|&x| f16::from_f32(x)).collect();
    w.add("weights", &[weights.dim().0, weights.dim().1, weights.dim().2], &data).map_err(io)?;
    Ok(w.finish().map_err(io)?.into_inner())
}

/// Reads a curve file as a [`BakedClip`] with weights and no targets
/// ([`BakedClip::has_targets`] is false): code curves name their decoder
/// ([`BakedClip::decoder`]) and, with all 8 styles, carry them ([`BakedClip::styles`]).
/// `name` (the file's path) is used in error messages.
pub fn read_curves(bytes: &[u8], name: &str) -> Result<BakedClip, BakeReadError> {
    let fail = |reason: String| BakeReadError { path: name.to_string(), reason };
    let npz = Npz::from_bytes(bytes).map_err(|e| fail(format!("not a curve file: {e}")))?;
    let meta = npz.files.get("meta.json").ok_or_else(|| fail("no meta.json".into()))?;
    let m: CurveMeta = serde_json::from_slice(meta).map_err(|e| fail(format!("meta.json: {e}")))?;
    crate::baked::check_accents(&m.accents).map_err(fail)?;
    if m.format != FORMAT {
        return Err(fail(format!("format `{}`, not `{FORMAT}`", m.format)));
    }
    if m.version != VERSION {
        return Err(fail(format!("version {} (this build reads {VERSION})", m.version)));
    }
    let targets = match m.targets.as_str() {
        "code" => MorphTargets::Code,
        "arkit" => MorphTargets::Arkit,
        other => return Err(fail(format!("targets `{other}`, not `code` or `arkit`"))),
    };
    if !(m.fps.is_finite() && m.fps > 0.0 && m.duration.is_finite() && m.duration >= 0.0) {
        return Err(fail(format!("fps {} or duration {} is not valid", m.fps, m.duration)));
    }
    let raw = npz.get("weights").map_err(|e| fail(e.to_string()))?;
    let w = raw.to_f32();
    let s = if m.all_styles { crate::NUM_STYLES } else { 1 };
    let k = m.names.len();
    if w.shape() != [m.frames, s, k] || m.frames == 0 {
        return Err(fail(format!("weights of shape {:?}, the metadata says [{}, {s}, {k}]", w.shape(), m.frames)));
    }
    if w.iter().any(|x| !x.is_finite()) {
        return Err(fail("the weights are not all finite".into()));
    }
    if targets == MorphTargets::Code && k != crate::CODE_DIM {
        return Err(fail(format!("{k} code targets, not {}", crate::CODE_DIM)));
    }
    let decoder = match targets {
        MorphTargets::Code => Some(u64::from_str_radix(&m.decoder, 16).map_err(|_| fail(format!("decoder fingerprint `{}`", m.decoder)))?),
        MorphTargets::Arkit => None,
    };
    let w = w.into_shape_with_order((m.frames, s, k)).map_err(|e| fail(e.to_string()))?;
    let weights: Array2<f32> = if m.all_styles {
        // the baked mix, for players that take one curve
        StyleMix::new(&m.style_weights).map_err(|e| fail(format!("style weights: {e}")))?.mix(w.view())
    } else {
        w.index_axis(Axis(1), 0).to_owned()
    };
    Ok(BakedClip {
        targets,
        names: m.names,
        base: Array2::zeros((0, 3)),
        deltas: Array3::zeros((0, 0, 3)),
        weights,
        fps: m.fps,
        duration: m.duration,
        style_weights: m.style_weights,
        shape: m.shape,
        head: String::new(),
        decoder,
        styles: m.all_styles.then_some(w),
        accents: m.accents,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::{ModelMeta, SplitMix, VocaWeights};

    fn model(arkit: usize) -> VocaModel {
        let meta = ModelMeta {
            encoder: "logmel80".into(),
            feature_dim: 80,
            feature_fps: 50.0,
            vertex_count: 40,
            styles: (0..8).map(|i| format!("style{i}")).collect(),
            arkit_names: (0..arkit).map(|i| format!("shape{i}")).collect(),
            has_jaw: false,
            head: "test".into(),
            description: "test network".into(),
            window_ahead: crate::net::CENTRED_AHEAD,
            widths: crate::net::VOCA_WIDTHS,
        };
        let bytes = VocaWeights::random(meta, 5).to_onnx(crate::net::onnx::Precision::F32).unwrap();
        VocaModel::from_bytes(&bytes, "test").unwrap()
    }

    fn clip(frames: usize) -> CodeClip {
        let mut rng = SplitMix(3);
        let codes = Array3::from_shape_fn((frames, crate::NUM_STYLES, crate::CODE_DIM), |_| rng.uniform());
        CodeClip::new(codes, frames as f32 / 60.0)
    }

    #[test]
    fn code_curves_round_trip_to_f16_precision_and_name_their_decoder() {
        let m = model(4);
        let c = clip(90);
        let style = StyleMix::new(&[0.25, 0.0, 0.75, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let settings = BakeSettings { style, ..Default::default() };
        let bytes = clip_curves(&c, &m, &settings, MorphTargets::Code, false).unwrap();
        assert_eq!(bytes, clip_curves(&c, &m, &settings, MorphTargets::Code, false).unwrap(), "deterministic");
        let b = read_curves(&bytes, "line.vcurve").unwrap();
        assert!(!b.has_targets());
        assert_eq!(b.decoder, Some(m.decoder_fingerprint()));
        assert_eq!(b.frames(), 90);
        assert!(b.styles.is_none());
        let mixed = c.mixed(&style);
        let worst = mixed.iter().zip(b.weights.iter()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-3, "f16 rounding {worst}");
        // 90 frames × 50 codes in f16, compressed: a few kB
        assert!(bytes.len() < 12_000, "{} bytes", bytes.len());

        let all = read_curves(&clip_curves(&c, &m, &settings, MorphTargets::Code, true).unwrap(), "all.vcurve").unwrap();
        let styles = all.styles.as_ref().unwrap();
        assert_eq!(styles.dim(), (90, 8, 50));
        let worst = c.codes.iter().zip(styles.iter()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-3);
        let worst = mixed.iter().zip(all.weights.iter()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 3e-3, "the baked mix of the 8 styles: {worst}");
    }

    #[test]
    fn curve_files_carry_the_lines_accents_and_files_without_them_still_read() {
        let m = model(4);
        let accents = crate::baked::tests::toy_accents();
        let cfg = crate::prosody::ProsodyConfig::default();
        let c = clip(60);
        let with = c.clone().with_prosody(crate::prosody::Prosody::from_accents(accents.clone(), c.duration, &cfg));
        for targets in [MorphTargets::Code, MorphTargets::Arkit] {
            let b = read_curves(&clip_curves(&with, &m, &BakeSettings::default(), targets, false).unwrap(), "a.vcurve").unwrap();
            assert_eq!(b.accents, accents, "{targets:?}");
            assert_eq!(b.prosody().unwrap().poses, with.prosody.as_ref().unwrap().poses);
            // a line without prosody writes no accents (the files of version 1 before them)
            let bytes = clip_curves(&c, &m, &BakeSettings::default(), targets, false).unwrap();
            let npz = Npz::from_bytes(&bytes).unwrap();
            assert!(!String::from_utf8_lossy(&npz.files["meta.json"]).contains("accents"));
            let b = read_curves(&bytes, "b.vcurve").unwrap();
            assert!(b.accents.is_empty() && b.prosody().is_none());
        }
    }

    #[test]
    fn arkit_curves_carry_the_models_arkit_weights_by_name() {
        let m = model(6);
        let c = clip(30);
        let settings = BakeSettings::default();
        let b = read_curves(&clip_curves(&c, &m, &settings, MorphTargets::Arkit, false).unwrap(), "a.vcurve").unwrap();
        assert_eq!(b.targets, MorphTargets::Arkit);
        assert_eq!(b.names, m.meta().arkit_names);
        assert_eq!(b.decoder, None);
        let mixed = c.mixed(&settings.style);
        for t in [0, 17, 29] {
            let a = m.decode_arkit(mixed.row(t));
            for j in 0..6 {
                assert!((a[j] - b.weights[[t, j]]).abs() < 2e-3 * a[j].abs().max(1.0));
            }
        }
        assert!(clip_curves(&c, &m, &settings, MorphTargets::Arkit, true).is_err(), "ARKit curves hold one style");
    }

    #[test]
    fn bad_curve_files_are_refused_with_a_reason() {
        let m = model(4);
        let good = clip_curves(&clip(20), &m, &BakeSettings::default(), MorphTargets::Code, false).unwrap();
        for (bytes, expect) in [
            (Vec::new(), "not a curve file"),
            (good[..good.len() / 2].to_vec(), "not a curve file"),
            (b"PK\x03\x04 garbage".to_vec(), "not a curve file"),
        ] {
            let e = read_curves(&bytes, "bad.vcurve").unwrap_err().to_string();
            assert!(e.contains("bad.vcurve") && e.contains(expect), "{e}");
        }
        // a metadata that does not match its weights
        let npz = Npz::from_bytes(&good).unwrap();
        let mut meta: CurveMeta = serde_json::from_slice(&npz.files["meta.json"]).unwrap();
        meta.frames = 21;
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        w.add_file("meta.json", &serde_json::to_vec(&meta).unwrap()).unwrap();
        let raw = npz.get("weights").unwrap().to_f32();
        let data: Vec<f16> = raw.iter().map(|&x| f16::from_f32(x)).collect();
        w.add("weights", raw.shape(), &data).unwrap();
        let e = read_curves(&w.finish().unwrap().into_inner(), "odd.vcurve").unwrap_err().to_string();
        assert!(e.contains("the metadata says"), "{e}");
    }
}
