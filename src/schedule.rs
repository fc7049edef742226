//! When bevy_voca's systems run: three phases in [`PostUpdate`], after the game's `Update` and
//! before Bevy's animation and transform propagation.
//!
//! ```text
//!  Update (game code: start lines, set clocks, poses, styles)
//!    │
//!  PostUpdate ── VocaSystems::Lines ──► VocaSystems::Sample ──► VocaSystems::Write ──► AnimationSystems ──► TransformSystems::Propagate
//!                line state, inference,  FaceCode at the clock,  face meshes, MorphWeights,  (glTF clips
//!                streams, clocks         idle life               ARKit targets, joints        layer on top)
//! ```
//!
//! The joints are written before transform propagation, so the face's pose shows in the frame
//! it was set; a glTF animation playing on the same morph targets or joints is applied after
//! bevy_voca's weights, as Bevy's animation layers over what was there.

use bevy::prelude::*;
use bevy::transform::TransformSystems;

/// The phases of bevy_voca's systems, in [`PostUpdate`] and in this order. Order your own
/// systems against them: any system in `Update` runs before all of them (start a line, set a
/// [`crate::SpeechClock`] or a [`crate::HeadPose`] for this frame); between `Sample` and `Write`
/// (`.after(VocaSystems::Sample).before(VocaSystems::Write)` in `PostUpdate`) to edit a
/// [`crate::FaceCode`] before it reaches the mesh; `.after(VocaSystems::Write)` to override a
/// morph weight or a joint.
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
            .before(bevy::app::AnimationSystems)
            .before(TransformSystems::Propagate),
    );
}
