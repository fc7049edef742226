//! The evaluation of a model ("How quality is judged" in the design notes), against the two
//! baselines every report carries: the template (no motion) and a loudness-driven jaw
//! (`jawOpen ∝ RMS`, what cheap lip-sync does).
//!
//! - Held-out synthetic voices (the corpus's test split): lip vertex error (LVE: per frame the
//!   largest squared distance over the lip vertices, averaged over frames) and upper-face
//!   dynamics deviation (FDD), grouped by language, with the closure and curve metrics below on
//!   the corpus's own phone timings.
//! - Real human speech with forced-aligned phones (`eval/real/clips.tsv`): bilabial closure hit
//!   rate, openness r and mouth-width r against the phone curves with their lags.
//! - Street-like noise at −36, −24, −18, −12 dB: lip-motion amplitude relative to clean and r
//!   against the clean prediction.
//! - Styles: mean lip opening of each style and of a convex mix.

use std::path::{Path, PathBuf};

use anyhow::{Context, ensure};
use ndarray::{Array2, Axis};
use rand::SeedableRng;
use serde::Serialize;
use voca::audio::{AudioClip, AudioOptions};
use voca::head::HeadModel;
use voca::net::{StyleMix, VocaModel};
use voca::pipeline::Pipeline;
use voca::{FPS, NUM_STYLES};
use voca_corpus::augment::{add_noise, rms, street};
use voca_corpus::corpus::{Manifest, Split};
use voca_corpus::metrics::{best_lag, openness_curve, pearson, spreading_curve};
use voca_corpus::timing::{PhoneSeg, load_tsv};

/// Noise levels of the paper's protocol: the noise RMS is the speech RMS × 10^(−L/20).
pub const NOISE_LEVELS_DB: [f32; 4] = [36.0, 24.0, 18.0, 12.0];
/// Shortest bilabial that counts for the closure hit rate, seconds.
pub const MIN_BILABIAL_S: f64 = 0.030;
/// A closure hit: the gap falls to at most this share of the clip's 95th-percentile gap.
pub const CLOSURE_SHARE: f32 = 0.25;
/// Half-length of the loudness baseline's RMS window, seconds.
pub const LOUDNESS_HALF_WINDOW_S: f32 = 0.020;

/// A recording with phone timings.
#[derive(Clone, Debug)]
pub struct PhonedClip {
    /// Name.
    pub name: String,
    /// Language.
    pub language: String,
    /// 16 kHz audio.
    pub audio: AudioClip,
    /// Phones.
    pub phones: Vec<PhoneSeg>,
}

/// Reads `clips.tsv` (name, audio path, transcript) and the `<name>.phones.tsv` next to it. Clips
/// whose audio is not installed are skipped and named in the second value.
pub fn load_real(dir: &Path) -> anyhow::Result<(Vec<PhonedClip>, Vec<String>)> {
    let list = dir.join("clips.tsv");
    let text = std::fs::read_to_string(&list).with_context(|| format!("reading {}", list.display()))?;
    let (mut clips, mut missing) = (Vec::new(), Vec::new());
    for line in text.lines().filter(|l| !l.trim().is_empty() && !l.starts_with('#')) {
        let cols: Vec<&str> = line.split('\t').collect();
        ensure!(cols.len() >= 2, "{}: expected name, audio, transcript: {line:?}", list.display());
        let audio_path = PathBuf::from(cols[1]);
        if !audio_path.exists() {
            missing.push(format!("{} ({})", cols[0], audio_path.display()));
            continue;
        }
        let audio = load_recording(&audio_path)?;
        let phones = load_tsv(&dir.join(format!("{}.phones.tsv", cols[0])))?;
        clips.push(PhonedClip { name: cols[0].to_string(), language: "en".into(), audio, phones });
    }
    Ok((clips, missing))
}

/// A recording in any format the core reads, or a headerless `.raw` file: pocketsphinx's test
/// recordings are 16 kHz little-endian 16-bit mono without a header.
fn load_recording(path: &Path) -> anyhow::Result<AudioClip> {
    let opts = AudioOptions::default();
    if path.extension().is_some_and(|e| e == "raw") {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        ensure!(bytes.len() % 2 == 0, "{}: odd byte count for 16-bit samples", path.display());
        let samples: Vec<f32> = bytes.chunks_exact(2).map(|b| i16::from_le_bytes([b[0], b[1]]) as f32 / 32768.0).collect();
        return Ok(AudioClip::from_interleaved(&samples, 1, 16_000, &opts)?);
    }
    Ok(AudioClip::load(path, &opts)?)
}

