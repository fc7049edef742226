//! Visemes and 2D mouth shapes from the model's output: for characters that have neither the
//! model's topology nor ARKit shapes (VRM avatars, viseme rigs, sprite mouths) and for the file
//! formats other lip-sync tools read (Rhubarb's, [`crate::export::rhubarb`]).
//!
//! Nothing here is trained: it is a documented mapping from what the model already predicts.
//! Each frame's mixed code is read as a few **mouth measures** ([`Mouth`]):
//!
//! | measure | from | meaning |
//! |---|---|---|
//! | `gap_mm` | the decoder's rows of `lip_upper_inner` and `lip_lower_inner` | inner lip gap, millimetres |
//! | `width_mm` | the decoder's rows of the mouth corners | mouth width minus the template's |
//! | `jaw` | ARKit `jawOpen` | jaw opening, 0…1 |
//! | `round` | ARKit `mouthPucker` | lip rounding and protrusion, 0…1 |
//! | `funnel` | ARKit `mouthFunnel` | lips funnelled, 0…1 |
//! | `tuck` | ARKit `mouthRollLower`, `mouthShrugLower` (÷ 0.3) | lower lip up under the upper teeth (/f v/), 0…1 |
//! | `spread` | ARKit `mouthStretch*` (÷ 0.45) | lips spread (/iy/, /s/), 0…1 |
//! | `tongue` | ARKit `tongueOut` (÷ 0.35) | tongue between the teeth (/th/), 0…1 |
//!
//! The gap comes from the vertex decoder, not from the ARKit weights, because the vertices are
//! the model's most exact output (the real-speech closure figures of `docs/model-eval.md`).
//! The gap is judged against a **reference gap**: for a whole clip its 95th percentile (what
//! the evaluation's closure criterion uses), never less than [`MouthRules::min_reference_mm`]
//! so a clip with little motion is not read as wide open; for a live stream a running value
//! ([`LiveReference`]).
//!
//! From the measures, per frame ([`MouthRules`]; thresholds in the struct's fields):
//!
//! - **Rhubarb shapes** A–F, G, H, X, first rule that holds: **A** (closed, /p b m/) when
//!   `gap ≤ closed × ref`; **X** (rest) inside a pause (voice off for at least
//!   [`MouthRules::pause_s`], from the audio's loudness; only where the audio is known);
//!   **G** (/f v/) when `tuck ≥ tuck` and the gap is small; **F** (puckered, /uw ow w/) when
//!   `round ≥ pucker`; **E** (slightly rounded, /ao er/) when `round + funnel ≥ rounded`;
//!   **D** (wide, /aa/) when `gap ≥ wide × ref`; **C** (open, /eh ae/) when `gap ≥ open × ref`;
//!   **H** (/l/) when `tongue ≥ tongue`; **B** (slightly open: most consonants, /iy/) otherwise.
//!   Shapes a user leaves out (Rhubarb's `--extendedShapes`) fall back as Rhubarb's do: G → B,
//!   H → C, X → A.
//! - **OVR visemes** (the 15 of the Oculus lipsync set) and **VRM 1.0 mouth expressions**
//!   (`aa ih ou ee oh`) as blended weights, continuous in the measures (no hold frames):
//!   closure → `PP`; tuck → `FF`; tongue → `TH`; rounding → `U`/`O` and `ou`/`oh`; open unrounded →
//!   `aa`, spread → `E`/`I` and `ee`/`ih`; the consonants the face alone cannot tell apart by
//!   mouth shape (`DD kk nn SS CH RR`) share the slightly-open, unrounded remainder by jaw
//!   height (`SS` teeth together, `DD`/`nn` a little lower, `kk` lowest), `CH` and `RR` the
//!   rounded part of it. Weights of a frame sum to at most 1, and `sil` takes the rest.

use ndarray::{Array2, ArrayView1};
use serde::Serialize;

use crate::head::HeadModel;
use crate::net::VocaModel;

/// The 15 OVR viseme names, in the order of [`Visemes::ovr`].
pub const OVR: [&str; 15] = ["sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O", "U"];
/// The VRM 1.0 preset expressions this module fills, in the order of [`Visemes::vrm`]: the five
/// mouth shapes and `blink` (the model's `eyeBlink*` output; the plugin's idle blinks add to it).
pub const VRM: [&str; 6] = ["aa", "ih", "ou", "ee", "oh", "blink"];

