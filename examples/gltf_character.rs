//! A glTF character that is not in the model's topology speaks through its ARKit shapes.
//!
//! ```sh
//! cargo run --example gltf_character -- [--character characters/remeshed.glb]
//!                                       [--mapping characters/remeshed.arkit.ron | --no-mapping]
//!                                       [--model models/voca-default.onnx] [--line voice/demo.wav]
//!                                       [--baked voice/demo.arkit.vcurve]
//!                                       [--visemes [--character characters/visemes.glb]]
//!                                       [--jaw-bone [--character characters/jaw_rig.glb]]
//!                                       [--screenshot OUT.png --at SECONDS]
//! ```
//!
//! The character (`assets/characters/remeshed.glb`, written by
//! `voca-head-build --character`) is the default head remeshed by Loop subdivision: 34 183
//! vertices against the model's 8847, so the model's vertex output cannot drive it. It has
//! ARKit blendshapes instead, eight of them under other names (`Jaw_Open`, `Mouth_Close`, …),
//! two missing (`tongueOut`, `cheekPuff`) and one of its own (`Brows_Raise`). Bevy's glTF loader
//! loads it as any other scene; [`ArkitFace`] writes the model's ARKit-52 output into its morph
//! targets by name, through the mapping file for the renamed ones, and logs what matched.
//! `--no-mapping` shows what happens without the file: the jaw and lip shapes under other
//! names stay still. `--baked` plays a line baked to ARKit curves
//! (`voca bake voice/demo.wav -o voice/demo.arkit.vcurve --targets arkit`, 16 kB) with no model
//! at all.
//!
//! `--visemes` shows a viseme rig instead (`assets/characters/visemes.glb`, written by
//! `voca-head-build --viseme-rig`): the default head whose only morph targets are the 15 OVR
//! visemes (`viseme_sil` … `viseme_U`), as many game characters have; [`VisemeFace`] writes the
//! line's blended viseme weights into them.
//!
//! `--jaw-bone` shows a jaw-bone rig (`assets/characters/jaw_rig.glb`, written by
//! `voca-head-build --jaw-rig`): the default head without its `jawOpen` shape, whose mouth opens
//! as many game characters' do, by turning the skinned `jaw` joint; [`JawBone`] turns it by the
//! model's jaw output while [`ArkitFace`] drives the lip shapes.
//!
//! With `--screenshot`, the line is driven by a fixed clock instead of the sound card: the face
//! is posed at `--at` seconds into the line, a PNG is written, and the app exits.

use bevy::prelude::*;
use bevy::world_serialization::WorldAssetRoot;
use bevy_kira_audio::prelude::*;
// kira's, not bevy_audio's (both preludes have one)
use bevy_kira_audio::AudioSource;
use bevy_voca::prelude::*;

mod common;

#[derive(Resource, Clone, Debug)]
struct Args {
    character: String,
    mapping: Option<String>,
    model: String,
    line: String,
    screenshot: Option<String>,
    at: f32,
    baked: Option<String>,
    visemes: bool,
    jaw_bone: bool,
}

fn parse_args() -> Args {
    let mut args = common::Args::from_env("gltf_character");
    let visemes = args.flag("--visemes");
    let jaw_bone = args.flag("--jaw-bone");
    let character = match (visemes, jaw_bone) {
        (true, _) => "characters/visemes.glb",
        (_, true) => "characters/jaw_rig.glb",
        _ => "characters/remeshed.glb",
    };
    let no_mapping = args.flag("--no-mapping") || jaw_bone;
    let a = Args {
        character: args.string("--character", character),
        mapping: if no_mapping { None } else { Some(args.string("--mapping", "characters/remeshed.arkit.ron")) },
        model: args.string("--model", "models/voca-default.onnx"),
        line: args.string("--line", "voice/demo.wav"),
        screenshot: args.value("--screenshot"),
        at: args.parse("--at", 0.0),
        baked: args.value("--baked"),
        visemes,
        jaw_bone,
    };
    args.finish();
    a
}

fn main() {
    let args = parse_args();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window {
                    title: "bevy_voca: glTF character".into(),
                    resolution: (960u32, 720u32).into(),
                    ..default()
                }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 120),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, (common::frame_character, report_binding, screenshot_when_ready))
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .run();
}

#[derive(Component)]
struct Character;

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, args: Res<Args>) {
    let line: Handle<AudioSource> = assets.load(args.line.clone());
    let instance = if args.screenshot.is_none() { Some(audio.play(line.clone()).handle()) } else { None };
    // ARKit curves need no model
    let model = if args.baked.is_some() { None } else { Some(assets.load(args.model.clone())) };
    let mut character = commands.spawn((
        Character,
        WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset(args.character.clone()))),
        VoiceLine { audio: line.into(), instance: instance.map(Into::into) },
        SpeechClock { time: args.at, running: false },
    ));
    match (args.visemes, model) {
        // the rig's visemes come from the model through its own head's lip landmarks
        (true, Some(model)) => character.insert(VisemeFace::new(model, assets.load("heads/default.vhead"), VisemeSet::Ovr)),
        (_, model) => {
            character.insert(ArkitFace { model, mapping: args.mapping.clone().filter(|_| !args.visemes).map(|m| assets.load(m)) })
        }
    };
    if args.jaw_bone {
        // the rig's own joint, named as the head's skin names it
        character.insert(JawBone::new("jaw"));
    }
    if let Some(path) = &args.baked {
        character.insert(BakedLine(assets.load::<BakedClip>(path.clone())));
    }
    common::spawn_studio(&mut commands);
}

/// Says once which morph targets the model drives.
fn report_binding(
    faces: Query<&ArkitBinding, (With<Character>, Added<ArkitBinding>)>,
    rigs: Query<&VisemeBinding, (With<Character>, Added<VisemeBinding>)>,
) {
    for b in &faces {
        println!("driven ARKit shapes ({}): {}", b.matched().len(), b.matched().join(" "));
        println!("morph targets nothing drives: {:?}", b.unmatched());
    }
    for b in &rigs {
        println!("driven visemes ({}): {}", b.matched().len(), b.matched().join(" "));
        println!("morph targets nothing drives: {:?}", b.unmatched());
    }
}

/// With `--screenshot`: holds the clock at `--at`; the scene is ready once the line is and the
/// character is bound.
fn screenshot_when_ready(
    args: Res<Args>,
    mut character: Query<(Option<&LineState>, Option<&ArkitBinding>, Option<&VisemeBinding>, &mut SpeechClock), With<Character>>,
    mut ready: ResMut<common::SceneReady>,
    mut failed: ResMut<common::SceneFailed>,
) {
    if args.screenshot.is_none() {
        return;
    }
    let Ok((state, binding, rig, mut clock)) = character.single_mut() else { return };
    clock.time = args.at;
    if let Some(e) = state.and_then(LineState::error) {
        failed.0 = Some(format!("the line failed: {e}"));
    }
    ready.0 = state.is_some_and(LineState::is_ready) && (binding.is_some() || rig.is_some());
}
