//! Prints the prosody of a voice line: its accents on stderr, and per 60 fps frame the time,
//! energy, pitch, speech flag, nod, yaw, roll and brow as tab-separated values on stdout
//! (what `tools/plot_prosody.py` draws), with the nod of the same line streamed in 20 ms pushes
//! 0.3 s behind the sound (the Whisper model's stream) and 89 ms behind it (the live model's).
//!
//! ```text
//! cargo run --release -p voca-core --example prosody -- assets/voice/demo.wav > demo.prosody.tsv
//! ```

use voca::audio::{AudioClip, AudioOptions};
use voca::prosody::{ProsodyConfig, ProsodyStream, analyse};

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: prosody LINE.wav > LINE.prosody.tsv");
        std::process::exit(2);
    };
    let clip = match AudioClip::load(&path, &AudioOptions::default()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let p = analyse(&clip, &ProsodyConfig::default());
    let speech = p.speech.iter().filter(|s| **s).count() as f32 / p.fps;
    eprintln!("{path}: {:.2} s, {speech:.2} s of speech, {} accents", p.duration, p.accents.len());
    for a in &p.accents {
        eprintln!(
            "  {:6.3} s  strength {:.2}  loudness {:+5.1} dB  pitch {:+5.1} st  prominence {:4.1} dB",
            a.time, a.strength, a.loudness_db, a.excursion, a.prominence_db
        );
    }
    let streamed = |lookahead: f32| {
        let mut s = ProsodyStream::new(clip.sample_rate, lookahead, ProsodyConfig::default());
        for piece in clip.samples.chunks((clip.sample_rate / 50) as usize) {
            s.push(piece);
        }
        s.finish();
        let p = s.prosody();
        eprintln!(
            "  streamed {:.0} ms behind the sound: bumps at {:?} s",
            lookahead * 1000.0,
            p.accents.iter().map(|a| a.time).collect::<Vec<_>>()
        );
        p
    };
    let (slow, fast) = (streamed(0.3), streamed(0.0892));
    println!("time_s\tenergy_db\tf0_hz\taperiodicity\tspeech\tnod\tyaw\troll\tbrow\tnod_stream_300ms\tnod_stream_89ms");
    for i in 0..p.frames() {
        let q = p.poses[i];
        let nod = |s: &voca::prosody::Prosody| s.poses.get(i).map_or(0.0, |q| q.nod);
        println!(
            "{:.4}\t{:.2}\t{:.1}\t{:.3}\t{}\t{:.5}\t{:.5}\t{:.5}\t{:.4}\t{:.5}\t{:.5}",
            i as f32 / p.fps,
            p.energy_db[i],
            p.f0[i],
            p.aperiodicity[i],
            u8::from(p.speech[i]),
            q.nod,
            q.yaw,
            q.roll,
            q.brow,
            nod(&slow),
            nod(&fast)
        );
    }
}
