//! The events of a voice line, sent to the head's entity, and the one place a line fails.

use std::sync::Arc;

use bevy::prelude::*;

use super::components::LineState;
use crate::error::SpeechError;

/// A line's motion is ready (a streamed line's: its first frames) and it can be spoken.
#[derive(EntityEvent, Reflect, Clone, Debug)]
pub struct SpeechReady {
    /// The talking head.
    pub entity: Entity,
    /// Length of the line, seconds (infinite for a stream whose end is not known yet).
    pub duration: f32,
}

/// A head started speaking a line.
#[derive(EntityEvent, Reflect, Clone, Debug)]
pub struct SpeechStarted {
    /// The talking head.
    pub entity: Entity,
}

/// A head finished a line.
#[derive(EntityEvent, Reflect, Clone, Debug)]
pub struct SpeechFinished {
    /// The talking head.
    pub entity: Entity,
}

/// A line or a face could not be used; the face stays neutral and the game goes on.
#[derive(EntityEvent, Reflect, Clone, Debug)]
#[reflect(opaque)]
pub struct SpeechFailed {
    /// The talking head.
    pub entity: Entity,
    /// Why.
    pub error: Arc<SpeechError>,
}

/// Logs a failure of `entity`'s line or face and sends [`SpeechFailed`]: the one place a
/// failure is reported.
pub(crate) fn report(commands: &mut Commands, entity: Entity, error: impl Into<Arc<SpeechError>>) -> Arc<SpeechError> {
    let error = error.into();
    warn!("talking head {entity}: {error}; the face stays neutral");
    commands.trigger(SpeechFailed { entity, error: error.clone() });
    error
}

/// Fails `entity`'s line: reported, and its state set.
pub(crate) fn fail_line(commands: &mut Commands, entity: Entity, state: &mut LineState, error: impl Into<Arc<SpeechError>>) {
    *state = LineState::failed(report(commands, entity, error));
}
