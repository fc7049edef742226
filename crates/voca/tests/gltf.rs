//! glTF export: a `.glb` bake read back with the `gltf` crate must hold the head in its own
//! vertex order, the morph targets, the `speech` animation (and the `prosody` one on the neck)
//! and the skin, and reproduce the
//! `.npy` bake frame by frame; the shipped default head's bake must pass the Khronos
//! glTF-Validator (when it is installed).

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use ndarray::{Array2, Array3};
use voca::anim::CodeClip;
use voca::export::glb::{ANIMATION_NAME, GlbOptions, Interpolation, MorphTargets, PROSODY_ANIMATION_NAME, clip_glb, morph_clip};
use voca::export::{BakeSettings, ExportError, clip_vertices};
use voca::features::LogMel;
use voca::head::synthetic::{TOY_EXPRESSIONS, toy_head};
use voca::head::{ARKIT_52, HeadModel, JOINT_NAMES, Pose};
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, SplitMix, StyleMix, VocaModel, VocaWeights};
use voca::{CODE_DIM, NUM_STYLES};

fn model_for(head: &HeadModel, arkit: &[&str], seed: u64) -> VocaModel {
    let meta = ModelMeta {
        encoder: LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: head.vertex_count(),
        styles: (0..NUM_STYLES).map(|i| format!("style{i}")).collect(),
        arkit_names: arkit.iter().map(|s| s.to_string()).collect(),
        has_jaw: false,
        head: head.name.clone(),
        description: "untrained test network".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    let bytes = VocaWeights::random(meta, seed).to_onnx(Precision::F32).unwrap();
    VocaModel::from_bytes(&bytes, "test.onnx").unwrap()
}

fn random_clip(frames: usize, seed: u64) -> CodeClip {
    let mut rng = SplitMix(seed);
    let codes = Array3::from_shape_fn((frames, NUM_STYLES, CODE_DIM), |_| rng.uniform());
    CodeClip::new(codes, frames as f32 / 60.0)
}

fn settings(pose: Pose) -> BakeSettings {
    BakeSettings {
        style: StyleMix::new(&[0.5, 0.0, 0.25, 0.0, 0.0, 0.0, 0.25, 0.0]).unwrap(),
        shape: vec![0.5, -0.3, 1.0],
        pose,
        ..Default::default()
    }
}

/// What a `.glb` holds, read back with the `gltf` crate.
struct ReadBack {
    doc: gltf::Document,
    blob: Vec<u8>,
    positions: Vec<[f32; 3]>,
    /// Per head vertex: texture coordinates, normals, skin joints and weights.
    uvs: Vec<[f32; 2]>,
    normals: Vec<[f32; 3]>,
    joints: Vec<[u16; 4]>,
    skin_weights: Vec<[f32; 4]>,
    /// Head vertex of each primitive vertex, per primitive.
    prim_vertices: Vec<Vec<usize>>,
    targets: Vec<Vec<[f32; 3]>>,
    names: Vec<String>,
    times: Vec<f32>,
    weights: Vec<f32>,
}

fn read_back(bytes: &[u8]) -> ReadBack {
    let gltf::Gltf { document: doc, blob } = gltf::Gltf::from_slice(bytes).expect("a valid glTF document");
    let blob = blob.expect("a BIN chunk");
    let mesh = doc.meshes().next().unwrap();
    let extras: serde_json::Value = serde_json::from_str(mesh.extras().as_ref().unwrap().get()).unwrap();
    // each primitive holds its part's vertices; `extras.vertices` puts them in head order
    let n = extras["vertexCount"].as_u64().expect("the head's vertex count") as usize;
    let mut positions = vec![[f32::NAN; 3]; n];
    let (mut uvs, mut normals, mut joints, mut skin_weights) = (vec![[0.0; 2]; n], vec![[0.0; 3]; n], vec![[0; 4]; n], vec![[0.0; 4]; n]);
    let mut prim_vertices = Vec::new();
    let mut targets: Vec<Vec<[f32; 3]>> = Vec::new();
    for prim in mesh.primitives() {
        let reader = prim.reader(|_| Some(&blob));
        let pe: serde_json::Value = serde_json::from_str(prim.extras().as_ref().expect("primitive extras").get()).unwrap();
        let verts: Vec<usize> = pe["vertices"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        let pos: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        assert_eq!(pos.len(), verts.len());
        let uv: Option<Vec<[f32; 2]>> = reader.read_tex_coords(0).map(|t| t.into_f32().collect());
        let nrm: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
        let jt: Vec<[u16; 4]> = reader.read_joints(0).unwrap().into_u16().collect();
        let wt: Vec<[f32; 4]> = reader.read_weights(0).unwrap().into_f32().collect();
        for (j, &v) in verts.iter().enumerate() {
            assert!(positions[v][0].is_nan(), "vertex {v} in two primitives");
            positions[v] = pos[j];
            if let Some(uv) = &uv {
                uvs[v] = uv[j];
            }
            normals[v] = nrm[j];
            joints[v] = jt[j];
            skin_weights[v] = wt[j];
        }
        prim_vertices.push(verts.clone());
        for (t, (p, nrm, tan)) in reader.read_morph_targets().enumerate() {
            assert!(nrm.is_none() && tan.is_none(), "only position deltas");
            if targets.len() <= t {
                targets.push(vec![[0.0; 3]; n]);
            }
            for (j, d) in p.unwrap().enumerate() {
                targets[t][verts[j]] = d;
            }
        }
    }
    assert!(positions.iter().all(|p| !p[0].is_nan()), "every vertex is in a primitive");
    let names = extras["targetNames"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    let anim = doc.animations().next().unwrap();
    let channel = anim.channels().next().unwrap();
    let r = channel.reader(|_| Some(&blob));
    let times: Vec<f32> = match r.read_inputs().unwrap() {
        gltf::accessor::Iter::Standard(t) => t.collect(),
        gltf::accessor::Iter::Sparse(_) => panic!("dense times"),
    };
    let weights = match r.read_outputs().unwrap() {
        gltf::animation::util::ReadOutputs::MorphTargetWeights(w) => w.into_f32().collect(),
        _ => panic!("a weights channel"),
    };
    ReadBack { doc, blob, positions, uvs, normals, joints, skin_weights, prim_vertices, targets, names, times, weights }
}

impl ReadBack {
    /// Zero-pose vertices of frame `t` as an engine computes them: base + Σ w · delta.
    fn morphed(&self, t: usize) -> Vec<Vec3> {
        let k = self.targets.len();
        let w = &self.weights[t * k..(t + 1) * k];
        (0..self.positions.len())
            .map(|i| {
                let mut p = Vec3::from(self.positions[i]);
                for (j, d) in self.targets.iter().enumerate() {
                    p += w[j] * Vec3::from(d[i]);
                }
                p
            })
            .collect()
    }

    /// Linear blend skinning with the file's joints, inverse bind matrices and weights.
    fn skinned(&self, morphed: &[Vec3]) -> Vec<Vec3> {
        let node = self.doc.nodes().find(|n| n.skin().is_some()).unwrap();
        let skin = node.skin().unwrap();
        let world = |idx: usize| -> Mat4 {
            // walk up from the joint to its root
            let mut m = Mat4::IDENTITY;
            let mut cur = Some(idx);
            while let Some(i) = cur {
                let n = self.doc.nodes().nth(i).unwrap();
                m = Mat4::from_cols_array_2d(&n.transform().matrix()) * m;
                cur = self.doc.nodes().find(|p| p.children().any(|c| c.index() == i)).map(|p| p.index());
            }
            m
        };
        let ibm: Vec<[[f32; 4]; 4]> = skin.reader(|_| Some(&self.blob)).read_inverse_bind_matrices().unwrap().collect();
        let mats: Vec<Mat4> = skin.joints().zip(&ibm).map(|(j, b)| world(j.index()) * Mat4::from_cols_array_2d(b)).collect();
        let (joints, weights) = (&self.joints, &self.skin_weights);
        morphed
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                let mut m = Mat4::ZERO;
                for s in 0..4 {
                    m += mats[joints[i][s] as usize] * weights[i][s];
                }
                m.transform_point3(p)
            })
            .collect()
    }
}

fn max_diff(a: &[Vec3], b: &Array2<f32>) -> f32 {
    a.iter().enumerate().map(|(i, p)| (0..3).map(|c| (p[c] - b[[i, c]]).abs()).fold(0.0, f32::max)).fold(0.0, f32::max)
}

#[test]
fn glb_of_the_toy_head_reads_back_in_head_order_and_reproduces_the_npy_bake() {
    let head = toy_head();
    let model = model_for(&head, &TOY_EXPRESSIONS, 5);
    let clip = random_clip(37, 1);
    let s = settings(Pose::default());
    let bytes = clip_glb(&clip, &model, &head, &s, &GlbOptions::default()).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert_eq!(bytes.len() % 4, 0);
    let g = read_back(&bytes);
    let n = head.vertex_count();

    // one mesh, a primitive and a material per part, each over its part's vertices in head order
    let mesh = g.doc.meshes().next().unwrap();
    assert_eq!(g.doc.meshes().count(), 1);
    let prims: Vec<_> = mesh.primitives().collect();
    assert_eq!(prims.len(), head.parts.len());
    for ((prim, part), verts) in prims.iter().zip(&head.parts).zip(&g.prim_vertices) {
        assert_eq!(prim.material().name(), Some(part.name.as_str()));
        assert_eq!(prim.morph_targets().len(), CODE_DIM);
        assert!(verts.windows(2).all(|w| w[0] < w[1]), "part {} keeps head order", part.name);
        let idx: Vec<u32> = prim.reader(|_| Some(&g.blob)).read_indices().unwrap().into_u32().collect();
        let faces: Vec<u32> = head.faces[part.first_face..part.first_face + part.face_count].iter().flatten().copied().collect();
        let back: Vec<u32> = idx.iter().map(|&j| verts[j as usize] as u32).collect();
        assert_eq!(back, faces, "part {} keeps the head's faces", part.name);
    }
    assert_eq!(g.positions.len(), n);
    let head_uv = head.uvs.as_ref().unwrap();
    assert!(g.uvs.iter().enumerate().all(|(i, t)| t[0] == head_uv[[i, 0]] && t[1] == head_uv[[i, 1]]));
    let normals = &g.normals;
    assert!(normals.iter().all(|v| (Vec3::from(*v).length() - 1.0).abs() < 1e-5));
    // normals point outwards on the skull (the toy head is centred at the origin)
    let skull = head.parts[0].face_count;
    let outward = (0..n).filter(|&i| Vec3::from(normals[i]).dot(Vec3::from(g.positions[i])) > 0.0).count();
    assert!(outward as f32 > 0.95 * n as f32, "{outward} of {n} normals point outwards ({skull} skull faces)");

    // 50 targets named after the code dimensions; the animation's keys are the mixed codes
    assert_eq!(g.targets.len(), CODE_DIM);
    assert!(g.targets.iter().all(|t| t.len() == n));
    assert_eq!(g.names.len(), CODE_DIM);
    assert_eq!(g.names[0], "voca_code_00");
    assert_eq!(g.names[49], "voca_code_49");
    let anim = g.doc.animations().next().unwrap();
    assert_eq!(anim.name(), Some(ANIMATION_NAME));
    let channel = anim.channels().next().unwrap();
    assert_eq!(channel.target().node().index(), g.doc.nodes().find(|n| n.mesh().is_some()).unwrap().index());
    assert_eq!(channel.sampler().interpolation(), gltf::animation::Interpolation::Linear);
    assert_eq!(g.times.len(), clip.frames());
    assert!(g.times.iter().enumerate().all(|(t, &x)| (x - t as f32 / 60.0).abs() < 1e-6));
    let mixed = clip.mixed(&s.style);
    assert_eq!(g.weights.len(), clip.frames() * CODE_DIM);
    assert_eq!(g.weights.as_slice(), mixed.as_standard_layout().as_slice().unwrap());

    // base + Σ w · delta is the .npy bake of every frame
    let npy = clip_vertices(&clip, &model, &head, &s).unwrap();
    for t in [0, 1, 17, 36] {
        let d = max_diff(&g.morphed(t), &npy.index_axis(ndarray::Axis(0), t).to_owned());
        assert!(d < 1e-5, "frame {t}: {d} m from the .npy bake");
    }
    // the mouth moves between frames (the targets are not all zero)
    assert!(max_diff(&g.morphed(3), &npy.index_axis(ndarray::Axis(0), 30).to_owned()) > 1e-4);

    // the skin: five named joints, the mesh node a root without transform
    let skin = g.doc.skins().next().unwrap();
    let names: Vec<_> = skin.joints().map(|j| j.name().unwrap().to_string()).collect();
    assert_eq!(names, JOINT_NAMES);
    let mesh_node = g.doc.nodes().find(|n| n.mesh().is_some()).unwrap();
    assert_eq!(mesh_node.name(), Some(head.name.as_str()));
    assert_eq!(mesh_node.transform().matrix(), Mat4::IDENTITY.to_cols_array_2d());
    let scene = g.doc.default_scene().unwrap();
    assert!(scene.nodes().any(|r| r.index() == mesh_node.index()));
    // in the rest pose the skin changes nothing
    let rest = g.morphed(10);
    let skinned = g.skinned(&rest);
    assert!(rest.iter().zip(&skinned).all(|(a, b)| (*a - *b).length() < 1e-6));
}

/// A clip with two stressed syllables (at 0.4 s and 1.0 s).
fn nodding(clip: CodeClip) -> CodeClip {
    let accent = |time: f32, excursion: f32| voca::prosody::Accent { time, strength: 0.9, excursion, loudness_db: 6.0, prominence_db: 9.0 };
    let p = voca::prosody::Prosody::from_accents(vec![accent(0.4, 3.0), accent(1.0, -2.0)], clip.duration, &Default::default());
    clip.with_prosody(p)
}

#[test]
fn a_bake_with_prosody_nods_its_neck_joint_in_an_animation_of_its_own() {
    let head = toy_head();
    let model = model_for(&head, &TOY_EXPRESSIONS, 6);
    let clip = nodding(random_clip(90, 2));
    let mut pose = Pose::default();
    pose.rotations[1] = Quat::from_rotation_y(0.2); // a neck turned at rest
    let bytes = clip_glb(&clip, &model, &head, &settings(pose), &GlbOptions::default()).unwrap();
    let g = read_back(&bytes);
    let anim = g.doc.animations().find(|a| a.name() == Some(PROSODY_ANIMATION_NAME)).expect("a prosody animation");
    assert_eq!(g.doc.animations().next().unwrap().name(), Some(ANIMATION_NAME), "the speech animation comes first");
    let channel = anim.channels().next().unwrap();
    assert_eq!(anim.channels().count(), 1);
    assert_eq!(channel.target().node().name(), Some("neck"));
    let r = channel.reader(|_| Some(&g.blob));
    let times: Vec<f32> = r.read_inputs().unwrap().collect();
    assert_eq!(times, g.times, "one key per frame, as the speech animation");
    let rotations: Vec<[f32; 4]> = match r.read_outputs().unwrap() {
        gltf::animation::util::ReadOutputs::Rotations(q) => q.into_f32().collect(),
        _ => panic!("a rotation channel"),
    };
    let p = clip.prosody.as_ref().unwrap();
    for (i, q) in rotations.iter().enumerate() {
        let n = p.at(i as f32 / 60.0);
        let want = pose.rotations[1] * Quat::from_euler(glam::EulerRot::YXZ, n.yaw, n.nod, n.roll);
        assert!(Quat::from_array(*q).angle_between(want) < 1e-5, "frame {i}: {q:?} against {want:?}");
    }
    // the neck nods at the accents and rests between (chin down: about +x)
    let nod = |i: usize| (pose.rotations[1].inverse() * Quat::from_array(rotations[i])).to_euler(glam::EulerRot::YXZ).1;
    assert!(nod(24) > 0.03 && nod(60) > 0.03 && nod(42).abs() < 1e-6, "{} {} {}", nod(24), nod(60), nod(42));
    // a clip without prosody has no prosody animation
    let plain = clip_glb(&random_clip(30, 2), &model, &head, &settings(pose), &GlbOptions::default()).unwrap();
    assert_eq!(read_back(&plain).doc.animations().count(), 1);
}

#[test]
fn a_posed_bake_skins_to_the_same_vertices_as_the_npy_bake() {
    let head = toy_head();
    let model = model_for(&head, &TOY_EXPRESSIONS, 6);
    let clip = random_clip(12, 2);
    let mut pose = Pose::jaw_open(0.25);
    pose.rotations[0] = Quat::from_rotation_y(0.4);
    pose.rotations[3] = Quat::from_rotation_x(-0.2);
    pose.translation = Vec3::new(0.02, -0.01, 0.03);
    let s = settings(pose);
    let g = read_back(&clip_glb(&clip, &model, &head, &s, &GlbOptions::default()).unwrap());
    let npy = clip_vertices(&clip, &model, &head, &s).unwrap();
    for t in [0, 5, 11] {
        let v = g.skinned(&g.morphed(t));
        let d = max_diff(&v, &npy.index_axis(ndarray::Axis(0), t).to_owned());
        assert!(d < 1e-5, "frame {t}: {d} m from the .npy bake");
    }
}

#[test]
fn arkit_targets_are_the_head_shapes_weighted_by_the_model() {
    let head = toy_head();
    // the model names a shape the head lacks and misses one the head has
    let arkit = ["jawOpen", "mouthFunnel", "cheekPuff", "mouthSmileLeft", "mouthSmileRight", "eyeBlinkLeft"];
    let model = model_for(&head, &arkit, 7);
    let clip = random_clip(20, 3);
    let s = settings(Pose::default());
    let options = GlbOptions { targets: MorphTargets::Arkit, interpolation: Interpolation::Step };
    let g = read_back(&clip_glb(&clip, &model, &head, &s, &options).unwrap());
    assert_eq!(g.names, TOY_EXPRESSIONS);
    assert_eq!(g.targets.len(), head.expression.len());
    let channel = g.doc.animations().next().unwrap().channels().next().unwrap();
    assert_eq!(channel.sampler().interpolation(), gltf::animation::Interpolation::Step);
    let mixed = clip.mixed(&s.style);
    let k = head.expression.len();
    for t in [0, 19] {
        let w = model.decode_arkit(mixed.row(t));
        for (j, name) in TOY_EXPRESSIONS.iter().enumerate() {
            let expected = arkit.iter().position(|a| a == name).map_or(0.0, |m| w[m]);
            assert_eq!(g.weights[t * k + j], expected, "{name} at frame {t}");
        }
    }
    // base: the shaped template, without the decoder; targets: the head's shapes
    let shaped = head.shaped(&s.shape, &[]).unwrap();
    assert!(g.positions.iter().enumerate().all(|(i, p)| (0..3).all(|c| p[c] == shaped[[i, c]])));
    let jaw = head.expression.index("jawOpen").unwrap();
    assert!(g.targets[jaw].iter().enumerate().all(|(i, d)| (0..3).all(|c| d[c] == head.expression.data[[jaw, i, c]])));
    // and the morphed frame is what the head makes of those expression weights
    let m = morph_clip(&clip, &model, &head, &s, MorphTargets::Arkit).unwrap();
    let psi: Vec<f32> = m.weights.row(7).to_vec();
    let v = head.vertices(&voca::head::FaceParams { shape: &s.shape, expression: &psi, ..Default::default() }).unwrap();
    assert!(max_diff(&g.morphed(7), &v) < 1e-5);
}

#[test]
fn bad_bakes_are_errors_not_panics() {
    let head = toy_head();
    let s = settings(Pose::default());
    let model = model_for(&head, &[], 8);
    let empty = CodeClip::new(Array3::zeros((0, NUM_STYLES, CODE_DIM)), 0.0);
    assert!(matches!(clip_glb(&empty, &model, &head, &s, &GlbOptions::default()), Err(ExportError::EmptyClip)));
    let clip = random_clip(4, 4);
    let arkit = GlbOptions { targets: MorphTargets::Arkit, ..Default::default() };
    assert!(matches!(clip_glb(&clip, &model, &head, &s, &arkit), Err(ExportError::NoExpressions(_))));
    let other = voca::head::synthetic::generate(10, 12);
    assert!(matches!(clip_glb(&clip, &model, &other, &s, &GlbOptions::default()), Err(ExportError::Topology { .. })));
    let too_many = BakeSettings { shape: vec![0.1; 10], ..s.clone() };
    assert!(matches!(clip_glb(&clip, &model, &head, &too_many, &GlbOptions::default()), Err(ExportError::Head(_))));
    let mut broken = head.clone();
    broken.parts[1].face_count += 100;
    assert!(matches!(clip_glb(&clip, &model, &broken, &s, &GlbOptions::default()), Err(ExportError::Gltf(_))));
}

/// The validator's `node_modules` folder: `$VOCA_GLTF_VALIDATOR`, else the cache default.
fn validator_modules() -> PathBuf {
    std::env::var_os("VOCA_GLTF_VALIDATOR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache/bevy_voca/node/node_modules"))
}

