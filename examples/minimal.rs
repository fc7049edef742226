//! The smallest talking head: the built-in model, head and demo line, no asset files.
//! `cargo run --example minimal`
use bevy::prelude::*;
use bevy_kira_audio::prelude::*;
use bevy_voca::prelude::*;

fn main() {
    App::new().add_plugins((DefaultPlugins, AudioPlugin, VocaPlugin::default())).add_systems(Startup, setup).run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>) {
    // the demo line, played and followed: lips and sound stay together
    let line = assets.load(bevy_voca::embedded::DEMO_LINE);
    let playing = audio.play(line.clone()).handle();
    commands.spawn((TalkingHead::builtin(&assets), VoiceLine::new(line).following(playing)));
    // the default head's face is about 0.7 m up, facing +z
    commands.spawn((Camera3d::default(), Transform::from_xyz(0.0, 0.68, 0.53).looking_at(Vec3::new(0.0, 0.67, 0.11), Vec3::Y)));
    commands.spawn((DirectionalLight::default(), Transform::from_xyz(0.5, 1.2, 1.5).looking_at(Vec3::new(0.0, 0.67, 0.11), Vec3::Y)));
}
