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
//!
//! The same kind of layer brings the lower lip to the upper incisors at /f v/ (a model file's
//! `voca.tuck`, fitted by `voca-train fit-tuck`): its rows are the vector from the incisor edge to
//! a lower-lip vertex ([`SealLayer::centre`]) and its detector fires on the teacher's tuck.

use ndarray::{Array2, Array3};
use serde::{Deserialize, Serialize};

use super::windows::FrameWindows;
use crate::CODE_DIM;
use crate::kernels::{Packed, dot, dot_mapped};

/// The seal layer a model file may carry (JSON in its `voca.seal` metadata).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SealLayer {
    /// Detector weights over the code `[50]`: logit = weight · code + bias.
    pub weight: Vec<f32>,
    /// Detector weights over the frame's own feature row `[D]` (the encoder's features at the
    /// frame, which the network's window reads already, so no look-ahead is added): logit += weight
    /// · feature. Empty: the detector reads the code alone.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub feature_weight: Vec<f32>,
    /// The feature rows the detector reads, as offsets from the frame's own row (rows outside
    /// the clip are its first or last), their weights side by side in `feature_weight`. Empty:
    /// the frame's own row alone. A row after the frame must lie within the model's window,
    /// so that a stream has it when it computes the frame.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub feature_rows: Vec<i32>,
    /// A hidden layer whose output adds to the detector's logit (`None`: the detector is
    /// linear): it reads the same code and feature rows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<HiddenLayer>,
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
    /// How far the layer reaches: the correction's strength falls from full where the first
    /// path's first three rows (the centre's vector) measure at most `reach_mm[0]` to none at
    /// `reach_mm[1]` and beyond, so a detector's false alarm on a wide-open mouth leaves it open.
    /// `None`: no limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach_mm: Option<[f32; 2]>,
    /// The vertices (from, to) of the first three rows of each path when they are not the
    /// `lip_upper_inner` and `lip_lower_inner` landmarks: the labiodental layer's lower-lip
    /// vertex and upper incisor edge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre: Option<[u32; 2]>,
    /// How it was made (data, accuracy), free text.
    #[serde(default)]
    pub description: String,
}

/// The detector's hidden layer: `Σ_u out[u] · relu(bias[u] + weight[u] · [code, features])`.
///
/// Its products go through weights laid out once, on first use ([`HiddenLayer::new`]; a layer
/// whose weights are changed afterwards must be made anew), for one frame and for many alike, so
/// a frame's value does not depend on how many frames were computed with it (a stream's equal a
/// whole line's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HiddenLayer {
    /// `[units, 50 + features]`, row-major: each unit's weights on the code, then on the
    /// detector's feature vector.
    pub weight: Vec<f32>,
    /// `[units]`.
    pub bias: Vec<f32>,
    /// Each unit's weight in the logit, `[units]`.
    pub out: Vec<f32>,
    #[serde(skip)]
    packed: PackedOnce,
}

/// [`HiddenLayer`]'s weights on the code and on the features, each `[inputs, units]`, laid out
/// for [`crate::kernels::Packed::gemm`] when first needed (not compared, not serialised).
#[derive(Default)]
struct PackedOnce(std::sync::OnceLock<(Packed, Option<Packed>)>);

impl Clone for PackedOnce {
    fn clone(&self) -> Self {
        PackedOnce::default()
    }
}

impl PartialEq for PackedOnce {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for PackedOnce {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PackedOnce")
    }
}

impl HiddenLayer {
    /// A hidden layer of `bias.len()` units on a code and `weight.len() / units − 50` features.
    pub fn new(weight: Vec<f32>, bias: Vec<f32>, out: Vec<f32>) -> Self {
        HiddenLayer { weight, bias, out, packed: PackedOnce::default() }
    }

    fn inputs(&self) -> usize {
        self.weight.len() / self.bias.len().max(1)
    }

