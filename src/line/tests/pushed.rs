//! The sound of a stream that plays itself (`pushed.rs`): the kira sound alone, on kira's mock
//! info, and a head whose stream plays through kira's mock backend, driven by hand.

use kira::sound::{Sound, SoundData};
use kira::{AudioManager, AudioManagerSettings, Frame};

use crate::line::pushed::*;
use crate::line::sound::{PlayState, pushed_state};

fn run(sound: &mut Box<dyn Sound>, frames: usize, dt: f64) -> Vec<f32> {
    let info = kira::info::MockInfoBuilder::new().build();
    let mut out = vec![Frame::ZERO; frames];
    sound.process(&mut out, dt, &info);
    out.iter().map(|f| f.left).collect()
}

#[test]
fn a_pushed_sound_plays_each_sample_once_holds_when_the_pushes_run_dry_and_ends_after_the_last() {
    let audio = PushedAudio::new(16_000);
    let (mut sound, ()) = PushedSoundData(audio.clone()).into_sound().unwrap();
    assert_eq!(pushed_state(&audio), PlayState::Waiting);
    let line: Vec<f32> = (0..400).map(|i| (i as f32 * 0.01).sin() * 0.5).collect();
    audio.push(&line[..200]);
    // at the line's own rate: the samples themselves, then silence where they run out
    let out = run(&mut sound, 250, 1.0 / 16_000.0);
    assert_eq!(&out[..199], &line[..199], "each sample once, in order");
    assert!(out[199..].iter().all(|&v| v == 0.0), "dry: silence");
    let held = pushed_state(&audio);
    assert!(matches!(held, PlayState::At(t) if (t - 199.0 / 16_000.0).abs() < 1e-6), "{held:?}: held at the last pair");
    assert!(!sound.finished());
    // more audio: it goes on from where it held, nothing skipped
    audio.push(&line[200..]);
    audio.finish();
    let out = run(&mut sound, 250, 1.0 / 16_000.0);
    assert_eq!(&out[..201], &line[199..], "on from the held sample to the last");
    assert!(out[201..].iter().all(|&v| v == 0.0));
    assert!(sound.finished() && pushed_state(&audio) == PlayState::Stopped, "ended after the last sample");
    // pushed after the end: ignored
    audio.push(&[0.3; 10]);
    assert_eq!(run(&mut sound, 4, 1.0 / 16_000.0), [0.0; 4]);
}

#[test]
fn a_pushed_sound_is_resampled_to_the_output_and_fades_out_when_stopped() {
    let audio = PushedAudio::new(16_000);
    let (mut sound, ()) = PushedSoundData(audio.clone()).into_sound().unwrap();
    let ramp: Vec<f32> = (0..16_000).map(|i| i as f32 / 16_000.0).collect();
    audio.push(&ramp);
    audio.push(&[f32::NAN, 2.0]);
    // 48 kHz out: three output frames per sample, linearly between them
    let out = run(&mut sound, 3 * 1000, 1.0 / 48_000.0);
    for (k, &v) in out.iter().enumerate() {
        let want = k as f32 / 3.0 / 16_000.0;
        assert!((v - want).abs() < 1e-5, "frame {k}: {v} against {want}");
    }
    assert!(matches!(pushed_state(&audio), PlayState::At(t) if (t - 1000.0 / 16_000.0).abs() < 1e-4));
    // stopped: it falls to silence within the fade, then ends
    audio.stop();
    assert!(audio.is_stopped());
    let n = (STOP_FADE_S * 48_000.0) as usize;
    let out = run(&mut sound, n + 8, 1.0 / 48_000.0);
    assert!(out[0] > 0.0 && out[n / 2] < out[0] && out[n + 1..].iter().all(|&v| v == 0.0), "{:?}", &out[..4]);
    assert!(sound.finished() && pushed_state(&audio) == PlayState::Stopped);
}

#[test]
fn samples_that_are_not_finite_play_as_silence_and_loud_ones_are_clipped() {
    let audio = PushedAudio::new(8_000);
    let (mut sound, ()) = PushedSoundData(audio.clone()).into_sound().unwrap();
    audio.push(&[f32::NAN, f32::INFINITY, 3.0, -3.0, 0.25]);
    audio.finish();
    assert_eq!(run(&mut sound, 6, 1.0 / 8_000.0), [0.0, 0.0, 1.0, -1.0, 0.25, 0.0]);
}

