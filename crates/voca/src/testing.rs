//! For tests that need data or a tool a machine may not have (a Debian package of recordings,
//! a TTS engine, Xvfb, the glTF validator): on a developer's machine such a test skips with a
//! message; in CI (`CI=true`) it fails and names what is missing, so a green run cannot hide a
//! test that never ran.
//!
//! Also the fuzz targets' one body ([`fuzz_input`]), shared by `fuzz/` and the tests that replay
//! its corpus.

/// Whether this run is CI's (`CI=true`), where nothing may be skipped.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Reports that `what` is missing: panics under `CI=true`, naming it; elsewhere prints that the
/// test is skipped. Call it, then return from the test.
#[track_caller]
pub fn missing(what: impl std::fmt::Display) {
    if in_ci() {
        panic!("CI=true and this test cannot run: {what} (CI must not pass by skipping)");
    }
    eprintln!("skipping: {what}");
}

/// The readers a fuzz target runs, by target name (`fuzz/fuzz_targets/NAME.rs`).
/// `model` is the whole load (the checks, then the directly computed network laid out, as a
/// game loads a model); `onnx` is the checks and the rewrite as tract's runtime graph.
pub const FUZZ_TARGETS: [&str; 9] = ["audio", "vhead", "model", "onnx", "vcurve", "glb", "style", "arkit", "vrm"];

/// One input through the reader of fuzz target `target`, with the invariants a reader that
/// accepts it must keep; panics on a broken one (and on an unknown target). The audio target's
/// first byte picks the extension hint (none, wav, ogg, mp3, flac, raw) and lines are capped at
/// 30 s, as a game caps them.
pub fn fuzz_input(target: &str, data: &[u8]) {
    const HINTS: [Option<&str>; 6] = [None, Some("wav"), Some("ogg"), Some("mp3"), Some("flac"), Some("raw")];
    match target {
        "audio" => {
            let Some((&pick, file)) = data.split_first() else { return };
            let opts = crate::audio::AudioOptions { max_seconds: 30.0, ..Default::default() };
            if let Ok(clip) = crate::audio::AudioClip::from_bytes(file, HINTS[pick as usize % HINTS.len()], &opts) {
                assert!(clip.samples.iter().all(|s| s.is_finite()), "non-finite samples out of the reader");
                assert!(clip.duration() <= 30.5, "a clip over the 30 s cap: {} s", clip.duration());
            }
        }
        "vhead" => drop(crate::head::HeadModel::from_bytes(data, "fuzz.vhead")),
        "model" => drop(crate::net::VocaModel::from_bytes(data, "fuzz.onnx")),
        "onnx" => {
            if let Ok(weights) = crate::net::VocaWeights::from_onnx_bytes(data) {
                drop(weights.to_styles_onnx());
            }
        }
        "vcurve" => drop(crate::curves::read_curves(data, "fuzz.vcurve")),
        "glb" => drop(crate::baked::BakedClip::from_glb(data, "fuzz.glb")),
        "style" => {
            if let Ok(preset) = crate::presets::StylePreset::from_ron(data, "fuzz.style.ron") {
                // a preset that reads is a convex mix
                let mix = preset.mix().expect("a preset that reads has valid weights");
                let sum: f32 = mix.weights().iter().sum();
                assert!((sum - 1.0).abs() < 1e-4 && mix.weights().iter().all(|w| *w >= 0.0), "not convex: {:?}", mix.weights());
            }
        }
        "arkit" => drop(crate::presets::ArkitMapping::from_ron(data, "fuzz.arkit.ron")),
        "vrm" => {
            if let Ok(avatar) = crate::vrm::VrmAvatar::from_bytes(data) {
                // every expression at once, half and full: finite weights on targets that exist
                for w in [0.5f32, 1.0] {
                    let weights: Vec<(&str, f32)> = avatar.expressions.iter().map(|e| (e.name.as_str(), w)).collect();
                    for m in avatar.morph_weights(&weights) {
                        assert!(m.weight.is_finite(), "a non-finite morph weight from finite expression weights");
                        assert!(m.index < avatar.morph_counts[m.node], "a bind past its mesh's morph targets");
                    }
                }
            }
        }
        other => panic!("no fuzz target {other}"),
    }
}

#[cfg(all(test, not(feature = "tract")))]
mod tests {
    #[test]
    fn the_tests_against_tract_are_built() {
        // tests/net.rs and tests/whisper.rs need the feature (`required-features`): without it
        // they are not built at all, so a run without it must not pass in CI
        super::missing(
            "the `tract` feature: tests/net.rs and tests/whisper.rs, the native network and encoder against tract, \
             are built only with it (cargo test --features tract)",
        );
    }
}
