//! Three NPCs with different speaking styles take turns on a queue of voice lines.
//!
//! ```sh
//! cargo run --example npc_dialogue -- [--silent] [--screenshot OUT.png --after SECONDS]
//! ```
//!
//! Each turn plays a line through bevy_kira_audio on the speaking NPC (its face follows the
//! playback position); `SpeechFinished` hands the turn to the next line in the queue, and the
//! listeners look at whoever speaks. `--silent` drives the faces from game time instead of the
//! sound card (for machines without one); `--screenshot` saves a PNG after `--after` seconds of
//! dialogue and exits.

use bevy::prelude::*;
use bevy_kira_audio::prelude::*;
// kira's, not bevy_audio's (both preludes have one)
use bevy_kira_audio::AudioSource;
use bevy_voca::prelude::*;

#[expect(dead_code, reason = "the shared helper has more than this example uses")]
mod common;

/// Height of the default head's eyes and nose above its origin, metres.
const FACE_Y: f32 = 0.69;
/// The cast: name, speaking style (index into the model's 8), x position.
const CAST: [(&str, usize, f32); 3] = [("guard", 4, -0.36), ("merchant", 2, 0.0), ("elder", 3, 0.36)];
/// The queue of turns: (speaker, line).
const LINES: [(usize, &str); 4] =
    [(0, "voice/npc/guard.wav"), (1, "voice/npc/merchant.wav"), (2, "voice/npc/elder.wav"), (0, "voice/demo.wav")];

#[derive(Resource)]
struct Dialogue {
    lines: Vec<Handle<AudioSource>>,
    npcs: Vec<Entity>,
    turn: usize,
    started: bool,
    silent: bool,
    /// With `--screenshot`: the dialogue time to take it at.
    screenshot: Option<f32>,
    elapsed: f32,
    frames: u32,
}

#[derive(Component)]
struct Npc(usize);

fn main() {
    let mut args = common::Args::from_env("npc_dialogue");
    let silent = args.flag("--silent");
    let screenshot = args.value("--screenshot");
    let after: f32 = args.parse("--after", 6.0);
    args.finish();
    let silent = silent || screenshot.is_some();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window { title: "bevy_voca: NPC dialogue".into(), resolution: (1200u32, 600u32).into(), ..default() }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(screenshot.clone(), 1),
        ))
        .insert_resource(Dialogue {
            lines: Vec::new(),
            npcs: Vec::new(),
            turn: 0,
            started: false,
            silent,
            screenshot: screenshot.map(|_| after),
            elapsed: 0.0,
            frames: 0,
        })
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, (start_when_ready, look_at_speaker, screenshot_after))
        .add_observer(next_turn)
        .add_observer(|e: On<SpeechFailed>| warn!("a line failed: {}", e.error))
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>, mut dialogue: ResMut<Dialogue>) {
    let model = assets.load("models/voca-default.onnx");
    let head = assets.load("heads/default.vhead");
    dialogue.lines = LINES.iter().map(|(_, path)| assets.load(*path)).collect();
    for (i, (name, style, x)) in CAST.iter().enumerate() {
        let id = commands
            .spawn((
                Name::new(*name),
                Npc(i),
                TalkingHead::new(model.clone(), head.clone()),
                SpeakingStyle::one_hot(*style),
                HeadPose { neck: Some(Quat::IDENTITY), gaze: Some(Vec3::new(0.0, FACE_Y, 1.5)), ..default() },
                IdleLife { seed: i as u64 + 7, ..default() },
                Transform::from_xyz(*x, 0.0, -0.05 * (i as f32 - 1.0).abs()),
            ))
            .id();
        dialogue.npcs.push(id);
    }
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, FACE_Y + 0.02, 1.05).looking_at(Vec3::new(0.0, FACE_Y - 0.02, 0.1), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight { illuminance: 9000.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(0.6, FACE_Y + 0.6, 1.5).looking_at(Vec3::new(0.0, FACE_Y, 0.0), Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight { brightness: 300.0, ..default() });
}

/// Gives the current turn's line to its speaker: playing through kira, or on game time.
fn speak(commands: &mut Commands, audio: &Audio, dialogue: &Dialogue) {
    let (who, _) = LINES[dialogue.turn % LINES.len()];
    let line = dialogue.lines[dialogue.turn % LINES.len()].clone();
    let instance = (!dialogue.silent).then(|| audio.play(line.clone()).handle());
    let npc = dialogue.npcs[who];
    commands.entity(npc).insert((
        VoiceLine { audio: line.into(), instance: instance.map(Into::into) },
        SpeechClock { time: 0.0, running: dialogue.silent },
    ));
}

/// Starts the dialogue once the lines have loaded.
fn start_when_ready(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, mut dialogue: ResMut<Dialogue>) {
    if dialogue.started || !dialogue.lines.iter().all(|l| assets.is_loaded_with_dependencies(l.id())) {
        return;
    }
    dialogue.started = true;
    speak(&mut commands, &audio, &dialogue);
}

/// A line ended: the next one in the queue starts on its speaker.
fn next_turn(e: On<SpeechFinished>, mut commands: Commands, audio: Res<Audio>, mut dialogue: ResMut<Dialogue>) {
    let (who, _) = LINES[dialogue.turn % LINES.len()];
    if dialogue.npcs.get(who) != Some(&e.entity) {
        return;
    }
    dialogue.turn += 1;
    speak(&mut commands, &audio, &dialogue);
}

/// Listeners look at the speaker; the speaker looks at the camera.
fn look_at_speaker(dialogue: Res<Dialogue>, mut npcs: Query<(&Npc, &GlobalTransform, &mut HeadPose)>) {
    let (who, _) = LINES[dialogue.turn % LINES.len()];
    let speaker = CAST[who].2;
    for (npc, _, mut pose) in &mut npcs {
        let target = if npc.0 == who { Vec3::new(CAST[who].2 * 0.3, FACE_Y, 1.5) } else { Vec3::new(speaker, FACE_Y, 0.17) };
        // turn the neck a little toward the target, the eyes the rest of the way
        let from = Vec3::new(CAST[npc.0].2, FACE_Y, 0.0);
        let d = (target - from).normalize_or_zero();
        pose.neck = Some(Quat::from_rotation_y(0.35 * d.x.atan2(d.z.max(0.05))));
        pose.gaze = Some(target);
    }
}

fn screenshot_after(time: Res<Time>, mut dialogue: ResMut<Dialogue>, mut ready: ResMut<common::SceneReady>) {
    if !dialogue.started {
        return;
    }
    let Some(after) = dialogue.screenshot else { return };
    // the software renderer needs a few hundred frames to compile its pipelines
    dialogue.frames += 1;
    if dialogue.frames < 300 {
        return;
    }
    dialogue.elapsed += time.delta_secs();
    ready.0 |= dialogue.elapsed >= after;
}
