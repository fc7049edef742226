//! Baked lines: whether a bake fits the face that is to play it, and the bake as a clip.

use std::sync::Arc;

use voca::anim::CodeClip;
use voca::export::MorphTargets;

use super::components::{LineClip, Plays, Speaker};
use crate::assets::{BakedClip, VocaAssets, VocaModelAsset, label};
use crate::error::{AssetLabel, BakeMisfit, SpeechError};

/// Whether a baked line can be played yet.
pub(crate) enum BakeFit {
    /// An asset it is checked against is still loading.
    Loading,
    /// It can be played.
    Fits,
    /// It cannot.
    Misfit(SpeechError),
}

/// Whether a bake's code targets are the model's decoder columns (every 7th vertex compared).
fn decoder_matches(model: &voca::net::VocaModel, bake: &voca::baked::BakedClip) -> bool {
    let dec = model.decoder();
    let n = bake.vertex_count();
    if dec.in_features != voca::CODE_DIM || dec.out_features != n * 3 || bake.deltas.dim().0 != voca::CODE_DIM {
        return false;
    }
    (0..n).step_by(7).all(|v| {
        (0..voca::CODE_DIM).all(|t| (0..3).all(|k| (dec.weight[(v * 3 + k) * voca::CODE_DIM + t] - bake.deltas[[t, v, k]]).abs() <= 1e-6))
    })
}

/// A bake as a line to play: code bakes become a code clip whose 8 styles are all the baked mix;
/// the accents the bake carries become its prosody.
pub(crate) fn baked_line_clip(bake: &Arc<voca::baked::BakedClip>) -> LineClip {
    match bake.targets {
        MorphTargets::Code => {
            // a curve file of all 8 styles keeps them (the style mixes at run time), else the
            // baked mix fills every style
            let codes = match &bake.styles {
                Some(all) => all.clone(),
                None => ndarray::Array3::from_shape_fn((bake.frames(), voca::NUM_STYLES, voca::CODE_DIM), |(t, _, k)| bake.weights[[t, k]]),
            };
            let mut clip = CodeClip::new(codes, bake.duration);
            clip.fps = bake.fps;
            clip.prosody = bake.prosody().map(Arc::new);
            LineClip::Codes(Arc::new(clip))
        }
        MorphTargets::Arkit => LineClip::Arkit(bake.clone(), bake.prosody().map(Arc::new)),
    }
}

/// Whether `bake` (at `path`) can be played by the face `speaker` describes.
pub(crate) fn check_baked(bake: &BakedClip, path: &AssetLabel, speaker: &Speaker, assets: &VocaAssets) -> BakeFit {
    let b = &bake.clip;
    let misfit = |misfit: BakeMisfit| BakeFit::Misfit(SpeechError::BakedLine { path: path.clone(), misfit: Box::new(misfit) });
    let codes = b.targets == MorphTargets::Code;
    if codes && b.names.len() != voca::CODE_DIM {
        return misfit(BakeMisfit::CodeTargets { found: b.names.len() });
    }
    match &speaker.plays {
        Plays::Unknown => BakeFit::Loading,
        Plays::Codes(head) => {
            if !codes {
                return misfit(BakeMisfit::ArkitOnTalkingHead { shapes: b.names.len() });
            }
            if !b.has_targets() {
                // code curves: the model's decoder plays them (loaded, never run)
                let Some(model) = &speaker.model else { return misfit(BakeMisfit::CurvesNeedModel) };
                return curves_fit(b, path, model, assets);
            }
            let Some(head) = assets.heads.get(head) else { return BakeFit::Loading };
            if b.vertex_count() != head.0.vertex_count() {
                return misfit(BakeMisfit::Vertices {
                    baked: b.vertex_count(),
                    baked_head: b.head.clone(),
                    head: head.0.name.clone(),
                    head_vertices: head.0.vertex_count(),
                });
            }
            let Some(model) = &speaker.model else { return BakeFit::Fits };
            if assets.failed(model) {
                return BakeFit::Fits; // the face is built from the bake instead
            }
            let Some(m) = assets.models.get(model) else { return BakeFit::Loading };
            if !decoder_matches(&m.0, b) {
                return misfit(BakeMisfit::NotThisModel { model: label(model) });
            }
            BakeFit::Fits
        }
        Plays::Arkit if codes => {
            let Some(model) = speaker.model.as_ref().filter(|m| !assets.failed(*m)) else {
                return misfit(BakeMisfit::CodesOnArkitFace);
            };
            if assets.models.get(model).is_none() {
                return BakeFit::Loading;
            }
            if !b.has_targets() {
                return curves_fit(b, path, model, assets);
            }
            BakeFit::Fits
        }
        Plays::Arkit => BakeFit::Fits,
    }
}

/// Whether code curves were baked with `model`'s decoder.
fn curves_fit(b: &voca::baked::BakedClip, path: &AssetLabel, model: &bevy::asset::Handle<VocaModelAsset>, assets: &VocaAssets) -> BakeFit {
    let misfit = |misfit: BakeMisfit| BakeFit::Misfit(SpeechError::BakedLine { path: path.clone(), misfit: Box::new(misfit) });
    if assets.failed(model) {
        return misfit(BakeMisfit::CurvesModelNotLoaded { model: label(model) });
    }
    let Some(m) = assets.models.get(model) else { return BakeFit::Loading };
    let decoder = m.0.decoder_fingerprint();
    if b.decoder != Some(decoder) {
        return misfit(BakeMisfit::CurvesOtherModel { baked: b.decoder.unwrap_or(0), model: label(model), decoder });
    }
    BakeFit::Fits
}
