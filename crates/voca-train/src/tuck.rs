//! Fitting a model's labiodental layer (`voca-train fit-tuck`): at /f v/ the lower lip meets
//! the upper incisors.
//!
//! The teacher tucks the lower lip at /f v/ with the head's own shapes (`mouthRollLower`,
//! `mouthShrugLower`, `mouthUpperUp`), and those stop short: the lower lip's nearest approach to
//! the upper incisor edge stays near its rest distance (about 2.7 mm on the default head), so no
//! model trained on the teacher comes within the 2 mm of a contact. The layer is the seal
//! layer's kind ([`voca::net::SealLayer`], in the file's `voca.tuck`), with a geometric target
//! instead of the teacher's:
//! - the **rows**: the vector from the upper incisor edge to the lower-lip vertex nearest it at
//!   rest ([`tuck_points`], the points of the evaluation's labiodental measure), mm, as a linear
//!   function of the code on the vertex decoder and, when asked, the ARKit head;
//! - the **detector**: logistic regression of "the teacher tucks" (its `mouthRollLower`, which
//!   only its tuck drives, at or above half a full tuck's weight) on the codes the model hands
//!   out through its speech gate and seal layer, so the layer acts after the seal and learns to
//!   leave sealed bilabials alone;
//! - the **correction**: as the seal's, the most likely code change that brings the rows to the
//!   target, the rest vector shortened to [`TuckOptions::contact_mm`], while the mouth's width,
//!   the lower teeth, the jaw output and the upper lip's height are held, so the lower lip comes
//!   up and in by itself.
//!
//! The report counts, on held-out utterances, the teacher's tucked frames the layer tucks and the
//! distance it leaves there, and the frames of other kinds it touches.

use std::path::Path;

use anyhow::Context;
use ndarray::{Array1, Array2, Axis};
use voca::CODE_DIM;
use voca::head::{FaceParams, HeadModel};
use voca::net::{SealLayer, VocaModel, VocaWeights};
use voca_corpus::corpus::Split;

use crate::data::Dataset;
use crate::seal::{ClampedArkit, arkit_row, code_prior, correction, decoder_row, detector, held_rows, layer_of, shape_differences};

/// The teacher's tuck drives `mouthRollLower` to 0.3 × its amount (0.8…1): a frame counts as
/// tucked at half of the smallest full tuck.
pub const TUCKED_ROLL: f32 = 0.12;

/// How to fit.
#[derive(Clone, Debug)]
pub struct TuckOptions {
    /// Training utterances used (spread over the corpus's train split).
    pub utterances: usize,
    /// Held-out utterances for the report (the validation split).
    pub held_out: usize,
    /// Detector probability at and below which codes pass unchanged.
    pub low: f32,
    /// Probability at and above which codes are tucked fully.
    pub high: f32,
    /// Ridge on the detector's weights, relative to the frame count.
    pub ridge: f64,
    /// The distance (mm) from the incisor edge the lower-lip vertex is brought to.
    pub contact_mm: f64,
    /// Whether the ARKit output is corrected too (its rows on the head's shapes).
    pub arkit: bool,
    /// How firmly the correction holds the ARKit weights still outside the ARKit rows.
    pub arkit_stiffness: f64,
    /// How softly the correction meets the targets (as the seal's).
    pub softness: f64,
    /// Whether the detector also reads the frame's feature row, not the code alone.
    pub features: bool,
    /// The layer's reach ([`SealLayer::reach_mm`]): full strength up to the first distance
    /// (mm, lower lip to incisor edge), none from the second.
    pub reach_mm: Option<[f32; 2]>,
}

impl Default for TuckOptions {
    fn default() -> Self {
        TuckOptions {
            utterances: 600,
            held_out: 150,
            low: 0.5,
            high: 0.85,
            ridge: 1e-3,
            contact_mm: 1.0,
            arkit: true,
            arkit_stiffness: 10.0,
            softness: 1e-4,
            features: true,
            reach_mm: None,
        }
    }
}