#[test]
fn a_long_line_keeps_only_a_little_behind_its_play_position() {
    let audio = PushedAudio::new(16_000);
    let (mut sound, ()) = PushedSoundData(audio.clone()).into_sound().unwrap();
    for _ in 0..20 {
        audio.push(&[0.1; 16_000]);
        run(&mut sound, 16_000, 1.0 / 16_000.0);
    }
    let b = audio.lock();
    assert!(b.samples.len() <= 2 * KEEP_PLAYED + 2, "{} samples kept", b.samples.len());
    assert!((b.position - 20.0 * 16_000.0 + 1.0).abs() < 1e-6, "{}", b.position);
}

/// A head whose stream plays itself through a mock kira output, driven by hand.
mod in_the_app {
    use kira::backend::mock::{MockBackend, MockBackendSettings};

    use super::*;
    use crate::tests::*;
    use crate::*;

    const RATE: u32 = 16_000;

    fn mock() -> AudioManager<MockBackend> {
        let settings = AudioManagerSettings { backend_settings: MockBackendSettings { sample_rate: RATE }, ..Default::default() };
        AudioManager::new(settings).unwrap()
    }

    /// Renders `blocks` of the mock's 128 frames.
    fn play(app: &mut App, blocks: usize) {
        let mut out = app.world_mut().non_send_mut::<PushedOutput>();
        let backend = out.get_mut::<AudioManager<MockBackend>>().expect("the mock output").backend_mut();
        for _ in 0..blocks {
            backend.on_start_processing();
            backend.process();
        }
    }

    #[test]
    fn a_stream_that_plays_itself_starts_with_its_first_frames_the_clock_follows_its_sound_and_removal_stops_it() {
        let Setup { mut app, model, head } = setup(true, None);
        app.insert_non_send(PushedOutput::with(mock()));
        let voice = VoiceStream::default().with_sound();
        let audio = voice.pushed_audio().unwrap().clone();
        let e = app.world_mut().spawn((TalkingHead::new(model, head), voice.clone())).id();
        let line = speech(1.5);
        for piece in line.chunks(1_600) {
            voice.push(piece);
            app.update();
        }
        voice.finish();
        // with its first frames, the plugin starts the sound and the head follows it
        assert!(update_until(&mut app, |a| seen(a).iter().any(|s| s.starts_with("ready"))), "{:?}", seen(&app));
        app.update();
        assert_eq!(voice.instance(), Some(Playback::Pushed(PushedPlayback(audio.clone()))), "the stream follows its own sound");
        assert_eq!(pushed_state(&audio), PlayState::Waiting, "nothing played before the output asks");
        play(&mut app, 50); // 50 × 128 samples at the line's rate: 0.4 s
        app.update();
        let t = app.world().get::<SpeechClock>(e).unwrap().time;
        assert!((t - 0.4).abs() < 1e-4, "the clock is the sound's position: {t}");
        play(&mut app, 25);
        app.update();
        let t = app.world().get::<SpeechClock>(e).unwrap().time;
        assert!((t - 0.6).abs() < 1e-4, "and moves with it: {t}");
        // barge-in: the stream taken off the head stops its sound
        app.world_mut().entity_mut(e).remove::<VoiceStream>();
        app.update();
        app.update();
        assert!(audio.is_stopped(), "removing the stream stops its sound");
        play(&mut app, 10);
        assert_eq!(pushed_state(&audio), PlayState::Stopped, "faded out and ended");
    }

    struct NoDevice;

    impl PlayPushed for NoDevice {
        fn play(&mut self, _: PushedSoundData) -> Result<(), String> {
            Err("no device".into())
        }
    }

    #[test]
    fn a_stream_whose_sound_cannot_play_runs_its_face_on_game_time() {
        let Setup { mut app, model, head } = setup(true, None);
        app.insert_non_send(PushedOutput::with(NoDevice));
        let voice = VoiceStream::default().with_sound();
        let e = app.world_mut().spawn((TalkingHead::new(model, head), voice.clone())).id();
        voice.push(&speech(1.0));
        voice.finish();
        assert!(update_until(&mut app, |a| a.world().get::<SpeechClock>(e).unwrap().running), "the clock runs on game time");
        assert_eq!(voice.instance(), None);
        assert!(update_until(&mut app, |a| seen(a).contains(&"finished".to_string())), "{:?}", seen(&app));
    }
}
