//! The project's head file: an `.npz` archive (zip of `.npy` arrays) with a `meta.json`.
//!
//! | member | type | shape | meaning |
//! |---|---|---|---|
//! | `meta.json` | JSON | | format, version, names, landmarks, parts, materials, licence |
//! | `template.npy` | f32 | [N, 3] | zero-pose vertices, metres, y up, facing +z |
//! | `faces.npy` | u32 | [F, 3] | triangles |
//! | `uv.npy` | f32 | [N, 2] | texture coordinates (optional) |
//! | `shape_basis.npy` | f16 | [K_s, N, 3] | identity blendshapes |
//! | `expression_basis.npy` | f16 | [K_e, N, 3] | expression blendshapes |
//! | `pose_correctives.npy` | f16 | [36, N, 3] | optional |
//! | `joints.npy` / `joint_regressor.npy` | f32 | [5, 3] / [5, N] | one of the two |
//! | `weights.npy` | f32 | [N, 5] | skinning weights over [`JOINT_NAMES`] |
//! | `seam_source.npy` | u32 | [M] | original vertex of each seam duplicate (optional) |
//! | `textures/<name>.png` | PNG | | images the materials in `meta.json` name (optional) |
//!
//! A FLAME model converted to `.npz` by `tools/flame_to_npz.py` loads through the same entry
//! point ([`HeadModel::load`]); it is recognised by its `v_template` array.

use std::collections::BTreeMap;
use std::path::Path;

use half::f16;
use ndarray::Array3;
use serde::{Deserialize, Serialize};

use super::arrays::{array2, faces_from, fmt_err, to2, to3};
use super::{Basis, HeadError, HeadModel, JOINT_NAMES, JOINT_PARENTS, Joints, Material, NUM_JOINTS, Part};
use crate::npy::{Npz, NpzWriter};

/// The `format` field of a head file's `meta.json`.
pub const HEAD_FORMAT: &str = "voca-head";
/// The current head file version.
pub const HEAD_FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Meta {
    format: String,
    version: u32,
    name: String,
    units: String,
    up: String,
    forward: String,
    joint_names: Vec<String>,
    joint_parents: Vec<i32>,
    shape_names: Vec<String>,
    expression_names: Vec<String>,
    landmarks: BTreeMap<String, u32>,
    #[serde(default)]
    parts: Vec<Part>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    materials: Vec<Material>,
    #[serde(default)]
    source: String,
    #[serde(default)]
    license: String,
}

