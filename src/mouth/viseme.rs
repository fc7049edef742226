//! Viseme rigs: glTF characters whose morph targets are visemes (the 15 OVR visemes, as Ready
//! Player Me and Oculus avatars name them, the VRM mouth expressions, or Rhubarb's A–X
//! shapes), driven by name with blended weights.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use voca::visemes::{MouthShape, OVR, VRM};

use super::state::{MouthSource, MouthState};
use crate::arkit::{ArkitMapping, descendants};
use crate::assets::{HeadAsset, VocaModelAsset};
use crate::line::{FaceCode, SpeechClock};
use crate::line::{Plays, Speaker, modified};
use crate::style::SpeakingStyle;

/// Which names a viseme rig's morph targets carry.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VisemeSet {
    /// The 15 OVR visemes: `sil PP FF TH DD kk CH SS nn RR aa E I O U` (also with a `viseme_`
    /// prefix, as Ready Player Me and Oculus avatars spell them).
    #[default]
    Ovr,
    /// VRM's mouth expressions and blink: `aa ih ou ee oh blink` (also with a `vrm_` prefix).
    Vrm,
    /// Rhubarb's mouth shapes A–F, G, H, X (also as `mouth_A` …), cross-faded over
    /// [`VisemeFace::crossfade_s`].
    Rhubarb,
}

impl VisemeSet {
    /// The names of the set, in the order of its weights.
    pub fn names(self) -> Vec<String> {
        match self {
            VisemeSet::Ovr => OVR.iter().map(|s| s.to_string()).collect(),
            VisemeSet::Vrm => VRM.iter().map(|s| s.to_string()).collect(),
            VisemeSet::Rhubarb => MouthShape::ALL.iter().map(|s| s.letter().to_string()).collect(),
        }
    }

    fn prefixes(self) -> [&'static str; 2] {
        match self {
            VisemeSet::Ovr => ["viseme_", "v_"],
            VisemeSet::Vrm => ["vrm_", "v_"],
            VisemeSet::Rhubarb => ["mouth_", "rhubarb_"],
        }
    }
}

/// A glTF character driven through viseme-named morph targets.
///
/// Put it and a [`crate::VoiceLine`] on the entity that holds the character's scene. The line
/// runs through `model` (whose topology `head` is: the default model and head for the built-in
/// ones, [`VisemeFace::builtin`]); each frame the [`MouthState`]'s weights of `set` are written
/// into every `MorphWeights` below the entity, by morph-target name: through `mapping` (a
/// `.visemes.ron` or `.arkit.ron` file, `(names: {"PP": "Mouth_MBP"})`) first, else by the
/// set's name ignoring case, with or without its prefix.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(SpeakingStyle, SpeechClock, FaceCode, Speaker, MouthState, MouthSource)]
pub struct VisemeFace {
    /// The VOCA model.
    pub model: Handle<VocaModelAsset>,
    /// The model's head (its lip landmarks give the mouth's measures).
    pub head: Handle<HeadAsset>,
    /// Names for shapes the character spells differently (optional).
    pub mapping: Option<Handle<ArkitMapping>>,
    /// Which names the targets carry.
    pub set: VisemeSet,
    /// Rhubarb shapes: the time a new shape takes to show, seconds.
    pub crossfade_s: f32,
}

impl VisemeFace {
    /// A viseme rig whose lines run through `model` (on its head `head`).
    pub fn new(model: Handle<VocaModelAsset>, head: Handle<HeadAsset>, set: VisemeSet) -> Self {
        VisemeFace { model, head, mapping: None, set, crossfade_s: 0.06 }
    }

    /// The built-in default model and head ([`crate::embedded`]).
    #[cfg(feature = "embedded-assets")]
    pub fn builtin(assets: &AssetServer, set: VisemeSet) -> Self {
        VisemeFace::new(assets.load(crate::embedded::MODEL), assets.load(crate::embedded::HEAD), set)
    }

    /// The same rig, its shapes named through `mapping`.
    pub fn with_mapping(mut self, mapping: Handle<ArkitMapping>) -> Self {
        self.mapping = Some(mapping);
        self
    }
}

/// Which viseme drives which morph target, per `MorphWeights` entity below a [`VisemeFace`].
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(opaque, Component, Debug, Default)]
pub struct VisemeBinding {
    pub(crate) targets: Vec<(Entity, Vec<Option<usize>>)>,
    pub(crate) matched: Vec<String>,
    pub(crate) unmatched: Vec<String>,
    /// The weights written last (Rhubarb shapes cross-fade from them).
    pub(crate) current: Vec<f32>,
}

impl VisemeBinding {
    /// The visemes that found a morph target, sorted.
    pub fn matched(&self) -> &[String] {
        &self.matched
    }

    /// The character's morph targets that no viseme drives, sorted.
    pub fn unmatched(&self) -> &[String] {
        &self.unmatched
    }

    /// The weights of the set written this frame, in [`VisemeSet::names`] order.
    pub fn weights(&self) -> &[f32] {
        &self.current
    }
}

