//! Parts that ride on the skin: the brows and the lashes, strand cards cut out by the alpha of
//! a generated strand texture ([`crate::strands`]).
//!
//! Their vertices are outside the base mesh's skin but move with it. Each gets a **motion
//! stencil** over skin vertices and a fixed **rest offset** from the stencil's point: its rest
//! position is `Σ w · x + offset`, and every displacement field (face shapes, identity
//! components, a model's decoder rows in [`crate::remap`]) moves it by `Σ w · d`. Skin vertices
//! are in every build of the head, so a model trained before the parts existed drives them.
//!
//! - **Brows** ([`brow`]): a ribbon of quads along a curve over the brow ridge, placed by the
//!   eyeball (the region the brow shapes move most lies 1.1–1.4 eye radii above the eye's
//!   centre), projected onto the skin from the front and lifted 0.6 mm off it. Each vertex's
//!   stencil is the barycentric weights of the skin triangle under it.
//! - **Lashes** ([`lashes`]): the data's eyelash cards (`helper-*-eyelashes-*`), whose face
//!   shapes move them with the lids. Each card vertex's stencil is fitted over its nearest lid
//!   vertices so that the skin's motion under every face shape reproduces the data's own motion
//!   of the card (least squares, weights summing to one, a small ridge).

use anyhow::{Context, Result, bail};
use glam::DVec3;

use crate::generate::GenMesh;

/// How far a brow card lies off the skin, metres.
pub const BROW_LIFT: f64 = 0.0006;
/// How far the cards' texture coordinates keep off the edges of their image (and the lashes'
/// off the line between its halves): the images repeat, and a filtered edge would pick up the
/// strands of the opposite edge.
pub const UV_MARGIN: f64 = 0.02;
/// Skin vertices a lash vertex's stencil is fitted over.
pub const LASH_NEIGHBOURS: usize = 16;

/// The skin as the detail parts see it: base-mesh positions (metres) and triangles over
/// base-mesh vertex indices.
pub struct Surface<'a> {
    /// Positions of every base-mesh vertex, metres.
    pub positions: &'a [DVec3],
    /// The skin's triangles (base-mesh indices).
    pub triangles: Vec<[u32; 3]>,
}

/// One vertex of a detail part: its motion stencil over skin (base-mesh) vertices and its rest
/// offset from the stencil's point, metres.
#[derive(Clone, Debug)]
pub struct Attached {
    /// `(base-mesh vertex, weight)`, weights summing to one.
    pub stencil: Vec<(u32, f64)>,
    /// Rest position minus `Σ w · x`.
    pub offset: DVec3,
}

/// A detail part: its mesh (positions, polygons, texture coordinates) and each vertex's
/// attachment to the skin.
pub struct DetailMesh {
    /// The geometry; `positions[i]` is the rest position of vertex `i`.
    pub mesh: GenMesh,
    /// How each vertex follows the skin.
    pub attach: Vec<Attached>,
    /// Largest gap between the data's motion of a card vertex and its stencil's, over all
    /// fields fitted, in the fields' units (0 for generated geometry).
    pub fit_error: f64,
}

impl Surface<'_> {
    /// The first hit of the ray `origin + t · dir` (t > 0) on the skin: triangle, barycentric
    /// weights and the hit point.
    pub fn hit(&self, origin: DVec3, dir: DVec3) -> Option<([u32; 3], [f64; 3], DVec3)> {
        let mut best: Option<(f64, [u32; 3], [f64; 3])> = None;
        for &t in &self.triangles {
            let [a, b, c] = t.map(|v| self.positions[v as usize]);
            let (e1, e2) = (b - a, c - a);
            let pv = dir.cross(e2);
            let det = e1.dot(pv);
            if det.abs() < 1e-18 {
                continue;
            }
            let s = origin - a;
            let u = s.dot(pv) / det;
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let qv = s.cross(e1);
            let v = dir.dot(qv) / det;
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            let d = e2.dot(qv) / det;
            if d > 0.0 && best.is_none_or(|b| d < b.0) {
                best = Some((d, t, [1.0 - u - v, u, v]));
            }
        }
        best.map(|(d, t, w)| (t, w, origin + dir * d))
    }
}

