//! # bevy_voca
//!
//! Audio-driven 3D face animation for Bevy, after VOCA (Cudeiro et al., CVPR 2019).
//!
//! This crate is the thin ECS layer; the algorithms live in the engine-agnostic [`voca`]
//! core (audio decoding, speech features, the network, the FLAME-format head model), which
//! is re-exported here.
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_voca::prelude::*;
//!
//! App::new()
//!     .add_plugins((DefaultPlugins, VocaPlugin::default()))
//!     .run();
//! ```
//!
//! A head talks when it has a [`TalkingHead`](talk::TalkingHead) (model and head assets) and a
//! [`VoiceLine`](talk::VoiceLine) (a bevy_kira_audio sound, and optionally its playing
//! instance): the plugin reads the sound's samples, computes features and the network for all
//! 8 styles on the [`AsyncComputeTaskPool`](bevy::tasks::AsyncComputeTaskPool), caches the clip
//! per sound and model, and drives the face from the playback position.
#![deny(unsafe_code)]
#![warn(missing_docs)]

use bevy::prelude::*;
use serde::{Deserialize, Serialize};

pub mod arkit;
pub mod assets;
pub mod talk;
pub mod voice_stream;

pub use voca;

/// The types most users touch.
pub mod prelude {
    pub use crate::arkit::{ArkitBinding, ArkitFace};
    pub use crate::assets::{ArkitMapping, StylePreset};
    pub use crate::assets::{BakedClip, HeadAsset, VocaModelAsset};
    pub use crate::talk::{
        BakedLine, ClipCache, FaceCode, FaceShape, HeadPose, IdleLife, SpeechClock, SpeechFailed, SpeechFinished, SpeechReady,
        SpeechStarted, TalkingHead, VoiceLine,
    };
    pub use crate::voice_stream::VoiceStream;
    pub use crate::{SpeakingStyle, StyleFromPreset, VocaPlugin, VocaSettings, VocaSystems};
    pub use voca::stream::StreamOptions;
}

/// Plugin settings: which model and head to use by default.
#[derive(Resource, Reflect, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[reflect(Resource)]
pub struct VocaSettings {
    /// Default model, an asset path (`.onnx`).
    pub model: String,
    /// Default head, an asset path (`.vhead`).
    pub head: String,
    /// Longest voice line accepted, seconds.
    pub max_line_seconds: f32,
}

impl Default for VocaSettings {
    fn default() -> Self {
        VocaSettings { model: "models/voca-default.onnx".into(), head: "heads/default.vhead".into(), max_line_seconds: 600.0 }
    }
}

impl VocaSettings {
    /// Reads settings from RON text.
    pub fn from_ron(text: &str) -> Result<Self, ron::error::SpannedError> {
        ron::from_str(text)
    }
}

/// A speaking style: convex weights over the model's 8 styles. Changing it at run time needs
/// no new inference (clips keep the codes of all 8 styles).
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[reflect(Component)]
pub struct SpeakingStyle {
    /// One non-negative weight per style; normalised when used.
    pub weights: [f32; voca::NUM_STYLES],
}

impl Default for SpeakingStyle {
    fn default() -> Self {
        SpeakingStyle::one_hot(0)
    }
}

impl SpeakingStyle {
    /// Style `k` alone (clamped to the 8 styles).
    pub fn one_hot(k: usize) -> Self {
        let mut weights = [0.0; voca::NUM_STYLES];
        weights[k.min(voca::NUM_STYLES - 1)] = 1.0;
        SpeakingStyle { weights }
    }

    /// The validated convex mix, or the first style (with a warning) if the weights are invalid.
    pub fn mix(&self) -> voca::net::StyleMix {
        voca::net::StyleMix::new(&self.weights).unwrap_or_else(|e| {
            warn!("invalid speaking style {:?}: {e}; using style 0", self.weights);
            voca::net::StyleMix::default()
        })
    }
}

/// Sets a head's [`SpeakingStyle`] from a preset asset once it has loaded (and again whenever
/// the handle changes).
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct StyleFromPreset(pub Handle<assets::StylePreset>);

