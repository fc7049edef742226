//! A small generated head in FLAME format, for tests and examples that must not depend on
//! shipped assets: an ellipsoid skull with a jaw, lips, two eyeballs, a few ARKit-named
//! expression shapes, three identity components and all required landmarks.

use std::collections::BTreeMap;

use glam::{Quat, Vec3};
use ndarray::{Array2, Array3};

use super::{Basis, HeadModel, JAW, Joints, NUM_JOINTS, Part};

/// Height of the mouth line, metres.
const MOUTH_Y: f32 = -0.05;
/// Rest joint positions: global, neck, jaw, eye_L, eye_R.
const JOINTS: [[f32; 3]; NUM_JOINTS] =
    [[0.0, -0.13, -0.01], [0.0, -0.09, -0.02], [0.0, -0.035, -0.005], [0.032, 0.025, 0.062], [-0.032, 0.025, 0.062]];
const RADII: [f32; 3] = [0.075, 0.11, 0.09];

/// Expression names of the toy head, all ARKit names.
pub const TOY_EXPRESSIONS: [&str; 6] = ["jawOpen", "mouthClose", "mouthFunnel", "mouthSmileLeft", "mouthSmileRight", "eyeBlinkLeft"];

/// The generated head with 24 rings and 32 segments (about 800 vertices).
pub fn toy_head() -> HeadModel {
    generate(24, 32)
}

fn is_jaw(p: Vec3) -> bool {
    p.y < MOUTH_Y + 0.001 && p.z > 0.0 && p.y > -0.105
}