/// Frame counts on one set of utterances.
#[derive(Clone, Debug, Default)]
pub struct TuckReport {
    /// Frames.
    pub frames: usize,
    /// Frames where the teacher tucks.
    pub tucked: usize,
    /// Of those, tucked by the layer at full strength.
    pub tucked_full: usize,
    /// Of those, touched at all.
    pub tucked_touched: usize,
    /// Frames where the teacher neither tucks nor comes near (its rollers at zero).
    pub other: usize,
    /// Of those, touched by the layer.
    pub other_touched: usize,
    /// Mean distance (mm) of the lower-lip vertex from the incisor edge at the teacher's tucked
    /// frames, vertex path: network, through the layer.
    pub tucked_mm: [f64; 2],
    /// The same on the ARKit path, the weights clamped to [0, 1] as a character shows them.
    pub tucked_arkit_mm: [f64; 2],
    /// Mean inner-lip gap (`lip_upper_inner` to `lip_lower_inner`, mm) at the teacher's tucked
    /// frames on the vertex path: network, through the layer; and the teacher's own.
    pub tucked_lip_gap_mm: [f64; 3],
}

/// The inner lips' gap vector (mm) of a code on the vertex decoder and of the teacher's weights
/// on the head.
struct LipGap {
    rows: Array2<f64>,
    bias: Array1<f64>,
    rest: Array1<f64>,
    shapes: Array2<f64>,
}

impl LipGap {
    fn new(weights: &VocaWeights, head: &HeadModel, names: &[String]) -> anyhow::Result<Self> {
        let (u, l) = (head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?);
        let rest = head.vertices(&FaceParams::default())?;
        let mut g = LipGap {
            rows: Array2::zeros((3, CODE_DIM)),
            bias: Array1::zeros(3),
            rest: Array1::zeros(3),
            shapes: Array2::zeros((names.len(), 3)),
        };
        for c in 0..3 {
            let (r, o) = decoder_row(&weights.decoder, u, l, c);
            g.rows.row_mut(c).assign(&r);
            g.bias[c] = o;
            g.rest[c] = f64::from(rest[[u, c]] - rest[[l, c]]) * 1e3;
            g.shapes.column_mut(c).assign(&Array1::from(shape_differences(head, names, u, l, c)));
        }
        Ok(g)
    }

    fn code(&self, code: &[f32]) -> f64 {
        let z: Array1<f64> = code.iter().map(|&x| f64::from(x)).collect();
        (self.rows.dot(&z) + &self.bias + &self.rest).mapv(|x| x * x).sum().sqrt()
    }

    fn teacher(&self, weights: ndarray::ArrayView1<f32>) -> f64 {
        let w: Array1<f64> = weights.iter().map(|&x| f64::from(x)).collect();
        (w.dot(&self.shapes) + &self.rest).mapv(|x| x * x).sum().sqrt()
    }
}

/// The fitted layer and its reports.
#[derive(Clone, Debug)]
pub struct TuckFit {
    /// The layer for the model file.
    pub layer: SealLayer,
    /// On the training utterances.
    pub train: TuckReport,
    /// On the held-out utterances.
    pub held_out: TuckReport,
}

/// The layer's two vertices: the lower-lip vertex of the labiodental measure
/// ([`crate::eval::labiodental_points`]) nearest the upper incisor edge at rest, and that edge.
pub fn tuck_points(head: &HeadModel) -> anyhow::Result<[usize; 2]> {
    let (edge, lower) = crate::eval::labiodental_points(head)?.context("the head has no upper teeth to tuck the lower lip under")?;
    let t = &head.template;
    let d = |v: usize| (0..3).map(|c| (t[[v, c]] - t[[edge, c]]).powi(2)).sum::<f32>();
    let lip = lower.into_iter().min_by(|&a, &b| d(a).total_cmp(&d(b))).context("no lower-lip vertex")?;
    Ok([lip, edge])
}

/// Rows `[2·3, 50]` and offsets (mm): the lower-lip vertex less the incisor edge on the vertex
/// decoder (rows 0–2) and on the ARKit head (rows 3–5).
pub fn tuck_rows(weights: &VocaWeights, head: &HeadModel, [lip, edge]: [usize; 2]) -> anyhow::Result<(Array2<f64>, Array1<f64>)> {
    let d = &weights.decoder;
    anyhow::ensure!(
        d.out_features == head.vertex_count() * 3,
        "the model's decoder is for {} vertices, the head has {}",
        d.out_features / 3,
        head.vertex_count()
    );
    let names = &weights.meta.arkit_names;
    anyhow::ensure!(weights.arkit.out_features == names.len() && !names.is_empty(), "the model has no ARKit output");
    let rest = head.vertices(&FaceParams::default())?;
    let mut g = Array2::<f64>::zeros((6, CODE_DIM));
    let mut g0 = Array1::<f64>::zeros(6);
    for c in 0..3 {
        let r0 = f64::from(rest[[lip, c]] - rest[[edge, c]]) * 1e3;
        let (dv, dv0) = decoder_row(d, lip, edge, c);
        g.row_mut(c).assign(&dv);
        g0[c] = r0 + dv0;
        let (da, da0) = arkit_row(&weights.arkit, &shape_differences(head, names, lip, edge, c));
        g.row_mut(3 + c).assign(&da);
        g0[3 + c] = r0 + da0;
    }
    Ok((g, g0))
}

