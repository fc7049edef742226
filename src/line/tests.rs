//! Headless ECS tests of voice lines: inferred, baked and streamed lines, their clocks, events
//! and failures.

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use bevy_kira_audio::AudioSource;
use ndarray::{Axis, concatenate};
use voca::export::glb::MorphTargets;
use voca::head::synthetic;
use voca::net::StyleMix;
use voca::stream::{SpeechStream, StreamOptions};

use super::clock::clock_from_playback;
use super::sound::kira_state;
use crate::face::{Decoder, FaceSource, baked_decoder};
use crate::tests::*;
use crate::*;

#[cfg(feature = "kira")]
mod pushed;

fn clip_of(app: &App, e: Entity) -> Option<std::sync::Arc<voca::anim::CodeClip>> {
    app.world().get::<LineState>(e)?.codes().cloned()
}

#[test]
fn a_streamed_line_gives_the_face_the_core_streams_frames_as_the_audio_arrives() {
    let Setup { mut app, model, head } = setup(true, None);
    let voice = VoiceStream::default();
    let e = app.world_mut().spawn((TalkingHead::new(model.clone(), head), voice.clone())).id();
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
    // and what `voca bake --stream` writes: the whole clip pushed in 20 ms chunks (its default
    // `--chunk-ms`) through `stream_clip`, with the same model
    let pipeline = voca::pipeline::Pipeline::new(encoder, model_for(m.meta().vertex_count)).unwrap();
    let whole = voca::audio::AudioClip::new(audio.clone(), 16_000);
    let (baked, _) = voca::stream::stream_clip(&pipeline, &whole, 320, StreamOptions::default()).unwrap();
    assert_eq!(baked.codes, clip.codes, "`voca bake --stream` bakes the plugin's frames");
    // and the plugin's nods, frame for frame, are the core stream's and the stream bake's
    let nods = |c: &voca::anim::CodeClip| c.prosody.as_ref().map(|p| p.poses.clone()).unwrap_or_default();
    assert_eq!(nods(&clip).len(), clip.frames());
    assert_eq!(nods(&clip), core.prosody().unwrap().poses);
    assert_eq!(nods(&baked), nods(&clip), "`voca bake --stream` bakes the plugin's nods");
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
    let e = app.world_mut().spawn((TalkingHead::new(model.clone(), head.clone()), voice.clone())).id();
    let mut audio = speech(1.0);
    audio[9_000] = f32::INFINITY;
    voice.push(&audio);
    assert!(update_until(&mut app, |a| a.world().get::<LineState>(e).is_some_and(|s| s.error().is_some())));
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
    let e2 = app.world_mut().spawn((TalkingHead::new(model, head), bad)).id();
    app.update();
    assert!(app.world().get::<LineState>(e2).and_then(LineState::error).is_some_and(|r| r.to_string().contains("lookahead")));
    // a new stream on the first head starts over and speaks
    let fresh = VoiceStream::default();
    app.world_mut().entity_mut(e).insert(fresh.clone());
    fresh.push(&speech(1.0));
    fresh.finish();
    assert!(update_until(&mut app, |a| clip_of(a, e).is_some_and(|c| c.duration.is_finite())));
}

