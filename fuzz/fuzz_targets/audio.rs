//! Audio: WAV in all its encodings, OGG Vorbis, MP3, FLAC, and bytes with no container. The
//! first byte picks the extension hint the reader is given (none, wav, ogg, mp3, flac, raw),
//! the rest is the file. Lines are capped at 30 s, as a game caps them.
#![no_main]

use libfuzzer_sys::fuzz_target;
use voca::audio::{AudioClip, AudioOptions};

const HINTS: [Option<&str>; 6] = [None, Some("wav"), Some("ogg"), Some("mp3"), Some("flac"), Some("raw")];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, file)) = data.split_first() else { return };
    let opts = AudioOptions { max_seconds: 30.0, ..Default::default() };
    if let Ok(clip) = AudioClip::from_bytes(file, HINTS[pick as usize % HINTS.len()], &opts) {
        assert!(clip.samples.iter().all(|s| s.is_finite()), "non-finite samples out of the reader");
        assert!(clip.duration() <= 30.5, "a clip over the 30 s cap: {} s", clip.duration());
    }
});
