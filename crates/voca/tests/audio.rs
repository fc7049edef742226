//! Tests of `voca::audio`: decoding every supported format, the error for each kind of bad
//! input, robustness against garbage, and properties of the resampler.
//!
//! The fixtures in `tests/fixtures/audio/` come from `tools/make_audio_fixtures.sh`: each is a
//! 1 kHz sine at half of full scale (in channel 0 only for the multichannel files).

use std::io::Cursor;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use voca::audio::{AudioClip, AudioError, AudioOptions, resample};

const TONE_HZ: f32 = 1000.0;
const TONE_AMP: f32 = 0.5;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/audio").join(name)
}

fn fixture_bytes(name: &str) -> Vec<u8> {
    std::fs::read(fixture(name)).unwrap_or_else(|e| panic!("cannot read fixture {name}: {e}"))
}

fn opts() -> AudioOptions {
    AudioOptions::default()
}

/// Frequency of the strongest component between 100 Hz and 0.95 × Nyquist, by a Goertzel scan
/// of the Hann-windowed clip in 2 Hz steps.
fn dominant_frequency(samples: &[f32], rate: u32) -> f32 {
    let n = samples.len();
    let windowed: Vec<f64> = samples
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos();
            f64::from(s) * w
        })
        .collect();
    let power = |f: f64| {
        let coeff = 2.0 * (2.0 * std::f64::consts::PI * f / f64::from(rate)).cos();
        let (mut s1, mut s2) = (0.0, 0.0);
        for &x in &windowed {
            let s0 = x + coeff * s1 - s2;
            s2 = s1;
            s1 = s0;
        }
        s1 * s1 + s2 * s2 - coeff * s1 * s2
    };
    let top = (f64::from(rate) / 2.0 * 0.95) as u32;
    (100..top).step_by(2).map(|f| (f, power(f64::from(f)))).max_by(|a, b| a.1.total_cmp(&b.1)).map_or(0.0, |(f, _)| f as f32)
}

/// RMS over the middle 80 % of the clip (away from onset transients).
fn interior_rms(samples: &[f32]) -> f32 {
    let lo = samples.len() / 10;
    let hi = samples.len() - lo;
    let sum: f64 = samples[lo..hi].iter().map(|&s| f64::from(s) * f64::from(s)).sum();
    (sum / (hi - lo) as f64).sqrt() as f32
}

/// Checks a decoded tone: 16 kHz mono, `seconds` long (± `tolerance` s), 1 kHz, and an
/// amplitude of `amp` (± `amp_tolerance`, relative).
fn check_tone(clip: &AudioClip, seconds: f32, tolerance: f32, amp: f32, amp_tolerance: f32) {
    assert_eq!(clip.sample_rate, voca::SAMPLE_RATE);
    assert_eq!(clip.len(), clip.samples.len());
    assert!(!clip.is_empty());
    assert!((clip.duration() - seconds).abs() <= tolerance, "duration {} s, expected {seconds} s ± {tolerance}", clip.duration());
    let f = dominant_frequency(&clip.samples, clip.sample_rate);
    assert!((f - TONE_HZ).abs() <= 10.0, "dominant frequency {f} Hz, expected {TONE_HZ} Hz");
    let rms = interior_rms(&clip.samples);
    let want = amp / std::f32::consts::SQRT_2;
    assert!((rms - want).abs() <= want * amp_tolerance, "rms {rms}, expected {want} (amplitude {amp})");
    assert!(clip.samples.iter().all(|s| s.is_finite() && s.abs() <= 1.0));
}

/// Loads a fixture both from its path and from its bytes, checks they agree, checks the tone.
fn check_fixture(name: &str, seconds: f32, amp: f32) {
    check_fixture_with(name, seconds, 0.001, amp, 0.03);
}