/// Generates the head with the given sphere resolution (rings ≥ 8, segments ≥ 8).
pub fn generate(rings: usize, segments: usize) -> HeadModel {
    let rings = rings.max(8);
    let segments = segments.max(8);
    let mut verts: Vec<Vec3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    // skull: rings from top (0) to bottom (rings), seam-free (segment indices wrap)
    for r in 0..=rings {
        let lat = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let lon = std::f32::consts::TAU * s as f32 / segments as f32;
            // lon 0 faces +z
            verts.push(Vec3::new(RADII[0] * lat.sin() * lon.sin(), RADII[1] * lat.cos(), RADII[2] * lat.sin() * lon.cos()));
        }
    }
    let idx = |r: usize, s: usize| (r * segments + s % segments) as u32;
    for r in 0..rings {
        for s in 0..segments {
            let (a, b, c, d) = (idx(r, s), idx(r, s + 1), idx(r + 1, s), idx(r + 1, s + 1));
            if r != 0 {
                faces.push([a, c, b]);
            }
            if r != rings - 1 {
                faces.push([b, c, d]);
            }
        }
    }
    let skin_faces = faces.len();
    let skin_verts = verts.len();
    // eyeballs: octahedra at the eye joints
    let mut eye_parts = Vec::new();
    for (k, name) in [(3usize, "eye_left"), (4, "eye_right")] {
        let c = Vec3::from(JOINTS[k]);
        let base = verts.len() as u32;
        let r = 0.012;
        for d in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
            verts.push(c + d * r);
        }
        let first = faces.len();
        for (i, j, l) in [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)] {
            faces.push([base + i, base + j, base + l]);
        }
        eye_parts.push(Part { name: name.into(), first_face: first, face_count: 8 });
    }
    let n = verts.len();
    let joints: [Vec3; NUM_JOINTS] = JOINTS.map(Vec3::from);

    // skinning: eyes to their joints, the lower face to the jaw, the neck base to global
    let mut weights = Array2::<f32>::zeros((n, NUM_JOINTS));
    for (i, p) in verts.iter().enumerate() {
        let k = if i >= skin_verts {
            if i < skin_verts + 6 { 3 } else { 4 }
        } else if is_jaw(*p) {
            JAW
        } else if p.y < -0.1 {
            0
        } else {
            1
        };
        weights[[i, k]] = 1.0;
    }

    // landmarks, picked from the skull vertices
    let nearest = |target: Vec3, filter: &dyn Fn(Vec3) -> bool| -> u32 {
        (0..skin_verts)
            .filter(|&i| filter(verts[i]))
            .min_by(|&a, &b| (verts[a] - target).length().total_cmp(&(verts[b] - target).length()))
            .expect("landmark candidates exist") as u32
    };
    let front = |y: f32| Vec3::new(0.0, y, RADII[2]);
    let mut landmarks = BTreeMap::new();
    landmarks.insert("lip_upper_inner".into(), nearest(front(MOUTH_Y + 0.005), &|p| !is_jaw(p)));
    landmarks.insert("lip_lower_inner".into(), nearest(front(MOUTH_Y - 0.005), &|p| is_jaw(p)));
    landmarks.insert("mouth_corner_left".into(), nearest(Vec3::new(0.025, MOUTH_Y, 0.08), &|p| !is_jaw(p) && p.x > 0.0));
    landmarks.insert("mouth_corner_right".into(), nearest(Vec3::new(-0.025, MOUTH_Y, 0.08), &|p| !is_jaw(p) && p.x < 0.0));
    landmarks.insert("chin".into(), nearest(front(-0.09), &|p| is_jaw(p)));
    landmarks.insert("nose_tip".into(), nearest(front(-0.005), &|p| !is_jaw(p)));
    landmarks.insert("eye_left".into(), skin_verts as u32 + 4);
    landmarks.insert("eye_right".into(), skin_verts as u32 + 10);

    let template = Array2::from_shape_fn((n, 3), |(i, c)| verts[i][c]);
    let upper = landmarks["lip_upper_inner"] as usize;
    let lower = landmarks["lip_lower_inner"] as usize;
    let closing = (verts[lower] - verts[upper]) / 2.0;
    let lip_ring = |p: Vec3, y: f32| p.z > 0.04 && (p.y - y).abs() < 0.004 && p.x.abs() < 0.035;

    // expression shapes as displacement fields
    let jaw_rot = Quat::from_rotation_x(0.35);
    let field = |f: &dyn Fn(usize, Vec3) -> Vec3| -> Vec<Vec3> {
        (0..n).map(|i| if i < skin_verts { f(i, verts[i]) } else { Vec3::ZERO }).collect()
    };
    let shapes: Vec<Vec<Vec3>> = vec![
        // jawOpen: the jaw region rotates about the jaw joint
        field(&|_, p| if is_jaw(p) { jaw_rot * (p - joints[JAW]) + joints[JAW] - p } else { Vec3::ZERO }),
        // mouthClose: lips meet at the mouth line
        field(&|_, p| {
            if lip_ring(p, verts[upper].y) {
                closing
            } else if lip_ring(p, verts[lower].y) {
                -closing
            } else {
                Vec3::ZERO
            }
        }),
        // mouthFunnel: lips forward and towards the middle
        field(&|_, p| if (p.y - MOUTH_Y).abs() < 0.012 && p.z > 0.04 { Vec3::new(-0.2 * p.x, 0.0, 0.01) } else { Vec3::ZERO }),
        // mouthSmileLeft / Right: corners up and out
        field(&|_, p| if (p.y - MOUTH_Y).abs() < 0.012 && p.x > 0.01 && p.z > 0.04 { Vec3::new(0.006, 0.006, -0.002) } else { Vec3::ZERO }),
        field(&|_, p| {
            if (p.y - MOUTH_Y).abs() < 0.012 && p.x < -0.01 && p.z > 0.04 { Vec3::new(-0.006, 0.006, -0.002) } else { Vec3::ZERO }
        }),
        // eyeBlinkLeft: skin around the left eye down
        field(&|_, p| if (p - joints[3]).length() < 0.02 && p.y > joints[3].y { Vec3::new(0.0, -0.008, 0.0) } else { Vec3::ZERO }),
    ];
    let to_basis = |names: Vec<String>, fields: Vec<Vec<Vec3>>| Basis {
        data: Array3::from_shape_fn((fields.len(), n, 3), |(k, i, c)| fields[k][i][c]),
        names,
    };
    let expression = to_basis(TOY_EXPRESSIONS.iter().map(|s| s.to_string()).collect(), shapes);
    // identity: width, height, chin forward
    let all = |f: &dyn Fn(Vec3) -> Vec3| -> Vec<Vec3> { verts.iter().map(|&p| f(p)).collect() };
    let shape = to_basis(
        vec!["head_width".into(), "head_height".into(), "chin_forward".into()],
        vec![
            all(&|p| Vec3::new(0.1 * p.x, 0.0, 0.0)),
            all(&|p| Vec3::new(0.0, 0.1 * p.y, 0.0)),
            all(&|p| if is_jaw(p) { Vec3::new(0.0, 0.0, 0.01) } else { Vec3::ZERO }),
        ],
    );
    let uvs = Array2::from_shape_fn((n, 2), |(i, c)| {
        let p = verts[i];
        if c == 0 { 0.5 + p.x.atan2(p.z) / std::f32::consts::TAU } else { 0.5 - p.y / (2.0 * RADII[1]) }
    });
    let mut parts = vec![Part { name: "skin".into(), first_face: 0, face_count: skin_faces }];
    parts.extend(eye_parts);
    HeadModel {
        name: "toy".into(),
        template,
        faces,
        uvs: Some(uvs),
        shape,
        expression,
        pose_correctives: None,
        joints: Joints::Fixed(Array2::from_shape_fn((NUM_JOINTS, 3), |(k, c)| JOINTS[k][c])),
        weights,
        landmarks,
        parts,
        materials: Vec::new(),
        textures: Default::default(),
        seam_source: Vec::new(),
        source: "generated by voca::head::synthetic".into(),
        license: "CC0-1.0".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::head::{FaceParams, REQUIRED_LANDMARKS};

    #[test]
    fn toy_head_is_valid_and_has_all_landmarks() {
        let h = toy_head();
        h.validate().unwrap();
        for l in REQUIRED_LANDMARKS {
            h.landmark(l).unwrap();
        }
        assert!(h.lip_gap(&h.template).unwrap() > 0.002);
        let w = h.mouth_width(&h.template).unwrap();
        assert!(w > 0.03 && w < 0.07, "mouth width {w}");
    }

    #[test]
    fn mouth_close_closes_and_jaw_open_opens() {
        let h = toy_head();
        let mut psi = vec![0.0; h.expression.len()];
        psi[h.expression.index("mouthClose").unwrap()] = 1.0;
        let closed = h.vertices(&FaceParams { expression: &psi, ..Default::default() }).unwrap();
        assert!(h.lip_gap(&closed).unwrap() < 1e-4);
        let mut psi = vec![0.0; h.expression.len()];
        psi[h.expression.index("jawOpen").unwrap()] = 1.0;
        let open = h.vertices(&FaceParams { expression: &psi, ..Default::default() }).unwrap();
        assert!(h.lip_gap(&open).unwrap() > 3.0 * h.lip_gap(&h.template).unwrap());
    }
}
