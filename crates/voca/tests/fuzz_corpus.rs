//! The fuzz targets' inputs through the library's readers, in an ordinary test: every file of
//! the committed corpus (`fuzz/corpus/TARGET/`, valid and broken files of every kind) and every
//! crash the fuzzer found (`fuzz/regressions/TARGET/`), then a short seeded run of mutants of
//! them (bytes flipped, cut, spliced, sizes set to extremes). A reader may refuse any of them;
//! it must not panic, and no input may take more than 30 s. `fuzz/run.sh` is the long,
//! coverage-guided run of the same targets.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use voca::anim::CodeClip;
use voca::export::BakeSettings;
use voca::export::glb::{GlbOptions, MorphTargets, clip_glb};
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, SplitMix, StyleMix, VocaWeights};
use voca::testing::{FUZZ_TARGETS as TARGETS, fuzz_input};

/// Longest one input may take.
const PER_INPUT: Duration = Duration::from_secs(30);

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<_> =
        std::fs::read_dir(dir).into_iter().flatten().filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_file()).collect();
    v.sort();
    v
}

// Panics seen by the hook, caught or not: a panic that a reader catches (the audio reader
// guards its third-party decoders) is a finding too, as it is for libFuzzer, and would abort a
// game built with `panic = "abort"`. Per thread: the tests of this file run side by side.
thread_local! {
    static PANICS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn count_panics() {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            PANICS.with(|p| p.set(p.get() + 1));
            default(info);
        }));
    });
}

/// Runs one input; a panic (caught by the reader or not) or an input over [`PER_INPUT`] is
/// returned as the failure's text.
fn check(target: &str, what: &str, data: &[u8]) -> Result<(), String> {
    count_panics();
    let before = PANICS.with(std::cell::Cell::get);
    let start = Instant::now();
    let outcome = catch_unwind(AssertUnwindSafe(|| fuzz_input(target, data)));
    let took = start.elapsed();
    if outcome.is_ok() && PANICS.with(std::cell::Cell::get) != before {
        return Err(format!("{target}: {what} panicked inside the reader (the panic was caught)"));
    }
    if let Err(panic) = outcome {
        let msg =
            panic.downcast_ref::<String>().cloned().or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
        return Err(format!("{target}: {what} panicked: {msg}"));
    }
    if took > PER_INPUT {
        return Err(format!("{target}: {what} took {took:?}"));
    }
    Ok(())
}

