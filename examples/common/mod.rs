//! What the examples share: reading their command-line arguments, and taking one screenshot
//! once the scene is ready (as the screenshot test runs them, under Xvfb).
//!
//! ```ignore
//! mod common;
//! let mut args = common::Args::from_env("talking_head");
//! let at: f32 = args.parse("--at", 0.0);
//! let shot = args.value("--screenshot");
//! args.finish(); // warns about arguments no one asked for
//! app.add_plugins(common::ScreenshotPlugin::new(shot, 240));
//! // …and, in a system of the example, once what is to be shown is in place:
//! ready.0 = true; // (ResMut<common::SceneReady>)
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::str::FromStr;

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};

/// An example's arguments: `--name value` pairs and bare `--flag`s.
pub struct Args {
    example: &'static str,
    given: BTreeMap<String, Option<String>>,
    asked: BTreeSet<String>,
}

impl Args {
    /// The arguments this process was started with.
    pub fn from_env(example: &'static str) -> Self {
        let mut given = BTreeMap::new();
        let mut it = std::env::args().skip(1).peekable();
        while let Some(k) = it.next() {
            let v = it.next_if(|v| !v.starts_with("--"));
            given.insert(k, v);
        }
        Args { example, given, asked: BTreeSet::new() }
    }

    /// Whether `--name` was given (with or without a value).
    pub fn flag(&mut self, name: &str) -> bool {
        self.asked.insert(name.into());
        self.given.contains_key(name)
    }

    /// The value after `--name`, if one was given.
    pub fn value(&mut self, name: &str) -> Option<String> {
        self.asked.insert(name.into());
        self.given.get(name).cloned().flatten()
    }

    /// The value after `--name`, or `default`.
    pub fn string(&mut self, name: &str, default: &str) -> String {
        self.value(name).unwrap_or_else(|| default.into())
    }

    /// `--name` read as a `T`, or `default` (with a warning when the value does not parse).
    #[allow(dead_code)] // (not every example takes a number)
    pub fn parse<T: FromStr>(&mut self, name: &str, default: T) -> T {
        match self.value(name) {
            Some(v) => v.parse().unwrap_or_else(|_| {
                eprintln!("{}: `{name} {v}` does not parse; using the default", self.example);
                default
            }),
            None => default,
        }
    }

    /// Warns about the arguments no one asked for.
    pub fn finish(self) {
        for k in self.given.keys().filter(|k| !self.asked.contains(*k)) {
            eprintln!("{}: unknown argument {k}", self.example);
        }
    }
}

/// Set by an example once what its screenshot is to show is in place.
#[derive(Resource, Default)]
pub struct SceneReady(pub bool);

/// A failure that ends a screenshot run with an error (set by the example).
#[derive(Resource, Default)]
pub struct SceneFailed(pub Option<String>);

/// Takes one screenshot to `path` once [`SceneReady`] has held and the renderer has every
/// pipeline it asked for (the software renderer compiles them for a while, in the background),
/// waits for it to be written, and exits; exits with an error if the scene is not ready after
/// 6000 frames or [`SceneFailed`] is set. Without a path it only inserts the resources.
pub struct ScreenshotPlugin {
    path: Option<String>,
    frames: u32,
}

impl ScreenshotPlugin {
    /// A screenshot to `path` (if any) once the scene has been ready for [`SETTLE_FRAMES`] frames
    /// with no pipeline still compiling, and at the latest `frames` frames after it is ready.
    pub fn new(path: Option<String>, frames: u32) -> Self {
        ScreenshotPlugin { path, frames }
    }
}

/// Frames a ready scene is drawn, every pipeline compiled, before its screenshot is taken (the
/// face's blends settle, and a pipeline a newly drawn mesh asks for is seen as waiting).
pub const SETTLE_FRAMES: u32 = 12;

#[derive(Resource)]
struct Shot {
    path: String,
    frames: u32,
    ready_for: u32,
    /// Frames in a row the renderer had no pipeline waiting.
    compiled_for: u32,
    waited: u32,
    taken: bool,
}

/// Pipelines the render world is still compiling, as its last frame saw them.
#[derive(Resource, Clone, Default)]
struct WaitingPipelines(std::sync::Arc<std::sync::atomic::AtomicUsize>);

/// Set once the screenshot is written.
#[derive(Resource, Default)]
struct Captured(bool);

impl Plugin for ScreenshotPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SceneReady>().init_resource::<SceneFailed>();
        if let Some(path) = &self.path {
            let waiting = WaitingPipelines::default();
            waiting.0.store(usize::MAX, std::sync::atomic::Ordering::Relaxed);
            if let Some(render) = app.get_sub_app_mut(bevy::render::RenderApp) {
                render
                    .insert_resource(waiting.clone())
                    .add_systems(bevy::render::Render, count_waiting_pipelines.in_set(bevy::render::RenderSystems::Cleanup));
            }
            app.insert_resource(waiting)
                .init_resource::<Captured>()
                .insert_resource(Shot { path: path.clone(), frames: self.frames, ready_for: 0, compiled_for: 0, waited: 0, taken: false })
                .add_systems(Last, take_screenshot);
        }
    }
}

fn count_waiting_pipelines(cache: Res<bevy::render::render_resource::PipelineCache>, waiting: Res<WaitingPipelines>) {
    waiting.0.store(cache.waiting_pipelines().count(), std::sync::atomic::Ordering::Relaxed);
}

