//! Phone timings: segments of the unified phone set, how engines' raw segments become them, and
//! the phone file format (TSV: `start_s  end_s  phone`).

use std::fmt::Write as _;
use std::path::Path;

use crate::phones::{Engine, Mapped, Phone, map_or_fallback};

/// One phone with its time span in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhoneSeg {
    /// Start, seconds from the start of the audio.
    pub start: f64,
    /// End, seconds (> start).
    pub end: f64,
    /// The phone.
    pub phone: Phone,
}

impl PhoneSeg {
    /// Length in seconds.
    pub fn duration(&self) -> f64 {
        self.end - self.start
    }
    /// Middle of the span.
    pub fn mid(&self) -> f64 {
        0.5 * (self.start + self.end)
    }
}

/// A segment as an engine reports it: its own phone name and times.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSeg {
    /// Start, seconds.
    pub start: f64,
    /// End, seconds.
    pub end: f64,
    /// The engine's name for the phone.
    pub name: String,
}

/// Turns an engine's segments into a clean phone sequence of the unified set that covers
/// `[0, duration]` exactly: names mapped (unknown ones logged, see [`map_or_fallback`]), markers
/// given to the phone before them, a name that stands for several phones split evenly over its span,
/// times clamped to the audio, gaps and the ends filled with silence, repeats of one phone merged.
pub fn unify(engine: Engine, raw: &[RawSeg], duration: f64) -> Vec<PhoneSeg> {
    let mut out: Vec<PhoneSeg> = Vec::new();
    let push = |out: &mut Vec<PhoneSeg>, start: f64, end: f64, phone: Phone| {
        let start = start.clamp(0.0, duration);
        let end = end.clamp(0.0, duration);
        let cursor = out.last().map_or(0.0, |s| s.end);
        let start = start.max(cursor);
        if end <= start + 1e-9 {
            return;
        }
        if start > cursor + 1e-9 {
            push_merged(out, PhoneSeg { start: cursor, end: start, phone: Phone::Sil });
        }
        push_merged(out, PhoneSeg { start, end, phone });
    };
    for seg in raw {
        match map_or_fallback(engine, &seg.name) {
            Mapped::Skip => {
                if let Some(last) = out.last_mut() {
                    last.end = last.end.max(seg.end.min(duration));
                }
            }
            Mapped::Phones(ph) => {
                let n = ph.len() as f64;
                let step = (seg.end - seg.start) / n;
                for (i, p) in ph.into_iter().enumerate() {
                    let a = seg.start + step * i as f64;
                    push(&mut out, a, a + step, p);
                }
            }
        }
    }
    let cursor = out.last().map_or(0.0, |s| s.end);
    if duration > cursor + 1e-9 {
        push_merged(&mut out, PhoneSeg { start: cursor, end: duration, phone: Phone::Sil });
    }
    out
}

fn push_merged(out: &mut Vec<PhoneSeg>, seg: PhoneSeg) {
    match out.last_mut() {
        Some(last) if last.phone == seg.phone && (last.end - seg.start).abs() < 1e-9 => last.end = seg.end,
        _ => out.push(seg),
    }
}

/// Scales every time by `factor` (audio played `1 / factor` times as fast lasts `factor` times
/// as long).
pub fn scale(phones: &[PhoneSeg], factor: f64) -> Vec<PhoneSeg> {
    phones.iter().map(|s| PhoneSeg { start: s.start * factor, end: s.end * factor, ..*s }).collect()
}

