//! ARKit characters: glTF characters whose morph targets carry ARKit-52 names, driven by name.
//!
//! ```text
//!  ArkitFace ──► describe_arkit_faces ──► Speaker (read by the line systems)
//!      │
//!      └─► bind_arkit (once the scene's meshes and the model or bake are in)
//!             └─► ArkitBinding: per MorphWeights entity below, target → ARKit output
//!  FaceCode ──► write_arkit ──► the character's MorphWeights (model's ARKit head, or the baked weights)
//! ```

mod face;
mod mapping;

use bevy::prelude::*;

pub(crate) use face::descendants;
pub use face::{ArkitBinding, ArkitFace};
pub use mapping::ArkitMapping;

use crate::line::LineSystems;
use crate::schedule::VocaSystems;

/// ARKit characters: their mapping files, binding and weights.
pub(crate) fn plugin(app: &mut App) {
    app.init_asset::<ArkitMapping>()
        .init_asset_loader::<mapping::ArkitMappingLoader>()
        .add_systems(PostUpdate, face::describe_arkit_faces.in_set(VocaSystems::Lines).before(LineSystems))
        .add_systems(PostUpdate, (face::reload_bindings, face::bind_arkit, face::write_arkit).chain().in_set(VocaSystems::Write));
}

#[cfg(test)]
mod tests;
