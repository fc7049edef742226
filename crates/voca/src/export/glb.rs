//! glTF 2.0 binary (`.glb`) export of a baked clip.
//!
//! The file holds one mesh, the head, with one primitive per head part (skin, eyes, teeth …),
//! each with its own material named after the part. Each primitive holds the vertices of its
//! part, in the head file's vertex order; its `extras.vertices` lists their head vertex indices
//! (and `mesh.extras.vertexCount` the head's vertex count), so primitive vertex `j` is head
//! vertex `vertices[j]`. (Primitives over one shared attribute set would be smaller to write,
//! but engines such as Bevy copy the whole set, with every morph target, into each primitive.)
//!
//! - `POSITION`: the template shaped by the bake's identity coefficients, in zero pose. In
//!   [`MorphTargets::Code`] mode the decoder's bias (the offsets of the zero code) is added,
//!   so that `POSITION + Σ w_k · target_k` is exactly the baked frame.
//! - `NORMAL` (area-weighted, shared across UV seams), `TEXCOORD_0` when the head has UVs.
//! - Morph targets (position deltas only) named in `mesh.extras.targetNames`, the
//!   convention Bevy and Blender read: the model's 50 decoder columns `voca_code_00` …
//!   `voca_code_49`, or the head's ARKit-named expression shapes ([`MorphTargets`]).
//! - An animation `speech` with one `weights` channel: one key per 60 fps frame; and, for a clip
//!   with prosody, an animation `prosody` with one `rotation` channel on the neck joint (its
//!   rest rotation, then the line's nod, turn and tilt of each frame), apart so that a player
//!   can leave the neck to its own animation.
//! - A skin over the five joints `global → neck → {jaw, eye_L, eye_R}` (nodes named after
//!   [`JOINT_NAMES`]), with `JOINTS_0`/`WEIGHTS_0` from the head's skinning weights (the 4
//!   largest of 5, renormalised), so an engine can turn the head and the eyes. The joints
//!   rest where the bake's pose puts them; a rest pose leaves the skin an identity, and the
//!   morph animation alone moves the face (engines apply morph targets before skinning, in
//!   the order of [`HeadModel::vertices`]).
//!
//! `asset.extras.voca` describes the bake (targets, frames, styles, head, model) and lists the
//! line's stressed syllables as `accents` ([`crate::prosody::Accent`]; absent for a clip without
//! any), from which a player makes its head nods and brow raises
//! ([`crate::baked::BakedClip::prosody`]).
//!
//! The mesh node is a root node without a transform (as the glTF spec asks of skinned
//! meshes), named after the head; the joint hierarchy is the other root of the scene.

use glam::{Mat4, Quat, Vec3};
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use ndarray::{Array2, Array3, ArrayView2, Axis};

use super::{BakeSettings, ExportError, check_topology};
use crate::anim::CodeClip;
use crate::head::{HeadModel, JOINT_NAMES, JOINT_PARENTS, NUM_JOINTS, pose_feature};
use crate::net::VocaModel;

/// Name of the animation a `.glb` bake carries.
pub const ANIMATION_NAME: &str = "speech";
/// Name of the animation of the line's nods on the neck joint, in a bake that carries accents.
pub const PROSODY_ANIMATION_NAME: &str = "prosody";
/// The neck joint ([`JOINT_NAMES`]).
const NECK: usize = 1;

/// Which morph targets a `.glb` carries, and what weights animate them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MorphTargets {
    /// The model's 50 decoder columns (`voca_code_00` …), weighted by the mixed code of each
    /// frame: exactly the baked motion.
    #[default]
    Code,
    /// The head's expression shapes under their ARKit names, weighted by the model's ARKit
    /// output per frame: for retargeting to characters rigged with ARKit blendshapes. The
    /// motion is the model's ARKit approximation, not the decoder's offsets.
    Arkit,
}

impl MorphTargets {
    /// `code` or `arkit`.
    pub fn name(self) -> &'static str {
        match self {
            MorphTargets::Code => "code",
            MorphTargets::Arkit => "arkit",
        }
    }
}

/// How the weights change between two frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Interpolation {
    /// Linear between frames (right for 60 fps samples of smooth motion).
    #[default]
    Linear,
    /// Held until the next frame.
    Step,
}

