//! The model's jaw-rotation output, for rigs that open the mouth with a bone.
//!
//! The teacher animates the jaw through the head's ARKit shapes (`jawOpen`, `jawLeft`,
//! `jawRight`, …), which carry the rotation baked into their displacements: the lower teeth,
//! which ride on the jaw alone, move rigidly. So each shape has a jaw rotation: the one about the
//! head's jaw joint that best moves the lower teeth as the shape does at weight 1 (a rotation
//! without translation, as a bone gives, fitted in closed form by Horn's quaternion method). The
//! teacher's jaw rotation at a frame is then `Σ_k w_k · ω_k`, linear in its ARKit weights `w`,
//! and so the least-squares jaw head on the codes is exactly the ARKit head composed with those
//! rotations: fitting `ω · w` on the codes is `ω ·` (the fit of `w` on the codes). The trainer's
//! export fills it that way ([`fill_jaw_head`]), as does `voca-train fit-jaw` for a model already
//! trained; the vertex offsets and the ARKit output are left exactly as they were.

use anyhow::{Context, ensure};
use glam::{Quat, Vec3};
use ndarray::Array2;
use voca::head::HeadModel;
use voca::net::VocaWeights;
use voca::{CODE_DIM, head::NUM_JOINTS};

use crate::pca::symmetric_eigen;

/// Index of the jaw in [`voca::head::JOINT_NAMES`].
const JAW: usize = 2;
/// A shape that moves the lower teeth by less than this (RMS, metres) carries no jaw rotation.
const STILL: f32 = 1e-5;
/// A shape's rotation joins the jaw output when it explains at least this share of the lower
/// teeth's squared motion (a bone only turns: `jawForward`, a slide, stays with the lip shapes).
pub const MIN_EXPLAINED: f32 = 0.5;

/// One expression shape's jaw rotation.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeRotation {
    /// The shape's name in the head's expression basis.
    pub name: String,
    /// Axis-angle (radians) about the jaw joint, in the head's zero-pose frame.
    pub rotation: [f32; 3],
    /// RMS displacement of the lower teeth by the shape at weight 1, metres.
    pub displacement_rms: f32,
    /// RMS distance between the rotated teeth and the shape's teeth, metres.
    pub residual_rms: f32,
}

impl ShapeRotation {
    /// The share of the lower teeth's squared motion the rotation accounts for.
    pub fn explained(&self) -> f32 {
        if self.displacement_rms <= 0.0 { 0.0 } else { 1.0 - (self.residual_rms / self.displacement_rms).powi(2) }
    }

    /// Whether the rotation joins the jaw output ([`MIN_EXPLAINED`]).
    pub fn is_jaw(&self) -> bool {
        self.rotation != [0.0; 3] && self.explained() >= MIN_EXPLAINED
    }
}

/// The vertices that ride on the jaw alone: the head's `teeth_lower` part (its faces' vertices),
/// else every vertex skinned to the jaw joint with weight ≥ 0.99.
pub fn jaw_vertices(head: &HeadModel) -> Vec<usize> {
    let mut set = vec![false; head.vertex_count()];
    if let Some(part) = head.parts.iter().find(|p| p.name == "teeth_lower") {
        for f in &head.faces[part.first_face..part.first_face + part.face_count] {
            for &v in f {
                set[v as usize] = true;
            }
        }
    } else if head.weights.ncols() == NUM_JOINTS {
        for (v, row) in head.weights.rows().into_iter().enumerate() {
            set[v] = row[JAW] >= 0.99;
        }
    }
    set.iter().enumerate().filter_map(|(v, &s)| s.then_some(v)).collect()
}

/// The rotation `R` (about the origin) minimising `Σ |R p_i − q_i|²` (Horn 1987: the unit
/// quaternion is the top eigenvector of a symmetric 4 × 4 matrix built from `Σ p_i q_iᵀ`).
pub fn fit_rotation(p: &[Vec3], q: &[Vec3]) -> Quat {
    let mut s = [[0.0f64; 3]; 3];
    for (a, b) in p.iter().zip(q) {
        let (a, b) = (a.as_dvec3().to_array(), b.as_dvec3().to_array());
        for (i, row) in s.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x += a[i] * b[j];
            }
        }
    }
    let [[xx, xy, xz], [yx, yy, yz], [zx, zy, zz]] = s;
    let n = Array2::from_shape_vec(
        (4, 4),
        vec![
            xx + yy + zz,
            yz - zy,
            zx - xz,
            xy - yx,
            yz - zy,
            xx - yy - zz,
            xy + yx,
            zx + xz,
            zx - xz,
            xy + yx,
            -xx + yy - zz,
            yz + zy,
            xy - yx,
            zx + xz,
            yz + zy,
            -xx - yy + zz,
        ],
    )
    .expect("4 × 4");
    let (_, v) = symmetric_eigen(&n);
    let q = Quat::from_xyzw(v[[1, 0]] as f32, v[[2, 0]] as f32, v[[3, 0]] as f32, v[[0, 0]] as f32).normalize();
    if q.w < 0.0 { -q } else { q }
}

