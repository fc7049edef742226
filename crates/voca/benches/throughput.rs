//! Throughput of the core, as multiples of real time on one core.
//!
//! `cargo bench -p voca-core --bench throughput` prints, side by side in one run:
//! features alone, features + network to the codes of all 8 styles, and decoding codes to
//! vertices (style mix, linear decoder, head in zero pose, and with skinning); with the shipped
//! Whisper encoder, the same clips whole and streamed (`voca::stream`); and live streams (a
//! log-mel model reading 4 rows ahead) at 1, 10 and 50 streams (`-- live` runs only those).
//! The network is an untrained one of the paper's exact shape; speed does not depend on
//! the weights.

use std::hint::black_box;
use std::time::{Duration, Instant};

use voca::audio::AudioClip;
use voca::export::{BakeSettings, clip_vertices};
use voca::features::{ChunkPolicy, LogMel, LogMelConfig, WHISPER_TINY_EN, WHISPER_TINY_EN_FILE, WhisperEncoder, default_whisper_path};
use voca::head::{Pose, synthetic};
use voca::net::onnx::Precision;
use voca::net::{FrameWindows, ModelMeta, StyleMix, VocaModel, VocaWeights};
use voca::pipeline::Pipeline;
use voca::stream::{SpeechStream, StreamOptions};

fn speechlike(secs: f32) -> AudioClip {
    let n = (secs * 16000.0) as usize;
    let mut seed = 7u32;
    let samples = (0..n)
        .map(|i| {
            let t = i as f32 / 16000.0;
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
            let env = (0.5 + 0.5 * (std::f32::consts::TAU * 4.0 * t).sin()).powi(2);
            env * (0.3 * (std::f32::consts::TAU * 140.0 * t).sin() + 0.2 * (std::f32::consts::TAU * 900.0 * t).sin() + 0.1 * noise)
        })
        .collect();
    AudioClip::new(samples, 16000)
}

/// Median wall time of `f` over enough repetitions to fill about `budget`.
fn time<F: FnMut()>(budget: Duration, mut f: F) -> Duration {
    f(); // warm-up
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 5 || (start.elapsed() < budget && times.len() < 200) {
        let t = Instant::now();
        f();
        times.push(t.elapsed());
    }
    times.sort();
    times[times.len() / 2]
}

