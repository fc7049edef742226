//! Characters that are neither the model's head nor an ARKit rig: viseme rigs ([`VisemeFace`]),
//! 2D sprite mouths ([`SpriteMouth`]) and jaw bones ([`JawBone`]); head pose and gaze on any
//! such character's own joints ([`CharacterJoints`]).
//!
//! Each frame the face's code is read as mouth measures and mapped to visemes by the core's
//! [`voca::visemes`] (a documented mapping, no extra network): Rhubarb's shape, the 15 OVR
//! viseme weights and the VRM mouth weights land in the entity's [`MouthState`], and the
//! component's writer puts them on the character.
//!
//! ```text
//!  VisemeFace / SpriteMouth ──► describe_mouths ──► Speaker (the line systems run the model)
//!  FaceCode ──► read_mouths (decoder rows of the lip landmarks + ARKit output) ──► MouthState
//!  MouthState ──► bind_visemes, write_visemes ──► the character's MorphWeights (blended)
//!             ──► write_sprites ──► SpriteMouth::index (and the Sprite's atlas index, feature `sprite`)
//!             ──► bind_jaws, write_jaws ──► the jaw joint's Transform
//!  HeadPose + CharacterJoints ──► bind_joints, pose_joints ──► the rig's named head, neck and eye joints
//! ```

mod jaw;
mod joints;
mod sprite;
mod state;
mod viseme;

use bevy::prelude::*;

pub use jaw::JawBone;
pub use joints::CharacterJoints;
pub(crate) use joints::pose_joints;
pub use sprite::SpriteMouth;
pub use state::MouthState;
pub(crate) use state::{MouthSource, read_mouths};
pub use viseme::{VisemeBinding, VisemeFace, VisemeSet};

use crate::line::LineSystems;
use crate::schedule::VocaSystems;

/// Characters beyond the default head and ARKit rigs.
pub(crate) fn plugin(app: &mut App) {
    app.add_systems(
        PostUpdate,
        (viseme::describe_viseme_faces, sprite::describe_sprite_mouths).in_set(VocaSystems::Lines).before(LineSystems),
    )
    .add_systems(
        PostUpdate,
        (
            state::read_mouths,
            (viseme::reload_bindings, viseme::bind_visemes, viseme::write_visemes).chain(),
            sprite::write_sprites,
            (jaw::bind_jaws, jaw::write_jaws).chain(),
            (joints::bind_joints, joints::pose_joints).chain(),
        )
            .chain()
            .in_set(VocaSystems::Write),
    );
}

#[cfg(test)]
mod tests;