/// A mutant of `base`: one to four edits of the kinds a fuzzer makes first.
fn mutate(base: &[u8], others: &[Vec<u8>], rng: &mut SplitMix) -> Vec<u8> {
    let mut v = base.to_vec();
    let pick = |rng: &mut SplitMix, n: usize| ((rng.next_u64() % n.max(1) as u64) as usize).min(n.saturating_sub(1));
    for _ in 0..1 + pick(rng, 4) {
        match pick(rng, 6) {
            // flip a byte
            0 if !v.is_empty() => {
                let i = pick(rng, v.len());
                v[i] ^= 1 << pick(rng, 8);
            }
            // cut short
            1 if !v.is_empty() => v.truncate(pick(rng, v.len())),
            // a 32-bit field set to an extreme (sizes, counts, offsets)
            2 if v.len() >= 4 => {
                let i = pick(rng, v.len() - 3);
                let x: u32 = [0, 1, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff, 0x0001_0000][pick(rng, 6)];
                v[i..i + 4].copy_from_slice(&x.to_le_bytes());
            }
            // random bytes inserted
            3 => {
                let i = pick(rng, v.len() + 1);
                let n = 1 + pick(rng, 16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                v.splice(i..i, bytes);
            }
            // a run of bytes removed
            4 if v.len() > 1 => {
                let i = pick(rng, v.len());
                let n = 1 + pick(rng, 32.min(v.len() - i));
                v.drain(i..(i + n).min(v.len()));
            }
            // spliced with another input of the target
            _ if !others.is_empty() => {
                let other = &others[pick(rng, others.len())];
                let cut = pick(rng, v.len() + 1);
                let from = pick(rng, other.len() + 1);
                v.truncate(cut);
                v.extend_from_slice(&other[from..]);
            }
            _ => {}
        }
    }
    v
}

#[test]
fn the_corpus_and_the_found_crashes_read_without_a_panic() {
    let root = fuzz_dir();
    let mut failures = Vec::new();
    for target in TARGETS {
        let corpus = files(&root.join("corpus").join(target));
        assert!(!corpus.is_empty(), "fuzz/corpus/{target} is empty: VOCA_WRITE_SEEDS=1 cargo test --test fuzz_corpus writes it");
        for path in corpus.iter().chain(&files(&root.join("regressions").join(target))) {
            if let Err(e) = check(target, &path.display().to_string(), &std::fs::read(path).unwrap()) {
                failures.push(e);
            }
        }
    }
    assert!(failures.is_empty(), "{} inputs failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn seeded_mutants_of_the_corpus_read_without_a_panic() {
    // a short, repeatable run: the same seed makes the same mutants (VOCA_FUZZ_SECONDS per
    // target, default 5; VOCA_FUZZ_SEED, default 1); a failing mutant is written out to
    // become a regression file
    let seconds: f64 = std::env::var("VOCA_FUZZ_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let seed: u64 = std::env::var("VOCA_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let out = std::env::temp_dir().join(format!("voca-fuzz-seed-{seed}"));
    let mut failures = Vec::new();
    let mut report = Vec::new();
    for (t, target) in TARGETS.iter().enumerate() {
        let corpus: Vec<Vec<u8>> = files(&fuzz_dir().join("corpus").join(target)).iter().map(|p| std::fs::read(p).unwrap()).collect();
        assert!(!corpus.is_empty(), "fuzz/corpus/{target} is empty");
        let mut rng = SplitMix(seed.wrapping_mul(0x9e37_79b9).wrapping_add(t as u64));
        let start = Instant::now();
        let mut n = 0usize;
        while start.elapsed().as_secs_f64() < seconds {
            let base = &corpus[n % corpus.len()];
            let mutant = mutate(base, &corpus, &mut rng);
            if let Err(e) = check(target, &format!("mutant {n} (seed {seed})"), &mutant) {
                std::fs::create_dir_all(&out).unwrap();
                let file = out.join(format!("{target}-{n}"));
                std::fs::write(&file, &mutant).unwrap();
                failures.push(format!("{e}; input written to {}", file.display()));
            }
            n += 1;
        }
        report.push(format!("{target}: {n}"));
    }
    println!("mutants run per target: {}", report.join(", "));
    assert!(failures.is_empty(), "{} mutants failed:\n{}", failures.len(), failures.join("\n"));
}

fn write(root: &Path, target: &str, name: &str, bytes: &[u8]) {
    let dir = root.join(target);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
}

/// A file and two broken copies: cut at a third, and with its middle byte flipped.
fn write_with_broken(root: &Path, target: &str, name: &str, bytes: &[u8]) {
    write(root, target, name, bytes);
    write(root, target, &format!("{name}.cut"), &bytes[..bytes.len() / 3]);
    let mut flipped = bytes.to_vec();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0xff;
    write(root, target, &format!("{name}.flip"), &flipped);
}

/// The seed corpus (`fuzz/corpus/TARGET/`): valid files of every kind the readers take, and
/// broken ones (cut short, with sizes that lie). The same code writes the same files, so the test
/// checks that the committed corpus is what it writes (a format that changed without its seeds
/// fails here); `VOCA_WRITE_SEEDS=1` writes them into `fuzz/corpus` instead.
#[test]
fn the_committed_seed_corpus_is_the_one_the_code_writes() {
    let write_in_place = std::env::var_os("VOCA_WRITE_SEEDS").is_some();
    let scratch = tempfile::tempdir().unwrap();
    let root = if write_in_place { fuzz_dir().join("corpus") } else { scratch.path().to_path_buf() };
    // audio: the core's fixtures, each behind the byte that picks its hint
    let hints = [("wav", 1u8), ("ogg", 2), ("mp3", 3), ("flac", 4)];
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/audio");
    let mut names: Vec<_> = std::fs::read_dir(&fixtures).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    for path in names {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_string();
        let Some(&(_, pick)) = hints.iter().find(|(h, _)| *h == ext) else { continue };
        let mut bytes = vec![pick];
        // each whole (4 to 20 kB), so the fuzzer starts from files that decode to the end
        bytes.extend_from_slice(&std::fs::read(&path).unwrap());
        write(&root, "audio", path.file_name().unwrap().to_str().unwrap(), &bytes);
    }
    // a WAV header whose data chunk claims 4 GiB, one claiming 2^32-1 channels' worth, and raw bytes
    let mut huge = vec![1u8];
    huge.extend_from_slice(
        b"RIFF\xff\xff\xff\xffWAVEfmt \x10\x00\x00\x00\x01\x00\x01\x00\x80\x3e\x00\x00\x00\x7d\x00\x00\x02\x00\x10\x00data\xf0\xff\xff\xff",
    );
    huge.extend_from_slice(&[0u8; 64]);
    write(&root, "audio", "huge_data_chunk.wav", &huge);
    let mut channels = vec![1u8];
    channels.extend_from_slice(
        b"RIFF\x40\x00\x00\x00WAVEfmt \x10\x00\x00\x00\x01\x00\xff\xff\x80\x3e\x00\x00\x00\x7d\x00\x00\x02\x00\x10\x00data\x10\x00\x00\x00",
    );
    channels.extend_from_slice(&[0u8; 16]);
    write(&root, "audio", "many_channels.wav", &channels);
    let mut raw = vec![5u8];
    raw.extend((0..2048u32).map(|i| (i.wrapping_mul(2654435761) >> 24) as u8));
    write(&root, "audio", "noise.raw", &raw);

    // a small head, a model for it, and its bakes
    let head = voca::head::synthetic::generate(4, 6);
    write_with_broken(&root, "vhead", "synthetic.vhead", &head.to_bytes().unwrap());
    let meta = ModelMeta {
        encoder: voca::features::LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: head.vertex_count(),
        styles: (0..8).map(|i| format!("style{i}")).collect(),
        arkit_names: head.expression.names.clone(),
        has_jaw: false,
        head: "synthetic".into(),
        description: "seed".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    let weights = VocaWeights::random(meta, 7);
    for (name, precision) in [("f32.onnx", Precision::F32), ("f16.onnx", Precision::F16)] {
        // the same seeds for the whole load (`model`) and for the checks and the runtime graph's rewrite (`onnx`)
        for target in ["model", "onnx"] {
            write_with_broken(&root, target, name, &weights.to_onnx(precision).unwrap());
        }
    }
    let model = voca::net::VocaModel::from_bytes(&weights.to_onnx(Precision::F16).unwrap(), "seed.onnx").unwrap();
    let mut rng = SplitMix(3);
    let codes = ndarray::Array3::from_shape_fn((12, voca::NUM_STYLES, voca::CODE_DIM), |_| rng.uniform());
    let clip = CodeClip::new(codes, 12.0 / 60.0);
    let settings = BakeSettings { style: StyleMix::one_hot(2).unwrap(), ..Default::default() };
    for (name, targets) in [("code", MorphTargets::Code), ("arkit", MorphTargets::Arkit)] {
        let glb = clip_glb(&clip, &model, &head, &settings, &GlbOptions { targets, ..Default::default() }).unwrap();
        write_with_broken(&root, "glb", &format!("{name}.glb"), &glb);
        for all_styles in [false, true] {
            if all_styles && name == "arkit" {
                continue;
            }
            let curves = voca::curves::clip_curves(&clip, &model, &settings, targets, all_styles).unwrap();
            write_with_broken(&root, "vcurve", &format!("{name}{}.vcurve", if all_styles { "_all" } else { "" }), &curves);
        }
    }
    // style presets and ARKit mappings: the shipped ones, and hand-written edge cases
    for dir in [fuzz_dir().join("../assets/styles"), fuzz_dir().join("../assets/characters")] {
        let mut files: Vec<_> = std::fs::read_dir(&dir).into_iter().flatten().map(|e| e.unwrap().path()).collect();
        files.sort();
        for path in files {
            let name = path.file_name().unwrap().to_str().unwrap().to_string();
            let target = if name.ends_with(".style.ron") {
                "style"
            } else if name.ends_with(".arkit.ron") {
                "arkit"
            } else {
                continue;
            };
            write_with_broken(&root, target, &name, &std::fs::read(&path).unwrap());
        }
    }
    write(&root, "style", "zero.style.ron", b"(name: \"zero\", weights: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))");
    write(&root, "style", "huge.style.ron", b"(name: \"huge\", weights: (3.4e38, 3.4e38, 3.4e38, 3.4e38, 3.4e38, 3.4e38, 3.4e38, 3.4e38))");
    write(&root, "style", "nan.style.ron", b"(name: \"nan\", weights: (NaN, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))");
    write(&root, "style", "short.style.ron", b"(name: \"short\", weights: (1.0, 2.0))");
    write(&root, "style", "deep.style.ron", format!("{}{}", "(".repeat(300), ")".repeat(300)).as_bytes());
    write(&root, "arkit", "empty.arkit.ron", b"()");
    write(&root, "arkit", "escapes.arkit.ron", br#"(names: {"jawOpen": "Mouth\u{41}_Open", "mouthClose": "\"quoted\""})"#);
    write(&root, "arkit", "deep.arkit.ron", format!("(names: {}{})", "[".repeat(300), "]".repeat(300)).as_bytes());
    // VRM avatars: a small head with a VRMC_vrm extension, as .vrm and as glTF JSON
    let vrm = serde_json::json!({
        "specVersion": "1.0",
        "meta": {"name": "seed", "authors": ["voca"], "licenseUrl": "https://vrm.dev/licenses/1.0/"},
        "humanoid": {"humanBones": {"head": {"node": 1}, "leftEye": {"node": 3}}},
        "lookAt": {"type": "expression", "offsetFromHeadBone": [0.0, 0.05, 0.08], "rangeMapHorizontalOuter": {"inputMaxValue": 0.0, "outputScale": 1.0}},
        "expressions": {
            "preset": {
                "aa": {"morphTargetBinds": [{"node": 5, "index": 0, "weight": 1.0}, {"node": 5, "index": 1, "weight": 0.5}]},
                "blink": {"morphTargetBinds": [{"node": 5, "index": 1, "weight": 1.0}], "isBinary": true},
                "happy": {"morphTargetBinds": [{"node": 5, "index": 2, "weight": 0.8}], "overrideMouth": "blend", "overrideBlink": "block"}
            },
            "custom": {"jawOpen": {"morphTargetBinds": [{"node": 5, "index": 0, "weight": 1.0}]}}
        }
    });
    let toy = voca::export::head_glb(&head).unwrap();
    let avatar = voca::vrm::edit_glb_json(&toy, |j| {
        j["extensions"] = serde_json::json!({"VRMC_vrm": vrm.clone()});
        j["extensionsUsed"] = serde_json::json!(["VRMC_vrm"]);
    })
    .unwrap();
    write_with_broken(&root, "vrm", "toy.vrm", &avatar);
    let mut json = serde_json::json!({"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}, {"name": "head"}], "meshes": [{"primitives": [{"attributes": {}, "targets": [{}, {}]}]}]});
    let mut small = vrm.clone();
    small["humanoid"] = serde_json::json!({"humanBones": {"head": {"node": 1}}});
    small["expressions"] =
        serde_json::json!({"preset": {"oh": {"morphTargetBinds": [{"node": 0, "index": 1, "weight": 1e30}], "overrideMouth": "block"}}});
    json["extensions"] = serde_json::json!({"VRMC_vrm": small});
    write_with_broken(&root, "vrm", "small.gltf", &serde_json::to_vec(&json).unwrap());
    json["extensions"] = serde_json::json!({"VRM": {"specVersion": "0.0"}});
    write(&root, "vrm", "vrm0.gltf", &serde_json::to_vec(&json).unwrap());
    if write_in_place {
        println!("seeds written under fuzz/corpus/");
        return;
    }
    for target in TARGETS {
        let made = files(&root.join(target));
        let committed = files(&fuzz_dir().join("corpus").join(target));
        let names = |v: &[PathBuf]| v.iter().map(|p| p.file_name().unwrap().to_owned()).collect::<Vec<_>>();
        assert_eq!(names(&made), names(&committed), "fuzz/corpus/{target}: VOCA_WRITE_SEEDS=1 rewrites it");
        for (m, c) in made.iter().zip(&committed) {
            assert!(
                std::fs::read(m).unwrap() == std::fs::read(c).unwrap(),
                "{} differs from what the code writes: VOCA_WRITE_SEEDS=1 rewrites it",
                c.display()
            );
        }
    }
}
