//! The shipped default model, head and demo line as embedded assets (the default
//! `embedded-assets` feature, bytes from the `voca-assets` crate): a game needs no asset file
//! for them. The Whisper encoder the default model reads is built in too (see
//! [`crate::ClipCache`]'s encoders).

use std::path::{Path, PathBuf};

use bevy::asset::io::embedded::EmbeddedAssetRegistry;
use bevy::prelude::*;

/// The default model: `assets.load(bevy_voca::embedded::MODEL)`.
pub const MODEL: &str = "embedded://bevy_voca/models/voca-default.onnx";
/// The live model (low latency for live speech, `docs/model.md`): `assets.load(bevy_voca::embedded::LIVE_MODEL)`.
pub const LIVE_MODEL: &str = "embedded://bevy_voca/models/voca-live.onnx";
/// The default head, in the default model's topology.
pub const HEAD: &str = "embedded://bevy_voca/heads/default.vhead";
/// A demo voice line (16 kHz WAV, "My mom baked a big apple pie. Father, pass the paper map,
/// please."), a sound of either audio backend.
pub const DEMO_LINE: &str = "embedded://bevy_voca/voice/demo.wav";

/// The bytes of an embedded file, by its path (one of [`MODEL`], [`LIVE_MODEL`], [`HEAD`], [`DEMO_LINE`]): for a
/// game that reads them itself, say to push the demo line into a [`crate::VoiceStream`].
pub fn bytes(path: &str) -> Option<&'static [u8]> {
    FILES.iter().find(|(p, _)| *p == path).map(|(_, b)| *b)
}

const FILES: [(&str, &[u8]); 4] =
    [(MODEL, voca_assets::MODEL), (LIVE_MODEL, voca_assets::LIVE_MODEL), (HEAD, voca_assets::HEAD), (DEMO_LINE, voca_assets::DEMO_LINE)];

/// Registers the embedded files (with the embedded asset source that Bevy's `AssetPlugin` adds).
pub(crate) fn plugin(app: &mut App) {
    let Some(registry) = app.world().get_resource::<EmbeddedAssetRegistry>() else {
        warn!("bevy_voca: add VocaPlugin after AssetPlugin (DefaultPlugins): the built-in model, head and demo line are not registered");
        return;
    };
    for (path, bytes) in FILES {
        let asset_path = path.strip_prefix("embedded://").unwrap_or(path);
        registry.insert_asset(PathBuf::from(asset_path), Path::new(asset_path), bytes);
    }
}
