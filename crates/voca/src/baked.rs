//! Reading bakes back: the morph targets and per-frame weights of a `.glb` written by
//! [`crate::export::glb`] (`voca bake … -o line.glb`), so that an engine can play a baked line
//! with no model and no inference.
//!
//! A bake with code targets carries the model's 50 decoder columns as morph targets over a
//! base that includes the decoder's bias, and the mixed code of every frame as the weights
//! of its `speech` animation: everything needed to put the line on a head of the model's
//! topology. A bake with ARKit targets carries the model's ARKit weights of every frame under
//! the shapes' ARKit names.

use ndarray::{Array2, Array3};

use crate::export::glb::{ANIMATION_NAME, MorphTargets};
use crate::prosody::{Accent, Prosody, ProsodyConfig};

/// Why a `.glb` could not be read as a bake.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct BakeReadError {
    /// The file.
    pub path: String,
    /// Why.
    pub reason: String,
}

/// The motion of one baked voice line, as read from its `.glb`.
#[derive(Clone, Debug)]
pub struct BakedClip {
    /// Which targets the bake carries: the decoder's columns or ARKit shapes.
    pub targets: MorphTargets,
    /// Morph-target names, one per target (`voca_code_00` … or ARKit names).
    pub names: Vec<String>,
    /// Base positions `[N, 3]` of the bake's mesh (zero pose; with code targets the decoder's
    /// bias is included).
    pub base: Array2<f32>,
    /// Position deltas `[K, N, 3]` of the targets.
    pub deltas: Array3<f32>,
    /// Weights `[T, K]`, one row per frame of the `speech` animation.
    pub weights: Array2<f32>,
    /// Frames per second.
    pub fps: f32,
    /// Length of the line, seconds.
    pub duration: f32,
    /// The style mix the line was baked in (empty if the file does not say).
    pub style_weights: Vec<f32>,
    /// The identity coefficients the head was shaped by (empty: none).
    pub shape: Vec<f32>,
    /// Name of the head the line was baked on.
    pub head: String,
    /// For a curve file's code curves ([`crate::curves`]), which carry no targets: the
    /// [`crate::net::VocaModel::decoder_fingerprint`] of the model whose decoder plays them.
    pub decoder: Option<u64>,
    /// For a curve file baked with all 8 styles: their codes `[T, 8, 50]` (`weights` is then
    /// the baked mix of them).
    pub styles: Option<Array3<f32>>,
    /// The line's stressed syllables, when the bake carries them (`voca bake` writes them,
    /// whole-line or as streamed); [`BakedClip::prosody`] makes the head nods and brow raises
    /// of them.
    pub accents: Vec<Accent>,
}

impl BakedClip {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.weights.nrows()
    }

    /// Whether the bake carries its morph targets (a `.glb`), or weights only (a curve file).
    pub fn has_targets(&self) -> bool {
        self.deltas.dim().0 > 0
    }

    /// The line's prosodic motion (head nods, brow raises), from its accents under the default
    /// [`ProsodyConfig`]; `None` for a bake that carries no accents (written before they were,
    /// or by another tool).
    pub fn prosody(&self) -> Option<Prosody> {
        (!self.accents.is_empty()).then(|| Prosody::from_accents(self.accents.clone(), self.duration, &ProsodyConfig::default()))
    }

    /// Number of vertices of the baked mesh.
    pub fn vertex_count(&self) -> usize {
        self.base.nrows()
    }

    /// Weights of every target at `t` seconds, linearly interpolated between frames (as the
    /// `.glb` animation is), into `out` (length `K`); zero before the start and after the end.
    pub fn sample_into(&self, t: f32, out: &mut [f32]) {
        out.iter_mut().for_each(|w| *w = 0.0);
        let Some((i0, i1, a)) = crate::frame_pair(t, self.fps, self.duration, self.frames()) else { return };
        for (k, w) in out.iter_mut().enumerate().take(self.weights.ncols()) {
            *w = (1.0 - a) * self.weights[[i0, k]] + a * self.weights[[i1, k]];
        }
    }

    /// A 64-bit fingerprint of the targets and the base (FNV-1a over their bits): two bakes of
    /// one model on one head have the same fingerprint, so their faces can share meshes.
    pub fn targets_fingerprint(&self) -> u64 {
        let bits = self.deltas.iter().chain(self.base.iter()).map(|x| x.to_bits());
        crate::fingerprint(std::iter::once(self.names.len() as u32).chain(bits))
    }

    /// Reads a `.glb` bake; `name` (the file's path) is used in error messages.
    pub fn from_glb(bytes: &[u8], name: &str) -> Result<BakedClip, BakeReadError> {
        let fail = |reason: String| BakeReadError { path: name.to_string(), reason };
        let (json, bin) = split_glb(bytes).map_err(fail)?;
        let root: serde_json::Value = serde_json::from_slice(json).map_err(|e| fail(format!("glTF JSON: {e}")))?;
        let doc = Doc { root: &root, bin };
        doc.read().map_err(fail)
    }
}