fn apply_style_presets(presets: Res<Assets<assets::StylePreset>>, mut heads: Query<(&StyleFromPreset, &mut SpeakingStyle)>) {
    for (preset, mut style) in &mut heads {
        if let Some(p) = presets.get(&preset.0)
            && style.weights != p.weights
        {
            style.weights = p.weights;
        }
    }
}

/// The set of all of bevy_voca's systems (in `Update`, chained: lines and inference, clocks,
/// sampling the face, idle life, building faces, morph weights, joints). Order your own systems
/// around it, e.g. `.before(VocaSystems)` to set a [`talk::SpeechClock`] or a
/// [`talk::HeadPose`] for this frame, `.after(VocaSystems)` to override a joint.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub struct VocaSystems;

/// Adds bevy_voca's settings and types to an app.
#[derive(Default)]
pub struct VocaPlugin {
    /// Settings inserted as a resource (unless the app already has one).
    pub settings: VocaSettings,
}

impl Plugin for VocaPlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<VocaSettings>() {
            app.insert_resource(self.settings.clone());
        }
        app.register_type::<VocaSettings>()
            .register_type::<SpeakingStyle>()
            .register_type::<talk::TalkingHead>()
            .register_type::<talk::FaceShape>()
            .register_type::<talk::VoiceLine>()
            .register_type::<talk::SpeechClock>()
            .register_type::<talk::FaceCode>()
            .register_type::<talk::HeadPose>()
            .register_type::<talk::IdleLife>()
            .init_asset::<assets::VocaModelAsset>()
            .init_asset::<assets::HeadAsset>()
            .init_asset_loader::<assets::VocaModelLoader>()
            .init_asset_loader::<assets::HeadLoader>()
            .register_type::<arkit::ArkitFace>()
            .init_asset::<assets::ArkitMapping>()
            .init_asset_loader::<assets::ArkitMappingLoader>()
            .init_asset::<assets::StylePreset>()
            .init_asset_loader::<assets::StylePresetLoader>()
            .register_type::<StyleFromPreset>()
            .init_resource::<talk::ClipCache>()
            .init_resource::<talk::SharedFaces>()
            .register_type::<talk::BakedLine>()
            .init_asset::<assets::BakedClip>()
            .init_asset_loader::<assets::BakedClipLoader>()
            .add_systems(
                Update,
                (
                    apply_style_presets,
                    talk::refresh_changed_assets,
                    talk::reset_lines,
                    voice_stream::reset_streams,
                    talk::run_lines,
                    voice_stream::run_streams,
                    talk::advance_clocks,
                    talk::sample_faces,
                    talk::idle_life,
                    talk::build_faces,
                    talk::write_weights,
                    arkit::bind_arkit,
                    arkit::write_arkit,
                    talk::apply_pose,
                )
                    .chain()
                    .in_set(VocaSystems),
            );
    }
}

