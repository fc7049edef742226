//! Asset types and loaders for the core's model (`.onnx`) and head (`.vhead`) files.

use std::sync::Arc;

use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, LoadContext};
use bevy::prelude::*;

/// A VOCA network, loaded from its `.onnx` file and run by tract.
#[derive(Asset, TypePath, Clone, Debug)]
pub struct VocaModelAsset(pub Arc<voca::net::VocaModel>);

/// A FLAME-format head, loaded from a `.vhead` file.
#[derive(Asset, TypePath, Clone, Debug)]
pub struct HeadAsset(pub Arc<voca::head::HeadModel>);

/// Why a model or head asset failed to load.
#[derive(Debug, thiserror::Error)]
pub enum VocaAssetError {
    /// Reading the bytes failed.
    #[error("reading {path}: {source}")]
    Io {
        /// Asset path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a valid model or head; the message says why.
    #[error("{0}")]
    Invalid(String),
}

/// The asset's path and all its bytes.
async fn read_all(reader: &mut dyn Reader, ctx: &LoadContext<'_>) -> Result<(String, Vec<u8>), VocaAssetError> {
    let path = ctx.path().to_string();
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).await.map_err(|source| VocaAssetError::Io { path: path.clone(), source })?;
    Ok((path, bytes))
}

/// Loads [`VocaModelAsset`] from `.onnx` files written by the project (`voca.onnx` also accepted).
#[derive(Default, TypePath)]
pub struct VocaModelLoader;

impl AssetLoader for VocaModelLoader {
    type Asset = VocaModelAsset;
    type Settings = ();
    type Error = VocaAssetError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<VocaModelAsset, VocaAssetError> {
        let (path, bytes) = read_all(reader, ctx).await?;
        let model = voca::net::VocaModel::from_bytes(&bytes, &path).map_err(|e| VocaAssetError::Invalid(e.to_string()))?;
        Ok(VocaModelAsset(Arc::new(model)))
    }

    fn extensions(&self) -> &[&str] {
        &["onnx", "voca.onnx"]
    }
}

/// Loads [`HeadAsset`] from `.vhead` files.
#[derive(Default, TypePath)]
pub struct HeadLoader;

impl AssetLoader for HeadLoader {
    type Asset = HeadAsset;
    type Settings = ();
    type Error = VocaAssetError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<HeadAsset, VocaAssetError> {
        let (path, bytes) = read_all(reader, ctx).await?;
        let head = voca::head::HeadModel::from_bytes(&bytes, &path).map_err(|e| VocaAssetError::Invalid(e.to_string()))?;
        Ok(HeadAsset(Arc::new(head)))
    }

    fn extensions(&self) -> &[&str] {
        &["vhead"]
    }
}

/// Reads a RON asset: its path (for messages) and its value.
async fn read_ron<T: serde::de::DeserializeOwned>(reader: &mut dyn Reader, ctx: &LoadContext<'_>) -> Result<(String, T), VocaAssetError> {
    let (path, bytes) = read_all(reader, ctx).await?;
    let text = std::str::from_utf8(&bytes).map_err(|_| VocaAssetError::Invalid(format!("{path}: not UTF-8 text")))?;
    let value = ron::from_str(text).map_err(|e| VocaAssetError::Invalid(format!("{path}: {e}")))?;
    Ok((path, value))
}

/// A named speaking-style preset, loaded from a `.style.ron` file:
/// `(name: "calm", weights: (0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0))`.
#[derive(Asset, TypePath, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StylePreset {
    /// Display name.
    pub name: String,
    /// Weights over the model's 8 styles (normalised when used).
    pub weights: [f32; voca::NUM_STYLES],
}

/// Loads [`StylePreset`] from `.style.ron` files.
#[derive(Default, TypePath)]
pub struct StylePresetLoader;

impl AssetLoader for StylePresetLoader {
    type Asset = StylePreset;
    type Settings = ();
    type Error = VocaAssetError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<StylePreset, VocaAssetError> {
        let (path, preset): (String, StylePreset) = read_ron(reader, ctx).await?;
        voca::net::StyleMix::new(&preset.weights).map_err(|e| VocaAssetError::Invalid(format!("{path}: {e}")))?;
        Ok(preset)
    }

    fn extensions(&self) -> &[&str] {
        &["style.ron"]
    }
}

/// Names of a character's morph targets for ARKit shapes that it spells differently, loaded from
/// an `.arkit.ron` file: `(names: {"jawOpen": "Mouth_Open", "mouthClose": "Lips_Together"})`.
/// Shapes not listed are matched by their ARKit name (ignoring case).
#[derive(Asset, TypePath, Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ArkitMapping {
    /// ARKit name → the character's morph-target name.
    #[serde(default)]
    pub names: std::collections::BTreeMap<String, String>,
}

/// Loads [`ArkitMapping`] from `.arkit.ron` files.
#[derive(Default, TypePath)]
pub struct ArkitMappingLoader;

impl AssetLoader for ArkitMappingLoader {
    type Asset = ArkitMapping;
    type Settings = ();
    type Error = VocaAssetError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<ArkitMapping, VocaAssetError> {
        Ok(read_ron(reader, ctx).await?.1)
    }

    fn extensions(&self) -> &[&str] {
        &["arkit.ron"]
    }
}

/// A baked voice line: the face motion `voca bake … -o line.glb` wrote, read back from the
/// bake's `.glb` (its morph targets and the weights of its `speech` animation), or the weights
/// alone from a curve file (`voca bake … -o line.vcurve`, [`voca::curves`]). Played through a
/// [`crate::talk::BakedLine`], it needs no inference at run time; a `.glb` needs no model
/// either, code curves play through the head's model's decoder, ARKit curves need nothing.
///
/// Load it by type, so the path stays the one Bevy's glTF loader also reads:
/// `let clip: Handle<BakedClip> = assets.load("voice/line.glb");`
#[derive(Asset, TypePath, Clone, Debug)]
pub struct BakedClip {
    /// The bake.
    pub clip: Arc<voca::baked::BakedClip>,
    /// [`voca::baked::BakedClip::targets_fingerprint`], computed once at load: bakes of one
    /// model on one head share their faces' meshes.
    pub fingerprint: u64,
}

impl BakedClip {
    /// Wraps a bake read by the core.
    pub fn new(clip: voca::baked::BakedClip) -> Self {
        let fingerprint = clip.targets_fingerprint();
        BakedClip { clip: Arc::new(clip), fingerprint }
    }
}

/// Loads [`BakedClip`] from `.glb` bakes and `.vcurve` curve files. It claims no extension
/// that Bevy's glTF loader uses (only `.voca.glb` and `.vcurve`), so ask for the type:
/// `assets.load::<BakedClip>("x.glb")`.
#[derive(Default, TypePath)]
pub struct BakedClipLoader;

impl AssetLoader for BakedClipLoader {
    type Asset = BakedClip;
    type Settings = ();
    type Error = VocaAssetError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<BakedClip, VocaAssetError> {
        let (path, bytes) = read_all(reader, ctx).await?;
        let curves = path.to_ascii_lowercase().ends_with(".vcurve");
        let clip = if curves { voca::curves::read_curves(&bytes, &path) } else { voca::baked::BakedClip::from_glb(&bytes, &path) };
        Ok(BakedClip::new(clip.map_err(|e| VocaAssetError::Invalid(e.to_string()))?))
    }

    fn extensions(&self) -> &[&str] {
        &["voca.glb", "vcurve"]
    }
}