/// Options of a `.glb` bake.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GlbOptions {
    /// Which morph targets to write.
    pub targets: MorphTargets,
    /// Interpolation of the weights channel.
    pub interpolation: Interpolation,
}

/// The animated geometry of a bake before it is written: base positions in zero pose,
/// morph target deltas and their weights per frame.
#[derive(Clone, Debug)]
pub struct MorphClip {
    /// Target names, one per target.
    pub names: Vec<String>,
    /// Base positions `[N, 3]` (zero pose).
    pub base: Array2<f32>,
    /// Position deltas `[K, N, 3]`.
    pub deltas: Array3<f32>,
    /// Weights `[T, K]`, one row per frame.
    pub weights: Array2<f32>,
    /// Frames per second.
    pub fps: f32,
}

impl MorphClip {
    /// Zero-pose vertices `[N, 3]` of frame `t`: `base + Σ_k w_tk · delta_k`.
    pub fn frame_vertices(&self, t: usize) -> Array2<f32> {
        let mut v = self.base.clone();
        for (k, &w) in self.weights.row(t).iter().enumerate() {
            if w != 0.0 {
                v.scaled_add(w, &self.deltas.index_axis(Axis(0), k));
            }
        }
        v
    }
}

/// The morph targets and weights of a bake, in the head's vertex order.
pub fn morph_clip(
    clip: &CodeClip,
    model: &VocaModel,
    head: &HeadModel,
    settings: &BakeSettings,
    targets: MorphTargets,
) -> Result<MorphClip, ExportError> {
    check_topology(model, head)?;
    let n = head.vertex_count();
    let mut base = head.shaped(&settings.shape, &[])?;
    let mixed = settings.codes(clip, model)?;
    let (names, deltas, weights) = match targets {
        MorphTargets::Code => {
            let dec = model.decoder();
            let k = dec.in_features;
            // decoder weight is [N·3, K] row-major: column k holds the deltas of target k
            let deltas = Array3::from_shape_fn((k, n, 3), |(j, i, c)| dec.weight[(i * 3 + c) * k + j]);
            let bias = ArrayView2::from_shape((n, 3), &dec.bias).map_err(|e| ExportError::Gltf(format!("decoder bias: {e}")))?;
            base += &bias;
            // the face the emotion holds is the same in every frame: it belongs to the base
            let face = settings.emotion_face(model, &head.expression.names)?;
            for (k, &f) in face.iter().enumerate() {
                if f != 0.0 {
                    base.scaled_add(f, &head.expression.data.index_axis(Axis(0), k));
                }
            }
            ((0..k).map(|j| format!("voca_code_{j:02}")).collect(), deltas, mixed)
        }
        MorphTargets::Arkit => {
            let model_names = &model.meta().arkit_names;
            if model_names.is_empty() {
                return Err(ExportError::NoExpressions("the model has no ARKit expression output".into()));
            }
            if head.expression.is_empty() {
                return Err(ExportError::NoExpressions(format!("head `{}` has no expression shapes", head.name)));
            }
            let source: Vec<Option<usize>> = head.expression.names.iter().map(|h| model_names.iter().position(|m| m == h)).collect();
            if source.iter().all(Option::is_none) {
                return Err(ExportError::NoExpressions(format!(
                    "none of the model's {} ARKit names is an expression shape of head `{}`",
                    model_names.len(),
                    head.name
                )));
            }
            let face = settings.emotion_face(model, model_names)?;
            let with_face = settings.emotion_layer(model)?.is_some();
            let mut weights = Array2::zeros((clip.frames(), source.len()));
            for (t, code) in mixed.outer_iter().enumerate() {
                let w = model.decode_arkit(code.as_standard_layout().view());
                for (j, s) in source.iter().enumerate() {
                    if let Some(s) = s {
                        weights[[t, j]] = if with_face { (w[*s] + face[*s]).clamp(0.0, 1.0) } else { w[*s] };
                    }
                }
            }
            (head.expression.names.clone(), head.expression.data.clone(), weights)
        }
    };
    // the pose is the same for every frame: its correctives belong to the base
    if let Some(p) = &head.pose_correctives {
        for (i, &f) in pose_feature(&settings.pose).iter().enumerate() {
            if f != 0.0 {
                base.scaled_add(f, &p.index_axis(Axis(0), i));
            }
        }
    }
    Ok(MorphClip { names, base, deltas, weights, fps: clip.fps })
}