/// Lip gap and mouth width per 60 fps frame, metres.
#[derive(Clone, Debug, Default)]
pub struct Curves {
    /// `lip_upper_inner` to `lip_lower_inner`.
    pub gap: Vec<f32>,
    /// `mouth_corner_left` to `mouth_corner_right`.
    pub width: Vec<f32>,
    /// The upper incisor edge to the nearest lower-lip vertex ([`labiodental_points`]), when
    /// the head has upper teeth.
    pub labio: Vec<f32>,
}

/// The points of the labiodental measure on a head with a `teeth_upper` part: the upper incisor
/// edge (of the upper teeth's vertices within 3 mm of the mouth's midline, those within 2 mm of
/// the frontmost — the incisors' labial face —, the lowest) and the lower lip's outer surface
/// (the lip region below the midpoint of the inner-lip landmarks at rest and in front of the
/// incisor edge). `None` for a head without upper teeth.
pub fn labiodental_points(head: &HeadModel) -> anyhow::Result<Option<(usize, Vec<usize>)>> {
    let Some(part) = head.parts.iter().find(|p| p.name == "teeth_upper") else { return Ok(None) };
    let t = &head.template;
    let at = |name: &str| -> anyhow::Result<usize> { Ok(head.landmark(name)?) };
    let mid_x = 0.5 * (t[[at("mouth_corner_left")?, 0]] + t[[at("mouth_corner_right")?, 0]]);
    let mid_y = 0.5 * (t[[at("lip_upper_inner")?, 1]] + t[[at("lip_lower_inner")?, 1]]);
    let mut teeth: Vec<usize> =
        head.faces[part.first_face..part.first_face + part.face_count].iter().flatten().map(|&v| v as usize).collect();
    teeth.sort_unstable();
    teeth.dedup();
    let near: Vec<usize> = teeth.iter().copied().filter(|&v| (t[[v, 0]] - mid_x).abs() <= 3e-3).collect();
    let front = near.iter().map(|&v| t[[v, 2]]).fold(f32::NEG_INFINITY, f32::max);
    // the labial face of the central incisors (within 2 mm of the frontmost), its lowest vertex
    let edge = near
        .iter()
        .copied()
        .filter(|&v| t[[v, 2]] >= front - 2e-3)
        .min_by(|&a, &b| t[[a, 1]].total_cmp(&t[[b, 1]]))
        .context("no upper-teeth vertex within 3 mm of the mouth's midline")?;
    // the lower lip's outer surface: below the mouth's line and in front of the incisor edge
    let lower: Vec<usize> = head.lip_region()?.into_iter().filter(|&v| t[[v, 1]] < mid_y && t[[v, 2]] >= t[[edge, 2]]).collect();
    ensure!(!lower.is_empty(), "the lip region has no vertex below the mouth's line");
    Ok(Some((edge, lower)))
}

