//! Seals a player sees: a bilabial-closure layer on the network's codes.
//!
//! The network's lips come near at each /p b m/ but often stop a millimetre or more short: on
//! real speech the narrowest inner-lip gap of a quarter of the bilabials is above 1 mm, a slit a
//! player sees, and the ARKit output, a linear head on the same code, falls shorter still. A model
//! file may carry a [`SealLayer`] (fitted by `voca-train fit-seal` on the synthetic corpus): a
//! logistic detector of "the lips should be sealed now" on the code itself, and, for each output
//! path (the vertex decoder and the ARKit head as the default head's shapes show it), the inner
//! lips' gap vector as a linear function of the code. Where the detector is confident, the code
//! moves to the one that seals both paths: of all codes whose gap vectors are the sealed ones, the
//! most likely given the frame's own code under the covariance of the network's codes
//! (`z + Σ Gᵀ (G Σ Gᵀ)⁻¹ (t − g(z))`, a fixed `[50 × 3P]` matrix). Between confident and not, a
//! linear blend. Being frame-local and on the code, it reaches every output built from the code
//! (vertices, ARKit weights, jaw, visemes, streams) and changes neither look-ahead nor latency.

use ndarray::{Array3, Axis};
use serde::{Deserialize, Serialize};

use crate::CODE_DIM;

/// The seal layer a model file may carry (JSON in its `voca.seal` metadata).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SealLayer {
    /// Detector weights over the code `[50]`: logit = weight · code + bias.
    pub weight: Vec<f32>,
    /// Detector bias.
    pub bias: f32,
    /// Probability (0…1) at and below which the code passes unchanged.
    pub low: f32,
    /// Probability at and above which the code is sealed fully.
    pub high: f32,
    /// Names of the output paths the gaps are measured on (`vertices`, `arkit`), `P` of them.
    pub paths: Vec<String>,
    /// Gap rows of a code (mm), `R` per path, path by path: the first three of each path are the
    /// gap vector of `lip_upper_inner` over `lip_lower_inner`, the others the vertical gaps of
    /// further pairs along the inner lips (`pairs`). Rows `[P·R, 50]` row-major …
    pub gap: Vec<f32>,
    /// … plus these `[P·R]`.
    pub gap_offset: Vec<f32>,
    /// The sealed gaps `[P·R]` (mm), the teacher's mean over its sealed frames.
    pub target: Vec<f32>,
    /// The code change per millimetre of gap error: `[50, P·R]` row-major.
    pub correction: Vec<f32>,
    /// The vertex pairs (upper, lower) of the rows after the first three of each path.
    #[serde(default)]
    pub pairs: Vec<[u32; 2]>,
    /// How it was made (data, accuracy), free text.
    #[serde(default)]
    pub description: String,
}

impl SealLayer {
    /// Number of gap rows, all paths together.
    pub fn rows(&self) -> usize {
        self.gap_offset.len()
    }

    /// Checks the sizes and values.
    pub fn validate(&self) -> Result<(), String> {
        let p = self.paths.len();
        if p == 0 {
            return Err("seal layer names no output path".into());
        }
        let per_path = 3 + self.pairs.len();
        let r = p * per_path;
        if self.weight.len() != CODE_DIM {
            return Err(format!("seal detector has {} weights, a code has {CODE_DIM}", self.weight.len()));
        }
        for (what, len, want) in [
            ("gap rows", self.gap.len(), r * CODE_DIM),
            ("gap offsets", self.gap_offset.len(), r),
            ("targets", self.target.len(), r),
            ("correction", self.correction.len(), CODE_DIM * r),
        ] {
            if len != want {
                return Err(format!("seal layer has {len} {what}, {} paths need {want}", self.paths.len()));
            }
        }
        if !((0.0..1.0).contains(&self.low) && self.low < self.high && self.high <= 1.0) {
            return Err(format!("seal layer's ramp {}…{} is not within 0…1", self.low, self.high));
        }
        let values = self.weight.iter().chain(&self.gap).chain(&self.gap_offset).chain(&self.target).chain(&self.correction);
        if values.chain([&self.bias, &self.low, &self.high]).any(|x| !x.is_finite()) {
            return Err("seal layer has a value that is not finite".into());
        }
        Ok(())
    }

    /// The detector's probability that a code's lips should be sealed.
    pub fn probability(&self, code: &[f32]) -> f32 {
        let logit: f32 = code.iter().zip(&self.weight).map(|(z, w)| z * w).sum::<f32>() + self.bias;
        1.0 / (1.0 + (-logit).exp())
    }

    /// How much of the seal a probability applies: 0 at `low`, 1 at `high`, linear between.
    pub fn strength(&self, probability: f32) -> f32 {
        ((probability - self.low) / (self.high - self.low)).clamp(0.0, 1.0)
    }