#[test]
fn shipped_default_head_bakes_pass_the_khronos_validator() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let modules = validator_modules();
    let node_ok = std::process::Command::new("node").arg("--version").output().is_ok_and(|o| o.status.success());
    if !node_ok || !modules.join("gltf-validator/package.json").exists() {
        voca::testing::missing(format!(
            "glTF-Validator not found (node: {node_ok}, {}); install it with \
             `npm install --prefix \"$HOME/.cache/bevy_voca/node\" gltf-validator@2.0.0-dev.3.10` \
             or set VOCA_GLTF_VALIDATOR to its node_modules folder",
            modules.display()
        ));
        return;
    }
    let head = HeadModel::load(root.join("assets/heads/default.vhead")).unwrap();
    let model = model_for(&head, &ARKIT_52, 9);
    let clip = nodding(random_clip(90, 5));
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for targets in [MorphTargets::Code, MorphTargets::Arkit] {
        let s = BakeSettings { shape: vec![0.3, -0.2], pose: Pose::jaw_open(0.1), ..Default::default() };
        let bytes = clip_glb(&clip, &model, &head, &s, &GlbOptions { targets, ..Default::default() }).unwrap();
        let g = read_back(&bytes);
        assert_eq!(g.positions.len(), head.vertex_count());
        assert_eq!(g.times.len(), 90);
        let path = dir.path().join(format!("default_{}.glb", targets.name()));
        std::fs::write(&path, bytes).unwrap();
        files.push(path);
    }
    let out = std::process::Command::new("node")
        .arg(root.join("tools/validate_gltf.mjs"))
        .args(&files)
        .env("VOCA_GLTF_VALIDATOR", &modules)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    println!("{report}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "the validator reports errors:\n{report}");
    assert_eq!(report.matches(": 0 errors,").count(), 2, "{report}");
}

