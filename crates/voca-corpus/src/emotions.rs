//! The teacher's emotions: how each of the seven emotions besides neutral changes a speaking
//! face, as a recipe on the ARKit shapes.
//!
//! An emotion is two things, both scaled by its intensity:
//! - **a face it holds** whatever is said: brows, lids, cheeks, nose and the mouth corners, as
//!   ARKit weights (after Ekman's action units: happy AU6+12, sad AU1+4+15, angry AU4+5+7+23,
//!   surprised AU1+2+5+26, disgusted AU9+10, afraid AU1+2+4+5+20, and VRM's relaxed);
//! - **articulation**: gains on the style's jaw, lip, rounding and spreading channels (a happy
//!   line spreads the lips, a sad one opens less, a surprised one more).
//!
//! Seals keep priority: at a bilabial closure or a labiodental tuck the face's lip-parting
//! shapes are released and the closure is solved on top of everything else the frame does
//! ([`Teacher::render_with_face`]), so /p b m/ still seal under every emotion.

use voca::emotion::EmotionKind;
use voca::head::ARKIT_52;

use crate::styles::Style;
use crate::teacher::{LIP_PARTING, NUM_WEIGHTS, Teacher, Weights, arkit};

/// How one emotion changes the teacher's face.
#[derive(Clone, Debug, PartialEq)]
pub struct EmotionRecipe {
    /// Which emotion.
    pub emotion: EmotionKind,
    /// The face it holds: ARKit shape names (a name without `Left`/`Right` whose sided shapes
    /// exist means both sides) and weights at intensity 1.
    pub face: &'static [(&'static str, f32)],
    /// Gain on the jaw opening of every phone.
    pub jaw_gain: f32,
    /// Gain on the lip-only opening of open vowels.
    pub lip_gain: f32,
    /// Gain on rounding and funnelling.
    pub round_gain: f32,
    /// Gain on spreading.
    pub spread_gain: f32,
    /// Gain on the style's smoothness (softer, slower articulation above 1).
    pub smoothness_gain: f32,
}

/// The seven recipes, in [`EmotionKind::ALL`] order without neutral.
pub fn recipes() -> Vec<EmotionRecipe> {
    let r = |emotion, face, jaw_gain, lip_gain, round_gain, spread_gain, smoothness_gain| EmotionRecipe {
        emotion,
        face,
        jaw_gain,
        lip_gain,
        round_gain,
        spread_gain,
        smoothness_gain,
    };
    vec![
        r(
            EmotionKind::Happy,
            &[("mouthSmile", 0.6), ("cheekSquint", 0.5), ("eyeSquint", 0.3), ("mouthDimple", 0.15), ("browOuterUp", 0.1)],
            1.0,
            1.05,
            0.8,
            1.4,
            1.0,
        ),
        r(
            EmotionKind::Sad,
            &[
                ("browInnerUp", 0.75),
                ("browDown", 0.15),
                ("mouthFrown", 0.6),
                ("mouthShrugLower", 0.15),
                ("eyeSquint", 0.1),
                ("eyeBlink", 0.1),
            ],
            0.7,
            0.7,
            1.0,
            0.8,
            1.15,
        ),
        r(
            EmotionKind::Angry,
            &[("browDown", 0.85), ("eyeSquint", 0.35), ("eyeWide", 0.1), ("noseSneer", 0.3), ("mouthPress", 0.25), ("mouthFrown", 0.2)],
            0.85,
            1.1,
            0.9,
            1.1,
            0.9,
        ),
        r(EmotionKind::Surprised, &[("browInnerUp", 0.8), ("browOuterUp", 0.8), ("eyeWide", 0.6)], 1.3, 1.2, 1.1, 1.0, 1.0),
        r(
            EmotionKind::Disgusted,
            &[
                ("noseSneer", 0.75),
                ("mouthUpperUp", 0.3),
                ("browDown", 0.45),
                ("cheekSquint", 0.35),
                ("eyeSquint", 0.3),
                ("mouthFrown", 0.2),
            ],
            0.85,
            0.9,
            0.8,
            1.0,
            1.0,
        ),
        r(
            EmotionKind::Afraid,
            &[("browInnerUp", 0.9), ("browOuterUp", 0.35), ("browDown", 0.2), ("eyeWide", 0.7), ("mouthStretch", 0.35)],
            0.9,
            0.95,
            0.9,
            1.25,
            0.9,
        ),
        r(EmotionKind::Relaxed, &[("eyeBlink", 0.2), ("mouthSmile", 0.2), ("cheekSquint", 0.1)], 0.9, 0.9, 1.0, 1.0, 1.15),
    ]
}

/// The recipe of `emotion` (`None` for neutral).
pub fn recipe(emotion: EmotionKind) -> Option<EmotionRecipe> {
    recipes().into_iter().find(|r| r.emotion == emotion)
}

impl EmotionRecipe {
    /// The face at `intensity` (0…1) as ARKit weights in [`ARKIT_52`] order.
    pub fn face_weights(&self, intensity: f32) -> Weights {
        let mut w = [0.0f32; NUM_WEIGHTS];
        let k = intensity.clamp(0.0, 1.0);
        for &(name, v) in self.face {
            let sided = [format!("{name}Left"), format!("{name}Right")];
            if ARKIT_52.contains(&name) {
                w[arkit(name)] = (v * k).clamp(0.0, 1.0);
            } else {
                for n in &sided {
                    w[arkit(n)] = (v * k).clamp(0.0, 1.0);
                }
            }
        }
        w
    }

