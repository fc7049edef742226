//! Fitting a model's seal layer (`voca-train fit-seal`): bilabials that seal on every path.
//!
//! The layer ([`voca::net::SealLayer`]) has three parts, each fitted here on the corpus's
//! training utterances, heard by the model's own network (its codes through the speech gate, as
//! a game gets them), against the teacher's faces of the same utterances:
//! - the **gap rows**: the inner lips' gap vector (`lip_upper_inner − lip_lower_inner`, mm) and
//!   the vertical gaps of [`seam_pairs`] along the inner lips to either corner, of a code on each
//!   path, exact for the linear decoders: the vertex decoder, and the ARKit head on the head's own
//!   expression shapes (unclamped);
//! - the **detector**: logistic regression of "the teacher's lips are sealed" (gap below
//!   [`SEALED_MM`]) on the code, the sealed frames weighted to balance the classes, a ridge on
//!   the weights;
//! - the **correction**: the most likely code change, under the covariance of the network's
//!   codes, that brings every path's gap rows to the teacher's mean sealed ones:
//!   `K = Σ Gᵀ (G Σ Gᵀ + εI)⁻¹` (a Gaussian conditioned on `G z = t`, with a little observation
//!   noise `ε` so that rows the code cannot meet at once are met in least squares).
//!
//! The report counts, on held-out utterances, the teacher-sealed frames the layer seals and the
//! open frames it touches.

use std::path::Path;

use anyhow::Context;
use ndarray::{Array1, Array2, Axis};
use voca::CODE_DIM;
use voca::head::{FaceParams, HeadModel};
use voca::net::{LinearLayer, SealLayer, VocaModel, VocaWeights};
use voca_corpus::corpus::Split;

use crate::data::Dataset;
use crate::pca::floored_inverse;

/// The teacher's lips count as sealed below this inner-lip gap, mm.
pub const SEALED_MM: f32 = 0.5;
/// The teacher's lips count as open above this gap, mm (for the report).
pub const OPEN_MM: f32 = 3.0;

/// How to fit.
#[derive(Clone, Debug)]
pub struct SealOptions {
    /// Training utterances used (spread over the corpus's train split).
    pub utterances: usize,
    /// Held-out utterances for the report (the validation split).
    pub held_out: usize,
    /// Detector probability at and below which codes pass unchanged.
    pub low: f32,
    /// Probability at and above which codes are sealed fully.
    pub high: f32,
    /// Ridge on the detector's weights, relative to the frame count.
    pub ridge: f64,
    /// Seam pairs either side of the centre ([`seam_pairs`]).
    pub pairs_per_side: usize,
    /// How softly the correction meets the targets: the observation noise of the conditioning,
    /// relative to the mean prior variance of a gap row (0: exactly, where it can).
    pub softness: f64,
    /// How firmly the correction holds the ARKit weights still outside the ARKit path's own
    /// rows (relative weight of `AᵀA` in the prior's precision; 0: not at all).
    pub arkit_stiffness: f64,
    /// Whether the correction holds the mouth's width and the jaw still ([`held_rows`]).
    pub hold: bool,
    /// Whether the detector also reads the frame's feature row (the encoder's features at the
    /// frame), not the code alone.
    pub features: bool,
    /// With `features`, the feature rows it reads as offsets from the frame's (empty: its own
    /// row; [`SealLayer::feature_rows`]).
    pub feature_rows: Vec<i32>,
    /// Units of the detector's hidden layer (0: a linear detector).
    pub hidden_units: usize,
    /// Training epochs of the hidden layer.
    pub hidden_epochs: usize,
    /// The most feature inputs whose linear detector is fitted by Newton's method, whose
    /// Hessian's inverse is cubic in its inputs (a row of Whisper features has 384); with more
    /// and a hidden layer, the linear detector starts from the code's alone, its feature weights
    /// zero, and Adam fits them with the hidden layer.
    pub newton_max_features: usize,
}

impl Default for SealOptions {
    fn default() -> Self {
        SealOptions {
            utterances: 600,
            held_out: 150,
            low: 0.5,
            high: 0.85,
            ridge: 1e-3,
            pairs_per_side: 4,
            softness: 1e-4,
            arkit_stiffness: 10.0,
            hold: true,
            features: false,
            feature_rows: Vec::new(),
            hidden_units: 0,
            hidden_epochs: 12,
            newton_max_features: 1024,
        }
    }
}