/// `.glb` bytes of a baked clip: the head, its morph targets, the `speech` animation and the
/// skin (see the module documentation).
pub fn clip_glb(
    clip: &CodeClip,
    model: &VocaModel,
    head: &HeadModel,
    settings: &BakeSettings,
    options: &GlbOptions,
) -> Result<Vec<u8>, ExportError> {
    let morph = morph_clip(clip, model, head, settings, options.targets)?;
    let meta = model.meta();
    let mut extras = serde_json::json!({
        "voca": {
            "targets": options.targets.name(),
            "fps": clip.fps,
            "frames": clip.frames(),
            "duration": clip.duration,
            "encoder": meta.encoder,
            "styles": meta.styles,
            "style_weights": settings.style.weights(),
            "shape": settings.shape,
            "head": head.name,
            "head_source": head.source,
            "head_license": head.license,
            "model": meta.description,
        }
    });
    let prosody = clip.prosody.as_ref().filter(|p| !p.accents.is_empty());
    if let Some(p) = prosody {
        extras["voca"]["accents"] = serde_json::json!(p.accents);
    }
    // the nods as the neck's rotation, frame by frame (a head that does not nod has none)
    let nods: Option<Vec<Quat>> = prosody.map(|p| {
        (0..morph.weights.nrows())
            .map(|i| {
                let q = p.at(i as f32 / morph.fps);
                Quat::from_euler(glam::EulerRot::YXZ, q.yaw, q.nod, q.roll)
            })
            .collect()
    });
    build_glb(head, &morph, settings, options.interpolation, Some(extras), true, nods.as_deref())
}

/// Writes a [`MorphClip`] of `head` as `.glb` bytes, the joints placed by `settings.pose` on
/// the head shaped by `settings.shape`; `extras` goes to `asset.extras`.
pub fn write_glb(
    head: &HeadModel,
    morph: &MorphClip,
    settings: &BakeSettings,
    interpolation: Interpolation,
    extras: Option<serde_json::Value>,
) -> Result<Vec<u8>, ExportError> {
    build_glb(head, morph, settings, interpolation, extras, true, None)
}

/// The head itself as `.glb` bytes, for engines and tools: the template in zero pose, the skin
/// over the five joints, the materials (the skin texture embedded), and as morph targets (in
/// this order, under their names) the expression shapes and the identity components, all
/// weights zero and no animation. The vertex order is the head file's.
pub fn head_glb(head: &HeadModel) -> Result<Vec<u8>, ExportError> {
    let n = head.vertex_count();
    let names: Vec<String> = head.expression.names.iter().chain(&head.shape.names).cloned().collect();
    let k = names.len();
    let mut deltas = Array3::<f32>::zeros((k, n, 3));
    for (j, d) in head.expression.data.outer_iter().chain(head.shape.data.outer_iter()).enumerate() {
        deltas.index_axis_mut(Axis(0), j).assign(&d);
    }
    let morph = MorphClip { names, base: head.template.clone(), deltas, weights: Array2::zeros((1, k)), fps: 60.0 };
    let extras = serde_json::json!({
        "voca": {
            "head": head.name,
            "expression_names": head.expression.names,
            "shape_names": head.shape.names,
            "landmarks": head.landmarks,
            "head_source": head.source,
            "head_license": head.license,
        }
    });
    build_glb(head, &morph, &BakeSettings::default(), Interpolation::Linear, Some(extras), false, None)
}

