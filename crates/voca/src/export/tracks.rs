//! Mouth tracks in the formats other tools read: Rhubarb Lip Sync's four (TSV, JSON, XML and
//! Moho's `.dat` switch file, as Rhubarb 1.14 writes them), per-frame viseme curves (OVR and VRM
//! weights, JSON) and Live Link Face's CSV (ARKit-52 and head and eye rotations, for Unreal and
//! Blender). The shapes and weights come from [`crate::visemes`].

use glam::EulerRot;
use serde::Serialize;

use crate::anim::CodeClip;
use crate::audio::AudioClip;
use crate::export::{BakeSettings, ExportError, check_topology};
use crate::head::HeadModel;
use crate::net::VocaModel;
use crate::visemes::{ExtendedShapes, MouthCue, MouthReader, MouthRules, MouthShape, OVR, VRM, Visemes, clip_visemes, cues, pauses};

/// The visemes of every frame of a line.
#[derive(Clone, Debug)]
pub struct MouthTrack {
    /// Frames per second.
    pub fps: f32,
    /// Length of the line, seconds.
    pub duration: f64,
    /// Per frame.
    pub frames: Vec<Visemes>,
}

impl MouthTrack {
    /// The track of `clip` (the model's codes of `audio`) in `settings.style`, read on `head`
    /// (the model's topology); the audio gives the pauses (Rhubarb's X).
    pub fn new(
        clip: &CodeClip,
        model: &VocaModel,
        head: &HeadModel,
        settings: &BakeSettings,
        audio: Option<&AudioClip>,
        rules: &MouthRules,
    ) -> Result<MouthTrack, ExportError> {
        check_topology(model, head)?;
        if clip.frames() == 0 {
            return Err(ExportError::EmptyClip);
        }
        let reader = MouthReader::new(model, head).map_err(|e| ExportError::NoExpressions(e.to_string()))?;
        let mouths = reader.clip(model, &settings.codes(clip, model)?);
        let pause = audio.map(|a| pauses(rules, &a.samples, a.sample_rate, mouths.len(), clip.fps)).unwrap_or_default();
        Ok(MouthTrack { fps: clip.fps, duration: clip.duration as f64, frames: clip_visemes(rules, &mouths, &pause) })
    }

    /// Rhubarb's shape of every frame.
    pub fn shapes(&self) -> Vec<MouthShape> {
        self.frames.iter().map(|v| v.shape).collect()
    }

    /// Rhubarb's cues, with the extended shapes `extended`.
    pub fn cues(&self, extended: ExtendedShapes) -> Vec<MouthCue> {
        cues(&self.shapes(), self.fps, self.duration, extended)
    }
}

/// A time as Rhubarb writes it: seconds with two decimals.
fn secs(t: f64) -> String {
    format!("{:.2}", (t * 100.0).round() / 100.0)
}

/// Rhubarb's TSV: `start<TAB>shape` per cue, then the clip's end with X.
pub fn rhubarb_tsv(cues: &[MouthCue], duration: f64) -> String {
    let mut out = String::new();
    for c in cues {
        out.push_str(&format!("{}\t{}\n", secs(c.start), c.shape.letter()));
    }
    out.push_str(&format!("{}\tX\n", secs(duration)));
    out
}

/// Rhubarb's JSON: `metadata` (`soundFile`, `duration`) and `mouthCues` (`start`, `end`, `value`),
/// laid out as Rhubarb writes it.
pub fn rhubarb_json(cues: &[MouthCue], duration: f64, sound_file: &str) -> String {
    let file = serde_json::to_string(sound_file).expect("a string serialises");
    let mut out =
        format!("{{\n  \"metadata\": {{\n    \"soundFile\": {file},\n    \"duration\": {}\n  }},\n  \"mouthCues\": [\n", secs(duration));
    for (k, c) in cues.iter().enumerate() {
        let comma = if k + 1 < cues.len() { "," } else { "" };
        out.push_str(&format!(
            "    {{ \"start\": {}, \"end\": {}, \"value\": \"{}\" }}{comma}\n",
            secs(c.start),
            secs(c.end),
            c.shape.letter()
        ));
    }
    out.push_str("  ]\n}\n");
    out
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").replace('\'', "&apos;")
}

