//! The project's VRM 1.0 test avatar (`assets/characters/default.vrm`): the default head with
//! its 52 ARKit shapes, exported with the `VRMC_vrm` extension.
//!
//! - **Humanoid**: VRM asks for a whole body (hips, spine, legs, arms, hands, head); the head is
//!   all the mesh there is, so the body is bones only, in a T-pose below it. The head's own
//!   joints are the humanoid's `neck` (FLAME's `global`), `head` (FLAME's `neck`), `jaw`,
//!   `leftEye` and `rightEye`. The avatar faces +z, as VRM 1.0 wants.
//! - **Expressions**: the five mouth presets `aa ih ou ee oh` (the OVR recipes of the viseme rig:
//!   `aa`, `I`, `U`, `E`, `O`), `blink`, `blinkLeft`, `blinkRight`, the emotions `happy angry sad
//!   relaxed surprised` (each a mix of ARKit shapes, below) and an empty `neutral`; the 52 ARKit
//!   shapes once more as custom expressions named as ARKit names them ("perfect sync", which
//!   VTuber avatars use for a full face).
//! - **Rest**: the lips together, as a VRM or ARKit neutral face has them (the MakeHuman head
//!   parts them at rest): the closure the viseme rig's `PP` uses is baked into the base mesh.
//! - **Look-at**: the eye bones turn (`type: bone`), up to 35° sideways, 25° up, 30° down.
//! - **Meta**: CC0, redistribution and modification allowed, as the head's MakeHuman source.
//!
//! ```sh
//! cargo run -p voca-head-build -- --vrm assets/heads/default.vhead assets/characters/default.vrm
//! ```

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use voca::head::{Basis, HeadModel};

use crate::visemes::RECIPES;

/// The mouth presets and the OVR recipe each takes.
pub const MOUTH: [(&str, &str); 5] = [("aa", "aa"), ("ih", "I"), ("ou", "U"), ("ee", "E"), ("oh", "O")];

/// The emotion presets as ARKit weights (one name for both sides), with their overrides
/// `(blink, mouth)`: a smile squints the eyes, so blinks blend under it; a surprised face blocks
/// them and blends the mouth (its jaw is already open).
pub const EMOTIONS: [(&str, &[(&str, f32)], (&str, &str)); 5] = [
    ("happy", &[("mouthSmile", 0.75), ("cheekSquint", 0.55), ("eyeSquint", 0.3), ("browInnerUp", 0.1)], ("blend", "none")),
    ("angry", &[("browDown", 0.9), ("noseSneer", 0.45), ("mouthFrown", 0.35), ("mouthPress", 0.3), ("eyeSquint", 0.25)], ("none", "none")),
    ("sad", &[("browInnerUp", 0.85), ("mouthFrown", 0.6), ("mouthShrugLower", 0.3), ("eyeSquint", 0.1)], ("none", "none")),
    ("relaxed", &[("mouthSmile", 0.35), ("eyeBlink", 0.3), ("cheekSquint", 0.15)], ("blend", "none")),
    ("surprised", &[("browOuterUp", 0.9), ("browInnerUp", 0.7), ("eyeWide", 0.8), ("jawOpen", 0.2)], ("block", "blend")),
];

/// The T-pose body below the head: `(bone, parent, offset from the parent, metres)`; `neck` is
/// FLAME's `global` joint, placed where the head has it.
const BODY: [(&str, &str, [f32; 3]); 15] = [
    ("hips", "", [0.0, -0.55, 0.0]),
    ("spine", "hips", [0.0, 0.1, 0.0]),
    ("chest", "spine", [0.0, 0.15, 0.0]),
    ("leftUpperLeg", "hips", [0.09, -0.05, 0.0]),
    ("leftLowerLeg", "leftUpperLeg", [0.0, -0.42, 0.0]),
    ("leftFoot", "leftLowerLeg", [0.0, -0.4, 0.0]),
    ("rightUpperLeg", "hips", [-0.09, -0.05, 0.0]),
    ("rightLowerLeg", "rightUpperLeg", [0.0, -0.42, 0.0]),
    ("rightFoot", "rightLowerLeg", [0.0, -0.4, 0.0]),
    ("leftUpperArm", "chest", [0.17, 0.22, 0.0]),
    ("leftLowerArm", "leftUpperArm", [0.28, 0.0, 0.0]),
    ("leftHand", "leftLowerArm", [0.25, 0.0, 0.0]),
    ("rightUpperArm", "chest", [-0.17, 0.22, 0.0]),
    ("rightLowerArm", "rightUpperArm", [-0.28, 0.0, 0.0]),
    ("rightHand", "rightLowerArm", [-0.25, 0.0, 0.0]),
];

/// The head's joints as humanoid bones.
const HEAD_BONES: [(&str, &str); 5] = [("neck", "global"), ("head", "neck"), ("jaw", "jaw"), ("leftEye", "eye_L"), ("rightEye", "eye_R")];