/// Frame counts on one set of utterances.
#[derive(Clone, Debug, Default)]
pub struct SealReport {
    /// Frames.
    pub frames: usize,
    /// Frames where the teacher seals.
    pub sealed: usize,
    /// Of those, sealed by the layer at full strength.
    pub sealed_full: usize,
    /// Of those, touched at all.
    pub sealed_touched: usize,
    /// Frames where the teacher's lips are open (gap above [`OPEN_MM`]).
    pub open: usize,
    /// Of those, touched by the layer.
    pub open_touched: usize,
    /// Mean vertex-path gap (mm) at the teacher's sealed frames: network, through the layer.
    pub sealed_gap_mm: [f64; 2],
    /// Mean ARKit-path gap (mm, the weights clamped to [0, 1] as a character shows them) at the
    /// teacher's sealed frames: network, layer.
    pub sealed_arkit_gap_mm: [f64; 2],
    /// Mean over the teacher's sealed frames of the widest vertical gap along the seam (mm, the
    /// centre and every pair), on the vertex path: network, layer.
    pub sealed_seam_mm: [f64; 2],
    /// The same for the teacher's own face.
    pub teacher_seam_mm: f64,
}

/// The fitted layer and its reports.
#[derive(Clone, Debug)]
pub struct SealFit {
    /// The layer for the model file.
    pub layer: SealLayer,
    /// On the training utterances.
    pub train: SealReport,
    /// On the held-out utterances.
    pub held_out: SealReport,
}

/// Pairs of skin vertices (upper lip, lower lip) along the inner lips, either side of the
/// centre: at each of `per_side` evenly spaced points between the centre and each mouth corner,
/// the upper- and lower-lip vertices of the lip region nearest each other at rest (the inner
/// edges the lips seal along). Together with the centre's `lip_upper_inner` / `lip_lower_inner`
/// they span the mouth, so a seal closes its whole width, not a point.
pub fn seam_pairs(head: &HeadModel, per_side: usize) -> anyhow::Result<Vec<[u32; 2]>> {
    let t = &head.template;
    let p = |name: &str| -> anyhow::Result<[f32; 3]> {
        let r = t.row(head.landmark(name)?);
        Ok([r[0], r[1], r[2]])
    };
    let (u, l, cl, cr) = (p("lip_upper_inner")?, p("lip_lower_inner")?, p("mouth_corner_left")?, p("mouth_corner_right")?);
    let seam_y = 0.5 * (u[1] + l[1]);
    let centre_x = 0.5 * (u[0] + l[0]);
    let lips = head.lip_region()?;
    let (upper, lower): (Vec<usize>, Vec<usize>) = lips.iter().partition(|&&v| t[[v, 1]] > seam_y);
    let mut pairs = Vec::new();
    for corner in [cl, cr] {
        for k in 1..=per_side {
            let x = centre_x + (corner[0] - centre_x) * k as f32 / (per_side + 1) as f32;
            let near = |v: &usize| (t[[*v, 0]] - x).abs() < 3e-3;
            let (us, ls): (Vec<usize>, Vec<usize>) =
                (upper.iter().copied().filter(near).collect(), lower.iter().copied().filter(near).collect());
            let best = us
                .iter()
                .flat_map(|&a| ls.iter().map(move |&b| (a, b)))
                .map(|(a, b)| ((0..3).map(|c| (t[[a, c]] - t[[b, c]]).powi(2)).sum::<f32>(), a, b))
                .min_by(|x, y| x.0.total_cmp(&y.0));
            let (_, a, b) = best.with_context(|| format!("no lip vertices near x = {x:.4} between the mouth's centre and corner"))?;
            pairs.push([a as u32, b as u32]);
        }
    }
    Ok(pairs)
}

/// Row `r` of a path: the centre's gap vector (rows 0–2), then each pair's vertical gap.
fn row_points(head: &HeadModel, pairs: &[[u32; 2]]) -> anyhow::Result<Vec<(usize, usize, usize)>> {
    let (u, l) = (head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?);
    Ok((0..3).map(|c| (u, l, c)).chain(pairs.iter().map(|p| (p[0] as usize, p[1] as usize, 1))).collect())
}

/// Per ARKit name, how far its shape at weight 1 moves vertex `a` less vertex `b` along axis
/// `c`, mm (0 for a name the head has no shape for).
pub(crate) fn shape_differences(head: &HeadModel, names: &[String], a: usize, b: usize, c: usize) -> Vec<f64> {
    names
        .iter()
        .map(|n| {
            head.expression.index(n).map_or(0.0, |s| f64::from(head.expression.data[[s, a, c]] - head.expression.data[[s, b, c]]) * 1e3)
        })
        .collect()
}

/// Vertex `a` less vertex `b` along axis `c` (mm) as a linear function of the code on the vertex
/// decoder: its row `[50]` and its offset (the decoder's bias).
pub(crate) fn decoder_row(d: &LinearLayer, a: usize, b: usize, c: usize) -> (Array1<f64>, f64) {
    let row = (0..CODE_DIM).map(|k| f64::from(d.weight[(a * 3 + c) * CODE_DIM + k] - d.weight[(b * 3 + c) * CODE_DIM + k]) * 1e3).collect();
    (row, f64::from(d.bias[a * 3 + c] - d.bias[b * 3 + c]) * 1e3)
}

