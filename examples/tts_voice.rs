//! Type a line and the default head speaks it: eSpeak NG synthesises it as a subprocess, its
//! audio streams into a [`VoiceStream`] that plays its own sound, and the window shows how long
//! the face took to start.
//!
//! ```sh
//! cargo run --example tts_voice --features inspector -- [--live] [--voice en-us] [--say "Hello there."]
//!                                                        [--repeat N] [--screenshot OUT.png]
//! ```
//!
//! Type in the box and press Enter. `espeak-ng --stdout` writes a WAV as it synthesises; a thread
//! reads its header (the rate), then pushes each block of samples as it arrives. The stream plays
//! its own sound ([`VoiceStream::with_sound`]), started with the first frames, so the measured
//! start-up (Enter to the first frames and sound) is the synthesiser's first audio plus the
//! stream's delay: about 0.5 s with the default model, under 0.1 s of audio with `--live`
//! (`bevy_voca::embedded::LIVE_MODEL`). A new line typed while one speaks replaces it: the old
//! sound fades out and the face turns to the new one. `--say` speaks a line at start (and
//! `--repeat N` times more, each after the last has ended, then exits);
//! `--screenshot` writes a PNG a little after the face is ready, then exits.

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use bevy_voca::prelude::*;

mod common;

#[derive(Resource, Clone, Debug)]
struct Args {
    live: bool,
    voice: String,
    say: Option<String>,
    repeat: u32,
    screenshot: Option<String>,
}

/// What the synthesiser's thread tells the app.
enum Tts {
    /// The first audio is in: the stream to put on the head.
    Started(VoiceStream),
    /// It could not speak.
    Failed(String),
}

/// The line being asked for and what was measured of it.
#[derive(Resource, Default)]
struct Talk {
    text: String,
    asked: Option<Instant>,
    first_audio: Option<Duration>,
    ready: Option<Duration>,
    error: Option<String>,
    rx: Option<Mutex<Receiver<Tts>>>,
}

#[derive(Component)]
struct Speaker;

fn main() {
    let mut a = common::Args::from_env("tts_voice");
    let args = Args {
        live: a.flag("--live"),
        voice: a.string("--voice", "en-us"),
        say: a.value("--say"),
        repeat: a.parse("--repeat", 0),
        screenshot: a.value("--screenshot"),
    };
    a.finish();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window {
                    title: "bevy_voca: type and speak".into(),
                    resolution: (960u32, 720u32).into(),
                    ..default()
                }),
                ..default()
            }),
            EguiPlugin::default(),
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 20),
        ))
        .insert_resource(args)
        .init_resource::<Talk>()
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, (setup, say_at_start))
        .add_systems(Update, (receive, common::frame_face::<Speaker>))
        .add_systems(EguiPrimaryContextPass, panel)
        .add_observer(ready)
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .add_observer(again)
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>, args: Res<Args>) {
    let model = if args.live { assets.load(bevy_voca::embedded::LIVE_MODEL) } else { assets.load(bevy_voca::embedded::MODEL) };
    commands.spawn((
        Speaker,
        TalkingHead::new(model, assets.load(bevy_voca::embedded::HEAD)),
        SpeechClock::default(),
        HeadPose { neck: Some(Quat::IDENTITY), ..default() },
        IdleLife::default(),
    ));
    common::spawn_face_studio(&mut commands);
}

fn say_at_start(args: Res<Args>, mut talk: ResMut<Talk>) {
    if let Some(text) = &args.say {
        talk.text = text.clone();
        speak(&mut talk, &args.voice);
    }
}

/// Starts eSpeak NG on the text and a thread that streams its audio.
fn speak(talk: &mut Talk, voice: &str) {
    let text = talk.text.trim().to_string();
    if text.is_empty() {
        return;
    }
    let (tx, rx) = channel();
    *talk = Talk { text: talk.text.clone(), asked: Some(Instant::now()), rx: Some(Mutex::new(rx)), ..default() };
    let voice = voice.to_string();
    std::thread::spawn(move || {
        if let Err(e) = synthesise(&text, &voice, &tx) {
            let _ = tx.send(Tts::Failed(e));
        }
    });
}

