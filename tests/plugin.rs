//! Tests of bevy_voca's public API, as a game sees it: the plugin in a headless app, its
//! settings, and style presets from the shipped asset folder.

use bevy::prelude::*;
use bevy_voca::prelude::*;
use bevy_voca::voca;

#[test]
fn plugin_builds_headless_and_keeps_user_settings() {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default()));
    let custom = VocaSettings { max_line_seconds: 12.5 };
    app.insert_resource(custom.clone());
    app.add_plugins(VocaPlugin::default());
    app.update();
    assert_eq!(app.world().resource::<VocaSettings>(), &custom);
    let e = app.world_mut().spawn(SpeakingStyle::one_hot(3)).id();
    app.update();
    assert_eq!(app.world().get::<SpeakingStyle>(e).unwrap().mix().weights()[3], 1.0);
}

#[test]
fn shipped_style_presets_load_and_set_the_style() {
    // every shipped preset parses and is a valid convex mix
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/styles");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let p: StylePreset = ron::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        voca::net::StyleMix::new(&p.weights).unwrap();
        names.push(p.name);
    }
    assert!(names.len() >= 8 && names.contains(&"calm".to_string()), "{names:?}");
    // through the asset server onto a head
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, AssetPlugin::default(), VocaPlugin::default()));
    let handle = app.world().resource::<AssetServer>().load("styles/calm.style.ron");
    let e = app.world_mut().spawn((SpeakingStyle::default(), StyleFromPreset(handle))).id();
    for _ in 0..500 {
        app.update();
        if app.world().get::<SpeakingStyle>(e).unwrap().weights[3] > 0.0 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let w = app.world().get::<SpeakingStyle>(e).unwrap().weights;
    assert_eq!((w[0], w[3]), (0.6, 0.4));
    // a broken preset is an asset error, not a panic
    assert!(ron::from_str::<StylePreset>("(name: \"x\", weights: (1.0))").is_err());
}

#[test]
fn settings_and_styles_load_from_ron() {
    let s = VocaSettings::from_ron("(max_line_seconds: 30.0)").unwrap();
    assert_eq!(s.max_line_seconds, 30.0);
    assert!(VocaSettings::from_ron("(max_line_seconds: \"long\")").is_err());
    assert_eq!(VocaSettings::from_ron("()").unwrap(), VocaSettings::default(), "missing fields take their defaults");
    let style: SpeakingStyle = ron::from_str("(weights: (0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))").unwrap();
    assert_eq!(style.mix().weights()[1], 0.5);
    // invalid weights fall back to style 0 instead of failing
    assert_eq!(SpeakingStyle { weights: [-1.0; 8] }.mix().weights()[0], 1.0);
}

/// A headless app as a game has it, its asset folder empty: everything the built-in head needs
/// comes from the embedded assets.
#[cfg(feature = "embedded-assets")]
fn app_with_no_asset_files(dir: &std::path::Path) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin { file_path: dir.display().to_string(), ..default() },
        TransformPlugin,
        bevy::mesh::MeshPlugin,
        bevy::image::ImagePlugin::default(),
        bevy::animation::AnimationPlugin,
    ));
    app.insert_resource(bevy::image::CompressedImageFormatSupport(bevy::image::CompressedImageFormats::NONE));
    app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(std::time::Duration::from_secs_f64(1.0 / 60.0)));
    app
}