fn check_fixture_with(name: &str, seconds: f32, tolerance: f32, amp: f32, amp_tolerance: f32) {
    let clip = AudioClip::load(fixture(name), &opts()).unwrap_or_else(|e| panic!("{e}"));
    check_tone(&clip, seconds, tolerance, amp, amp_tolerance);
    let ext = Path::new(name).extension().and_then(|e| e.to_str());
    let from_bytes = AudioClip::from_bytes(&fixture_bytes(name), ext, &opts()).unwrap();
    assert_eq!(clip, from_bytes, "{name}: load and from_bytes differ");
    let no_hint = AudioClip::from_bytes(&fixture_bytes(name), None, &opts()).unwrap();
    assert_eq!(clip, no_hint, "{name}: the format must be recognised without a hint");
}

/// A WAV file in memory, written by hound.
fn wav_bytes<S: hound::Sample + Copy>(spec: hound::WavSpec, samples: &[S]) -> Vec<u8> {
    let mut cursor = Cursor::new(Vec::new());
    let mut writer = hound::WavWriter::new(&mut cursor, spec).unwrap();
    for &s in samples {
        writer.write_sample(s).unwrap();
    }
    writer.finalize().unwrap();
    cursor.into_inner()
}

fn spec(channels: u16, sample_rate: u32, bits: u16, float: bool) -> hound::WavSpec {
    hound::WavSpec {
        channels,
        sample_rate,
        bits_per_sample: bits,
        sample_format: if float { hound::SampleFormat::Float } else { hound::SampleFormat::Int },
    }
}

fn sine(rate: u32, seconds: f32, amp: f32) -> Vec<f32> {
    let n = (rate as f32 * seconds).round() as usize;
    (0..n).map(|i| amp * (2.0 * std::f32::consts::PI * TONE_HZ * i as f32 / rate as f32).sin()).collect()
}

/// Writes `bytes` to a temporary file called `name` and loads it.
fn load_temp(name: &str, bytes: &[u8], opts: &AudioOptions) -> Result<AudioClip, AudioError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    let result = AudioClip::load(&path, opts);
    if let Err(e) = &result {
        assert_eq!(e.file(), path.display().to_string());
        assert!(e.to_string().starts_with(&path.display().to_string()), "{e}");
    }
    result
}

// ---------------------------------------------------------------------------------------------
// Formats (files made by sox and ffmpeg)

#[test]
fn wav_pcm_u8() {
    check_fixture("pcm_u8_16k.wav", 0.5, TONE_AMP);
}

#[test]
fn wav_pcm_s16() {
    check_fixture("pcm_s16_16k.wav", 0.5, TONE_AMP);
}

#[test]
fn wav_pcm_s24() {
    check_fixture("pcm_s24_16k.wav", 0.4, TONE_AMP);
}

#[test]
fn wav_pcm_s32() {
    check_fixture("pcm_s32_8k.wav", 0.5, TONE_AMP);
}

#[test]
fn wav_float32() {
    check_fixture("pcm_f32_8k.wav", 0.5, TONE_AMP);
}

#[test]
fn wav_float64() {
    check_fixture("pcm_f64_8k.wav", 0.25, TONE_AMP);
}

#[test]
fn wav_float64_three_channels() {
    check_fixture("pcm_f64_3ch_8k.wav", 0.1, TONE_AMP / 3.0);
}

#[test]
fn wav_mulaw() {
    check_fixture("mulaw_8k.wav", 0.5, TONE_AMP);
}

#[test]
fn wav_alaw() {
    check_fixture("alaw_8k.wav", 0.5, TONE_AMP);
}

/// IMA ADPCM stores whole blocks of 2041 samples (here 1024 bytes each); the encoder pads the
/// last block, and the header (even its `fact` chunk) counts the padding. So the clip may be up
/// to one block (0.128 s at 16 kHz) longer than the 0.5 s tone.
#[test]
fn wav_ima_adpcm() {
    let clip = AudioClip::load(fixture("ima_adpcm_16k.wav"), &opts()).unwrap();
    assert!(clip.duration() >= 0.5 && clip.duration() <= 0.5 + 2041.0 / 16000.0);
    let tone = AudioClip::new(clip.samples[..8000].to_vec(), clip.sample_rate);
    check_tone(&tone, 0.5, 0.001, TONE_AMP, 0.1);
}

