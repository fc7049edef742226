//! How the parts of a head look: glTF metallic-roughness materials, optionally textured.
//!
//! A head file may carry one [`Material`] per part and PNG textures by name (stored as
//! `textures/<name>.png` members). Parts without a stored material get one chosen by their name
//! ([`Material::for_part_name`]), so older heads and FLAME models still render sensibly.

use serde::{Deserialize, Serialize};

/// The look of one part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// The part this material is for.
    pub part: String,
    /// Base colour, linear RGBA; multiplies the texture when there is one.
    pub base_color: [f32; 4],
    /// Perceptual roughness, 0 (mirror) to 1.
    pub roughness: f32,
    /// Metallic factor (0 for everything on a head).
    #[serde(default)]
    pub metallic: f32,
    /// A texture of the head (`HeadModel::textures`) over the part's texture coordinates:
    /// sRGB base colour.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub texture: Option<String>,
    /// Alpha cut-off (glTF's `alphaMode: MASK`): where the texture's alpha times the base
    /// colour's is below it the surface is not drawn (strand cards: lashes, brows). `None`:
    /// opaque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_cutoff: Option<f32>,
    /// Drawn from both sides (thin cards seen from behind).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub double_sided: bool,
}

/// sRGB (0–1) to linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

impl Material {
    /// A material for a part chosen by its name (skin, eyes, iris, pupil, teeth, gums, tongue,
    /// mouth interior, lashes and brows).
    pub fn for_part_name(name: &str) -> Material {
        let n = name.to_ascii_lowercase();
        let has = |words: &[&str]| words.iter().any(|w| n.contains(w));
        let (srgb, roughness): ([f32; 3], f32) = if has(&["pupil"]) {
            ([0.02, 0.02, 0.02], 0.1)
        } else if has(&["iris"]) {
            ([0.30, 0.42, 0.55], 0.15)
        } else if has(&["eye"]) && !has(&["lash", "brow", "lid"]) {
            ([0.93, 0.91, 0.88], 0.15)
        } else if has(&["teeth", "tooth"]) {
            ([0.93, 0.91, 0.84], 0.3)
        } else if has(&["tongue"]) {
            ([0.76, 0.39, 0.40], 0.5)
        } else if has(&["gum"]) {
            ([0.80, 0.45, 0.46], 0.5)
        } else if has(&["mouth", "interior", "cavity", "throat"]) {
            ([0.30, 0.09, 0.09], 0.8)
        } else if has(&["lash", "brow", "hair", "beard"]) {
            ([0.18, 0.12, 0.08], 0.7)
        } else {
            // a light skin tone
            ([0.87, 0.68, 0.57], 0.55)
        };
        Material::srgb(name, srgb, roughness)
    }

    /// An opaque, untextured, non-metallic material of an sRGB colour.
    pub fn srgb(part: &str, srgb: [f32; 3], roughness: f32) -> Material {
        Material {
            part: part.to_string(),
            base_color: [srgb_to_linear(srgb[0]), srgb_to_linear(srgb[1]), srgb_to_linear(srgb[2]), 1.0],
            roughness,
            metallic: 0.0,
            texture: None,
            alpha_cutoff: None,
            double_sided: false,
        }
    }
}
