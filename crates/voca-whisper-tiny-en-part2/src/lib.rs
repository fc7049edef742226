//! Half 2 of 2 of the bytes of bevy_voca's Whisper tiny.en encoder; `voca_assets::whisper_tiny_en`
//! joins the halves (this crate is not meant to be used alone).
#![no_std]
#![forbid(unsafe_code)]

/// Bytes of the encoder's ONNX file, half 2 of 2 (the other half is in `voca-whisper-tiny-en-part1`).
pub const BYTES: &[u8] = include_bytes!("../whisper-tiny.en.onnx.part2");