/// Rhubarb Lip Sync's mouth shapes: the six basic ones A–F and the extended G, H, X.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum MouthShape {
    /// Closed: /p b m/.
    A,
    /// Slightly open, teeth together: most consonants, /iy/.
    B,
    /// Open: /eh ae/.
    C,
    /// Wide open: /aa/.
    D,
    /// Slightly rounded: /ao er/.
    E,
    /// Puckered: /uw ow w/.
    F,
    /// Upper teeth on the lower lip: /f v/ (extended).
    G,
    /// Tongue raised: /l/ (extended).
    H,
    /// Rest, in pauses (extended).
    X,
}

impl MouthShape {
    /// All nine, A first.
    pub const ALL: [MouthShape; 9] = [
        MouthShape::A,
        MouthShape::B,
        MouthShape::C,
        MouthShape::D,
        MouthShape::E,
        MouthShape::F,
        MouthShape::G,
        MouthShape::H,
        MouthShape::X,
    ];

    /// The letter Rhubarb writes.
    pub fn letter(self) -> char {
        b"ABCDEFGHX"[self as usize] as char
    }

    /// The shape of a letter (upper case).
    pub fn from_letter(c: char) -> Option<MouthShape> {
        MouthShape::ALL.into_iter().find(|s| s.letter() == c)
    }

    /// Preston Blair's phoneme name, as Rhubarb's Moho export writes it with
    /// `--datUsePrestonBlair`.
    pub fn preston_blair(self) -> &'static str {
        match self {
            MouthShape::A => "MBP",
            MouthShape::B => "etc",
            MouthShape::C => "E",
            MouthShape::D => "AI",
            MouthShape::E => "O",
            MouthShape::F => "U",
            MouthShape::G => "FV",
            MouthShape::H => "L",
            MouthShape::X => "rest",
        }
    }

    /// This shape when only the basic shapes and `extended` (a subset of G, H, X) may be used:
    /// G becomes B, H becomes C and X becomes A, as in Rhubarb.
    pub fn restricted(self, extended: ExtendedShapes) -> MouthShape {
        match self {
            MouthShape::G if !extended.g => MouthShape::B,
            MouthShape::H if !extended.h => MouthShape::C,
            MouthShape::X if !extended.x => MouthShape::A,
            s => s,
        }
    }
}

/// Which of Rhubarb's extended shapes G, H and X may be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExtendedShapes {
    /// G (/f v/).
    pub g: bool,
    /// H (/l/).
    pub h: bool,
    /// X (rest).
    pub x: bool,
}

impl Default for ExtendedShapes {
    /// All three, as Rhubarb's default `GHX`.
    fn default() -> Self {
        ExtendedShapes { g: true, h: true, x: true }
    }
}

impl std::str::FromStr for ExtendedShapes {
    type Err = String;

    /// Rhubarb's `--extendedShapes` value: any of the letters G, H, X (in any order and case),
    /// or an empty string for none.
    fn from_str(s: &str) -> Result<Self, String> {
        let mut e = ExtendedShapes { g: false, h: false, x: false };
        for c in s.chars() {
            match c.to_ascii_uppercase() {
                'G' => e.g = true,
                'H' => e.h = true,
                'X' => e.x = true,
                _ => return Err(format!("`{s}`: extended shapes are any of G, H and X")),
            }
        }
        Ok(e)
    }
}

