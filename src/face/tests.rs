//! Headless ECS tests of talking heads' faces: meshes, sharing, rebuilds, pose and idle life.

use std::sync::Arc;

use bevy::mesh::morph::MorphWeights;
use bevy::mesh::skinning::SkinnedMesh;
use bevy::prelude::*;
use bevy_kira_audio::AudioSource;

use super::mesh::SharedFaces;
use crate::tests::*;
use crate::*;

#[test]
fn head_pose_and_gaze_drive_the_joints_like_the_core_skinning() {
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head.clone()), VoiceLine::new(audio))).id();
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
            TalkingHead::new(model, head),
            VoiceLine::new(audio),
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
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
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
    let th = TalkingHead::new(model, head);
    let a = app.world_mut().spawn((th.clone(), VoiceLine::new(audio.clone()))).id();
    let b = app.world_mut().spawn((th, VoiceLine::new(audio))).id();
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
fn shared_faces_are_rebuilt_when_their_model_or_head_changes() {
    let Setup { mut app, model, head } = setup_files(true, None, head(), Vec::new());
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let th = TalkingHead::new(model.clone(), head.clone());
    let a = app.world_mut().spawn((th.clone(), VoiceLine::new(audio.clone()))).id();
    let b = app.world_mut().spawn((th, VoiceLine::new(audio))).id();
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

/// A head with a 2 s line, its clock stopped at `time`, once the line is ready and the face built.
fn head_with_a_line(time: f32) -> (App, Entity) {
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(2.0)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio), SpeechClock { time, running: false })).id();
    assert!(update_until(&mut app, |a| is_ready(a, e) && a.world().get::<FaceBuilt>(e).is_some()));
    (app, e)
}

#[test]
fn a_face_no_camera_sees_is_not_sampled_or_written_and_catches_up_when_seen() {
    let (mut app, e) = head_with_a_line(0.0);
    let weights = |app: &App| app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    let at = |app: &mut App, t: f32| {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t;
        for _ in 0..12 {
            app.update();
        }
    };
    // no camera: nothing is culled (a server, a headless test)
    at(&mut app, 0.5);
    let seen_at_half = weights(&app);
    assert!(app.world().get::<Unseen>(e).is_none());
    // a camera that sees none of the head's meshes (nothing here marks them visible)
    let camera = app.world_mut().spawn(Camera::default()).id();
    at(&mut app, 1.0);
    assert!(app.world().get::<Unseen>(e).is_some(), "a face whose meshes no view saw is unseen");
    assert_eq!(weights(&app), seen_at_half, "an unseen face's morph weights are not written");
    // the line goes on: it finishes while unseen
    at(&mut app, 2.5);
    assert!(seen(&app).contains(&"finished".to_string()), "events still fire: {:?}", seen(&app));
    // its meshes come into view: written again from its clock
    at(&mut app, 0.5);
    let views: Vec<Entity> = app.world_mut().query_filtered::<Entity, With<ViewVisibility>>().iter(app.world()).collect();
    assert!(!views.is_empty(), "the head's meshes carry a ViewVisibility");
    for &v in &views {
        *app.world_mut().get_mut::<ViewVisibility>(v).unwrap() = ViewVisibility::VISIBLE;
    }
    at(&mut app, 0.5);
    assert!(app.world().get::<Unseen>(e).is_none());
    let back = weights(&app);
    assert!(back.iter().zip(&seen_at_half).all(|(a, b)| (a - b).abs() < 1e-5), "the same frame as before at 0.5 s");
    // without the camera the mesh's visibility no longer matters
    for &v in &views {
        *app.world_mut().get_mut::<ViewVisibility>(v).unwrap() = ViewVisibility::HIDDEN;
    }
    app.world_mut().despawn(camera);
    at(&mut app, 0.5);
    assert!(app.world().get::<Unseen>(e).is_none());
}

#[test]
fn a_line_taken_away_mid_speech_leaves_a_neutral_face_within_100_ms() {
    // barge-in: the game stops a line while the face speaks; 100 ms is 6 frames at 60 fps
    let (mut app, e) = head_with_a_line(0.5);
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = 0.5;
    for _ in 0..20 {
        app.update();
    }
    assert!(app.world().get::<FaceCode>(e).unwrap().activity > 0.99, "speaking at 0.5 s");
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights()[..voca::CODE_DIM].iter().any(|w| w.abs() > 1e-4));
    app.world_mut().entity_mut(e).remove::<VoiceLine>();
    for _ in 0..6 {
        app.update();
    }
    assert_eq!(app.world().get::<FaceCode>(e).unwrap().activity, 0.0);
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    assert!(w[..=voca::CODE_DIM].iter().all(|&x| x == 0.0), "the code and the decoder's bias are off: the template's face");
    const { assert!(STOP_BLEND_SECONDS <= 0.1 && STOP_BLEND_SECONDS < BLEND_SECONDS) };
}