/// The same on the ARKit head, from the shapes' [`shape_differences`]: each weight of the ARKit
/// output moves it by its shape's difference.
pub(crate) fn arkit_row(arkit: &LinearLayer, differences: &[f64]) -> (Array1<f64>, f64) {
    let mut row = Array1::<f64>::zeros(CODE_DIM);
    let mut offset = 0.0;
    for (j, &dg) in differences.iter().enumerate() {
        for k in 0..CODE_DIM {
            row[k] += dg * f64::from(arkit.weight[j * CODE_DIM + k]);
        }
        offset += dg * f64::from(arkit.bias[j]);
    }
    (row, offset)
}

/// Gap rows `[P·R, 50]` and offsets `[P·R]` (mm) of codes on the vertex and ARKit paths (rows as
/// [`voca::net::SealLayer::gap`] lays them out).
pub fn gap_rows(weights: &VocaWeights, head: &HeadModel, pairs: &[[u32; 2]]) -> anyhow::Result<(Array2<f64>, Array1<f64>)> {
    let d = &weights.decoder;
    anyhow::ensure!(
        d.out_features == head.vertex_count() * 3,
        "the model's decoder is for {} vertices, the head has {}",
        d.out_features / 3,
        head.vertex_count()
    );
    let points = row_points(head, pairs)?;
    let r = points.len();
    let rest = head.vertices(&FaceParams::default())?;
    let mut g = Array2::<f64>::zeros((2 * r, CODE_DIM));
    let mut g0 = Array1::<f64>::zeros(2 * r);
    let a = &weights.arkit;
    let names = &weights.meta.arkit_names;
    anyhow::ensure!(a.out_features == names.len() && !names.is_empty(), "the model has no ARKit output to seal");
    for (row, &(u, l, c)) in points.iter().enumerate() {
        let r0 = f64::from(rest[[u, c]] - rest[[l, c]]) * 1e3;
        let (dv, dv0) = decoder_row(d, u, l, c);
        g.row_mut(row).assign(&dv);
        g0[row] = r0 + dv0;
        let (da, da0) = arkit_row(a, &shape_differences(head, names, u, l, c));
        g.row_mut(r + row).assign(&da);
        g0[r + row] = r0 + da0;
    }
    Ok((g, g0))
}

/// Rows the correction holds still (per unit code): the mouth's width vector
/// (`mouth_corner_left − mouth_corner_right`, mm) on the vertex and ARKit paths, so a seal
/// neither narrows nor widens the mouth; and the jaw: the lower teeth's mean displacement on the
/// vertex path (mm) and the jaw output (the model's jaw rotation, when it has one), so the lips
/// seal by themselves and the jaw output keeps turning as the vertex output's jaw does.
pub(crate) fn held_rows(weights: &VocaWeights, head: &HeadModel) -> anyhow::Result<Array2<f64>> {
    let (a, b) = (head.landmark("mouth_corner_left")?, head.landmark("mouth_corner_right")?);
    let d = &weights.decoder;
    let names = &weights.meta.arkit_names;
    let mut rows: Vec<Array1<f64>> = Vec::new();
    for c in 0..3 {
        rows.push(decoder_row(d, a, b, c).0);
        rows.push(arkit_row(&weights.arkit, &shape_differences(head, names, a, b, c)).0);
    }
    let teeth = crate::jaw::jaw_vertices(head);
    if !teeth.is_empty() {
        for c in 0..3 {
            let mut w = Array1::<f64>::zeros(CODE_DIM);
            for &v in &teeth {
                for k in 0..CODE_DIM {
                    w[k] += f64::from(d.weight[(v * 3 + c) * CODE_DIM + k]) * 1e3 / teeth.len() as f64;
                }
            }
            rows.push(w);
        }
    }
    if weights.meta.has_jaw {
        for c in 0..3 {
            // radians, as milliradians to sit with the millimetres
            rows.push((0..CODE_DIM).map(|k| f64::from(weights.jaw.weight[c * CODE_DIM + k]) * 1e3).collect());
        }
    }
    let views: Vec<_> = rows.iter().map(|r| r.view().insert_axis(Axis(0))).collect();
    Ok(ndarray::concatenate(Axis(0), &views)?)
}

/// Frames of a set: the network's codes, their feature rows and the teacher's gap rows (mm, on
/// the head).
struct Frames {
    codes: Array2<f64>,
    features: Array2<f32>,
    teacher: Array2<f64>,
}

