//! Streaming inference with the shipped model and encoder: the stream agrees with the whole clip
//! run at once, hands out every frame once, whatever the chunk sizes, and refuses bad input.

use std::path::PathBuf;

use ndarray::{Array2, Array3, Axis, concatenate};
use voca::audio::{AudioClip, AudioOptions};
use voca::net::{StyleMix, VocaModel};
use voca::pipeline::Pipeline;
use voca::stream::{SpeechStream, StreamError, StreamOptions};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn pipeline() -> Pipeline {
    Pipeline::for_model(VocaModel::load(root().join("assets/models/voca-default.onnx")).unwrap()).unwrap()
}

fn demo() -> AudioClip {
    AudioClip::load(root().join("assets/voice/demo.wav"), &AudioOptions::default()).unwrap()
}

/// Streams `samples` in chunks of `chunk` samples and returns every code handed out.
fn stream(p: &Pipeline, opts: StreamOptions, samples: &[f32], chunk: usize) -> (Array3<f32>, Vec<usize>) {
    let mut s = SpeechStream::new(opts).unwrap();
    let mut parts = Vec::new();
    let mut counts = Vec::new();
    for c in samples.chunks(chunk) {
        let out = s.push(p, c).unwrap();
        counts.push(out.len_of(Axis(0)));
        parts.push(out);
    }
    parts.push(s.finish(p).unwrap());
    let views: Vec<_> = parts.iter().map(|a| a.view()).collect();
    (concatenate(Axis(0), &views).unwrap(), counts)
}

/// The neutral style's lip-relevant motion: the decoded codes' offsets, flattened per frame.
fn motion(p: &Pipeline, codes: &Array3<f32>) -> Array2<f32> {
    let mixed = voca::anim::CodeClip::new(codes.clone(), 0.0).mixed(&StyleMix::default());
    let d = p.model.decode_clip(&mixed);
    let n = d.len_of(Axis(0));
    let len = d.len() / n.max(1);
    d.into_shape_with_order((n, len)).unwrap()
}

#[test]
fn a_streamed_line_agrees_with_the_whole_line_and_has_its_frames() {
    let p = pipeline();
    let clip = demo();
    let whole = p.run(&clip).unwrap().codes;
    let (streamed, counts) = stream(&p, StreamOptions::default(), &clip.samples, 3200);
    assert_eq!(streamed.dim(), whole.dim(), "a finished stream has the whole clip's frames");
    // frames come out as the audio comes in, not all at the end
    let during: usize = counts.iter().sum();
    assert!(during as f32 > 0.85 * whole.len_of(Axis(0)) as f32, "{during} of {} frames before finish", whole.len_of(Axis(0)));
    // the vertex motion: relative error over the line, and per-frame agreement
    let (a, b) = (motion(&p, &streamed), motion(&p, &whole));
    let err = (&a - &b).mapv(|v| v * v).sum().sqrt() / b.mapv(|v| v * v).sum().sqrt();
    println!("relative motion error, streamed against whole: {err:.4}");
    assert!(err < 0.15, "relative error {err}");
    // the first frame comes out as soon as the stated delay of audio is in
    let mut s = SpeechStream::new(StreamOptions::default()).unwrap();
    let delay = (s.delay_s() * 16_000.0).round() as usize;
    assert_eq!(s.push(&p, &clip.samples[..delay - 1]).unwrap().len_of(Axis(0)), 0);
    assert!(s.push(&p, &clip.samples[delay - 1..delay]).unwrap().len_of(Axis(0)) > 0, "a frame after {} s", s.delay_s());
}

#[test]
fn the_codes_do_not_depend_on_how_the_audio_is_cut() {
    let p = pipeline();
    let clip = demo();
    let samples = &clip.samples[..16_000 * 3];
    let (a, _) = stream(&p, StreamOptions::default(), samples, 1_000);
    let (b, _) = stream(&p, StreamOptions::default(), samples, 7_777);
    let (c, _) = stream(&p, StreamOptions::default(), samples, samples.len());
    assert_eq!(a, b);
    assert_eq!(a, c);
}

