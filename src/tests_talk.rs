//! Headless ECS tests of the talking-head systems: no window, no sound card, a clock the test
//! controls, a small head and an untrained network of the paper's shape.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy::mesh::morph::MorphWeights;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_kira_audio::AudioSource;
use bevy_kira_audio::prelude::{Frame, StaticSoundData, StaticSoundSettings};
use voca::head::synthetic;
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, StyleMix, VocaModel, VocaWeights};

use crate::assets::{HeadAsset, VocaModelAsset};
use crate::talk::*;
use crate::{SpeakingStyle, VocaPlugin};

/// An untrained log-mel network of the paper's shape for `vertices`, with an ARKit head named
/// `arkit_names`, weights from `seed`.
pub(crate) fn model_with(vertices: usize, arkit_names: Vec<String>, seed: u64) -> VocaModel {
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
    };
    let bytes = VocaWeights::random(meta, seed).to_onnx(Precision::F32).unwrap();
    VocaModel::from_bytes(&bytes, "test.onnx").unwrap()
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

fn setup_with(with_meshes: bool, model_vertices: Option<usize>, head: voca::head::HeadModel) -> Setup {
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
    app.add_observer(move |e: On<SpeechFailed>| log(&s4, format!("failed: {}", e.reason)));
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
    matches!(app.world().get::<LineState>(e), Some(LineState::Ready { .. }))
}

#[test]
fn a_line_is_computed_off_thread_cached_and_drives_the_face() {
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.5)));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio: audio.clone(), instance: None })).id();
    // required components are filled in
    assert!(app.world().get::<SpeakingStyle>(e).is_some() && app.world().get::<SpeechClock>(e).is_some());
    app.update();
    assert_eq!(app.world().resource::<ClipCache>().pending(), 1, "inference runs as a task, not in the frame");
    assert!(update_until(&mut app, |a| is_ready(a, e)), "the clip becomes ready");
    assert!(seen(&app).iter().any(|s| s.starts_with("ready 1.5")), "{:?}", seen(&app));
    // the face meshes carry the 50 code columns, the bias and identity shapes as morph targets
    let built = app.world().get::<FaceBuilt>(e).unwrap().clone();
    assert!(built.targets >= 51);
    let children = app.world().get::<Children>(e).expect("face meshes are children").to_vec();
    let mesh = children.iter().find_map(|c| app.world().get::<Mesh3d>(*c)).expect("a face mesh").0.clone();
    assert!(app.world().resource::<Assets<Mesh>>().get(&mesh).unwrap().has_morph_targets());
    // neutral before the line starts
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0));

    // play: the clock runs on game time (1/60 s a frame here)
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..30 {
        app.update();
    }
    assert!(seen(&app).contains(&"started".to_string()));
    let clock = app.world().get::<SpeechClock>(e).unwrap().time;
    assert!((clock - 0.5).abs() < 0.05, "clock {clock}");
    let face = app.world().get::<FaceCode>(e).unwrap().clone();
    assert_eq!(face.activity, 1.0, "fully blended in after 0.15 s");
    let LineState::Ready { clip: LineClip::Codes(clip), .. } = app.world().get::<LineState>(e).unwrap().clone() else { panic!() };
    let expected = clip.sample(clock, &StyleMix::default());
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    for i in 0..voca::CODE_DIM {
        assert!((w[i] - expected[i]).abs() < 1e-5, "weight {i}: {} vs {}", w[i], expected[i]);
    }
    assert_eq!(w[voca::CODE_DIM], 1.0, "the decoder bias is on while speaking");

    // a style change needs no new inference
    app.world_mut().entity_mut(e).insert(SpeakingStyle::one_hot(5));
    app.update();
    // smoothly: one frame later the mix has moved 1/18 of the way (0.3 s at 60 fps)
    let style_now = app.world().get::<FaceCode>(e).unwrap().style.clone();
    assert!((style_now[5] - 1.0 / 18.0).abs() < 1e-4 && (style_now[0] - 17.0 / 18.0).abs() < 1e-4, "{style_now:?}");
    for _ in 0..18 {
        app.update();
    }
    let clock = app.world().get::<SpeechClock>(e).unwrap().time;
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    let expected = clip.sample(clock, &StyleMix::one_hot(5).unwrap());
    assert!((w[0] - expected[0]).abs() < 1e-5);
    assert_eq!(app.world().resource::<ClipCache>().len(), 1);
    assert_eq!(app.world().resource::<ClipCache>().pending(), 0);

    // the end of the line: finished, and the face blends back to neutral
    for _ in 0..120 {
        app.update();
    }
    assert!(seen(&app).contains(&"finished".to_string()));
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    assert!(w.iter().take(voca::CODE_DIM + 1).all(|x| *x == 0.0), "neutral after the line");

    // a second head speaking the same line uses the cached clip
    let (model, head) = {
        let th = app.world().get::<TalkingHead>(e).unwrap();
        (th.model.clone(), th.head.clone())
    };
    let e2 = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    app.update();
    assert!(is_ready(&app, e2));
    assert_eq!(app.world().resource::<ClipCache>().len(), 1);
    assert_eq!(app.world().resource::<ClipCache>().ready_seconds.len(), 1);
}

