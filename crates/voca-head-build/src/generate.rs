//! Generated geometry: eyeballs, dental arches with gums, and the mouth interior, fitted to the
//! base mesh's crude helper geometry (about 80 vertices an eye, 68 a row of teeth).
//!
//! Every generated vertex follows its helper through an **affine stencil**
//! ([`affine_stencil`]): weights over the helper's vertices that reproduce the vertex's
//! position exactly and move it by the least-squares affine motion of the helper under any
//! displacement field. So the rig, the face shapes and the identity modifiers move a generated
//! eyeball or tooth as they move the helper it replaces (an `eyeLook…` shape turns the new
//! eyeball, `eye-scale` scales it), and a model trained on the helper's motion drives the new
//! geometry through the same weights ([`crate::remap`]).
//!
//! Faces are counter-clockwise seen from outside (the mouth interior: from inside, so that the
//! near wall is culled and the far wall shows through the open lips).

use glam::{DMat3, DVec3};

/// A generated mesh: positions in metres, the share of the jaw's motion each vertex takes
/// (0: the skull's, 1: the jaw's), and polygons over local indices.
#[derive(Clone, Debug, Default)]
pub struct GenMesh {
    /// Vertex positions, metres.
    pub positions: Vec<DVec3>,
    /// Share of the jaw's motion, 0–1, per vertex.
    pub jaw_share: Vec<f64>,
    /// Polygons (triangles and quads), local vertex indices.
    pub polys: Vec<Vec<u32>>,
    /// Texture coordinates per vertex (glTF convention), or empty for a plain material (every
    /// vertex then gets (0, 0)).
    pub uvs: Vec<[f32; 2]>,
    /// The front pole of an eyeball layer (its pupil centre), if it has one.
    pub front_pole: Option<u32>,
    /// The back pole of an eyeball layer, if it has one.
    pub back_pole: Option<u32>,
    /// Weights over the mesh's own vertices that give the centre of an eyeball (the white
    /// layer: its rim ring and back pole), under any affine motion.
    pub centre: Option<Vec<(u32, f64)>>,
}

impl GenMesh {
    fn push(&mut self, p: DVec3, jaw: f64) -> u32 {
        self.positions.push(p);
        self.jaw_share.push(jaw);
        (self.positions.len() - 1) as u32
    }

    /// Appends another mesh.
    fn extend(&mut self, other: GenMesh) {
        let base = self.positions.len() as u32;
        self.positions.extend(other.positions);
        self.jaw_share.extend(other.jaw_share);
        self.uvs.extend(other.uvs);
        self.polys.extend(other.polys.into_iter().map(|p| p.into_iter().map(|v| v + base).collect()));
    }
}

/// Axis-aligned bounds of a point set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Smallest coordinates.
    pub min: DVec3,
    /// Largest coordinates.
    pub max: DVec3,
}

impl Bounds {
    /// Bounds of the points (`None` for no points).
    pub fn of(points: &[DVec3]) -> Option<Bounds> {
        let first = *points.first()?;
        Some(points.iter().fold(Bounds { min: first, max: first }, |b, p| Bounds { min: b.min.min(*p), max: b.max.max(*p) }))
    }
    /// Size along each axis.
    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }
}

/// Weights over helper vertices (`(base-mesh index, position)`) whose weighted sum of helper
/// positions is exactly `p`, and whose weighted sum of any displacement field is the
/// least-squares affine motion of the helper evaluated at `p`:
/// `w_i = 1/n + (x_i − x̄)ᵀ M⁻¹ (p − x̄)`, `M = Σ (x_i − x̄)(x_i − x̄)ᵀ`. The weights sum to one.
/// `None` when the helper is flat (M singular).
pub fn affine_stencil(helper: &[(u32, DVec3)], p: DVec3) -> Option<Vec<(u32, f64)>> {
    let n = helper.len() as f64;
    if helper.len() < 4 {
        return None;
    }
    let mean = helper.iter().map(|h| h.1).sum::<DVec3>() / n;
    let mut m = DMat3::ZERO;
    for (_, x) in helper {
        let d = *x - mean;
        m += DMat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    if m.determinant().abs() < 1e-18 * m.to_cols_array().iter().map(|x| x.abs()).sum::<f64>().powi(3) {
        return None;
    }
    let q = m.inverse() * (p - mean);
    Some(helper.iter().map(|(v, x)| (*v, 1.0 / n + (*x - mean).dot(q))).collect())
}

/// The three layers of a generated eyeball, each its own material part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EyeLayer {
    /// The white, from the iris's edge round the back.
    Sclera,
    /// The coloured ring.
    Iris,
    /// The black centre.
    Pupil,
}