#[test]
fn a_line_is_computed_off_thread_cached_and_drives_the_face() {
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.5)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio.clone()))).id();
    // required components are filled in
    assert!(app.world().get::<SpeakingStyle>(e).is_some() && app.world().get::<SpeechClock>(e).is_some());
    app.update();
    assert_eq!(app.world().resource::<ClipCache>().pending(), 1, "inference runs as a task, not in the frame");
    assert!(update_until(&mut app, |a| is_ready(a, e)), "the clip becomes ready");
    assert!(seen(&app).iter().any(|s| s.starts_with("ready 1.5")), "{:?}", seen(&app));
    // the face meshes carry the 50 code columns, the bias and identity shapes as morph targets
    let built = app.world().get::<FaceBuilt>(e).unwrap().clone();
    assert!(built.targets >= 51);
    let children = app.world().get::<Children>(e).expect("face meshes are children").to_vec();
    let mesh = children.iter().find_map(|c| app.world().get::<Mesh3d>(*c)).expect("a face mesh").0.clone();
    assert!(app.world().resource::<Assets<Mesh>>().get(&mesh).unwrap().has_morph_targets());
    // neutral before the line starts
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0));

    // play: the clock runs on game time (1/60 s a frame here)
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..30 {
        app.update();
    }
    assert!(seen(&app).contains(&"started".to_string()));
    let clock = app.world().get::<SpeechClock>(e).unwrap().time;
    assert!((clock - 0.5).abs() < 0.05, "clock {clock}");
    let face = app.world().get::<FaceCode>(e).unwrap().clone();
    assert_eq!(face.activity, 1.0, "fully blended in after 0.15 s");
    let Some(clip) = app.world().get::<LineState>(e).unwrap().codes().cloned() else { panic!() };
    let expected = clip.sample(clock, &StyleMix::default());
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    for i in 0..voca::CODE_DIM {
        assert!((w[i] - expected[i]).abs() < 1e-5, "weight {i}: {} vs {}", w[i], expected[i]);
    }
    assert_eq!(w[voca::CODE_DIM], 1.0, "the decoder bias is on while speaking");

    // a style change needs no new inference
    app.world_mut().entity_mut(e).insert(SpeakingStyle::one_hot(5));
    app.update();
    // smoothly: one frame later the mix has moved 1/18 of the way (0.3 s at 60 fps)
    let style_now = app.world().get::<FaceCode>(e).unwrap().style.clone();
    assert!((style_now[5] - 1.0 / 18.0).abs() < 1e-4 && (style_now[0] - 17.0 / 18.0).abs() < 1e-4, "{style_now:?}");
    for _ in 0..18 {
        app.update();
    }
    let clock = app.world().get::<SpeechClock>(e).unwrap().time;
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    let expected = clip.sample(clock, &StyleMix::one_hot(5).unwrap());
    assert!((w[0] - expected[0]).abs() < 1e-5);
    assert_eq!(app.world().resource::<ClipCache>().len(), 1);
    assert_eq!(app.world().resource::<ClipCache>().pending(), 0);

    // the end of the line: finished, and the face blends back to neutral
    for _ in 0..120 {
        app.update();
    }
    assert!(seen(&app).contains(&"finished".to_string()));
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    assert!(w.iter().take(voca::CODE_DIM + 1).all(|x| *x == 0.0), "neutral after the line");

    // a second head speaking the same line uses the cached clip
    let (model, head) = {
        let th = app.world().get::<TalkingHead>(e).unwrap();
        (th.model.clone(), th.head.clone())
    };
    let e2 = app.world_mut().spawn((TalkingHead { model, head }, VoiceLine::new(audio))).id();
    app.update();
    assert!(is_ready(&app, e2));
    assert_eq!(app.world().resource::<ClipCache>().len(), 1);
}

#[test]
fn seeking_the_clock_moves_the_face_to_that_moment() {
    let Setup { mut app, model, head } = setup(false, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(2.0)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    let Some(clip) = app.world().get::<LineState>(e).unwrap().codes().cloned() else { panic!() };
    for t in [1.2f32, 0.3, 1.7] {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t;
        for _ in 0..12 {
            app.update(); // clock stopped (paused): the face holds that moment
        }
        let face = app.world().get::<FaceCode>(e).unwrap();
        let expected = clip.sample(t, &StyleMix::default());
        assert!((face.code[3] - expected[3]).abs() < 1e-5, "t = {t}");
    }
}

#[test]
fn bad_lines_and_mismatched_models_fail_cleanly_with_a_neutral_face() {
    // non-finite samples
    let Setup { mut app, model, head } = setup(false, None);
    let mut bad = speech(0.5);
    bad[100] = f32::NAN;
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&bad));
    let e = app.world_mut().spawn((TalkingHead::new(model.clone(), head.clone()), VoiceLine::new(audio))).id();
    assert!(update_until(&mut app, |a| a.world().get::<LineState>(e).is_some_and(|s| s.error().is_some())));
    let failures: Vec<String> = seen(&app).into_iter().filter(|s| s.starts_with("failed")).collect();
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert!(failures[0].to_lowercase().contains("nan") || failures[0].contains("finite"), "{failures:?}");
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..20 {
        app.update();
    }
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0));

    // empty sound
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&[]));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
    assert!(update_until(&mut app, |a| a.world().get::<LineState>(e).is_some_and(|s| s.error().is_some())));

    // a model for another topology
    let Setup { mut app, model, head } = setup(false, Some(17));
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
    app.update();
    app.update();
    let failures: Vec<String> = seen(&app).into_iter().filter(|s| s.starts_with("failed")).collect();
    assert!(failures.iter().any(|f| f.contains("moves 17 vertices")), "{failures:?}");
    assert_eq!(app.world().get::<FaceBuilt>(e).unwrap().targets, 0);
    // a missing asset file
    let Setup { mut app, model, head } = setup(false, None);
    let audio: Handle<AudioSource> = app.world().resource::<AssetServer>().load("no/such/line.wav");
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
    assert!(update_until(&mut app, |a| a.world().get::<LineState>(e).is_some_and(|s| s.error().is_some())));
}

