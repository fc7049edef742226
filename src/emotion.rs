//! Emotions set by the game: [`Emotion`] on a face, blended in over time.
//!
//! What an emotion does comes from the model file ([`voca::emotion`]): an articulation map of
//! the code (a happy line spreads the lips, a sad one opens less; bilabials still seal) and the
//! face it holds on the head's ARKit shapes (brows, lids, cheeks, nose, mouth corners), held in
//! silence too. The sampling step maps each frame's code, so every face kind follows: talking
//! heads, ARKit characters, viseme rigs, sprite mouths, jaw bones and VRM avatars.

use std::str::FromStr;

use bevy::prelude::*;

pub use voca::emotion::{EmotionKind, EmotionMix, NUM_EMOTIONS};

/// How long a change of [`Emotion`] takes to blend in by default, seconds.
pub const EMOTION_BLEND_SECONDS: f32 = 0.5;

/// The emotion a face shows, with an intensity, as the game sets it: neutral, the six basic
/// emotions and VRM's relaxed, or a mix of them. Styles and emotions combine. A change blends in
/// over [`Emotion::blend_seconds`]. A face without this component is neutral.
///
/// ```
/// use bevy_voca::prelude::*;
/// let glad = Emotion::new(EmotionKind::Happy, 0.7);
/// let mixed: Emotion = "sad:0.5,afraid:0.3".parse().unwrap();
/// assert_eq!(mixed.target().intensity(EmotionKind::Afraid), 0.3);
/// # let _ = glad;
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Default, Debug)]
pub struct Emotion {
    /// Target intensities in [`EmotionKind::ALL`] order without neutral (happy, sad, angry,
    /// surprised, disgusted, afraid, relaxed), each 0…1, summing to at most 1; values out of
    /// range are made valid when used ([`EmotionMix::sanitized`]).
    pub intensities: [f32; NUM_EMOTIONS],
    /// Seconds a change takes to blend in (0: at once).
    pub blend_seconds: f32,
}

impl Default for Emotion {
    fn default() -> Self {
        Emotion { intensities: [0.0; NUM_EMOTIONS], blend_seconds: EMOTION_BLEND_SECONDS }
    }
}

impl Emotion {
    /// Neutral.
    pub fn neutral() -> Self {
        Emotion::default()
    }

    /// One emotion at `intensity` (0…1).
    pub fn new(kind: EmotionKind, intensity: f32) -> Self {
        Emotion::from_mix(EmotionMix::one(kind, intensity))
    }

    /// A mix of emotions.
    pub fn from_mix(mix: EmotionMix) -> Self {
        Emotion { intensities: mix.weights, ..Default::default() }
    }

    /// The same emotion, blended in over `seconds`.
    pub fn with_blend_seconds(mut self, seconds: f32) -> Self {
        self.blend_seconds = seconds;
        self
    }

    /// The valid mix this component asks for.
    pub fn target(&self) -> EmotionMix {
        EmotionMix::sanitized(self.intensities)
    }
}

impl FromStr for Emotion {
    type Err = voca::emotion::EmotionError;

    /// `happy`, `happy:0.7` or `sad:0.5,afraid:0.3`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.parse().map(Emotion::from_mix)
    }
}

/// Moves a face's emotion in use (`current`, intensities) toward its [`Emotion`] by one frame,
/// and gives it as a mix.
pub(crate) fn blend(current: &mut [f32; NUM_EMOTIONS], emotion: Option<&Emotion>, dt: f32) -> EmotionMix {
    let target = emotion.map(Emotion::target).unwrap_or_default();
    let seconds = emotion.map_or(EMOTION_BLEND_SECONDS, |e| e.blend_seconds);
    let step = if seconds.is_finite() && seconds > 0.0 { dt / seconds } else { 1.0 };
    let mut mix = EmotionMix::sanitized(*current);
    mix.step_toward(&target, step.max(0.0));
    *current = mix.weights;
    mix
}
