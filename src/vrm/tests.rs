//! Headless ECS tests of VRM avatars: the shipped `default.vrm`, loaded through the plugin's
//! `.vrm` loader and Bevy's glTF loader, speaks the demo line through the shipped model: by its
//! mouth presets, and by its perfect-sync expressions; open on open vowels, closed on
//! bilabials, an emotion held over the line, the eyes on the gaze. Files that are no VRM 1.0
//! avatar fail to load with an error that says why.

use std::sync::Arc;

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use bevy::world_serialization::WorldAssetRoot;
use bevy_kira_audio::AudioSource;
use voca::visemes::MouthShape;

use crate::arkit::descendants;
use crate::tests::*;
use crate::*;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The morph weights of the avatar's head mesh below `e`.
fn head_morphs(app: &mut App, e: Entity) -> Vec<f32> {
    let mut state = bevy::ecs::system::SystemState::<Query<&Children>>::new(app.world_mut());
    let world: &World = app.world();
    let children = state.get(world).unwrap();
    let mut below = vec![e];
    descendants(e, &children, &mut below);
    below.iter().find_map(|x| world.get::<MorphWeights>(*x).map(|w| w.weights().to_vec())).expect("the avatar's MorphWeights")
}

/// An app that has loaded `bytes` as `avatar.vrm`, with the shipped model and head and the demo
/// line as assets.
struct Avatar {
    app: App,
    scene: Handle<bevy::world_serialization::WorldAsset>,
    avatar: Handle<VrmAsset>,
    model: Handle<VocaModelAsset>,
    head: Handle<HeadAsset>,
    line: Handle<AudioSource>,
}

fn load_avatar(bytes: Vec<u8>) -> Avatar {
    let (mut app, gltf) = gltf_app_with(vec![("avatar.vrm", bytes)], true);
    let scene = app.world().resource::<Assets<bevy::gltf::Gltf>>().get(&gltf).unwrap().default_scene.clone().unwrap();
    let avatar: Handle<VrmAsset> = app.world().resource::<AssetServer>().load(format!("avatar.vrm#{VRM_LABEL}"));
    assert!(update_until(&mut app, |a| a.world().resource::<Assets<VrmAsset>>().get(&avatar).is_some()), "the VRMC_vrm asset loaded");
    let model = voca::net::VocaModel::load(root().join("assets/models/voca-default.onnx")).unwrap();
    let head = voca::head::HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let head = app.world_mut().resource_mut::<Assets<HeadAsset>>().add(HeadAsset(Arc::new(head)));
    app.init_asset::<AudioSource>();
    let clip = voca::audio::AudioClip::load(root().join("assets/voice/demo.wav"), &Default::default()).unwrap();
    let line = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&clip.samples));
    Avatar { app, scene, avatar, model, head, line }
}