#[test]
fn despawning_mid_inference_and_replacing_lines_is_safe() {
    let Setup { mut app, model, head } = setup(false, None);
    let long = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(3.0)));
    let short = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let e = app.world_mut().spawn((TalkingHead::new(model.clone(), head.clone()), VoiceLine::new(long.clone()))).id();
    app.update();
    app.world_mut().despawn(e);
    // the task finishes into the cache with nobody waiting
    assert!(update_until(&mut app, |a| a.world().resource::<ClipCache>().pending() == 0));
    assert_eq!(app.world().resource::<ClipCache>().len(), 1);
    // interrupt one line with another: the clock restarts and the new clip is used
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(long))).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = 2.0;
    app.world_mut().entity_mut(e).insert(VoiceLine::new(short));
    app.update();
    assert_eq!(app.world().get::<SpeechClock>(e).unwrap().time, 0.0);
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    let Some(clip) = app.world().get::<LineState>(e).unwrap().codes().cloned() else { panic!() };
    assert!((clip.duration - 1.0).abs() < 1e-3);
}

#[test]
fn the_face_moves_on_the_first_frame_the_line_plays() {
    // latency: once the clip is ready, the frame in which the line starts already moves the face
    let Setup { mut app, model, head } = setup(true, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.5)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)), "the clip becomes ready");
    for _ in 0..3 {
        app.update();
    }
    assert!(app.world().get::<MorphWeights>(e).unwrap().weights().iter().all(|w| *w == 0.0), "neutral while waiting");
    // start 0.3 s in, where the test line is voiced
    *app.world_mut().get_mut::<SpeechClock>(e).unwrap() = SpeechClock { time: 0.3, running: true };
    app.update();
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    let face = app.world().get::<FaceCode>(e).unwrap().clone();
    assert!(face.activity > 0.0, "blending in has begun");
    assert!(w.iter().take(voca::CODE_DIM).any(|x| x.abs() > 1e-6), "the face moved in the first frame: {:?}", &w[..8]);
    assert!(seen(&app).contains(&"started".to_string()), "SpeechStarted in the same frame");
}

#[test]
fn a_sound_that_ends_finishes_its_line_instead_of_freezing_the_face() {
    use bevy_kira_audio::PlaybackState;
    // playing, paused or fading: the clock is the sound's position
    for state in
        [PlaybackState::Playing { position: 1.25 }, PlaybackState::Paused { position: 1.25 }, PlaybackState::Stopping { position: 1.25 }]
    {
        assert_eq!(clock_from_playback(kira_state(&state), 1.0, Some(3.0)), Some(1.25), "{state:?}");
    }
    // queued: the line waits at its start
    assert_eq!(clock_from_playback(kira_state(&PlaybackState::Queued), 0.0, Some(3.0)), None);
    // stopped after playing (the last position the sound reported was 2.9 s of a 3 s line):
    // just past the end, so the line finishes and the face blends to neutral
    let t = clock_from_playback(kira_state(&PlaybackState::Stopped), 2.9, Some(3.0)).unwrap();
    assert!(t > 3.0 && t < 3.1, "{t}");
    assert_eq!(clock_from_playback(kira_state(&PlaybackState::Stopped), t, Some(3.0)), None, "past the end it stays put");
    // a sound that never started, or a stream whose end is not known yet: no change
    assert_eq!(clock_from_playback(kira_state(&PlaybackState::Stopped), 0.0, Some(3.0)), None);
    assert_eq!(clock_from_playback(kira_state(&PlaybackState::Stopped), 2.0, Some(f32::INFINITY)), None);
    assert_eq!(clock_from_playback(kira_state(&PlaybackState::Stopped), 2.0, None), None);
    // and the line ends with its events: a clock just past the end finishes it
    let Setup { mut app, model, head } = setup(false, None);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let e = app.world_mut().spawn((TalkingHead::new(model, head), VoiceLine::new(audio))).id();
    assert!(update_until(&mut app, |a| is_ready(a, e)));
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = 0.95;
    app.update();
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t - 2.0; // 3 s line above; this one lasts 1 s
    app.update();
    assert!(seen(&app).contains(&"finished".to_string()), "{:?}", seen(&app));
}

