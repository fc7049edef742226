//! Text to speech with exact phone timings, from three engines run as subprocesses:
//!
//! - **eSpeak NG** through `tools/espeak-phonemes` (a small GPL program of this repository, built on
//!   first use: libespeak-ng is GPL-3, so no crate links it); timings from its phoneme events.
//! - **flite** (`flite -psdur`, which prints each phone's end time).
//! - **festival** (a Scheme script that walks the utterance's `Segment` relation).
//!
//! Every engine's audio is decoded and resampled to 16 kHz mono by [`voca::audio`]; its phone
//! names are mapped to the unified set ([`crate::phones`]) and the phones cover the audio exactly
//! ([`crate::timing::unify`]). Speed and pitch are the engines' own controls, so the timings they
//! report stay exact.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use voca::audio::{AudioClip, AudioOptions};

use crate::phones::Engine;
use crate::timing::{self, PhoneSeg, RawSeg};

/// A voice: an engine's voice (with its variant) and who it sounds like.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Voice {
    /// Identifier used in file names and manifests, unique in a catalogue: `flite-slt`,
    /// `espeak-en-us+f3`.
    pub id: String,
    /// The engine.
    pub engine: Engine,
    /// The engine's own name for the voice: `slt`, `en-us+f3`, `kal_diphone`.
    pub name: String,
    /// Language tag of the text it speaks (`en`, `de`, …).
    pub language: String,
    /// Who the voice sounds like: voices made from one recorded speaker or one synthesiser
    /// timbre share it, and splits keep a speaker on one side only.
    pub speaker: String,
}

/// Speed and pitch of one utterance, as factors of the voice's normal ones.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prosody {
    /// Speaking rate: 1.2 is 20 % faster than the voice's normal rate.
    pub rate: f32,
    /// Pitch: 1.1 is 10 % higher. Ignored by voices that have no pitch control (flite's `rms`,
    /// festival's HTS voice).
    pub pitch: f32,
}

impl Default for Prosody {
    fn default() -> Self {
        Prosody { rate: 1.0, pitch: 1.0 }
    }
}

/// Speech with its phones.
#[derive(Clone, Debug)]
pub struct Utterance {
    /// 16 kHz mono audio.
    pub audio: AudioClip,
    /// Phones of the unified set covering the audio from 0 to its duration.
    pub phones: Vec<PhoneSeg>,
}

impl Utterance {
    /// Duration of the audio in seconds.
    pub fn duration(&self) -> f64 {
        self.audio.samples.len() as f64 / f64::from(self.audio.sample_rate)
    }
}

/// The engines found on this machine.
#[derive(Clone, Debug, Default)]
pub struct Engines {
    /// The `espeak-phonemes` helper, if eSpeak NG is installed and the helper could be built.
    pub espeak: Option<PathBuf>,
    /// The `flite` program.
    pub flite: Option<PathBuf>,
    /// The `festival` program.
    pub festival: Option<PathBuf>,
    /// Why an engine is missing, one line each.
    pub missing: Vec<String>,
}