#[test]
fn a_stream_at_a_synthesisers_rate_agrees_with_the_same_audio_at_16_khz() {
    // TTS engines often speak at 22.05 or 24 kHz: each step resamples its own window
    let p = pipeline();
    let clip = demo();
    let at16 = &clip.samples[..16_000 * 3];
    let (reference, _) = stream(&p, StreamOptions::default(), at16, 1_600);
    for rate in [22_050u32, 24_000, 48_000] {
        let samples = voca::audio::resample(at16, 16_000, rate);
        let opts = StreamOptions { sample_rate: rate, ..Default::default() };
        let (codes, _) = stream(&p, opts, &samples, rate as usize / 10);
        assert_eq!(codes.dim(), reference.dim(), "{rate} Hz: the same frames");
        let err = (&codes - &reference).mapv(|v| v * v).sum().sqrt() / reference.mapv(|v| v * v).sum().sqrt();
        println!("{rate} Hz against 16 kHz: relative code error {err:.4}");
        assert!(err < 0.01, "{rate} Hz: relative code error {err}");
        // and the chunking still does not matter
        let (again, _) = stream(&p, opts, &samples, 5_000);
        assert_eq!(again, codes, "{rate} Hz");
    }
}

#[test]
fn a_long_stream_keeps_a_bounded_window_and_stays_in_step() {
    // 30 s of speech (the demo line five times): frames keep their place in time
    let p = pipeline();
    let clip = demo();
    let long: Vec<f32> = (0..5).flat_map(|_| clip.samples.iter().copied()).collect();
    let mut s = SpeechStream::new(StreamOptions::default()).unwrap();
    let mut emitted = 0;
    for c in long.chunks(4_000) {
        emitted += s.push(&p, c).unwrap().len_of(Axis(0));
        // never ahead of the audio, never behind it by more than the stated delay
        let t = s.seconds_received();
        assert!(emitted as f32 / 60.0 <= t + 1e-3, "{emitted} frames after {t} s");
        assert!(emitted as f32 / 60.0 >= t - s.delay_s() - 4_000.0 / 16_000.0 - 1.0 / 60.0, "{emitted} frames after {t} s");
    }
    emitted += s.finish(&p).unwrap().len_of(Axis(0));
    assert_eq!(emitted, voca::net::frame_count(long.len() as f32 / 16_000.0));
}

#[test]
fn bad_input_and_bad_options_are_refused_clearly() {
    let p = pipeline();
    let mut s = SpeechStream::new(StreamOptions::default()).unwrap();
    s.push(&p, &[0.0; 100]).unwrap();
    let err = s.push(&p, &[0.1, f32::NAN]).unwrap_err();
    assert!(matches!(err, StreamError::NotFinite { index: 101, .. }), "{err}");
    assert!(err.to_string().contains("sample 101"), "{err}");
    // the refused chunk left nothing behind: the stream goes on
    assert!((s.seconds_received() - 100.0 / 16_000.0).abs() < 1e-9);
    s.push(&p, &[0.0; 100]).unwrap();
    assert!(s.finish(&p).is_ok());
    assert!(matches!(s.push(&p, &[0.0]), Err(StreamError::Finished)));
    assert!(matches!(s.finish(&p), Err(StreamError::Finished)));
    // an empty stream has no frames
    let mut e = SpeechStream::new(StreamOptions::default()).unwrap();
    assert_eq!(e.finish(&p).unwrap().len_of(Axis(0)), 0);
    // options that cannot work
    for bad in [
        StreamOptions { lookahead_s: 0.05, ..Default::default() },
        StreamOptions { context_s: 0.6, ..Default::default() },
        StreamOptions { hop_s: f32::NAN, ..Default::default() },
        StreamOptions { sample_rate: 0, ..Default::default() },
        StreamOptions { sample_rate: 22_051, ..Default::default() },
    ] {
        let err = SpeechStream::new(bad).unwrap_err();
        assert!(matches!(err, StreamError::Options(_)), "{bad:?}: {err}");
    }
}