/// The JSON and BIN chunks of a `.glb`.
pub(crate) fn split_glb(bytes: &[u8]) -> Result<(&[u8], &[u8]), String> {
    let u32_at = |o: usize| -> Option<u32> { bytes.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])) };
    if bytes.len() < 12 || &bytes[0..4] != b"glTF" {
        return Err("not a glTF binary (.glb) file".into());
    }
    if u32_at(4) != Some(2) {
        return Err(format!("glTF binary version {} (only 2 is read)", u32_at(4).unwrap_or(0)));
    }
    let total = u32_at(8).unwrap_or(0) as usize;
    if total > bytes.len() {
        return Err(format!("truncated: the header says {total} bytes, the file has {}", bytes.len()));
    }
    let mut at = 12;
    let (mut json, mut bin) = (None, None);
    while at + 8 <= total {
        let len = u32_at(at).unwrap_or(0) as usize;
        let kind = u32_at(at + 4).unwrap_or(0);
        let data = bytes.get(at + 8..at + 8 + len).ok_or_else(|| format!("truncated chunk at byte {at}"))?;
        match kind {
            0x4E4F_534A => json = json.or(Some(data)),
            0x004E_4942 => bin = bin.or(Some(data)),
            _ => {}
        }
        at += 8 + len;
    }
    Ok((json.ok_or("no JSON chunk")?, bin.unwrap_or(&[])))
}

struct Doc<'a> {
    root: &'a serde_json::Value,
    bin: &'a [u8],
}