impl Engines {
    /// Finds the engines (once per process; later calls return the same answer).
    pub fn detect() -> &'static Engines {
        static ENGINES: OnceLock<Engines> = OnceLock::new();
        ENGINES.get_or_init(|| {
            let mut e = Engines::default();
            match espeak_helper() {
                Ok(p) => e.espeak = Some(p),
                Err(why) => e.missing.push(format!("espeak: {why:#}")),
            }
            match which("flite") {
                Some(p) => e.flite = Some(p),
                None => e.missing.push("flite: `flite` is not on PATH (apt-get install flite)".into()),
            }
            match which("festival") {
                Some(p) => e.festival = Some(p),
                None => e.missing.push("festival: `festival` is not on PATH (apt-get install festival festvox-kallpc16k …)".into()),
            }
            e
        })
    }

    /// Whether an engine can be used.
    pub fn has(&self, engine: Engine) -> bool {
        match engine {
            Engine::Espeak => self.espeak.is_some(),
            Engine::Flite => self.flite.is_some(),
            Engine::Festival => self.festival.is_some(),
            Engine::Recording => false,
        }
    }

    /// Synthesises `text` with `voice`, using `scratch` for the engine's files: 16 kHz audio and
    /// phones of the unified set.
    pub fn synthesize(&self, voice: &Voice, prosody: Prosody, text: &str, scratch: &Path) -> anyhow::Result<Utterance> {
        let (audio, raw) = self.speak_raw(voice, prosody, text, scratch)?;
        let duration = audio.samples.len() as f64 / f64::from(audio.sample_rate);
        let mut phones = timing::unify(voice.engine, &raw, duration);
        if voice.engine == Engine::Espeak {
            timing::move_closures_to_stops(&mut phones, &audio.samples, audio.sample_rate);
        }
        timing::check_coverage(&phones, duration).map_err(|e| anyhow::anyhow!("{}: {e}", voice.id))?;
        Ok(Utterance { audio, phones })
    }

    /// Synthesises `text` with `voice`: 16 kHz audio and the segments as the engine named them.
    pub fn speak_raw(&self, voice: &Voice, prosody: Prosody, text: &str, scratch: &Path) -> anyhow::Result<(AudioClip, Vec<RawSeg>)> {
        let text = clean_text(text);
        if text.is_empty() {
            bail!("nothing to say");
        }
        let wav = scratch.join("tts.wav");
        let raw = match voice.engine {
            Engine::Espeak => {
                let helper = self.espeak.as_ref().context("eSpeak NG is not available")?;
                let tsv = scratch.join("tts.tsv");
                let wpm = (175.0 * prosody.rate).round().clamp(80.0, 450.0) as i32;
                let pitch = (50.0 * prosody.pitch).round().clamp(0.0, 100.0) as i32;
                run(Command::new(helper).arg(&voice.name).arg(wpm.to_string()).arg(pitch.to_string()).arg(&wav).arg(&tsv).arg(&text))?;
                let bytes = std::fs::read(&tsv).with_context(|| format!("reading {}", tsv.display()))?;
                timing::read_rows(&String::from_utf8_lossy(&bytes))?
            }
            Engine::Flite => {
                let flite = self.flite.as_ref().context("flite is not available")?;
                let mut cmd = Command::new(flite);
                cmd.args(["-voice", &voice.name, "-psdur"]);
                cmd.args(["--setf", &format!("duration_stretch={:.4}", 1.0 / prosody.rate)]);
                if let Some(f0) = flite_f0(&voice.name) {
                    cmd.args(["--setf", &format!("int_f0_target_mean={:.1}", f0 * prosody.pitch)]);
                }
                cmd.arg("-t").arg(&text).arg("-o").arg(&wav);
                parse_psdur(&run(&mut cmd)?)?
            }
            Engine::Festival => {
                let festival = self.festival.as_ref().context("festival is not available")?;
                let tsv = scratch.join("tts.tsv");
                let script = scratch.join("tts.scm");
                std::fs::write(&script, festival_script(&voice.name, prosody, &text, &wav, &tsv))?;
                run(Command::new(festival).arg("-b").arg(&script))?;
                let rows = std::fs::read_to_string(&tsv).with_context(|| format!("festival wrote no segments for {text:?}"))?;
                timing::read_rows(&rows)?
            }
            Engine::Recording => bail!("{}: a recording has no engine to speak with", voice.id),
        };
        let audio = AudioClip::load(&wav, &AudioOptions::default()).with_context(|| format!("{} audio", voice.id))?;
        Ok((audio, raw))
    }
}

impl Engines {
    /// eSpeak NG's phonemes for each line (no audio is made), mapped to the unified set: one phone
    /// sequence per line, word boundaries not marked.
    pub fn espeak_phonemise(&self, voice: &str, lines: &[String]) -> anyhow::Result<Vec<Vec<crate::Phone>>> {
        Ok(self
            .espeak_phoneme_names(voice, lines)?
            .into_iter()
            .map(|names| {
                names
                    .iter()
                    .filter_map(|n| match crate::phones::map_or_fallback(Engine::Espeak, n) {
                        crate::phones::Mapped::Phones(p) => Some(p),
                        crate::phones::Mapped::Skip => None,
                    })
                    .flatten()
                    .filter(|&p| p != crate::Phone::Sil)
                    .collect()
            })
            .collect())
    }

