//! Clips of codes: the result of inference on a voice line, sampled at any time.
//!
//! A [`CodeClip`] keeps the codes of all 8 styles (`[T, 8, 50]` at 60 fps), so the style can
//! change at playback without new inference, and optionally the line's prosody.

use std::sync::Arc;

use ndarray::{Array1, Array2, Array3, ArrayView2};

use crate::net::StyleMix;
use crate::prosody::Prosody;
use crate::{CODE_DIM, FPS, NUM_STYLES};

/// Codes of the 8 styles for one voice line, at 60 fps.
#[derive(Clone, Debug, PartialEq)]
pub struct CodeClip {
    /// `[T, 8, 50]`.
    pub codes: Array3<f32>,
    /// Frames per second (60).
    pub fps: f32,
    /// Duration of the audio, seconds.
    pub duration: f32,
    /// The line's prosody (head nods and brow raises on its stressed syllables), when it was
    /// analysed from the audio; `None` for clips read from bakes.
    pub prosody: Option<Arc<Prosody>>,
}

impl CodeClip {
    /// Wraps codes `[T, 8, 50]` at 60 fps.
    pub fn new(codes: Array3<f32>, duration: f32) -> Self {
        assert_eq!(codes.dim().1, NUM_STYLES);
        assert_eq!(codes.dim().2, CODE_DIM);
        CodeClip { codes, fps: FPS, duration, prosody: None }
    }

    /// The same clip with the line's prosody.
    pub fn with_prosody(mut self, prosody: impl Into<Arc<Prosody>>) -> Self {
        self.prosody = Some(prosody.into());
        self
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.codes.dim().0
    }

    /// Codes of all styles at frame `i`, `[8, 50]`.
    pub fn frame(&self, i: usize) -> ArrayView2<'_, f32> {
        self.codes.index_axis(ndarray::Axis(0), i)
    }

    /// Mixed codes of every frame, `[T, 50]`.
    pub fn mixed(&self, style: &StyleMix) -> Array2<f32> {
        style.mix(self.codes.view())
    }

    /// The mixed code at time `t` seconds, linearly interpolated between frames; before the
    /// start and after the end the code is zero (the neutral face).
    pub fn sample(&self, t: f32, style: &StyleMix) -> Array1<f32> {
        let mut out = Array1::zeros(CODE_DIM);
        self.sample_into(t, style, &mut out);
        out
    }

    /// As [`CodeClip::sample`], into an existing buffer.
    pub fn sample_into(&self, t: f32, style: &StyleMix, out: &mut Array1<f32>) {
        out.fill(0.0);
        let Some((i0, i1, a)) = crate::frame_pair(t, self.fps, self.duration, self.frames()) else { return };
        let mut tmp = Array1::zeros(CODE_DIM);
        style.mix_frame(self.frame(i0), out.view_mut());
        if a > 0.0 && i1 != i0 {
            style.mix_frame(self.frame(i1), tmp.view_mut());
            *out *= 1.0 - a;
            out.scaled_add(a, &tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_interpolates_and_is_neutral_outside() {
        let codes = Array3::from_shape_fn((3, 8, 50), |(t, k, _)| (t * 10 + k) as f32);
        let clip = CodeClip::new(codes, 3.0 / 60.0);
        let s = StyleMix::one_hot(1).unwrap();
        assert_eq!(clip.sample(0.0, &s)[0], 1.0);
        assert!((clip.sample(0.5 / 60.0, &s)[0] - 6.0).abs() < 1e-5);
        assert_eq!(clip.sample(-0.1, &s)[0], 0.0);
        assert_eq!(clip.sample(1.0, &s)[0], 0.0);
        assert_eq!(clip.sample(f32::NAN, &s)[0], 0.0);
    }
}