/// Angular radii (from the front pole, radians) of the pupil and the iris: an iris of 0.42 eye
/// radii (a real one is about 5.9 mm on a 12 mm eye), the pupil a third of it (MakeHuman's eye
/// material uses 0.3–0.35).
pub const IRIS_SIN: f64 = 0.42;
/// Pupil radius as a share of the iris radius.
pub const PUPIL_SHARE: f64 = 0.34;
/// Segments round an eyeball.
pub const EYE_SEGMENTS: usize = 32;

/// One layer of an eyeball of `radius` round `centre`, looking along +z: latitude rings from
/// the front pole, every layer on the sphere. The pupil and iris lie where the cornea over them
/// does, so that with their low roughness the light gives them the cornea's highlight.
pub fn eyeball(centre: DVec3, radius: f64, layer: EyeLayer) -> GenMesh {
    let iris = IRIS_SIN.asin();
    let pupil = (IRIS_SIN * PUPIL_SHARE).asin();
    let (rings, front, back): (Vec<f64>, bool, bool) = match layer {
        EyeLayer::Pupil => (vec![0.0, pupil * 0.5, pupil], true, false),
        EyeLayer::Iris => ((0..=4).map(|k| pupil + (iris - pupil) * k as f64 / 4.0).collect(), false, false),
        EyeLayer::Sclera => {
            let mut r: Vec<f64> = (0..=12).map(|k| iris + (std::f64::consts::PI - iris) * k as f64 / 12.0).collect();
            // a finer ring just outside the iris keeps its edge round
            r.insert(1, iris + 0.04);
            (r, false, true)
        }
    };
    let point = |theta: f64, phi: f64| -> DVec3 {
        let dir = DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
        centre + dir * radius
    };
    let mut m = GenMesh::default();
    let seg = EYE_SEGMENTS;
    let mut ring_start: Vec<u32> = Vec::new();
    for (k, &theta) in rings.iter().enumerate() {
        if theta == 0.0 || (back && k == rings.len() - 1) {
            let v = m.push(point(theta, 0.0), 0.0);
            if theta == 0.0 {
                m.front_pole = Some(v);
            } else {
                m.back_pole = Some(v);
            }
            ring_start.push(v);
            continue;
        }
        let s = m.positions.len() as u32;
        for j in 0..seg {
            m.push(point(theta, std::f64::consts::TAU * j as f64 / seg as f64), 0.0);
        }
        ring_start.push(s);
    }
    if back {
        // the rim ring's mean lies R·cos θ in front of the centre, the back pole R behind it
        let a = 1.0 / (1.0 + rings[0].cos());
        let mut w: Vec<(u32, f64)> = (0..seg as u32).map(|j| (ring_start[0] + j, a / seg as f64)).collect();
        w.push((m.back_pole.expect("the white has a back pole"), 1.0 - a));
        m.centre = Some(w);
    }
    if layer == EyeLayer::Iris {
        // the iris texture lies flat over the disc: (0.5, 0.5) at the pupil's centre, the
        // iris's rim on the circle of radius 0.5 (u to the eye's +x, v down)
        let rim = radius * IRIS_SIN;
        m.uvs = m
            .positions
            .iter()
            .map(|p| [(0.5 + (p.x - centre.x) / (2.0 * rim)) as f32, (0.5 - (p.y - centre.y) / (2.0 * rim)) as f32])
            .collect();
    }
    let is_pole = |k: usize| (front && k == 0) || (back && k == rings.len() - 1);
    for k in 0..rings.len() - 1 {
        let (a, b) = (ring_start[k], ring_start[k + 1]);
        for j in 0..seg as u32 {
            let jn = (j + 1) % seg as u32;
            // outward normals: counter-clockwise seen from outside (phi grows anticlockwise
            // seen from the front, theta grows backwards)
            match (is_pole(k), is_pole(k + 1)) {
                (true, false) => m.polys.push(vec![a, b + j, b + jn]),
                (false, true) => m.polys.push(vec![a + j, b, a + jn]),
                (false, false) => m.polys.push(vec![a + j, b + j, b + jn, a + jn]),
                (true, true) => {}
            }
        }
    }
    m
}

