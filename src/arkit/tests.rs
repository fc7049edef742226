//! Headless ECS tests of ARKit characters: binding by name and mapping file, baked ARKit lines
//! and curves, and glTF characters loaded by Bevy's own loader.

use std::sync::Arc;

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use bevy_kira_audio::AudioSource;
use voca::export::glb::MorphTargets;

use crate::tests::*;
use crate::*;

fn play_on_arkit_character(app: &mut App, file: &str, targets: &[String], mapping: Option<ArkitMapping>) -> (ArkitBinding, f32, Vec<f32>) {
    let mut mesh = Mesh::new(bevy::mesh::PrimitiveTopology::TriangleList, default());
    mesh.set_morph_target_names(targets.to_vec());
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let mapping = mapping.map(|m| app.world_mut().resource_mut::<Assets<ArkitMapping>>().add(m));
    let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load(file.to_string());
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let character = app.world_mut().spawn((ArkitFace { model: None, mapping }, VoiceLine::new(audio), BakedLine(baked))).id();
    let node = app.world_mut().spawn((MorphWeights::new(vec![0.0; targets.len()], Some(mesh)).unwrap(), ChildOf(character))).id();
    assert!(update_until(app, |a| is_ready(a, character) && a.world().get::<ArkitBinding>(character).is_some()), "{:?}", seen(app));
    let binding = app.world().get::<ArkitBinding>(character).unwrap().clone();
    app.world_mut().get_mut::<SpeechClock>(character).unwrap().running = true;
    for _ in 0..30 {
        app.update();
    }
    let t = app.world().get::<SpeechClock>(character).unwrap().time;
    (binding, t, app.world().get::<MorphWeights>(node).unwrap().weights().to_vec())
}

