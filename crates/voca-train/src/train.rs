//! The corpus trainer: batches of consecutive frames from the training split, the paper's
//! position + velocity loss on the vertex displacements the teacher's weights render (with the
//! lip, gap and closure terms), run by the shared loop ([`crate::run`]: Adam, validation with
//! best-model selection, resumable checkpoints, losses, plot, summary), and the export of the
//! final model with its ARKit head fitted by least squares.

use std::path::{Path, PathBuf};

use anyhow::{Context, ensure};
use burn::tensor::{Device, Int, Tensor, TensorData};
use ndarray::{Array2, Array3, s};
use serde::Serialize;
use voca::head::HeadModel;
use voca::net::{ModelMeta, SplitMix, VocaWeights};
use voca::{CODE_DIM, WINDOW};
use voca_corpus::corpus::Split;

use crate::data::{Dataset, Targets};
use crate::pca::{Pca, floored_inverse};
use crate::run::{self, shuffle};
pub use crate::run::{TrainConfig, TrainState, read_weights};
use crate::{VocaNet, features_tensor, reconstruction_loss, style_one_hot};

/// What a run reports.
#[derive(Clone, Debug)]
pub struct TrainReport {
    /// Final state.
    pub state: TrainState,
    /// `(samples, mean training loss since the last report, validation loss)`.
    pub curve: Vec<(u64, f64, Option<f64>)>,
    /// The exported model (best by validation, ARKit head fitted).
    pub model: PathBuf,
    /// The exported weights.
    pub weights: VocaWeights,
}

/// The model's self-description for a dataset and head.
pub fn model_meta(ds: &Dataset, head: &HeadModel, description: &str) -> ModelMeta {
    ModelMeta {
        encoder: ds.encoder.clone(),
        feature_dim: ds.feature_dim,
        feature_fps: ds.feature_fps,
        vertex_count: head.vertex_count(),
        styles: ds.style_names(),
        arkit_names: ds.manifest.arkit_names.clone(),
        has_jaw: false,
        head: head.name.clone(),
        description: description.into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    }
}

/// Initial weights: Glorot encoder, decoder from the first 50 principal components of the
/// training displacements (bias: their mean), each scaled by its standard deviation when
/// `whiten`. Returns the PCA too.
pub fn initial_weights(ds: &Dataset, targets: &Targets, meta: ModelMeta, seed: u64, whiten: bool) -> (VocaWeights, Pca) {
    let pca = Pca::fit(&ds.weight_rows(Split::Train), &targets.basis, CODE_DIM);
    let mut w = VocaWeights::init(meta, seed);
    let (weight, bias) = pca.decoder(&targets.coordinate_indices(), targets.vertex_count * 3, CODE_DIM, whiten);
    w.decoder.weight = weight;
    w.decoder.bias = bias;
    (w, pca)
}

/// A batch of `seqs` sequences of consecutive frames.
pub struct Batch {
    /// Windows `[seqs·len, 16, D]`.
    pub windows: Array3<f32>,
    /// Style per frame.
    pub styles: Vec<usize>,
    /// Teacher weights per frame `[seqs·len, K]`.
    pub weights: Array2<f32>,
    /// Sequences.
    pub seqs: usize,
    /// Frames per sequence.
    pub len: usize,
}

impl Batch {
    /// Gathers the sequences `(clip, rendering, first frame)` of `ds`.
    pub fn gather(ds: &Dataset, seqs: &[(usize, usize, usize)], len: usize) -> Batch {
        Self::gather_with(ds, seqs, len, None)
    }

    /// [`Batch::gather`]; with `augment = Some((rng, p))`, each sequence of a clip that has an
    /// augmented copy reads that copy's features with probability `p`.
    pub fn gather_with(ds: &Dataset, seqs: &[(usize, usize, usize)], len: usize, mut augment: Option<(&mut SplitMix, f64)>) -> Batch {
        let rows = seqs.len() * len;
        let k = ds.manifest.arkit_names.len();
        let mut windows = Array3::zeros((rows, WINDOW, ds.feature_dim));
        let mut weights = Array2::zeros((rows, k));
        let mut styles = Vec::with_capacity(rows);
        for (i, &(c, r, f)) in seqs.iter().enumerate() {
            let clip = &ds.clips[c];
            let rend = &clip.renderings[r];
            let source = pick_source(&clip.windows, clip.augmented.as_ref(), augment.as_mut());
            for t in 0..len {
                let row = i * len + t;
                source.window_into(f + t, windows.slice_mut(s![row, .., ..]));
                weights.row_mut(row).assign(&rend.weights.row(f + t));
                styles.push(rend.style);
            }
        }
        Batch { windows, styles, weights, seqs: seqs.len(), len }
    }
}