/// Errors building a [`MouthReader`].
#[derive(Debug, thiserror::Error)]
pub enum VisemeError {
    /// The head is not the model's topology.
    #[error("model `{model_head}` moves {model} vertices but head `{head}` has {head_vertices}")]
    Topology {
        /// The head the model was trained on.
        model_head: String,
        /// Vertices the model predicts.
        model: usize,
        /// Head name.
        head: String,
        /// Its vertices.
        head_vertices: usize,
    },
    /// The head lacks a landmark the measures need.
    #[error(transparent)]
    Head(#[from] crate::head::HeadError),
}

/// The mouth measures of one frame (see the module's table).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Mouth {
    /// Inner lip gap, millimetres.
    pub gap_mm: f32,
    /// Mouth width minus the template's, millimetres.
    pub width_mm: f32,
    /// How far the inner lips (mean of both) stand forward of the template's, millimetres.
    pub protrusion_mm: f32,
    /// How far the lower inner lip stands behind the upper one, beyond the template's offset,
    /// millimetres: the lower lip drawn in under the upper teeth (/f v/).
    pub lower_back_mm: f32,
    /// Jaw opening, 0…1.
    pub jaw: f32,
    /// Rounding, 0…1.
    pub round: f32,
    /// Funnelling, 0…1.
    pub funnel: f32,
    /// Lower-lip tuck, 0…1.
    pub tuck: f32,
    /// Spreading, 0…1.
    pub spread: f32,
    /// Tongue out, 0…1.
    pub tongue: f32,
    /// Eyes closed (mean of both blinks), 0…1.
    pub blink: f32,
}

/// Reads [`Mouth`] measures from mixed codes: the decoder's 12 rows of the four mouth
/// landmarks, and the model's ARKit output, nothing else (a few hundred multiply-adds a frame).
#[derive(Clone, Debug)]
pub struct MouthReader {
    /// `[12, 50]`: x y z of upper lip, lower lip, left corner, right corner.
    rows: Array2<f32>,
    /// Template positions plus the decoder's bias, same order.
    base: [f32; 12],
    rest_width_mm: f32,
    /// Template z (forward) of the upper and lower inner lip.
    rest_z: [f32; 2],
    arkit: Vec<(usize, Channel, f32)>,
}

#[derive(Clone, Copy, Debug)]
enum Channel {
    Jaw,
    Round,
    Funnel,
    Tuck,
    Spread,
    Tongue,
    Blink,
}

const LANDMARKS: [&str; 4] = ["lip_upper_inner", "lip_lower_inner", "mouth_corner_left", "mouth_corner_right"];

impl MouthReader {
    /// A reader for `model` on `head`, which must be the model's topology and name the four
    /// mouth landmarks. A model without an ARKit output gives gap and width only.
    pub fn new(model: &VocaModel, head: &HeadModel) -> Result<MouthReader, VisemeError> {
        if model.meta().vertex_count != head.vertex_count() {
            return Err(VisemeError::Topology {
                model_head: model.meta().head.clone(),
                model: model.meta().vertex_count,
                head: head.name.clone(),
                head_vertices: head.vertex_count(),
            });
        }
        let dec = model.decoder();
        let mut rows = Array2::zeros((12, dec.in_features));
        let mut base = [0.0; 12];
        for (k, name) in LANDMARKS.iter().enumerate() {
            let v = head.landmark(name)?;
            for c in 0..3 {
                let r = v * 3 + c;
                rows.row_mut(k * 3 + c).assign(&ArrayView1::from(&dec.weight[r * dec.in_features..(r + 1) * dec.in_features]));
                base[k * 3 + c] = head.template[[v, c]] + dec.bias[r];
            }
        }
        let t = &head.template;
        let (l, r) = (head.landmark(LANDMARKS[2])?, head.landmark(LANDMARKS[3])?);
        let rest_width_mm = 1000.0 * (0..3).map(|c| (t[[l, c]] - t[[r, c]]).powi(2)).sum::<f32>().sqrt();
        let arkit = model
            .meta()
            .arkit_names
            .iter()
            .enumerate()
            .filter_map(|(i, n)| {
                let (ch, scale) = match n.as_str() {
                    "jawOpen" => (Channel::Jaw, 1.0),
                    "mouthPucker" => (Channel::Round, 1.0),
                    "mouthFunnel" => (Channel::Funnel, 1.0),
                    "mouthRollLower" | "mouthShrugLower" => (Channel::Tuck, 0.5 / 0.3),
                    "mouthStretchLeft" | "mouthStretchRight" => (Channel::Spread, 0.5 / 0.45),
                    "tongueOut" => (Channel::Tongue, 1.0 / 0.35),
                    "eyeBlinkLeft" | "eyeBlinkRight" => (Channel::Blink, 0.5),
                    _ => return None,
                };
                Some((i, ch, scale))
            })
            .collect();
        let rest_z = [t[[head.landmark(LANDMARKS[0])?, 2]], t[[head.landmark(LANDMARKS[1])?, 2]]];
        Ok(MouthReader { rows, base, rest_width_mm, rest_z, arkit })
    }

