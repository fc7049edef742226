//! ARKit characters: any glTF character whose morph targets carry ARKit-52 names (a Ready
//! Player Me style avatar, the default head's `.glb` baked with `--targets arkit`) talks
//! without code.
//!
//! Put [`ArkitFace`] and a [`crate::VoiceLine`] on the entity that holds the character's scene.
//! The line runs through the same inference, cache, clock and style blending as a
//! [`crate::TalkingHead`]; each frame the model's ARKit-52 output for the face's code is
//! written, by morph-target name, into every `MorphWeights` below that entity. Names are
//! matched as given in an optional [`ArkitMapping`], else by their ARKit name ignoring case;
//! what matched and what did not is logged once per character. The brow raises of the line's
//! stressed syllables ([`ProsodyLife`]) are added to `browInnerUp` and `browOuterUp*`.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;

use super::mapping::{ArkitMapping, resolve};
use crate::assets::{BakedClip, VocaAssets, VocaModelAsset};
use crate::face::ProsodyLife;
use crate::line::{BakedLine, FaceCode, LineClip, LineState, Plays, Speaker, SpeechClock, modified};
use crate::style::SpeakingStyle;

/// A character driven through its ARKit-named morph targets.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
#[require(SpeakingStyle, SpeechClock, FaceCode, Speaker, ProsodyLife)]
pub struct ArkitFace {
    /// The VOCA model (its ARKit head gives the weights); `None` for a character that speaks
    /// only lines baked with `--targets arkit` ([`crate::BakedLine`]).
    pub model: Option<Handle<VocaModelAsset>>,
    /// Names for shapes the character spells differently (optional).
    pub mapping: Option<Handle<ArkitMapping>>,
}

/// Which ARKit output drives which morph target, per `MorphWeights` entity below an
/// [`ArkitFace`]; made once the character's meshes and the model have loaded.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(opaque, Component, Debug, Default)]
pub struct ArkitBinding {
    /// `(entity with MorphWeights, per target: the ARKit output index)`.
    pub(crate) targets: Vec<(Entity, Vec<Option<usize>>)>,
    /// ARKit names of the model that found a target.
    pub(crate) matched: Vec<String>,
    /// Morph-target names that no ARKit output drives.
    pub(crate) unmatched: Vec<String>,
    /// The ARKit names the output indices refer to: the model's, or a baked line's.
    pub(crate) source: Vec<String>,
}

impl ArkitBinding {
    /// The ARKit shapes that found a morph target, sorted.
    pub fn matched(&self) -> &[String] {
        &self.matched
    }

    /// The character's morph targets that no ARKit output drives, sorted.
    pub fn unmatched(&self) -> &[String] {
        &self.unmatched
    }
}

impl ArkitFace {
    /// A character whose lines run through `model`.
    pub fn new(model: Handle<VocaModelAsset>) -> Self {
        ArkitFace { model: Some(model), mapping: None }
    }

    /// The same character, its shapes named through `mapping`.
    pub fn with_mapping(mut self, mapping: Handle<ArkitMapping>) -> Self {
        self.mapping = Some(mapping);
        self
    }
}

/// Keeps each [`ArkitFace`]'s [`Speaker`] in step with it: its model, and ARKit shapes to play.
pub(crate) fn describe_arkit_faces(mut faces: Query<(&ArkitFace, &mut Speaker), Changed<ArkitFace>>) {
    for (face, mut speaker) in &mut faces {
        *speaker = Speaker { model: face.model.clone(), plays: Plays::Arkit };
    }
}

/// A character rebinds when its model or baked line changes (their ARKit names may differ).
pub(crate) fn reload_bindings(
    mut commands: Commands,
    mut model_events: MessageReader<AssetEvent<VocaModelAsset>>,
    mut baked_events: MessageReader<AssetEvent<BakedClip>>,
    faces: Query<(Entity, &ArkitFace, Option<&BakedLine>), With<ArkitBinding>>,
) {
    let models: Vec<AssetId<VocaModelAsset>> = model_events.read().filter_map(modified).collect();
    let bakes: Vec<AssetId<BakedClip>> = baked_events.read().filter_map(modified).collect();
    if models.is_empty() && bakes.is_empty() {
        return;
    }
    for (entity, face, baked) in &faces {
        let model_changed = face.model.as_ref().is_some_and(|m| models.contains(&m.id()));
        let bake_changed = baked.is_some_and(|b| bakes.contains(&b.0.id()));
        if model_changed || bake_changed {
            commands.entity(entity).remove::<ArkitBinding>();
        }
    }
}

/// Every entity below `e` (children, their children, …), appended to `out`.
pub(crate) fn descendants(e: Entity, children: &Query<&Children>, out: &mut Vec<Entity>) {
    if let Ok(c) = children.get(e) {
        for ch in c.iter() {
            out.push(ch);
            descendants(ch, children, out);
        }
    }
}

