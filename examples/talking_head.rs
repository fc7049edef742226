//! The default head speaks a voice line, in sync with the sound.
//!
//! ```sh
//! cargo run --example talking_head -- [--model models/voca-default.onnx] [--line PATH] [--style K]
//!                                     [--baked [voice/demo.glb]]
//!                                     [--screenshot OUT.png --at SECONDS] [--panel]
//! ```
//!
//! `--baked` plays the line from its bake (`voca bake voice/demo.wav -o voice/demo.glb`) with
//! no model loaded: no inference, and the style is the one it was baked in. `--baked
//! voice/demo.vcurve` plays the line's curve file (32 kB against the `.glb`'s 3.6 MB) through the
//! model's decoder: the model is loaded, but nothing is inferred.
//!
//! A bevy_egui panel (shown unless taking a screenshot; `--panel` shows it then too) mixes the 8
//! styles, sets identity shapes, head pose and gaze, plays, pauses and seeks the line, and plots
//! the lip distance live. Asset paths are relative to `assets/`. With `--screenshot`, the line is driven by a fixed
//! clock instead of the sound card: the face is posed at `--at` seconds into the line, a PNG is
//! written once the renderer is ready, and the app exits.

use bevy::prelude::*;
use bevy_kira_audio::prelude::*;
use bevy_voca::prelude::*;
use bevy_voca::FaceBuilt;

mod common;

#[derive(Resource, Clone, Debug)]
struct Args {
    model: String,
    head: String,
    line: String,
    style: usize,
    screenshot: Option<String>,
    at: f32,
    panel: bool,
    /// A `.glb` bake of the line to play instead of inferring it.
    baked: Option<String>,
}

fn parse_args() -> Args {
    let mut args = common::Args::from_env("talking_head");
    let baked = args.flag("--baked").then(|| args.string("--baked", "voice/demo.glb"));
    let a = Args {
        model: args.string("--model", "models/voca-default.onnx"),
        head: args.string("--head", "heads/default.vhead"),
        line: args.string("--line", "voice/demo.wav"),
        style: args.parse("--style", 0),
        screenshot: args.value("--screenshot"),
        at: args.parse("--at", 0.0),
        panel: args.flag("--panel"),
        baked,
    };
    args.finish();
    a
}

fn main() {
    let mut args = parse_args();
    args.panel |= args.screenshot.is_none();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window { title: "bevy_voca: talking head".into(), resolution: (960u32, 720u32).into(), ..default() }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 240),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_plugins(bevy_egui::EguiPlugin::default())
        .init_resource::<Panel>()
        .add_systems(Update, (frame_camera, screenshot_when_ready))
        .add_systems(bevy_egui::EguiPrimaryContextPass, panel)
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .run();
}

#[derive(Component)]
struct Speaker;