/// What moves the face in an evaluation.
pub enum Face<'a> {
    /// A model through the core's pipeline (tract), as users run it.
    Model(&'a Pipeline),
    /// The same model's ARKit-52 output, clamped to [0, 1] as the plugin writes it, through the
    /// head's ARKit shapes: what a character driven by ARKit names shows.
    Arkit(&'a Pipeline),
    /// The model run as a stream ([`voca::stream::SpeechStream`]): the audio arrives in 0.1 s
    /// pieces and each frame is handed out a fixed delay behind the sound.
    Streamed(&'a Pipeline, voca::stream::StreamOptions),
    /// A model's face under an emotion ([`voca::emotion`]: the articulation map on its codes,
    /// the face it holds on the head's ARKit shapes).
    Emotional(Box<Face<'a>>, voca::emotion::EmotionMix),
    /// No motion: the template.
    Template,
    /// `jawOpen = scale · clamp(RMS / RMS₉₅, 0, 1)`.
    Loudness {
        /// Largest `jawOpen` weight.
        scale: f32,
    },
}

impl Face<'_> {
    /// Short name for the tables.
    pub fn name(&self) -> &'static str {
        match self {
            Face::Model(_) => "model",
            Face::Arkit(_) => "ARKit output",
            Face::Streamed(..) => "streamed",
            Face::Emotional(inner, _) => inner.name(),
            Face::Template => "template",
            Face::Loudness { .. } => "loudness jaw",
        }
    }
}

/// The loudness envelope of the baseline: RMS over ±20 ms around each 60 fps frame, divided by
/// its 95th percentile and clamped to [0, 1].
pub fn loudness_envelope(audio: &AudioClip, frames: usize) -> Vec<f32> {
    let sr = audio.sample_rate as f32;
    let half = (LOUDNESS_HALF_WINDOW_S * sr) as isize;
    let n = audio.samples.len() as isize;
    let raw: Vec<f32> = (0..frames)
        .map(|i| {
            let c = (i as f32 / FPS * sr) as isize;
            let (a, b) = ((c - half).clamp(0, n), (c + half).clamp(0, n));
            rms(&audio.samples[a as usize..b as usize])
        })
        .collect();
    let p95 = percentile(&raw, 0.95).max(1e-9);
    raw.iter().map(|r| (r / p95).clamp(0.0, 1.0)).collect()
}

/// The `q` quantile (0…1) of `x` (nearest rank).
pub fn percentile(x: &[f32], q: f32) -> f32 {
    if x.is_empty() {
        return 0.0;
    }
    let mut v = x.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v[((q * (v.len() - 1) as f32).round() as usize).min(v.len() - 1)]
}

/// Displacements of the whole head `[T, N, 3]` for one clip and style.
pub fn displacements(face: &Face, head: &HeadModel, audio: &AudioClip, style: &StyleMix) -> anyhow::Result<ndarray::Array3<f32>> {
    displacements_with(face, head, audio, style, &voca::emotion::EmotionMix::NEUTRAL)
}

/// The settings of a model's bake: its style and emotion.
fn bake_settings(style: &StyleMix, emotion: &voca::emotion::EmotionMix) -> voca::export::BakeSettings {
    voca::export::BakeSettings { style: *style, emotion: *emotion, ..Default::default() }
}

/// Adds the face an emotion holds (weights for the head's expression shapes) to every frame.
fn add_held_face(disp: &mut ndarray::Array3<f32>, head: &HeadModel, face: &[f32]) {
    for (k, &f) in face.iter().enumerate() {
        if f != 0.0 {
            let shape = head.expression.data.index_axis(Axis(0), k);
            for mut frame in disp.outer_iter_mut() {
                frame.scaled_add(f, &shape);
            }
        }
    }
}

fn displacements_with(
    face: &Face,
    head: &HeadModel,
    audio: &AudioClip,
    style: &StyleMix,
    emotion: &voca::emotion::EmotionMix,
) -> anyhow::Result<ndarray::Array3<f32>> {
    let frames = voca::net::frame_count(audio.duration());
    let n = head.vertex_count();
    Ok(match face {
        Face::Emotional(inner, mix) => displacements_with(inner, head, audio, style, mix)?,
        Face::Model(p) => {
            let clip = p.run(audio)?;
            let settings = bake_settings(style, emotion);
            let mut d = p.model.decode_clip(&settings.codes(&clip, &p.model)?);
            add_held_face(&mut d, head, &settings.emotion_face(&p.model, &head.expression.names)?);
            d
        }
        Face::Arkit(p) => {
            let clip = p.run(audio)?;
            let settings = bake_settings(style, emotion);
            let mixed = settings.codes(&clip, &p.model)?;
            let held = settings.emotion_face(&p.model, &p.model.meta().arkit_names)?;
            let shapes: Vec<Option<usize>> = p.model.meta().arkit_names.iter().map(|a| head.expression.index(a)).collect();
            anyhow::ensure!(shapes.iter().any(Option::is_some), "none of the model's ARKit names is a shape of head `{}`", head.name);
            let mut out = ndarray::Array3::zeros((mixed.nrows(), n, 3));
            for (t, code) in mixed.outer_iter().enumerate() {
                let w = p.model.decode_arkit(code.as_standard_layout().view());
                let mut frame = out.index_axis_mut(Axis(0), t);
                for (j, k) in shapes.iter().enumerate() {
                    let c = (w[j] + held[j]).clamp(0.0, 1.0);
                    if let Some(k) = k
                        && c != 0.0
                    {
                        frame.scaled_add(c, &head.expression.data.index_axis(Axis(0), *k));
                    }
                }
            }
            out
        }
        Face::Streamed(p, opts) => {
            let (clip, _) = voca::stream::stream_clip(p, audio, voca::SAMPLE_RATE as usize / 10, *opts)?;
            let settings = bake_settings(style, emotion);
            let mut d = p.model.decode_clip(&settings.codes(&clip, &p.model)?);
            add_held_face(&mut d, head, &settings.emotion_face(&p.model, &head.expression.names)?);
            d
        }
        Face::Template => ndarray::Array3::zeros((frames, n, 3)),
        Face::Loudness { scale } => {
            let jaw = head.expression.index("jawOpen").context("the loudness baseline needs a `jawOpen` shape")?;
            let basis = head.expression.data.index_axis(Axis(0), jaw);
            let env = loudness_envelope(audio, frames);
            let mut out = ndarray::Array3::zeros((frames, n, 3));
            for (t, e) in env.iter().enumerate() {
                out.index_axis_mut(Axis(0), t).assign(&(&basis * (scale * e)));
            }
            out
        }
    })
}

/// Gap and width curves of displacements on the head in zero pose.
pub fn curves(head: &HeadModel, disp: &ndarray::Array3<f32>) -> anyhow::Result<Curves> {
    let mut c = Curves::default();
    let labio = labiodental_points(head)?;
    for d in disp.outer_iter() {
        let v = &head.template + &d;
        c.gap.push(head.lip_gap(&v)?);
        c.width.push(head.mouth_width(&v)?);
        if let Some((edge, lower)) = &labio {
            let e = v.row(*edge);
            let nearest = lower.iter().map(|&l| (&v.row(l) - &e).mapv(|x| x * x).sum()).fold(f32::INFINITY, f32::min);
            c.labio.push(nearest.sqrt());
        }
    }
    Ok(c)
}

/// Shortest /f v/ that counts for the labiodental measure, seconds (as for bilabials).
pub const MIN_LABIODENTAL_S: f64 = MIN_BILABIAL_S;
/// A labiodental contact: the lower lip at most this far from the upper incisor edge, metres.
pub const LABIODENTAL_GAP: f32 = 2e-3;

/// For each /f v/ of at least 30 ms, the smallest distance (metres) between the upper incisor
/// edge and the lower lip within it (±1 frame); empty when the curve is (a head without teeth).
pub fn labiodental_contacts(labio: &[f32], phones: &[PhoneSeg]) -> Vec<f32> {
    if labio.is_empty() {
        return Vec::new();
    }
    phones.iter().filter(|p| p.phone.is_labiodental() && p.end - p.start >= MIN_LABIODENTAL_S).map(|p| narrowest_within(labio, p)).collect()
}

/// The bilabials the closure hit rate counts: /p b m/ of at least 30 ms.
pub fn counted_bilabials(phones: &[PhoneSeg]) -> impl Iterator<Item = &PhoneSeg> {
    phones.iter().filter(|p| p.phone.is_bilabial() && p.end - p.start >= MIN_BILABIAL_S)
}

/// Bilabial closures `(hits, total)`: each of the [`counted_bilabials`] is a hit when, within it
/// (±1 frame), the gap falls to ≤ 25 % of the clip's 95th-percentile gap.
pub fn closure_hits(gap: &[f32], phones: &[PhoneSeg]) -> (usize, usize) {
    let shares = bilabial_shares(gap, phones);
    (hits(&shares), shares.len())
}

/// How many of these [`bilabial_shares`] are closures.
fn hits(shares: &[f32]) -> usize {
    shares.iter().filter(|&&s| s <= CLOSURE_SHARE).count()
}

/// For each of the [`counted_bilabials`], the narrowest gap within it (±1 frame) as a share of
/// the clip's 95th-percentile gap: a hit is a share of at most [`CLOSURE_SHARE`]. The shares show
/// how far each bilabial is from the threshold, on either side.
pub fn bilabial_shares(gap: &[f32], phones: &[PhoneSeg]) -> Vec<f32> {
    let p95 = percentile(gap, 0.95);
    bilabial_seals(gap, phones).into_iter().map(|narrowest| if p95 > 0.0 { narrowest / p95 } else { f32::INFINITY }).collect()
}

/// A seal: the lips at most this far apart (metres, `lip_upper_inner` to `lip_lower_inner`),
/// closed as a player sees it.
pub const SEAL_GAP: f32 = 1e-3;

/// For each of the [`counted_bilabials`], the smallest inner-lip gap within it (±1 frame at
/// 60 fps), metres: the seal, an absolute measure (a seal is at most [`SEAL_GAP`]).
pub fn bilabial_seals(gap: &[f32], phones: &[PhoneSeg]) -> Vec<f32> {
    counted_bilabials(phones).map(|p| narrowest_within(gap, p)).collect()
}

/// The smallest value of a 60 fps curve within a phone, ±1 frame (∞ when none falls there).
fn narrowest_within(curve: &[f32], p: &PhoneSeg) -> f32 {
    let fps = FPS as f64;
    let a = ((p.start * fps).floor() as isize - 1).max(0) as usize;
    let b = (((p.end * fps).ceil() as usize) + 1).min(curve.len().saturating_sub(1));
    if a <= b { curve[a..=b].iter().copied().fold(f32::INFINITY, f32::min) } else { f32::INFINITY }
}

/// Metrics of one clip.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ClipScore {
    /// Clip.
    pub name: String,
    /// Language.
    pub language: String,
    /// Bilabial closures hit.
    pub closures_hit: usize,
    /// Bilabials of at least 30 ms.
    pub closures: usize,
    /// Best openness r over lags.
    pub openness_r: f64,
    /// Its lag, frames (positive: face late).
    pub openness_lag: i32,
    /// Best mouth-width r over lags.
    pub width_r: f64,
    /// Its lag.
    pub width_lag: i32,
    /// Each counted bilabial's narrowest gap as a share of the clip's 95th-percentile gap
    /// ([`bilabial_shares`]; a hit is ≤ 0.25).
    pub bilabial_shares: Vec<f32>,
    /// Each counted bilabial's seal: its narrowest inner-lip gap, mm ([`bilabial_seals`]).
    pub seals_mm: Vec<f32>,
    /// Each counted /f v/'s nearest approach of lower lip and upper incisors, mm
    /// ([`labiodental_contacts`]).
    pub labiodentals_mm: Vec<f32>,
}

