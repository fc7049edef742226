//! VRM 1.0 avatars (feature `vrm`): `.vrm` files load through Bevy's glTF loader, their
//! `VRMC_vrm` extension as a [`VrmAsset`] beside the scenes, and a [`VrmFace`] drives the
//! avatar's expressions from the line.
//!
//! ```text
//!  avatar.vrm ──► VrmLoader (Bevy's GltfLoader + voca::vrm) ──► Gltf (avatar.vrm#Scene0 …)
//!                                                           └─► VrmAsset (avatar.vrm#VRMC_vrm)
//!  VrmFace ──► describe_vrm_faces ──► Speaker, MouthSource (the line systems run the model)
//!  VrmAsset + the spawned scene ──► bind_vrm_faces ──► VrmBinding (node entities), CharacterJoints
//!  MouthState + FaceCode + IdleState + HeadPose + VrmFace::expressions
//!     ──► write_vrm_faces (voca::vrm's override rules) ──► the avatar's MorphWeights
//! ```
//!
//! No maintained Bevy crate reads VRM 1.0 on Bevy 0.19 (bevy_vrm 0.4 reads VRM 0.x only), so
//! the extension is read here, by the engine-agnostic [`voca::vrm`].

mod face;
mod loader;

use bevy::prelude::*;

pub use face::{VrmBinding, VrmFace};
pub use loader::{VRM_LABEL, VrmAsset, VrmLoadError};

use crate::line::LineSystems;
use crate::schedule::VocaSystems;

/// VRM avatars: their asset, their description for the line systems, binding and writing.
pub(crate) fn plugin(app: &mut App) {
    app.init_asset::<VrmAsset>()
        .add_systems(PostUpdate, face::describe_vrm_faces.in_set(VocaSystems::Lines).before(LineSystems))
        .add_systems(
            PostUpdate,
            (face::bind_vrm_faces, face::write_vrm_faces)
                .chain()
                .in_set(VocaSystems::Write)
                .after(crate::mouth::read_mouths)
                .before(crate::mouth::pose_joints),
        );
}

/// Registers the `.vrm` loader once Bevy's glTF plugin is finished (it must be added before
/// [`crate::VocaPlugin`], as `DefaultPlugins` is).
pub(crate) fn finish(app: &mut App) {
    loader::register(app);
}

#[cfg(test)]
mod tests;
