//! The `voca` command end to end: single and batch bakes, failures, `info`.

use std::path::{Path, PathBuf};
use std::process::Command;

use voca::features::LogMel;
use voca::head::synthetic::{TOY_EXPRESSIONS, toy_head};
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, VocaWeights};

const REAL_SPEECH: &str = "/usr/share/pocketsphinx/test/data/librivox/sense_and_sensibility_01_austen_64kb-0890.wav";

struct Fixture {
    dir: tempfile::TempDir,
    model: PathBuf,
    head: PathBuf,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let head = toy_head();
    let head_path = dir.path().join("toy.vhead");
    head.save(&head_path).unwrap();
    let meta = ModelMeta {
        encoder: LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: head.vertex_count(),
        styles: (0..8).map(|i| format!("style{i}")).collect(),
        arkit_names: TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(),
        has_jaw: false,
        head: "toy".into(),
        description: "untrained test network".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    let model = dir.path().join("test.onnx");
    std::fs::write(&model, VocaWeights::random(meta, 3).to_onnx(Precision::F16).unwrap()).unwrap();
    Fixture { dir, model, head: head_path }
}

fn write_wav(path: &Path, secs: f32, rate: u32, channels: u16) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let spec = hound::WavSpec { channels, sample_rate: rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for i in 0..(secs * rate as f32) as usize {
        let t = i as f32 / rate as f32;
        let v = (0.3 * (std::f32::consts::TAU * 180.0 * t).sin() * (std::f32::consts::TAU * 3.0 * t).sin().abs() * 32767.0) as i16;
        for _ in 0..channels {
            w.write_sample(v).unwrap();
        }
    }
    w.finalize().unwrap();
}

fn voca(f: &Fixture, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_voca"))
        .args(args)
        .args(["--model", f.model.to_str().unwrap(), "--head", f.head.to_str().unwrap()])
        .output()
        .unwrap()
}

fn npy_shape(path: &Path) -> Vec<usize> {
    let raw = voca::npy::decode(&std::fs::read(path).unwrap()).unwrap();
    assert_eq!(raw.dtype, voca::npy::Dtype::F32);
    assert!(raw.to_f32().iter().all(|x| x.is_finite()));
    raw.shape
}

#[test]
fn bakes_one_line_to_npy_and_json() {
    let f = fixture();
    let wav = f.dir.path().join("line.wav");
    write_wav(&wav, 1.5, 44100, 2);
    let out = f.dir.path().join("line.npy");
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--style", "3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(npy_shape(&out), vec![90, toy_head().vertex_count(), 3]);

    let json = f.dir.path().join("line.json");
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", json.to_str().unwrap(), "--style-mix", "1,1,0,0,0,0,0,2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["frames"], 90);
    let frame = &v["data"][10];
    assert!((frame["time"].as_f64().unwrap() - 10.0 / 60.0).abs() < 1e-6);
    assert_eq!(frame["codes"].as_array().unwrap().len(), 8);
    assert_eq!(frame["codes"][0].as_array().unwrap().len(), 50);
    assert_eq!(frame["code"].as_array().unwrap().len(), 50);
    assert!(frame["expressions"]["jawOpen"].is_number());
    assert_eq!(v["style_weights"][7], 0.5);
    // the mixed code is the convex combination of the style codes
    let c = |k: usize, d: usize| frame["codes"][k][d].as_f64().unwrap();
    let mixed = 0.25 * c(0, 0) + 0.25 * c(1, 0) + 0.5 * c(7, 0);
    assert!((frame["code"][0].as_f64().unwrap() - mixed).abs() < 1e-4);
}

/// The JSON chunk of a `.glb`.
fn glb_json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, bytes.len());
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    assert_eq!(&bytes[16..20], b"JSON");
    serde_json::from_slice(&bytes[20..20 + len]).unwrap()
}

#[test]
fn bakes_to_glb_with_code_or_arkit_targets() {
    let f = fixture();
    let wav = f.dir.path().join("line.wav");
    write_wav(&wav, 1.0, 16000, 1);
    let out = f.dir.path().join("line.glb");
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--style", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = glb_json(&out);
    let names = v["meshes"][0]["extras"]["targetNames"].as_array().unwrap();
    assert_eq!(names.len(), 50);
    assert_eq!(names[0], "voca_code_00");
    assert_eq!(v["meshes"][0]["primitives"].as_array().unwrap().len(), toy_head().parts.len());
    assert_eq!(v["animations"][0]["name"], "speech");
    let input = v["animations"][0]["samplers"][0]["input"].as_u64().unwrap() as usize;
    assert_eq!(v["accessors"][input]["count"], 60);
    // each primitive holds its part's vertices, listed in head order in its extras
    assert_eq!(v["meshes"][0]["extras"]["vertexCount"], toy_head().vertex_count());
    let mut covered = 0;
    for prim in v["meshes"][0]["primitives"].as_array().unwrap() {
        let position = prim["attributes"]["POSITION"].as_u64().unwrap() as usize;
        let verts = prim["extras"]["vertices"].as_array().unwrap();
        assert_eq!(v["accessors"][position]["count"], verts.len());
        covered += verts.len();
    }
    assert_eq!(covered, toy_head().vertex_count());
    assert_eq!(v["skins"][0]["joints"].as_array().unwrap().len(), 5);

    // a batch in glb with ARKit targets
    let src = f.dir.path().join("lines");
    write_wav(&src.join("a.wav"), 0.5, 16000, 1);
    write_wav(&src.join("b/c.wav"), 0.25, 16000, 1);
    let baked = f.dir.path().join("baked");
    let o = voca(&f, &["bake", src.to_str().unwrap(), "-o", baked.to_str().unwrap(), "--format", "glb", "--targets", "arkit"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = glb_json(&baked.join("b/c.glb"));
    assert_eq!(v["meshes"][0]["extras"]["targetNames"], serde_json::json!(TOY_EXPRESSIONS));
    assert_eq!(v["asset"]["extras"]["voca"]["targets"], "arkit");
    assert!(baked.join("a.glb").exists());

    // --targets only means something for .glb, .vcurve and .npy
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", f.dir.path().join("x.json").to_str().unwrap(), "--targets", "arkit"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--targets applies to .glb"));
}

