//! The default head speaks a line that arrives in pieces, as from a streaming TTS engine or the
//! network: a [`VoiceStream`] instead of a [`VoiceLine`].
//!
//! ```sh
//! cargo run --example streaming_voice -- [--line voice/demo.wav] [--pace 1.0] [--live]
//!                                        [--screenshot OUT.png --at SECONDS]
//! ```
//!
//! A thread stands in for the synthesiser: it reads the line and pushes it in 0.1 s pieces at
//! `--pace` × real time (1.0: exactly as fast as it plays, the hardest case for a stream). The
//! stream plays its own sound ([`VoiceStream::with_sound`]): when the first frames are out
//! ([`SpeechReady`], half a second of audio after the first piece) the plugin starts a kira sound
//! fed from the same pushes, and the face follows its position; the game plays nothing itself.
//! The log reports how long after the first audio the face was ready. `--live` speaks through the live model
//! (`bevy_voca::embedded::LIVE_MODEL`: 89 ms behind the sound, pieces of 20 ms; its lips seal
//! less often than the default model's, see `docs/model.md`). With `--screenshot` no sound is played: the
//! face is held at `--at` seconds once the stream has reached it, and a PNG is written.

use std::time::{Duration, Instant};

use bevy::prelude::*;
use bevy_voca::prelude::*;

mod common;

#[derive(Resource, Clone, Debug)]
struct Args {
    line: String,
    pace: f32,
    screenshot: Option<String>,
    at: f32,
    live: bool,
}

fn parse_args() -> Args {
    let mut args = common::Args::from_env("streaming_voice");
    let a = Args {
        line: args.string("--line", "voice/demo.wav"),
        pace: args.parse("--pace", 1.0),
        screenshot: args.value("--screenshot"),
        at: args.parse("--at", 1.0),
        live: args.flag("--live"),
    };
    args.finish();
    a
}

/// When the first piece was pushed.
#[derive(Resource)]
struct StreamStart(Instant);

#[derive(Component)]
struct Speaker;

fn main() {
    let args = parse_args();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window {
                    title: "bevy_voca: streaming voice".into(),
                    resolution: (960u32, 720u32).into(),
                    ..default()
                }),
                ..default()
            }),
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 120),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, (common::frame_face::<Speaker>, screenshot_when_ready, report))
        .add_observer(ready)
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .add_observer(|_: On<SpeechFinished>| info!("the streamed line has ended"))
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>, args: Res<Args>) {
    // the plugin plays the pushed audio itself (with --screenshot, silent: the clock is held)
    let voice = if args.screenshot.is_some() { VoiceStream::default() } else { VoiceStream::default().with_sound() };
    commands.spawn((
        Speaker,
        TalkingHead::new(
            if args.live { assets.load(bevy_voca::embedded::LIVE_MODEL) } else { assets.load("models/voca-default.onnx") },
            assets.load("heads/default.vhead"),
        ),
        voice.clone(),
        SpeechClock::default(),
        HeadPose { neck: Some(Quat::IDENTITY), ..default() },
        IdleLife::default(),
    ));
    // the "synthesiser": the line's samples, pushed in 0.1 s pieces at the chosen pace
    let root = std::env::var("BEVY_ASSET_ROOT").map(std::path::PathBuf::from).unwrap_or_default().join("assets");
    let path = root.join(&args.line);
    let pace = if args.screenshot.is_some() { 4.0 } else { args.pace.max(0.1) };
    // a live model answers within 0.1 s: pieces of 20 ms, as a network voice or TTS engine gives
    let piece_s = if args.live { 0.02 } else { 0.1 };
    commands.insert_resource(StreamStart(Instant::now()));
    std::thread::spawn(move || match voca::audio::AudioClip::load(&path, &voca::audio::AudioOptions::default()) {
        Ok(clip) => {
            let piece = (voca::SAMPLE_RATE as f32 * piece_s) as usize;
            let t0 = Instant::now();
            for (k, chunk) in clip.samples.chunks(piece).enumerate() {
                // never ahead of the pace: piece k is pushed at k × piece_s / pace
                let due = Duration::from_secs_f32(k as f32 * piece_s / pace);
                std::thread::sleep(due.saturating_sub(t0.elapsed()));
                voice.push(chunk);
            }
            voice.finish();
        }
        Err(e) => {
            error!("streaming_voice: {e}");
            voice.finish();
        }
    });
    common::spawn_face_studio(&mut commands);
}

/// The first frames are out: the plugin starts the stream's sound, and the face follows it.
fn ready(_: On<SpeechReady>, start: Res<StreamStart>) {
    info!("the face is ready {:.2} s after the first audio arrived", start.0.elapsed().as_secs_f32());
}

/// Once a second: where the sound is, how far the face's frames reach, how much audio is in.
fn report(time: Res<Time>, heads: Query<(&SpeechClock, &LineState, &VoiceStream), With<Speaker>>, mut next: Local<f32>) {
    if time.elapsed_secs() < *next {
        return;
    }
    *next = time.elapsed_secs() + 1.0;
    let Ok((clock, state, voice)) = heads.single() else { return };
    let frames = state.frames();
    info!(
        "sound at {:.2} s, face frames up to {:.2} s, audio received {:.2} s",
        clock.time,
        frames as f32 / 60.0,
        voice.seconds_received()
    );
}

/// With `--screenshot`: once the stream's frames reach `--at`, holds the face there; the scene
/// is then ready.
fn screenshot_when_ready(
    args: Res<Args>,
    mut heads: Query<(&LineState, &mut SpeechClock), With<Speaker>>,
    mut ready: ResMut<common::SceneReady>,
    mut failed: ResMut<common::SceneFailed>,
) {
    if args.screenshot.is_none() {
        return;
    }
    let Ok((state, mut clock)) = heads.single_mut() else { return };
    if let Some(why) = state.error() {
        failed.0 = Some(format!("the stream failed: {why}"));
        return;
    }
    if ready.0 || state.frames() as f32 / 60.0 > args.at {
        clock.time = args.at;
        ready.0 = true;
    }
}