/// The `.glb` of `morph` on `head`; with `animate`, its `speech` animation, and with `nods` (the
/// head motion of each frame, after the neck's rest rotation) its `prosody` animation too.
fn build_glb(
    head: &HeadModel,
    morph: &MorphClip,
    settings: &BakeSettings,
    interpolation: Interpolation,
    extras: Option<serde_json::Value>,
    animate: bool,
    nods: Option<&[Quat]>,
) -> Result<Vec<u8>, ExportError> {
    let n = head.vertex_count();
    let (frames, k) = morph.weights.dim();
    if n == 0 || head.faces.is_empty() {
        return Err(ExportError::Gltf(format!("head `{}` has no geometry", head.name)));
    }
    if frames == 0 {
        return Err(ExportError::EmptyClip);
    }
    if morph.base.dim() != (n, 3) || morph.deltas.dim() != (k, n, 3) || morph.names.len() != k {
        return Err(ExportError::Gltf(format!(
            "morph data does not fit the head: base {:?}, deltas {:?}, {} names, {k} weights per frame, {n} vertices",
            morph.base.dim(),
            morph.deltas.dim(),
            morph.names.len()
        )));
    }
    if !(morph.fps.is_finite() && morph.fps > 0.0) {
        return Err(ExportError::Gltf(format!("frame rate {} is not positive", morph.fps)));
    }
    for (what, ok) in [
        ("base positions", morph.base.iter().all(|x| x.is_finite())),
        ("morph target deltas", morph.deltas.iter().all(|x| x.is_finite())),
        ("morph target weights", morph.weights.iter().all(|x| x.is_finite())),
    ] {
        if !ok {
            return Err(ExportError::Gltf(format!("{what} are not all finite")));
        }
    }
    if head.faces.iter().flatten().any(|&i| i as usize >= n) {
        return Err(ExportError::Gltf(format!("head `{}` has faces beyond its {n} vertices", head.name)));
    }

    let mut doc = Doc::default();
    let vertex = Some(json::buffer::Target::ArrayBuffer);

    // per-vertex data in head order; each primitive carries the rows of its own vertices
    let base = morph.base.as_standard_layout();
    let base = base.as_slice().expect("standard layout");
    let normals = vertex_normals(head, &morph.base);
    let uvs = head.uvs.as_ref().filter(|uv| uv.dim() == (n, 2)).map(|uv| uv.as_standard_layout().to_owned());
    let (joint_idx, joint_w) = top4_weights(&head.weights);
    let deltas: Vec<ndarray::ArrayView2<f32>> = morph.deltas.outer_iter().collect();

    // one primitive and material per part, over the part's own vertices (in head order)
    let parts: Vec<(String, std::ops::Range<usize>)> = if head.parts.is_empty() {
        vec![("skin".to_string(), 0..head.faces.len())]
    } else {
        head.parts.iter().map(|p| (p.name.clone(), p.first_face..p.first_face + p.face_count)).collect()
    };
    let mut primitives = Vec::new();
    let mut images = Vec::new();
    for (name, range) in parts {
        let faces = head.faces.get(range.clone()).ok_or_else(|| {
            ExportError::Gltf(format!("part `{name}` covers faces {range:?} of {} in head `{}`", head.faces.len(), head.name))
        })?;
        if faces.is_empty() {
            continue;
        }
        let mut verts: Vec<u32> = faces.iter().flatten().copied().collect();
        verts.sort_unstable();
        verts.dedup();
        let mut local = vec![u32::MAX; n];
        for (k, &v) in verts.iter().enumerate() {
            local[v as usize] = k as u32;
        }
        let m = verts.len();
        let gather = |data: &[f32], width: usize| gather_rows(&verts, data, width);
        let position = doc.vec3(&format!("{name} POSITION"), &gather(base, 3), vertex, true);
        let normal = doc.vec3(&format!("{name} NORMAL"), &gather(&normals, 3), vertex, false);
        let mut attributes = std::collections::BTreeMap::new();
        attributes.insert(Valid(json::mesh::Semantic::Positions), position);
        attributes.insert(Valid(json::mesh::Semantic::Normals), normal);
        if let Some(uv) = &uvs {
            let v = doc.view(f32_bytes(&gather(uv.as_slice().expect("standard layout"), 2)), vertex);
            let acc = doc.accessor(
                v,
                m,
                json::accessor::ComponentType::F32,
                json::accessor::Type::Vec2,
                None,
                None,
                &format!("{name} TEXCOORD_0"),
            );
            attributes.insert(Valid(json::mesh::Semantic::TexCoords(0)), acc);
        }
        let v = doc.view(gather_rows(&verts, &joint_idx, 4), vertex);
        let joints0 =
            doc.accessor(v, m, json::accessor::ComponentType::U8, json::accessor::Type::Vec4, None, None, &format!("{name} JOINTS_0"));
        let v = doc.view(f32_bytes(&gather(&joint_w, 4)), vertex);
        let weights0 =
            doc.accessor(v, m, json::accessor::ComponentType::F32, json::accessor::Type::Vec4, None, None, &format!("{name} WEIGHTS_0"));
        attributes.insert(Valid(json::mesh::Semantic::Joints(0)), joints0);
        attributes.insert(Valid(json::mesh::Semantic::Weights(0)), weights0);
        let targets: Vec<json::mesh::MorphTarget> = deltas
            .iter()
            .zip(&morph.names)
            .map(|(d, target)| {
                let d = d.as_standard_layout();
                let positions = doc.morph_vec3(&format!("{name} {target}"), &gather(d.as_slice().expect("standard layout"), 3));
                json::mesh::MorphTarget { positions: Some(positions), normals: None, tangents: None }
            })
            .collect();

        let flat: Vec<u32> = faces.iter().flatten().map(|&i| local[i as usize]).collect();
        let (bytes, ct) = if m <= u16::MAX as usize + 1 {
            (flat.iter().flat_map(|&i| (i as u16).to_le_bytes()).collect(), json::accessor::ComponentType::U16)
        } else {
            (flat.iter().flat_map(|&i| i.to_le_bytes()).collect(), json::accessor::ComponentType::U32)
        };
        let v = doc.view(bytes, Some(json::buffer::Target::ElementArrayBuffer));
        let indices = doc.accessor(v, flat.len(), ct, json::accessor::Type::Scalar, None, None, &format!("{name} indices"));
        let look = material(&mut doc, head, &name, &mut images);
        let material = doc.root.push(look);
        primitives.push(json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Some(raw(serde_json::json!({ "vertices": verts }).to_string())?),
            indices: Some(indices),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: if targets.is_empty() { None } else { Some(targets) },
        });
    }

    let target_names = serde_json::json!({ "targetNames": morph.names, "vertexCount": n }).to_string();
    let mesh_name = if head.name.is_empty() { "head".to_string() } else { head.name.clone() };
    let mesh = doc.root.push(json::Mesh {
        extensions: None,
        extras: if k > 0 { Some(raw(target_names)?) } else { None },
        name: Some(mesh_name.clone()),
        primitives,
        weights: if k > 0 { Some(vec![0.0; k]) } else { None },
    });

    // skeleton: joints at their rest positions on the shaped head, posed by the bake's pose
    let shaped = head.shaped(&settings.shape, &[])?;
    let joints = head.joint_positions(&shaped);
    let pose = settings.pose;
    let joint_nodes: Vec<json::Index<json::Node>> = (0..NUM_JOINTS)
        .map(|j| {
            let translation = match JOINT_PARENTS[j] {
                None => joints[j] + pose.translation,
                Some(p) => joints[j] - joints[p],
            };
            let rotation = pose.rotations[j].normalize();
            doc.root.push(json::Node {
                name: Some(JOINT_NAMES[j].to_string()),
                translation: (translation != Vec3::ZERO).then(|| translation.to_array()),
                rotation: (!rotation.abs_diff_eq(Quat::IDENTITY, 1e-7)).then(|| json::scene::UnitQuaternion(rotation.to_array())),
                ..Default::default()
            })
        })
        .collect();
    for (j, &node) in joint_nodes.iter().enumerate() {
        let children: Vec<_> = (0..NUM_JOINTS).filter(|&c| JOINT_PARENTS[c] == Some(j)).map(|c| joint_nodes[c]).collect();
        if !children.is_empty() {
            doc.root.nodes[node.value()].children = Some(children);
        }
    }
    let ibm: Vec<f32> = joints.iter().flat_map(|&j| Mat4::from_translation(-j).to_cols_array()).collect();
    let v = doc.view(f32_bytes(&ibm), None);
    let ibm =
        doc.accessor(v, NUM_JOINTS, json::accessor::ComponentType::F32, json::accessor::Type::Mat4, None, None, "inverse bind matrices");
    let root_joint = joint_nodes[JOINT_PARENTS.iter().position(Option::is_none).unwrap_or(0)];
    let skin = doc.root.push(json::Skin {
        extensions: None,
        extras: None,
        inverse_bind_matrices: Some(ibm),
        joints: joint_nodes.clone(),
        name: Some("head_skeleton".into()),
        skeleton: Some(root_joint),
    });
    let head_node = doc.root.push(json::Node { name: Some(mesh_name), mesh: Some(mesh), skin: Some(skin), ..Default::default() });

    // the speech animation
    let times: Vec<f32> = (0..frames).map(|t| t as f32 / morph.fps).collect();
    let mut input = None;
    let mut times_accessor = |doc: &mut Doc| {
        *input.get_or_insert_with(|| {
            let v = doc.view(f32_bytes(&times), None);
            doc.accessor(
                v,
                frames,
                json::accessor::ComponentType::F32,
                json::accessor::Type::Scalar,
                Some(serde_json::json!([times[0]])),
                Some(serde_json::json!([times[frames - 1]])),
                "speech times",
            )
        })
    };
    if animate && k > 0 {
        let input = times_accessor(&mut doc);
        let w = morph.weights.as_standard_layout();
        let v = doc.view(f32_bytes(w.as_slice().expect("standard layout")), None);
        let output =
            doc.accessor(v, frames * k, json::accessor::ComponentType::F32, json::accessor::Type::Scalar, None, None, "speech weights");
        let how = match interpolation {
            Interpolation::Linear => json::animation::Interpolation::Linear,
            Interpolation::Step => json::animation::Interpolation::Step,
        };
        let channel = (head_node, json::animation::Property::MorphTargetWeights);
        push_animation(&mut doc, ANIMATION_NAME, channel, input, output, how);
    }
    // the prosody animation: the neck's rotation, its rest rotation then the nod of each frame
    if let Some(nods) = nods.filter(|n| animate && n.len() == frames) {
        let input = times_accessor(&mut doc);
        let rest = pose.rotations[NECK].normalize();
        let rotations: Vec<f32> = nods.iter().flat_map(|q| (rest * *q).normalize().to_array()).collect();
        let v = doc.view(f32_bytes(&rotations), None);
        let output =
            doc.accessor(v, frames, json::accessor::ComponentType::F32, json::accessor::Type::Vec4, None, None, "prosody rotations");
        let channel = (joint_nodes[NECK], json::animation::Property::Rotation);
        push_animation(&mut doc, PROSODY_ANIMATION_NAME, channel, input, output, json::animation::Interpolation::Linear);
    }

    let scene =
        doc.root.push(json::Scene { extensions: None, extras: None, name: Some(head.name.clone()), nodes: vec![head_node, root_joint] });
    doc.root.scene = Some(scene);
    doc.root.asset = json::Asset {
        generator: Some(concat!("bevy_voca ", env!("CARGO_PKG_VERSION")).into()),
        extras: extras.map(|e| raw(e.to_string())).transpose()?,
        ..Default::default()
    };
    doc.finish()
}

