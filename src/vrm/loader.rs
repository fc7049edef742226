//! The `.vrm` asset loader: Bevy's own glTF loader for the scenes, meshes and materials, and
//! [`voca::vrm::VrmAvatar`] for the `VRMC_vrm` extension, as the labelled [`VrmAsset`].

use std::sync::Arc;

use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, LoadContext};
use bevy::gltf::convert_coordinates::GltfConvertCoordinates;
use bevy::gltf::extensions::GltfExtensionHandlers;
use bevy::gltf::{DefaultGltfImageSampler, Gltf, GltfError, GltfLoader, GltfLoaderSettings, GltfSkinnedMeshBoundsPolicy};
use bevy::image::{CompressedImageFormatSupport, CompressedImageFormats};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use voca::vrm::{VrmAvatar, VrmError};

/// The label of a `.vrm`'s [`VrmAsset`]: `assets.load("avatar.vrm#VRMC_vrm")`.
pub const VRM_LABEL: &str = "VRMC_vrm";

/// A VRM 1.0 avatar's expressions, humanoid bones and look-at settings, read from its
/// `VRMC_vrm` extension (`avatar.vrm#VRMC_vrm`).
#[derive(Asset, TypePath, Clone, Debug)]
pub struct VrmAsset(pub Arc<VrmAvatar>);

/// Why a `.vrm` did not load.
#[derive(Debug, thiserror::Error)]
pub enum VrmLoadError {
    /// Reading the file failed.
    #[error("reading the avatar: {0}")]
    Io(#[from] std::io::Error),
    /// The `VRMC_vrm` extension is missing or wrong (a VRM 0.x file, a plain glTF, a bad bind).
    #[error("{0}")]
    Vrm(#[from] VrmError),
    /// Bevy's glTF loader refused the file.
    #[error("{0}")]
    Gltf(#[from] GltfError),
}

#[derive(TypePath)]
pub(crate) struct VrmLoader {
    gltf: GltfLoader,
}

impl AssetLoader for VrmLoader {
    type Asset = Gltf;
    type Settings = GltfLoaderSettings;
    type Error = VrmLoadError;

    async fn load(&self, reader: &mut dyn Reader, settings: &GltfLoaderSettings, cx: &mut LoadContext<'_>) -> Result<Gltf, VrmLoadError> {
        let mut bytes = Vec::new();
        reader.read_to_end(&mut bytes).await?;
        let avatar = VrmAvatar::from_bytes(&bytes)?;
        cx.add_labeled_asset(VRM_LABEL, VrmAsset(Arc::new(avatar)));
        Ok(GltfLoader::load_gltf(&self.gltf, &bytes, cx, settings).await?)
    }

    fn extensions(&self) -> &[&str] {
        &["vrm"]
    }
}

/// Registers [`VrmLoader`], built as Bevy's `GltfPlugin` builds its loader (same extension
/// handlers, image sampler and compressed formats).
pub(super) fn register(app: &mut App) {
    let world = app.world();
    let (Some(handlers), Some(sampler)) = (world.get_resource::<GltfExtensionHandlers>(), world.get_resource::<DefaultGltfImageSampler>())
    else {
        warn!("bevy_voca: VRM avatars need Bevy's GltfPlugin added before VocaPlugin (DefaultPlugins has it): .vrm files will not load");
        return;
    };
    let gltf = GltfLoader {
        supported_compressed_formats: world.get_resource::<CompressedImageFormatSupport>().map_or(CompressedImageFormats::NONE, |r| r.0),
        custom_vertex_attributes: HashMap::default(),
        default_sampler: sampler.get_internal(),
        default_convert_coordinates: GltfConvertCoordinates::default(),
        extensions: handlers.0.clone(),
        default_skinned_mesh_bounds_policy: GltfSkinnedMeshBoundsPolicy::default(),
    };
    app.register_asset_loader(VrmLoader { gltf });
}
