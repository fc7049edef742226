//! [`VrmFace`]: a VRM 1.0 avatar driven through its expressions.

use std::collections::BTreeMap;

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use voca::vrm::{LookAtKind, MOUTH};

use super::loader::{VRM_LABEL, VrmAsset};
use crate::arkit::descendants;
use crate::assets::{HeadAsset, VocaModelAsset};
use crate::face::{HeadPose, IdleState};
use crate::line::{FaceCode, Plays, Speaker, SpeechClock, modified};
use crate::mouth::{CharacterJoints, MouthSource, MouthState};
use crate::style::SpeakingStyle;

/// A VRM 1.0 avatar that speaks its line through its expressions.
///
/// Put it, the avatar's scene (`WorldAssetRoot(assets.load("avatar.vrm#Scene0"))`) and a
/// [`crate::VoiceLine`] on one entity. The line runs through `model` (on its head `head`, whose
/// lip landmarks give the mouth's measures); each frame the plugin sets the avatar's
/// expressions and writes their morph binds, with VRM's binary and override rules
/// ([`voca::vrm`]):
///
/// - the mouth: `aa ih ou ee oh` from the [`MouthState`]'s VRM weights; or, on an avatar with
///   "perfect sync" custom expressions named as ARKit's shapes (`jawOpen`, `JawOpen`, …) and
///   `perfect_sync` on, those from the model's ARKit output (a fuller mouth than five vowels);
/// - `blink` from the model's blink and, with [`crate::IdleLife`] on the entity, idle blinks;
/// - the look expressions from [`HeadPose::gaze`] on an avatar whose look-at is by expression;
///   on one whose look-at is by bone, the humanoid's eye bones turn (through the
///   [`CharacterJoints`] inserted from the humanoid's `neck`, `head` and eye bones, when the
///   entity has none and `joints` is on), as does the head with [`HeadPose`]'s rotations;
/// - every weight in `expressions`, set by the game: the emotions (`happy angry sad relaxed
///   surprised`) or any custom expression, over what the line sets.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(SpeakingStyle, SpeechClock, FaceCode, Speaker, MouthState, MouthSource, HeadPose)]
pub struct VrmFace {
    /// The VOCA model.
    pub model: Handle<VocaModelAsset>,
    /// The model's head.
    pub head: Handle<HeadAsset>,
    /// The avatar's `VRMC_vrm` (`avatar.vrm#VRMC_vrm`).
    pub avatar: Handle<VrmAsset>,
    /// Drive perfect-sync custom expressions where the avatar has them.
    pub perfect_sync: bool,
    /// Turn the humanoid's head, neck and eye bones with [`HeadPose`].
    pub joints: bool,
    /// Expression weights the game sets (an emotion, a custom expression), by name.
    pub expressions: BTreeMap<String, f32>,
}

impl VrmFace {
    /// An avatar whose lines run through `model` (on its head `head`).
    pub fn new(model: Handle<VocaModelAsset>, head: Handle<HeadAsset>, avatar: Handle<VrmAsset>) -> Self {
        VrmFace { model, head, avatar, perfect_sync: true, joints: true, expressions: BTreeMap::new() }
    }

    /// The avatar at `path` (a `.vrm`), speaking through the built-in default model and head.
    #[cfg(feature = "embedded-assets")]
    pub fn builtin(assets: &AssetServer, path: &str) -> Self {
        let avatar = assets.load(format!("{path}#{VRM_LABEL}"));
        VrmFace::new(assets.load(crate::embedded::MODEL), assets.load(crate::embedded::HEAD), avatar)
    }

    /// The same avatar with expression `name` at `weight` (an emotion: `happy`, 0.6).
    pub fn with_expression(mut self, name: impl Into<String>, weight: f32) -> Self {
        self.expressions.insert(name.into(), weight);
        self
    }
}

/// What a [`VrmFace`] found on its avatar, and the expression weights it wrote last.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(opaque, Component, Debug)]
pub struct VrmBinding {
    avatar: AssetId<VrmAsset>,
    model: AssetId<VocaModelAsset>,
    /// glTF node → the entity holding its `MorphWeights`.
    nodes: Vec<(usize, Entity)>,
    /// Perfect sync: (index in the model's ARKit output, custom expression name).
    perfect_sync: Vec<(usize, String)>,
    /// Whether perfect sync was asked for when it was bound.
    asked: bool,
    /// The head bone and its rest rotation in the avatar's frame (look expressions).
    head: Option<(Entity, Quat)>,
    weights: Vec<(String, f32)>,
}

impl VrmBinding {
    /// The expression weights written this frame, `(name, weight)`.
    pub fn weights(&self) -> &[(String, f32)] {
        &self.weights
    }