/// Resident and peak memory of this process, kB (`VmRSS`, `VmHWM` from /proc/self/status).
fn memory_kb() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status.lines().find(|l| l.starts_with(name)).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()).unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// An hour of speech (the demo line over and over) pushed in chunks of random size, as a voice
/// chat delivers it: every frame is handed out once, frame `j` at `j / 60` s, and memory stays
/// flat. Minutes of CPU, so run by hand, in release:
/// `cargo test --release -p voca-core --test stream an_hour -- --ignored --nocapture`.
#[test]
#[ignore = "an hour of audio: minutes of CPU"]
fn an_hour_long_stream_keeps_memory_flat_and_every_frame_in_its_place() {
    let p = pipeline();
    let clip = demo();
    let total = 3600 * 16_000usize;
    let mut s = SpeechStream::new(StreamOptions::default()).unwrap();
    let mut rng = voca::net::SplitMix(7);
    let (mut pushed, mut emitted) = (0usize, 0usize);
    let mut chunk = Vec::new();
    let mut checkpoints = vec![60usize, 600, 3600];
    let mut report = Vec::new();
    let start = std::time::Instant::now();
    while pushed < total {
        let n = (1 + (rng.next_u64() % 16_000) as usize).min(total - pushed);
        chunk.clear();
        chunk.extend((pushed..pushed + n).map(|i| clip.samples[i % clip.samples.len()]));
        let out = s.push(&p, &chunk).unwrap();
        pushed += n;
        emitted += out.len_of(Axis(0));
        // the frames handed out so far are exactly those whose time has come: frame j at j/60 s
        assert_eq!(emitted, s.frames_emitted());
        let t = pushed as f64 / 16_000.0;
        assert!(emitted as f64 / 60.0 <= t + 1e-6, "{emitted} frames after {t} s");
        assert!(
            emitted as f64 / 60.0 >= t - f64::from(s.delay_s()) - n as f64 / 16_000.0 - 0.2 - 1.0 / 60.0,
            "{emitted} frames after {t} s"
        );
        if checkpoints.first().is_some_and(|&c| t >= c as f64) {
            let (rss, peak) = memory_kb();
            report.push((checkpoints.remove(0), rss, peak));
            println!(
                "{:>5} s of audio: RSS {} MB, peak {} MB, {:.0} s of wall time so far",
                t as u64,
                rss / 1024,
                peak / 1024,
                start.elapsed().as_secs_f64()
            );
        }
    }
    emitted += s.finish(&p).unwrap().len_of(Axis(0));
    assert_eq!(emitted, voca::net::frame_count(total as f32 / 16_000.0));
    let (_, peak_1) = (report[0].1, report[0].2);
    let peak_60 = report[2].2;
    assert!(peak_60 <= peak_1 + 32 * 1024, "peak memory grew from {peak_1} kB at 1 min to {peak_60} kB at 60 min");
}

/// A live model (frame-local log-mel, a window 3 rows ahead) with random weights and a gate.
fn live_pipeline() -> Pipeline {
    use voca::net::{ModelMeta, SpeechGate, VocaWeights, onnx::Precision};
    let meta = ModelMeta {
        encoder: voca::features::LogMel::LIVE.into(),
        feature_dim: 80,
        feature_fps: 100.0,
        vertex_count: 6,
        styles: (0..8).map(|i| format!("s{i}")).collect(),
        arkit_names: Vec::new(),
        has_jaw: false,
        head: "test".into(),
        description: String::new(),
        window_ahead: 3,
        widths: voca::net::VOCA_WIDTHS,
    };
    let mut w = VocaWeights::random(meta, 11);
    w.gate = Some(SpeechGate {
        weight: (0..80).map(|k| if k < 40 { 0.05 } else { -0.02 }).collect(),
        bias: 0.3,
        rest: vec![0.0; 50],
        low: 0.2,
        high: 0.8,
        description: String::new(),
    });
    let model = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "live.onnx").unwrap();
    Pipeline::for_model(model).unwrap()
}