/// Runs `espeak-ng --stdout` and pushes its samples into a new stream as they come.
fn synthesise(text: &str, voice: &str, tx: &Sender<Tts>) -> Result<(), String> {
    let mut child = Command::new("espeak-ng")
        .args(["--stdout", "-v", voice, "--", text])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot run espeak-ng ({e}); install it (Debian: espeak-ng)"))?;
    let mut out = child.stdout.take().ok_or("espeak-ng has no output")?;
    let mut header = [0u8; 44];
    out.read_exact(&mut header).map_err(|e| format!("espeak-ng wrote no WAV header: {e}"))?;
    let field = |at: usize, len: usize| header[at..at + len].iter().rev().fold(0u32, |v, &b| (v << 8) | u32::from(b));
    if &header[0..4] != b"RIFF" || &header[8..12] != b"WAVE" || field(20, 2) != 1 || field(22, 2) != 1 || field(34, 2) != 16 {
        return Err("espeak-ng's output is not 16-bit mono PCM WAV".into());
    }
    let voice_stream = VoiceStream::new(StreamOptions { sample_rate: field(24, 4), ..default() }).with_sound();
    let mut sent = false;
    let mut buf = [0u8; 4096];
    let mut carry: Option<u8> = None;
    loop {
        let n = out.read(&mut buf).map_err(|e| format!("reading espeak-ng's audio: {e}"))?;
        if n == 0 {
            break;
        }
        let mut bytes: Vec<u8> = carry.take().into_iter().chain(buf[..n].iter().copied()).collect();
        if bytes.len() % 2 == 1 {
            carry = bytes.pop();
        }
        let samples: Vec<f32> = bytes.chunks_exact(2).map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32_768.0).collect();
        voice_stream.push(&samples);
        if !sent {
            tx.send(Tts::Started(voice_stream.clone())).map_err(|_| "the app has gone")?;
            sent = true;
        }
    }
    voice_stream.finish();
    let status = child.wait().map_err(|e| e.to_string())?;
    if !sent {
        return Err(format!("espeak-ng gave no audio ({status})"));
    }
    Ok(())
}

/// Puts a new line's stream on the head (a line already speaking is replaced: barge-in).
fn receive(mut commands: Commands, mut talk: ResMut<Talk>, heads: Query<Entity, With<Speaker>>) {
    let Some(rx) = &talk.rx else { return };
    let message = rx.lock().unwrap_or_else(|p| p.into_inner()).try_recv();
    match message {
        Ok(Tts::Started(voice)) => {
            talk.first_audio = talk.asked.map(|t| t.elapsed());
            if let Ok(head) = heads.single() {
                commands.entity(head).insert(voice);
            }
        }
        Ok(Tts::Failed(e)) => {
            error!("tts_voice: {e}");
            talk.error = Some(e);
        }
        Err(_) => {}
    }
}

/// `--repeat`: the `--say` line again once it has ended (the later start-ups are warm: the
/// model and encoder are loaded).
fn again(_: On<SpeechFinished>, args: Res<Args>, mut talk: ResMut<Talk>, mut left: Local<Option<u32>>, mut exit: MessageWriter<AppExit>) {
    info!("the line has ended");
    let left = left.get_or_insert(args.repeat);
    if *left > 0 && args.say.is_some() {
        *left -= 1;
        speak(&mut talk, &args.voice);
    } else if args.repeat > 0 {
        exit.write(AppExit::Success); // the last repeat has ended
    }
}

/// The first frames are out and the sound starts: the start-up delay.
fn ready(_: On<SpeechReady>, mut talk: ResMut<Talk>, mut scene: ResMut<common::SceneReady>) {
    talk.ready = talk.asked.map(|t| t.elapsed());
    if let (Some(first), Some(ready)) = (talk.first_audio, talk.ready) {
        info!(
            "start-up {:.0} ms: eSpeak NG's first audio after {:.0} ms, the face and its sound {:.0} ms later",
            ready.as_secs_f64() * 1e3,
            first.as_secs_f64() * 1e3,
            (ready - first).as_secs_f64() * 1e3
        );
    }
    scene.0 = true;
}

fn panel(mut contexts: EguiContexts, mut talk: ResMut<Talk>, args: Res<Args>, heads: Query<&VoiceStream, With<Speaker>>) -> Result {
    let ctx = contexts.ctx_mut()?;
    egui::Window::new("Type and speak").anchor(egui::Align2::CENTER_BOTTOM, [0.0, -12.0]).default_width(720.0).show(ctx, |ui| {
        ui.horizontal(|ui| {
            ui.label("Say:");
            let edit = ui.add(egui::TextEdit::singleline(&mut talk.text).desired_width(600.0).hint_text("type a line, then Enter"));
            if edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                speak(&mut talk, &args.voice);
                edit.request_focus();
            }
        });
        let model = if args.live { "live model" } else { "default model" };
        match (&talk.error, talk.first_audio, talk.ready) {
            (Some(e), _, _) => ui.colored_label(egui::Color32::LIGHT_RED, e.as_str()),
            (None, Some(first), Some(ready)) => ui.label(format!(
                "start-up {:.0} ms ({model}): first audio from eSpeak NG after {:.0} ms, face and sound {:.0} ms later",
                ready.as_secs_f64() * 1e3,
                first.as_secs_f64() * 1e3,
                (ready - first).as_secs_f64() * 1e3
            )),
            (None, Some(_), None) => ui.label(format!("speaking… ({model})")),
            _ => ui.label(format!("eSpeak NG voice `{}`, {model}", args.voice)),
        };
        if let Ok(voice) = heads.single() {
            ui.label(format!("audio received {:.2} s, frames {:.0} ms behind the sound", voice.seconds_received(), voice.delay_s() * 1e3));
        }
    });
    Ok(())
}
