//! Training and evaluation on the VOCASET layout, with the paper's protocol as the default.
//!
//! The data are a folder in the VOCASET layout ([`voca_corpus::vocaset`]): the real VOCASET after
//! `tools/vocaset_from_pickles.py`, or a synthetic corpus after `voca-corpus export`. Targets are
//! the captured vertices minus the subject's template (displacements in "zero pose"), on the
//! set's own topology (FLAME's 5023 vertices for VOCASET); the network conditions on the training
//! subjects' one-hot, as VOCA's does.
//!
//! ## The protocol ([`Protocol::paper`])
//! As VOCA's released code sets it (`config_parser.py`, `utils/data_handler.py`,
//! `utils/batcher.py`): subjects split 8/2/2 (training: all 40 sentences; validation and test:
//! sentences 21–40), 60 fps, windows of W = 16 feature frames, pairs of consecutive frames with
//! the position + 10 × velocity loss (squared error summed over x y z, averaged over vertices and
//! frames), Adam at 1e-4 with β₁ 0.9, batches of 64 pairs (128 frames), 100 epochs (one epoch:
//! every training frame once), the decoder initialised from 50 principal components of the
//! training displacements. What differs, each with its flag:
//! - speech features: Whisper tiny.en's encoder (`--encoder`), not DeepSpeech;
//! - the PCA is fitted on at most `--pca-frames` training frames, evenly spaced (20 000 by
//!   default, of about 72 000), by randomised subspace iteration;
//! - a pair is two consecutive frames of a sequence; VOCA's batcher also pairs a sequence's first
//!   frame with itself (one pair per sequence, 0.3 % of them);
//! - validation conditions the unseen validation subjects on the even mix of the training
//!   subjects (VOCA feeds an all-zero condition); the best model by validation is exported
//!   (VOCA keeps the last), `--no-best` keeps the last.
//!
//! On a synthetic export the subjects are the corpus's styles, every sequence keeps the split the
//! corpus gave it (by speaker), and every split conditions on its own style.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use burn::tensor::{Device, Tensor, TensorData};
use ndarray::{Array2, Array3, Axis, s};
use serde::{Deserialize, Serialize};
use voca::audio::AudioClip;
use voca::features::SpeechEncoder;
use voca::net::{FrameWindows, ModelMeta, VocaModel, VocaWeights, resample_features};
use voca::{CODE_DIM, NUM_STYLES, WINDOW};
use voca_corpus::corpus::Split;
use voca_corpus::vocaset::{LIP_MASK, UPPER_MASK, VocaSet, read_mask};

use crate::data::{cache_name, read_npy_2d, write_npy_2d};
use crate::pca::Pca;
use crate::run::{self, Seq};
use crate::train::TrainConfig;
use crate::{VocaNet, features_tensor, reconstruction_loss};

/// VOCA's training subjects (`config_parser.py`), in its order: the one-hot's order.
pub const PAPER_TRAIN: [&str; 8] = [
    "FaceTalk_170728_03272_TA",
    "FaceTalk_170904_00128_TA",
    "FaceTalk_170725_00137_TA",
    "FaceTalk_170915_00223_TA",
    "FaceTalk_170811_03274_TA",
    "FaceTalk_170913_03279_TA",
    "FaceTalk_170904_03276_TA",
    "FaceTalk_170912_03278_TA",
];
/// VOCA's validation subjects.
pub const PAPER_VAL: [&str; 2] = ["FaceTalk_170811_03275_TA", "FaceTalk_170908_03277_TA"];
/// VOCA's test subjects.
pub const PAPER_TEST: [&str; 2] = ["FaceTalk_170809_00138_TA", "FaceTalk_170731_00024_TA"];

/// Epochs of VOCA's released configuration (`epoch_num`).
pub const PAPER_EPOCHS: f64 = 100.0;
/// Frames per batch of the paper's protocol: 64 pairs.
pub const PAPER_BATCH: usize = 128;

/// Published lip vertex errors on VOCASET's test subjects (×10⁻⁵), as CodeTalker's Table 1
/// (Xing et al., CVPR 2023) prints them: `(method, LVE, source)`.
pub const PUBLISHED_LVE: [(&str, f64, &str); 4] = [
    ("VOCA (DeepSpeech features)", 4.9245, "CodeTalker, CVPR 2023, Table 1"),
    ("MeshTalk", 4.5441, "CodeTalker, CVPR 2023, Table 1"),
    ("FaceFormer", 4.1090, "CodeTalker, CVPR 2023, Table 1"),
    ("CodeTalker", 3.9445, "CodeTalker, CVPR 2023, Table 1"),
];

