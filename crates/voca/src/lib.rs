//! # voca — the engine-agnostic core of bevy_voca
//!
//! Turns a voice line into 3D face motion, following VOCA (Cudeiro et al., CVPR 2019):
//!
//! ```text
//! audio ─► AudioClip (mono f32, 16 kHz) ─► SpeechEncoder (features, fps × D)
//!   ─► FrameWindows (60 fps, W = 16, zero padded) ─► VocaModel (codes of the 8 styles)
//!   ─► StyleMix (convex weights) ─► linear decoder (vertex offsets) ─► HeadModel (shape, LBS)
//! ```
//!
//! No game engine is involved: the same crate serves the `voca` command, the Bevy plugin and
//! any other engine.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod anim;
pub mod audio;
pub mod baked;
pub mod curves;
pub mod emotion;
pub mod export;
pub mod features;
pub mod head;
mod kernels;
pub mod net;
pub mod npy;
pub mod pipeline;
pub mod presets;
pub mod prosody;
pub mod stream;
#[doc(hidden)]
pub mod testing;
pub mod visemes;
pub mod vrm;

/// The types most users touch.
pub mod prelude {
    pub use crate::anim::CodeClip;
    pub use crate::audio::{AudioClip, AudioError, AudioOptions};
    pub use crate::features::{Features, SpeechEncoder};
    pub use crate::head::{HeadModel, Pose};
    pub use crate::net::{FrameWindows, StyleMix, VocaModel};
    pub use crate::pipeline::Pipeline;
}

/// What computes a network: the speech encoder or the VOCA network.
///
/// The shipped graphs (Whisper's encoder as `voca whisper-convert` writes it, and every VOCA
/// model file) are computed directly, layer by layer ([`Runtime::Native`]); tract, a general
/// ONNX runtime, runs any other encoder graph and is kept as the reference the tests hold the
/// native path to ([`Runtime::Tract`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Runtime {
    /// The network written out for its one graph: the default.
    Native,
    /// tract.
    Tract,
}

/// Sample rate every [`audio::AudioClip`] is converted to.
pub const SAMPLE_RATE: u32 = 16_000;
/// Output frame rate of the network, as in VOCA.
pub const FPS: f32 = 60.0;
/// Window length in feature frames, as in VOCA.
pub const WINDOW: usize = 16;
/// Number of speaking styles (training subjects in the paper).
pub const NUM_STYLES: usize = 8;
/// Size of the latent code the encoder produces.
pub const CODE_DIM: usize = 50;

/// A 64-bit FNV-1a hash of 32-bit words (each as its 4 little-endian bytes): the fingerprints
/// of bake targets and model decoders.
pub(crate) fn fingerprint(words: impl IntoIterator<Item = u32>) -> u64 {
    words.into_iter().flat_map(u32::to_le_bytes).fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// The two frames a time `t` (seconds) falls between in a clip of `frames` frames at `fps` that
/// lasts `duration`, and the weight of the second: `None` before the start, after the end, for
/// a time that is not finite or an empty clip. The one rule by which clips are played.
pub(crate) fn frame_pair(t: f32, fps: f32, duration: f32, frames: usize) -> Option<(usize, usize, f32)> {
    if frames == 0 || !t.is_finite() || t < 0.0 || t > duration {
        return None;
    }
    let x = (t * fps).min((frames - 1) as f32);
    let i0 = x.floor() as usize;
    Some((i0, (i0 + 1).min(frames - 1), x - i0 as f32))
}
