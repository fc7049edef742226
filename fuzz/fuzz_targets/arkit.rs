//! ARKit mappings (`.arkit.ron`), read as the plugin's loader reads them.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voca::presets::ArkitMapping::from_ron(data, "fuzz.arkit.ron");
});