#[test]
fn seeking_the_clock_moves_the_face_to_that_moment() {
    let Setup { mut app, model, head } = setup(false, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(2.0)));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    let LineState::Ready { clip: LineClip::Codes(clip), .. } = app.world().get::<LineState>(e).unwrap().clone() else { panic!() };
    for t in [1.2f32, 0.3, 1.7] {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t;
        for _ in 0..12 {
            app.update(); // clock stopped (paused): the face holds that moment
        }
        let face = app.world().get::<FaceCode>(e).unwrap();
        let expected = clip.sample(t, &StyleMix::default());
        assert!((face.code[3] - expected[3]).abs() < 1e-5, "t = {t}");
    }
}

#[test]
fn bad_lines_and_mismatched_models_fail_cleanly_with_a_neutral_face() {
    // non-finite samples
    let Setup { mut app, model, head } = setup(false, None);
    let mut bad = speech(0.5);
    bad[100] = f32::NAN;
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&bad));
    let e = app.world_mut().spawn((TalkingHead { model: model.clone(), head: head.clone() }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| matches!(a.world().get::<LineState>(e), Some(LineState::Failed(_)))));
    let failures: Vec<String> = seen(&app).into_iter().filter(|s| s.starts_with("failed")).collect();
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert!(failures[0].to_lowercase().contains("nan") || failures[0].contains("finite"), "{failures:?}");
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..20 {
        app.update();
    }
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0));

    // empty sound
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&[]));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| matches!(a.world().get::<LineState>(e), Some(LineState::Failed(_)))));

    // a model for another topology
    let Setup { mut app, model, head } = setup(false, Some(17));
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    app.update();
    app.update();
    let failures: Vec<String> = seen(&app).into_iter().filter(|s| s.starts_with("failed")).collect();
    assert!(failures.iter().any(|f| f.contains("moves 17 vertices")), "{failures:?}");
    assert_eq!(app.world().get::<FaceBuilt>(e).unwrap().targets, 0);
    // a missing asset file
    let Setup { mut app, model, head } = setup(false, None);
    let audio: Handle<AudioSource> = app.world().resource::<AssetServer>().load("no/such/line.wav");
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| matches!(a.world().get::<LineState>(e), Some(LineState::Failed(_)))));
}

#[test]
fn despawning_mid_inference_and_replacing_lines_is_safe() {
    let Setup { mut app, model, head } = setup(false, None);
    let long = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(3.0)));
    let short = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let e = app
        .world_mut()
        .spawn((TalkingHead { model: model.clone(), head: head.clone() }, VoiceLine { audio: long.clone(), instance: None }))
        .id();
    app.update();
    app.world_mut().despawn(e);
    // the task finishes into the cache with nobody waiting
    assert!(update_until(&mut app, |a| a.world().resource::<ClipCache>().pending() == 0));
    assert_eq!(app.world().resource::<ClipCache>().len(), 1);
    // interrupt one line with another: the clock restarts and the new clip is used
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio: long, instance: None })).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = 2.0;
    app.world_mut().entity_mut(e).insert(VoiceLine { audio: short, instance: None });
    app.update();
    assert_eq!(app.world().get::<SpeechClock>(e).unwrap().time, 0.0);
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    let LineState::Ready { clip: LineClip::Codes(clip), .. } = app.world().get::<LineState>(e).unwrap().clone() else { panic!() };
    assert!((clip.duration - 1.0).abs() < 1e-3);
}