#[test]
fn wav_stereo_is_averaged() {
    // The tone is in the left channel only, so the mono mix has half its amplitude.
    check_fixture("stereo_s16_16k.wav", 0.25, TONE_AMP / 2.0);
}

#[test]
fn wav_six_channels_are_averaged() {
    check_fixture("6ch_s16_8k.wav", 0.2, TONE_AMP / 6.0);
}

#[test]
fn wav_8_khz() {
    check_fixture("pcm_s16_8k.wav", 0.5, TONE_AMP);
}

#[test]
fn wav_44_1_khz() {
    check_fixture("pcm_s16_44k.wav", 0.2, TONE_AMP);
}

#[test]
fn wav_192_khz() {
    check_fixture("pcm_s16_192k.wav", 0.05, TONE_AMP);
}

#[test]
fn ogg_vorbis() {
    check_fixture_with("tone_vorbis_44k.ogg", 0.5, 0.001, TONE_AMP, 0.1);
}

/// LAME writes its encoder delay and padding into the Info tag and symphonia trims them, so the
/// length comes out exact here. Without that tag an MP3 decodes up to one frame (1152 samples,
/// 26 ms at 44.1 kHz) long at each end; the tolerance allows one frame.
#[test]
fn mp3() {
    check_fixture_with("tone_44k.mp3", 0.5, 1152.0 / 44100.0, TONE_AMP, 0.1);
}

#[test]
fn flac_16_bit() {
    check_fixture("tone_16k.flac", 0.5, TONE_AMP);
}

#[test]
fn flac_24_bit_48_khz() {
    check_fixture("tone_s24_48k.flac", 0.15, TONE_AMP);
}

#[test]
fn format_is_recognised_from_content_not_name() {
    let bytes = fixture_bytes("tone_16k.flac");
    let clip = load_temp("voice.wav", &bytes, &opts()).unwrap();
    check_tone(&clip, 0.5, 0.001, TONE_AMP, 0.03);
    let clip = AudioClip::from_bytes(&bytes, Some(".xyz"), &opts()).unwrap();
    check_tone(&clip, 0.5, 0.001, TONE_AMP, 0.03);
}

// ---------------------------------------------------------------------------------------------
// WAV written in the test with hound

#[test]
fn hound_written_sample_rates() {
    for rate in [8_000, 11_025, 16_000, 22_050, 24_000, 32_000, 48_000, 96_000] {
        let tone = sine(rate, 0.3, TONE_AMP);
        let pcm: Vec<i16> = tone.iter().map(|&s| (s * 32767.0).round() as i16).collect();
        let bytes = wav_bytes(spec(1, rate, 16, false), &pcm);
        let clip = AudioClip::from_bytes(&bytes, Some("wav"), &opts()).unwrap();
        check_tone(&clip, 0.3, 0.001, TONE_AMP, 0.03);
        assert_eq!(clip.len(), expected_len(tone.len(), rate, 16_000), "{rate} Hz");
    }
}

#[test]
fn hound_written_bit_depths() {
    let rate = 16_000;
    let tone = sine(rate, 0.25, TONE_AMP);
    for bits in [8u16, 16, 24, 32] {
        let full = f64::from((1u32 << (bits - 1)) - 1) as f32;
        let pcm: Vec<i32> = tone.iter().map(|&s| (s * full).round() as i32).collect();
        let bytes = wav_bytes(spec(1, rate, bits, false), &pcm);
        let clip = AudioClip::from_bytes(&bytes, None, &opts()).unwrap();
        check_tone(&clip, 0.25, 0.001, TONE_AMP, 0.03);
        let max_err = clip.samples.iter().zip(&tone).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(max_err <= 2.0 / full + 1e-6, "{bits} bits: error {max_err}");
    }
    let bytes = wav_bytes(spec(1, rate, 32, true), &tone);
    let clip = AudioClip::from_bytes(&bytes, None, &opts()).unwrap();
    assert_eq!(clip.samples, tone, "32-bit float at the target rate is copied exactly");
}

