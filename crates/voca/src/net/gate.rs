//! Silence is rest: a speech-presence gate on the network's codes.
//!
//! The network has only ever heard speech; on digital silence, quiet noise or a steady tone its
//! codes part the lips by several millimetres. A model file may carry a [`SpeechGate`]: a linear
//! speech detector on the encoder's features (fitted by `voca-train fit-gate` on speech against
//! silence, noise and tones) and the code of the rest face. Each output frame's presence is the
//! detector's most confident frame within the window the network reads for it (W = 16 frames,
//! ±133 ms), so the gate needs no audio the network does not already need: whole clips, streams
//! and the plugin see the same gate. Where the presence is high the codes pass unchanged; where
//! it is low they are the rest code; between, a linear blend (styles keep mixing convexly, as
//! every style's code is blended toward the same rest).

use ndarray::{Array3, Axis};
use serde::{Deserialize, Serialize};

use super::windows::FrameWindows;
use crate::{CODE_DIM, WINDOW};

/// The gate a model file may carry (JSON in its `voca.gate` metadata).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpeechGate {
    /// Detector weights over the encoder's feature dimension `[D]`.
    pub weight: Vec<f32>,
    /// Detector bias: logit = weight · feature + bias.
    pub bias: f32,
    /// The code whose vertex offsets are nearest to zero (the template's rest face) `[50]`.
    pub rest: Vec<f32>,
    /// Presence (0…1) at and below which the face is at rest.
    pub low: f32,
    /// Presence at and above which the codes pass unchanged.
    pub high: f32,
    /// How it was made (data, accuracy), free text.
    #[serde(default)]
    pub description: String,
}

impl SpeechGate {
    /// Checks the sizes against the model's feature dimension.
    pub fn validate(&self, feature_dim: usize) -> Result<(), String> {
        if self.weight.len() != feature_dim {
            return Err(format!("speech gate has {} weights, the features are {feature_dim}-d", self.weight.len()));
        }
        if self.rest.len() != CODE_DIM {
            return Err(format!("speech gate's rest code has {} values, a code has {CODE_DIM}", self.rest.len()));
        }
        if !((0.0..1.0).contains(&self.low) && self.low < self.high && self.high <= 1.0) {
            return Err(format!("speech gate's ramp {}…{} is not within 0…1", self.low, self.high));
        }
        if self.weight.iter().chain(&self.rest).chain([&self.bias, &self.low, &self.high]).any(|x| !x.is_finite()) {
            return Err("speech gate has a value that is not finite".into());
        }
        Ok(())
    }

    /// The detector's logit for each 60 fps feature row.
    pub fn logits(&self, windows: &FrameWindows) -> Vec<f32> {
        windows.frames.outer_iter().map(|row| row.iter().zip(&self.weight).map(|(x, w)| x * w).sum::<f32>() + self.bias).collect()
    }

    /// Speech presence (0…1) of output frames `frames`: the sigmoid of the largest logit over
    /// the rows each frame's window reads (those inside the clip), the window ending `ahead`
    /// rows after its frame ([`crate::net::ModelMeta::window_ahead`]).
    pub fn presence(&self, windows: &FrameWindows, frames: std::ops::Range<usize>, ahead: usize) -> Vec<f32> {
        let n = windows.len();
        let back = WINDOW - 1 - ahead.min(WINDOW - 1);
        let lo = frames.start.saturating_sub(back);
        let hi = (frames.end + ahead).min(n);
        let rows = FrameWindows { frames: windows.frames.slice(ndarray::s![lo..hi, ..]).to_owned() };
        let logits = self.logits(&rows);
        frames
            .map(|j| {
                let (a, b) = (j.saturating_sub(back).max(lo) - lo, (j + ahead + 1).min(hi) - lo);
                let top = logits[a..b.max(a + 1).min(logits.len())].iter().copied().fold(f32::NEG_INFINITY, f32::max);
                1.0 / (1.0 + (-top).exp())
            })
            .collect()
    }

    /// How much of the network's code a presence keeps: 0 at `low`, 1 at `high`, linear between.
    pub fn gain(&self, presence: f32) -> f32 {
        ((presence - self.low) / (self.high - self.low)).clamp(0.0, 1.0)
    }

