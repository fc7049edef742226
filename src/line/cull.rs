//! Faces no camera sees cost nothing per frame: [`Unseen`] marks them, and sampling and every
//! face kind's mesh, morph, sprite and joint writes skip them. Lines go on (clocks advance,
//! started and finished events fire, inference and streams run), so a face that comes back into
//! view shows the frame its clock is at.
//!
//! A face is unseen when the world has a camera, the face or one of its descendants carries a
//! [`ViewVisibility`] (its meshes and sprites do), and none of those was in any view in the last
//! frame Bevy checked (visibility is computed after bevy_voca's systems, so a face coming into
//! view is written the frame after). A world without cameras (a server, a headless test) culls
//! nothing.

use bevy::prelude::*;

use super::components::FaceCode;

/// Marks a face that no camera saw in the last frame (set by the plugin each frame; see the
/// module documentation). Sampling and writes skip such faces.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[reflect(Component)]
pub struct Unseen;

/// Sets or clears [`Unseen`] on every face.
pub(crate) fn mark_unseen(
    mut commands: Commands,
    cameras: Query<(), With<Camera>>,
    faces: Query<(Entity, Has<Unseen>), With<FaceCode>>,
    children: Query<&Children>,
    views: Query<&ViewVisibility>,
) {
    let any_camera = !cameras.is_empty();
    for (face, marked) in &faces {
        let unseen = any_camera && {
            let mut has_view = false;
            let mut visible = false;
            for e in std::iter::once(face).chain(children.iter_descendants(face)) {
                if let Ok(v) = views.get(e) {
                    has_view = true;
                    if v.get() {
                        visible = true;
                        break;
                    }
                }
            }
            has_view && !visible
        };
        match (unseen, marked) {
            (true, false) => {
                commands.entity(face).insert(Unseen);
            }
            (false, true) => {
                commands.entity(face).remove::<Unseen>();
            }
            _ => {}
        }
    }
}
