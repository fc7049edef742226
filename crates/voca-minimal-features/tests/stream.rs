//! The built-in head speaks a stream of the built-in demo line in an app with the fewest
//! features (no audio backend, no renderer, no asset files).

use bevy::prelude::*;
use bevy_voca::prelude::*;
use bevy_voca::voca;

#[test]
fn a_built_in_head_speaks_a_stream_with_no_audio_backend() {
    let mut app = voca_minimal_features::app();
    app.finish();
    app.cleanup();
    let head = TalkingHead::builtin(app.world().resource::<AssetServer>());
    let voice = VoiceStream::default();
    let e = app.world_mut().spawn((head, voice.clone(), SpeechClock { time: 0.0, running: true })).id();
    let demo = voca::audio::AudioClip::from_bytes(
        bevy_voca::embedded::bytes(bevy_voca::embedded::DEMO_LINE).unwrap(),
        Some("wav"),
        &Default::default(),
    )
    .expect("the demo line decodes");
    voice.push(&demo.samples);
    voice.finish();
    let mut spoke = false;
    for _ in 0..3000 {
        app.update();
        let code = app.world().get::<FaceCode>(e).unwrap();
        if code.activity > 0.5 && code.code.iter().any(|c| c.abs() > 1e-3) {
            spoke = true;
            break;
        }
        if let Some(err) = app.world().get::<LineState>(e).and_then(LineState::error) {
            panic!("the stream failed: {err}");
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(spoke, "the face never moved");
}
