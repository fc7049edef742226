//! The default head speaks a voice line, in sync with the sound.
//!
//! ```sh
//! cargo run --example talking_head -- [--model models/voca-default.onnx] [--line PATH] [--style K]
//!                                     [--screenshot OUT.png --at SECONDS]
//! ```
//!
//! Asset paths are relative to `assets/`. With `--screenshot`, the line is driven by a fixed
//! clock instead of the sound card: the face is posed at `--at` seconds into the line, a PNG is
//! written once the renderer is ready, and the app exits.

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_kira_audio::prelude::*;
use bevy_voca::prelude::*;
use bevy_voca::talk::{FaceBuilt, LineState};

#[derive(Resource, Clone, Debug)]
struct Args {
    model: String,
    head: String,
    line: String,
    style: usize,
    screenshot: Option<String>,
    at: f32,
}

fn parse_args() -> Args {
    let mut a = Args {
        model: "models/voca-default.onnx".into(),
        head: "heads/default.vhead".into(),
        line: "voice/demo.wav".into(),
        style: 0,
        screenshot: None,
        at: 0.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().unwrap_or_default();
        match k.as_str() {
            "--model" => a.model = v(),
            "--head" => a.head = v(),
            "--line" => a.line = v(),
            "--style" => a.style = v().parse().unwrap_or(0),
            "--screenshot" => a.screenshot = Some(v()),
            "--at" => a.at = v().parse().unwrap_or(0.0),
            other => eprintln!("talking_head: unknown argument {other}"),
        }
    }
    a
}

fn main() {
    let args = parse_args();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window { title: "bevy_voca: talking head".into(), resolution: (960u32, 720u32).into(), ..default() }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, (frame_camera, screenshot_when_ready))
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.reason))
        .run();
}

#[derive(Component)]
struct Speaker;

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, args: Res<Args>) {
    let line: Handle<AudioSource> = assets.load(args.line.clone());
    let instance = if args.screenshot.is_none() { Some(audio.play(line.clone()).handle()) } else { None };
    commands.spawn((
        Speaker,
        TalkingHead { model: assets.load(args.model.clone()), head: assets.load(args.head.clone()) },
        VoiceLine { audio: line, instance },
        SpeakingStyle::one_hot(args.style),
        SpeechClock { time: args.at, running: false },
        HeadPose { neck: Some(Quat::IDENTITY), gaze: Some(Vec3::new(0.0, 1.6, 3.0)), ..default() },
        IdleLife::default(),
    ));
    commands.spawn((Camera3d::default(), Transform::from_xyz(0.0, 1.6, 1.0).looking_at(Vec3::new(0.0, 1.6, 0.0), Vec3::Y)));
    commands.spawn((
        DirectionalLight { illuminance: 9000.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(0.6, 2.2, 1.5).looking_at(Vec3::new(0.0, 1.6, 0.0), Vec3::Y),
    ));
    commands.spawn((
        PointLight { intensity: 60_000.0, range: 5.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(-0.8, 1.7, 0.8),
    ));
    commands.insert_resource(GlobalAmbientLight { brightness: 250.0, ..default() });
}

/// Frames the face once the head has loaded: the camera looks at the nose from the front.
fn frame_camera(
    heads: Query<&TalkingHead, With<Speaker>>,
    head_assets: Res<Assets<HeadAsset>>,
    mut camera: Query<&mut Transform, With<Camera3d>>,
    mut pose: Query<&mut HeadPose, With<Speaker>>,
    mut done: Local<bool>,
) {
    if *done {
        return;
    }
    let Ok(th) = heads.single() else { return };
    let Some(head) = head_assets.get(&th.head) else { return };
    let nose =
        head.0.landmark("nose_tip").ok().map(|i| Vec3::new(head.0.template[[i, 0]], head.0.template[[i, 1]], head.0.template[[i, 2]]));
    let Some(nose) = nose else { return };
    let target = nose - Vec3::new(0.0, 0.02, 0.06);
    if let Ok(mut cam) = camera.single_mut() {
        *cam = Transform::from_translation(target + Vec3::new(0.0, 0.01, 0.42)).looking_at(target, Vec3::Y);
    }
    if let Ok(mut p) = pose.single_mut() {
        p.gaze = Some(target + Vec3::new(0.0, 0.0, 0.42));
    }
    *done = true;
}

/// With `--screenshot`: waits until the face is built and the renderer has had time to compile
/// its pipelines, then saves a PNG and exits.
fn screenshot_when_ready(
    mut commands: Commands,
    args: Res<Args>,
    mut built: Query<(&FaceBuilt, Option<&LineState>, Option<&bevy::mesh::morph::MorphWeights>, &mut SpeechClock), With<Speaker>>,
    mut frames: Local<u32>,
    mut waited: Local<u32>,
    mut exit: MessageWriter<AppExit>,
) {
    let Some(path) = args.screenshot.clone() else { return };
    *waited += 1;
    // a fixed clock: the line is held at `--at` (a new line restarts its clock at 0)
    if let Ok((_, _, _, mut clock)) = built.single_mut() {
        clock.time = args.at;
    }
    let ready = match built.single() {
        Ok((_, Some(LineState::Ready { .. }), w, _)) => {
            if *frames == 239 {
                debug!("morph weights at the screenshot: {:?}", w.map(|w| w.weights().iter().take(8).copied().collect::<Vec<_>>()));
            }
            true
        }
        Ok((_, Some(LineState::Failed(why)), _, _)) => {
            error!("the line failed, no screenshot: {why}");
            exit.write(AppExit::error());
            return;
        }
        _ => false,
    };
    if !ready {
        if *waited > 6000 {
            error!("the face or its line was not ready after {} frames", *waited);
            exit.write(AppExit::error());
        }
        return;
    }
    *frames += 1;
    if *frames == 240 {
        commands.spawn(Screenshot::primary_window()).observe(save_to_disk(path));
    }
    if *frames == 250 {
        exit.write(AppExit::Success);
    }
}