#[test]
fn a_baked_line_drives_the_face_with_no_model_present() {
    let (bytes, clip) = bake(&head(), 60, MorphTargets::Code, Vec::new());
    let (mut app, head) = app_without_model(vec![("line.glb", bytes)]);
    let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load("line.glb");
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let e = app
        .world_mut()
        .spawn((
            TalkingHead::without_model(head.clone()),
            VoiceLine::new(audio),
            BakedLine(baked),
            SpeakingStyle::one_hot(5),
            IdleLife::default(),
            HeadPose { neck: Some(Quat::IDENTITY), ..default() },
        ))
        .id();
    assert!(update_until(&mut app, |a| is_ready(a, e) && a.world().get::<FaceBuilt>(e).is_some()), "{:?}", seen(&app));
    let built = app.world().get::<FaceBuilt>(e).unwrap().clone();
    assert!(matches!(built.source, Some(FaceSource::Baked(_))), "{:?}", built.source);
    assert!(!built.parts.is_empty() && built.targets > voca::CODE_DIM);
    assert_eq!(app.world().resource::<ClipCache>().pending(), 0, "no inference ran");
    assert_eq!(app.world().resource::<ClipCache>().len(), 0);
    // the face's bias is the decoder's: the bake's base less the template
    let h = app.world().resource::<Assets<HeadAsset>>().get(&head).unwrap().0.clone();
    let bake = voca::baked::BakedClip::from_glb(&bake(&h, 60, MorphTargets::Code, Vec::new()).0, "again").unwrap();
    let model = model_for(h.vertex_count());
    let Decoder::Baked { bias, .. } = baked_decoder(&bake, &h).unwrap() else { panic!() };
    let err = bias.iter().zip(&model.decoder().bias).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(err < 1e-5, "bias from the bake is {err} from the model's");

    // speaks the baked style (2), whatever SpeakingStyle says
    app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    for _ in 0..30 {
        app.update();
    }
    let t = app.world().get::<SpeechClock>(e).unwrap().time;
    let face = app.world().get::<FaceCode>(e).unwrap().clone();
    assert_eq!(face.activity, 1.0);
    let expected = clip.sample(t, &StyleMix::one_hot(2).unwrap());
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    for i in 0..voca::CODE_DIM {
        assert!((w[i] - expected[i]).abs() < 1e-5, "weight {i} at {t} s: {} vs {}", w[i], expected[i]);
    }
    assert_eq!(w[voca::CODE_DIM], 1.0, "the bias is on while speaking");
    assert!(seen(&app).contains(&"started".to_string()), "{:?}", seen(&app));
    // past the end: finished, blended back to neutral
    for _ in 0..60 {
        app.update();
    }
    assert!(seen(&app).contains(&"finished".to_string()), "{:?}", seen(&app));
    let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
    assert!(w[..=voca::CODE_DIM].iter().all(|x| *x == 0.0), "neutral after the line: {:?}", &w[..4]);
    assert_eq!(app.world().get::<FaceCode>(e).unwrap().activity, 0.0);
}