    /// The measures of one mixed code, given the model's ARKit weights of that code
    /// ([`VocaModel::decode_arkit`]; empty when the model has none).
    pub fn mouth(&self, code: ArrayView1<f32>, arkit: &[f32]) -> Mouth {
        let p = self.rows.dot(&code);
        let at = |k: usize| [self.base[k * 3] + p[k * 3], self.base[k * 3 + 1] + p[k * 3 + 1], self.base[k * 3 + 2] + p[k * 3 + 2]];
        let dist = |a: [f32; 3], b: [f32; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        let (dz_upper, dz_lower) = (p[2] + self.base[2] - self.rest_z[0], p[5] + self.base[5] - self.rest_z[1]);
        let mut m = Mouth {
            gap_mm: 1000.0 * dist(at(0), at(1)),
            width_mm: 1000.0 * dist(at(2), at(3)) - self.rest_width_mm,
            protrusion_mm: 500.0 * (dz_upper + dz_lower),
            lower_back_mm: 1000.0 * (dz_upper - dz_lower),
            ..Mouth::default()
        };
        for &(i, ch, scale) in &self.arkit {
            let w = arkit.get(i).copied().unwrap_or(0.0).clamp(0.0, 1.0) * scale;
            let slot = match ch {
                Channel::Jaw => &mut m.jaw,
                Channel::Round => &mut m.round,
                Channel::Funnel => &mut m.funnel,
                Channel::Tuck => &mut m.tuck,
                Channel::Spread => &mut m.spread,
                Channel::Tongue => &mut m.tongue,
                Channel::Blink => &mut m.blink,
            };
            *slot += w;
        }
        for x in [&mut m.jaw, &mut m.round, &mut m.funnel, &mut m.tuck, &mut m.spread, &mut m.tongue, &mut m.blink] {
            *x = x.clamp(0.0, 1.0);
        }
        m
    }

    /// The measures of every frame of mixed codes `[T, 50]`.
    pub fn clip(&self, model: &VocaModel, mixed: &Array2<f32>) -> Vec<Mouth> {
        mixed
            .outer_iter()
            .map(|c| {
                let c = c.as_standard_layout();
                let a = model.decode_arkit(c.view());
                self.mouth(c.view(), a.as_slice().unwrap_or(&[]))
            })
            .collect()
    }
}

/// The thresholds of the mapping (see the module's list). Gaps are shares of the reference gap.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MouthRules {
    /// A: gap at most this share of the reference.
    pub closed: f32,
    /// C: gap at least this share.
    pub open: f32,
    /// D: gap at least this share.
    pub wide: f32,
    /// F: rounding at least this.
    pub pucker: f32,
    /// E: rounding plus funnelling at least this.
    pub rounded: f32,
    /// G: tuck at least this (and the gap below `open`).
    pub tuck: f32,
    /// H: tongue at least this.
    pub tongue: f32,
    /// The reference gap is never below this, millimetres.
    pub min_reference_mm: f32,
    /// X: a pause is voice off for at least this long, seconds.
    pub pause_s: f32,
    /// The last this many seconds of a pause are not rest: the mouth takes its first shape
    /// (a closure before /m b p/, say) ahead of the voice, as speakers do.
    pub onset_s: f32,
    /// Voice is off where the loudness (RMS over ±20 ms) is below this share of its clip's 95th
    /// percentile.
    pub voice_share: f32,
}

impl Default for MouthRules {
    fn default() -> Self {
        MouthRules {
            closed: 0.3,
            open: 0.55,
            wide: 0.8,
            pucker: 0.45,
            rounded: 0.35,
            tuck: 0.12,
            tongue: 0.5,
            min_reference_mm: 8.0,
            pause_s: 0.15,
            onset_s: 0.1,
            voice_share: 0.06,
        }
    }
}

