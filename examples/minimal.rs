//! The smallest talking head: the built-in model, head and demo line, no asset files.
//! `cargo run --example minimal`
use bevy::prelude::*;
use bevy_kira_audio::prelude::*;
use bevy_voca::prelude::*;

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, AudioPlugin, VocaPlugin::default()))
        .add_systems(Startup, setup)
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>) {
    // the demo line, played and followed: lips and sound stay together
    let line = assets.load(bevy_voca::embedded::DEMO_LINE);
    let playing = audio.play(line.clone()).handle();
    commands.spawn((TalkingHead::builtin(&assets), VoiceLine::new(line).following(playing)));
    commands.spawn((Camera3d::default(), Transform::from_xyz(0.0, 1.62, 0.45).looking_at(Vec3::new(0.0, 1.6, 0.0), Vec3::Y)));
    commands.spawn((DirectionalLight::default(), Transform::from_xyz(0.5, 2.0, 1.5).looking_at(Vec3::new(0.0, 1.6, 0.0), Vec3::Y)));
}