fn frames(
    corpus: &Path,
    model: &VocaModel,
    head: &HeadModel,
    pairs: &[[u32; 2]],
    split: Split,
    count: usize,
    rows: &[i32],
) -> anyhow::Result<Frames> {
    let rows: &[i32] = if rows.is_empty() { &[0] } else { rows };
    let data = Dataset::load_named(corpus, &model.meta().encoder, &[split], Some(count.max(1)))?;
    anyhow::ensure!(!data.clips.is_empty(), "{}: no {split:?} utterances", corpus.display());
    let names = &data.manifest.arkit_names;
    let points = row_points(head, pairs)?;
    let rest = head.vertices(&FaceParams::default())?;
    let rest_rows: Vec<f64> = points.iter().map(|&(u, l, c)| f64::from(rest[[u, c]] - rest[[l, c]]) * 1e3).collect();
    let dshape: Vec<Vec<f64>> = names
        .iter()
        .map(|n| {
            let s = head.expression.index(n).with_context(|| format!("the head has no `{n}`"))?;
            let shape = head.expression.data.index_axis(Axis(0), s);
            Ok(points.iter().map(|&(u, l, c)| f64::from(shape[[u, c]] - shape[[l, c]]) * 1e3).collect())
        })
        .collect::<anyhow::Result<_>>()?;
    let (mut codes, mut features, mut teacher) = (Vec::new(), Vec::new(), Vec::new());
    for clip in &data.clips {
        let Some(r) = clip.renderings.first() else { continue };
        let z = model.codes(&clip.windows)?;
        let t = z.dim().0.min(r.weights.nrows());
        for i in 0..t {
            codes.extend(z.slice(ndarray::s![i, r.style.min(voca::NUM_STYLES - 1), ..]).iter().map(|&v| f64::from(v)));
            clip.windows.rows_around_into(i, rows, &mut features);
            let mut g = rest_rows.clone();
            for (k, &w) in r.weights.row(i).iter().enumerate() {
                for (x, d) in g.iter_mut().zip(&dshape[k]) {
                    *x += f64::from(w) * d;
                }
            }
            teacher.extend(g);
        }
    }
    let n = codes.len() / CODE_DIM;
    let d = model.meta().feature_dim * rows.len();
    Ok(Frames {
        codes: Array2::from_shape_vec((n, CODE_DIM), codes)?,
        features: Array2::from_shape_vec((n, d), features)?,
        teacher: Array2::from_shape_vec((n, points.len()), teacher)?,
    })
}

/// The centre's gap (mm) of a frame's rows.
fn norm(v: ndarray::ArrayView1<f64>) -> f64 {
    v.iter().take(3).map(|x| x * x).sum::<f64>().sqrt()
}

/// Logistic regression by Newton's method with a ridge on the weights (not the bias); rows of
/// `x` are `[features…, 1]`.
pub(crate) fn logistic(x: &Array2<f64>, y: &[bool], weight: &[f64], ridge: f64) -> Array1<f64> {
    let p = x.ncols();
    let mut beta = Array1::<f64>::zeros(p);
    for _ in 0..25 {
        let logits = x.dot(&beta);
        let mut grad = Array1::<f64>::zeros(p);
        let mut xs = x.clone();
        for (i, (&s, mut row)) in logits.iter().zip(xs.outer_iter_mut()).enumerate() {
            let q = 1.0 / (1.0 + (-s).exp());
            let target = if y[i] { 1.0 } else { 0.0 };
            grad.scaled_add(weight[i] * (q - target), &x.row(i));
            row *= (weight[i] * q * (1.0 - q)).sqrt();
        }
        let mut h = xs.t().dot(&xs);
        for a in 0..p - 1 {
            h[[a, a]] += ridge;
            grad[a] += ridge * beta[a];
        }
        let step = floored_inverse(&h).dot(&grad);
        beta -= &step;
        if step.mapv(f64::abs).sum() < 1e-8 {
            break;
        }
    }
    beta
}

/// The prior of a layer's correction: the codes' covariance (`codes`: `[frames, 50]`), and where
/// `arkit_stiffness` > 0, one that also holds the model's ARKit weights still: precision
/// `Σ⁻¹ + λ AᵀA` with `λ` relative to the traces.
pub(crate) fn code_prior(codes: &Array2<f64>, weights: &VocaWeights, arkit_stiffness: f64) -> anyhow::Result<Array2<f64>> {
    let mean = codes.mean_axis(Axis(0)).context("no frames")?;
    let centred = codes - &mean;
    let sigma = centred.t().dot(&centred) / codes.nrows() as f64;
    if arkit_stiffness <= 0.0 {
        return Ok(sigma);
    }
    let a = Array2::from_shape_vec((weights.arkit.out_features, CODE_DIM), weights.arkit.weight.iter().map(|&x| f64::from(x)).collect())?;
    let ata = a.t().dot(&a);
    let precision = floored_inverse(&sigma);
    let trace = |m: &Array2<f64>| (0..CODE_DIM).map(|i| m[[i, i]]).sum::<f64>();
    let lambda = arkit_stiffness * trace(&precision) / trace(&ata).max(1e-12);
    Ok(floored_inverse(&(&precision + &(ata * lambda))))
}

