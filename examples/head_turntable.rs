//! Renders the default head, loaded by Bevy's own glTF loader from `assets/heads/default.glb`,
//! in a series of shots: turned to three angles, a close-up of the open mouth, posed by expression shapes (`jawOpen`,
//! `mouthFunnel`, `mouthSmileLeft`, `mouthClose`, `eyeBlinkLeft`), by two identity shapes, and
//! by its joints (the jaw and the eyes rotated), and writes one PNG per shot and a contact sheet.
//!
//! ```text
//! cargo run --example head_turntable -- [--out DIR] [--sheet FILE]
//! ```
//!
//! Defaults: `--out out/turntable`, `--sheet docs/img/head_contact_sheet.png`. It needs a
//! window (under Xvfb on a machine without a display); it exits when the sheet is written.

use std::path::PathBuf;

use bevy::mesh::morph::MorphWeights;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};

#[expect(dead_code, reason = "the shared helper has more than this example uses")]
mod common;

/// One shot: what is shown and from where.
struct Shot {
    /// File stem and caption.
    name: &'static str,
    /// Morph target weights by name.
    weights: &'static [(&'static str, f32)],
    /// Camera yaw about the head, radians (0: from the front, positive: from the head's left).
    yaw: f32,
    /// Jaw joint rotation about x, radians (positive opens).
    jaw: f32,
    /// Eye joint rotation about y, radians (positive: towards the head's left).
    eyes: f32,
    /// A close-up of the mouth instead of the whole head.
    close: bool,
}

const SHOTS: [Shot; 12] = [
    Shot { name: "neutral", weights: &[], yaw: 0.0, jaw: 0.0, eyes: 0.0, close: false },
    Shot { name: "neutral_three_quarter", weights: &[], yaw: 0.65, jaw: 0.0, eyes: 0.0, close: false },
    Shot { name: "neutral_profile", weights: &[], yaw: std::f32::consts::FRAC_PI_2, jaw: 0.0, eyes: 0.0, close: false },
    Shot { name: "jawOpen", weights: &[("jawOpen", 1.0)], yaw: 0.0, jaw: 0.0, eyes: 0.0, close: false },
    Shot { name: "jawOpen_mouth", weights: &[("jawOpen", 0.8)], yaw: 0.45, jaw: 0.0, eyes: 0.0, close: true },
    Shot { name: "mouthFunnel", weights: &[("mouthFunnel", 1.0)], yaw: 0.0, jaw: 0.0, eyes: 0.0, close: false },
    Shot { name: "mouthSmileLeft", weights: &[("mouthSmileLeft", 1.0)], yaw: 0.0, jaw: 0.0, eyes: 0.0, close: false },
    // ARKit's mouthClose closes the lips against an open jaw
    Shot { name: "mouthClose", weights: &[("jawOpen", 0.5), ("mouthClose", 0.5)], yaw: 0.0, jaw: 0.0, eyes: 0.0, close: false },
    Shot { name: "eyeBlinkLeft", weights: &[("eyeBlinkLeft", 1.0)], yaw: 0.0, jaw: 0.0, eyes: 0.0, close: false },
    Shot {
        name: "identity_older_man",
        weights: &[("macro-male-old", 1.0), ("head-fat-decr-incr", 0.6), ("nose-scale-horiz-decr-incr", 0.5)],
        yaw: 0.35,
        jaw: 0.0,
        eyes: 0.0,
        close: false,
    },
    Shot {
        name: "identity_young_woman",
        weights: &[("macro-female-young", 1.0), ("chin-width-decr-incr", -0.6), ("mouth-upperlip-volume-decr-incr", 0.6)],
        yaw: 0.35,
        jaw: 0.0,
        eyes: 0.0,
        close: false,
    },
    Shot { name: "jaw_and_eye_joints", weights: &[], yaw: 0.35, jaw: 0.25, eyes: 0.35, close: false },
];

