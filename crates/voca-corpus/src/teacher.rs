//! The articulatory teacher: phones with times → ARKit-52 face weights at 60 fps on the default
//! head, in one of the speaking styles.
//!
//! ## How
//! 1. Each phone becomes one or two *gestures* (a diphthong two): targets for eight articulatory
//!    channels (jaw, lip opening, rounding, funnelling, spreading, lower-lip tuck, lip closure,
//!    tongue) and a dominance for each channel.
//! 2. Coarticulation after Cohen and Massaro: each gesture's dominance is a function of time,
//!    `α · exp(−(τ/s)^1.5)` where τ is the distance to the gesture's core (the middle 70 % of the
//!    phone, moved earlier by the style's lead) and `s` the style's smoothness. Every channel is the
//!    dominance-weighted mean of the gestures' targets; rounding has low dominance on consonants, so
//!    it spreads over them as in speech ("stew" rounds the s), and consonants raise the jaw.
//! 3. Lip seals (p b m closure, f v tuck) have absolute dominance: averaging would smooth them away
//!    or spread them over the vowels. Each is complete from half the style's lead before the phone
//!    to its release (three quarters in, never before its middle), with smooth ramps of the style's
//!    smoothness in and 0.6 of it out. So the lips lead the sound by 0–50 ms (the style's
//!    `lead_s`) and are sealed at every bilabial's middle.
//! 4. Channels map onto ARKit shapes (`jawOpen` carries the jaw: the jaw joint stays at rest, one
//!    owner for each motion). The closure channel is not a fixed shape: for each frame the
//!    combination of `mouthClose` (never more than `jawOpen`, the only way it is meant to be used),
//!    `mouthRollUpper`, `mouthShrugLower`, `mouthShrugUpper` and `mouthPress` that brings the inner lip landmarks
//!    together on this head, given everything else the frame does, is solved for (a small
//!    non-negative least-squares problem on the head's linear landmark motion), and scaled by the
//!    closure channel. So a full closure is a zero lip gap on the head whatever the jaw does.
//! 5. Pauses: the face returns to rest in long silences and breathes in (a small opening) before
//!    the next phrase.
//!
//! Vertices are not part of the output: they are the head's linear function of the weights
//! (`HeadModel::vertices` with the weights as expression coefficients).

use ndarray::Axis;
use voca::head::{ARKIT_52, FaceParams, HeadModel};

use crate::phones::{Class, Phone};
use crate::styles::Style;
use crate::timing::PhoneSeg;

/// Output frame rate.
pub const FPS: f64 = 60.0;
/// Number of ARKit weights per frame.
pub const NUM_WEIGHTS: usize = 52;
/// One frame of ARKit weights, in [`ARKIT_52`] order.
pub type Weights = [f32; NUM_WEIGHTS];

/// Articulatory channels.
const JAW: usize = 0;
const LIP_OPEN: usize = 1;
const ROUND: usize = 2;
const FUNNEL: usize = 3;
const SPREAD: usize = 4;
const TUCK: usize = 5;
const CLOSE: usize = 6;
const TONGUE: usize = 7;
const NCH: usize = 8;

