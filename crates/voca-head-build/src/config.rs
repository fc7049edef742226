//! What the default head is made of: parts, bones, expression shapes and identity components.

use anyhow::Result;

use crate::source::Source;

pub use voca::head::ARKIT_52;

use crate::generate::EyeLayer;

/// The iris colour, sRGB: the mean of MakeHuman's `IrisMajorColor` and `IrisMinorColor`
/// (`mpfb2/settings/eye_settings.default.json`, linear (0.184, 0.485, 0.913) and (0.114,
/// 0.159, 0.407); sRGB (0.42, 0.60, 0.83)), darkened by a quarter: the procedural eye shades
/// its iris with fibres and a dark limbal ring that a plain colour does not have.
pub const IRIS_SRGB: [f32; 3] = [0.30, 0.45, 0.64];

/// The iris texture's size in pixels ([`crate::strands::iris`]).
pub const IRIS_TEXTURE: usize = 256;

/// The brows' hair colour, sRGB: a dark brown.
pub const BROW_SRGB: [f32; 3] = [0.13, 0.085, 0.055];

/// The lashes' colour, sRGB: near black, a little brown.
pub const LASH_SRGB: [f32; 3] = [0.035, 0.027, 0.024];

/// The shapes that move the lower jaw (and so the lower teeth and the tongue).
pub const JAW_SHAPES: [&str; 4] = ["jawOpen", "jawForward", "jawLeft", "jawRight"];

/// How a part is skinned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skinning {
    /// The rig's weights folded onto the five joints; vertices without weights go to `fallback`.
    Fold {
        /// Joint for vertices the rig leaves unweighted.
        fallback: usize,
    },
    /// Everything on one joint.
    Rigid(usize),
    /// Between the skull (`neck`) and the `jaw` by each vertex's share of the jaw's motion (the
    /// generated mouth interior).
    JawBlend,
}

/// Geometry made by [`crate::generate`] instead of taken from the mesh, fitted to the part's
/// helper groups and following them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Generate {
    /// One layer of an eyeball fitted to a helper eye.
    Eye(crate::generate::EyeLayer),
    /// A dental arch fitted to a helper row of teeth (`upper` or lower).
    Teeth {
        /// The upper row.
        upper: bool,
    },
    /// The gum of a dental arch.
    Gums {
        /// The upper row.
        upper: bool,
    },
    /// The mouth interior round the helpers `[upper teeth, lower teeth, tongue]`.
    MouthInterior,
    /// Both brows, over the eyes of the helpers `[left eye, right eye]`, riding on the skin
    /// ([`crate::detail::brow`]).
    Brows,
    /// The lash cards of the helper groups (upper lids' groups end in `-2`, lower lids' in `-1`;
    /// a `-l-` group is the left eye's), riding on the skin ([`crate::detail::lashes`]); the
    /// last two groups are the left and right helper eyes.
    Lashes,
}

/// One material part of the head.
#[derive(Clone, Debug)]
pub struct PartSpec {
    /// Part name in the head file.
    pub name: String,
    /// Mesh groups that make it up (the skin is cut from its group instead); for a generated
    /// part, the helper groups it is fitted to and follows.
    pub groups: Vec<String>,
    /// Generated geometry instead of the groups' own.
    pub generate: Option<Generate>,
    /// Skinning rule.
    pub skinning: Skinning,
    /// The only expression shapes allowed to move this part (`None`: any). Displacements of
    /// other shapes are dropped, so a rigid part has one owner for each motion.
    pub moved_by: Option<Vec<String>>,
    /// Whether the part must follow `jawOpen` (the jaw motion is transferred to it when the
    /// shape leaves it still).
    pub follows_jaw: bool,
    /// Material: sRGB base colour and roughness (`None`: chosen by the part's name), and whether
    /// the skin texture colours it.
    pub look: Option<([f32; 3], f32)>,
    /// A shift of a part taken from the mesh, metres: its vertices are moved and then follow
    /// the part's own motion through affine stencils (the tongue sits lower than the data has
    /// it).
    pub offset: Option<[f64; 3]>,
}