#[test]
fn head_pose_and_gaze_drive_the_joints_like_the_core_skinning() {
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let e = app.world_mut().spawn((TalkingHead { model, head: head.clone() }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| a.world().get::<FaceBuilt>(e).is_some()));
    app.update();
    let fj = app.world().get::<FaceJoints>(e).unwrap().clone();
    // every face mesh is skinned to the 5 joints
    let children = app.world().get::<Children>(e).unwrap().to_vec();
    let skinned = children.iter().filter(|c| app.world().get::<SkinnedMesh>(**c).is_some()).count();
    assert!(skinned >= 1);
    // no pose given: the plugin leaves the joints alone (user code or animation may drive them)
    app.world_mut().get_mut::<Transform>(fj.entities[1]).unwrap().rotation = Quat::from_rotation_x(0.2);
    app.update();
    assert_eq!(app.world().get::<Transform>(fj.entities[1]).unwrap().rotation, Quat::from_rotation_x(0.2));

    let neck = Quat::from_rotation_y(0.3);
    let jaw = Quat::from_rotation_x(0.15);
    app.world_mut().entity_mut(e).insert(HeadPose { global: None, neck: Some(neck), jaw: Some(jaw), gaze: None });
    app.update();
    app.update();
    let head_model = app.world().resource::<Assets<HeadAsset>>().get(&head).unwrap().0.clone();
    let global_rot = app.world().get::<Transform>(fj.entities[0]).unwrap().rotation;
    let eye_l = app.world().get::<Transform>(fj.entities[3]).unwrap().rotation;
    let eye_r = app.world().get::<Transform>(fj.entities[4]).unwrap().rotation;
    let core = head_model
        .skinning_transforms(&fj.rest, &voca::head::Pose { rotations: [global_rot, neck, jaw, eye_l, eye_r], translation: Vec3::ZERO });
    for (k, core) in core.iter().enumerate() {
        // Bevy's joint matrix = joint global transform × inverse bind pose
        let bevy = app.world().get::<GlobalTransform>(fj.entities[k]).unwrap().to_matrix() * Mat4::from_translation(-fj.rest[k]);
        assert!(bevy.abs_diff_eq(*core, 1e-5), "joint {k}: {bevy:?} vs {core:?}");
    }

    // gaze: both eyes turn toward a target to the left and up
    let target = fj.rest[3] + Vec3::new(0.3, 0.1, 1.0);
    app.world_mut().entity_mut(e).insert(HeadPose { global: None, neck: Some(Quat::IDENTITY), jaw: None, gaze: Some(target) });
    for _ in 0..3 {
        app.update();
    }
    for k in [3usize, 4] {
        let g = app.world().get::<GlobalTransform>(fj.entities[k]).unwrap();
        let forward = g.compute_transform().rotation * Vec3::Z;
        let want = (target - g.translation()).normalize();
        assert!(forward.angle_between(want) < 0.02, "eye {k}: {forward} vs {want}");
    }
    // a target far to the side is clamped
    app.world_mut().get_mut::<HeadPose>(e).unwrap().gaze = Some(fj.rest[3] + Vec3::new(5.0, 0.0, 0.1));
    for _ in 0..3 {
        app.update();
    }
    let r = app.world().get::<Transform>(fj.entities[3]).unwrap().rotation;
    assert!(r.to_axis_angle().1 <= MAX_GAZE_RADIANS + 1e-4);
}

#[test]
fn idle_life_blinks_moves_the_eyes_and_the_head_only_while_speaking() {
    let default_head = voca::head::HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/heads/default.vhead")).unwrap();
    let Setup { mut app, model, head } = setup_with(true, None, default_head);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(4.0)));
    let e = app
        .world_mut()
        .spawn((
            TalkingHead { model, head },
            VoiceLine { audio, instance: None },
            IdleLife { blink_interval: 2.0, seed: 9, ..Default::default() },
            HeadPose { neck: Some(Quat::IDENTITY), gaze: Some(Vec3::new(0.0, 1.6, 2.0)), ..Default::default() },
        ))
        .id();
    assert!(update_until(&mut app, |a| is_ready(a, e) && a.world().get::<FaceJoints>(e).is_some()));
    let built = app.world().get::<FaceBuilt>(e).unwrap().clone();
    let b = built.blink.expect("the default head has ARKit eyelid shapes");
    let fj = app.world().get::<FaceJoints>(e).unwrap().clone();
    // 6 s of silence: blinks, eyes move a little, the head stays still
    let (mut blinks, mut closed, mut was_closed) = (0, 0.0f32, false);
    let mut eye_rotations = Vec::new();
    for _ in 0..360 {
        app.update();
        let w = app.world().get::<MorphWeights>(e).unwrap().weights()[b];
        closed = closed.max(w);
        if w > 0.5 && !was_closed {
            blinks += 1;
        }
        was_closed = w > 0.5;
        eye_rotations.push(app.world().get::<Transform>(fj.entities[3]).unwrap().rotation);
        let neck = app.world().get::<Transform>(fj.entities[1]).unwrap().rotation;
        assert!(neck.abs_diff_eq(Quat::IDENTITY, 1e-6), "no head motion in silence");
    }
    assert!((1..=6).contains(&blinks), "{blinks} blinks in 6 s at a 2 s mean interval");
    assert!(closed > 0.95, "a blink closes the eyes ({closed})");
    let spread = eye_rotations.iter().map(|r| r.angle_between(eye_rotations[0])).fold(0.0f32, f32::max);
    assert!(spread > 0.01 && spread < 0.25, "saccades move the eyes a little: {spread}");
    // speaking: the head moves, subtly
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    let mut most = 0.0f32;
    for _ in 0..120 {
        app.update();
        most = most.max(app.world().get::<Transform>(fj.entities[1]).unwrap().rotation.angle_between(Quat::IDENTITY));
    }
    assert!(most > 0.005 && most < 0.1, "head motion while speaking: {most} rad");
}

