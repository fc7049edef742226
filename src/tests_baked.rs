//! Headless ECS tests of baked lines (no model asset, no inference) and of faces rebuilt
//! when their assets change.

use std::sync::Arc;

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use bevy_kira_audio::AudioSource;
use voca::anim::CodeClip;
use voca::export::BakeSettings;
use voca::export::glb::{GlbOptions, MorphTargets, clip_glb};
use voca::head::synthetic;
use voca::net::{SplitMix, StyleMix};

use crate::arkit::{ArkitBinding, ArkitFace};
use crate::assets::{ArkitMapping, BakedClip, HeadAsset, VocaModelAsset};
use crate::talk::*;
use crate::tests_talk::{Setup, is_ready, model_for, model_with, seen, setup_files, sound, speech, update_until};
use crate::{SpeakingStyle, VocaPlugin};

/// `.glb` bytes of `frames` random codes baked on `head` by an untrained network, in style 2,
/// and the code clip they came from.
fn bake(head: &voca::head::HeadModel, frames: usize, targets: MorphTargets, arkit: Vec<String>) -> (Vec<u8>, CodeClip) {
    let model = if arkit.is_empty() { model_for(head.vertex_count()) } else { model_with(head.vertex_count(), arkit, 21) };
    let clip = random_clip(frames, 9);
    let settings = BakeSettings { style: StyleMix::one_hot(2).unwrap(), ..Default::default() };
    let bytes = clip_glb(&clip, &model, head, &settings, &GlbOptions { targets, ..Default::default() }).unwrap();
    (bytes, clip)
}

fn head() -> voca::head::HeadModel {
    synthetic::generate(10, 12)
}

/// An app whose asset server holds `files`, with the model asset removed: nothing can infer.
fn app_without_model(files: Vec<(&str, Vec<u8>)>) -> (App, Handle<HeadAsset>) {
    let Setup { mut app, model, head } = setup_files(true, None, self::head(), files);
    app.world_mut().resource_mut::<Assets<VocaModelAsset>>().remove(&model);
    assert_eq!(app.world().resource::<Assets<VocaModelAsset>>().len(), 0);
    (app, head)
}

