//! Idle life: blinks, small eye saccades around the gaze, and subtle head motion while
//! speaking; with [`ProsodyLife`], nods and brow raises on the line's stressed syllables.

use bevy::prelude::*;

use crate::line::FaceCode;

/// Natural idle life: blinks, small eye saccades around the gaze, and subtle head motion while
/// speaking. Saccades and head motion are added to [`HeadPose`]'s gaze and neck when those are
/// set (a joint left to user code is never touched); blinks use the head's eyelid shapes. It
/// brings [`ProsodyLife`] with it.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component)]
#[require(IdleState, ProsodyLife)]
pub struct IdleLife {
    /// Mean seconds between blinks (about 4 s in people).
    pub blink_interval: f32,
    /// Mean seconds between saccades.
    pub saccade_interval: f32,
    /// Largest saccade, radians.
    pub saccade_radians: f32,
    /// Amplitude of head motion while speaking, radians.
    pub head_motion_radians: f32,
    /// Seed, so a crowd does not blink in step.
    pub seed: u64,
}

impl Default for IdleLife {
    fn default() -> Self {
        IdleLife { blink_interval: 4.0, saccade_interval: 1.2, saccade_radians: 0.06, head_motion_radians: 0.04, seed: 1 }
    }
}

/// Life from the voice: small head nods (with a little turn and tilt) and brow raises on the
/// stressed syllables of a line, found from its pitch and energy (`voca::prosody`): of an
/// inferred line's audio, of the accents a bake carries (`voca bake` writes them), or as a
/// stream finds them while its audio arrives. Layered on [`IdleLife`]'s head motion on the neck
/// (where [`HeadPose`] sets it) and written into the head's brow-raise morph target (its ARKit
/// `browInnerUp` and `browOuterUp*` shapes, when it has them); an [`crate::ArkitFace`] gets the
/// brow raise on those shapes. Zero in silence, and for bakes that carry no accents.
///
/// Added with [`IdleLife`] and [`crate::ArkitFace`]; set a field to 0 to turn that part off, or
/// remove the component.
///
/// [`HeadPose`]: crate::HeadPose
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component)]
pub struct ProsodyLife {
    /// Largest nod on a stressed syllable, radians (default 0.05, about 3°); the turn and tilt
    /// that go with it scale in proportion. 0: no head motion from the voice.
    pub nod_radians: f32,
    /// Largest brow raise, 0..1 of the brow shapes (default 0.6). 0: no brow raises.
    pub brow: f32,
}

impl Default for ProsodyLife {
    fn default() -> Self {
        let c = voca::prosody::ProsodyConfig::default();
        ProsodyLife { nod_radians: c.nod_radians, brow: c.brow }
    }
}

impl ProsodyLife {
    /// The face's prosodic head motion (yaw, pitch, roll) and brow raise this frame: the line's
    /// at the clock, as analysed with the default [`voca::prosody::ProsodyConfig`], scaled to
    /// these settings and faded with the face's activity.
    pub(crate) fn of(&self, face: &FaceCode) -> (Vec3, f32) {
        let analysed = voca::prosody::ProsodyConfig::default();
        let ratio = |x: f32, of: f32| if of > 0.0 && x.is_finite() { x.max(0.0) / of } else { 0.0 };
        let a = face.activity.clamp(0.0, 1.0);
        let head = face.head_motion * ratio(self.nod_radians, analysed.nod_radians) * a;
        let brow = (face.brow * ratio(self.brow, analysed.brow) * a).clamp(0.0, 1.0);
        if head.is_finite() { (head, brow) } else { (Vec3::ZERO, 0.0) }
    }
}

/// The running state of [`IdleLife`].
#[derive(Component, Clone, Debug, Default)]
pub(crate) struct IdleState {
    rng: u64,
    time: f32,
    next_blink: f32,
    blink_start: Option<f32>,
    next_saccade: f32,
    /// Current blink weight, 0 (open) to 1 (closed).
    pub(crate) blink: f32,
    /// Current saccade offset (yaw, pitch), radians.
    pub(crate) saccade: Vec2,
    /// Current head motion (yaw, pitch, roll), radians: idle motion and prosody's.
    pub(crate) head: Vec3,
    /// Current brow raise from prosody, 0..1.
    pub(crate) brow: f32,
}

impl IdleState {
    fn uniform(&mut self) -> f32 {
        self.rng = self.rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.rng >> 40) as f32 / (1u64 << 24) as f32
    }
}

impl IdleState {
    /// The head's motion as a rotation (yaw, then pitch, then roll), to go after the neck's.
    pub(crate) fn head_rotation(&self) -> Quat {
        Quat::from_euler(EulerRot::YXZ, self.head.x, self.head.y, self.head.z)
    }
}

/// Length of a blink, seconds (closing and opening).
const BLINK_SECONDS: f32 = 0.2;

/// Advances blinks, saccades and head motion, and adds the voice's nods and brow raises.
pub(crate) fn idle_life(time: Res<Time>, mut heads: Query<(&IdleLife, &mut IdleState, &FaceCode, Option<&ProsodyLife>)>) {
    let dt = time.delta_secs();
    for (life, mut st, face, prosody) in &mut heads {
        if st.rng == 0 {
            st.rng = life.seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
            st.next_blink = life.blink_interval * (0.5 + st.uniform());
            st.next_saccade = life.saccade_interval * (0.5 + st.uniform());
        }
        st.time += dt;
        let t = st.time;
        if st.blink_start.is_none() && t >= st.next_blink {
            st.blink_start = Some(t);
            st.next_blink = t + life.blink_interval * (0.4 + 1.2 * st.uniform());
        }
        st.blink = match st.blink_start {
            Some(s) if t - s < BLINK_SECONDS => (std::f32::consts::PI * (t - s) / BLINK_SECONDS).sin(),
            _ => {
                st.blink_start = None;
                0.0
            }
        };
        if t >= st.next_saccade {
            let (a, b) = (st.uniform(), st.uniform());
            st.saccade = Vec2::new(a * 2.0 - 1.0, (b * 2.0 - 1.0) * 0.6) * life.saccade_radians;
            st.next_saccade = t + life.saccade_interval * (0.3 + 1.4 * st.uniform());
        }
        // slow sums of sines, faded in with speech
        let a = life.head_motion_radians * face.activity;
        st.head = Vec3::new(
            a * ((t * 0.9).sin() * 0.6 + (t * 2.3 + 1.0).sin() * 0.4),
            a * ((t * 1.3 + 2.0).sin() * 0.7 + (t * 3.1).sin() * 0.3),
            a * 0.3 * (t * 0.7 + 4.0).sin(),
        );
        // the voice's nods on top, when the face has ProsodyLife
        let (head, brow) = prosody.map_or((Vec3::ZERO, 0.0), |p| p.of(face));
        st.head += head;
        st.brow = brow;
    }
}
