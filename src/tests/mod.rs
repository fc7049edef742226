//! Shared fixtures of the plugin's headless ECS tests: no window, no sound card, a clock the
//! test controls, a small head and an untrained network of the paper's shape. Each module's
//! tests sit beside it (`line/tests.rs`, `face/tests.rs`, `arkit/tests.rs`).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy::mesh::skinning::SkinnedMeshInverseBindposes;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_kira_audio::AudioSource;
use bevy_kira_audio::prelude::{Frame, StaticSoundData, StaticSoundSettings};
use voca::anim::CodeClip;
use voca::export::BakeSettings;
use voca::export::glb::{GlbOptions, MorphTargets, clip_glb};
use voca::head::synthetic;
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, SplitMix, StyleMix, VocaModel, VocaWeights};

mod chaos;

use crate::{HeadAsset, LineState, SpeechFailed, SpeechFinished, SpeechReady, SpeechStarted, VocaModelAsset, VocaPlugin};

/// An untrained log-mel network of the paper's shape for `vertices`, with an ARKit head named
/// `arkit_names`, weights from `seed`.
pub(crate) fn model_with(vertices: usize, arkit_names: Vec<String>, seed: u64) -> VocaModel {
    let bytes = weights_with(vertices, arkit_names, seed).to_onnx(Precision::F32).unwrap();
    VocaModel::from_bytes(&bytes, "test.onnx").unwrap()
}

/// The weights of [`model_with`].
pub(crate) fn weights_with(vertices: usize, arkit_names: Vec<String>, seed: u64) -> VocaWeights {
    let meta = ModelMeta {
        encoder: voca::features::LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: vertices,
        styles: (0..8).map(|i| format!("style{i}")).collect(),
        arkit_names,
        has_jaw: false,
        head: "test".into(),
        description: "untrained test network".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    VocaWeights::random(meta, seed)
}

pub(crate) fn model_for(vertices: usize) -> VocaModel {
    model_with(vertices, (0..52).map(|i| format!("shape{i}")).collect(), 3)
}

/// A 16 kHz voice line of `samples`.
pub(crate) fn sound(samples: &[f32]) -> AudioSource {
    let frames: Arc<[Frame]> = samples.iter().map(|&s| Frame { left: s, right: s }).collect();
    AudioSource { sound: StaticSoundData { sample_rate: 16000, frames, settings: StaticSoundSettings::default(), slice: None } }
}

pub(crate) fn speech(secs: f32) -> Vec<f32> {
    (0..(secs * 16000.0) as usize)
        .map(|i| {
            let t = i as f32 / 16000.0;
            let env = (0.5 + 0.5 * (std::f32::consts::TAU * 4.0 * t).sin()).powi(2);
            env * 0.3 * ((std::f32::consts::TAU * 150.0 * t).sin() + 0.4 * (std::f32::consts::TAU * 1100.0 * t).sin())
        })
        .collect()
}

#[derive(Resource, Default, Clone)]
struct Seen(Arc<Mutex<Vec<String>>>);

pub(crate) struct Setup {
    pub(crate) app: App,
    pub(crate) model: Handle<VocaModelAsset>,
    pub(crate) head: Handle<HeadAsset>,
}

pub(crate) fn setup(with_meshes: bool, model_vertices: Option<usize>) -> Setup {
    setup_with(with_meshes, model_vertices, synthetic::generate(10, 12))
}

pub(crate) fn setup_with(with_meshes: bool, model_vertices: Option<usize>, head: voca::head::HeadModel) -> Setup {
    setup_files(with_meshes, model_vertices, head, Vec::new())
}

/// As [`setup_with`], with `files` as the assets the asset server reads (in memory).
pub(crate) fn setup_files(
    with_meshes: bool,
    model_vertices: Option<usize>,
    head: voca::head::HeadModel,
    files: Vec<(&str, Vec<u8>)>,
) -> Setup {
    use bevy::asset::io::memory::{Dir, MemoryAssetReader};
    use bevy::asset::io::{AssetSourceBuilder, AssetSourceId};
    let mut app = App::new();
    if !files.is_empty() {
        let dir = Dir::default();
        for (path, bytes) in files {
            dir.insert_asset(std::path::Path::new(path), bytes);
        }
        app.register_asset_source(
            AssetSourceId::Default,
            AssetSourceBuilder::new(move || Box::new(MemoryAssetReader { root: dir.clone() })),
        );
    }
    app.add_plugins((MinimalPlugins, AssetPlugin::default(), VocaPlugin::default()));
    app.init_asset::<AudioSource>();
    if with_meshes {
        app.add_plugins(TransformPlugin);
        app.init_asset::<Mesh>().init_asset::<StandardMaterial>().init_asset::<SkinnedMeshInverseBindposes>();
    }
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f32(1.0 / 60.0)));
    let seen = Seen::default();
    app.insert_resource(seen.clone());
    let log = |s: &Seen, msg: String| s.0.lock().unwrap().push(msg);
    let s1 = seen.clone();
    app.add_observer(move |e: On<SpeechReady>| log(&s1, format!("ready {}", e.duration)));
    let s2 = seen.clone();
    app.add_observer(move |_: On<SpeechStarted>| log(&s2, "started".into()));
    let s3 = seen.clone();
    app.add_observer(move |_: On<SpeechFinished>| log(&s3, "finished".into()));
    let s4 = seen.clone();
    app.add_observer(move |e: On<SpeechFailed>| log(&s4, format!("failed: {}", e.error)));
    let n = head.vertex_count();
    let model =
        app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model_for(model_vertices.unwrap_or(n)))));
    let head = app.world_mut().resource_mut::<Assets<HeadAsset>>().add(HeadAsset(Arc::new(head)));
    Setup { app, model, head }
}

