//! A VRM 1.0 avatar speaks a line through its expressions, an emotion on top.
//!
//! ```sh
//! cargo run --example vrm_avatar --features vrm -- [--avatar characters/default.vrm]
//!                                [--emotion happy] [--weight 0.6] [--presets]
//!                                [--model models/voca-default.onnx] [--line voice/demo.wav]
//!                                [--screenshot OUT.png --at SECONDS]
//! ```
//!
//! The avatar (`assets/characters/default.vrm`, written by `voca-head-build --vrm`) is the
//! default head as a VRM 1.0 file: its mouth presets `aa ih ou ee oh`, blinks, emotions and 52
//! "perfect sync" custom expressions named as ARKit's shapes. The plugin's `.vrm` loader hands the
//! file to Bevy's glTF loader and reads its `VRMC_vrm` extension (`avatar.vrm#VRMC_vrm`);
//! [`VrmFace`] sets the expressions each frame: the perfect-sync ones from the model's ARKit
//! output (or, with `--presets`, the five mouth presets from the line's visemes, as on avatars
//! without perfect sync), idle blinks, and `--emotion` at `--weight` (`happy angry sad relaxed
//! surprised`, or any expression of the avatar), under VRM's override rules. The humanoid's
//! eye bones follow the camera.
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
    avatar: String,
    emotion: Option<String>,
    weight: f32,
    presets: bool,
    model: String,
    line: String,
    screenshot: Option<String>,
    at: f32,
}

fn parse_args() -> Args {
    let mut args = common::Args::from_env("vrm_avatar");
    let a = Args {
        avatar: args.string("--avatar", "characters/default.vrm"),
        emotion: args.value("--emotion"),
        weight: args.parse("--weight", 0.6),
        presets: args.flag("--presets"),
        model: args.string("--model", "models/voca-default.onnx"),
        line: args.string("--line", "voice/demo.wav"),
        screenshot: args.value("--screenshot"),
        at: args.parse("--at", 0.0),
    };
    args.finish();
    a
}

fn main() {
    let args = parse_args();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window { title: "bevy_voca: VRM avatar".into(), resolution: (960u32, 720u32).into(), ..default() }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 120),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, (common::frame_character, look_at_camera, report_binding, screenshot_when_ready))
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .run();
}

#[derive(Component)]
struct Avatar;

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, args: Res<Args>) {
    let line: Handle<AudioSource> = assets.load(args.line.clone());
    let instance = if args.screenshot.is_none() { Some(audio.play(line.clone()).handle()) } else { None };
    let mut face = VrmFace::new(
        assets.load(args.model.clone()),
        assets.load("heads/default.vhead"),
        assets.load(format!("{}#{}", args.avatar, bevy_voca::VRM_LABEL)),
    );
    face.perfect_sync = !args.presets;
    if let Some(emotion) = &args.emotion {
        face = face.with_expression(emotion.clone(), args.weight);
    }
    commands.spawn((
        Avatar,
        WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset(args.avatar.clone()))),
        face,
        IdleLife::default(),
        VoiceLine { audio: line.into(), instance: instance.map(Into::into) },
        SpeechClock { time: args.at, running: false },
    ));
    common::spawn_studio(&mut commands);
}

/// The eyes follow the camera.
fn look_at_camera(camera: Query<&GlobalTransform, With<Camera3d>>, mut avatar: Query<&mut HeadPose, With<Avatar>>) {
    if let (Ok(cam), Ok(mut pose)) = (camera.single(), avatar.single_mut()) {
        pose.gaze = Some(cam.translation());
    }
}

/// Says once how the avatar is driven.
fn report_binding(avatars: Query<&VrmBinding, (With<Avatar>, Added<VrmBinding>)>) {
    for b in &avatars {
        match b.perfect_sync().len() {
            0 => println!("mouth: the aa ih ou ee oh presets"),
            n => println!("mouth: {n} perfect-sync expressions"),
        }
    }
}

/// With `--screenshot`: holds the clock at `--at`; the scene is ready once the line is and the
/// avatar is bound.
fn screenshot_when_ready(
    args: Res<Args>,
    mut avatar: Query<(Option<&LineState>, Option<&VrmBinding>, &mut SpeechClock), With<Avatar>>,
    mut ready: ResMut<common::SceneReady>,
    mut failed: ResMut<common::SceneFailed>,
) {
    if args.screenshot.is_none() {
        return;
    }
    let Ok((state, binding, mut clock)) = avatar.single_mut() else { return };
    clock.time = args.at;
    if let Some(e) = state.and_then(LineState::error) {
        failed.0 = Some(format!("the line failed: {e}"));
    }
    ready.0 = state.is_some_and(LineState::is_ready) && binding.is_some();
}