/// The rig bones the five joints are taken from.
#[derive(Clone, Debug)]
pub struct Bones {
    /// The base of the neck: its head is the `global` joint; it and everything below it carry
    /// the head and neck (the cut's weights).
    pub neck_base: String,
    /// The head bone: its head, the skull's pivot on the neck, is the `neck` joint.
    pub head: String,
    /// The jaw bone: its head is the `jaw` joint.
    pub jaw: String,
    /// The character's left eye (+x): its head is `eye_L`.
    pub eye_left: String,
    /// The character's right eye: its head is `eye_R`.
    pub eye_right: String,
}

/// One identity component: a weighted sum of modifier targets.
#[derive(Clone, Debug)]
pub struct IdentitySpec {
    /// Component name.
    pub name: String,
    /// `(target path below the targets folder, weight)`.
    pub terms: Vec<(String, f64)>,
}

/// Everything that defines the build.
#[derive(Clone, Debug)]
pub struct Config {
    /// Display name of the head.
    pub name: String,
    /// Provenance written to the head file.
    pub source: String,
    /// Licence written to the head file.
    pub license: String,
    /// Units of the mesh in metres (MakeHuman works in decimetres).
    pub scale: f64,
    /// The mesh group of the body surface the skin is cut from.
    pub skin_group: String,
    /// The parts after the skin, in file order.
    pub parts: Vec<PartSpec>,
    /// The rig bones.
    pub bones: Bones,
    /// Expression shapes (face units), in order.
    pub expressions: Vec<String>,
    /// Identity components, in order.
    pub identity: Vec<IdentitySpec>,
    /// Size of the baked skin texture in pixels (0: no texture; [`crate::texture`]).
    pub texture_size: usize,
    /// Mesh groups inside the head that the head leaves out although face shapes move them.
    pub left_out: Vec<String>,
}

/// Joint indices, in `voca::head::JOINT_NAMES` order.
pub mod joint {
    /// `global`.
    pub const GLOBAL: usize = 0;
    /// `neck`.
    pub const NECK: usize = 1;
    /// `jaw`.
    pub const JAW: usize = 2;
    /// `eye_L`.
    pub const EYE_L: usize = 3;
    /// `eye_R`.
    pub const EYE_R: usize = 4;
}

/// MakeHuman modifier categories of the identity basis, `(group, category)`. Each becomes one
/// component named after the category: (positive − negative) / 2 for a two-sided modifier, so
/// +1 and −1 approximate the modifier's ends; a one-sided one is its target. Left and right
/// targets are applied together (a symmetric change). Translations of the whole head are left
/// out; they are not identity.
pub const IDENTITY_MODIFIERS: [(&str, &str); 40] = [
    ("head", "head-age-decr-incr"),
    ("head", "head-angle-in-out"),
    ("head", "head-fat-decr-incr"),
    ("head", "head-scale-depth-decr-incr"),
    ("head", "head-scale-horiz-decr-incr"),
    ("head", "head-scale-vert-decr-incr"),
    ("head", "head-back-scale-depth-decr-incr"),
    ("head", "head-oval"),
    ("head", "head-round"),
    ("head", "head-square"),
    ("forehead", "forehead-scale-vert-decr-incr"),
    ("forehead", "forehead-temple-decr-incr"),
    ("eyebrows", "eyebrows-trans-down-up"),
    ("eyebrows", "eyebrows-angle-down-up"),
    ("eyes", "eye-scale-decr-incr"),
    ("eyes", "eye-trans-in-out"),
    ("eyes", "eye-trans-down-up"),
    ("eyes", "eye-height2-decr-incr"),
    ("eyes", "eye-bag-decr-incr"),
    ("nose", "nose-scale-horiz-decr-incr"),
    ("nose", "nose-scale-vert-decr-incr"),
    ("nose", "nose-scale-depth-decr-incr"),
    ("nose", "nose-trans-down-up"),
    ("nose", "nose-hump-decr-incr"),
    ("nose", "nose-point-width-decr-incr"),
    ("nose", "nose-nostrils-width-decr-incr"),
    ("mouth", "mouth-scale-horiz-decr-incr"),
    ("mouth", "mouth-scale-vert-decr-incr"),
    ("mouth", "mouth-upperlip-volume-decr-incr"),
    ("mouth", "mouth-lowerlip-volume-decr-incr"),
    ("mouth", "mouth-angles-down-up"),
    ("mouth", "mouth-cupidsbow-decr-incr"),
    ("chin", "chin-prominent-decr-incr"),
    ("chin", "chin-width-decr-incr"),
    ("chin", "chin-height-decr-incr"),
    ("chin", "chin-prognathism-decr-incr"),
    ("cheek", "cheek-bones-decr-incr"),
    ("cheek", "cheek-volume-decr-incr"),
    ("ears", "ear-scale-decr-incr"),
    ("ears", "ear-flap-decr-incr"),
];