#[test]
fn a_live_stream_is_incremental_and_equals_the_whole_line() {
    let p = live_pipeline();
    let clip = demo();
    let whole = p.run(&clip).unwrap().codes;
    let look = voca::stream::live_lookahead_s(&p.model);
    assert!(look <= 0.1, "look-ahead {look} s");
    for chunk in [1, 160, 333, 4000] {
        let mut s = SpeechStream::new(StreamOptions::default()).unwrap();
        let mut parts = Vec::new();
        let mut pushed = 0usize;
        for c in clip.samples.chunks(chunk) {
            parts.push(s.push(&p, c).unwrap());
            pushed += c.len();
            assert!(s.is_live());
            // every frame whose look-ahead is in has been handed out
            let t = pushed as f32 / 16_000.0;
            let due = ((t - look) * 60.0).floor().max(0.0) as usize;
            assert!(s.frames_emitted() + 1 >= due, "chunk {chunk}: {} frames at {t} s, {due} due", s.frames_emitted());
        }
        parts.push(s.finish(&p).unwrap());
        let views: Vec<_> = parts.iter().map(|a| a.view()).collect();
        let streamed = concatenate(Axis(0), &views).unwrap();
        assert_eq!(streamed.dim(), whole.dim(), "chunk {chunk}");
        let worst = (&streamed - &whole).iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(worst < 1e-5, "chunk {chunk}: the stream differs from the whole line by {worst}");
    }
}

#[test]
fn a_live_stream_at_22050_hz_agrees_with_the_whole_line() {
    let p = live_pipeline();
    let clip = demo();
    let resampled = voca::audio::resample(&clip.samples, 16_000, 22_050);
    // the whole line as a file at 22.05 kHz is read: resampled to 16 kHz at once
    let whole = p.run(&AudioClip::new(voca::audio::resample(&resampled, 22_050, 16_000), 16_000)).unwrap().codes;
    let opts = StreamOptions { sample_rate: 22_050, ..StreamOptions::default() };
    let mut s = SpeechStream::new(opts).unwrap();
    let mut parts = Vec::new();
    for c in resampled.chunks(441) {
        parts.push(s.push(&p, c).unwrap());
    }
    parts.push(s.finish(&p).unwrap());
    let views: Vec<_> = parts.iter().map(|a| a.view()).collect();
    let streamed = concatenate(Axis(0), &views).unwrap();
    assert_eq!(streamed.dim(), whole.dim());
    let scale = whole.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let worst = (&streamed - &whole).iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(worst < 1e-2 * scale, "a 22.05 kHz stream differs from the whole line by {worst} (codes up to {scale})");
}

#[test]
fn the_shipped_live_model_streams_89_ms_behind_the_sound_and_rests_in_silence() {
    let model = VocaModel::load(root().join("assets/models/voca-live.onnx")).unwrap();
    assert!(voca::stream::is_live(&model));
    assert!(model.meta().window_ahead == 4 && model.gate().is_some() && model.seal().is_some(), "{:?}", model.meta());
    let look = voca::stream::live_lookahead_s(&model);
    assert!((look - 0.0892).abs() < 1e-3, "look-ahead {look} s");
    let p = Pipeline::for_model(model).unwrap();
    // the demo line in 20 ms pieces: the whole line's codes
    let clip = demo();
    let whole = p.run(&clip).unwrap().codes;
    let (streamed, counts) = stream(&p, StreamOptions::default(), &clip.samples, 320);
    assert_eq!(streamed.dim(), whole.dim());
    let worst = (&streamed - &whole).iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(worst < 1e-5, "{worst}");
    assert!(counts.iter().sum::<usize>() + 6 >= whole.len_of(Axis(0)), "all but the look-ahead's frames come before finish");
    // two seconds of digital silence decode to the rest face (the gate's rest code)
    let silence = stream(&p, StreamOptions::default(), &vec![0.0; 32_000], 320).0;
    let rest = Array3::from_shape_fn(silence.dim(), |(_, _, c)| p.model.gate().unwrap().rest[c]);
    let off = (&silence - &rest).iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(off < 1e-4, "silence is {off} from the rest code");
}

/// The demo line streamed in pushes of `chunk`: the codes and poses handed out after each push
/// (their counts), and the finished stream's prosody.
fn stream_prosody(p: &Pipeline, chunk: usize) -> (Vec<(usize, usize)>, Vec<voca::prosody::ProsodyPose>, voca::prosody::Prosody) {
    let clip = demo();
    let mut s = SpeechStream::for_model(StreamOptions::default(), &p.model).unwrap();
    let (mut counts, mut poses) = (Vec::new(), Vec::new());
    let (mut codes, mut frames) = (0usize, 0usize);
    for c in clip.samples.chunks(chunk) {
        codes += s.push(p, c).unwrap().len_of(Axis(0));
        let new = s.take_poses();
        frames += new.len();
        poses.extend(new);
        counts.push((codes, frames));
    }
    codes += s.finish(p).unwrap().len_of(Axis(0));
    poses.extend(s.take_poses());
    counts.push((codes, poses.len()));
    (counts, poses, s.prosody().unwrap())
}