/// `sentenceNN` for NN in `range`, as VOCASET names its sentences.
pub fn sentences(range: std::ops::RangeInclusive<u32>) -> Vec<String> {
    range.map(|i| format!("sentence{i:02}")).collect()
}

/// Which sequences go where, and which subjects the network conditions on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// A name for reports.
    pub name: String,
    /// `Some(lists)`: subjects × sentences per split; `None`: the split recorded per sequence in
    /// `index.json` (a synthetic export).
    pub lists: Option<SplitLists>,
}

/// Subjects and sentences of each split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SplitLists {
    /// Training subjects, in one-hot order.
    pub train_subjects: Vec<String>,
    /// Their sentences.
    pub train_sentences: Vec<String>,
    /// Validation subjects.
    pub val_subjects: Vec<String>,
    /// Their sentences.
    pub val_sentences: Vec<String>,
    /// Test subjects.
    pub test_subjects: Vec<String>,
    /// Their sentences.
    pub test_sentences: Vec<String>,
}

impl Protocol {
    /// The paper's split (VOCA's released configuration).
    pub fn paper() -> Protocol {
        let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        Protocol {
            name: "VOCA's split: 8 training subjects × sentences 1–40, 2 validation and 2 test subjects × sentences 21–40".into(),
            lists: Some(SplitLists {
                train_subjects: v(&PAPER_TRAIN),
                train_sentences: sentences(1..=40),
                val_subjects: v(&PAPER_VAL),
                val_sentences: sentences(21..=40),
                test_subjects: v(&PAPER_TEST),
                test_sentences: sentences(21..=40),
            }),
        }
    }

    /// The splits recorded in a synthetic export's `index.json`.
    pub fn recorded() -> Protocol {
        Protocol { name: "the splits recorded in index.json (by speaker); subjects are the corpus's styles".into(), lists: None }
    }

    /// The default for a set: the paper's for the real VOCASET (`source: vocaset`), the recorded
    /// splits for a synthetic export.
    pub fn default_for(set: &VocaSet) -> Protocol {
        if set.index.source == "voca-corpus" { Protocol::recorded() } else { Protocol::paper() }
    }

    /// The split of a sequence (`None`: not used).
    pub fn split_of(&self, set: &VocaSet, subject: &str, sentence: &str) -> Option<Split> {
        match &self.lists {
            None => set.info(subject, sentence).map(|i| i.split),
            Some(l) => {
                let has =
                    |subjects: &[String], sents: &[String]| subjects.iter().any(|s| s == subject) && sents.iter().any(|s| s == sentence);
                if has(&l.train_subjects, &l.train_sentences) {
                    Some(Split::Train)
                } else if has(&l.val_subjects, &l.val_sentences) {
                    Some(Split::Val)
                } else if has(&l.test_subjects, &l.test_sentences) {
                    Some(Split::Test)
                } else {
                    None
                }
            }
        }
    }
}

/// One sequence of the set, loaded for training or evaluation.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// Subject.
    pub subject: String,
    /// Sentence.
    pub sentence: String,
    /// Split.
    pub split: Split,
    /// The subject's position among the training subjects (its one-hot), when it is one.
    pub style: Option<usize>,
    /// Speech features at 60 fps, one row per captured frame.
    pub windows: FrameWindows,
}

/// A VOCASET-layout folder loaded for training: the vertices stay memory-mapped.
pub struct VocaSetData {
    /// The folder.
    pub set: VocaSet,
    /// The protocol.
    pub protocol: Protocol,
    /// The sequences the protocol uses.
    pub seqs: Vec<Sequence>,
    /// The subjects the network conditions on, in one-hot order.
    pub train_subjects: Vec<String>,
    /// Encoder name.
    pub encoder: String,
    /// Feature dimension.
    pub feature_dim: usize,
    /// Encoder frame rate.
    pub feature_fps: f32,
    templates: BTreeMap<String, Array2<f32>>,
}