/// Plays the baked ARKit line `file` (one of the app's files) on a character with no model
/// whose one mesh has the morph targets `targets`: waits until it is bound and the line is
/// ready, runs the clock for 30 frames, and returns the binding, the clock and the weights.
fn play_on_arkit_character(app: &mut App, file: &str, targets: &[String], mapping: Option<ArkitMapping>) -> (ArkitBinding, f32, Vec<f32>) {
    let mut mesh = Mesh::new(bevy::mesh::PrimitiveTopology::TriangleList, default());
    mesh.set_morph_target_names(targets.to_vec());
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let mapping = mapping.map(|m| app.world_mut().resource_mut::<Assets<ArkitMapping>>().add(m));
    let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load(file.to_string());
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let character = app
        .world_mut()
        .spawn((ArkitFace { model: Handle::default(), mapping }, VoiceLine { audio, instance: None }, BakedLine(baked)))
        .id();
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
fn a_baked_line_drives_the_face_with_no_model_present() {
    let (bytes, clip) = bake(&head(), 60, MorphTargets::Code, Vec::new());
    let (mut app, head) = app_without_model(vec![("line.glb", bytes)]);
    let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load("line.glb");
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let e = app
        .world_mut()
        .spawn((
            TalkingHead { model: Handle::default(), head: head.clone() },
            VoiceLine { audio, instance: None },
            BakedLine(baked),
            SpeakingStyle::one_hot(5),
            IdleLife::default(),
            HeadPose { neck: Some(Quat::IDENTITY), ..default() },
        ))
        .id();
    assert!(update_until(&mut app, |a| is_ready(a, e) && a.world().get::<FaceBuilt>(e).is_some()), "{:?}", seen(&app));
    let built = app.world().get::<FaceBuilt>(e).unwrap().clone();
    assert!(matches!(built.source, Some(FaceSource::Baked(_))), "{:?}", built.source);
    assert!(!built.parts.is_empty() && built.targets > voca::CODE_DIM);
    assert_eq!(app.world().resource::<ClipCache>().pending(), 0, "no inference ran");
    assert_eq!(app.world().resource::<ClipCache>().len(), 0);
    // the face's bias is the decoder's: the bake's base less the template
    let h = app.world().resource::<Assets<HeadAsset>>().get(&head).unwrap().0.clone();
    let bake = voca::baked::BakedClip::from_glb(&bake(&h, 60, MorphTargets::Code, Vec::new()).0, "again").unwrap();
    let model = model_for(h.vertex_count());
    let Decoder::Baked { bias, .. } = baked_decoder(&bake, &h).unwrap() else { panic!() };
    let err = bias.iter().zip(&model.decoder().bias).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(err < 1e-5, "bias from the bake is {err} from the model's");

    // speaks the baked style (2), whatever SpeakingStyle says
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..30 {
        app.update();
    }
    let t = app.world().get::<SpeechClock>(e).unwrap().time;
    let face = app.world().get::<FaceCode>(e).unwrap().clone();
    assert_eq!(face.activity, 1.0);
    let expected = clip.sample(t, &StyleMix::one_hot(2).unwrap());
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    for i in 0..voca::CODE_DIM {
        assert!((w[i] - expected[i]).abs() < 1e-5, "weight {i} at {t} s: {} vs {}", w[i], expected[i]);
    }
    assert_eq!(w[voca::CODE_DIM], 1.0, "the bias is on while speaking");
    assert!(seen(&app).contains(&"started".to_string()), "{:?}", seen(&app));
    // past the end: finished, blended back to neutral
    for _ in 0..60 {
        app.update();
    }
    assert!(seen(&app).contains(&"finished".to_string()), "{:?}", seen(&app));
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    assert!(w[..=voca::CODE_DIM].iter().all(|x| *x == 0.0), "neutral after the line: {:?}", &w[..4]);
    assert_eq!(app.world().get::<FaceCode>(e).unwrap().activity, 0.0);
}

#[test]
fn corrupt_missing_and_misfit_baked_lines_fail_with_a_neutral_face() {
    let good = bake(&head(), 30, MorphTargets::Code, Vec::new()).0;
    let small = bake(&synthetic::generate(6, 7), 30, MorphTargets::Code, Vec::new()).0;
    let arkit = bake(&head(), 30, MorphTargets::Arkit, voca::head::ARKIT_52.iter().map(|s| s.to_string()).collect()).0;
    let files = vec![
        ("corrupt.glb", b"glTF\x02\x00\x00\x00garbage".to_vec()),
        ("half.glb", good[..good.len() / 3].to_vec()),
        ("small.glb", small),
        ("arkit.glb", arkit),
        ("good.glb", good),
    ];
    let (mut app, head) = app_without_model(files);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let cases = [
        ("corrupt.glb", "could not be loaded"),
        ("half.glb", "truncated"),
        ("missing.glb", "could not be loaded"),
        ("small.glb", "vertices"),
        ("arkit.glb", "ARKit shapes; a TalkingHead plays bakes of the model's code targets"),
    ];
    let mut heads = Vec::new();
    for (path, _) in cases {
        let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load(path);
        let th = TalkingHead { model: Handle::default(), head: head.clone() };
        heads.push(app.world_mut().spawn((th, VoiceLine { audio: audio.clone(), instance: None }, BakedLine(baked))).id());
    }
    let failed = |a: &App, e: Entity| matches!(a.world().get::<LineState>(e), Some(LineState::Failed(_)));
    assert!(update_until(&mut app, |a| heads.iter().all(|&e| failed(a, e) && a.world().get::<FaceBuilt>(e).is_some())));
    for (&e, (path, why)) in heads.iter().zip(cases) {
        let Some(LineState::Failed(reason)) = app.world().get::<LineState>(e) else { unreachable!() };
        assert!(reason.contains(why), "{path}: {reason}");
        assert!(seen(&app).iter().any(|s| s.starts_with("failed") && s.contains(why)), "{path}: {:?}", seen(&app));
        // a neutral face, still rendered
        let built = app.world().get::<FaceBuilt>(e).unwrap();
        assert_eq!(built.source, Some(FaceSource::Neutral), "{path}");
        assert!(!built.parts.is_empty(), "{path}: the neutral face has meshes");
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    }
    for _ in 0..20 {
        app.update();
    }
    for &e in &heads {
        assert!(app.world().get::<MorphWeights>(e).unwrap().weights()[..=voca::CODE_DIM].iter().all(|w| *w == 0.0));
    }
    // a good baked line afterwards: the face is rebuilt from it and speaks
    let good: Handle<BakedClip> = app.world().resource::<AssetServer>().load("good.glb");
    let e = heads[0];
    app.world_mut().entity_mut(e).insert((VoiceLine { audio, instance: None }, BakedLine(good)));
    assert!(
        update_until(&mut app, |a| is_ready(a, e)
            && matches!(a.world().get::<FaceBuilt>(e).and_then(|b| b.source), Some(FaceSource::Baked(_)))),
        "{:?}",
        app.world().get::<LineState>(e)
    );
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
fn shared_faces_are_rebuilt_when_their_model_or_head_changes() {
    let Setup { mut app, model, head } = setup_files(true, None, head(), Vec::new());
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let th = TalkingHead { model: model.clone(), head: head.clone() };
    let a = app.world_mut().spawn((th.clone(), VoiceLine { audio: audio.clone(), instance: None })).id();
    let b = app.world_mut().spawn((th, VoiceLine { audio, instance: None })).id();
    let ready = |a_: &App, e: Entity| is_ready(a_, e) && a_.world().get::<FaceBuilt>(e).is_some();
    assert!(update_until(&mut app, |app| ready(app, a) && ready(app, b)));
    let mesh_of = |app: &App, e: Entity| -> Vec<AssetId<Mesh>> {
        let built = app.world().get::<FaceBuilt>(e).unwrap();
        built.parts.iter().map(|p| app.world().get::<Mesh3d>(*p).unwrap().0.id()).collect()
    };
    let first_y = |app: &App, e: Entity| -> f32 {
        let id = mesh_of(app, e)[0];
        let mesh = app.world().resource::<Assets<Mesh>>().get(id).unwrap();
        let Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) = mesh.attribute(Mesh::ATTRIBUTE_POSITION) else { panic!() };
        p[0][1]
    };
    let before = mesh_of(&app, a);
    assert_eq!(before, mesh_of(&app, b));
    assert_eq!(app.world().resource::<SharedFaces>().len(), 1);
    let old_parts = app.world().get::<FaceBuilt>(a).unwrap().parts.clone();
    let y0 = first_y(&app, a);

    // the head asset changes (as a hot reload does): both faces are rebuilt from the new head
    {
        let mut heads = app.world_mut().resource_mut::<Assets<HeadAsset>>();
        let mut h = (*heads.get(&head).unwrap().0).clone();
        h.template.column_mut(1).mapv_inplace(|y| y + 0.05);
        *heads.get_mut(&head).unwrap() = HeadAsset(Arc::new(h));
    }
    assert!(update_until(&mut app, |app| {
        [a, b].iter().all(|&e| app.world().get::<FaceBuilt>(e).is_some_and(|f| !f.parts.is_empty() && f.parts != old_parts))
    }));
    app.update();
    let after = mesh_of(&app, a);
    assert_ne!(after, before, "new meshes");
    assert_eq!(after, mesh_of(&app, b), "still shared");
    assert!((first_y(&app, a) - y0 - 0.05).abs() < 1e-5, "the new template is in the mesh");
    assert_eq!(app.world().resource::<SharedFaces>().len(), 1, "the stale entry was dropped");
    assert!(old_parts.iter().all(|p| app.world().get_entity(*p).is_err()), "the old face meshes are gone");
    let joints = app.world().get::<FaceJoints>(a).unwrap().entities;
    assert_eq!(
        app.world()
            .get::<Children>(a)
            .unwrap()
            .iter()
            .filter(|c| app.world().get::<Name>(*c).is_some_and(|n| n.as_str() == "global"))
            .count(),
        1
    );
    assert!(app.world().get_entity(joints[0]).is_ok());

    // the model changes: the line is computed again and the faces rebuilt
    let old = mesh_of(&app, a);
    {
        let mut models = app.world_mut().resource_mut::<Assets<VocaModelAsset>>();
        let n = models.get(&model).unwrap().0.meta().vertex_count;
        *models.get_mut(&model).unwrap() = VocaModelAsset(Arc::new(model_with(n, Vec::new(), 77)));
    }
    app.update();
    assert!(update_until(&mut app, |app| ready(app, a) && ready(app, b) && mesh_of(app, a) != old));
    assert_eq!(app.world().resource::<SharedFaces>().len(), 1);
    assert_eq!(app.world().resource::<ClipCache>().len(), 1, "the old model's clip was dropped, the new one computed");
    let _ = VocaPlugin::default();
}

/// Curve-file bytes of `clip` baked by `model` in style 2 (`all_styles`: all 8).
fn curves(clip: &CodeClip, model: &voca::net::VocaModel, targets: MorphTargets, all_styles: bool) -> Vec<u8> {
    let settings = BakeSettings { style: StyleMix::one_hot(2).unwrap(), ..Default::default() };
    voca::curves::clip_curves(clip, model, &settings, targets, all_styles).unwrap()
}

fn random_clip(frames: usize, seed: u64) -> CodeClip {
    let mut rng = SplitMix(seed);
    let codes = ndarray::Array3::from_shape_fn((frames, voca::NUM_STYLES, voca::CODE_DIM), |_| rng.uniform());
    CodeClip::new(codes, frames as f32 / 60.0)
}

#[test]
fn curve_files_play_through_the_models_decoder_with_no_inference() {
    let h = head();
    let model = model_for(h.vertex_count());
    let clip = random_clip(60, 4);
    let other = model_with(h.vertex_count(), Vec::new(), 99);
    let files = vec![
        ("line.vcurve", curves(&clip, &model, MorphTargets::Code, false)),
        ("all.vcurve", curves(&clip, &model, MorphTargets::Code, true)),
        ("other.vcurve", curves(&clip, &other, MorphTargets::Code, false)),
        ("broken.vcurve", b"PK\x03\x04 not a zip".to_vec()),
    ];
    let Setup { mut app, model: model_handle, head } = setup_files(true, None, h, files);
    let loaded = app.world().resource::<Assets<VocaModelAsset>>().get(&model_handle).unwrap().0.decoder_fingerprint();
    assert_eq!(loaded, model.decoder_fingerprint(), "the test bakes with the app's model");
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let spawn = |app: &mut App, file: &str, model: Handle<VocaModelAsset>, style: usize| -> Entity {
        let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load(file.to_string());
        let th = TalkingHead { model, head: head.clone() };
        app.world_mut()
            .spawn((th, VoiceLine { audio: audio.clone(), instance: None }, BakedLine(baked), SpeakingStyle::one_hot(style)))
            .id()
    };
    let one = spawn(&mut app, "line.vcurve", model_handle.clone(), 5);
    let all = spawn(&mut app, "all.vcurve", model_handle.clone(), 5);
    let no_model = spawn(&mut app, "line.vcurve", Handle::default(), 0);
    let wrong = spawn(&mut app, "other.vcurve", model_handle.clone(), 0);
    let broken = spawn(&mut app, "broken.vcurve", model_handle.clone(), 0);
    let failed = |a: &App, e: Entity| matches!(a.world().get::<LineState>(e), Some(LineState::Failed(_)));
    assert!(
        update_until(&mut app, |a| is_ready(a, one) && is_ready(a, all) && [no_model, wrong, broken].iter().all(|&e| failed(a, e))),
        "{:?}",
        seen(&app)
    );
    for (e, why) in [
        (no_model, "carries no morph targets: a TalkingHead plays it through its model's decoder"),
        (wrong, "was baked with another model"),
        (broken, "could not be loaded"),
    ] {
        let Some(LineState::Failed(reason)) = app.world().get::<LineState>(e) else { unreachable!() };
        assert!(reason.contains(why), "{reason}");
    }
    assert_eq!(app.world().resource::<ClipCache>().pending(), 0, "no inference ran");
    assert_eq!(app.world().resource::<ClipCache>().len(), 0);
    assert!(update_until(&mut app, |a| a.world().get::<FaceBuilt>(one).is_some()));
    assert_eq!(app.world().get::<FaceBuilt>(one).unwrap().source, Some(FaceSource::Model(model_handle.id())));

    for e in [one, all, no_model] {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    }
    for _ in 0..30 {
        app.update();
    }
    let t = app.world().get::<SpeechClock>(one).unwrap().time;
    // one style: the baked style 2, whatever SpeakingStyle says; all styles: SpeakingStyle (5)
    for (e, style) in [(one, 2), (all, 5)] {
        let expected = clip.sample(t, &StyleMix::one_hot(style).unwrap());
        let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
        for i in 0..voca::CODE_DIM {
            assert!((w[i] - expected[i]).abs() < 2e-3, "style {style}, weight {i} at {t} s: {} vs {}", w[i], expected[i]);
        }
        assert_eq!(w[voca::CODE_DIM], 1.0, "the bias is on while speaking");
    }
    assert!(app.world().get::<MorphWeights>(no_model).unwrap().weights()[..=voca::CODE_DIM].iter().all(|w| *w == 0.0), "neutral");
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
