//! A character that is *not* in the model's topology, for the plugin's ARKit mode
//! (`examples/gltf_character.rs`): the default head remeshed by one step of Loop subdivision, its
//! ARKit shapes carried onto the new mesh, a few of them renamed the way other rigs spell them,
//! written as plain glTF with a `.arkit.ron` mapping file for the renamed ones.
//!
//! ```text
//! cargo run -p voca-head-build -- --character assets/heads/default.vhead assets/characters/remeshed.glb
//! ```
//!
//! Loop subdivision is linear in the vertex positions: every new vertex is a fixed weighted sum
//! of old ones (a stencil). Applying the same stencils to each shape's displacements gives the
//! subdivided surface of the deformed head, so the shapes carry over exactly. The subdivision runs
//! on the head with its UV seams welded, so the surface stays smooth across them; each side of a
//! seam keeps its own texture coordinates. Texture coordinates are interpolated linearly (edge
//! midpoints), skin weights by the stencils (they stay convex).

use std::collections::{BTreeMap, HashMap, HashSet};

use anyhow::{Context, Result, ensure};
use ndarray::{Array2, Array3, Axis};
use voca::head::{Basis, HeadModel, Joints, Part};

/// ARKit shapes the character spells its own way, as other rigs do: ARKit name → morph target.
pub const RENAMED: [(&str, &str); 8] = [
    ("jawOpen", "Jaw_Open"),
    ("mouthClose", "Mouth_Close"),
    ("mouthFunnel", "Mouth_Funnel"),
    ("mouthPucker", "Mouth_Pucker"),
    ("mouthSmileLeft", "Mouth_Smile_L"),
    ("mouthSmileRight", "Mouth_Smile_R"),
    ("eyeBlinkLeft", "Eye_Blink_L"),
    ("eyeBlinkRight", "Eye_Blink_R"),
];

/// ARKit shapes the character does not have (many rigs have no tongue or cheek puff).
pub const LEFT_OUT: [&str; 2] = ["tongueOut", "cheekPuff"];

/// A shape of the character's own that no ARKit output drives: both brows up, made from the
/// head's three brow-raising shapes.
pub const OWN_SHAPE: (&str, [&str; 3]) = ("Brows_Raise", ["browInnerUp", "browOuterUpLeft", "browOuterUpRight"]);

/// A new vertex as a weighted sum of old ones.
type Stencil = Vec<(u32, f32)>;

/// One step of Loop subdivision of a triangle mesh with UV-seam duplicates.
#[derive(Clone, Debug)]
pub struct Subdivision {
    /// Per new vertex, its weights on the old vertices (positions, displacements, skin weights).
    pub stencils: Vec<Stencil>,
    /// Per new vertex, the old vertices its texture coordinate is the mean of.
    pub uv_from: Vec<Vec<u32>>,
    /// Per new vertex, the old vertex it is (even vertices), or `None` (edge vertices).
    pub even: Vec<Option<u32>>,
    /// New triangles: each old face becomes four, in its place (face `f` → `4f..4f+4`).
    pub faces: Vec<[u32; 3]>,
    /// Number of new vertices before the seam duplicates.
    pub original_count: usize,
    /// Per seam duplicate (vertices `original_count..`), the vertex it duplicates.
    pub seam_source: Vec<u32>,
}

