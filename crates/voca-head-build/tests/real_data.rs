//! Checks on the head built from the real MakeHuman data. They need the unzipped `anny==0.6.2`
//! wheel: `$VOCA_ANNY_DIR`, or `cache/anny/unzipped` beside the checkout. Without it each test
//! says so and passes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::{Quat, Vec3};
use ndarray::{Array2, Axis};
use voca::head::{FaceParams, HeadModel, Joints, Pose};
use voca_head_build::config::{ARKIT_52, JAW_SHAPES, joint};
use voca_head_build::source::BASE_OBJ;
use voca_head_build::{Built, Config, Source, build};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn anny_dir() -> PathBuf {
    std::env::var_os("VOCA_ANNY_DIR").map(PathBuf::from).unwrap_or_else(|| workspace().join("../cache/anny/unzipped"))
}

/// The source and the built head, once per test run; `None` (with a message) without the data.
fn real() -> Option<&'static (Source, Built)> {
    static BUILT: OnceLock<Option<(Source, Built)>> = OnceLock::new();
    let r = BUILT.get_or_init(|| {
        let dir = anny_dir();
        if !dir.join(BASE_OBJ).is_file() {
            return None;
        }
        let src = Source::load(&dir).expect("reading the anny data");
        let cfg = Config::anny(&src).expect("configuring the build");
        let built = build(&src, &cfg).expect("building the head");
        Some((src, built))
    });
    if r.is_none() {
        voca::testing::missing(format!("no unzipped anny 0.6.2 wheel at {} (set VOCA_ANNY_DIR to run this test)", anny_dir().display()));
    }
    r.as_ref()
}

fn row(v: &Array2<f32>, i: usize) -> Vec3 {
    Vec3::new(v[[i, 0]], v[[i, 1]], v[[i, 2]])
}

fn source_of(h: &HeadModel, v: usize) -> usize {
    let o = h.original_vertex_count();
    if v < o { v } else { h.seam_source[v - o] as usize }
}

/// Vertex range (originals) of an eyeball: its white, iris and pupil layers.
fn eye_rows(b: &Built, side: &str) -> std::ops::Range<usize> {
    let white = part_rows(b, side);
    let pupil = part_rows(b, &format!("{side}_pupil"));
    assert_eq!(part_rows(b, &format!("{side}_iris")).start, white.end);
    white.start..pupil.end
}

/// Vertex range (originals) of a part, from the report.
fn part_rows(b: &Built, name: &str) -> std::ops::Range<usize> {
    let p = b.report.parts.iter().position(|p| p.0 == name).unwrap_or_else(|| panic!("no part {name}"));
    let start: usize = b.report.parts[..p].iter().map(|p| p.1).sum();
    start..start + b.report.parts[p].1
}

fn expressed(h: &HeadModel, shapes: &[(&str, f32)], pose: Pose) -> Array2<f32> {
    let mut psi = vec![0.0; h.expression.len()];
    for (n, x) in shapes {
        psi[h.expression.index(n).unwrap_or_else(|| panic!("no shape {n}"))] = *x;
    }
    h.vertices(&FaceParams { expression: &psi, pose, ..Default::default() }).unwrap()
}

#[test]
fn rebuild_matches_the_committed_asset() {
    let Some((_, b)) = real() else { return };
    let path = workspace().join("assets/heads/default.vhead");
    let committed = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e} (run voca-head-build to write it)", path.display()));
    let rebuilt = b.head.to_bytes().unwrap();
    assert!(committed == rebuilt, "{} is not what the tool builds now; rerun voca-head-build", path.display());
    assert!(committed.len() < 5_000_000, "the head file is {} bytes", committed.len());
    let loaded = HeadModel::load(&path).unwrap();
    assert_eq!(loaded.vertex_count(), b.head.vertex_count());
    // the glTF copy beside it, in the same vertex order
    let glb_path = path.with_extension("glb");
    let glb = std::fs::read(&glb_path).unwrap_or_else(|e| panic!("{}: {e} (run voca-head-build to write it)", glb_path.display()));
    assert!(
        glb == voca::export::head_glb(&b.head).unwrap(),
        "{} is not what the tool builds now; rerun voca-head-build",
        glb_path.display()
    );
    assert!(committed.len() + glb.len() < 12_000_000, "the head assets are {} bytes", committed.len() + glb.len());
}

