//! Speaking-style presets (`.style.ron`), read as the plugin's loader reads them.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(preset) = voca::presets::StylePreset::from_ron(data, "fuzz.style.ron") {
        // a preset that reads is a convex mix
        let mix = preset.mix().expect("a preset that reads has valid weights");
        let sum: f32 = mix.weights().iter().sum();
        assert!((sum - 1.0).abs() < 1e-4 && mix.weights().iter().all(|w| *w >= 0.0), "not convex: {:?}", mix.weights());
    }
});