#[test]
fn hound_written_channels_are_averaged() {
    let tone = sine(16_000, 0.25, TONE_AMP);
    for channels in [2u16, 3, 4, 6, 8] {
        // Channel c holds the tone scaled by c (0, 1, 2, ...): the average is tone · (C − 1) / 2.
        let interleaved: Vec<f32> = tone.iter().flat_map(|&s| (0..channels).map(move |c| s * f32::from(c) / f32::from(channels))).collect();
        let bytes = wav_bytes(spec(channels, 16_000, 32, true), &interleaved);
        let clip = AudioClip::from_bytes(&bytes, None, &opts()).unwrap();
        let gain = (f32::from(channels) - 1.0) / 2.0 / f32::from(channels);
        assert_eq!(clip.len(), tone.len());
        for (got, &s) in clip.samples.iter().zip(&tone) {
            assert!((got - s * gain).abs() < 1e-6, "{channels} channels");
        }
    }
}

#[test]
fn from_interleaved_mixes_and_resamples() {
    let tone = sine(48_000, 0.5, TONE_AMP);
    let stereo: Vec<f32> = tone.iter().flat_map(|&s| [s, s]).collect();
    let clip = AudioClip::from_interleaved(&stereo, 2, 48_000, &opts()).unwrap();
    check_tone(&clip, 0.5, 0.001, TONE_AMP, 0.03);
    assert_eq!(clip.len(), 8000);

    let custom = AudioOptions { target_rate: 22_050, ..opts() };
    let clip = AudioClip::from_interleaved(&tone, 1, 48_000, &custom).unwrap();
    assert_eq!(clip.sample_rate, 22_050);
    assert_eq!(clip.len(), 11_025);
}

#[test]
fn clip_basics() {
    let clip = AudioClip::new(vec![0.0; 8000], 16_000);
    assert_eq!(clip.len(), 8000);
    assert!(!clip.is_empty());
    assert!((clip.duration() - 0.5).abs() < 1e-6);
    assert!(AudioClip::new(Vec::new(), 16_000).is_empty());
    assert_eq!(AudioClip::new(vec![0.0; 10], 0).duration(), 0.0);
    let o = AudioOptions::default();
    assert_eq!(o.max_seconds, 600.0);
    assert_eq!(o.target_rate, voca::SAMPLE_RATE);
}

// ---------------------------------------------------------------------------------------------
// Bad input: one test per error

#[test]
fn empty_file_is_empty() {
    let err = load_temp("empty.wav", &[], &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Empty { .. }), "{err:?}");
    let err = AudioClip::from_bytes(&[], Some("wav"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Empty { .. }), "{err:?}");
    assert!(err.to_string().starts_with("<memory>: "), "{err}");
}

#[test]
fn truncated_wav_is_truncated() {
    let bytes = fixture_bytes("pcm_s16_16k.wav");
    let half = &bytes[..bytes.len() / 2];
    let err = load_temp("half.wav", half, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Truncated { .. }), "{err:?}");
    let err = AudioClip::from_bytes(half, Some("wav"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Truncated { .. }), "{err:?}");
    // Cut inside the header.
    let err = AudioClip::from_bytes(&bytes[..30], None, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Truncated { .. }), "{err:?}");
}

#[test]
fn truncated_symphonia_wav_is_truncated() {
    for name in ["pcm_f64_8k.wav", "mulaw_8k.wav"] {
        let bytes = fixture_bytes(name);
        let err = AudioClip::from_bytes(&bytes[..bytes.len() / 2], None, &opts()).unwrap_err();
        assert!(matches!(err, AudioError::Truncated { .. }), "{name}: {err:?}");
    }
}

