//! Models (`.onnx`): the protobuf, the metadata and the shape checks; only a model that passes
//! them is laid out for the directly computed network, as a game loads it.
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("model", data));