impl Doc<'_> {
    /// Float values of accessor `index` (FLOAT components, tightly packed) and its
    /// component count per element.
    fn floats(&self, index: &serde_json::Value) -> Result<(Vec<f32>, usize), String> {
        let i = index.as_u64().ok_or("an accessor index is not a number")? as usize;
        let acc = self.root["accessors"].get(i).ok_or_else(|| format!("accessor {i} does not exist"))?;
        if acc["componentType"].as_u64() != Some(5126) {
            return Err(format!("accessor {i} is not FLOAT"));
        }
        let width = match acc["type"].as_str() {
            Some("SCALAR") => 1,
            Some("VEC2") => 2,
            Some("VEC3") => 3,
            Some("VEC4") => 4,
            other => return Err(format!("accessor {i} has type {other:?}")),
        };
        let count = acc["count"].as_u64().ok_or_else(|| format!("accessor {i} has no count"))? as usize;
        let len = count.checked_mul(4 * width).ok_or_else(|| format!("accessor {i} is too large"))?;
        if len > self.bin.len().max(1) * 64 {
            return Err(format!("accessor {i} claims {count} elements, far more than the file holds"));
        }
        // dense data, or zeros under a sparse accessor without a buffer view
        let mut values: Vec<f32> = match acc["bufferView"].as_u64() {
            Some(view_index) => {
                let data = self.view_bytes(view_index as usize, acc["byteOffset"].as_u64().unwrap_or(0) as usize, len, 4 * width, i)?;
                data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
            }
            None if acc.get("sparse").is_some() => vec![0.0; count * width],
            None => return Err(format!("accessor {i} has no buffer view")),
        };
        if let Some(sparse) = acc.get("sparse") {
            let n = sparse["count"].as_u64().ok_or_else(|| format!("sparse accessor {i} has no count"))? as usize;
            let idx = &sparse["indices"];
            let size = match idx["componentType"].as_u64() {
                Some(5121) => 1,
                Some(5123) => 2,
                Some(5125) => 4,
                other => return Err(format!("sparse accessor {i} has index type {other:?}")),
            };
            let view = |v: &serde_json::Value, bytes: usize, stride: usize| -> Result<&[u8], String> {
                let vi = v["bufferView"].as_u64().ok_or_else(|| format!("sparse accessor {i} has no buffer view"))? as usize;
                self.view_bytes(vi, v["byteOffset"].as_u64().unwrap_or(0) as usize, bytes, stride, i)
            };
            let ib = view(idx, n * size, size)?;
            let vb = view(&sparse["values"], n * 4 * width, 4 * width)?;
            for k in 0..n {
                let at = match size {
                    1 => ib[k] as usize,
                    2 => u16::from_le_bytes([ib[2 * k], ib[2 * k + 1]]) as usize,
                    _ => u32::from_le_bytes([ib[4 * k], ib[4 * k + 1], ib[4 * k + 2], ib[4 * k + 3]]) as usize,
                };
                if at >= count {
                    return Err(format!("sparse accessor {i} replaces element {at} of {count}"));
                }
                for c in 0..width {
                    let b = &vb[(k * width + c) * 4..(k * width + c) * 4 + 4];
                    values[at * width + c] = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
        }
        if let Some(bad) = values.iter().position(|x| !x.is_finite()) {
            return Err(format!("accessor {i} holds a non-finite value at {bad}"));
        }
        Ok((values, width))
    }

    /// `len` bytes at `offset` into buffer view `view_index` (which must not interleave other
    /// data: a stride, if any, is `stride`), for accessor `acc`.
    fn view_bytes(&self, view_index: usize, offset: usize, len: usize, stride: usize, acc: usize) -> Result<&[u8], String> {
        let view = self.root["bufferViews"].get(view_index).ok_or_else(|| format!("buffer view {view_index} does not exist"))?;
        if view["byteStride"].as_u64().is_some_and(|s| s as usize != stride) {
            return Err(format!("buffer view {view_index} is interleaved"));
        }
        let base = view["byteOffset"].as_u64().unwrap_or(0) as usize;
        let start = base.checked_add(offset).ok_or_else(|| format!("accessor {acc} is too large"))?;
        let end = start.checked_add(len).ok_or_else(|| format!("accessor {acc} is too large"))?;
        let view_end = base + view["byteLength"].as_u64().unwrap_or(0) as usize;
        self.bin
            .get(start..end)
            .filter(|_| end <= view_end)
            .ok_or_else(|| format!("accessor {acc} reaches past its data (bytes {start}..{end} of {})", self.bin.len()))
    }

    fn read(&self) -> Result<BakedClip, String> {
        let voca = &self.root["asset"]["extras"]["voca"];
        if !voca.is_object() {
            return Err("no `asset.extras.voca`: not a voca bake".into());
        }
        let targets = match voca["targets"].as_str() {
            Some("code") => MorphTargets::Code,
            Some("arkit") => MorphTargets::Arkit,
            other => return Err(format!("unknown morph targets {other:?} (expected \"code\" or \"arkit\")")),
        };
        let fps = voca["fps"].as_f64().unwrap_or(crate::FPS as f64) as f32;
        if !(fps.is_finite() && fps > 0.0) {
            return Err(format!("frame rate {fps} is not positive"));
        }
        let floats_of = |v: &serde_json::Value| -> Vec<f32> {
            v.as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).map(|x| x as f32).collect()).unwrap_or_default()
        };
        let mesh = self.root["meshes"].get(0).ok_or("no mesh")?;
        let names: Vec<String> = mesh["extras"]["targetNames"]
            .as_array()
            .ok_or("the mesh has no `extras.targetNames`")?
            .iter()
            .map(|n| n.as_str().map(str::to_string).ok_or("a target name is not a string"))
            .collect::<Result<_, _>>()?;
        let k = names.len();
        if k == 0 {
            return Err("the mesh has no morph targets".into());
        }
        // every primitive holds its part's vertices; `extras.vertices` places them in head order
        // (a primitive without it covers the head's vertices in order)
        let prims = mesh["primitives"].as_array().filter(|p| !p.is_empty()).ok_or("the mesh has no primitives")?;
        let mut parts = Vec::new();
        for (pi, prim) in prims.iter().enumerate() {
            let (pos, width) = self.floats(&prim["attributes"]["POSITION"])?;
            if width != 3 {
                return Err(format!("primitive {pi}: POSITION is not VEC3"));
            }
            let m = pos.len() / 3;
            let verts: Vec<usize> = match prim["extras"]["vertices"].as_array() {
                Some(list) => {
                    list.iter().map(|x| x.as_u64().map(|x| x as usize).ok_or("a vertex index is not a number")).collect::<Result<_, _>>()?
                }
                None => (0..m).collect(),
            };
            if verts.len() != m {
                return Err(format!("primitive {pi} lists {} vertices for {m} positions", verts.len()));
            }
            let prim_targets = prim["targets"].as_array().ok_or_else(|| format!("primitive {pi} has no morph targets"))?;
            if prim_targets.len() != k {
                return Err(format!("primitive {pi}: {} morph targets but {k} target names", prim_targets.len()));
            }
            let mut d = Vec::with_capacity(k);
            for (j, t) in prim_targets.iter().enumerate() {
                let (v, w) = self.floats(&t["POSITION"])?;
                if w != 3 || v.len() != m * 3 {
                    return Err(format!("primitive {pi}, morph target {j} (`{}`): {} values for {m} vertices", names[j], v.len()));
                }
                d.push(v);
            }
            parts.push((verts, pos, d));
        }
        let n = match mesh["extras"]["vertexCount"].as_u64() {
            Some(n) => n as usize,
            None => parts.iter().flat_map(|p| p.0.iter()).max().map_or(0, |&x| x + 1),
        };
        if n == 0 || n > 1 << 24 {
            return Err(format!("{n} vertices"));
        }
        let mut base = vec![0.0f32; n * 3];
        let mut deltas = vec![0.0f32; k * n * 3];
        for (verts, pos, d) in &parts {
            for (local, &v) in verts.iter().enumerate() {
                if v >= n {
                    return Err(format!("vertex index {v} beyond the head's {n}"));
                }
                base[v * 3..v * 3 + 3].copy_from_slice(&pos[local * 3..local * 3 + 3]);
                for (j, dj) in d.iter().enumerate() {
                    deltas[(j * n + v) * 3..(j * n + v) * 3 + 3].copy_from_slice(&dj[local * 3..local * 3 + 3]);
                }
            }
        }
        let anim = self.root["animations"]
            .as_array()
            .and_then(|a| a.iter().find(|a| a["name"].as_str() == Some(ANIMATION_NAME)))
            .ok_or_else(|| format!("no `{ANIMATION_NAME}` animation"))?;
        let sampler = anim["samplers"].get(0).ok_or("the animation has no sampler")?;
        let (times, _) = self.floats(&sampler["input"])?;
        let (weights, _) = self.floats(&sampler["output"])?;
        let frames = times.len();
        if frames == 0 || weights.len() != frames * k {
            return Err(format!("the animation has {} weights for {frames} keys of {k} targets", weights.len()));
        }
        let duration = voca["duration"].as_f64().map(|d| d as f32).unwrap_or((frames - 1) as f32 / fps);
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(format!("duration {duration} is not valid"));
        }
        Ok(BakedClip {
            targets,
            names,
            base: Array2::from_shape_vec((n, 3), base).map_err(|e| e.to_string())?,
            deltas: Array3::from_shape_vec((k, n, 3), deltas).map_err(|e| e.to_string())?,
            weights: Array2::from_shape_vec((frames, k), weights).map_err(|e| e.to_string())?,
            fps,
            duration,
            style_weights: floats_of(&voca["style_weights"]),
            shape: floats_of(&voca["shape"]),
            head: voca["head"].as_str().unwrap_or_default().to_string(),
            decoder: None,
            styles: None,
            accents: accents_of(&voca["accents"])?,
        })
    }
}

