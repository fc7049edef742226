//! Baked lines (`.glb`): the glTF container, its morph targets and its `speech` animation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voca::baked::BakedClip::from_glb(data, "fuzz.glb");
});