impl VocaSetData {
    /// Opens `dir`, picks the sequences of `protocol`, and computes (or reads from `cache`,
    /// default `DIR/features`) their speech features with `encoder`.
    pub fn load(dir: &Path, encoder: &dyn SpeechEncoder, protocol: &Protocol, cache: Option<&Path>) -> anyhow::Result<VocaSetData> {
        Self::from_set(Self::open(dir)?, encoder, protocol, cache)
    }

    /// Opens a VOCASET-layout folder; a folder that holds the release's pickles instead is
    /// refused with the converter's command.
    pub fn open(dir: &Path) -> anyhow::Result<VocaSet> {
        if !dir.join("index.json").exists() && dir.join("data_verts.npy").exists() && dir.join("templates.pkl").exists() {
            bail!(
                "{} holds VOCASET as distributed (pickles); convert it once with\n  python3 tools/vocaset_from_pickles.py {} OUT\nand train on OUT",
                dir.display(),
                dir.display()
            );
        }
        VocaSet::open(dir)
    }

    /// [`VocaSetData::load`] on a set already open (to pick the protocol from it first).
    pub fn from_set(set: VocaSet, encoder: &dyn SpeechEncoder, protocol: &Protocol, cache: Option<&Path>) -> anyhow::Result<VocaSetData> {
        let dir = set.dir().to_path_buf();
        let cache = cache.map(Path::to_path_buf).unwrap_or_else(|| dir.join("features")).join(cache_name(encoder.name()));
        let mut picked = Vec::new();
        for subject in set.subjects() {
            for sentence in set.sentences(subject) {
                if let Some(split) = protocol.split_of(&set, subject, sentence) {
                    picked.push((subject.to_string(), sentence.to_string(), split));
                }
            }
        }
        let train_subjects: Vec<String> = match &protocol.lists {
            Some(l) => l.train_subjects.iter().filter(|s| picked.iter().any(|p| &p.0 == *s && p.2 == Split::Train)).cloned().collect(),
            None => set.index.subjects.iter().filter(|s| picked.iter().any(|p| &p.0 == *s && p.2 == Split::Train)).cloned().collect(),
        };
        ensure!(!train_subjects.is_empty(), "{}: no training sequences under {}", dir.display(), protocol.name);
        ensure!(
            train_subjects.len() <= NUM_STYLES,
            "{} training subjects; the network conditions on at most {NUM_STYLES}",
            train_subjects.len()
        );
        if let Some(l) = &protocol.lists {
            let missing: Vec<&String> = l.train_subjects.iter().filter(|s| !train_subjects.contains(s)).collect();
            ensure!(missing.is_empty(), "{}: the training subjects {missing:?} have no sequences", dir.display());
        }
        let mut seqs = Vec::new();
        for (subject, sentence, split) in picked {
            let range = set.range(&subject, &sentence).expect("listed by the set");
            let a = set.audio_ref(&subject, &sentence).with_context(|| format!("{subject}/{sentence}: no audio"))?;
            let cached = cache.join(format!("{}.npy", cache_name(a.audio.trim_end_matches(".wav"))));
            let data = match read_npy_2d(&cached) {
                Ok(d) if d.ncols() == encoder.dim() => d,
                _ => {
                    let clip: AudioClip = set.audio(&subject, &sentence)?;
                    let f = encoder.encode(&clip).with_context(|| format!("features of {subject}/{sentence}"))?;
                    write_npy_2d(&cached, &f.data)?;
                    f.data
                }
            };
            let windows = FrameWindows { frames: resample_features(&data, encoder.frame_rate(), voca::FPS, range.frames) };
            let style = train_subjects.iter().position(|s| s == &subject);
            seqs.push(Sequence { subject, sentence, split, style, windows });
        }
        let mut templates = BTreeMap::new();
        for s in &seqs {
            if !templates.contains_key(&s.subject) {
                let t = set.template(&s.subject).with_context(|| format!("templates.npy has no template for {}", s.subject))?;
                templates.insert(s.subject.clone(), t);
            }
        }
        Ok(VocaSetData {
            set,
            protocol: protocol.clone(),
            seqs,
            train_subjects,
            encoder: encoder.name().to_string(),
            feature_dim: encoder.dim(),
            feature_fps: encoder.frame_rate(),
            templates,
        })
    }

    /// Vertices per frame.
    pub fn vertex_count(&self) -> usize {
        self.set.vertex_count()
    }