/// The accents a bake's metadata lists (none where it lists none).
pub(crate) fn accents_of(v: &serde_json::Value) -> Result<Vec<Accent>, String> {
    if v.is_null() {
        return Ok(Vec::new());
    }
    let accents: Vec<Accent> = serde_json::from_value(v.clone()).map_err(|e| format!("accents: {e}"))?;
    check_accents(&accents)?;
    Ok(accents)
}

/// Whether every accent of a bake holds numbers.
pub(crate) fn check_accents(accents: &[Accent]) -> Result<(), String> {
    match accents.iter().find(|a| ![a.time, a.strength, a.excursion].iter().all(|x| x.is_finite())) {
        Some(a) => Err(format!("accents: {a:?} holds a value that is not a number")),
        None => Ok(()),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::anim::CodeClip;
    use crate::export::BakeSettings;
    use crate::export::glb::{GlbOptions, clip_glb, morph_clip};
    use crate::head::synthetic::toy_head;
    use crate::net::{SplitMix, StyleMix};

    fn toy_bake(targets: MorphTargets) -> (Vec<u8>, crate::export::glb::MorphClip, CodeClip) {
        let head = toy_head();
        let model = toy_model(&head);
        let mut rng = SplitMix(5);
        let codes = ndarray::Array3::from_shape_fn((30, crate::NUM_STYLES, crate::CODE_DIM), |_| rng.uniform());
        let clip = CodeClip::new(codes, 30.0 / 60.0);
        let settings = BakeSettings { style: StyleMix::one_hot(3).unwrap(), ..Default::default() };
        let opts = GlbOptions { targets, ..Default::default() };
        let bytes = clip_glb(&clip, &model, &head, &settings, &opts).unwrap();
        (bytes, morph_clip(&clip, &model, &head, &settings, targets).unwrap(), clip)
    }

    /// An untrained model of the toy head, with its ARKit output.
    fn toy_model(head: &crate::head::HeadModel) -> crate::net::VocaModel {
        let meta = crate::net::ModelMeta {
            encoder: crate::features::LogMel::NAME.into(),
            feature_dim: 80,
            feature_fps: 50.0,
            vertex_count: head.vertex_count(),
            styles: (0..8).map(|i| format!("style{i}")).collect(),
            arkit_names: crate::head::synthetic::TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(),
            has_jaw: false,
            head: "toy".into(),
            description: "untrained".into(),
            window_ahead: crate::net::CENTRED_AHEAD,
            widths: crate::net::VOCA_WIDTHS,
        };
        let onnx = crate::net::VocaWeights::random(meta, 7).to_onnx(crate::net::onnx::Precision::F32).unwrap();
        crate::net::VocaModel::from_bytes(&onnx, "toy.onnx").unwrap()
    }

    #[test]
    fn a_code_bake_reads_back_exactly() {
        let (bytes, morph, clip) = toy_bake(MorphTargets::Code);
        let b = BakedClip::from_glb(&bytes, "toy.glb").unwrap();
        assert_eq!(b.targets, MorphTargets::Code);
        assert_eq!(b.names, morph.names);
        assert_eq!(b.base, morph.base);
        assert_eq!(b.deltas, morph.deltas);
        assert_eq!(b.weights, morph.weights);
        assert_eq!((b.frames(), b.fps, b.duration), (30, 60.0, clip.duration));
        assert_eq!(b.style_weights[3], 1.0);
        // sampling agrees with the code clip's own interpolation
        let style = StyleMix::one_hot(3).unwrap();
        let mut w = vec![0.0; b.names.len()];
        for t in [0.0, 0.1234, 0.3, 0.49] {
            b.sample_into(t, &mut w);
            let expected = clip.sample(t, &style);
            let err = w.iter().zip(expected.iter()).map(|(a, e)| (a - e).abs()).fold(0.0, f32::max);
            assert!(err < 1e-5, "at {t}: {err}");
        }
        b.sample_into(0.6, &mut w);
        assert!(w.iter().all(|x| *x == 0.0), "neutral after the end");
        assert_eq!(b.targets_fingerprint(), BakedClip::from_glb(&bytes, "again").unwrap().targets_fingerprint());
    }

    /// Two accents within half a second.
    pub(crate) fn toy_accents() -> Vec<Accent> {
        let accent = |time: f32, strength: f32, excursion: f32| Accent { time, strength, excursion, loudness_db: 6.0, prominence_db: 9.0 };
        vec![accent(0.1, 0.9, 3.5), accent(0.35, 0.5, -1.0)]
    }

    #[test]
    fn a_bake_carries_its_lines_accents_and_makes_their_motion() {
        let (bytes, _, clip) = toy_bake(MorphTargets::Code);
        let b = BakedClip::from_glb(&bytes, "toy.glb").unwrap();
        assert!(b.accents.is_empty() && b.prosody().is_none(), "a clip without prosody has none");
        let duration = clip.duration;
        let clip = clip.with_prosody(Prosody::from_accents(toy_accents(), duration, &ProsodyConfig::default()));
        let head = crate::head::synthetic::toy_head();
        let model = toy_model(&head);
        for targets in [MorphTargets::Code, MorphTargets::Arkit] {
            let opts = GlbOptions { targets, ..Default::default() };
            let bytes = clip_glb(&clip, &model, &head, &BakeSettings::default(), &opts).unwrap();
            let b = BakedClip::from_glb(&bytes, "toy.glb").unwrap();
            assert_eq!(b.accents, toy_accents(), "{targets:?}");
            let p = b.prosody().unwrap();
            assert_eq!(p.poses, clip.prosody.as_ref().unwrap().poses, "{targets:?}: the bake's motion is the line's");
            assert!(p.at(0.1).nod > 0.0 && p.at(0.1).brow > 0.0);
        }
        // an accent that is not a number is refused with the reason
        assert!(
            accents_of(&serde_json::json!([{ "time": 1.0, "strength": "x", "excursion": 0.0, "loudness_db": 0.0, "prominence_db": 0.0 }]))
                .is_err()
        );
        assert!(check_accents(&[Accent { time: f32::INFINITY, ..toy_accents()[0] }]).unwrap_err().contains("not a number"));
    }

    #[test]
    fn an_arkit_bake_reads_back_with_its_names() {
        let (bytes, morph, _) = toy_bake(MorphTargets::Arkit);
        let b = BakedClip::from_glb(&bytes, "toy.glb").unwrap();
        assert_eq!(b.targets, MorphTargets::Arkit);
        assert_eq!(b.names, morph.names);
        assert_eq!(b.weights, morph.weights);
    }

    #[test]
    fn broken_files_give_errors_that_say_why() {
        let (bytes, _, _) = toy_bake(MorphTargets::Code);
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (Vec::new(), "not a glTF binary"),
            (b"hello world, not a glb".to_vec(), "not a glTF binary"),
            (bytes[..bytes.len() / 2].to_vec(), "truncated"),
            (bytes[..40].to_vec(), "truncated"),
        ];
        for (data, why) in cases {
            let e = BakedClip::from_glb(&data, "bad.glb").unwrap_err().to_string();
            assert!(e.starts_with("bad.glb: ") && e.contains(why), "{e}");
        }
        // a glTF file that is not a bake
        let mut other = bytes.clone();
        let at = other.windows(6).position(|w| w == b"\"voca\"").unwrap();
        other[at + 1..at + 5].copy_from_slice(b"xxxx");
        let e = BakedClip::from_glb(&other, "other.glb").unwrap_err().to_string();
        assert!(e.contains("not a voca bake"), "{e}");
    }
}
