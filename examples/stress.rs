//! N talking heads at once, with the frame time reported.
//!
//! ```text
//! cargo run --example stress -- [--heads 100] [--frames 600] [--headless]
//! ```
//!
//! Windowed: N copies of the default head in a grid say the demo line in different styles,
//! staggered, and the frame time is logged every second.
//!
//! `--headless` is the benchmark: no window, no renderer, no sound card; a `MinimalPlugins` app
//! with the shipped head, model and demo line, the face meshes and joints built as in a game, a
//! fixed 1/60 s clock and a single-threaded schedule (one core). It reports the time to ready the
//! demo line (features + network of all 8 styles), then the cost of the plugin's own systems
//! (the [`VocaSystems`] set) per frame for N heads, as a share of a 60 fps frame budget.

use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy::ecs::schedule::SingleThreadedExecutor;
use bevy::mesh::skinning::SkinnedMeshInverseBindposes;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_kira_audio::AudioPlugin;
use bevy_kira_audio::prelude::{AudioSource, Frame, StaticSoundData, StaticSoundSettings};
use bevy_voca::FaceBuilt;
use bevy_voca::prelude::*;

#[expect(dead_code, reason = "the shared helper has more than this example uses")]
mod common;

struct Args {
    heads: usize,
    frames: usize,
    headless: bool,
}

fn args() -> Args {
    let mut args = common::Args::from_env("stress");
    let a = Args { heads: args.parse("--heads", 100), frames: args.parse("--frames", 600), headless: args.flag("--headless") };
    args.finish();
    a
}

fn main() {
    let a = args();
    if a.headless { headless(&a) } else { windowed(&a) }
}

fn asset_root() -> std::path::PathBuf {
    std::env::var_os("BEVY_ASSET_ROOT").map(Into::into).unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into())
}

fn sound(samples: &[f32], rate: u32) -> AudioSource {
    let frames: Arc<[Frame]> = samples.iter().map(|&s| Frame { left: s, right: s }).collect();
    AudioSource { sound: StaticSoundData { sample_rate: rate, frames, settings: StaticSoundSettings::default(), slice: None } }
}

#[derive(Resource, Default)]
struct Span {
    start: Option<Instant>,
    spans: Vec<Duration>,
}

fn span_start(mut s: ResMut<Span>) {
    s.start = Some(Instant::now());
}

fn span_end(mut s: ResMut<Span>) {
    if let Some(t) = s.start.take() {
        s.spans.push(t.elapsed());
    }
}

/// Keeps every head talking: a clock past the end of the line starts it again.
fn loop_lines(mut heads: Query<(&mut SpeechClock, &LineState)>) {
    for (mut clock, state) in &mut heads {
        if let Some(duration) = state.duration()
            && clock.time > duration
        {
            clock.time -= duration;
        }
    }
}

fn wait(app: &mut App, what: &str, mut done: impl FnMut(&mut App) -> bool) -> Duration {
    let t = Instant::now();
    while !done(app) {
        app.update();
        std::thread::sleep(Duration::from_millis(1));
        assert!(t.elapsed() < Duration::from_secs(120), "{what}: not done after 2 minutes");
    }
    t.elapsed()
}