/// How far the upper incisors reach below the upper helper row (they show under a relaxed
/// upper lip), metres.
pub const UPPER_SHOW: f64 = 0.0015;
/// How far the upper incisors overlap the lower ones (the overbite), metres.
pub const OVERBITE: f64 = 0.0025;

/// The biting edges of the upper and lower rows for helper rows with bounds `upper`.
pub fn biting_edges(upper: Bounds) -> (f64, f64) {
    let e = upper.min.y - UPPER_SHOW;
    (e, e + OVERBITE)
}

/// Crown sizes of one side of a dental arch, incisor first: mesio-distal width, crown height
/// and labio-lingual depth, millimetres (textbook averages).
const UPPER_TEETH: [[f64; 3]; 8] = [
    [8.5, 10.5, 7.0],
    [6.5, 9.0, 6.0],
    [7.5, 10.0, 8.0],
    [7.0, 8.5, 9.0],
    [6.5, 7.5, 9.0],
    [10.0, 7.0, 11.0],
    [9.0, 6.5, 11.0],
    [8.5, 6.0, 10.5],
];
const LOWER_TEETH: [[f64; 3]; 8] = [
    [5.3, 9.0, 6.0],
    [5.9, 9.5, 6.5],
    [7.0, 11.0, 7.5],
    [7.0, 8.5, 7.5],
    [7.0, 8.0, 8.0],
    [11.0, 7.5, 10.5],
    [10.5, 7.0, 10.0],
    [10.0, 7.0, 9.5],
];

/// A parabolic arch through the front point `(0, front)` and the back ends `(±half_width,
/// back)` in the x-z plane: position and outward unit normal at arc length `s` from the middle
/// (positive to +x).
struct Arch {
    half_width: f64,
    front: f64,
    depth: f64,
    table: Vec<(f64, f64)>,
}

impl Arch {
    fn new(half_width: f64, front: f64, back: f64) -> Arch {
        let depth = front - back;
        let mut table = vec![(0.0, 0.0)];
        let steps = 2000;
        let mut s = 0.0;
        for k in 1..=steps {
            let x0 = half_width * (k - 1) as f64 / steps as f64;
            let x1 = half_width * k as f64 / steps as f64;
            let z = |x: f64| -depth * (x / half_width).powi(2);
            s += ((x1 - x0).powi(2) + (z(x1) - z(x0)).powi(2)).sqrt();
            table.push((s, x1));
        }
        Arch { half_width, front, depth, table }
    }
    fn length(&self) -> f64 {
        self.table.last().expect("a table").0
    }
    /// `(x, z, outward normal (nx, nz))` at arc length `s` (signed).
    fn at(&self, s: f64) -> (f64, f64, f64, f64) {
        let sign = s.signum();
        let a = s.abs().min(self.length());
        let k = self.table.partition_point(|&(len, _)| len < a).clamp(1, self.table.len() - 1);
        let (s0, x0) = self.table[k - 1];
        let (s1, x1) = self.table[k];
        let x = x0 + (x1 - x0) * if s1 > s0 { (a - s0) / (s1 - s0) } else { 0.0 };
        let z = self.front - self.depth * (x / self.half_width).powi(2);
        // normal of z = front − depth (x / w)²: (2 depth x / w², 1), normalised
        let (nx, nz) = (2.0 * self.depth * x / self.half_width.powi(2), 1.0);
        let l = (nx * nx + nz * nz).sqrt();
        (sign * x, z, sign * nx / l, nz / l)
    }
}

