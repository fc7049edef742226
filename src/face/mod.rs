//! Faces in the model's topology: a [`TalkingHead`]'s meshes built from its head file and
//! model (or baked line), its morph weights, its pose and gaze, and idle life.
//!
//! ```text
//!  TalkingHead ──► describe_heads ──► Speaker (read by the line systems)
//!       │
//!       └─► build_faces ──► part meshes (shared per model × head) + 5 joints + MorphWeights
//!  FaceCode + FaceShape + IdleState ──► write_weights ──► MorphWeights
//!  HeadPose + IdleState ──────────────► apply_pose ─────► joint Transforms
//! ```

mod build;
mod components;
mod idle;
mod mesh;
mod pose;
mod reload;
mod weights;

use bevy::prelude::*;

#[cfg(test)]
pub(crate) use components::FaceSource;
pub use components::{FaceBuilt, FaceShape, TalkingHead};
pub(crate) use idle::IdleState;
pub use idle::{IdleLife, ProsodyLife};
pub(crate) use mesh::SharedFaces;
#[cfg(test)]
pub(crate) use mesh::{Decoder, baked_decoder};
pub use pose::{FaceJoints, HeadPose, MAX_GAZE_RADIANS};

use crate::line::LineSystems;
use crate::schedule::VocaSystems;

/// Talking heads: their description for the line systems, idle life, meshes, weights and pose.
pub(crate) fn plugin(app: &mut App) {
    app.init_resource::<SharedFaces>()
        .add_systems(PostUpdate, weights::describe_heads.in_set(VocaSystems::Lines).before(LineSystems))
        .add_systems(PostUpdate, idle::idle_life.in_set(VocaSystems::Sample).after(crate::line::sample_faces))
        .add_systems(
            PostUpdate,
            (reload::reload_faces, build::build_faces, weights::write_weights, pose::apply_pose).chain().in_set(VocaSystems::Write),
        );
}

#[cfg(test)]
mod tests;
