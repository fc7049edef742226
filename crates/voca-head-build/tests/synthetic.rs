//! The whole build on a small generated stand-in for the MakeHuman data, written to disk in the
//! wheel's layout: a quad sphere whose front pole sits inside a mouth (a bag behind a thin lip
//! ring), a nose bump, a neck blend in the rig weights, box and sphere helpers, a rig, weights,
//! all 52 face units and two identity modifiers.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use voca::head::{FaceParams, HeadModel, Joints, Pose};
use voca_head_build::config::{ARKIT_52, Config, Generate, IdentitySpec, joint};
use voca_head_build::{Built, Source, build};

/// Segments around each ring of the sphere.
const S: usize = 16;
/// Rings of the outer surface (after the pole, two bag rings, the lip ring and the outer lip).
const OUTER: usize = 24;
/// Rings between the poles.
const RINGS: usize = 4 + OUTER;
const JAW_PIVOT: [f64; 3] = [0.0, 0.1, -0.3];

/// Index of ring `r` (1..=RINGS), segment `s` of the sphere; 0 is the front pole.
fn vi(r: usize, s: usize) -> u32 {
    (1 + (r - 1) * S + s % S) as u32
}
const BACK_POLE: u32 = (1 + RINGS * S) as u32;

/// Angle from the front pole of an outer ring, degrees (bag and lip rings count as 0).
fn phi(r: usize) -> f64 {
    if r <= 4 { 0.0 } else { 20.0 + (r - 5) as f64 * 155.0 / (OUTER - 1) as f64 }
}

/// A polygon: its group and its corners as (vertex, texture coordinate).
type Face = (String, Vec<(u32, Option<u32>)>);

struct Mesh {
    v: Vec<[f64; 3]>,
    vt: Vec<[f64; 2]>,
    f: Vec<Face>,
}

impl Mesh {
    fn add_v(&mut self, p: [f64; 3]) -> u32 {
        self.v.push(p);
        (self.v.len() - 1) as u32
    }
    fn add_vt(&mut self, t: [f64; 2]) -> u32 {
        self.vt.push(t);
        (self.vt.len() - 1) as u32
    }
    /// A box of 8 vertices and 6 outward quads; returns its vertices.
    fn add_box(&mut self, group: &str, c: [f64; 3], h: [f64; 3]) -> Vec<u32> {
        let first = self.v.len() as u32;
        for k in 0..8 {
            let sx = if k & 1 == 0 { -1.0 } else { 1.0 };
            let sy = if k & 2 == 0 { -1.0 } else { 1.0 };
            let sz = if k & 4 == 0 { -1.0 } else { 1.0 };
            self.add_v([c[0] + sx * h[0], c[1] + sy * h[1], c[2] + sz * h[2]]);
        }
        let t = self.add_vt([0.5, 0.5]);
        for q in [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]] {
            self.f.push((group.into(), q.iter().map(|&k| (first + k, Some(t))).collect()));
        }
        (first..first + 8).collect()
    }
}

/// Everything written to the data folder, plus what the tests need to know about it.
struct Data {
    root: PathBuf,
    left_eye: Vec<u32>,
    teeth_lower: Vec<u32>,
    tongue: Vec<u32>,
}

