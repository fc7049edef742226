//! Writing baked clips: `.npy` vertex arrays, per-frame `.json` and glTF binary `.glb`
//! ([`glb`]); mouth tracks for other tools (Rhubarb's formats, viseme curves, Live Link Face
//! CSV: [`tracks`]).

pub mod glb;
pub mod tracks;

use std::path::Path;

use ndarray::{Array1, Array2, Array3};
use serde::Serialize;

use crate::anim::CodeClip;
use crate::emotion::{EmotionLayer, EmotionMix};
use crate::head::{FaceParams, HeadError, HeadModel, Pose};
use crate::net::{StyleMix, VocaModel};

pub use glb::{GlbOptions, MorphTargets, clip_glb, head_glb, top4_weights, vertex_normals};

/// Errors writing a bake.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The model's output does not fit the head.
    #[error("model `{model_head}` moves {model} vertices but head `{head}` has {head_vertices}")]
    Topology {
        /// The head the model was trained on.
        model_head: String,
        /// Vertices the model predicts.
        model: usize,
        /// Head name.
        head: String,
        /// Vertices of the head.
        head_vertices: usize,
    },
    /// Posing the head failed.
    #[error(transparent)]
    Head(#[from] HeadError),
    /// Serialising failed.
    #[error("{0}")]
    Json(String),
    /// The clip has no frames to write.
    #[error("the clip has no frames")]
    EmptyClip,
    /// ARKit morph targets were asked for, but the model or the head has none to give.
    #[error("cannot write ARKit morph targets: {0}")]
    NoExpressions(String),
    /// The data cannot be written as glTF.
    #[error("cannot write glTF: {0}")]
    Gltf(String),
    /// An emotion was asked for, but the model has none, or the output cannot hold it.
    #[error("cannot bake an emotion: {0}")]
    Emotion(String),
}

/// Identity, pose, style and emotion for a bake.
#[derive(Clone, Debug, Default)]
pub struct BakeSettings {
    /// Style mix.
    pub style: StyleMix,
    /// Identity coefficients.
    pub shape: Vec<f32>,
    /// Pose of every frame.
    pub pose: Pose,
    /// Emotion held over the whole line ([`crate::emotion`]; the model must have emotions
    /// unless it is neutral).
    pub emotion: EmotionMix,
}

impl BakeSettings {
    /// The model's emotion layer when the settings' emotion is not neutral (an error when the
    /// model has none).
    pub fn emotion_layer<'m>(&self, model: &'m VocaModel) -> Result<Option<&'m EmotionLayer>, ExportError> {
        if self.emotion.is_neutral() {
            return Ok(None);
        }
        match model.emotions() {
            Some(layer) => Ok(Some(layer.as_ref())),
            None => Err(ExportError::Emotion(format!(
                "the model (head `{}`) has no emotions; `voca-train fit-emotions` gives it them",
                model.meta().head
            ))),
        }
    }

    /// Codes `[T, 50]` of every frame in the settings' style, under its emotion's articulation.
    pub fn codes(&self, clip: &CodeClip, model: &VocaModel) -> Result<Array2<f32>, ExportError> {
        let mut mixed = clip.mixed(&self.style);
        if let Some(layer) = self.emotion_layer(model)? {
            layer.apply_clip(&self.emotion, &mut mixed);
        }
        Ok(mixed)
    }

    /// Codes of all 8 styles `[T, 8, 50]` under the emotion's articulation (the map is affine,
    /// so mixing these gives [`BakeSettings::codes`]).
    pub fn style_codes(&self, clip: &CodeClip, model: &VocaModel) -> Result<Array3<f32>, ExportError> {
        let mut codes = clip.codes.clone();
        if let Some(layer) = self.emotion_layer(model)? {
            for mut frame in codes.outer_iter_mut() {
                let mut rows = frame.to_owned();
                layer.apply_clip(&self.emotion, &mut rows);
                frame.assign(&rows);
            }
        }
        Ok(codes)
    }

    /// The face the emotion holds, as weights for the shapes `names` (zero for a name the layer
    /// does not have; all zero when neutral). Added to the ARKit weights of every frame.
    pub fn emotion_face(&self, model: &VocaModel, names: &[String]) -> Result<Vec<f32>, ExportError> {
        let mut out = vec![0.0; names.len()];
        if let Some(layer) = self.emotion_layer(model)? {
            let face = layer.face(&self.emotion);
            for (o, n) in out.iter_mut().zip(names) {
                if let Some(k) = layer.arkit_names.iter().position(|a| a == n) {
                    *o = face[k];
                }
            }
        }
        Ok(out)
    }
}