impl HeadModel {
    /// Loads a head file, or a FLAME model converted to `.npz`.
    pub fn load(path: impl AsRef<Path>) -> Result<HeadModel, HeadError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| HeadError::Io { path: shown.clone(), source })?;
        Self::from_bytes(&bytes, &shown)
    }

    /// Loads a head from the bytes of a head file (or a converted FLAME `.npz`); `name` is used
    /// in error messages.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<HeadModel, HeadError> {
        if bytes.is_empty() {
            return Err(fmt_err(name, "file is empty"));
        }
        let npz = Npz::from_bytes(bytes).map_err(|e| fmt_err(name, e.to_string()))?;
        let head = if npz.files.contains_key("meta.json") {
            read_own(&npz, name)?
        } else if npz.arrays.contains_key("v_template") {
            super::flame::read_flame(&npz, name)?
        } else {
            return Err(fmt_err(name, "neither a head file (no meta.json) nor a FLAME .npz (no v_template)"));
        };
        head.validate().map_err(|r| fmt_err(name, r))?;
        Ok(head)
    }

    /// Writes the head file. The output is byte-identical for the same head.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), HeadError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let bytes = self.to_bytes().map_err(|r| fmt_err(&shown, r))?;
        std::fs::write(path, bytes).map_err(|source| HeadError::Io { path: shown, source })
    }

    /// The head file as bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        self.validate()?;
        let n = self.vertex_count();
        let meta = Meta {
            format: HEAD_FORMAT.into(),
            version: HEAD_FORMAT_VERSION,
            name: self.name.clone(),
            units: "m".into(),
            up: "+y".into(),
            forward: "+z".into(),
            joint_names: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
            joint_parents: JOINT_PARENTS.iter().map(|p| p.map(|x| x as i32).unwrap_or(-1)).collect(),
            shape_names: self.shape.names.clone(),
            expression_names: self.expression.names.clone(),
            landmarks: self.landmarks.clone(),
            parts: self.parts.clone(),
            materials: self.materials.clone(),
            source: self.source.clone(),
            license: self.license.clone(),
        };
        let e = |e: crate::npy::NpyError| e.to_string();
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        w.add_file("meta.json", serde_json::to_string_pretty(&meta).map_err(|e| e.to_string())?.as_bytes()).map_err(e)?;
        w.add("template", &[n, 3], self.template.as_standard_layout().as_slice().unwrap()).map_err(e)?;
        let faces: Vec<u32> = self.faces.iter().flatten().copied().collect();
        w.add("faces", &[self.faces.len(), 3], &faces).map_err(e)?;
        if let Some(uv) = &self.uvs {
            w.add("uv", &[n, 2], uv.as_standard_layout().as_slice().unwrap()).map_err(e)?;
        }
        let half = |a: &Array3<f32>| a.iter().map(|&x| f16::from_f32(x)).collect::<Vec<_>>();
        w.add("shape_basis", &[self.shape.len(), n, 3], &half(&self.shape.data)).map_err(e)?;
        w.add("expression_basis", &[self.expression.len(), n, 3], &half(&self.expression.data)).map_err(e)?;
        if let Some(p) = &self.pose_correctives {
            w.add("pose_correctives", &[p.dim().0, n, 3], &half(p)).map_err(e)?;
        }
        match &self.joints {
            Joints::Fixed(j) => w.add("joints", &[NUM_JOINTS, 3], j.as_standard_layout().as_slice().unwrap()),
            Joints::Regressor(r) => w.add("joint_regressor", &[NUM_JOINTS, n], r.as_standard_layout().as_slice().unwrap()),
        }
        .map_err(e)?;
        w.add("weights", &[n, NUM_JOINTS], self.weights.as_standard_layout().as_slice().unwrap()).map_err(e)?;
        if !self.seam_source.is_empty() {
            w.add("seam_source", &[self.seam_source.len()], &self.seam_source).map_err(e)?;
        }
        for (name, png) in &self.textures {
            w.add_file(&format!("textures/{name}.png"), png).map_err(e)?;
        }
        Ok(w.finish().map_err(e)?.into_inner())
    }
}

fn read_own(npz: &Npz, path: &str) -> Result<HeadModel, HeadError> {
    let meta: Meta = serde_json::from_slice(&npz.files["meta.json"]).map_err(|e| fmt_err(path, format!("meta.json: {e}")))?;
    if meta.format != HEAD_FORMAT {
        return Err(fmt_err(path, format!("meta.json format is `{}`, expected `{HEAD_FORMAT}`", meta.format)));
    }
    if meta.version > HEAD_FORMAT_VERSION {
        return Err(fmt_err(path, format!("head file version {} is newer than this library's {HEAD_FORMAT_VERSION}", meta.version)));
    }
    if meta.joint_names != JOINT_NAMES {
        return Err(fmt_err(path, format!("joints must be {JOINT_NAMES:?}, are {:?}", meta.joint_names)));
    }
    let template = array2(npz, "template", path, Some(3))?;
    let n = template.nrows();
    let faces = faces_from(npz.get("faces").map_err(|e| fmt_err(path, e.to_string()))?, path)?;
    let uvs = npz.arrays.get("uv").map(|r| to2(r, "uv", path, Some(2))).transpose()?;
    let basis = |name: &str, names: Vec<String>| -> Result<Basis, HeadError> {
        let data = match npz.arrays.get(name) {
            Some(r) => to3(r, name, path)?,
            None => Array3::zeros((0, n, 3)),
        };
        if data.dim().0 != names.len() {
            return Err(fmt_err(path, format!("`{name}` has {} components but meta.json names {}", data.dim().0, names.len())));
        }
        Ok(Basis { names, data })
    };
    let shape = basis("shape_basis", meta.shape_names)?;
    let expression = basis("expression_basis", meta.expression_names)?;
    let pose_correctives = npz.arrays.get("pose_correctives").map(|r| to3(r, "pose_correctives", path)).transpose()?;
    let joints = if let Some(r) = npz.arrays.get("joint_regressor") {
        Joints::Regressor(to2(r, "joint_regressor", path, Some(n))?)
    } else {
        Joints::Fixed(array2(npz, "joints", path, Some(3))?)
    };
    let weights = array2(npz, "weights", path, Some(NUM_JOINTS))?;
    let seam_source = match npz.arrays.get("seam_source") {
        Some(r) => r.to_i64().iter().map(|&x| x as u32).collect(),
        None => Vec::new(),
    };
    let textures =
        npz.files.iter().filter_map(|(k, v)| Some((k.strip_prefix("textures/")?.strip_suffix(".png")?.to_string(), v.clone()))).collect();
    Ok(HeadModel {
        name: meta.name,
        template,
        faces,
        uvs,
        shape,
        expression,
        pose_correctives,
        joints,
        weights,
        landmarks: meta.landmarks,
        parts: meta.parts,
        materials: meta.materials,
        textures,
        seam_source,
        source: meta.source,
        license: meta.license,
    })
}

