//! Headless ECS tests of the characters beyond the default head: a viseme rig (OVR names, and
//! Rhubarb shapes through a mapping), a 2D sprite mouth and a jaw-bone rig follow the demo line
//! through the shipped model: open on its open vowels, closed on its bilabials.

use std::sync::Arc;

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use bevy_kira_audio::AudioSource;
use voca::visemes::MouthShape;

use crate::tests::*;
use crate::*;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

struct Rig {
    app: App,
    ovr: Entity,
    ovr_mesh: Entity,
    rhubarb: Entity,
    rhubarb_mesh: Entity,
    sprite: Entity,
    jaw: Entity,
    jaw_joint: Entity,
}

fn morph_child(app: &mut App, parent: Entity, names: &[&str]) -> Entity {
    let mut mesh = Mesh::new(bevy::mesh::PrimitiveTopology::TriangleList, default());
    mesh.set_morph_target_names(names.iter().map(|s| s.to_string()).collect());
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    app.world_mut().spawn((MorphWeights::new(vec![0.0; names.len()], Some(mesh)).unwrap(), ChildOf(parent))).id()
}

/// The shipped model and head, the demo line, and four characters speaking it.
fn rig() -> Rig {
    let Setup { mut app, .. } = setup(true, None);
    let model = voca::net::VocaModel::load(root().join("assets/models/voca-default.onnx")).unwrap();
    let head = voca::head::HeadModel::load(root().join("assets/heads/default.vhead")).unwrap();
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let head = app.world_mut().resource_mut::<Assets<HeadAsset>>().add(HeadAsset(Arc::new(head)));
    let clip = voca::audio::AudioClip::load(root().join("assets/voice/demo.wav"), &Default::default()).unwrap();
    let line = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&clip.samples));
    let still = || SpeechClock { time: 0.0, running: false };
    // an OVR rig named as Ready Player Me avatars are, with a jaw bone
    let ovr =
        app.world_mut().spawn((VisemeFace::new(model.clone(), head.clone(), VisemeSet::Ovr), VoiceLine::new(line.clone()), still())).id();
    let ovr_mesh = morph_child(&mut app, ovr, &["viseme_sil", "viseme_PP", "viseme_FF", "viseme_aa", "viseme_O", "viseme_U", "wrinkle"]);
    // a rig with Rhubarb's shapes under its own names
    let mapping =
        ArkitMapping { names: [("A", "MBP"), ("D", "AI"), ("X", "rest")].iter().map(|(a, b)| (a.to_string(), b.to_string())).collect() };
    let mapping = app.world_mut().resource_mut::<Assets<ArkitMapping>>().add(mapping);
    let rhubarb = app
        .world_mut()
        .spawn((
            VisemeFace::new(model.clone(), head.clone(), VisemeSet::Rhubarb).with_mapping(mapping),
            VoiceLine::new(line.clone()),
            still(),
        ))
        .id();
    let rhubarb_mesh = morph_child(&mut app, rhubarb, &["MBP", "mouth_B", "mouth_C", "AI", "rest"]);
    let sprite = app.world_mut().spawn((SpriteMouth::new(model.clone(), head.clone()), VoiceLine::new(line.clone()), still())).id();
    // a rig whose jaw is a bone, its lips on ARKit morph targets
    let jaw = app.world_mut().spawn((ArkitFace::new(model.clone()), JawBone::new("jaw"), VoiceLine::new(line), still())).id();
    let skull = app.world_mut().spawn((Name::new("skull"), Transform::default(), ChildOf(jaw))).id();
    let jaw_joint = app.world_mut().spawn((Name::new("jaw"), Transform::from_rotation(Quat::from_rotation_y(0.1)), ChildOf(skull))).id();
    morph_child(&mut app, jaw, &["mouthClose", "mouthFunnel"]);
    let all = [ovr, rhubarb, sprite, jaw];
    assert!(update_until(&mut app, |a| all.iter().all(|&e| is_ready(a, e))), "{:?}", seen(&app));
    Rig { app, ovr, ovr_mesh, rhubarb, rhubarb_mesh, sprite, jaw, jaw_joint }
}

