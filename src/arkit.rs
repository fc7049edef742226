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
use crate::assets::{ArkitMapping, BakedClip, VocaModelAsset};
use crate::talk::{BakedLine, FaceCode, LineClip, LineState, SpeechClock};

/// A character driven through its ARKit-named morph targets.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
#[require(SpeakingStyle, SpeechClock, FaceCode)]
pub struct ArkitFace {
    /// The VOCA model (its ARKit head gives the weights); `Handle::default()` for a character
    /// that speaks only lines baked with `--targets arkit` ([`crate::talk::BakedLine`]).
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
    /// The ARKit names the output indices refer to: the model's, or a baked line's.
    pub source: Vec<String>,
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
// a Bevy system: its parameters are what it reads and writes
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub(crate) fn bind_arkit(
    mut commands: Commands,
    faces: Query<(Entity, &ArkitFace, Option<&BakedLine>), Without<ArkitBinding>>,
    children: Query<&Children>,
    weights: Query<&MorphWeights>,
    meshes: Option<Res<Assets<Mesh>>>,
    models: Res<Assets<VocaModelAsset>>,
    baked: Res<Assets<BakedClip>>,
    mappings: Res<Assets<ArkitMapping>>,
) {
    let Some(meshes) = meshes else { return };
    for (entity, face, line) in &faces {
        // the names the weights come under: a baked ARKit line's, else the model's
        let bake = line.and_then(|l| baked.get(&l.0)).filter(|b| b.clip.targets == voca::export::MorphTargets::Arkit);
        let (arkit, what): (&Vec<String>, &str) = match (bake, models.get(&face.model)) {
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

/// Writes the ARKit weights of each face into its bound morph targets: from the model's
/// ARKit head for the current code, or a baked ARKit line's weights at the clock
/// (`activity × clamp(w, 0, 1)`: zero when neutral).
pub(crate) fn write_arkit(
    faces: Query<(&ArkitFace, &FaceCode, &ArkitBinding, Option<&LineState>)>,
    mut weights: Query<&mut MorphWeights>,
    models: Res<Assets<VocaModelAsset>>,
) {
    for (face, code, binding, state) in &faces {
        let baked_names = match state {
            Some(LineState::Ready { clip: LineClip::Arkit(b), .. }) => Some(&b.names),
            _ => None,
        };
        let (names, raw): (Option<&Vec<String>>, Vec<f32>) = if code.activity <= 0.0 {
            (None, Vec::new())
        } else if let Some(names) = baked_names
            && !code.arkit.is_empty()
        {
            (Some(names), code.arkit.clone())
        } else if code.code.len() == voca::CODE_DIM
            && let Some(model) = models.get(&face.model)
        {
            let a = model.0.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()));
            (Some(&model.0.meta().arkit_names), a.to_vec())
        } else {
            (None, Vec::new())
        };
        // in the binding's name order (a line's names may differ from those it was bound with)
        let out: Vec<f32> = match names {
            Some(n) if *n == binding.source => raw.iter().map(|w| code.activity * w.clamp(0.0, 1.0)).collect(),
            Some(n) => binding
                .source
                .iter()
                .map(|s| n.iter().position(|x| x == s).map_or(0.0, |i| code.activity * raw[i].clamp(0.0, 1.0)))
                .collect(),
            None => Vec::new(),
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