/// The most likely code change under the prior `sigma` that moves the rows `g` by a given error
/// while the rows `hold` stay: `K = Σ Hᵀ (H Σ Hᵀ + εI)⁻¹` over `H = [g; hold]`, `ε` = `softness`
/// times the mean of its diagonal, of which the columns of `g`'s rows are kept (the held
/// rows' errors are zero by definition). `[50, g rows]`.
pub(crate) fn correction(sigma: &Array2<f64>, g: &Array2<f64>, hold: &Array2<f64>, softness: f64) -> anyhow::Result<Array2<f64>> {
    let h = ndarray::concatenate(Axis(0), &[g.view(), hold.view()])?;
    let all = h.nrows();
    let hsh = h.dot(sigma).dot(&h.t());
    let eps = softness * (0..all).map(|i| hsh[[i, i]]).sum::<f64>() / all as f64;
    let k_all = sigma.dot(&h.t()).dot(&floored_inverse(&(&hsh + &(Array2::<f64>::eye(all) * eps))));
    Ok(k_all.slice(ndarray::s![.., ..g.nrows()]).to_owned())
}

/// A layer on the vertex and ARKit paths from its detector, its `[low, high]` strengths, its
/// rows `g` with their offsets `g0`, its targets and its correction `k` (no seam pairs, reach or
/// centre: the caller sets those it has).
pub(crate) fn layer_of(
    det: Detector,
    [low, high]: [f32; 2],
    g: &Array2<f64>,
    g0: &Array1<f64>,
    target: &[f64],
    k: &Array2<f64>,
) -> SealLayer {
    let f = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x as f32).collect::<Vec<f32>>();
    SealLayer {
        weight: det.code,
        feature_weight: det.features,
        feature_rows: Vec::new(),
        hidden: det.hidden,
        bias: det.bias,
        low,
        high,
        paths: vec!["vertices".into(), "arkit".into()],
        gap: f(&mut g.iter().copied()),
        gap_offset: f(&mut g0.iter().copied()),
        target: f(&mut target.iter().copied()),
        correction: f(&mut k.iter().copied()),
        pairs: Vec::new(),
        reach_mm: None,
        centre: None,
        description: String::new(),
    }
}

/// A detector fitted by [`logistic`]: weights on the code, on the feature row (empty when it
/// reads none) and a bias.
pub(crate) struct Detector {
    pub(crate) code: Vec<f32>,
    pub(crate) features: Vec<f32>,
    pub(crate) bias: f32,
    /// A hidden layer on top ([`hidden_detector`]).
    pub(crate) hidden: Option<voca::net::HiddenLayer>,
}

