//! VRM 1.0 avatars: the `VRMC_vrm` extension of a `.vrm` (a glTF binary) read as its
//! expressions, humanoid bones and look-at settings, and the expressions' weights turned into
//! morph-target weights as the VRM 1.0 specification (and `@pixiv/three-vrm`) applies them.
//!
//! An expression (`aa`, `blink`, `happy`, a custom one) binds morph targets of mesh nodes with
//! weights 0…1. Each frame a weight per expression goes in; out come the nodes' morph weights:
//!
//! - a binary expression shows fully above 0.5 and not at all below (after overrides: not at all
//!   unless its weight survives them whole);
//! - an expression that overrides the blink, look-at or mouth group (`overrideBlink` …) takes
//!   from that group's expressions (`blink blinkLeft blinkRight`; `lookUp lookDown lookLeft
//!   lookRight`; `aa ih ou ee oh`): all of it while it shows (`block`) or its weight (`blend`); the
//!   group's multiplier is 1 less the sum of what all expressions take, at least 0;
//! - a morph target's weight is the sum over its binds of bind weight × expression weight.
//!
//! Bind weights outside 0…1 (the specification's range), binds of nodes or morph targets the
//! file lacks, and a humanoid without a `head` are errors that say so.
//!
//! VRM 0.x avatars (the `VRM` extension) are refused with an error that says so.
//!
//! ```no_run
//! let avatar = voca::vrm::VrmAvatar::from_bytes(&std::fs::read("avatar.vrm")?)?;
//! let morphs = avatar.morph_weights(&[("aa", 0.8), ("happy", 0.5)]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The VRM 1.0 mouth expressions, in the order [`crate::visemes::VRM`] gives their weights.
pub const MOUTH: [&str; 5] = ["aa", "ih", "ou", "ee", "oh"];
/// The blink expressions.
pub const BLINK: [&str; 3] = ["blink", "blinkLeft", "blinkRight"];
/// The look-at expressions.
pub const LOOK: [&str; 4] = ["lookUp", "lookDown", "lookLeft", "lookRight"];
/// The emotion presets.
pub const EMOTIONS: [&str; 6] = ["happy", "angry", "sad", "relaxed", "surprised", "neutral"];
/// Every preset expression name of VRM 1.0.
pub const PRESETS: [&str; 18] = [
    "happy",
    "angry",
    "sad",
    "relaxed",
    "surprised",
    "aa",
    "ih",
    "ou",
    "ee",
    "oh",
    "blink",
    "blinkLeft",
    "blinkRight",
    "lookUp",
    "lookDown",
    "lookLeft",
    "lookRight",
    "neutral",
];

/// Why a `.vrm` could not be read.
#[derive(Debug, thiserror::Error)]
pub enum VrmError {
    /// Not a glTF file (binary or JSON).
    #[error("not a glTF file: {0}")]
    NotGltf(String),
    /// A glTF file without the `VRMC_vrm` extension.
    #[error("no VRMC_vrm extension: this glTF file is not a VRM 1.0 avatar")]
    NotVrm,
    /// A VRM 0.x avatar (the `VRM` extension).
    #[error(
        "a VRM 0.x avatar (the `VRM` extension): only VRM 1.0 (`VRMC_vrm`) is read; convert it with UniVRM or the VRM add-on for Blender"
    )]
    Vrm0,
    /// A `specVersion` other than 1.0.
    #[error("VRMC_vrm specVersion `{0}` (1.0 is read)")]
    Version(String),
    /// The extension does not follow the schema.
    #[error("VRMC_vrm does not follow the VRM 1.0 schema: {0}")]
    Schema(String),
    /// A bind or bone names a node or morph target the file does not have.
    #[error("{0}")]
    Reference(String),
}

/// How an expression overrides a group of others.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Override {
    /// Leaves the group alone.
    #[default]
    None,
    /// Silences the group while the expression shows at all.
    Block,
    /// Takes its own weight from the group.
    Blend,
}