/// The upper lip's height (`lip_upper_inner`'s y, mm per unit code) on the vertex and ARKit
/// paths: held, so the tuck is the lower lip's and the incisors stay in sight above it.
fn upper_lip_rows(weights: &VocaWeights, head: &HeadModel) -> anyhow::Result<Array2<f64>> {
    let u = head.landmark("lip_upper_inner")?;
    let names = &weights.meta.arkit_names;
    let d = &weights.decoder;
    let dv: Array1<f64> = (0..CODE_DIM).map(|k| f64::from(d.weight[(u * 3 + 1) * CODE_DIM + k]) * 1e3).collect();
    let shapes: Vec<f64> =
        names.iter().map(|n| head.expression.index(n).map_or(0.0, |s| f64::from(head.expression.data[[s, u, 1]]) * 1e3)).collect();
    let (da, _) = arkit_row(&weights.arkit, &shapes);
    Ok(ndarray::stack(Axis(0), &[dv.view(), da.view()])?)
}

/// Frames of a set: the model's codes (through its gate and seal), the seal's strength at each,
/// their feature rows and the teacher's `mouthRollLower` weight.
struct Frames {
    codes: Array2<f64>,
    /// The teacher's inner-lip gap, mm.
    teacher_gap: Vec<f64>,
    sealed: Vec<f32>,
    features: Array2<f32>,
    roll: Vec<f32>,
}

fn frames(corpus: &Path, model: &VocaModel, gap: &LipGap, split: Split, count: usize) -> anyhow::Result<Frames> {
    let data = Dataset::load_named(corpus, &model.meta().encoder, &[split], Some(count.max(1)))?;
    anyhow::ensure!(!data.clips.is_empty(), "{}: no {split:?} utterances", corpus.display());
    let roll = data.manifest.arkit_names.iter().position(|n| n == "mouthRollLower").context("the corpus has no `mouthRollLower`")?;
    let (mut codes, mut sealed, mut features, mut rolls, mut teacher_gap) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for clip in &data.clips {
        let Some(r) = clip.renderings.first() else { continue };
        let (z, seal) = model.sealed_codes_range(&clip.windows, 0..clip.windows.len())?;
        let t = z.dim().0.min(r.weights.nrows());
        let style = r.style.min(voca::NUM_STYLES - 1);
        for i in 0..t {
            codes.extend(z.slice(ndarray::s![i, style, ..]).iter().map(|&v| f64::from(v)));
            sealed.push(seal.as_ref().map_or(0.0, |s| s[[i, style]]));
            features.extend(clip.windows.frames.row(i).iter().copied());
            rolls.push(r.weights[[i, roll]]);
            teacher_gap.push(gap.teacher(r.weights.row(i)));
        }
    }
    let n = rolls.len();
    let d = model.meta().feature_dim;
    Ok(Frames {
        codes: Array2::from_shape_vec((n, CODE_DIM), codes)?,
        teacher_gap,
        sealed,
        features: Array2::from_shape_vec((n, d), features)?,
        roll: rolls,
    })
}