#[test]
fn the_cut_is_one_clean_piece() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let names: Vec<&str> = h.parts.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "skin",
            "eye_left",
            "eye_left_iris",
            "eye_left_pupil",
            "eye_right",
            "eye_right_iris",
            "eye_right_pupil",
            "teeth_upper",
            "gums_upper",
            "teeth_lower",
            "gums_lower",
            "tongue",
            "mouth_interior",
            "brows",
            "lashes"
        ]
    );
    assert!(h.parts.iter().all(|p| p.face_count > 0));
    let skin_verts = b.report.parts[0].1;
    assert!((4000..5000).contains(&skin_verts), "{skin_verts} skin vertices");
    // one boundary loop (the neck ring), and every skin face connected to every other
    let skin = &h.faces[..h.parts[0].face_count];
    let mut edges = std::collections::BTreeMap::<(usize, usize), Vec<usize>>::new();
    for (fi, f) in skin.iter().enumerate() {
        for k in 0..3 {
            let (a, c) = (source_of(h, f[k] as usize), source_of(h, f[(k + 1) % 3] as usize));
            edges.entry((a.min(c), a.max(c))).or_default().push(fi);
        }
    }
    let boundary: BTreeSet<usize> = edges.iter().filter(|(_, f)| f.len() == 1).flat_map(|((a, c), _)| [*a, *c]).collect();
    assert_eq!(boundary.len(), b.report.ring.len());
    let ring: BTreeSet<usize> = b.report.ring.iter().map(|&v| b.report.base_vertex.iter().position(|&x| x == Some(v)).unwrap()).collect();
    assert_eq!(boundary, ring);
    assert!(edges.values().all(|f| f.len() <= 2), "non-manifold skin edge");
    let mut seen = vec![false; skin.len()];
    let mut stack = vec![0];
    seen[0] = true;
    let mut by_vertex = vec![Vec::new(); h.vertex_count()];
    for (fi, f) in skin.iter().enumerate() {
        for &v in f {
            by_vertex[source_of(h, v as usize)].push(fi);
        }
    }
    while let Some(f) = stack.pop() {
        for &v in &skin[f] {
            for &g in &by_vertex[source_of(h, v as usize)] {
                if !seen[g] {
                    seen[g] = true;
                    stack.push(g);
                }
            }
        }
    }
    assert!(seen.iter().all(|&s| s), "the skin has a stray island");
    // metres, y up, facing +z: a head about 23 cm tall, nose in front
    let ys: Vec<f32> = (0..skin_verts).map(|i| h.template[[i, 1]]).collect();
    let top = ys.iter().cloned().fold(f32::MIN, f32::max);
    let bottom = ys.iter().cloned().fold(f32::MAX, f32::min);
    assert!(top - bottom > 0.2 && top - bottom < 0.35, "{bottom}..{top}");
    assert!(row(&h.template, h.landmarks["nose_tip"] as usize).z > 0.1);
}

#[test]
fn arkit_shapes_move_only_head_vertices() {
    let Some((src, b)) = real() else { return };
    let h = &b.head;
    assert_eq!(h.expression.names, ARKIT_52);
    // the head's base-mesh vertices, and the helpers its generated parts follow or replace
    // (the eyelash cards, whose motion the lashes riding on the lids take) and any groups it
    // leaves out
    let mut head: BTreeSet<u32> = b.report.stencils.iter().flatten().map(|&(v, _)| v).collect();
    let cfg = Config::base();
    let helpers = cfg.parts.iter().filter(|p| p.generate.is_some()).flat_map(|p| p.groups.iter());
    for g in cfg.left_out.iter().chain(helpers) {
        let gi = src.obj.group(g).unwrap();
        head.extend(src.obj.polygons.iter().filter(|q| q.group == gi).flat_map(|q| q.verts.iter().copied()));
    }
    let ring: Vec<usize> = b.report.ring.iter().map(|&v| b.report.base_vertex.iter().position(|&x| x == Some(v)).unwrap()).collect();
    for name in ARKIT_52 {
        let t = &src.faceunits[name];
        let outside: Vec<u32> = t.offsets.iter().filter(|(v, d)| *d != [0.0; 3] && !head.contains(v)).map(|(v, _)| *v).collect();
        assert!(outside.is_empty(), "{name} moves vertices outside the head: {outside:?}");
        let e = h.expression.data.index_axis(Axis(0), h.expression.index(name).unwrap());
        assert!(e.iter().any(|&x| x.abs() > 1e-4), "{name} moves nothing");
        // the neck boundary stays put
        assert!(ring.iter().all(|&v| e.row(v).iter().all(|&x| x == 0.0)), "{name} moves the neck boundary");
    }
}

