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

#[test]
fn the_built_in_live_model_answers_a_stream_within_100_ms() {
    let mut app = voca_minimal_features::app();
    app.finish();
    app.cleanup();
    let (model, head) = {
        let assets = app.world().resource::<AssetServer>();
        (assets.load(bevy_voca::embedded::LIVE_MODEL), assets.load(bevy_voca::embedded::HEAD))
    };
    let voice = VoiceStream::default();
    let e = app.world_mut().spawn((TalkingHead::new(model, head), voice.clone())).id();
    let demo = voca::audio::AudioClip::from_bytes(
        bevy_voca::embedded::bytes(bevy_voca::embedded::DEMO_LINE).unwrap(),
        Some("wav"),
        &Default::default(),
    )
    .expect("the demo line decodes");
    // a quarter of a second of audio: the live model has the frames up to 0.25 − 0.089 s
    // (a Whisper model's stream has none before 0.5 s)
    voice.push(&demo.samples[..4_000]);
    let frames = |app: &App| app.world().get::<LineState>(e).map_or(0, LineState::frames);
    for _ in 0..3000 {
        app.update();
        if frames(&app) > 0 {
            break;
        }
        if let Some(err) = app.world().get::<LineState>(e).and_then(LineState::error) {
            panic!("the stream failed: {err}");
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let due = ((0.25 - 0.0892) * 60.0f32).floor() as usize;
    assert!(frames(&app) + 1 >= due, "{} frames after 0.25 s of audio, {due} due", frames(&app));
    assert!((voice.delay_s() - 0.0892).abs() < 1e-3, "the stream reports its delay: {}", voice.delay_s());
}