impl Override {
    fn amount(self, weight: f32) -> f32 {
        match self {
            Override::None => 0.0,
            Override::Block => {
                if weight > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Override::Blend => weight,
        }
    }
}

/// One morph target an expression moves.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct MorphTargetBind {
    /// The glTF node whose mesh has the target.
    pub node: usize,
    /// The morph target's index in that mesh.
    pub index: usize,
    /// The target's weight at a full expression, 0…1.
    pub weight: f32,
}

/// A VRM expression (material binds are not read).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(rename_all = "camelCase")]
pub struct Expression {
    /// The morph targets it moves.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub morph_target_binds: Vec<MorphTargetBind>,
    /// Shown fully above 0.5, not at all below.
    #[serde(default)]
    pub is_binary: bool,
    /// How it overrides the blink expressions.
    #[serde(default)]
    pub override_blink: Override,
    /// How it overrides the look-at expressions.
    #[serde(default)]
    pub override_look_at: Override,
    /// How it overrides the mouth expressions.
    #[serde(default)]
    pub override_mouth: Override,
}

impl Expression {
    /// An expression of `binds` `(node, morph index, weight)` with no overrides.
    pub fn of(binds: impl IntoIterator<Item = (usize, usize, f32)>) -> Self {
        Expression {
            morph_target_binds: binds.into_iter().map(|(node, index, weight)| MorphTargetBind { node, index, weight }).collect(),
            ..Default::default()
        }
    }

    fn output(&self, weight: f32) -> f32 {
        if self.is_binary { if weight > 0.5 { 1.0 } else { 0.0 } } else { weight }
    }
}

/// An expression and its name.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedExpression {
    /// Its name (`aa`, `happy`, or a custom one).
    pub name: String,
    /// Whether it is one of the [`PRESETS`].
    pub preset: bool,
    /// The expression.
    pub expression: Expression,
}

/// How the eyes follow a look-at target.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum LookAtKind {
    /// The eye bones turn.
    #[default]
    Bone,
    /// The look expressions show.
    Expression,
}

/// A look-at range map: input angles up to `input_max_value` degrees map linearly to
/// 0…`output_scale` (degrees for bones, a weight for expressions).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(rename_all = "camelCase")]
pub struct RangeMap {
    /// The largest input angle, degrees.
    pub input_max_value: f32,
    /// The output at that angle.
    pub output_scale: f32,
}

impl Default for RangeMap {
    fn default() -> Self {
        RangeMap { input_max_value: 90.0, output_scale: 10.0 }
    }
}

impl RangeMap {
    /// The output for `angle` degrees (≥ 0).
    pub fn map(&self, angle: f32) -> f32 {
        self.output_scale * (angle / self.input_max_value.max(0.01)).clamp(0.0, 1.0)
    }
}

/// The look-at settings.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
#[serde(rename_all = "camelCase")]
pub struct LookAt {
    /// Where the eyes are, from the head bone, metres.
    #[serde(default)]
    pub offset_from_head_bone: [f32; 3],
    /// Bones or expressions.
    #[serde(default, rename = "type")]
    pub kind: LookAtKind,
    /// Looking inward (towards the nose).
    #[serde(default)]
    pub range_map_horizontal_inner: RangeMap,
    /// Looking outward; also both sides of the look expressions.
    #[serde(default)]
    pub range_map_horizontal_outer: RangeMap,
    /// Looking down.
    #[serde(default)]
    pub range_map_vertical_down: RangeMap,
    /// Looking up.
    #[serde(default)]
    pub range_map_vertical_up: RangeMap,
}

impl LookAt {
    /// The look expressions' weights for a gaze `yaw` (degrees, positive to the avatar's left)
    /// and `pitch` (degrees, positive up), as `@pixiv/three-vrm` sets them.
    pub fn expression_weights(&self, yaw: f32, pitch: f32) -> [(&'static str, f32); 4] {
        let (up, down) =
            if pitch > 0.0 { (self.range_map_vertical_up.map(pitch), 0.0) } else { (0.0, self.range_map_vertical_down.map(-pitch)) };
        let (left, right) =
            if yaw > 0.0 { (self.range_map_horizontal_outer.map(yaw), 0.0) } else { (0.0, self.range_map_horizontal_outer.map(-yaw)) };
        [("lookUp", up), ("lookDown", down), ("lookLeft", left), ("lookRight", right)]
    }
}

/// A morph target's weight this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MorphWeight {
    /// The glTF node whose mesh has the target.
    pub node: usize,
    /// The morph target's index.
    pub index: usize,
    /// Its weight.
    pub weight: f32,
}

