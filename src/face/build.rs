//! Building faces: once a head's model (or baked line) and head have loaded, its meshes (shared
//! per face source and head) are spawned under it with its own joints and [`MorphWeights`].

use bevy::mesh::morph::{MeshMorphWeights, MorphWeights};
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;

use super::components::{FaceBuilt, FaceSource, TalkingHead};
use super::mesh::{Decoder, FaceStores, SharedFaces, TargetLayout, baked_decoder, build_shared_face};
use super::pose::FaceJoints;
use crate::assets::VocaAssets;
use crate::error::{AssetRole, SpeechError};
use crate::line::{BakedLine, report};

/// The asset stores a face's meshes go into; absent in an app without a renderer.
#[derive(bevy::ecs::system::SystemParam)]
pub(crate) struct MeshStores<'w> {
    meshes: Option<ResMut<'w, Assets<Mesh>>>,
    materials: Option<ResMut<'w, Assets<StandardMaterial>>>,
    images: Option<ResMut<'w, Assets<Image>>>,
    bindposes: Option<ResMut<'w, Assets<SkinnedMeshInverseBindposes>>>,
}

/// Builds the face meshes of heads whose model (or baked line) and head have loaded; refuses
/// a model or bake whose output does not fit the head.
pub(crate) fn build_faces(
    mut commands: Commands,
    assets: VocaAssets,
    mut stores: MeshStores,
    heads: Query<(Entity, &TalkingHead, Option<&BakedLine>), Without<FaceBuilt>>,
    mut shared: ResMut<SharedFaces>,
) {
    for (entity, th, baked) in &heads {
        let no_face = |commands: &mut Commands, error: SpeechError| {
            commands.entity(entity).insert(FaceBuilt::default());
            report(commands, entity, error);
        };
        if let Some(e) = assets.not_loaded(AssetRole::Head, &th.head) {
            no_face(&mut commands, e);
            continue;
        }
        // a model that failed, and no bake to build the face from
        if baked.is_none()
            && let Some(e) = th.model.as_ref().and_then(|m| assets.not_loaded(AssetRole::Model, m))
        {
            no_face(&mut commands, e);
            continue;
        }
        let model = th.model.as_ref().filter(|m| !assets.failed(*m));
        let Some(head) = assets.heads.get(&th.head) else { continue };
        let head = &head.0;
        let mut emotions = None;
        let (decoder, source) = if let Some(handle) = model {
            let Some(model) = assets.models.get(handle) else { continue };
            let model = &model.0;
            if let Err(e) = voca::export::check_topology(model, head) {
                no_face(&mut commands, e.into());
                continue;
            }
            emotions = model.emotions().map(|e| e.as_ref());
            (Decoder::Model(model.decoder()), FaceSource::Model(handle.id()))
        } else {
            // no model: the face comes from the baked line (its line state reports a bad bake)
            let Some(baked) = baked else { continue };
            if assets.failed(&baked.0) || baked.0.id() == AssetId::default() {
                (Decoder::Neutral, FaceSource::Neutral)
            } else {
                let Some(bake) = assets.baked.get(&baked.0) else { continue };
                match baked_decoder(&bake.clip, head) {
                    Some(d) => (d, FaceSource::Baked(bake.fingerprint)),
                    None => (Decoder::Neutral, FaceSource::Neutral),
                }
            }
        };
        let layout = TargetLayout::of(head, emotions);
        let built = |parts: Vec<Entity>| FaceBuilt {
            targets: layout.targets,
            identity: layout.identity,
            blink: layout.blink,
            brow: layout.brow,
            emotion: layout.emotion,
            source: Some(source),
            parts,
        };
        let (Some(meshes), Some(materials), Some(bindposes)) =
            (stores.meshes.as_deref_mut(), stores.materials.as_deref_mut(), stores.bindposes.as_deref_mut())
        else {
            // no renderer (a headless app): weights are still computed
            let weights = MorphWeights::new(vec![0.0; layout.targets], None).expect("at most 256 targets");
            commands.entity(entity).insert((built(Vec::new()), weights));
            continue;
        };
        // the 5 joints as entities under the head, at their rest positions
        let rest = head.joint_positions(&head.template);
        let mut joints = [Entity::PLACEHOLDER; voca::head::NUM_JOINTS];
        for k in 0..voca::head::NUM_JOINTS {
            let (parent, local) = match voca::head::JOINT_PARENTS[k] {
                None => (entity, rest[k]),
                Some(p) => (joints[p], rest[k] - rest[p]),
            };
            joints[k] = commands.spawn((Name::new(voca::head::JOINT_NAMES[k]), Transform::from_translation(local), ChildOf(parent))).id();
        }
        // meshes, materials and bind poses are shared by every head of the same model and head
        // asset; each head has its own joints and weights
        let face = shared.0.entry((source, th.head.id())).or_insert_with(|| {
            let mut to = FaceStores { meshes, materials, images: stores.images.as_deref_mut(), bindposes };
            build_shared_face(head, &decoder, &layout, &rest, &mut to)
        });
        let first_mesh = face.parts.first().map(|p| p.1.clone());
        let children: Vec<Entity> = face
            .parts
            .iter()
            .map(|(name, mesh, material)| {
                commands
                    .spawn((
                        Name::new(format!("face:{name}")),
                        Mesh3d(mesh.clone()),
                        MeshMaterial3d(material.clone()),
                        MeshMorphWeights::Reference(entity),
                        SkinnedMesh { inverse_bindposes: face.inverse.clone(), joints: joints.to_vec() },
                    ))
                    .id()
            })
            .collect();
        let weights = MorphWeights::new(vec![0.0; layout.targets], first_mesh).expect("at most 256 targets");
        commands.entity(entity).add_children(&children).insert((built(children), FaceJoints { entities: joints, rest }, weights));
    }
}
