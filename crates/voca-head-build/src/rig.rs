//! The MakeHuman (MPFB) rig: bones with their parents and where their heads sit on the base
//! mesh, and the skin weights of each bone.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::obj::ObjMesh;

/// How a bone end is placed on the base mesh (`rig.*.json`, `head`/`tail` → `strategy`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "strategy")]
pub enum Placement {
    /// The centre of a helper cube, a group of the base mesh named `joint-…`.
    #[serde(rename = "CUBE")]
    Cube {
        /// Group name of the cube.
        cube_name: String,
    },
    /// One vertex.
    #[serde(rename = "VERTEX")]
    Vertex {
        /// The vertex.
        vertex_index: u32,
    },
    /// The mean of some vertices.
    #[serde(rename = "MEAN")]
    Mean {
        /// The vertices.
        vertex_indices: Vec<u32>,
    },
    /// Anything else (not used by the bones this tool reads).
    #[serde(other)]
    Other,
}

/// One bone of the rig.
#[derive(Clone, Debug, Deserialize)]
pub struct Bone {
    /// The parent bone; empty or absent for the root.
    #[serde(default)]
    pub parent: Option<String>,
    /// Where the head of the bone (its pivot) is.
    pub head: Placement,
}

/// The bones of a rig by name.
#[derive(Clone, Debug)]
pub struct Rig {
    /// All bones.
    pub bones: BTreeMap<String, Bone>,
}

impl Rig {
    /// Reads `rig.*.json`.
    pub fn load(path: &Path) -> Result<Rig> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// Parses rig JSON (an object of bones by name).
    pub fn parse(text: &str) -> Result<Rig> {
        let mut bones: BTreeMap<String, Bone> = serde_json::from_str(text)?;
        for b in bones.values_mut() {
            if b.parent.as_deref() == Some("") {
                b.parent = None;
            }
        }
        for (name, b) in &bones {
            if let Some(p) = &b.parent
                && !bones.contains_key(p)
            {
                bail!("bone `{name}` has an unknown parent `{p}`");
            }
        }
        Ok(Rig { bones })
    }

    /// The bone and its ancestors, nearest first.
    pub fn lineage<'a>(&'a self, bone: &'a str) -> Vec<&'a str> {
        let mut out = vec![bone];
        let mut cur = bone;
        while let Some(p) = self.bones.get(cur).and_then(|b| b.parent.as_deref()) {
            if out.contains(&p) {
                break; // a cycle; the parse check cannot rule it out
            }
            out.push(p);
            cur = p;
        }
        out
    }

    /// Whether `bone` is `ancestor` or lies below it.
    pub fn descends_from(&self, bone: &str, ancestor: &str) -> bool {
        self.lineage(bone).contains(&ancestor)
    }

    /// The base-mesh vertices whose mean is a bone's head.
    pub fn head_vertices(&self, bone: &str, mesh: &ObjMesh) -> Result<Vec<u32>> {
        let b = self.bones.get(bone).with_context(|| format!("the rig has no bone `{bone}`"))?;
        let v = match &b.head {
            Placement::Cube { cube_name } => {
                let g = mesh.group(cube_name).with_context(|| format!("bone `{bone}`: the mesh has no group `{cube_name}`"))?;
                mesh.group_vertices(g)
            }
            Placement::Vertex { vertex_index } => vec![*vertex_index],
            Placement::Mean { vertex_indices } => vertex_indices.clone(),
            Placement::Other => bail!("bone `{bone}` has a head placement this tool does not read"),
        };
        if v.is_empty() {
            bail!("bone `{bone}` is placed on no vertices");
        }
        if let Some(i) = v.iter().find(|&&i| i as usize >= mesh.positions.len()) {
            bail!("bone `{bone}` refers to vertex {i}, the mesh has {}", mesh.positions.len());
        }
        Ok(v)
    }

    /// Position of a bone's head on the base mesh, in the mesh's units.
    pub fn head_position(&self, bone: &str, mesh: &ObjMesh) -> Result<[f64; 3]> {
        let idx = self.head_vertices(bone, mesh)?;
        let mut s = [0.0; 3];
        for &i in &idx {
            for (sc, pc) in s.iter_mut().zip(mesh.positions[i as usize]) {
                *sc += pc;
            }
        }
        Ok(s.map(|x| x / idx.len() as f64))
    }
}

/// Skin weights: for each bone, `(vertex, weight)` pairs (`weights.*.json`).
#[derive(Clone, Debug)]
pub struct SkinWeights {
    /// Weights by bone name.
    pub bones: BTreeMap<String, Vec<(u32, f64)>>,
}

#[derive(Deserialize)]
struct WeightsFile {
    weights: BTreeMap<String, Vec<(u32, f64)>>,
}

impl SkinWeights {
    /// Reads `weights.*.json`.
    pub fn load(path: &Path) -> Result<SkinWeights> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// Parses weights JSON (`{"weights": {bone: [[vertex, weight], …]}}`).
    pub fn parse(text: &str) -> Result<SkinWeights> {
        let f: WeightsFile = serde_json::from_str(text)?;
        Ok(SkinWeights { bones: f.weights })
    }

    /// Per-vertex sum of the weights of the bones that `pick` accepts.
    pub fn sum_where(&self, vertex_count: usize, mut pick: impl FnMut(&str) -> bool) -> Vec<f64> {
        let mut out = vec![0.0; vertex_count];
        for (bone, list) in &self.bones {
            if pick(bone) {
                for &(v, w) in list {
                    if let Some(o) = out.get_mut(v as usize) {
                        *o += w;
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placements_and_lineage() {
        let rig = Rig::parse(
            r#"{"root": {"parent": "", "head": {"strategy": "VERTEX", "vertex_index": 0}},
                "neck": {"parent": "root", "head": {"strategy": "MEAN", "vertex_indices": [0, 1]}},
                "head": {"parent": "neck", "head": {"strategy": "CUBE", "cube_name": "joint-head"}}}"#,
        )
        .unwrap();
        assert_eq!(rig.lineage("head"), ["head", "neck", "root"]);
        assert!(rig.descends_from("head", "neck") && !rig.descends_from("neck", "head"));
        let mesh = ObjMesh::parse("v 0 0 0\nv 2 0 0\nv 0 4 0\nv 0 4 2\nv 2 4 0\ng joint-head\nf 3 4 5\n").unwrap();
        assert_eq!(rig.head_position("root", &mesh).unwrap(), [0.0, 0.0, 0.0]);
        assert_eq!(rig.head_position("neck", &mesh).unwrap(), [1.0, 0.0, 0.0]);
        let h = rig.head_position("head", &mesh).unwrap();
        assert!((h[1] - 4.0).abs() < 1e-12 && (h[0] - 2.0 / 3.0).abs() < 1e-12);
        assert!(Rig::parse(r#"{"a": {"parent": "b", "head": {"strategy": "VERTEX", "vertex_index": 0}}}"#).is_err());
        let w = SkinWeights::parse(r#"{"name": "x", "weights": {"a": [[0, 0.25], [2, 1.0]], "b": [[0, 0.75]]}}"#).unwrap();
        assert_eq!(w.sum_where(3, |b| b == "a"), [0.25, 0.0, 1.0]);
    }
}