/// Visemes of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Visemes {
    /// Rhubarb's shape (all of G, H, X allowed; see [`MouthShape::restricted`]).
    pub shape: MouthShape,
    /// OVR viseme weights, in [`OVR`] order; they sum to 1.
    pub ovr: [f32; 15],
    /// VRM weights, in [`VRM`] order; the mouth five sum to at most 1.
    pub vrm: [f32; 6],
}

fn smooth(x: f32, lo: f32, hi: f32) -> f32 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl MouthRules {
    /// Rhubarb's shape of a frame: `reference_mm` the reference gap, `pause` whether the frame
    /// lies in a pause (voice off long enough).
    pub fn shape(&self, m: &Mouth, reference_mm: f32, pause: bool) -> MouthShape {
        let g = m.gap_mm / reference_mm.max(self.min_reference_mm);
        if pause {
            MouthShape::X
        } else if g <= self.closed {
            MouthShape::A
        } else if m.tuck >= self.tuck && g < self.open {
            MouthShape::G
        } else if m.round >= self.pucker {
            MouthShape::F
        } else if m.round + m.funnel >= self.rounded {
            MouthShape::E
        } else if g >= self.wide {
            MouthShape::D
        } else if g >= self.open {
            MouthShape::C
        } else if m.tongue >= self.tongue {
            MouthShape::H
        } else {
            MouthShape::B
        }
    }

    /// Blended OVR and VRM weights of a frame (and its Rhubarb shape).
    pub fn visemes(&self, m: &Mouth, reference_mm: f32, pause: bool) -> Visemes {
        let shape = self.shape(m, reference_mm, pause);
        let g = m.gap_mm / reference_mm.max(self.min_reference_mm);
        // how much of the mouth each family takes, in order of priority; each takes a share of
        // what is left
        let mut left = 1.0f32;
        let mut take = |w: f32| {
            let t = (w.clamp(0.0, 1.0) * left).max(0.0);
            left -= t;
            t
        };
        let speech = if pause { 1.0 - smooth(g, self.closed, self.open) } else { 0.0 };
        let sil = take(speech);
        let lips_apart = smooth(g, 0.6 * self.closed, 1.4 * self.closed);
        let pp = take(1.0 - lips_apart);
        let ff = take(smooth(m.tuck, 0.5 * self.tuck, self.tuck) * (1.0 - smooth(g, self.open, self.wide)));
        let th = take(smooth(m.tongue, 0.5 * self.tongue, self.tongue));
        let rounding = smooth(m.round + 0.5 * m.funnel, 0.5 * self.rounded, self.pucker + 0.2);
        let rounded = take(rounding * lips_apart);
        let (o, u) = {
            let wide = smooth(g, self.closed, self.wide);
            (rounded * wide, rounded * (1.0 - wide))
        };
        let open = take(smooth(g, self.closed, self.wide));
        let spread = smooth(m.spread, 0.1, 0.6);
        let (aa, e, i) = {
            let wide = smooth(g, self.open, self.wide);
            let aa = open * (1.0 - spread) * (0.4 + 0.6 * wide);
            let rest = open - aa;
            (aa, rest * (0.3 + 0.7 * wide), rest * (0.7 - 0.7 * wide))
        };
        // the remainder: slightly open consonants, by jaw height and rounding
        let rest = left.max(0.0);
        let r = smooth(m.round + m.funnel, 0.1, self.rounded);
        let (ch, rr) = (rest * r * 0.6, rest * r * 0.4);
        let flat = rest * (1.0 - r);
        let jaw = smooth(m.jaw, 0.02, 0.15);
        let ss = flat * (1.0 - jaw) * 0.6;
        let dd = flat * (1.0 - jaw) * 0.4 + flat * jaw * 0.3;
        let nn = flat * jaw * 0.3;
        let kk = flat * jaw * 0.4;
        let mut ovr = [sil, pp, ff, th, dd, kk, ch, ss, nn, rr, aa, e, i, o, u];
        let sum: f32 = ovr.iter().sum();
        if sum > 0.0 {
            ovr.iter_mut().for_each(|x| *x /= sum);
        } else {
            ovr[0] = 1.0;
        }
        // VRM: the vowels' shapes; consonants show as a little of the nearest vowel
        let k = |x: f32| x.clamp(0.0, 1.0);
        let vrm = [
            k(ovr[10] + 0.3 * ovr[5]),
            k(ovr[12] + 0.3 * (ovr[4] + ovr[7] + ovr[8])),
            k(ovr[14] + 0.5 * ovr[6] + 0.4 * ovr[9]),
            k(ovr[11]),
            k(ovr[13]),
            m.blink,
        ];
        let mouth: f32 = vrm[..5].iter().sum();
        let vrm = if mouth > 1.0 { [vrm[0] / mouth, vrm[1] / mouth, vrm[2] / mouth, vrm[3] / mouth, vrm[4] / mouth, vrm[5]] } else { vrm };
        Visemes { shape, ovr, vrm }
    }
}