/// A detector with a hidden layer of `units` ReLU units beside `linear` (its skip connection,
/// from which training starts, the hidden layer's output starting at zero), trained on the same
/// inputs and class-balanced labels by Adam on the logistic loss, the inputs standardized while
/// training and folded back into raw weights.
pub(crate) fn hidden_detector(
    codes: &Array2<f64>,
    features: &Array2<f32>,
    labels: &[bool],
    linear: &Detector,
    units: usize,
    epochs: usize,
    seed: u64,
) -> anyhow::Result<Detector> {
    use rand::{Rng, SeedableRng, seq::SliceRandom};
    let n = codes.nrows();
    let d = CODE_DIM + features.ncols();
    anyhow::ensure!(linear.features.len() == features.ncols(), "the linear detector reads other features");
    let positives = labels.iter().filter(|&&s| s).count();
    anyhow::ensure!(positives > 0 && positives < n, "the detector needs frames of both kinds");
    let wpos = (n - positives) as f32 / positives as f32;
    // standardized inputs
    let mut x = Array2::<f32>::zeros((n, d));
    x.slice_mut(ndarray::s![.., ..CODE_DIM]).assign(&codes.mapv(|v| v as f32));
    x.slice_mut(ndarray::s![.., CODE_DIM..]).assign(features);
    let mean = x.mean_axis(Axis(0)).context("no frames")?;
    let scale = x.map_axis(Axis(0), |c| {
        let m = c.mean().unwrap_or(0.0);
        (c.iter().map(|v| (v - m) * (v - m)).sum::<f32>() / n as f32).sqrt().max(1e-6)
    });
    x -= &mean;
    x /= &scale;
    // parameters in standardized space: the skip weights from the linear detector
    let raw: Vec<f32> = linear.code.iter().chain(&linear.features).copied().collect();
    let mut a = Array1::from_iter(raw.iter().zip(&scale).map(|(w, s)| w * s));
    let mut b = linear.bias + raw.iter().zip(&mean).map(|(w, m)| w * m).sum::<f32>();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let lim = (1.0 / d as f32).sqrt();
    let mut w1 = Array2::from_shape_fn((units, d), |_| rng.random_range(-lim..lim));
    let mut b1 = Array1::<f32>::zeros(units);
    let mut w2 = Array1::<f32>::zeros(units);
    let mut b2 = 0.0f32;
    // Adam
    let (lr, beta1, beta2, eps, l2) = (1e-3f32, 0.9f32, 0.999f32, 1e-8f32, 1e-4f32);
    let mut m =
        (Array2::<f32>::zeros((units, d)), Array1::<f32>::zeros(units), Array1::<f32>::zeros(units), Array1::<f32>::zeros(d), [0.0f32; 2]);
    let mut v = m.clone();
    let mut order: Vec<usize> = (0..n).collect();
    let batch = 1024;
    let mut step = 0i32;
    for _ in 0..epochs {
        order.shuffle(&mut rng);
        for idx in order.chunks(batch) {
            step += 1;
            let xb = x.select(Axis(0), idx);
            let z = xb.dot(&w1.t()) + &b1;
            let h = z.mapv(|v| v.max(0.0));
            let logit = xb.dot(&a) + h.dot(&w2) + b + b2;
            let g: Array1<f32> = logit
                .iter()
                .zip(idx)
                .map(|(&l, &i)| {
                    let p = 1.0 / (1.0 + (-l).exp());
                    let (y, w) = if labels[i] { (1.0, wpos) } else { (0.0, 1.0) };
                    w * (p - y) / idx.len() as f32
                })
                .collect();
            let gw2 = h.t().dot(&g) + &(&w2 * l2);
            let dz = Array2::from_shape_fn(z.dim(), |(r, u)| if z[[r, u]] > 0.0 { g[r] * w2[u] } else { 0.0 });
            let gw1 = dz.t().dot(&xb) + &(&w1 * l2);
            let gb1 = dz.sum_axis(Axis(0));
            let ga = xb.t().dot(&g);
            let gb = g.sum();
            let (c1, c2) = (1.0 - beta1.powi(step), 1.0 - beta2.powi(step));
            macro_rules! adam {
                ($p:expr, $g:expr, $m:expr, $v:expr) => {{
                    $m.zip_mut_with(&$g, |m, &g| *m = beta1 * *m + (1.0 - beta1) * g);
                    $v.zip_mut_with(&$g, |v, &g| *v = beta2 * *v + (1.0 - beta2) * g * g);
                    ndarray::Zip::from(&mut $p).and(&$m).and(&$v).for_each(|p, &m, &v| *p -= lr * (m / c1) / ((v / c2).sqrt() + eps));
                }};
            }
            adam!(w1, gw1, m.0, v.0);
            adam!(b1, gb1, m.1, v.1);
            adam!(w2, gw2, m.2, v.2);
            adam!(a, ga, m.3, v.3);
            for (k, gk) in [gb, gb].into_iter().enumerate() {
                m.4[k] = beta1 * m.4[k] + (1.0 - beta1) * gk;
                v.4[k] = beta2 * v.4[k] + (1.0 - beta2) * gk * gk;
            }
            b -= lr * (m.4[0] / c1) / ((v.4[0] / c2).sqrt() + eps);
            b2 -= lr * (m.4[1] / c1) / ((v.4[1] / c2).sqrt() + eps);
        }
    }
    // back to raw inputs: x_std = (x − mean) / scale
    let a_raw: Vec<f32> = a.iter().zip(&scale).map(|(w, s)| w / s).collect();
    let bias = b + b2 - a_raw.iter().zip(&mean).map(|(w, m)| w * m).sum::<f32>();
    let w1_raw = &w1 / &scale;
    let b1_raw = &b1 - &w1_raw.dot(&mean);
    Ok(Detector {
        code: a_raw[..CODE_DIM].to_vec(),
        features: a_raw[CODE_DIM..].to_vec(),
        bias,
        hidden: Some(voca::net::HiddenLayer::new(w1_raw.iter().copied().collect(), b1_raw.to_vec(), w2.to_vec())),
    })
}

/// Fits a detector of `labels` on the codes and, when given, the feature rows, the positives
/// weighted to balance the classes, a ridge of `ridge · n` on the weights. Feature columns are
/// fitted standardized (so the ridge treats them alike) and folded back to raw weights.
pub(crate) fn detector(codes: &Array2<f64>, features: Option<&Array2<f32>>, labels: &[bool], ridge: f64) -> anyhow::Result<Detector> {
    let n = codes.nrows();
    let positives = labels.iter().filter(|&&s| s).count();
    anyhow::ensure!(positives > 0 && positives < n, "the detector needs frames of both kinds ({positives} of {n} positive)");
    let wpos = (n - positives) as f64 / positives as f64;
    let weight: Vec<f64> = labels.iter().map(|&s| if s { wpos } else { 1.0 }).collect();
    let d = features.map_or(0, |f| f.ncols());
    let (mut mean, mut scale) = (vec![0.0f64; d], vec![1.0f64; d]);
    let mut x = Array2::<f64>::ones((n, CODE_DIM + d + 1));
    x.slice_mut(ndarray::s![.., ..CODE_DIM]).assign(codes);
    if let Some(f) = features {
        for c in 0..d {
            let col = f.column(c);
            let m = col.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
            let var = col.iter().map(|&v| (f64::from(v) - m).powi(2)).sum::<f64>() / n as f64;
            mean[c] = m;
            scale[c] = var.sqrt().max(1e-6);
            for (dst, &v) in x.column_mut(CODE_DIM + c).iter_mut().zip(col) {
                *dst = (f64::from(v) - m) / scale[c];
            }
        }
    }
    let beta = logistic(&x, labels, &weight, ridge * n as f64);
    let fw: Vec<f64> = (0..d).map(|c| beta[CODE_DIM + c] / scale[c]).collect();
    let bias = beta[CODE_DIM + d] - fw.iter().zip(&mean).map(|(w, m)| w * m).sum::<f64>();
    Ok(Detector {
        code: beta.iter().take(CODE_DIM).map(|&v| v as f32).collect(),
        features: fw.iter().map(|&v| v as f32).collect(),
        bias: bias as f32,
        hidden: None,
    })
}