/// Scores curves against a clip's phones.
pub fn score(name: &str, language: &str, c: &Curves, phones: &[PhoneSeg]) -> ClipScore {
    let frames = c.gap.len();
    let bilabial_shares = bilabial_shares(&c.gap, phones);
    let (closures_hit, closures) = (hits(&bilabial_shares), bilabial_shares.len());
    let (openness_lag, openness_r) = best_lag(&c.gap, &openness_curve(phones, frames));
    let (width_lag, width_r) = best_lag(&c.width, &spreading_curve(phones, frames));
    let fix = |r: f64| if r.is_finite() && r > -1.5 { r } else { 0.0 };
    ClipScore {
        name: name.into(),
        language: language.into(),
        closures_hit,
        closures,
        openness_r: fix(openness_r),
        openness_lag,
        width_r: fix(width_r),
        width_lag,
        bilabial_shares,
        seals_mm: bilabial_seals(&c.gap, phones).into_iter().map(|g| g * 1e3).collect(),
        labiodentals_mm: labiodental_contacts(&c.labio, phones).into_iter().map(|g| g * 1e3).collect(),
    }
}

/// Scores over a set of clips.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Clips.
    pub clips: usize,
    /// Closure hit rate (pooled over clips).
    pub closure_rate: f64,
    /// Closures hit / counted.
    pub closures: (usize, usize),
    /// Mean openness r.
    pub openness_r: f64,
    /// Median openness lag, frames.
    pub openness_lag: f64,
    /// Mean width r.
    pub width_r: f64,
    /// Median width lag.
    pub width_lag: f64,
    /// Bilabials sealed (narrowest inner-lip gap ≤ [`SEAL_GAP`]) / counted.
    pub seals: (usize, usize),
    /// The seals' distribution, mm: 10th, 50th and 90th percentile of the bilabials' narrowest
    /// gaps.
    pub seal_mm: [f64; 3],
    /// /f v/ whose lower lip came within [`LABIODENTAL_GAP`] of the upper incisors / counted.
    pub labiodentals: (usize, usize),
    /// Their nearest approach, mm: 10th, 50th and 90th percentile.
    pub labiodental_mm: [f64; 3],
    /// Mean LVE, mm² (synthetic voices only).
    pub lve_mm2: Option<f64>,
    /// Mean FDD, mm (synthetic voices only).
    pub fdd_mm: Option<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }
}

