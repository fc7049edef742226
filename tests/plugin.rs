//! Tests of bevy_voca's public API, as a game sees it: the plugin in a headless app, its
//! settings, and style presets from the shipped asset folder.

use bevy::prelude::*;
use bevy_voca::prelude::*;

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