#[test]
fn truncated_ogg_is_truncated() {
    let bytes = fixture_bytes("tone_vorbis_44k.ogg");
    for cut in [bytes.len() / 2, bytes.len() * 9 / 10] {
        let err = load_temp("cut.ogg", &bytes[..cut], &opts()).unwrap_err();
        assert!(matches!(err, AudioError::Truncated { .. }), "cut at {cut}: {err:?}");
    }
}

#[test]
fn truncated_flac_is_truncated() {
    for name in ["tone_16k.flac", "tone_s24_48k.flac"] {
        let bytes = fixture_bytes(name);
        for cut in [bytes.len() / 2, bytes.len() * 9 / 10] {
            let err = AudioClip::from_bytes(&bytes[..cut], Some("flac"), &opts()).unwrap_err();
            assert!(matches!(err, AudioError::Truncated { .. }), "{name} cut at {cut}: {err:?}");
        }
    }
}

/// MP3 truncation is detected from the length in the Info/Xing tag, with a slack of a tenth of
/// the length (the tag is only an estimate in some files), so a cut in half is caught.
#[test]
fn truncated_mp3_is_truncated() {
    let bytes = fixture_bytes("tone_44k.mp3");
    let err = AudioClip::from_bytes(&bytes[..bytes.len() / 2], Some("mp3"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Truncated { .. }), "{err:?}");
}

#[test]
fn random_bytes_are_unsupported() {
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
    let bytes: Vec<u8> = (0..4096).map(|_| rng.next() as u8).collect();
    let err = AudioClip::from_bytes(&bytes, None, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Unsupported { .. }), "{err:?}");
}

#[test]
fn text_named_wav_is_unsupported() {
    let text = b"This is not audio, just some text that somebody saved as voice.wav.\n";
    let err = load_temp("voice.wav", text, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Unsupported { .. }), "{err:?}");
    assert!(err.to_string().contains(".wav"), "{err}");
}

#[test]
fn unknown_extension_is_unsupported() {
    let err = load_temp("notes.xyz", b"hello, world\n", &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Unsupported { .. }), "{err:?}");
    let err = AudioClip::from_bytes(b"hello, world\n", Some("xyz"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Unsupported { .. }), "{err:?}");
}

#[test]
fn unknown_wav_encoding_is_unsupported() {
    // Patch the format tag of a PCM WAV to an encoding nobody decodes (0x1234).
    let mut bytes = fixture_bytes("pcm_s16_16k.wav");
    assert_eq!(&bytes[12..16], b"fmt ");
    bytes[20..22].copy_from_slice(&0x1234u16.to_le_bytes());
    let err = AudioClip::from_bytes(&bytes, Some("wav"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Unsupported { .. }), "{err:?}");
    assert!(err.to_string().contains("0x1234"), "{err}");
}

#[test]
fn nan_sample_is_non_finite() {
    let mut samples = sine(16_000, 0.25, TONE_AMP);
    samples[1234] = f32::NAN;
    let bytes = wav_bytes(spec(1, 16_000, 32, true), &samples);
    match load_temp("nan.wav", &bytes, &opts()) {
        Err(AudioError::NonFinite { index, value, .. }) => {
            assert_eq!(index, 1234);
            assert!(value.is_nan());
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn infinite_sample_is_non_finite() {
    // Stereo: the infinity in the right channel of frame 77 makes mono sample 77 infinite.
    let mut samples: Vec<f32> = sine(44_100, 0.1, TONE_AMP).iter().flat_map(|&s| [s, s]).collect();
    samples[2 * 77 + 1] = f32::INFINITY;
    samples[2 * 500] = f32::NEG_INFINITY;
    let bytes = wav_bytes(spec(2, 44_100, 32, true), &samples);
    let err = AudioClip::from_bytes(&bytes, Some("wav"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::NonFinite { index: 77, .. }), "{err:?}");
    let err = AudioClip::from_interleaved(&samples, 2, 44_100, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::NonFinite { index: 77, .. }), "{err:?}");
}

#[test]
fn header_only_wav_is_zero_length() {
    let bytes = wav_bytes::<i16>(spec(1, 16_000, 16, false), &[]);
    assert_eq!(bytes.len(), 44);
    let err = load_temp("silence.wav", &bytes, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::ZeroLength { .. }), "{err:?}");
    let err = AudioClip::from_interleaved(&[], 1, 16_000, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::ZeroLength { .. }), "{err:?}");
}