/// The features a training sequence reads: the augmented copy with probability `p` when there
/// is one and `augment = Some((rng, p))`, else the clean features.
pub fn pick_source<'a>(
    clean: &'a voca::net::FrameWindows,
    augmented: Option<&'a voca::net::FrameWindows>,
    augment: Option<&mut (&mut SplitMix, f64)>,
) -> &'a voca::net::FrameWindows {
    match (augmented, augment) {
        (Some(a), Some((rng, p))) => {
            let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            if u < *p { a } else { clean }
        }
        _ => clean,
    }
}

/// The loss of a batch on `device`, the decoder restricted to the moving coordinates.
pub struct LossFn {
    coords: Vec<i64>,
    basis: Array2<f32>,
    velocity_weight: f32,
    /// √(weight) per moving coordinate, when some vertices weigh more than others.
    scale: Option<Vec<f32>>,
    /// Lip-gap term: positions in the moving vertices of the upper and lower inner lip, weight.
    gap: Option<(usize, usize, f32)>,
    /// Closure term: the same positions, the template's gap vector (upper minus lower inner lip,
    /// metres), weight.
    closure: Option<(usize, usize, [f32; 3], f32)>,
}

/// A teacher frame whose inner-lip gap is below this (metres) counts as sealed for the closure
/// term: the teacher's closure solve brings the landmarks to within a fraction of a millimetre.
pub const CLOSED_GAP: f32 = 1e-3;

impl LossFn {
    /// For a target map and velocity weight, every vertex weighted alike.
    pub fn new(targets: &Targets, velocity_weight: f32) -> Self {
        LossFn {
            coords: targets.coordinate_indices().into_iter().map(|i| i as i64).collect(),
            basis: targets.basis.clone(),
            velocity_weight,
            scale: None,
            gap: None,
            closure: None,
        }
    }

    /// The positions of the inner-lip landmarks among the moving vertices (`None` when the lips
    /// do not move).
    fn lip_pair(targets: &Targets, head: &HeadModel) -> anyhow::Result<Option<(usize, usize)>> {
        let pos = |name: &str| -> anyhow::Result<Option<usize>> {
            let v = head.landmark(name)?;
            Ok(targets.moving.iter().position(|&m| m == v))
        };
        Ok(pos("lip_upper_inner")?.zip(pos("lip_lower_inner")?))
    }

    /// Adds the lip-gap term with `weight` (nothing when 0, or when the lips do not move).
    pub fn with_gap(mut self, targets: &Targets, head: &HeadModel, weight: f32) -> anyhow::Result<Self> {
        if weight > 0.0 {
            self.gap = Self::lip_pair(targets, head)?.map(|(u, l)| (u, l, weight));
        }
        Ok(self)
    }

    /// Adds the closure term with `weight` (nothing when 0, or when the lips do not move): the
    /// gap vector's squared error in metres, on the frames whose teacher gap is below
    /// [`CLOSED_GAP`], averaged over all frames.
    pub fn with_closure(mut self, targets: &Targets, head: &HeadModel, weight: f32) -> anyhow::Result<Self> {
        if weight > 0.0 {
            let rest = |name: &str| -> anyhow::Result<ndarray::Array1<f32>> { Ok(head.template.row(head.landmark(name)?).to_owned()) };
            let r = rest("lip_upper_inner")? - rest("lip_lower_inner")?;
            self.closure = Self::lip_pair(targets, head)?.map(|(u, l)| (u, l, [r[0], r[1], r[2]], weight));
        }
        Ok(self)
    }

    /// The vertices in `heavy` weigh `weight` in both terms, the others 1.
    pub fn with_vertex_weight(mut self, targets: &Targets, heavy: &[usize], weight: f32) -> Self {
        if weight != 1.0 {
            let heavy: std::collections::HashSet<usize> = heavy.iter().copied().collect();
            let w = weight.max(0.0).sqrt();
            self.scale = Some(targets.moving.iter().flat_map(|v| [if heavy.contains(v) { w } else { 1.0 }; 3]).collect());
        }
        self
    }