#[test]
fn corrupt_missing_and_misfit_baked_lines_fail_with_a_neutral_face() {
    let good = bake(&head(), 30, MorphTargets::Code, Vec::new()).0;
    let small = bake(&synthetic::generate(6, 7), 30, MorphTargets::Code, Vec::new()).0;
    let arkit = bake(&head(), 30, MorphTargets::Arkit, voca::head::ARKIT_52.iter().map(|s| s.to_string()).collect()).0;
    let files = vec![
        ("corrupt.glb", b"glTF\x02\x00\x00\x00garbage".to_vec()),
        ("half.glb", good[..good.len() / 3].to_vec()),
        ("small.glb", small),
        ("arkit.glb", arkit),
        ("good.glb", good),
    ];
    let (mut app, head) = app_without_model(files);
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(0.5)));
    let cases = [
        ("corrupt.glb", "could not be loaded"),
        ("half.glb", "truncated"),
        ("missing.glb", "could not be loaded"),
        ("small.glb", "vertices"),
        ("arkit.glb", "ARKit shapes; a TalkingHead plays bakes of the model's code targets"),
    ];
    let mut heads = Vec::new();
    for (path, _) in cases {
        let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load(path);
        let th = TalkingHead::without_model(head.clone());
        heads.push(app.world_mut().spawn((th, VoiceLine::new(audio.clone()), BakedLine(baked))).id());
    }
    let failed = |a: &App, e: Entity| a.world().get::<LineState>(e).is_some_and(|s| s.error().is_some());
    assert!(update_until(&mut app, |a| heads.iter().all(|&e| failed(a, e) && a.world().get::<FaceBuilt>(e).is_some())));
    for (&e, (path, why)) in heads.iter().zip(cases) {
        let reason = app.world().get::<LineState>(e).and_then(LineState::error).expect("failed").to_string();
        assert!(reason.contains(why), "{path}: {reason}");
        assert!(seen(&app).iter().any(|s| s.starts_with("failed") && s.contains(why)), "{path}: {:?}", seen(&app));
        // a neutral face, still rendered
        let built = app.world().get::<FaceBuilt>(e).unwrap();
        assert_eq!(built.source, Some(FaceSource::Neutral), "{path}");
        assert!(!built.parts.is_empty(), "{path}: the neutral face has meshes");
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    }
    for _ in 0..20 {
        app.update();
    }
    for &e in &heads {
        assert!(app.world().get::<MorphWeights>(e).unwrap().weights()[..=voca::CODE_DIM].iter().all(|w| *w == 0.0));
    }
    // a good baked line afterwards: the face is rebuilt from it and speaks
    let good: Handle<BakedClip> = app.world().resource::<AssetServer>().load("good.glb");
    let e = heads[0];
    app.world_mut().entity_mut(e).insert((VoiceLine::new(audio), BakedLine(good)));
    assert!(
        update_until(&mut app, |a| is_ready(a, e)
            && matches!(a.world().get::<FaceBuilt>(e).and_then(|b| b.source), Some(FaceSource::Baked(_)))),
        "{:?}",
        app.world().get::<LineState>(e)
    );
}

