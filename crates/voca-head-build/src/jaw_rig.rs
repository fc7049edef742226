//! The jaw-bone rig of the `gltf_character` example (`--jaw-bone`): the default head whose mouth
//! opens by its `jaw` joint, not by a shape. It keeps every ARKit shape but `jawOpen` (the lips,
//! the sideways jaw shapes, blinks and brows stay morph targets) and drops the identity
//! components, as a game character made in a DCC tool has it: a skinned jaw and lip shapes.
//! The plugin's `ArkitFace` drives its shapes and `JawBone` turns the joint by the model's jaw
//! output.
//!
//! ```sh
//! cargo run -p voca-head-build -- --jaw-rig assets/heads/default.vhead assets/characters/jaw_rig.glb
//! ```

use anyhow::{Context, Result};
use ndarray::{Axis, stack};
use voca::head::{Basis, HeadModel};

/// The shape the jaw bone takes over.
pub const JAW_SHAPE: &str = "jawOpen";

/// The head as a jaw-bone rig (see the module documentation).
pub fn jaw_rig(head: &HeadModel) -> Result<HeadModel> {
    head.expression.index(JAW_SHAPE).with_context(|| format!("head `{}` has no `{JAW_SHAPE}` shape", head.name))?;
    let keep: Vec<usize> = (0..head.expression.len()).filter(|&k| head.expression.names[k] != JAW_SHAPE).collect();
    let views: Vec<_> = keep.iter().map(|&k| head.expression.data.index_axis(Axis(0), k)).collect();
    let mut rig = head.clone();
    rig.name = format!("{} jaw-bone rig", head.name);
    rig.expression = Basis { names: keep.iter().map(|&k| head.expression.names[k].clone()).collect(), data: stack(Axis(0), &views)? };
    rig.shape = Basis::empty(head.vertex_count());
    Ok(rig)
}

/// [`jaw_rig`] as `.glb` bytes.
pub fn jaw_rig_glb(head: &HeadModel) -> Result<Vec<u8>> {
    Ok(voca::export::head_glb(&jaw_rig(head)?)?)
}

#[cfg(test)]
mod tests {
    use voca::head::{FaceParams, Pose};

    use super::*;

    #[test]
    fn the_rig_opens_by_its_jaw_joint_and_keeps_its_lip_shapes() {
        let head = HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/heads/default.vhead")).unwrap();
        let rig = jaw_rig(&head).unwrap();
        assert_eq!(rig.expression.len(), head.expression.len() - 1);
        assert!(rig.expression.index("jawOpen").is_none() && rig.expression.index("mouthFunnel").is_some());
        let gap =
            |pose: Pose| rig.lip_gap(&rig.vertices(&FaceParams { shape: &[], expression: &[], offsets: None, pose }).unwrap()).unwrap();
        let (rest, open) = (gap(Pose::default()), gap(Pose::jaw_open(0.2)));
        assert!(open > rest + 0.008, "the jaw joint turned 0.2 rad parts the lips: {:.1} mm from {:.1} mm", open * 1e3, rest * 1e3);
    }
}