    /// Position + velocity loss of `net` on `batch`.
    pub fn loss(&self, net: &VocaNet, batch: &Batch, device: &Device) -> Tensor<1> {
        let m3 = self.coords.len();
        let idx = Tensor::<1, Int>::from_data(TensorData::new(self.coords.clone(), [m3]), device);
        let code = net.forward(features_tensor(&batch.windows, device), style_one_hot(&batch.styles, device));
        let w = net.decoder.weight.val().select(1, idx.clone());
        let b = net.decoder.bias.as_ref().expect("a decoder bias").val().select(0, idx);
        let pred = code.matmul(w) + b.unsqueeze_dim::<2>(0);
        let (rows, k) = batch.weights.dim();
        let weights = Tensor::<2>::from_data(TensorData::new(batch.weights.iter().copied().collect::<Vec<_>>(), [rows, k]), device);
        let basis = Tensor::<2>::from_data(TensorData::new(self.basis.iter().copied().collect::<Vec<_>>(), [k, m3]), device);
        let mut target = weights.matmul(basis);
        let mut pred = pred;
        let gap_of = |x: &Tensor<2>, u: usize, l: usize| x.clone().narrow(1, u * 3, 3) - x.clone().narrow(1, l * 3, 3);
        // before the lip weights scale the coordinates, so the threshold is in metres
        let closure_term = self.closure.map(|(u, l, rest, w)| {
            let tg = gap_of(&target, u, l);
            let rest = Tensor::<1>::from_data(TensorData::new(rest.to_vec(), [3]), device).unsqueeze_dim::<2>(0);
            let sealed = (tg.clone() + rest).square().sum_dim(1).lower_elem(CLOSED_GAP * CLOSED_GAP).float();
            ((gap_of(&pred, u, l) - tg).square().sum_dim(1) * sealed).mean().mul_scalar(w)
        });
        if let Some(sc) = &self.scale {
            let sc = Tensor::<1>::from_data(TensorData::new(sc.clone(), [m3]), device).unsqueeze_dim::<2>(0);
            pred = pred * sc.clone();
            target = target * sc;
        }
        let gap_term = self.gap.map(|(u, l, w)| (gap_of(&pred, u, l) - gap_of(&target, u, l)).square().sum_dim(1).mean().mul_scalar(w));
        let rec = reconstruction_loss(
            pred.reshape([batch.seqs, batch.len, m3]),
            target.reshape([batch.seqs, batch.len, m3]),
            self.velocity_weight,
        );
        [gap_term, closure_term].into_iter().flatten().fold(rec, |acc, t| acc + t)
    }
}

/// Mean loss over sequences, in batches, with `net` in inference mode on `device`.
pub fn evaluate(
    net: &VocaNet,
    ds: &Dataset,
    loss: &LossFn,
    seqs: &[(usize, usize, usize)],
    len: usize,
    batch: usize,
    device: &Device,
) -> f64 {
    let mut total = 0.0;
    let mut n = 0usize;
    for chunk in seqs.chunks((batch / len).max(1)) {
        let b = Batch::gather(ds, chunk, len);
        total += loss.loss(net, &b, device).into_scalar::<f32>() as f64 * chunk.len() as f64;
        n += chunk.len();
    }
    total / n.max(1) as f64
}

/// Codes `[rows, 50]` of frames `(clip, rendering, frame)` with `net` in inference mode.
pub fn codes(net: &VocaNet, ds: &Dataset, frames: &[(usize, usize, usize)], device: &Device) -> Array2<f32> {
    let mut out = Array2::zeros((frames.len(), CODE_DIM));
    for (ci, chunk) in frames.chunks(256).enumerate() {
        let b = Batch::gather(ds, chunk, 1);
        let code = net.forward(features_tensor(&b.windows, device), style_one_hot(&b.styles, device));
        let v = code.into_data().try_into_vec::<f32>().expect("f32 codes");
        let at = ci * 256;
        out.slice_mut(s![at..at + chunk.len(), ..]).assign(&Array2::from_shape_vec((chunk.len(), CODE_DIM), v).expect("codes"));
    }
    out
}

/// Least-squares linear map from codes `[rows, C]` to weights `[rows, K]`: `(weight [K, C]
/// row-major, bias [K])`, with a tiny ridge for rank-deficient codes.
pub fn fit_linear(codes: &Array2<f32>, weights: &Array2<f32>) -> (Vec<f32>, Vec<f32>) {
    let (rows, c) = codes.dim();
    let k = weights.ncols();
    let mut x = Array2::<f64>::ones((rows, c + 1));
    x.slice_mut(s![.., ..c]).assign(&codes.mapv(f64::from));
    let y = weights.mapv(f64::from);
    let beta = floored_inverse(&x.t().dot(&x)).dot(&x.t().dot(&y)); // [c+1, k]
    let mut weight = vec![0.0; k * c];
    for o in 0..k {
        for i in 0..c {
            weight[o * c + i] = beta[[i, o]] as f32;
        }
    }
    (weight, (0..k).map(|o| beta[[c, o]] as f32).collect())
}

