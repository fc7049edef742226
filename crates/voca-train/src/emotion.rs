//! Fitting a model's emotions (`voca-train fit-emotions`): the [`EmotionLayer`] of
//! [`voca::emotion`] from the teacher's emotions ([`voca_corpus::emotions`]).
//!
//! For each corpus utterance (its phones, in its style) the teacher renders the neutral face
//! and the face under each emotion at intensity 1. An emotion's held face `f` is its recipe's
//! face less the shapes that part the lips (`EmotionRecipe::held_face`); what is left of the emotional frame, `w_e − f`, is speech. Both faces' speech is
//! projected onto the model's code space: the code whose decoded offsets are nearest the
//! teacher's in the training metric (every vertex, the lip region `lip_weight` times, the inner
//! lips' gap vector `gap_weight` times), which is linear in the weights, so one `[50 × 52]`
//! matrix does it. The emotion's change is the difference of the two. The articulation map
//! `A z + b` is the weighted least-squares fit, from the network's own code `z` of the
//! utterance's audio, to `z` plus that change; the frames where the neutral teacher seals the
//! lips, or the network's lips are within 1 mm, count `seal_weight` times, so the map keeps seals first. (Fitted on teacher codes
//! alone, the map does not carry over: the network's codes use directions the teacher's
//! projections leave empty.)
//!
//! The model's network is untouched: its codes, decoders and gate stay as they are, and a
//! model whose code space is another's (the live model copies the default model's decoders)
//! can carry the same layer.

use std::path::Path;

use anyhow::Context;
use ndarray::{Array1, Array2, s};
use voca::CODE_DIM;
use voca::emotion::{EmotionEntry, EmotionKind, EmotionLayer};
use voca::head::{ARKIT_52, HeadModel};
use voca::net::{VocaModel, VocaWeights};
use voca_corpus::corpus::{Manifest, Split};
use voca_corpus::emotions::{EmotionRecipe, recipes};
use voca_corpus::teacher::{NUM_WEIGHTS, Teacher, Weights};

use crate::data::{Dataset, Targets};
use crate::pca::floored_inverse;

/// How to fit.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// Training utterances used (spread evenly over the corpus's train split).
    pub utterances: usize,
    /// Weight of the lip region's vertices in the projection metric.
    pub lip_weight: f32,
    /// Weight of the inner-lip gap vector in the projection metric (as that many vertices).
    pub gap_weight: f32,
    /// Weight of frames where the neutral teacher seals the lips.
    pub seal_weight: f32,
    /// Ridge on the map, relative to the mean squared code.
    pub ridge: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { utterances: 400, lip_weight: 10.0, gap_weight: 1000.0, seal_weight: 20.0, ridge: 1e-4 }
    }
}

/// How well one emotion's map fits, on the frames it was fitted on.
#[derive(Clone, Debug)]
pub struct EmotionFitReport {
    /// The emotion.
    pub emotion: EmotionKind,
    /// Mean squared code error of the map over the mean squared change it explains (0: exact).
    pub relative_error: f64,
    /// Inner-lip gap (mm) at the neutral teacher's sealed frames: the teacher's emotional face,
    /// the network's neutral face, and the network's face through the fitted map.
    pub sealed_gap_mm: [f64; 3],
    /// The same at the neutral teacher's open frames (gap above 8 mm).
    pub open_gap_mm: [f64; 3],
}

/// The fitted layer and its report.
#[derive(Clone, Debug)]
pub struct EmotionFit {
    /// The layer for the model file.
    pub layer: EmotionLayer,
    /// One report per emotion.
    pub reports: Vec<EmotionFitReport>,
    /// Frames fitted on.
    pub frames: usize,
}

/// Projection of teacher weights onto the code space of a decoder: `z = Q w − q`.
struct Projection {
    q: Array2<f64>,
    q0: Array1<f64>,
    /// Gap vector of a code: `g = G z + g0` (mm).
    gap: Array2<f64>,
    gap0: Array1<f64>,
    /// Gap vector of teacher weights, less the rest's: `H w` (mm).
    wgap: Array2<f64>,
}

