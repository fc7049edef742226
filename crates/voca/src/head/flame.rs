//! A FLAME model converted to `.npz` by `tools/flame_to_npz.py`.
//!
//! Arrays, named as in FLAME's own pickle: `v_template [N,3]`, `f [F,3]`,
//! `shapedirs [N,3,K_s]`, `exprdirs [N,3,K_e]`, `posedirs [N,3,36]`, `J_regressor [5,N]`,
//! `weights [N,5]`, `kintree_table [2,5]`; optional `landmarks.json` (name → vertex index).

use std::collections::BTreeMap;

use ndarray::{Array3, Axis};

use super::arrays::{array2, faces_from, fmt_err, to3};
use super::{Basis, HeadError, HeadModel, JOINT_PARENTS, Joints, NUM_JOINTS, POSE_FEATURES};
use crate::npy::Npz;

/// `[N, 3, K]` (FLAME's layout) to `[K, N, 3]` (ours).
fn dirs(npz: &Npz, name: &str, path: &str, n: usize) -> Result<Option<Array3<f32>>, HeadError> {
    let Some(raw) = npz.arrays.get(name) else { return Ok(None) };
    let a = to3(raw, name, path)?;
    if a.dim().0 != n || a.dim().1 != 3 {
        return Err(fmt_err(path, format!("`{name}` must be [{n}, 3, K], is {:?}", a.dim())));
    }
    Ok(Some(a.permuted_axes([2, 0, 1]).as_standard_layout().to_owned()))
}