/// Fills the ARKit head of `w` (when it has one) by least squares from the codes of `net` on a
/// seeded subsample of the training frames to the teacher's weights.
pub fn fit_arkit_head(w: &mut VocaWeights, net: &VocaNet, ds: &Dataset, frames: usize, seed: u64, device: &Device) {
    if w.arkit.out_features == 0 {
        return;
    }
    let mut all = ds.sequences(Split::Train, 1);
    shuffle(&mut all, &mut SplitMix(seed ^ 0xA5A5));
    all.truncate(frames);
    let c = codes(net, ds, &all, device);
    let b = Batch::gather(ds, &all, 1);
    let (weight, bias) = fit_linear(&c, &b.weights);
    w.arkit.weight = weight;
    w.arkit.bias = bias;
}

/// Trains on `ds` (train and val splits loaded) for the head's `targets`; writes everything to
/// `cfg.out` (see [`crate::run`]) and returns the report.
pub fn train(ds: &Dataset, head: &HeadModel, targets: &Targets, cfg: &TrainConfig) -> anyhow::Result<TrainReport> {
    let plain = Device::flex();
    let data = format!("the synthetic corpus {}", ds.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
    let description = format!(
        "VOCA trained on {data} ({} encoder); {} samples planned, batch {}, lr {}, lip weight {}, gap weight {}, closure weight {}{}",
        ds.encoder,
        cfg.samples,
        cfg.batch,
        cfg.lr_text(),
        cfg.lip_weight,
        cfg.gap_weight,
        cfg.closure_weight,
        cfg.init.as_ref().map(|p| format!(", fine-tuned from {}", p.display())).unwrap_or_default()
    );
    let meta = model_meta(ds, head, &description);
    let start = run::start(cfg, &meta, || {
        let (w, pca) = initial_weights(ds, targets, meta.clone(), cfg.seed, cfg.whiten);
        log_pca(cfg, &pca);
        Ok(w)
    })?;
    let lips = head.lip_region().map_err(|e| anyhow::anyhow!("the lip weight needs the lip region: {e}"))?;
    let loss_fn = LossFn::new(targets, cfg.velocity_weight)
        .with_vertex_weight(targets, &lips, cfg.lip_weight)
        .with_gap(targets, head, cfg.gap_weight)?
        .with_closure(targets, head, cfg.closure_weight)?;
    let train_seqs = ds.sequences(Split::Train, cfg.seq_len);
    let all_val = ds.sequences(Split::Val, cfg.seq_len);
    let stride = all_val.len().div_ceil(cfg.val_max_sequences.max(1)).max(1);
    let val_seqs: Vec<_> = all_val.into_iter().step_by(stride).collect();
    let outcome = run::run(
        cfg,
        &meta,
        start,
        &train_seqs,
        |net, seqs, aug, device| loss_fn.loss(net, &Batch::gather_with(ds, seqs, cfg.seq_len, Some((aug, cfg.augment_prob))), device),
        |valid| (!val_seqs.is_empty()).then(|| evaluate(valid, ds, &loss_fn, &val_seqs, cfg.seq_len, 256, &plain)),
    )?;
    // the export: the best model by validation, with its ARKit head fitted
    let mut best = outcome.best.clone();
    let best_net = VocaNet::from_weights(&best, &plain).map_err(|e| anyhow::anyhow!(e))?;
    fit_arkit_head(&mut best, &best_net, ds, cfg.arkit_frames, cfg.seed, &plain);
    match crate::jaw::fill_jaw_head(&mut best, head) {
        Ok(shapes) => run::log(cfg, &format!("jaw output from the ARKit head and the rotations of {}", jaw_summary(&shapes))),
        Err(e) => run::log(cfg, &format!("no jaw output: {e:#}")),
    }
    let model = run::finish(cfg, &data, &best, &outcome, train_seqs.len(), serde_json::Value::Null)?;
    Ok(TrainReport { state: outcome.state, curve: outcome.curve, model, weights: best })
}

/// `jawOpen 12.3°, jawLeft 4.0°, …`: the shapes that carry a jaw rotation and its size.
pub fn jaw_summary(shapes: &[crate::jaw::ShapeRotation]) -> String {
    let deg = |r: &[f32; 3]| glam::Vec3::from(*r).length().to_degrees();
    shapes.iter().filter(|s| s.is_jaw()).map(|s| format!("{} {:.1}°", s.name, deg(&s.rotation))).collect::<Vec<_>>().join(", ")
}

/// Logs how much of the training displacements the PCA decoder's components explain.
pub(crate) fn log_pca(cfg: &TrainConfig, pca: &Pca) {
    let errs: Vec<String> = [1, 5, 10, 20, 50]
        .iter()
        .map(|&c| format!("{c}: {:.4}", (pca.variances.iter().skip(c).sum::<f64>() / pca.total_variance).max(0.0).sqrt() + 0.0))
        .collect();
    run::log(cfg, &format!("PCA decoder init, residual of the centred displacements (relative) by components: {}", errs.join(", ")));
}

/// How far an exported model, run by tract, is from the same weights run by burn.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ExportCheck {
    /// Clips compared.
    pub clips: usize,
    /// Frames compared (each in all styles).
    pub frames: usize,
    /// Largest absolute difference of the 50-d codes, over every frame and style.
    pub codes: f32,
    /// Largest absolute difference of the vertex offsets (metres), on every `every`-th frame.
    pub offsets: f32,
    /// Largest absolute difference of the ARKit weights, on the same frames.
    pub arkit: f32,
    /// The decoded frames' spacing.
    pub every: usize,
}