impl Projection {
    fn new(model: &VocaWeights, head: &HeadModel, opts: &FitOptions) -> anyhow::Result<Projection> {
        let names: Vec<String> = ARKIT_52.iter().map(|s| s.to_string()).collect();
        let targets = Targets::new(head, &names, 0.0)?;
        let coords = targets.coordinate_indices();
        let d = &model.decoder;
        anyhow::ensure!(
            d.out_features == head.vertex_count() * 3,
            "the model's decoder is for {} vertices, the head has {}",
            d.out_features / 3,
            head.vertex_count()
        );
        let lips = head.lip_region().map_err(|e| anyhow::anyhow!("the lip weight needs the lip region: {e}"))?;
        let (u, l) = (head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?);
        let mut scale = vec![1.0f64; head.vertex_count()];
        for &v in &lips {
            scale[v] = f64::from(opts.lip_weight.max(0.0)).sqrt();
        }
        // rows: every moving coordinate (scaled), then the gap vector (√gap_weight), in mm
        let m = coords.len();
        let rows = m + 3;
        let gw = f64::from(opts.gap_weight.max(0.0)).sqrt();
        let mut a = Array2::<f64>::zeros((rows, CODE_DIM));
        let mut b = Array1::<f64>::zeros(rows);
        let mut e = Array2::<f64>::zeros((rows, NUM_WEIGHTS));
        let dec = |i: usize, k: usize| f64::from(d.weight[i * CODE_DIM + k]) * 1e3;
        for (r, &i) in coords.iter().enumerate() {
            let sc = scale[i / 3];
            for k in 0..CODE_DIM {
                a[[r, k]] = sc * dec(i, k);
            }
            b[r] = sc * f64::from(d.bias[i]) * 1e3;
            for k in 0..NUM_WEIGHTS {
                e[[r, k]] = sc * f64::from(targets.basis[[k, r]]) * 1e3;
            }
        }
        let mut gap = Array2::zeros((3, CODE_DIM));
        let mut gap0 = Array1::zeros(3);
        let mut wgap = Array2::zeros((3, NUM_WEIGHTS));
        let rest = head.vertices(&voca::head::FaceParams::default())?;
        let wgap0 = Array1::from_iter((0..3).map(|c| f64::from(rest[[u, c]] - rest[[l, c]]) * 1e3));
        let expr = &head.expression.data;
        for c in 0..3 {
            for k in 0..CODE_DIM {
                gap[[c, k]] = dec(u * 3 + c, k) - dec(l * 3 + c, k);
            }
            gap0[c] = (f64::from(d.bias[u * 3 + c]) - f64::from(d.bias[l * 3 + c])) * 1e3 + wgap0[c];
            for (k, name) in ARKIT_52.iter().enumerate() {
                let x = head.expression.index(name).with_context(|| format!("the head has no `{name}`"))?;
                wgap[[c, k]] = f64::from(expr[[x, u, c]] - expr[[x, l, c]]) * 1e3;
            }
            a.row_mut(m + c).assign(&(&gap.row(c) * gw));
            b[m + c] = gw * (gap0[c] - wgap0[c]);
            e.row_mut(m + c).assign(&(&wgap.row(c) * gw));
        }
        let pinv = floored_inverse(&a.t().dot(&a)).dot(&a.t());
        Ok(Projection { q: pinv.dot(&e), q0: pinv.dot(&b), gap, gap0, wgap })
    }

    fn code(&self, w: &[f32]) -> Array1<f64> {
        let w = Array1::from_iter(w.iter().map(|&x| f64::from(x)));
        self.q.dot(&w) - &self.q0
    }

    fn code_gap(&self, z: &Array1<f64>, face: &Array1<f64>) -> f64 {
        (self.gap.dot(z) + &self.gap0 + self.wgap.dot(face)).mapv(|x| x * x).sum().sqrt()
    }
}

/// Frames of the fit: the network's code, and the teacher's neutral face and its face under
/// each emotion, per frame.
struct Frames {
    network: Vec<[f32; CODE_DIM]>,
    neutral: Vec<Weights>,
    emotional: Vec<Vec<Weights>>,
}

fn render(corpus: &Path, model: &VocaModel, teacher: &Teacher, all: &[EmotionRecipe], count: usize) -> anyhow::Result<Frames> {
    let manifest = Manifest::load(corpus)?;
    let data = Dataset::load_named(corpus, &model.meta().encoder, &[Split::Train], Some(count.max(1)))?;
    anyhow::ensure!(!data.clips.is_empty(), "{}: no training utterances", corpus.display());
    let mut frames = Frames { network: Vec::new(), neutral: Vec::new(), emotional: vec![Vec::new(); all.len()] };
    for clip in &data.clips {
        let u = manifest.utterances.iter().find(|u| u.id == clip.id).with_context(|| format!("{}: not in the manifest", clip.id))?;
        let text = std::fs::read_to_string(corpus.join(&u.phones)).with_context(|| format!("reading {}", u.phones))?;
        let phones = voca_corpus::timing::from_tsv(&text)?;
        let Some(r) = clip.renderings.first() else { continue };
        let style = manifest.styles.get(r.style).with_context(|| format!("{}: style {} not in the manifest", u.id, r.style))?;
        let codes = model.codes(&clip.windows)?;
        let neutral = teacher.render(&phones, u.duration_s, style);
        anyhow::ensure!(neutral.len() == codes.dim().0, "{}: {} teacher frames for {} network frames", u.id, neutral.len(), codes.dim().0);
        for t in 0..codes.dim().0 {
            frames.network.push(std::array::from_fn(|k| codes[[t, r.style.min(voca::NUM_STYLES - 1), k]]));
        }
        frames.neutral.extend(neutral);
        for (e, recipe) in all.iter().enumerate() {
            frames.emotional[e].extend(recipe.render(teacher, &phones, u.duration_s, style, 1.0));
        }
    }
    Ok(frames)
}

