//! Heads (`.vhead`): the FLAME-format head reader.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voca::head::HeadModel::from_bytes(data, "fuzz.vhead");
});
