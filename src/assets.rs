//! The core's files as Bevy assets: the model (`.onnx`), the head (`.vhead`) and baked lines
//! (`.glb` bakes, `.vcurve` curve files), their loaders, and [`VocaAssets`], the system
//! parameter that the line and face systems read them through.

use std::sync::Arc;

use bevy::asset::io::Reader;
use bevy::asset::{AssetLoadError, AssetLoader, LoadContext};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;

use crate::error::{AssetLabel, AssetRole, SpeechError};

/// A VOCA network, loaded from its `.onnx` file and run by tract.
#[derive(Asset, TypePath, Clone, Debug)]
pub struct VocaModelAsset(pub Arc<voca::net::VocaModel>);

/// A FLAME-format head, loaded from a `.vhead` file.
#[derive(Asset, TypePath, Clone, Debug)]
pub struct HeadAsset(pub Arc<voca::head::HeadModel>);

/// The asset's path and all its bytes.
async fn read_all(reader: &mut dyn Reader, ctx: &LoadContext<'_>) -> Result<(String, Vec<u8>), SpeechError> {
    let path = ctx.path().to_string();
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).await.map_err(|source| SpeechError::Io { path: path.clone(), source })?;
    Ok((path, bytes))
}

/// Loads [`VocaModelAsset`] from `.onnx` files written by the project (`voca.onnx` also accepted).
#[derive(Default, TypePath)]
pub(crate) struct VocaModelLoader;

impl AssetLoader for VocaModelLoader {
    type Asset = VocaModelAsset;
    type Settings = ();
    type Error = SpeechError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<VocaModelAsset, SpeechError> {
        let (path, bytes) = read_all(reader, ctx).await?;
        let model = voca::net::VocaModel::from_bytes(&bytes, &path)?;
        Ok(VocaModelAsset(Arc::new(model)))
    }

    fn extensions(&self) -> &[&str] {
        &["onnx", "voca.onnx"]
    }
}

/// Loads [`HeadAsset`] from `.vhead` files.
#[derive(Default, TypePath)]
pub(crate) struct HeadLoader;

impl AssetLoader for HeadLoader {
    type Asset = HeadAsset;
    type Settings = ();
    type Error = SpeechError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<HeadAsset, SpeechError> {
        let (path, bytes) = read_all(reader, ctx).await?;
        let head = voca::head::HeadModel::from_bytes(&bytes, &path)?;
        Ok(HeadAsset(Arc::new(head)))
    }

    fn extensions(&self) -> &[&str] {
        &["vhead"]
    }
}

/// Reads a RON asset (a style preset, an ARKit mapping) through the core's reader of its kind.
pub(crate) async fn read_ron<T>(
    reader: &mut dyn Reader,
    ctx: &LoadContext<'_>,
    read: impl FnOnce(&[u8], &str) -> Result<T, voca::presets::PresetError>,
) -> Result<T, SpeechError> {
    let (path, bytes) = read_all(reader, ctx).await?;
    Ok(read(&bytes, &path)?)
}

/// A baked voice line: the face motion `voca bake … -o line.glb` wrote, read back from the
/// bake's `.glb` (its morph targets and the weights of its `speech` animation), or the weights
/// alone from a curve file (`voca bake … -o line.vcurve`, [`voca::curves`]). Played through a
/// [`crate::BakedLine`], it needs no inference at run time; a `.glb` needs no model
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
pub(crate) struct BakedClipLoader;

impl AssetLoader for BakedClipLoader {
    type Asset = BakedClip;
    type Settings = ();
    type Error = SpeechError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<BakedClip, SpeechError> {
        let (path, bytes) = read_all(reader, ctx).await?;
        let curves = path.to_ascii_lowercase().ends_with(".vcurve");
        let clip = if curves { voca::curves::read_curves(&bytes, &path) } else { voca::baked::BakedClip::from_glb(&bytes, &path) };
        Ok(BakedClip::new(clip?))
    }

    fn extensions(&self) -> &[&str] {
        &["voca.glb", "vcurve"]
    }
}

/// The assets the line and face systems read, and the asset server's word on their loads.
#[derive(SystemParam)]
pub(crate) struct VocaAssets<'w> {
    /// Loaded models.
    pub(crate) models: Res<'w, Assets<VocaModelAsset>>,
    /// Loaded heads.
    pub(crate) heads: Res<'w, Assets<HeadAsset>>,
    /// Loaded baked lines.
    pub(crate) baked: Res<'w, Assets<BakedClip>>,
    /// The asset server.
    pub(crate) server: Res<'w, AssetServer>,
}

impl VocaAssets<'_> {
    /// Why an asset's load failed, if it did (a missing file, bad data).
    pub(crate) fn load_error<A: Asset>(&self, handle: &Handle<A>) -> Option<Arc<AssetLoadError>> {
        match self.server.get_load_state(handle.id()) {
            Some(bevy::asset::LoadState::Failed(e)) => Some(e),
            _ => None,
        }
    }

    /// Whether an asset's load failed.
    pub(crate) fn failed<A: Asset>(&self, handle: &Handle<A>) -> bool {
        self.load_error(handle).is_some()
    }

    /// The error of an asset whose load failed, naming it.
    pub(crate) fn not_loaded<A: Asset>(&self, role: AssetRole, handle: &Handle<A>) -> Option<SpeechError> {
        self.load_error(handle).map(|source| SpeechError::NotLoaded { role, path: label(handle), source: Some(source) })
    }
}

/// An asset's path for messages.
pub(crate) fn label<A: Asset>(handle: &Handle<A>) -> AssetLabel {
    AssetLabel(handle.path().map(|p| p.clone_owned()))
}

/// The core's assets and their loaders.
pub(crate) fn plugin(app: &mut App) {
    app.init_asset::<VocaModelAsset>()
        .init_asset::<HeadAsset>()
        .init_asset::<BakedClip>()
        .init_asset_loader::<VocaModelLoader>()
        .init_asset_loader::<HeadLoader>()
        .init_asset_loader::<BakedClipLoader>();
}