/// A game sets an emotion: the head's code goes through the model's map (here: happy doubles
/// the code and adds 0.1), its held face (both smiles) is a morph target at the emotion's
/// intensity, spoken or not, and changes blend in and out.
#[test]
fn an_emotion_maps_the_code_holds_its_face_in_silence_and_blends_in_and_out() {
    use voca::emotion::{EmotionEntry, EmotionLayer};
    let Setup { mut app, model: _, head } = setup(true, None);
    let n = app.world().resource::<Assets<HeadAsset>>().get(&head).unwrap().0.vertex_count();
    let mut w = weights_with(n, (0..52).map(|i| format!("shape{i}")).collect(), 3);
    let mut matrix = vec![0.0; voca::CODE_DIM * voca::CODE_DIM];
    (0..voca::CODE_DIM).for_each(|i| matrix[i * voca::CODE_DIM + i] = 2.0);
    w.emotions = Some(EmotionLayer {
        arkit_names: vec!["mouthSmileLeft".into(), "mouthSmileRight".into()],
        emotions: vec![EmotionEntry { emotion: EmotionKind::Happy, matrix, offset: vec![0.1; voca::CODE_DIM], face: vec![0.6, 0.6] }],
        description: "test".into(),
    });
    let bytes = w.to_onnx(voca::net::onnx::Precision::F32).unwrap();
    let model = voca::net::VocaModel::from_bytes(&bytes, "emotions.onnx").unwrap();
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(3.0)));
    let glad = Emotion::new(EmotionKind::Happy, 1.0).with_blend_seconds(0.25);
    let clock = SpeechClock { time: 0.5, running: false };
    let happy =
        app.world_mut().spawn((TalkingHead::new(model.clone(), head.clone()), VoiceLine::new(audio.clone()), glad, clock.clone())).id();
    let plain = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio), clock)).id();
    assert!(update_until(&mut app, |a| {
        a.world().get::<FaceBuilt>(happy).is_some()
            && a.world().get::<FaceBuilt>(plain).is_some()
            && is_ready(a, happy)
            && is_ready(a, plain)
    }));
    for e in [happy, plain] {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = 0.5;
    }
    let slot = app.world().get::<FaceBuilt>(happy).unwrap().emotion.expect("the model has emotions: the face has their targets");
    let names = {
        let part = app.world().get::<FaceBuilt>(happy).unwrap().parts()[0];
        let mesh = app.world().get::<Mesh3d>(part).unwrap().0.clone();
        app.world().resource::<Assets<Mesh>>().get(&mesh).unwrap().morph_target_names().unwrap().to_vec()
    };
    assert_eq!(names[slot], "voca_emotion_happy");
    assert_eq!(names[slot + 6], "voca_emotion_relaxed");
    // blended in over 0.25 s, then held
    for _ in 0..20 {
        app.update();
    }
    let weight = |app: &App, e: Entity| app.world().get::<MorphWeights>(e).unwrap().weights()[slot];
    assert_eq!(app.world().get::<FaceCode>(happy).unwrap().emotion[0], 1.0);
    assert_eq!((weight(&app, happy), weight(&app, plain)), (1.0, 0.0));
    // speaking: the same line, mapped
    let plain_code = app.world().get::<FaceCode>(plain).unwrap();
    assert!(plain_code.activity >= 1.0 && !plain_code.code.is_empty(), "{plain_code:?}");
    let (a, b) = (app.world().get::<FaceCode>(happy).unwrap().code.clone(), app.world().get::<FaceCode>(plain).unwrap().code.clone());
    assert_eq!(a.len(), voca::CODE_DIM);
    for (x, y) in a.iter().zip(&b) {
        assert!((x - (2.0 * y + 0.1)).abs() < 1e-4, "{x} is not 2 × {y} + 0.1");
    }
    // after the line, in silence: the code is gone, the face is held
    app.world_mut().get_mut::<SpeechClock>(happy).unwrap().time = 3.5;
    assert!(update_until(&mut app, |a| a.world().get::<FaceCode>(happy).is_some_and(|f| f.activity <= 0.0)));
    app.update();
    assert_eq!(weight(&app, happy), 1.0);
    assert!(app.world().get::<MorphWeights>(happy).unwrap().weights()[..voca::CODE_DIM].iter().all(|x| *x == 0.0));
    // taken off: back to neutral within the default 0.5 s, not at once
    app.world_mut().entity_mut(happy).remove::<Emotion>();
    app.update();
    let fading = weight(&app, happy);
    assert!(fading > 0.9 && fading < 1.0, "{fading}");
    for _ in 0..31 {
        app.update();
    }
    assert_eq!(weight(&app, happy), 0.0);
    // an intensity out of range is made valid, never a panic
    app.world_mut().entity_mut(happy).insert(Emotion { intensities: [f32::NAN, 7.0, 0.0, 0.0, 0.0, 0.0, 0.0], blend_seconds: 0.0 });
    app.update();
    assert_eq!(app.world().get::<FaceCode>(happy).unwrap().emotion[..2], [0.0, 1.0]);
}