    /// The weights on the code and (when it reads any) on the features, laid out.
    fn packed(&self) -> &(Packed, Option<Packed>) {
        self.packed.0.get_or_init(|| {
            let (units, inputs) = (self.bias.len(), self.inputs());
            let code = Packed::strided(&self.weight, CODE_DIM, units, 1, inputs);
            let features = (inputs > CODE_DIM).then(|| Packed::strided(&self.weight[CODE_DIM..], inputs - CODE_DIM, units, 1, inputs));
            (code, features)
        })
    }

    /// Each unit's pre-activation from the features alone (its bias included): the part every
    /// style of a frame shares.
    pub fn feature_part(&self, features: &[f32]) -> Vec<f32> {
        self.feature_parts(features, 1)
    }

    /// [`HiddenLayer::feature_part`] of `frames` feature vectors side by side: `[frames, units]`.
    pub(crate) fn feature_parts(&self, features: &[f32], frames: usize) -> Vec<f32> {
        let units = self.bias.len();
        let mut out: Vec<f32> = std::iter::repeat_n(&self.bias, frames).flatten().copied().collect();
        if let (Some(w), true) = (&self.packed().1, units > 0) {
            let f = self.inputs() - CODE_DIM;
            assert_eq!(features.len(), frames * f, "{frames} feature vectors of {f}");
            w.gemm(frames, features, f, &mut out, units, 1.0);
        }
        out
    }

    /// Adds each unit's code part to `pre` (`[frames, units]`, from
    /// [`HiddenLayer::feature_parts`]), for codes `frames` rows of 50 at stride `stride`.
    fn add_code_parts(&self, codes: &[f32], stride: usize, frames: usize, pre: &mut [f32]) {
        if self.bias.is_empty() || frames == 0 {
            return;
        }
        self.packed().0.gemm(frames, codes, stride, pre, self.bias.len(), 1.0);
    }