#[test]
fn curve_files_play_through_the_models_decoder_with_no_inference() {
    let h = head();
    let model = model_for(h.vertex_count());
    let clip = random_clip(60, 4);
    let other = model_with(h.vertex_count(), Vec::new(), 99);
    let files = vec![
        ("line.vcurve", curves(&clip, &model, MorphTargets::Code, false)),
        ("all.vcurve", curves(&clip, &model, MorphTargets::Code, true)),
        ("other.vcurve", curves(&clip, &other, MorphTargets::Code, false)),
        ("broken.vcurve", b"PK\x03\x04 not a zip".to_vec()),
    ];
    let Setup { mut app, model: model_handle, head } = setup_files(true, None, h, files);
    let loaded = app.world().resource::<Assets<VocaModelAsset>>().get(&model_handle).unwrap().0.decoder_fingerprint();
    assert_eq!(loaded, model.decoder_fingerprint(), "the test bakes with the app's model");
    let audio = app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&speech(1.0)));
    let spawn = |app: &mut App, file: &str, model: Option<Handle<VocaModelAsset>>, style: usize| -> Entity {
        let baked: Handle<BakedClip> = app.world().resource::<AssetServer>().load(file.to_string());
        let th = TalkingHead { model, head: head.clone() };
        app.world_mut().spawn((th, VoiceLine::new(audio.clone()), BakedLine(baked), SpeakingStyle::one_hot(style))).id()
    };
    let one = spawn(&mut app, "line.vcurve", Some(model_handle.clone()), 5);
    let all = spawn(&mut app, "all.vcurve", Some(model_handle.clone()), 5);
    let no_model = spawn(&mut app, "line.vcurve", None, 0);
    let wrong = spawn(&mut app, "other.vcurve", Some(model_handle.clone()), 0);
    let broken = spawn(&mut app, "broken.vcurve", Some(model_handle.clone()), 0);
    let failed = |a: &App, e: Entity| a.world().get::<LineState>(e).is_some_and(|s| s.error().is_some());
    assert!(
        update_until(&mut app, |a| is_ready(a, one) && is_ready(a, all) && [no_model, wrong, broken].iter().all(|&e| failed(a, e))),
        "{:?}",
        seen(&app)
    );
    for (e, why) in [
        (no_model, "carries no morph targets: a TalkingHead plays it through its model's decoder"),
        (wrong, "was baked with another model"),
        (broken, "could not be loaded"),
    ] {
        let reason = app.world().get::<LineState>(e).and_then(LineState::error).expect("failed").to_string();
        assert!(reason.contains(why), "{reason}");
    }
    assert_eq!(app.world().resource::<ClipCache>().pending(), 0, "no inference ran");
    assert_eq!(app.world().resource::<ClipCache>().len(), 0);
    assert!(update_until(&mut app, |a| a.world().get::<FaceBuilt>(one).is_some()));
    assert_eq!(app.world().get::<FaceBuilt>(one).unwrap().source, Some(FaceSource::Model(model_handle.id())));

    for e in [one, all, no_model] {
        app.world_mut().get_mut::<SpeechClock>(e).unwrap().running = true;
    }
    for _ in 0..30 {
        app.update();
    }
    let t = app.world().get::<SpeechClock>(one).unwrap().time;
    // one style: the baked style 2, whatever SpeakingStyle says; all styles: SpeakingStyle (5)
    for (e, style) in [(one, 2), (all, 5)] {
        let expected = clip.sample(t, &StyleMix::one_hot(style).unwrap());
        let w = app.world().get::<MorphWeights>(e).unwrap().weights().to_vec();
        for i in 0..voca::CODE_DIM {
            assert!((w[i] - expected[i]).abs() < 2e-3, "style {style}, weight {i} at {t} s: {} vs {}", w[i], expected[i]);
        }
        assert_eq!(w[voca::CODE_DIM], 1.0, "the bias is on while speaking");
    }
    assert!(app.world().get::<MorphWeights>(no_model).unwrap().weights()[..=voca::CODE_DIM].iter().all(|w| *w == 0.0), "neutral");
}

