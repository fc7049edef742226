//! Lip-distance curves of one utterance rendered in every style, for the data card's plots.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use voca::head::{FaceParams, HeadModel};

use crate::corpus::Manifest;
use crate::styles::Style;
use crate::teacher::{FPS, Teacher};
use crate::timing::{self, PhoneSeg};

/// The inner-lip gap (mm) of one utterance, frame by frame, in each style.
#[derive(Clone, Debug)]
pub struct LipCurves {
    /// The utterance's phones.
    pub phones: Vec<PhoneSeg>,
    /// Style names, in column order.
    pub styles: Vec<String>,
    /// `gap_mm[style][frame]`: `HeadModel::lip_gap` of `HeadModel::vertices`, millimetres.
    pub gap_mm: Vec<Vec<f32>>,
}

impl LipCurves {
    /// Renders `phones` in every style on `head` and measures the lip gap of each frame's vertices.
    pub fn render(head: &HeadModel, phones: &[PhoneSeg], duration: f64, styles: &[Style]) -> anyhow::Result<LipCurves> {
        let teacher = Teacher::new(head)?;
        let mut gap_mm = Vec::new();
        for style in styles {
            let mut g = Vec::new();
            for w in teacher.render(phones, duration, style) {
                let expression = teacher.expression(&w, head.expression.len());
                let v = head.vertices(&FaceParams { expression: &expression, ..Default::default() })?;
                g.push(head.lip_gap(&v)? * 1000.0);
            }
            gap_mm.push(g);
        }
        Ok(LipCurves { phones: phones.to_vec(), styles: styles.iter().map(|s| s.name.clone()).collect(), gap_mm })
    }

    /// The curves of utterance `id` of a corpus, in all of its manifest's styles.
    pub fn from_corpus(head: &HeadModel, corpus_dir: &Path, id: &str) -> anyhow::Result<LipCurves> {
        let m = Manifest::load(corpus_dir)?;
        let e = m.utterances.iter().find(|e| e.id == id).with_context(|| format!("no utterance `{id}` in {}", corpus_dir.display()))?;
        let phones = timing::load_tsv(&corpus_dir.join(&e.phones))?;
        LipCurves::render(head, &phones, e.duration_s, &m.styles)
    }

    /// CSV: `time_s` then one column per style, one row per 60 fps frame.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("time_s");
        for name in &self.styles {
            s.push(',');
            s.push_str(name);
        }
        s.push('\n');
        let n = self.gap_mm.first().map_or(0, Vec::len);
        for i in 0..n {
            write!(s, "{:.5}", i as f64 / FPS).unwrap();
            for g in &self.gap_mm {
                write!(s, ",{:.4}", g[i]).unwrap();
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phones::Phone;
    use crate::styles::default_styles;
    use crate::teacher::default_head;

    #[test]
    fn curves_close_at_bilabials_and_open_on_vowels_in_every_style() {
        // "pa ma ba" with pauses around
        let names = ["sil", "p", "aa", "m", "aa", "b", "aa", "sil"];
        let lens = [0.2, 0.08, 0.2, 0.08, 0.2, 0.08, 0.2, 0.3];
        let mut t = 0.0;
        let phones: Vec<PhoneSeg> = names
            .iter()
            .zip(lens)
            .map(|(n, d)| {
                let p = PhoneSeg { start: t, end: t + d, phone: Phone::ALL.iter().copied().find(|p| p.name() == *n).unwrap() };
                t += d;
                p
            })
            .collect();
        let head = default_head().unwrap();
        let c = LipCurves::render(&head, &phones, t, &default_styles()).unwrap();
        assert_eq!(c.styles.len(), 8);
        let frame = |s: f64| (s * FPS).round() as usize;
        for (name, g) in c.styles.iter().zip(&c.gap_mm) {
            assert_eq!(g.len(), voca::net::frame_count(t as f32));
            for p in phones.iter().filter(|p| p.phone.is_bilabial()) {
                assert!(g[frame(p.mid())] < 1.0, "{name}: gap {} mm at {:?}", g[frame(p.mid())], p);
            }
            for p in phones.iter().filter(|p| p.phone.is_vowel()) {
                assert!(g[frame(p.mid())] > 5.0, "{name}: gap {} mm at {:?}", g[frame(p.mid())], p);
            }
        }
        let csv = c.to_csv();
        assert!(csv.starts_with("time_s,neutral,"));
        assert_eq!(csv.lines().count(), 1 + c.gap_mm[0].len());
    }
}