/// eSpeak NG reports a voiceless stop (p t k ch) at its release: the silent closure before it is
/// counted to the phone before. This moves each such stop's start back over the closure, found in
/// the audio as the run of near-silent 4 ms frames that ends within 12 ms of the reported start.
/// Silence threshold: 40 dB below the utterance's loudest frame. At most 120 ms are moved, and the
/// phone before keeps at least 30 ms or half its length.
pub fn move_closures_to_stops(phones: &mut [PhoneSeg], samples: &[f32], sample_rate: u32) {
    let hop = (sample_rate as usize * 4) / 1000;
    if hop == 0 || samples.len() < hop {
        return;
    }
    let energy: Vec<f32> = samples.chunks(hop).map(|c| c.iter().map(|x| x * x).sum::<f32>() / c.len() as f32).collect();
    let peak = energy.iter().copied().fold(0.0f32, f32::max);
    if peak <= 0.0 {
        return;
    }
    let silent = |i: usize| energy.get(i).is_some_and(|&e| e <= peak * 1e-4);
    let frame_dt = hop as f64 / f64::from(sample_rate);
    for k in 1..phones.len() {
        if !phones[k].phone.is_voiceless_stop() || phones[k - 1].phone == Phone::Sil {
            continue;
        }
        let start = phones[k].start;
        let prev = phones[k - 1];
        let earliest = (prev.start + (prev.duration() * 0.5).max(0.03).min(prev.duration())).max(start - 0.12);
        // last frame that lies wholly before the reported start, then allow 12 ms of slack
        let mut i = ((start / frame_dt).floor() as isize) - 1;
        let slack_end = (((start - 0.012) / frame_dt).floor() as isize).max(0);
        while i >= slack_end && i >= 0 && !silent(i as usize) {
            i -= 1;
        }
        if i < 0 || !silent(i as usize) {
            continue;
        }
        while i > 0 && silent((i - 1) as usize) && (i - 1) as f64 * frame_dt >= earliest {
            i -= 1;
        }
        let closure_start = (i as f64 * frame_dt).max(earliest);
        if closure_start < start - 1e-6 {
            phones[k - 1].end = closure_start;
            phones[k].start = closure_start;
        }
    }
}

/// Writes a phone file: a header line `start_s\tend_s\tphone`, then one line per phone (times to
/// 0.1 µs, so a 16 kHz audio length is exact).
pub fn to_tsv(phones: &[PhoneSeg]) -> String {
    let mut s = String::from("start_s\tend_s\tphone\n");
    for p in phones {
        let _ = writeln!(s, "{:.7}\t{:.7}\t{}", p.start, p.end, p.phone);
    }
    s
}

/// Reads a phone file of the unified set written by [`to_tsv`].
pub fn from_tsv(text: &str) -> anyhow::Result<Vec<PhoneSeg>> {
    read_rows(text)?
        .into_iter()
        .map(|r| Ok(PhoneSeg { start: r.start, end: r.end, phone: r.name.parse().map_err(|e| anyhow::anyhow!("{e}"))? }))
        .collect()
}

/// Reads `start  end  name` rows (tab separated, a header line starting with `start` skipped).
pub fn read_rows(text: &str) -> anyhow::Result<Vec<RawSeg>> {
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() || (n == 0 && line.starts_with("start")) {
            continue;
        }
        let mut cols = line.splitn(3, '\t');
        let (a, b, name) = (cols.next(), cols.next(), cols.next());
        let (Some(a), Some(b)) = (a, b) else { anyhow::bail!("line {}: expected start, end and phone: {line:?}", n + 1) };
        let start: f64 = a.trim().parse().map_err(|e| anyhow::anyhow!("line {}: start {a:?}: {e}", n + 1))?;
        let end: f64 = b.trim().parse().map_err(|e| anyhow::anyhow!("line {}: end {b:?}: {e}", n + 1))?;
        rows.push(RawSeg { start, end, name: name.unwrap_or("").trim().to_string() });
    }
    Ok(rows)
}