/// A VRM 1.0 avatar's expressions, humanoid bones and look-at settings, with the names of the
/// glTF nodes they refer to.
#[derive(Clone, Debug, PartialEq)]
pub struct VrmAvatar {
    /// `meta.name`.
    pub name: String,
    /// `meta.licenseUrl`.
    pub license_url: String,
    /// The expressions, presets first, each group in file order.
    pub expressions: Vec<NamedExpression>,
    /// Humanoid bone name (`head`, `leftEye`, …) → glTF node.
    pub human_bones: BTreeMap<String, usize>,
    /// The look-at settings.
    pub look_at: LookAt,
    /// Every glTF node's name, as Bevy names the node's entity (`GltfNode{i}` when unnamed).
    pub node_names: Vec<String>,
    /// The number of morph targets of every node's mesh (0 for a node without one).
    pub morph_counts: Vec<usize>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawVrm {
    spec_version: String,
    #[serde(default)]
    meta: RawMeta,
    humanoid: RawHumanoid,
    #[serde(default)]
    expressions: RawExpressions,
    #[serde(default)]
    look_at: LookAt,
}

#[derive(Deserialize, Default)]
#[serde(rename_all = "camelCase")]
struct RawMeta {
    #[serde(default)]
    name: String,
    #[serde(default)]
    license_url: String,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawHumanoid {
    human_bones: BTreeMap<String, RawBone>,
}

#[derive(Deserialize)]
struct RawBone {
    node: usize,
}

#[derive(Deserialize, Default)]
struct RawExpressions {
    #[serde(default)]
    preset: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    custom: serde_json::Map<String, serde_json::Value>,
}

impl VrmAvatar {
    /// Reads a `.vrm` (glTF binary) or a `.gltf` JSON file with the `VRMC_vrm` extension.
    pub fn from_bytes(bytes: &[u8]) -> Result<VrmAvatar, VrmError> {
        let json = if bytes.starts_with(b"glTF") { crate::baked::split_glb(bytes).map_err(VrmError::NotGltf)?.0 } else { bytes };
        let root: serde_json::Value = serde_json::from_slice(json).map_err(|e| VrmError::NotGltf(e.to_string()))?;
        VrmAvatar::from_gltf_json(&root)
    }

