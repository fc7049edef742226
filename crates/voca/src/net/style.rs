//! Speaking styles: convex mixes of the codes of the 8 one-hot styles.
//!
//! The style one-hot enters the network before its non-linear layers, so a blended one-hot
//! is not what the paper mixes. A mix is the convex combination of the codes of the 8
//! one-hot styles, which the decoder, being linear, turns into the same mix of vertices.

use ndarray::{Array2, ArrayView3};
use thiserror::Error;

use crate::NUM_STYLES;

/// Invalid style weights.
#[derive(Debug, Error, PartialEq)]
pub enum StyleError {
    /// Wrong number of weights.
    #[error("a style mix needs {NUM_STYLES} weights, got {0}")]
    Count(usize),
    /// A weight is negative or not finite.
    #[error("style weight {index} is {value}; weights must be finite and ≥ 0")]
    Weight {
        /// Which weight.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// All weights are zero.
    #[error("style weights sum to zero")]
    Zero,
    /// A style index beyond the 8.
    #[error("style {0} does not exist (styles are 0..{NUM_STYLES})")]
    Index(usize),
}

/// Convex weights over the 8 styles (non-negative, summing to one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StyleMix([f32; NUM_STYLES]);

impl Default for StyleMix {
    fn default() -> Self {
        StyleMix::one_hot(0).expect("style 0 exists")
    }
}

impl StyleMix {
    /// Style `k` alone.
    pub fn one_hot(k: usize) -> Result<Self, StyleError> {
        if k >= NUM_STYLES {
            return Err(StyleError::Index(k));
        }
        let mut w = [0.0; NUM_STYLES];
        w[k] = 1.0;
        Ok(StyleMix(w))
    }

    /// Normalises non-negative weights to sum to one.
    pub fn new(weights: &[f32]) -> Result<Self, StyleError> {
        if weights.len() != NUM_STYLES {
            return Err(StyleError::Count(weights.len()));
        }
        if let Some((index, &value)) = weights.iter().enumerate().find(|(_, w)| !w.is_finite() || **w < 0.0) {
            return Err(StyleError::Weight { index, value });
        }
        // scaled by the largest weight first, so that weights near f32::MAX do not sum to infinity
        let max = weights.iter().copied().fold(0.0f32, f32::max);
        if max <= 0.0 {
            return Err(StyleError::Zero);
        }
        let sum: f32 = weights.iter().map(|w| w / max).sum();
        Ok(StyleMix(std::array::from_fn(|i| weights[i] / max / sum)))
    }

    /// The weights.
    pub fn weights(&self) -> &[f32; NUM_STYLES] {
        &self.0
    }

    /// Linear interpolation between two mixes (still convex), `t` in 0..=1.
    pub fn lerp(&self, other: &StyleMix, t: f32) -> StyleMix {
        let t = t.clamp(0.0, 1.0);
        StyleMix(std::array::from_fn(|i| self.0[i] * (1.0 - t) + other.0[i] * t))
    }

    /// Mixes one frame of codes `[8, 50]` into `out` (`[50]`).
    pub fn mix_frame(&self, codes: ndarray::ArrayView2<f32>, mut out: ndarray::ArrayViewMut1<f32>) {
        out.fill(0.0);
        for (k, &w) in self.0.iter().enumerate() {
            if w != 0.0 {
                out.scaled_add(w, &codes.row(k));
            }
        }
    }

    /// Mixes a clip of codes `[T, 8, 50]` into `[T, 50]`.
    pub fn mix(&self, codes: ArrayView3<f32>) -> Array2<f32> {
        let (t, _, d) = codes.dim();
        let mut out = Array2::zeros((t, d));
        for (frame, row) in codes.outer_iter().zip(out.rows_mut()) {
            self.mix_frame(frame, row);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array3;

    #[test]
    fn weights_are_validated_and_normalised() {
        assert_eq!(StyleMix::new(&[1.0; 3]), Err(StyleError::Count(3)));
        assert_eq!(StyleMix::new(&[0.0; 8]), Err(StyleError::Zero));
        assert!(matches!(StyleMix::new(&[1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), Err(StyleError::Weight { index: 1, .. })));
        assert!(matches!(StyleMix::new(&[f32::NAN, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), Err(StyleError::Weight { index: 0, .. })));
        let m = StyleMix::new(&[2.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(m.weights()[..2], [0.5, 0.5]);
        assert_eq!(StyleMix::one_hot(8), Err(StyleError::Index(8)));
        // weights whose sum overflows f32 still make a convex mix
        let big = StyleMix::new(&[f32::MAX; 8]).unwrap();
        assert!(big.weights().iter().all(|w| (w - 0.125).abs() < 1e-6), "{:?}", big.weights());
        let tiny = StyleMix::new(&[f32::MIN_POSITIVE / 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(tiny.weights()[0], 1.0);
    }

    #[test]
    fn a_mix_lies_between_its_parts() {
        let codes = Array3::from_shape_fn((4, 8, 50), |(t, k, d)| (t * 3 + k * 7 + d) as f32 * if k % 2 == 0 { 1.0 } else { -0.5 });
        let a = StyleMix::one_hot(2).unwrap().mix(codes.view());
        let b = StyleMix::one_hot(5).unwrap().mix(codes.view());
        let m = StyleMix::new(&[0.0, 0.0, 0.3, 0.0, 0.0, 0.7, 0.0, 0.0]).unwrap().mix(codes.view());
        for ((x, y), z) in a.iter().zip(b.iter()).zip(m.iter()) {
            assert!(*z >= x.min(*y) - 1e-4 && *z <= x.max(*y) + 1e-4);
            assert!((z - (0.3 * x + 0.7 * y)).abs() < 1e-4);
        }
    }
}
