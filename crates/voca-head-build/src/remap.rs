//! Carrying a trained model over to a rebuilt head.
//!
//! The decoder is linear, and every vertex of a built head is a fixed weighted sum of base-mesh
//! vertices ([`crate::Report::stencils`]). A model trained on an earlier build of the head
//! whose vertices were base-mesh vertices (or sums of them) drives a new build exactly where the
//! two share vertices, and drives generated geometry (eyeballs, teeth, the mouth interior) by
//! the same affine stencils that carry the face shapes over from the helpers they replace. So
//! the new decoder row of vertex `i` is `Σ w · (old row of base vertex b)` over the stencil
//! `(b, w)` of `i`.
//!
//! A vertex of the new head that the old head has at exactly the same rest position (the
//! vertices of every part both builds generate the same way: eyeballs, teeth, the mouth
//! interior) keeps the old head's row as it is; the stencils carry the rest (parts the old head
//! did not have, such as the brows and lashes riding on the skin). A generated part whose shape
//! changed but whose vertex count did not (an eyeball layer reshaped) keeps the old part's rows
//! vertex for vertex, as it follows the same helper the same way.

use std::collections::HashMap;

use anyhow::{Result, bail};
use voca::head::HeadModel;
use voca::net::VocaWeights;

/// The old head's vertex for each base-mesh vertex it holds, found by position: an old head
/// vertex taken from the mesh sits exactly at the base vertex's position (× the build's
/// scale, in f32).
pub fn old_vertices(old: &HeadModel, base_positions: &[[f64; 3]], scale: f64) -> Vec<Option<usize>> {
    let key = |p: [f32; 3]| p.map(f32::to_bits);
    let mut by_pos: HashMap<[u32; 3], usize> = HashMap::new();
    for i in 0..old.original_vertex_count() {
        by_pos.entry(key([old.template[[i, 0]], old.template[[i, 1]], old.template[[i, 2]]])).or_insert(i);
    }
    base_positions.iter().map(|p| by_pos.get(&key(p.map(|x| (x * scale) as f32))).copied()).collect()
}

/// Each part's original vertices, as a range (a build lays a part's vertices out together).
fn part_vertices(h: &HeadModel) -> Vec<(String, std::ops::Range<usize>)> {
    let original = h.original_vertex_count();
    h.parts
        .iter()
        .filter_map(|p| {
            let faces = &h.faces[p.first_face..p.first_face + p.face_count];
            let src = |v: u32| if (v as usize) < original { v as usize } else { h.seam_source[v as usize - original] as usize };
            let lo = faces.iter().flatten().map(|&v| src(v)).min()?;
            let hi = faces.iter().flatten().map(|&v| src(v)).max()?;
            Some((p.name.clone(), lo..hi + 1))
        })
        .collect()
}

