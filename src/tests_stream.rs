//! Headless ECS tests of streamed voice lines: the plugin hands the face exactly the core
//! stream's frames, in time, and a bad stream fails with a neutral face.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use ndarray::{Axis, concatenate};
use voca::net::StyleMix;
use voca::stream::{SpeechStream, StreamOptions};

use crate::assets::VocaModelAsset;
use crate::talk::*;
use crate::tests_talk::{Setup, seen, setup, speech, update_until};
use crate::voice_stream::VoiceStream;

fn clip_of(app: &App, e: Entity) -> Option<std::sync::Arc<voca::anim::CodeClip>> {
    match app.world().get::<LineState>(e)? {
        LineState::Ready { clip: LineClip::Codes(c), .. } => Some(c.clone()),
        _ => None,
    }
}

#[test]
fn a_streamed_line_gives_the_face_the_core_streams_frames_as_the_audio_arrives() {
    let Setup { mut app, model, head } = setup(true, None);
    let voice = VoiceStream::default();
    let e = app.world_mut().spawn((TalkingHead { model: model.clone(), head }, voice.clone())).id();
    let audio = speech(2.0);
    // the first 0.4 s: not yet enough for a frame (the stream is 0.5 s behind the sound)
    for piece in audio[..6_400].chunks(1_600) {
        voice.push(piece);
        app.update();
    }
    for _ in 0..20 {
        app.update();
    }
    assert!(clip_of(&app, e).is_none(), "no frame before 0.5 s of audio");
    // the rest of the first second: frames arrive, the line is ready before it has ended
    for piece in audio[6_400..16_000].chunks(1_600) {
        voice.push(piece);
        app.update();
    }
    assert!(update_until(&mut app, |a| clip_of(a, e).is_some_and(|c| c.frames() >= 30)), "frames while streaming");
    assert!(seen(&app).contains(&"ready inf".to_string()), "{:?}", seen(&app));
    assert!(clip_of(&app, e).unwrap().duration.is_infinite(), "the end is not known yet");
    // play: the face follows the clock over the frames that are there
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..20 {
        app.update();
    }
    assert!(seen(&app).contains(&"started".to_string()));
    let t = app.world().get::<SpeechClock>(e).unwrap().time;
    let clip = clip_of(&app, e).unwrap();
    let face = app.world().get::<FaceCode>(e).unwrap().code.clone();
    let expected = clip.sample(t, &StyleMix::default());
    assert!((face[2] - expected[2]).abs() < 1e-5, "face follows the streamed frames at {t} s");
    // the rest, and the end
    voice.push(&audio[16_000..]);
    voice.finish();
    assert!(update_until(&mut app, |a| clip_of(a, e).is_some_and(|c| c.duration.is_finite())));
    let clip = clip_of(&app, e).unwrap();
    assert_eq!(clip.frames(), voca::net::frame_count(2.0));
    assert!((clip.duration - 2.0).abs() < 1e-3);
    // exactly the core stream's frames, computed here in one go
    let m = app.world().resource::<Assets<VocaModelAsset>>().get(&model).unwrap().0.clone();
    let encoder = voca::features::encoder_by_name(&m.meta().encoder).unwrap();
    let mut core = SpeechStream::new(StreamOptions::default()).unwrap();
    let a = core.push_with(&*encoder, &m, &audio).unwrap();
    let b = core.finish_with(&*encoder, &m).unwrap();
    let reference = concatenate(Axis(0), &[a.view(), b.view()]).unwrap();
    assert_eq!(clip.codes, reference, "the plugin's frames are the core stream's");
    // the line ends like any other: finished, then neutral
    assert!(update_until(&mut app, |a| seen(a).contains(&"finished".to_string())));
    for _ in 0..30 {
        app.update();
    }
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    assert!(w.iter().take(voca::CODE_DIM + 1).all(|x| *x == 0.0), "neutral after the line");
}

#[test]
fn a_stream_with_bad_samples_fails_with_a_neutral_face_and_the_game_goes_on() {
    let Setup { mut app, model, head } = setup(true, None);
    let voice = VoiceStream::default();
    let e = app.world_mut().spawn((TalkingHead { model: model.clone(), head: head.clone() }, voice.clone())).id();
    let mut audio = speech(1.0);
    audio[9_000] = f32::INFINITY;
    voice.push(&audio);
    assert!(update_until(&mut app, |a| matches!(a.world().get::<LineState>(e), Some(LineState::Failed(_)))));
    let failures: Vec<String> = seen(&app).into_iter().filter(|s| s.starts_with("failed")).collect();
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert!(failures[0].contains("sample 9000") && failures[0].contains("not a finite number"), "{failures:?}");
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    voice.push(&speech(0.5)); // more audio after the failure changes nothing
    for _ in 0..20 {
        app.update();
    }
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0));
    // options that cannot work fail the same way
    let bad = VoiceStream::new(StreamOptions { lookahead_s: 0.01, ..Default::default() });
    let e2 = app.world_mut().spawn((TalkingHead { model, head }, bad)).id();
    app.update();
    assert!(matches!(app.world().get::<LineState>(e2), Some(LineState::Failed(r)) if r.contains("lookahead")));
    // a new stream on the first head starts over and speaks
    let fresh = VoiceStream::default();
    app.world_mut().entity_mut(e).insert(fresh.clone());
    fresh.push(&speech(1.0));
    fresh.finish();
    assert!(update_until(&mut app, |a| clip_of(a, e).is_some_and(|c| c.duration.is_finite())));
}
