//! The viseme outputs ([`voca::visemes`]) judged on speech with aligned phones, per class:
//!
//! - **bilabial**: each /p b m/ of ≥ 30 ms shows shape A at some frame within it, ±1 frame;
//! - **labiodental**: each /f v/ of ≥ 30 ms shows G at some frame within it, ±1 frame;
//! - **open**: the frames of the middle half of each /aa ae ah ao aw ay/ of ≥ 50 ms show C, D or E;
//! - **rounded**: the frames of the middle half of each /uw ow w/ of ≥ 50 ms show E or F.
//!
//! Scored twice: the per-frame shapes, and the cue track as `voca rhubarb` writes it (times
//! rounded to hundredths, flicker joined), read back at 60 fps as a player of the file would.

use serde::Serialize;
use voca::FPS;
use voca::head::HeadModel;
use voca::net::StyleMix;
use voca::pipeline::Pipeline;
use voca::visemes::{ExtendedShapes, Mouth, MouthReader, MouthRules, MouthShape, clip_reference_mm, clip_visemes, cues, pauses};
use voca_corpus::phones::{Class, Phone};
use voca_corpus::timing::PhoneSeg;

use crate::eval::PhonedClip;

/// Hits and counts of one class.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Rate {
    /// Hits.
    pub hit: usize,
    /// Counted.
    pub total: usize,
}

impl Rate {
    /// Hit share, 0…1 (0 when nothing is counted).
    pub fn share(&self) -> f64 {
        if self.total == 0 { 0.0 } else { self.hit as f64 / self.total as f64 }
    }

    fn add(&mut self, o: Rate) {
        self.hit += o.hit;
        self.total += o.total;
    }
}

/// The four classes of one track.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct VisemeScore {
    /// /p b m/ shown as A (per phone).
    pub bilabial: Rate,
    /// /f v/ shown as G (per phone).
    pub labiodental: Rate,
    /// Open vowels shown as C, D or E (per frame).
    pub open: Rate,
    /// /uw ow w/ shown as E or F (per frame).
    pub rounded: Rate,
}

impl VisemeScore {
    fn add(&mut self, o: &VisemeScore) {
        self.bilabial.add(o.bilabial);
        self.labiodental.add(o.labiodental);
        self.open.add(o.open);
        self.rounded.add(o.rounded);
    }
}

fn is_open(p: Phone) -> bool {
    matches!(p, Phone::AA | Phone::AE | Phone::AH | Phone::AO | Phone::AW | Phone::AY)
}

fn is_rounded(p: Phone) -> bool {
    matches!(p, Phone::UW | Phone::OW | Phone::W)
}

/// Frames of a phone, ±1 frame.
fn frames_around(p: &PhoneSeg, len: usize) -> std::ops::RangeInclusive<usize> {
    let fps = FPS as f64;
    let a = ((p.start * fps).floor() as isize - 1).max(0) as usize;
    let b = (((p.end * fps).ceil() as usize) + 1).min(len.saturating_sub(1));
    a..=b
}

/// Frames whose time lies in the middle half of a phone.
fn middle_half(p: &PhoneSeg, len: usize) -> std::ops::RangeInclusive<usize> {
    let fps = FPS as f64;
    let q = (p.end - p.start) / 4.0;
    let a = ((p.start + q) * fps).ceil() as usize;
    let b = (((p.end - q) * fps).floor() as usize).min(len.saturating_sub(1));
    a..=b
}

/// Scores a track of per-frame shapes against phones.
pub fn score(shapes: &[MouthShape], phones: &[PhoneSeg]) -> VisemeScore {
    use MouthShape::*;
    let mut s = VisemeScore::default();
    let n = shapes.len();
    if n == 0 {
        return s;
    }
    let any = |p: &PhoneSeg, want: &[MouthShape]| frames_around(p, n).any(|t| want.contains(&shapes[t]));
    let frames = |p: &PhoneSeg, want: &[MouthShape]| {
        let r = middle_half(p, n);
        let total = r.clone().count();
        Rate { hit: r.filter(|&t| want.contains(&shapes[t])).count(), total }
    };
    for p in phones {
        let d = p.end - p.start;
        match p.phone.class() {
            Class::Bilabial if d >= 0.030 => s.bilabial.add(Rate { hit: any(p, &[A]) as usize, total: 1 }),
            Class::Labiodental if d >= 0.030 => s.labiodental.add(Rate { hit: any(p, &[G]) as usize, total: 1 }),
            _ if is_open(p.phone) && d >= 0.050 => s.open.add(frames(p, &[C, D, E])),
            _ if is_rounded(p.phone) && d >= 0.050 => s.rounded.add(frames(p, &[E, F])),
            _ => {}
        }
    }
    s
}