/// Sets every character's clock to `t` (s) and runs a frame.
fn at(r: &mut Rig, t: f32) {
    for e in [r.ovr, r.rhubarb, r.sprite, r.jaw] {
        r.app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t;
    }
    r.app.update();
}

#[test]
fn viseme_rigs_sprites_and_jaw_bones_follow_the_demo_line() {
    let mut r = rig();
    let phones = demo_phones();
    // before the line: neutral (sil, X, closed jaw)
    at(&mut r, 0.0);
    for _ in 0..20 {
        r.app.update();
    }
    // the bindings found their targets by name, with and without the set's prefix
    let b = r.app.world().get::<VisemeBinding>(r.ovr).unwrap().clone();
    assert_eq!(b.matched(), ["FF", "O", "PP", "U", "aa", "sil"]);
    assert_eq!(b.unmatched(), ["wrinkle"]);
    let b = r.app.world().get::<VisemeBinding>(r.rhubarb).unwrap().clone();
    assert_eq!(b.matched(), ["A", "B", "C", "D", "X"]);
    let mut bilabials_checked = 0;
    let (mut open_jaw, mut closed_jaw) = (0.0f32, f32::MAX);
    for (start, end, phone) in &phones {
        let bilabial = matches!(phone.as_str(), "m" | "b" | "p");
        let open = matches!(phone.as_str(), "aa" | "ae" | "ah" | "ay" | "aw" | "ao");
        if !(bilabial || open) || end - start < 0.05 {
            continue;
        }
        if open {
            // the middle of the vowel: open on every character
            at(&mut r, 0.5 * (start + end));
            let m = r.app.world().get::<MouthState>(r.ovr).unwrap().clone();
            assert!(matches!(m.shape, MouthShape::C | MouthShape::D | MouthShape::E), "{phone} at {start}: {:?}", m.shape);
            let vowels: f32 = ["aa", "E", "I", "O", "U"].iter().map(|v| m.ovr(v)).sum();
            assert!(vowels > 0.5 && m.ovr("PP") < 0.1, "{phone}: {:?}", m.ovr);
            let w = r.app.world().get::<MorphWeights>(r.ovr_mesh).unwrap().weights().to_vec();
            assert!(w[1] < 0.1, "{phone}: no PP on the rig: {w:?}");
            if phone == "aa" {
                assert!(w[3] > 0.3, "aa on the rig's viseme_aa: {w:?}");
            }
            let idx = r.app.world().get::<SpriteMouth>(r.sprite).unwrap().index;
            assert!([2, 3, 4].contains(&idx), "{phone}: sprite frame {idx}");
            let jaw = r.app.world().get::<JawBone>(r.jaw).unwrap().opening;
            open_jaw = open_jaw.max(jaw);
        } else {
            // a bilabial closes at some frame within it (±1 frame)
            let frames = ((start * 60.0).floor() as i32 - 1)..=((end * 60.0).ceil() as i32 + 1);
            let (mut viseme, mut pp, mut sprite) = (false, 0.0f32, false);
            for f in frames {
                at(&mut r, f as f32 / 60.0);
                viseme |= r.app.world().get::<MouthState>(r.ovr).unwrap().shape == MouthShape::A;
                pp = pp.max(r.app.world().get::<MorphWeights>(r.ovr_mesh).unwrap().weights()[1]);
                sprite |= r.app.world().get::<SpriteMouth>(r.sprite).unwrap().index == 0;
                closed_jaw = closed_jaw.min(r.app.world().get::<JawBone>(r.jaw).unwrap().opening);
            }
            assert!(viseme && pp > 0.5 && sprite, "{phone} at {start}: A {viseme}, PP {pp}, sprite {sprite}");
            bilabials_checked += 1;
        }
    }
    assert!(bilabials_checked > 0, "the demo line has bilabials of at least 50 ms");
    assert!(open_jaw > 0.2 && open_jaw > closed_jaw + 0.15, "jaw opening {open_jaw} on open vowels vs {closed_jaw} at bilabials");
    // the jaw joint turns about x from its rest rotation, and the Rhubarb rig cross-fades
    let q = r.app.world().get::<Transform>(r.jaw_joint).unwrap().rotation;
    let opening = r.app.world().get::<JawBone>(r.jaw).unwrap().opening;
    let want = Quat::from_rotation_y(0.1) * Quat::from_rotation_x(0.35 * opening);
    // (compared by components: `angle_between` of two equal f32 quaternions can read 3e-4 rad,
    // `acos` near 1 losing the last bits)
    assert!(q.abs_diff_eq(want, 1e-5) || q.abs_diff_eq(-want, 1e-5), "{q:?} vs {want:?}");
    let w = r.app.world().get::<MorphWeights>(r.rhubarb_mesh).unwrap().weights().to_vec();
    assert!(w.iter().all(|x| (0.0..=1.0).contains(x)) && w.iter().sum::<f32>() <= 1.0 + 1e-4, "{w:?}");
    // after the line: neutral again
    at(&mut r, 6.0);
    for _ in 0..40 {
        r.app.update();
    }
    let m = r.app.world().get::<MouthState>(r.ovr).unwrap().clone();
    assert_eq!(m.shape, MouthShape::X);
    assert!(m.ovr("sil") > 0.99, "{:?}", m.ovr);
    assert_eq!(r.app.world().get::<SpriteMouth>(r.sprite).unwrap().index, 8);
    assert_eq!(r.app.world().get::<JawBone>(r.jaw).unwrap().opening, 0.0);
    let w = r.app.world().get::<MorphWeights>(r.rhubarb_mesh).unwrap().weights().to_vec();
    assert!(w[4] > 0.99, "rest shape after the line: {w:?}");
}