/// Rhubarb's XML: `<rhubarbResult>` with `<metadata>` and `<mouthCues>`.
pub fn rhubarb_xml(cues: &[MouthCue], duration: f64, sound_file: &str) -> String {
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<rhubarbResult>\n  <metadata>\n");
    out.push_str(&format!(
        "    <soundFile>{}</soundFile>\n    <duration>{}</duration>\n  </metadata>\n  <mouthCues>\n",
        xml_escape(sound_file),
        secs(duration)
    ));
    for c in cues {
        out.push_str(&format!("    <mouthCue start=\"{}\" end=\"{}\">{}</mouthCue>\n", secs(c.start), secs(c.end), c.shape.letter()));
    }
    out.push_str("  </mouthCues>\n</rhubarbResult>\n");
    out
}

/// Frame rates Moho's switch files may use, as Rhubarb allows them.
pub const DAT_FRAME_RATES: std::ops::RangeInclusive<u32> = 24..=100;

/// Moho's switch file (`.dat`): `MohoSwitch1`, then `FRAME SHAPE` lines, FRAME = 1 +
/// floor(start × `frame_rate`), the start in hundredths of a second as the other formats
/// write it. Cues that fall into a frame already written are dropped (a
/// closure, A, takes the frame from a cue before it in that frame: a seal is never lost to
/// rounding), and so is a line that repeats the shape before it; then Rhubarb's closing X at
/// the clip's end frame, whatever came before it.
/// With `preston_blair` the shapes are named MBP, etc, E, AI, O, U, FV, L and rest.
pub fn moho_dat(cues: &[MouthCue], duration: f64, frame_rate: u32, preston_blair: bool) -> Result<String, ExportError> {
    if !DAT_FRAME_RATES.contains(&frame_rate) {
        return Err(ExportError::Json(format!("the .dat frame rate must be 24 to 100, not {frame_rate}")));
    }
    // from the times as the other formats write them (hundredths), so all four agree
    let frame = |t: f64| 1 + ((t * 100.0).round() / 100.0 * frame_rate as f64 + 1e-9).floor() as u64;
    let mut lines: Vec<(u64, MouthShape)> = Vec::new();
    for c in cues {
        let f = frame(c.start);
        match lines.last_mut() {
            Some(last) if last.0 == f => {
                if c.shape == MouthShape::A {
                    last.1 = MouthShape::A;
                }
            }
            _ => lines.push((f, c.shape)),
        }
    }
    lines.dedup_by(|b, a| a.1 == b.1);
    let end = frame(duration);
    if lines.last().is_none_or(|l| l.0 < end) {
        lines.push((end, MouthShape::X));
    }
    let name = |s: MouthShape| if preston_blair { s.preston_blair().to_string() } else { s.letter().to_string() };
    let mut out = String::from("MohoSwitch1\n");
    for (f, s) in lines {
        out.push_str(&format!("{f} {}\n", name(s)));
    }
    Ok(out)
}

#[derive(Serialize)]
struct VisemeFrame {
    time: f32,
    shape: String,
    ovr: Vec<f32>,
    vrm: Vec<f32>,
}

#[derive(Serialize)]
struct VisemeFile<'a> {
    format: &'static str,
    version: u32,
    fps: f32,
    duration: f64,
    frames: usize,
    ovr_names: &'a [&'a str],
    vrm_names: &'a [&'a str],
    data: Vec<VisemeFrame>,
}

/// Viseme curves (`--format visemes-json`): per frame the time, Rhubarb's shape, the 15 OVR
/// weights and the VRM weights, in the orders of `ovr_names` and `vrm_names`.
pub fn visemes_json(track: &MouthTrack) -> Result<String, ExportError> {
    let round = |x: f32| (x * 1e4).round() / 1e4;
    let data = track
        .frames
        .iter()
        .enumerate()
        .map(|(t, v)| VisemeFrame {
            time: round(t as f32 / track.fps),
            shape: v.shape.letter().to_string(),
            ovr: v.ovr.iter().map(|&x| round(x)).collect(),
            vrm: v.vrm.iter().map(|&x| round(x)).collect(),
        })
        .collect();
    let file = VisemeFile {
        format: "voca-visemes",
        version: 1,
        fps: track.fps,
        duration: track.duration,
        frames: track.frames.len(),
        ovr_names: &OVR,
        vrm_names: &VRM,
        data,
    };
    serde_json::to_string(&file).map_err(|e| ExportError::Json(e.to_string()))
}

