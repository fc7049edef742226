//! Jaw bones: rigs that open the mouth by rotating a joint.

use bevy::prelude::*;

use super::joints::find_named;
use crate::assets::VocaModelAsset;
use crate::line::{FaceCode, Speaker};

/// Opens a rig's mouth by a bone: the descendant joint named `joint` turns about `axis` (in
/// the joint's rest frame) by `open_angle` × the line's jaw opening, on top of its rest
/// rotation. The opening is the model's jaw output where it has one (its rotation about the
/// model head's x axis, the axis its jaw opens about, against `open_angle`: the bone turns by the
/// model's angle, up to `open_angle`), else the model's ARKit `jawOpen` (the bone turns by
/// `open_angle` × `jawOpen`).
/// Add it beside a face component that runs the line ([`crate::ArkitFace`] for the lip shapes
/// on morph targets, [`crate::VisemeFace`], [`crate::SpriteMouth`]).
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct JawBone {
    /// The joint's `Name`.
    pub joint: String,
    /// The axis the jaw opens about, in the joint's rest frame.
    pub axis: Vec3,
    /// The rotation at a fully open jaw (`jawOpen` = 1; with a model's jaw output, the most the
    /// bone turns), radians.
    pub open_angle: f32,
    /// The opening written this frame, 0…1.
    pub opening: f32,
}

impl JawBone {
    /// A jaw joint called `joint` opening about its x axis by up to 0.35 rad (20°).
    pub fn new(joint: impl Into<String>) -> Self {
        JawBone { joint: joint.into(), axis: Vec3::X, open_angle: 0.35, opening: 0.0 }
    }
}

/// The joint a [`JawBone`] found, and its rest rotation.
#[derive(Component, Clone, Debug)]
pub(crate) struct JawJoint {
    entity: Entity,
    rest: Quat,
    name: String,
}

pub(crate) fn bind_jaws(
    mut commands: Commands,
    jaws: Query<(Entity, &JawBone, Option<&JawJoint>)>,
    children: Query<&Children>,
    names: Query<&Name>,
    transforms: Query<&Transform>,
) {
    for (entity, jaw, bound) in &jaws {
        if bound.is_some_and(|b| b.name == jaw.joint && transforms.contains(b.entity)) {
            continue;
        }
        if let Some(joint) = find_named(entity, &jaw.joint, &children, &names)
            && let Ok(t) = transforms.get(joint)
        {
            commands.entity(entity).insert(JawJoint { entity: joint, rest: t.rotation, name: jaw.joint.clone() });
        }
    }
}

pub(crate) fn write_jaws(
    mut jaws: Query<(&mut JawBone, &JawJoint, &FaceCode, &Speaker), Without<crate::line::Unseen>>,
    mut transforms: Query<&mut Transform>,
    models: Res<Assets<VocaModelAsset>>,
) {
    for (mut jaw, joint, code, speaker) in &mut jaws {
        let model = speaker.model.as_ref().and_then(|m| models.get(m));
        let opening = match model {
            Some(m) if code.activity > 0.0 && code.code.len() == voca::CODE_DIM => {
                let c = ndarray::ArrayView1::from(code.code.as_slice());
                let open = match m.0.decode_jaw(c) {
                    // a model with a jaw output: its opening rotation (about the head's x
                    // axis; the sideways part stays with the lip shapes), against the full one
                    Some(r) => r[0] / jaw.open_angle.abs().max(1e-6),
                    None => {
                        let names = &m.0.meta().arkit_names;
                        names.iter().position(|n| n == "jawOpen").map_or(0.0, |i| m.0.decode_arkit(c)[i])
                    }
                };
                open.clamp(0.0, 1.0) * code.activity
            }
            _ => 0.0,
        };
        if jaw.opening != opening {
            jaw.opening = opening;
        }
        if let Ok(mut t) = transforms.get_mut(joint.entity) {
            let axis = jaw.axis.try_normalize().unwrap_or(Vec3::X);
            t.rotation = joint.rest * Quat::from_axis_angle(axis, jaw.open_angle * opening);
        }
    }
}