/// A rounded box (a superellipsoid, exponent 0.3) of half-sizes `half` in the frame `(t, up,
/// n)` round `c`; `taper` narrows the depth towards the biting edge (incisors are chisels).
fn crown(c: DVec3, t: DVec3, n: DVec3, half: DVec3, edge_below: bool, taper: f64, jaw: f64) -> GenMesh {
    let up = DVec3::Y;
    let e = 0.3;
    let sp = |x: f64| x.signum() * x.abs().powf(e);
    let (around, rings) = (10usize, 5usize);
    let mut m = GenMesh::default();
    let top = m.push(c + up * half.y, jaw);
    let mut starts = Vec::new();
    for r in 1..rings {
        let v = std::f64::consts::PI * (0.5 - r as f64 / rings as f64);
        let s = m.positions.len() as u32;
        for j in 0..around {
            let u = std::f64::consts::TAU * j as f64 / around as f64;
            let y = sp(v.sin());
            // distance from the biting edge, 0 at the edge, 1 at the root end
            let from_edge = if edge_below { (1.0 + y) / 2.0 } else { (1.0 - y) / 2.0 };
            let depth = half.z * (1.0 - taper * (1.0 - from_edge).powi(2));
            let p = c + t * (half.x * sp(v.cos()) * sp(u.cos())) + up * (half.y * y) + n * (depth * sp(v.cos()) * sp(u.sin()));
            m.push(p, jaw);
        }
        starts.push(s);
    }
    let bottom = m.push(c - up * half.y, jaw);
    let a = around as u32;
    let mut quad = |p: Vec<u32>| m.polys.push(p);
    for j in 0..a {
        let jn = (j + 1) % a;
        quad(vec![top, starts[0] + jn, starts[0] + j]);
        for r in 0..starts.len() - 1 {
            let (s0, s1) = (starts[r], starts[r + 1]);
            quad(vec![s0 + j, s0 + jn, s1 + jn, s1 + j]);
        }
        let sl = *starts.last().expect("rings");
        quad(vec![bottom, sl + j, sl + jn]);
    }
    orient(&mut m, true);
    m
}

/// Turns a closed mesh's faces outwards (or inwards).
fn orient(m: &mut GenMesh, outward: bool) {
    if (signed_volume(m) > 0.0) != outward {
        for p in &mut m.polys {
            p.reverse();
        }
    }
}

