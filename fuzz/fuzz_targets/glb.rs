//! Baked lines (`.glb`): the glTF container, its morph targets and its `speech` animation.
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("glb", data));