    /// The weight written this frame to expression `name` (0 when it was not set).
    pub fn weight(&self, name: &str) -> f32 {
        self.weights.iter().rev().find(|(n, _)| n == name).map_or(0.0, |(_, w)| *w)
    }

    /// The custom expressions driven by the model's ARKit output (empty: the mouth presets are).
    pub fn perfect_sync(&self) -> Vec<&str> {
        self.perfect_sync.iter().map(|(_, n)| n.as_str()).collect()
    }
}

pub(crate) fn describe_vrm_faces(mut faces: Query<(&VrmFace, &mut Speaker, &mut MouthSource), Changed<VrmFace>>) {
    for (face, mut speaker, mut source) in &mut faces {
        if speaker.model.as_ref() != Some(&face.model) || source.head.as_ref() != Some(&face.head) {
            *speaker = Speaker { model: Some(face.model.clone()), plays: Plays::Codes(face.head.clone()) };
            *source = MouthSource { model: Some(face.model.clone()), head: Some(face.head.clone()) };
        }
    }
}

/// The rotation of `e` in the frame of its ancestor `root`, from their local transforms.
fn rotation_in(e: Entity, root: Entity, parents: &Query<&ChildOf>, transforms: &Query<&Transform>) -> Quat {
    let mut r = Quat::IDENTITY;
    let mut at = e;
    while at != root {
        r = transforms.get(at).map_or(Quat::IDENTITY, |t| t.rotation) * r;
        match parents.get(at) {
            Ok(p) => at = p.parent(),
            Err(_) => break,
        }
    }
    r
}

/// The least perfect-sync expressions an avatar must have to be driven that way.
const PERFECT_SYNC_MIN: usize = 10;

#[allow(clippy::too_many_arguments)]
pub(crate) fn bind_vrm_faces(
    mut commands: Commands,
    faces: Query<(Entity, &VrmFace, Option<&VrmBinding>, Has<CharacterJoints>)>,
    mut events: MessageReader<AssetEvent<VrmAsset>>,
    avatars: Res<Assets<VrmAsset>>,
    models: Res<Assets<VocaModelAsset>>,
    children: Query<&Children>,
    names: Query<&Name>,
    morphs: Query<&MorphWeights>,
    parents: Query<&ChildOf>,
    transforms: Query<&Transform>,
) {
    let reloaded: Vec<AssetId<VrmAsset>> = events.read().filter_map(modified).collect();
    for (entity, face, bound, has_joints) in &faces {
        let fresh = bound.is_some_and(|b| {
            b.avatar == face.avatar.id()
                && b.model == face.model.id()
                && !reloaded.contains(&b.avatar)
                && b.asked == face.perfect_sync
                && b.nodes.iter().all(|(_, e)| morphs.contains(*e))
        });
        if fresh {
            continue;
        }
        let (Some(avatar), Some(model)) = (avatars.get(&face.avatar), models.get(&face.model)) else { continue };
        let avatar = &avatar.0;
        let mut below = vec![entity];
        descendants(entity, &children, &mut below);
        let named = |name: &str, with_morphs: bool| {
            below.iter().copied().find(|e| names.get(*e).is_ok_and(|n| n.as_str() == name) && (!with_morphs || morphs.contains(*e)))
        };
        let mut nodes = Vec::new();
        let mut pending = false;
        for node in avatar.bound_nodes() {
            match named(&avatar.node_names[node], true) {
                Some(e) => {
                    let n = morphs.get(e).map_or(0, |w| w.weights().len());
                    if n == avatar.morph_counts[node] {
                        nodes.push((node, e));
                    } else {
                        warn!(
                            "VRM avatar `{}`: node `{}` has {n} morph weights, its mesh {}: not driven",
                            avatar.name, avatar.node_names[node], avatar.morph_counts[node]
                        );
                    }
                }
                None => pending = true,
            }
        }
        // the scene spawns a few frames after the avatar's asset: wait for its nodes
        if pending || (nodes.is_empty() && !avatar.bound_nodes().is_empty()) {
            continue;
        }
        let arkit = &model.0.meta().arkit_names;
        let mut perfect_sync: Vec<(usize, String)> = Vec::new();
        if face.perfect_sync {
            for e in avatar.expressions.iter().filter(|e| !e.preset) {
                if let Some(i) = arkit.iter().position(|a| a.eq_ignore_ascii_case(&e.name)) {
                    perfect_sync.push((i, e.name.clone()));
                }
            }
            if perfect_sync.len() < PERFECT_SYNC_MIN {
                perfect_sync.clear();
            }
        }
        let head = avatar.bone("head").and_then(|n| named(n, false)).map(|h| (h, rotation_in(h, entity, &parents, &transforms)));
        if face.joints && !has_joints {
            let eye = |bone: &str| if avatar.look_at.kind == LookAtKind::Bone { avatar.bone(bone).map(String::from) } else { None };
            // the avatar looks along +z (VRM 1.0): that axis in the left eye's own rest frame
            let eye_forward = avatar
                .bone("leftEye")
                .and_then(|n| named(n, false))
                .map_or(Vec3::Z, |e| (rotation_in(e, entity, &parents, &transforms).inverse() * Vec3::Z).normalize_or(Vec3::Z));
            commands.entity(entity).insert(CharacterJoints {
                global: avatar.bone("neck").map(String::from),
                neck: avatar.bone("head").map(String::from),
                jaw: None,
                left_eye: eye("leftEye"),
                right_eye: eye("rightEye"),
                eye_forward,
            });
        }
        info!(
            "VRM avatar `{}` on {entity}: {} expressions on {} mesh nodes, mouth by {}",
            avatar.name,
            avatar.expressions.len(),
            nodes.len(),
            if perfect_sync.is_empty() {
                "the aa ih ou ee oh presets".to_string()
            } else {
                format!("{} perfect-sync expressions", perfect_sync.len())
            }
        );
        commands.entity(entity).insert(VrmBinding {
            avatar: face.avatar.id(),
            model: face.model.id(),
            nodes,
            perfect_sync,
            asked: face.perfect_sync,
            head,
            weights: Vec::new(),
        });
    }
}

