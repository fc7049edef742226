//! A face's meshes: one per part of the head (skin, eyes, teeth…), skinned to the five joints,
//! with the code columns, the decoder bias, identity shapes, blinks and the brow raise as morph
//! targets, and
//! materials from the head file. Shared by every head of the same face source and head asset.

use std::collections::HashMap;

use bevy::asset::RenderAssetUsages;
use bevy::mesh::morph::MorphAttributes;
use bevy::mesh::skinning::SkinnedMeshInverseBindposes;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;

use super::components::FaceSource;
use crate::assets::HeadAsset;

/// The meshes of one (face source, head) pair, shared by all its talking heads.
pub(crate) struct SharedFace {
    pub(crate) parts: Vec<(String, Handle<Mesh>, Handle<StandardMaterial>)>,
    pub(crate) inverse: Handle<SkinnedMeshInverseBindposes>,
}

/// Face meshes shared per (face source, head); entries are dropped when either asset changes.
#[derive(Resource, Default)]
pub(crate) struct SharedFaces(pub(crate) HashMap<(FaceSource, AssetId<HeadAsset>), SharedFace>);

impl SharedFaces {
    /// Number of shared faces.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }
}

/// The code columns and bias a face is built from.
pub(crate) enum Decoder<'a> {
    Model(&'a voca::net::LinearLayer),
    Baked { bake: &'a voca::baked::BakedClip, bias: ndarray::Array2<f32> },
    Neutral,
}

impl Decoder<'_> {
    fn column(&self, t: usize, v: usize) -> Vec3 {
        match self {
            Decoder::Model(dec) => {
                let c = |k: usize| dec.weight[(v * 3 + k) * voca::CODE_DIM + t];
                Vec3::new(c(0), c(1), c(2))
            }
            Decoder::Baked { bake, .. } => Vec3::new(bake.deltas[[t, v, 0]], bake.deltas[[t, v, 1]], bake.deltas[[t, v, 2]]),
            Decoder::Neutral => Vec3::ZERO,
        }
    }

    fn bias(&self, v: usize) -> Vec3 {
        match self {
            Decoder::Model(dec) => Vec3::new(dec.bias[v * 3], dec.bias[v * 3 + 1], dec.bias[v * 3 + 2]),
            Decoder::Baked { bias, .. } => Vec3::new(bias[[v, 0]], bias[[v, 1]], bias[[v, 2]]),
            Decoder::Neutral => Vec3::ZERO,
        }
    }
}

/// The decoder of a bake's code targets on `head`: the columns as they are, the bias as the
/// bake's base less the head shaped as the bake was. `None` when the bake does not fit the head
/// (the line's state says why).
pub(crate) fn baked_decoder<'a>(bake: &'a voca::baked::BakedClip, head: &voca::head::HeadModel) -> Option<Decoder<'a>> {
    if bake.targets != voca::export::MorphTargets::Code || bake.deltas.dim().0 != voca::CODE_DIM {
        return None;
    }
    if bake.vertex_count() != head.vertex_count() {
        return None;
    }
    let shaped = if bake.shape.iter().any(|c| *c != 0.0) { head.shaped(&bake.shape, &[]).ok()? } else { head.template.clone() };
    Some(Decoder::Baked { bake, bias: &bake.base - &shaped })
}

/// The name of the brow-raise morph target.
pub(crate) const BROW_RAISE: &str = "voca_brow_raise";

/// The ARKit shapes summed into the brow-raise target.
const BROW_SHAPES: [&str; 3] = ["browInnerUp", "browOuterUpLeft", "browOuterUpRight"];

/// The morph targets of a face, in order: 50 code columns, the bias, identity shapes, blinks,
/// the brow raise.
pub(crate) struct TargetLayout {
    /// Targets per mesh.
    pub(crate) targets: usize,
    /// Identity shapes that fit in Bevy's morph-target budget.
    pub(crate) identity: usize,
    /// Index of the left-eye blink target, if the head has its ARKit eyelid shapes.
    pub(crate) blink: Option<usize>,
    /// The head's expression shapes used for blinks (left, right).
    blink_shapes: Vec<usize>,
    /// Index of the brow-raise target, if the head has any of its ARKit brow shapes.
    pub(crate) brow: Option<usize>,
    /// The head's expression shapes summed into the brow raise.
    brow_shapes: Vec<usize>,
    /// Index of the first emotion target, if the model has emotions the head's shapes can show.
    pub(crate) emotion: Option<usize>,
    /// Each emotion target's face: the head's expression shapes and their weights.
    emotion_faces: Vec<Vec<(usize, f32)>>,
}