/// Reads a phone file of the unified set from disk.
pub fn load_tsv(path: &Path) -> anyhow::Result<Vec<PhoneSeg>> {
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    from_tsv(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// Checks that phones cover `[0, duration]` without gaps or overlaps, each longer than zero.
pub fn check_coverage(phones: &[PhoneSeg], duration: f64) -> Result<(), String> {
    let mut cursor = 0.0;
    for (i, p) in phones.iter().enumerate() {
        if (p.start - cursor).abs() > 1e-6 {
            return Err(format!("phone {i} ({}) starts at {} but the one before ends at {cursor}", p.phone, p.start));
        }
        if p.end <= p.start {
            return Err(format!("phone {i} ({}) has no length: {}..{}", p.phone, p.start, p.end));
        }
        cursor = p.end;
    }
    if (cursor - duration).abs() > 1e-6 {
        return Err(format!("phones end at {cursor}, audio at {duration}"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(v: &[(f64, f64, &str)]) -> Vec<RawSeg> {
        v.iter().map(|&(start, end, name)| RawSeg { start, end, name: name.into() }).collect()
    }

    #[test]
    fn unify_fills_gaps_splits_and_merges() {
        let r = raw(&[(0.1, 0.2, "ts"), (0.2, 0.25, "(en)"), (0.3, 0.4, "_"), (0.4, 0.5, ""), (0.5, 0.6, "m")]);
        let p = unify(Engine::Espeak, &r, 0.8);
        check_coverage(&p, 0.8).unwrap();
        let names: Vec<_> = p.iter().map(|s| s.phone.name()).collect();
        assert_eq!(names, ["sil", "t", "s", "sil", "m", "sil"]);
        assert!((p[1].end - 0.15).abs() < 1e-9, "ts split evenly");
        assert!((p[2].end - 0.25).abs() < 1e-9, "the marker's time goes to the phone before");
        assert!((p[3].start - 0.25).abs() < 1e-9 && (p[3].end - 0.5).abs() < 1e-9, "gap and pauses merge into one silence");
    }

    #[test]
    fn unify_clamps_to_the_audio() {
        let r = raw(&[(0.0, 0.3, "pau"), (0.3, 0.9, "aa")]);
        let p = unify(Engine::Flite, &r, 0.5);
        check_coverage(&p, 0.5).unwrap();
        assert_eq!(p.len(), 2);
    }

    #[test]
    fn tsv_round_trips() {
        let r = raw(&[(0.0, 0.3, "pau"), (0.3, 0.45, "aa"), (0.45, 0.5, "m")]);
        let p = unify(Engine::Flite, &r, 0.5);
        let back = from_tsv(&to_tsv(&p)).unwrap();
        assert_eq!(p.len(), back.len());
        for (a, b) in p.iter().zip(&back) {
            assert_eq!(a.phone, b.phone);
            assert!((a.start - b.start).abs() < 1e-5 && (a.end - b.end).abs() < 1e-5);
        }
        assert!(from_tsv("start_s\tend_s\tphone\n0\t1\tqq\n").is_err());
    }

    #[test]
    fn closures_move_to_voiceless_stops() {
        // vowel 0–0.25 s loud, silence 0.25–0.30, burst from 0.30
        let sr = 16000;
        let mut s = vec![0.0f32; (0.5 * sr as f64) as usize];
        for (i, x) in s.iter_mut().enumerate() {
            let t = i as f64 / sr as f64;
            if !(0.25..0.30).contains(&t) {
                *x = 0.5 * (t * 2000.0).sin() as f32;
            }
        }
        let mut p = vec![
            PhoneSeg { start: 0.0, end: 0.30, phone: Phone::AA },
            PhoneSeg { start: 0.30, end: 0.40, phone: Phone::P },
            PhoneSeg { start: 0.40, end: 0.5, phone: Phone::AA },
        ];
        move_closures_to_stops(&mut p, &s, sr);
        assert!((p[1].start - 0.25).abs() < 0.005, "closure start {}", p[1].start);
        assert_eq!(p[0].end, p[1].start);
        // a voiced phone is left alone
        let mut q = p.clone();
        q[1].phone = Phone::M;
        q[1].start = 0.30;
        q[0].end = 0.30;
        move_closures_to_stops(&mut q, &s, sr);
        assert_eq!(q[1].start, 0.30);
    }
}