/// Mean squared angular velocity of `rotations` (one per 60 fps frame, with their clock times)
/// over the frames whose time is in one of `spans`, (rad/s)².
fn head_motion_energy(frames: &[(f32, Quat)], spans: &[(f32, f32)]) -> f32 {
    let v: Vec<f32> = frames
        .windows(2)
        .filter(|w| spans.iter().any(|(a, b)| w[1].0 >= *a && w[1].0 <= *b))
        .map(|w| (w[1].1.angle_between(w[0].1) * 60.0).powi(2))
        .collect();
    v.iter().sum::<f32>() / v.len().max(1) as f32
}

/// How a line reaches the heads of the prosody test.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Given {
    /// Audio, inferred by the plugin.
    Inferred,
    /// A curve file baked from it (its codes and accents), with the audio.
    Baked,
    /// Pushed into a stream.
    Streamed,
}

#[test]
fn the_voice_nods_the_head_and_raises_the_brows_in_speech_and_silence_stays_idle() {
    for given in [Given::Inferred, Given::Baked, Given::Streamed] {
        voice_nods_the_head(given);
    }
}

fn voice_nods_the_head(given: Given) {
    // the demo line with 1 s of digital silence before and after it
    let demo = voca::audio::AudioClip::load(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/voice/demo.wav"), &Default::default()).unwrap();
    let demo_seconds = demo.duration();
    let mut samples = vec![0.0f32; 16_000];
    samples.extend_from_slice(&demo.samples);
    samples.extend(std::iter::repeat_n(0.0, 16_000));
    let total = samples.len() as f32 / 16_000.0;
    let default_head = voca::head::HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/heads/default.vhead")).unwrap();
    // a bake of the padded line: codes (random: the mouth is not what is measured) and accents
    let padded = voca::audio::AudioClip::new(samples.clone(), 16_000);
    let codes = crate::tests::random_clip(voca::net::frame_count(total), 8)
        .with_prosody(voca::prosody::analyse(&padded, &voca::prosody::ProsodyConfig::default()));
    let files = vec![(
        "line.vcurve",
        crate::tests::curves(&codes, &crate::tests::model_for(default_head.vertex_count()), voca::export::MorphTargets::Code, false),
    )];
    let Setup { mut app, model, head } = crate::tests::setup_files(true, None, default_head, files);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&samples));
    let baked: Handle<crate::BakedClip> = app.world().resource::<AssetServer>().load("line.vcurve");
    // two heads with the same idle life, one without life from the voice
    let mut spawn = |prosody: ProsodyLife| {
        let mut e = app.world_mut().spawn((
            TalkingHead::new(model.clone(), head.clone()),
            IdleLife { seed: 5, ..Default::default() },
            prosody,
            HeadPose { neck: Some(Quat::IDENTITY), ..Default::default() },
        ));
        match given {
            Given::Inferred => e.insert(VoiceLine::new(audio.clone())),
            Given::Baked => e.insert((VoiceLine::new(audio.clone()), crate::BakedLine(baked.clone()))),
            Given::Streamed => {
                let stream = crate::VoiceStream::default();
                stream.push(&samples);
                stream.finish();
                e.insert(stream)
            }
        };
        e.id()
    };
    let on = spawn(ProsodyLife::default());
    let off = spawn(ProsodyLife { nod_radians: 0.0, brow: 0.0 });
    let complete = |a: &App, e: Entity| a.world().get::<LineState>(e).and_then(|s| s.codes()).is_some_and(|c| c.duration.is_finite());
    let ready = |a: &mut App| [on, off].iter().all(|&e| complete(a, e) && a.world().get::<FaceJoints>(e).is_some());
    assert!(update_until(&mut app, ready), "{given:?}: {:?}", crate::tests::seen(&app));
    let brow = app.world().get::<FaceBuilt>(on).unwrap().brow.expect("the default head has ARKit brow shapes");
    let necks = [on, off].map(|e| app.world().get::<FaceJoints>(e).unwrap().entities[1]);
    for e in [on, off] {
        let mut clock = app.world_mut().get_mut::<SpeechClock>(e).unwrap();
        clock.time = 0.0;
        clock.running = true;
    }
    let (mut with, mut without, mut brows) = (Vec::new(), Vec::new(), Vec::new());
    loop {
        app.update();
        let t = app.world().get::<SpeechClock>(on).unwrap().time;
        if t > total - 0.05 {
            break;
        }
        with.push((t, app.world().get::<Transform>(necks[0]).unwrap().rotation));
        without.push((t, app.world().get::<Transform>(necks[1]).unwrap().rotation));
        let w = |e: Entity| app.world().get::<MorphWeights>(e).unwrap().weights()[brow];
        brows.push((t, w(on), w(off)));
    }
    // speech: the line's own span; silence: the padding, once the face has blended in and the
    // last bump has decayed (0.3 s; a live model's stream moves its bumps 0.2 s later, the
    // Whisper model's stream does not)
    let speech = [(1.0, 1.0 + demo_seconds)];
    let silence = [(0.3, 0.95), (1.0 + demo_seconds + 0.35, total - 0.05)];
    let in_silence = |t: f32| silence.iter().any(|(a, b)| t >= *a && t <= *b);
    let (speech_on, silence_on) = (head_motion_energy(&with, &speech), head_motion_energy(&with, &silence));
    let (speech_off, silence_off) = (head_motion_energy(&without, &speech), head_motion_energy(&without, &silence));
    println!(
        "{given:?} line: head-motion energy, mean squared angular velocity (rad/s)²: with prosody {speech_on:.5} in speech, \
         {silence_on:.5} in silence (ratio {:.2}); idle alone {speech_off:.5} in speech, {silence_off:.5} in silence (ratio {:.2})",
        speech_on / silence_on,
        speech_off / silence_off
    );
    // in silence the head moves exactly as idle life alone moves it
    for (a, b) in with.iter().zip(&without).filter(|(a, _)| in_silence(a.0)) {
        assert!(a.1.abs_diff_eq(b.1, 1e-6), "{given:?}: at {} s in silence: {:?} against idle alone {:?}", a.0, a.1, b.1);
    }
    // in speech the voice's nods add clearly to it (idle motion alone is no livelier in speech
    // than in silence: 0.5 times as much here, for the phase its slow sines are in)
    // (a stream leaves its first 0.75 s of speech without accents: the speaker's level is not
    // known yet, so it nods less)
    let bar = if given == Given::Streamed { 2.0 } else { 2.5 };
    assert!(speech_on > bar * silence_on, "{given:?}: speech {speech_on} against silence {silence_on}");
    assert!(speech_on > 4.0 * speech_off, "{given:?}: speech {speech_on} against idle alone in speech {speech_off}");
    assert!(speech_off < 2.0 * silence_off && silence_off > 0.0, "{given:?}: idle alone: speech {speech_off}, silence {silence_off}");
    let most = with.iter().zip(&without).map(|(a, b)| a.1.angle_between(b.1)).fold(0.0f32, f32::max);
    assert!(most > 0.02 && most < 0.07, "{given:?}: the largest nod is a few degrees: {most} rad");
    // brows go up in speech only, and not at all on the head without prosody
    let most_brow = brows.iter().map(|b| b.1).fold(0.0f32, f32::max);
    assert!(most_brow > 0.1 && most_brow <= ProsodyLife::default().brow, "{given:?}: brow raise {most_brow}");
    assert!(brows.iter().filter(|b| in_silence(b.0)).all(|b| b.1 == 0.0), "{given:?}");
    assert!(brows.iter().all(|b| b.2 == 0.0), "{given:?}");
}