#[test]
fn head_pose_and_gaze_turn_a_foreign_characters_named_joints() {
    let Setup { mut app, .. } = setup(true, None);
    // a rig: Hips → Neck → Head → LeftEye/RightEye, with rest rotations of its own
    let rig = app.world_mut().spawn((Transform::default(), CharacterJoints::humanoid())).id();
    let spawn = |app: &mut App, name: &str, parent: Entity, t: Transform| {
        app.world_mut().spawn((Name::new(name.to_string()), t, ChildOf(parent))).id()
    };
    let hips = spawn(&mut app, "Hips", rig, Transform::from_xyz(0.0, 1.0, 0.0));
    let neck_rest = Quat::from_rotation_x(0.1);
    let neck = spawn(&mut app, "Neck", hips, Transform::from_xyz(0.0, 0.5, 0.0).with_rotation(neck_rest));
    let head = spawn(&mut app, "Head", neck, Transform::from_xyz(0.0, 0.1, 0.0));
    let eye_rest = Quat::from_rotation_y(0.05);
    let left = spawn(&mut app, "LeftEye", head, Transform::from_xyz(0.03, 0.08, 0.08).with_rotation(eye_rest));
    let right = spawn(&mut app, "RightEye", head, Transform::from_xyz(-0.03, 0.08, 0.08).with_rotation(eye_rest));
    let turn = Quat::from_rotation_y(0.3);
    let target = Vec3::new(0.5, 1.7, 1.0);
    *app.world_mut().get_mut::<HeadPose>(rig).unwrap() = HeadPose { neck: Some(turn), gaze: Some(target), ..default() };
    for _ in 0..5 {
        app.update();
    }
    let q = app.world().get::<Transform>(neck).unwrap().rotation;
    assert!(q.angle_between(neck_rest * turn) < 1e-5, "the neck takes the pose on top of its rest rotation");
    assert_eq!(app.world().get::<Transform>(head).unwrap().rotation, Quat::IDENTITY, "no global rotation asked: Head untouched");
    for eye in [left, right] {
        let g = app.world().get::<GlobalTransform>(eye).unwrap().compute_transform();
        let looks = g.rotation * Vec3::Z;
        let want = (target - g.translation).normalize();
        assert!(looks.angle_between(want) < 0.02, "the eye looks at the target: {looks} vs {want}");
    }
    // far outside the eye's reach: clamped
    app.world_mut().get_mut::<HeadPose>(rig).unwrap().gaze = Some(Vec3::new(0.0, 1.7, -5.0));
    for _ in 0..5 {
        app.update();
    }
    let r = app.world().get::<Transform>(left).unwrap().rotation;
    assert!((r * eye_rest.inverse()).angle_between(Quat::IDENTITY) <= MAX_GAZE_RADIANS + 1e-4);
}