/// The centre's gap (mm) of a code on the ARKit path as a character shows it: the weights
/// clamped to [0, 1] on the head's shapes.
pub(crate) struct ClampedArkit {
    a: Array2<f64>,
    a0: Array1<f64>,
    rest: Array1<f64>,
    shapes: Array2<f64>,
}

impl ClampedArkit {
    fn new(weights: &VocaWeights, head: &HeadModel) -> anyhow::Result<Self> {
        Self::between(weights, head, head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?)
    }

    /// The distance (mm) between vertices `u` and `l` instead.
    pub(crate) fn between(weights: &VocaWeights, head: &HeadModel, u: usize, l: usize) -> anyhow::Result<Self> {
        let rest = head.vertices(&FaceParams::default())?;
        let k = weights.arkit.out_features;
        let mut shapes = Array2::<f64>::zeros((k, 3));
        for c in 0..3 {
            shapes.column_mut(c).assign(&Array1::from(shape_differences(head, &weights.meta.arkit_names, u, l, c)));
        }
        Ok(ClampedArkit {
            a: Array2::from_shape_vec((k, CODE_DIM), weights.arkit.weight.iter().map(|&x| f64::from(x)).collect())?,
            a0: weights.arkit.bias.iter().map(|&x| f64::from(x)).collect(),
            rest: (0..3).map(|c| f64::from(rest[[u, c]] - rest[[l, c]]) * 1e3).collect(),
            shapes,
        })
    }

    pub(crate) fn gap(&self, code: &[f32]) -> f64 {
        let z: Array1<f64> = code.iter().map(|&x| f64::from(x)).collect();
        let w = (self.a.dot(&z) + &self.a0).mapv(|x| x.clamp(0.0, 1.0));
        (w.dot(&self.shapes) + &self.rest).mapv(|x| x * x).sum().sqrt()
    }
}

fn report(layer: &SealLayer, f: &Frames, arkit: &ClampedArkit) -> SealReport {
    let mut r = SealReport { frames: f.codes.nrows(), ..Default::default() };
    for ((z, t), x) in f.codes.outer_iter().zip(f.teacher.outer_iter()).zip(f.features.outer_iter()) {
        let code: Vec<f32> = z.iter().map(|&v| v as f32).collect();
        let mut sealed = code.clone();
        let s = layer.apply_code(&mut sealed, &x.to_vec());
        let tg = norm(t);
        if tg < f64::from(SEALED_MM) {
            r.sealed += 1;
            r.sealed_full += usize::from(s >= 1.0);
            r.sealed_touched += usize::from(s > 0.0);
            let (before, after) = (layer.gaps(&code), layer.gaps(&sealed));
            let per = before.len() / 2;
            let mag = |g: &[f32], p: usize| f64::from(g[per * p..per * p + 3].iter().map(|x| x * x).sum::<f32>().sqrt());
            // the widest vertical gap along the seam (the centre and every pair)
            let seam = |g: &[f32], p: usize| {
                f64::from(g[per * p + 1]).max(g[per * p + 3..per * (p + 1)].iter().fold(0.0f64, |m, &x| m.max(f64::from(x))))
            };
            r.sealed_gap_mm[0] += mag(&before, 0);
            r.sealed_gap_mm[1] += mag(&after, 0);
            r.sealed_arkit_gap_mm[0] += arkit.gap(&code);
            r.sealed_arkit_gap_mm[1] += arkit.gap(&sealed);
            r.sealed_seam_mm[0] += seam(&before, 0);
            r.sealed_seam_mm[1] += seam(&after, 0);
            r.teacher_seam_mm += t.iter().skip(3).fold(t[1].max(0.0), |m, &x| m.max(x));
        } else if tg > f64::from(OPEN_MM) {
            r.open += 1;
            r.open_touched += usize::from(s > 0.0);
        }
    }
    let n = r.sealed.max(1) as f64;
    r.sealed_gap_mm = r.sealed_gap_mm.map(|v| v / n);
    r.sealed_arkit_gap_mm = r.sealed_arkit_gap_mm.map(|v| v / n);
    r.sealed_seam_mm = r.sealed_seam_mm.map(|v| v / n);
    r.teacher_seam_mm /= n;
    r
}