pub(crate) fn describe_viseme_faces(mut faces: Query<(&VisemeFace, &mut Speaker, &mut MouthSource), Changed<VisemeFace>>) {
    for (face, mut speaker, mut source) in &mut faces {
        *speaker = Speaker { model: Some(face.model.clone()), plays: Plays::Codes(face.head.clone()) };
        *source = MouthSource { model: Some(face.model.clone()), head: Some(face.head.clone()) };
    }
}

/// A rig rebinds when its mapping file changes.
pub(crate) fn reload_bindings(
    mut commands: Commands,
    mut events: MessageReader<AssetEvent<ArkitMapping>>,
    faces: Query<(Entity, &VisemeFace), With<VisemeBinding>>,
    changed: Query<Entity, (With<VisemeBinding>, Changed<VisemeFace>)>,
) {
    let maps: Vec<AssetId<ArkitMapping>> = events.read().filter_map(modified).collect();
    for (entity, face) in &faces {
        if face.mapping.as_ref().is_some_and(|m| maps.contains(&m.id())) || changed.contains(entity) {
            commands.entity(entity).remove::<VisemeBinding>();
        }
    }
}

/// The index in `set`'s names of a morph target called `target`.
fn resolve(target: &str, set: VisemeSet, names: &[String], mapping: Option<&ArkitMapping>) -> Option<usize> {
    if let Some(m) = mapping
        && let Some((k, _)) = m.names.iter().find(|(_, v)| *v == target)
    {
        return names.iter().position(|n| n.eq_ignore_ascii_case(k));
    }
    let lower = target.to_ascii_lowercase();
    let bare = set.prefixes().iter().find_map(|p| lower.strip_prefix(p)).unwrap_or(&lower);
    // OVR's single letters (E, I, O, U) and Rhubarb's are matched in their case-free form too
    names.iter().position(|n| n.eq_ignore_ascii_case(bare))
}

pub(crate) fn bind_visemes(
    mut commands: Commands,
    faces: Query<(Entity, &VisemeFace), Without<VisemeBinding>>,
    children: Query<&Children>,
    weights: Query<&MorphWeights>,
    meshes: Option<Res<Assets<Mesh>>>,
    mappings: Res<Assets<ArkitMapping>>,
) {
    let Some(meshes) = meshes else { return };
    for (entity, face) in &faces {
        let mapping = match &face.mapping {
            Some(h) => match mappings.get(h) {
                Some(m) => Some(m),
                None => continue,
            },
            None => None,
        };
        let names = face.set.names();
        let mut below = vec![entity];
        descendants(entity, &children, &mut below);
        let mut binding = VisemeBinding { current: vec![0.0; names.len()], ..default() };
        let mut pending = false;
        for e in below {
            let Ok(w) = weights.get(e) else { continue };
            let Some(targets) = w.first_mesh().and_then(|m| meshes.get(m)).and_then(|m| m.morph_target_names()) else {
                pending = true;
                continue;
            };
            let idx: Vec<Option<usize>> = targets.iter().map(|t| resolve(t, face.set, &names, mapping)).collect();
            for (t, i) in targets.iter().zip(&idx) {
                match i {
                    Some(i) => binding.matched.push(names[*i].clone()),
                    None => binding.unmatched.push(t.clone()),
                }
            }
            binding.targets.push((e, idx));
        }
        if pending || binding.targets.is_empty() {
            continue;
        }
        binding.matched.sort();
        binding.matched.dedup();
        binding.unmatched.sort();
        binding.unmatched.dedup();
        info!(
            "viseme face {entity}: {} of the {} {:?} visemes matched a morph target; not driven: {:?}",
            binding.matched.len(),
            names.len(),
            face.set,
            binding.unmatched
        );
        commands.entity(entity).insert(binding);
    }
}

pub(crate) fn write_visemes(
    mut faces: Query<(&VisemeFace, &MouthState, &mut VisemeBinding), Without<crate::line::Unseen>>,
    mut weights: Query<&mut MorphWeights>,
    time: Res<Time>,
) {
    for (face, mouth, mut binding) in &mut faces {
        let target: Vec<f32> = match face.set {
            VisemeSet::Ovr => mouth.ovr.to_vec(),
            VisemeSet::Vrm => mouth.vrm.to_vec(),
            VisemeSet::Rhubarb => MouthShape::ALL.iter().map(|&s| if s == mouth.shape { 1.0 } else { 0.0 }).collect(),
        };
        let k = if face.set == VisemeSet::Rhubarb && face.crossfade_s > 0.0 {
            1.0 - (-time.delta_secs() / (face.crossfade_s / 3.0)).exp()
        } else {
            1.0
        };
        if binding.current.len() != target.len() {
            binding.current = vec![0.0; target.len()];
        }
        for (c, t) in binding.current.iter_mut().zip(&target) {
            *c += (t - *c) * k;
        }
        for (e, idx) in &binding.targets {
            let Ok(mut w) = weights.get_mut(*e) else { continue };
            for (slot, i) in w.weights_mut().iter_mut().zip(idx) {
                if let Some(i) = i {
                    *slot = binding.current[*i];
                }
            }
        }
    }
}