/// The 52 ARKit blendshapes in the order Live Link Face writes them (camelCase, as ARKit names
/// them; the CSV header capitalises the first letter). The app's order is not
/// [`crate::head::ARKIT_52`]'s: it puts `jawRight` before `jawLeft` and `mouthRight` before
/// `mouthLeft` (a test holds the two lists to exactly that difference).
pub const LIVE_LINK_ARKIT: [&str; 52] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawRight",
    "jawLeft",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthRight",
    "mouthLeft",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

/// The rotation columns that follow the blendshapes in a Live Link Face CSV.
pub const LIVE_LINK_ROTATIONS: [&str; 9] =
    ["HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll"];

/// The header of a Live Link Face CSV: `Timecode,BlendShapeCount,` the 52 names, the 9 rotations.
pub fn live_link_header() -> String {
    let mut cols = vec!["Timecode".to_string(), "BlendShapeCount".to_string()];
    cols.extend(LIVE_LINK_ARKIT.iter().map(|n| {
        let mut c = n.chars();
        c.next().map(|f| f.to_ascii_uppercase().to_string() + c.as_str()).unwrap_or_default()
    }));
    cols.extend(LIVE_LINK_ROTATIONS.iter().map(|s| s.to_string()));
    cols.join(",")
}

/// A Live Link Face timecode `HH:MM:SS:FF.mmm`: FF the frame of a 30 fps timecode and mmm the
/// thousandths of a frame, as the app writes it when it records at 60 fps.
pub fn live_link_timecode(t: f64) -> String {
    let frames = t * 30.0;
    let whole = (frames + 1e-6).floor();
    let sub = ((frames - whole).max(0.0) * 1000.0).round().min(999.0) as u32;
    let f = whole as u64;
    let (ff, s) = (f % 30, f / 30);
    format!("{:02}:{:02}:{:02}:{:02}.{:03}", s / 3600, (s / 60) % 60, s % 60, ff, sub)
}

