//! Writing the face: each head's code, bias weight, identity, blinks and brow raise into its shared
//! [`MorphWeights`]; and the head's [`Speaker`], which tells the line systems what it plays.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;

use super::components::{FaceBuilt, FaceShape, TalkingHead};
use super::idle::IdleState;
use crate::line::{FaceCode, Plays, Speaker};

/// Keeps each [`TalkingHead`]'s [`Speaker`] in step with it: its model, and its head, whose
/// vertices a baked line must move.
pub(crate) fn describe_heads(mut heads: Query<(&TalkingHead, &mut Speaker), Changed<TalkingHead>>) {
    for (th, mut speaker) in &mut heads {
        *speaker = Speaker { model: th.model.clone(), plays: Plays::Codes(th.head.clone()) };
    }
}

/// Copies each head's code, bias weight, identity, blinks and brow raise into its shared
/// [`MorphWeights`].
pub(crate) fn write_weights(
    mut heads: Query<(&FaceCode, &FaceShape, &FaceBuilt, &mut MorphWeights, Option<&IdleState>), Without<crate::line::Unseen>>,
) {
    for (face, shape, built, mut weights, idle) in &mut heads {
        let w = weights.weights_mut();
        let n = voca::CODE_DIM.min(w.len());
        for (i, x) in w[..n].iter_mut().enumerate() {
            *x = face.code.get(i).copied().unwrap_or(0.0) * face.activity;
        }
        if w.len() > voca::CODE_DIM {
            w[voca::CODE_DIM] = face.activity;
        }
        for k in 0..built.identity {
            if let Some(x) = w.get_mut(voca::CODE_DIM + 1 + k) {
                *x = shape.coefficients.get(k).copied().unwrap_or(0.0);
            }
        }
        // the faces the emotion in use holds, spoken or not
        if let Some(e) = built.emotion {
            for (k, x) in face.emotion.iter().enumerate() {
                if let Some(slot) = w.get_mut(e + k) {
                    *slot = *x;
                }
            }
        }
        if let (Some(b), Some(idle)) = (built.blink, idle)
            && b + 1 < w.len()
        {
            w[b] = idle.blink;
            w[b + 1] = idle.blink;
        }
        if let Some(x) = built.brow.and_then(|b| w.get_mut(b)) {
            *x = idle.map_or(0.0, |i| i.brow);
        }
    }
}