    /// The gap vectors `[3P]` (mm) of a code.
    pub fn gaps(&self, code: &[f32]) -> Vec<f32> {
        self.gap
            .chunks_exact(CODE_DIM)
            .zip(&self.gap_offset)
            .map(|(row, o)| row.iter().zip(code).map(|(g, z)| g * z).sum::<f32>() + o)
            .collect()
    }

    /// Seals one code in place, by its own detector's strength; returns the strength.
    pub fn apply_code(&self, code: &mut [f32]) -> f32 {
        let s = self.strength(self.probability(code));
        if s > 0.0 {
            let r = self.rows();
            let err: Vec<f32> = self.gaps(code).iter().zip(&self.target).map(|(g, t)| s * (t - g)).collect();
            for (c, row) in code.iter_mut().zip(self.correction.chunks_exact(r)) {
                *c += row.iter().zip(&err).map(|(k, e)| k * e).sum::<f32>();
            }
        }
        s
    }

    /// Seals every code of `[T, styles, 50]` (each style's code by its own detector, so a mix
    /// of sealed codes is sealed).
    pub fn apply(&self, codes: &mut Array3<f32>) {
        for mut frame in codes.axis_iter_mut(Axis(0)) {
            for mut code in frame.outer_iter_mut() {
                if let Some(c) = code.as_slice_mut() {
                    self.apply_code(c);
                } else {
                    let mut owned = code.to_vec();
                    self.apply_code(&mut owned);
                    code.assign(&ndarray::Array1::from(owned));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One path whose gap is code 0 (mm) in y; the detector fires when code 1 is positive; the
    /// correction moves code 0 only.
    fn layer() -> SealLayer {
        let mut weight = vec![0.0; CODE_DIM];
        weight[1] = 10.0;
        let mut gap = vec![0.0; 3 * CODE_DIM];
        gap[CODE_DIM] = 1.0; // y row reads code 0
        let mut correction = vec![0.0; CODE_DIM * 3];
        correction[1] = 1.0; // code 0 += 1 · (y error)
        SealLayer {
            weight,
            bias: 0.0,
            low: 0.2,
            high: 0.8,
            paths: vec!["vertices".into()],
            gap,
            gap_offset: vec![0.0, 0.5, 0.0],
            target: vec![0.0, 0.1, 0.0],
            correction,
            pairs: Vec::new(),
            description: String::new(),
        }
    }

    #[test]
    fn a_confident_code_seals_exactly_an_unsure_one_is_untouched_and_between_blends() {
        let l = layer();
        l.validate().unwrap();
        let mut sealed = vec![0.0; CODE_DIM];
        sealed[0] = 3.0; // gap 3.5 mm
        sealed[1] = 1.0; // detector sure
        let s = l.apply_code(&mut sealed);
        assert_eq!(s, 1.0);
        assert!((l.gaps(&sealed)[1] - 0.1).abs() < 1e-6, "{:?}", l.gaps(&sealed));
        let mut open = vec![0.0; CODE_DIM];
        open[0] = 3.0;
        open[1] = -1.0;
        let before = open.clone();
        assert_eq!(l.apply_code(&mut open), 0.0);
        assert_eq!(open, before);
        // logit 0: probability 0.5, half way
        let mut half = vec![0.0; CODE_DIM];
        half[0] = 3.0;
        assert!((l.apply_code(&mut half) - 0.5).abs() < 1e-6);
        assert!((l.gaps(&half)[1] - (3.5 + 0.1) / 2.0).abs() < 1e-5);
        // a clip: every style's code by its own detector
        let mut codes = Array3::<f32>::zeros((2, 2, CODE_DIM));
        codes[[0, 1, 0]] = 2.0;
        codes[[0, 1, 1]] = 1.0;
        codes[[1, 0, 0]] = 2.0;
        codes[[1, 0, 1]] = -1.0;
        l.apply(&mut codes);
        assert!((codes[[0, 1, 0]] - -0.4).abs() < 1e-6);
        assert_eq!(codes[[1, 0, 0]], 2.0);
    }

    #[test]
    fn bad_layers_are_refused() {
        let mut l = layer();
        l.target.pop();
        assert!(l.validate().unwrap_err().contains("targets"));
        let mut l = layer();
        l.paths.clear();
        assert!(l.validate().is_err());
        let mut l = layer();
        l.pairs.push([1, 2]);
        assert!(l.validate().unwrap_err().contains("gap rows"), "a pair needs its rows");
        let mut l = layer();
        l.high = 0.1;
        assert!(l.validate().unwrap_err().contains("ramp"));
        let mut l = layer();
        l.correction[3] = f32::NAN;
        assert!(l.validate().unwrap_err().contains("finite"));
    }
}
