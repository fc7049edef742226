//! Head pose and gaze: [`HeadPose`] written onto the head's five joints (FLAME's global, neck,
//! jaw and eyes), with idle life's saccades and head motion layered on.

use bevy::prelude::*;

use super::idle::IdleState;

/// Head pose and gaze on the head's joints (FLAME's global, neck, jaw and eyes), relative to
/// the rest pose. A `None` leaves that joint alone, so user code or a Bevy animation can drive
/// it instead; the plugin never writes a joint whose field is `None`.
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct HeadPose {
    /// Rotation of the whole head and neck (the `global` joint).
    pub global: Option<Quat>,
    /// Rotation of the head on the neck (the `neck` joint).
    pub neck: Option<Quat>,
    /// Jaw rotation. Heads in the model's topology open the jaw through the decoder (one owner
    /// for each motion), so leave this `None` for them unless a game wants extra jaw motion.
    pub jaw: Option<Quat>,
    /// A point in world space both eyes look at (clamped to [`MAX_GAZE_RADIANS`] from rest).
    pub gaze: Option<Vec3>,
}

/// Largest eye rotation away from rest, radians (about 35°).
pub const MAX_GAZE_RADIANS: f32 = 0.61;

/// The joint entities of a built head, in `voca::head::JOINT_NAMES` order, with their rest
/// positions in the head's space. Attach things to a joint (a hat on `global`, glasses on
/// `neck`) through [`FaceJoints::entity`].
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(opaque, Component, Debug)]
pub struct FaceJoints {
    /// `global`, `neck`, `jaw`, `eye_L`, `eye_R`.
    pub(crate) entities: [Entity; voca::head::NUM_JOINTS],
    /// Rest positions, metres, in the head entity's space.
    pub(crate) rest: [Vec3; voca::head::NUM_JOINTS],
}

impl FaceJoints {
    /// The entity of joint `k` (`voca::head::JOINT_NAMES` order: global, neck, jaw, eye_L, eye_R).
    pub fn entity(&self, k: usize) -> Option<Entity> {
        self.entities.get(k).copied()
    }

    /// Rest position of joint `k`, metres, in the head entity's space.
    pub fn rest(&self, k: usize) -> Option<Vec3> {
        self.rest.get(k).copied()
    }
}

/// Writes [`HeadPose`] onto the joints: global, neck and jaw rotations as given, and the eyes
/// turned toward the gaze target (from the eye's rest direction, +z, clamped).
pub(crate) fn apply_pose(
    heads: Query<(&HeadPose, &FaceJoints, &GlobalTransform, Option<&IdleState>)>,
    mut joints: Query<&mut Transform>,
    globals: Query<&GlobalTransform>,
) {
    use voca::head::{JAW, NUM_JOINTS};
    for (pose, fj, head_global, idle) in &heads {
        let idle_head = idle.map_or(Quat::IDENTITY, IdleState::head_rotation);
        let neck = pose.neck.map(|n| n * idle_head);
        for (k, rot) in [(0, pose.global), (1, neck), (JAW, pose.jaw)] {
            if let (Some(r), Ok(mut t)) = (rot, joints.get_mut(fj.entities[k])) {
                t.rotation = r;
            }
        }
        let Some(target) = pose.gaze else { continue };
        // the neck's world rotation this frame, from the head's transform and the local chain
        let head_rot = head_global.compute_transform().rotation;
        let global_rot = pose.global.unwrap_or_else(|| joints.get(fj.entities[0]).map(|j| j.rotation).unwrap_or_default());
        let neck_rot = neck.unwrap_or_else(|| joints.get(fj.entities[1]).map(|j| j.rotation).unwrap_or_default());
        let parent_rot = head_rot * global_rot * neck_rot;
        for k in 3..NUM_JOINTS {
            let eye_world =
                globals.get(fj.entities[k]).map(|g| g.translation()).unwrap_or_else(|_| head_global.transform_point(fj.rest[k]));
            let dir_world = (target - eye_world).normalize_or_zero();
            if dir_world == Vec3::ZERO {
                continue;
            }
            let dir_local = parent_rot.inverse() * dir_world;
            let saccade = idle.map_or(Quat::IDENTITY, |i| Quat::from_euler(EulerRot::YXZ, i.saccade.x, i.saccade.y, 0.0));
            let mut rot = Quat::from_rotation_arc(Vec3::Z, dir_local) * saccade;
            let (axis, angle) = rot.to_axis_angle();
            if angle > MAX_GAZE_RADIANS {
                rot = Quat::from_axis_angle(axis, MAX_GAZE_RADIANS);
            }
            if let Ok(mut t) = joints.get_mut(fj.entities[k]) {
                t.rotation = rot;
            }
        }
    }
}