#[test]
fn arkit_faces_drive_morph_targets_by_name_with_a_mapping_file() {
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
    let character = app.world_mut().spawn((ArkitFace { model: Some(model), mapping: Some(mapping) }, VoiceLine::new(audio))).id();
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
fn an_arkit_face_plays_a_baked_arkit_line_with_no_model() {
    // the test head's shapes are synthetic::TOY_EXPRESSIONS
    let names: Vec<String> = voca::head::ARKIT_52.iter().map(|s| s.to_string()).collect();
    let (bytes, _) = bake(&head(), 60, MorphTargets::Arkit, names);
    let (mut app, _) = app_without_model(vec![("line.glb", bytes.clone())]);
    let bake = voca::baked::BakedClip::from_glb(&bytes, "line.glb").unwrap();
    // a character whose mesh names two shapes its own way, and one shape ARKit does not have
    let mut targets: Vec<String> = vec!["Jaw_Open".into(), "mouthClose".into(), "Mouth_Funnel".into(), "wrinkle".into()];
    targets.extend(["mouthSmileLeft", "mouthSmileRight", "eyeBlinkLeft"].map(String::from));
    let mapping = ArkitMapping {
        names: [("jawOpen", "Jaw_Open"), ("mouthFunnel", "Mouth_Funnel")].iter().map(|(a, b)| (a.to_string(), b.to_string())).collect(),
    };
    let (binding, t, w) = play_on_arkit_character(&mut app, "line.glb", &targets, Some(mapping));
    assert_eq!(binding.unmatched, vec!["wrinkle".to_string()]);
    assert!(binding.matched.contains(&"jawOpen".to_string()) && binding.matched.contains(&"mouthFunnel".to_string()));
    let mut expect = vec![0.0; bake.names.len()];
    bake.sample_into(t, &mut expect);
    for (k, name) in targets.iter().enumerate() {
        let arkit = match name.as_str() {
            "Jaw_Open" => "jawOpen",
            "Mouth_Funnel" => "mouthFunnel",
            n => n,
        };
        let want = bake.names.iter().position(|n| n == arkit).map_or(0.0, |i| expect[i].clamp(0.0, 1.0));
        assert!((w[k] - want).abs() < 1e-5, "{name} at {t} s: {} vs {want}", w[k]);
    }
    assert!(w.iter().any(|x| *x > 0.0), "the face moves: {w:?}");
}

#[test]
fn an_arkit_face_plays_arkit_curves_with_no_model() {
    let names: Vec<String> = voca::head::ARKIT_52.iter().map(|s| s.to_string()).collect();
    let model = model_with(head().vertex_count(), names, 21);
    let bytes = curves(&random_clip(60, 8), &model, MorphTargets::Arkit, false);
    assert!(bytes.len() < 10_000, "an ARKit curve of 1 s is {} bytes", bytes.len());
    let (mut app, _) = app_without_model(vec![("line.vcurve", bytes.clone())]);
    let bake = voca::curves::read_curves(&bytes, "line.vcurve").unwrap();
    let targets: Vec<String> = ["jawOpen", "mouthClose", "mouthFunnel", "mouthSmileLeft", "wrinkle"].map(String::from).to_vec();
    let (binding, t, w) = play_on_arkit_character(&mut app, "line.vcurve", &targets, None);
    assert_eq!(binding.unmatched, vec!["wrinkle".to_string()]);
    let mut expect = vec![0.0; bake.names.len()];
    bake.sample_into(t, &mut expect);
    for (k, name) in targets.iter().enumerate() {
        let want = bake.names.iter().position(|n| n == name).map_or(0.0, |i| expect[i].clamp(0.0, 1.0));
        assert!((w[k] - want).abs() < 1e-5, "{name} at {t} s: {} vs {want}", w[k]);
    }
    assert!(w.iter().any(|x| *x > 0.0), "the face moves: {w:?}");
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

    // a character: the toy head as glTF with its ARKit-named shapes (not the model's decoder)
    let head = voca::head::synthetic::toy_head();
    let model = crate::tests::model_with(head.vertex_count(), TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(), 13);
    let still = CodeClip::new(ndarray::Array3::zeros((2, voca::NUM_STYLES, voca::CODE_DIM)), 2.0 / 60.0);
    let opts = GlbOptions { targets: MorphTargets::Arkit, ..Default::default() };
    let bytes = clip_glb(&still, &model, &head, &BakeSettings::default(), &opts).unwrap();
    let (mut app, handle) = gltf_app(bytes, true);
    let scene = app.world().resource::<Assets<bevy::gltf::Gltf>>().get(&handle).unwrap().default_scene.clone().unwrap();
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let samples: Vec<f32> = (0..16000).map(|i| 0.3 * (i as f32 * 0.06).sin() * ((i / 2000) % 2) as f32).collect();
    let sound = crate::tests::sound(&samples);
    let audio = app.world_mut().resource_mut::<Assets<bevy_kira_audio::AudioSource>>().add(sound);
    let character =
        app.world_mut().spawn((WorldAssetRoot(scene), ArkitFace { model: Some(model), mapping: None }, VoiceLine::new(audio))).id();
    let bound = crate::tests::update_until(&mut app, |a| {
        crate::tests::is_ready(a, character) && a.world().get::<ArkitBinding>(character).is_some()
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
    let m = &app.world().resource::<Assets<VocaModelAsset>>().iter().next().unwrap().1.0;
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

    // the character `voca-head-build --character` wrote: another topology, eight shapes
    // renamed, two missing, one of its own; loaded by Bevy's glTF loader
    let root = env!("CARGO_MANIFEST_DIR");
    let bytes = std::fs::read(format!("{root}/assets/characters/remeshed.glb")).unwrap();
    let mapping: ArkitMapping =
        ron::from_str(&std::fs::read_to_string(format!("{root}/assets/characters/remeshed.arkit.ron")).unwrap()).unwrap();
    assert_eq!(mapping.names.get("jawOpen").map(String::as_str), Some("Jaw_Open"));
    let head = voca::head::HeadModel::load(format!("{root}/assets/heads/default.vhead")).unwrap();
    let arkit_names = head.expression.names.clone();
    let model = crate::tests::model_with(head.vertex_count(), arkit_names.clone(), 17);
    let (mut app, handle) = gltf_app(bytes, true);
    let scene = app.world().resource::<Assets<bevy::gltf::Gltf>>().get(&handle).unwrap().default_scene.clone().unwrap();
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let mapping = app.world_mut().resource_mut::<Assets<ArkitMapping>>().add(mapping);
    let samples: Vec<f32> = (0..16000).map(|i| 0.3 * (i as f32 * 0.06).sin() * ((i / 2000) % 2) as f32).collect();
    let audio = app.world_mut().resource_mut::<Assets<bevy_kira_audio::AudioSource>>().add(crate::tests::sound(&samples));
    let character = app
        .world_mut()
        .spawn((WorldAssetRoot(scene), ArkitFace { model: Some(model), mapping: Some(mapping) }, VoiceLine::new(audio)))
        .id();
    let bound = crate::tests::update_until(&mut app, |a| {
        crate::tests::is_ready(a, character) && a.world().get::<ArkitBinding>(character).is_some()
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
    let m = &app.world().resource::<Assets<VocaModelAsset>>().iter().next().unwrap().1.0;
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
fn an_arkit_face_raises_its_brows_on_the_lines_stressed_syllables() {
    // inferred, and baked to ARKit curves that carry the line's accents
    for baked in [false, true] {
        arkit_brows(baked);
    }
}

fn arkit_brows(baked: bool) {
    let mut names: Vec<String> = (0..52).map(|i| format!("shape{i}")).collect();
    names[0] = "jawOpen".into();
    names[1] = "browInnerUp".into();
    let model = model_with(10, names, 5);
    // syllables every 0.25 s at 120 Hz, every fourth one 8 dB louder and 4 semitones higher
    let stressed = |t: f32| (t / 0.25) as usize % 4 == 1;
    let mut phase = 0.0f32;
    let line: Vec<f32> = (0..32_000)
        .map(|i| {
            let t = i as f32 / 16_000.0;
            let f0 = if stressed(t) { 151.2 } else { 120.0 };
            phase = (phase + std::f32::consts::TAU * f0 / 16_000.0) % std::f32::consts::TAU;
            let env = 0.5 - 0.5 * (std::f32::consts::TAU * (t / 0.25).fract()).cos();
            let amp = 0.1 * env * if stressed(t) { 2.5 } else { 1.0 };
            amp * (1..=8).map(|k| (phase * k as f32).sin() / k as f32).sum::<f32>()
        })
        .collect();
    let accents = voca::prosody::analyse(&voca::audio::AudioClip::new(line.clone(), 16_000), &voca::prosody::ProsodyConfig::default());
    let bake = curves(&random_clip(120, 6).with_prosody(accents), &model, MorphTargets::Arkit, false);
    let Setup { mut app, .. } = setup_files(true, None, head(), vec![("line.vcurve", bake)]);
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let file: Handle<BakedClip> = app.world().resource::<AssetServer>().load("line.vcurve");
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&line));
    let mut mesh = Mesh::new(bevy::mesh::PrimitiveTopology::TriangleList, bevy::asset::RenderAssetUsages::default());
    mesh.set_morph_target_names(vec!["jawOpen".into(), "browInnerUp".into()]);
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    // one character with the default ProsodyLife, one with its brow raise off; both with a neck
    // joint of their own (CharacterJoints) and idle life without its own head motion, so that
    // the neck moves with the voice's nods alone
    let mut spawn = |life: ProsodyLife| {
        let joints = CharacterJoints { neck: Some("Neck".into()), ..default() };
        let idle = IdleLife { head_motion_radians: 0.0, ..default() };
        let pose = HeadPose { neck: Some(Quat::IDENTITY), ..default() };
        let c = app.world_mut().spawn((ArkitFace::new(model.clone()), VoiceLine::new(audio.clone()), life, joints, idle, pose)).id();
        if baked {
            app.world_mut().entity_mut(c).insert(BakedLine(file.clone()));
        }
        let node = app.world_mut().spawn((MorphWeights::new(vec![0.0; 2], Some(mesh.clone())).unwrap(), ChildOf(c))).id();
        let neck = app.world_mut().spawn((Name::new("Neck"), Transform::from_rotation(Quat::from_rotation_x(0.1)), ChildOf(c))).id();
        (c, node, neck)
    };
    let (on, on_node, on_neck) = spawn(ProsodyLife::default());
    let (off, off_node, _) = spawn(ProsodyLife { brow: 0.0, ..default() });
    assert!(update_until(&mut app, |a| [on, off].iter().all(|&c| is_ready(a, c) && a.world().get::<ArkitBinding>(c).is_some())));
    // a baked line plays its ARKit weights, not the model's inference
    assert_eq!(app.world().get::<LineState>(on).unwrap().codes().is_none(), baked);
    for c in [on, off] {
        app.world_mut().get_mut::<SpeechClock>(c).unwrap().running = true;
    }
    let (mut most, mut raised, mut nod) = (0.0f32, 0usize, 0.0f32);
    for _ in 0..110 {
        app.update();
        let neck = app.world().get::<Transform>(on_neck).unwrap().rotation;
        nod = nod.max(neck.angle_between(Quat::from_rotation_x(0.1)));
        let w = |n: Entity| app.world().get::<MorphWeights>(n).unwrap().weights().to_vec();
        let (a, b) = (w(on_node), w(off_node));
        assert_eq!(a[0], b[0], "the mouth is the model's alone");
        assert!(a[1] >= b[1] && a[1] <= 1.0, "the raise is added, at most 1: {} and {}", a[1], b[1]);
        most = most.max(a[1] - b[1]);
        raised += usize::from(a[1] > b[1]);
    }
    let brow = app.world().get::<FaceCode>(on).unwrap().brow;
    assert!(most > 0.1, "baked {baked}: the brows go up on the stressed syllables: at most {most} (raw {brow})");
    assert!(raised < 100, "baked {baked}: and only around them: {raised} of 110 frames");
    assert!(nod > 0.02 && nod < 0.07, "baked {baked}: the character's own neck nods on them: at most {nod} rad");
}
