//! The input data, read from an unzipped `anny` wheel.
//!
//! | file (under `anny/data/`) | what |
//! |---|---|
//! | `mpfb2/3dobjs/base.obj` | the MakeHuman hm08 base mesh with its helper geometry |
//! | `mpfb2/rigs/standard/rig.default.json` | bones and where they sit on the mesh |
//! | `mpfb2/rigs/standard/weights.default.json` | skin weights per bone |
//! | `faceunits01/targets/faceunits/*.target` | the 52 ARKit face shapes |
//! | `mpfb2/targets/target.json`, `mpfb2/targets/*/*.target.gz` | identity modifiers |

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::obj::ObjMesh;
use crate::rig::{Rig, SkinWeights};
use crate::target::Target;

/// Relative paths inside the unzipped wheel.
pub const BASE_OBJ: &str = "anny/data/mpfb2/3dobjs/base.obj";
/// The rig.
pub const RIG: &str = "anny/data/mpfb2/rigs/standard/rig.default.json";
/// Its skin weights.
pub const WEIGHTS: &str = "anny/data/mpfb2/rigs/standard/weights.default.json";
/// The folder of ARKit face shapes.
pub const FACEUNITS: &str = "anny/data/faceunits01/targets/faceunits";
/// The folder of modifier targets.
pub const TARGETS: &str = "anny/data/mpfb2/targets";
/// The licence of the MakeHuman data.
pub const LICENSE: &str = "anny/data/mpfb2/LICENSE.md";

/// Everything read from the wheel; modifier targets are read when asked for.
pub struct Source {
    /// The root folder (the unzipped wheel).
    pub root: PathBuf,
    /// The base mesh.
    pub obj: ObjMesh,
    /// The rig.
    pub rig: Rig,
    /// Its skin weights.
    pub weights: SkinWeights,
    /// The face shapes by name (file stem).
    pub faceunits: BTreeMap<String, Target>,
    /// `target.json`: modifier categories, if present.
    pub target_index: Option<serde_json::Value>,
}

impl Source {
    /// Reads the data under `root` (the folder holding `anny/`).
    pub fn load(root: &Path) -> Result<Source> {
        if !root.join(BASE_OBJ).is_file() {
            bail!("{} does not hold an unzipped anny wheel (no {BASE_OBJ})", root.display());
        }
        let obj = ObjMesh::load(&root.join(BASE_OBJ))?;
        let rig = Rig::load(&root.join(RIG))?;
        let weights = SkinWeights::load(&root.join(WEIGHTS))?;
        let dir = root.join(FACEUNITS);
        let mut faceunits = BTreeMap::new();
        let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()?;
        entries.sort();
        for p in entries {
            if p.extension().is_some_and(|e| e == "target")
                && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
            {
                faceunits.insert(stem.to_string(), Target::load(&p)?);
            }
        }
        let index_path = root.join(TARGETS).join("target.json");
        let target_index = if index_path.is_file() {
            let text = std::fs::read_to_string(&index_path).with_context(|| format!("reading {}", index_path.display()))?;
            Some(serde_json::from_str(&text).with_context(|| format!("parsing {}", index_path.display()))?)
        } else {
            None
        };
        Ok(Source { root: root.to_path_buf(), obj, rig, weights, faceunits, target_index })
    }

    /// Reads a modifier target by its path below the targets folder, without extension
    /// (`nose/nose-hump-incr`); `.target.gz` is tried before `.target`.
    pub fn modifier(&self, rel: &str) -> Result<Target> {
        let base = self.root.join(TARGETS).join(rel);
        for ext in ["target.gz", "target"] {
            let p = base.with_file_name(format!("{}.{ext}", base.file_name().and_then(|s| s.to_str()).unwrap_or_default()));
            if p.is_file() {
                return Target::load(&p);
            }
        }
        bail!("no target {rel} under {}", self.root.join(TARGETS).display())
    }

    /// The targets of a modifier category of `target.json` (such as `nose-hump-decr-incr` in
    /// group `nose`): `(path, sign)` with sign +1 for the positive side, −1 for the negative
    /// side; a one-sided category gives its targets with +1. Left and right targets are both given.
    pub fn category(&self, group: &str, name: &str) -> Result<Vec<(String, f64)>> {
        let idx = self.target_index.as_ref().context("the data has no target.json")?;
        let cats = idx[group]["categories"].as_array().with_context(|| format!("target.json has no group `{group}`"))?;
        let cat = cats.iter().find(|c| c["name"] == name).with_context(|| format!("target.json has no category `{name}` in `{group}`"))?;
        let mut out = Vec::new();
        if let Some(ops) = cat["opposites"].as_object().filter(|o| o.values().any(|v| v.as_str().is_some_and(|s| !s.is_empty()))) {
            for (k, v) in ops {
                let Some(t) = v.as_str().filter(|s| !s.is_empty()) else { continue };
                let sign = if k.starts_with("positive") {
                    1.0
                } else if k.starts_with("negative") {
                    -1.0
                } else {
                    bail!("category `{name}`: unknown side `{k}`");
                };
                out.push((format!("{group}/{t}"), sign));
            }
        } else {
            for t in cat["targets"].as_array().with_context(|| format!("category `{name}` lists no targets"))? {
                out.push((format!("{group}/{}", t.as_str().context("target name")?), 1.0));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }
}