    /// A subject's template `[V, 3]`.
    pub fn template(&self, subject: &str) -> &Array2<f32> {
        &self.templates[subject]
    }

    /// Every sequence of `len` consecutive frames of a split: `(sequence, 0, first frame)`.
    pub fn sequences(&self, split: Split, len: usize) -> Vec<Seq> {
        let mut out = Vec::new();
        for (i, q) in self.seqs.iter().enumerate().filter(|(_, q)| q.split == split) {
            let frames = q.windows.len();
            out.extend((0..=frames.saturating_sub(len)).filter(|f| f + len <= frames).map(|f| (i, 0, f)));
        }
        out
    }

    /// Displacements `[frames, V·3]` of a sequence (captured vertices minus the template).
    pub fn displacements(&self, seq: usize, frames: std::ops::Range<usize>) -> Array2<f32> {
        let q = &self.seqs[seq];
        let v = self.set.frames(&q.subject, &q.sentence).expect("a listed sequence");
        let t = self.template(&q.subject);
        let n3 = self.vertex_count() * 3;
        let mut out = Array2::zeros((frames.len(), n3));
        for (row, f) in frames.enumerate() {
            let d = &v.index_axis(Axis(0), f) - t;
            out.row_mut(row).assign(&ndarray::ArrayView1::from(d.as_slice().expect("C order")));
        }
        out
    }

    /// The condition of a sequence: its one-hot when its subject is a training subject, else the
    /// even mix of the training subjects.
    pub fn condition(&self, seq: usize) -> [f32; NUM_STYLES] {
        let mut c = [0.0; NUM_STYLES];
        match self.seqs[seq].style {
            Some(k) => c[k] = 1.0,
            None => c[..self.train_subjects.len()].fill(1.0 / self.train_subjects.len() as f32),
        }
        c
    }

    /// Displacement rows of the training frames for the decoder's PCA: at most `max` frames,
    /// evenly spaced over the split.
    pub fn pca_rows(&self, max: usize) -> Array2<f32> {
        let frames: Vec<Seq> = self.sequences(Split::Train, 1);
        let stride = frames.len().div_ceil(max.max(1)).max(1);
        let picked: Vec<&Seq> = frames.iter().step_by(stride).collect();
        let mut out = Array2::zeros((picked.len(), self.vertex_count() * 3));
        for (row, &&(q, _, f)) in picked.iter().enumerate() {
            out.row_mut(row).assign(&self.displacements(q, f..f + 1).row(0));
        }
        out
    }

    /// The model's self-description.
    pub fn meta(&self, description: &str) -> ModelMeta {
        let mut styles = self.train_subjects.clone();
        // the network always has 8 condition slots; a set with fewer training subjects leaves
        // the rest unused (named so)
        for k in styles.len()..NUM_STYLES {
            styles.push(format!("unused-{k}"));
        }
        ModelMeta {
            encoder: self.encoder.clone(),
            feature_dim: self.feature_dim,
            feature_fps: self.feature_fps,
            vertex_count: self.vertex_count(),
            styles,
            arkit_names: Vec::new(),
            has_jaw: false,
            head: format!("vocaset-layout:{}", self.set.index.source),
            description: description.into(),
            window_ahead: voca::net::CENTRED_AHEAD,
            widths: voca::net::VOCA_WIDTHS,
        }
    }
}

/// The loss of `seqs` (each `len` frames): VOCA's position + velocity loss on the displacements,
/// squared error summed over x y z and averaged over vertices and frames.
pub fn batch_loss(net: &VocaNet, data: &VocaSetData, seqs: &[Seq], len: usize, velocity_weight: f32, device: &Device) -> Tensor<1> {
    let rows = seqs.len() * len;
    let n3 = data.vertex_count() * 3;
    let mut windows = Array3::zeros((rows, WINDOW, data.feature_dim));
    let mut styles = Vec::with_capacity(rows * NUM_STYLES);
    let mut target = Array2::zeros((rows, n3));
    for (i, &(q, _, f)) in seqs.iter().enumerate() {
        let c = data.condition(q);
        target.slice_mut(s![i * len..(i + 1) * len, ..]).assign(&data.displacements(q, f..f + len));
        for t in 0..len {
            data.seqs[q].windows.window_into(f + t, windows.slice_mut(s![i * len + t, .., ..]));
            styles.extend_from_slice(&c);
        }
    }
    let style = Tensor::<2>::from_data(TensorData::new(styles, [rows, NUM_STYLES]), device);
    let code = net.forward(features_tensor(&windows, device), style);
    let pred = net.decode(code).reshape([seqs.len(), len, n3]);
    let target = Tensor::<3>::from_data(TensorData::new(target.into_raw_vec_and_offset().0, [seqs.len(), len, n3]), device);
    reconstruction_loss(pred, target, velocity_weight).div_scalar(data.vertex_count() as f32)
}