/// The cue track of `voca rhubarb` (cue times rounded to hundredths), read back per 60 fps frame.
pub fn cue_track(shapes: &[MouthShape], duration: f64) -> Vec<MouthShape> {
    let c = cues(shapes, FPS, duration, ExtendedShapes::default());
    let round = |x: f64| (x * 100.0).round() / 100.0;
    (0..shapes.len())
        .map(|t| {
            let time = t as f64 / FPS as f64;
            c.iter().rev().find(|c| round(c.start) <= time + 1e-9).map_or(MouthShape::X, |c| c.shape)
        })
        .collect()
}

/// Median measures of the frames of one phone group, with the shapes shown there.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GroupMeasures {
    /// Group name.
    pub group: String,
    /// Frames.
    pub frames: usize,
    /// Median gap as a share of the clip's reference.
    pub gap_share: f32,
    /// Median rounding.
    pub round: f32,
    /// Median funnel.
    pub funnel: f32,
    /// Median tuck.
    pub tuck: f32,
    /// Median spread.
    pub spread: f32,
    /// Median protrusion, mm.
    pub protrusion_mm: f32,
    /// Median lower-lip retraction, mm.
    pub lower_back_mm: f32,
    /// Median mouth-width change, mm.
    pub width_mm: f32,
    /// Shares of the nine shapes, A…X.
    pub shapes: [f32; 9],
}

fn group(p: Phone) -> &'static str {
    if p.class() == Class::Silence {
        "silence"
    } else if p.is_bilabial() {
        "bilabial /p b m/"
    } else if p.class() == Class::Labiodental {
        "labiodental /f v/"
    } else if is_open(p) {
        "open /aa ae ah ao aw ay/"
    } else if is_rounded(p) {
        "rounded /uw ow w/"
    } else if p.is_vowel() {
        "other vowels"
    } else {
        "other consonants"
    }
}

const GROUPS: [&str; 7] = [
    "bilabial /p b m/",
    "labiodental /f v/",
    "open /aa ae ah ao aw ay/",
    "rounded /uw ow w/",
    "other vowels",
    "other consonants",
    "silence",
];

/// What the evaluation prints.
#[derive(Clone, Debug, Default, Serialize)]
pub struct VisemeReport {
    /// Per-frame shapes, pooled over clips.
    pub frames: VisemeScore,
    /// `voca rhubarb`'s cue track, pooled.
    pub cues: VisemeScore,
    /// Per clip (per-frame shapes).
    pub clips: Vec<(String, VisemeScore)>,
    /// Measures per phone group.
    pub groups: Vec<GroupMeasures>,
    /// The rules used.
    pub rules: Option<MouthRules>,
}