/// Whether node and the named packages are in the validator's `node_modules` (else `missing`).
fn node_packages(packages: &[&str]) -> Option<PathBuf> {
    let modules = validator_modules();
    let node_ok = std::process::Command::new("node").arg("--version").output().is_ok_and(|o| o.status.success());
    let absent: Vec<&&str> = packages.iter().filter(|p| !modules.join(p).join("package.json").exists()).collect();
    if !node_ok || !absent.is_empty() {
        voca::testing::missing(format!(
            "node ({node_ok}) or the packages {absent:?} in {} are missing; install them with \
             `npm install --prefix \"$HOME/.cache/bevy_voca/node\" gltf-validator@2.0.0-dev.3.10 three@0.182.0 @pixiv/three-vrm@3.5.5` \
             or set VOCA_GLTF_VALIDATOR to their node_modules folder",
            modules.display()
        ));
        return None;
    }
    Some(modules)
}

/// The shipped VRM 1.0 avatar, read by an independent reader (three.js with `@pixiv/three-vrm`):
/// it is a VRM 1.0 avatar with the humanoid and expressions `voca::vrm` reads, and for the same
/// expression weights (mouth, blink, emotions with their overrides, a perfect-sync custom one)
/// three-vrm's morph influences are the core's `VrmAvatar::morph_weights`. The Khronos
/// validator finds no error in it.
#[test]
fn the_shipped_vrm_avatar_reads_the_same_in_three_vrm() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let Some(modules) = node_packages(&["gltf-validator", "three", "@pixiv/three-vrm"]) else { return };
    let file = root.join("assets/characters/default.vrm");
    let avatar = voca::vrm::VrmAvatar::from_bytes(&std::fs::read(&file).unwrap()).unwrap();
    let weights = [("aa", 0.8f32), ("ou", 0.3), ("blink", 1.0), ("happy", 0.5), ("surprised", 0.3), ("mouthPucker", 0.25)];
    let arg = format!("{{{}}}", weights.iter().map(|(n, w)| format!("\"{n}\": {w}")).collect::<Vec<_>>().join(", "));
    let out = std::process::Command::new("node")
        .arg(root.join("tools/check_vrm.mjs"))
        .arg(&file)
        .arg(&arg)
        .env("VOCA_GLTF_VALIDATOR", &modules)
        .output()
        .unwrap();
    assert!(out.status.success(), "three-vrm: {}", String::from_utf8_lossy(&out.stderr));
    let three: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(three["metaVersion"], "1");
    assert_eq!(three["lookAtType"], "bone");
    assert_eq!(three["consistent"], true, "every primitive of the head carries the same influences");
    for (bone, node) in &avatar.human_bones {
        assert_eq!(three["humanBones"][bone], avatar.node_names[*node].as_str(), "bone {bone}");
    }
    assert_eq!(three["humanBones"].as_object().unwrap().len(), avatar.human_bones.len());
    let mut ours: Vec<&str> = avatar.expressions.iter().map(|e| e.name.as_str()).collect();
    let mut theirs: Vec<&str> = three["expressions"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    ours.sort_unstable();
    theirs.sort_unstable();
    assert_eq!(ours, theirs);
    let influences: Vec<f64> = three["influences"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(influences.len(), 52);
    let mut want = vec![0.0f64; 52];
    for m in avatar.morph_weights(&weights) {
        want[m.index] = m.weight as f64;
    }
    for (k, (a, b)) in influences.iter().zip(&want).enumerate() {
        assert!((a - b).abs() < 1e-6, "morph target {k}: three-vrm {a} vs voca {b}");
    }
    // the surprised face blocks the blink and blends the mouth down; happy smiles
    let eye = avatar.expression("eyeBlinkLeft").unwrap().expression.morph_target_binds[0].index;
    assert_eq!(influences[eye], 0.0, "the blink is blocked");
    let smile = avatar.expression("mouthSmileLeft").unwrap().expression.morph_target_binds[0].index;
    assert!(influences[smile] > 0.3, "happy smiles: {}", influences[smile]);
    let v = std::process::Command::new("node")
        .arg(root.join("tools/validate_gltf.mjs"))
        .arg(&file)
        .env("VOCA_GLTF_VALIDATOR", &modules)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&v.stdout);
    assert!(v.status.success() && report.contains(": 0 errors, 0 warnings"), "{report}");
}
