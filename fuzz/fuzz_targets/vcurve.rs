//! Curve files (`.vcurve`: an `.npz` of `meta.json` and f16 weights).
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("vcurve", data));