/// Loop subdivision of `faces` over `n` vertices whose last `seam_source.len()` duplicate
/// `seam_source` (UV seams). Edges with other than two faces (on the welded mesh) are creases:
/// their new vertex is the midpoint, and a vertex on exactly two of them follows the crease's
/// curve rule; a vertex on more is kept where it is.
pub fn loop_subdivide(n: usize, faces: &[[u32; 3]], seam_source: &[u32]) -> Result<Subdivision> {
    ensure!(seam_source.len() <= n, "more seam duplicates than vertices");
    let original = n - seam_source.len();
    let root = |v: u32| -> u32 { if (v as usize) >= original { seam_source[v as usize - original] } else { v } };
    ensure!(faces.iter().flatten().all(|&v| (v as usize) < n), "a face indexes past the vertices");
    ensure!(seam_source.iter().all(|&s| (s as usize) < original), "a seam duplicate of a duplicate");
    let key = |a: u32, b: u32| if a < b { (a, b) } else { (b, a) };

    // the welded mesh: per edge its opposite vertices, per vertex its neighbours
    let mut opposite: BTreeMap<(u32, u32), Vec<u32>> = BTreeMap::new();
    for f in faces {
        let r = f.map(root);
        for i in 0..3 {
            opposite.entry(key(r[i], r[(i + 1) % 3])).or_default().push(r[(i + 2) % 3]);
        }
    }
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); original];
    let mut creases: Vec<Vec<u32>> = vec![Vec::new(); original];
    for (&(a, b), opp) in &opposite {
        neighbours[a as usize].push(b);
        neighbours[b as usize].push(a);
        if opp.len() != 2 {
            creases[a as usize].push(b);
            creases[b as usize].push(a);
        }
    }
    let even_stencil = |v: u32| -> Stencil {
        let v = root(v);
        let (nb, cr) = (&neighbours[v as usize], &creases[v as usize]);
        match cr.len() {
            0 if !nb.is_empty() => {
                let k = nb.len() as f32;
                let beta = if nb.len() == 3 { 3.0 / 16.0 } else { 3.0 / (8.0 * k) };
                std::iter::once((v, 1.0 - k * beta)).chain(nb.iter().map(|&u| (u, beta))).collect()
            }
            2 => vec![(v, 0.75), (cr[0], 0.125), (cr[1], 0.125)],
            _ => vec![(v, 1.0)],
        }
    };
    let edge_stencil = |a: u32, b: u32| -> Stencil {
        let (ra, rb) = (root(a), root(b));
        match opposite[&key(ra, rb)].as_slice() {
            [c, d] => vec![(ra, 0.375), (rb, 0.375), (*c, 0.125), (*d, 0.125)],
            _ => vec![(ra, 0.5), (rb, 0.5)],
        }
    };

    // new vertices in a first numbering: the old ones, then one per edge of the unwelded mesh
    let mut stencils: Vec<Stencil> = (0..n as u32).map(even_stencil).collect();
    let mut uv_from: Vec<Vec<u32>> = (0..n as u32).map(|v| vec![v]).collect();
    let mut even: Vec<Option<u32>> = (0..n as u32).map(Some).collect();
    // a duplicate's source, in the first numbering (old duplicates keep theirs)
    let mut dup_of: Vec<Option<u32>> = (0..n).map(|v| (v >= original).then(|| seam_source[v - original])).collect();
    let mut edge_vertex: HashMap<(u32, u32), u32> = HashMap::new();
    // per welded edge, its first new vertex (the root that seam-side copies duplicate)
    let mut welded_vertex: HashMap<(u32, u32), u32> = HashMap::new();
    // the edges of the unwelded mesh in face order; a welded edge's root is its own all-root
    // edge when it has one, else the first seen
    let mut seen = HashSet::new();
    let mut edges: Vec<(u32, u32)> =
        faces.iter().flat_map(|f| (0..3).map(move |i| key(f[i], f[(i + 1) % 3]))).filter(|e| seen.insert(*e)).collect();
    edges.sort_by_key(|e| !(root(e.0) == e.0 && root(e.1) == e.1));
    for e in edges {
        let id = stencils.len() as u32;
        edge_vertex.insert(e, id);
        stencils.push(edge_stencil(e.0, e.1));
        uv_from.push(vec![e.0, e.1]);
        even.push(None);
        let w = key(root(e.0), root(e.1));
        match welded_vertex.get(&w) {
            Some(&r) => dup_of.push(Some(r)),
            None => {
                welded_vertex.insert(w, id);
                dup_of.push(None);
            }
        }
    }
    let mut new_faces = Vec::with_capacity(faces.len() * 4);
    for f in faces {
        let m = |i: usize| edge_vertex[&key(f[i], f[(i + 1) % 3])];
        let (ab, bc, ca) = (m(0), m(1), m(2));
        new_faces.extend([[f[0], ab, ca], [ab, f[1], bc], [ca, bc, f[2]], [ab, bc, ca]]);
    }

    // renumber: every root first, then every duplicate, each in the first numbering's order
    let total = stencils.len();
    let mut perm: Vec<usize> = (0..total).filter(|&v| dup_of[v].is_none()).collect();
    let roots = perm.len();
    perm.extend((0..total).filter(|&v| dup_of[v].is_some()));
    let mut new_index = vec![0u32; total];
    for (i, &v) in perm.iter().enumerate() {
        new_index[v] = i as u32;
    }
    Ok(Subdivision {
        stencils: perm.iter().map(|&v| stencils[v].clone()).collect(),
        uv_from: perm.iter().map(|&v| uv_from[v].clone()).collect(),
        even: perm.iter().map(|&v| even[v]).collect(),
        faces: new_faces.iter().map(|f| f.map(|v| new_index[v as usize])).collect(),
        original_count: roots,
        seam_source: perm[roots..].iter().map(|&v| new_index[dup_of[v].expect("a duplicate") as usize]).collect(),
    })
}

