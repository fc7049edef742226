//! Curve files (`.vcurve`: an `.npz` of `meta.json` and f16 weights).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voca::curves::read_curves(data, "fuzz.vcurve");
});