/// Binds new [`ArkitFace`]s once their meshes' morph-target names are known.
pub(crate) fn bind_arkit(
    mut commands: Commands,
    faces: Query<(Entity, &ArkitFace, Option<&BakedLine>), Without<ArkitBinding>>,
    children: Query<&Children>,
    weights: Query<&MorphWeights>,
    meshes: Option<Res<Assets<Mesh>>>,
    assets: VocaAssets,
    mappings: Res<Assets<ArkitMapping>>,
) {
    let Some(meshes) = meshes else { return };
    for (entity, face, line) in &faces {
        // the names the weights come under: a baked ARKit line's, else the model's
        let bake = line.and_then(|l| assets.baked.get(&l.0)).filter(|b| b.clip.targets == voca::export::MorphTargets::Arkit);
        let model = face.model.as_ref().and_then(|m| assets.models.get(m));
        let (arkit, what): (&Vec<String>, &str) = match (bake, model) {
            (Some(b), _) => (&b.clip.names, "baked line's"),
            (None, Some(m)) => (&m.0.meta().arkit_names, "model's"),
            (None, None) => continue,
        };
        let mapping = match &face.mapping {
            Some(h) => match mappings.get(h) {
                Some(m) => Some(m),
                None => continue, // still loading
            },
            None => None,
        };
        let mut below = vec![entity];
        descendants(entity, &children, &mut below);
        let mut binding = ArkitBinding::default();
        let mut pending = false;
        for e in below {
            let Ok(w) = weights.get(e) else { continue };
            let Some(names) = w.first_mesh().and_then(|m| meshes.get(m)).and_then(|m| m.morph_target_names()) else {
                pending = true;
                continue;
            };
            let names: Vec<String> = names.to_vec();
            let idx = resolve(&names, arkit, mapping);
            for (n, i) in names.iter().zip(&idx) {
                match i {
                    Some(i) => binding.matched.push(arkit[*i].clone()),
                    None => binding.unmatched.push(n.clone()),
                }
            }
            binding.targets.push((e, idx));
        }
        if pending || binding.targets.is_empty() {
            continue; // the scene or its meshes are still loading
        }
        binding.matched.sort();
        binding.matched.dedup();
        binding.unmatched.sort();
        binding.unmatched.dedup();
        binding.source = arkit.clone();
        info!(
            "ARKit face {entity}: {} of the {what} {} shapes matched a morph target{}; not driven: {:?}",
            binding.matched.len(),
            arkit.len(),
            if face.mapping.is_some() { " (with the mapping file)" } else { "" },
            binding.unmatched
        );
        commands.entity(entity).insert(binding);
    }
}

/// The ARKit shapes that raise the brows, to which [`ProsodyLife`]'s brow raise is added.
const BROW_SHAPES: [&str; 3] = ["browInnerUp", "browOuterUpLeft", "browOuterUpRight"];

/// Writes the ARKit weights of each face into its bound morph targets: from the model's
/// ARKit head for the current code, or a baked ARKit line's weights at the clock
/// (`activity × clamp(w, 0, 1)`: zero when neutral), with [`ProsodyLife`]'s brow raise added
/// to the brow-raising shapes (at most 1).
pub(crate) fn write_arkit(
    faces: Query<(Entity, &ArkitFace, &FaceCode, &ArkitBinding, Option<&LineState>, Option<&ProsodyLife>), Without<crate::line::Unseen>>,
    mut weights: Query<&mut MorphWeights>,
    models: Res<Assets<VocaModelAsset>>,
    mut moved: Local<bevy::platform::collections::HashSet<Entity>>,
) {
    for (entity, face, code, binding, state, prosody) in &faces {
        let baked_names = match state.and_then(LineState::clip) {
            Some(LineClip::Arkit(b, _)) => Some(&b.names),
            _ => None,
        };
        let (names, raw): (Option<&Vec<String>>, Vec<f32>) = if code.activity <= 0.0 {
            (None, Vec::new())
        } else if let Some(names) = baked_names
            && !code.arkit.is_empty()
        {
            (Some(names), code.arkit.clone())
        } else if code.code.len() == voca::CODE_DIM
            && let Some(model) = face.model.as_ref().and_then(|m| models.get(m))
        {
            let a = model.0.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()));
            (Some(&model.0.meta().arkit_names), a.to_vec())
        } else {
            (None, Vec::new())
        };
        // in the binding's name order (a line's names may differ from those it was bound with)
        let mut out: Vec<f32> = match names {
            Some(n) if *n == binding.source => raw.iter().map(|w| code.activity * w.clamp(0.0, 1.0)).collect(),
            Some(n) => binding
                .source
                .iter()
                .map(|s| n.iter().position(|x| x == s).map_or(0.0, |i| code.activity * raw[i].clamp(0.0, 1.0)))
                .collect(),
            None => Vec::new(),
        };
        if let Some((_, brow)) = prosody.map(|p| p.of(code))
            && brow > 0.0
        {
            for (w, name) in out.iter_mut().zip(&binding.source) {
                if BROW_SHAPES.iter().any(|b| b.eq_ignore_ascii_case(name)) {
                    *w = (*w + brow).min(1.0);
                }
            }
        }
        // the face the emotion in use holds, spoken or not (written once more when it is gone)
        let mood = voca::emotion::EmotionMix::sanitized(code.emotion);
        let layer = face.model.as_ref().and_then(|m| models.get(m)).and_then(|m| m.0.emotions());
        if let Some(layer) = layer
            && (!mood.is_neutral() || moved.contains(&entity))
        {
            out.resize(binding.source.len(), 0.0);
            layer.add_face(&mood, &binding.source, &mut out);
            if mood.is_neutral() {
                moved.remove(&entity);
            } else {
                moved.insert(entity);
            }
        }
        for (e, idx) in &binding.targets {
            let Ok(mut w) = weights.get_mut(*e) else { continue };
            for (slot, i) in w.weights_mut().iter_mut().zip(idx) {
                if let Some(i) = i {
                    *slot = out.get(*i).copied().unwrap_or(0.0);
                }
            }
        }
    }
}