#[derive(Resource)]
struct Args {
    out: PathBuf,
    sheet: PathBuf,
}

#[derive(Resource, Default)]
struct Run {
    shot: usize,
    frames: u32,
    rest: Option<[Quat; 3]>,
    target: Option<Vec3>,
}

fn main() {
    let mut cli = common::Args::from_env("head_turntable");
    let args =
        Args { out: cli.string("--out", "out/turntable").into(), sheet: cli.string("--sheet", "docs/img/head_contact_sheet.png").into() };
    cli.finish();
    std::fs::create_dir_all(&args.out).expect("creating the output folder");
    App::new()
        .add_plugins(DefaultPlugins.set(WindowPlugin {
            primary_window: Some(Window { title: "bevy_voca: head turntable".into(), resolution: (720u32, 720u32).into(), ..default() }),
            ..default()
        }))
        .insert_resource(args)
        .init_resource::<Run>()
        .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)))
        .add_systems(Startup, setup)
        .add_systems(Update, step)
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>) {
    commands.spawn(bevy::world_serialization::WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset("heads/default.glb"))));
    common::spawn_studio(&mut commands);
}

fn step(
    mut commands: Commands,
    args: Res<Args>,
    mut run: ResMut<Run>,
    mut weights: Query<(&mut MorphWeights, &Children)>,
    names: Query<(&Name, &mut Transform), Without<Camera3d>>,
    meshes: Query<&Mesh3d>,
    mesh_assets: Res<Assets<Mesh>>,
    mut camera: Query<&mut Transform, With<Camera3d>>,
    mut exit: MessageWriter<AppExit>,
) {
    let mut names = names;
    // wait for the scene: the head node with its morph weights and the joints
    let Ok((mut w, children)) = weights.single_mut() else { return };
    let Some(target_names) = children
        .iter()
        .filter_map(|c| meshes.get(c).ok())
        .find_map(|m| mesh_assets.get(&m.0).and_then(|m| m.morph_target_names().map(|n| n.to_vec())))
    else {
        return;
    };
    if run.rest.is_none() {
        let mut rest = [Quat::IDENTITY; 3];
        for (name, t) in &names {
            match name.as_str() {
                "jaw" => rest[0] = t.rotation,
                "eye_L" => rest[1] = t.rotation,
                "eye_R" => rest[2] = t.rotation,
                _ => {}
            }
        }
        run.rest = Some(rest);
        info!("head loaded: {} morph targets", target_names.len());
    }
    if run.target.is_none() {
        // frame the nose: the head's `neck` joint is the skull's pivot; the face is in front
        let neck = names.iter().find(|(n, _)| n.as_str() == "neck").map(|(_, t)| t.translation);
        let global = names.iter().find(|(n, _)| n.as_str() == "global").map(|(_, t)| t.translation);
        let (Some(neck), Some(global)) = (neck, global) else { return };
        run.target = Some(global + neck + Vec3::new(0.0, -0.02, 0.08));
    }
    let target = run.target.expect("set");
    let Some(shot) = SHOTS.get(run.shot) else {
        match contact_sheet(&args) {
            Ok(()) => {
                info!("wrote {}", args.sheet.display());
                exit.write(AppExit::Success);
            }
            Err(e) => {
                error!("contact sheet: {e}");
                exit.write(AppExit::error());
            }
        }
        return;
    };
    if run.frames == 0 {
        // pose the shot
        let all = w.weights_mut();
        all.iter_mut().for_each(|x| *x = 0.0);
        for (name, value) in shot.weights {
            match target_names.iter().position(|n| n == name) {
                Some(i) => all[i] = *value,
                None => {
                    error!("the head has no morph target `{name}`");
                    exit.write(AppExit::error());
                    return;
                }
            }
        }
        let rest = run.rest.expect("set");
        for (name, mut t) in &mut names {
            match name.as_str() {
                "jaw" => t.rotation = rest[0] * Quat::from_rotation_x(shot.jaw),
                "eye_L" => t.rotation = rest[1] * Quat::from_rotation_y(shot.eyes),
                "eye_R" => t.rotation = rest[2] * Quat::from_rotation_y(shot.eyes),
                _ => {}
            }
        }
        if let Ok(mut cam) = camera.single_mut() {
            let (look, dist) = if shot.close { (target + Vec3::new(0.0, -0.015, 0.05), 0.16) } else { (target, 0.40) };
            let eye = look + Quat::from_rotation_y(shot.yaw) * Vec3::new(0.0, 0.01, dist);
            *cam = Transform::from_translation(eye).looking_at(look, Vec3::Y);
        }
    }
    run.frames += 1;
    // the first shot waits for the renderer to compile its pipelines
    let settle = if run.shot == 0 { 200 } else { 20 };
    if run.frames == settle {
        let path = args.out.join(format!("{:02}_{}.png", run.shot, shot.name));
        let _ = std::fs::remove_file(&path);
        commands.spawn(Screenshot::primary_window()).observe(save_to_disk(path));
    }
    if run.frames > settle {
        let path = args.out.join(format!("{:02}_{}.png", run.shot, shot.name));
        // the screenshot is written asynchronously: move on once the file is complete
        if std::fs::read(&path).ok().is_some_and(|b| png_size(&b).is_some()) {
            run.shot += 1;
            run.frames = 0;
        } else if run.frames > settle + 600 {
            error!("no screenshot for shot {}", shot.name);
            exit.write(AppExit::error());
        }
    }
}