fn setup(mut commands: Commands, assets: Res<AssetServer>, audio: Res<Audio>, args: Res<Args>) {
    let line: Handle<AudioSource> = assets.load(args.line.clone());
    let instance = if args.screenshot.is_none() { Some(audio.play(line.clone()).handle()) } else { None };
    // a baked .glb needs no model (the face is built from the bake's own targets); a curve file
    // plays through the model's decoder
    let glb = args.baked.as_ref().is_some_and(|p| !p.ends_with(".vcurve"));
    let model = if glb { None } else { Some(assets.load(args.model.clone())) };
    let mut speaker = commands.spawn((
        Speaker,
        TalkingHead { model, head: assets.load(args.head.clone()) },
        VoiceLine { audio: line, instance },
        SpeakingStyle::one_hot(args.style),
        SpeechClock { time: args.at, running: false },
        HeadPose { neck: Some(Quat::IDENTITY), gaze: Some(Vec3::new(0.0, 1.6, 3.0)), ..default() },
        IdleLife::default(),
    ));
    if let Some(path) = &args.baked {
        speaker.insert(BakedLine(assets.load::<BakedClip>(path.clone())));
    }
    commands.spawn((Camera3d::default(), Transform::from_xyz(0.0, 1.6, 1.0).looking_at(Vec3::new(0.0, 1.6, 0.0), Vec3::Y)));
    commands.spawn((
        DirectionalLight { illuminance: 9000.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(0.6, 2.2, 1.5).looking_at(Vec3::new(0.0, 1.6, 0.0), Vec3::Y),
    ));
    commands.spawn((
        PointLight { intensity: 60_000.0, range: 5.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(-0.8, 1.7, 0.8),
    ));
    commands.insert_resource(GlobalAmbientLight { brightness: 250.0, ..default() });
}

/// Frames the face once the head has loaded: the camera looks at the nose from the front.
fn frame_camera(
    heads: Query<&TalkingHead, With<Speaker>>,
    head_assets: Res<Assets<HeadAsset>>,
    mut camera: Query<&mut Transform, With<Camera3d>>,
    mut pose: Query<&mut HeadPose, With<Speaker>>,
    mut done: Local<bool>,
) {
    if *done {
        return;
    }
    let Ok(th) = heads.single() else { return };
    let Some(head) = head_assets.get(&th.head) else { return };
    let nose =
        head.0.landmark("nose_tip").ok().map(|i| Vec3::new(head.0.template[[i, 0]], head.0.template[[i, 1]], head.0.template[[i, 2]]));
    let Some(nose) = nose else { return };
    let target = nose - Vec3::new(0.0, 0.02, 0.06);
    if let Ok(mut cam) = camera.single_mut() {
        *cam = Transform::from_translation(target + Vec3::new(0.0, 0.01, 0.42)).looking_at(target, Vec3::Y);
    }
    if let Ok(mut p) = pose.single_mut() {
        p.gaze = Some(target + Vec3::new(0.0, 0.0, 0.42));
    }
    *done = true;
}

/// With `--screenshot`: holds the clock at `--at`; the scene is ready once the face is built
/// and its line is ready.
fn screenshot_when_ready(
    args: Res<Args>,
    mut built: Query<(&FaceBuilt, Option<&LineState>, &mut SpeechClock), With<Speaker>>,
    mut ready: ResMut<common::SceneReady>,
    mut failed: ResMut<common::SceneFailed>,
) {
    if args.screenshot.is_none() {
        return;
    }
    // a fixed clock: the line is held at `--at` (a new line restarts its clock at 0)
    let Ok((_, state, mut clock)) = built.single_mut() else { return };
    clock.time = args.at;
    if let Some(e) = state.and_then(LineState::error) {
        failed.0 = Some(format!("the line failed: {e}"));
    }
    ready.0 = state.is_some_and(LineState::is_ready);
}

/// What the panel remembers between frames.
#[derive(Resource, Default)]
struct Panel {
    yaw: f32,
    pitch: f32,
    gaze: [f32; 2],
    /// Lip gap (mm) of the last frames, for the plot.
    gaps: std::collections::VecDeque<f32>,
}

/// The bevy_egui panel: style mix, identity, pose and gaze, playback, a live lip-distance plot.
fn panel(
    mut contexts: bevy_egui::EguiContexts,
    args: Res<Args>,
    mut state: ResMut<Panel>,
    mut heads: Query<
        (
            &TalkingHead,
            &mut SpeakingStyle,
            &mut FaceShape,
            &mut HeadPose,
            &mut SpeechClock,
            &FaceCode,
            &VoiceLine,
            Option<&LineState>,
            Option<&FaceBuilt>,
            Option<&BakedLine>,
        ),
        With<Speaker>,
    >,
    models: Res<Assets<VocaModelAsset>>,
    baked_clips: Res<Assets<BakedClip>>,
    head_assets: Res<Assets<HeadAsset>>,
    mut instances: ResMut<Assets<AudioInstance>>,
) -> Result {
    if !args.panel {
        return Ok(());
    }
    let Ok((th, mut style, mut shape, mut pose, mut clock, code, line, line_state, built, baked)) = heads.single_mut() else {
        return Ok(());
    };
    let Some(head) = head_assets.get(&th.head) else { return Ok(()) };
    let head = &head.0;
    let model = th.model.as_ref().and_then(|h| models.get(h)).map(|m| &m.0);
    let bake = baked.and_then(|b| baked_clips.get(&b.0)).map(|b| &b.clip);
    if model.is_none() && bake.is_none() {
        return Ok(());
    }
    // the lip gap of this frame, from the code through the decoder rows of the two lip landmarks
    // (the model's decoder, or the bake's targets and base)
    if let (Ok(u), Ok(l)) = (head.landmark("lip_upper_inner"), head.landmark("lip_lower_inner")) {
        let at = |v: usize, k: usize| {
            let (bias, column): (f32, Box<dyn Fn(usize) -> f32>) = match (model, bake) {
                (Some(m), _) => {
                    let dec = m.decoder();
                    let row = v * 3 + k;
                    (dec.bias[row], Box::new(move |j| dec.weight[row * voca::CODE_DIM + j]))
                }
                (None, Some(b)) => (b.base[[v, k]] - head.template[[v, k]], Box::new(move |j| b.deltas[[j, v, k]])),
                (None, None) => (0.0, Box::new(|_| 0.0)),
            };
            let mut x = head.template[[v, k]] + bias * code.activity;
            for (j, c) in code.code.iter().enumerate() {
                x += column(j) * c * code.activity;
            }
            x
        };
        let d: f32 = (0..3).map(|k| (at(u, k) - at(l, k)).powi(2)).sum::<f32>().sqrt();
        state.gaps.push_back(1e3 * d);
        while state.gaps.len() > 240 {
            state.gaps.pop_front();
        }
    }
    let duration = line_state.and_then(LineState::duration).unwrap_or(0.0);
    let ctx = contexts.ctx_mut()?;
    bevy_egui::egui::Window::new("bevy_voca").default_width(260.0).default_pos((8.0, 8.0)).show(ctx, |ui| {
        use bevy_egui::egui;
        ui.heading("bevy_voca");
        ui.label(format!("line: {}  ({duration:.2} s)", args.line));
        ui.horizontal(|ui| {
            let instance = line.instance.as_ref().and_then(|h| instances.get_mut(h));
            let playing = match &instance {
                Some(i) => matches!(i.state(), PlaybackState::Playing { .. }),
                None => clock.running,
            };
            if ui.button(if playing { "pause" } else { "play" }).clicked() {
                match instance {
                    Some(mut i) if playing => i.pause(AudioTween::default()),
                    Some(mut i) => i.resume(AudioTween::default()),
                    None => clock.running = !clock.running,
                }
            }
            ui.label(format!("{:.2} s", clock.time));
        });
        let mut t = clock.time.clamp(0.0, duration.max(0.01));
        if ui.add(egui::Slider::new(&mut t, 0.0..=duration.max(0.01)).text("seek")).changed() {
            clock.time = t;
            if let Some(mut i) = line.instance.as_ref().and_then(|h| instances.get_mut(h)) {
                i.seek_to(t as f64);
            }
        }
        ui.separator();
        match (model, bake) {
            (Some(model), _) => {
                ui.label("style mix");
                for (k, name) in model.meta().styles.iter().enumerate() {
                    ui.add(egui::Slider::new(&mut style.weights[k], 0.0..=1.0).text(name));
                }
            }
            (None, Some(b)) => {
                ui.label(format!("baked line, style mix {:?} (fixed at bake time)", b.style_weights));
            }
            (None, None) => {}
        }
        if style.weights.iter().all(|w| *w <= 0.0) {
            style.weights[0] = 1.0;
        }
        ui.separator();
        // the identity components the face carries as morph targets (Bevy's morph-texture
        // budget limits how many fit beside the 50 code columns)
        let identity = built.map(FaceBuilt::identity_count).unwrap_or(0);
        ui.label(format!("identity ({identity} of {} components on this face)", head.shape.len()));
        if shape.coefficients.len() < head.shape.len() {
            shape.coefficients.resize(head.shape.len(), 0.0);
        }
        for (k, name) in head.shape.names.iter().enumerate().take(identity.min(8)) {
            ui.add(egui::Slider::new(&mut shape.coefficients[k], -1.0..=1.0).text(name));
        }
        ui.separator();
        ui.label("head pose and gaze");
        let mut changed = ui.add(egui::Slider::new(&mut state.yaw, -0.6..=0.6).text("yaw")).changed();
        changed |= ui.add(egui::Slider::new(&mut state.pitch, -0.4..=0.4).text("pitch")).changed();
        let g0 = ui.add(egui::Slider::new(&mut state.gaze[0], -0.3..=0.3).text("gaze x")).changed();
        let g1 = ui.add(egui::Slider::new(&mut state.gaze[1], -0.2..=0.2).text("gaze y")).changed();
        if changed {
            pose.neck = Some(Quat::from_euler(EulerRot::YXZ, state.yaw, state.pitch, 0.0));
        }
        if (g0 || g1)
            && let Ok(n) = head.landmark("nose_tip")
        {
            let nose = Vec3::new(head.template[[n, 0]], head.template[[n, 1]], head.template[[n, 2]]);
            pose.gaze = Some(nose + Vec3::new(state.gaze[0], state.gaze[1], 0.42));
        }
        ui.separator();
        ui.label("lip distance (mm), last 4 s");
        let (rect, _) = ui.allocate_exact_size(egui::vec2(ui.available_width(), 90.0), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(30));
        let top = state.gaps.iter().copied().fold(15.0f32, f32::max);
        let n = state.gaps.len().max(2);
        let points: Vec<egui::Pos2> = state
            .gaps
            .iter()
            .enumerate()
            .map(|(i, g)| {
                egui::pos2(
                    rect.left() + rect.width() * i as f32 / (n - 1) as f32,
                    rect.bottom() - rect.height() * (g / top).clamp(0.0, 1.0),
                )
            })
            .collect();
        painter.add(egui::Shape::line(points, egui::Stroke::new(1.5, egui::Color32::from_rgb(240, 180, 90))));
        painter.text(
            rect.left_top() + egui::vec2(4.0, 2.0),
            egui::Align2::LEFT_TOP,
            format!("{top:.0} mm"),
            egui::FontId::proportional(11.0),
            egui::Color32::GRAY,
        );
    });
    Ok(())
}