#[test]
fn long_audio_is_too_long() {
    let short = AudioOptions { max_seconds: 0.1, ..opts() };
    for name in ["pcm_s16_16k.wav", "mulaw_8k.wav", "tone_vorbis_44k.ogg", "tone_16k.flac"] {
        match AudioClip::load(fixture(name), &short) {
            Err(AudioError::TooLong { seconds, max, .. }) => {
                assert_eq!(max, 0.1);
                assert!(seconds > 0.1 && seconds <= 0.5 + 1e-3, "{name}: {seconds} s");
            }
            other => panic!("{name}: expected TooLong, got {other:?}"),
        }
    }
    // The length that exactly meets the limit is accepted.
    let exact = AudioOptions { max_seconds: 0.5, ..opts() };
    assert!(AudioClip::load(fixture("pcm_s16_16k.wav"), &exact).is_ok());

    let err = AudioClip::from_interleaved(&vec![0.0; 32_000], 1, 16_000, &short).unwrap_err();
    assert!(matches!(err, AudioError::TooLong { .. }), "{err:?}");
    let message = AudioError::TooLong { source: "voice.wav".into(), seconds: 712.0, max: 600.0 };
    assert_eq!(message.to_string(), "voice.wav: audio is 712.0 s long, longer than the maximum of 600.0 s");
}

#[test]
fn long_wav_header_stops_early() {
    // A 20 s WAV with a 1 s limit: refused with the length the header declares.
    let samples = vec![0i16; 20 * 8_000];
    let bytes = wav_bytes(spec(1, 8_000, 16, false), &samples);
    let limit = AudioOptions { max_seconds: 1.0, ..opts() };
    match AudioClip::from_bytes(&bytes, None, &limit) {
        Err(AudioError::TooLong { seconds, .. }) => assert_eq!(seconds, 20.0),
        other => panic!("expected TooLong, got {other:?}"),
    }
}

#[test]
fn bad_sample_rates_are_refused() {
    for rate in [4_000, 7_999, 192_001, 384_000] {
        let bytes = wav_bytes(spec(1, rate, 16, false), &[0i16; 64]);
        let err = AudioClip::from_bytes(&bytes, None, &opts()).unwrap_err();
        assert!(matches!(err, AudioError::BadRate { rate: r, .. } if r == rate), "{err:?}");
    }
    // A header with a sample rate (and byte rate) of 0.
    let mut bytes = wav_bytes(spec(1, 16_000, 16, false), &[0i16; 64]);
    bytes[24..32].fill(0);
    let err = AudioClip::from_bytes(&bytes, None, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::BadRate { rate: 0, .. }), "{err:?}");

    let err = AudioClip::from_interleaved(&[0.0; 64], 1, 0, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::BadRate { rate: 0, .. }), "{err:?}");
    let bad_target = AudioOptions { target_rate: 1_000, ..opts() };
    let err = AudioClip::from_interleaved(&[0.0; 64], 1, 16_000, &bad_target).unwrap_err();
    assert!(matches!(err, AudioError::BadRate { rate: 1_000, .. }), "{err:?}");
    // The limits themselves are fine.
    for rate in [8_000, 192_000] {
        assert!(AudioClip::from_interleaved(&[0.0; 64], 1, rate, &opts()).is_ok());
    }
}

#[test]
fn missing_file_is_io() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("does-not-exist.wav");
    let err = AudioClip::load(&path, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Io { .. }), "{err:?}");
    assert!(err.to_string().starts_with(&path.display().to_string()), "{err}");
    assert!(std::error::Error::source(&err).is_some());
    let err = AudioClip::load(dir.path(), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Io { .. }), "{err:?}");
}