pub(super) fn read_flame(npz: &Npz, path: &str) -> Result<HeadModel, HeadError> {
    let template = array2(npz, "v_template", path, Some(3))?;
    let n = template.nrows();
    let faces = faces_from(npz.get("f").map_err(|e| fmt_err(path, e.to_string()))?, path)?;
    if let Some(kt) = npz.arrays.get("kintree_table") {
        let kt = kt.to_i64();
        if kt.shape() != [2, NUM_JOINTS] {
            return Err(fmt_err(path, format!("kintree_table must be [2, 5], is {:?}", kt.shape())));
        }
        for k in 1..NUM_JOINTS {
            if JOINT_PARENTS[k] != Some(kt[[0, k]] as usize) {
                return Err(fmt_err(path, format!("joint {k} has parent {}, FLAME's tree expected", kt[[0, k]])));
            }
        }
    }
    let named = |prefix: &str, data: Option<Array3<f32>>| {
        let data = data.unwrap_or_else(|| Array3::zeros((0, n, 3)));
        let names = (0..data.dim().0).map(|i| format!("{prefix}{i:03}")).collect();
        Basis { names, data }
    };
    let shape = named("shape", dirs(npz, "shapedirs", path, n)?);
    let expression = named("expr", dirs(npz, "exprdirs", path, n)?);
    let pose_correctives = dirs(npz, "posedirs", path, n)?;
    if let Some(p) = &pose_correctives
        && p.dim().0 != POSE_FEATURES
    {
        return Err(fmt_err(path, format!("posedirs must have {POSE_FEATURES} components, has {}", p.dim().0)));
    }
    let regressor = array2(npz, "J_regressor", path, Some(n))?;
    if regressor.nrows() != NUM_JOINTS {
        return Err(fmt_err(path, format!("J_regressor must be [5, {n}], is {:?}", regressor.dim())));
    }
    let mut weights = array2(npz, "weights", path, Some(NUM_JOINTS))?;
    for mut row in weights.axis_iter_mut(Axis(0)) {
        let s = row.sum();
        if s > 0.0 {
            row /= s;
        }
    }
    let landmarks: BTreeMap<String, u32> = match npz.files.get("landmarks.json") {
        Some(b) => serde_json::from_slice(b).map_err(|e| fmt_err(path, format!("landmarks.json: {e}")))?,
        None => BTreeMap::new(),
    };
    Ok(HeadModel {
        name: "FLAME".into(),
        template,
        faces,
        uvs: None,
        shape,
        expression,
        pose_correctives,
        joints: Joints::Regressor(regressor),
        weights,
        landmarks,
        parts: Vec::new(),
        materials: Vec::new(),
        textures: Default::default(),
        seam_source: Vec::new(),
        source: format!("FLAME model converted from {path}"),
        license: "FLAME licence (see flame.is.tue.mpg.de); not redistributable".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::head::{FaceParams, Pose, synthetic::toy_head};
    use crate::npy::NpzWriter;

    /// Writes the toy head in the FLAME layout, as the conversion script does.
    fn as_flame(head: &HeadModel) -> Vec<u8> {
        let n = head.vertex_count();
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        w.add("v_template", &[n, 3], head.template.as_slice().unwrap()).unwrap();
        let f: Vec<i64> = head.faces.iter().flatten().map(|&i| i as i64).collect();
        w.add("f", &[head.faces.len(), 3], &f).unwrap();
        let flame_dirs = |b: &Array3<f32>| -> Vec<f64> { b.view().permuted_axes([1, 2, 0]).iter().map(|&x| x as f64).collect() };
        w.add("shapedirs", &[n, 3, head.shape.len()], &flame_dirs(&head.shape.data)).unwrap();
        w.add("exprdirs", &[n, 3, head.expression.len()], &flame_dirs(&head.expression.data)).unwrap();
        let joints = head.joint_positions(&head.template);
        // a regressor that puts each joint on the template vertex nearest to its fixed position
        let mut reg = vec![0f32; NUM_JOINTS * n];
        for (k, j) in joints.iter().enumerate() {
            let nearest = (0..n)
                .min_by(|&a, &b| {
                    let d = |i: usize| {
                        (head.template[[i, 0]] - j.x).powi(2)
                            + (head.template[[i, 1]] - j.y).powi(2)
                            + (head.template[[i, 2]] - j.z).powi(2)
                    };
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            reg[k * n + nearest] = 1.0;
        }
        w.add("J_regressor", &[NUM_JOINTS, n], &reg).unwrap();
        w.add("weights", &[n, NUM_JOINTS], head.weights.as_slice().unwrap()).unwrap();
        w.add("kintree_table", &[2, NUM_JOINTS], &[4294967295u32, 0, 1, 1, 1, 0, 1, 2, 3, 4]).unwrap();
        w.add_file("landmarks.json", serde_json::to_string(&head.landmarks).unwrap().as_bytes()).unwrap();
        w.finish().unwrap().into_inner()
    }

    #[test]
    fn flame_npz_loads_with_regressed_joints() {
        let toy = toy_head();
        let flame = HeadModel::from_bytes(&as_flame(&toy), "toy_flame.npz").unwrap();
        assert_eq!(flame.vertex_count(), toy.vertex_count());
        assert_eq!(flame.shape.len(), toy.shape.len());
        assert!(matches!(flame.joints, Joints::Regressor(_)));
        // basis layout converted [N,3,K] -> [K,N,3]
        let d = (&flame.expression.data - &toy.expression.data).iter().fold(0f32, |m, x| m.max(x.abs()));
        assert!(d < 1e-6);
        // shaping moves the regressed joints with the mesh
        let beta = vec![1.0; flame.shape.len()];
        let shaped = flame.shaped(&beta, &[]).unwrap();
        let j0 = flame.joint_positions(&flame.template);
        let j1 = flame.joint_positions(&shaped);
        assert!(j0.iter().zip(j1.iter()).any(|(a, b)| (*a - *b).length() > 1e-4));
        // and the jaw opens the mouth
        let open = flame.vertices(&FaceParams { pose: Pose::jaw_open(0.3), ..Default::default() }).unwrap();
        assert!(flame.lip_gap(&open).unwrap() > flame.lip_gap(&flame.template).unwrap());
    }

    #[test]
    fn wrong_kinematic_tree_is_rejected() {
        let toy = toy_head();
        let mut bytes = as_flame(&toy);
        // rebuild with a chain tree
        let mut npz = Npz::from_bytes(&bytes).unwrap();
        npz.arrays.remove("kintree_table");
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        for (k, a) in &npz.arrays {
            w.add_file(&format!("{k}.npy"), &crate::npy::encode(&a.shape, &a.to_f32().iter().copied().collect::<Vec<f32>>())).unwrap();
        }
        w.add("kintree_table", &[2, NUM_JOINTS], &[-1i64, 0, 1, 2, 3, 0, 1, 2, 3, 4]).unwrap();
        bytes = w.finish().unwrap().into_inner();
        let e = HeadModel::from_bytes(&bytes, "chain.npz").unwrap_err().to_string();
        assert!(e.contains("parent"), "{e}");
    }
}
