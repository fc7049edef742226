//! The shipped ARKit character (`assets/characters/remeshed.glb` and its mapping file) is what
//! `voca-head-build --character` makes from the shipped head, and its shapes are the head's.

use std::path::PathBuf;

use voca::head::HeadModel;
use voca_head_build::character::{LEFT_OUT, OWN_SHAPE, RENAMED, character_files, remesh};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn head() -> HeadModel {
    HeadModel::load(root().join("assets/heads/default.vhead")).unwrap()
}

#[test]
fn the_shipped_character_is_rebuilt_byte_for_byte() {
    let (glb, ron) = character_files(&head()).unwrap();
    let shipped = std::fs::read(root().join("assets/characters/remeshed.glb")).unwrap();
    assert!(
        glb == shipped,
        "assets/characters/remeshed.glb differs from a rebuild ({} vs {} bytes): run voca-head-build --character",
        glb.len(),
        shipped.len()
    );
    let shipped_ron = std::fs::read_to_string(root().join("assets/characters/remeshed.arkit.ron")).unwrap();
    assert_eq!(ron, shipped_ron, "the mapping file differs from a rebuild");
}

#[test]
fn the_character_is_another_topology_with_the_heads_shapes() {
    let h = head();
    let c = remesh(&h).unwrap();
    c.validate().unwrap();
    assert_eq!(c.faces.len(), 4 * h.faces.len());
    assert!(c.vertex_count() > 3 * h.vertex_count(), "{} vertices", c.vertex_count());
    assert!(c.shape.is_empty(), "no identity shapes");
    assert_eq!(c.expression.len(), h.expression.len() - LEFT_OUT.len() + 1);
    for (arkit, own) in RENAMED {
        assert!(c.expression.index(own).is_some() && c.expression.index(arkit).is_none(), "{arkit} is spelt {own}");
    }
    for gone in LEFT_OUT {
        assert!(c.expression.index(gone).is_none());
    }
    // the mouth moves as on the head: the inner-lip gap under each mouth shape agrees to a
    // fraction of a millimetre (the subdivided surface is smoother, not different)
    let gap = |m: &HeadModel, name: &str| -> f32 {
        let (u, l) = (m.landmark("lip_upper_inner").unwrap(), m.landmark("lip_lower_inner").unwrap());
        let d = m.expression.index(name).unwrap();
        let p = |v: usize| -> glam::Vec3 {
            glam::Vec3::from_slice(&(0..3).map(|c| m.template[[v, c]] + m.expression.data[[d, v, c]]).collect::<Vec<_>>())
        };
        p(u).distance(p(l))
    };
    for (arkit, own) in [
        ("jawOpen", "Jaw_Open"),
        ("mouthFunnel", "Mouth_Funnel"),
        ("mouthRollLower", "mouthRollLower"),
        ("mouthStretchLeft", "mouthStretchLeft"),
    ] {
        let (a, b) = (gap(&h, arkit), gap(&c, own));
        assert!((a - b).abs() < 0.6e-3, "{arkit}: inner-lip gap {:.2} mm on the head, {:.2} mm on the character", a * 1e3, b * 1e3);
    }
    // the character's own shape is the sum of the head's brow raisers
    let own = c.expression.index(OWN_SHAPE.0).unwrap();
    let top = (0..c.vertex_count()).max_by(|&a, &b| c.template[[a, 1]].total_cmp(&c.template[[b, 1]])).unwrap();
    assert!(c.expression.data.index_axis(ndarray::Axis(0), own).iter().any(|d| d.abs() > 1e-3), "Brows_Raise moves");
    assert_eq!(c.expression.data[[own, top, 1]], 0.0, "the crown stays put");
}

#[test]
fn the_shipped_viseme_rig_is_rebuilt_byte_for_byte() {
    let glb = voca_head_build::visemes::viseme_rig_glb(&head()).unwrap();
    let shipped = std::fs::read(root().join("assets/characters/visemes.glb")).unwrap();
    assert!(
        glb == shipped,
        "assets/characters/visemes.glb differs from a rebuild ({} vs {} bytes): run voca-head-build --viseme-rig",
        glb.len(),
        shipped.len()
    );
    let rig = voca_head_build::visemes::viseme_rig(&head()).unwrap();
    rig.validate().unwrap();
    let names: Vec<String> = voca::visemes::OVR.iter().map(|v| format!("viseme_{v}")).collect();
    assert_eq!(rig.expression.names, names, "the 15 OVR visemes, in OVR order, as Ready Player Me names them");
}

#[test]
fn the_shipped_vrm_avatar_is_rebuilt_byte_for_byte() {
    let vrm = voca_head_build::vrm::avatar_vrm(&head()).unwrap();
    let shipped = std::fs::read(root().join("assets/characters/default.vrm")).unwrap();
    assert!(
        vrm == shipped,
        "assets/characters/default.vrm differs from a rebuild ({} vs {} bytes): run voca-head-build --vrm",
        vrm.len(),
        shipped.len()
    );
}