#[test]
fn the_shipped_vrm_avatar_speaks_the_demo_line_through_its_expressions() {
    let Avatar { mut app, scene, avatar, model, head, line } =
        load_avatar(std::fs::read(root().join("assets/characters/default.vrm")).unwrap());
    let names = app.world().resource::<Assets<VrmAsset>>().get(&avatar).unwrap().0.clone();
    let arkit = app.world().resource::<Assets<VocaModelAsset>>().get(&model).unwrap().0.meta().arkit_names.clone();
    let h = app.world().resource::<Assets<HeadAsset>>().get(&head).unwrap().0.clone();
    let (jaw_k, smile_k) = (h.expression.index("jawOpen").unwrap(), h.expression.index("mouthSmileLeft").unwrap());
    let still = || SpeechClock { time: 0.0, running: false };
    let presets =
        VrmFace { perfect_sync: false, ..VrmFace::new(model.clone(), head.clone(), avatar.clone()) }.with_expression("happy", 0.6);
    let presets = app.world_mut().spawn((WorldAssetRoot(scene.clone()), presets, VoiceLine::new(line.clone()), still())).id();
    let sync = app.world_mut().spawn((WorldAssetRoot(scene), VrmFace::new(model, head, avatar), VoiceLine::new(line), still())).id();
    let ready = update_until(&mut app, |a| [presets, sync].iter().all(|&e| is_ready(a, e) && a.world().get::<VrmBinding>(e).is_some()));
    assert!(ready, "both avatars bound and their lines ready: {:?}", seen(&app));
    assert!(app.world().get::<VrmBinding>(presets).unwrap().perfect_sync().is_empty());
    assert_eq!(app.world().get::<VrmBinding>(sync).unwrap().perfect_sync().len(), 52, "every ARKit output drives its custom expression");
    // the humanoid's bones became the avatar's joints
    let j = app.world().get::<CharacterJoints>(presets).unwrap().clone();
    assert_eq!((j.global.as_deref(), j.neck.as_deref()), (Some("global"), Some("neck")));
    assert_eq!((j.left_eye.as_deref(), j.right_eye.as_deref()), (Some("eye_L"), Some("eye_R")));
    assert_eq!(names.bone("head"), Some("neck"));

    let at = |app: &mut App, t: f32| {
        for e in [presets, sync] {
            app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t;
        }
        app.update();
    };
    let mouth_sum =
        |app: &App, e: Entity| -> f32 { voca::vrm::MOUTH.iter().map(|m| app.world().get::<VrmBinding>(e).unwrap().weight(m)).sum() };
    // start the lines and let their faces blend in (this app runs 90 updates a second)
    at(&mut app, 0.01);
    for _ in 0..30 {
        app.update();
    }
    let (mut bilabials, mut open_jaw, mut closed_jaw) = (0, 0.0f32, f32::MAX);
    for (start, end, phone) in demo_phones() {
        let bilabial = matches!(phone.as_str(), "m" | "b" | "p");
        let open = matches!(phone.as_str(), "aa" | "ae" | "ah" | "ay" | "aw" | "ao");
        if !(bilabial || open) || end - start < 0.05 {
            continue;
        }
        if open {
            at(&mut app, 0.5 * (start + end));
            let m = app.world().get::<MouthState>(presets).unwrap().clone();
            assert!(matches!(m.shape, MouthShape::C | MouthShape::D | MouthShape::E), "{phone} at {start}: {:?}", m.shape);
            assert!(
                mouth_sum(&app, presets) > 0.4,
                "{phone} at {start}: the mouth presets {:?}",
                app.world().get::<VrmBinding>(presets).unwrap().weights()
            );
            let w = head_morphs(&mut app, presets);
            assert!(w[jaw_k] > 0.12, "{phone}: jawOpen {} on the avatar", w[jaw_k]);
            // perfect sync: the morph is the model's jawOpen
            let s = app.world().get::<VrmBinding>(sync).unwrap().weight(&arkit[arkit.iter().position(|n| n == "jawOpen").unwrap()]);
            let w = head_morphs(&mut app, sync);
            assert!((w[jaw_k] - s).abs() < 1e-5, "perfect-sync jawOpen {} vs expression {s}", w[jaw_k]);
            open_jaw = open_jaw.max(s);
        } else {
            let frames = ((start * 60.0).floor() as i32 - 1)..=((end * 60.0).ceil() as i32 + 1);
            let (mut shut, mut least) = (false, f32::MAX);
            for f in frames {
                at(&mut app, f as f32 / 60.0);
                shut |= app.world().get::<MouthState>(presets).unwrap().shape == MouthShape::A;
                least = least.min(mouth_sum(&app, presets));
                closed_jaw = closed_jaw.min(app.world().get::<VrmBinding>(sync).unwrap().weight("jawOpen"));
            }
            assert!(shut && least < 0.15, "{phone} at {start}: shape A {shut}, least mouth presets {least}");
            bilabials += 1;
        }
        // happy holds through the line: its smile on the mouth (0.6 × 0.75, plus the mouth's own)
        let w = head_morphs(&mut app, presets);
        assert!(w[smile_k] >= 0.45 - 1e-4, "happy smiles: {}", w[smile_k]);
    }
    assert!(bilabials > 0);
    assert!(open_jaw > closed_jaw + 0.1, "perfect-sync jaw {open_jaw} on open vowels vs {closed_jaw} at bilabials");
    // the gaze turns the humanoid's eye bones
    let eye = {
        let world = app.world_mut();
        let mut q = world.query::<(Entity, &Name, &ChildOf)>();
        q.iter(world).find(|(_, n, _)| n.as_str() == "eye_L").map(|(e, _, _)| e).unwrap()
    };
    let rest = app.world().get::<Transform>(eye).unwrap().rotation;
    for e in [presets, sync] {
        app.world_mut().get_mut::<HeadPose>(e).unwrap().gaze = Some(Vec3::new(1.0, 0.8, 1.0));
    }
    for _ in 0..4 {
        app.update();
    }
    let turned = app.world().get::<Transform>(eye).unwrap().rotation;
    assert!(turned.angle_between(rest) > 0.1, "the eye turned to the gaze: {rest:?} → {turned:?}");
    // after the line: the mouth at rest, the emotion still on
    at(&mut app, 6.0);
    for _ in 0..30 {
        app.update();
    }
    assert!(mouth_sum(&app, presets) < 1e-4);
    assert_eq!(app.world().get::<VrmBinding>(sync).unwrap().weight("jawOpen"), 0.0);
    assert_eq!(app.world().get::<VrmBinding>(presets).unwrap().weight("happy"), 0.6);
}

