//! Emotions set by the game: neutral, the six basic ones and VRM's relaxed, each with an
//! intensity, mixed and blended over time.
//!
//! A model file may carry an [`EmotionLayer`] (JSON in its `voca.emotions` metadata), fitted by
//! `voca-train fit-emotions` from the emotional teacher. Each emotion is two things:
//! - **articulation**: an affine map of the 50-d code, `z ↦ A z + b`, so a happy line spreads the
//!   lips and a sad one opens less. It acts on the code, before any decoder, so every output of
//!   the model (vertex offsets, ARKit weights, the jaw rotation, visemes) and every model that
//!   shares the code space (the live model copies the default model's decoders) follows it;
//! - **the face**: ARKit weights the emotion holds whatever is said (brows, lids, cheeks, nose,
//!   the mouth corners at rest), added on the head's own ARKit shapes.
//!
//! A mix with intensities `w_k` (each 0…1, their sum at most 1: the rest is neutral) gives the
//! code `z + Σ w_k ((A_k − I) z + b_k)` and the face weights `Σ w_k f_k`: the same convex
//! blend as speaking styles, so a mix lies between its parts and intensity 0 is the model's own
//! face. Styles and emotions combine: the style mix picks the code, the emotion maps it.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::CODE_DIM;

/// The emotions a face can show, neutral first. Their names are VRM 1.0's where VRM has one
/// (`happy`, `angry`, `sad`, `relaxed`, `surprised`, `neutral`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EmotionKind {
    /// No emotion: the model's own face.
    Neutral,
    /// Smiling, cheeks raised, lips spread.
    Happy,
    /// Inner brows raised, mouth corners down, the mouth opens less.
    Sad,
    /// Brows lowered and drawn, lids narrowed, lips tight.
    Angry,
    /// Brows up, eyes wide, the jaw opens more.
    Surprised,
    /// Nose wrinkled, upper lip raised.
    Disgusted,
    /// Brows raised and drawn, eyes wide, lips stretched.
    Afraid,
    /// Lids a little lowered, a slight smile, softer articulation.
    Relaxed,
}

/// Number of emotions a mix holds: every one but neutral.
pub const NUM_EMOTIONS: usize = 7;

impl EmotionKind {
    /// Every emotion, neutral first.
    pub const ALL: [EmotionKind; NUM_EMOTIONS + 1] = [
        EmotionKind::Neutral,
        EmotionKind::Happy,
        EmotionKind::Sad,
        EmotionKind::Angry,
        EmotionKind::Surprised,
        EmotionKind::Disgusted,
        EmotionKind::Afraid,
        EmotionKind::Relaxed,
    ];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            EmotionKind::Neutral => "neutral",
            EmotionKind::Happy => "happy",
            EmotionKind::Sad => "sad",
            EmotionKind::Angry => "angry",
            EmotionKind::Surprised => "surprised",
            EmotionKind::Disgusted => "disgusted",
            EmotionKind::Afraid => "afraid",
            EmotionKind::Relaxed => "relaxed",
        }
    }

    /// Position in an [`EmotionMix`] (`None` for neutral, which is what a mix leaves over).
    pub fn slot(self) -> Option<usize> {
        (self as usize).checked_sub(1)
    }

    /// The emotion of mix slot `k`.
    pub fn of_slot(k: usize) -> Option<EmotionKind> {
        EmotionKind::ALL.get(k + 1).copied()
    }
}

impl fmt::Display for EmotionKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EmotionKind {
    type Err = EmotionError;

    fn from_str(s: &str) -> Result<Self, EmotionError> {
        let s = s.trim().to_ascii_lowercase();
        // common other names, so `joy` or `fear` do what is meant
        let alias = match s.as_str() {
            "joy" | "joyful" => "happy",
            "anger" => "angry",
            "sadness" | "sorrow" => "sad",
            "surprise" => "surprised",
            "disgust" => "disgusted",
            "fear" | "fearful" | "scared" => "afraid",
            "calm" => "relaxed",
            other => other,
        };
        EmotionKind::ALL.into_iter().find(|e| e.name() == alias).ok_or_else(|| EmotionError::Unknown(s.clone()))
    }
}

