//! Renders `examples/talking_head` headless (Xvfb, Mesa's lavapipe Vulkan) with the shipped
//! head playing the baked clip of the demo line (`assets/voice/demo.glb`, `--baked`: no model is
//! loaded, so the test checks the plugin and not the model's training) at three moments of the line: a bilabial, an open vowel and the
//! pause between the sentences, and checks in the images that the mouth is open only at the
//! vowel and that no teeth show between the lips at the bilabial. Skips, saying why, where `xvfb-run` is not installed (`.ci/run` installs it).
//!
//! The same two moments of the line streamed through `examples/streaming_voice`, with the model.
//!
//! `VOCA_SCREENSHOT_DIR=docs/img cargo test --test screenshot` also keeps the PNGs there.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `(start, end, phone)` rows of a phone file.
fn phones(path: &Path) -> Vec<(f64, f64, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            Some((c.first()?.parse().ok()?, c.get(1)?.parse().ok()?, c.get(2)?.to_string()))
        })
        .collect()
}

/// Middle of the longest phone accepted by `keep`.
fn moment(p: &[(f64, f64, String)], keep: impl Fn(usize, &str) -> bool) -> f64 {
    let (s, e, _) =
        p.iter().enumerate().filter(|(i, r)| keep(*i, &r.2)).map(|(_, r)| r).max_by(|a, b| (a.1 - a.0).total_cmp(&(b.1 - b.0))).unwrap();
    0.5 * (s + e)
}

fn example_binary(name: &str) -> PathBuf {
    // target/<profile>/deps/screenshot-… → target/<profile>/examples/<name>
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().join("examples").join(format!("{name}{}", std::env::consts::EXE_SUFFIX))
}

/// Runs an example under Xvfb with `args`, which make it write `png`, and counts the mouth pixels.
fn shoot(bin: &Path, args: &[&str], png: &Path, what: &str) -> usize {
    shoot_counts(bin, args, png, what).0
}

/// [`shoot`], with the mouth pixels and the teeth pixels among them.
fn shoot_counts(bin: &Path, args: &[&str], png: &Path, what: &str) -> (usize, usize) {
    let run = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x720x24"])
        .arg(bin)
        .args(args)
        .args(["--screenshot", png.to_str().unwrap()])
        .env("BEVY_ASSET_ROOT", root())
        .output()
        .unwrap();
    assert!(
        run.status.success() && png.exists(),
        "{what}: the example failed: {}",
        String::from_utf8_lossy(&run.stderr).lines().rev().take(20).collect::<Vec<_>>().join("\n")
    );
    let (n, teeth) = mouth_pixels(png);
    println!("{what}: {n} mouth pixels, {teeth} of them teeth");
    if let Ok(dir) = std::env::var("VOCA_SCREENSHOT_DIR") {
        std::fs::copy(png, Path::new(&dir).join(png.file_name().unwrap())).unwrap();
    }
    (n, teeth)
}

/// Pixels in the mouth box that an open mouth shows: the teeth and the dark interior, and the
/// teeth alone (near-white: no skin or lip colour is). (Pink is not counted: the head's skin
/// texture colours the lips, which show when the mouth is shut.)
fn mouth_pixels(png_path: &Path) -> (usize, usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png_path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w, h) = (info.width as usize, info.height as usize);
    let channels = info.line_size / w;
    let (mut n, mut teeth) = (0, 0);
    for y in (h * 45 / 100)..(h * 62 / 100) {
        for x in (w * 36 / 100)..(w * 64 / 100) {
            let i = y * info.line_size + x * channels;
            let (r, g, b) = (buf[i] as i32, buf[i + 1] as i32, buf[i + 2] as i32);
            if b > r {
                continue; // the background
            }
            let luma = (299 * r + 587 * g + 114 * b) / 1000;
            let dark = luma < 90;
            let white = r > 190 && g > 190 && b > 185 && (r - b).abs() < 25;
            if dark || white {
                n += 1;
            }
            if white {
                teeth += 1;
            }
        }
    }
    (n, teeth)
}

#[test]
fn the_mouth_opens_on_the_vowel_and_closes_on_the_bilabial_and_in_the_pause() {
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        bevy_voca::voca::testing::missing("xvfb-run is not installed (apt-get install xvfb mesa-vulkan-drivers)");
        return;
    }
    let bin = example_binary("talking_head");
    assert!(bin.exists(), "{} not built (cargo test builds the examples)", bin.display());
    let p = phones(&root().join("assets/voice/demo.phones.tsv"));
    let last = p.len() - 1;
    let shots = [
        ("bilabial", moment(&p, |_, ph| matches!(ph, "p" | "b" | "m"))),
        ("open_vowel", moment(&p, |_, ph| ph == "aa")),
        ("silence", moment(&p, |i, ph| ph == "sil" && i != 0 && i != last)),
    ];
    let out = tempfile_dir();
    let mut counts = Vec::new();
    let mut teeth = Vec::new();
    for (name, at) in shots {
        let png = out.join(format!("talking_head_{name}.png"));
        let at = format!("{at:.3}");
        let (n, t) = shoot_counts(&bin, &["--baked", "voice/demo.glb", "--at", &at], &png, &format!("{name} at {at} s"));
        counts.push(n);
        teeth.push(t);
    }
    let (closed, open, pause) = (counts[0], counts[1], counts[2]);
    assert!(open > 2 * closed.max(1), "open vowel {open} vs bilabial {closed} mouth pixels");
    assert!(open > 2 * pause.max(1), "open vowel {open} vs pause {pause} mouth pixels");
    // a seal a player sees: no teeth between the lips at the bilabial (the model before its seal
    // layer left a slit of 120–160 teeth pixels there; the sealed lips show none), while the
    // open vowel shows them, so the count sees teeth where there are some
    assert!(teeth[0] <= MAX_SEALED_TEETH_PIXELS, "teeth show at the bilabial: {} pixels", teeth[0]);
    assert!(teeth[1] > 10 * MAX_SEALED_TEETH_PIXELS, "the open vowel shows its teeth: {} pixels", teeth[1]);
}

