//! A 2D dialogue portrait, as in a visual novel: a face drawn by this example's own code and a
//! mouth sprite sheet of Rhubarb's nine shapes (A–F, G, H, X), also drawn here. A
//! [`SpriteMouth`] on the mouth sprite picks the sheet's frame from the voice line each frame,
//! through the built-in model.
//!
//! ```sh
//! cargo run --release --example visual_novel --features sprite
//! # a still of the portrait at 0.6 s into the line:
//! cargo run --release --example visual_novel --features sprite -- --at 0.6 --screenshot portrait.png
//! ```

use bevy::asset::RenderAssetUsages;
use bevy::image::{TextureAtlas, TextureAtlasLayout};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy_kira_audio::AudioSource;
use bevy_kira_audio::prelude::*;
use bevy_voca::prelude::*;
use bevy_voca::voca::visemes::MouthShape;

#[allow(dead_code)]
mod common;

#[derive(Resource, Clone, Debug)]
struct Args {
    line: String,
    screenshot: Option<String>,
    at: f32,
}

fn main() {
    let mut a = common::Args::from_env("visual_novel");
    let args =
        Args { line: a.string("--line", bevy_voca::embedded::DEMO_LINE), screenshot: a.value("--screenshot"), at: a.parse("--at", 0.0) };
    a.finish();
    App::new()
        .add_plugins((
            DefaultPlugins.set(WindowPlugin {
                primary_window: Some(Window { title: "bevy_voca: visual novel".into(), resolution: (720u32, 720u32).into(), ..default() }),
                ..default()
            }),
            AudioPlugin,
            VocaPlugin::default(),
            common::ScreenshotPlugin::new(args.screenshot.clone(), 60),
        ))
        .insert_resource(args)
        .insert_resource(ClearColor(Color::srgb(0.93, 0.89, 0.82)))
        .add_systems(Startup, setup)
        .add_systems(Update, screenshot_when_ready)
        .add_observer(|e: On<SpeechFailed>| warn!("speech failed: {}", e.error))
        .run();
}

/// Mouth frame size, pixels.
const MW: u32 = 160;
const MH: u32 = 96;

type Rgba = [u8; 4];

/// An RGBA canvas with anti-aliased ellipses.
struct Canvas {
    w: u32,
    h: u32,
    px: Vec<u8>,
}

impl Canvas {
    fn new(w: u32, h: u32, fill: Rgba) -> Self {
        Canvas { w, h, px: fill.iter().copied().cycle().take((w * h * 4) as usize).collect() }
    }

    /// Blends `c` over the ellipse centred at (cx, cy) with radii (rx, ry), clipped to
    /// `clip(x, y)`.
    fn ellipse_clip(&mut self, cx: f32, cy: f32, rx: f32, ry: f32, c: Rgba, clip: impl Fn(f32, f32) -> bool) {
        if rx <= 0.0 || ry <= 0.0 {
            return;
        }
        let (x0, x1) = ((cx - rx - 2.0).max(0.0) as u32, ((cx + rx + 2.0) as u32).min(self.w));
        let (y0, y1) = ((cy - ry - 2.0).max(0.0) as u32, ((cy + ry + 2.0) as u32).min(self.h));
        for y in y0..y1 {
            for x in x0..x1 {
                let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
                if !clip(fx, fy) {
                    continue;
                }
                let d = (((fx - cx) / rx).powi(2) + ((fy - cy) / ry).powi(2)).sqrt();
                // about one pixel of soft edge
                let cover = ((1.0 - d) * rx.min(ry) + 0.5).clamp(0.0, 1.0) * c[3] as f32 / 255.0;
                if cover <= 0.0 {
                    continue;
                }
                let i = ((y * self.w + x) * 4) as usize;
                for (dst, src) in self.px[i..i + 3].iter_mut().zip(&c[..3]) {
                    *dst = (*dst as f32 * (1.0 - cover) + *src as f32 * cover).round() as u8;
                }
                self.px[i + 3] = (self.px[i + 3] as f32 + (255.0 - self.px[i + 3] as f32) * cover).round() as u8;
            }
        }
    }

    fn ellipse(&mut self, cx: f32, cy: f32, rx: f32, ry: f32, c: Rgba) {
        self.ellipse_clip(cx, cy, rx, ry, c, |_, _| true);
    }

    fn image(self) -> Image {
        Image::new(
            Extent3d { width: self.w, height: self.h, depth_or_array_layers: 1 },
            TextureDimension::D2,
            self.px,
            TextureFormat::Rgba8UnormSrgb,
            RenderAssetUsages::default(),
        )
    }
}

const SKIN: Rgba = [236, 196, 168, 255];
const LIP: Rgba = [196, 104, 102, 255];
const DARK: Rgba = [70, 24, 32, 255];
const TEETH: Rgba = [250, 248, 240, 255];
const TONGUE: Rgba = [214, 108, 120, 255];