    /// Reads the extension of a parsed glTF document.
    pub fn from_gltf_json(root: &serde_json::Value) -> Result<VrmAvatar, VrmError> {
        if !root.is_object() || root.get("asset").is_none() {
            return Err(VrmError::NotGltf("no `asset` object".into()));
        }
        let ext = root.get("extensions");
        let Some(vrm) = ext.and_then(|e| e.get("VRMC_vrm")) else {
            return Err(if ext.and_then(|e| e.get("VRM")).is_some() { VrmError::Vrm0 } else { VrmError::NotVrm });
        };
        let raw: RawVrm = serde_json::from_value(vrm.clone()).map_err(|e| VrmError::Schema(e.to_string()))?;
        if raw.spec_version != "1.0" && raw.spec_version != "1.0-beta" {
            return Err(VrmError::Version(raw.spec_version));
        }
        let empty = Vec::new();
        let nodes = root.get("nodes").and_then(|n| n.as_array()).unwrap_or(&empty);
        let meshes = root.get("meshes").and_then(|n| n.as_array()).unwrap_or(&empty);
        let node_names: Vec<String> = nodes
            .iter()
            .enumerate()
            .map(|(i, n)| n.get("name").and_then(|s| s.as_str()).map_or_else(|| format!("GltfNode{i}"), str::to_string))
            .collect();
        let morph_counts: Vec<usize> = nodes
            .iter()
            .map(|n| {
                let mesh = n.get("mesh").and_then(|m| m.as_u64()).and_then(|m| meshes.get(m as usize));
                let prim = mesh.and_then(|m| m.get("primitives")).and_then(|p| p.get(0));
                prim.and_then(|p| p.get("targets")).and_then(|t| t.as_array()).map_or(0, Vec::len)
            })
            .collect();
        let mut expressions = Vec::new();
        for (group, preset) in [(&raw.expressions.preset, true), (&raw.expressions.custom, false)] {
            for (name, value) in group {
                let expression: Expression =
                    serde_json::from_value(value.clone()).map_err(|e| VrmError::Schema(format!("expression `{name}`: {e}")))?;
                for b in &expression.morph_target_binds {
                    let count = morph_counts.get(b.node).copied();
                    match count {
                        None => return Err(VrmError::Reference(format!("expression `{name}` binds node {}, of {}", b.node, nodes.len()))),
                        Some(c) if b.index >= c => {
                            return Err(VrmError::Reference(format!(
                                "expression `{name}` binds morph target {} of node {} (`{}`), which has {c}",
                                b.index, b.node, node_names[b.node]
                            )));
                        }
                        _ => {}
                    }
                    // the specification's range (VRM 0.x used 0…100; a converter that forgot to
                    // scale them is caught here)
                    if !(0.0..=1.0).contains(&b.weight) {
                        return Err(VrmError::Schema(format!("expression `{name}`: a bind weight of {}, outside 0…1", b.weight)));
                    }
                }
                expressions.push(NamedExpression { name: name.clone(), preset, expression });
            }
        }
        let mut human_bones = BTreeMap::new();
        for (bone, b) in raw.humanoid.human_bones {
            if b.node >= nodes.len() {
                return Err(VrmError::Reference(format!("humanoid bone `{bone}` is node {}, of {}", b.node, nodes.len())));
            }
            human_bones.insert(bone, b.node);
        }
        if !human_bones.contains_key("head") {
            return Err(VrmError::Schema("the humanoid has no `head` bone".into()));
        }
        Ok(VrmAvatar {
            name: raw.meta.name,
            license_url: raw.meta.license_url,
            expressions,
            human_bones,
            look_at: raw.look_at,
            node_names,
            morph_counts,
        })
    }

    /// The expression called `name`.
    pub fn expression(&self, name: &str) -> Option<&NamedExpression> {
        self.expressions.iter().find(|e| e.name == name)
    }

    /// The node name of humanoid bone `bone` (`head`, `neck`, `jaw`, `leftEye`, `rightEye`, …).
    pub fn bone(&self, bone: &str) -> Option<&str> {
        self.human_bones.get(bone).map(|&n| self.node_names[n].as_str())
    }