/// Settings of a VOCASET run beyond [`TrainConfig`].
#[derive(Clone, Debug)]
pub struct VocaSetConfig {
    /// Training frames the decoder's PCA is fitted on (evenly spaced).
    pub pca_frames: usize,
    /// Export the last weights instead of the best by validation.
    pub last: bool,
}

impl Default for VocaSetConfig {
    fn default() -> Self {
        VocaSetConfig { pca_frames: 20_000, last: false }
    }
}

/// What a VOCASET run reports.
pub struct VocaSetReport {
    /// The run's state and curve.
    pub outcome: run::RunOutcome,
    /// The exported model.
    pub model: PathBuf,
    /// The exported weights.
    pub weights: VocaWeights,
}

/// Samples of `epochs` passes over the training pairs (one epoch: every training sequence of
/// `cfg.seq_len` frames once).
pub fn epoch_samples(data: &VocaSetData, seq_len: usize, epochs: f64) -> u64 {
    (data.sequences(Split::Train, seq_len).len() as f64 * seq_len as f64 * epochs).round() as u64
}

/// Trains on `data` with `cfg` (see the module's protocol), writing the run into `cfg.out`.
pub fn train(data: &VocaSetData, cfg: &TrainConfig, vcfg: &VocaSetConfig) -> anyhow::Result<VocaSetReport> {
    ensure!(
        cfg.lip_weight == 1.0 && cfg.gap_weight == 0.0 && cfg.closure_weight == 0.0,
        "the VOCASET path trains VOCA's loss only: no lip, gap or closure weights"
    );
    let what = format!("VOCASET layout at {} ({})", data.set.dir().display(), data.set.index.source);
    let description = format!(
        "VOCA trained on the {what} under {}; {} speech features (not DeepSpeech); {} samples, batch {} frames, lr {}, velocity weight {}",
        data.protocol.name,
        data.encoder,
        cfg.samples,
        cfg.batch,
        cfg.lr_text(),
        cfg.velocity_weight
    );
    let meta = data.meta(&description);
    let start = run::start(cfg, &meta, || {
        let rows = data.pca_rows(vcfg.pca_frames);
        let pca = Pca::fit_rows(&rows, CODE_DIM, cfg.seed);
        crate::train::log_pca(cfg, &pca);
        let mut w = VocaWeights::init(meta.clone(), cfg.seed);
        let coords: Vec<usize> = (0..data.vertex_count() * 3).collect();
        let (weight, bias) = pca.decoder(&coords, coords.len(), CODE_DIM, cfg.whiten);
        w.decoder.weight = weight;
        w.decoder.bias = bias;
        Ok(w)
    })?;
    let train_seqs = data.sequences(Split::Train, cfg.seq_len);
    let all_val = data.sequences(Split::Val, cfg.seq_len);
    let stride = all_val.len().div_ceil(cfg.val_max_sequences.max(1)).max(1);
    let val_seqs: Vec<Seq> = all_val.into_iter().step_by(stride).collect();
    let plain = Device::flex();
    let outcome = run::run(
        cfg,
        &meta,
        start,
        &train_seqs,
        |net, seqs, _, device| batch_loss(net, data, seqs, cfg.seq_len, cfg.velocity_weight, device),
        |valid| {
            (!val_seqs.is_empty()).then(|| {
                let per = (256 / cfg.seq_len).max(1);
                let total: f64 = val_seqs
                    .chunks(per)
                    .map(|c| {
                        batch_loss(valid, data, c, cfg.seq_len, cfg.velocity_weight, &plain).into_scalar::<f32>() as f64 * c.len() as f64
                    })
                    .sum();
                total / val_seqs.len() as f64
            })
        },
    )?;
    let weights = if vcfg.last { crate::train::read_weights(&run::RunFiles::new(&cfg.out).last)? } else { outcome.best.clone() };
    let extra = serde_json::json!({
        "protocol": data.protocol,
        "train_subjects": data.train_subjects,
        "encoder": data.encoder,
        "pca_frames": vcfg.pca_frames,
        "exported": if vcfg.last { "last" } else { "best by validation" },
    });
    let model = run::finish(cfg, &what, &weights, &outcome, train_seqs.len(), extra)?;
    Ok(VocaSetReport { outcome, model, weights })
}