impl ExportCheck {
    /// The largest of the three differences.
    pub fn worst(&self) -> f32 {
        self.codes.max(self.offsets).max(self.arkit)
    }
}

/// Runs the model file at `model` in tract and its weights in burn on every clip of `ds` (all
/// styles), compares codes on every frame and offsets and ARKit weights on every `every`-th.
pub fn check_export(model: &Path, ds: &Dataset, every: usize) -> anyhow::Result<ExportCheck> {
    let bytes = std::fs::read(model).with_context(|| format!("reading {}", model.display()))?;
    let tract = voca::net::VocaModel::from_bytes_with(&bytes, &model.display().to_string(), voca::Runtime::Tract)
        .with_context(|| format!("loading {} in tract", model.display()))?;
    let w = VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
    let device = Device::flex();
    let net = VocaNet::from_weights(&w, &device).map_err(|e| anyhow::anyhow!(e))?;
    if let Some(clip) = ds.clips.first() {
        let d = clip.windows.dim();
        ensure!(tract.meta().feature_dim == d, "the model reads {}-d features, the dataset has {d}", tract.meta().feature_dim);
    }
    let every = every.max(1);
    let n3 = tract.meta().vertex_count * 3;
    let na = tract.meta().arkit_names.len();
    let mut c = ExportCheck { every, ..Default::default() };
    let diff = |a: &[f32], b: &[f32], worst: &mut f32| {
        for (x, y) in a.iter().zip(b) {
            *worst = worst.max((x - y).abs());
        }
    };
    for clip in &ds.clips {
        let frames = clip.frames();
        let expected = tract.network_codes_range(&clip.windows, 0..clip.windows.len())?;
        let feats = features_tensor(&clip.windows.windows(), &device);
        for k in 0..crate::NUM_STYLES {
            let code = net.forward(feats.clone(), style_one_hot(&vec![k; frames], &device));
            let got = code.clone().into_data().try_into_vec::<f32>().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let want: Vec<f32> = expected.slice(s![.., k, ..]).iter().copied().collect();
            diff(&got, &want, &mut c.codes);
            let picked: Vec<usize> = (0..frames).step_by(every).collect();
            let idx =
                Tensor::<1, Int>::from_data(TensorData::new(picked.iter().map(|&f| f as i64).collect::<Vec<_>>(), [picked.len()]), &device);
            let sub = code.select(0, idx);
            let offsets = net.decode(sub.clone()).into_data().try_into_vec::<f32>().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let arkit = net.decode_arkit(sub).map(|a| a.into_data().try_into_vec::<f32>().unwrap_or_default());
            for (j, &f) in picked.iter().enumerate() {
                let cf = expected.slice(s![f, k, ..]);
                diff(tract.decode_offsets(cf).as_slice().unwrap_or(&[]), &offsets[j * n3..(j + 1) * n3], &mut c.offsets);
                if let Some(a) = &arkit {
                    diff(tract.decode_arkit(cf).as_slice().unwrap_or(&[]), &a[j * na..(j + 1) * na], &mut c.arkit);
                }
            }
        }
        c.clips += 1;
        c.frames += frames;
    }
    Ok(c)
}