/// A dental arch (16 crowns) and its gum, fitted to a helper row of teeth with bounds `b`:
/// the arch's front at the helper's front, its back ends at the helper's back corners, the
/// biting edge at `edge` (the helpers' rows overlap by a centimetre; real incisors by 2–3 mm).
/// `jaw` is the share of the jaw's motion the row takes. Returns (teeth, gum).
pub fn dental_arch(b: Bounds, edge: f64, upper: bool, jaw: f64) -> (GenMesh, GenMesh) {
    let mm = 1e-3;
    let table = if upper { &UPPER_TEETH } else { &LOWER_TEETH };
    let max_depth = table.iter().map(|t| t[2]).fold(0.0, f64::max) * mm;
    // the centre line of the crowns: half a crown depth inside the helper's outline
    let arch = Arch::new(b.max.x - max_depth * 0.5, b.max.z - table[0][2] * mm * 0.5, b.min.z + max_depth * 0.5);
    let widths: f64 = table.iter().map(|t| t[0]).sum::<f64>() * mm;
    let fit = (arch.length() / widths).min(1.15);
    let mut teeth = GenMesh::default();
    for side in [1.0f64, -1.0] {
        let mut s = 0.0;
        for t in table {
            let w = t[0] * mm * fit;
            let mid = side * (s + w / 2.0);
            s += w;
            let (x, z, nx, nz) = arch.at(mid);
            let n = DVec3::new(nx, 0.0, nz);
            let tangent = DVec3::Y.cross(n).normalize();
            let h = t[1] * mm;
            // the crown hangs from its gum towards the biting edge; molars sit a little higher
            let cy = if upper { edge + h / 2.0 } else { edge - h / 2.0 };
            let half = DVec3::new(w * 0.47, h / 2.0, t[2] * mm / 2.0);
            let taper = if t[2] < 8.5 { 0.55 } else { 0.15 };
            teeth.extend(crown(DVec3::new(x, cy, z), tangent, n, half, upper, taper, jaw));
        }
    }
    // the gum: a flattened tube along the arch over the crowns' root ends
    let tall = table[0][1] * mm;
    let gum_y = if upper { edge + tall * 0.92 } else { edge - tall * 0.92 };
    let mut gum = GenMesh::default();
    let (steps, around) = (40usize, 8usize);
    let len = arch.length().min(widths * fit);
    let mut starts = Vec::new();
    for k in 0..=steps {
        let s = -len + 2.0 * len * k as f64 / steps as f64;
        let (x, z, nx, nz) = arch.at(s);
        let n = DVec3::new(nx, 0.0, nz);
        let frac = (s.abs() / len).min(1.0);
        let depth = (table[0][2] + (max_depth / mm - table[0][2]) * frac) * mm * 0.5 + 1.2 * mm;
        let height = 3.5 * mm;
        let start = gum.positions.len() as u32;
        for j in 0..around {
            let a = std::f64::consts::TAU * j as f64 / around as f64;
            gum.push(DVec3::new(x, gum_y, z) + n * (depth * a.cos()) + DVec3::Y * (height * a.sin()), jaw);
        }
        starts.push(start);
    }
    let a = around as u32;
    for k in 0..steps {
        for j in 0..a {
            let jn = (j + 1) % a;
            let (s0, s1) = (starts[k], starts[k + 1]);
            gum.polys.push(vec![s0 + j, s1 + j, s1 + jn, s0 + jn]);
        }
    }
    for (s, rev) in [(starts[0], true), (starts[steps], false)] {
        let cap: Vec<u32> = (0..a).map(|j| s + j).collect();
        gum.polys.push(if rev { cap } else { cap.into_iter().rev().collect() });
    }
    orient(&mut gum, true);
    (teeth, gum)
}