/// Checks that a model's offsets are for this head's topology.
pub fn check_topology(model: &VocaModel, head: &HeadModel) -> Result<(), ExportError> {
    if model.meta().vertex_count != head.vertex_count() {
        return Err(ExportError::Topology {
            model_head: model.meta().head.clone(),
            model: model.meta().vertex_count,
            head: head.name.clone(),
            head_vertices: head.vertex_count(),
        });
    }
    Ok(())
}

/// Vertex positions `[T, N, 3]` of every frame, in the head file's vertex order.
pub fn clip_vertices(clip: &CodeClip, model: &VocaModel, head: &HeadModel, settings: &BakeSettings) -> Result<Array3<f32>, ExportError> {
    check_topology(model, head)?;
    let mixed = settings.codes(clip, model)?;
    let face = settings.emotion_face(model, &head.expression.names)?;
    let face: &[f32] = if face.iter().any(|x| *x != 0.0) { &face } else { &[] };
    let offsets = model.decode_clip(&mixed);
    let n = head.vertex_count();
    let mut out = Array3::zeros((clip.frames(), n, 3));
    for (t, off) in offsets.outer_iter().enumerate() {
        let v = head.vertices(&FaceParams { shape: &settings.shape, expression: face, offsets: Some(off), pose: settings.pose })?;
        out.index_axis_mut(ndarray::Axis(0), t).assign(&v);
    }
    Ok(out)
}

/// Vertex positions `[T, N, 3]` of every frame as the head's own ARKit shapes show the model's
/// ARKit output (clamped to 0…1, as the plugin writes it on an ARKit character): what an ARKit
/// character shows, on the head's topology (which need not be the model's).
pub fn clip_arkit_vertices(
    clip: &CodeClip,
    model: &VocaModel,
    head: &HeadModel,
    settings: &BakeSettings,
) -> Result<Array3<f32>, ExportError> {
    let names = &model.meta().arkit_names;
    if names.is_empty() {
        return Err(ExportError::NoExpressions("the model has no ARKit expression output".into()));
    }
    let slots: Vec<Option<usize>> = names.iter().map(|n| head.expression.index(n)).collect();
    if slots.iter().all(Option::is_none) {
        return Err(ExportError::NoExpressions(format!("none of the model's ARKit names is an expression shape of head `{}`", head.name)));
    }
    let mixed = settings.codes(clip, model)?;
    let face = settings.emotion_face(model, names)?;
    let mut out = Array3::zeros((clip.frames(), head.vertex_count(), 3));
    let mut expression = vec![0.0f32; head.expression.len()];
    for (t, code) in mixed.outer_iter().enumerate() {
        let w = model.decode_arkit(code.as_standard_layout().view());
        expression.iter_mut().for_each(|x| *x = 0.0);
        for (j, slot) in slots.iter().enumerate() {
            if let Some(k) = slot {
                expression[*k] = (w[j] + face[j]).clamp(0.0, 1.0);
            }
        }
        let v = head.vertices(&FaceParams { shape: &settings.shape, expression: &expression, offsets: None, pose: settings.pose })?;
        out.index_axis_mut(ndarray::Axis(0), t).assign(&v);
    }
    Ok(out)
}

