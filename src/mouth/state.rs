//! A character's [`MouthState`], read from its code each frame.

use std::collections::HashMap;
use std::sync::Arc;

use bevy::prelude::*;
use voca::visemes::{LiveReference, MouthReader, MouthRules, MouthShape, OVR, TYPICAL_REFERENCE_MM};

use crate::assets::{HeadAsset, VocaModelAsset};
use crate::line::FaceCode;

/// A character's mouth this frame: Rhubarb's shape, the OVR and VRM weights and the jaw
/// opening, from its line (neutral, shape X, when it is not speaking). Read it; the plugin
/// sets it.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(opaque, Component, Debug)]
pub struct MouthState {
    /// Rhubarb's mouth shape (A–F, G, H, X).
    pub shape: MouthShape,
    /// OVR viseme weights, in [`voca::visemes::OVR`] order (they sum to 1).
    pub ovr: [f32; 15],
    /// VRM weights, in [`voca::visemes::VRM`] order.
    pub vrm: [f32; 6],
    /// Jaw opening, 0…1 (the model's `jawOpen`).
    pub jaw: f32,
    /// Inner lip gap, millimetres, on the model's head.
    pub gap_mm: f32,
    reference: LiveReference,
}

impl Default for MouthState {
    fn default() -> Self {
        let mut ovr = [0.0; 15];
        ovr[0] = 1.0;
        MouthState {
            shape: MouthShape::X,
            ovr,
            vrm: [0.0; 6],
            jaw: 0.0,
            gap_mm: 0.0,
            reference: LiveReference::new(TYPICAL_REFERENCE_MM, 2.0, voca::FPS),
        }
    }
}

impl MouthState {
    /// The weight of OVR viseme `name` (`"PP"`, `"aa"`, …; 0 for an unknown name).
    pub fn ovr(&self, name: &str) -> f32 {
        OVR.iter().position(|n| *n == name).map_or(0.0, |i| self.ovr[i])
    }
}

/// The model and head a mouth is read through (the model's own topology: its lip landmarks).
#[derive(Component, Clone, Debug, Default)]
pub(crate) struct MouthSource {
    pub(crate) model: Option<Handle<VocaModelAsset>>,
    pub(crate) head: Option<Handle<HeadAsset>>,
}

/// Readers per (model, head) data, rebuilt when either is reloaded; `None` for a pair that does
/// not fit (warned about once, when first seen).
#[derive(Default)]
pub(crate) struct Readers {
    readers: HashMap<(usize, usize), Option<Arc<MouthReader>>>,
}

/// Reads each character's [`MouthState`] from its [`FaceCode`].
pub(crate) fn read_mouths(
    mut mouths: Query<(&FaceCode, &MouthSource, &mut MouthState), Without<crate::line::Unseen>>,
    models: Res<Assets<VocaModelAsset>>,
    heads: Res<Assets<HeadAsset>>,
    mut readers: Local<Readers>,
) {
    let rules = MouthRules::default();
    for (code, source, mut state) in &mut mouths {
        let model = source.model.as_ref().and_then(|m| models.get(m));
        let head = source.head.as_ref().and_then(|h| heads.get(h));
        let speaking = code.activity > 0.0 && code.code.len() == voca::CODE_DIM;
        let (Some(model), Some(head), true) = (model, head, speaking) else {
            let reference = state.reference;
            *state = MouthState { reference, ..MouthState::default() };
            continue;
        };
        if readers.readers.len() > 64 {
            readers.readers.clear();
        }
        let key = (Arc::as_ptr(&model.0) as usize, Arc::as_ptr(&head.0) as usize);
        let reader = readers
            .readers
            .entry(key)
            .or_insert_with(|| match MouthReader::new(&model.0, &head.0) {
                Ok(r) => Some(Arc::new(r)),
                Err(e) => {
                    warn!(
                        "bevy_voca: cannot read the mouth of model `{}` on head `{}` ({e}): its characters' mouths stay neutral",
                        model.0.meta().head,
                        head.0.name
                    );
                    None
                }
            })
            .clone();
        let Some(reader) = reader else {
            *state = MouthState::default();
            continue;
        };
        let c = ndarray::ArrayView1::from(code.code.as_slice());
        let arkit = model.0.decode_arkit(c);
        let mouth = reader.mouth(c, arkit.as_slice().unwrap_or(&[]));
        let reference = state.reference.update(mouth.gap_mm);
        let v = rules.visemes(&mouth, reference, false);
        // blend towards neutral with the line's activity (starts, ends, silence)
        let a = code.activity.clamp(0.0, 1.0);
        let mut ovr = v.ovr.map(|w| w * a);
        ovr[0] += 1.0 - a;
        state.shape = if a < 0.5 { MouthShape::X } else { v.shape };
        state.ovr = ovr;
        state.vrm = v.vrm.map(|w| w * a);
        state.jaw = mouth.jaw * a;
        state.gap_mm = mouth.gap_mm;
    }
}