/// Pools clip scores.
pub fn summarize(scores: &[ClipScore]) -> Summary {
    let n = scores.len().max(1) as f64;
    let hit: usize = scores.iter().map(|s| s.closures_hit).sum();
    let tot: usize = scores.iter().map(|s| s.closures).sum();
    let pooled = |pick: &dyn Fn(&ClipScore) -> &[f32]| {
        let mut v: Vec<f64> = scores.iter().flat_map(|s| pick(s).iter().map(|&g| g as f64)).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let q = |v: &[f64], p: f64| if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * p).round() as usize] };
    let seals = pooled(&|s| &s.seals_mm);
    let labio = pooled(&|s| &s.labiodentals_mm);
    Summary {
        clips: scores.len(),
        closure_rate: if tot > 0 { hit as f64 / tot as f64 } else { 0.0 },
        closures: (hit, tot),
        seals: (seals.iter().filter(|&&g| g <= f64::from(SEAL_GAP) * 1e3).count(), seals.len()),
        seal_mm: [q(&seals, 0.1), q(&seals, 0.5), q(&seals, 0.9)],
        labiodentals: (labio.iter().filter(|&&g| g <= f64::from(LABIODENTAL_GAP) * 1e3).count(), labio.len()),
        labiodental_mm: [q(&labio, 0.1), q(&labio, 0.5), q(&labio, 0.9)],
        openness_r: scores.iter().map(|s| s.openness_r).sum::<f64>() / n,
        openness_lag: median(scores.iter().map(|s| s.openness_lag as f64).collect()),
        width_r: scores.iter().map(|s| s.width_r).sum::<f64>() / n,
        width_lag: median(scores.iter().map(|s| s.width_lag as f64).collect()),
        lve_mm2: None,
        fdd_mm: None,
    }
}