/// Adds an animation `name` of one channel: `property` of `node`, keyed at `input` to `output`.
fn push_animation(
    doc: &mut Doc,
    name: &str,
    (node, property): (json::Index<json::Node>, json::animation::Property),
    input: json::Index<json::Accessor>,
    output: json::Index<json::Accessor>,
    interpolation: json::animation::Interpolation,
) {
    doc.root.push(json::Animation {
        extensions: None,
        extras: None,
        channels: vec![json::animation::Channel {
            sampler: json::Index::new(0),
            target: json::animation::Target { extensions: None, extras: None, node, path: Valid(property) },
            extensions: None,
            extras: None,
        }],
        name: Some(name.into()),
        samplers: vec![json::animation::Sampler { extensions: None, extras: None, input, interpolation: Valid(interpolation), output }],
    });
}

fn raw(text: String) -> Result<Box<json::extras::RawValue>, ExportError> {
    json::extras::RawValue::from_string(text).map_err(|e| ExportError::Json(e.to_string()))
}

/// The glTF material of a part: the head's [`crate::head::Material`], with its texture embedded
/// as a PNG image (one image and texture per texture name, shared by the parts that use it).
fn material(doc: &mut Doc, head: &HeadModel, part: &str, images: &mut Vec<(String, json::Index<json::Texture>)>) -> json::Material {
    let m = head.material(part);
    let texture = head.texture(&m).map(|png| {
        let name = m.texture.clone().expect("a texture has a name");
        if let Some((_, t)) = images.iter().find(|(n, _)| *n == name) {
            return *t;
        }
        let view = doc.view(png.to_vec(), None);
        let image = doc.root.push(json::Image {
            buffer_view: Some(view),
            mime_type: Some(json::image::MimeType("image/png".into())),
            name: Some(name.clone()),
            uri: None,
            extensions: None,
            extras: None,
        });
        let sampler = doc.root.push(json::texture::Sampler {
            mag_filter: Some(Valid(json::texture::MagFilter::Linear)),
            min_filter: Some(Valid(json::texture::MinFilter::LinearMipmapLinear)),
            ..Default::default()
        });
        let t = doc.root.push(json::Texture {
            name: Some(name.clone()),
            sampler: Some(sampler),
            source: image,
            extensions: None,
            extras: None,
        });
        images.push((name, t));
        t
    });
    json::Material {
        name: Some(part.to_string()),
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor(m.base_color),
            base_color_texture: texture.map(|index| json::texture::Info { index, tex_coord: 0, extensions: None, extras: None }),
            metallic_factor: json::material::StrengthFactor(m.metallic),
            roughness_factor: json::material::StrengthFactor(m.roughness),
            ..Default::default()
        },
        alpha_mode: Valid(if m.alpha_cutoff.is_some() { json::material::AlphaMode::Mask } else { json::material::AlphaMode::Opaque }),
        alpha_cutoff: m.alpha_cutoff.map(json::material::AlphaCutoff),
        double_sided: m.double_sided,
        ..Default::default()
    }
}