/// A wrong emotion or mix.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EmotionError {
    /// A name that is no emotion.
    #[error("`{0}` is not an emotion (neutral, happy, sad, angry, surprised, disgusted, afraid, relaxed)")]
    Unknown(String),
    /// An intensity that is not a number in 0…1.
    #[error("intensity `{0}` of `{1}` is not a number from 0 to 1")]
    Intensity(String, String),
    /// Intensities that add up to more than 1.
    #[error("the intensities add up to {0}, more than 1")]
    Sum(f32),
}

/// Intensities of the seven emotions besides neutral, each 0…1, summing to at most 1 (the rest
/// is neutral). The default is neutral.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EmotionMix {
    /// In [`EmotionKind::ALL`] order without neutral: happy, sad, angry, surprised, disgusted,
    /// afraid, relaxed.
    pub weights: [f32; NUM_EMOTIONS],
}

impl EmotionMix {
    /// Neutral: no emotion.
    pub const NEUTRAL: EmotionMix = EmotionMix { weights: [0.0; NUM_EMOTIONS] };

    /// One emotion at `intensity` (clamped to 0…1; neutral gives the neutral mix).
    pub fn one(emotion: EmotionKind, intensity: f32) -> Self {
        let mut m = EmotionMix::NEUTRAL;
        if let Some(k) = emotion.slot() {
            m.weights[k] = if intensity.is_finite() { intensity.clamp(0.0, 1.0) } else { 0.0 };
        }
        m
    }

    /// Checked intensities: each finite and in 0…1, the sum at most 1 (a small excess from
    /// rounding is scaled away).
    pub fn new(weights: [f32; NUM_EMOTIONS]) -> Result<Self, EmotionError> {
        for (k, w) in weights.iter().enumerate() {
            if !(w.is_finite() && (0.0..=1.0).contains(w)) {
                let name = EmotionKind::of_slot(k).map_or("?", EmotionKind::name);
                return Err(EmotionError::Intensity(w.to_string(), name.into()));
            }
        }
        let sum: f32 = weights.iter().sum();
        if sum > 1.0 + 1e-4 {
            return Err(EmotionError::Sum(sum));
        }
        let mut m = EmotionMix { weights };
        if sum > 1.0 {
            m.weights.iter_mut().for_each(|w| *w /= sum);
        }
        Ok(m)
    }

    /// The same mix made valid: non-finite or negative intensities 0, each at most 1, scaled so
    /// they sum to at most 1. What the plugin uses for a component a game set out of range.
    pub fn sanitized(weights: [f32; NUM_EMOTIONS]) -> Self {
        let mut w = weights.map(|x| if x.is_finite() { x.clamp(0.0, 1.0) } else { 0.0 });
        let sum: f32 = w.iter().sum();
        if sum > 1.0 {
            w.iter_mut().for_each(|x| *x /= sum);
        }
        EmotionMix { weights: w }
    }

    /// Intensity of `emotion` (neutral: what the others leave).
    pub fn intensity(&self, emotion: EmotionKind) -> f32 {
        match emotion.slot() {
            Some(k) => self.weights[k],
            None => (1.0 - self.weights.iter().sum::<f32>()).max(0.0),
        }
    }

    /// Whether every intensity is zero.
    pub fn is_neutral(&self) -> bool {
        self.weights.iter().all(|w| *w == 0.0)
    }

    /// Moves each intensity toward `target` by at most `step` (blending over time).
    pub fn step_toward(&mut self, target: &EmotionMix, step: f32) {
        for (w, t) in self.weights.iter_mut().zip(&target.weights) {
            *w += (t - *w).clamp(-step, step);
        }
    }
}

impl FromStr for EmotionMix {
    type Err = EmotionError;

