//! Sampling: each head's [`FaceCode`] is its line's motion at the clock, in its style, blended
//! to and from neutral, with the line's prosody; the started and finished events are sent here.

use bevy::prelude::*;

use super::components::{FaceCode, LineClip, LinePhase, LineState, Speaker, SpeechClock};
use super::events::{SpeechFinished, SpeechStarted};
use crate::assets::VocaModelAsset;
use crate::emotion::Emotion;
use crate::style::SpeakingStyle;

/// How fast a face blends to and from neutral, seconds.
pub const BLEND_SECONDS: f32 = 0.15;
/// How fast a face returns to neutral when its line is taken away mid-speech (stopped,
/// replaced or failed: barge-in), seconds; the face is neutral within 0.1 s.
pub const STOP_BLEND_SECONDS: f32 = 0.08;
/// How fast a change of [`SpeakingStyle`] is blended in, seconds.
pub const STYLE_BLEND_SECONDS: f32 = 0.3;

/// Samples each head's clip at its clock in its style, blending to and from neutral, and
/// sends started/finished events.
#[allow(clippy::type_complexity)]
pub(crate) fn sample_faces(
    mut commands: Commands,
    time: Res<Time>,
    models: Res<Assets<VocaModelAsset>>,
    mut heads: Query<(
        Entity,
        &SpeechClock,
        &SpeakingStyle,
        &mut FaceCode,
        Option<&mut LineState>,
        Has<super::cull::Unseen>,
        (Option<&Emotion>, Option<&Speaker>),
    )>,
) {
    let step = (time.delta_secs() / BLEND_SECONDS).min(1.0);
    let stop_step = (time.delta_secs() / STOP_BLEND_SECONDS).min(1.0);
    let style_step = (time.delta_secs() / STYLE_BLEND_SECONDS).min(1.0);
    for (entity, clock, style, mut face, state, unseen, (emotion, speaker)) in &mut heads {
        let mood = crate::emotion::blend(&mut face.emotion, emotion, time.delta_secs());
        let layer = (!mood.is_neutral())
            .then(|| speaker.and_then(|s| s.model.as_ref()).and_then(|m| models.get(m)).and_then(|m| m.0.emotions()))
            .flatten();
        // a style change blends in smoothly: move the weights in use toward the target
        let target_style = style.mix();
        if face.style.len() != voca::NUM_STYLES {
            face.style = target_style.weights().to_vec();
        } else {
            for (w, t) in face.style.iter_mut().zip(target_style.weights()) {
                *w += (t - *w).clamp(-style_step, style_step);
            }
        }
        let mix = voca::net::StyleMix::new(&face.style).unwrap_or(target_style);
        let mut speaking = false;
        // a line that ends fades over BLEND_SECONDS; a face whose line was taken away (no line
        // ready: stopped, replaced, failed) faster
        let down = if state.as_deref().is_some_and(|s| matches!(s.0, LinePhase::Ready { .. })) { step } else { stop_step };
        if let Some(mut state) = state
            && let LinePhase::Ready { clip, started, finished } = &mut state.0
        {
            let t = clock.time;
            if t > 0.0 && !*started {
                *started = true;
                commands.trigger(SpeechStarted { entity });
            }
            let duration = clip.duration();
            if t >= duration && *started && !*finished {
                *finished = true;
                commands.trigger(SpeechFinished { entity });
            }
            // a face no camera sees keeps its events but is not sampled
            if t <= duration && !unseen {
                speaking = *started;
                match clip {
                    LineClip::Codes(clip) => {
                        let code = clip.sample(t.max(0.0), &mix);
                        face.code.clear();
                        face.code.extend(code.iter().copied());
                        if let Some(layer) = layer
                            && face.code.len() == voca::CODE_DIM
                        {
                            layer.apply(&mood, &mut face.code);
                        }
                        face.arkit.clear();
                    }
                    LineClip::Arkit(bake, _) => {
                        face.code.clear();
                        face.arkit.resize(bake.names.len(), 0.0);
                        bake.sample_into(t.max(0.0), &mut face.arkit);
                    }
                }
                let p = clip.prosody().map(|p| p.at(t.max(0.0))).unwrap_or_default();
                face.head_motion = Vec3::new(p.yaw, p.nod, p.roll);
                face.brow = p.brow;
            }
        }
        if unseen {
            continue;
        }
        let target = if speaking { 1.0 } else { 0.0 };
        face.activity += (target - face.activity).clamp(-down, step);
        if face.activity <= 0.0 && !speaking {
            face.code.iter_mut().for_each(|c| *c = 0.0);
            face.arkit.iter_mut().for_each(|c| *c = 0.0);
            face.head_motion = Vec3::ZERO;
            face.brow = 0.0;
        }
    }
}