/// Fits the seal layer for `model` (its `weights` as read from the file, without a seal layer;
/// `model` built from them; the decoder is for `head`) on `corpus`.
pub fn fit(weights: &VocaWeights, model: &VocaModel, head: &HeadModel, corpus: &Path, opts: &SealOptions) -> anyhow::Result<SealFit> {
    anyhow::ensure!(model.seal().is_none(), "fit the seal layer on a model without one (its codes are the network's own)");
    // the rows first: a corpus is long to read
    SealLayer::check_feature_rows(&opts.feature_rows, model.meta().window_ahead).map_err(|e| anyhow::anyhow!(e))?;
    let pairs = seam_pairs(head, opts.pairs_per_side)?;
    let (mut g, mut g0) = gap_rows(weights, head, &pairs)?;
    let rows = g.nrows();
    // the ARKit path is held to the centre only: closing the sides needs weights below zero,
    // which an ARKit character clamps away (and asking for them costs the centre its seal)
    for row in rows / 2 + 3..rows {
        g.row_mut(row).fill(0.0);
        g0[row] = 0.0;
    }
    let feature_rows = if opts.features { opts.feature_rows.clone() } else { Vec::new() };
    let width = if opts.features { model.meta().feature_dim * feature_rows.len().max(1) } else { 0 };
    anyhow::ensure!(opts.hidden_units == 0 || opts.features, "a hidden layer reads the feature rows: fit it with features");
    anyhow::ensure!(
        opts.hidden_units > 0 || width <= opts.newton_max_features,
        "a linear detector on {width} feature inputs would be fitted by Newton's method, whose cost is cubic in them \
         (at most {}): read fewer rows, or give it a hidden layer (--hidden N)",
        opts.newton_max_features
    );
    let train = frames(corpus, model, head, &pairs, Split::Train, opts.utterances, &feature_rows)?;
    // the detector
    let sealed: Vec<bool> = train.teacher.outer_iter().map(|t| norm(t) < f64::from(SEALED_MM)).collect();
    let positives = sealed.iter().filter(|&&s| s).count();
    anyhow::ensure!(positives > 0, "{}: the teacher seals no frame of the utterances used", corpus.display());
    // a wide feature vector is left to the hidden layer's training (`newton_max_features`; one
    // without a hidden layer was refused above)
    let mut det = if width > opts.newton_max_features {
        let mut d = detector(&train.codes, None, &sealed, opts.ridge)?;
        d.features = vec![0.0; width];
        d
    } else {
        detector(&train.codes, opts.features.then_some(&train.features), &sealed, opts.ridge)?
    };
    if opts.hidden_units > 0 {
        det = hidden_detector(&train.codes, &train.features, &sealed, &det, opts.hidden_units, opts.hidden_epochs, 7)?;
    }
    // the target: the teacher's mean sealed gap rows, on both paths
    let mut t = Array1::<f64>::zeros(rows / 2);
    for (row, &s) in train.teacher.outer_iter().zip(&sealed) {
        if s {
            t += &row;
        }
    }
    t /= positives as f64;
    // along the seam the lips touch: the teacher's own sealed face leaves the sides open (its
    // shapes close the centre), so the pairs' vertical gaps aim at zero
    t.slice_mut(ndarray::s![3..]).fill(0.0);
    // the correction: the code covariance conditioned on every path's gap, holding the mouth's
    // width on both paths and the jaw ([`held_rows`])
    let sigma = code_prior(&train.codes, weights, opts.arkit_stiffness)?;
    let hold = if opts.hold { held_rows(weights, head)? } else { Array2::zeros((0, CODE_DIM)) };
    let k = correction(&sigma, &g, &hold, opts.softness)?;
    let target: Vec<f64> = t.iter().chain(t.iter()).copied().collect();
    let layer = SealLayer { pairs, feature_rows: feature_rows.clone(), ..layer_of(det, [opts.low, opts.high], &g, &g0, &target, &k) };
    layer.validate().map_err(|e| anyhow::anyhow!(e))?;
    layer.validate_features(model.meta().feature_dim, model.meta().window_ahead).map_err(|e| anyhow::anyhow!(e))?;
    let held = frames(corpus, model, head, &layer.pairs, Split::Val, opts.held_out, &feature_rows)?;
    let arkit = ClampedArkit::new(weights, head)?;
    Ok(SealFit { train: report(&layer, &train, &arkit), held_out: report(&layer, &held, &arkit), layer })
}