/// A running reference gap for live streams, where the clip's percentile is not known yet:
/// it rises at once to a new wide gap and decays with a half-life of `half_life_s`, never below
/// [`MouthRules::min_reference_mm`].
#[derive(Clone, Copy, Debug)]
pub struct LiveReference {
    value: f32,
    decay: f32,
}

impl LiveReference {
    /// Starts at `start_mm` (the 95th-percentile gap of a typical line, see
    /// [`TYPICAL_REFERENCE_MM`]).
    pub fn new(start_mm: f32, half_life_s: f32, fps: f32) -> LiveReference {
        LiveReference { value: start_mm, decay: 0.5f32.powf(1.0 / (half_life_s * fps).max(1.0)) }
    }

    /// Takes one frame's gap and returns the reference for it: a wider gap pulls it up within a
    /// few frames, otherwise it falls back towards [`TYPICAL_REFERENCE_MM`] × 0.6.
    pub fn update(&mut self, gap_mm: f32) -> f32 {
        let floor = TYPICAL_REFERENCE_MM * 0.6;
        self.value = if gap_mm > self.value { self.value + 0.2 * (gap_mm - self.value) } else { floor + (self.value - floor) * self.decay };
        self.value = self.value.max(floor);
        self.value
    }
}

/// The 95th-percentile lip gap of a typical line of the shipped model on the default head,
/// millimetres: where a [`LiveReference`] starts.
pub const TYPICAL_REFERENCE_MM: f32 = 12.0;

/// The `q` quantile (0…1) of `x`, nearest rank.
fn quantile(x: &[f32], q: f32) -> f32 {
    if x.is_empty() {
        return 0.0;
    }
    let mut v = x.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v[((q * (v.len() - 1) as f32).round() as usize).min(v.len() - 1)]
}

