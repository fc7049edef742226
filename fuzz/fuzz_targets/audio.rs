//! Audio: WAV in all its encodings, OGG Vorbis, MP3, FLAC, and bytes with no container (the
//! first byte picks the extension hint).
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("audio", data));