/// The vertex masks of the metrics.
#[derive(Clone, Debug)]
pub struct Masks {
    /// Lip vertices (LVE).
    pub lips: Vec<usize>,
    /// Upper-face vertices (FDD).
    pub upper: Vec<usize>,
}

impl Masks {
    /// `lips` and `upper` when given, else the set's `regions/lve.txt` and `regions/fdd.txt`.
    pub fn load(set: &VocaSet, lips: Option<&Path>, upper: Option<&Path>) -> anyhow::Result<Masks> {
        let n = set.vertex_count();
        let pick = |given: Option<&Path>, default: &str, what: &str| -> anyhow::Result<Vec<usize>> {
            let path = given.map(Path::to_path_buf).unwrap_or_else(|| set.dir().join(default));
            ensure!(
                path.exists(),
                "no {what} mask: {} is missing (VOCASET: `tools/vocaset_from_pickles.py --flame-masks FLAME_masks.pkl` writes it from FLAME's vertex masks; or pass the file)",
                path.display()
            );
            read_mask(&path, n)
        };
        Ok(Masks { lips: pick(lips, LIP_MASK, "lip")?, upper: pick(upper, UPPER_MASK, "upper-face")? })
    }
}

/// The literature's metrics on a split.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct VocaSetEval {
    /// Lip vertex error: per frame the largest squared distance (m²) over the lip vertices,
    /// averaged over every frame of every (sequence, condition).
    pub lve: f64,
    /// Upper-face dynamics deviation: per (sequence, condition), the mean over upper-face vertices
    /// of the standard deviation over time of the squared displacement norm (m²), captured minus
    /// predicted, averaged.
    pub fdd: f64,
    /// Mean vertex error (m) over all vertices and frames.
    pub mean_vertex_error: f64,
    /// Sequences.
    pub sequences: usize,
    /// Frames (counted once per condition).
    pub frames: usize,
    /// Conditions per sequence of an unseen subject.
    pub conditions: usize,
    /// Lip and upper-face mask sizes.
    pub mask_sizes: (usize, usize),
    /// LVE per subject (m²).
    pub per_subject: BTreeMap<String, f64>,
    /// The model's speech encoder.
    pub encoder: String,
}

fn motion_std(d: &Array3<f32>, mask: &[usize]) -> f64 {
    // d: [T, V, 3] displacements; per vertex the std over time of |d|², averaged over the mask
    let t = d.shape()[0].max(1) as f64;
    mask.iter()
        .map(|&v| {
            let sq: Vec<f64> = (0..d.shape()[0]).map(|f| (0..3).map(|c| (d[[f, v, c]] as f64).powi(2)).sum()).collect();
            let mean = sq.iter().sum::<f64>() / t;
            (sq.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / t).sqrt()
        })
        .sum::<f64>()
        / mask.len().max(1) as f64
}

/// Evaluates `model` on the `split` sequences of `data`: every sequence of a training subject in
/// its own condition, every sequence of an unseen subject in each training subject's condition
/// (as FaceFormer's and CodeTalker's test scripts do), offsets added to the subject's template.
pub fn evaluate(model: &VocaModel, data: &VocaSetData, split: Split, masks: &Masks) -> anyhow::Result<VocaSetEval> {
    ensure!(
        model.meta().vertex_count == data.vertex_count(),
        "the model is for {} vertices, the set has {}",
        model.meta().vertex_count,
        data.vertex_count()
    );
    evaluate_with(data, split, masks, &model.meta().encoder, |q, k| {
        let codes = model.codes(&data.seqs[q].windows)?;
        Ok(model.decode_clip(&codes.slice(s![.., k, ..]).to_owned()))
    })
}