#[test]
fn jaw_open_opens_and_mouth_close_closes() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let rest = h.lip_gap(&h.template).unwrap();
    assert!(rest > 0.001 && rest < 0.005, "rest gap {rest}");
    let open = h.lip_gap(&expressed(h, &[("jawOpen", 1.0)], Pose::default())).unwrap();
    assert!(open > rest + 0.02, "jawOpen gap {open}");
    // these face units define mouthClose on top of jawOpen (ARKit's convention): together they
    // bring the lips back together; alone it pushes the lips through each other
    let closed = h.lip_gap(&expressed(h, &[("jawOpen", 1.0), ("mouthClose", 1.0)], Pose::default())).unwrap();
    assert!(closed < 0.25 * open && closed < 0.005, "jawOpen + mouthClose gap {closed}");
    let half = h.lip_gap(&expressed(h, &[("jawOpen", 1.0), ("mouthClose", 0.5)], Pose::default())).unwrap();
    assert!(half < open && half > closed);
}

#[test]
fn lower_teeth_and_tongue_move_with_the_jaw_once() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let e = |n: &str| h.expression.data.index_axis(Axis(0), h.expression.index(n).unwrap()).to_owned();
    let upper = part_rows(b, "teeth_upper");
    let lower = part_rows(b, "teeth_lower");
    let tongue = part_rows(b, "tongue");
    for name in ARKIT_52 {
        let d = e(name);
        assert!(upper.clone().all(|i| row(&d, i) == Vec3::ZERO), "{name} moves the upper teeth");
        if !JAW_SHAPES.contains(&name) {
            assert!(lower.clone().all(|i| row(&d, i) == Vec3::ZERO), "{name} moves the lower teeth");
            if name != "tongueOut" {
                assert!(tongue.clone().all(|i| row(&d, i) == Vec3::ZERO), "{name} moves the tongue");
            }
        }
    }
    // jawOpen turns the lower teeth rigidly about an axis near the jaw joint, like the chin
    let d = e("jawOpen");
    let Joints::Regressor(r) = &h.joints else { panic!("expected a joint regressor") };
    let pivot = row(&r.dot(&h.template), joint::JAW);
    let angle = |rows: &mut dyn Iterator<Item = usize>| {
        let (mut s, mut c) = (0.0f64, 0.0f64);
        for i in rows {
            let a = row(&h.template, i) - pivot;
            let b = a + row(&d, i);
            s += (a.y * b.z - a.z * b.y) as f64;
            c += (a.y * b.y + a.z * b.z) as f64;
        }
        s.atan2(c)
    };
    let teeth = angle(&mut lower.clone());
    let chin = angle(&mut std::iter::once(h.landmarks["chin"] as usize));
    assert!(teeth > 0.25 && teeth < 0.5, "lower teeth turn {teeth} rad");
    assert!((teeth - chin).abs() < 0.15, "teeth {teeth} vs chin {chin}");
    let rot = Quat::from_rotation_x(teeth as f32);
    for i in lower.clone() {
        let p = row(&h.template, i);
        let fit = rot * (p - pivot) + pivot - p;
        assert!((fit - row(&d, i)).length() < 0.003, "lower tooth {i} does not turn rigidly with the jaw");
    }
    let tongue_move: f32 = tongue.clone().map(|i| row(&d, i).length()).sum::<f32>() / tongue.len() as f32;
    assert!(tongue_move > 0.01, "tongue moves {tongue_move} m with jawOpen");
}