    /// eSpeak NG's IPA phoneme names for each line, as it writes them (no audio is made).
    pub fn espeak_phoneme_names(&self, voice: &str, lines: &[String]) -> anyhow::Result<Vec<Vec<String>>> {
        use std::io::Write;
        let helper = self.espeak.as_ref().context("eSpeak NG is not available")?;
        let mut child = Command::new(helper)
            .args(["--phonemes", voice])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .context("running espeak-phonemes")?;
        let mut stdin = child.stdin.take().context("helper stdin")?;
        let input: String = lines.iter().map(|l| clean_text(l) + "\n").collect();
        let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
        let out = child.wait_with_output()?;
        writer.join().map_err(|_| anyhow::anyhow!("writer thread panicked"))??;
        if !out.status.success() {
            bail!("espeak-phonemes --phonemes failed: {}", String::from_utf8_lossy(&out.stderr).trim());
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let mut result = Vec::with_capacity(lines.len());
        for line in text.lines() {
            result.push(line.split(|c: char| c.is_whitespace() || c == '_').filter(|n| !n.is_empty()).map(String::from).collect());
        }
        if result.len() != lines.len() {
            bail!("espeak-phonemes returned {} lines for {}", result.len(), lines.len());
        }
        Ok(result)
    }
}

/// One line of plain text: control characters and line breaks become spaces.
fn clean_text(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect::<String>().split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The default mean F0 of flite voices that honour `int_f0_target_mean`.
fn flite_f0(voice: &str) -> Option<f32> {
    match voice {
        "kal" | "kal16" => Some(105.0),
        "awb" => Some(115.0),
        "slt" => Some(170.0),
        _ => None,
    }
}

/// Parses flite's `-psdur` output: `pau:0.184 dh:0.236 …`, each phone with its end time.
pub fn parse_psdur(out: &str) -> anyhow::Result<Vec<RawSeg>> {
    let mut rows = Vec::new();
    let mut start = 0.0;
    for tok in out.split_whitespace() {
        let Some((name, end)) = tok.rsplit_once(':') else { continue };
        let Ok(end) = end.parse::<f64>() else { continue };
        rows.push(RawSeg { start, end, name: name.to_string() });
        start = end;
    }
    if rows.is_empty() {
        bail!("flite printed no phone durations");
    }
    Ok(rows)
}

/// A string literal for festival's Scheme reader.
fn scheme_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        if c == '"' || c == '\\' {
            out.push('\\');
        }
        out.push(c);
    }
    out.push('"');
    out
}

/// The festival script for one utterance: select the voice, set speed and pitch, synthesise,
/// save the wave and write each segment's start, end and name.
fn festival_script(voice: &str, prosody: Prosody, text: &str, wav: &Path, tsv: &Path) -> String {
    let mut s = format!("(voice_{voice})\n");
    if voice.ends_with("_hts") {
        s += &format!("(set! hts_engine_params (append hts_engine_params (list (list \"-r\" {:.4}))))\n", prosody.rate);
    } else {
        s += &format!("(Parameter.set 'Duration_Stretch {:.4})\n", 1.0 / prosody.rate);
        s += &format!(
            "(set! int_lr_params '((target_f0_mean {:.1}) (target_f0_std {:.1}) (model_f0_mean 170) (model_f0_std 34)))\n",
            105.0 * prosody.pitch,
            14.0 * prosody.pitch
        );
    }
    s += &format!("(set! utt (utt.synth (eval (list 'Utterance 'Text {}))))\n", scheme_string(text));
    s += &format!("(utt.save.wave utt {} 'riff)\n", scheme_string(&wav.display().to_string()));
    s += &format!("(set! fd (fopen {} \"w\"))\n", scheme_string(&tsv.display().to_string()));
    s += "(mapcar (lambda (seg) (format fd \"%f\\t%f\\t%s\\n\" (item.feat seg \"segment_start\") (item.feat seg \"end\") (item.name seg))) (utt.relation.items utt 'Segment))\n";
    s += "(fclose fd)\n";
    s
}