/// The jaw rotation of each of the head's expression shapes (zero for shapes that leave the
/// lower teeth still).
pub fn shape_rotations(head: &HeadModel) -> anyhow::Result<Vec<ShapeRotation>> {
    let verts = jaw_vertices(head);
    ensure!(!verts.is_empty(), "head `{}` has no lower teeth (part `teeth_lower`) and no vertex skinned to the jaw alone", head.name);
    let joint = head.joint_positions(&head.template)[JAW];
    let p: Vec<Vec3> =
        verts.iter().map(|&v| Vec3::new(head.template[[v, 0]], head.template[[v, 1]], head.template[[v, 2]]) - joint).collect();
    let mut out = Vec::with_capacity(head.expression.len());
    for (k, name) in head.expression.names.iter().enumerate() {
        let d = head.expression.data.index_axis(ndarray::Axis(0), k);
        let disp: Vec<Vec3> = verts.iter().map(|&v| Vec3::new(d[[v, 0]], d[[v, 1]], d[[v, 2]])).collect();
        let rms = |e: &mut dyn Iterator<Item = f32>| (e.map(|x| x * x).sum::<f32>() / verts.len() as f32).sqrt();
        let displacement_rms = rms(&mut disp.iter().map(|d| d.length()));
        let (rotation, residual_rms) = if displacement_rms < STILL {
            ([0.0; 3], displacement_rms)
        } else {
            let q: Vec<Vec3> = p.iter().zip(&disp).map(|(a, b)| *a + *b).collect();
            let r = fit_rotation(&p, &q);
            (r.to_scaled_axis().to_array(), rms(&mut p.iter().zip(&q).map(|(a, b)| (r * *a - *b).length())))
        };
        out.push(ShapeRotation { name: name.clone(), rotation, displacement_rms, residual_rms });
    }
    Ok(out)
}

/// Fills the jaw head of `w` from its ARKit head and the head's shape rotations (see the module
/// documentation) and marks the model as having a jaw output. Returns the shapes that move the
/// lower teeth, each with [`ShapeRotation::is_jaw`] telling whether it joined.
pub fn fill_jaw_head(w: &mut VocaWeights, head: &HeadModel) -> anyhow::Result<Vec<ShapeRotation>> {
    ensure!(w.arkit.out_features > 0, "the model has no ARKit output to derive the jaw rotation from");
    ensure!(
        w.meta.vertex_count == head.vertex_count(),
        "the model is for {} vertices, head `{}` has {}",
        w.meta.vertex_count,
        head.name,
        head.vertex_count()
    );
    let moving: Vec<ShapeRotation> = shape_rotations(head)?.into_iter().filter(|s| s.rotation != [0.0; 3]).collect();
    let mut weight = vec![0.0f64; 3 * CODE_DIM];
    let mut bias = [0.0f64; 3];
    for s in moving.iter().filter(|s| s.is_jaw()) {
        let k = w
            .meta
            .arkit_names
            .iter()
            .position(|n| *n == s.name)
            .with_context(|| format!("head shape `{}` moves the jaw, but the model has no ARKit output of that name", s.name))?;
        for (o, &r) in s.rotation.iter().enumerate() {
            for c in 0..CODE_DIM {
                weight[o * CODE_DIM + c] += f64::from(r) * f64::from(w.arkit.weight[k * CODE_DIM + c]);
            }
            bias[o] += f64::from(r) * f64::from(w.arkit.bias[k]);
        }
    }
    ensure!(
        moving.iter().any(ShapeRotation::is_jaw),
        "no shape of head `{}` turns the lower teeth about the jaw joint: nothing to derive a jaw rotation from",
        head.name
    );
    w.jaw.out_features = 3;
    w.jaw.in_features = CODE_DIM;
    w.jaw.weight = weight.iter().map(|&x| x as f32).collect();
    w.jaw.bias = bias.iter().map(|&x| x as f32).collect();
    w.meta.has_jaw = true;
    const NOTE: &str = "; jaw output: the ARKit head turned into jaw rotations by the head's jaw shapes";
    if !w.meta.description.ends_with(NOTE) {
        w.meta.description.push_str(NOTE);
    }
    w.validate().map_err(|e| anyhow::anyhow!(e))?;
    Ok(moving)
}