/// LVE (mm²) and the upper face's dynamics per vertex for one clip: `pred` and `truth` are
/// displacements `[T, N, 3]`.
pub fn lve_mm2(pred: &ndarray::Array3<f32>, truth: &ndarray::Array3<f32>, lips: &[usize]) -> f64 {
    let t = pred.shape()[0].min(truth.shape()[0]);
    let mut total = 0.0;
    for f in 0..t {
        let worst = lips.iter().map(|&v| (0..3).map(|c| (pred[[f, v, c]] - truth[[f, v, c]]).powi(2)).sum::<f32>()).fold(0.0f32, f32::max);
        total += worst as f64;
    }
    1e6 * total / t.max(1) as f64
}

/// FDD (CodeTalker's definition), mm: over the upper-face vertices, the mean of
/// `std_t ‖truth_t(v)‖ − std_t ‖pred_t(v)‖`.
pub fn fdd_mm(pred: &ndarray::Array3<f32>, truth: &ndarray::Array3<f32>, upper: &[usize]) -> f64 {
    let t = pred.shape()[0].min(truth.shape()[0]);
    if t < 2 || upper.is_empty() {
        return 0.0;
    }
    let dynamics = |a: &ndarray::Array3<f32>, v: usize| {
        let norms: Vec<f64> = (0..t).map(|f| (0..3).map(|c| (a[[f, v, c]] as f64).powi(2)).sum::<f64>().sqrt()).collect();
        let m = norms.iter().sum::<f64>() / t as f64;
        (norms.iter().map(|x| (x - m).powi(2)).sum::<f64>() / t as f64).sqrt()
    };
    1e3 * upper.iter().map(|&v| dynamics(truth, v) - dynamics(pred, v)).sum::<f64>() / upper.len() as f64
}

/// Vertices of the upper face: skin vertices that the expression basis moves, above the nose tip.
pub fn upper_face(head: &HeadModel) -> anyhow::Result<Vec<usize>> {
    let nose = head.template[[head.landmark("nose_tip")?, 1]];
    let e = &head.expression.data;
    let lips = head.lip_region()?;
    Ok((0..head.vertex_count())
        .filter(|&v| head.template[[v, 1]] > nose && !lips.contains(&v))
        .filter(|&v| (0..e.shape()[0]).any(|k| (0..3).any(|c| e[[k, v, c]].abs() > 1e-5)))
        .collect())
}

/// One held-out synthetic utterance with its teacher displacements per style.
pub struct SyntheticClip {
    /// Audio and phones.
    pub clip: PhonedClip,
    /// `(style index, teacher weights [T, K] in the corpus's ARKit order)`.
    pub renderings: Vec<(usize, Array2<f32>)>,
}

/// The corpus's test split (at most `limit` utterances, spread over it).
pub fn load_synthetic(dir: &Path, limit: usize) -> anyhow::Result<(Manifest, Vec<SyntheticClip>)> {
    let m = Manifest::load(dir)?;
    let test: Vec<_> = m.utterances.iter().filter(|e| e.split == Split::Test).collect();
    let step = test.len().div_ceil(limit.max(1)).max(1);
    let mut out = Vec::new();
    for e in test.into_iter().step_by(step) {
        let audio = AudioClip::load(dir.join(&e.audio), &AudioOptions::default())?;
        let phones = load_tsv(&dir.join(&e.phones))?;
        let mut renderings = Vec::new();
        for r in &e.styles {
            let w = crate::data::read_npy_2d(&dir.join(&r.weights))?;
            let style = m.styles.iter().position(|s| s.name == r.style).with_context(|| format!("style {}", r.style))?;
            renderings.push((style, w));
        }
        out.push(SyntheticClip { clip: PhonedClip { name: e.id.clone(), language: e.language.clone(), audio, phones }, renderings });
    }
    Ok((m, out))
}

/// Teacher displacements `[T, N, 3]` from weights in `names` order.
pub fn teacher_displacements(head: &HeadModel, names: &[String], w: &Array2<f32>) -> anyhow::Result<ndarray::Array3<f32>> {
    let idx: Vec<usize> =
        names.iter().map(|n| head.expression.index(n).with_context(|| format!("the head has no `{n}`"))).collect::<anyhow::Result<_>>()?;
    let (t, n) = (w.nrows(), head.vertex_count());
    let mut out = ndarray::Array3::zeros((t, n, 3));
    for f in 0..t {
        let mut frame = out.index_axis_mut(Axis(0), f);
        for (j, &k) in idx.iter().enumerate() {
            let a = w[[f, j]];
            if a != 0.0 {
                frame.scaled_add(a, &head.expression.data.index_axis(Axis(0), k));
            }
        }
    }
    Ok(out)
}