    /// The part of the face that does not part the lips ([`EmotionRecipe::face_weights`] less
    /// the upper lip's raise, the lower lip's drop and the stretch): what a model holds whatever
    /// the code does, so an emotion's held face never fights a seal. The rest of the face is
    /// speech, made by the code (and released at seals by the teacher).
    pub fn held_face(&self, intensity: f32) -> Weights {
        let mut w = self.face_weights(intensity);
        for name in LIP_PARTING {
            w[arkit(name)] = 0.0;
        }
        w
    }

    /// The teacher's face for `phones` in `style` under this emotion at `intensity` (0…1): the
    /// style's articulation scaled by the emotion's gains and the emotion's face held under the
    /// speech, with lip seals solved on top of it (so bilabials still seal and /f v/ still tuck).
    pub fn render(&self, teacher: &Teacher, phones: &[crate::PhoneSeg], duration: f64, style: &Style, intensity: f32) -> Vec<Weights> {
        teacher.render_with_face(phones, duration, &self.style(style, intensity), &self.face_weights(intensity))
    }

    /// `style` with this emotion's articulation gains at `intensity` (each gain moves from 1 to
    /// its value as the intensity goes from 0 to 1).
    pub fn style(&self, style: &Style, intensity: f32) -> Style {
        let k = intensity.clamp(0.0, 1.0);
        let g = |gain: f32| 1.0 + k * (gain - 1.0);
        Style {
            jaw_gain: style.jaw_gain * g(self.jaw_gain),
            lip_gain: style.lip_gain * g(self.lip_gain),
            round_gain: style.round_gain * g(self.round_gain),
            spread_gain: style.spread_gain * g(self.spread_gain),
            smoothness_s: style.smoothness_s * g(self.smoothness_gain),
            ..style.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::styles::default_styles;
    use crate::teacher::FPS;
    use crate::{Phone, PhoneSeg};

    fn seg(v: &[(f64, f64, Phone)]) -> Vec<PhoneSeg> {
        v.iter().map(|&(start, end, phone)| PhoneSeg { start, end, phone }).collect()
    }

    #[test]
    fn every_emotion_but_neutral_has_a_recipe_on_real_shapes() {
        let all = recipes();
        assert_eq!(all.len(), voca::emotion::NUM_EMOTIONS);
        for (k, r) in all.iter().enumerate() {
            assert_eq!(Some(r.emotion), EmotionKind::of_slot(k));
            let w = r.face_weights(1.0);
            assert!(w.iter().any(|x| *x > 0.0), "{} holds no face", r.emotion);
            assert_eq!(r.face_weights(0.0), [0.0; NUM_WEIGHTS]);
        }
        assert!(recipe(EmotionKind::Neutral).is_none());
    }

    /// "… bilabials still seal and open vowels still open", in the teacher: under every emotion
    /// at intensity 1, the lips of "a mama" meet at each /m/ and part at each /aa/.
    #[test]
    fn under_every_emotion_bilabials_seal_and_open_vowels_open() {
        let t = Teacher::for_default_head().unwrap();
        let p = seg(&[
            (0.0, 0.3, Phone::Sil),
            (0.3, 0.45, Phone::AA),
            (0.45, 0.53, Phone::M),
            (0.53, 0.7, Phone::AA),
            (0.7, 0.78, Phone::M),
            (0.78, 0.95, Phone::AA),
            (0.95, 1.4, Phone::Sil),
        ]);
        let style = &default_styles()[0];
        let neutral = t.render(&p, 1.4, style);
        let at = |s: f64| (s * FPS).round() as usize;
        let rest = t.lip_gap_mm(&[0.0; NUM_WEIGHTS]);
        for r in recipes() {
            let f = r.render(&t, &p, 1.4, style, 1.0);
            for m in [0.49, 0.74] {
                let g = t.lip_gap_mm(&f[at(m)]);
                assert!(g < 0.5, "{}: the lips are {g:.2} mm apart at the /m/ at {m} s", r.emotion);
            }
            for a in [0.62, 0.87] {
                let (g, n) = (t.lip_gap_mm(&f[at(a)]), t.lip_gap_mm(&neutral[at(a)]));
                assert!(g > rest + 0.4 * (n - rest), "{}: /aa/ opens {g:.2} mm against neutral {n:.2} (rest {rest:.2})", r.emotion);
            }
            // the face is held in the silence after the line
            let held = f[at(1.3)];
            for (name, _) in r.face {
                let v = if ARKIT_52.contains(name) { held[arkit(name)] } else { held[arkit(&format!("{name}Left"))] };
                assert!(v > 0.05, "{}: `{name}` not held in silence ({v})", r.emotion);
            }
        }
        // articulation changes as described: sad opens less, surprised more, happy spreads
        let gap = |e: EmotionKind| t.lip_gap_mm(&recipe(e).unwrap().render(&t, &p, 1.4, style, 1.0)[at(0.62)]);
        let n = t.lip_gap_mm(&neutral[at(0.62)]);
        assert!(
            gap(EmotionKind::Sad) < n && gap(EmotionKind::Surprised) > n,
            "sad {} neutral {n} surprised {}",
            gap(EmotionKind::Sad),
            gap(EmotionKind::Surprised)
        );
    }
}