    /// Blends the codes `[frames.len(), styles, 50]` of output frames `frames` toward the rest
    /// code by their gain.
    pub fn apply(&self, windows: &FrameWindows, frames: std::ops::Range<usize>, ahead: usize, codes: &mut Array3<f32>) {
        self.apply_styles(windows, frames, ahead, codes, None);
    }

    /// [`SpeechGate::apply`] to the codes of the styles in `styles` only (`None`: every style).
    pub(crate) fn apply_styles(
        &self,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
        ahead: usize,
        codes: &mut Array3<f32>,
        styles: Option<&[usize]>,
    ) {
        if frames.is_empty() {
            return;
        }
        let presence = self.presence(windows, frames, ahead);
        for (mut frame, p) in codes.axis_iter_mut(Axis(0)).zip(presence) {
            let g = self.gain(p);
            if g >= 1.0 {
                continue;
            }
            for (k, mut code) in frame.outer_iter_mut().enumerate() {
                if styles.is_some_and(|s| !s.contains(&k)) {
                    continue;
                }
                for (c, r) in code.iter_mut().zip(&self.rest) {
                    *c = r + g * (*c - r);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use ndarray::Array2;

    use super::*;

    /// A gate that reads feature 0 (speech where it is positive) over 3-d features.
    fn gate() -> SpeechGate {
        SpeechGate { weight: vec![4.0, 0.0, 0.0], bias: 0.0, rest: vec![0.5; CODE_DIM], low: 0.2, high: 0.8, description: String::new() }
    }

    fn windows(speech: std::ops::Range<usize>, n: usize) -> FrameWindows {
        let mut f = Array2::<f32>::from_elem((n, 3), -3.0);
        for j in speech {
            f[[j, 0]] = 3.0;
        }
        FrameWindows { frames: f }
    }

    #[test]
    fn frames_far_from_speech_rest_and_speech_passes_unchanged() {
        let (g, w) = (gate(), windows(40..60, 120));
        let centred = crate::net::CENTRED_AHEAD;
        let p = g.presence(&w, 0..120, centred);
        // each frame's presence is its window's most confident row: ±8 frames around speech
        for (j, &p) in p.iter().enumerate() {
            let near = (33..68).contains(&j);
            assert!(if near { p > 0.99 } else { p < 0.01 }, "frame {j}: {p}");
        }
        let mut codes = Array3::<f32>::from_elem((120, 2, CODE_DIM), 2.0);
        g.apply(&w, 0..120, centred, &mut codes);
        assert!(codes.slice(ndarray::s![..30, .., ..]).iter().all(|&c| c == 0.5), "silence is the rest code");
        assert!(codes.slice(ndarray::s![34..66, .., ..]).iter().all(|&c| c == 2.0), "speech passes unchanged");
        // a sub-range sees the same presence as the whole clip (streams call it on ranges)
        assert_eq!(g.presence(&w, 25..45, centred), p[25..45].to_vec());
        // a window 4 rows ahead (a live model's) reads rows j − 11 ..= j + 4: speech reaches
        // 4 frames earlier and 11 later
        let live = g.presence(&w, 0..120, 4);
        for (j, &p) in live.iter().enumerate() {
            let near = (36..71).contains(&j);
            assert!(if near { p > 0.99 } else { p < 0.01 }, "live frame {j}: {p}");
        }
        assert_eq!(g.presence(&w, 50..80, 4), live[50..80].to_vec());
        // between low and high, a linear blend
        assert_eq!((g.gain(0.2), g.gain(0.5), g.gain(0.8)), (0.0, 0.5, 1.0));
    }

    #[test]
    fn a_gate_of_the_wrong_size_or_with_nan_is_refused() {
        assert!(gate().validate(3).is_ok());
        assert!(gate().validate(4).unwrap_err().contains("3 weights"));
        let mut g = gate();
        g.rest.pop();
        assert!(g.validate(3).unwrap_err().contains("rest code"));
        let mut g = gate();
        g.bias = f32::NAN;
        assert!(g.validate(3).is_err());
        let mut g = gate();
        g.low = 0.9;
        assert!(g.validate(3).is_err());
    }
}