/// Morph indices and weights of `recipe` (ARKit names, one name meaning both sides where the
/// head has `…Left`/`…Right`).
fn binds(head: &HeadModel, node: usize, recipe: &[(&str, f32)]) -> Result<Vec<Value>> {
    let mut out = Vec::new();
    for &(shape, w) in recipe {
        let sides: Vec<String> = if head.expression.index(shape).is_some() {
            vec![shape.to_string()]
        } else {
            vec![format!("{shape}Left"), format!("{shape}Right")]
        };
        for s in sides {
            let i = head.expression.index(&s).with_context(|| format!("the head has no `{s}`"))?;
            out.push(json!({"node": node, "index": i, "weight": w}));
        }
    }
    Ok(out)
}

fn expression(binds: Vec<Value>, blink: &str, mouth: &str) -> Value {
    json!({"morphTargetBinds": binds, "isBinary": false, "overrideBlink": blink, "overrideLookAt": "none", "overrideMouth": mouth})
}

/// The avatar as `.vrm` bytes.
pub fn avatar_vrm(head: &HeadModel) -> Result<Vec<u8>> {
    let mut h = head.clone();
    h.shape = Basis::empty(head.vertex_count());
    // a VRM (and ARKit) neutral face has its lips together; the MakeHuman head's rest parts
    // them: the closure solved on the head (`visemes::closure`) is its base mesh
    for (shape, w) in crate::visemes::closure(head)? {
        let i = head.expression.index(&shape).with_context(|| format!("the head has no `{shape}`"))?;
        h.template.scaled_add(w, &head.expression.data.index_axis(ndarray::Axis(0), i));
    }
    let glb = voca::export::head_glb(&h)?;
    let mut failure = None;
    let out = voca::vrm::edit_glb_json(&glb, |root| {
        if let Err(e) = add_vrm(root, &h) {
            failure = Some(e);
        }
    })?;
    match failure {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

fn add_vrm(root: &mut Value, head: &HeadModel) -> Result<()> {
    let nodes = root["nodes"].as_array().context("no nodes")?.clone();
    let index_of = |name: &str| nodes.iter().position(|n| n["name"] == name).with_context(|| format!("the head has no node `{name}`"));
    let mesh_node = nodes.iter().position(|n| n.get("mesh").is_some()).context("the head has no mesh node")?;
    let global = index_of("global")?;
    let at = |i: usize| -> [f32; 3] {
        let t = &nodes[i]["translation"];
        [0, 1, 2].map(|k| t[k].as_f64().unwrap_or(0.0) as f32)
    };
    let g = at(global);

    // the body: bones only, the chest holding the head's `global` joint where it is
    let mut new_nodes = nodes.clone();
    let mut bones: Vec<(String, usize)> = Vec::new();
    let mut world: Vec<(String, [f32; 3])> = Vec::new();
    for (bone, parent, offset) in BODY {
        let base = if parent.is_empty() { g } else { world.iter().find(|(n, _)| n == parent).map(|(_, p)| *p).context("parent first")? };
        let p = [base[0] + offset[0], base[1] + offset[1], base[2] + offset[2]];
        world.push((bone.to_string(), p));
        let i = new_nodes.len();
        // the root's translation is its place; every other bone's, its offset from its parent
        new_nodes.push(json!({"name": bone, "translation": if parent.is_empty() { p } else { offset }}));
        if !parent.is_empty() {
            let pi = bones.iter().find(|(n, _)| n == parent).map(|(_, i)| *i).context("parent node")?;
            let children = new_nodes[pi].as_object_mut().context("node")?.entry("children").or_insert(json!([]));
            children.as_array_mut().context("children")?.push(json!(i));
        }
        bones.push((bone.to_string(), i));
    }
    let chest = bones.iter().find(|(n, _)| n == "chest").map(|(_, i)| *i).context("chest")?;
    let chest_at = world.iter().find(|(n, _)| n == "chest").map(|(_, p)| *p).context("chest")?;
    new_nodes[chest]
        .as_object_mut()
        .context("node")?
        .entry("children")
        .or_insert(json!([]))
        .as_array_mut()
        .context("children")?
        .push(json!(global));
    new_nodes[global]["translation"] = json!([g[0] - chest_at[0], g[1] - chest_at[1], g[2] - chest_at[2]]);
    root["nodes"] = Value::Array(new_nodes);
    let hips = bones[0].1;
    let scene = root["scene"].as_u64().unwrap_or(0) as usize;
    let roots = root["scenes"][scene]["nodes"].as_array_mut().context("no scene nodes")?;
    for r in roots.iter_mut() {
        if r.as_u64() == Some(global as u64) {
            *r = json!(hips);
        }
    }

    let mut human = serde_json::Map::new();
    for (bone, i) in &bones {
        human.insert(bone.clone(), json!({"node": i}));
    }
    for (bone, joint) in HEAD_BONES {
        human.insert(bone.to_string(), json!({"node": index_of(joint)?}));
    }

    // expressions
    let mut preset = serde_json::Map::new();
    for (name, ovr) in MOUTH {
        let recipe = RECIPES.iter().find(|(n, _)| *n == ovr).map(|(_, r)| *r).context("an OVR recipe")?;
        preset.insert(name.into(), expression(binds(head, mesh_node, recipe)?, "none", "none"));
    }
    preset.insert("blink".into(), expression(binds(head, mesh_node, &[("eyeBlink", 1.0)])?, "none", "none"));
    preset.insert("blinkLeft".into(), expression(binds(head, mesh_node, &[("eyeBlinkLeft", 1.0)])?, "none", "none"));
    preset.insert("blinkRight".into(), expression(binds(head, mesh_node, &[("eyeBlinkRight", 1.0)])?, "none", "none"));
    for (name, recipe, (blink, mouth)) in EMOTIONS {
        preset.insert(name.into(), expression(binds(head, mesh_node, recipe)?, blink, mouth));
    }
    preset.insert("neutral".into(), expression(Vec::new(), "none", "none"));
    let mut custom = serde_json::Map::new();
    for (i, name) in head.expression.names.iter().enumerate() {
        custom.insert(name.clone(), expression(vec![json!({"node": mesh_node, "index": i, "weight": 1.0})], "none", "none"));
    }
    if custom.len() != 52 {
        bail!("the head has {} expression shapes, not ARKit's 52", custom.len());
    }

    // the eyes look from between them, in the head bone's frame
    let e = at(index_of("eye_L")?);
    let range = |deg: f32| json!({"inputMaxValue": deg, "outputScale": deg});
    let vrm = json!({
        "specVersion": "1.0",
        "meta": {
            "name": "voca default head",
            "version": env!("CARGO_PKG_VERSION"),
            "authors": ["bevy_voca contributors (head and skin from MakeHuman, CC0)"],
            "copyrightInformation": "CC0-1.0: the MakeHuman hm08 base mesh and ARKit face units of the anny 0.6.2 wheel, cut and rigged by voca-head-build",
            "licenseUrl": "https://vrm.dev/licenses/1.0/",
            "avatarPermission": "everyone",
            "allowExcessivelyViolentUsage": true,
            "allowExcessivelySexualUsage": false,
            "commercialUsage": "corporation",
            "allowPoliticalOrReligiousUsage": true,
            "allowAntisocialOrHateUsage": false,
            "creditNotation": "unnecessary",
            "allowRedistribution": true,
            "modification": "allowModificationRedistribution",
            "otherLicenseUrl": "https://creativecommons.org/publicdomain/zero/1.0/"
        },
        "humanoid": {"humanBones": human},
        "firstPerson": {"meshAnnotations": [{"node": mesh_node, "type": "auto"}]},
        "lookAt": {
            "offsetFromHeadBone": [0.0, e[1], e[2]],
            "type": "bone",
            "rangeMapHorizontalInner": range(35.0),
            "rangeMapHorizontalOuter": range(35.0),
            "rangeMapVerticalDown": range(30.0),
            "rangeMapVerticalUp": range(25.0)
        },
        "expressions": {"preset": preset, "custom": custom}
    });
    root["extensions"] = json!({"VRMC_vrm": vrm});
    root["extensionsUsed"] = json!(["VRMC_vrm"]);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_avatar_reads_back_with_every_preset_and_the_humanoid() {
        let head = HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/heads/default.vhead")).unwrap();
        let bytes = avatar_vrm(&head).unwrap();
        let a = voca::vrm::VrmAvatar::from_bytes(&bytes).unwrap();
        for p in voca::vrm::PRESETS.iter().filter(|p| !p.starts_with("look")) {
            assert!(a.expression(p).is_some_and(|e| e.preset), "preset {p}");
        }
        assert_eq!(a.expressions.iter().filter(|e| !e.preset).count(), 52);
        assert_eq!(a.bone("head"), Some("neck"));
        assert_eq!(a.bone("neck"), Some("global"));
        assert_eq!(a.bone("leftEye"), Some("eye_L"));
        assert_eq!(a.human_bones.len(), 20);
        // aa opens the jaw; happy smiles; the custom jawOpen is the head's jawOpen alone
        let jaw = head.expression.index("jawOpen").unwrap();
        let m = a.morph_weights(&[("aa", 1.0)]);
        assert!(m.iter().any(|w| w.index == jaw && w.weight == 0.5), "{m:?}");
        let m = a.morph_weights(&[("jawOpen", 0.7)]);
        assert_eq!(m.iter().filter(|w| w.weight != 0.0).count(), 1);
        // at rest the lips are together, as on a VRM or ARKit neutral face
        let mut h = head.clone();
        for (shape, w) in crate::visemes::closure(&head).unwrap() {
            let i = head.expression.index(&shape).unwrap();
            h.template.scaled_add(w, &head.expression.data.index_axis(ndarray::Axis(0), i));
        }
        let (rest, sealed) = (head.lip_gap(&head.template).unwrap(), h.lip_gap(&h.template).unwrap());
        assert!(sealed < 0.5e-3 && rest > sealed + 1e-3, "rest gap {:.2} mm, sealed {:.2} mm", rest * 1e3, sealed * 1e3);
    }
}