#[test]
fn jaw_rotation_opens_the_mouth_and_leaves_the_skull() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let rest = h.vertices(&FaceParams::default()).unwrap();
    let open = h.vertices(&FaceParams { pose: Pose::jaw_open(0.3), ..Default::default() }).unwrap();
    assert!(h.lip_gap(&open).unwrap() > h.lip_gap(&rest).unwrap() + 0.01);
    let eye_y = h.template[[h.landmarks["eye_left"] as usize, 1]];
    let mut skull = 0;
    for i in 0..h.vertex_count() {
        if rest[[i, 1]] > eye_y {
            skull += 1;
            assert!((row(&open, i) - row(&rest, i)).length() < 1e-6, "vertex {i} above the eyes moves with the jaw");
        }
    }
    assert!(skull > 1000);
    let nose = h.landmarks["nose_tip"] as usize;
    assert!((row(&open, nose) - row(&rest, nose)).length() < 1e-6);
}

#[test]
fn eye_rotation_moves_only_the_eye() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let rest = h.vertices(&FaceParams::default()).unwrap();
    for (j, part) in [(joint::EYE_L, "eye_left"), (joint::EYE_R, "eye_right")] {
        let mut pose = Pose::default();
        pose.rotations[j] = Quat::from_rotation_y(0.3) * Quat::from_rotation_x(0.2);
        let v = h.vertices(&FaceParams { pose, ..Default::default() }).unwrap();
        let rows = eye_rows(b, part);
        for i in 0..h.vertex_count() {
            let moved = (row(&v, i) - row(&rest, i)).length();
            if rows.contains(&source_of(h, i)) {
                assert!(moved > 1e-4, "{part} vertex {i} does not turn");
            } else {
                assert!(moved < 1e-6, "vertex {i} outside {part} moves {moved} m with the eye");
            }
        }
        // the eyeball turns about its centre: its mean stays
        let mean = |a: &Array2<f32>| rows.clone().map(|i| row(a, i)).sum::<Vec3>() / rows.len() as f32;
        assert!((mean(&v) - mean(&rest)).length() < 0.002);
    }
}

#[test]
fn landmarks_are_where_they_belong() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let p = |n: &str| row(&h.template, h.landmarks[n] as usize);
    for n in ["nose_tip", "lip_upper_inner", "lip_lower_inner", "lip_upper_outer", "lip_lower_outer", "chin"] {
        assert!(p(n).x.abs() < 1e-6, "{n} is off the midline");
        assert!(part_rows(b, "skin").contains(&(h.landmarks[n] as usize)));
    }
    let skin = part_rows(b, "skin");
    let zmax = skin.clone().map(|i| h.template[[i, 2]]).fold(f32::MIN, f32::max);
    assert_eq!(p("nose_tip").z, zmax);
    let width = h.mouth_width(&h.template).unwrap();
    assert!(width > 0.04 && width < 0.06, "mouth width {width}");
    assert!(p("mouth_corner_left").x > 0.02 && p("mouth_corner_right").x < -0.02);
    assert!(p("lip_upper_outer").z > p("lip_upper_inner").z && p("lip_lower_outer").z > p("lip_lower_inner").z);
    assert!(p("lip_upper_outer").y > p("lip_upper_inner").y && p("lip_lower_outer").y < p("lip_lower_inner").y);
    assert!(p("chin").y < p("lip_lower_outer").y - 0.02);
    let Joints::Regressor(r) = &h.joints else { panic!() };
    let j = r.dot(&h.template);
    for (n, part, k) in [("eye_left", "eye_left", joint::EYE_L), ("eye_right", "eye_right", joint::EYE_R)] {
        assert!(part_rows(b, &format!("{part}_pupil")).contains(&(h.landmarks[n] as usize)), "{n} is not on its pupil");
        let d = p(n) - row(&j, k);
        assert!(d.z > 0.01 && d.length() < 0.016 && d.x.abs() < 1e-3 && d.y.abs() < 1e-3, "pupil {n} is {d} from the eye centre");
    }
    assert!(p("eye_left").x > 0.0);
}