#[test]
fn files_that_are_no_vrm_1_avatar_fail_to_load_and_say_why() {
    let plain = std::fs::read(root().join("assets/characters/visemes.glb")).unwrap();
    // a VRM 0.x file: the `VRM` extension in place of `VRMC_vrm`
    let old = voca::vrm::edit_glb_json(&plain, |j| j["extensions"] = serde_json::json!({"VRM": {"specVersion": "0.0"}})).unwrap();
    let (mut app, _) = gltf_app_with(vec![("ok.glb", plain.clone()), ("plain.vrm", plain), ("old.vrm", old)], true);
    for (file, says) in [("plain.vrm", "no VRMC_vrm"), ("old.vrm", "VRM 0.x")] {
        let h: Handle<VrmAsset> = app.world().resource::<AssetServer>().load(format!("{file}#{VRM_LABEL}"));
        let mut error = None;
        for _ in 0..2000 {
            app.update();
            if let Some(bevy::asset::LoadState::Failed(e)) = app.world().resource::<AssetServer>().get_load_state(h.id()) {
                error = Some(e.to_string());
                break;
            }
        }
        let error = error.unwrap_or_else(|| panic!("{file} did not fail"));
        assert!(error.contains(says), "{file}: {error}");
    }
}

#[test]
fn an_avatar_that_looks_by_expression_follows_the_gaze_with_its_look_expressions() {
    // the shipped avatar with its look-at by expression: lookLeft and lookRight on the ARKit eye shapes
    let shipped = std::fs::read(root().join("assets/characters/default.vrm")).unwrap();
    let parsed = voca::vrm::VrmAvatar::from_bytes(&shipped).unwrap();
    let out_left = parsed.expression("eyeLookOutLeft").unwrap().expression.morph_target_binds[0];
    let bytes = voca::vrm::edit_glb_json(&shipped, |j| {
        let vrm = &mut j["extensions"]["VRMC_vrm"];
        vrm["lookAt"]["type"] = "expression".into();
        for (name, bind) in
            [("lookLeft", out_left), ("lookRight", parsed.expression("eyeLookOutRight").unwrap().expression.morph_target_binds[0])]
        {
            vrm["expressions"]["preset"][name] =
                serde_json::json!({"morphTargetBinds": [{"node": bind.node, "index": bind.index, "weight": 1.0}]});
        }
        for r in ["rangeMapHorizontalOuter", "rangeMapHorizontalInner", "rangeMapVerticalUp", "rangeMapVerticalDown"] {
            vrm["lookAt"][r]["outputScale"] = 1.0.into();
        }
    })
    .unwrap();
    let Avatar { mut app, scene, avatar, model, head, line } = load_avatar(bytes);
    let e = app.world_mut().spawn((WorldAssetRoot(scene), VrmFace::new(model, head, avatar), VoiceLine::new(line))).id();
    assert!(update_until(&mut app, |a| a.world().get::<VrmBinding>(e).is_some() && a.world().get::<CharacterJoints>(e).is_some()));
    let j = app.world().get::<CharacterJoints>(e).unwrap().clone();
    assert_eq!((j.left_eye, j.right_eye), (None, None), "the eyes look by expression: no eye bones");
    // a point 20° to the avatar's left (+x: it faces +z), level with its eyes (the head bone
    // plus the look-at offset: 0.728 m up, 0.1245 m forward)
    let eyes = Vec3::new(0.0, 0.728, 0.1245);
    app.world_mut().get_mut::<HeadPose>(e).unwrap().gaze = Some(eyes + Vec3::new(0.3 * 20f32.to_radians().tan(), 0.0, 0.3));
    for _ in 0..3 {
        app.update();
    }
    let b = app.world().get::<VrmBinding>(e).unwrap().clone();
    let (left, right) = (b.weight("lookLeft"), b.weight("lookRight"));
    // 20° of the 35° range
    assert!((left - 20.0 / 35.0).abs() < 0.08 && right == 0.0, "lookLeft {left}, lookRight {right}");
    assert!((head_morphs(&mut app, e)[out_left.index] - left).abs() < 1e-5, "the bind carries the weight");
    app.world_mut().get_mut::<HeadPose>(e).unwrap().gaze = Some(eyes + Vec3::new(-0.4, 0.0, 0.3));
    for _ in 0..3 {
        app.update();
    }
    let b = app.world().get::<VrmBinding>(e).unwrap().clone();
    assert!(b.weight("lookLeft") == 0.0 && b.weight("lookRight") > 0.99, "53° to the right, past the range: {:?}", b.weights());
}