    /// `happy`, `happy:0.7`, or a mix `happy:0.5,surprised:0.3` (an emotion with no intensity
    /// is at 1; `neutral` adds nothing).
    fn from_str(s: &str) -> Result<Self, EmotionError> {
        let mut weights = [0.0f32; NUM_EMOTIONS];
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, value) = match part.split_once(':') {
                Some((n, v)) => (n, Some(v.trim())),
                None => (part, None),
            };
            let emotion: EmotionKind = name.parse()?;
            let intensity = match value {
                None => 1.0,
                Some(v) => v.parse::<f32>().map_err(|_| EmotionError::Intensity(v.into(), emotion.name().into()))?,
            };
            if !(intensity.is_finite() && (0.0..=1.0).contains(&intensity)) {
                return Err(EmotionError::Intensity(intensity.to_string(), emotion.name().into()));
            }
            if let Some(k) = emotion.slot() {
                weights[k] += intensity;
            }
        }
        EmotionMix::new(weights.map(|w| w.min(1.0)))
    }
}

impl fmt::Display for EmotionMix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self
            .weights
            .iter()
            .enumerate()
            .filter(|(_, w)| **w > 0.0)
            .filter_map(|(k, w)| EmotionKind::of_slot(k).map(|e| format!("{e}:{w}")))
            .collect();
        if parts.is_empty() { f.write_str("neutral") } else { f.write_str(&parts.join(",")) }
    }
}

/// One emotion of an [`EmotionLayer`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmotionEntry {
    /// Which emotion.
    pub emotion: EmotionKind,
    /// The articulation map's matrix `A`, row-major `[50 × 50]` (output row, input column).
    pub matrix: Vec<f32>,
    /// Its offset `b` `[50]`.
    pub offset: Vec<f32>,
    /// The face it holds, as ARKit weights in the layer's `arkit_names` order.
    pub face: Vec<f32>,
}

/// The emotions a model file carries (JSON in its `voca.emotions` metadata): see the module
/// documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmotionLayer {
    /// Names of the face weights (the ARKit shape names).
    pub arkit_names: Vec<String>,
    /// The emotions it has (any of the seven besides neutral; one missing stays neutral).
    pub emotions: Vec<EmotionEntry>,
    /// How it was made (teacher, data, fit), free text.
    #[serde(default)]
    pub description: String,
}

impl EmotionLayer {
    /// Checks sizes and values.
    pub fn validate(&self) -> Result<(), String> {
        let mut seen = Vec::new();
        for e in &self.emotions {
            if e.emotion == EmotionKind::Neutral {
                return Err("the emotion layer gives `neutral` a map: neutral is the model itself".into());
            }
            if seen.contains(&e.emotion) {
                return Err(format!("the emotion layer has `{}` twice", e.emotion));
            }
            seen.push(e.emotion);
            if e.matrix.len() != CODE_DIM * CODE_DIM || e.offset.len() != CODE_DIM {
                return Err(format!(
                    "emotion `{}` has a {}-value matrix and a {}-value offset; a code has {CODE_DIM} values",
                    e.emotion,
                    e.matrix.len(),
                    e.offset.len()
                ));
            }
            if e.face.len() != self.arkit_names.len() {
                return Err(format!("emotion `{}` has {} face weights for {} names", e.emotion, e.face.len(), self.arkit_names.len()));
            }
            if e.matrix.iter().chain(&e.offset).chain(&e.face).any(|x| !x.is_finite()) {
                return Err(format!("emotion `{}` has a value that is not finite", e.emotion));
            }
        }
        Ok(())
    }

    /// The entry of `emotion`, when the layer has it.
    pub fn entry(&self, emotion: EmotionKind) -> Option<&EmotionEntry> {
        self.emotions.iter().find(|e| e.emotion == emotion)
    }