impl Subdivision {
    /// `[N', C]` rows of `[N, C]` data through the stencils.
    pub fn apply(&self, data: &Array2<f32>) -> Array2<f32> {
        let c = data.ncols();
        let mut out = Array2::<f32>::zeros((self.stencils.len(), c));
        for (mut row, st) in out.outer_iter_mut().zip(&self.stencils) {
            for &(v, w) in st {
                row.scaled_add(w, &data.row(v as usize));
            }
        }
        out
    }

    /// Texture coordinates: the old ones, and edge midpoints.
    pub fn apply_uv(&self, uv: &Array2<f32>) -> Array2<f32> {
        let mut out = Array2::<f32>::zeros((self.uv_from.len(), 2));
        for (mut row, from) in out.outer_iter_mut().zip(&self.uv_from) {
            for &v in from {
                row.scaled_add(1.0 / from.len() as f32, &uv.row(v as usize));
            }
        }
        out
    }
}

/// The character: `head` subdivided once, with only the expression shapes (renamed, some left
/// out, one of its own added), fixed joints at the head's rest joints, no identity shapes.
pub fn remesh(head: &HeadModel) -> Result<HeadModel> {
    let sub = loop_subdivide(head.vertex_count(), &head.faces, &head.seam_source)?;
    let template = sub.apply(&head.template);
    let uvs = head.uvs.as_ref().map(|uv| sub.apply_uv(uv));
    let mut weights = sub.apply(&head.weights);
    for mut row in weights.outer_iter_mut() {
        let s = row.sum();
        row.mapv_inplace(|w| w / s);
    }
    let joints = head.joint_positions(&head.template);
    let joints = Array2::from_shape_fn((joints.len(), 3), |(j, c)| joints[j][c]);

    let expr = &head.expression;
    let shape = |name: &str| -> Result<Array2<f32>> {
        let k = expr.index(name).with_context(|| format!("the head has no expression `{name}`"))?;
        Ok(expr.data.index_axis(Axis(0), k).to_owned())
    };
    let renamed: BTreeMap<&str, &str> = RENAMED.into_iter().collect();
    let mut names = Vec::new();
    let mut fields = Vec::new();
    for name in &expr.names {
        if LEFT_OUT.contains(&name.as_str()) {
            continue;
        }
        names.push(renamed.get(name.as_str()).map_or(name.clone(), |r| r.to_string()));
        fields.push(sub.apply(&shape(name)?));
    }
    let mut own = Array2::<f32>::zeros(head.template.dim());
    for part in OWN_SHAPE.1 {
        own += &shape(part)?;
    }
    names.push(OWN_SHAPE.0.to_string());
    fields.push(sub.apply(&own));
    let mut data = Array3::<f32>::zeros((fields.len(), template.nrows(), 3));
    for (k, f) in fields.iter().enumerate() {
        data.index_axis_mut(Axis(0), k).assign(f);
    }

    // landmarks stay on their (even) vertices
    let mut where_even = HashMap::new();
    for (i, e) in sub.even.iter().enumerate() {
        if let Some(v) = e {
            where_even.entry(*v).or_insert(i as u32);
        }
    }
    let landmarks = head.landmarks.iter().map(|(k, v)| (k.clone(), where_even[v])).collect();
    let parts =
        head.parts.iter().map(|p| Part { name: p.name.clone(), first_face: 4 * p.first_face, face_count: 4 * p.face_count }).collect();
    Ok(HeadModel {
        name: format!("{} remeshed", head.name),
        template,
        faces: sub.faces,
        uvs,
        shape: Basis { names: Vec::new(), data: Array3::zeros((0, sub.stencils.len(), 3)) },
        expression: Basis { names, data },
        pose_correctives: None,
        joints: Joints::Fixed(joints),
        weights,
        landmarks,
        parts,
        materials: head.materials.clone(),
        textures: head.textures.clone(),
        seam_source: sub.seam_source,
        source: format!("{}, remeshed by one step of Loop subdivision (voca-head-build --character)", head.source),
        license: head.license.clone(),
    })
}

/// The mapping file for the renamed shapes, as the plugin's `.arkit.ron` loader reads it.
pub fn mapping_ron() -> String {
    let mut s = String::from("// ARKit name -> this character's morph target, for the shapes it spells its own way.\n");
    s.push_str("// Written by `voca-head-build --character`; the other shapes carry their ARKit names.\n(\n    names: {\n");
    for (a, b) in RENAMED {
        s.push_str(&format!("        \"{a}\": \"{b}\",\n"));
    }
    s.push_str("    },\n)\n");
    s
}

