//! Hot reload of faces: a model, head or bake that changed drops the shared meshes made from it
//! and takes down the faces that used them, so [`super::build::build_faces`] builds them again;
//! a neutral face is rebuilt once its head has a baked line that fits. A model or head that is
//! removed drops its shared meshes.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;

use super::components::{FaceBuilt, FaceSource, TalkingHead};
use super::mesh::{SharedFaces, baked_decoder};
use super::pose::FaceJoints;
use crate::assets::{BakedClip, HeadAsset, VocaAssets, VocaModelAsset};
use crate::line::{BakedLine, changed_and_removed, modified};

/// Takes down a head's face (its meshes and joints) so that it is built again.
fn unbuild_face(commands: &mut Commands, entity: Entity, built: &FaceBuilt, joints: Option<&FaceJoints>) {
    for &part in &built.parts {
        commands.entity(part).try_despawn();
    }
    if let Some(j) = joints {
        commands.entity(j.entities[0]).try_despawn(); // the other joints are below it
    }
    commands.entity(entity).remove::<(FaceBuilt, FaceJoints, MorphWeights)>();
}

/// Drops the shared faces of assets that changed and takes down the faces that used them.
pub(crate) fn reload_faces(
    mut commands: Commands,
    mut model_events: MessageReader<AssetEvent<VocaModelAsset>>,
    mut head_events: MessageReader<AssetEvent<HeadAsset>>,
    mut baked_events: MessageReader<AssetEvent<BakedClip>>,
    mut shared: ResMut<SharedFaces>,
    assets: VocaAssets,
    heads: Query<(Entity, &TalkingHead, Option<&BakedLine>, &FaceBuilt, Option<&FaceJoints>)>,
) {
    let (models, models_gone) = changed_and_removed(&mut model_events);
    let (head_ids, heads_gone) = changed_and_removed(&mut head_events);
    let bakes: Vec<AssetId<BakedClip>> = baked_events.read().filter_map(modified).collect();
    // the shared meshes of a removed model or head go too (the faces built from them keep
    // theirs until they are despawned); those of bakes are keyed by their targets, which the
    // bakes of one model on one head share
    for m in models.iter().chain(&models_gone) {
        shared.0.retain(|(source, _), _| *source != FaceSource::Model(*m));
    }
    for h in head_ids.iter().chain(&heads_gone) {
        shared.0.retain(|(_, head), _| head != h);
    }
    for (entity, th, baked, built, joints) in &heads {
        let model_changed = th.model.as_ref().is_some_and(|m| models.contains(&m.id()));
        let bake_changed = baked.is_some_and(|b| bakes.contains(&b.0.id()));
        let head_changed = head_ids.contains(&th.head.id());
        let rebuild = match built.source {
            Some(FaceSource::Model(_)) => model_changed || head_changed,
            Some(FaceSource::Baked(_)) => bake_changed || head_changed,
            // a neutral face waits for a baked line that fits
            Some(FaceSource::Neutral) => {
                head_changed
                    || match (baked.and_then(|b| assets.baked.get(&b.0)), assets.heads.get(&th.head)) {
                        (Some(bake), Some(head)) => baked_decoder(&bake.clip, &head.0).is_some(),
                        _ => false,
                    }
            }
            None => model_changed || head_changed || bake_changed,
        };
        if rebuild {
            unbuild_face(&mut commands, entity, built, joints);
        }
    }
}