/// Macro components: MakeHuman's gender × age targets, each the mean over its three ethnic
/// variants (`macrodetails/{african,asian,caucasian}-<gender>-<age>`). Weights combine as in
/// MakeHuman's macro blending: a 30-year-old woman is about 0.9 `macro-female-young` +
/// 0.1 `macro-female-old`.
pub const MACROS: [(&str, &str); 4] = [("female", "young"), ("male", "young"), ("female", "old"), ("male", "old")];

impl Config {
    /// The default head from the anny wheel: [`Config::base`] plus the identity components of
    /// [`IDENTITY_MODIFIERS`] and [`MACROS`], resolved through the data's `target.json`.
    pub fn anny(src: &Source) -> Result<Config> {
        let mut cfg = Config::base();
        for (group, cat) in IDENTITY_MODIFIERS {
            let targets = src.category(group, cat)?;
            let two_sided = targets.iter().any(|t| t.1 < 0.0);
            let terms = targets.into_iter().map(|(p, sign)| (p, if two_sided { sign * 0.5 } else { sign })).collect();
            cfg.identity.push(IdentitySpec { name: cat.to_string(), terms });
        }
        for (gender, age) in MACROS {
            let terms = ["african", "asian", "caucasian"].iter().map(|e| (format!("macrodetails/{e}-{gender}-{age}"), 1.0 / 3.0)).collect();
            cfg.identity.push(IdentitySpec { name: format!("macro-{gender}-{age}"), terms });
        }
        Ok(cfg)
    }