/// The rows (of `width` values) of `data` for the vertices `verts`, in that order.
fn gather_rows<T: Copy>(verts: &[u32], data: &[T], width: usize) -> Vec<T> {
    verts.iter().flat_map(|&v| data[v as usize * width..(v as usize + 1) * width].iter().copied()).collect()
}

/// Per-component smallest and largest values of packed VEC3 data.
fn bounds3(values: &[f32]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in values.chunks_exact(3) {
        for c in 0..3 {
            lo[c] = lo[c].min(v[c]);
            hi[c] = hi[c].max(v[c]);
        }
    }
    (lo, hi)
}

/// Area-weighted vertex normals `[N·3]` of the head at `positions` (outward for
/// counter-clockwise faces), summed over the copies of a vertex split at UV seams so that
/// shading does not break along them.
pub fn vertex_normals(head: &HeadModel, positions: &Array2<f32>) -> Vec<f32> {
    let n = head.vertex_count();
    let original = head.original_vertex_count();
    let root = |i: usize| if i >= original { head.seam_source.get(i - original).map_or(i, |&s| s as usize) } else { i };
    let p = |i: u32| Vec3::new(positions[[i as usize, 0]], positions[[i as usize, 1]], positions[[i as usize, 2]]);
    let mut acc = vec![glam::DVec3::ZERO; n];
    for f in &head.faces {
        let face = (p(f[1]) - p(f[0])).cross(p(f[2]) - p(f[0])).as_dvec3();
        for &i in f {
            acc[root(i as usize)] += face;
        }
    }
    (0..n)
        .flat_map(|i| {
            let v = acc[root(i)];
            let len = v.length();
            let v = if len > 1e-20 { (v / len).as_vec3() } else { Vec3::Z };
            v.to_array()
        })
        .collect()
}

