use std::time::Instant;
use voca::audio::{AudioClip, AudioOptions};
fn main() {
    let files: Vec<String> = std::env::args().skip(2).collect();
    let model = voca::net::VocaModel::load(std::env::args().nth(1).unwrap()).unwrap();
    let enc = voca::features::encoder_by_name(&model.meta().encoder).unwrap();
    let mut t = [0.0f64; 6];
    let mut dur = 0.0;
    let style = voca::net::StyleMix::one_hot(0).unwrap();
    for f in &files {
        let s = Instant::now();
        let raw = AudioClip::load(f, &AudioOptions { target_rate: 22050, ..Default::default() }).unwrap();
        t[0] += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let clip = AudioClip::new(voca::audio::resample(&raw.samples, 22050, 16000), 16000);
        t[1] += s.elapsed().as_secs_f64();
        dur += clip.duration() as f64;
        let s = Instant::now();
        let feats = enc.encode(&clip).unwrap();
        let w = voca::net::FrameWindows::from_features(&feats);
        t[2] += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let c = model.codes_for_style(&w, &style).unwrap();
        t[3] += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let p = voca::prosody::analyse(&clip, &Default::default());
        t[4] += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let c8 = model.codes(&w).unwrap();
        t[5] += s.elapsed().as_secs_f64();
        std::hint::black_box((c, p, c8));
    }
    println!(
        "audio {dur:.1} s: decode {:.3} resample {:.3} features {:.3} one style {:.3} prosody {:.3} | 8 styles {:.3}",
        t[0], t[1], t[2], t[3], t[4], t[5]
    );
}