/// The frames of `frames` (at `fps`) that lie in a pause of `samples` (mono, `sample_rate`): the
/// loudness over ±20 ms stays below [`MouthRules::voice_share`] of its 95th percentile for at
/// least [`MouthRules::pause_s`], less the last [`MouthRules::onset_s`] before the voice.
pub fn pauses(rules: &MouthRules, samples: &[f32], sample_rate: u32, frames: usize, fps: f32) -> Vec<bool> {
    let sr = sample_rate as f32;
    let half = (0.020 * sr) as isize;
    let n = samples.len() as isize;
    let loud: Vec<f32> = (0..frames)
        .map(|i| {
            let c = (i as f32 / fps * sr) as isize;
            let (a, b) = ((c - half).clamp(0, n) as usize, (c + half).clamp(0, n) as usize);
            if b > a { (samples[a..b].iter().map(|x| x * x).sum::<f32>() / (b - a) as f32).sqrt() } else { 0.0 }
        })
        .collect();
    let floor = (rules.voice_share * quantile(&loud, 0.95)).max(1e-5);
    let off: Vec<bool> = loud.iter().map(|&l| l < floor).collect();
    let min_run = (rules.pause_s * fps).ceil() as usize;
    let mut out = vec![false; frames];
    let mut i = 0;
    while i < frames {
        if off[i] {
            let j = (i..frames).find(|&j| !off[j]).unwrap_or(frames);
            if j - i >= min_run {
                let end = if j < frames { j.saturating_sub((rules.onset_s * fps).round() as usize).max(i) } else { j };
                out[i..end].iter_mut().for_each(|x| *x = true);
            }
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// A clip's reference gap, millimetres: the 95th percentile of its gaps, never below
/// [`MouthRules::min_reference_mm`].
pub fn clip_reference_mm(rules: &MouthRules, mouths: &[Mouth]) -> f32 {
    let gaps: Vec<f32> = mouths.iter().map(|m| m.gap_mm).collect();
    quantile(&gaps, 0.95).max(rules.min_reference_mm)
}

/// The visemes of every frame of a clip, its measures `mouths` read by a [`MouthReader`],
/// against the clip's own reference gap; `pauses` from [`pauses`] (or empty: no audio known, no
/// X).
pub fn clip_visemes(rules: &MouthRules, mouths: &[Mouth], pauses: &[bool]) -> Vec<Visemes> {
    let reference = clip_reference_mm(rules, mouths);
    mouths.iter().enumerate().map(|(t, m)| rules.visemes(m, reference, pauses.get(t).copied().unwrap_or(false))).collect()
}

/// A run of frames with the same shape: Rhubarb's mouth cue.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MouthCue {
    /// Start, seconds.
    pub start: f64,
    /// End, seconds.
    pub end: f64,
    /// Shape.
    pub shape: MouthShape,
}

/// Rhubarb's cues of a track of per-frame shapes at `fps`, lasting `duration` seconds: runs of
/// one shape, restricted to `extended`; a run of one frame between two runs of one other shape
/// (a flicker) joins them unless it is an A or a G (a closure or a lip-teeth contact, brief by
/// nature, is never dropped).
pub fn cues(shapes: &[MouthShape], fps: f32, duration: f64, extended: ExtendedShapes) -> Vec<MouthCue> {
    let mut s: Vec<MouthShape> = shapes.iter().map(|s| s.restricted(extended)).collect();
    for t in 1..s.len().saturating_sub(1) {
        if s[t - 1] == s[t + 1] && s[t] != s[t - 1] && !matches!(s[t], MouthShape::A | MouthShape::G) {
            s[t] = s[t - 1];
        }
    }
    let mut out: Vec<MouthCue> = Vec::new();
    let fps = fps as f64;
    for (t, &shape) in s.iter().enumerate() {
        let start = t as f64 / fps;
        match out.last_mut() {
            Some(c) if c.shape == shape => {}
            _ => out.push(MouthCue { start, end: start, shape }),
        }
    }
    let n = out.len();
    for k in 0..n {
        out[k].end = if k + 1 < n { out[k + 1].start } else { duration.max(out[k].start) };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mouth(gap: f32) -> Mouth {
        Mouth { gap_mm: gap, jaw: gap / 40.0, ..Mouth::default() }
    }

    #[test]
    fn shapes_follow_the_measures() {
        let r = MouthRules::default();
        assert_eq!(r.shape(&mouth(1.0), 12.0, false), MouthShape::A);
        assert_eq!(r.shape(&mouth(1.0), 12.0, true), MouthShape::X, "rest in a pause");
        assert_eq!(r.shape(&mouth(5.0), 12.0, true), MouthShape::X);
        assert_eq!(r.shape(&mouth(5.0), 12.0, false), MouthShape::B);
        assert_eq!(r.shape(&mouth(7.5), 12.0, false), MouthShape::C);
        assert_eq!(r.shape(&mouth(11.0), 12.0, false), MouthShape::D);
        assert_eq!(r.shape(&Mouth { round: 0.6, ..mouth(5.0) }, 12.0, false), MouthShape::F);
        assert_eq!(r.shape(&Mouth { round: 0.2, funnel: 0.2, ..mouth(8.0) }, 12.0, false), MouthShape::E);
        assert_eq!(r.shape(&Mouth { tuck: 0.6, ..mouth(4.0) }, 12.0, false), MouthShape::G);
        assert_eq!(r.shape(&Mouth { tongue: 0.8, ..mouth(5.0) }, 12.0, false), MouthShape::H);
        // a clip with little motion is not read as wide open
        assert_eq!(r.shape(&mouth(3.0), 3.0, false), MouthShape::B);
    }

    #[test]
    fn weights_are_blended_and_sum_to_one() {
        let r = MouthRules::default();
        let mut last: Option<Visemes> = None;
        for k in 0..=200 {
            let m = Mouth { round: (k as f32 / 200.0) * 0.3, spread: 0.3, ..mouth(k as f32 * 0.08) };
            let v = r.visemes(&m, 12.0, false);
            let sum: f32 = v.ovr.iter().sum();
            assert!((sum - 1.0).abs() < 1e-4, "{sum}");
            assert!(v.ovr.iter().chain(&v.vrm).all(|w| (0.0..=1.0 + 1e-5).contains(w)));
            assert!(v.vrm[..5].iter().sum::<f32>() <= 1.0 + 1e-4);
            if let Some(l) = last {
                let jump = l.ovr.iter().zip(&v.ovr).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(jump < 0.15, "a 0.08 mm step moves a weight by {jump} at {k}");
            }
            last = Some(v);
        }
        let closed = r.visemes(&mouth(0.5), 12.0, false);
        assert!(closed.ovr[1] > 0.9, "PP at a closure: {:?}", closed.ovr);
        let open = r.visemes(&mouth(11.0), 12.0, false);
        assert!(open.ovr[10] > 0.5 && open.vrm[0] > 0.5, "aa when wide: {open:?}");
        let round = r.visemes(&Mouth { round: 0.8, ..mouth(4.0) }, 12.0, false);
        assert!(round.ovr[14] > 0.4 && round.vrm[2] > 0.4, "U and ou when puckered: {round:?}");
        let rest = r.visemes(&mouth(2.0), 12.0, true);
        assert!(rest.ovr[0] > 0.5, "sil in a pause: {rest:?}");
    }

    #[test]
    fn cues_keep_closures_and_drop_flicker() {
        use MouthShape::*;
        let s = [X, X, B, C, B, B, A, B, B, D, D, X];
        let c = cues(&s, 60.0, 0.2, ExtendedShapes::default());
        let shapes: Vec<_> = c.iter().map(|c| c.shape).collect();
        assert_eq!(shapes, [X, B, A, B, D, X]);
        assert_eq!(c[0].start, 0.0);
        assert!(c.windows(2).all(|w| w[0].end == w[1].start));
        assert_eq!(c.last().unwrap().end, 0.2);
        let basic = cues(&s, 60.0, 0.2, "".parse().unwrap());
        assert_eq!(basic[0].shape, A, "X becomes A without extended shapes");
    }

    #[test]
    fn extended_shapes_parse_as_rhubarb_does() {
        assert_eq!("GHX".parse::<ExtendedShapes>().unwrap(), ExtendedShapes::default());
        assert_eq!("x".parse::<ExtendedShapes>().unwrap(), ExtendedShapes { g: false, h: false, x: true });
        assert!("GQ".parse::<ExtendedShapes>().is_err());
        assert_eq!(MouthShape::G.restricted("HX".parse().unwrap()), MouthShape::B);
        assert_eq!(MouthShape::H.restricted("GX".parse().unwrap()), MouthShape::C);
        assert_eq!(MouthShape::from_letter('E'), Some(MouthShape::E));
        assert_eq!(MouthShape::A.preston_blair(), "MBP");
    }

    #[test]
    fn pauses_need_a_long_quiet_run() {
        let sr = 16_000;
        let mut s = vec![0.0f32; sr as usize];
        for (i, x) in s.iter_mut().enumerate() {
            // voice 0–0.3 s and 0.5–0.55 s... then silence
            let t = i as f32 / sr as f32;
            if t < 0.3 || (0.36..0.4).contains(&t) {
                *x = (t * 900.0).sin() * 0.3;
            }
        }
        let p = pauses(&MouthRules::default(), &s, sr, 60, 60.0);
        assert!(!p[5] && !p[17], "voiced");
        assert!(!p[20], "a 60 ms gap is no pause");
        assert!(p[40] && p[59], "the silent end is a pause");
        // a pause before the voice ends 0.1 s early: the mouth prepares the first sound
        let mut late = vec![0.0f32; sr as usize];
        for (i, x) in late.iter_mut().enumerate().skip(sr as usize / 2) {
            *x = (i as f32 * 0.05).sin() * 0.3;
        }
        let p = pauses(&MouthRules::default(), &late, sr, 60, 60.0);
        assert!(p[10] && p[22], "rest in the leading silence");
        assert!(!p[25] && !p[29], "the last 0.1 s before the voice is not rest: {:?}", &p[20..30]);
    }
}