/// Medians of `a` and `b` run in turn, so that both see the same machine (shared machines
/// drift between one measurement and the next).
fn time_pair<A: FnMut(), B: FnMut()>(budget: Duration, mut a: A, mut b: B) -> (Duration, Duration) {
    a();
    b();
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    let start = Instant::now();
    while ta.len() < 5 || (start.elapsed() < 2 * budget && ta.len() < 200) {
        let t = Instant::now();
        a();
        ta.push(t.elapsed());
        let t = Instant::now();
        b();
        tb.push(t.elapsed());
    }
    ta.sort();
    tb.sort();
    (ta[ta.len() / 2], tb[tb.len() / 2])
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` passes nothing: run a short version
    let quick = !std::env::args().any(|a| a == "--bench");
    let budget = if quick { Duration::from_millis(200) } else { Duration::from_secs(3) };
    // `cargo bench -p voca-core --bench throughput -- live`: the live streams only
    if std::env::args().skip(1).any(|a| a == "live") {
        live(budget, quick, synthetic::generate(70, 72).vertex_count());
        return;
    }
    // `… -- whisper`: the Whisper encoder only, beside onnxruntime when it is installed
    if std::env::args().skip(1).any(|a| a == "whisper") {
        whisper(budget, quick, &synthetic::generate(70, 72));
        return;
    }
    let head = synthetic::generate(70, 72); // 5124 vertices, about FLAME's 5023
    let n = head.vertex_count();
    let model = bench_model(LogMel::NAME, 80, n);
    let pipeline = Pipeline::new(Box::new(LogMel::new(LogMelConfig::default())), model).expect("encoder matches");

    println!("voca core throughput, one thread, head of {n} vertices, log-mel 80 features");
    println!("{:<44} {:>8} {:>12} {:>14}", "stage", "clip s", "median ms", "× real time");
    for secs in [1.0f32, 5.0, 30.0] {
        let clip = speechlike(secs);
        let d = time(budget, || {
            black_box(pipeline.encoder.encode(&clip).unwrap());
        });
        row("features (log-mel)", secs, d);
        let features = pipeline.encoder.encode(&clip).unwrap();
        let windows = FrameWindows::from_features(&features);
        let d = time(budget, || {
            black_box(pipeline.model.codes(&windows).unwrap());
        });
        row("network, 8 styles in one batch", secs, d);
        let d = time(budget, || {
            black_box(pipeline.run(&clip).unwrap());
        });
        row("features + network → codes [T, 8, 50]", secs, d);
        let codes = pipeline.run(&clip).unwrap();
        let style = StyleMix::new(&[0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let d = time(budget, || {
            black_box(pipeline.model.decode_clip(&codes.mixed(&style)));
        });
        row("decode: mix + decoder → offsets [T, N, 3]", secs, d);
        let rest = BakeSettings { style, ..Default::default() };
        let d = time(budget, || {
            black_box(clip_vertices(&codes, &pipeline.model, &head, &rest).unwrap());
        });
        row("decode → vertices, zero pose", secs, d);
        let posed = BakeSettings { style, pose: Pose::jaw_open(0.1), ..Default::default() };
        let d = time(budget, || {
            black_box(clip_vertices(&codes, &pipeline.model, &head, &posed).unwrap());
        });
        row("decode → vertices, skinned (LBS)", secs, d);
        if quick {
            break;
        }
    }
    whisper(budget, quick, &head);
    live(budget, quick, n);
}

/// Live streams (`voca::stream::Live`): a log-mel model reading 4 rows ahead, 20 ms pushes;
/// CPU per stream with 1, 10 and 50 streams interleaved on one thread (as a game's frame loop
/// serves them), with their prosody and without, per-push cost, and the whole-line throughput
/// of the same model and of the prosody alone.
fn live(budget: Duration, quick: bool, n: usize) {
    let model = bench_model(LogMel::LIVE, 80, n);
    let pipeline = Pipeline::new(Box::new(LogMel::new(LogMelConfig::live())), model).expect("encoder matches");
    let look = voca::stream::live_lookahead_s(&pipeline.model);
    println!("live model (logmel80-live, window 4 rows ahead, the shipped live model's widths): look-ahead {:.0} ms", look * 1000.0);
    let secs = if quick { 2.0 } else { 10.0 };
    let clip = speechlike(secs);
    let native = || {
        black_box(pipeline.run(&clip).unwrap());
    };
    match bench_model_in(LogMel::LIVE, 80, n, voca::Runtime::Tract) {
        Some(model) => {
            let tract = Pipeline::new(Box::new(LogMel::new(LogMelConfig::live())), model).expect("encoder matches");
            let (d, dt) = time_pair(budget, native, || {
                black_box(tract.run(&clip).unwrap());
            });
            row("live: features + network → codes, whole line", secs, d);
            row("  the same, network in tract", secs, dt);
        }
        None => row("live: features + network → codes, whole line", secs, time(budget, native)),
    }
    // the same widths with the style in FC 1 only (`voca-train distil --style-at-fc1`): the
    // convolutions computed once for all 8 styles
    let shared = Pipeline::new(Box::new(LogMel::new(LogMelConfig::live())), bench_model_shared(n)).expect("encoder matches");
    let (d, ds) = time_pair(budget, native, || {
        black_box(shared.run(&clip).unwrap());
    });
    row("live: the same, style in the convolutions", secs, d);
    row("  style in FC 1 only: convolutions shared", secs, ds);
    // what finding the prosody adds, on the same line: whole (a bake) and as a stream
    let d = time(budget, || {
        black_box(voca::prosody::analyse(&clip, &voca::prosody::ProsodyConfig::default()));
    });
    row("prosody (energy, YIN pitch, accents), whole", secs, d);
    let plan = [(1usize, true), (1, false), (10, true), (50, true), (50, false)];
    streams(&pipeline, &clip, budget, quick, "live", &plan);
    // the shipped live model itself: its speech gate, seal (a detector on log-mel rows with a
    // hidden layer), labiodental and emotion layers run beside the network
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/voca-live.onnx");
    let model = VocaModel::load(&shipped).unwrap_or_else(|e| panic!("the shipped live model {}: {e}", shipped.display()));
    let pipeline = Pipeline::new(Box::new(LogMel::new(LogMelConfig::live())), model).expect("encoder matches");
    let d = time(budget, || {
        black_box(pipeline.run(&clip).unwrap());
    });
    row("shipped live model: codes, whole line", secs, d);
    streams(&pipeline, &clip, budget, quick, "shipped live model", &[(1, true), (50, true)]);
}

/// Streams of `pipeline`'s model interleaved on one thread, each pushed `clip` in 20 ms pieces:
/// CPU per stream, push p99 and slowest, and the end-to-end latency they give, for each
/// `(streams, prosody)` of `plan`.
fn streams(pipeline: &Pipeline, clip: &AudioClip, budget: Duration, quick: bool, name: &str, plan: &[(usize, bool)]) {
    let look = voca::stream::live_lookahead_s(&pipeline.model);
    let secs = clip.duration();
    let chunk = 320; // 20 ms
    // streams find the prosody as the plugin runs them, and without it for comparison
    for &(streams, prosody) in plan {
        if quick && streams > 10 {
            break;
        }
        // push times of the timed runs (the warm-up run, which plans the FFT and the network's
        // first batch, is left out)
        let mut pushes: Vec<Duration> = Vec::new();
        let mut run = 0usize;
        let d = time(budget, || {
            let mut all: Vec<SpeechStream> = (0..streams)
                .map(|_| SpeechStream::for_model(StreamOptions { prosody, ..Default::default() }, &pipeline.model).unwrap())
                .collect();
            for piece in clip.samples.chunks(chunk) {
                for s in &mut all {
                    let t = Instant::now();
                    black_box(s.push(pipeline, piece).unwrap());
                    if run > 0 {
                        pushes.push(t.elapsed());
                    }
                }
            }
            for s in &mut all {
                black_box(s.finish(pipeline).unwrap());
            }
            run += 1;
        });
        pushes.sort();
        let at = |q: f64| pushes.get(((pushes.len() as f64 * q) as usize).min(pushes.len().saturating_sub(1))).copied().unwrap_or_default();
        let (p99, slowest) = (at(0.99), pushes.last().copied().unwrap_or_default());
        let share = d.as_secs_f64() / f64::from(secs) / streams as f64;
        let latency = |push: Duration| (f64::from(look) + chunk as f64 / 16_000.0 + push.as_secs_f64()) * 1e3;
        println!(
            "{:<44} {:>8.1} {:>12.2} {:>13.2}%   push p99 {:.2} ms, slowest {:.2} ms of {}; latency ≤ {:.0} ms (p99), {:.0} ms (slowest)",
            format!("{name}: {streams} streams{}, 20 ms pushes, per stream", if prosody { "" } else { ", no prosody" }),
            secs,
            d.as_secs_f64() * 1e3 / streams as f64,
            100.0 * share,
            p99.as_secs_f64() * 1e3,
            slowest.as_secs_f64() * 1e3,
            pushes.len(),
            latency(p99),
            latency(slowest)
        );
    }
}

/// The Whisper encoder (shipped file) on clips of 1, 5 and 30 s, and with a 384-d network.
fn whisper(budget: Duration, quick: bool, head: &voca::head::HeadModel) {
    let Some(path) = default_whisper_path() else {
        println!("whisper-tiny.en: encoder file not found (assets/encoders/{WHISPER_TINY_EN_FILE}); skipped");
        return;
    };
    let enc = WhisperEncoder::load(&path).expect("shipped encoder loads");
    let model = bench_model(WHISPER_TINY_EN, 384, head.vertex_count());
    let pipeline = Pipeline::new(Box::new(enc), model).expect("encoder matches");
    println!(
        "whisper-tiny.en encoder (clips over {} frames in even chunks overlapping by at least {})",
        ChunkPolicy::default().chunk_frames,
        ChunkPolicy::default().overlap_frames
    );
    let enc = WhisperEncoder::load(&path).expect("shipped encoder loads");
    let bytes = std::fs::read(&path).expect("encoder file reads");
    // tract beside the native path, where the build has it (cargo feature `tract`)
    let tract = || WhisperEncoder::from_bytes_with(&bytes, "shipped", Some(voca::Runtime::Tract)).ok();
    let enc_tract = tract();
    let pipeline_tract = tract().and_then(|enc| {
        Pipeline::new(Box::new(enc), bench_model_in(WHISPER_TINY_EN, 384, head.vertex_count(), voca::Runtime::Tract)?).ok()
    });
    if enc_tract.is_none() {
        println!("tract: not built (cargo feature `tract`); the native rows only");
    }
    for secs in [1.0f32, 5.0, 30.0] {
        let clip = speechlike(secs);
        // the encoder alone on one log-mel input (at most Whisper's 30 s), as
        // tools/bench_onnxruntime.py times onnxruntime on the same file
        let frames = ((secs * 100.0).round() as usize).min(2998);
        let mel = ndarray::Array2::from_shape_fn((80, frames), |(b, t)| ((b * 7 + t * 13) % 17) as f32 * 0.05 - 0.4);
        let native = || {
            black_box(enc.encode_mel(&mel).unwrap());
        };
        if let Some(t) = &enc_tract {
            let (d, dt) = time_pair(budget, native, || {
                black_box(t.encode_mel(&mel).unwrap());
            });
            row(&format!("encoder alone (native), [1, 80, {frames}]"), secs, d);
            row(&format!("encoder alone (tract), [1, 80, {frames}]"), secs, dt);
            println!("  tract ÷ native: {:.2}", dt.as_secs_f64() / d.as_secs_f64());
        } else {
            row(&format!("encoder alone (native), [1, 80, {frames}]"), secs, time(budget, native));
        }
        let d = time(budget, || {
            black_box(pipeline.encoder.encode(&clip).unwrap());
        });
        row("features (whisper-tiny.en: log-mel + encoder)", secs, d);
        let native = || {
            black_box(pipeline.run(&clip).unwrap());
        };
        if let Some(t) = &pipeline_tract {
            let (d, dt) = time_pair(budget, native, || {
                black_box(t.run(&clip).unwrap());
            });
            row("whisper features + network → codes", secs, d);
            row("  the same, encoder and network in tract", secs, dt);
        } else {
            row("whisper features + network → codes", secs, time(budget, native));
        }
        // the same clip as a stream (0.1 s pieces, default options: 0.2 s steps over 3 s)
        let d = time(budget, || {
            let mut stream = SpeechStream::new(StreamOptions::default()).expect("default options");
            for piece in clip.samples.chunks(1600) {
                black_box(stream.push(&pipeline, piece).unwrap());
            }
            black_box(stream.finish(&pipeline).unwrap());
        });
        row("  the same, streamed (0.2 s steps over 3 s)", secs, d);
        if quick {
            break;
        }
    }
    onnxruntime_beside(&path, quick);
}

/// The same encoder file in onnxruntime, one thread (`tools/bench_onnxruntime.py`, with the
/// Python of `$VOCA_PYTHON` or `python3`), when onnxruntime is installed.
fn onnxruntime_beside(path: &std::path::Path, quick: bool) {
    let python = std::env::var("VOCA_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/bench_onnxruntime.py");
    let budget = if quick { "0.2" } else { "3" };
    let seconds = if quick { "1" } else { "1,5,30" };
    match std::process::Command::new(&python).arg(&script).arg(path).args(["--seconds", seconds, "--budget", budget]).output() {
        Ok(o) if o.status.success() => print!("{}", String::from_utf8_lossy(&o.stdout)),
        Ok(o) => println!("onnxruntime: not run ({python}: {})", String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("failed")),
        Err(e) => println!("onnxruntime: not run ({python}: {e})"),
    }
}

/// An untrained network of the paper's shape (speed does not depend on the weights).
fn bench_model(encoder: &str, feature_dim: usize, vertex_count: usize) -> VocaModel {
    bench_model_in(encoder, feature_dim, vertex_count, voca::Runtime::Native).expect("the native path runs every model")
}

/// The same, computed by `runtime` (`None`: tract is not built).
fn bench_model_in(encoder: &str, feature_dim: usize, vertex_count: usize, runtime: voca::Runtime) -> Option<VocaModel> {
    let meta = ModelMeta {
        encoder: encoder.into(),
        feature_dim,
        feature_fps: 50.0,
        vertex_count,
        styles: (0..8).map(|i| format!("style{i}")).collect(),
        arkit_names: (0..52).map(|i| format!("shape{i}")).collect(),
        has_jaw: true,
        head: "bench".into(),
        description: String::new(),
        // the live model reads 4 rows ahead, the others are centred
        window_ahead: if encoder == LogMel::LIVE { 4 } else { voca::net::CENTRED_AHEAD },
        // the live model is wider (assets/models/voca-live.onnx)
        widths: if encoder == LogMel::LIVE { voca::net::Widths { conv: [64, 64, 128, 128], fc1: 256 } } else { voca::net::VOCA_WIDTHS },
    };
    let bytes = VocaWeights::random(meta, 1).to_onnx(Precision::F16).expect("valid network");
    VocaModel::from_bytes_with(&bytes, "bench.onnx", runtime).ok()
}

/// The live shape's random network with its first convolution's style weights zero: its
/// convolutions are the same for every style, and run once for all 8.
fn bench_model_shared(vertex_count: usize) -> VocaModel {
    let model = bench_model(LogMel::LIVE, 80, vertex_count);
    let mut w = VocaWeights::random(model.meta().clone(), 1);
    w.clear_conv_style();
    let bytes = w.to_onnx(Precision::F16).expect("valid network");
    VocaModel::from_bytes(&bytes, "bench-shared.onnx").expect("the native path runs every model")
}

fn row(name: &str, secs: f32, d: Duration) {
    let ms = d.as_secs_f64() * 1e3;
    println!("{name:<44} {secs:>8.1} {ms:>12.3} {:>14.0}", secs as f64 / d.as_secs_f64());
}