/// Runs a command; its standard output on success, its error output in the error.
fn run(cmd: &mut Command) -> anyhow::Result<String> {
    let out = cmd.output().with_context(|| format!("running {:?}", cmd.get_program()))?;
    if !out.status.success() {
        bail!("{:?} failed ({}): {}", cmd.get_program(), out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// A program on PATH.
fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(name)).find(|p| p.is_file()))
}

/// The source of the eSpeak NG helper in this repository.
pub fn espeak_helper_source() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/espeak-phonemes/espeak-phonemes.c")
}

/// Finds or builds the `espeak-phonemes` helper: `$VOCA_ESPEAK_PHONEMES`, else `espeak-phonemes`
/// on PATH, else built with `cc` from the repository's source into `voca-corpus-tools/` under
/// `$CARGO_TARGET_DIR` (or the temporary directory) and rebuilt when the source is newer.
pub fn espeak_helper() -> anyhow::Result<PathBuf> {
    if let Some(p) = std::env::var_os("VOCA_ESPEAK_PHONEMES") {
        return Ok(PathBuf::from(p));
    }
    if let Some(p) = which("espeak-phonemes") {
        return Ok(p);
    }
    if which("espeak-ng").is_none() && !Path::new("/usr/include/espeak-ng/speak_lib.h").exists() {
        bail!("eSpeak NG is not installed (apt-get install espeak-ng libespeak-ng-dev)");
    }
    let src = espeak_helper_source();
    if !src.exists() {
        bail!("the helper's source {} is missing; set VOCA_ESPEAK_PHONEMES to a built espeak-phonemes", src.display());
    }
    let dir = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(std::env::temp_dir).join("voca-corpus-tools");
    std::fs::create_dir_all(&dir)?;
    let bin = dir.join("espeak-phonemes");
    let fresh = match (std::fs::metadata(&bin).and_then(|m| m.modified()), std::fs::metadata(&src).and_then(|m| m.modified())) {
        (Ok(b), Ok(s)) => b >= s,
        _ => false,
    };
    if !fresh {
        let tmp = dir.join(format!("espeak-phonemes.{}", std::process::id()));
        let out = Command::new("cc")
            .args(["-O2", "-o"])
            .arg(&tmp)
            .arg(&src)
            .arg("-lespeak-ng")
            .output()
            .context("running cc to build espeak-phonemes")?;
        if !out.status.success() {
            bail!("building espeak-phonemes failed (needs libespeak-ng-dev): {}", String::from_utf8_lossy(&out.stderr).trim());
        }
        std::fs::rename(&tmp, &bin)?;
    }
    Ok(bin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psdur_is_parsed_into_contiguous_rows() {
        let rows = parse_psdur("pau:0.184 dh:0.236 ax:0.265 \n").unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[1], RawSeg { start: 0.184, end: 0.236, name: "dh".into() });
        assert!(parse_psdur("nothing here").is_err());
    }

    #[test]
    fn scheme_strings_are_escaped() {
        assert_eq!(scheme_string(r#"say "hi" \ now"#), r#""say \"hi\" \\ now""#);
        let s = festival_script("kal_diphone", Prosody::default(), "It's \"fine\".", Path::new("/x/a.wav"), Path::new("/x/a.tsv"));
        assert!(s.contains(r#"(list 'Utterance 'Text "It's \"fine\".")"#));
        assert!(s.contains("Duration_Stretch 1.0000"));
    }

    #[test]
    fn text_is_one_clean_line() {
        assert_eq!(clean_text(" a\tb\n\nc "), "a b c");
    }
}