fn report(layer: &SealLayer, f: &Frames, arkit: &ClampedArkit, gap: &LipGap) -> TuckReport {
    let mut r = TuckReport { frames: f.codes.nrows(), ..Default::default() };
    for (i, (((z, &roll), x), &sealed)) in f.codes.outer_iter().zip(&f.roll).zip(f.features.outer_iter()).zip(&f.sealed).enumerate() {
        let code: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let mut tucked = code.clone();
        let s = layer.apply_code_scaled(&mut tucked, &x.to_vec(), 1.0 - sealed);
        if roll >= TUCKED_ROLL {
            r.tucked += 1;
            r.tucked_full += usize::from(s >= 1.0);
            r.tucked_touched += usize::from(s > 0.0);
            let mag = |g: &[f32]| f64::from(g[..3].iter().map(|x| x * x).sum::<f32>().sqrt());
            r.tucked_mm[0] += mag(&layer.gaps(&code));
            r.tucked_mm[1] += mag(&layer.gaps(&tucked));
            r.tucked_arkit_mm[0] += arkit.gap(&code);
            r.tucked_arkit_mm[1] += arkit.gap(&tucked);
            r.tucked_lip_gap_mm[0] += gap.code(&code);
            r.tucked_lip_gap_mm[1] += gap.code(&tucked);
            r.tucked_lip_gap_mm[2] += f.teacher_gap[i];
        } else if roll <= 0.0 {
            r.other += 1;
            r.other_touched += usize::from(s > 0.0);
        }
    }
    let n = r.tucked.max(1) as f64;
    r.tucked_mm = r.tucked_mm.map(|v| v / n);
    r.tucked_arkit_mm = r.tucked_arkit_mm.map(|v| v / n);
    r.tucked_lip_gap_mm = r.tucked_lip_gap_mm.map(|v| v / n);
    r
}

/// Fits the labiodental layer for `model` (its `weights` as read from the file, without a
/// labiodental layer; `model` built from them, its seal layer included; the decoder is for
/// `head`) on `corpus`.
pub fn fit(weights: &VocaWeights, model: &VocaModel, head: &HeadModel, corpus: &Path, opts: &TuckOptions) -> anyhow::Result<TuckFit> {
    anyhow::ensure!(model.tuck().is_none(), "fit the labiodental layer on a model without one (its codes are the ones it corrects)");
    anyhow::ensure!(opts.contact_mm >= 0.0, "the contact distance is negative");
    let points = tuck_points(head)?;
    let (mut g, mut g0) = tuck_rows(weights, head, points)?;
    if !opts.arkit {
        for row in 3..6 {
            g.row_mut(row).fill(0.0);
            g0[row] = 0.0;
        }
    }
    let gap = LipGap::new(weights, head, &voca_corpus::corpus::Manifest::load(corpus)?.arkit_names)?;
    let train = frames(corpus, model, &gap, Split::Train, opts.utterances)?;
    let tucked: Vec<bool> = train.roll.iter().map(|&r| r >= TUCKED_ROLL).collect();
    anyhow::ensure!(tucked.iter().any(|&t| t), "{}: the teacher tucks at no frame of the utterances used", corpus.display());
    let det = detector(&train.codes, opts.features.then_some(&train.features), &tucked, opts.ridge)?;
    // the target: the rest vector, shortened to the contact distance
    let rest = head.vertices(&FaceParams::default())?;
    let [lip, edge] = points;
    let v: Vec<f64> = (0..3).map(|c| f64::from(rest[[lip, c]] - rest[[edge, c]]) * 1e3).collect();
    let len = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
    let target: Vec<f64> = v.iter().map(|x| x * opts.contact_mm / len).collect();
    let target: Vec<f64> =
        if opts.arkit { target.iter().chain(&target).copied().collect() } else { target.iter().copied().chain([0.0; 3]).collect() };
    // the correction, under the codes' covariance (with the ARKit prior, as the seal's),
    // holding the mouth's width, the jaw and the upper lip's height
    let sigma = code_prior(&train.codes, weights, opts.arkit_stiffness)?;
    let hold = ndarray::concatenate(Axis(0), &[held_rows(weights, head)?.view(), upper_lip_rows(weights, head)?.view()])?;
    let k = correction(&sigma, &g, &hold, opts.softness)?;
    let layer = SealLayer {
        reach_mm: opts.reach_mm,
        centre: Some([lip as u32, edge as u32]),
        ..layer_of(det, [opts.low, opts.high], &g, &g0, &target, &k)
    };
    layer.validate().map_err(|e| anyhow::anyhow!(e))?;
    let held = frames(corpus, model, &gap, Split::Val, opts.held_out)?;
    let arkit = ClampedArkit::between(weights, head, lip, edge)?;
    Ok(TuckFit { train: report(&layer, &train, &arkit, &gap), held_out: report(&layer, &held, &arkit, &gap), layer })
}