/// The brow over the eye of centre `eye` and radius `r`; `side` is +1 for the character's left
/// (+x), −1 for the right. Texture coordinates: u from the brow's head (inner end, 0) to its
/// tail (1), v from its top edge (0) to its bottom (1), each kept [`UV_MARGIN`] off the image's
/// edges.
pub fn brow(surface: &Surface, eye: DVec3, r: f64, side: f64) -> Result<DetailMesh> {
    let (along, across) = (22usize, 4usize);
    let mut m = GenMesh::default();
    let mut attach = Vec::new();
    let mut normals = Vec::new();
    for i in 0..along {
        let t = i as f64 / (along - 1) as f64;
        // the centre line rises from the head to an arch two thirds along and drops to the tail
        let peak = 0.66;
        let h = if t <= peak {
            1.12 + 0.24 * (std::f64::consts::FRAC_PI_2 * t / peak).sin()
        } else {
            1.36 - 0.30 * ((t - peak) / (1.0 - peak)).powi(2)
        };
        let x = eye.x + side * r * (-1.0 + 2.95 * t);
        let yc = eye.y + r * h;
        // thick at the head, tapering to the tail; the head sits a little lower
        let thick = 0.0020 + 0.0062 * (1.0 - t).powf(1.2);
        let yc = yc - 0.0012 * (1.0 - t).powi(3);
        for j in 0..across {
            let v = j as f64 / (across - 1) as f64;
            let y = yc + thick * (0.5 - v);
            let origin = DVec3::new(x, y, eye.z + 0.3);
            let (tri, w, p) =
                surface.hit(origin, DVec3::NEG_Z).with_context(|| format!("no skin under the brow at x = {x:.4}, y = {y:.4}"))?;
            let [a, b, c] = tri.map(|v| surface.positions[v as usize]);
            let mut n = (b - a).cross(c - a).normalize();
            if n.z < 0.0 {
                n = -n;
            }
            m.positions.push(p + n * BROW_LIFT);
            m.jaw_share.push(0.0);
            m.uvs.push([(UV_MARGIN + (1.0 - 2.0 * UV_MARGIN) * t) as f32, (UV_MARGIN + (1.0 - 2.0 * UV_MARGIN) * v) as f32]);
            normals.push(n);
            attach.push(Attached { stencil: (0..3).map(|k| (tri[k], w[k])).collect(), offset: n * BROW_LIFT });
        }
    }
    for i in 0..along - 1 {
        for j in 0..across - 1 {
            let q = |i: usize, j: usize| (i * across + j) as u32;
            let mut poly = vec![q(i, j), q(i + 1, j), q(i + 1, j + 1), q(i, j + 1)];
            // counter-clockwise seen from outside the skin
            let p = |k: usize| m.positions[poly[k] as usize];
            if (p(1) - p(0)).cross(p(3) - p(0)).dot(normals[poly[0] as usize]) < 0.0 {
                poly.reverse();
            }
            m.polys.push(poly);
        }
    }
    Ok(DetailMesh { mesh: m, attach, fit_error: 0.0 })
}