    /// The emotions the layer has.
    pub fn kinds(&self) -> impl Iterator<Item = EmotionKind> + '_ {
        self.emotions.iter().map(|e| e.emotion)
    }

    /// Maps one code in place: `z + Σ w_k ((A_k − I) z + b_k)`. A neutral mix leaves it as it is.
    ///
    /// # Panics
    /// If `code` does not have 50 values.
    pub fn apply(&self, mix: &EmotionMix, code: &mut [f32]) {
        assert_eq!(code.len(), CODE_DIM, "a code has {CODE_DIM} values");
        if mix.is_neutral() {
            return;
        }
        let z: [f32; CODE_DIM] = std::array::from_fn(|i| code[i]);
        for e in &self.emotions {
            let Some(k) = e.emotion.slot() else { continue };
            let w = mix.weights[k];
            if w == 0.0 {
                continue;
            }
            for (i, out) in code.iter_mut().enumerate() {
                let row = &e.matrix[i * CODE_DIM..(i + 1) * CODE_DIM];
                let mapped: f32 = row.iter().zip(&z).map(|(a, x)| a * x).sum::<f32>() + e.offset[i];
                *out += w * (mapped - z[i]);
            }
        }
    }

    /// Maps every row of a clip of codes `[T, 50]` in place.
    pub fn apply_clip(&self, mix: &EmotionMix, codes: &mut ndarray::Array2<f32>) {
        for mut row in codes.rows_mut() {
            if let Some(s) = row.as_slice_mut() {
                self.apply(mix, s);
            } else {
                let mut v = row.to_vec();
                self.apply(mix, &mut v);
                row.assign(&ndarray::ArrayView1::from(&v));
            }
        }
    }

    /// The face weights of a mix, `Σ w_k f_k`, in `arkit_names` order.
    pub fn face(&self, mix: &EmotionMix) -> Vec<f32> {
        let mut out = vec![0.0; self.arkit_names.len()];
        for e in &self.emotions {
            let Some(k) = e.emotion.slot() else { continue };
            let w = mix.weights[k];
            if w != 0.0 {
                out.iter_mut().zip(&e.face).for_each(|(o, f)| *o += w * f);
            }
        }
        out
    }

    /// Face weights of one emotion at intensity 1, with their names, for shapes that move (what
    /// a face builder turns into one morph target per emotion).
    pub fn face_of(&self, emotion: EmotionKind) -> Vec<(&str, f32)> {
        self.entry(emotion)
            .map(|e| self.arkit_names.iter().zip(&e.face).filter(|(_, w)| **w != 0.0).map(|(n, w)| (n.as_str(), *w)).collect())
            .unwrap_or_default()
    }

    /// Adds the face of a mix to ARKit weights named `names` (weights whose name the layer does
    /// not have are left alone; each result is clamped to 0…1, as ARKit weights are).
    pub fn add_face(&self, mix: &EmotionMix, names: &[String], weights: &mut [f32]) {
        if mix.is_neutral() {
            return;
        }
        let face = self.face(mix);
        for (n, w) in names.iter().zip(weights.iter_mut()) {
            if let Some(k) = self.arkit_names.iter().position(|a| a == n) {
                *w = (*w + face[k]).clamp(0.0, 1.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layer() -> EmotionLayer {
        let mut matrix = vec![0.0; CODE_DIM * CODE_DIM];
        for i in 0..CODE_DIM {
            matrix[i * CODE_DIM + i] = 2.0;
        }
        EmotionLayer {
            arkit_names: vec!["browInnerUp".into(), "mouthSmileLeft".into()],
            emotions: vec![
                EmotionEntry { emotion: EmotionKind::Happy, matrix: matrix.clone(), offset: vec![1.0; CODE_DIM], face: vec![0.0, 0.6] },
                EmotionEntry { emotion: EmotionKind::Sad, matrix, offset: vec![0.0; CODE_DIM], face: vec![0.8, 0.0] },
            ],
            description: String::new(),
        }
    }

    #[test]
    fn mixes_parse_print_and_are_checked() {
        let m: EmotionMix = "happy:0.7".parse().unwrap();
        assert_eq!(m.intensity(EmotionKind::Happy), 0.7);
        assert!((m.intensity(EmotionKind::Neutral) - 0.3).abs() < 1e-6);
        assert_eq!(m.to_string(), "happy:0.7");
        let m: EmotionMix = "Joy:0.5, fear:0.25".parse().unwrap();
        assert_eq!((m.intensity(EmotionKind::Happy), m.intensity(EmotionKind::Afraid)), (0.5, 0.25));
        assert_eq!("surprised".parse::<EmotionMix>().unwrap().intensity(EmotionKind::Surprised), 1.0);
        assert!("neutral".parse::<EmotionMix>().unwrap().is_neutral());
        assert!(matches!("grumpy:1".parse::<EmotionMix>(), Err(EmotionError::Unknown(_))));
        assert!(matches!("happy:1.5".parse::<EmotionMix>(), Err(EmotionError::Intensity(..))));
        assert!(matches!("happy:x".parse::<EmotionMix>(), Err(EmotionError::Intensity(..))));
        assert!(matches!("happy:0.8,sad:0.8".parse::<EmotionMix>(), Err(EmotionError::Sum(_))));
        assert!(matches!("happy:NaN".parse::<EmotionMix>(), Err(EmotionError::Intensity(..))));
        let s = EmotionMix::sanitized([f32::NAN, -1.0, 3.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.weights[..4], [0.0, 0.0, 0.5, 0.5]);
    }

    #[test]
    fn the_layer_maps_codes_convexly_and_adds_its_faces() {
        let l = layer();
        l.validate().unwrap();
        let mut z = vec![0.5f32; CODE_DIM];
        l.apply(&EmotionMix::NEUTRAL, &mut z);
        assert_eq!(z, vec![0.5; CODE_DIM]);
        // happy at 1: 2z + 1 = 2.0; at 0.5 halfway: 1.25; with sad 0.5 too: 0.5 + 0.75 + 0.25
        l.apply(&EmotionMix::one(EmotionKind::Happy, 1.0), &mut z);
        assert!(z.iter().all(|x| (x - 2.0).abs() < 1e-6));
        let mut z = vec![0.5f32; CODE_DIM];
        l.apply(&EmotionMix::one(EmotionKind::Happy, 0.5), &mut z);
        assert!(z.iter().all(|x| (x - 1.25).abs() < 1e-6));
        let mut z = vec![0.5f32; CODE_DIM];
        l.apply(&"happy:0.5,sad:0.5".parse().unwrap(), &mut z);
        assert!(z.iter().all(|x| (x - 1.5).abs() < 1e-6), "{z:?}");
        // an emotion the layer lacks stays neutral
        let mut z = vec![0.5f32; CODE_DIM];
        l.apply(&EmotionMix::one(EmotionKind::Angry, 1.0), &mut z);
        assert_eq!(z, vec![0.5; CODE_DIM]);
        assert_eq!(l.face(&"happy:0.5,sad:0.25".parse().unwrap()), vec![0.2, 0.3]);
        let names = vec!["mouthSmileLeft".to_string(), "jawOpen".to_string()];
        let mut w = vec![0.7, 0.4];
        l.add_face(&EmotionMix::one(EmotionKind::Happy, 1.0), &names, &mut w);
        assert_eq!(w, vec![1.0, 0.4]);
        assert_eq!(l.face_of(EmotionKind::Sad), vec![("browInnerUp", 0.8)]);
    }

    #[test]
    fn bad_layers_are_refused() {
        let mut l = layer();
        l.emotions[1].emotion = EmotionKind::Happy;
        assert!(l.validate().unwrap_err().contains("twice"));
        let mut l = layer();
        l.emotions[0].offset.pop();
        assert!(l.validate().is_err());
        let mut l = layer();
        l.emotions[0].face[0] = f32::INFINITY;
        assert!(l.validate().is_err());
        let mut l = layer();
        l.emotions[0].emotion = EmotionKind::Neutral;
        assert!(l.validate().is_err());
    }

    #[test]
    fn blending_steps_toward_the_target() {
        let mut m = EmotionMix::NEUTRAL;
        let target = EmotionMix::one(EmotionKind::Sad, 1.0);
        m.step_toward(&target, 0.25);
        assert_eq!(m.intensity(EmotionKind::Sad), 0.25);
        for _ in 0..10 {
            m.step_toward(&target, 0.25);
        }
        assert_eq!(m, target);
    }
}