impl Drop for Data {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

fn write(path: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

fn generate(dir: &Path) -> Data {
    let mut m = Mesh { v: Vec::new(), vt: Vec::new(), f: Vec::new() };
    // --- body: sphere with poles on the z axis
    m.add_v([0.0, 0.0, 0.2]);
    for r in 1..=RINGS {
        for s in 0..S {
            let th = 2.0 * PI * s as f64 / S as f64;
            let (c, sn) = (th.cos(), th.sin());
            let p = match r {
                1 => [0.2 * c, 0.2 * sn, 0.3],
                2 => [0.25 * c, 0.3 * sn, 0.55],
                3 => [0.25 * c, 0.02 * sn, 0.85],
                4 => [0.3 * c, 0.12 * sn, 0.97],
                _ => {
                    let f = phi(r).to_radians();
                    let (x, y) = (f.sin() * c, f.sin() * sn);
                    let nose = 0.5 * (-(x / 0.08).powi(2) - ((y - 0.7) / 0.08).powi(2)).exp();
                    [x, y, f.cos() + nose]
                }
            };
            m.add_v(p);
        }
    }
    assert_eq!(m.add_v([0.0, 0.0, -1.0]), BACK_POLE);
    // uv: u around, v along; the seam at s = 0 has u = 0 and u = 1
    let mut uv_index = BTreeMap::new();
    let mut uv = |m: &mut Mesh, r: usize, s: usize| -> u32 {
        let key = (r, s);
        *uv_index.entry(key).or_insert_with(|| m.add_vt([s as f64 / S as f64, 1.0 - r as f64 / (RINGS + 1) as f64]))
    };
    let pole_uv = m.add_vt([0.5, 1.0]);
    let back_uv = m.add_vt([0.5, 0.0]);
    for s in 0..S {
        let c = vec![(0, Some(pole_uv)), (vi(1, s + 1), Some(uv(&mut m, 1, s + 1))), (vi(1, s), Some(uv(&mut m, 1, s)))];
        m.f.push(("body".into(), c));
    }
    for r in 1..RINGS {
        for s in 0..S {
            let c = vec![
                (vi(r, s), Some(uv(&mut m, r, s))),
                (vi(r, s + 1), Some(uv(&mut m, r, s + 1))),
                (vi(r + 1, s + 1), Some(uv(&mut m, r + 1, s + 1))),
                (vi(r + 1, s), Some(uv(&mut m, r + 1, s))),
            ];
            m.f.push(("body".into(), c));
        }
    }
    for s in 0..S {
        let c = vec![
            (BACK_POLE, Some(back_uv)),
            (vi(RINGS, s), Some(uv(&mut m, RINGS, s))),
            (vi(RINGS, s + 1), Some(uv(&mut m, RINGS, s + 1))),
        ];
        m.f.push(("body".into(), c));
    }
    // --- helpers
    // left eye: a small sphere (poles on z), front pole = pupil
    let (ec, er) = ([0.35, 0.75, 0.55], 0.1);
    let first = m.v.len() as u32;
    m.add_v([ec[0], ec[1], ec[2] + er]);
    for r in 1..4 {
        for s in 0..8 {
            let (f, th) = (PI * r as f64 / 4.0, 2.0 * PI * s as f64 / 8.0);
            m.add_v([ec[0] + er * f.sin() * th.cos(), ec[1] + er * f.sin() * th.sin(), ec[2] + er * f.cos()]);
        }
    }
    m.add_v([ec[0], ec[1], ec[2] - er]);
    let t = m.add_vt([0.9, 0.9]);
    let e = |r: u32, s: u32| first + 1 + (r - 1) * 8 + s % 8;
    for s in 0..8 {
        m.f.push(("helper-l-eye".into(), vec![(first, Some(t)), (e(1, s), Some(t)), (e(1, s + 1), Some(t))]));
        m.f.push(("helper-l-eye".into(), vec![(first + 25, Some(t)), (e(3, s + 1), Some(t)), (e(3, s), Some(t))]));
        for r in 1..3 {
            m.f.push((
                "helper-l-eye".into(),
                vec![(e(r, s), Some(t)), (e(r + 1, s), Some(t)), (e(r + 1, s + 1), Some(t)), (e(r, s + 1), Some(t))],
            ));
        }
    }
    let left_eye: Vec<u32> = (first..first + 26).collect();
    // right eye: a box, its flat front face is the cap round the pupil
    m.add_box("helper-r-eye", [-0.35, 0.75, 0.55], [0.08, 0.08, 0.1]);
    let teeth_upper = m.add_box("helper-upper-teeth", [0.0, 0.08, 0.6], [0.2, 0.03, 0.05]);
    let teeth_lower = m.add_box("helper-lower-teeth", [0.0, -0.08, 0.6], [0.2, 0.03, 0.05]);
    let tongue = m.add_box("helper-tongue", [0.0, -0.12, 0.4], [0.12, 0.03, 0.15]);
    let mut lashes = Vec::new();
    for (k, g) in ["helper-l-eyelashes-1", "helper-l-eyelashes-2", "helper-r-eyelashes-1", "helper-r-eyelashes-2"].iter().enumerate() {
        let x = if k < 2 { 0.35 } else { -0.35 };
        let y = 0.86 + 0.01 * k as f64;
        let q: Vec<u32> =
            [[-0.05, 0.0], [0.05, 0.0], [0.05, 0.02], [-0.05, 0.02]].iter().map(|d| m.add_v([x + d[0], y + d[1], 0.66])).collect();
        lashes.extend(q.iter().copied());
        m.f.push((g.to_string(), q.iter().map(|&v| (v, Some(t))).collect()));
    }
    // joint cubes (triangles are enough)
    let cube = |m: &mut Mesh, name: &str, c: [f64; 3]| {
        let a = m.add_v([c[0] - 0.01, c[1], c[2]]);
        let b = m.add_v([c[0] + 0.01, c[1], c[2]]);
        let d = m.add_v([c[0], c[1] + 0.03, c[2]]);
        m.f.push((name.into(), vec![(a, None), (b, None), (d, None)]));
    };
    cube(&mut m, "joint-neck", [0.0, -0.9, -0.2]);
    cube(&mut m, "joint-head", [0.0, -0.3, -0.4]);
    cube(&mut m, "joint-mouth", [JAW_PIVOT[0], JAW_PIVOT[1] - 0.01, JAW_PIVOT[2]]);
    cube(&mut m, "joint-r-eye", [-0.35, 0.74, 0.55]);
    let n = m.v.len();

    let mut obj = String::from("# generated\n");
    for p in &m.v {
        writeln!(obj, "v {} {} {}", p[0], p[1], p[2]).unwrap();
    }
    for t in &m.vt {
        writeln!(obj, "vt {} {}", t[0], t[1]).unwrap();
    }
    let mut group = String::new();
    for (g, c) in &m.f {
        if *g != group {
            writeln!(obj, "g {g}").unwrap();
            group = g.clone();
        }
        let corners: Vec<String> = c
            .iter()
            .map(|(v, t)| match t {
                Some(t) => format!("{}/{}", v + 1, t + 1),
                None => format!("{}", v + 1),
            })
            .collect();
        writeln!(obj, "f {}", corners.join(" ")).unwrap();
    }
    write(&dir.join("anny/data/mpfb2/3dobjs/base.obj"), obj.as_bytes());

    // --- rig and weights
    let rig = format!(
        r#"{{
        "root": {{"parent": "", "head": {{"strategy": "VERTEX", "vertex_index": {BACK_POLE}}}}},
        "spine": {{"parent": "root", "head": {{"strategy": "VERTEX", "vertex_index": {BACK_POLE}}}}},
        "neck01": {{"parent": "spine", "head": {{"strategy": "CUBE", "cube_name": "joint-neck"}}}},
        "head": {{"parent": "neck01", "head": {{"strategy": "CUBE", "cube_name": "joint-head"}}}},
        "jaw": {{"parent": "head", "head": {{"strategy": "CUBE", "cube_name": "joint-mouth"}}}},
        "tongue01": {{"parent": "jaw", "head": {{"strategy": "VERTEX", "vertex_index": {}}}}},
        "lid.L": {{"parent": "head", "head": {{"strategy": "VERTEX", "vertex_index": 0}}}},
        "eye.L": {{"parent": "head", "head": {{"strategy": "MEAN", "vertex_indices": {:?}}}}},
        "eye.R": {{"parent": "head", "head": {{"strategy": "CUBE", "cube_name": "joint-r-eye"}}}}
    }}"#,
        tongue[0], left_eye
    );
    write(&dir.join("anny/data/mpfb2/rigs/standard/rig.default.json"), rig.as_bytes());
    let mut w: BTreeMap<&str, Vec<(u32, f64)>> = BTreeMap::new();
    let mut add = |b: &'static str, v: u32, x: f64| {
        if x > 0.0 {
            w.entry(b).or_default().push((v, x));
        }
    };
    for v in 0..=BACK_POLE {
        let r = if v == 0 {
            0
        } else if v == BACK_POLE {
            RINGS + 1
        } else {
            (v as usize - 1) / S + 1
        };
        let f = if r > RINGS { 180.0 } else { phi(r.max(1)) };
        let tree = ((130.0 - f) / 40.0).clamp(0.0, 1.0);
        let y = m.v[v as usize][1];
        let lid = if r == 9 && (v as usize - 1) % S == 2 { 0.1 } else { 0.0 };
        if f < 100.0 {
            add(if y < -1e-9 && f <= 80.0 { "jaw" } else { "head" }, v, tree - lid);
            add("eye.L", v, lid);
        } else {
            add("neck01", v, tree);
        }
        add("spine", v, 1.0 - tree);
    }
    for &v in &left_eye {
        add("eye.L", v, 0.8);
        add("lid.L", v, 0.2);
    }
    for &v in &teeth_upper {
        add("head", v, 0.5);
        add("neck01", v, 0.5);
    }
    for &v in &teeth_lower {
        add("jaw", v, 1.0);
    }
    for &v in &tongue {
        add("tongue01", v, 1.0);
    }
    // the right eye, the lashes and the joint cubes are left unweighted
    let body: Vec<String> = w
        .iter()
        .map(|(b, l)| format!("\"{b}\": [{}]", l.iter().map(|(v, x)| format!("[{v}, {x}]")).collect::<Vec<_>>().join(", ")))
        .collect();
    write(
        &dir.join("anny/data/mpfb2/rigs/standard/weights.default.json"),
        format!(r#"{{"name": "test", "weights": {{{}}}}}"#, body.join(", ")).as_bytes(),
    );

    // --- face units (decimetres)
    let jaw_rot = |p: [f64; 3]| {
        let (a, py, pz) = (0.3f64, p[1] - JAW_PIVOT[1], p[2] - JAW_PIVOT[2]);
        [0.0, py * a.cos() - pz * a.sin() + JAW_PIVOT[1] - p[1], py * a.sin() + pz * a.cos() + JAW_PIVOT[2] - p[2]]
    };
    for (k, name) in ARKIT_52.iter().enumerate() {
        let mut lines: Vec<(u32, [f64; 3])> = Vec::new();
        match *name {
            "jawOpen" => {
                for v in 1..vi(10, 0) {
                    let p = m.v[v as usize];
                    if p[1] < -1e-9 {
                        lines.push((v, jaw_rot(p)));
                    }
                }
            }
            "mouthClose" => {
                for s in 0..S {
                    let y = m.v[vi(3, s) as usize][1];
                    lines.push((vi(3, s), [0.0, -y, 0.0]));
                }
            }
            "mouthFunnel" => {
                lines.push((vi(4, 4), [0.0, 0.0, 0.02]));
                lines.push((teeth_upper[0], [0.0, 0.0, 0.001]));
            }
            "tongueOut" => lines.extend(tongue.iter().map(|&v| (v, [0.0, 0.0, 0.2]))),
            "eyeLookUpLeft" => lines.extend(left_eye.iter().map(|&v| (v, [0.0, 0.01, 0.0]))),
            _ => lines.push((vi(6, k), [0.001 * (k + 1) as f64, 0.0, 0.0])),
        }
        let text: String = lines.iter().map(|(v, d)| format!("{v} {} {} {}\n", d[0], d[1], d[2])).collect();
        write(&dir.join(format!("anny/data/faceunits01/targets/faceunits/{name}.target")), text.as_bytes());
    }

    // --- identity modifiers: a two-sided nose modifier and a one-sided, body-wide head shape
    let index = r#"{"nose": {"categories": [{"name": "nose-hump-decr-incr", "opposites": {"negative-unsided": "nose-hump-decr",
        "positive-unsided": "nose-hump-incr", "negative-left": "", "positive-left": ""}, "targets": ["nose-hump-decr", "nose-hump-incr"]}]},
        "head": {"categories": [{"name": "head-oval", "targets": ["head-oval"]}]}}"#;
    write(&dir.join("anny/data/mpfb2/targets/target.json"), index.as_bytes());
    let nose = vi(9, 4);
    write(&dir.join("anny/data/mpfb2/targets/nose/nose-hump-incr.target"), format!("{nose} 0 0 0.04\n").as_bytes());
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(format!("# decr\n{nose} 0 0.01 -0.02\n").as_bytes()).unwrap();
    write(&dir.join("anny/data/mpfb2/targets/nose/nose-hump-decr.target.gz"), &gz.finish().unwrap());
    let oval: String = (0..n).map(|v| format!("{v} 0 {} 0\n", 0.1 * m.v[v][1])).collect();
    write(&dir.join("anny/data/mpfb2/targets/head/head-oval.target"), oval.as_bytes());

    Data { root: dir.to_path_buf(), left_eye, teeth_lower, tongue }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("voca-head-build-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The base configuration with the two generated identity modifiers (the small data has no
/// texture masks: no skin texture; and no brow ridge or lids for the brow and lash cards, which
/// the real data's tests cover).
fn config(src: &Source) -> Config {
    let mut cfg = Config::base();
    cfg.texture_size = 0;
    cfg.parts.retain(|p| !matches!(p.generate, Some(Generate::Brows | Generate::Lashes)));
    for (group, cat) in [("nose", "nose-hump-decr-incr"), ("head", "head-oval")] {
        let t = src.category(group, cat).unwrap();
        let two = t.iter().any(|x| x.1 < 0.0);
        cfg.identity
            .push(IdentitySpec { name: cat.into(), terms: t.into_iter().map(|(p, s)| (p, if two { s * 0.5 } else { s })).collect() });
    }
    cfg
}

fn built(name: &str) -> (Data, Source, Built) {
    let data = generate(&temp_dir(name));
    let src = Source::load(&data.root).unwrap();
    let cfg = config(&src);
    let b = build(&src, &cfg).unwrap();
    (data, src, b)
}

fn row(v: &ndarray::Array2<f32>, i: usize) -> Vec3 {
    Vec3::new(v[[i, 0]], v[[i, 1]], v[[i, 2]])
}

#[test]
fn cut_follows_the_neck_ring_nearest_half_weight() {
    let (_d, _s, b) = built("cut");
    // rings 11..16 are in the neck blend; ring 18 (outer ring 13) has mean weight 0.56
    let mut ring = b.report.ring.clone();
    ring.sort_unstable();
    assert_eq!(ring, (0..S).map(|s| vi(18, s)).collect::<Vec<_>>());
    assert!((b.report.ring_weight - 0.56).abs() < 0.01, "{}", b.report.ring_weight);
    let skin = &b.report.parts[0];
    assert_eq!((skin.0.as_str(), skin.1, skin.2), ("skin", 1 + 18 * S, S + 2 * 17 * S));
    // skin vertices come first, in base-mesh order
    assert!(b.report.base_vertex[..skin.1].iter().enumerate().all(|(i, v)| *v == Some(i as u32)));
    // one boundary loop: the ring
    let h = &b.head;
    let skin_faces = &h.faces[..h.parts[0].face_count];
    let mut count = BTreeMap::new();
    for f in skin_faces {
        for k in 0..3 {
            let (a, c) = (h.seam_source_of(f[k]), h.seam_source_of(f[(k + 1) % 3]));
            *count.entry((a.min(c), a.max(c))).or_insert(0) += 1;
        }
    }
    let mut boundary: Vec<u32> = count.iter().filter(|(_, n)| **n == 1).flat_map(|((a, c), _)| [*a, *c]).collect();
    boundary.sort_unstable();
    boundary.dedup();
    assert_eq!(boundary, ring);
}

trait SeamSource {
    fn seam_source_of(&self, v: u32) -> u32;
}
impl SeamSource for HeadModel {
    fn seam_source_of(&self, v: u32) -> u32 {
        let o = self.original_vertex_count() as u32;
        if v < o { v } else { self.seam_source[(v - o) as usize] }
    }
}

#[test]
fn weights_fold_onto_the_five_joints() {
    let (d, _s, b) = built("weights");
    let h = &b.head;
    let w = |i: usize| -> [f32; 5] { std::array::from_fn(|k| h.weights[[i, k]]) };
    let close = |a: [f32; 5], e: [f32; 5]| a.iter().zip(e).all(|(x, y)| (x - y).abs() < 1e-5);
    // face: head bone → neck; lower face: jaw
    assert!(close(w(vi(6, 4) as usize), [0.0, 1.0, 0.0, 0.0, 0.0]));
    assert!(close(w(vi(6, 12) as usize), [0.0, 0.0, 1.0, 0.0, 0.0]));
    // the lid vertex's eye weight goes to the neck, not the eyeball
    assert!(close(w(vi(9, 2) as usize), [0.0, 1.0, 0.0, 0.0, 0.0]));
    // neck blend: neck01 and the body below go to global
    let blend = w(vi(18, 4) as usize);
    assert!(close(blend, [1.0, 0.0, 0.0, 0.0, 0.0]), "{blend:?}");
    let upper = w(vi(16, 4) as usize); // outer ring 11, φ ≈ 94°, head tree weight 0.9
    assert!((upper[1] - 0.897).abs() < 0.01 && (upper[0] - 0.103).abs() < 0.01, "{upper:?}");
    // parts: eyes, teeth rigid, tongue folded from its own bone (the lashes are left out)
    let part_rows = |name: &str| {
        let p = b.report.parts.iter().position(|p| p.0 == name).unwrap();
        let start: usize = b.report.parts[..p].iter().map(|p| p.1).sum();
        start..start + b.report.parts[p].1
    };
    for (part, j) in [
        ("eye_left", joint::EYE_L),
        ("eye_left_iris", joint::EYE_L),
        ("eye_left_pupil", joint::EYE_L),
        ("eye_right", joint::EYE_R),
        ("eye_right_pupil", joint::EYE_R),
        ("teeth_upper", joint::NECK),
        ("gums_upper", joint::NECK),
        ("teeth_lower", joint::JAW),
        ("gums_lower", joint::JAW),
        ("tongue", joint::JAW),
    ] {
        for i in part_rows(part) {
            assert!((w(i)[j] - 1.0).abs() < 1e-6, "{part} vertex {i}: {:?}", w(i));
        }
    }
    // the mouth interior: between the skull and the jaw, both ends present
    let mouth: Vec<[f32; 5]> = part_rows("mouth_interior").map(w).collect();
    assert!(mouth.iter().all(|r| r[0] == 0.0 && r[3] == 0.0 && r[4] == 0.0 && (r[1] + r[2] - 1.0).abs() < 1e-6));
    assert!(mouth.iter().any(|r| r[1] == 1.0) && mouth.iter().any(|r| r[2] == 1.0));
    for i in 0..h.vertex_count() {
        assert!((w(i).iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
    // generated eyeballs replace the helper's geometry: none of its vertices is in the head
    assert!(d.left_eye.iter().all(|v| !b.report.base_vertex.contains(&Some(*v))));
}

#[test]
fn landmarks_pupils_and_joints() {
    let (_d, _s, b) = built("landmarks");
    let h = &b.head;
    let lm = |n: &str| h.landmarks[n];
    assert_eq!(lm("nose_tip"), vi(9, 4));
    assert_eq!(lm("lip_upper_inner"), vi(3, 4));
    assert_eq!(lm("lip_lower_inner"), vi(3, 12));
    assert_eq!(lm("lip_upper_outer"), vi(4, 4));
    assert_eq!(lm("lip_lower_outer"), vi(4, 12));
    assert_eq!(lm("chin"), vi(9, 12));
    assert_eq!(lm("mouth_corner_left"), vi(3, 0));
    assert_eq!(lm("mouth_corner_right"), vi(3, 8));
    for l in voca::head::REQUIRED_LANDMARKS {
        h.landmark(l).unwrap();
    }
    // pupils: the front poles of the generated eyeballs, straight ahead of the helpers' centres
    let base = |i: u32| b.report.base_vertex[i as usize];
    let Joints::Regressor(r) = &h.joints else { panic!("expected a joint regressor") };
    let j = r.dot(&h.template);
    for (n, k, part) in [("eye_left", joint::EYE_L, "eye_left_pupil"), ("eye_right", joint::EYE_R, "eye_right_pupil")] {
        assert_eq!(base(lm(n)), None, "{n} is a generated vertex");
        let p = row(&h.template, lm(n) as usize) - row(&j, k);
        assert!(p.z > 0.001 && p.x.abs() < 1e-6 && p.y.abs() < 1e-6, "{n} is {p} from its eye's centre");
        let pi = h.parts.iter().position(|x| x.name == part).unwrap();
        let faces = &h.faces[h.parts[pi].first_face..h.parts[pi].first_face + h.parts[pi].face_count];
        assert!(faces.iter().flatten().any(|&v| v == lm(n)), "{n} is on its pupil");
    }
    // joints: the bone heads at rest
    for k in 0..5 {
        let bh = Vec3::from_array(b.report.bone_heads[k].map(|x| x as f32));
        assert!((row(&j, k) - bh).length() < 1e-5, "joint {k}: {} vs {bh}", row(&j, k));
    }
    assert!((row(&j, joint::JAW) - Vec3::new(0.0, 0.01, -0.03)).length() < 1e-5);
}

#[test]
fn texture_seams_are_duplicated_after_the_originals() {
    let (_d, _s, b) = built("seams");
    let h = &b.head;
    // the u = 0 / u = 1 seam runs through segment 0 of rings 1..=18
    assert_eq!(h.seam_source, (1..=18).map(|r| vi(r, 0)).collect::<Vec<_>>());
    let uv = h.uvs.as_ref().unwrap();
    let o = h.original_vertex_count();
    for (k, &s) in h.seam_source.iter().enumerate() {
        assert_eq!(h.template.row(o + k), h.template.row(s as usize));
        assert_eq!(h.weights.row(o + k), h.weights.row(s as usize));
        assert_eq!((uv[[s as usize, 0]], uv[[o + k, 0]]), (0.0, 1.0));
    }
    assert!(h.faces.iter().flatten().any(|&v| v as usize >= o));
}

#[test]
fn expressions_identity_and_the_jaw() {
    let (d, _s, b) = built("shapes");
    let h = &b.head;
    assert_eq!(h.expression.names, ARKIT_52);
    let e = |name: &str| h.expression.data.index_axis(ndarray::Axis(0), h.expression.index(name).unwrap()).to_owned();
    // jawOpen left the teeth and tongue still: the jaw's rotation is given to them
    let jo = e("jawOpen");
    assert!(b.report.jaw_transfers.contains(&("jawOpen".into(), "teeth_lower".into())));
    assert!(b.report.jaw_transfers.contains(&("jawOpen".into(), "tongue".into())));
    let start = h.vertex_count() - h.seam_source.len() - d.tongue.len() - 16 - d.teeth_lower.len();
    let pivot = Vec3::new(0.0, 0.01, -0.03);
    for i in start..start + d.teeth_lower.len() {
        let p = row(&h.template, i);
        let expected = Quat::from_rotation_x(0.3) * (p - pivot) + pivot - p;
        assert!((row(&jo, i) - expected).length() < 2e-5, "{} vs {expected}", row(&jo, i));
    }
    // mouthFunnel touched an upper tooth: dropped, the skull owns the upper teeth
    assert_eq!(b.report.dropped_owner.1, "mouthFunnel");
    let teeth_upper = b.report.parts[..3].iter().map(|p| p.1).sum::<usize>();
    assert!(e("mouthFunnel").row(teeth_upper).iter().all(|&x| x == 0.0));
    // lip gap: jawOpen opens, mouthClose closes
    let gap = |psi: &[(&str, f32)]| {
        let mut c = vec![0.0; h.expression.len()];
        for (n, x) in psi {
            c[h.expression.index(n).unwrap()] = *x;
        }
        h.lip_gap(&h.vertices(&FaceParams { expression: &c, ..Default::default() }).unwrap()).unwrap()
    };
    let rest = gap(&[]);
    assert!((rest - 0.004).abs() < 1e-5, "{rest}");
    assert!(gap(&[("jawOpen", 1.0)]) > rest + 0.005);
    assert!(gap(&[("mouthClose", 1.0)]) < 1e-4);
    // identity: the nose modifier is (incr − decr) / 2, in metres
    let s = h.shape.data.index_axis(ndarray::Axis(0), h.shape.index("nose-hump-decr-incr").unwrap()).to_owned();
    let nose = h.landmarks["nose_tip"] as usize;
    assert!((row(&s, nose) - Vec3::new(0.0, -0.0005, 0.003)).length() < 1e-5, "{}", row(&s, nose));
    // the body-wide head shape is anchored at the neck ring, and the joints follow it
    let oval = h.shape.data.index_axis(ndarray::Axis(0), h.shape.index("head-oval").unwrap()).to_owned();
    let ring_mean: f32 = b.report.ring.iter().map(|&v| oval[[v as usize, 1]]).sum::<f32>() / b.report.ring.len() as f32;
    assert!(ring_mean.abs() < 1e-5, "{ring_mean}");
    let Joints::Regressor(r) = &h.joints else { panic!() };
    let moved = r.dot(&(&h.template + &oval)) - r.dot(&h.template);
    let anchor = -ring_mean_raw(&b);
    let jaw_shift = 0.1 * 0.1 * 0.1 + anchor; // 10 % of the cube's height (0.1 dm), in metres
    assert!((moved[[joint::JAW, 1]] - jaw_shift as f32).abs() < 2e-5, "{} vs {jaw_shift}", moved[[joint::JAW, 1]]);
    // eyes move with their eyeballs
    assert!((moved[[joint::EYE_L, 1]] - oval[[h.landmarks["eye_left"] as usize, 1]]).abs() < 1e-4);
}

/// The mean raw (unanchored) head-oval displacement of the neck ring, metres.
fn ring_mean_raw(b: &Built) -> f64 {
    let h = &b.head;
    b.report.ring.iter().map(|&v| 0.1 * 0.1 * h.template[[v as usize, 1]] as f64 * 10.0).sum::<f64>() / b.report.ring.len() as f64
}

#[test]
fn posing_the_jaw_and_the_eyes() {
    let (_d, _s, b) = built("pose");
    let h = &b.head;
    let rest = h.vertices(&FaceParams::default()).unwrap();
    let open = h.vertices(&FaceParams { pose: Pose::jaw_open(0.3), ..Default::default() }).unwrap();
    assert!(h.lip_gap(&open).unwrap() > h.lip_gap(&rest).unwrap() + 0.005);
    let nose = h.landmarks["nose_tip"] as usize;
    assert!((row(&open, nose) - row(&rest, nose)).length() < 1e-6);
    let mut pose = Pose::default();
    pose.rotations[joint::EYE_L] = Quat::from_rotation_y(0.3);
    let look = h.vertices(&FaceParams { pose, ..Default::default() }).unwrap();
    // the left eye's white, iris and pupil follow the skin
    let eye_start = b.report.parts[0].1;
    let eye_len: usize = b.report.parts[1..4].iter().map(|p| p.1).sum();
    assert_eq!(b.report.parts[3].0, "eye_left_pupil");
    for i in 0..h.vertex_count() {
        let moved = (row(&look, i) - row(&rest, i)).length() > 1e-6;
        let in_eye = (eye_start..eye_start + eye_len).contains(&(h.seam_source_of(i as u32) as usize));
        assert!(!moved || in_eye, "vertex {i} moved with the eye");
    }
}

#[test]
fn output_is_deterministic_and_loads() {
    let (_d, src, b) = built("bytes");
    let a = b.head.to_bytes().unwrap();
    let cfg = config(&src);
    let again = build(&src, &cfg).unwrap().head.to_bytes().unwrap();
    assert!(a == again, "two builds differ");
    let back = HeadModel::from_bytes(&a, "synthetic").unwrap();
    assert_eq!(back.faces, b.head.faces);
    assert_eq!(back.landmarks, b.head.landmarks);
    assert_eq!(back.parts, b.head.parts);
}

#[test]
fn missing_data_is_a_clear_error() {
    let e = Source::load(Path::new("/nonexistent/anny")).err().unwrap().to_string();
    assert!(e.contains("anny"), "{e}");
}
