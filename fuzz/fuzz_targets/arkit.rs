//! ARKit mappings (`.arkit.ron`), read as the plugin's loader reads them.
//! The body is `voca::testing::fuzz_input`, which the tests also replay the corpus through.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| voca::testing::fuzz_input("arkit", data));