/// One of the data's lash cards re-attached to the skin (see the module notes).
///
/// `card`: the card's base-mesh vertices, their positions (metres) and their texture
/// coordinates in the data; `polys`: its polygons over indices into `card`; `skin`: the skin's
/// base-mesh vertices; `fields`: displacement fields over the whole base mesh (the face shapes),
/// which move both the card and the skin. The card's texture coordinates are remapped onto the
/// strand texture: u along the lid, v from the roots (nearest the eyeball's centre `eye`) to the
/// tips, within the texture's upper half for an upper lid and its lower half for a lower one.
pub fn lashes(
    surface: &Surface,
    card: &[(u32, DVec3, [f64; 2])],
    polys: &[Vec<u32>],
    skin: &[u32],
    fields: &[Vec<[f64; 3]>],
    eye: DVec3,
    lower: bool,
) -> Result<DetailMesh> {
    if card.len() < 4 {
        bail!("a lash card needs at least four vertices");
    }
    // the data's layout: its longer texture axis runs along the lid
    let (lo, hi) = card.iter().fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), c| {
        ([lo[0].min(c.2[0]), lo[1].min(c.2[1])], [hi[0].max(c.2[0]), hi[1].max(c.2[1])])
    });
    let long = if hi[0] - lo[0] >= hi[1] - lo[1] { 0 } else { 1 };
    let short = 1 - long;
    let norm = |c: &[f64; 2], k: usize| (c[k] - lo[k]) / (hi[k] - lo[k]).max(1e-12);
    // roots lie nearer the eyeball's centre than the tips
    let (mut sa, mut sb, mut sab, mut saa) = (0.0, 0.0, 0.0, 0.0);
    for c in card {
        let (a, b) = (norm(&c.2, short), c.1.distance(eye));
        sa += a;
        sb += b;
        sab += a * b;
        saa += a * a;
    }
    let nf = card.len() as f64;
    let tip_high = sab / nf - sa / nf * (sb / nf) > 0.0;
    let _ = saa;
    let mut m = GenMesh::default();
    for c in card {
        let v = norm(&c.2, short);
        let v = if tip_high { v } else { 1.0 - v };
        m.positions.push(c.1);
        m.jaw_share.push(0.0);
        m.uvs.push([
            (UV_MARGIN + (1.0 - 2.0 * UV_MARGIN) * norm(&c.2, long)) as f32,
            (if lower { 0.5 } else { 0.0 } + UV_MARGIN + (0.5 - 2.0 * UV_MARGIN) * v) as f32,
        ]);
    }
    // outward: the card's faces turn away from the eyeball
    for poly in polys {
        let p = |k: usize| card[poly[k] as usize].1;
        let n = (p(1) - p(0)).cross(p(2) - p(0));
        let centre = poly.iter().map(|&k| card[k as usize].1).sum::<DVec3>() / poly.len() as f64;
        m.polys.push(if n.dot(centre - eye) >= 0.0 { poly.clone() } else { poly.iter().rev().copied().collect() });
    }
    // the skin near the eye
    let near: Vec<u32> = skin.iter().copied().filter(|&v| surface.positions[v as usize].distance(eye) < 0.035).collect();
    if near.len() < LASH_NEIGHBOURS {
        bail!("only {} skin vertices near the eye", near.len());
    }
    let mut attach = Vec::new();
    let mut fit_error: f64 = 0.0;
    for c in card {
        let mut by_dist: Vec<(f64, u32)> = near.iter().map(|&v| (surface.positions[v as usize].distance_squared(c.1), v)).collect();
        by_dist.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let nb: Vec<u32> = by_dist.iter().take(LASH_NEIGHBOURS).map(|x| x.1).collect();
        let w = fit_stencil(&nb, c.0, fields).context("fitting a lash vertex's stencil")?;
        for f in fields {
            let got: DVec3 = nb.iter().zip(&w).map(|(&v, &x)| DVec3::from_array(f[v as usize]) * x).sum();
            fit_error = fit_error.max((got - DVec3::from_array(f[c.0 as usize])).abs().max_element());
        }
        let at: DVec3 = nb.iter().zip(&w).map(|(&v, &x)| surface.positions[v as usize] * x).sum();
        attach.push(Attached { stencil: nb.into_iter().zip(w).collect(), offset: c.1 - at });
    }
    Ok(DetailMesh { mesh: m, attach, fit_error })
}

