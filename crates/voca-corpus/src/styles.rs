//! Speaking styles: eight parameterisations of the teacher, the analogue of VOCA's eight training
//! subjects. The shipped set is `data/styles.ron`; [`Style`] documents each parameter.

use serde::{Deserialize, Serialize};

/// One speaking style: how the teacher turns phones into face motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Style {
    /// Short name, used in file names.
    pub name: String,
    /// What the style looks like.
    pub description: String,
    /// Scales the jaw opening of every phone.
    pub jaw_gain: f32,
    /// Scales the lip-only opening (lower lip down, upper lip up) of open vowels.
    pub lip_gain: f32,
    /// Scales rounding and funnelling (uw, ow, w, sh …).
    pub round_gain: f32,
    /// Scales spreading (iy, ih, eh, s …).
    pub spread_gain: f32,
    /// Overall articulation amplitude, applied on top of the gains.
    pub amplitude: f32,
    /// How far the face leads the sound, seconds (0 … 0.05).
    pub lead_s: f32,
    /// Width of the dominance functions, seconds: larger is smoother, with more coarticulation.
    pub smoothness_s: f32,
    /// Left/right imbalance, −0.4 … 0.4: the left side's shapes are scaled by `1 + asymmetry`, the
    /// right side's by `1 − asymmetry`, and the mouth shifts a little towards the stronger side.
    pub asymmetry: f32,
    /// A constant smile (mouthSmile weight) under the speech.
    pub smile_bias: f32,
    /// How much the tongue shows on th and dh, 0 … 1.
    pub tongue: f32,
    /// How much the mouth opens to breathe in during pauses, 0 … 1.
    pub breath: f32,
}

/// The shipped styles, as text.
pub const DEFAULT_STYLES_RON: &str = include_str!("../data/styles.ron");

/// The eight shipped styles.
pub fn default_styles() -> Vec<Style> {
    parse(DEFAULT_STYLES_RON).expect("data/styles.ron is valid")
}

/// Parses a RON list of styles and checks each is in range.
pub fn parse(text: &str) -> anyhow::Result<Vec<Style>> {
    let styles: Vec<Style> = ron::from_str(text)?;
    for s in &styles {
        s.validate()?;
    }
    Ok(styles)
}

/// Loads styles from a RON file.
pub fn load(path: &std::path::Path) -> anyhow::Result<Vec<Style>> {
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

impl Style {
    /// Unit gains, no lead, no asymmetry, no smile: the mapping the teacher's jaw targets are
    /// calibrated in.
    pub fn neutral_mapping() -> Style {
        Style {
            name: "unit".into(),
            description: "unit gains".into(),
            jaw_gain: 1.0,
            lip_gain: 1.0,
            round_gain: 1.0,
            spread_gain: 1.0,
            amplitude: 1.0,
            lead_s: 0.0,
            smoothness_s: 0.04,
            asymmetry: 0.0,
            smile_bias: 0.0,
            tongue: 0.0,
            breath: 0.0,
        }
    }

    /// Checks every parameter is within its documented range.
    pub fn validate(&self) -> anyhow::Result<()> {
        let check = |what: &str, v: f32, lo: f32, hi: f32| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(anyhow::anyhow!("style `{}`: {what} = {v} is outside {lo} … {hi}", self.name))
            }
        };
        check("jaw_gain", self.jaw_gain, 0.0, 2.5)?;
        check("lip_gain", self.lip_gain, 0.0, 2.5)?;
        check("round_gain", self.round_gain, 0.0, 2.0)?;
        check("spread_gain", self.spread_gain, 0.0, 2.0)?;
        check("amplitude", self.amplitude, 0.3, 1.6)?;
        check("lead_s", self.lead_s, 0.0, 0.05)?;
        check("smoothness_s", self.smoothness_s, 0.01, 0.12)?;
        check("asymmetry", self.asymmetry, -0.4, 0.4)?;
        check("smile_bias", self.smile_bias, 0.0, 0.5)?;
        check("tongue", self.tongue, 0.0, 1.0)?;
        check("breath", self.breath, 0.0, 1.0)?;
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            anyhow::bail!("style name `{}` must be a non-empty identifier", self.name);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_distinct_valid_styles_ship() {
        let s = default_styles();
        assert_eq!(s.len(), voca::NUM_STYLES);
        let names: std::collections::HashSet<_> = s.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names.len(), 8);
        for (i, a) in s.iter().enumerate() {
            for b in &s[i + 1..] {
                assert_ne!(
                    (a.jaw_gain, a.lip_gain, a.amplitude, a.lead_s, a.asymmetry),
                    (b.jaw_gain, b.lip_gain, b.amplitude, b.lead_s, b.asymmetry)
                );
            }
        }
    }

    #[test]
    fn out_of_range_is_refused() {
        let mut s = default_styles().remove(0);
        s.lead_s = 0.08;
        assert!(s.validate().unwrap_err().to_string().contains("lead_s"));
        assert!(parse("[(name: \"x\")]").is_err());
    }
}