fn median(mut v: Vec<f32>) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Runs the model on each clip (neutral style) and scores its viseme track.
pub fn evaluate(p: &Pipeline, head: &HeadModel, clips: &[PhonedClip], rules: &MouthRules) -> anyhow::Result<VisemeReport> {
    let reader = MouthReader::new(&p.model, head)?;
    let mut report = VisemeReport { rules: Some(*rules), ..VisemeReport::default() };
    let mut per_group: Vec<(Vec<Mouth>, Vec<f32>, [usize; 9])> = GROUPS.iter().map(|_| Default::default()).collect();
    for c in clips {
        let codes = p.run(&c.audio)?;
        let mixed = codes.mixed(&StyleMix::default());
        let mouths = reader.clip(&p.model, &mixed);
        let pause = pauses(rules, &c.audio.samples, c.audio.sample_rate, mouths.len(), FPS);
        let vis = clip_visemes(rules, &mouths, &pause);
        let shapes: Vec<MouthShape> = vis.iter().map(|v| v.shape).collect();
        let s = score(&shapes, &c.phones);
        report.frames.add(&s);
        report.cues.add(&score(&cue_track(&shapes, c.audio.duration() as f64), &c.phones));
        report.clips.push((c.name.clone(), s));
        let reference = clip_reference_mm(rules, &mouths);
        for ph in &c.phones {
            let g = GROUPS.iter().position(|&x| x == group(ph.phone)).unwrap_or(5);
            for t in middle_half(ph, mouths.len()) {
                per_group[g].0.push(mouths[t]);
                per_group[g].1.push(mouths[t].gap_mm / reference);
                per_group[g].2[shapes[t] as usize] += 1;
            }
        }
    }
    for (name, (m, shares, counts)) in GROUPS.iter().zip(per_group) {
        let n = m.len();
        let total = counts.iter().sum::<usize>().max(1) as f32;
        report.groups.push(GroupMeasures {
            group: name.to_string(),
            frames: n,
            gap_share: median(shares),
            round: median(m.iter().map(|m| m.round).collect()),
            funnel: median(m.iter().map(|m| m.funnel).collect()),
            tuck: median(m.iter().map(|m| m.tuck).collect()),
            spread: median(m.iter().map(|m| m.spread).collect()),
            protrusion_mm: median(m.iter().map(|m| m.protrusion_mm).collect()),
            lower_back_mm: median(m.iter().map(|m| m.lower_back_mm).collect()),
            width_mm: median(m.iter().map(|m| m.width_mm).collect()),
            shapes: counts.map(|c| c as f32 / total),
        });
    }
    Ok(report)
}

/// The report as markdown.
pub fn markdown(r: &VisemeReport) -> String {
    let mut out = String::new();
    let pct = |x: Rate| format!("{:.1} % ({}/{})", 100.0 * x.share(), x.hit, x.total);
    out.push_str("| track | bilabial → A | open → C/D/E | rounded → E/F | labiodental → G |\n|---|---|---|---|---|\n");
    for (name, s) in [("per frame", &r.frames), ("`voca rhubarb` cues", &r.cues)] {
        out.push_str(&format!("| {name} | {} | {} | {} | {} |\n", pct(s.bilabial), pct(s.open), pct(s.rounded), pct(s.labiodental)));
    }
    out.push_str("\n| phones (middle half) | frames | gap / ref | round | funnel | tuck | spread | protrusion mm | lower back mm | width mm | A | B | C | D | E | F | G | H | X |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for g in &r.groups {
        out.push_str(&format!(
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            g.group, g.frames, g.gap_share, g.round, g.funnel, g.tuck, g.spread, g.protrusion_mm, g.lower_back_mm, g.width_mm
        ));
        for s in g.shapes {
            out.push_str(&format!(" {:.0} |", 100.0 * s));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(start: f64, end: f64, phone: Phone) -> PhoneSeg {
        PhoneSeg { start, end, phone }
    }

    #[test]
    fn classes_are_counted_as_documented() {
        use MouthShape::*;
        // 0.5 s at 60 fps; a /b/ at 0.10–0.15 s, an /aa/ at 0.2–0.4 s, an /f/ at 0.42–0.46 s
        let mut shapes = vec![B; 30];
        let phones = [seg(0.10, 0.15, Phone::B), seg(0.2, 0.4, Phone::AA), seg(0.42, 0.46, Phone::F), seg(0.46, 0.48, Phone::M)];
        let s = score(&shapes, &phones);
        assert_eq!((s.bilabial.hit, s.bilabial.total), (0, 1), "the 20 ms /m/ is not counted");
        assert_eq!(s.open.hit, 0);
        assert_eq!(s.open.total, 7, "frames 15..=21 are 0.25–0.35 s: {:?}", s.open);
        shapes[5] = A; // 83 ms: one frame before the /b/ counts
        shapes[16] = D;
        shapes[17] = E;
        shapes[26] = G;
        let s = score(&shapes, &phones);
        assert_eq!(s.bilabial.hit, 1);
        assert_eq!(s.open.hit, 2);
        assert_eq!(s.labiodental.hit, 1);
        // the cue track keeps the closure
        let back = cue_track(&shapes, 0.5);
        assert_eq!(back.len(), 30);
        assert!(back[4..=10].contains(&A));
    }
}