/// The mouth sheet: Rhubarb's nine shapes side by side, in [`MouthShape::ALL`] order.
fn mouth_sheet() -> Image {
    let mut c = Canvas::new(MW * 9, MH, [0, 0, 0, 0]);
    for (k, shape) in MouthShape::ALL.into_iter().enumerate() {
        let cx = k as f32 * MW as f32 + MW as f32 / 2.0;
        let cy = MH as f32 / 2.0;
        // opening half-width and half-height, lip thickness, teeth, tongue
        let (w, h, lip, teeth, tongue) = match shape {
            MouthShape::A => (46.0, 0.0, 9.0, false, false),
            MouthShape::B => (44.0, 6.0, 8.0, true, false),
            MouthShape::C => (44.0, 15.0, 7.0, true, false),
            MouthShape::D => (48.0, 26.0, 6.0, true, true),
            MouthShape::E => (30.0, 17.0, 9.0, false, false),
            MouthShape::F => (16.0, 12.0, 12.0, false, false),
            MouthShape::G => (42.0, 6.0, 8.0, true, false),
            MouthShape::H => (42.0, 16.0, 7.0, true, true),
            MouthShape::X => (40.0, 0.0, 8.0, false, false),
        };
        c.ellipse(cx, cy, w + lip, h + lip, LIP);
        if h > 0.0 {
            c.ellipse(cx, cy, w, h, DARK);
            let inside = move |x: f32, y: f32| ((x - cx) / w).powi(2) + ((y - cy) / h).powi(2) <= 1.0;
            if teeth {
                // the upper teeth: a band along the top of the opening
                c.ellipse_clip(cx, cy - h, w * 0.8, 7.0, TEETH, inside);
            }
            if tongue {
                c.ellipse_clip(cx, cy + h * 0.7, w * 0.55, h * 0.55, TONGUE, inside);
            }
            if shape == MouthShape::G {
                // the lower lip tucked under the upper teeth
                c.ellipse(cx, cy + 3.0, w * 0.85, 5.0, LIP);
                c.ellipse(cx, cy - 2.0, w * 0.7, 3.5, TEETH);
            }
        } else {
            // closed lips: the line between them
            let line_w = if shape == MouthShape::A { w + 2.0 } else { w - 4.0 };
            c.ellipse(cx, cy, line_w, 1.6, DARK);
        }
    }
    c.image()
}

/// The portrait without its mouth.
fn portrait() -> Image {
    let (w, h) = (440u32, 560u32);
    let mut c = Canvas::new(w, h, [0, 0, 0, 0]);
    let cx = w as f32 / 2.0;
    c.ellipse(cx, 300.0, 150.0, 150.0, [92, 58, 40, 255]); // hair behind
    c.ellipse(cx, 540.0, 190.0, 110.0, [64, 90, 140, 255]); // shoulders
    c.ellipse(cx, 470.0, 48.0, 60.0, SKIN); // neck
    c.ellipse(cx, 290.0, 132.0, 170.0, SKIN); // face
    c.ellipse(cx, 168.0, 140.0, 78.0, [92, 58, 40, 255]); // fringe
    for side in [-1.0f32, 1.0] {
        let ex = cx + side * 52.0;
        c.ellipse(ex, 262.0, 28.0, 16.0, [255, 255, 255, 255]);
        c.ellipse(ex, 263.0, 13.0, 13.0, [70, 110, 60, 255]);
        c.ellipse(ex, 263.0, 6.0, 6.0, [20, 20, 20, 255]);
        c.ellipse(ex + 4.0, 258.0, 3.0, 3.0, [255, 255, 255, 255]);
        c.ellipse(ex, 230.0, 34.0, 6.0, [80, 50, 36, 255]); // brow
        c.ellipse(cx + side * 84.0, 340.0, 22.0, 12.0, [240, 170, 160, 140]); // cheek
    }
    c.ellipse(cx, 318.0, 12.0, 8.0, [214, 166, 140, 255]); // nose
    c.image()
}

#[derive(Component)]
struct Mouth;

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    audio: Res<Audio>,
    args: Res<Args>,
    mut images: ResMut<Assets<Image>>,
    mut layouts: ResMut<Assets<TextureAtlasLayout>>,
) {
    commands.spawn(Camera2d);
    // the dialogue box
    commands
        .spawn((Sprite::from_color(Color::srgba(0.1, 0.1, 0.16, 0.85), Vec2::new(660.0, 110.0)), Transform::from_xyz(0.0, -290.0, 0.0)));
    commands.spawn((Sprite::from_image(images.add(portrait())), Transform::from_xyz(0.0, 60.0, 1.0)));
    let sheet = images.add(mouth_sheet());
    let layout = layouts.add(TextureAtlasLayout::from_grid(UVec2::new(MW, MH), 9, 1, None, None));
    let line: Handle<AudioSource> = assets.load(args.line.clone());
    let instance = if args.screenshot.is_none() { Some(audio.play(line.clone()).handle()) } else { None };
    let playing = args.screenshot.is_none();
    commands.spawn((
        Mouth,
        Sprite::from_atlas_image(sheet, TextureAtlas { layout, index: 8 }),
        // the mouth sits on the portrait's face (its centre at y = 60, the mouth 95 px below)
        Transform::from_xyz(0.0, 60.0 - 95.0, 2.0).with_scale(Vec3::splat(0.62)),
        SpriteMouth::builtin(&assets),
        VoiceLine { audio: line.into(), instance: instance.map(Into::into) },
        SpeechClock { time: args.at, running: playing },
    ));
}

fn screenshot_when_ready(
    args: Res<Args>,
    mut mouth: Query<(Option<&LineState>, &mut SpeechClock, &MouthState), With<Mouth>>,
    mut ready: ResMut<common::SceneReady>,
    mut failed: ResMut<common::SceneFailed>,
    mut said: Local<Option<MouthShape>>,
) {
    let Ok((state, mut clock, mouth)) = mouth.single_mut() else { return };
    if args.screenshot.is_some() {
        clock.time = args.at;
    }
    if let Some(e) = state.and_then(LineState::error) {
        failed.0 = Some(format!("the line failed: {e}"));
    }
    if *said != Some(mouth.shape) && state.is_some_and(LineState::is_ready) && args.screenshot.is_some() {
        info!("mouth shape {:?} at {:.2} s", mouth.shape, clock.time);
        *said = Some(mouth.shape);
    }
    ready.0 = state.is_some_and(LineState::is_ready);
}
