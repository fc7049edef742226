//! Distilling a live model (`voca-train distil`): the VOCA network on frame-local log-mel
//! features ([`voca::features::LogMel::LIVE`]) with a window that reads only a few frames
//! ahead, trained to give the codes a teacher model (the Whisper model) gives for the same
//! audio.
//!
//! The student keeps the teacher's code space, so the teacher's decoders (vertices, ARKit
//! weights, jaw) serve it unchanged and are copied into its file. The teacher reads the clean
//! audio; the student reads the clean audio or its augmented copy (noise, reverberation, band
//! limit, gain), so it learns to give the clean face from noisy speech. The loss is the paper's
//! position + velocity loss on the vertex offsets the codes decode to, computed in the code
//! space through the decoder's Gram matrix (exact, and 50-d instead of N·3-d), with the inner
//! lips' gap weighted extra.

use std::path::PathBuf;

use anyhow::{Context, ensure};
use burn::tensor::{Device, Tensor, TensorData};
use ndarray::{Array2, Array3, s};
use voca::head::HeadModel;
use voca::net::{ModelMeta, SplitMix, VocaModel, VocaWeights};
use voca::{CODE_DIM, NUM_STYLES, WINDOW};
use voca_corpus::corpus::Split;

use crate::data::Dataset;
use crate::pca::symmetric_eigen;
use crate::run::{self, Seq, TrainConfig};
use crate::{VocaNet, features_tensor, reconstruction_loss, style_one_hot};

/// One utterance: the student's features (clean and augmented) and the teacher's codes.
pub struct DistilClip {
    /// The student's 60 fps rows of the clean audio.
    pub clean: voca::net::FrameWindows,
    /// The same of the augmented copy (training split).
    pub augmented: Option<voca::net::FrameWindows>,
    /// The teacher's codes `[frames, 8, 50]` on the clean audio.
    pub codes: Array3<f32>,
    /// Training or validation.
    pub split: Split,
}

/// The distillation data of one or more corpora.
pub struct DistilData {
    /// The clips.
    pub clips: Vec<DistilClip>,
    /// Hours of audio per split (train, val).
    pub hours: (f64, f64),
}

impl DistilData {
    /// Loads the train and validation splits of `corpora`: the student's live features (cached
    /// beside each corpus) and the teacher's codes from its own encoder's features.
    pub fn load(corpora: &[PathBuf], teacher: &VocaModel) -> anyhow::Result<DistilData> {
        let splits = [Split::Train, Split::Val];
        let mut clips = Vec::new();
        let mut hours = (0.0, 0.0);
        for dir in corpora {
            let student = Dataset::load_named_with(dir, voca::features::LogMel::LIVE, &splits, None, &[Split::Train], &[])?;
            let taught = Dataset::load_named_with(dir, &teacher.meta().encoder, &splits, None, &[], &[])
                .with_context(|| format!("the teacher's features of {}", dir.display()))?;
            ensure!(student.clips.len() == taught.clips.len(), "{}: the two feature sets hold different utterances", dir.display());
            for (s, t) in student.clips.into_iter().zip(taught.clips) {
                ensure!(s.id == t.id && s.frames() == t.frames(), "{}: utterance {} differs between the feature sets", dir.display(), s.id);
                let codes = teacher.codes(&t.windows)?;
                let h = s.frames() as f64 / 60.0 / 3600.0;
                if s.split == Split::Train {
                    hours.0 += h;
                } else {
                    hours.1 += h;
                }
                clips.push(DistilClip { clean: s.windows, augmented: s.augmented, codes, split: s.split });
            }
        }
        Ok(DistilData { clips, hours })
    }

    /// Sequences `(clip, style, first frame)` of `len` frames of a split, every start and style.
    pub fn sequences(&self, split: Split, len: usize) -> Vec<Seq> {
        let mut out = Vec::new();
        for (i, c) in self.clips.iter().enumerate().filter(|(_, c)| c.split == split) {
            let frames = c.clean.len();
            for f in 0..=frames.saturating_sub(len) {
                if f + len <= frames {
                    for k in 0..NUM_STYLES {
                        out.push((i, k, f));
                    }
                }
            }
        }
        out
    }
}