#[test]
fn bakes_to_curve_files_of_one_or_all_styles_or_arkit_weights() {
    let f = fixture();
    let wav = f.dir.path().join("line.wav");
    write_wav(&wav, 1.0, 16000, 1);
    let glb = f.dir.path().join("line.glb");
    assert!(voca(&f, &["bake", wav.to_str().unwrap(), "-o", glb.to_str().unwrap(), "--style", "2"]).status.success());
    let mut sizes = Vec::new();
    for (name, extra) in [("one.vcurve", &[][..]), ("all.vcurve", &["--all-styles"][..]), ("arkit.vcurve", &["--targets", "arkit"][..])] {
        let out = f.dir.path().join(name);
        let mut args = vec!["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--style", "2"];
        args.extend_from_slice(extra);
        let o = voca(&f, &args);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let c = voca::curves::read_curves(&std::fs::read(&out).unwrap(), name).unwrap();
        assert_eq!(c.frames(), 60, "{name}");
        assert_eq!(c.styles.is_some(), name == "all.vcurve");
        assert_eq!(
            c.accents.len(),
            voca::prosody::analyse(&voca::audio::AudioClip::load(&wav, &Default::default()).unwrap(), &Default::default()).accents.len(),
            "{name}"
        );
        sizes.push(std::fs::metadata(&out).unwrap().len());
    }
    // the one-style code curve holds the .glb bake's weights, to f16 precision
    let g = voca::baked::BakedClip::from_glb(&std::fs::read(&glb).unwrap(), "line.glb").unwrap();
    let c = voca::curves::read_curves(&std::fs::read(f.dir.path().join("one.vcurve")).unwrap(), "one").unwrap();
    let worst = g.weights.iter().zip(c.weights.iter()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(worst < 1e-2 * g.weights.iter().fold(1f32, |m, x| m.max(x.abs())), "{worst}");
    let glb_size = std::fs::metadata(&glb).unwrap().len();
    assert!(sizes[0] * 10 < glb_size, "a curve file ({} B) is far smaller than the .glb ({glb_size} B)", sizes[0]);
    // --all-styles is for code curves
    let o = voca(
        &f,
        &["bake", wav.to_str().unwrap(), "-o", f.dir.path().join("x.vcurve").to_str().unwrap(), "--all-styles", "--targets", "arkit"],
    );
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--all-styles applies to code curves"));
}

#[test]
fn batch_bake_lists_failures_and_writes_the_rest() {
    let f = fixture();
    let src = f.dir.path().join("lines");
    write_wav(&src.join("a.wav"), 0.8, 16000, 1);
    write_wav(&src.join("act2/b.wav"), 1.2, 48000, 1);
    write_wav(&src.join("c.wav"), 0.5, 22050, 2);
    std::fs::write(src.join("broken.wav"), b"RIFF\x10\x00\x00\x00WAVEfmt this is not audio").unwrap();
    std::fs::write(src.join("notes.txt"), b"not picked up").unwrap();
    let out = f.dir.path().join("baked");
    let o = voca(&f, &["bake", src.to_str().unwrap(), "-o", out.to_str().unwrap(), "--jobs", "2"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success(), "a failed line must make the exit code non-zero");
    assert!(stderr.contains("1 failed") && stderr.contains("broken.wav"), "{stderr}");
    assert!(stdout.contains("baked 3 of 4"), "{stdout}");
    assert_eq!(npy_shape(&out.join("a.npy"))[0], 48);
    assert_eq!(npy_shape(&out.join("act2/b.npy"))[0], 72);
    assert_eq!(npy_shape(&out.join("c.npy"))[0], 30);
    assert!(!out.join("broken.npy").exists());
}

#[test]
fn bakes_are_reproducible() {
    let f = fixture();
    let wav = f.dir.path().join("r.wav");
    write_wav(&wav, 0.7, 16000, 1);
    let (a, b) = (f.dir.path().join("a.npy"), f.dir.path().join("b.npy"));
    for out in [&a, &b] {
        assert!(voca(&f, &["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap()]).status.success());
    }
    assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
}

#[test]
fn real_speech_recording_bakes() {
    if !Path::new(REAL_SPEECH).exists() {
        voca::testing::missing(format!("{REAL_SPEECH} is not installed (Debian package pocketsphinx-testdata)"));
        return;
    }
    let f = fixture();
    let out = f.dir.path().join("real.npy");
    let o = voca(&f, &["bake", REAL_SPEECH, "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let clip = voca::audio::AudioClip::load(REAL_SPEECH, &Default::default()).unwrap();
    assert_eq!(npy_shape(&out)[0], (60.0 * clip.duration()).round() as usize);
}

#[test]
fn clear_errors_for_bad_setups() {
    let f = fixture();
    let wav = f.dir.path().join("x.wav");
    write_wav(&wav, 0.3, 16000, 1);
    let out = f.dir.path().join("x.npy");
    // a model for another topology
    let other = f.dir.path().join("other.vhead");
    voca::head::synthetic::generate(10, 12).save(&other).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_voca"))
        .args([
            "bake",
            wav.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--model",
            f.model.to_str().unwrap(),
            "--head",
            other.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("vertices"), "{e}");
    // a missing model
    let o = Command::new(env!("CARGO_BIN_EXE_voca"))
        .args(["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", "/no/model.onnx", "--head", f.head.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("/no/model.onnx"), "{e}");
    // bad style weights, unknown output format
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--style-mix", "0,0,0,0,0,0,0,0"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("sum to zero"));
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", f.dir.path().join("x.mp4").to_str().unwrap()]);
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains(".npy, .json, .glb, .vcurve, .tsv, .xml, .dat, .visemes.json")
    );
    // a single missing input is a listed failure
    let o = voca(&f, &["bake", "/no/such/line.wav", "-o", out.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("/no/such/line.wav"));
}

#[test]
fn info_describes_heads_and_models() {
    let f = fixture();
    let o = Command::new(env!("CARGO_BIN_EXE_voca")).args(["info", f.head.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let head = toy_head();
    assert_eq!(v["kind"], "head");
    assert_eq!(v["vertex_count"], head.vertex_count());
    assert_eq!(v["joints"], serde_json::json!(["global", "neck", "jaw", "eye_L", "eye_R"]));
    for l in voca::head::REQUIRED_LANDMARKS {
        assert_eq!(v["landmarks"][l], head.landmarks[l], "landmark {l}");
    }
    assert_eq!(v["expression_shapes"][0], "jawOpen");

    let o = Command::new(env!("CARGO_BIN_EXE_voca")).args(["info", f.model.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "model");
    assert_eq!(v["inputs"]["features"], serde_json::json!(["B", 16, 1, 80]));
    assert_eq!(v["outputs"]["offsets"][1], head.vertex_count());
    assert_eq!(v["styles"].as_array().unwrap().len(), 8);
    assert_eq!(v["encoder"], "logmel80");
    // human-readable output works too
    let o = Command::new(env!("CARGO_BIN_EXE_voca")).args(["info", f.head.to_str().unwrap()]).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("lip_upper_inner"));
}

#[test]
fn the_bundled_demo_bake_is_the_bake_of_the_shipped_defaults() {
    // `voca bake assets/voice/demo.wav -o assets/voice/demo.glb`, run from the repository root:
    // a stale bake (after the model, the head or the exporter changed) fails here. The JSON
    // chunk holds the layout, names and the morph targets' bounds; the animation values live in
    // the binary chunk, compared by size (tract may round differently on other CPUs).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo.glb");
    let run = Command::new(env!("CARGO_BIN_EXE_voca"))
        .current_dir(&root)
        .args(["bake", "assets/voice/demo.wav", "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let shipped = root.join("assets/voice/demo.glb");
    assert_eq!(glb_json(&out), glb_json(&shipped), "assets/voice/demo.glb is stale: rebake it with the command above");
    assert_eq!(std::fs::metadata(&out).unwrap().len(), std::fs::metadata(&shipped).unwrap().len());

    // the curve files beside it: `voca bake assets/voice/demo.wav -o assets/voice/demo.vcurve`
    // (and `-o assets/voice/demo.arkit.vcurve --targets arkit`)
    for (file, extra) in [("demo.vcurve", &[][..]), ("demo.arkit.vcurve", &["--targets", "arkit"][..])] {
        let out = dir.path().join(file);
        let mut args = vec!["bake", "assets/voice/demo.wav", "-o", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let run = Command::new(env!("CARGO_BIN_EXE_voca")).current_dir(&root).args(&args).output().unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let fresh = voca::curves::read_curves(&std::fs::read(&out).unwrap(), file).unwrap();
        let shipped = voca::curves::read_curves(&std::fs::read(root.join("assets/voice").join(file)).unwrap(), file).unwrap();
        assert_eq!(
            (fresh.names.clone(), fresh.decoder, fresh.frames(), fresh.accents.len()),
            (shipped.names.clone(), shipped.decoder, shipped.frames(), shipped.accents.len()),
            "{file} is stale"
        );
        assert!(!shipped.accents.is_empty(), "{file} carries the demo line's accents");
        let worst = fresh.weights.iter().zip(shipped.weights.iter()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-2, "assets/voice/{file} is stale (weights differ by {worst}): rebake it");
    }
    // --no-prosody leaves the accents out
    let out = dir.path().join("quiet.vcurve");
    let run = Command::new(env!("CARGO_BIN_EXE_voca"))
        .current_dir(&root)
        .args(["bake", "assets/voice/demo.wav", "-o", out.to_str().unwrap(), "--no-prosody"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(voca::curves::read_curves(&std::fs::read(&out).unwrap(), "quiet").unwrap().accents.is_empty());
}

#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    // `voca info … | head`: the reader is gone before the command writes
    let f = fixture();
    let mut child = Command::new(env!("CARGO_BIN_EXE_voca"))
        .args(["info", f.head.to_str().unwrap(), "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status.code());
    assert!(!stderr.contains("panicked") && stderr.trim().is_empty(), "{stderr}");
}

#[test]
fn a_missing_file_is_named_once_with_its_reason() {
    let f = fixture();
    let missing = f.dir.path().join("no-such-model.onnx");
    let out = Command::new(env!("CARGO_BIN_EXE_voca")).args(["info", missing.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.matches("no-such-model.onnx").count(), 1, "{stderr}");
    assert_eq!(stderr.matches("No such file or directory").count(), 1, "{stderr}");
    // a batch: the failed line is named once, with its reason once
    let wav = f.dir.path().join("missing.wav");
    let out = voca(&f, &["bake", wav.to_str().unwrap(), "-o", f.dir.path().join("x.npy").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.matches("No such file or directory").count(), 1, "{stderr}");
}

#[test]
fn the_exit_codes_are_documented_in_the_help() {
    let out = Command::new(env!("CARGO_BIN_EXE_voca")).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("Exit status: 0") && help.contains("2 for a usage error"), "{help}");
    let bad = Command::new(env!("CARGO_BIN_EXE_voca")).arg("--no-such-flag").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn bakes_from_any_folder_with_the_built_in_defaults() {
    // a folder with no assets in it, and no model, head or encoder named anywhere
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("line.wav");
    write_wav(&wav, 0.6, 22050, 1);
    let out = Command::new(env!("CARGO_BIN_EXE_voca"))
        .current_dir(dir.path())
        .env_remove("VOCA_MODEL")
        .env_remove("VOCA_HEAD")
        .env_remove("VOCA_WHISPER_ONNX")
        .args(["bake", "line.wav", "-o", "line.glb"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(dir.path().join("line.glb")).unwrap();
    let bake = voca::baked::BakedClip::from_glb(&bytes, "line.glb").unwrap();
    let shipped = voca::head::HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/heads/default.vhead")).unwrap();
    assert_eq!(bake.vertex_count(), shipped.vertex_count(), "baked on the default head");
    assert_eq!(bake.frames(), 36, "0.6 s at 60 fps");
    // the environment overrides the built-in model: a missing file is an error naming it
    let out = Command::new(env!("CARGO_BIN_EXE_voca"))
        .current_dir(dir.path())
        .env("VOCA_MODEL", "/no/such/model.onnx")
        .args(["bake", "line.wav", "-o", "other.glb"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/model.onnx"));
}

/// Runs the command under a 3 GiB address-space limit (`prlimit`), at most 30 s; a panic (exit
/// 101), a signal (an abort on a failed allocation included) or the time running out is the
/// failure's text.
fn run_guarded(args: &[&std::ffi::OsStr], what: &str) -> Result<(), String> {
    let mut child = Command::new("prlimit")
        .arg(format!("--as={}", 3u64 << 30))
        .arg("--")
        .arg(env!("CARGO_BIN_EXE_voca"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("prlimit (util-linux) runs");
    let start = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stderr = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
            return match status.code() {
                Some(0 | 1) => Ok(()),
                Some(code) => Err(format!("{what}: exit {code}: {stderr}")),
                None => Err(format!("{what}: killed by a signal ({status}): {stderr}")),
            };
        }
        if start.elapsed() > std::time::Duration::from_secs(30) {
            child.kill().unwrap();
            return Err(format!("{what}: still running after 30 s"));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[test]
fn no_file_of_the_fuzz_corpus_crashes_the_command() {
    // each corpus file (fuzz/corpus, and the crashes found, fuzz/regressions) given to the
    // command as a user would: `voca info FILE --json` for every kind, `voca bake` for audio,
    // `--model` and `--head` for models and heads
    let f = fixture();
    let line = f.dir.path().join("line.wav");
    write_wav(&line, 0.5, 16_000, 1);
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let out = f.dir.path().join("out.npy");
    let os = |p: &Path| p.as_os_str().to_owned();
    let mut failures = Vec::new();
    let mut runs = 0;
    for target in voca::testing::FUZZ_TARGETS {
        let mut inputs: Vec<PathBuf> = ["corpus", "regressions"]
            .iter()
            .flat_map(|d| std::fs::read_dir(fuzz.join(d).join(target)).into_iter().flatten())
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        assert!(!inputs.is_empty(), "fuzz/corpus/{target} is empty");
        for input in inputs {
            let bytes = std::fs::read(&input).unwrap();
            // the audio target's first byte is the reader's hint: the command takes the extension
            let (ext, bytes) = match target {
                "audio" => (
                    ["wav", "wav", "ogg", "mp3", "flac", "wav"][bytes.first().copied().unwrap_or(0) as usize % 6],
                    bytes.get(1..).unwrap_or(&[]),
                ),
                "vhead" => ("vhead", &bytes[..]),
                "model" => ("onnx", &bytes[..]),
                "style" => ("style.ron", &bytes[..]),
                "arkit" => ("arkit.ron", &bytes[..]),
                t => (t, &bytes[..]),
            };
            let file = f.dir.path().join(format!("case.{ext}"));
            std::fs::write(&file, bytes).unwrap();
            let what = |cmd: &str| format!("{cmd} with {}", input.display());
            let mut cmds: Vec<(String, Vec<std::ffi::OsString>)> =
                vec![(what("info --json"), vec!["info".into(), os(&file), "--json".into()])];
            let bake = |input: &Path, model: &Path, head: &Path| -> Vec<std::ffi::OsString> {
                vec!["bake".into(), os(input), "-o".into(), os(&out), "--model".into(), os(model), "--head".into(), os(head)]
            };
            match target {
                "audio" => cmds.push((what("bake"), bake(&file, &f.model, &f.head))),
                "model" => cmds.push((what("bake --model"), bake(&line, &file, &f.head))),
                "vhead" => cmds.push((what("bake --head"), bake(&line, &f.model, &file))),
                _ => {}
            }
            for (what, args) in cmds {
                runs += 1;
                let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
                if let Err(e) = run_guarded(&args, &what) {
                    failures.push(e);
                }
            }
            let _ = std::fs::remove_file(&file);
        }
    }
    assert!(failures.is_empty(), "{} of {runs} runs failed:\n{}", failures.len(), failures.join("\n"));
}

/// `VmRSS` and `VmHWM` of process `pid`, kB.
fn memory_of(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| status.lines().find(|l| l.starts_with(name))?.split_whitespace().nth(1)?.parse().ok();
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// A batch of 10 000 short voice lines with the shipped model, one of them corrupt: memory stays
/// bounded as the batch goes (peak at 1 000, 5 000 and 10 000 lines written), the bad line is
/// named and every other output is written whole. Minutes of CPU, so run by hand, in release:
/// `cargo test --release -p voca-cli --test cli ten_thousand -- --ignored --nocapture`.
#[test]
#[ignore = "10 000 bakes: minutes of CPU"]
fn ten_thousand_lines_bake_in_bounded_memory_and_a_bad_one_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("lines");
    for i in 0..10_000 {
        let path = input.join(format!("{:02}/line{i:05}.wav", i / 500));
        if i == 5_000 {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, b"RIFF\x24\x00\x00\x00WAVEfmt \x10\x00\x00\x00garbage").unwrap();
        } else {
            write_wav(&path, 0.25 + (i % 7) as f32 * 0.05, 16_000, 1);
        }
    }
    let out = dir.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_voca"))
        .args(["bake", input.to_str().unwrap(), "-o", out.to_str().unwrap(), "--format", "vcurve"])
        .env_remove("VOCA_MODEL")
        .env_remove("VOCA_HEAD")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let count = |dir: &Path| -> usize {
        std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| std::fs::read_dir(e.path()).map(|d| d.count()).unwrap_or(0)).sum()
    };
    let start = std::time::Instant::now();
    let mut checkpoints = vec![1_000usize, 5_000, 9_999];
    let mut peaks = Vec::new();
    let mut last = (0, 0);
    let status = loop {
        if let Some(m) = memory_of(child.id()) {
            last = m;
        }
        if checkpoints.first().is_some_and(|&c| count(&out) >= c) {
            let c = checkpoints.remove(0);
            println!("{c:>5} lines written: RSS {} MB, peak {} MB, {:.0} s", last.0 / 1024, last.1 / 1024, start.elapsed().as_secs_f64());
            peaks.push(last.1);
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("line05000.wav") && stderr.contains("1 failed"), "{stderr}");
    assert_eq!(count(&out), 9_999, "every other line written");
    // whole files: each output reads back
    for e in std::fs::read_dir(out.join("00")).unwrap().flatten() {
        let bytes = std::fs::read(e.path()).unwrap();
        voca::curves::read_curves(&bytes, &e.path().display().to_string()).unwrap();
    }
    assert!(peaks.len() == 3 && peaks[2] <= peaks[0] + 64 * 1024, "peak memory grew from {} kB to {} kB", peaks[0], peaks[2]);
}

/// The demo line, as shipped.
fn demo_wav() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/voice/demo.wav")).canonicalize().unwrap()
}

/// `voca ARGS` with the built-in defaults.
fn voca_defaults(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_voca"))
        .env_remove("VOCA_MODEL")
        .env_remove("VOCA_HEAD")
        .env_remove("VOCA_WHISPER_ONNX")
        .args(args)
        .output()
        .unwrap()
}

/// `(start, shape)` lines of a Rhubarb TSV, parsed as Rhubarb's readers (Godot's, Blender's) do:
/// split at the tab, a float and one letter.
fn parse_tsv(text: &str) -> Vec<(f64, char)> {
    text.lines()
        .map(|l| {
            let (t, s) = l.split_once('\t').unwrap_or_else(|| panic!("no tab in {l:?}"));
            assert!(t.len() >= 4 && t.as_bytes()[t.len() - 3] == b'.', "two decimals: {t:?}");
            let mut c = s.chars();
            let shape = c.next().unwrap();
            assert!(c.next().is_none() && "ABCDEFGHX".contains(shape), "{s:?}");
            (t.parse().unwrap(), shape)
        })
        .collect()
}

#[test]
fn voca_rhubarb_prints_only_the_track_in_rhubarbs_four_layouts() {
    let wav = demo_wav();
    let w = wav.to_str().unwrap();
    let out = voca_defaults(&["rhubarb", "-q", "-f", "tsv", "--extendedShapes", "GHX", w]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty(), "-q: nothing but the track: {}", String::from_utf8_lossy(&out.stderr));
    let tsv = String::from_utf8(out.stdout).unwrap();
    let cues = parse_tsv(&tsv);
    let duration = 5.685f32 as f64; // the demo line's length, s
    assert_eq!(cues[0].0, 0.0);
    assert!(cues.windows(2).all(|w| w[0].0 < w[1].0), "starts increase");
    assert!(cues[..cues.len() - 1].windows(2).all(|w| w[0].1 != w[1].1), "each cue changes the shape");
    let last = cues.last().unwrap();
    assert_eq!(last.1, 'X');
    assert!((last.0 - duration).abs() <= 0.006, "the last line is the clip's end: {}", last.0);
    for s in ['A', 'B', 'C', 'D', 'F', 'X'] {
        assert!(cues.iter().any(|c| c.1 == s), "the demo line shows {s}: {tsv}");
    }
    assert_eq!(tsv, String::from_utf8(voca_defaults(&["rhubarb", "-q", w]).stdout).unwrap(), "tsv is the default, output deterministic");

    // JSON: metadata (the absolute sound file, the duration), then mouthCues covering the clip
    let out = voca_defaults(&["rhubarb", "-f", "json", w]);
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("standard output is the JSON alone");
    assert_eq!(j["metadata"]["soundFile"], w);
    assert_eq!(j["metadata"]["duration"].as_f64(), Some(5.68));
    let mc = j["mouthCues"].as_array().unwrap();
    assert_eq!(mc.len(), cues.len() - 1);
    for (k, c) in mc.iter().enumerate() {
        assert_eq!(c.as_object().unwrap().keys().collect::<Vec<_>>(), ["end", "start", "value"]);
        assert_eq!(c["start"].as_f64().unwrap(), cues[k].0);
        assert_eq!(c["value"].as_str().unwrap(), cues[k].1.to_string());
        assert_eq!(c["end"].as_f64().unwrap(), cues[k + 1].0, "cues are contiguous");
    }
    assert!(!String::from_utf8_lossy(&out.stderr).is_empty(), "without -q, progress goes to standard error");

    // XML, read by a conforming parser
    let out = voca_defaults(&["rhubarb", "-q", "--exportFormat", "xml", w]);
    let text = String::from_utf8(out.stdout).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "rhubarbResult");
    fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, name: &str) -> roxmltree::Node<'a, 'i> {
        n.children().find(|c| c.has_tag_name(name)).unwrap_or_else(|| panic!("no <{name}>"))
    }
    let meta = child(root, "metadata");
    assert_eq!(child(meta, "soundFile").text(), Some(w));
    assert_eq!(child(meta, "duration").text(), Some("5.68"));
    let xml_cues: Vec<_> = child(root, "mouthCues").children().filter(|c| c.has_tag_name("mouthCue")).collect();
    assert_eq!(xml_cues.len(), cues.len() - 1);
    for (k, c) in xml_cues.iter().enumerate() {
        assert_eq!(c.attribute("start").unwrap().parse::<f64>().unwrap(), cues[k].0);
        assert_eq!(c.attribute("end").unwrap().parse::<f64>().unwrap(), cues[k + 1].0);
        assert_eq!(c.text(), Some(cues[k].1.to_string().as_str()));
    }

    // Moho: 1 + floor(start × fps), one line per frame, a final X
    for (fps, blair) in [(24u32, false), (30, true), (100, false)] {
        let rate = fps.to_string();
        let mut args = vec!["rhubarb", "-q", "-f", "dat", "--datFrameRate", &rate, w];
        if blair {
            args.insert(1, "--datUsePrestonBlair");
        }
        let out = voca_defaults(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("MohoSwitch1"));
        let rows: Vec<(u64, String)> = lines
            .map(|l| {
                let (f, s) = l.split_once(' ').unwrap();
                (f.parse().unwrap(), s.to_string())
            })
            .collect();
        assert!(rows.windows(2).all(|w| w[0].0 < w[1].0), "{text}");
        assert!(rows[..rows.len() - 1].windows(2).all(|w| w[0].1 != w[1].1), "{text}");
        let names: &[&str] =
            if blair { &["MBP", "etc", "E", "AI", "O", "U", "FV", "L", "rest"] } else { &["A", "B", "C", "D", "E", "F", "G", "H", "X"] };
        assert!(rows.iter().all(|(_, s)| names.contains(&s.as_str())), "{text}");
        assert_eq!(rows.last().unwrap(), &(1 + (duration * fps as f64).floor() as u64, names[8].to_string()));
        // every frame written is the frame of a cue's start
        let frames: Vec<u64> = cues.iter().map(|c| 1 + (c.0 * fps as f64 + 1e-9).floor() as u64).collect();
        assert!(rows.iter().all(|(f, _)| frames.contains(f)), "{text}");
        if fps == 100 {
            assert!(rows.len() >= cues.len() * 9 / 10, "at 100 fps nearly every cue keeps its frame");
        }
    }
    assert_eq!(voca_defaults(&["rhubarb", "-f", "dat", "--datFrameRate", "12", w]).status.code(), Some(1));
    assert_eq!(voca_defaults(&["rhubarb", "--extendedShapes", "GQ", w]).status.code(), Some(1));
}

#[test]
fn voca_rhubarb_options_outputs_and_machine_readable_progress() {
    let wav = demo_wav();
    let w = wav.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    // without extended shapes: A–F only, and the clip still ends on Rhubarb's closing X line
    let out = voca_defaults(&["rhubarb", "-q", "--extendedShapes", "", w]);
    let cues = parse_tsv(std::str::from_utf8(&out.stdout).unwrap());
    assert!(cues[..cues.len() - 1].iter().all(|c| "ABCDEF".contains(c.1)), "{cues:?}");
    // -o writes the file and nothing to standard output; the same track as `bake -o x.tsv`
    let dialog = dir.path().join("line.txt");
    std::fs::write(&dialog, "My mum baked a cake.").unwrap();
    let file = dir.path().join("out.tsv");
    let out = voca_defaults(&["rhubarb", "-o", file.to_str().unwrap(), "-d", dialog.to_str().unwrap(), "-r", "phonetic", w]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stdout.is_empty());
    let baked = dir.path().join("baked.tsv");
    assert!(voca_defaults(&["bake", w, "-o", baked.to_str().unwrap()]).status.success());
    assert_eq!(std::fs::read(&file).unwrap(), std::fs::read(&baked).unwrap());
    // --machineReadable: the track on standard output, JSON events on standard error
    let out = voca_defaults(&["rhubarb", "--machineReadable", w]);
    assert!(out.status.success());
    assert_eq!(parse_tsv(std::str::from_utf8(&out.stdout).unwrap()), parse_tsv(&std::fs::read_to_string(&file).unwrap()));
    let events: Vec<serde_json::Value> =
        String::from_utf8(out.stderr).unwrap().lines().map(|l| serde_json::from_str(l).expect("each line is JSON")).collect();
    let kinds: Vec<&str> = events.iter().map(|e| e["type"].as_str().unwrap()).collect();
    assert_eq!(kinds.first(), Some(&"start"));
    assert_eq!(kinds.last(), Some(&"success"));
    assert!(kinds.contains(&"progress"));
    // a bad file fails with a failure event naming the reason
    let bad = dir.path().join("bad.wav");
    std::fs::write(&bad, b"RIFF....WAVEjunk").unwrap();
    let out = voca_defaults(&["rhubarb", "--machineReadable", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    let last: serde_json::Value = serde_json::from_str(String::from_utf8(out.stderr).unwrap().lines().last().unwrap()).unwrap();
    assert_eq!(last["type"], "failure");
    assert!(last["reason"].as_str().unwrap().contains("bad.wav"), "{last}");
    // Rhubarb refuses audio below 16 kHz; voca reads any rate: an 8 kHz line
    let low = dir.path().join("low.wav");
    write_wav(&low, 1.0, 8000, 1);
    let out = voca_defaults(&["rhubarb", "-q", low.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(parse_tsv(std::str::from_utf8(&out.stdout).unwrap()).last().unwrap().0, 1.0);
}

#[test]
fn bakes_live_link_csv_and_viseme_curves_by_extension_or_format() {
    let wav = demo_wav();
    let w = wav.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let csv_path = dir.path().join("demo.csv");
    assert!(voca_defaults(&["bake", w, "-o", csv_path.to_str().unwrap()]).status.success());
    let mut r = csv::Reader::from_path(&csv_path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let mut expected = vec!["Timecode".to_string(), "BlendShapeCount".to_string()];
    expected.extend(voca::export::tracks::LIVE_LINK_ARKIT.iter().map(|n| n[..1].to_uppercase() + &n[1..]));
    expected.extend(
        ["HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll"]
            .map(String::from),
    );
    assert_eq!(header.len(), 63);
    assert_eq!(header, expected);
    assert_eq!(&header[2..5], ["EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft"]);
    assert_eq!(header[53], "TongueOut");
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 341, "5.685 s at 60 fps");
    let jaw = header.iter().position(|h| h == "JawOpen").unwrap();
    let jaws: Vec<f32> = rows.iter().map(|row| row[jaw].parse().unwrap()).collect();
    assert!(jaws.iter().all(|j| (0.0..=1.0).contains(j)));
    assert!(jaws.iter().cloned().fold(0.0, f32::max) > 0.2, "the jaw opens");
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), 63);
        assert_eq!(&row[1], "61");
        assert_eq!(row[0], voca::export::tracks::live_link_timecode(k as f64 / 60.0));
        let tc: Vec<&str> = row[0].split([':', '.']).collect();
        assert_eq!(tc.len(), 5, "HH:MM:SS:FF.mmm: {}", &row[0]);
    }
    assert_eq!(&rows[2][0], "00:00:00:01.000");
    // viseme curves: by the .visemes.json name, or --format on any name
    let vis = dir.path().join("demo.visemes.json");
    assert!(voca_defaults(&["bake", w, "-o", vis.to_str().unwrap()]).status.success());
    let other = dir.path().join("other.json");
    assert!(voca_defaults(&["bake", w, "-o", other.to_str().unwrap(), "--format", "visemes-json"]).status.success());
    assert_eq!(std::fs::read(&vis).unwrap(), std::fs::read(&other).unwrap(), "deterministic, --format overrides the extension");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&vis).unwrap()).unwrap();
    assert_eq!(v["ovr_names"].as_array().unwrap().len(), 15);
    assert_eq!(v["vrm_names"], serde_json::json!(["aa", "ih", "ou", "ee", "oh", "blink"]));
    let data = v["data"].as_array().unwrap();
    assert_eq!(data.len(), 341);
    for f in data {
        let sum: f64 = f["ovr"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).sum();
        assert!((sum - 1.0).abs() < 1e-3, "{f}");
    }
    let pp = |f: &serde_json::Value| f["ovr"][1].as_f64().unwrap();
    assert!(data.iter().any(|f| pp(f) > 0.8), "PP closes on the bilabials");
    assert!(data.iter().any(|f| f["vrm"][0].as_f64().unwrap() > 0.5), "aa opens");
    // --format rhubarb-json on a .json name writes Rhubarb's JSON, not the per-frame dump
    let rj = dir.path().join("cues.json");
    assert!(voca_defaults(&["bake", w, "-o", rj.to_str().unwrap(), "--format", "rhubarb-json"]).status.success());
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&rj).unwrap()).unwrap();
    assert!(j["mouthCues"].is_array());
    // a folder of lines in one of these formats
    let lines = dir.path().join("lines");
    std::fs::create_dir_all(&lines).unwrap();
    std::fs::copy(&wav, lines.join("a.wav")).unwrap();
    std::fs::copy(&wav, lines.join("b.wav")).unwrap();
    let outdir = dir.path().join("dat");
    let out =
        voca_defaults(&["bake", lines.to_str().unwrap(), "-o", outdir.to_str().unwrap(), "--format", "dat", "--dat-use-preston-blair"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(outdir.join("a.dat")).unwrap().contains("MBP"));
    assert!(outdir.join("b.dat").exists());
}

#[test]
fn npy_with_arkit_targets_is_the_head_as_its_arkit_shapes_show_the_line() {
    let wav = demo_wav();
    let dir = tempfile::tempdir().unwrap();
    let (code, arkit) = (dir.path().join("code.npy"), dir.path().join("arkit.npy"));
    assert!(voca_defaults(&["bake", wav.to_str().unwrap(), "-o", code.to_str().unwrap()]).status.success());
    let o = voca_defaults(&["bake", wav.to_str().unwrap(), "-o", arkit.to_str().unwrap(), "--targets", "arkit"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let head = voca::head::HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/heads/default.vhead")).unwrap();
    let read = |p: &Path| {
        let raw = voca::npy::decode(&std::fs::read(p).unwrap()).unwrap();
        ndarray::Array3::from_shape_vec((raw.shape[0], raw.shape[1], raw.shape[2]), raw.to_f32().iter().copied().collect()).unwrap()
    };
    let (c, a) = (read(&code), read(&arkit));
    assert_eq!(c.dim(), a.dim());
    assert_eq!(c.dim(), (341, head.vertex_count(), 3));
    let gap = |v: &ndarray::Array3<f32>, t: usize| head.lip_gap(&v.index_axis(ndarray::Axis(0), t).to_owned()).unwrap();
    // the middle of the /aa/ of "mom" (0.521–0.687 s) is open on both paths, and they differ
    let t = (0.604 * 60.0) as usize;
    assert!(gap(&a, t) > 0.005 && gap(&c, t) > 0.005, "open: ARKit {} m, vertices {} m", gap(&a, t), gap(&c, t));
    let diff = (&a - &c).mapv(f32::abs).mean().unwrap();
    assert!(diff > 1e-6 && diff < 0.003, "two paths to one face: mean difference {diff} m");
    // --targets is refused where it means nothing
    let o = voca_defaults(&["bake", wav.to_str().unwrap(), "-o", dir.path().join("x.csv").to_str().unwrap(), "--targets", "arkit"]);
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn stream_bakes_what_a_live_stream_shows_in_any_format() {
    use voca::stream::{SpeechStream, StreamOptions, join};
    let f = fixture();
    let wav = f.dir.path().join("line.wav");
    write_wav(&wav, 2.5, 22_050, 1);
    let out = f.dir.path().join("streamed.npy");
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--stream", "--chunk-ms", "37"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("look-ahead: 300 ms"), "{text}");
    let latency: f64 = text.lines().find_map(|l| l.strip_prefix("latency: ")).and_then(|l| l.split(' ').next()).unwrap().parse().unwrap();
    assert!(latency >= 500.0, "at least the stream's delay: {text}");
    assert!(text.contains("CPU per audio second: "), "{text}");

    // the frames of the core's stream fed the whole line at once (a stream's frames do not
    // depend on how its audio is cut, so this is what the plugin's VoiceStream shows)
    let model = voca::net::VocaModel::load(&f.model).unwrap();
    let head = voca::head::HeadModel::load(&f.head).unwrap();
    let pipeline = voca::pipeline::Pipeline::for_model(model).unwrap();
    let clip = voca::audio::AudioClip::load(&wav, &Default::default()).unwrap();
    let mut s = SpeechStream::new(StreamOptions::default()).unwrap();
    let codes = join(&[s.push(&pipeline, &clip.samples).unwrap(), s.finish(&pipeline).unwrap()]);
    let want = voca::export::clip_vertices(
        &voca::anim::CodeClip::new(codes, clip.duration()),
        &pipeline.model,
        &head,
        &voca::export::BakeSettings::default(),
    )
    .unwrap();
    let got = voca::npy::decode(&std::fs::read(&out).unwrap()).unwrap().to_f32();
    assert_eq!(got.shape(), want.shape());
    let diff = got.iter().zip(want.iter()).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(diff < 1e-6, "streamed bake vs the core's stream: {diff}");
    // not the whole-line bake: the stream sees 3 s of context and 0.3 s ahead
    let whole = f.dir.path().join("whole.npy");
    assert!(voca(&f, &["bake", wav.to_str().unwrap(), "-o", whole.to_str().unwrap()]).status.success());
    let w = voca::npy::decode(&std::fs::read(&whole).unwrap()).unwrap().to_f32();
    assert_eq!(w.shape(), got.shape(), "a finished stream has the whole line's frames");

    // every output format takes the streamed face
    for name in ["s.glb", "s.vcurve", "s.json", "s.tsv", "s.csv"] {
        let p = f.dir.path().join(name);
        let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", p.to_str().unwrap(), "--stream"]);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(std::fs::metadata(&p).unwrap().len() > 0, "{name}");
    }
    let o = voca(&f, &["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--stream", "--chunk-ms", "0"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--chunk-ms"));
}

/// The toy head in FLAME's converted layout (what `tools/flame_to_npz.py` writes).
fn toy_as_flame(path: &Path) {
    let head = toy_head();
    let n = head.vertex_count();
    let mut w = voca::npy::NpzWriter::new(std::io::Cursor::new(Vec::new()));
    w.add("v_template", &[n, 3], head.template.as_slice().unwrap()).unwrap();
    let f: Vec<i64> = head.faces.iter().flatten().map(|&i| i as i64).collect();
    w.add("f", &[head.faces.len(), 3], &f).unwrap();
    let flame_dirs = |b: &ndarray::Array3<f32>| -> Vec<f32> { b.view().permuted_axes([1, 2, 0]).iter().copied().collect() };
    w.add("shapedirs", &[n, 3, head.shape.len()], &flame_dirs(&head.shape.data)).unwrap();
    w.add("exprdirs", &[n, 3, head.expression.len()], &flame_dirs(&head.expression.data)).unwrap();
    let mut reg = vec![0f32; 5 * n];
    for k in 0..5 {
        reg[k * n + k] = 1.0;
    }
    w.add("J_regressor", &[5, n], &reg).unwrap();
    w.add("weights", &[n, 5], head.weights.as_slice().unwrap()).unwrap();
    w.add("kintree_table", &[2, 5], &[4294967295u32, 0, 1, 1, 1, 0, 1, 2, 3, 4]).unwrap();
    w.add_file("landmarks.json", serde_json::to_string(&head.landmarks).unwrap().as_bytes()).unwrap();
    std::fs::write(path, w.finish().unwrap().into_inner()).unwrap();
}

#[test]
fn a_converted_flame_head_is_described_and_baked_on() {
    let f = fixture();
    let npz = f.dir.path().join("flame.npz");
    toy_as_flame(&npz);
    let o = Command::new(env!("CARGO_BIN_EXE_voca")).args(["info", npz.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["kind"], "head");
    assert_eq!(info["name"], "FLAME");
    assert_eq!(info["vertex_count"], toy_head().vertex_count());
    assert_eq!(info["joint_parents"], serde_json::json!([null, 0, 1, 1, 1]));
    // `--head flame.npz`, as docs/vocaset.md bakes a VOCASET model onto FLAME
    let wav = f.dir.path().join("line.wav");
    write_wav(&wav, 1.0, 16_000, 1);
    let glb = f.dir.path().join("line.glb");
    let o = Command::new(env!("CARGO_BIN_EXE_voca"))
        .args([
            "bake",
            wav.to_str().unwrap(),
            "-o",
            glb.to_str().unwrap(),
            "--model",
            f.model.to_str().unwrap(),
            "--head",
            npz.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let baked = voca::baked::BakedClip::from_glb(&std::fs::read(&glb).unwrap(), "line.glb").unwrap();
    assert_eq!((baked.vertex_count(), baked.frames()), (toy_head().vertex_count(), 60));
}

#[test]
fn the_built_in_live_model_is_picked_by_name_and_streams_within_100_ms() {
    let dir = tempfile::tempdir().unwrap();
    let wav = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/voice/demo.wav");
    let out = dir.path().join("live.npy");
    let o = voca_defaults(&["bake", wav.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", "live", "--stream", "--chunk-ms", "20"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let ms = |key: &str| -> f64 {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|l| l.split(' ').next())
            .unwrap_or_else(|| panic!("{key} in {text}"))
            .parse()
            .unwrap()
    };
    assert!(ms("look-ahead: ") <= 100.0, "{text}");
    // latency counts the slowest push (debug builds are slow): at least the look-ahead
    assert!(ms("latency: ") >= ms("look-ahead: "), "{text}");
    // the same line whole with the live model: a stream of a live model is the whole line
    let whole = dir.path().join("whole.npy");
    let o = voca_defaults(&["bake", wav.to_str().unwrap(), "-o", whole.to_str().unwrap(), "--model", "live"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: &Path| voca::npy::decode(&std::fs::read(p).unwrap()).unwrap().to_f32();
    let (a, b) = (read(&out), read(&whole));
    assert_eq!(a.shape(), b.shape());
    let worst = a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "streamed and whole differ by {worst} m");
}