/// Shapes the closure solve may use, and their upper bounds (mouthClose is bounded by jawOpen).
const CLOSURE_SHAPES: [&str; 5] = ["mouthClose", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPress"];
const CLOSURE_MAX: [f32; 5] = [1.0, 0.7, 0.8, 0.6, 0.8];
/// Regularisation of the closure solve, mm² per unit weight²: mouthClose (the jaw's corrective)
/// is cheapest, pressing and rolling cost more.
const CLOSURE_COST: [f32; 5] = [0.02, 0.4, 0.6, 0.5, 0.5];

/// Shapes that part the lips: a held face's are released at seals, so a closure is not fought.
pub const LIP_PARTING: [&str; 6] =
    ["mouthUpperUpLeft", "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthStretchLeft", "mouthStretchRight"];

/// Releases the lip-parting part of a held `face` from `w` as a seal (`seal`: the larger of
/// the closure and tuck channels, 0…1) takes hold: at a full seal those shapes carry only what
/// speech gives them.
fn release_at_seals(w: &mut Weights, face: &Weights, seal: f32) {
    let s = seal.clamp(0.0, 1.0);
    if s <= 0.0 {
        return;
    }
    for name in LIP_PARTING {
        let i = arkit(name);
        w[i] = (w[i] - s * face[i]).clamp(0.0, 1.0);
    }
}

/// A gesture: targets and dominance per channel over a core interval.
#[derive(Clone, Copy, Debug)]
struct Gesture {
    /// Core interval in seconds (visual time, lead applied).
    core: (f64, f64),
    target: [f32; NCH],
    alpha: [f32; NCH],
}

/// A lip seal: a bilabial closure or a labiodental tuck, complete over `[contact, release]` with
/// smooth ramps in and out.
#[derive(Clone, Copy, Debug)]
struct Seal {
    contact: f64,
    release: f64,
    ramp_in: f64,
    ramp_out: f64,
    amount: f32,
    tuck: bool,
}

impl Seal {
    /// How complete the seal is at `t`, 0 … 1 (smoothstep ramps).
    fn at(&self, t: f64) -> f32 {
        let smooth = |x: f64| {
            let x = x.clamp(0.0, 1.0);
            (x * x * (3.0 - 2.0 * x)) as f32
        };
        if t < self.contact {
            smooth(1.0 - (self.contact - t) / self.ramp_in)
        } else if t > self.release {
            smooth(1.0 - (t - self.release) / self.ramp_out)
        } else {
            1.0
        }
    }
}

/// The seals of an utterance. The lips meet half the style's lead before the phone starts (the
/// movement towards them starts a ramp earlier, so the lips lead by up to the full lead) and part
/// at the release, three quarters into the phone (a stop's burst), moved earlier by half the lead
/// but never before the phone's middle: the lips are sealed at every bilabial's middle. A
/// bilabial seal shorter than `min_seal` seconds is lengthened, half on each side but never
/// released after the phone's end (the rest goes before the contact).
fn seals(phones: &[PhoneSeg], style: &Style, min_seal: f64) -> Vec<Seal> {
    let lead = f64::from(style.lead_s);
    let smooth = f64::from(style.smoothness_s);
    phones
        .iter()
        .filter(|p| p.phone.is_bilabial() || p.phone.class() == Class::Labiodental)
        .map(|p| {
            let tuck = !p.phone.is_bilabial();
            let mut contact = p.start - 0.5 * lead;
            let mut release = (p.end - 0.25 * p.duration() - 0.5 * lead).max(p.mid() + 0.5 / FPS).min(p.end).max(contact);
            let short = min_seal - (release - contact);
            if !tuck && short > 0.0 {
                release = (release + 0.5 * short).min(p.end.max(release));
                contact = release - min_seal;
            }
            let amount = if tuck { 0.8 + 0.2 * style.amplitude } else { 1.0 };
            Seal { contact, release, ramp_in: smooth, ramp_out: 0.6 * smooth, amount, tuck }
        })
        .collect()
}

/// One part of a phone (a diphthong has two): channel targets, dominances, and the openness the
/// jaw is calibrated to.
#[derive(Clone, Copy, Debug)]
struct Part {
    target: [f32; NCH],
    alpha: [f32; NCH],
    /// Openness (the evaluation's table, 0 … 1) whose lip gap the jaw target is solved for on the
    /// head; `None` keeps the table's jaw value (closures, tucks, silence).
    openness: Option<f32>,
}

/// Channel targets and dominances of a phone (before the style's gains). Jaw values are
/// replaced by the calibrated ones where a part names an openness.
fn phone_parts(p: Phone) -> Vec<Part> {
    use Phone::*;
    // [jaw, lip_open, round, funnel, spread, tuck, close, tongue]
    let v = |lip: f32, round: f32, funnel: f32, spread: f32| [0.0, lip, round, funnel, spread, 0.0, 0.0, 0.0];
    let vowel_alpha = [2.0, 1.0, 1.2, 1.0, 1.0, 1.0, 2.0, 1.0];
    let vw = |t: [f32; NCH], o: f32| Part { target: t, alpha: vowel_alpha, openness: Some(o) };
    match p {
        AA => vec![vw(v(0.5, 0.0, 0.0, 0.0), 1.0)],
        AE => vec![vw(v(0.45, 0.0, 0.0, 0.5), 0.9)],
        AH => vec![vw(v(0.4, 0.0, 0.0, 0.05), 0.8)],
        AO => vec![vw(v(0.35, 0.3, 0.3, 0.0), 0.85)],
        EH => vec![vw(v(0.35, 0.0, 0.0, 0.5), 0.7)],
        ER => vec![vw(v(0.2, 0.35, 0.2, 0.0), 0.5)],
        IH => vec![vw(v(0.2, 0.0, 0.0, 0.6), 0.45)],
        IY => vec![vw(v(0.1, 0.0, 0.0, 0.9), 0.35)],
        UH => vec![vw(v(0.15, 0.5, 0.2, 0.0), 0.45)],
        UW => vec![vw(v(0.05, 0.9, 0.15, 0.0), 0.35)],
        AW => vec![vw(v(0.45, 0.0, 0.1, 0.0), 0.95), vw(v(0.15, 0.6, 0.25, 0.0), 0.6)],
        AY => vec![vw(v(0.45, 0.0, 0.0, 0.0), 0.95), vw(v(0.15, 0.0, 0.0, 0.7), 0.6)],
        EY => vec![vw(v(0.3, 0.0, 0.0, 0.5), 0.7), vw(v(0.12, 0.0, 0.0, 0.8), 0.45)],
        OW => vec![vw(v(0.25, 0.4, 0.25, 0.0), 0.65), vw(v(0.1, 0.75, 0.15, 0.0), 0.45)],
        OY => vec![vw(v(0.3, 0.3, 0.3, 0.0), 0.85), vw(v(0.12, 0.0, 0.0, 0.6), 0.5)],
        Sil => vec![Part { target: [0.0; NCH], alpha: [0.5, 0.5, 0.4, 0.5, 0.5, 0.8, 0.8, 0.8], openness: None }],
        _ => {
            // consonants: weak dominance on what they do not control
            let mut t = [0.0f32; NCH];
            let mut a: [f32; NCH] = [0.5, 0.5, 0.15, 0.3, 0.25, 1.0, 1.0, 1.0];
            let mut openness = Some(p.openness());
            match p.class() {
                Class::Bilabial => {
                    t[JAW] = 0.06;
                    t[CLOSE] = 1.0;
                    a = [1.0, 3.0, 0.1, 3.0, 1.0, 1.0, 1.0, 2.0];
                    openness = None;
                }
                Class::Labiodental => {
                    t[JAW] = 0.04;
                    t[TUCK] = 1.0;
                    a = [1.5, 3.0, 0.3, 3.0, 0.5, 1.0, 1.0, 2.0];
                    openness = None;
                }
                Class::Dental => {
                    t[TONGUE] = 1.0;
                    t[LIP_OPEN] = 0.1;
                    a[JAW] = 1.2;
                    a[TONGUE] = 5.0;
                }
                Class::Alveolar => {
                    t[SPREAD] = if matches!(p, S | Z) { 0.35 } else { 0.2 };
                    // the jaw rises for alveolars, most of all for s and z (teeth together)
                    a[JAW] = if matches!(p, S | Z) { 2.0 } else { 1.2 };
                    a[SPREAD] = if matches!(p, S | Z) { 0.6 } else { 0.3 };
                }
                Class::Postalveolar => {
                    t[ROUND] = 0.45;
                    t[FUNNEL] = 0.2;
                    a[JAW] = 1.5;
                    a[ROUND] = 1.5;
                    a[FUNNEL] = 1.5;
                }
                Class::Velar => {
                    a[JAW] = 0.8;
                }
                Class::Glottal => {
                    a = [0.05; NCH];
                }
                Class::Approximant => match p {
                    W => {
                        t[ROUND] = 1.0;
                        t[FUNNEL] = 0.1;
                        a[JAW] = 1.0;
                        a[ROUND] = 6.0;
                        a[FUNNEL] = 2.0;
                    }
                    Y => {
                        t[SPREAD] = 0.6;
                        a[JAW] = 1.0;
                        a[SPREAD] = 1.0;
                    }
                    _ => {
                        t[ROUND] = 0.4;
                        t[FUNNEL] = 0.15;
                        a[JAW] = 0.8;
                        a[ROUND] = 1.5;
                        a[FUNNEL] = 1.5;
                    }
                },
                Class::Silence | Class::Vowel => unreachable!("handled above"),
            }
            if p != HH {
                // consonants close the lip-only opening of the vowels around them
                a[LIP_OPEN] = a[LIP_OPEN].max(CONSONANT_LIP_DOMINANCE);
            }
            vec![Part { target: t, alpha: a, openness }]
        }
    }
}

/// Least dominance of consonants on the lip-only opening.
const CONSONANT_LIP_DOMINANCE: f32 = 1.5;

/// Lip gap (mm) of the most open vowel (aa, openness 1) in the neutral style, before
/// coarticulation; other openness values map linearly between the rest gap and this.
pub const OPEN_GAP_MM: f32 = 16.0;

/// The teacher for one head: ARKit shape indices and the head's linear lip-landmark motion.
#[derive(Clone, Debug)]
pub struct Teacher {
    /// Index of every ARKit name in the head's expression basis.
    idx: [usize; NUM_WEIGHTS],
    /// Upper minus lower inner-lip landmark at rest, mm.
    delta0: [f32; 3],
    /// Change of that difference per unit of each ARKit weight, mm.
    ddelta: [[f32; 3]; NUM_WEIGHTS],
    /// Every phone's parts with calibrated jaw targets, in [`Phone::ALL`] order.
    parts: Vec<Vec<Part>>,
    /// Shortest complete bilabial seal, seconds (0: a seal lasts as its phone allows).
    min_bilabial_seal_s: f64,
}

/// Index of an ARKit name in [`ARKIT_52`].
pub fn arkit(name: &str) -> usize {
    ARKIT_52.iter().position(|n| *n == name).unwrap_or_else(|| panic!("`{name}` is not an ARKit shape"))
}

/// The project's default head, `assets/heads/default.vhead`.
pub fn default_head() -> anyhow::Result<HeadModel> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/heads/default.vhead");
    HeadModel::load(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

impl Teacher {
    /// The same teacher with every bilabial sealed for at least `seconds` (synthesisers give
    /// /b/ and /p/ acoustic segments of 30–40 ms in fast speech, shorter than the lips stay
    /// shut). The shipped corpus uses none; `voca-corpus reteach --min-bilabial-seal` tries it.
    pub fn with_min_bilabial_seal(mut self, seconds: f64) -> Self {
        self.min_bilabial_seal_s = seconds.max(0.0);
        self
    }

    /// A teacher for a head whose expression basis has all 52 ARKit shapes.
    pub fn new(head: &HeadModel) -> anyhow::Result<Self> {
        let mut idx = [0usize; NUM_WEIGHTS];
        for (k, name) in ARKIT_52.iter().enumerate() {
            idx[k] = head.expression.index(name).ok_or_else(|| anyhow::anyhow!("head `{}` has no expression shape `{name}`", head.name))?;
        }
        let (u, l) = (head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?);
        let rest = head.vertices(&FaceParams::default())?;
        let delta0 = std::array::from_fn(|c| (rest[[u, c]] - rest[[l, c]]) * 1000.0);
        let mut ddelta = [[0.0f32; 3]; NUM_WEIGHTS];
        for (k, &e) in idx.iter().enumerate() {
            let shape = head.expression.data.index_axis(Axis(0), e);
            ddelta[k] = std::array::from_fn(|c| (shape[[u, c]] - shape[[l, c]]) * 1000.0);
        }
        let mut teacher = Teacher { idx, delta0, ddelta, parts: Vec::new(), min_bilabial_seal_s: 0.0 };
        teacher.parts = Phone::ALL.iter().map(|&p| phone_parts(p).into_iter().map(|part| teacher.calibrate(part)).collect()).collect();
        Ok(teacher)
    }

    /// Solves a part's jaw target so its lip gap on the head, alone and in the neutral mapping,
    /// is the rest gap plus `openness` of the way to [`OPEN_GAP_MM`] (bisection; the gap grows with
    /// the jaw).
    fn calibrate(&self, mut part: Part) -> Part {
        let Some(o) = part.openness else { return part };
        let rest = self.lip_gap_mm(&[0.0; NUM_WEIGHTS]);
        let want = rest + o * (OPEN_GAP_MM - rest);
        let neutral = Style::neutral_mapping();
        let gap = |jaw: f32| {
            let mut ch = part.target;
            ch[JAW] = jaw;
            ch[CLOSE] = 0.0;
            self.lip_gap_mm(&self.weights(&ch, &neutral))
        };
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if gap(mid) < want { lo = mid } else { hi = mid }
        }
        part.target[JAW] = 0.5 * (lo + hi);
        part
    }

    /// Calibrated jaw targets of a phone's parts (one, or two for a diphthong).
    pub fn jaw_targets(&self, p: Phone) -> Vec<f32> {
        self.parts[p.index()].iter().map(|part| part.target[JAW]).collect()
    }

    /// A teacher for the default head.
    pub fn for_default_head() -> anyhow::Result<Self> {
        Teacher::new(&default_head()?)
    }

    /// Expression coefficients for `head` (in its basis order) from ARKit weights.
    pub fn expression(&self, weights: &Weights, basis_len: usize) -> Vec<f32> {
        let mut psi = vec![0.0; basis_len];
        for (k, &w) in weights.iter().enumerate() {
            psi[self.idx[k]] = w;
        }
        psi
    }

    /// The inner lip gap (mm) these weights give on the head, from its linear landmark motion.
    pub fn lip_gap_mm(&self, w: &Weights) -> f32 {
        let d = self.delta(w);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }

    fn delta(&self, w: &Weights) -> [f32; 3] {
        let mut d = self.delta0;
        for (k, &x) in w.iter().enumerate() {
            if x != 0.0 {
                for (dc, dd) in d.iter_mut().zip(self.ddelta[k]) {
                    *dc += x * dd;
                }
            }
        }
        d
    }

    /// Renders phones covering `[0, duration]` into ARKit weights at 60 fps in `style`:
    /// `voca::net::frame_count(duration)` frames, frame `i` at `i / 60` s.
    pub fn render(&self, phones: &[PhoneSeg], duration: f64, style: &Style) -> Vec<Weights> {
        self.render_with(phones, duration, style, None)
    }

    /// [`Teacher::render`] with a `face` held under the speech (an emotion's, see
    /// [`crate::emotions`]): its lip-parting shapes ([`LIP_PARTING`]) are released as a seal
    /// takes hold, and the seal is solved on top of everything else, so bilabials still seal
    /// and /f v/ still tuck.
    pub fn render_with_face(&self, phones: &[PhoneSeg], duration: f64, style: &Style, face: &Weights) -> Vec<Weights> {
        self.render_with(phones, duration, style, Some(face))
    }

    fn render_with(&self, phones: &[PhoneSeg], duration: f64, style: &Style, face: Option<&Weights>) -> Vec<Weights> {
        let gestures = self.gestures(phones, style);
        let seals = seals(phones, style, self.min_bilabial_seal_s);
        let n = voca::net::frame_count(duration as f32);
        let mut out = Vec::with_capacity(n);
        let reach = 0.6;
        let smooth_s = f64::from(style.smoothness_s);
        let mut first = 0;
        for i in 0..n {
            let t = i as f64 / FPS;
            while first < gestures.len() && gestures[first].core.1 < t - reach {
                first += 1;
            }
            let mut num = [0.0f64; NCH];
            let mut den = [1e-6f64; NCH]; // a faint rest gesture everywhere
            for g in gestures[first..].iter().take_while(|g| g.core.0 <= t + reach) {
                let dist = if t < g.core.0 {
                    g.core.0 - t
                } else if t > g.core.1 {
                    t - g.core.1
                } else {
                    0.0
                };
                let fall = (-(dist / smooth_s).powf(1.5)).exp();
                for ch in 0..NCH {
                    let d = f64::from(g.alpha[ch]) * fall;
                    num[ch] += d * f64::from(g.target[ch]);
                    den[ch] += d;
                }
            }
            let mut ch: [f32; NCH] = std::array::from_fn(|c| (num[c] / den[c]) as f32);
            let (close, tuck) = seals.iter().fold((0.0f32, 0.0f32), |(c, k), s| {
                let v = s.amount * s.at(t);
                if s.tuck { (c, k.max(v)) } else { (c.max(v), k) }
            });
            ch[CLOSE] = close;
            ch[TUCK] = tuck * (1.0 - close);
            let mut w = self.weights_with(&ch, style, face);
            if let Some(face) = face {
                release_at_seals(&mut w, face, ch[CLOSE].max(ch[TUCK]));
                let close = ch[CLOSE].clamp(0.0, 1.0);
                if close > 1e-3 {
                    self.seal(&mut w, close);
                }
            }
            out.push(w);
        }
        out
    }

    /// ARKit weights of one frame from channel values.
    fn weights(&self, ch: &[f32; NCH], style: &Style) -> Weights {
        self.weights_with(ch, style, None)
    }

    /// [`Teacher::weights`] with an emotion's face added before the lip seal is solved (with a
    /// face, the caller solves it, after the face's lip-parting shapes are released).
    fn weights_with(&self, ch: &[f32; NCH], style: &Style, face: Option<&Weights>) -> Weights {
        let mut w = [0.0f32; NUM_WEIGHTS];
        let (left, right) = (1.0 + style.asymmetry, 1.0 - style.asymmetry);
        let mut set = |name: &str, v: f32| w[arkit(name)] = v.clamp(0.0, 1.0);
        set("jawOpen", ch[JAW]);
        set("mouthLowerDownLeft", ch[LIP_OPEN] * 0.6 * left);
        set("mouthLowerDownRight", ch[LIP_OPEN] * 0.6 * right);
        // the tuck: lower lip up and slightly in, under the upper teeth, upper lip a little up
        set("mouthUpperUpLeft", (ch[LIP_OPEN] * 0.35 + ch[TUCK] * 0.2) * left);
        set("mouthUpperUpRight", (ch[LIP_OPEN] * 0.35 + ch[TUCK] * 0.2) * right);
        set("mouthRollLower", ch[TUCK] * 0.3);
        set("mouthShrugLower", ch[TUCK] * 0.3);
        set("mouthPucker", ch[ROUND]);
        set("mouthFunnel", ch[FUNNEL]);
        set("mouthStretchLeft", ch[SPREAD] * 0.45 * left);
        set("mouthStretchRight", ch[SPREAD] * 0.45 * right);
        set("mouthSmileLeft", (ch[SPREAD] * 0.12 + style.smile_bias) * left);
        set("mouthSmileRight", (ch[SPREAD] * 0.12 + style.smile_bias) * right);
        set("tongueOut", ch[TONGUE] * 0.35);
        let shift = style.asymmetry.abs() * 0.15;
        if style.asymmetry > 0.0 {
            set("mouthLeft", shift);
        } else if style.asymmetry < 0.0 {
            set("mouthRight", shift);
        }
        if let Some(face) = face {
            for (x, f) in w.iter_mut().zip(face) {
                *x = (*x + f).clamp(0.0, 1.0);
            }
            return w;
        }
        let close = ch[CLOSE].clamp(0.0, 1.0);
        if close > 1e-3 {
            self.seal(&mut w, close);
        }
        w
    }

    /// Adds the closure shapes that bring the inner lips together given the rest of the frame,
    /// scaled by the closure channel `close`.
    fn seal(&self, w: &mut Weights, close: f32) {
        let x = self.solve_closure(w);
        for (k, name) in CLOSURE_SHAPES.iter().enumerate() {
            let v = x[k] * close;
            if *name == "mouthPress" {
                w[arkit("mouthPressLeft")] = (w[arkit("mouthPressLeft")] + v).clamp(0.0, 1.0);
                w[arkit("mouthPressRight")] = (w[arkit("mouthPressRight")] + v).clamp(0.0, 1.0);
            } else {
                let i = arkit(name);
                w[i] = (w[i] + v).clamp(0.0, 1.0);
            }
        }
    }

    /// The closure shapes' weights that bring the inner lips together given the rest of the
    /// frame: minimises |δ + A x|² + Σ cost_k x_k² over 0 ≤ x ≤ max (mouthClose ≤ jawOpen) by
    /// projected coordinate descent (a 5-variable convex problem).
    fn solve_closure(&self, w: &Weights) -> [f32; CLOSURE_SHAPES.len()] {
        let d = self.delta(w);
        let cols: [[f32; 3]; CLOSURE_SHAPES.len()] = std::array::from_fn(|k| {
            if CLOSURE_SHAPES[k] == "mouthPress" {
                let (a, b) = (self.ddelta[arkit("mouthPressLeft")], self.ddelta[arkit("mouthPressRight")]);
                [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
            } else {
                self.ddelta[arkit(CLOSURE_SHAPES[k])]
            }
        });
        let mut hi = CLOSURE_MAX;
        hi[0] = hi[0].min(w[arkit("jawOpen")]);
        let mut x = [0.0f32; CLOSURE_SHAPES.len()];
        let dot = |a: &[f32; 3], b: &[f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for _ in 0..60 {
            for k in 0..CLOSURE_SHAPES.len() {
                // residual without x_k
                let mut r = d;
                for (j, col) in cols.iter().enumerate() {
                    if j != k {
                        for c in 0..3 {
                            r[c] += x[j] * col[c];
                        }
                    }
                }
                let denom = dot(&cols[k], &cols[k]) + CLOSURE_COST[k];
                x[k] = (-dot(&r, &cols[k]) / denom).clamp(0.0, hi[k]);
            }
        }
        x
    }
}

impl Teacher {
    /// The gestures of an utterance, sorted by core start.
    fn gestures(&self, phones: &[PhoneSeg], style: &Style) -> Vec<Gesture> {
        let lead = f64::from(style.lead_s);
        let amp = style.amplitude;
        let mut out = Vec::with_capacity(phones.len() * 2);
        let total = phones.last().map_or(0.0, |p| p.end);
        for (i, p) in phones.iter().enumerate() {
            let parts = &self.parts[p.phone.index()];
            let n = parts.len() as f64;
            for (k, &Part { mut target, alpha, .. }) in parts.iter().enumerate() {
                // the span of this part of the phone
                let (s, e) = (p.start + p.duration() * k as f64 / n, p.start + p.duration() * (k + 1) as f64 / n);
                let d = e - s;
                target[JAW] *= style.jaw_gain * amp;
                target[LIP_OPEN] *= style.lip_gain * amp;
                target[ROUND] *= style.round_gain * amp;
                target[FUNNEL] *= style.round_gain * amp;
                target[SPREAD] *= style.spread_gain * amp;
                target[TUCK] *= 0.8 + 0.2 * amp;
                target[TONGUE] *= style.tongue;
                let mut core = (s + 0.15 * d - lead, e - 0.15 * d - lead);
                if p.phone == Phone::Sil {
                    // rest holds over the pause, leaving room to move in and out of it
                    core = (s + 0.08f64.min(0.3 * d), e - 0.08f64.min(0.3 * d) - lead);
                }
                if core.1 < core.0 {
                    let m = 0.5 * (core.0 + core.1);
                    core = (m, m);
                }
                out.push(Gesture { core, target, alpha });
            }
            // breathe in before speech resumes after a long pause (not after the last phrase)
            if p.phone == Phone::Sil && p.duration() >= 0.3 && style.breath > 0.0 && i + 1 < phones.len() && p.end < total {
                let mut target = [0.0; NCH];
                target[JAW] = 0.1 * style.breath;
                target[LIP_OPEN] = 0.2 * style.breath;
                let alpha = [1.5, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
                let core = (p.end - 0.28 - lead, p.end - 0.1 - lead);
                out.push(Gesture { core, target, alpha });
            }
        }
        out.sort_by(|a, b| a.core.0.total_cmp(&b.core.0));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::styles::default_styles;

    fn seg(v: &[(f64, f64, Phone)]) -> Vec<PhoneSeg> {
        v.iter().map(|&(start, end, phone)| PhoneSeg { start, end, phone }).collect()
    }

    #[test]
    fn linear_lip_model_matches_the_head() {
        let head = default_head().unwrap();
        let t = Teacher::new(&head).unwrap();
        let mut w = [0.0; NUM_WEIGHTS];
        w[arkit("jawOpen")] = 0.3;
        w[arkit("mouthFunnel")] = 0.2;
        w[arkit("mouthSmileLeft")] = 0.4;
        let v = head.vertices(&FaceParams { expression: &t.expression(&w, head.expression.len()), ..Default::default() }).unwrap();
        let gap = head.lip_gap(&v).unwrap() * 1000.0;
        assert!((gap - t.lip_gap_mm(&w)).abs() < 0.01, "{gap} vs {}", t.lip_gap_mm(&w));
    }

    #[test]
    fn closure_solve_closes_the_lips_at_any_jaw() {
        let t = Teacher::for_default_head().unwrap();
        for jaw in [0.0, 0.1, 0.2, 0.35, 0.5] {
            let mut w = [0.0; NUM_WEIGHTS];
            w[arkit("jawOpen")] = jaw;
            w[arkit("mouthPucker")] = 0.3;
            let open = t.lip_gap_mm(&w);
            let mut ch = [0.0; NCH];
            ch[JAW] = jaw;
            ch[ROUND] = 0.3;
            ch[CLOSE] = 1.0;
            let closed = t.weights(&ch, &default_styles()[0]);
            assert!(closed[arkit("mouthClose")] <= jaw + 1e-6, "mouthClose only with jawOpen");
            let gap = t.lip_gap_mm(&closed);
            assert!(gap < 0.5, "jaw {jaw}: gap {open:.2} mm → {gap:.2} mm");
        }
    }

    #[test]
    fn frames_cover_the_audio_and_rest_is_rest() {
        let t = Teacher::for_default_head().unwrap();
        let p = seg(&[(0.0, 0.5, Phone::Sil), (0.5, 0.7, Phone::AA), (0.7, 1.3, Phone::Sil)]);
        let f = t.render(&p, 1.3, &default_styles()[0]);
        assert_eq!(f.len(), 78);
        let jaw = arkit("jawOpen");
        assert!(f[0].iter().all(|&x| x.abs() < 0.02), "rest at the start: {:?}", f[0]);
        assert!(f[36][jaw] > 0.3, "aa opens the jaw: {}", f[36][jaw]);
        assert!(f[77][jaw] < 0.02, "rest at the end");
        assert!(f.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
    }

    #[test]
    fn the_mouth_rests_and_breathes_in_a_long_pause() {
        let t = Teacher::for_default_head().unwrap();
        let p = seg(&[(0.0, 0.3, Phone::AA), (0.3, 1.3, Phone::Sil), (1.3, 1.6, Phone::AA), (1.6, 2.0, Phone::Sil)]);
        let style = &default_styles()[0];
        let f = t.render(&p, 2.0, style);
        let rest = t.lip_gap_mm(&[0.0; NUM_WEIGHTS]);
        let gap = |s: f64| t.lip_gap_mm(&f[(s * FPS).round() as usize]);
        assert!((gap(0.7) - rest).abs() < 0.3, "rest in the pause: {:.2} vs {rest:.2} mm", gap(0.7));
        assert!(gap(1.1) > rest + 1.0, "a breath before the next phrase: {:.2} mm", gap(1.1));
        assert!((gap(1.95) - rest).abs() < 0.3, "no breath after the last phrase: {:.2} mm", gap(1.95));
        let mut calm = style.clone();
        calm.breath = 0.0;
        let g = t.lip_gap_mm(&t.render(&p, 2.0, &calm)[(1.1 * FPS) as usize]);
        assert!((g - rest).abs() < 0.3, "breath 0 does not breathe: {g:.2} mm");
    }

    #[test]
    fn asymmetry_favours_one_side() {
        let t = Teacher::for_default_head().unwrap();
        let p = seg(&[(0.0, 0.2, Phone::Sil), (0.2, 0.6, Phone::IY), (0.6, 0.8, Phone::Sil)]);
        let lopsided = default_styles().into_iter().find(|s| s.name == "lopsided").unwrap();
        let w = t.render(&p, 0.8, &lopsided)[24];
        assert!(w[arkit("mouthStretchLeft")] > 1.5 * w[arkit("mouthStretchRight")]);
        assert!(w[arkit("mouthLeft")] > 0.0 && w[arkit("mouthRight")] == 0.0);
        let neutral = t.render(&p, 0.8, &default_styles()[0])[24];
        assert_eq!(neutral[arkit("mouthStretchLeft")], neutral[arkit("mouthStretchRight")]);
    }

    #[test]
    fn lead_moves_motion_earlier() {
        let t = Teacher::for_default_head().unwrap();
        let p = seg(&[(0.0, 0.5, Phone::Sil), (0.5, 0.8, Phone::AA), (0.8, 1.4, Phone::Sil)]);
        let mut s = default_styles()[0].clone();
        s.lead_s = 0.0;
        let late = t.render(&p, 1.4, &s);
        s.lead_s = 0.05;
        let early = t.render(&p, 1.4, &s);
        let jaw = arkit("jawOpen");
        let onset = |f: &[Weights]| f.iter().position(|w| w[jaw] > 0.2).unwrap();
        assert_eq!(onset(&late) - onset(&early), 3, "50 ms is 3 frames");
    }

    #[test]
    fn a_short_bilabial_is_sealed_for_the_shortest_seal_and_released_within_it() {
        const MIN_BILABIAL_SEAL_S: f64 = 0.05;
        let plain = Teacher::for_default_head().unwrap();
        let t = plain.clone().with_min_bilabial_seal(MIN_BILABIAL_SEAL_S);
        // "clubs": a 30 ms /b/ between a vowel and /z/
        let p =
            seg(&[(0.0, 0.3, Phone::Sil), (0.3, 0.5, Phone::AH), (0.5, 0.53, Phone::B), (0.53, 0.65, Phone::Z), (0.65, 1.0, Phone::Sil)]);
        let f = t.render(&p, 1.0, &default_styles()[0]);
        let sealed: Vec<usize> = (0..f.len()).filter(|&i| t.lip_gap_mm(&f[i]) < 0.5).collect();
        let dur = (sealed.last().unwrap() - sealed.first().unwrap() + 1) as f64 / FPS;
        assert!(dur >= MIN_BILABIAL_SEAL_S - 1.0 / FPS, "sealed for {dur:.3} s: frames {sealed:?}");
        assert!(*sealed.last().unwrap() as f64 / FPS <= 0.53 + 0.5 / FPS, "released by the end of the /b/: {sealed:?}");
        // without the option the seal is as long as the phone allows: shorter
        let f0 = plain.render(&p, 1.0, &default_styles()[0]);
        let n0 = (0..f0.len()).filter(|&i| plain.lip_gap_mm(&f0[i]) < 0.5).count();
        assert!(n0 < sealed.len(), "{n0} vs {} sealed frames", sealed.len());
        // a long /m/ keeps its own timing
        let long =
            seg(&[(0.0, 0.3, Phone::Sil), (0.3, 0.5, Phone::AA), (0.5, 0.65, Phone::M), (0.65, 0.9, Phone::AA), (0.9, 1.2, Phone::Sil)]);
        let g = t.render(&long, 1.2, &default_styles()[0]);
        let n = (0..g.len()).filter(|&i| t.lip_gap_mm(&g[i]) < 0.5).count();
        assert!(n as f64 / FPS > 0.06, "{n} sealed frames");
    }
}