/// The loss metric: `L` with `‖(c − t) Lᵀ‖²` the squared vertex error (mm², every vertex, the
/// lip region's `lip_weight` times) of two codes, plus `gap_weight` times that of the inner
/// lips' gap vector.
pub fn code_metric(teacher: &VocaWeights, head: &HeadModel, lip_weight: f32, gap_weight: f32) -> anyhow::Result<Array2<f32>> {
    let d = &teacher.decoder;
    let w = Array2::from_shape_vec((d.out_features, d.in_features), d.weight.iter().map(|&x| f64::from(x) * 1e3).collect())?;
    let lips = head.lip_region().map_err(|e| anyhow::anyhow!("the lip weight needs the lip region: {e}"))?;
    let scale = f64::from(lip_weight.max(0.0)).sqrt();
    let mut weighted = w.clone();
    for &v in &lips {
        weighted.slice_mut(s![v * 3..v * 3 + 3, ..]).mapv_inplace(|x| x * scale);
    }
    let mut g = weighted.t().dot(&weighted);
    let (u, l) = (head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?);
    let gap = &w.slice(s![u * 3..u * 3 + 3, ..]) - &w.slice(s![l * 3..l * 3 + 3, ..]);
    g = g + gap.t().dot(&gap) * f64::from(gap_weight);
    let (vals, vecs) = symmetric_eigen(&g);
    // L = diag(√λ) Vᵀ
    let mut m = Array2::zeros((CODE_DIM, CODE_DIM));
    for k in 0..CODE_DIM {
        let r = vals[k].max(0.0).sqrt();
        for i in 0..CODE_DIM {
            m[[k, i]] = (r * vecs[[i, k]]) as f32;
        }
    }
    Ok(m)
}

/// A batch: the student's windows, the style of each row and the teacher's code.
fn gather(
    data: &DistilData,
    seqs: &[Seq],
    len: usize,
    ahead: usize,
    augment: Option<(&mut SplitMix, f64)>,
) -> (Array3<f32>, Vec<usize>, Array2<f32>) {
    let rows = seqs.len() * len;
    let dim = data.clips[0].clean.dim();
    let mut windows = Array3::zeros((rows, WINDOW, dim));
    let mut codes = Array2::zeros((rows, CODE_DIM));
    let mut styles = Vec::with_capacity(rows);
    let mut augment = augment;
    for (i, &(c, k, f)) in seqs.iter().enumerate() {
        let clip = &data.clips[c];
        let source = crate::train::pick_source(&clip.clean, clip.augmented.as_ref(), augment.as_mut());
        for t in 0..len {
            let row = i * len + t;
            source.window_into_ahead(f + t, ahead, windows.slice_mut(s![row, .., ..]));
            codes.row_mut(row).assign(&clip.codes.slice(s![f + t, k, ..]));
            styles.push(k);
        }
    }
    (windows, styles, codes)
}

/// The loss of the student on sequences.
fn loss(
    net: &VocaNet,
    data: &DistilData,
    metric: &Tensor<2>,
    seqs: &[Seq],
    cfg: &TrainConfig,
    ahead: usize,
    augment: Option<(&mut SplitMix, f64)>,
    style_in_convs: bool,
    device: &Device,
) -> Tensor<1> {
    let (windows, styles, codes) = gather(data, seqs, cfg.seq_len, ahead, augment);
    let rows = codes.nrows();
    let pred = net.forward_with(features_tensor(&windows, device), style_one_hot(&styles, device), style_in_convs);
    let target = Tensor::<2>::from_data(TensorData::new(codes.iter().copied().collect::<Vec<_>>(), [rows, CODE_DIM]), device);
    let mt = metric.clone().transpose();
    let shape = [seqs.len(), cfg.seq_len, CODE_DIM];
    reconstruction_loss(pred.matmul(mt.clone()).reshape(shape), target.matmul(mt).reshape(shape), cfg.velocity_weight)
}

/// Settings of a distillation beyond the shared loop's.
pub struct DistilConfig {
    /// The teacher model file.
    pub teacher: PathBuf,
    /// Corpora (train and validation splits are read).
    pub corpora: Vec<PathBuf>,
    /// The head the teacher's decoder is for (its lip landmarks weigh the gap).
    pub head: PathBuf,
    /// 60 fps rows the student's window reads after its frame.
    pub ahead: usize,
    /// Extra weight of the inner lips' gap in the loss.
    pub gap_weight: f32,
    /// Weight of the lip region's vertices in the loss (the others weigh 1).
    pub lip_weight: f32,
    /// The student's layer widths.
    pub widths: voca::net::Widths,
    /// Whether the style enters the convolutions as well as FC 1 (VOCA's design). Without it
    /// the convolutions' style weights are zero, so all 8 styles share the convolutions' work
    /// and the codes of all 8 cost little more than one style's.
    pub style_in_convs: bool,
}