/// Weights over `nb` summing to one whose combination of every field best matches the field at
/// `target` (least squares with a small ridge towards even weights).
fn fit_stencil(nb: &[u32], target: u32, fields: &[Vec<[f64; 3]>]) -> Option<Vec<f64>> {
    let k = nb.len();
    let mut ata = vec![vec![0.0; k]; k];
    let mut atb = vec![0.0; k];
    for f in fields {
        for (c, &t) in f[target as usize].iter().enumerate() {
            let row: Vec<f64> = nb.iter().map(|&v| f[v as usize][c]).collect();
            for i in 0..k {
                atb[i] += row[i] * t;
                for j in 0..k {
                    ata[i][j] += row[i] * row[j];
                }
            }
        }
    }
    let trace: f64 = (0..k).map(|i| ata[i][i]).sum();
    let ridge = 1e-3 * trace / k as f64 + 1e-12;
    // [[AᵀA + λI, 1], [1ᵀ, 0]] [w; μ] = [Aᵀb + λ/k; 1]
    let mut a = vec![vec![0.0; k + 1]; k + 1];
    let mut b = vec![0.0; k + 1];
    for i in 0..k {
        a[i][..k].copy_from_slice(&ata[i]);
        a[i][i] += ridge;
        a[i][k] = 1.0;
        a[k][i] = 1.0;
        b[i] = atb[i] + ridge / k as f64;
    }
    b[k] = 1.0;
    let x = solve(a, b)?;
    Some(x[..k].to_vec())
}

/// Solves a small dense system by Gaussian elimination with partial pivoting.
pub fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            if f != 0.0 {
                let (top, rest) = a.split_at_mut(r);
                for (x, p) in rest[0][col..].iter_mut().zip(&top[col][col..]) {
                    *x -= f * p;
                }
                b[r] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        // a 5×5 patch in the plane z = 0.1, facing +z
        let mut p = Vec::new();
        for y in 0..5 {
            for x in 0..5 {
                p.push(DVec3::new(x as f64 * 0.01, y as f64 * 0.01, 0.1));
            }
        }
        let mut t = Vec::new();
        for y in 0..4u32 {
            for x in 0..4u32 {
                let v = y * 5 + x;
                t.push([v, v + 1, v + 6]);
                t.push([v, v + 6, v + 5]);
            }
        }
        (p, t)
    }

    #[test]
    fn rays_hit_the_nearest_triangle_with_barycentric_weights() {
        let (p, t) = grid();
        let s = Surface { positions: &p, triangles: t };
        let (tri, w, at) = s.hit(DVec3::new(0.012, 0.017, 1.0), DVec3::NEG_Z).unwrap();
        assert!((at - DVec3::new(0.012, 0.017, 0.1)).length() < 1e-12);
        let back: DVec3 = (0..3).map(|k| p[tri[k] as usize] * w[k]).sum();
        assert!(back.distance(at) < 1e-12 && w.iter().all(|&x| x >= 0.0));
        assert!(s.hit(DVec3::new(0.5, 0.5, 1.0), DVec3::NEG_Z).is_none());
    }

    #[test]
    fn a_fitted_stencil_reproduces_a_field_it_can_and_sums_to_one() {
        // fields linear in the position: a point inside the patch is reproduced by its
        // neighbours' weights
        let (p, _) = grid();
        let mut all = p.clone();
        all.push(DVec3::new(0.015, 0.015, 0.1));
        let fields: Vec<Vec<[f64; 3]>> = (0..6)
            .map(|k| all.iter().map(|q| [q.x * (k as f64 + 1.0), q.y * (k as f64 - 2.0), 0.3 * q.x - q.y * k as f64]).collect())
            .collect();
        let nb: Vec<u32> = vec![6, 7, 11, 12, 8, 16];
        let w = fit_stencil(&nb, 25, &fields).unwrap();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        for f in &fields {
            let got: DVec3 = nb.iter().zip(&w).map(|(&v, &x)| DVec3::from_array(f[v as usize]) * x).sum();
            assert!((got - DVec3::from_array(f[25])).abs().max_element() < 1e-4, "{got} vs {:?}", f[25]);
        }
        assert_eq!(
            solve(vec![vec![2.0, 1.0], vec![1.0, 3.0]], vec![3.0, 5.0])
                .map(|x| x.iter().map(|v| (v * 1e9).round() / 1e9).collect::<Vec<_>>()),
            Some(vec![0.8, 1.4])
        );
    }
}
