//! ARKit mode: any glTF character whose morph targets carry ARKit-52 names (a Ready Player Me
//! style avatar, the default head's `.glb` baked with `--targets arkit`) talks without code.
//!
//! Put [`ArkitFace`] and a [`crate::talk::VoiceLine`] on the entity that holds the character's
//! scene. The line runs through the same inference, cache, clock and style blending as a
//! [`crate::talk::TalkingHead`]; each frame the model's ARKit-52 output for the face's code is
//! written, by morph-target name, into every `MorphWeights` below that entity. Names are
//! matched as given in an optional [`ArkitMapping`], else by their ARKit name ignoring case;
//! what matched and what did not is logged once per character.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;

use crate::SpeakingStyle;
use crate::assets::{ArkitMapping, VocaModelAsset};
use crate::talk::{FaceCode, SpeechClock};

/// A character driven through its ARKit-named morph targets.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
#[require(SpeakingStyle, SpeechClock, FaceCode)]
pub struct ArkitFace {
    /// The VOCA model (its ARKit head gives the weights).
    pub model: Handle<VocaModelAsset>,
    /// Names for shapes the character spells differently (optional).
    pub mapping: Option<Handle<ArkitMapping>>,
}

/// Which ARKit output drives which morph target, per `MorphWeights` entity below an
/// [`ArkitFace`]; made once the character's meshes and the model have loaded.
#[derive(Component, Clone, Debug, Default)]
pub struct ArkitBinding {
    /// `(entity with MorphWeights, per target: the ARKit output index)`.
    pub targets: Vec<(Entity, Vec<Option<usize>>)>,
    /// ARKit names of the model that found a target.
    pub matched: Vec<String>,
    /// Morph-target names that no ARKit output drives.
    pub unmatched: Vec<String>,
}

/// Resolves a character's morph-target names to the model's ARKit outputs: through `mapping`
/// first, then by ARKit name ignoring case.
pub fn resolve(target_names: &[String], arkit_names: &[String], mapping: Option<&ArkitMapping>) -> Vec<Option<usize>> {
    target_names
        .iter()
        .map(|t| {
            let via_map = mapping.and_then(|m| m.names.iter().find(|(_, v)| *v == t).map(|(k, _)| k.as_str()));
            let name = via_map.unwrap_or(t.as_str());
            arkit_names.iter().position(|a| a.eq_ignore_ascii_case(name))
        })
        .collect()
}

fn descendants(e: Entity, children: &Query<&Children>, out: &mut Vec<Entity>) {
    if let Ok(c) = children.get(e) {
        for ch in c.iter() {
            out.push(ch);
            descendants(ch, children, out);
        }
    }
}

/// Binds new [`ArkitFace`]s once their meshes' morph-target names are known.
#[allow(clippy::type_complexity)]
pub(crate) fn bind_arkit(
    mut commands: Commands,
    faces: Query<(Entity, &ArkitFace), Without<ArkitBinding>>,
    children: Query<&Children>,
    weights: Query<&MorphWeights>,
    meshes: Option<Res<Assets<Mesh>>>,
    models: Res<Assets<VocaModelAsset>>,
    mappings: Res<Assets<ArkitMapping>>,
) {
    let Some(meshes) = meshes else { return };
    for (entity, face) in &faces {
        let Some(model) = models.get(&face.model) else { continue };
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
            let arkit = &model.0.meta().arkit_names;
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
        info!(
            "ARKit face {entity}: {} of the model's {} shapes matched a morph target{}; not driven: {:?}",
            binding.matched.len(),
            model.0.meta().arkit_names.len(),
            if face.mapping.is_some() { " (with the mapping file)" } else { "" },
            binding.unmatched
        );
        commands.entity(entity).insert(binding);
    }
}

/// Writes the ARKit weights of each face's current code into its bound morph targets
/// (`activity × clamp(arkit(code), 0, 1)`: zero when neutral).
pub(crate) fn write_arkit(
    faces: Query<(&ArkitFace, &FaceCode, &ArkitBinding)>,
    mut weights: Query<&mut MorphWeights>,
    models: Res<Assets<VocaModelAsset>>,
) {
    for (face, code, binding) in &faces {
        let Some(model) = models.get(&face.model) else { continue };
        let out = if code.code.len() == voca::CODE_DIM && code.activity > 0.0 {
            let a = model.0.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()));
            a.iter().map(|w| code.activity * w.clamp(0.0, 1.0)).collect::<Vec<f32>>()
        } else {
            Vec::new()
        };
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