#[test]
fn baked_glb_loads_and_plays_with_bevys_gltf_loader() {
    use bevy::animation::AnimationPlayer;
    use bevy::gltf::{Gltf, GltfMesh};
    use bevy::mesh::morph::MorphWeights;
    use bevy::world_serialization::WorldAssetRoot;
    use voca::anim::CodeClip;
    use voca::export::BakeSettings;
    use voca::export::glb::{ANIMATION_NAME, GlbOptions, clip_glb};
    use voca::net::{SplitMix, StyleMix};

    // bake 2 s of random codes on the toy head with an untrained network
    let head = voca::head::synthetic::toy_head();
    let model = crate::tests::model_with(head.vertex_count(), Vec::new(), 11);
    let frames = 120;
    let mut rng = SplitMix(3);
    let codes = ndarray::Array3::from_shape_fn((frames, voca::NUM_STYLES, voca::CODE_DIM), |_| rng.uniform());
    let clip = CodeClip::new(codes, frames as f32 / 60.0);
    let style = StyleMix::one_hot(2).unwrap();
    let settings = BakeSettings { style, ..Default::default() };
    let bytes = clip_glb(&clip, &model, &head, &settings, &GlbOptions::default()).unwrap();

    let (mut app, handle) = gltf_app(bytes, false);

    // the asset: one clip named `speech`, a mesh whose primitives carry 50 named targets
    let gltf = app.world().resource::<Assets<Gltf>>().get(&handle).unwrap();
    assert_eq!(gltf.animations.len(), 1);
    let clip_handle = gltf.named_animations.get(ANIMATION_NAME).expect("a clip named speech").clone();
    let scene = gltf.default_scene.clone().expect("a default scene");
    let gltf_mesh = app.world().resource::<Assets<GltfMesh>>().get(&gltf.meshes[0]).unwrap();
    assert_eq!(gltf_mesh.primitives.len(), head.parts.len());
    let meshes = app.world().resource::<Assets<Mesh>>();
    // each primitive holds only its part's vertices (Bevy would copy a shared set, with all
    // its morph targets, into every primitive)
    let mut total = 0;
    for (p, part) in gltf_mesh.primitives.iter().zip(&head.parts) {
        let mesh = meshes.get(&p.mesh).unwrap();
        let mut verts: Vec<u32> = head.faces[part.first_face..part.first_face + part.face_count].iter().flatten().copied().collect();
        verts.sort_unstable();
        verts.dedup();
        assert_eq!(mesh.count_vertices(), verts.len(), "part {}", part.name);
        total += verts.len();
        assert_eq!(mesh.morph_targets().map(Vec::len), Some(voca::CODE_DIM * verts.len()));
        let names = mesh.morph_target_names().unwrap();
        assert_eq!((names.len(), names[0].as_str()), (voca::CODE_DIM, "voca_code_00"));
    }
    assert!(total <= head.vertex_count());

    // spawn the scene and play the clip on the player the loader put on the head node
    app.world_mut().spawn(WorldAssetRoot(scene));
    let mut player = None;
    for _ in 0..100 {
        app.update();
        let world = app.world_mut();
        player = world.query_filtered::<Entity, With<AnimationPlayer>>().iter(world).next();
        if player.is_some() {
            break;
        }
    }
    let player = player.expect("the scene has an AnimationPlayer");
    let (graph, node) = AnimationGraph::from_clip(clip_handle);
    let graph = app.world_mut().resource_mut::<Assets<AnimationGraph>>().add(graph);
    app.world_mut().entity_mut(player).insert(AnimationGraphHandle(graph));
    app.world_mut().get_mut::<AnimationPlayer>(player).unwrap().play(node);
    // the first update starts the clip; its weights are applied from the next one on
    app.update();

    let mut seen = Vec::new();
    for _ in 0..60 {
        app.update();
        let world = app.world_mut();
        let t = world.get::<AnimationPlayer>(player).unwrap().animation(node).unwrap().seek_time();
        let weights = world.query::<&MorphWeights>().single(world).expect("one node with morph weights").weights().to_vec();
        seen.push((t, weights));
    }
    let last = &seen.last().unwrap().0;
    assert!(*last > 0.6, "the clip advanced to {last} s");
    let mut between_keys = 0;
    for (t, weights) in &seen {
        assert_eq!(weights.len(), voca::CODE_DIM);
        // the clip interpolates linearly between the 60 fps keys, as CodeClip::sample does
        let expected = clip.sample(*t, &style);
        let err = weights.iter().zip(expected.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(err < 1e-4, "at {t} s the weights are {err} from the bake");
        if ((t * 60.0).round() - t * 60.0).abs() > 0.1 {
            between_keys += 1;
        }
    }
    assert!(between_keys > 30, "only {between_keys} samples between keys");
    assert!(seen.windows(2).any(|w| w[0].1 != w[1].1), "the weights change over time");
}

#[test]
fn a_baked_glbs_prosody_animation_nods_the_neck_through_bevys_gltf_loader() {
    use bevy::animation::AnimationPlayer;
    use bevy::gltf::Gltf;
    use bevy::world_serialization::WorldAssetRoot;
    use voca::export::BakeSettings;
    use voca::export::glb::{ANIMATION_NAME, GlbOptions, PROSODY_ANIMATION_NAME, clip_glb};

    // 2 s of random codes with one stressed syllable at 0.5 s
    let head = voca::head::synthetic::toy_head();
    let model = crate::tests::model_with(head.vertex_count(), Vec::new(), 11);
    let accent = voca::prosody::Accent { time: 0.5, strength: 1.0, excursion: 3.0, loudness_db: 8.0, prominence_db: 10.0 };
    let clip = random_clip(120, 3);
    let duration = clip.duration;
    let clip = clip.with_prosody(voca::prosody::Prosody::from_accents(vec![accent], duration, &Default::default()));
    let bytes = clip_glb(&clip, &model, &head, &BakeSettings::default(), &GlbOptions::default()).unwrap();
    let (mut app, handle) = gltf_app(bytes, false);
    let gltf = app.world().resource::<Assets<Gltf>>().get(&handle).unwrap();
    assert_eq!(gltf.animations.len(), 2);
    assert!(gltf.named_animations.contains_key(ANIMATION_NAME));
    let nods = gltf.named_animations.get(PROSODY_ANIMATION_NAME).expect("a clip named prosody").clone();
    let scene = gltf.default_scene.clone().expect("a default scene");
    app.world_mut().spawn(WorldAssetRoot(scene));
    let mut neck = None;
    for _ in 0..100 {
        app.update();
        let world = app.world_mut();
        neck = world.query::<(Entity, &Name)>().iter(world).find(|(_, n)| n.as_str() == "neck").map(|(e, _)| e);
        if neck.is_some() && world.query::<&AnimationPlayer>().iter(world).next().is_some() {
            break;
        }
    }
    let neck = neck.expect("the scene has the neck joint");
    // the clip plays on the player of the neck's tree
    let (graph, node) = AnimationGraph::from_clip(nods);
    let graph = app.world_mut().resource_mut::<Assets<AnimationGraph>>().add(graph);
    let players: Vec<Entity> = {
        let world = app.world_mut();
        world.query_filtered::<Entity, With<AnimationPlayer>>().iter(world).collect()
    };
    for &p in &players {
        app.world_mut().entity_mut(p).insert(AnimationGraphHandle(graph.clone()));
        app.world_mut().get_mut::<AnimationPlayer>(p).unwrap().play(node);
    }
    let rest = app.world().get::<Transform>(neck).unwrap().rotation;
    let mut most = 0.0f32;
    for _ in 0..60 {
        app.update();
        let r = app.world().get::<Transform>(neck).unwrap().rotation;
        most = most.max(r.angle_between(rest));
    }
    assert!(most > 0.03 && most < 0.07, "the neck nods by {most} rad");
}

#[test]
fn a_heads_next_stream_carries_its_voice_and_nods_from_its_first_syllables() {
    let Setup { mut app, model, head } = setup(true, None);
    let demo = voca::audio::AudioClip::load(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/voice/demo.wav"), &Default::default()).unwrap();
    let e = app.world_mut().spawn(TalkingHead::new(model.clone(), head.clone())).id();
    let finished = |a: &mut App| clip_of(a, e).is_some_and(|c| c.duration.is_finite());
    let mut accents = Vec::new();
    for _ in 0..2 {
        let voice = VoiceStream::default();
        voice.push(&demo.samples);
        voice.finish();
        app.world_mut().entity_mut(e).insert(voice);
        app.update();
        assert!(update_until(&mut app, finished));
        // the nods of the clip: the frames where its nod tops
        let clip = clip_of(&app, e).unwrap();
        let nods: Vec<f32> = clip.prosody.as_ref().unwrap().poses.iter().map(|p| p.nod).collect();
        let tops: Vec<f32> = (1..nods.len() - 1)
            .filter(|&i| nods[i] > 0.0 && nods[i] >= nods[i - 1] && nods[i] > nods[i + 1])
            .map(|i| i as f32 / 60.0)
            .collect();
        accents.push(tops);
    }
    let whole = voca::prosody::analyse(&demo, &Default::default());
    let first = whole.accents[0].time;
    println!(
        "whole line {:?}; first stream {:?}; second {:?}",
        whole.accents.iter().map(|a| a.time).collect::<Vec<_>>(),
        accents[0],
        accents[1]
    );
    assert!(!accents[0].iter().any(|t| (t - first).abs() < 0.05), "the head's first stream sets the level: no nod at {first} s");
    assert!(accents[1].iter().any(|t| (t - first).abs() < 0.05), "its next stream nods at {first} s too");
}