/// The model's weights with the decoder carried from `old` to `new` (see the module notes).
/// Fails when a stencil reaches a base vertex the old head does not have.
pub fn carry_decoder(
    w: &VocaWeights,
    old: &HeadModel,
    new: &HeadModel,
    stencils: &[Vec<(u32, f64)>],
    base_positions: &[[f64; 3]],
    scale: f64,
) -> Result<VocaWeights> {
    if w.meta.vertex_count != old.vertex_count() {
        bail!("the model moves {} vertices but the old head has {}", w.meta.vertex_count, old.vertex_count());
    }
    if stencils.len() != new.original_vertex_count() {
        bail!("{} stencils for {} vertices", stencils.len(), new.original_vertex_count());
    }
    let map = old_vertices(old, base_positions, scale);
    let key = |h: &HeadModel, i: usize| [h.template[[i, 0]], h.template[[i, 1]], h.template[[i, 2]]].map(f32::to_bits);
    let mut same: HashMap<[u32; 3], usize> = HashMap::new();
    for i in 0..old.original_vertex_count() {
        same.entry(key(old, i)).or_insert(i);
    }
    let k = w.decoder.in_features;
    let n = new.vertex_count();
    let mut out = w.clone();
    out.decoder.out_features = n * 3;
    out.decoder.weight = vec![0.0; n * 3 * k];
    out.decoder.bias = vec![0.0; n * 3];
    let original = new.original_vertex_count();
    let (old_parts, new_parts) = (part_vertices(old), part_vertices(new));
    let same_part = |v: usize| -> Option<usize> {
        let (name, range) = new_parts.iter().find(|(_, r)| r.contains(&v))?;
        let (_, old_range) = old_parts.iter().find(|(n, r)| n == name && r.len() == range.len())?;
        Some(old_range.start + (v - range.start))
    };
    for i in 0..n {
        let src = if i < original { i } else { new.seam_source[i - original] as usize };
        let reaches_all = stencils[src].iter().all(|&(b, _)| map.get(b as usize).copied().flatten().is_some());
        // (the same index first: vertices may coincide, as a pole's ring does)
        let at_same_index = (src < old.original_vertex_count() && key(old, src) == key(new, src)).then_some(src);
        let kept = at_same_index
            .or_else(|| same.get(&key(new, src)).copied())
            .or_else(|| if reaches_all { None } else { same_part(src) })
            .map(|o| vec![(o, 1.0)]);
        let rows = match kept {
            Some(rows) => rows,
            None => stencils[src]
                .iter()
                .map(|&(b, wt)| match map.get(b as usize).copied().flatten() {
                    Some(o) => Ok((o, wt)),
                    None => bail!("vertex {i} of the new head follows base vertex {b}, which the old head does not have"),
                })
                .collect::<Result<Vec<_>>>()?,
        };
        for (o, wt) in rows {
            for c in 0..3 {
                let (ro, rn) = (3 * o + c, 3 * i + c);
                out.decoder.bias[rn] += (wt * w.decoder.bias[ro] as f64) as f32;
                let (old_row, new_row) = (&w.decoder.weight[ro * k..(ro + 1) * k], &mut out.decoder.weight[rn * k..(rn + 1) * k]);
                for (a, b) in new_row.iter_mut().zip(old_row) {
                    *a += (wt * *b as f64) as f32;
                }
            }
        }
    }
    out.meta.vertex_count = n;
    out.meta.head = new.name.clone();
    out.validate().map_err(|e| anyhow::anyhow!("the carried model is inconsistent: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use voca::net::ModelMeta;

    fn weights(n: usize) -> VocaWeights {
        let meta = ModelMeta {
            encoder: "logmel80".into(),
            feature_dim: 80,
            feature_fps: 50.0,
            vertex_count: n,
            styles: (0..8).map(|i| format!("style{i}")).collect(),
            arkit_names: Vec::new(),
            has_jaw: false,
            head: "toy".into(),
            description: "test network".into(),
            window_ahead: voca::net::CENTRED_AHEAD,
            widths: voca::net::VOCA_WIDTHS,
        };
        let mut w = VocaWeights::random(meta, 3);
        // rows that tell vertices apart
        for (i, x) in w.decoder.weight.iter_mut().enumerate() {
            *x = (i % 997) as f32 * 1e-3 - 0.4;
        }
        for (i, x) in w.decoder.bias.iter_mut().enumerate() {
            *x = (i % 89) as f32 * 1e-3;
        }
        w
    }

    /// The decoder row (weights and bias) of coordinate `c` of vertex `v`.
    fn row(w: &VocaWeights, v: usize, c: usize) -> (Vec<f32>, f32) {
        let k = w.decoder.in_features;
        let r = 3 * v + c;
        (w.decoder.weight[r * k..(r + 1) * k].to_vec(), w.decoder.bias[r])
    }

    #[test]
    fn kept_reshaped_and_new_vertices_carry_over() {
        let old = voca::head::synthetic::toy_head();
        assert!(old.seam_source.is_empty(), "the toy head has no seams");
        let n = old.vertex_count();
        // the base mesh: the old head's vertices (scale 1), and 8 helper vertices it does not have
        let mut base: Vec<[f64; 3]> = (0..n).map(|i| [0, 1, 2].map(|c| old.template[[i, c]] as f64)).collect();
        base.extend((0..8).map(|i| [10.0 + i as f64, 0.0, 0.0]));
        // the new head: the old one with the last part reshaped (moved 1 mm, following helper
        // vertices the old head lacks) and one vertex more, riding on two old vertices (neither at a
        // pole, where the toy's vertices coincide)
        let mut new = old.clone();
        let last = old.parts.last().unwrap();
        let faces = &old.faces[last.first_face..last.first_face + last.face_count];
        let lo = faces.iter().flatten().copied().min().unwrap() as usize;
        let hi = faces.iter().flatten().copied().max().unwrap() as usize + 1;
        let mut template = old.template.clone();
        for v in lo..hi {
            template[[v, 1]] += 0.001;
        }
        let extra = [0, 1, 2].map(|c| (old.template[[100, c]] + old.template[[101, c]]) / 2.0);
        template.push_row(ndarray::ArrayView1::from(&extra)).unwrap();
        new.template = template;
        let mut stencils: Vec<Vec<(u32, f64)>> = (0..n as u32).map(|v| vec![(v, 1.0)]).collect();
        for (v, st) in stencils.iter_mut().enumerate().take(hi).skip(lo) {
            *st = vec![(n as u32 + (v % 8) as u32, 1.0)];
        }
        stencils.push(vec![(100, 0.5), (101, 0.5)]);
        let w = weights(n);
        let nv = n + 1;
        let carried = carry_decoder(&w, &old, &new, &stencils, &base, 1.0).unwrap();
        assert_eq!(carried.meta.vertex_count, nv);
        for c in 0..3 {
            // a vertex at the same rest position keeps its row; so does a reshaped part's
            for v in [0, 5, lo, hi - 1] {
                assert_eq!(row(&carried, v, c), row(&w, v, c), "vertex {v}");
            }
            // the new vertex takes the mean of the rows it rides on
            let (a, b, x) = (row(&w, 100, c), row(&w, 101, c), row(&carried, n, c));
            assert!(x.0.iter().zip(a.0.iter().zip(&b.0)).all(|(x, (a, b))| (x - (a + b) / 2.0).abs() < 1e-6));
            assert!((x.1 - (a.1 + b.1) / 2.0).abs() < 1e-6);
        }
        // a reshaped part the old head has no part of its name and size for cannot be carried
        let mut renamed = new.clone();
        renamed.parts.last_mut().unwrap().name = "something else".into();
        assert!(carry_decoder(&w, &old, &renamed, &stencils, &base, 1.0).is_err());
    }
}