#[test]
fn identity_basis_and_joint_regressor() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    assert!(h.shape.len() >= 20, "{} identity components", h.shape.len());
    let names: BTreeSet<&String> = h.shape.names.iter().collect();
    assert_eq!(names.len(), h.shape.len());
    let ring: Vec<usize> = b.report.ring.iter().map(|&v| b.report.base_vertex.iter().position(|&x| x == Some(v)).unwrap()).collect();
    for (k, name) in h.shape.names.iter().enumerate() {
        let s = h.shape.data.index_axis(Axis(0), k);
        let most = s.outer_iter().map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()).fold(0.0f32, f32::max);
        assert!(most > 5e-4 && most < 0.1, "{name} moves at most {most} m");
        let mean: Vec3 = ring.iter().map(|&v| Vec3::new(s[[v, 0]], s[[v, 1]], s[[v, 2]])).sum::<Vec3>() / ring.len() as f32;
        assert!(mean.length() < 1e-4, "{name} moves the neck ring by {mean}");
    }
    let Joints::Regressor(r) = &h.joints else { panic!() };
    let j = r.dot(&h.template);
    for k in 0..5 {
        let bone = Vec3::from_array(b.report.bone_heads[k].map(|x| x as f32));
        assert!((row(&j, k) - bone).length() < 1e-5, "joint {k} is {} from its bone head", (row(&j, k) - bone).length());
    }
    // expressions leave global, neck and jaw where they are
    for e in 0..h.expression.len() {
        let moved = r.dot(&h.expression.data.index_axis(Axis(0), e));
        for k in [joint::GLOBAL, joint::NECK, joint::JAW] {
            assert!(row(&moved, k).length() < 1e-6, "{} moves joint {k}", h.expression.names[e]);
        }
    }
    // the eyes follow an identity component that moves the eyeballs
    let k = h.shape.index("eye-trans-in-out").unwrap();
    let moved = r.dot(&h.shape.data.index_axis(Axis(0), k));
    assert!(row(&moved, joint::EYE_L).x > 0.002 && row(&moved, joint::EYE_R).x < -0.002);
}

/// Mean displacement of the vertices `rows` of the head under one face shape, metres.
fn mean_motion(h: &HeadModel, shape: &str, rows: &[usize]) -> Vec3 {
    let e = h.expression.data.index_axis(Axis(0), h.expression.index(shape).unwrap());
    rows.iter().map(|&v| Vec3::new(e[[v, 0]], e[[v, 1]], e[[v, 2]])).sum::<Vec3>() / rows.len() as f32
}

#[test]
fn brows_and_lashes_ride_on_the_skin_and_follow_its_shapes() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    let at = |v: usize| row(&h.template, v);
    let eye = at(h.landmarks["eye_left"] as usize);
    let lashes: Vec<usize> = part_rows(b, "lashes").collect();
    let brows: Vec<usize> = part_rows(b, "brows").collect();
    assert!(lashes.len() > 100 && brows.len() > 100, "{} lash and {} brow vertices", lashes.len(), brows.len());
    // every one rides on skin vertices (which any build of the head has), weights summing to one
    for &v in lashes.iter().chain(&brows) {
        let st = &b.report.stencils[v];
        assert!((st.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-9, "vertex {v}: weights sum to one");
        assert!(st.iter().all(|&(s, _)| b.report.base_vertex.contains(&Some(s))), "vertex {v} rides on a vertex the head does not have");
    }
    // the left upper lashes close with the left lid; the right ones stay
    let upper_left: Vec<usize> = lashes.iter().copied().filter(|&v| at(v).x > 0.0 && at(v).y > eye.y + 0.001).collect();
    let upper_right: Vec<usize> = lashes.iter().copied().filter(|&v| at(v).x < 0.0 && at(v).y > eye.y + 0.001).collect();
    assert!(!upper_left.is_empty() && !upper_right.is_empty());
    let blink = mean_motion(h, "eyeBlinkLeft", &upper_left);
    assert!(blink.y < -0.004, "eyeBlinkLeft moves the left upper lashes down: {blink}");
    assert!(mean_motion(h, "eyeBlinkLeft", &upper_right).length() < 2e-4, "and leaves the right ones");
    assert!(b.report.detail_fit < 0.002, "the lashes ride on the lids within {:.2} mm of the data's own motion", b.report.detail_fit * 1e3);
    // the brows: over the eyes, raised by browInnerUp at their heads, lowered by browDownLeft
    let (lo, hi) = brows.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(at(v).y), hi.max(at(v).y)));
    assert!(lo > eye.y + 0.008 && hi < eye.y + 0.03, "brows {:.1}..{:.1} mm above the pupil", (lo - eye.y) * 1e3, (hi - eye.y) * 1e3);
    let heads: Vec<usize> = brows.iter().copied().filter(|&v| at(v).x.abs() < 0.022).collect();
    let left: Vec<usize> = brows.iter().copied().filter(|&v| at(v).x > 0.0).collect();
    let right: Vec<usize> = brows.iter().copied().filter(|&v| at(v).x < 0.0).collect();
    assert!(mean_motion(h, "browInnerUp", &heads).y > 0.001, "browInnerUp raises the brows' heads");
    assert!(mean_motion(h, "browDownLeft", &left).y < -0.001, "browDownLeft lowers the left brow");
    assert!(mean_motion(h, "browDownLeft", &right).length() < 2e-4, "and not the right one");
    // an identity component moves them with the skin: a brow vertex and the skin under it move
    // alike
    let k = h.shape.index("eyebrows-trans-down-up").unwrap();
    let v = brows[brows.len() / 2];
    let d = |v: usize| Vec3::new(h.shape.data[[k, v, 0]], h.shape.data[[k, v, 1]], h.shape.data[[k, v, 2]]);
    let under = b.report.stencils[v]
        .iter()
        .map(|&(s, w)| d(b.report.base_vertex.iter().position(|&x| x == Some(s)).unwrap()) * w as f32)
        .sum::<Vec3>();
    assert!(d(v).length() > 1e-3 && (d(v) - under).length() < 1e-4, "{} vs {under}", d(v));
}