#[test]
fn corrupt_ogg_is_decode_error() {
    // Damage the middle of the stream: the page checksums no longer match.
    let mut bytes = fixture_bytes("tone_vorbis_44k.ogg");
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5A;
    }
    let err = AudioClip::from_bytes(&bytes, Some("ogg"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Decode { .. }), "{err:?}");
}

#[test]
fn corrupt_mp3_frames_are_decode_error() {
    let mut bytes = fixture_bytes("tone_44k.mp3");
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 512] {
        *b ^= 0x5A;
    }
    let err = AudioClip::from_bytes(&bytes, Some("mp3"), &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Decode { .. }), "{err:?}");
}

#[test]
fn interleaved_shape_errors() {
    let err = AudioClip::from_interleaved(&[0.0; 10], 0, 16_000, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Unsupported { .. }), "{err:?}");
    let err = AudioClip::from_interleaved(&[0.0; 11], 2, 16_000, &opts()).unwrap_err();
    assert!(matches!(err, AudioError::Decode { .. }), "{err:?}");
}

// ---------------------------------------------------------------------------------------------
// Robustness: nothing panics

/// A tiny deterministic generator (xorshift64*).
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

#[test]
fn every_prefix_of_a_wav_is_an_error_not_a_panic() {
    let samples: Vec<i16> = (0..100).map(|i| (i * 300 - 15_000) as i16).collect();
    let bytes = wav_bytes(spec(2, 16_000, 16, false), &samples);
    for len in 0..bytes.len() {
        match AudioClip::from_bytes(&bytes[..len], Some("wav"), &opts()) {
            Err(AudioError::Empty { .. }) => assert_eq!(len, 0),
            Err(AudioError::Truncated { .. }) => {}
            other => panic!("prefix of {len} bytes: expected Truncated, got {other:?}"),
        }
    }
    let clip = AudioClip::from_bytes(&bytes, Some("wav"), &opts()).unwrap();
    assert_eq!(clip.len(), 50);
}

#[test]
fn prefixes_of_compressed_files_do_not_panic() {
    let fast = AudioOptions { target_rate: 44_100, ..opts() };
    for name in ["tone_vorbis_44k.ogg", "tone_44k.mp3", "tone_16k.flac", "ima_adpcm_16k.wav", "alaw_8k.wav"] {
        let bytes = fixture_bytes(name);
        let rate_opts = if name.contains("44k") { &fast } else { &opts() };
        for len in (0..bytes.len()).step_by(61) {
            let _ = AudioClip::from_bytes(&bytes[..len], None, rate_opts);
        }
    }
}

#[test]
fn random_bytes_do_not_panic() {
    let mut rng = XorShift(0x0123_4567_89AB_CDEF);
    let magics: [&[u8]; 6] = [b"", b"RIFF\x00\x10\x00\x00WAVEfmt ", b"OggS\x00\x02", b"fLaC", b"ID3\x03\x00", &[0xFF, 0xFB, 0x90]];
    for i in 0..400 {
        let magic = magics[i % magics.len()];
        let len = rng.below(3000);
        let mut bytes = magic.to_vec();
        bytes.extend((0..len).map(|_| rng.next() as u8));
        let result = AudioClip::from_bytes(&bytes, None, &opts());
        if magic.is_empty() && len > 0 {
            // Without a known signature at the start, nothing is decoded.
            if let Ok(clip) = &result {
                panic!("random bytes decoded into {} samples", clip.len());
            }
        }
    }
}

