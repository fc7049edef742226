//! The default head speaks a voice line, in sync with the sound.
//!
//! ```sh
//! cargo run --example talking_head -- [--model models/voca-default.onnx] [--line PATH] [--style K]
//!                                     [--baked [voice/demo.glb]] [--emotion happy:0.7]
//!                                     [--screenshot OUT.png --at SECONDS] [--panel]
//! ```
//!
//! `--emotion` sets the face's [`Emotion`] (`happy`, `sad:0.5`, a mix `angry:0.5,disgusted:0.3`).
//!
//! `--baked` plays the line from its bake (`voca bake voice/demo.wav -o voice/demo.glb`) with
//! no model loaded: no inference, and the style is the one it was baked in. `--baked
//! voice/demo.vcurve` plays the line's curve file (32 kB against the `.glb`'s 3.6 MB) through the
//! model's decoder: the model is loaded, but nothing is inferred.
//!
//! The inspector panel (`VocaInspectorPlugin`, feature `inspector`; shown unless taking a screenshot; `--panel` shows it then too) mixes the 8
//! styles, sets identity shapes, head pose and gaze, plays, pauses and seeks the line, and plots
//! the lip distance live. Asset paths are relative to `assets/`. With `--screenshot`, the line is driven by a fixed
//! clock instead of the sound card: the face is posed at `--at` seconds into the line, a PNG is
//! written once the renderer is ready, and the app exits.

use bevy::prelude::*;
use bevy_kira_audio::prelude::*;
// kira's, not bevy_audio's (both preludes have one)
use bevy_kira_audio::AudioSource;
use bevy_voca::FaceBuilt;
use bevy_voca::prelude::*;

mod common;

#[derive(Resource, Clone, Debug)]
struct Args {
    model: String,
    head: String,
    line: String,
    style: usize,
    screenshot: Option<String>,
    at: f32,
    panel: bool,
    /// A `.glb` bake of the line to play instead of inferring it.
    baked: Option<String>,
    /// The emotion the face shows (`happy:0.7`).
    emotion: Option<Emotion>,
}

fn parse_args() -> Args {
    let mut args = common::Args::from_env("talking_head");
    let baked = args.flag("--baked").then(|| args.string("--baked", "voice/demo.glb"));
    let a = Args {
        model: args.string("--model", "models/voca-default.onnx"),
        head: args.string("--head", "heads/default.vhead"),
        line: args.string("--line", "voice/demo.wav"),
        style: args.parse("--style", 0),
        screenshot: args.value("--screenshot"),
        at: args.parse("--at", 0.0),
        panel: args.flag("--panel"),
        emotion: args.value("--emotion").map(|e| {
            e.parse::<Emotion>().unwrap_or_else(|err| {
                eprintln!("talking_head: --emotion: {err}");
                std::process::exit(2)
            })
        }),
        baked,
    };
    args.finish();
    a
}

fn main() {
    let mut args = parse_args();
    args.panel |= args.screenshot.is_none();
    let args_panel = args.panel;
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window { title: "bevy_voca: talking head".into(), resolution: (960u32, 720u32).into(), ..default() }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 240),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_plugins(Inspector(args_panel))
        .add_systems(Update, (common::frame_face::<Speaker>, screenshot_when_ready))
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .run();
}

#[derive(Component)]
struct Speaker;

/// The inspector panel, when it is shown.
struct Inspector(bool);

impl Plugin for Inspector {
    fn build(&self, app: &mut App) {
        if self.0 {
            app.add_plugins(VocaInspectorPlugin);
        }
    }
}

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, args: Res<Args>) {
    let line: Handle<AudioSource> = assets.load(args.line.clone());
    let instance = if args.screenshot.is_none() { Some(audio.play(line.clone()).handle()) } else { None };
    // a baked .glb needs no model (the face is built from the bake's own targets); a curve file
    // plays through the model's decoder
    let glb = args.baked.as_ref().is_some_and(|p| !p.ends_with(".vcurve"));
    let model = if glb { None } else { Some(assets.load(args.model.clone())) };
    let mut speaker = commands.spawn((
        Speaker,
        TalkingHead { model, head: assets.load(args.head.clone()) },
        VoiceLine { audio: line.into(), instance: instance.map(Into::into) },
        SpeakingStyle::one_hot(args.style),
        SpeechClock { time: args.at, running: false },
        HeadPose { neck: Some(Quat::IDENTITY), gaze: Some(Vec3::new(0.0, 1.6, 3.0)), ..default() },
        IdleLife::default(),
    ));
    if let Some(path) = &args.baked {
        speaker.insert(BakedLine(assets.load::<BakedClip>(path.clone())));
    }
    if let Some(emotion) = args.emotion {
        // a screenshot shows the emotion at once; a window blends it in
        speaker.insert(if args.screenshot.is_some() { emotion.with_blend_seconds(0.0) } else { emotion });
    }
    common::spawn_face_studio(&mut commands);
}

/// With `--screenshot`: holds the clock at `--at`; the scene is ready once the face is built
/// and its line is ready.
fn screenshot_when_ready(
    args: Res<Args>,
    mut built: Query<(&FaceBuilt, Option<&LineState>, &mut SpeechClock), With<Speaker>>,
    mut ready: ResMut<common::SceneReady>,
    mut failed: ResMut<common::SceneFailed>,
) {
    if args.screenshot.is_none() {
        return;
    }
    // a fixed clock: the line is held at `--at` (a new line restarts its clock at 0)
    let Ok((_, state, mut clock)) = built.single_mut() else { return };
    clock.time = args.at;
    if let Some(e) = state.and_then(LineState::error) {
        failed.0 = Some(format!("the line failed: {e}"));
    }
    ready.0 = state.is_some_and(LineState::is_ready);
}