impl TargetLayout {
    /// The layout for `head` and the model's emotions, within Bevy's texture limit per mesh and
    /// its 256 weights.
    pub(crate) fn of(head: &voca::head::HeadModel, emotions: Option<&voca::emotion::EmotionLayer>) -> Self {
        let n = head.vertex_count();
        let largest_part = head.parts.iter().map(|p| p.face_count * 3).max().unwrap_or(n).min(n);
        let budget = (2048 * 2048) / (MorphAttributes::COMPONENT_COUNT * largest_part.max(1));
        // blinks come from the head's own ARKit eyelid shapes, when it has them
        let blink_shapes: Vec<usize> = ["eyeBlinkLeft", "eyeBlinkRight"].iter().filter_map(|n| head.expression.index(n)).collect();
        let blink_shapes = if blink_shapes.len() == 2 { blink_shapes } else { Vec::new() };
        // the brow raise: the head's ARKit brow-raising shapes, summed
        let brow_shapes: Vec<usize> = BROW_SHAPES.iter().filter_map(|n| head.expression.index(n)).collect();
        let brows = usize::from(!brow_shapes.is_empty());
        // one target per emotion: the face it holds on the head's own shapes
        let emotion_faces: Vec<Vec<(usize, f32)>> = emotions
            .map(|layer| {
                voca::emotion::EmotionKind::ALL[1..]
                    .iter()
                    .map(|&kind| {
                        layer.face_of(kind).into_iter().filter_map(|(name, w)| head.expression.index(name).map(|k| (k, w))).collect()
                    })
                    .collect()
            })
            .filter(|faces: &Vec<Vec<(usize, f32)>>| faces.iter().any(|f| !f.is_empty()))
            .unwrap_or_default();
        // identity takes what the texture budget (platforms without storage buffers) leaves after
        // the code, bias and blinks, as before there were brow and emotion targets; those come
        // on top (storage buffers, which every supported platform has, hold any count to 256)
        let core = voca::CODE_DIM + 1 + blink_shapes.len();
        let fixed = core + brows + emotion_faces.len();
        let identity = head.shape.len().min(budget.saturating_sub(core)).min(bevy::mesh::morph::MAX_MORPH_WEIGHTS - fixed);
        let targets = fixed + identity;
        let blink = (!blink_shapes.is_empty()).then_some(voca::CODE_DIM + 1 + identity);
        let brow = (brows > 0).then_some(voca::CODE_DIM + 1 + identity + blink_shapes.len());
        let emotion = (!emotion_faces.is_empty()).then_some(voca::CODE_DIM + 1 + identity + blink_shapes.len() + brows);
        TargetLayout { targets, identity, blink, blink_shapes, brow, brow_shapes, emotion, emotion_faces }
    }
}

/// The asset stores a face's meshes go into.
pub(crate) struct FaceStores<'a> {
    pub(crate) meshes: &'a mut Assets<Mesh>,
    pub(crate) materials: &'a mut Assets<StandardMaterial>,
    pub(crate) images: Option<&'a mut Assets<Image>>,
    pub(crate) bindposes: &'a mut Assets<SkinnedMeshInverseBindposes>,
}