/// Width and height of a complete PNG (its header and its end chunk present).
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    if bytes.len() < 32 || !bytes.starts_with(b"\x89PNG\r\n\x1a\n") || !bytes.ends_with(&[0xae, 0x42, 0x60, 0x82]) {
        return None;
    }
    Some((u32::from_be_bytes(bytes[16..20].try_into().ok()?), u32::from_be_bytes(bytes[20..24].try_into().ok()?)))
}

/// Reads a PNG as 8-bit RGB.
fn read_rgb(path: &std::path::Path) -> Result<(usize, usize, Vec<u8>), String> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| format!("{}: {e}", path.display()))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("image too large")?];
    let info = reader.next_frame(&mut buf).map_err(|e| format!("{}: {e}", path.display()))?;
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    let rgb = buf[..w * h * channels].chunks_exact(channels).flat_map(|p| [p[0], p[1], p[2]]).collect();
    Ok((w, h, rgb))
}

/// The shots side by side, 4 to a row, each halved.
fn contact_sheet(args: &Args) -> Result<(), String> {
    let cols = 4;
    let rows = SHOTS.len().div_ceil(cols);
    let mut tiles = Vec::new();
    for (i, shot) in SHOTS.iter().enumerate() {
        tiles.push(read_rgb(&args.out.join(format!("{i:02}_{}.png", shot.name)))?);
    }
    let (tw, th) = (tiles[0].0 / 2, tiles[0].1 / 2);
    let (w, h) = (tw * cols, th * rows);
    let mut sheet = vec![40u8; w * h * 3];
    for (i, (sw, _, px)) in tiles.iter().enumerate() {
        let (ox, oy) = ((i % cols) * tw, (i / cols) * th);
        for y in 0..th {
            for x in 0..tw {
                for c in 0..3 {
                    let at = |dx: usize, dy: usize| px[((2 * y + dy) * sw + 2 * x + dx) * 3 + c] as u32;
                    let v = (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1) + 2) / 4;
                    sheet[((oy + y) * w + ox + x) * 3 + c] = v as u8;
                }
            }
        }
    }
    if let Some(dir) = args.sheet.parent() {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    }
    let file = std::fs::File::create(&args.sheet).map_err(|e| format!("{}: {e}", args.sheet.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().map_err(|e| e.to_string())?;
    wr.write_image_data(&sheet).map_err(|e| e.to_string())
}
