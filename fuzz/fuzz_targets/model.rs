//! Models (`.onnx`): the protobuf, the metadata and the shape checks; only a model that passes
//! them is rebuilt by the project's own writer and handed to tract.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voca::net::VocaModel::from_bytes(data, "fuzz.onnx");
});