/// Live Link Face CSV (`.csv`): one row per frame, the model's ARKit weights (clamped to 0…1,
/// names the model lacks are 0) and the bake's head and eye rotations in radians (yaw about
/// the up axis, pitch about the side axis, roll about the forward axis; head = global × neck).
pub fn live_link_csv(clip: &CodeClip, model: &VocaModel, settings: &BakeSettings) -> Result<String, ExportError> {
    let meta = model.meta();
    if meta.arkit_names.is_empty() {
        return Err(ExportError::NoExpressions("Live Link Face CSV needs the model's ARKit output; this model has none".into()));
    }
    if clip.frames() == 0 {
        return Err(ExportError::EmptyClip);
    }
    let index: Vec<Option<usize>> = LIVE_LINK_ARKIT.iter().map(|n| meta.arkit_names.iter().position(|m| m == n)).collect();
    let r = &settings.pose.rotations;
    let euler = |q: glam::Quat| {
        let (yaw, pitch, roll) = q.to_euler(EulerRot::YXZ);
        [yaw, pitch, roll]
    };
    let mut rot = Vec::with_capacity(9);
    rot.extend(euler(r[0] * r[1]));
    rot.extend(euler(r[3]));
    rot.extend(euler(r[4]));
    let rot: Vec<String> = rot.iter().map(|x| format!("{:.6}", x + 0.0)).collect();
    let mixed = settings.codes(clip, model)?;
    let face = settings.emotion_face(model, &model.meta().arkit_names)?;
    let mut out = live_link_header();
    out.push('\n');
    for (t, code) in mixed.outer_iter().enumerate() {
        let code = code.as_standard_layout();
        let mut w = model.decode_arkit(code.view());
        w.iter_mut().zip(&face).for_each(|(w, f)| *w += f);
        out.push_str(&live_link_timecode(t as f64 / clip.fps as f64));
        out.push_str(&format!(",{}", LIVE_LINK_ARKIT.len() + LIVE_LINK_ROTATIONS.len()));
        for i in &index {
            let v = i.map_or(0.0, |i| w[i].clamp(0.0, 1.0));
            out.push_str(&format!(",{:.6}", v + 0.0));
        }
        for x in &rot {
            out.push(',');
            out.push_str(x);
        }
        out.push('\n');
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use MouthShape::*;

    fn cue(start: f64, end: f64, shape: MouthShape) -> MouthCue {
        MouthCue { start, end, shape }
    }

    #[test]
    fn rhubarb_layouts() {
        let c = [cue(0.0, 0.05, X), cue(0.05, 0.2, D), cue(0.2, 0.31, A)];
        assert_eq!(rhubarb_tsv(&c, 0.31), "0.00\tX\n0.05\tD\n0.20\tA\n0.31\tX\n");
        let j = rhubarb_json(&c, 0.31, "/tmp/a \"b\".wav");
        let v: serde_json::Value = serde_json::from_str(&j).unwrap();
        assert_eq!(v["metadata"]["soundFile"], "/tmp/a \"b\".wav");
        assert_eq!(v["metadata"]["duration"], 0.31);
        assert_eq!(v["mouthCues"][1]["value"], "D");
        assert_eq!(v["mouthCues"][1]["end"], 0.2);
        assert!(j.contains("{ \"start\": 0.05, \"end\": 0.20, \"value\": \"D\" },"));
        let x = rhubarb_xml(&c, 0.31, "a&b.wav");
        assert!(x.contains("<soundFile>a&amp;b.wav</soundFile>"));
        assert!(x.contains("<mouthCue start=\"0.20\" end=\"0.31\">A</mouthCue>"));
    }

    #[test]
    fn moho_frames_and_names() {
        // at 24 fps: 0.00 → 1, 0.05 → 2, 0.06 → 2 (dropped, not an A), 0.2 → 5, 0.21 → 6 (A)
        let c = [cue(0.0, 0.05, X), cue(0.05, 0.06, D), cue(0.06, 0.2, C), cue(0.2, 0.21, B), cue(0.21, 0.5, A)];
        assert_eq!(moho_dat(&c, 0.5, 24, false).unwrap(), "MohoSwitch1\n1 X\n2 D\n5 B\n6 A\n13 X\n");
        assert_eq!(moho_dat(&c, 0.5, 24, true).unwrap(), "MohoSwitch1\n1 rest\n2 AI\n5 etc\n6 MBP\n13 rest\n");
        // an A in a frame already taken wins it
        let c = [cue(0.0, 0.01, C), cue(0.01, 0.5, A)];
        assert_eq!(moho_dat(&c, 0.5, 24, false).unwrap(), "MohoSwitch1\n1 A\n13 X\n");
        assert!(moho_dat(&c, 0.5, 12, false).is_err());
    }

    #[test]
    fn live_link_header_has_63_columns() {
        let h = live_link_header();
        let cols: Vec<&str> = h.split(',').collect();
        assert_eq!(cols.len(), 63);
        assert_eq!(&cols[..3], ["Timecode", "BlendShapeCount", "EyeBlinkLeft"]);
        assert_eq!(cols[53], "TongueOut");
        assert_eq!(cols[62], "RightEyeRoll");
        assert_eq!(live_link_timecode(0.0), "00:00:00:00.000");
        assert_eq!(live_link_timecode(1.0 / 60.0), "00:00:00:00.500");
        assert_eq!(live_link_timecode(3661.5), "01:01:01:15.000");
        // the head's ARKit order with two pairs swapped, nothing else
        let mut ours = crate::head::ARKIT_52.to_vec();
        for (a, b) in [("jawLeft", "jawRight"), ("mouthLeft", "mouthRight")] {
            let (i, j) = (ours.iter().position(|n| *n == a).unwrap(), ours.iter().position(|n| *n == b).unwrap());
            ours.swap(i, j);
        }
        assert_eq!(ours, LIVE_LINK_ARKIT);
    }
}