/// Fits the emotion layer for `model` (its `weights` as read from the file; the decoder is for
/// `head`) on `corpus`'s training utterances. The map is fitted on the network's own codes of
/// the corpus audio: its target is the network's code plus the change the emotion makes to the
/// teacher's, both in code space, so it is right for the codes it will be given.
pub fn fit(weights: &VocaWeights, model: &VocaModel, head: &HeadModel, corpus: &Path, opts: &FitOptions) -> anyhow::Result<EmotionFit> {
    let teacher = Teacher::new(head)?;
    let proj = Projection::new(weights, head, opts)?;
    let all = recipes();
    let frames = render(corpus, model, &teacher, &all, opts.utterances)?;
    let t = frames.neutral.len();
    // network codes, and each frame's weight
    let mut x = Array2::<f64>::zeros((t, CODE_DIM + 1));
    let mut neutral = Array2::<f64>::zeros((t, CODE_DIM));
    let mut weight = vec![1.0f64; t];
    let mut sealed = vec![false; t];
    let mut open = vec![false; t];
    let mut net_gap = vec![0.0f64; t];
    for (i, w) in frames.neutral.iter().enumerate() {
        for k in 0..CODE_DIM {
            x[[i, k]] = f64::from(frames.network[i][k]);
        }
        x[[i, CODE_DIM]] = 1.0;
        neutral.row_mut(i).assign(&proj.code(w));
        let g = teacher.lip_gap_mm(w);
        sealed[i] = g < 0.5;
        open[i] = g > 8.0;
        // the teacher's seals, and the frames where the network nearly seals
        net_gap[i] = proj.code_gap(&x.slice(s![i, ..CODE_DIM]).to_owned(), &Array1::zeros(NUM_WEIGHTS));
        if sealed[i] || net_gap[i] < 1.0 {
            weight[i] = f64::from(opts.seal_weight.max(1.0));
        }
    }
    // the weighted normal equations: Xᵀ W X, and Xᵀ W Y per emotion below
    let xw = &x * &Array1::from(weight.clone()).insert_axis(ndarray::Axis(1));
    let mut xtx = xw.t().dot(&x);
    let mean_sq = x.slice(s![.., ..CODE_DIM]).mapv(|v| v * v).mean().unwrap_or(1.0).max(1e-9);
    for a in 0..CODE_DIM {
        xtx[[a, a]] += opts.ridge * mean_sq * weight.iter().sum::<f64>();
    }
    let inv = floored_inverse(&xtx);
    let mut layer =
        EmotionLayer { arkit_names: ARKIT_52.iter().map(|s| s.to_string()).collect(), emotions: Vec::new(), description: String::new() };
    let mut reports = Vec::new();
    for (e, recipe) in all.iter().enumerate() {
        let face = recipe.held_face(1.0);
        let face64 = Array1::from_iter(face.iter().map(|&v| f64::from(v)));
        // the network's code plus the emotion's change to the teacher's
        let mut y = Array2::<f64>::zeros((t, CODE_DIM));
        let mut teacher_e = Array2::<f64>::zeros((t, CODE_DIM));
        for (i, w) in frames.emotional[e].iter().enumerate() {
            let speech: Vec<f32> = w.iter().zip(&face).map(|(a, f)| a - f).collect();
            teacher_e.row_mut(i).assign(&proj.code(&speech));
            let change = &teacher_e.row(i) - &neutral.row(i);
            y.row_mut(i).assign(&(&x.slice(s![i, ..CODE_DIM]) + &change));
        }
        let beta = inv.dot(&xw.t().dot(&y)); // [51, 50]
        let fitted = x.dot(&beta);
        let change = (&y - &x.slice(s![.., ..CODE_DIM])).mapv(|v| v * v).sum().max(1e-12);
        let err = (&fitted - &y).mapv(|v| v * v).sum();
        let mut sums = [[0.0f64; 3]; 2];
        let mut counts = [0usize; 2];
        for i in 0..t {
            for (g, mask) in [sealed[i], open[i]].into_iter().enumerate() {
                if mask {
                    counts[g] += 1;
                    sums[g][0] += f64::from(teacher.lip_gap_mm(&frames.emotional[e][i]));
                    sums[g][1] += net_gap[i];
                    sums[g][2] += proj.code_gap(&fitted.row(i).to_owned(), &face64);
                }
            }
        }
        let mean = |g: usize| sums[g].map(|v| v / counts[g].max(1) as f64);
        reports.push(EmotionFitReport {
            emotion: recipe.emotion,
            relative_error: err / change,
            sealed_gap_mm: mean(0),
            open_gap_mm: mean(1),
        });
        let matrix: Vec<f32> = (0..CODE_DIM).flat_map(|i| (0..CODE_DIM).map(move |j| (i, j))).map(|(i, j)| beta[[j, i]] as f32).collect();
        let offset: Vec<f32> = (0..CODE_DIM).map(|i| beta[[CODE_DIM, i]] as f32).collect();
        layer.emotions.push(EmotionEntry { emotion: recipe.emotion, matrix, offset, face: face.to_vec() });
    }
    layer.validate().map_err(|e| anyhow::anyhow!(e))?;
    Ok(EmotionFit { layer, reports, frames: t })
}
