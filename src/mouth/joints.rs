//! Head pose and gaze on a foreign character's own joints, found by name.

use bevy::prelude::*;

use crate::face::{HeadPose, IdleState, MAX_GAZE_RADIANS};

/// The joints of a character that is not in the model's topology (an [`crate::ArkitFace`], a
/// [`crate::VisemeFace`], a [`crate::SpriteMouth`] rig), by their `Name`: [`HeadPose`] on the
/// same entity turns them as it turns a [`crate::TalkingHead`]'s joints. `global`, `neck` and
/// `jaw` take the pose's rotations on top of their rest rotations; the eyes turn toward
/// [`HeadPose::gaze`] (their looking axis is `eye_forward`, in each eye's own frame),
/// clamped to [`MAX_GAZE_RADIANS`]. A joint left `None`, or not found, is not written. With
/// [`crate::IdleLife`] on the entity (and [`HeadPose::neck`] set), the neck also takes idle
/// life's head motion and the voice's nods.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(HeadPose)]
pub struct CharacterJoints {
    /// The joint the whole head turns on (FLAME's `global`).
    pub global: Option<String>,
    /// The neck joint.
    pub neck: Option<String>,
    /// The jaw joint (for a jaw the line opens, use [`crate::JawBone`]).
    pub jaw: Option<String>,
    /// The left eye.
    pub left_eye: Option<String>,
    /// The right eye.
    pub right_eye: Option<String>,
    /// The axis an eye looks along, in the eye's own frame (+z by default).
    pub eye_forward: Vec3,
}

impl Default for CharacterJoints {
    fn default() -> Self {
        CharacterJoints { global: None, neck: None, jaw: None, left_eye: None, right_eye: None, eye_forward: Vec3::Z }
    }
}

impl CharacterJoints {
    /// Joints named as Mixamo and Ready Player Me rigs name them: `Head` (global), `Neck`,
    /// `LeftEye`, `RightEye`.
    pub fn humanoid() -> Self {
        CharacterJoints {
            global: Some("Head".into()),
            neck: Some("Neck".into()),
            jaw: None,
            left_eye: Some("LeftEye".into()),
            right_eye: Some("RightEye".into()),
            eye_forward: Vec3::Z,
        }
    }

    fn names(&self) -> [Option<&str>; 5] {
        [self.global.as_deref(), self.neck.as_deref(), self.jaw.as_deref(), self.left_eye.as_deref(), self.right_eye.as_deref()]
    }
}

/// The joints a [`CharacterJoints`] found, with their rest rotations.
#[derive(Component, Clone, Debug)]
pub(crate) struct BoundJoints {
    joints: [Option<(Entity, Quat)>; 5],
    names: [Option<String>; 5],
}

/// The first entity called `name` at or below `e`, depth first.
pub(super) fn find_named(e: Entity, name: &str, children: &Query<&Children>, names: &Query<&Name>) -> Option<Entity> {
    if names.get(e).is_ok_and(|n| n.as_str() == name) {
        return Some(e);
    }
    children.get(e).ok()?.iter().find_map(|c| find_named(c, name, children, names))
}

/// Finds the named joints once they exist (a glTF scene spawns them a few frames late), and
/// again when the names change.
pub(crate) fn bind_joints(
    mut commands: Commands,
    rigs: Query<(Entity, &CharacterJoints, Option<&BoundJoints>)>,
    children: Query<&Children>,
    names: Query<&Name>,
    transforms: Query<&Transform>,
) {
    for (entity, rig, bound) in &rigs {
        let wanted = rig.names();
        let same = bound.is_some_and(|b| {
            b.names.iter().zip(&wanted).all(|(a, w)| a.as_deref() == *w)
                && b.joints.iter().zip(&wanted).all(|(j, w)| w.is_none() || j.is_some_and(|(e, _)| transforms.contains(e)))
        });
        if same {
            continue;
        }
        let mut joints = [None; 5];
        for (k, name) in wanted.iter().enumerate() {
            if let Some(name) = name
                && let Some(j) = find_named(entity, name, &children, &names)
                && let Ok(t) = transforms.get(j)
            {
                joints[k] = Some((j, t.rotation));
            }
        }
        // wait for every named joint (the scene may still be spawning), then bind
        if wanted.iter().zip(&joints).any(|(w, j)| w.is_some() && j.is_none()) {
            continue;
        }
        commands.entity(entity).insert(BoundJoints { joints, names: wanted.map(|n| n.map(String::from)) });
    }
}

/// Writes [`HeadPose`] onto the bound joints; with [`crate::IdleLife`] on the entity, its head
/// motion and the voice's nods ([`crate::ProsodyLife`]) go on the neck, as on a talking head's.
pub(crate) fn pose_joints(
    rigs: Query<(&HeadPose, &CharacterJoints, &BoundJoints, Option<&IdleState>)>,
    mut transforms: Query<&mut Transform>,
    globals: Query<&GlobalTransform>,
    parents: Query<&ChildOf>,
) {
    for (pose, rig, bound, idle) in &rigs {
        let neck = pose.neck.map(|n| n * idle.map_or(Quat::IDENTITY, IdleState::head_rotation));
        for (k, rot) in [(0, pose.global), (1, neck), (2, pose.jaw)] {
            if let (Some(r), Some((e, rest))) = (rot, bound.joints[k])
                && let Ok(mut t) = transforms.get_mut(e)
            {
                t.rotation = rest * r;
            }
        }
        let Some(target) = pose.gaze else { continue };
        for (e, rest) in bound.joints[3..].iter().flatten() {
            let Ok(eye) = globals.get(*e) else { continue };
            // the eye's parent's world rotation (this frame's pose of the joints above it is
            // propagated next frame; the gaze follows one frame behind a head turn)
            let parent_rot =
                parents.get(*e).ok().and_then(|p| globals.get(p.parent()).ok()).map_or(Quat::IDENTITY, |g| g.compute_transform().rotation);
            let dir = (target - eye.translation()).normalize_or_zero();
            if dir == Vec3::ZERO {
                continue;
            }
            let forward = (*rest * rig.eye_forward.normalize_or(Vec3::Z)).normalize_or(Vec3::Z);
            let mut turn = Quat::from_rotation_arc(forward, parent_rot.inverse() * dir);
            let (axis, angle) = turn.to_axis_angle();
            if angle > MAX_GAZE_RADIANS {
                turn = Quat::from_axis_angle(axis, MAX_GAZE_RADIANS);
            }
            if let Ok(mut t) = transforms.get_mut(*e) {
                t.rotation = turn * *rest;
            }
        }
    }
}