    /// Every node an expression binds, sorted, once each.
    pub fn bound_nodes(&self) -> Vec<usize> {
        let mut n: Vec<usize> = self.expressions.iter().flat_map(|e| e.expression.morph_target_binds.iter().map(|b| b.node)).collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// The morph weights of every target an expression binds, for the expression weights
    /// `weights` (`(name, weight)`, each clamped to 0…1, a NaN as 0; unknown names are ignored, a
    /// name given twice counts once, the last), with the specification's binary and override rules. Targets no expression binds are
    /// not listed; listed targets start from 0.
    pub fn morph_weights(&self, weights: &[(&str, f32)]) -> Vec<MorphWeight> {
        let weight_of = |name: &str| {
            weights.iter().rev().find(|(n, _)| *n == name).map_or(0.0, |(_, w)| if w.is_finite() { w.clamp(0.0, 1.0) } else { 0.0 })
        };
        let output: Vec<f32> = self.expressions.iter().map(|e| e.expression.output(weight_of(&e.name))).collect();
        let (mut blink, mut look, mut mouth) = (1.0f32, 1.0f32, 1.0f32);
        for (e, w) in self.expressions.iter().zip(&output) {
            blink -= e.expression.override_blink.amount(*w);
            look -= e.expression.override_look_at.amount(*w);
            mouth -= e.expression.override_mouth.amount(*w);
        }
        let mut sums: BTreeMap<(usize, usize), f32> = BTreeMap::new();
        for (e, w) in self.expressions.iter().zip(&output) {
            let name = e.name.as_str();
            let mut m = 1.0;
            if BLINK.contains(&name) {
                m *= blink.max(0.0);
            }
            if LOOK.contains(&name) {
                m *= look.max(0.0);
            }
            if MOUTH.contains(&name) {
                m *= mouth.max(0.0);
            }
            let mut actual = w * m;
            if e.expression.is_binary && actual < 1.0 {
                actual = 0.0;
            }
            for b in &e.expression.morph_target_binds {
                *sums.entry((b.node, b.index)).or_insert(0.0) += b.weight * actual;
            }
        }
        sums.into_iter().map(|((node, index), weight)| MorphWeight { node, index, weight }).collect()
    }
}

/// Rewrites the JSON chunk of a `.glb` through `edit`, keeping its BIN chunk as it is (how a
/// glTF binary becomes a `.vrm`: add the `VRMC_vrm` extension and the humanoid's nodes).
pub fn edit_glb_json(glb: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Result<Vec<u8>, VrmError> {
    let (json, bin) = crate::baked::split_glb(glb).map_err(VrmError::NotGltf)?;
    let mut root: serde_json::Value = serde_json::from_slice(json).map_err(|e| VrmError::NotGltf(e.to_string()))?;
    edit(&mut root);
    let mut text = serde_json::to_vec(&root).map_err(|e| VrmError::NotGltf(e.to_string()))?;
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(bin);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn avatar(expressions: serde_json::Value) -> VrmAvatar {
        let doc = serde_json::json!({
            "asset": {"version": "2.0"},
            "nodes": [{"name": "Body", "mesh": 0}, {"name": "Head"}],
            "meshes": [{"primitives": [{"attributes": {}, "targets": [{}, {}, {}, {}]}]}],
            "extensions": {"VRMC_vrm": {
                "specVersion": "1.0",
                "meta": {"name": "toy", "licenseUrl": "https://vrm.dev/licenses/1.0/"},
                "humanoid": {"humanBones": {"head": {"node": 1}}},
                "expressions": expressions
            }}
        });
        VrmAvatar::from_gltf_json(&doc).unwrap()
    }

    fn weight(m: &[MorphWeight], index: usize) -> f32 {
        m.iter().find(|w| w.index == index).map_or(0.0, |w| w.weight)
    }

    #[test]
    fn expressions_sum_on_shared_targets_and_overrides_take_from_their_group() {
        let a = avatar(serde_json::json!({
            "preset": {
                "aa": {"morphTargetBinds": [{"node": 0, "index": 0, "weight": 1.0}, {"node": 0, "index": 2, "weight": 0.5}]},
                "blink": {"morphTargetBinds": [{"node": 0, "index": 1, "weight": 1.0}]},
                "happy": {"morphTargetBinds": [{"node": 0, "index": 2, "weight": 0.8}], "overrideMouth": "blend", "overrideBlink": "block"},
                "surprised": {"morphTargetBinds": [{"node": 0, "index": 3, "weight": 1.0}], "isBinary": true}
            },
            "custom": {"wink": {"morphTargetBinds": [{"node": 0, "index": 1, "weight": 0.5}]}}
        }));
        assert_eq!(a.bone("head"), Some("Head"));
        assert_eq!(a.expressions.iter().filter(|e| e.preset).count(), 4);
        let m = a.morph_weights(&[("aa", 0.8), ("blink", 1.0)]);
        assert_eq!((weight(&m, 0), weight(&m, 1), weight(&m, 2)), (0.8, 1.0, 0.4));
        // happy 0.25 blends the mouth down to 0.75 of itself, and blocks the blink
        let m = a.morph_weights(&[("aa", 0.8), ("blink", 1.0), ("happy", 0.25)]);
        assert!((weight(&m, 0) - 0.6).abs() < 1e-6 && weight(&m, 1) == 0.0);
        assert!((weight(&m, 2) - (0.3 + 0.2)).abs() < 1e-6, "{m:?}");
        // a custom expression is no blink: not blocked
        let m = a.morph_weights(&[("wink", 1.0), ("happy", 0.25)]);
        assert_eq!(weight(&m, 1), 0.5);
        // binary: all or nothing
        assert_eq!(weight(&a.morph_weights(&[("surprised", 0.4)]), 3), 0.0);
        assert_eq!(weight(&a.morph_weights(&[("surprised", 0.6)]), 3), 1.0);
        // every bound target is listed, from 0; a NaN weight is none
        assert_eq!(a.morph_weights(&[("aa", f32::NAN)]).len(), 4);
        assert!(a.morph_weights(&[]).iter().all(|w| w.weight == 0.0));
    }

    #[test]
    fn bad_avatars_are_errors_that_say_what_is_wrong() {
        let doc = |vrm: serde_json::Value| serde_json::json!({"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {}, "targets": [{}]}]}], "extensions": vrm});
        let head = serde_json::json!({"head": {"node": 0}});
        assert!(matches!(VrmAvatar::from_gltf_json(&doc(serde_json::json!({"VRM": {}}))), Err(VrmError::Vrm0)));
        assert!(matches!(VrmAvatar::from_gltf_json(&doc(serde_json::json!({}))), Err(VrmError::NotVrm)));
        let v = |e: serde_json::Value| {
            doc(serde_json::json!({"VRMC_vrm": {"specVersion": "1.0", "humanoid": {"humanBones": head}, "expressions": e}}))
        };
        let e = VrmAvatar::from_gltf_json(&v(
            serde_json::json!({"preset": {"aa": {"morphTargetBinds": [{"node": 0, "index": 3, "weight": 1.0}]}}}),
        ));
        assert!(matches!(&e, Err(VrmError::Reference(m)) if m.contains("GltfNode0") && m.contains("has 1")), "{e:?}");
        let e = VrmAvatar::from_gltf_json(&v(
            serde_json::json!({"preset": {"aa": {"morphTargetBinds": [{"node": 5, "index": 0, "weight": 1.0}]}}}),
        ));
        assert!(matches!(e, Err(VrmError::Reference(_))));
        let e = VrmAvatar::from_gltf_json(&v(serde_json::json!({"preset": {"aa": {"isBinary": "yes"}}})));
        assert!(matches!(e, Err(VrmError::Schema(_))));
        let e = VrmAvatar::from_gltf_json(&v(
            serde_json::json!({"preset": {"aa": {"morphTargetBinds": [{"node": 0, "index": 0, "weight": 100.0}]}}}),
        ));
        assert!(matches!(&e, Err(VrmError::Schema(m)) if m.contains("outside 0…1")), "{e:?}");
        let bad = doc(serde_json::json!({"VRMC_vrm": {"specVersion": "0.9", "humanoid": {"humanBones": head}}}));
        assert!(matches!(VrmAvatar::from_gltf_json(&bad), Err(VrmError::Version(_))));
        assert!(matches!(VrmAvatar::from_bytes(b"glTF\x02\0\0\0"), Err(VrmError::NotGltf(_))));
        assert!(matches!(VrmAvatar::from_bytes(b"{\"asset\": 1"), Err(VrmError::NotGltf(_))));
        assert!(matches!(VrmAvatar::from_bytes(b"[]"), Err(VrmError::NotGltf(_))));
    }

    #[test]
    fn look_expressions_follow_the_outer_range_map() {
        let l = LookAt {
            kind: LookAtKind::Expression,
            range_map_horizontal_outer: RangeMap { input_max_value: 20.0, output_scale: 1.0 },
            range_map_vertical_up: RangeMap { input_max_value: 10.0, output_scale: 1.0 },
            range_map_vertical_down: RangeMap { input_max_value: 10.0, output_scale: 0.5 },
            ..Default::default()
        };
        assert_eq!(l.expression_weights(10.0, 5.0), [("lookUp", 0.5), ("lookDown", 0.0), ("lookLeft", 0.5), ("lookRight", 0.0)]);
        assert_eq!(l.expression_weights(-40.0, -20.0), [("lookUp", 0.0), ("lookDown", 0.5), ("lookLeft", 0.0), ("lookRight", 1.0)]);
    }
}
