//! VRM 1.0 avatars (`.vrm`, or a glTF JSON file), read as the plugin's `.vrm` loader reads their
//! `VRMC_vrm` extension, then every expression applied.
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("vrm", data));