/// Distils; writes the run to `cfg.out` and returns the student's weights (the teacher's
/// decoders copied, no speech gate yet).
pub fn distil(dc: &DistilConfig, cfg: &TrainConfig) -> anyhow::Result<VocaWeights> {
    ensure!(dc.ahead < WINDOW, "the window reads at most {} rows ahead", WINDOW - 1);
    let bytes = std::fs::read(&dc.teacher).with_context(|| format!("reading {}", dc.teacher.display()))?;
    let tw = VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", dc.teacher.display()))?;
    let teacher = VocaModel::from_bytes(&bytes, &dc.teacher.display().to_string())?;
    let head = HeadModel::load(&dc.head)?;
    ensure!(
        head.vertex_count() == tw.meta.vertex_count,
        "the teacher is for {} vertices, the head has {}",
        tw.meta.vertex_count,
        head.vertex_count()
    );
    let t0 = std::time::Instant::now();
    let data = DistilData::load(&dc.corpora, &teacher)?;
    run::log(
        cfg,
        &format!(
            "{} clips ({:.2} h train, {:.2} h val) with the teacher's codes in {:.0} s",
            data.clips.len(),
            data.hours.0,
            data.hours.1,
            t0.elapsed().as_secs_f64()
        ),
    );
    let file_name = |p: &std::path::Path| p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let names: Vec<String> = dc.corpora.iter().map(|p| file_name(p)).collect();
    let description = format!(
        "live VOCA: the network on {} features, its window {} rows ahead, distilled from {} on the synthetic corpora {} ({:.2} h, augmented copies); widths {:?}; {} samples planned, batch {}, lr {}, lip weight {}, gap weight {}; the style {}{}",
        voca::features::LogMel::LIVE,
        dc.ahead,
        file_name(&dc.teacher),
        names.join(", "),
        data.hours.0,
        dc.widths,
        cfg.samples,
        cfg.batch,
        cfg.lr_text(),
        dc.lip_weight,
        dc.gap_weight,
        if dc.style_in_convs { "in the convolutions and FC 1" } else { "in FC 1 only" },
        cfg.init.as_deref().map(|p| format!("; fine-tuned from {}", file_name(p))).unwrap_or_default()
    );
    let meta = ModelMeta {
        encoder: voca::features::LogMel::LIVE.into(),
        feature_dim: data.clips[0].clean.dim(),
        feature_fps: 100.0,
        window_ahead: dc.ahead,
        widths: dc.widths,
        description,
        ..tw.meta.clone()
    };
    let mut start = run::start(cfg, &meta, || {
        let mut w = VocaWeights::init(meta.clone(), cfg.seed);
        w.decoder = tw.decoder.clone();
        w.arkit = tw.arkit.clone();
        w.jaw = tw.jaw.clone();
        // the input normalisation from the training features
        let mut sum = vec![0.0f64; w.meta.feature_dim];
        let mut sq = vec![0.0f64; w.meta.feature_dim];
        let mut n = 0.0f64;
        for c in data.clips.iter().filter(|c| c.split == Split::Train) {
            for row in c.clean.frames.outer_iter() {
                for (k, &x) in row.iter().enumerate() {
                    sum[k] += f64::from(x);
                    sq[k] += f64::from(x) * f64::from(x);
                }
                n += 1.0;
            }
        }
        for k in 0..w.meta.feature_dim {
            let m = sum[k] / n.max(1.0);
            w.bn_mean[k] = m as f32;
            w.bn_var[k] = (sq[k] / n.max(1.0) - m * m).max(1e-6) as f32;
        }
        Ok(w)
    })?;
    // with the style in FC 1 only, the convolutions' style weights start at zero, whether the
    // network is fresh or fine-tuned from a file whose convolutions read the style (training
    // keeps them there)
    if !dc.style_in_convs {
        start.weights.clear_conv_style();
    }
    let metric_arr = code_metric(&tw, &head, dc.lip_weight, dc.gap_weight)?;
    let metric_of = |device: &Device| {
        Tensor::<2>::from_data(TensorData::new(metric_arr.iter().copied().collect::<Vec<_>>(), [CODE_DIM, CODE_DIM]), device)
    };
    let train_seqs = data.sequences(Split::Train, cfg.seq_len);
    let all_val = data.sequences(Split::Val, cfg.seq_len);
    let stride = all_val.len().div_ceil(cfg.val_max_sequences.max(1)).max(1);
    let val_seqs: Vec<_> = all_val.into_iter().step_by(stride).collect();
    let plain = Device::flex();
    let auto = Device::flex().autodiff();
    let (m_auto, m_plain) = (metric_of(&auto), metric_of(&plain));
    let outcome = run::run(
        cfg,
        &meta,
        start,
        &train_seqs,
        |net, seqs, aug, device| loss(net, &data, &m_auto, seqs, cfg, dc.ahead, Some((aug, cfg.augment_prob)), dc.style_in_convs, device),
        |valid| {
            (!val_seqs.is_empty()).then(|| {
                let mut total = 0.0;
                let mut n = 0;
                for chunk in val_seqs.chunks((256 / cfg.seq_len).max(1)) {
                    total += loss(valid, &data, &m_plain, chunk, cfg, dc.ahead, None, dc.style_in_convs, &plain).into_scalar::<f32>()
                        as f64
                        * chunk.len() as f64;
                    n += chunk.len();
                }
                total / n.max(1) as f64
            })
        },
    )?;
    let mut best = outcome.best.clone();
    best.decoder = tw.decoder.clone();
    best.arkit = tw.arkit.clone();
    best.jaw = tw.jaw.clone();
    best.gate = None;
    best.emotions = tw.emotions.clone();
    best.seal = None;
    best.tuck = None;
    let data_name = format!("the synthetic corpora {}, taught by {}", names.join(", "), dc.teacher.display());
    run::finish(cfg, &data_name, &best, &outcome, train_seqs.len(), serde_json::Value::Null)?;
    Ok(best)
}
