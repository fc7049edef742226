//! When bevy_voca's systems run: three phases in [`PostUpdate`], after Bevy's animation and
//! before transform propagation, as `bevy_animation` does.
//!
//! ```text
//!  Update (game code: start lines, set clocks, poses, styles)
//!    │
//!  PostUpdate ── AnimationSystems ──► VocaSystems::Lines ──► VocaSystems::Sample ──► VocaSystems::Write ──► TransformSystems::Propagate
//!                 (glTF clips)         line state, inference,  FaceCode at the clock,  face meshes, MorphWeights,
//!                                      streams, clocks         idle life               ARKit targets, joints
//! ```

use bevy::prelude::*;
use bevy::transform::TransformSystems;

/// The phases of bevy_voca's systems, in [`PostUpdate`] and in this order. Order your own
/// systems against them: `.before(VocaSystems::Lines)` (or any system in `Update`) to start a
/// line or set a [`crate::SpeechClock`] for this frame; between `Sample` and `Write`
/// (`.after(VocaSystems::Sample).before(VocaSystems::Write)`) to edit a [`crate::FaceCode`]
/// before it reaches the mesh; `.after(VocaSystems::Write)` to override a morph weight or a joint.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VocaSystems {
    /// Voice lines: hot reloads, line state, inference tasks, baked and streamed lines, clocks.
    Lines,
    /// Each head's [`crate::FaceCode`] sampled at its clock and style; idle life advanced.
    Sample,
    /// Face meshes built; morph weights, ARKit targets and joints written.
    Write,
}

/// Orders the phases in `PostUpdate`.
pub(crate) fn configure(app: &mut App) {
    app.configure_sets(
        PostUpdate,
        (VocaSystems::Lines, VocaSystems::Sample, VocaSystems::Write)
            .chain()
            .after(bevy::app::AnimationSystems)
            .before(TransformSystems::Propagate),
    );
}