#[cfg(test)]
mod tests {
    use super::super::synthetic::toy_head;
    use super::*;

    #[test]
    fn save_and_load_roundtrip_is_exact_and_deterministic() {
        let head = toy_head();
        let a = head.to_bytes().unwrap();
        assert_eq!(a, head.to_bytes().unwrap(), "same head must give identical bytes");
        let back = HeadModel::from_bytes(&a, "toy").unwrap();
        assert_eq!(back.template, head.template);
        assert_eq!(back.faces, head.faces);
        assert_eq!(back.landmarks, head.landmarks);
        assert_eq!(back.expression.names, head.expression.names);
        // bases are stored as f16
        let err = (&back.expression.data - &head.expression.data).iter().fold(0f32, |m, d| m.max(d.abs()));
        assert!(err < 1e-4, "f16 basis error {err}");
    }

    #[test]
    fn materials_and_textures_round_trip_and_are_checked() {
        let mut head = toy_head();
        // a 1×1 PNG (only its signature is checked here; engines decode it)
        let png: Vec<u8> = b"\x89PNG\r\n\x1a\nrest".to_vec();
        head.textures.insert("skin".into(), png.clone());
        let skin = head.parts[0].name.clone();
        head.materials.push(Material {
            part: skin.clone(),
            base_color: [1.0; 4],
            roughness: 0.5,
            metallic: 0.0,
            texture: Some("skin".into()),
            alpha_cutoff: Some(0.4),
            double_sided: true,
        });
        let back = HeadModel::from_bytes(&head.to_bytes().unwrap(), "toy").unwrap();
        assert_eq!(back.materials, head.materials);
        assert_eq!(back.textures["skin"], png);
        assert_eq!(back.texture(&back.material(&skin)), Some(png.as_slice()));
        // a part without a stored material gets one by its name
        let eye = back.parts.iter().find(|p| p.name.contains("eye")).unwrap();
        assert!(back.material(&eye.name).texture.is_none());
        let mut missing = head.clone();
        missing.textures.clear();
        assert!(missing.validate().unwrap_err().contains("does not carry"));
        let mut not_png = head.clone();
        not_png.textures.insert("skin".into(), b"GIF89a".to_vec());
        assert!(not_png.validate().unwrap_err().contains("not a PNG"));
        let mut stray = head.clone();
        stray.materials[0].part = "wings".into();
        assert!(stray.validate().unwrap_err().contains("wings"));
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let e = HeadModel::from_bytes(b"", "x.vhead").unwrap_err().to_string();
        assert!(e.contains("x.vhead") && e.contains("empty"), "{e}");
        let e = HeadModel::from_bytes(b"garbage", "x.vhead").unwrap_err().to_string();
        assert!(e.contains("npz"), "{e}");
        let e = HeadModel::load("/nonexistent/head.vhead").unwrap_err();
        assert!(matches!(e, HeadError::Io { .. }));
        // an archive with neither layout
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        w.add("something", &[1], &[1.0f32]).unwrap();
        let bytes = w.finish().unwrap().into_inner();
        let e = HeadModel::from_bytes(&bytes, "y.npz").unwrap_err().to_string();
        assert!(e.contains("neither"), "{e}");
    }

    #[test]
    fn inconsistent_head_is_rejected() {
        let mut head = toy_head();
        head.faces.push([0, 1, 999_999]);
        assert!(head.to_bytes().unwrap_err().contains("face"));
        let mut head = toy_head();
        head.weights[[0, 0]] += 0.5;
        assert!(head.to_bytes().unwrap_err().contains("sum"));
    }
}