fn take_screenshot(
    mut commands: Commands,
    mut shot: ResMut<Shot>,
    ready: Res<SceneReady>,
    failed: Res<SceneFailed>,
    waiting: Res<WaitingPipelines>,
    captured: Res<Captured>,
    mut exit: MessageWriter<AppExit>,
) {
    if let Some(why) = &failed.0 {
        error!("no screenshot: {why}");
        exit.write(AppExit::error());
        return;
    }
    if captured.0 {
        exit.write(AppExit::Success);
        return;
    }
    shot.waited += 1;
    if !ready.0 {
        if shot.waited > 6000 {
            error!("the scene was not ready after {} frames; no screenshot", shot.waited);
            exit.write(AppExit::error());
        }
        return;
    }
    shot.ready_for += 1;
    let none_waiting = waiting.0.load(std::sync::atomic::Ordering::Relaxed) == 0;
    shot.compiled_for = if none_waiting { shot.compiled_for + 1 } else { 0 };
    let settled = shot.ready_for >= SETTLE_FRAMES && shot.compiled_for >= SETTLE_FRAMES;
    if !shot.taken && (settled || shot.ready_for >= shot.frames) {
        shot.taken = true;
        info!("screenshot {} frames after the scene was ready ({} frames in all)", shot.ready_for, shot.waited);
        let mut save = save_to_disk(shot.path.clone());
        commands.spawn(Screenshot::primary_window()).observe(
            move |c: On<bevy::render::view::screenshot::ScreenshotCaptured>, mut done: ResMut<Captured>| {
                save(c);
                done.0 = true;
            },
        );
    }
    // the capture is read back a few frames later (frames are slow in software)
    if shot.taken && shot.ready_for >= shot.frames.max(SETTLE_FRAMES) + 600 {
        error!("the screenshot was not written");
        exit.write(AppExit::error());
    }
}

/// Frames the face once the character's meshes are placed: from the front and a little to its
/// left, at the height of the mouth, from the bounds of its meshes (any character, no landmarks).
#[allow(dead_code)] // (not every example frames a character)
pub fn frame_character(
    meshes: Query<(&bevy::camera::primitives::Aabb, &GlobalTransform), With<Mesh3d>>,
    mut camera: Query<&mut Transform, With<Camera3d>>,
    mut done: Local<bool>,
) {
    if *done || meshes.is_empty() {
        return;
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for (aabb, at) in &meshes {
        for corner in [aabb.min(), aabb.max()] {
            let p = at.transform_point(corner.into());
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    let size = hi - lo;
    if size.y <= 0.0 {
        return;
    }
    // the mouth: a little below the middle of a head-and-neck, just behind its front
    let target = Vec3::new((lo.x + hi.x) / 2.0, lo.y + 0.375 * size.y, hi.z - 0.25 * size.z);
    let from = target + Quat::from_rotation_y(0.3) * Vec3::new(0.0, 0.01, 1.6 * size.y);
    if let Ok(mut cam) = camera.single_mut() {
        *cam = Transform::from_translation(from).looking_at(target, Vec3::Y);
    }
    *done = true;
}

/// A camera in front of a head at the default head's height (reframed by [`frame_character`]
/// where a system does), a key light, a fill light and ambient light.
#[allow(dead_code)] // (not every example shows a 3D head)
pub fn spawn_studio(commands: &mut Commands) {
    studio(commands, 0.68, Vec3::new(0.0, 0.7, 0.6), 1.3, 0.8);
}

/// The same studio for a talking head in the plugin's placement (its mouth about 1.6 m up;
/// reframed by [`frame_face`]).
#[allow(dead_code)] // (not every example shows a talking head)
pub fn spawn_face_studio(commands: &mut Commands) {
    studio(commands, 1.6, Vec3::new(0.0, 1.6, 1.0), 2.2, 1.7);
}

/// A camera at `camera` and a key light at height `key_y`, both looking at the point `look_y` up
/// the axis, a fill light at height `fill_y` and ambient light.
fn studio(commands: &mut Commands, look_y: f32, camera: Vec3, key_y: f32, fill_y: f32) {
    let look = Vec3::new(0.0, look_y, 0.0);
    commands.spawn((Camera3d::default(), Transform::from_translation(camera).looking_at(look, Vec3::Y)));
    commands.spawn((
        DirectionalLight { illuminance: 9000.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(0.6, key_y, 1.5).looking_at(look, Vec3::Y),
    ));
    commands.spawn((
        PointLight { intensity: 60_000.0, range: 5.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(-0.8, fill_y, 0.8),
    ));
    commands.insert_resource(GlobalAmbientLight { brightness: 250.0, ..default() });
}

/// Frames a talking head's face once its head has loaded: the camera 0.42 m in front of the
/// mouth, looking at it, and the head (of the entities marked `M`) looking back at the camera.
#[allow(dead_code)] // (not every example shows a talking head's face)
pub fn frame_face<M: Component>(
    heads: Query<&bevy_voca::TalkingHead, With<M>>,
    head_assets: Res<Assets<bevy_voca::HeadAsset>>,
    mut camera: Query<&mut Transform, With<Camera3d>>,
    mut pose: Query<&mut bevy_voca::HeadPose, With<M>>,
    mut done: Local<bool>,
) {
    if *done {
        return;
    }
    let Ok(th) = heads.single() else { return };
    let Some(head) = head_assets.get(&th.head) else { return };
    let Ok(i) = head.0.landmark("nose_tip") else { return };
    let nose = Vec3::new(head.0.template[[i, 0]], head.0.template[[i, 1]], head.0.template[[i, 2]]);
    let target = nose - Vec3::new(0.0, 0.02, 0.06);
    if let Ok(mut cam) = camera.single_mut() {
        *cam = Transform::from_translation(target + Vec3::new(0.0, 0.01, 0.42)).looking_at(target, Vec3::Y);
    }
    if let Ok(mut p) = pose.single_mut() {
        p.gaze = Some(target + Vec3::new(0.0, 0.0, 0.42));
    }
    *done = true;
}