/// Updates `app` until `done`, at most 3000 times (with short sleeps for the loading and
/// inference tasks); whether `done` came true.
#[cfg(feature = "embedded-assets")]
fn update_until(app: &mut App, mut done: impl FnMut(&App) -> bool) -> bool {
    for _ in 0..3000 {
        app.update();
        if done(app) {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    false
}

/// `examples/minimal.rs` headless: the built-in head speaks the built-in demo line through
/// bevy_kira_audio, with nothing in the asset folder.
#[cfg(all(feature = "embedded-assets", feature = "kira"))]
#[test]
fn the_built_in_head_speaks_the_demo_line_with_no_asset_files() {
    use bevy_kira_audio::prelude::*;
    let dir = tempfile::tempdir().unwrap();
    let mut app = app_with_no_asset_files(dir.path());
    app.add_plugins((AudioPlugin, VocaPlugin::default()));
    let server = app.world().resource::<AssetServer>().clone();
    let line: Handle<AudioSource> = server.load(bevy_voca::embedded::DEMO_LINE);
    let e = app.world_mut().spawn((TalkingHead::builtin(&server), VoiceLine::new(line), SpeechClock { time: 0.0, running: true })).id();
    assert!(
        update_until(&mut app, |a| {
            let state = a.world().get::<LineState>(e);
            assert!(state.and_then(LineState::error).is_none(), "{:?}", state.and_then(LineState::error));
            state.is_some_and(LineState::is_ready)
        }),
        "the line never became ready"
    );
    let duration = app.world().get::<LineState>(e).unwrap().duration().unwrap();
    assert!((duration - 5.69).abs() < 0.1, "the demo line is 5.69 s, got {duration}");
    // the face moves while the line plays: the lips part on its vowels and close on its
    // bilabials (the lip gap through the built-in model's decoder, at the built-in head's
    // inner-lip landmarks)
    let th = app.world().get::<TalkingHead>(e).unwrap().clone();
    let model = app.world().resource::<Assets<VocaModelAsset>>().get(th.model.as_ref().unwrap()).unwrap().0.clone();
    let head = app.world().resource::<Assets<HeadAsset>>().get(&th.head).unwrap().0.clone();
    let (u, l) = (head.landmark("lip_upper_inner").unwrap(), head.landmark("lip_lower_inner").unwrap());
    let gap = |code: &FaceCode| {
        let dec = model.decoder();
        let y = |v: usize| {
            let row = v * 3 + 1;
            head.template[[v, 1]]
                + code.activity
                    * (dec.bias[row] + code.code.iter().enumerate().map(|(j, c)| dec.weight[row * voca::CODE_DIM + j] * c).sum::<f32>())
        };
        1e3 * (y(u) - y(l))
    };
    let mut gaps = Vec::new();
    assert!(update_until(&mut app, |a| {
        gaps.push(gap(a.world().get::<FaceCode>(e).unwrap()));
        a.world().get::<SpeechClock>(e).unwrap().time > duration
    }));
    let (lo, hi) = gaps.iter().fold((f32::MAX, f32::MIN), |(lo, hi), g| (lo.min(*g), hi.max(*g)));
    assert!(hi - lo > 4.0, "the lips barely moved: gap {lo:.1} to {hi:.1} mm");
    assert!(app.world().get::<bevy_voca::FaceBuilt>(e).is_some(), "the face was built from the embedded head");
}

/// A line played through Bevy's own audio: a `bevy_audio` sound, its `AudioSink` driving the
/// clock (a rodio player consumed by a thread stands in for the sound card), and the line ends
/// when the sink has played it all.
#[cfg(all(feature = "embedded-assets", feature = "bevy_audio"))]
#[test]
fn a_line_plays_through_bevy_audio() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};
    let dir = tempfile::tempdir().unwrap();
    let mut app = app_with_no_asset_files(dir.path());
    app.add_plugins((bevy::audio::AudioPlugin::default(), VocaPlugin::default()));
    let finished = Arc::new(Mutex::new(Vec::new()));
    let f = finished.clone();
    app.add_observer(move |e: On<SpeechFinished>| f.lock().unwrap().push(e.entity));
    let server = app.world().resource::<AssetServer>().clone();
    let line: Handle<bevy::audio::AudioSource> = server.load(bevy_voca::embedded::DEMO_LINE);
    let e = app.world_mut().spawn((TalkingHead::builtin(&server), VoiceLine::new(line.clone()))).id();
    assert!(update_until(&mut app, |a| a.world().get::<LineState>(e).is_some_and(LineState::is_ready)), "the line never became ready");
    let duration = app.world().get::<LineState>(e).unwrap().duration().unwrap();
    assert!((duration - 5.69).abs() < 0.1, "the demo line is 5.69 s, got {duration}");
    assert_eq!(app.world().get::<SpeechClock>(e).unwrap().time, 0.0, "no sink yet, the clock waits");

    // the sound starts: a player on the head, its output pulled at 4x real time by a thread
    let clip = bevy_voca::voca::audio::AudioClip::from_bytes(
        bevy_voca::embedded::bytes(bevy_voca::embedded::DEMO_LINE).unwrap(),
        Some("wav"),
        &default(),
    )
    .unwrap();
    let (player, output) = rodio::Player::new();
    player.append(rodio::buffer::SamplesBuffer::new(
        std::num::NonZero::new(1).unwrap(),
        std::num::NonZero::new(16_000).unwrap(),
        clip.samples.clone(),
    ));
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let pull = std::thread::spawn(move || {
        let mut output = output;
        while !s.load(Ordering::Relaxed) {
            for _ in 0..640 {
                if output.next().is_none() {
                    return;
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    });
    app.world_mut().entity_mut(e).insert(bevy::audio::AudioSink::new(player));
    let mut times = Vec::new();
    assert!(
        update_until(&mut app, |a| {
            times.push(a.world().get::<SpeechClock>(e).unwrap().time);
            finished.lock().unwrap().contains(&e)
        }),
        "the line never finished; the clock went {:?}",
        &times[times.len().saturating_sub(5)..]
    );
    stop.store(true, Ordering::Relaxed);
    let _ = pull.join();
    // the clock followed the sink: it rose through the line, never ran backwards, and ended
    // one frame past the line's end
    assert!(times.windows(2).all(|w| w[1] >= w[0]), "the clock ran backwards");
    assert!(times.iter().any(|t| *t > 1.0 && *t < duration - 1.0), "the clock skipped the line: {times:?}");
    let end = *times.last().unwrap();
    assert!(end > duration && end < duration + 0.05, "the clock ended at {end}, the line at {duration}");
}