/// Teeth pixels the mouth box may show at a sealed bilabial.
const MAX_SEALED_TEETH_PIXELS: usize = 20;

fn tempfile_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("voca-screenshot-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The same line streamed (`examples/streaming_voice`: the model runs on 0.1 s pieces as they
/// arrive): the face shown is built from the stream's frames, and opens on the vowel only.
#[test]
fn a_streamed_line_opens_the_mouth_on_the_vowel_and_not_on_the_bilabial() {
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        bevy_voca::voca::testing::missing("xvfb-run is not installed (apt-get install xvfb mesa-vulkan-drivers)");
        return;
    }
    let bin = example_binary("streaming_voice");
    assert!(bin.exists(), "{} not built (cargo test builds the examples)", bin.display());
    let p = phones(&root().join("assets/voice/demo.phones.tsv"));
    let out = tempfile_dir();
    let mut counts = Vec::new();
    for (name, at) in [("bilabial", moment(&p, |_, ph| matches!(ph, "p" | "b" | "m"))), ("open_vowel", moment(&p, |_, ph| ph == "aa"))] {
        let png = out.join(format!("streaming_voice_{name}.png"));
        let at = format!("{at:.3}");
        counts.push(shoot(&bin, &["--at", &at], &png, &format!("streamed {name} at {at} s")));
    }
    assert!(counts[1] > 2 * counts[0].max(1), "open vowel {} vs bilabial {} mouth pixels", counts[1], counts[0]);
}

/// Typed text spoken by a real TTS engine (`examples/tts_voice`: eSpeak NG as a subprocess, its
/// audio streamed into a stream that plays its own sound, through the live model): it renders,
/// and logs its start-up delay.
#[test]
fn the_tts_example_speaks_a_line_through_espeak_ng() {
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        bevy_voca::voca::testing::missing("xvfb-run is not installed (apt-get install xvfb mesa-vulkan-drivers)");
        return;
    }
    if Command::new("espeak-ng").arg("--version").output().is_err() {
        bevy_voca::voca::testing::missing("espeak-ng is not installed (apt-get install espeak-ng)");
        return;
    }
    let bin = example_binary("tts_voice");
    assert!(bin.exists(), "{} not built (cargo test builds the examples)", bin.display());
    let png = tempfile_dir().join("tts_voice.png");
    let run = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x720x24"])
        .arg(&bin)
        .args(["--live", "--say", "Father, pass the paper map, please.", "--screenshot", png.to_str().unwrap()])
        .env("BEVY_ASSET_ROOT", root())
        .output()
        .unwrap();
    let log = format!("{}{}", String::from_utf8_lossy(&run.stdout), String::from_utf8_lossy(&run.stderr));
    assert!(run.status.success() && png.exists(), "tts_voice failed: {}", log.lines().rev().take(20).collect::<Vec<_>>().join("\n"));
    let line = log.lines().find(|l| l.contains("start-up")).unwrap_or_else(|| panic!("no start-up logged: {log}"));
    println!("{line}");
    assert!(line.contains("eSpeak NG's first audio after"), "{line}");
}

/// A 2D portrait (`examples/visual_novel`: a sprite mouth, one atlas frame per Rhubarb shape,
/// picked by `SpriteMouth` through the built-in model) shows its open frame on the vowel and a
/// closed one on the bilabial.
#[test]
fn a_sprite_mouth_opens_on_the_vowel_and_closes_on_the_bilabial() {
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        bevy_voca::voca::testing::missing("xvfb-run is not installed (apt-get install xvfb mesa-vulkan-drivers)");
        return;
    }
    let bin = example_binary("visual_novel");
    assert!(bin.exists(), "{} not built (cargo test --all-features builds the examples)", bin.display());
    let p = phones(&root().join("assets/voice/demo.phones.tsv"));
    let out = tempfile_dir();
    let mut counts = Vec::new();
    for (name, at) in [("bilabial", moment(&p, |_, ph| matches!(ph, "p" | "b" | "m"))), ("open_vowel", moment(&p, |_, ph| ph == "aa"))] {
        let png = out.join(format!("visual_novel_{name}.png"));
        let at = format!("{at:.3}");
        counts.push(shoot(&bin, &["--at", &at], &png, &format!("sprite mouth, {name} at {at} s")));
    }
    assert!(counts[1] > 2 * counts[0].max(1), "open vowel {} vs bilabial {} mouth pixels", counts[1], counts[0]);
}
