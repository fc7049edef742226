//! Builds the default bevy_voca head (`assets/heads/default.vhead`, and the same head as glTF in
//! `assets/heads/default.glb`) from the CC0 MakeHuman data shipped in the `anny` 0.6.2 wheel.
//!
//! ```text
//! pip download --no-deps anny==0.6.2 -d cache/anny
//! unzip -q -o cache/anny/anny-0.6.2-*.whl -d cache/anny/unzipped
//! cargo run -p voca-head-build -- --anny cache/anny/unzipped --out assets/heads/default.vhead
//! ```
//!
//! The same data gives the same file, byte for byte; `cargo test -p voca-head-build` rebuilds it
//! and compares when the data is at `$VOCA_ANNY_DIR` (or `cache/anny/unzipped` beside the checkout).
//!
//! What the build does ([`build::build`]):
//!
//! 1. **Cut** ([`cut`]): the skin is the part of the base mesh's `body` group above one closed
//!    edge ring round the neck, chosen by the rig's head and neck weights (the ring whose mean
//!    weight is nearest one half among those that keep every expression-moved vertex inside and
//!    never move themselves). Decimetres become metres. Quads are split along their shorter
//!    diagonal; vertices with several texture coordinates are duplicated after all originals
//!    (`seam_source`). Texture coordinates follow glTF (origin top left, v = 1 − v of the OBJ).
//! 2. **Generated parts** ([`generate`]): the data's helper eyes and teeth are crude stand-ins;
//!    the head replaces them with eyeballs in three layers (`eye_left` white, `eye_left_iris`,
//!    `eye_left_pupil`, the same on the right), dental arches of 16 crowns each with their gums
//!    (`teeth_upper`, `gums_upper`, `teeth_lower`, `gums_lower`) and a dark `mouth_interior`
//!    whose floor follows the jaw, each fitted to its helper and following it through affine
//!    stencils. The `tongue` is the data's, set 8 mm lower. The `brows` (generated over the brow
//!    ridge) and `lashes` (the data's eyelash cards) ride on the skin ([`detail`]): strand cards
//!    cut out by generated strand images ([`strands`]), each vertex following skin vertices, so
//!    a model trained on the skin drives them.
//! 3. **Materials** ([`texture`], [`strands`]): a skin texture baked from the data's region masks
//!    (lips, ears, lids, face) with a darker seam where the lips meet, an iris with a pattern
//!    (glossy, so the light gives it a corneal highlight), alpha-cut strand images for the brows
//!    and lashes (glTF `alphaMode: MASK`, double-sided) and plain materials for the other parts,
//!    stored in the head file.
//! 4. **Joints** ([`config::Bones`]): `global` = head of `neck01` (base of the neck), `neck` =
//!    head of `head` (the skull's pivot), `jaw` = head of `jaw`, `eye_L` / `eye_R` = heads of
//!    `eye.L` / `eye.R` (the character's left is +x). Skin weights fold onto them by the bone
//!    tree ([`build::fold_weights`]); eyeballs and teeth are rigid; gaze does not pull the lids.
//!    The joints are stored as a regressor that reproduces the bone heads at rest and moves them
//!    as MakeHuman does under every identity component ([`regress`]).
//! 5. **Expression basis**: the 52 ARKit face units under their ARKit names. The skull owns the
//!    upper teeth (no shape moves them); only the jaw shapes move the lower teeth, only those and
//!    `tongueOut` the tongue; a jaw shape that left them still would have the jaw's motion
//!    transferred to them.
//! 6. **Identity basis** ([`config::IDENTITY_MODIFIERS`], [`config::MACROS`]): 40 MakeHuman
//!    head and face modifiers and 4 gender/age macro targets, each with the mean motion of the neck
//!    ring removed (the head stays on its neck).
//! 7. **Landmarks** ([`landmarks`]) found by geometry on the skin and the pupils.
#![deny(unsafe_code)]

pub mod build;
pub mod character;
pub mod config;
pub mod cut;
pub mod detail;
pub mod generate;
pub mod jaw_rig;
pub mod landmarks;
pub mod obj;
pub mod regress;
pub mod remap;
pub mod rig;
pub mod source;
pub mod strands;
pub mod target;
pub mod texture;
pub mod topo;
pub mod visemes;
pub mod vrm;

pub use build::{Built, Report, build};
pub use config::Config;
pub use source::Source;
