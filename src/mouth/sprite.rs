//! 2D characters: a sprite whose mouth is a frame of a texture atlas, one frame per Rhubarb
//! shape.

use bevy::prelude::*;
use voca::visemes::{ExtendedShapes, MouthShape};

use super::state::{MouthSource, MouthState};
use crate::assets::{HeadAsset, VocaModelAsset};
use crate::line::{FaceCode, SpeechClock};
use crate::line::{Plays, Speaker};
use crate::style::SpeakingStyle;

/// A 2D mouth: Rhubarb's shape of the line, as a texture-atlas index.
///
/// Put it and a [`crate::VoiceLine`] on a sprite entity. Each frame [`SpriteMouth::index`]
/// becomes `frames[shape]` for the mouth's shape (A…X in [`MouthShape::ALL`] order; shapes
/// left out of `extended` fall back as in Rhubarb: G → B, H → C, X → A), and with the `sprite`
/// feature the entity's `Sprite` shows that atlas frame.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(SpeakingStyle, SpeechClock, FaceCode, Speaker, MouthState, MouthSource)]
pub struct SpriteMouth {
    /// The VOCA model.
    pub model: Handle<VocaModelAsset>,
    /// The model's head (its lip landmarks give the mouth's measures).
    pub head: Handle<HeadAsset>,
    /// The atlas frame of each shape, A…F, G, H, X.
    pub frames: [usize; 9],
    /// Which extended shapes the sheet has.
    #[reflect(ignore)]
    pub extended: ExtendedShapes,
    /// The atlas frame shown now.
    pub index: usize,
}

impl SpriteMouth {
    /// A mouth whose sheet has the nine shapes in order A…X, and whose lines run through
    /// `model` on its head `head`.
    pub fn new(model: Handle<VocaModelAsset>, head: Handle<HeadAsset>) -> Self {
        SpriteMouth { model, head, frames: [0, 1, 2, 3, 4, 5, 6, 7, 8], extended: ExtendedShapes::default(), index: 8 }
    }

    /// The built-in default model and head ([`crate::embedded`]).
    #[cfg(feature = "embedded-assets")]
    pub fn builtin(assets: &AssetServer) -> Self {
        SpriteMouth::new(assets.load(crate::embedded::MODEL), assets.load(crate::embedded::HEAD))
    }

    /// The frame of a shape.
    pub fn frame(&self, shape: MouthShape) -> usize {
        self.frames[shape.restricted(self.extended) as usize]
    }
}

pub(crate) fn describe_sprite_mouths(mut mouths: Query<(&SpriteMouth, &mut Speaker, &mut MouthSource), Changed<SpriteMouth>>) {
    for (m, mut speaker, mut source) in &mut mouths {
        if speaker.model.as_ref() != Some(&m.model) || !matches!(&speaker.plays, Plays::Codes(h) if *h == m.head) {
            *speaker = Speaker { model: Some(m.model.clone()), plays: Plays::Codes(m.head.clone()) };
        }
        if source.model.as_ref() != Some(&m.model) || source.head.as_ref() != Some(&m.head) {
            *source = MouthSource { model: Some(m.model.clone()), head: Some(m.head.clone()) };
        }
    }
}

#[cfg(feature = "sprite")]
type SpriteOf = Option<&'static mut Sprite>;
#[cfg(not(feature = "sprite"))]
type SpriteOf = ();

pub(crate) fn write_sprites(mut mouths: Query<(&mut SpriteMouth, &MouthState, SpriteOf), Without<crate::line::Unseen>>) {
    #[allow(unused_variables)]
    for (mut m, state, sprite) in &mut mouths {
        let index = m.frame(state.shape);
        if m.index != index {
            m.index = index;
        }
        #[cfg(feature = "sprite")]
        if let Some(mut sprite) = sprite
            && let Some(atlas) = sprite.texture_atlas.as_mut()
            && atlas.index != index
        {
            atlas.index = index;
        }
    }
}