#[cfg(test)]
mod tests_baked;
#[cfg(test)]
mod tests_stream;
#[cfg(test)]
mod tests_talk;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plugin_builds_headless_and_keeps_user_settings() {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, AssetPlugin::default()));
        let custom = VocaSettings { model: "models/mine.onnx".into(), ..Default::default() };
        app.insert_resource(custom.clone());
        app.add_plugins(VocaPlugin::default());
        app.update();
        assert_eq!(app.world().resource::<VocaSettings>(), &custom);
        let e = app.world_mut().spawn(SpeakingStyle::one_hot(3)).id();
        app.update();
        assert_eq!(app.world().get::<SpeakingStyle>(e).unwrap().mix().weights()[3], 1.0);
    }

    /// A `.glb` bake of the toy head loads with Bevy's own glTF loader (headless: no window,
    /// no GPU) and its `speech` clip, played by an `AnimationPlayer`, drives the mesh node's
    /// `MorphWeights` to the baked codes.
    /// A headless app with Bevy's glTF loader (and bevy_voca when `voca`) that has loaded `bytes`
    /// as `toy.glb`.
    fn gltf_app(bytes: Vec<u8>, voca: bool) -> (App, Handle<bevy::gltf::Gltf>) {
        use std::path::Path;
        use std::time::Duration;

        use bevy::animation::AnimationPlugin;
        use bevy::asset::io::memory::{Dir, MemoryAssetReader};
        use bevy::asset::io::{AssetSourceBuilder, AssetSourceId};
        use bevy::gltf::{Gltf, GltfPlugin};
        use bevy::mesh::MeshPlugin;
        use bevy::time::TimeUpdateStrategy;
        use bevy::world_serialization::WorldSerializationPlugin;
        let dir = Dir::default();
        dir.insert_asset(Path::new("toy.glb"), bytes);
        let mut app = App::new();
        app.register_asset_source(
            AssetSourceId::Default,
            AssetSourceBuilder::new(move || Box::new(MemoryAssetReader { root: dir.clone() })),
        );
        app.add_plugins((
            MinimalPlugins,
            AssetPlugin::default(),
            TransformPlugin,
            WorldSerializationPlugin,
            MeshPlugin,
            bevy::image::ImagePlugin::default(),
            AnimationPlugin,
            GltfPlugin::default(),
        ));
        app.insert_resource(bevy::image::CompressedImageFormatSupport(bevy::image::CompressedImageFormats::NONE));
        // 90 updates a second: most of them fall between two 60 fps keys
        app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 90.0)));
        if voca {
            app.add_plugins(VocaPlugin::default());
            app.init_asset::<bevy_kira_audio::AudioSource>();
        }
        app.finish();
        app.cleanup();

        let handle: Handle<Gltf> = app.world().resource::<AssetServer>().load("toy.glb");
        let mut loaded = false;
        for _ in 0..1000 {
            app.update();
            match app.world().resource::<AssetServer>().get_load_state(handle.id()) {
                Some(bevy::asset::LoadState::Loaded) => {
                    loaded = true;
                    break;
                }
                Some(bevy::asset::LoadState::Failed(e)) => panic!("loading the .glb failed: {e}"),
                _ => std::thread::sleep(Duration::from_millis(2)),
            }
        }
        assert!(loaded, "the .glb did not load");
        (app, handle)
    }

    #[test]
    fn a_gltf_character_with_arkit_shapes_talks_through_bevys_gltf_loader() {
        use std::sync::Arc;

        use bevy::mesh::morph::MorphWeights;
        use bevy::world_serialization::WorldAssetRoot;
        use voca::anim::CodeClip;
        use voca::export::BakeSettings;
        use voca::export::glb::{GlbOptions, MorphTargets, clip_glb};
        use voca::head::synthetic::TOY_EXPRESSIONS;

        use crate::arkit::{ArkitBinding, ArkitFace};
        use crate::talk::{FaceCode, SpeechClock, VoiceLine};

        // a character: the toy head as glTF with its ARKit-named shapes (not the model's decoder)
        let head = voca::head::synthetic::toy_head();
        let model = crate::tests_talk::model_with(head.vertex_count(), TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(), 13);
        let still = CodeClip::new(ndarray::Array3::zeros((2, voca::NUM_STYLES, voca::CODE_DIM)), 2.0 / 60.0);
        let opts = GlbOptions { targets: MorphTargets::Arkit, ..Default::default() };
        let bytes = clip_glb(&still, &model, &head, &BakeSettings::default(), &opts).unwrap();
        let (mut app, handle) = gltf_app(bytes, true);
        let scene = app.world().resource::<Assets<bevy::gltf::Gltf>>().get(&handle).unwrap().default_scene.clone().unwrap();
        let model = app.world_mut().resource_mut::<Assets<assets::VocaModelAsset>>().add(assets::VocaModelAsset(Arc::new(model)));
        let samples: Vec<f32> = (0..16000).map(|i| 0.3 * (i as f32 * 0.06).sin() * ((i / 2000) % 2) as f32).collect();
        let sound = crate::tests_talk::sound(&samples);
        let audio = app.world_mut().resource_mut::<Assets<bevy_kira_audio::AudioSource>>().add(sound);
        let character =
            app.world_mut().spawn((WorldAssetRoot(scene), ArkitFace { model, mapping: None }, VoiceLine { audio, instance: None })).id();
        let bound = crate::tests_talk::update_until(&mut app, |a| {
            crate::tests_talk::is_ready(a, character) && a.world().get::<ArkitBinding>(character).is_some()
        });
        assert!(bound, "the character was bound and its line became ready");
        let b = app.world().get::<ArkitBinding>(character).unwrap().clone();
        let mut expect: Vec<String> = TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect();
        expect.sort();
        assert_eq!(b.matched, expect, "every ARKit shape of the .glb found its output");
        assert!(b.unmatched.is_empty(), "{:?}", b.unmatched);
        app.world_mut().get_mut::<SpeechClock>(character).unwrap().running = true;
        for _ in 0..40 {
            app.update();
        }
        let code = app.world().get::<FaceCode>(character).unwrap().clone();
        assert!(code.activity > 0.99);
        let world = app.world_mut();
        let weights: Vec<Vec<f32>> = world.query::<&MorphWeights>().iter(world).map(|w| w.weights().to_vec()).collect();
        assert!(!weights.is_empty());
        let m = &app.world().resource::<Assets<assets::VocaModelAsset>>().iter().next().unwrap().1.0;
        let arkit = m.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()));
        for w in &weights {
            assert_eq!(w.len(), TOY_EXPRESSIONS.len());
            for (k, v) in w.iter().enumerate() {
                assert!((v - arkit[k].clamp(0.0, 1.0)).abs() < 1e-4, "target {k}: {v} vs {}", arkit[k]);
            }
        }
        assert!(weights[0].iter().any(|v| *v > 0.0), "the face moves: {:?}", weights[0]);
    }

    #[test]
    fn the_shipped_remeshed_character_talks_through_its_mapping_file() {
        use std::sync::Arc;

        use bevy::mesh::morph::MorphWeights;
        use bevy::world_serialization::WorldAssetRoot;

        use crate::arkit::{ArkitBinding, ArkitFace};
        use crate::talk::{FaceCode, SpeechClock, VoiceLine};

        // the character `voca-head-build --character` wrote: another topology, eight shapes
        // renamed, two missing, one of its own; loaded by Bevy's glTF loader
        let root = env!("CARGO_MANIFEST_DIR");
        let bytes = std::fs::read(format!("{root}/assets/characters/remeshed.glb")).unwrap();
        let mapping: assets::ArkitMapping =
            ron::from_str(&std::fs::read_to_string(format!("{root}/assets/characters/remeshed.arkit.ron")).unwrap()).unwrap();
        assert_eq!(mapping.names.get("jawOpen").map(String::as_str), Some("Jaw_Open"));
        let head = voca::head::HeadModel::load(format!("{root}/assets/heads/default.vhead")).unwrap();
        let arkit_names = head.expression.names.clone();
        let model = crate::tests_talk::model_with(head.vertex_count(), arkit_names.clone(), 17);
        let (mut app, handle) = gltf_app(bytes, true);
        let scene = app.world().resource::<Assets<bevy::gltf::Gltf>>().get(&handle).unwrap().default_scene.clone().unwrap();
        let model = app.world_mut().resource_mut::<Assets<assets::VocaModelAsset>>().add(assets::VocaModelAsset(Arc::new(model)));
        let mapping = app.world_mut().resource_mut::<Assets<assets::ArkitMapping>>().add(mapping);
        let samples: Vec<f32> = (0..16000).map(|i| 0.3 * (i as f32 * 0.06).sin() * ((i / 2000) % 2) as f32).collect();
        let audio = app.world_mut().resource_mut::<Assets<bevy_kira_audio::AudioSource>>().add(crate::tests_talk::sound(&samples));
        let character = app
            .world_mut()
            .spawn((WorldAssetRoot(scene), ArkitFace { model, mapping: Some(mapping) }, VoiceLine { audio, instance: None }))
            .id();
        let bound = crate::tests_talk::update_until(&mut app, |a| {
            crate::tests_talk::is_ready(a, character) && a.world().get::<ArkitBinding>(character).is_some()
        });
        assert!(bound, "the character was bound and its line became ready");
        let b = app.world().get::<ArkitBinding>(character).unwrap().clone();
        let mut expect: Vec<String> = arkit_names.iter().filter(|n| !["tongueOut", "cheekPuff"].contains(&n.as_str())).cloned().collect();
        expect.sort();
        assert_eq!(b.matched, expect, "50 shapes found, the renamed ones through the mapping");
        assert_eq!(b.unmatched, vec!["Brows_Raise".to_string()], "the character's own shape is left alone");

        app.world_mut().get_mut::<SpeechClock>(character).unwrap().running = true;
        for _ in 0..40 {
            app.update();
        }
        let code = app.world().get::<FaceCode>(character).unwrap().clone();
        assert!(code.activity > 0.99);
        let m = &app.world().resource::<Assets<assets::VocaModelAsset>>().iter().next().unwrap().1.0;
        let arkit = m.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()));
        let jaw = arkit_names.iter().position(|n| n == "jawOpen").unwrap();
        // the renamed `Jaw_Open` target carries the model's jawOpen, on every primitive that has it
        let world = app.world_mut();
        let mut checked = 0;
        let mut names_of = Vec::new();
        for w in world.query::<&MorphWeights>().iter(world) {
            names_of.push((w.weights().to_vec(), w.first_mesh().cloned()));
        }
        let meshes = app.world().resource::<Assets<Mesh>>();
        for (weights, mesh) in names_of {
            let Some(names) = mesh.and_then(|m| meshes.get(&m)).and_then(|m| m.morph_target_names().map(|n| n.to_vec())) else { continue };
            let k = names.iter().position(|n| n == "Jaw_Open").expect("a Jaw_Open target");
            assert!((weights[k] - arkit[jaw].clamp(0.0, 1.0)).abs() < 1e-4, "Jaw_Open {} vs jawOpen {}", weights[k], arkit[jaw]);
            let own = names.iter().position(|n| n == "Brows_Raise").unwrap();
            assert_eq!(weights[own], 0.0);
            checked += 1;
        }
        assert!(checked > 0, "the character's morph weights were found");
    }

    #[test]
    fn baked_glb_loads_and_plays_with_bevys_gltf_loader() {
        use bevy::animation::AnimationPlayer;
        use bevy::gltf::{Gltf, GltfMesh};
        use bevy::mesh::morph::MorphWeights;
        use bevy::world_serialization::WorldAssetRoot;
        use voca::anim::CodeClip;
        use voca::export::BakeSettings;
        use voca::export::glb::{ANIMATION_NAME, GlbOptions, clip_glb};
        use voca::net::{SplitMix, StyleMix};

        // bake 2 s of random codes on the toy head with an untrained network
        let head = voca::head::synthetic::toy_head();
        let model = crate::tests_talk::model_with(head.vertex_count(), Vec::new(), 11);
        let frames = 120;
        let mut rng = SplitMix(3);
        let codes = ndarray::Array3::from_shape_fn((frames, voca::NUM_STYLES, voca::CODE_DIM), |_| rng.uniform());
        let clip = CodeClip::new(codes, frames as f32 / 60.0);
        let style = StyleMix::one_hot(2).unwrap();
        let settings = BakeSettings { style, ..Default::default() };
        let bytes = clip_glb(&clip, &model, &head, &settings, &GlbOptions::default()).unwrap();

        let (mut app, handle) = gltf_app(bytes, false);

        // the asset: one clip named `speech`, a mesh whose primitives carry 50 named targets
        let gltf = app.world().resource::<Assets<Gltf>>().get(&handle).unwrap();
        assert_eq!(gltf.animations.len(), 1);
        let clip_handle = gltf.named_animations.get(ANIMATION_NAME).expect("a clip named speech").clone();
        let scene = gltf.default_scene.clone().expect("a default scene");
        let gltf_mesh = app.world().resource::<Assets<GltfMesh>>().get(&gltf.meshes[0]).unwrap();
        assert_eq!(gltf_mesh.primitives.len(), head.parts.len());
        let meshes = app.world().resource::<Assets<Mesh>>();
        // each primitive holds only its part's vertices (Bevy would copy a shared set, with all
        // its morph targets, into every primitive)
        let mut total = 0;
        for (p, part) in gltf_mesh.primitives.iter().zip(&head.parts) {
            let mesh = meshes.get(&p.mesh).unwrap();
            let mut verts: Vec<u32> = head.faces[part.first_face..part.first_face + part.face_count].iter().flatten().copied().collect();
            verts.sort_unstable();
            verts.dedup();
            assert_eq!(mesh.count_vertices(), verts.len(), "part {}", part.name);
            total += verts.len();
            assert_eq!(mesh.morph_targets().map(Vec::len), Some(voca::CODE_DIM * verts.len()));
            let names = mesh.morph_target_names().unwrap();
            assert_eq!((names.len(), names[0].as_str()), (voca::CODE_DIM, "voca_code_00"));
        }
        assert!(total <= head.vertex_count());

        // spawn the scene and play the clip on the player the loader put on the head node
        app.world_mut().spawn(WorldAssetRoot(scene));
        let mut player = None;
        for _ in 0..100 {
            app.update();
            let world = app.world_mut();
            player = world.query_filtered::<Entity, With<AnimationPlayer>>().iter(world).next();
            if player.is_some() {
                break;
            }
        }
        let player = player.expect("the scene has an AnimationPlayer");
        let (graph, node) = AnimationGraph::from_clip(clip_handle);
        let graph = app.world_mut().resource_mut::<Assets<AnimationGraph>>().add(graph);
        app.world_mut().entity_mut(player).insert(AnimationGraphHandle(graph));
        app.world_mut().get_mut::<AnimationPlayer>(player).unwrap().play(node);
        // the first update starts the clip; its weights are applied from the next one on
        app.update();

        let mut seen = Vec::new();
        for _ in 0..60 {
            app.update();
            let world = app.world_mut();
            let t = world.get::<AnimationPlayer>(player).unwrap().animation(node).unwrap().seek_time();
            let weights = world.query::<&MorphWeights>().single(world).expect("one node with morph weights").weights().to_vec();
            seen.push((t, weights));
        }
        let last = &seen.last().unwrap().0;
        assert!(*last > 0.6, "the clip advanced to {last} s");
        let mut between_keys = 0;
        for (t, weights) in &seen {
            assert_eq!(weights.len(), voca::CODE_DIM);
            // the clip interpolates linearly between the 60 fps keys, as CodeClip::sample does
            let expected = clip.sample(*t, &style);
            let err = weights.iter().zip(expected.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(err < 1e-4, "at {t} s the weights are {err} from the bake");
            if ((t * 60.0).round() - t * 60.0).abs() > 0.1 {
                between_keys += 1;
            }
        }
        assert!(between_keys > 30, "only {between_keys} samples between keys");
        assert!(seen.windows(2).any(|w| w[0].1 != w[1].1), "the weights change over time");
    }

    #[test]
    fn shipped_style_presets_load_and_set_the_style() {
        // every shipped preset parses and is a valid convex mix
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/styles");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let p: assets::StylePreset = ron::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            voca::net::StyleMix::new(&p.weights).unwrap();
            names.push(p.name);
        }
        assert!(names.len() >= 8 && names.contains(&"calm".to_string()), "{names:?}");
        // through the asset server onto a head
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, AssetPlugin::default(), VocaPlugin::default()));
        let handle = app.world().resource::<AssetServer>().load("styles/calm.style.ron");
        let e = app.world_mut().spawn((SpeakingStyle::default(), StyleFromPreset(handle))).id();
        for _ in 0..500 {
            app.update();
            if app.world().get::<SpeakingStyle>(e).unwrap().weights[3] > 0.0 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        let w = app.world().get::<SpeakingStyle>(e).unwrap().weights;
        assert_eq!((w[0], w[3]), (0.6, 0.4));
        // a broken preset is an asset error, not a panic
        assert!(ron::from_str::<assets::StylePreset>("(name: \"x\", weights: (1.0))").is_err());
    }

    #[test]
    fn settings_and_styles_load_from_ron() {
        let s = VocaSettings::from_ron("(model: \"m.onnx\", head: \"h.vhead\", max_line_seconds: 30.0)").unwrap();
        assert_eq!(s.max_line_seconds, 30.0);
        assert!(VocaSettings::from_ron("(model: 3)").is_err());
        let style: SpeakingStyle = ron::from_str("(weights: (0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))").unwrap();
        assert_eq!(style.mix().weights()[1], 0.5);
        // invalid weights fall back to style 0 instead of failing
        assert_eq!(SpeakingStyle { weights: [-1.0; 8] }.mix().weights()[0], 1.0);
    }
}