/// The character as `.glb` bytes and its mapping file.
pub fn character_files(head: &HeadModel) -> Result<(Vec<u8>, String)> {
    let c = remesh(head)?;
    c.validate().map_err(|e| anyhow::anyhow!("the remeshed character is not a valid head: {e}"))?;
    Ok((voca::export::head_glb(&c)?, mapping_ron()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An octahedron: every vertex has four neighbours, every edge two faces.
    fn octahedron() -> (Array2<f32>, Vec<[u32; 3]>) {
        let v = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];
        let f = vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        (Array2::from_shape_fn((6, 3), |(i, c)| v[i][c]), f)
    }

    #[test]
    fn loop_rules_on_a_closed_mesh() {
        let (p, f) = octahedron();
        let s = loop_subdivide(6, &f, &[]).unwrap();
        assert_eq!(s.faces.len(), 32);
        assert_eq!(s.stencils.len(), 6 + 12);
        for st in &s.stencils {
            assert!((st.iter().map(|x| x.1).sum::<f32>() - 1.0).abs() < 1e-6, "an affine combination");
            assert!(st.iter().all(|x| x.1 > 0.0), "convex");
        }
        let q = s.apply(&p);
        // even vertex of valence 4: β = 3/32, (1 − 4β)·1 + β·(sum of neighbours along x = 0)
        assert!((q[[0, 0]] - 0.625).abs() < 1e-6, "{}", q.row(0));
        // edge vertex between +x and +y: 3/8 each, 1/8 of ±z cancel
        let e = s.stencils.iter().position(|st| st.len() == 4 && st.contains(&(0, 0.375)) && st.contains(&(2, 0.375))).unwrap();
        assert!((q[[e, 0]] - 0.375).abs() < 1e-6 && (q[[e, 1]] - 0.375).abs() < 1e-6 && q[[e, 2]].abs() < 1e-6);
        // every new edge has two faces: the result is closed
        let mut count: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &s.faces {
            for i in 0..3 {
                let (a, b) = (t[i], t[(i + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!(count.values().all(|&c| c == 2));
    }

    #[test]
    fn a_uv_seam_stays_closed_and_smooth() {
        // the octahedron cut open along the edges 4–0 and 0–5: vertex 0 duplicated as 6, used by
        // the faces on the −y side of x = 0
        let (p, mut f) = octahedron();
        for t in f.iter_mut() {
            if t.contains(&3) {
                for v in t.iter_mut() {
                    if *v == 0 {
                        *v = 6;
                    }
                }
            }
        }
        let mut p7 = Array2::zeros((7, 3));
        p7.slice_mut(ndarray::s![..6, ..]).assign(&p);
        p7.row_mut(6).assign(&p.row(0));
        let welded = loop_subdivide(6, &octahedron().1, &[]).unwrap().apply(&p);
        let s = loop_subdivide(7, &f, &[0]).unwrap();
        let q = s.apply(&p7);
        assert_eq!(s.stencils.len(), 7 + 12 + 2, "two seam edges give two more edge vertices");
        assert_eq!(s.seam_source.len(), 3, "the old duplicate and the two new ones");
        for (i, &src) in s.seam_source.iter().enumerate() {
            let d = s.original_count + i;
            assert_eq!(q.row(d), q.row(src as usize), "a duplicate sits on its source");
        }
        // the welded positions: the seam changes nothing but the texture coordinates
        let mut a: Vec<[i64; 3]> = q.outer_iter().map(|r| [0, 1, 2].map(|c| (r[c] * 1e6).round() as i64)).collect();
        let mut b: Vec<[i64; 3]> = welded.outer_iter().map(|r| [0, 1, 2].map(|c| (r[c] * 1e6).round() as i64)).collect();
        a.sort();
        a.dedup();
        b.sort();
        assert_eq!(a, b);
    }

    #[test]
    fn a_boundary_follows_the_curve_rule() {
        // a fan of four triangles round vertex 0, open at the rim
        let f = vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]];
        let s = loop_subdivide(5, &f, &[]).unwrap();
        assert_eq!(s.stencils[1], vec![(1, 0.75), (2, 0.125), (4, 0.125)]);
        let rim = s.stencils.iter().find(|st| st.contains(&(1, 0.5)) && st.contains(&(2, 0.5))).unwrap();
        assert_eq!(rim.len(), 2, "a rim edge's vertex is its midpoint");
    }
}
