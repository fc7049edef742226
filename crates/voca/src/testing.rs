//! For tests that need data or a tool a machine may not have (a Debian package of recordings,
//! a TTS engine, Xvfb, the glTF validator): on a developer's machine such a test skips with a
//! message; in CI (`CI=true`) it fails and names what is missing, so a green run cannot hide a
//! test that never ran.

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