#[allow(clippy::type_complexity)]
pub(crate) fn write_vrm_faces(
    mut faces: Query<(&VrmFace, &mut VrmBinding, &MouthState, &FaceCode, &HeadPose, Option<&IdleState>), Without<crate::line::Unseen>>,
    avatars: Res<Assets<VrmAsset>>,
    models: Res<Assets<VocaModelAsset>>,
    globals: Query<&GlobalTransform>,
    mut morphs: Query<&mut MorphWeights>,
) {
    for (face, mut binding, mouth, code, pose, idle) in &mut faces {
        let Some(avatar) = avatars.get(&face.avatar) else { continue };
        let avatar = &avatar.0;
        let mut weights: Vec<(String, f32)> = Vec::new();
        let speaking = code.activity > 0.0 && code.code.len() == voca::CODE_DIM;
        let idle_blink = idle.map_or(0.0, |i| i.blink);
        match models.get(&face.model) {
            Some(model) if !binding.perfect_sync.is_empty() => {
                let arkit = if speaking { Some(model.0.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()))) } else { None };
                let a = code.activity.clamp(0.0, 1.0);
                for (i, name) in &binding.perfect_sync {
                    let w = arkit.as_ref().and_then(|x| x.get(*i)).map_or(0.0, |w| w.clamp(0.0, 1.0) * a);
                    weights.push((name.clone(), w));
                }
                weights.push(("blink".into(), idle_blink));
            }
            _ => {
                for (name, w) in MOUTH.iter().zip(&mouth.vrm) {
                    weights.push((name.to_string(), *w));
                }
                weights.push(("blink".into(), mouth.vrm[5].max(idle_blink)));
            }
        }
        if avatar.look_at.kind == LookAtKind::Expression
            && let (Some(target), Some((head, rest))) = (pose.gaze, binding.head)
            && let Ok(h) = globals.get(head)
        {
            let (_, rot, pos) = h.to_scale_rotation_translation();
            let frame = rot * rest.inverse();
            let eyes = pos + rot * Vec3::from(avatar.look_at.offset_from_head_bone);
            let d = frame.inverse() * (target - eyes);
            let yaw = d.x.atan2(d.z).to_degrees();
            let pitch = d.y.atan2(d.x.hypot(d.z)).to_degrees();
            for (name, w) in avatar.look_at.expression_weights(yaw, pitch) {
                weights.push((name.to_string(), w));
            }
        }
        // the emotion in use, on the avatar's own emotion presets (VRM has no disgusted or
        // afraid); a weight the game set itself wins
        for (k, &w) in code.emotion.iter().enumerate() {
            if let Some(kind) = voca::emotion::EmotionKind::of_slot(k).filter(|_| w > 0.0)
                && voca::vrm::EMOTIONS.contains(&kind.name())
                && !face.expressions.contains_key(kind.name())
            {
                weights.push((kind.name().to_string(), w.clamp(0.0, 1.0)));
            }
        }
        for (name, w) in &face.expressions {
            weights.push((name.clone(), *w));
        }
        let list: Vec<(&str, f32)> = weights.iter().map(|(n, w)| (n.as_str(), *w)).collect();
        for m in avatar.morph_weights(&list) {
            let Some((_, e)) = binding.nodes.iter().find(|(n, _)| *n == m.node) else { continue };
            if let Ok(mut w) = morphs.get_mut(*e)
                && let Some(slot) = w.weights_mut().get_mut(m.index)
            {
                *slot = m.weight;
            }
        }
        binding.weights = weights;
    }
}