/// The mouth interior: a closed ellipsoid round the teeth and tongue, faces turned inwards,
/// its lower half following the jaw (share rising from 0 at the upper teeth's biting edge to 1
/// a centimetre below it).
pub fn mouth_interior(upper: Bounds, lower: Bounds, tongue: Bounds) -> GenMesh {
    let mm = 1e-3;
    let lo = upper.min.min(lower.min).min(tongue.min);
    let hi = upper.max.max(lower.max).max(tongue.max);
    let centre = DVec3::new(0.0, (lo.y + hi.y) / 2.0, (lo.z + hi.z) / 2.0 - 2.0 * mm);
    let semi = DVec3::new(hi.x.max(-lo.x) + 3.0 * mm, (hi.y - lo.y) / 2.0 + 4.0 * mm, (hi.z - lo.z) / 2.0 + 1.0 * mm);
    let edge = upper.min.y;
    let share = |y: f64| {
        let t = ((edge - y) / (10.0 * mm)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let (rings, seg) = (14usize, 28usize);
    let mut m = GenMesh::default();
    let p = |theta: f64, phi: f64| centre + DVec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()) * semi;
    let top = m.push(p(0.0, 0.0), share(centre.y + semi.y));
    let mut starts = Vec::new();
    for r in 1..rings {
        let theta = std::f64::consts::PI * r as f64 / rings as f64;
        let s = m.positions.len() as u32;
        for j in 0..seg {
            let q = p(theta, std::f64::consts::TAU * j as f64 / seg as f64);
            m.push(q, share(q.y));
        }
        starts.push(s);
    }
    let bottom = m.push(p(std::f64::consts::PI, 0.0), 1.0);
    let a = seg as u32;
    for j in 0..a {
        let jn = (j + 1) % a;
        m.polys.push(vec![top, starts[0] + jn, starts[0] + j]);
        for r in 0..starts.len() - 1 {
            let (s0, s1) = (starts[r], starts[r + 1]);
            m.polys.push(vec![s0 + j, s0 + jn, s1 + jn, s1 + j]);
        }
        let sl = *starts.last().expect("rings");
        m.polys.push(vec![bottom, sl + j, sl + jn]);
    }
    orient(&mut m, false);
    m
}

/// Outward area vector of a mesh (Σ of face normals × area, weighted by the position): positive
/// volume for outward faces, negative for inward ones. For the orientation tests.
pub fn signed_volume(m: &GenMesh) -> f64 {
    let mut v = 0.0;
    for poly in &m.polys {
        for k in 1..poly.len() - 1 {
            let (a, b, c) = (m.positions[poly[0] as usize], m.positions[poly[k] as usize], m.positions[poly[k + 1] as usize]);
            v += a.dot(b.cross(c)) / 6.0;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn helper_sphere(c: DVec3, r: f64) -> Vec<(u32, DVec3)> {
        let m = eyeball(c, r, EyeLayer::Sclera);
        m.positions.iter().enumerate().map(|(i, p)| (i as u32, *p)).collect()
    }

    #[test]
    fn affine_stencils_reproduce_positions_and_affine_motion() {
        let helper = helper_sphere(DVec3::new(0.03, 0.7, 0.12), 0.015);
        let a = DMat3::from_cols_array(&[1.1, 0.05, 0.0, -0.02, 0.95, 0.1, 0.0, 0.03, 1.02]);
        let t = DVec3::new(0.001, -0.002, 0.003);
        for p in [DVec3::new(0.03, 0.7, 0.135), DVec3::new(0.02, 0.69, 0.11), DVec3::new(0.0, 0.0, 0.0)] {
            let s = affine_stencil(&helper, p).expect("a round helper");
            let sum: f64 = s.iter().map(|x| x.1).sum();
            assert!((sum - 1.0).abs() < 1e-9, "weights sum to {sum}");
            let pos: DVec3 = s.iter().map(|&(v, w)| helper[v as usize].1 * w).sum();
            assert!(pos.distance(p) < 1e-9, "{pos} vs {p}");
            // an affine motion of the helper moves the point by the same motion
            let moved: DVec3 = s.iter().map(|&(v, w)| (a * helper[v as usize].1 + t - helper[v as usize].1) * w).sum();
            let want = a * p + t - p;
            assert!(moved.distance(want) < 1e-9, "{moved} vs {want}");
        }
        let flat: Vec<(u32, DVec3)> = (0..10).map(|i| (i, DVec3::new(i as f64, (i * i) as f64, 0.0))).collect();
        assert!(affine_stencil(&flat, DVec3::ZERO).is_none(), "a flat helper has no affine stencil");
    }

    #[test]
    fn eyeball_layers_close_into_a_sphere_facing_forward() {
        let c = DVec3::new(0.03, 0.72, 0.12);
        let r = 0.015;
        let layers: Vec<GenMesh> = [EyeLayer::Pupil, EyeLayer::Iris, EyeLayer::Sclera].into_iter().map(|l| eyeball(c, r, l)).collect();
        let pupil = &layers[0];
        let front = pupil.positions[pupil.front_pole.expect("a front pole") as usize];
        assert!(front.z > c.z + 0.9 * r && (front.x - c.x).abs() < 1e-12, "the pupil looks along +z: {front}");
        let back = layers[2].positions[layers[2].back_pole.expect("a back pole") as usize];
        assert!(((front + back) / 2.0).distance(c) < 0.1 * r, "the poles straddle the centre");
        let centre: DVec3 = layers[2].centre.as_ref().expect("a centre").iter().map(|&(v, w)| layers[2].positions[v as usize] * w).sum();
        assert!(centre.distance(c) < 1e-12, "the centre weights give the centre: {centre}");
        // every layer is outward (positive volume about the centre)
        for (l, m) in layers.iter().enumerate() {
            let shifted = GenMesh { positions: m.positions.iter().map(|p| *p - c).collect(), ..m.clone() };
            assert!(
                shifted.polys.iter().all(|p| {
                    (shifted.positions[p[1] as usize] - shifted.positions[p[0] as usize])
                        .cross(shifted.positions[p[2] as usize] - shifted.positions[p[0] as usize])
                        .dot(shifted.positions[p[0] as usize])
                        > 0.0
                }),
                "layer {l} has inward faces"
            );
        }
        let sclera = &layers[2];
        assert!(sclera.positions.iter().all(|p| (p.distance(c) - r).abs() < 1e-9), "the white lies on the sphere");
    }

    #[test]
    fn dental_arches_fit_their_helper_and_face_outwards() {
        let b = Bounds { min: DVec3::new(-0.031, 0.660, 0.097), max: DVec3::new(0.031, 0.683, 0.151) };
        let (up_edge, lo_edge) = biting_edges(b);
        let (teeth, gum) = dental_arch(b, up_edge, true, 0.0);
        assert_eq!(teeth.polys.len(), 16 * 10 * 5, "16 crowns");
        let tb = Bounds::of(&teeth.positions).expect("teeth");
        assert!(tb.min.x > b.min.x - 0.002 && tb.max.x < b.max.x + 0.002, "teeth within the helper's width: {tb:?}");
        assert!(tb.max.z < b.max.z + 0.001 && tb.min.z > b.min.z - 0.004, "teeth within its depth: {tb:?}");
        assert!((tb.min.y - up_edge).abs() < 1e-9, "the biting edge just below the helper's bottom");
        assert!(signed_volume(&teeth) > 0.0 && signed_volume(&gum) > 0.0, "outward faces");
        let (lower, _) = dental_arch(b, lo_edge, false, 1.0);
        let lb = Bounds::of(&lower.positions).expect("teeth");
        assert!((lb.max.y - lo_edge).abs() < 1e-9 && lo_edge - up_edge > 0.002 && lo_edge - up_edge < 0.003, "a 2–3 mm overbite");
        assert!(lower.jaw_share.iter().all(|&s| s == 1.0));
    }

    #[test]
    fn the_mouth_interior_faces_inwards_and_its_floor_follows_the_jaw() {
        let up = Bounds { min: DVec3::new(-0.031, 0.660, 0.097), max: DVec3::new(0.031, 0.683, 0.151) };
        let lo = Bounds { min: DVec3::new(-0.031, 0.642, 0.094), max: DVec3::new(0.031, 0.671, 0.147) };
        let tongue = Bounds { min: DVec3::new(-0.026, 0.629, 0.063), max: DVec3::new(0.026, 0.672, 0.139) };
        let m = mouth_interior(up, lo, tongue);
        assert!(signed_volume(&m) < 0.0, "inward faces");
        let b = Bounds::of(&m.positions).expect("vertices");
        for h in [up, lo, tongue] {
            assert!(b.min.cmple(h.min).all() && b.max.cmpge(DVec3::new(h.max.x, h.max.y, h.max.z - 0.004)).all(), "{b:?} holds {h:?}");
        }
        let top = m.positions.iter().zip(&m.jaw_share).filter(|(p, _)| p.y > 0.675).map(|(_, s)| *s).fold(0.0, f64::max);
        let bottom = m.positions.iter().zip(&m.jaw_share).filter(|(p, _)| p.y < 0.645).map(|(_, s)| *s).fold(1.0, f64::min);
        assert_eq!(top, 0.0, "the roof stays with the skull");
        assert_eq!(bottom, 1.0, "the floor moves with the jaw");
    }
}