#[test]
fn face_mesh_normals_point_out_of_the_head() {
    let default_head = voca::head::HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/heads/default.vhead")).unwrap();
    let Setup { mut app, model, head } = setup_with(true, None, default_head);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.3)));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| a.world().get::<FaceJoints>(e).is_some()));
    let children = app.world().get::<Children>(e).unwrap().to_vec();
    let meshes = app.world().resource::<Assets<Mesh>>();
    let skin = children
        .iter()
        .find(|c| app.world().get::<Name>(**c).is_some_and(|n| n.as_str() == "face:skin"))
        .and_then(|c| app.world().get::<Mesh3d>(*c))
        .expect("a skin mesh");
    let mesh = meshes.get(&skin.0).unwrap();
    let pos = mesh.attribute(Mesh::ATTRIBUTE_POSITION).unwrap().as_float3().unwrap();
    let nrm = mesh.attribute(Mesh::ATTRIBUTE_NORMAL).unwrap().as_float3().unwrap();
    let centre = pos.iter().fold(Vec3::ZERO, |a, p| a + Vec3::from(*p)) / pos.len() as f32;
    let outward = pos.iter().zip(nrm).filter(|(p, n)| (Vec3::from(**p) - centre).dot(Vec3::from(**n)) > 0.0).count();
    let frac = outward as f32 / pos.len() as f32;
    println!("skin normals pointing outward: {frac:.3}");
    // a centroid test is crude (lips, nostrils, ears and the neck curve inward): 0.74 for the
    // right normals, 0.04 for inverted ones
    assert!(frac > 0.6, "skin normals point outward for {frac:.3} of the vertices");
}

#[test]
fn heads_of_one_model_and_head_share_their_meshes_but_not_their_joints() {
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let th = TalkingHead { model, head };
    let a = app.world_mut().spawn((th.clone(), VoiceLine { audio: audio.clone(), instance: None })).id();
    let b = app.world_mut().spawn((th, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |app| app.world().get::<FaceBuilt>(a).is_some() && app.world().get::<FaceBuilt>(b).is_some()));
    app.update();
    let meshes = |e: Entity| -> Vec<AssetId<Mesh>> {
        app.world().get::<Children>(e).unwrap().iter().filter_map(|c| app.world().get::<Mesh3d>(c).map(|m| m.0.id())).collect()
    };
    let (ma, mb) = (meshes(a), meshes(b));
    assert!(!ma.is_empty());
    assert_eq!(ma, mb, "the same mesh assets");
    let joints = |e: Entity| app.world().get::<FaceJoints>(e).unwrap().entities;
    assert_ne!(joints(a), joints(b), "each head has its own joints");
    assert_eq!(app.world().resource::<Assets<Mesh>>().len(), ma.len(), "built once");
}