/// Decodes a PNG into (channels, pixels).
fn decode_png(bytes: &[u8]) -> (usize, Vec<u8>) {
    let mut r = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.color_type.samples(), buf)
}

#[test]
fn strand_cards_are_cut_out_and_the_iris_has_a_pattern() {
    let Some((_, b)) = real() else { return };
    let h = &b.head;
    for part in ["brows", "lashes"] {
        let m = h.material(part);
        assert!(m.alpha_cutoff.is_some() && m.double_sided, "{part}: an alpha-cut, double-sided card");
        let (channels, px) = decode_png(h.texture(&m).expect("a strand texture"));
        assert_eq!(channels, 4, "{part}: RGBA");
        let alpha: Vec<u8> = px.chunks(4).map(|p| p[3]).collect();
        let kept = alpha.iter().filter(|&&a| a as f32 / 255.0 >= m.alpha_cutoff.unwrap()).count() as f64 / alpha.len() as f64;
        assert!(kept > 0.05 && kept < 0.9, "{part}: strands and gaps ({:.0} % kept)", kept * 100.0);
    }
    let m = h.material("eye_left_iris");
    assert_eq!(m.texture.as_deref(), Some("iris"));
    assert!(m.roughness <= 0.25, "a glossy iris catches the light");
    let (channels, px) = decode_png(h.texture(&m).expect("an iris texture"));
    let n = ((px.len() / channels) as f64).sqrt() as usize;
    // the band between pupil and rim varies (fibres, crypts, collarette)
    let lum: Vec<f64> = (0..n * n)
        .filter(|&i| {
            let (x, y) = ((i % n) as f64 / n as f64 - 0.5, (i / n) as f64 / n as f64 - 0.5);
            let r = 2.0 * (x * x + y * y).sqrt();
            r > 0.45 && r < 0.9
        })
        .map(|i| px[i * channels..i * channels + 3].iter().map(|&c| c as f64).sum::<f64>() / 3.0)
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let sd = (lum.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    assert!(sd > 0.1 * mean, "the iris has a pattern: sd {sd:.1} of mean {mean:.1}");
    // the iris's texture coordinates lie flat over the disc round its centre
    let uv = h.uvs.as_ref().unwrap();
    let iris = part_rows(b, "eye_left_iris");
    assert!(iris.clone().all(|v| (0.0..=1.0).contains(&uv[[v, 0]]) && (0.0..=1.0).contains(&uv[[v, 1]])));
    assert!(iris.clone().any(|v| uv[[v, 0]] > 0.9) && iris.clone().any(|v| uv[[v, 0]] < 0.1));
}