/// `JOINTS_0` (u8 × 4) and `WEIGHTS_0` (f32 × 4): the four largest skinning weights of each
/// vertex, renormalised; unused slots are joint 0 with weight 0.
pub fn top4_weights(weights: &Array2<f32>) -> (Vec<u8>, Vec<f32>) {
    let mut idx = Vec::with_capacity(weights.nrows() * 4);
    let mut out = Vec::with_capacity(weights.nrows() * 4);
    for row in weights.outer_iter() {
        let mut order: Vec<usize> = (0..row.len()).collect();
        order.sort_by(|&a, &b| row[b].total_cmp(&row[a]).then(a.cmp(&b)));
        let top: Vec<(usize, f64)> = order.into_iter().take(4).map(|j| (j, row[j].max(0.0) as f64)).filter(|&(_, w)| w > 0.0).collect();
        let sum: f64 = top.iter().map(|(_, w)| w).sum();
        let mut slot = [(0u8, 0f32); 4];
        if sum > 0.0 {
            for (s, &(j, w)) in slot.iter_mut().zip(&top) {
                *s = (j as u8, (w / sum) as f32);
            }
            // the first (largest) weight absorbs the f32 rounding so that the sum is 1
            let rest: f32 = slot[1..].iter().map(|s| s.1).sum();
            slot[0].1 = 1.0 - rest;
        } else {
            slot[0] = (0, 1.0);
        }
        for (j, w) in slot {
            idx.push(j);
            out.push(w);
        }
    }
    (idx, out)
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The document being built and its binary buffer.
#[derive(Default)]
struct Doc {
    root: json::Root,
    bin: Vec<u8>,
}

impl Doc {
    /// Appends a buffer view at a 4-byte aligned offset.
    fn view(&mut self, bytes: Vec<u8>, target: Option<json::buffer::Target>) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(&bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: None,
        })
    }

    fn accessor(
        &mut self,
        view: json::Index<json::buffer::View>,
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        min: Option<serde_json::Value>,
        max: Option<serde_json::Value>,
        name: &str,
    ) -> json::Index<json::Accessor> {
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Valid(type_),
            min,
            max,
            name: Some(name.to_string()),
            normalized: false,
            sparse: None,
        })
    }

    /// A float VEC3 accessor, with its bounds when `bounds` (required for positions and
    /// position deltas).
    fn vec3(&mut self, name: &str, values: &[f32], target: Option<json::buffer::Target>, bounds: bool) -> json::Index<json::Accessor> {
        let count = values.len() / 3;
        let (min, max) = if bounds {
            let (lo, hi) = bounds3(values);
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        } else {
            (None, None)
        };
        let v = self.view(f32_bytes(values), target);
        self.accessor(v, count, json::accessor::ComponentType::F32, json::accessor::Type::Vec3, min, max, name)
    }

    /// A morph target's position deltas: a sparse accessor (indices and values of the vertices
    /// it moves, over zeros) when that is smaller than the dense one, as it is for expression
    /// shapes that move part of the face.
    fn morph_vec3(&mut self, name: &str, values: &[f32]) -> json::Index<json::Accessor> {
        let count = values.len() / 3;
        let moved: Vec<u32> =
            values.chunks_exact(3).enumerate().filter(|(_, v)| v.iter().any(|&x| x != 0.0)).map(|(i, _)| i as u32).collect();
        let index_size = if count <= u16::MAX as usize + 1 { 2 } else { 4 };
        if moved.len() * (12 + index_size) >= count * 12 {
            return self.vec3(name, values, Some(json::buffer::Target::ArrayBuffer), true);
        }
        // a shape that moves nothing still needs one sparse entry (a zero)
        let moved = if moved.is_empty() { vec![0] } else { moved };
        let (lo, hi) = bounds3(values);
        let (index_bytes, index_type) = if index_size == 2 {
            (moved.iter().flat_map(|&i| (i as u16).to_le_bytes()).collect::<Vec<u8>>(), json::accessor::ComponentType::U16)
        } else {
            (moved.iter().flat_map(|&i| i.to_le_bytes()).collect(), json::accessor::ComponentType::U32)
        };
        let indices = self.view(index_bytes, None);
        let picked: Vec<f32> = moved.iter().flat_map(|&i| values[i as usize * 3..i as usize * 3 + 3].iter().copied()).collect();
        let vals = self.view(f32_bytes(&picked), None);
        self.root.push(json::Accessor {
            buffer_view: None,
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Valid(json::accessor::GenericComponentType(json::accessor::ComponentType::F32)),
            extensions: None,
            extras: None,
            type_: Valid(json::accessor::Type::Vec3),
            min: Some(serde_json::json!(lo)),
            max: Some(serde_json::json!(hi)),
            name: Some(name.to_string()),
            normalized: false,
            sparse: Some(json::accessor::sparse::Sparse {
                count: USize64(moved.len() as u64),
                indices: json::accessor::sparse::Indices {
                    buffer_view: indices,
                    byte_offset: USize64(0),
                    component_type: Valid(json::accessor::IndexComponentType(index_type)),
                    extensions: None,
                    extras: Default::default(),
                },
                values: json::accessor::sparse::Values {
                    buffer_view: vals,
                    byte_offset: USize64(0),
                    extensions: None,
                    extras: Default::default(),
                },
                extensions: None,
                extras: Default::default(),
            }),
        })
    }

    /// The GLB container: header, JSON chunk (space padded), BIN chunk (zero padded).
    fn finish(mut self) -> Result<Vec<u8>, ExportError> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.push(json::Buffer { byte_length: USize64(self.bin.len() as u64), name: None, uri: None, extensions: None, extras: None });
        let mut text = self.root.to_vec().map_err(|e| ExportError::Json(e.to_string()))?;
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let total = 12 + 8 + text.len() + 8 + self.bin.len();
        let total32 = u32::try_from(total).map_err(|_| ExportError::Gltf(format!("{total} bytes is over the 4 GiB a .glb can hold")))?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total32.to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        Ok(out)
    }
}