#[test]
fn arkit_faces_drive_morph_targets_by_name_with_a_mapping_file() {
    use crate::arkit::{ArkitBinding, ArkitFace};
    use crate::assets::ArkitMapping;
    let Setup { mut app, .. } = setup(true, None);
    // a model whose ARKit head names two real ARKit shapes
    let mut names: Vec<String> = (0..52).map(|i| format!("shape{i}")).collect();
    names[0] = "jawOpen".into();
    names[1] = "mouthClose".into();
    let model = model_with(10, names, 5);
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    // a character mesh: one ARKit name in other case, one renamed (mapped), one not ARKit
    let mut mesh = Mesh::new(bevy::mesh::PrimitiveTopology::TriangleList, bevy::asset::RenderAssetUsages::default());
    mesh.set_morph_target_names(vec!["JAWOPEN".into(), "Lips_Together".into(), "Blink".into()]);
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let mapping = ArkitMapping { names: [("mouthClose".to_string(), "Lips_Together".to_string())].into_iter().collect() };
    let mapping = app.world_mut().resource_mut::<Assets<ArkitMapping>>().add(mapping);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let character = app.world_mut().spawn((ArkitFace { model, mapping: Some(mapping) }, VoiceLine { audio, instance: None })).id();
    let face_mesh = app.world_mut().spawn((MorphWeights::new(vec![0.0, 0.0, 0.5], Some(mesh)).unwrap(), ChildOf(character))).id();
    assert!(update_until(&mut app, |a| is_ready(a, character) && a.world().get::<ArkitBinding>(character).is_some()));
    let b = app.world().get::<ArkitBinding>(character).unwrap().clone();
    assert_eq!(b.matched, vec!["jawOpen".to_string(), "mouthClose".to_string()]);
    assert_eq!(b.unmatched, vec!["Blink".to_string()]);
    app.world_mut().get_mut::<SpeechClock>(character).unwrap().running = true;
    for _ in 0..30 {
        app.update();
    }
    let code = app.world().get::<FaceCode>(character).unwrap().clone();
    assert!(code.activity > 0.99);
    let models = app.world().resource::<Assets<VocaModelAsset>>();
    let m = &models.iter().next().unwrap().1.0;
    let expect = m.decode_arkit(ndarray::ArrayView1::from(code.code.as_slice()));
    let w = app.world().get::<MorphWeights>(face_mesh).unwrap().weights().to_vec();
    assert!((w[0] - expect[0].clamp(0.0, 1.0) * code.activity).abs() < 1e-5, "{w:?} vs {expect:?}");
    assert!((w[1] - expect[1].clamp(0.0, 1.0) * code.activity).abs() < 1e-5);
    assert_eq!(w[2], 0.5, "an unmatched target is left to its owner");
}

#[test]
fn the_face_moves_on_the_first_frame_the_line_plays() {
    // latency: once the clip is ready, the frame in which the line starts already moves the face
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.5)));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)), "the clip becomes ready");
    for _ in 0..3 {
        app.update();
    }
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0), "neutral while waiting");
    // start 0.3 s in, where the test line is voiced
    *app.world_mut().get_mut::<SpeechClock>(e).unwrap() = SpeechClock { time: 0.3, running: true };
    app.update();
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    let face = app.world().get::<FaceCode>(e).unwrap().clone();
    assert!(face.activity > 0.0, "blending in has begun");
    assert!(w.iter().take(voca::CODE_DIM).any(|x| x.abs() > 1e-6), "the face moved in the first frame: {:?}", &w[..8]);
    assert!(seen(&app).contains(&"started".to_string()), "SpeechStarted in the same frame");
}

#[test]
fn a_sound_that_ends_finishes_its_line_instead_of_freezing_the_face() {
    use bevy_kira_audio::PlaybackState;
    // playing, paused or fading: the clock is the sound's position
    for state in
        [PlaybackState::Playing { position: 1.25 }, PlaybackState::Paused { position: 1.25 }, PlaybackState::Stopping { position: 1.25 }]
    {
        assert_eq!(clock_from_playback(&state, 1.0, Some(3.0)), Some(1.25), "{state:?}");
    }
    // queued: the line waits at its start
    assert_eq!(clock_from_playback(&PlaybackState::Queued, 0.0, Some(3.0)), None);
    // stopped after playing (the last position the sound reported was 2.9 s of a 3 s line):
    // just past the end, so the line finishes and the face blends to neutral
    let t = clock_from_playback(&PlaybackState::Stopped, 2.9, Some(3.0)).unwrap();
    assert!(t > 3.0 && t < 3.1, "{t}");
    assert_eq!(clock_from_playback(&PlaybackState::Stopped, t, Some(3.0)), None, "past the end it stays put");
    // a sound that never started, or a stream whose end is not known yet: no change
    assert_eq!(clock_from_playback(&PlaybackState::Stopped, 0.0, Some(3.0)), None);
    assert_eq!(clock_from_playback(&PlaybackState::Stopped, 2.0, Some(f32::INFINITY)), None);
    assert_eq!(clock_from_playback(&PlaybackState::Stopped, 2.0, None), None);
    // and the line ends with its events: a clock just past the end finishes it
    let Setup { mut app, model, head } = setup(false, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let e = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine { audio, instance: None })).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = 0.95;
    app.update();
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t - 2.0; // 3 s line above; this one lasts 1 s
    app.update();
    assert!(seen(&app).contains(&"finished".to_string()), "{:?}", seen(&app));
}