/// `.npy` bytes of float32 `[T, N, 3]` vertex positions.
pub fn vertices_npy(vertices: &Array3<f32>) -> Vec<u8> {
    let (t, n, c) = vertices.dim();
    crate::npy::encode(&[t, n, c], vertices.as_standard_layout().as_slice().expect("standard layout"))
}

#[derive(Serialize)]
struct JsonFrame<'a> {
    time: f32,
    codes: Vec<Vec<f32>>,
    code: Vec<f32>,
    expressions: serde_json::Map<String, serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    jaw: Option<[f32; 3]>,
    #[serde(skip)]
    _p: std::marker::PhantomData<&'a ()>,
}

#[derive(Serialize)]
struct JsonClip<'a> {
    fps: f32,
    duration: f32,
    frames: usize,
    encoder: &'a str,
    styles: &'a [String],
    style_weights: &'a [f32],
    emotion: String,
    expression_names: &'a [String],
    data: Vec<JsonFrame<'a>>,
}

/// Per-frame JSON: time, the codes of the 8 styles, the mixed code, and the model's
/// expression weights by name (and jaw rotation, when the model has it).
pub fn clip_json(clip: &CodeClip, model: &VocaModel, settings: &BakeSettings) -> Result<String, ExportError> {
    let meta = model.meta();
    let style = &settings.style;
    let mixed = settings.codes(clip, model)?;
    let face = settings.emotion_face(model, &meta.arkit_names)?;
    let round = |x: f32| (x * 1e5).round() / 1e5;
    let data = (0..clip.frames())
        .map(|t| {
            let code: Array1<f32> = mixed.row(t).to_owned();
            let mut weights = model.decode_arkit(code.view());
            if settings.emotion_layer(model).ok().flatten().is_some() {
                weights.iter_mut().zip(&face).for_each(|(w, f)| *w = (*w + f).clamp(0.0, 1.0));
            }
            let expressions =
                meta.arkit_names.iter().zip(weights.iter()).map(|(n, &w)| (n.clone(), serde_json::Value::from(round(w) as f64))).collect();
            JsonFrame {
                time: t as f32 / clip.fps,
                codes: clip.frame(t).outer_iter().map(|r| r.iter().map(|&x| round(x)).collect()).collect(),
                code: code.iter().map(|&x| round(x)).collect(),
                expressions,
                jaw: model.decode_jaw(code.view()),
                _p: std::marker::PhantomData,
            }
        })
        .collect();
    let out = JsonClip {
        fps: clip.fps,
        duration: clip.duration,
        frames: clip.frames(),
        encoder: &meta.encoder,
        styles: &meta.styles,
        style_weights: style.weights(),
        emotion: settings.emotion.to_string(),
        expression_names: &meta.arkit_names,
        data,
    };
    serde_json::to_string(&out).map_err(|e| ExportError::Json(e.to_string()))
}

/// Writes bytes to a file, creating parent folders. The bytes go to a temporary file beside it
/// first, renamed over `path` once all are written: a reader (a game hot-reloading its assets)
/// never sees half a file, and a run cut short leaves the earlier output whole.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    use std::io::Write as _;
    let io = |source| ExportError::Io { path: path.display().to_string(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.part", std::process::id()));
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_data()
    });
    if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_replaced_whole_and_a_failed_write_leaves_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("lines/a.glb");
        write_file(&out, b"first").unwrap();
        write_file(&out, b"second, longer").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"second, longer");
        // a folder where the file should go: the rename fails, the old output and the folder stay
        let blocked = dir.path().join("lines/b.glb");
        std::fs::create_dir_all(blocked.join("x")).unwrap();
        assert!(write_file(&blocked, b"new").is_err());
        assert!(blocked.join("x").is_dir());
        let names: Vec<_> = std::fs::read_dir(dir.path().join("lines")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "no temporary file left behind: {names:?}");
    }
}