    /// Each unit's output summed, from their pre-activations.
    fn logit_of(&self, pre: &[f32]) -> f32 {
        dot_mapped(pre, &self.out, |p| p.max(0.0))
    }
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
        if let Some([a, b]) = self.reach_mm
            && !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b)
        {
            return Err(format!("seal layer's reach {a}…{b} mm is not an increasing range from 0"));
        }
        let values = self
            .weight
            .iter()
            .chain(&self.feature_weight)
            .chain(&self.gap)
            .chain(&self.gap_offset)
            .chain(&self.target)
            .chain(&self.correction);
        if values.chain([&self.bias, &self.low, &self.high]).any(|x| !x.is_finite()) {
            return Err("seal layer has a value that is not finite".into());
        }
        Ok(())
    }

    /// Checks the detector's feature weights against the model's feature dimension, and its
    /// rows against the rows the model's window reads after its frame (`ahead`).
    pub fn validate_features(&self, feature_dim: usize, ahead: usize) -> Result<(), String> {
        let rows = self.feature_offsets();
        if !self.feature_weight.is_empty() && self.feature_weight.len() != feature_dim * rows.len() {
            return Err(format!(
                "detector has {} feature weights, {} rows of {feature_dim}-d features need {}",
                self.feature_weight.len(),
                rows.len(),
                feature_dim * rows.len()
            ));
        }
        if let Some(h) = &self.hidden {
            let inputs = CODE_DIM + self.feature_weight.len();
            let units = h.bias.len();
            if units == 0 || h.out.len() != units || h.weight.len() != units * inputs {
                return Err(format!(
                    "detector's hidden layer has {} weights, {} biases and {} outputs; {inputs} inputs need {units} × {inputs} weights",
                    h.weight.len(),
                    units,
                    h.out.len()
                ));
            }
            if h.weight.iter().chain(&h.bias).chain(&h.out).any(|x| !x.is_finite()) {
                return Err("detector's hidden layer has a value that is not finite".into());
            }
        }
        Self::check_feature_rows(rows, ahead)
    }

    /// Checks feature rows (offsets from a frame's row) against the rows a model's window reads:
    /// at most `ahead` after the frame, at most a window before it.
    pub fn check_feature_rows(rows: &[i32], ahead: usize) -> Result<(), String> {
        match rows.iter().find(|&&o| o > ahead as i32 || o < -(crate::WINDOW as i32)) {
            Some(o) => Err(format!("detector reads feature row {o:+}, outside the model's window (up to {ahead} rows ahead)")),
            None => Ok(()),
        }
    }

    /// The detector's feature rows ([`SealLayer::feature_rows`]; `[0]` when it names none).
    pub fn feature_offsets(&self) -> &[i32] {
        if self.feature_rows.is_empty() { &[0] } else { &self.feature_rows }
    }

    /// The detector's feature vector of frame `j` of `windows` (empty when it reads none).
    pub fn feature_vector(&self, windows: &FrameWindows, j: usize) -> Vec<f32> {
        if self.feature_weight.is_empty() {
            return Vec::new();
        }
        windows.rows_around(j, self.feature_offsets())
    }

    /// The detector's probability that a frame's lips should be sealed, from its code and its
    /// feature row (read only when the detector has feature weights).
    ///
    /// # Panics
    /// If the detector reads features and `features` is not a row of them.
    pub fn probability(&self, code: &[f32], features: &[f32]) -> f32 {
        let pre = self.hidden_pre(code, features);
        self.probability_with(code, self.feature_logit(features), pre.as_deref())
    }

    /// The linear detector's part of the logit from a frame's feature vector (0 when it reads
    /// none).
    fn feature_logit(&self, features: &[f32]) -> f32 {
        if self.feature_weight.is_empty() {
            return 0.0;
        }
        assert_eq!(features.len(), self.feature_weight.len(), "a feature row of the detector's dimension");
        dot(features, &self.feature_weight)
    }

    /// The hidden units' pre-activations for one code and its frame's feature vector.
    fn hidden_pre(&self, code: &[f32], features: &[f32]) -> Option<Vec<f32>> {
        self.hidden.as_ref().map(|h| {
            let mut pre = h.feature_part(features);
            h.add_code_parts(code, CODE_DIM, 1, &mut pre);
            pre
        })
    }

    /// [`SealLayer::probability`] from the feature part of the linear detector's logit and the
    /// hidden units' pre-activations, already computed.
    fn probability_with(&self, code: &[f32], feature_logit: f32, hidden_pre: Option<&[f32]>) -> f32 {
        let mut logit = dot(code, &self.weight) + self.bias;
        logit += feature_logit;
        if let (Some(h), Some(pre)) = (&self.hidden, hidden_pre) {
            logit += h.logit_of(pre);
        }
        1.0 / (1.0 + (-logit).exp())
    }

    /// How much of the seal a probability applies: 0 at `low`, 1 at `high`, linear between.
    pub fn strength(&self, probability: f32) -> f32 {
        ((probability - self.low) / (self.high - self.low)).clamp(0.0, 1.0)
    }

    /// The gap vectors `[3P]` (mm) of a code.
    pub fn gaps(&self, code: &[f32]) -> Vec<f32> {
        self.gap.chunks_exact(CODE_DIM).zip(&self.gap_offset).map(|(row, o)| dot(row, code) + o).collect()
    }

    /// Seals one code in place, by its own detector's strength (on the code and the frame's
    /// feature row, as [`SealLayer::probability`]) within the layer's reach; returns the strength.
    pub fn apply_code(&self, code: &mut [f32], features: &[f32]) -> f32 {
        self.apply_code_scaled(code, features, 1.0)
    }

    /// [`SealLayer::apply_code`] with the strength scaled by `scale` (0…1): the labiodental layer
    /// yields to the bilabial seal so.
    pub fn apply_code_scaled(&self, code: &mut [f32], features: &[f32], scale: f32) -> f32 {
        let pre = self.hidden_pre(code, features);
        self.apply_code_with(code, self.feature_logit(features), pre.as_deref(), scale)
    }

    fn apply_code_with(&self, code: &mut [f32], feature_logit: f32, hidden_pre: Option<&[f32]>, scale: f32) -> f32 {
        let mut s = self.strength(self.probability_with(code, feature_logit, hidden_pre)) * scale.clamp(0.0, 1.0);
        if s <= 0.0 {
            return s;
        }
        let g = self.gaps(code);
        if let Some([a, b]) = self.reach_mm {
            let d = g[..3].iter().map(|x| x * x).sum::<f32>().sqrt();
            s *= ((b - d) / (b - a)).clamp(0.0, 1.0);
        }
        if s > 0.0 {
            let r = self.rows();
            let err: Vec<f32> = g.iter().zip(&self.target).map(|(g, t)| s * (t - g)).collect();
            for (c, row) in code.iter_mut().zip(self.correction.chunks_exact(r)) {
                *c += dot(row, &err);
            }
        }
        s
    }

    /// Seals every code of `[T, styles, 50]`, the codes of `frames` of `windows` (each style's
    /// code by its own detector, so a mix of sealed codes is sealed); returns the strengths
    /// `[T, styles]`. With `yield_to` (another layer's strengths), each code's strength is
    /// scaled by one less that layer's: the labiodental layer yields to the seal.
    ///
    /// # Panics
    /// If `frames` is not as long as the codes or reaches past the windows, or `yield_to` is not
    /// `[T, styles]`.
    pub fn apply(
        &self,
        codes: &mut Array3<f32>,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
        yield_to: Option<&Array2<f32>>,
    ) -> Array2<f32> {
        self.apply_styles(codes, windows, frames, yield_to, None)
    }

    /// [`SealLayer::apply`] to the codes of the styles in `styles` only (`None`: every style);
    /// the others keep their codes, at strength 0.
    pub(crate) fn apply_styles(
        &self,
        codes: &mut Array3<f32>,
        windows: &FrameWindows,
        frames: std::ops::Range<usize>,
        yield_to: Option<&Array2<f32>>,
        styles: Option<&[usize]>,
    ) -> Array2<f32> {
        let (t, k, _) = codes.dim();
        assert_eq!(frames.len(), t, "a code per frame");
        if let Some(y) = yield_to {
            assert_eq!(y.dim(), (t, k), "a strength per code");
        }
        let is_used = |s: usize| styles.is_none_or(|styles| styles.contains(&s));
        if !codes.is_standard_layout() {
            *codes = codes.as_standard_layout().to_owned();
        }
        let width = self.feature_weight.len();
        let units = self.hidden.as_ref().map_or(0, |h| h.bias.len());
        let mut strengths = Array2::<f32>::zeros((t, k));
        // a block of frames at a time (the buffers stay small and warm), style by style; a
        // frame's values are the same whatever block it is in
        const BLOCK: usize = 256;
        let mut rows = Vec::with_capacity(BLOCK.min(t) * width);
        let mut pre = Vec::with_capacity(BLOCK.min(t) * units);
        for b0 in (0..t).step_by(BLOCK) {
            let n = BLOCK.min(t - b0);
            // the block's feature vectors side by side, and what of the detector they give: the
            // linear part of the logit, and the hidden units' feature part, shared by the styles
            rows.clear();
            if width > 0 {
                for j in frames.start + b0..frames.start + b0 + n {
                    windows.rows_around_into(j, self.feature_offsets(), &mut rows);
                }
            }
            let feature_logits: Vec<f32> =
                if width == 0 { vec![0.0; n] } else { rows.chunks_exact(width).map(|x| self.feature_logit(x)).collect() };
            let parts = self.hidden.as_ref().map(|h| h.feature_parts(&rows, n));
            for s in (0..k).filter(|&s| is_used(s)) {
                // the hidden units' pre-activations of this style's codes, `[n, units]`, in one
                // product (before any of them is sealed: each reads its own code)
                let flat = codes.as_slice_mut().expect("standard layout");
                if let (Some(h), Some(parts)) = (&self.hidden, &parts) {
                    pre.clear();
                    pre.extend_from_slice(parts);
                    h.add_code_parts(&flat[(b0 * k + s) * CODE_DIM..], k * CODE_DIM, n, &mut pre);
                }
                for i in 0..n {
                    let scale = yield_to.map_or(1.0, |y| 1.0 - y[[b0 + i, s]]);
                    let p = parts.as_ref().map(|_| &pre[i * units..(i + 1) * units]);
                    let at = ((b0 + i) * k + s) * CODE_DIM;
                    strengths[[b0 + i, s]] = self.apply_code_with(&mut flat[at..at + CODE_DIM], feature_logits[i], p, scale);
                }
            }
        }
        strengths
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
            feature_weight: Vec::new(),
            feature_rows: Vec::new(),
            hidden: None,
            bias: 0.0,
            low: 0.2,
            high: 0.8,
            paths: vec!["vertices".into()],
            gap,
            gap_offset: vec![0.0, 0.5, 0.0],
            target: vec![0.0, 0.1, 0.0],
            correction,
            pairs: Vec::new(),
            reach_mm: None,
            centre: None,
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
        let s = l.apply_code(&mut sealed, &[]);
        assert_eq!(s, 1.0);
        assert!((l.gaps(&sealed)[1] - 0.1).abs() < 1e-6, "{:?}", l.gaps(&sealed));
        let mut open = vec![0.0; CODE_DIM];
        open[0] = 3.0;
        open[1] = -1.0;
        let before = open.clone();
        assert_eq!(l.apply_code(&mut open, &[]), 0.0);
        assert_eq!(open, before);
        // logit 0: probability 0.5, half way
        let mut half = vec![0.0; CODE_DIM];
        half[0] = 3.0;
        assert!((l.apply_code(&mut half, &[]) - 0.5).abs() < 1e-6);
        assert!((l.gaps(&half)[1] - (3.5 + 0.1) / 2.0).abs() < 1e-5);
        // a clip: every style's code by its own detector
        let mut codes = Array3::<f32>::zeros((2, 2, CODE_DIM));
        codes[[0, 1, 0]] = 2.0;
        codes[[0, 1, 1]] = 1.0;
        codes[[1, 0, 0]] = 2.0;
        codes[[1, 0, 1]] = -1.0;
        let strengths = l.apply(&mut codes, &FrameWindows { frames: ndarray::Array2::zeros((2, 4)) }, 0..2, None);
        assert_eq!(strengths[[0, 1]], 1.0);
        assert_eq!(strengths[[1, 0]], 0.0);
        assert!((codes[[0, 1, 0]] - -0.4).abs() < 1e-6);
        assert_eq!(codes[[1, 0, 0]], 2.0);
    }

    #[test]
    fn a_detector_reads_the_feature_rows_it_names_around_its_frame() {
        // 5 rows of 2-d features: row r is [r, 10 r]
        let windows = FrameWindows { frames: ndarray::Array2::from_shape_fn((5, 2), |(r, c)| (r * if c == 0 { 1 } else { 10 }) as f32) };
        assert_eq!(windows.rows_around(2, &[-1, 0, 2]), vec![1.0, 10.0, 2.0, 20.0, 4.0, 40.0]);
        // rows before and after the clip are its first and last
        assert_eq!(windows.rows_around(0, &[-4, 7]), vec![0.0, 0.0, 4.0, 40.0]);
        // the detector fires on feature 0 two rows ahead
        let mut l = layer();
        l.weight.fill(0.0);
        l.feature_rows = vec![0, 2];
        l.feature_weight = vec![0.0, 0.0, 10.0, 0.0];
        l.bias = -25.0;
        l.validate().unwrap();
        l.validate_features(2, 3).unwrap();
        let mut codes = Array3::<f32>::zeros((5, 1, CODE_DIM));
        let strengths = l.apply(&mut codes, &windows, 0..5, None);
        // frames 1…4 read rows 3, 4, 4, 4
        assert_eq!(strengths.column(0).to_vec(), vec![0.0, 1.0, 1.0, 1.0, 1.0]);
        // a row past the model's look-ahead, or weights for another number of rows, are refused
        assert!(l.validate_features(2, 1).unwrap_err().contains("row +2"));
        assert!(l.validate_features(4, 3).unwrap_err().contains("2 rows of 4-d features need 8"));
    }

    #[test]
    fn a_hidden_layer_adds_its_units_to_the_logit_and_is_checked() {
        // one feature; unit 0 reads code 1, unit 1 the feature; the linear part reads nothing
        let mut l = layer();
        l.weight.fill(0.0);
        l.feature_weight = vec![0.0];
        let mut w = vec![0.0; 2 * (CODE_DIM + 1)];
        w[1] = 1.0;
        w[CODE_DIM + 1 + CODE_DIM] = 2.0;
        l.hidden = Some(HiddenLayer::new(w, vec![0.0, -1.0], vec![3.0, 1.0]));
        l.validate_features(1, 0).unwrap();
        let mut code = vec![0.0; CODE_DIM];
        code[1] = 0.5;
        // logit = 3 · relu(0.5) + 1 · relu(2 · 2 − 1) = 4.5
        let p = l.probability(&code, &[2.0]);
        assert!((p - 1.0 / (1.0 + (-4.5f32).exp())).abs() < 1e-6, "{p}");
        // the units' ReLU: negative pre-activations add nothing
        code[1] = -0.5;
        assert!((l.probability(&code, &[0.0]) - 0.5).abs() < 1e-6);
        // the feature part is shared: apply gives what probability says
        let windows = FrameWindows { frames: ndarray::Array2::from_elem((1, 1), 2.0) };
        let mut codes = Array3::<f32>::zeros((1, 1, CODE_DIM));
        codes[[0, 0, 1]] = 0.5;
        let strength = l.apply(&mut codes, &windows, 0..1, None)[[0, 0]];
        assert_eq!(strength, l.strength(1.0 / (1.0 + (-4.5f32).exp())));
        let mut bad = l.clone();
        bad.hidden.as_mut().unwrap().out.pop();
        assert!(bad.validate_features(1, 0).unwrap_err().contains("hidden layer"));
    }

    #[test]
    fn a_long_clip_is_sealed_as_each_of_its_codes_alone() {
        // a detector with feature rows and a hidden layer, on 600 frames of 3 styles (blocks of
        // frames inside apply), from frame 5 of the windows: every code as apply_code gives it
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        let (dim, units, t, k) = (3usize, 4usize, 600usize, 3usize);
        let mut l = layer();
        l.weight = (0..CODE_DIM).map(|_| next()).collect();
        l.feature_rows = vec![-1, 0, 2];
        l.feature_weight = (0..3 * dim).map(|_| next()).collect();
        let inputs = CODE_DIM + 3 * dim;
        l.hidden = Some(HiddenLayer::new(
            (0..units * inputs).map(|_| next()).collect(),
            (0..units).map(|_| next()).collect(),
            (0..units).map(|_| next()).collect(),
        ));
        l.validate_features(dim, 3).unwrap();
        let windows = FrameWindows { frames: ndarray::Array2::from_shape_fn((t + 10, dim), |_| next()) };
        let mut codes = Array3::from_shape_fn((t, k, CODE_DIM), |_| 2.0 * next());
        let before = codes.clone();
        let strengths = l.apply(&mut codes, &windows, 5..5 + t, None);
        let mut fired = 0;
        for i in 0..t {
            let features = windows.rows_around(5 + i, &l.feature_rows);
            for s in 0..k {
                let mut code = before.slice(ndarray::s![i, s, ..]).to_vec();
                let strength = l.apply_code(&mut code, &features);
                assert_eq!((strengths[[i, s]], code.as_slice()), (strength, codes.slice(ndarray::s![i, s, ..]).as_slice().unwrap()));
                fired += usize::from(strength > 0.0);
            }
        }
        assert!(fired > 0 && fired < t * k, "the detector fires on some codes only ({fired})");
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