/// The same figures for the template at rest (no motion at all): the scale against which a
/// model's figures read.
pub fn evaluate_template(data: &VocaSetData, split: Split, masks: &Masks) -> anyhow::Result<VocaSetEval> {
    let n = data.vertex_count();
    evaluate_with(data, split, masks, "none", |q, _| Ok(Array3::zeros((data.seqs[q].windows.len(), n, 3))))
}

fn evaluate_with(
    data: &VocaSetData,
    split: Split,
    masks: &Masks,
    encoder: &str,
    predict: impl Fn(usize, usize) -> anyhow::Result<Array3<f32>>,
) -> anyhow::Result<VocaSetEval> {
    let mut e = VocaSetEval {
        conditions: data.train_subjects.len(),
        mask_sizes: (masks.lips.len(), masks.upper.len()),
        encoder: encoder.into(),
        ..Default::default()
    };
    let (mut lve_sum, mut fdd_sum, mut mve_sum, mut runs) = (0.0, 0.0, 0.0, 0usize);
    let mut per: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    let n = data.vertex_count();
    for (qi, q) in data.seqs.iter().enumerate().filter(|(_, q)| q.split == split) {
        let frames = q.windows.len();
        let truth = data.displacements(qi, 0..frames).into_shape_with_order((frames, n, 3)).expect("V·3 columns");
        let conditions: Vec<usize> = match q.style {
            Some(k) => vec![k],
            None => (0..data.train_subjects.len()).collect(),
        };
        e.sequences += 1;
        for k in conditions {
            let pred = predict(qi, k)?;
            ensure!(pred.dim() == truth.dim(), "a prediction of {:?} for {:?} captured", pred.dim(), truth.dim());
            let err = &pred - &truth;
            for f in 0..frames {
                let worst = masks.lips.iter().map(|&v| (0..3).map(|x| (err[[f, v, x]] as f64).powi(2)).sum::<f64>()).fold(0.0, f64::max);
                lve_sum += worst;
                let p = per.entry(q.subject.clone()).or_default();
                p.0 += worst;
                p.1 += 1;
                mve_sum += (0..n).map(|v| (0..3).map(|x| (err[[f, v, x]] as f64).powi(2)).sum::<f64>().sqrt()).sum::<f64>() / n as f64;
            }
            fdd_sum += motion_std(&truth, &masks.upper) - motion_std(&pred, &masks.upper);
            e.frames += frames;
            runs += 1;
        }
    }
    ensure!(e.frames > 0, "no {split:?} sequences to evaluate");
    e.lve = lve_sum / e.frames as f64;
    e.mean_vertex_error = mve_sum / e.frames as f64;
    e.fdd = fdd_sum / runs as f64;
    e.per_subject = per.into_iter().map(|(s, (sum, n))| (s, sum / n as f64)).collect();
    Ok(e)
}

/// The evaluation as a markdown table in the papers' units (LVE ×10⁻⁵, FDD ×10⁻⁷), with the
/// published figures beside it when the set is the real VOCASET.
pub fn table(rows: &[(String, VocaSetEval)], real_vocaset: bool) -> String {
    let mut out = String::from(
        "| model | LVE (×10⁻⁵) | FDD (×10⁻⁷) | mean vertex error (mm) | sequences | frames | source |\n|---|---:|---:|---:|---:|---:|---|\n",
    );
    for (name, e) in rows {
        out += &format!(
            "| {name} | {:.4} | {:.4} | {:.3} | {} | {} | {} |\n",
            e.lve * 1e5,
            e.fdd * 1e7,
            e.mean_vertex_error * 1e3,
            e.sequences,
            e.frames,
            match e.encoder.as_str() {
                "none" => "the template at rest, for scale".to_string(),
                enc if enc.starts_with("whisper") => format!("this project, {enc} features (not DeepSpeech)"),
                enc => format!("this project, {enc} features"),
            }
        );
    }
    if real_vocaset {
        for (m, lve, src) in PUBLISHED_LVE {
            out += &format!("| {m} | {lve:.4} | — | — | | | {src} |\n");
        }
        out += "\nLVE and FDD are computed as the published scripts compute them, in squared metres (the papers label the columns mm). \
                The published FDD on VOCASET is not in CodeTalker's table (it reports FDD on BIWI).\n";
    } else {
        out += "\nA synthetic export: the published VOCASET figures do not apply to it.\n";
    }
    out
}
