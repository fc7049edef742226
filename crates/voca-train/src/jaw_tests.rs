//! The jaw-rotation output: the head's jaw shapes as turns of its jaw joint, and the shipped
//! model's jaw output against the jaw its own vertex output shows.

use std::path::PathBuf;

use glam::Vec3;
use ndarray::Axis;
use voca::audio::{AudioClip, AudioOptions};
use voca::head::{FaceParams, HeadModel, Pose};
use voca::net::StyleMix;
use voca::net::VocaModel;

use crate::jaw::*;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn default_head() -> HeadModel {
    HeadModel::load(root().join("assets/heads/default.vhead")).unwrap()
}

fn point(a: &ndarray::Array2<f32>, v: usize) -> Vec3 {
    Vec3::new(a[[v, 0]], a[[v, 1]], a[[v, 2]])
}

#[test]
fn horn_recovers_a_rotation_exactly() {
    let r = glam::Quat::from_scaled_axis(Vec3::new(0.3, -0.1, 0.05));
    let p: Vec<Vec3> = (0..20).map(|i| Vec3::new((i as f32 * 0.37).sin(), (i as f32 * 0.71).cos(), i as f32 * 0.05 - 0.4)).collect();
    let q: Vec<Vec3> = p.iter().map(|x| r * *x).collect();
    assert!(fit_rotation(&p, &q).angle_between(r) < 1e-5);
}

#[test]
fn the_heads_jaw_open_shape_is_a_turn_of_its_jaw_joint() {
    let head = default_head();
    let rotations = shape_rotations(&head).unwrap();
    let moving: Vec<&str> = rotations.iter().filter(|s| s.rotation != [0.0; 3]).map(|s| s.name.as_str()).collect();
    assert_eq!(moving, ["jawForward", "jawLeft", "jawRight", "jawOpen"], "only the jaw shapes move the lower teeth");
    let open = rotations.iter().find(|s| s.name == "jawOpen").unwrap();
    let axis = Vec3::from(open.rotation);
    let angle = axis.length();
    assert!((15f32.to_radians()..25f32.to_radians()).contains(&angle) && axis.x / angle > 0.99, "{open:?}");
    assert!(open.explained() > 0.99, "{open:?}");
    // `jawForward` slides the jaw: no turn explains it, so it stays with the lip shapes
    assert!(!rotations.iter().find(|s| s.name == "jawForward").unwrap().is_jaw());
    // the head's own skinning, the jaw joint turned by that angle, puts the lower teeth where
    // the shape does
    let k = head.expression.index("jawOpen").unwrap();
    let shaped = &head.template + &head.expression.data.index_axis(Axis(0), k);
    let posed = head.vertices(&FaceParams { shape: &[], expression: &[], offsets: None, pose: Pose::jaw_open(angle) }).unwrap();
    let teeth = jaw_vertices(&head);
    let sq = |a: &ndarray::Array2<f32>, b: &ndarray::Array2<f32>| {
        (teeth.iter().map(|&v| (point(a, v) - point(b, v)).length_squared()).sum::<f32>() / teeth.len() as f32).sqrt()
    };
    let (moved, off) = (sq(&shaped, &head.template), sq(&shaped, &posed));
    assert!(moved > 0.02 && off < 0.05 * moved, "teeth moved {:.2} mm by the shape, {:.2} mm off by the joint", moved * 1e3, off * 1e3);
}

#[test]
fn the_shipped_jaw_output_turns_as_the_vertex_outputs_jaw_does() {
    // the jaw output is derived from the ARKit head; the decoder's lower teeth are the model's
    // own jaw: over the demo line the two agree
    let head = default_head();
    let model = VocaModel::load(root().join("assets/models/voca-default.onnx")).unwrap();
    assert!(model.meta().has_jaw, "the shipped model has a jaw output");
    let p = voca::pipeline::Pipeline::for_model(model).unwrap();
    let audio = AudioClip::load(root().join("assets/voice/demo.wav"), &AudioOptions::default()).unwrap();
    let codes = p.run(&audio).unwrap().mixed(&StyleMix::default());
    let offsets = p.model.decode_clip(&codes);
    let teeth = jaw_vertices(&head);
    let joint = head.joint_positions(&head.template)[2];
    let rest: Vec<Vec3> = teeth.iter().map(|&v| point(&head.template, v) - joint).collect();
    let (mut vertex, mut output) = (Vec::new(), Vec::new());
    for (t, code) in codes.outer_iter().enumerate() {
        let o = offsets.index_axis(Axis(0), t);
        let moved: Vec<Vec3> = teeth.iter().zip(&rest).map(|(&v, r)| *r + Vec3::new(o[[v, 0]], o[[v, 1]], o[[v, 2]])).collect();
        vertex.push(fit_rotation(&rest, &moved).to_scaled_axis().x);
        output.push(p.model.decode_jaw(code.as_standard_layout().view()).unwrap()[0]);
    }
    let r = voca_corpus::metrics::pearson(&vertex, &output) as f32;
    let worst = vertex.iter().zip(&output).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    let widest = output.iter().copied().fold(f32::MIN, f32::max);
    println!("jaw output vs the vertex output's jaw: r {r:.4}, worst {:.2}°, widest {:.2}°", worst.to_degrees(), widest.to_degrees());
    assert!(r > 0.95 && worst < 1.5f32.to_radians() && widest > 3f32.to_radians(), "r {r}, worst {worst}, widest {widest}");
}