pub(crate) fn seen(app: &App) -> Vec<String> {
    app.world().resource::<Seen>().0.lock().unwrap().clone()
}

/// Updates until `done` or about 20 s of wall time.
pub(crate) fn update_until(app: &mut App, mut done: impl FnMut(&mut App) -> bool) -> bool {
    for _ in 0..4000 {
        app.update();
        if done(app) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

pub(crate) fn is_ready(app: &App, e: Entity) -> bool {
    app.world().get::<LineState>(e).is_some_and(LineState::is_ready)
}

/// A headless app with Bevy's glTF loader (and bevy_voca when `voca`) that has loaded `bytes`
/// as `toy.glb`.
pub(crate) fn gltf_app(bytes: Vec<u8>, voca: bool) -> (App, Handle<bevy::gltf::Gltf>) {
    gltf_app_with(vec![("toy.glb", bytes)], voca)
}

/// [`gltf_app`] with the asset files `files` (`(path, bytes)`), loading the first as glTF (a
/// `.glb`, or a `.vrm` through the plugin's loader).
pub(crate) fn gltf_app_with(files: Vec<(&str, Vec<u8>)>, voca: bool) -> (App, Handle<bevy::gltf::Gltf>) {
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
    let first = files[0].0.to_string();
    for (path, bytes) in files {
        dir.insert_asset(Path::new(path), bytes);
    }
    let mut app = App::new();
    app.register_asset_source(AssetSourceId::Default, AssetSourceBuilder::new(move || Box::new(MemoryAssetReader { root: dir.clone() })));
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

    let handle: Handle<Gltf> = app.world().resource::<AssetServer>().load(first);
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

/// `.glb` bytes of `frames` random codes baked on `head` by an untrained network, in style 2,
/// and the code clip they came from.
pub(crate) fn bake(head: &voca::head::HeadModel, frames: usize, targets: MorphTargets, arkit: Vec<String>) -> (Vec<u8>, CodeClip) {
    let model = if arkit.is_empty() { model_for(head.vertex_count()) } else { model_with(head.vertex_count(), arkit, 21) };
    let clip = random_clip(frames, 9);
    let settings = BakeSettings { style: StyleMix::one_hot(2).unwrap(), ..Default::default() };
    let bytes = clip_glb(&clip, &model, head, &settings, &GlbOptions { targets, ..Default::default() }).unwrap();
    (bytes, clip)
}

pub(crate) fn head() -> voca::head::HeadModel {
    synthetic::generate(10, 12)
}

/// An app whose asset server holds `files`, with the model asset removed: nothing can infer.
pub(crate) fn app_without_model(files: Vec<(&str, Vec<u8>)>) -> (App, Handle<HeadAsset>) {
    let Setup { mut app, model, head } = setup_files(true, None, self::head(), files);
    app.world_mut().resource_mut::<Assets<VocaModelAsset>>().remove(&model);
    assert_eq!(app.world().resource::<Assets<VocaModelAsset>>().len(), 0);
    (app, head)
}

/// Curve-file bytes of `clip` baked by `model` in style 2 (`all_styles`: all 8).
pub(crate) fn curves(clip: &CodeClip, model: &voca::net::VocaModel, targets: MorphTargets, all_styles: bool) -> Vec<u8> {
    let settings = BakeSettings { style: StyleMix::one_hot(2).unwrap(), ..Default::default() };
    voca::curves::clip_curves(clip, model, &settings, targets, all_styles).unwrap()
}

pub(crate) fn random_clip(frames: usize, seed: u64) -> CodeClip {
    let mut rng = SplitMix(seed);
    let codes = ndarray::Array3::from_shape_fn((frames, voca::NUM_STYLES, voca::CODE_DIM), |_| rng.uniform());
    CodeClip::new(codes, frames as f32 / 60.0)
}

/// The demo line's phones `(start, end, phone)`.
pub(crate) fn demo_phones() -> Vec<(f32, f32, String)> {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/voice/demo.phones.tsv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            (c[0].parse().unwrap(), c[1].parse().unwrap(), c[2].to_string())
        })
        .collect()
}
