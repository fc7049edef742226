//! A synthetic VOCASET for training bevy_voca's VOCA network.
//!
//! No 4D scans of people speaking can be had, so the corpus is made: text is spoken by TTS
//! voices that report exact phone timings ([`tts`], [`voices`]), an articulatory teacher turns the
//! phones into ARKit-52 face weights on the default head at 60 fps ([`teacher`]), in eight speaking
//! styles ([`styles`]), and the generator ([`corpus`]) writes audio, phones, weights and a manifest
//! with speaker-disjoint splits; [`vocaset`] exports any subset to the VOCASET layout and reads
//! that layout memory-mapped.
//!
//! Nothing here links a GPL library: eSpeak NG runs through a separate helper program
//! (`tools/espeak-phonemes`), flite and festival as their own programs.
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod augment;
pub mod corpus;
pub mod curves;
pub mod emotions;
pub mod fixture;
pub mod metrics;
pub mod phones;
pub mod styles;
pub mod teacher;
pub mod text;
pub mod timing;
pub mod tts;
pub mod vocaset;
pub mod voices;

pub use phones::{Engine, Phone};
pub use styles::Style;
pub use teacher::Teacher;
pub use timing::PhoneSeg;
pub use tts::{Engines, Prosody, Utterance, Voice};