#[test]
fn damaged_files_do_not_panic() {
    let mut rng = XorShift(0xDEAD_BEEF_CAFE_F00D);
    let names = ["pcm_s16_16k.wav", "tone_16k.flac", "tone_vorbis_44k.ogg", "tone_44k.mp3", "mulaw_8k.wav"];
    for name in names {
        let original = fixture_bytes(name);
        let native = AudioOptions { target_rate: if name.contains("44k") { 44_100 } else { 16_000 }, ..opts() };
        for _ in 0..40 {
            let mut bytes = original.clone();
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(bytes.len());
                bytes[at] = rng.next() as u8;
            }
            if rng.below(4) == 0 {
                bytes.truncate(rng.below(bytes.len()));
            }
            if let Ok(clip) = AudioClip::from_bytes(&bytes, None, &native) {
                assert!(clip.samples.iter().all(|s| s.is_finite()), "{name}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Resampler

const RATES: [u32; 10] = [8_000, 11_025, 16_000, 22_050, 24_000, 32_000, 44_100, 48_000, 96_000, 192_000];

fn expected_len(n: usize, from: u32, to: u32) -> usize {
    ((n as f64) * f64::from(to) / f64::from(from)).round() as usize
}

/// Half the filter length in output samples: beyond it from the ends, the output is steady.
fn edge(from: u32, to: u32) -> usize {
    (128.0 * (f64::from(to) / f64::from(from)).max(1.0)).ceil() as usize + 4
}

#[test]
fn resample_edge_cases() {
    assert!(resample(&[], 44_100, 16_000).is_empty());
    assert!(resample(&[1.0; 100], 0, 16_000).is_empty());
    assert!(resample(&[1.0; 100], 16_000, 0).is_empty());
    let x = [0.25, -0.5, 1.0];
    assert_eq!(resample(&x, 16_000, 16_000), x.to_vec());
    assert_eq!(resample(&[0.5], 48_000, 16_000).len(), 0); // round(1/3) = 0
    assert_eq!(resample(&[0.5; 2], 48_000, 16_000).len(), 1); // round(2/3) = 1
    // An odd pair of rates (reduced terms beyond the exact alignment table) still works.
    let y = resample(&vec![0.0; 10_007], 44_101, 16_001);
    assert_eq!(y.len(), expected_len(10_007, 44_101, 16_001));
}

#[test]
fn resample_keeps_a_tone() {
    for &from in &RATES {
        let x = sine(from, 0.25, TONE_AMP);
        let y = resample(&x, from, 16_000);
        let clip = AudioClip::new(y, 16_000);
        check_tone(&clip, 0.25, 0.001, TONE_AMP, 0.03);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn resample_length_is_rounded_ratio(
        n in 0usize..5000,
        from in proptest::sample::select(RATES.to_vec()),
        to in proptest::sample::select(RATES.to_vec()),
    ) {
        let x: Vec<f32> = (0..n).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
        prop_assert_eq!(resample(&x, from, to).len(), expected_len(n, from, to));
    }

    #[test]
    fn resample_keeps_an_impulse_in_place(
        n in 100usize..4000,
        at in 0.0f64..1.0,
        from in proptest::sample::select(RATES.to_vec()),
        to in proptest::sample::select(RATES.to_vec()),
    ) {
        let k = ((n - 1) as f64 * at) as usize;
        let mut x = vec![0.0f32; n];
        x[k] = 1.0;
        let y = resample(&x, from, to);
        let peak = y
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i as f64);
        let want = k as f64 * f64::from(to) / f64::from(from);
        if let Some(peak) = peak {
            prop_assert!((peak - want).abs() <= 1.0, "impulse at {} -> {}, want {}", k, peak, want);
        } else {
            prop_assert!(want < 0.5);
        }
    }

    #[test]
    fn resample_keeps_a_constant(
        value in -1.0f32..1.0,
        extra in 0usize..600,
        from in proptest::sample::select(RATES.to_vec()),
        to in proptest::sample::select(RATES.to_vec()),
    ) {
        let margin = edge(from, to);
        let n_out = 2 * margin + 50 + extra;
        let n = (n_out as f64 * f64::from(from) / f64::from(to)).ceil() as usize;
        let y = resample(&vec![value; n], from, to);
        prop_assert_eq!(y.len(), expected_len(n, from, to));
        for (i, &s) in y.iter().enumerate().take(y.len() - margin).skip(margin) {
            prop_assert!((s - value).abs() <= 1e-3, "sample {} is {}, want {}", i, s, value);
        }
    }
}