fn headless(a: &Args) {
    let root = asset_root().join("assets");
    let model = voca::net::VocaModel::load(root.join("models/voca-default.onnx")).expect("the shipped model");
    let head = voca::head::HeadModel::load(root.join("heads/default.vhead")).expect("the shipped head");
    let line = voca::audio::AudioClip::load(root.join("voice/demo.wav"), &Default::default()).expect("the demo line");

    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default(), TransformPlugin, VocaPlugin::default()));
    app.init_asset::<AudioSource>().init_asset::<Mesh>().init_asset::<StandardMaterial>().init_asset::<SkinnedMeshInverseBindposes>();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)));
    app.edit_schedule(PostUpdate, |s| {
        s.set_executor(SingleThreadedExecutor::new());
    });
    app.init_resource::<Span>()
        .add_systems(Update, loop_lines)
        .add_systems(PostUpdate, (span_start.before(VocaSystems::Lines), span_end.after(VocaSystems::Write)));
    let model = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model)));
    let head = app.world_mut().resource_mut::<Assets<HeadAsset>>().add(HeadAsset(Arc::new(head)));
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&line.samples, line.sample_rate));
    let quieter: Vec<f32> = line.samples.iter().map(|s| 0.8 * s).collect();
    let audio2 = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&quieter, line.sample_rate));
    let ready = |e: Entity| move |app: &mut App| app.world().get::<LineState>(e).is_some_and(LineState::is_ready);

    // time to ready: the first line also loads the Whisper encoder; the second is a new sound
    let th = TalkingHead::new(model.clone(), head.clone());
    let first = app.world_mut().spawn((th.clone(), VoiceLine::new(audio.clone()))).id();
    let t_first = wait(&mut app, "the first line", ready(first));
    let second = app.world_mut().spawn((th.clone(), VoiceLine::new(audio2))).id();
    let t_second = wait(&mut app, "the second line", ready(second));
    app.world_mut().entity_mut(first).despawn();
    app.world_mut().entity_mut(second).despawn();
    println!(
        "time to ready the {:.2} s demo line (features + network, 8 styles): {:.3} s the first time (Whisper encoder loaded), {:.3} s for a new line",
        line.duration(),
        t_first.as_secs_f64(),
        t_second.as_secs_f64()
    );

    // N heads on the cached line, talking, staggered, with idle life and gaze
    let heads: Vec<Entity> = (0..a.heads)
        .map(|i| {
            app.world_mut()
                .spawn((
                    th.clone(),
                    VoiceLine::new(audio.clone()),
                    SpeakingStyle::one_hot(i % 8),
                    SpeechClock { time: 0.0, running: true },
                    HeadPose { neck: Some(Quat::IDENTITY), gaze: Some(Vec3::new(0.0, 1.6, 2.0)), ..default() },
                    IdleLife { seed: i as u64 + 1, ..default() },
                    Transform::from_xyz((i % 10) as f32 * 0.3, (i / 10) as f32 * 0.4, 0.0),
                ))
                .id()
        })
        .collect();
    let t_build = wait(&mut app, "all heads", |app| {
        heads.iter().all(|&e| app.world().get::<FaceBuilt>(e).is_some() && app.world().get::<LineState>(e).is_some_and(LineState::is_ready))
    });
    // stagger the clocks so the heads are at different points of the line
    for (i, &e) in heads.iter().enumerate() {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = (i as f32 * 0.173) % line.duration();
    }
    for _ in 0..30 {
        app.update(); // warm-up
    }
    app.world_mut().resource_mut::<Span>().spans.clear();
    let t = Instant::now();
    for _ in 0..a.frames {
        app.update();
    }
    let total = t.elapsed();
    let talking = heads
        .iter()
        .filter(|&&e| app.world().get::<FaceCode>(e).is_some_and(|f| f.activity > 0.5 && f.code.iter().any(|c| *c != 0.0)))
        .count();
    assert!(talking * 10 >= a.heads * 9, "only {talking} of {} heads are talking", a.heads);
    let mut spans = std::mem::take(&mut app.world_mut().resource_mut::<Span>().spans);
    spans.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let mean = spans.iter().sum::<Duration>() / spans.len().max(1) as u32;
    let budget = 1000.0 / 60.0;
    println!(
        "{} heads built and ready in {:.2} s; {} frames measured, {talking} heads talking at the end",
        a.heads,
        t_build.as_secs_f64(),
        spans.len()
    );
    println!(
        "plugin systems per frame: median {:.3} ms, mean {:.3} ms, p95 {:.3} ms = {:.1} % (median) of a 60 fps frame ({budget:.2} ms), one core",
        ms(spans[spans.len() / 2]),
        ms(mean),
        ms(spans[spans.len() * 95 / 100]),
        100.0 * ms(spans[spans.len() / 2]) / budget
    );
    println!(
        "whole headless frame (plugin + transform propagation + time): mean {:.3} ms = {:.1} %",
        ms(total) / a.frames as f64,
        100.0 * ms(total) / a.frames as f64 / budget
    );
}

fn windowed(a: &Args) {
    App::new()
        .add_plugins((
            DefaultPlugins,
            AudioPlugin,
            VocaPlugin::default(),
            bevy::diagnostic::FrameTimeDiagnosticsPlugin::default(),
            bevy::diagnostic::LogDiagnosticsPlugin::default(),
        ))
        .insert_resource(HeadCount(a.heads))
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, loop_lines)
        .run();
}

#[derive(Resource)]
struct HeadCount(usize);

fn setup(mut commands: Commands, assets: Res<AssetServer>, n: Res<HeadCount>) {
    let line: Handle<AudioSource> = assets.load("voice/demo.wav");
    let th = TalkingHead::new(assets.load("models/voca-default.onnx"), assets.load("heads/default.vhead"));
    let cols = (n.0 as f32).sqrt().ceil() as usize;
    for i in 0..n.0 {
        let (x, y) = ((i % cols) as f32 - cols as f32 / 2.0, (i / cols) as f32);
        commands.spawn((
            th.clone(),
            VoiceLine::new(line.clone()),
            SpeakingStyle::one_hot(i % 8),
            SpeechClock { time: -(i as f32) * 0.173, running: true },
            IdleLife { seed: i as u64 + 1, ..default() },
            Transform::from_xyz(x * 0.3, y * 0.4 - 1.6, 0.0),
        ));
    }
    let h = (n.0 / cols.max(1)) as f32 * 0.4;
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, h / 2.0, cols as f32 * 0.35 + 0.5).looking_at(Vec3::new(0.0, h / 2.0, 0.0), Vec3::Y),
    ));
    commands
        .spawn((DirectionalLight { illuminance: 9000.0, ..default() }, Transform::from_xyz(1.0, 2.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y)));
}