#[test]
fn a_stream_hands_out_each_frames_nod_with_its_code_and_nods_as_the_whole_line_does() {
    let whole = voca::prosody::analyse(&demo(), &voca::prosody::ProsodyConfig::default());
    let live = Pipeline::for_model(VocaModel::load(root().join("assets/models/voca-live.onnx")).unwrap()).unwrap();
    for (name, p) in [("whisper", pipeline()), ("live", live)] {
        let (counts, poses, prosody) = stream_prosody(&p, 320);
        // a pose for every code, push by push: the face never waits for its nod
        for (k, (codes, frames)) in counts.iter().enumerate() {
            assert_eq!(codes, frames, "{name}: push {k}");
        }
        assert_eq!(poses, prosody.poses, "{name}: the poses handed out are the finished stream's");
        assert_eq!(poses.len(), whole.frames());
        // however the audio is cut
        let (_, again, _) = stream_prosody(&p, 7_777);
        assert_eq!(again, poses, "{name}");
        // the whole line's accents after the speaker's first 0.75 s of speech, each with a
        // bump of the stream's within 0.3 s after it
        let first_speech = whole.speech.iter().position(|s| *s).unwrap() as f32 / 60.0;
        let due: Vec<f32> = whole.accents.iter().map(|a| a.time).filter(|t| *t > first_speech + 1.0).collect();
        let found = due.iter().filter(|t| prosody.accents.iter().any(|a| a.time >= **t - 0.05 && a.time <= **t + 0.3)).count();
        let stray =
            prosody.accents.iter().filter(|a| !whole.accents.iter().any(|w| a.time >= w.time - 0.05 && a.time <= w.time + 0.3)).count();
        println!(
            "{name}: look-ahead {:.3} s, whole line {} accents ({} due), stream {} accents, {found} of them found, {stray} stray; shift {:?}",
            SpeechStream::for_model(StreamOptions::default(), &p.model).unwrap().lookahead_s(),
            whole.accents.len(),
            due.len(),
            prosody.accents.len(),
            prosody.accents.iter().map(|a| a.time).collect::<Vec<_>>()
        );
        assert!(found * 4 >= due.len() * 3, "{name}: {found} of {} accents found", due.len());
        assert!(stray * 4 <= prosody.accents.len(), "{name}: {stray} of {} accents not the whole line's", prosody.accents.len());
    }
}

#[test]
fn a_one_style_run_gives_that_style_bit_for_bit_and_the_neutral_face_elsewhere() {
    // both shipped models (gate, seal and labiodental layers included) on the demo line
    let live = Pipeline::for_model(VocaModel::load(root().join("assets/models/voca-live.onnx")).unwrap()).unwrap();
    let clip = demo();
    for (name, p) in [("live", live), ("whisper", pipeline())] {
        let all = p.run(&clip).unwrap();
        let mut mixes: Vec<StyleMix> = (0..8).map(|k| StyleMix::one_hot(k).unwrap()).collect();
        mixes.push(StyleMix::new(&[0.0, 0.3, 0.0, 0.0, 0.7, 0.0, 0.0, 0.0]).unwrap());
        for mix in &mixes {
            let one = p.run_style(&clip, mix).unwrap();
            assert_eq!(one.frames(), all.frames());
            assert_eq!(one.mixed(mix), all.mixed(mix), "{name}: {:?}", mix.weights());
            // each style the mix weighs is the full run's, the others are the neutral face
            for k in 0..8 {
                let style = one.codes.slice(ndarray::s![.., k, ..]);
                if mix.weights()[k] > 0.0 {
                    assert_eq!(style, all.codes.slice(ndarray::s![.., k, ..]), "{name}: style {k}");
                } else {
                    assert!(style.iter().all(|c| *c == 0.0), "{name}: style {k}");
                }
            }
        }
        // a mix of every style is the full run
        let even = StyleMix::new(&[1.0; 8]).unwrap();
        assert_eq!(p.run_style(&clip, &even).unwrap(), all, "{name}");
    }
}