/// Least-squares `jawOpen` scale of the loudness baseline against the teacher's `jawOpen` on
/// synthetic clips (the baseline's best amplitude).
pub fn fit_loudness_scale(names: &[String], clips: &[SyntheticClip]) -> f32 {
    let Some(j) = names.iter().position(|n| n == "jawOpen") else { return 0.5 };
    let (mut xy, mut xx) = (0.0f64, 0.0f64);
    for c in clips {
        for (_, w) in &c.renderings {
            let env = loudness_envelope(&c.clip.audio, w.nrows());
            for (f, e) in env.iter().enumerate() {
                xy += (*e as f64) * w[[f, j]] as f64;
                xx += (*e as f64).powi(2);
            }
        }
    }
    if xx > 0.0 { (xy / xx) as f32 } else { 0.5 }
}

/// Street-noise damping at one level.
#[derive(Clone, Debug, Serialize)]
pub struct NoiseRow {
    /// Noise level L, dB below the speech.
    pub level_db: f32,
    /// Standard deviation of the lip gap relative to clean (mean over clips).
    pub amplitude: f64,
    /// Pearson r of the noisy lip gap against the clean one (mean over clips).
    pub r_vs_clean: f64,
    /// Openness r of the noisy prediction against the phones.
    pub openness_r: f64,
    /// The lowest amplitude of a clip, and that clip's name.
    pub worst_amplitude: (f64, String),
    /// The lowest r against clean of a clip, and that clip's name.
    pub worst_r: (f64, String),
}

fn std(x: &[f32]) -> f64 {
    let n = x.len().max(1) as f64;
    let m = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    (x.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / n).sqrt()
}

/// The clip with street-like noise at `level_db` below its RMS (seeded).
pub fn with_street_noise(audio: &AudioClip, level_db: f32, seed: u64) -> AudioClip {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = street(audio.samples.len(), audio.sample_rate, &mut rng);
    AudioClip::new(add_noise(&audio.samples, &noise, level_db), audio.sample_rate)
}

/// Everything the evaluation reports for one face.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FaceReport {
    /// Face name.
    pub face: String,
    /// Real speech, neutral style.
    pub real: Summary,
    /// Per real clip.
    pub real_clips: Vec<ClipScore>,
    /// Held-out synthetic voices by language (`all` first).
    pub synthetic: Vec<(String, Summary)>,
}

/// Evaluates a face on real clips (style 0) and synthetic clips (their own styles).
pub fn evaluate_face(
    face: &Face,
    head: &HeadModel,
    names: &[String],
    real: &[PhonedClip],
    synthetic: &[SyntheticClip],
) -> anyhow::Result<FaceReport> {
    let lips = head.lip_region()?;
    let upper = upper_face(head)?;
    let mut real_clips = Vec::new();
    for c in real {
        let d = displacements(face, head, &c.audio, &StyleMix::default())?;
        real_clips.push(score(&c.name, &c.language, &curves(head, &d)?, &c.phones));
    }
    // per language: the clip scores, LVEs and FDDs
    type LangScores = (Vec<ClipScore>, Vec<f64>, Vec<f64>);
    let mut by_lang: std::collections::BTreeMap<String, LangScores> = Default::default();
    for s in synthetic {
        for (style, w) in &s.renderings {
            let d = displacements(face, head, &s.clip.audio, &StyleMix::one_hot(*style)?)?;
            let truth = teacher_displacements(head, names, w)?;
            let sc = score(&s.clip.name, &s.clip.language, &curves(head, &d)?, &s.clip.phones);
            let (lve, fdd) = (lve_mm2(&d, &truth, &lips), fdd_mm(&d, &truth, &upper));
            for key in ["all".to_string(), s.clip.language.clone()] {
                let e = by_lang.entry(key).or_default();
                e.0.push(sc.clone());
                e.1.push(lve);
                e.2.push(fdd);
            }
        }
    }
    let mut synthetic_rows: Vec<(String, Summary)> = by_lang
        .into_iter()
        .map(|(k, (sc, lve, fdd))| {
            let mut s = summarize(&sc);
            s.lve_mm2 = Some(lve.iter().sum::<f64>() / lve.len().max(1) as f64);
            s.fdd_mm = Some(fdd.iter().sum::<f64>() / fdd.len().max(1) as f64);
            (k, s)
        })
        .collect();
    synthetic_rows.sort_by_key(|(k, _)| (k != "all", k != "en", k.clone()));
    Ok(FaceReport { face: face.name().into(), real: summarize(&real_clips), real_clips, synthetic: synthetic_rows })
}

