//! bevy_voca with the fewest features: Bevy without its default features, bevy_voca without an
//! audio backend (`default-features = false, features = ["embedded-assets"]`). A game like this
//! feeds its voice lines as streams (its own audio engine, a TTS engine) and plays baked lines;
//! the test beside this file runs one.
#![forbid(unsafe_code)]

use bevy::prelude::*;
use bevy_voca::prelude::*;

/// A headless app with bevy_voca: the least a game needs to run it.
pub fn app() -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default(), TransformPlugin, bevy::mesh::MeshPlugin, VocaPlugin::default()));
    app
}