/// Builds the meshes, materials and bind poses of a face on `head` from `decoder`.
pub(crate) fn build_shared_face(
    head: &voca::head::HeadModel,
    decoder: &Decoder,
    layout: &TargetLayout,
    rest: &[Vec3; voca::head::NUM_JOINTS],
    stores: &mut FaceStores,
) -> SharedFace {
    let identity = layout.identity;
    let delta = |t: usize, v: usize| -> Vec3 {
        let row = |b: &voca::head::Basis, k: usize| Vec3::new(b.data[[k, v, 0]], b.data[[k, v, 1]], b.data[[k, v, 2]]);
        if t < voca::CODE_DIM {
            decoder.column(t, v)
        } else if t == voca::CODE_DIM {
            decoder.bias(v)
        } else if t < voca::CODE_DIM + 1 + identity {
            row(&head.shape, t - voca::CODE_DIM - 1)
        } else if Some(t) == layout.brow {
            layout.brow_shapes.iter().map(|&k| row(&head.expression, k)).sum()
        } else if let Some(e) = layout.emotion.filter(|e| t >= *e) {
            layout.emotion_faces[t - e].iter().map(|&(k, w)| row(&head.expression, k) * w).sum()
        } else {
            row(&head.expression, layout.blink_shapes[t - voca::CODE_DIM - 1 - identity])
        }
    };
    let inverse =
        stores.bindposes.add(SkinnedMeshInverseBindposes::from(rest.iter().map(|j| Mat4::from_translation(-*j)).collect::<Vec<_>>()));
    // the four largest joint weights per vertex, renormalised: the same rule as the .glb export
    let (top_joints, top_weights) = voca::export::top4_weights(&head.weights);
    let skin_of = |v: usize| -> ([u16; 4], [f32; 4]) {
        (std::array::from_fn(|i| top_joints[v * 4 + i] as u16), std::array::from_fn(|i| top_weights[v * 4 + i]))
    };
    let parts: Vec<(String, std::ops::Range<usize>)> = if head.parts.is_empty() {
        vec![("skin".into(), 0..head.faces.len())]
    } else {
        head.parts.iter().map(|p| (p.name.clone(), p.first_face..p.first_face + p.face_count)).collect()
    };
    let normals = voca::export::vertex_normals(head, &head.template);
    let mut built = Vec::new();
    let mut decoded = HashMap::new();
    for (name, faces) in parts {
        let mut local = HashMap::new();
        let mut order = Vec::new();
        let mut indices = Vec::new();
        for f in &head.faces[faces] {
            for &v in f {
                let next = order.len() as u32;
                let i = *local.entry(v).or_insert_with(|| {
                    order.push(v as usize);
                    next
                });
                indices.push(i);
            }
        }
        let positions: Vec<[f32; 3]> =
            order.iter().map(|&v| [head.template[[v, 0]], head.template[[v, 1]], head.template[[v, 2]]]).collect();
        let mut mesh = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::default())
            .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
            .with_inserted_indices(Indices::U32(indices));
        if let Some(uv) = &head.uvs {
            let uvs: Vec<[f32; 2]> = order.iter().map(|&v| [uv[[v, 0]], uv[[v, 1]]]).collect();
            mesh.insert_attribute(Mesh::ATTRIBUTE_UV_0, uvs);
        }
        // the core's area-weighted normals, merged across UV seams (outward for the head's
        // counter-clockwise faces), so seams do not show
        let nrm: Vec<[f32; 3]> = order.iter().map(|&v| [normals[v * 3], normals[v * 3 + 1], normals[v * 3 + 2]]).collect();
        mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, nrm);
        let (idx, wt): (Vec<[u16; 4]>, Vec<[f32; 4]>) = order.iter().map(|&v| skin_of(v)).unzip();
        mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_INDEX, bevy::mesh::VertexAttributeValues::Uint16x4(idx));
        mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, wt);
        let mut attrs = Vec::with_capacity(layout.targets * order.len());
        for t in 0..layout.targets {
            attrs.extend(order.iter().map(|&v| MorphAttributes::new(delta(t, v), Vec3::ZERO, Vec3::ZERO)));
        }
        mesh.set_morph_targets(attrs);
        let mut names: Vec<String> = (0..voca::CODE_DIM).map(|i| format!("voca_code_{i:02}")).collect();
        names.push("voca_bias".into());
        names.extend(head.shape.names.iter().take(identity).cloned());
        names.extend(layout.blink_shapes.iter().map(|&k| head.expression.names[k].clone()));
        if layout.brow.is_some() {
            names.push(BROW_RAISE.into());
        }
        if layout.emotion.is_some() {
            names.extend(voca::emotion::EmotionKind::ALL[1..].iter().map(|e| format!("voca_emotion_{e}")));
        }
        mesh.set_morph_target_names(names);
        let material = stores.materials.add(part_material(head, &name, stores.images.as_deref_mut(), &mut decoded));
        built.push((name, stores.meshes.add(mesh), material));
    }
    SharedFace { parts: built, inverse }
}

/// A part's material from the head: its colour, roughness and texture (decoded once per head and
/// texture name; a texture that does not decode is left off with a warning).
fn part_material(
    head: &voca::head::HeadModel,
    part: &str,
    images: Option<&mut Assets<Image>>,
    decoded: &mut HashMap<String, Option<Handle<Image>>>,
) -> StandardMaterial {
    let m = head.material(part);
    let [r, g, b, a] = m.base_color;
    let texture = match (&m.texture, head.texture(&m), images) {
        (Some(name), Some(png), Some(images)) => decoded
            .entry(name.clone())
            .or_insert_with(|| {
                match Image::from_buffer(
                    png,
                    bevy::image::ImageType::Extension("png"),
                    bevy::image::CompressedImageFormats::NONE,
                    true,
                    bevy::image::ImageSampler::Default,
                    RenderAssetUsages::default(),
                ) {
                    Ok(image) => Some(images.add(image)),
                    Err(e) => {
                        warn!("head `{}`: texture `{name}` does not decode ({e}); part `{part}` is drawn untextured", head.name);
                        None
                    }
                }
            })
            .clone(),
        _ => None,
    };
    StandardMaterial {
        base_color: Color::linear_rgba(r, g, b, a),
        base_color_texture: texture,
        perceptual_roughness: m.roughness,
        metallic: m.metallic,
        // strand cards (lashes, brows): cut out by their texture's alpha, seen from both sides
        alpha_mode: m.alpha_cutoff.map_or(AlphaMode::Opaque, AlphaMode::Mask),
        double_sided: m.double_sided,
        cull_mode: if m.double_sided { None } else { Some(bevy::render::render_resource::Face::Back) },
        ..Default::default()
    }
}