/// Noise damping of a model on real clips (style 0).
pub fn noise_rows(p: &Pipeline, head: &HeadModel, real: &[PhonedClip]) -> anyhow::Result<Vec<NoiseRow>> {
    let face = Face::Model(p);
    let clean: Vec<Curves> =
        real.iter().map(|c| curves(head, &displacements(&face, head, &c.audio, &StyleMix::default())?)).collect::<anyhow::Result<_>>()?;
    let mut rows = Vec::new();
    for &level in &NOISE_LEVELS_DB {
        let (mut amp, mut r, mut open) = (0.0, 0.0, 0.0);
        let (mut worst_amplitude, mut worst_r) = ((f64::INFINITY, String::new()), (f64::INFINITY, String::new()));
        for (i, c) in real.iter().enumerate() {
            let noisy = with_street_noise(&c.audio, level, 0x5717_EE70 + i as u64);
            let nc = curves(head, &displacements(&face, head, &noisy, &StyleMix::default())?)?;
            let (a, rc) = (std(&nc.gap) / std(&clean[i].gap).max(1e-12), pearson(&nc.gap, &clean[i].gap));
            amp += a;
            r += rc;
            open += score(&c.name, &c.language, &nc, &c.phones).openness_r;
            if a < worst_amplitude.0 {
                worst_amplitude = (a, c.name.clone());
            }
            if rc < worst_r.0 {
                worst_r = (rc, c.name.clone());
            }
        }
        let n = real.len().max(1) as f64;
        rows.push(NoiseRow { level_db: level, amplitude: amp / n, r_vs_clean: r / n, openness_r: open / n, worst_amplitude, worst_r });
    }
    Ok(rows)
}

/// Mean lip gap (mm) over the real clips per style, then for the 50/50 mix of the narrowest and
/// the widest style: `(per style, (a, b, mix))`.
pub fn style_range(p: &Pipeline, head: &HeadModel, real: &[PhonedClip]) -> anyhow::Result<(Vec<f64>, (usize, usize, f64))> {
    let clips: Vec<_> = real.iter().map(|c| p.run(&c.audio)).collect::<Result<_, _>>()?;
    let mean_gap = |mix: &StyleMix| -> anyhow::Result<f64> {
        let (mut s, mut n) = (0.0, 0usize);
        for c in &clips {
            let d = p.model.decode_clip(&c.mixed(mix));
            for g in curves(head, &d)?.gap {
                s += g as f64;
                n += 1;
            }
        }
        Ok(1e3 * s / n.max(1) as f64)
    };
    let per: Vec<f64> = (0..NUM_STYLES).map(|k| mean_gap(&StyleMix::one_hot(k)?)).collect::<anyhow::Result<_>>()?;
    let lo = (0..NUM_STYLES).min_by(|&a, &b| per[a].total_cmp(&per[b])).unwrap_or(0);
    let hi = (0..NUM_STYLES).max_by(|&a, &b| per[a].total_cmp(&per[b])).unwrap_or(0);
    let mut w = [0.0f32; NUM_STYLES];
    w[lo] += 0.5;
    w[hi] += 0.5;
    let mix = mean_gap(&StyleMix::new(&w)?)?;
    Ok((per, (lo, hi, mix)))
}

/// Loads a model with the encoder its file names.
pub fn pipeline(model: &Path) -> anyhow::Result<Pipeline> {
    let m = VocaModel::load(model)?;
    Ok(Pipeline::for_model(m)?)
}

/// The teacher itself on the held-out synthetic voices: the ceiling of the closure and curve
/// metrics there (its LVE is zero by definition).
pub fn evaluate_teacher(head: &HeadModel, names: &[String], synthetic: &[SyntheticClip]) -> anyhow::Result<FaceReport> {
    let mut by_lang: std::collections::BTreeMap<String, Vec<ClipScore>> = Default::default();
    for s in synthetic {
        for (_, w) in &s.renderings {
            let truth = teacher_displacements(head, names, w)?;
            let sc = score(&s.clip.name, &s.clip.language, &curves(head, &truth)?, &s.clip.phones);
            for key in ["all".to_string(), s.clip.language.clone()] {
                by_lang.entry(key).or_default().push(sc.clone());
            }
        }
    }
    let mut rows: Vec<(String, Summary)> = by_lang
        .into_iter()
        .map(|(k, sc)| {
            let mut s = summarize(&sc);
            s.lve_mm2 = Some(0.0);
            s.fdd_mm = Some(0.0);
            (k, s)
        })
        .collect();
    rows.sort_by_key(|(k, _)| (k != "all", k != "en", k.clone()));
    Ok(FaceReport { face: "teacher".into(), real: Summary::default(), real_clips: Vec::new(), synthetic: rows })
}
