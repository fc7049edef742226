//! Models (`.onnx`), the project's own part of reading one: the protobuf, the metadata and the
//! shape checks, then the rewrite as tract's runtime graph; tract never sees the input (the
//! `model` target runs the whole load, as a game loads a model).
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("onnx", data));
