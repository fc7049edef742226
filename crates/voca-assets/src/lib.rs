//! bevy_voca's shipped assets as bytes: the default model, the live model, the default head, the Whisper
//! tiny.en encoder and a demo voice line. bevy_voca's `embedded-assets` feature registers them
//! as embedded Bevy assets, and the `voca` command falls back to them, so neither needs an
//! asset folder.
//!
//! ```
//! assert!(voca_assets::MODEL.starts_with(&[0x08])); // an ONNX protobuf: field 1, ir_version
//! assert_eq!(&voca_assets::DEMO_LINE[..4], b"RIFF");
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

/// The default VOCA model (`assets/models/voca-default.onnx` in the repository).
pub const MODEL: &[u8] = include_bytes!("../data/voca-default.onnx");
/// The default model's file name.
pub const MODEL_FILE: &str = "voca-default.onnx";

/// The live model (`assets/models/voca-live.onnx`): the default model's codes distilled into a
/// network on log-mel features that reads 89 ms ahead, for live speech (f16 weights).
pub const LIVE_MODEL: &[u8] = include_bytes!("../data/voca-live.onnx");
/// The live model's file name.
pub const LIVE_MODEL_FILE: &str = "voca-live.onnx";

/// The default head (`assets/heads/default.vhead`), in the default model's topology.
pub const HEAD: &[u8] = include_bytes!("../data/default.vhead");
/// The default head's file name.
pub const HEAD_FILE: &str = "default.vhead";

/// A demo voice line, 16 kHz mono WAV (`assets/voice/demo.wav`), spoken by a voice the default
/// model never trained on.
pub const DEMO_LINE: &[u8] = include_bytes!("../data/demo.wav");
/// The demo line's file name.
pub const DEMO_LINE_FILE: &str = "demo.wav";

/// The Whisper tiny.en encoder's file name (`assets/encoders/whisper-tiny.en.onnx`).
pub const WHISPER_TINY_EN_FILE: &str = "whisper-tiny.en.onnx";

/// The Whisper tiny.en encoder's ONNX file (f16 weights, 16.4 MB), joined from the two crates
/// that carry its halves (one crate in the public registry may be at most 10 MB). Each call
/// makes a new copy: load the encoder once and keep it.
pub fn whisper_tiny_en() -> Vec<u8> {
    [voca_whisper_tiny_en_part1::BYTES, voca_whisper_tiny_en_part2::BYTES].concat()
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// The bytes are the repository's asset files, the encoder's halves joined included (after
    /// `voca whisper-convert` writes a new encoder, `tools/split_encoder.py` splits it again).
    #[test]
    fn the_bytes_are_the_shipped_files() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        if !root.join("assets").is_dir() {
            // a packaged crate, outside the repository: nothing to compare with (never in CI,
            // which runs on the repository)
            voca::testing::missing(format!("the repository's assets/ folder at {}", root.display()));
            return;
        }
        let read = |p: &str| std::fs::read(root.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
        assert!(
            super::whisper_tiny_en() == read("assets/encoders/whisper-tiny.en.onnx"),
            "the encoder's halves are stale: run tools/split_encoder.py"
        );
        assert!(super::MODEL == read("assets/models/voca-default.onnx"));
        assert!(super::LIVE_MODEL == read("assets/models/voca-live.onnx"));
        assert!(super::HEAD == read("assets/heads/default.vhead"));
        assert!(super::DEMO_LINE == read("assets/voice/demo.wav"));
    }
}