    /// Parts, bones and expression shapes of the MakeHuman base mesh, with no identity basis.
    pub fn base() -> Config {
        use joint::*;
        let s = |x: &str| x.to_string();
        let part = |name: &str, groups: &[&str], skinning, moved_by: Option<Vec<String>>, follows_jaw| PartSpec {
            name: s(name),
            groups: groups.iter().map(|g| s(g)).collect(),
            generate: None,
            skinning,
            moved_by,
            follows_jaw,
            look: None,
            offset: None,
        };
        let generated = |spec: PartSpec, g: Generate, look: Option<([f32; 3], f32)>| PartSpec { generate: Some(g), look, ..spec };
        let jaw: Vec<String> = JAW_SHAPES.iter().map(|x| s(x)).collect();
        let mut tongue = jaw.clone();
        tongue.push(s("tongueOut"));
        let mut parts = Vec::new();
        // eyeballs turn with their joints only (their rig weights also touch the lid bones); each
        // is three generated layers fitted to the helper eye, coloured after MakeHuman's
        // procedural eye material (eye_settings.default.json: white, iris, pupil)
        for (side, group, j) in [("eye_left", "helper-l-eye", EYE_L), ("eye_right", "helper-r-eye", EYE_R)] {
            let eye = part(side, &[group], Skinning::Rigid(j), None, false);
            parts.push(generated(eye.clone(), Generate::Eye(EyeLayer::Sclera), Some(([0.92, 0.90, 0.88], 0.12))));
            parts.push(generated(
                PartSpec { name: format!("{side}_iris"), ..eye.clone() },
                Generate::Eye(EyeLayer::Iris),
                Some((IRIS_SRGB, 0.22)),
            ));
            parts.push(generated(
                PartSpec { name: format!("{side}_pupil"), ..eye },
                Generate::Eye(EyeLayer::Pupil),
                Some(([0.015, 0.015, 0.02], 0.22)),
            ));
        }
        // the upper teeth and gum are part of the skull and no expression moves them
        let upper = part("teeth_upper", &["helper-upper-teeth"], Skinning::Rigid(NECK), Some(vec![]), false);
        parts.push(generated(upper.clone(), Generate::Teeth { upper: true }, Some(([0.93, 0.91, 0.84], 0.25))));
        parts.push(generated(
            PartSpec { name: s("gums_upper"), ..upper },
            Generate::Gums { upper: true },
            Some(([0.78, 0.42, 0.43], 0.45)),
        ));
        let lower = part("teeth_lower", &["helper-lower-teeth", "helper-upper-teeth"], Skinning::Rigid(JAW), Some(jaw.clone()), true);
        parts.push(generated(lower.clone(), Generate::Teeth { upper: false }, Some(([0.93, 0.91, 0.84], 0.25))));
        parts.push(generated(
            PartSpec { name: s("gums_lower"), ..lower },
            Generate::Gums { upper: false },
            Some(([0.78, 0.42, 0.43], 0.45)),
        ));
        // the data's tongue fills the mouth up to the lips' line: it rests 8 mm lower and 3 mm
        // further back, behind the lower teeth, so an open mouth shows teeth, tongue and the
        // dark interior rather than a wall of tongue
        parts.push(PartSpec {
            look: Some(([0.72, 0.36, 0.37], 0.45)),
            offset: Some([0.0, -0.008, -0.003]),
            ..part("tongue", &["helper-tongue"], Skinning::Fold { fallback: JAW }, Some(tongue), true)
        });
        // the mouth interior: dark, its floor with the jaw
        parts.push(generated(
            part("mouth_interior", &["helper-upper-teeth", "helper-lower-teeth", "helper-tongue"], Skinning::JawBlend, Some(jaw), true),
            Generate::MouthInterior,
            Some(([0.16, 0.045, 0.045], 0.85)),
        ));
        // brows and lashes: strand cards cut out by generated strand images, riding on the
        // skin (their vertices follow skin vertices, so a model trained on the skin drives
        // them); the lashes are the data's eyelash cards, the brows generated over the brow ridge
        parts.push(generated(
            part("brows", &["helper-l-eye", "helper-r-eye"], Skinning::Fold { fallback: NECK }, None, false),
            Generate::Brows,
            Some((BROW_SRGB, 1.0)),
        ));
        parts.push(generated(
            part(
                "lashes",
                &[
                    "helper-l-eyelashes-2",
                    "helper-l-eyelashes-1",
                    "helper-r-eyelashes-2",
                    "helper-r-eyelashes-1",
                    "helper-l-eye",
                    "helper-r-eye",
                ],
                Skinning::Fold { fallback: NECK },
                None,
                false,
            ),
            Generate::Lashes,
            Some((LASH_SRGB, 1.0)),
        ));
        Config {
            name: s("default"),
            source: s("MakeHuman hm08 base mesh, standard rig and skin weights (anny/data/mpfb2) and ARKit face units \
                 (anny/data/faceunits01) from the anny 0.6.2 wheel; head and neck cut and converted by voca-head-build"),
            license: s("CC0-1.0"),
            scale: 0.1,
            skin_group: s("body"),
            parts,
            // global: neck01 (base of the neck); neck: head (the skull's pivot on the top of the
            // neck); jaw: jaw (at the jaw hinge); eye_L / eye_R: eye.L / eye.R (eyeball centres;
            // MakeHuman's .L is the character's left, +x)
            bones: Bones { neck_base: s("neck01"), head: s("head"), jaw: s("jaw"), eye_left: s("eye.L"), eye_right: s("eye.R") },
            expressions: ARKIT_52.iter().map(|x| s(x)).collect(),
            identity: Vec::new(),
            texture_size: 1024,
            left_out: Vec::new(),
        }
    }
}
