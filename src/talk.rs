//! Talking heads: voice lines become codes on the async compute pool, a clock follows the
//! audio, and the face is written as morph-target weights.
//!
//! The face of a head in the model's topology is built from the head file: one mesh per part
//! (skin, eyes, teeth…) with the model's 50 decoder columns as morph targets, then the
//! decoder's bias and the head's identity shapes, all driven by one shared [`MorphWeights`]
//! on the [`TalkingHead`] entity. The base mesh is the template, so all-zero weights are the
//! neutral face.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use bevy::asset::{RenderAssetUsages, UntypedAssetId};
use bevy::mesh::morph::{MeshMorphWeights, MorphAttributes, MorphWeights};
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use bevy_kira_audio::{AudioInstance, AudioSource, PlaybackState};
use voca::anim::CodeClip;
use voca::audio::{AudioClip, AudioOptions};
use voca::features::{SpeechEncoder, encoder_by_name};
use voca::net::FrameWindows;

use crate::SpeakingStyle;
use crate::assets::{BakedClip, HeadAsset, VocaModelAsset};

/// How fast a face blends to and from neutral, seconds.
pub const BLEND_SECONDS: f32 = 0.15;
/// How fast a change of [`SpeakingStyle`] is blended in, seconds.
pub const STYLE_BLEND_SECONDS: f32 = 0.3;

/// A head that talks: which model and head to use. Spawning it alone is enough; the other
/// components are filled in.
///
/// A head that speaks only baked `.glb` lines ([`BakedLine`]) needs no model: leave `model` as
/// `Handle::default()` and its face is built from the bake's own morph targets. Curve files
/// need the model for its decoder.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
#[require(SpeakingStyle, FaceShape, SpeechClock, FaceCode, HeadPose, Transform, Visibility)]
pub struct TalkingHead {
    /// The network (`Handle::default()`: none, for heads that speak only baked lines).
    pub model: Handle<VocaModelAsset>,
    /// The head (must be in the model's topology).
    pub head: Handle<HeadAsset>,
}

/// Identity coefficients of the head's shape basis (missing ones are zero).
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct FaceShape {
    /// One coefficient per identity component.
    pub coefficients: Vec<f32>,
}

/// Head pose and gaze on the head's joints (FLAME's global, neck, jaw and eyes), relative to
/// the rest pose. A `None` leaves that joint alone, so user code or a Bevy animation can drive
/// it instead; the plugin never writes a joint whose field is `None`.
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct HeadPose {
    /// Rotation of the whole head and neck (the `global` joint).
    pub global: Option<Quat>,
    /// Rotation of the head on the neck (the `neck` joint).
    pub neck: Option<Quat>,
    /// Jaw rotation. Heads in the model's topology open the jaw through the decoder (one owner
    /// for each motion), so leave this `None` for them unless a game wants extra jaw motion.
    pub jaw: Option<Quat>,
    /// A point in world space both eyes look at (clamped to [`MAX_GAZE_RADIANS`] from rest).
    pub gaze: Option<Vec3>,
}

/// Largest eye rotation away from rest, radians (about 35°).
pub const MAX_GAZE_RADIANS: f32 = 0.61;

/// The joint entities of a built head, in `voca::head::JOINT_NAMES` order, with their rest
/// positions in the head's space.
#[derive(Component, Clone, Debug)]
pub struct FaceJoints {
    /// `global`, `neck`, `jaw`, `eye_L`, `eye_R`.
    pub entities: [Entity; voca::head::NUM_JOINTS],
    /// Rest positions, metres, in the head entity's space.
    pub rest: [Vec3; voca::head::NUM_JOINTS],
}

/// The voice line a head speaks. Insert or replace it to start a line; remove it to stop.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct VoiceLine {
    /// The sound (WAV, OGG, MP3 or FLAC through bevy_kira_audio).
    pub audio: Handle<AudioSource>,
    /// The playing instance whose position drives the face; without one the clock runs on
    /// game time (or is set by hand).
    pub instance: Option<Handle<AudioInstance>>,
}

/// The baked motion of a head's [`VoiceLine`] (a `.glb` or a `.vcurve` curve file from
/// `voca bake`, loaded as a [`BakedClip`]): with it the line plays from the bake, with no
/// inference. The clock, the events, the blend to neutral, pose and idle life are those of an
/// inferred line.
///
/// A [`TalkingHead`] plays bakes of the model's code targets (`voca bake line.wav -o line.glb`)
/// made on a head of its topology, with no model; code curves (`-o line.vcurve`) play through
/// its model's decoder (the model must be set; it is not run). An [`crate::arkit::ArkitFace`]
/// plays bakes and curves made with `--targets arkit`, with no model. A baked line speaks in
/// the style it was baked in ([`SpeakingStyle`] does not change it), except curves baked with
/// `--all-styles`, which keep all 8. Insert or replace it together with the [`VoiceLine`].
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct BakedLine(pub Handle<BakedClip>);

/// Where a head is in its voice line, seconds. Follows the audio instance when there is one.
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct SpeechClock {
    /// Position in the line, seconds.
    pub time: f32,
    /// Whether the clock advances with game time (when no audio instance drives it).
    pub running: bool,
}

/// The code written to the face this frame: the style mix of the clip at the clock time,
/// blended with neutral.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct FaceCode {
    /// The 50-d code (empty until a line is ready, and for baked ARKit lines).
    pub code: Vec<f32>,
    /// The weights of a baked ARKit line at the clock, in the bake's target order (empty for
    /// lines with codes).
    pub arkit: Vec<f32>,
    /// 0 (neutral) to 1 (speaking).
    pub activity: f32,
    /// The style mix in use, moving toward [`SpeakingStyle`] over [`STYLE_BLEND_SECONDS`]
    /// (empty until first used).
    pub style: Vec<f32>,
}

/// The motion of a line that is ready to be spoken.
#[derive(Clone, Debug)]
pub enum LineClip {
    /// Codes of all 8 styles (inferred, or a baked line of the model's code targets, whose
    /// styles are all the baked mix).
    Codes(Arc<CodeClip>),
    /// A baked line of ARKit weights, for an [`crate::arkit::ArkitFace`].
    Arkit(Arc<voca::baked::BakedClip>),
}

impl LineClip {
    /// Length of the line, seconds.
    pub fn duration(&self) -> f32 {
        match self {
            LineClip::Codes(c) => c.duration,
            LineClip::Arkit(b) => b.duration,
        }
    }

    /// The codes, for lines that have them.
    pub fn codes(&self) -> Option<&Arc<CodeClip>> {
        match self {
            LineClip::Codes(c) => Some(c),
            LineClip::Arkit(_) => None,
        }
    }
}

/// State of a head's current line.
#[derive(Component, Clone, Debug, Default)]
pub enum LineState {
    /// Waiting for assets or inference.
    #[default]
    Waiting,
    /// The line's motion is ready.
    Ready {
        /// The clip.
        clip: LineClip,
        /// Whether `SpeechStarted` was sent.
        started: bool,
        /// Whether `SpeechFinished` was sent.
        finished: bool,
    },
    /// The line cannot be spoken; the face stays neutral.
    Failed(String),
}

/// A line's codes are computed and it can be spoken.
#[derive(EntityEvent, Clone, Debug)]
pub struct SpeechReady {
    /// The talking head.
    pub entity: Entity,
    /// Length of the line, seconds.
    pub duration: f32,
}

/// A head started speaking a line.
#[derive(EntityEvent, Clone, Debug)]
pub struct SpeechStarted {
    /// The talking head.
    pub entity: Entity,
}

/// A head finished a line.
#[derive(EntityEvent, Clone, Debug)]
pub struct SpeechFinished {
    /// The talking head.
    pub entity: Entity,
}

/// A line or head could not be used; the face stays neutral and the game goes on.
#[derive(EntityEvent, Clone, Debug)]
pub struct SpeechFailed {
    /// The talking head.
    pub entity: Entity,
    /// Why.
    pub reason: String,
}

type ClipKey = (AssetId<AudioSource>, AssetId<VocaModelAsset>);

/// Computed clips per (sound, model), shared by every head speaking the same line, and the
/// inference tasks still running.
#[derive(Resource, Default)]
pub struct ClipCache {
    ready: HashMap<ClipKey, Result<Arc<CodeClip>, String>>,
    pending: HashMap<ClipKey, Task<Result<CodeClip, String>>>,
    /// Baked lines as played, per baked clip.
    baked: HashMap<AssetId<BakedClip>, LineClip>,
    encoders: EncoderCache,
    /// Seconds from request to ready, of the clips computed so far.
    pub ready_seconds: Vec<f32>,
    started: HashMap<ClipKey, Instant>,
}

impl ClipCache {
    /// Number of clips computed (or failed).
    pub fn len(&self) -> usize {
        self.ready.len()
    }
    /// Whether nothing has been computed.
    pub fn is_empty(&self) -> bool {
        self.ready.is_empty()
    }
    /// Number of inference tasks running.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// The speech encoders loaded so far (shared with the tasks).
    pub(crate) fn encoders(&self) -> EncoderCache {
        self.encoders.clone()
    }
}

/// Marks a head whose face meshes have been built (or could not be).
#[derive(Component, Clone, Debug, Default)]
pub struct FaceBuilt {
    /// Morph targets per mesh: 50 code columns, the decoder bias, identity shapes.
    pub targets: usize,
    /// Identity components that are morph targets.
    pub identity: usize,
    /// Index of the left-eye blink target (the right eye's follows), if the head has them.
    pub blink: Option<usize>,
    /// Where the face's code targets came from (`None`: no face could be built).
    pub source: Option<FaceSource>,
    /// The face's mesh entities.
    pub parts: Vec<Entity>,
}

/// Where a face's 50 code targets and bias come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaceSource {
    /// The model's decoder.
    Model(AssetId<VocaModelAsset>),
    /// The morph targets of a baked line (by [`BakedClip::fingerprint`]), for a head without
    /// a model.
    Baked(u64),
    /// No decoder could be had (no model, and the baked line is broken or does not fit): the
    /// head's neutral face, rebuilt once a baked line that fits arrives.
    Neutral,
}

/// The frames of a kira sound (shared, not copied) and the range of them it plays.
fn sound_frames(source: &AudioSource) -> (Arc<[bevy_kira_audio::prelude::Frame]>, std::ops::Range<usize>, u32) {
    let data = &source.sound;
    let n = data.frames.len();
    let range = data.slice.map_or(0..n, |(a, b)| a.min(n)..b.min(n));
    (data.frames.clone(), range, data.sample_rate)
}

/// Interleaved stereo samples of a range of kira frames.
fn interleave(frames: &[bevy_kira_audio::prelude::Frame]) -> Vec<f32> {
    frames.iter().flat_map(|f| [f.left, f.right]).collect()
}

/// Whether an asset's load has failed (missing file, bad data).
pub(crate) fn load_failed(assets: &AssetServer, id: UntypedAssetId) -> bool {
    load_error(assets, id).is_some()
}

/// Why an asset's load failed, if it did.
fn load_error(assets: &AssetServer, id: UntypedAssetId) -> Option<String> {
    match assets.get_load_state(id) {
        Some(bevy::asset::LoadState::Failed(e)) => Some(e.to_string()),
        _ => None,
    }
}

/// Whether a handle names no asset (`Handle::default()`).
pub(crate) fn is_unset<A: Asset>(handle: &Handle<A>) -> bool {
    handle.id() == AssetId::default()
}

/// Whether a bake's code targets are the model's decoder columns (every 7th vertex compared).
fn decoder_matches(model: &voca::net::VocaModel, bake: &voca::baked::BakedClip) -> bool {
    let dec = model.decoder();
    let n = bake.vertex_count();
    if dec.in_features != voca::CODE_DIM || dec.out_features != n * 3 || bake.deltas.dim().0 != voca::CODE_DIM {
        return false;
    }
    (0..n).step_by(7).all(|v| {
        (0..voca::CODE_DIM).all(|t| (0..3).all(|k| (dec.weight[(v * 3 + k) * voca::CODE_DIM + t] - bake.deltas[[t, v, k]]).abs() <= 1e-6))
    })
}

/// A bake as a line to play: code bakes become a code clip whose 8 styles are all the baked mix.
fn baked_line_clip(bake: &Arc<voca::baked::BakedClip>) -> LineClip {
    match bake.targets {
        voca::export::MorphTargets::Code => {
            // a curve file of all 8 styles keeps them (the style mixes at run time), else the
            // baked mix fills every style
            let codes = match &bake.styles {
                Some(all) => all.clone(),
                None => ndarray::Array3::from_shape_fn((bake.frames(), voca::NUM_STYLES, voca::CODE_DIM), |(t, _, k)| bake.weights[[t, k]]),
            };
            let mut clip = CodeClip::new(codes, bake.duration);
            clip.fps = bake.fps;
            LineClip::Codes(Arc::new(clip))
        }
        voca::export::MorphTargets::Arkit => LineClip::Arkit(bake.clone()),
    }
}

/// Whether a baked line can be played by this head: `Ok(None)` while assets load, `Err` when
/// it cannot.
#[allow(clippy::too_many_arguments)]
fn check_baked(
    bake: &BakedClip,
    path: &str,
    talking: Option<&TalkingHead>,
    arkit: Option<&crate::arkit::ArkitFace>,
    models: &Assets<VocaModelAsset>,
    heads: &Assets<HeadAsset>,
    assets: &AssetServer,
) -> Result<Option<()>, String> {
    let b = &bake.clip;
    let codes = b.targets == voca::export::MorphTargets::Code;
    if codes && b.names.len() != voca::CODE_DIM {
        return Err(format!("baked line {path} has {} code targets, not the model's {}", b.names.len(), voca::CODE_DIM));
    }
    if let Some(th) = talking {
        if !codes {
            return Err(format!(
                "baked line {path} carries {} ARKit shapes; a TalkingHead plays bakes of the model's code targets \
                 (`voca bake` without `--targets arkit`)",
                b.names.len()
            ));
        }
        if !b.has_targets() {
            // code curves: the model's decoder plays them (loaded, never run)
            if is_unset(&th.model) {
                return Err(format!(
                    "curve file {path} carries no morph targets: a TalkingHead plays it through its model's decoder \
                     (set `model`; no inference runs), or bake the line to .glb"
                ));
            }
            return curves_fit(b, path, &th.model, models, assets);
        }
        let Some(head) = heads.get(&th.head) else { return Ok(None) };
        if b.vertex_count() != head.0.vertex_count() {
            return Err(format!(
                "baked line {path} moves {} vertices (baked on head `{}`) but head `{}` has {}",
                b.vertex_count(),
                b.head,
                head.0.name,
                head.0.vertex_count()
            ));
        }
        if !is_unset(&th.model) {
            if load_failed(assets, th.model.id().untyped()) {
                return Ok(Some(())); // the face is built from the bake instead
            }
            let Some(model) = models.get(&th.model) else { return Ok(None) };
            if !decoder_matches(&model.0, b) {
                return Err(format!(
                    "baked line {path} was not baked with model {:?}: its targets are not the model's decoder",
                    th.model.path()
                ));
            }
        }
    } else if let Some(af) = arkit
        && codes
    {
        if is_unset(&af.model) || load_failed(assets, af.model.id().untyped()) {
            return Err(format!(
                "baked line {path} carries the model's code targets; an ArkitFace plays bakes made with `--targets arkit` \
                 (or needs its model)"
            ));
        }
        if models.get(&af.model).is_none() {
            return Ok(None);
        }
        if !b.has_targets() {
            return curves_fit(b, path, &af.model, models, assets);
        }
    }
    Ok(Some(()))
}

/// Whether code curves were baked with `model`'s decoder: `Ok(None)` while it loads.
fn curves_fit(
    b: &voca::baked::BakedClip,
    path: &str,
    model: &Handle<VocaModelAsset>,
    models: &Assets<VocaModelAsset>,
    assets: &AssetServer,
) -> Result<Option<()>, String> {
    if load_failed(assets, model.id().untyped()) {
        return Err(format!("curve file {path} plays through the model's decoder, but model {:?} could not be loaded", model.path()));
    }
    let Some(m) = models.get(model) else { return Ok(None) };
    if b.decoder != Some(m.0.decoder_fingerprint()) {
        return Err(format!(
            "curve file {path} was baked with another model (decoder {:016x}), not {:?} ({:016x})",
            b.decoder.unwrap_or(0),
            model.path(),
            m.0.decoder_fingerprint()
        ));
    }
    Ok(Some(()))
}

/// The speech encoders loaded so far, by name, shared by the inference tasks.
pub(crate) type EncoderCache = Arc<Mutex<HashMap<String, Arc<dyn SpeechEncoder>>>>;

/// The encoder called `name`, loaded once (on the task that first needs it) and shared after.
pub(crate) fn cached_encoder(encoders: &EncoderCache, name: &str) -> Result<Arc<dyn SpeechEncoder>, String> {
    let cached = encoders.lock().map_err(|_| "encoder cache poisoned".to_string())?.get(name).cloned();
    if let Some(e) = cached {
        return Ok(e);
    }
    let e: Arc<dyn SpeechEncoder> = Arc::from(encoder_by_name(name).map_err(|e| e.to_string())?);
    encoders.lock().map_err(|_| "encoder cache poisoned".to_string())?.insert(name.to_string(), e.clone());
    Ok(e)
}

fn compute_clip(
    frames: Arc<[bevy_kira_audio::prelude::Frame]>,
    range: std::ops::Range<usize>,
    rate: u32,
    max_seconds: f32,
    model: Arc<voca::net::VocaModel>,
    encoders: EncoderCache,
) -> Result<CodeClip, String> {
    let opts = AudioOptions { max_seconds, ..Default::default() };
    let clip = AudioClip::from_interleaved(&interleave(&frames[range]), 2, rate, &opts).map_err(|e| e.to_string())?;
    let encoder = cached_encoder(&encoders, &model.meta().encoder)?;
    let features = encoder.encode(&clip).map_err(|e| e.to_string())?;
    let windows = FrameWindows::from_features(&features);
    let codes = model.codes(&windows).map_err(|e| e.to_string())?;
    Ok(CodeClip::new(codes, clip.duration()))
}

/// Starts inference for new lines, hands finished clips to the heads waiting for them, and
/// readies baked lines.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub(crate) fn run_lines(
    mut commands: Commands,
    mut cache: ResMut<ClipCache>,
    settings: Res<crate::VocaSettings>,
    models: Res<Assets<VocaModelAsset>>,
    head_assets: Res<Assets<HeadAsset>>,
    baked_clips: Res<Assets<BakedClip>>,
    sounds: Option<Res<Assets<AudioSource>>>,
    assets: Res<AssetServer>,
    mut heads: Query<(Entity, AnyOf<(&TalkingHead, &crate::arkit::ArkitFace)>, &VoiceLine, Option<&BakedLine>, &mut LineState)>,
) {
    // finished tasks
    let done: Vec<ClipKey> = cache.pending.keys().copied().collect();
    for key in done {
        let task = cache.pending.get_mut(&key).expect("key from the map");
        if let Some(result) = check_ready(task) {
            cache.pending.remove(&key);
            if let Some(t0) = cache.started.remove(&key) {
                cache.ready_seconds.push(t0.elapsed().as_secs_f32());
            }
            cache.ready.insert(key, result.map(Arc::new));
        }
    }
    for (entity, (talking, arkit), line, baked, mut state) in &mut heads {
        if !matches!(*state, LineState::Waiting) {
            continue;
        }
        let fail = |state: &mut LineState, commands: &mut Commands, reason: String| {
            warn!("talking head {entity}: {reason}; the face stays neutral");
            *state = LineState::Failed(reason.clone());
            commands.trigger(SpeechFailed { entity, reason });
        };
        // a baked line: no model, no inference
        if let Some(baked) = baked {
            let path = baked.0.path().map_or_else(|| format!("{:?}", baked.0.id()), |p| p.to_string());
            if let Some(why) = load_error(&assets, baked.0.id().untyped()) {
                fail(&mut state, &mut commands, format!("baked line {path} could not be loaded: {why}"));
                continue;
            }
            if is_unset(&baked.0) {
                fail(&mut state, &mut commands, "the BakedLine names no baked clip".into());
                continue;
            }
            let Some(bake) = baked_clips.get(&baked.0) else { continue };
            match check_baked(bake, &path, talking, arkit, &models, &head_assets, &assets) {
                Ok(None) => continue,
                Ok(Some(())) => {
                    let clip = cache.baked.entry(baked.0.id()).or_insert_with(|| baked_line_clip(&bake.clip)).clone();
                    commands.trigger(SpeechReady { entity, duration: clip.duration() });
                    *state = LineState::Ready { clip, started: false, finished: false };
                }
                Err(reason) => fail(&mut state, &mut commands, reason),
            }
            continue;
        }
        let Some(model_handle) = talking.map(|t| &t.model).or(arkit.map(|a| &a.model)) else { continue };
        let failed_load = |id: UntypedAssetId| load_failed(&assets, id);
        if failed_load(line.audio.id().untyped()) {
            fail(&mut state, &mut commands, format!("voice line {:?} could not be loaded", line.audio.path()));
            continue;
        }
        if is_unset(model_handle) {
            fail(&mut state, &mut commands, "the head has no model and the line no BakedLine".into());
            continue;
        }
        if failed_load(model_handle.id().untyped()) {
            fail(&mut state, &mut commands, format!("model {:?} could not be loaded", model_handle.path()));
            continue;
        }
        let key = (line.audio.id(), model_handle.id());
        if let Some(result) = cache.ready.get(&key) {
            match result {
                Ok(clip) => {
                    commands.trigger(SpeechReady { entity, duration: clip.duration });
                    *state = LineState::Ready { clip: LineClip::Codes(clip.clone()), started: false, finished: false };
                }
                Err(reason) => fail(&mut state, &mut commands, reason.clone()),
            }
            continue;
        }
        if cache.pending.contains_key(&key) {
            continue;
        }
        let (Some(model), Some(sound)) = (models.get(model_handle), sounds.as_ref().and_then(|s| s.get(&line.audio))) else {
            continue; // still loading
        };
        // only the shared frames are handed over: the copy and conversion run on the task
        let (frames, range, rate) = sound_frames(sound);
        let model = model.0.clone();
        let encoders = cache.encoders.clone();
        let max = settings.max_line_seconds;
        let task = AsyncComputeTaskPool::get().spawn(async move { compute_clip(frames, range, rate, max, model, encoders) });
        cache.pending.insert(key, task);
        cache.started.insert(key, Instant::now());
    }
}

/// A new or replaced voice line (or baked line) starts from the beginning.
#[allow(clippy::type_complexity)]
pub(crate) fn reset_lines(
    mut commands: Commands,
    mut lines: Query<(Entity, &mut SpeechClock), (With<VoiceLine>, Or<(Changed<VoiceLine>, Changed<BakedLine>)>)>,
) {
    for (entity, mut clock) in &mut lines {
        clock.time = 0.0;
        commands.entity(entity).insert(LineState::Waiting);
    }
}

/// Advances the clocks: from the audio instance's playback position where there is one
/// (so pause, seek and frame drops keep lips and sound together), else with game time.
#[allow(clippy::type_complexity)] // a Bevy system's query
pub(crate) fn advance_clocks(
    time: Res<Time>,
    instances: Option<Res<Assets<AudioInstance>>>,
    mut heads: Query<(&mut SpeechClock, Option<&VoiceLine>, Option<&crate::voice_stream::VoiceStream>, Option<&LineState>)>,
) {
    for (mut clock, line, stream, state) in &mut heads {
        let instance = line.and_then(|l| l.instance.clone()).or_else(|| stream.and_then(|s| s.instance()));
        match (instance.as_ref(), instances.as_ref()) {
            (Some(h), Some(instances)) => {
                let playback = instances.get(h).map_or(PlaybackState::Stopped, |i| i.state());
                let duration = match state {
                    Some(LineState::Ready { clip, .. }) => Some(clip.duration()),
                    _ => None,
                };
                if let Some(t) = clock_from_playback(&playback, clock.time, duration) {
                    clock.time = t;
                }
            }
            _ => {
                if clock.running {
                    clock.time += time.delta_secs();
                }
            }
        }
    }
}

/// The clock time a sound's playback state gives: its position while it plays, pauses or fades;
/// once it has stopped after playing (the sound ended, or was stopped), one frame past the end
/// of the line, so the line finishes and the face returns to neutral; nothing while it waits
/// to start, or while a streamed line's end is not known yet.
pub(crate) fn clock_from_playback(playback: &PlaybackState, clock: f32, duration: Option<f32>) -> Option<f32> {
    if let Some(position) = playback.position() {
        return Some(position as f32);
    }
    match playback {
        PlaybackState::Stopped if clock > 0.0 => duration.filter(|d| d.is_finite() && clock <= *d).map(|d| d + 1.0 / voca::FPS),
        _ => None,
    }
}

/// Samples each head's clip at its clock in its style, blending to and from neutral, and
/// sends started/finished events.
pub(crate) fn sample_faces(
    mut commands: Commands,
    time: Res<Time>,
    mut heads: Query<(Entity, &SpeechClock, &SpeakingStyle, &mut FaceCode, Option<&mut LineState>)>,
) {
    let step = (time.delta_secs() / BLEND_SECONDS).min(1.0);
    let style_step = (time.delta_secs() / STYLE_BLEND_SECONDS).min(1.0);
    for (entity, clock, style, mut face, state) in &mut heads {
        // a style change blends in smoothly: move the weights in use toward the target
        let target_style = style.mix();
        if face.style.len() != voca::NUM_STYLES {
            face.style = target_style.weights().to_vec();
        } else {
            for (w, t) in face.style.iter_mut().zip(target_style.weights()) {
                *w += (t - *w).clamp(-style_step, style_step);
            }
        }
        let mix = voca::net::StyleMix::new(&face.style).unwrap_or(target_style);
        let mut speaking = false;
        if let Some(mut state) = state
            && let LineState::Ready { clip, started, finished } = &mut *state
        {
            let t = clock.time;
            if t > 0.0 && !*started {
                *started = true;
                commands.trigger(SpeechStarted { entity });
            }
            let duration = clip.duration();
            if t >= duration && *started && !*finished {
                *finished = true;
                commands.trigger(SpeechFinished { entity });
            }
            if t <= duration {
                speaking = *started;
                match clip {
                    LineClip::Codes(clip) => {
                        let code = clip.sample(t.max(0.0), &mix);
                        face.code.clear();
                        face.code.extend(code.iter().copied());
                        face.arkit.clear();
                    }
                    LineClip::Arkit(bake) => {
                        face.code.clear();
                        face.arkit.resize(bake.names.len(), 0.0);
                        bake.sample_into(t.max(0.0), &mut face.arkit);
                    }
                }
            }
        }
        let target = if speaking { 1.0 } else { 0.0 };
        face.activity += (target - face.activity).clamp(-step, step);
        if face.activity <= 0.0 && !speaking {
            face.code.iter_mut().for_each(|c| *c = 0.0);
            face.arkit.iter_mut().for_each(|c| *c = 0.0);
        }
    }
}

/// Copies each head's code, bias weight and identity into its shared [`MorphWeights`].
pub(crate) fn write_weights(mut heads: Query<(&FaceCode, &FaceShape, &FaceBuilt, &mut MorphWeights, Option<&IdleState>)>) {
    for (face, shape, built, mut weights, idle) in &mut heads {
        let w = weights.weights_mut();
        let n = voca::CODE_DIM.min(w.len());
        for (i, x) in w[..n].iter_mut().enumerate() {
            *x = face.code.get(i).copied().unwrap_or(0.0) * face.activity;
        }
        if w.len() > voca::CODE_DIM {
            w[voca::CODE_DIM] = face.activity;
        }
        for k in 0..built.identity {
            if let Some(x) = w.get_mut(voca::CODE_DIM + 1 + k) {
                *x = shape.coefficients.get(k).copied().unwrap_or(0.0);
            }
        }
        if let (Some(b), Some(idle)) = (built.blink, idle)
            && b + 1 < w.len()
        {
            w[b] = idle.blink;
            w[b + 1] = idle.blink;
        }
    }
}

/// Natural idle life: blinks, small eye saccades around the gaze, and subtle head motion while
/// speaking. Saccades and head motion are added to [`HeadPose`]'s gaze and neck when those are
/// set (a joint left to user code is never touched); blinks use the head's eyelid shapes.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component)]
#[require(IdleState)]
pub struct IdleLife {
    /// Mean seconds between blinks (about 4 s in people).
    pub blink_interval: f32,
    /// Mean seconds between saccades.
    pub saccade_interval: f32,
    /// Largest saccade, radians.
    pub saccade_radians: f32,
    /// Amplitude of head motion while speaking, radians.
    pub head_motion_radians: f32,
    /// Seed, so a crowd does not blink in step.
    pub seed: u64,
}

impl Default for IdleLife {
    fn default() -> Self {
        IdleLife { blink_interval: 4.0, saccade_interval: 1.2, saccade_radians: 0.06, head_motion_radians: 0.04, seed: 1 }
    }
}

/// The running state of [`IdleLife`].
#[derive(Component, Clone, Debug, Default)]
pub struct IdleState {
    rng: u64,
    time: f32,
    next_blink: f32,
    blink_start: Option<f32>,
    next_saccade: f32,
    /// Current blink weight, 0 (open) to 1 (closed).
    pub blink: f32,
    /// Current saccade offset (yaw, pitch), radians.
    pub saccade: Vec2,
    /// Current head motion (yaw, pitch, roll), radians.
    pub head: Vec3,
}

impl IdleState {
    fn uniform(&mut self) -> f32 {
        self.rng = self.rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.rng >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Length of a blink, seconds (closing and opening).
const BLINK_SECONDS: f32 = 0.2;

/// Advances blinks, saccades and head motion.
pub(crate) fn idle_life(time: Res<Time>, mut heads: Query<(&IdleLife, &mut IdleState, &FaceCode)>) {
    let dt = time.delta_secs();
    for (life, mut st, face) in &mut heads {
        if st.rng == 0 {
            st.rng = life.seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
            st.next_blink = life.blink_interval * (0.5 + st.uniform());
            st.next_saccade = life.saccade_interval * (0.5 + st.uniform());
        }
        st.time += dt;
        let t = st.time;
        if st.blink_start.is_none() && t >= st.next_blink {
            st.blink_start = Some(t);
            st.next_blink = t + life.blink_interval * (0.4 + 1.2 * st.uniform());
        }
        st.blink = match st.blink_start {
            Some(s) if t - s < BLINK_SECONDS => (std::f32::consts::PI * (t - s) / BLINK_SECONDS).sin(),
            _ => {
                st.blink_start = None;
                0.0
            }
        };
        if t >= st.next_saccade {
            let (a, b) = (st.uniform(), st.uniform());
            st.saccade = Vec2::new(a * 2.0 - 1.0, (b * 2.0 - 1.0) * 0.6) * life.saccade_radians;
            st.next_saccade = t + life.saccade_interval * (0.3 + 1.4 * st.uniform());
        }
        // slow sums of sines, faded in with speech
        let a = life.head_motion_radians * face.activity;
        st.head = Vec3::new(
            a * ((t * 0.9).sin() * 0.6 + (t * 2.3 + 1.0).sin() * 0.4),
            a * ((t * 1.3 + 2.0).sin() * 0.7 + (t * 3.1).sin() * 0.3),
            a * 0.3 * (t * 0.7 + 4.0).sin(),
        );
    }
}

/// A part's material from the head: its colour, roughness and texture (decoded once per head and
/// texture name; a texture that does not decode is left off with a warning).
fn part_material(
    head: &voca::head::HeadModel,
    part: &str,
    images: &mut Option<ResMut<Assets<Image>>>,
    decoded: &mut HashMap<String, Option<Handle<Image>>>,
) -> StandardMaterial {
    let m = head.material(part);
    let [r, g, b, a] = m.base_color;
    let texture = match (&m.texture, head.texture(&m), images.as_mut()) {
        (Some(name), Some(png), Some(images)) => decoded
            .entry(name.clone())
            .or_insert_with(|| {
                match Image::from_buffer(
                    png,
                    bevy::image::ImageType::Extension("png"),
                    bevy::image::CompressedImageFormats::NONE,
                    true,
                    bevy::image::ImageSampler::Default,
                    RenderAssetUsages::default(),
                ) {
                    Ok(image) => Some(images.add(image)),
                    Err(e) => {
                        warn!("head `{}`: texture `{name}` does not decode ({e}); part `{part}` is drawn untextured", head.name);
                        None
                    }
                }
            })
            .clone(),
        _ => None,
    };
    StandardMaterial {
        base_color: Color::linear_rgba(r, g, b, a),
        base_color_texture: texture,
        perceptual_roughness: m.roughness,
        metallic: m.metallic,
        ..Default::default()
    }
}

/// The meshes of one (face source, head) pair, shared by all its talking heads.
pub(crate) struct SharedFace {
    parts: Vec<(String, Handle<Mesh>, Handle<StandardMaterial>)>,
    inverse: Handle<SkinnedMeshInverseBindposes>,
}

/// Face meshes shared per (face source, head); entries are dropped when either asset changes.
#[derive(Resource, Default)]
pub(crate) struct SharedFaces(pub(crate) HashMap<(FaceSource, AssetId<HeadAsset>), SharedFace>);

impl SharedFaces {
    /// Number of shared faces.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }
}

/// The code columns and bias a face is built from.
pub(crate) enum Decoder<'a> {
    Model(&'a voca::net::LinearLayer),
    Baked { bake: &'a voca::baked::BakedClip, bias: ndarray::Array2<f32> },
    Neutral,
}

impl Decoder<'_> {
    fn column(&self, t: usize, v: usize) -> Vec3 {
        match self {
            Decoder::Model(dec) => {
                let c = |k: usize| dec.weight[(v * 3 + k) * voca::CODE_DIM + t];
                Vec3::new(c(0), c(1), c(2))
            }
            Decoder::Baked { bake, .. } => Vec3::new(bake.deltas[[t, v, 0]], bake.deltas[[t, v, 1]], bake.deltas[[t, v, 2]]),
            Decoder::Neutral => Vec3::ZERO,
        }
    }
    fn bias(&self, v: usize) -> Vec3 {
        match self {
            Decoder::Model(dec) => Vec3::new(dec.bias[v * 3], dec.bias[v * 3 + 1], dec.bias[v * 3 + 2]),
            Decoder::Baked { bias, .. } => Vec3::new(bias[[v, 0]], bias[[v, 1]], bias[[v, 2]]),
            Decoder::Neutral => Vec3::ZERO,
        }
    }
}

/// The decoder of a bake's code targets on `head`: the columns as they are, the bias as the
/// bake's base less the head shaped as the bake was. `Err` says why the bake does not fit.
pub(crate) fn baked_decoder<'a>(bake: &'a voca::baked::BakedClip, head: &voca::head::HeadModel) -> Result<Decoder<'a>, String> {
    if bake.targets != voca::export::MorphTargets::Code || bake.deltas.dim().0 != voca::CODE_DIM {
        return Err(format!("the bake's {} targets are not the model's {} code columns", bake.names.len(), voca::CODE_DIM));
    }
    if bake.vertex_count() != head.vertex_count() {
        return Err(format!(
            "the bake moves {} vertices (head `{}`) but head `{}` has {}",
            bake.vertex_count(),
            bake.head,
            head.name,
            head.vertex_count()
        ));
    }
    let shaped = if bake.shape.iter().any(|c| *c != 0.0) {
        head.shaped(&bake.shape, &[]).map_err(|e| e.to_string())?
    } else {
        head.template.clone()
    };
    Ok(Decoder::Baked { bake, bias: &bake.base - &shaped })
}

/// Builds the face meshes of heads whose model (or baked line) and head have loaded; refuses
/// a model or bake whose output does not fit the head.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub(crate) fn build_faces(
    mut commands: Commands,
    models: Res<Assets<VocaModelAsset>>,
    heads_assets: Res<Assets<HeadAsset>>,
    baked_clips: Res<Assets<BakedClip>>,
    assets: Res<AssetServer>,
    mut meshes: Option<ResMut<Assets<Mesh>>>,
    mut materials: Option<ResMut<Assets<StandardMaterial>>>,
    mut images: Option<ResMut<Assets<Image>>>,
    mut bindposes: Option<ResMut<Assets<SkinnedMeshInverseBindposes>>>,
    heads: Query<(Entity, &TalkingHead, Option<&BakedLine>), Without<FaceBuilt>>,
    mut shared: ResMut<SharedFaces>,
) {
    for (entity, th, baked) in &heads {
        let no_face = |commands: &mut Commands, reason: String| {
            warn!("talking head {entity}: {reason}; the face stays neutral");
            commands.entity(entity).insert(FaceBuilt::default());
            commands.trigger(SpeechFailed { entity, reason });
        };
        if load_failed(&assets, th.head.id().untyped()) {
            no_face(&mut commands, format!("head {:?} could not be loaded", th.head.path()));
            continue;
        }
        let use_model = !is_unset(&th.model) && !load_failed(&assets, th.model.id().untyped());
        if !use_model && !is_unset(&th.model) && baked.is_none() {
            no_face(&mut commands, format!("model {:?} could not be loaded", th.model.path()));
            continue;
        }
        let Some(head) = heads_assets.get(&th.head) else { continue };
        let head = &head.0;
        let (decoder, source) = if use_model {
            let Some(model) = models.get(&th.model) else { continue };
            let model = &model.0;
            if model.meta().vertex_count != head.vertex_count() {
                let reason = format!(
                    "model `{}` moves {} vertices but head `{}` has {}",
                    model.meta().head,
                    model.meta().vertex_count,
                    head.name,
                    head.vertex_count()
                );
                no_face(&mut commands, reason);
                continue;
            }
            (Decoder::Model(model.decoder()), FaceSource::Model(th.model.id()))
        } else {
            // no model: the face comes from the baked line (its line state reports a bad bake)
            let Some(baked) = baked else { continue };
            if load_failed(&assets, baked.0.id().untyped()) || is_unset(&baked.0) {
                (Decoder::Neutral, FaceSource::Neutral)
            } else {
                let Some(bake) = baked_clips.get(&baked.0) else { continue };
                match baked_decoder(&bake.clip, head) {
                    Ok(d) => (d, FaceSource::Baked(bake.fingerprint)),
                    Err(_) => (Decoder::Neutral, FaceSource::Neutral),
                }
            }
        };
        let n = head.vertex_count();
        // morph targets: code columns, bias, identity shapes, within Bevy's texture limit per mesh
        let largest_part = head.parts.iter().map(|p| p.face_count * 3).max().unwrap_or(n).min(n);
        let budget = (2048 * 2048) / (MorphAttributes::COMPONENT_COUNT * largest_part.max(1));
        // blinks come from the head's own ARKit eyelid shapes, when it has them
        let blink_shapes: Vec<usize> = ["eyeBlinkLeft", "eyeBlinkRight"].iter().filter_map(|n| head.expression.index(n)).collect();
        let blink_shapes = if blink_shapes.len() == 2 { blink_shapes } else { Vec::new() };
        let fixed = voca::CODE_DIM + 1 + blink_shapes.len();
        let identity = head.shape.len().min(budget.saturating_sub(fixed)).min(bevy::mesh::morph::MAX_MORPH_WEIGHTS - fixed);
        let targets = voca::CODE_DIM + 1 + identity + blink_shapes.len();
        let blink = (!blink_shapes.is_empty()).then_some(voca::CODE_DIM + 1 + identity);
        let delta = |t: usize, v: usize| -> Vec3 {
            let row = |b: &voca::head::Basis, k: usize| Vec3::new(b.data[[k, v, 0]], b.data[[k, v, 1]], b.data[[k, v, 2]]);
            if t < voca::CODE_DIM {
                decoder.column(t, v)
            } else if t == voca::CODE_DIM {
                decoder.bias(v)
            } else if t < voca::CODE_DIM + 1 + identity {
                row(&head.shape, t - voca::CODE_DIM - 1)
            } else {
                row(&head.expression, blink_shapes[t - voca::CODE_DIM - 1 - identity])
            }
        };
        let (Some(meshes), Some(materials), Some(bindposes)) = (meshes.as_mut(), materials.as_mut(), bindposes.as_mut()) else {
            // no renderer (a headless app): weights are still computed
            let built = FaceBuilt { targets, identity, blink, source: Some(source), parts: Vec::new() };
            commands.entity(entity).insert((built, MorphWeights::new(vec![0.0; targets], None).expect("≤ 256")));
            continue;
        };
        // the 5 joints as entities under the head, at their rest positions
        let rest = head.joint_positions(&head.template);
        let mut joints = [Entity::PLACEHOLDER; voca::head::NUM_JOINTS];
        for k in 0..voca::head::NUM_JOINTS {
            let (parent, local) = match voca::head::JOINT_PARENTS[k] {
                None => (entity, rest[k]),
                Some(p) => (joints[p], rest[k] - rest[p]),
            };
            joints[k] = commands.spawn((Name::new(voca::head::JOINT_NAMES[k]), Transform::from_translation(local), ChildOf(parent))).id();
        }
        // meshes, materials and bind poses are shared by every head of the same model and head
        // asset; each head has its own joints and weights
        let face = shared.0.entry((source, th.head.id())).or_insert_with(|| {
            let inverse =
                bindposes.add(SkinnedMeshInverseBindposes::from(rest.iter().map(|j| Mat4::from_translation(-*j)).collect::<Vec<_>>()));
            // the four largest joint weights per vertex, renormalised: the same rule as the .glb export
            let (top_joints, top_weights) = voca::export::top4_weights(&head.weights);
            let skin_of = |v: usize| -> ([u16; 4], [f32; 4]) {
                (std::array::from_fn(|i| top_joints[v * 4 + i] as u16), std::array::from_fn(|i| top_weights[v * 4 + i]))
            };
            let parts: Vec<(String, std::ops::Range<usize>)> = if head.parts.is_empty() {
                vec![("skin".into(), 0..head.faces.len())]
            } else {
                head.parts.iter().map(|p| (p.name.clone(), p.first_face..p.first_face + p.face_count)).collect()
            };
            let normals = voca::export::vertex_normals(head, &head.template);
            let mut built = Vec::new();
            let mut decoded = HashMap::new();
            for (name, faces) in parts {
                let mut local = HashMap::new();
                let mut order = Vec::new();
                let mut indices = Vec::new();
                for f in &head.faces[faces] {
                    for &v in f {
                        let next = order.len() as u32;
                        let i = *local.entry(v).or_insert_with(|| {
                            order.push(v as usize);
                            next
                        });
                        indices.push(i);
                    }
                }
                let positions: Vec<[f32; 3]> =
                    order.iter().map(|&v| [head.template[[v, 0]], head.template[[v, 1]], head.template[[v, 2]]]).collect();
                let mut mesh = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::default())
                    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
                    .with_inserted_indices(Indices::U32(indices));
                if let Some(uv) = &head.uvs {
                    let uvs: Vec<[f32; 2]> = order.iter().map(|&v| [uv[[v, 0]], uv[[v, 1]]]).collect();
                    mesh.insert_attribute(Mesh::ATTRIBUTE_UV_0, uvs);
                }
                // the core's area-weighted normals, merged across UV seams (outward for the head's
                // counter-clockwise faces), so seams do not show
                let nrm: Vec<[f32; 3]> = order.iter().map(|&v| [normals[v * 3], normals[v * 3 + 1], normals[v * 3 + 2]]).collect();
                mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, nrm);
                let (idx, wt): (Vec<[u16; 4]>, Vec<[f32; 4]>) = order.iter().map(|&v| skin_of(v)).unzip();
                mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_INDEX, bevy::mesh::VertexAttributeValues::Uint16x4(idx));
                mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, wt);
                let mut attrs = Vec::with_capacity(targets * order.len());
                for t in 0..targets {
                    attrs.extend(order.iter().map(|&v| MorphAttributes::new(delta(t, v), Vec3::ZERO, Vec3::ZERO)));
                }
                mesh.set_morph_targets(attrs);
                let mut names: Vec<String> = (0..voca::CODE_DIM).map(|i| format!("voca_code_{i:02}")).collect();
                names.push("voca_bias".into());
                names.extend(head.shape.names.iter().take(identity).cloned());
                names.extend(blink_shapes.iter().map(|&k| head.expression.names[k].clone()));
                mesh.set_morph_target_names(names);
                let material = materials.add(part_material(head, &name, &mut images, &mut decoded));
                built.push((name, meshes.add(mesh), material));
            }
            SharedFace { parts: built, inverse }
        });
        let first_mesh = face.parts.first().map(|p| p.1.clone());
        let children: Vec<Entity> = face
            .parts
            .iter()
            .map(|(name, mesh, material)| {
                commands
                    .spawn((
                        Name::new(format!("face:{name}")),
                        Mesh3d(mesh.clone()),
                        MeshMaterial3d(material.clone()),
                        MeshMorphWeights::Reference(entity),
                        SkinnedMesh { inverse_bindposes: face.inverse.clone(), joints: joints.to_vec() },
                    ))
                    .id()
            })
            .collect();
        commands.entity(entity).add_children(&children).insert((
            FaceBuilt { targets, identity, blink, source: Some(source), parts: children.clone() },
            FaceJoints { entities: joints, rest },
            MorphWeights::new(vec![0.0; targets], first_mesh).expect("at most 256 targets"),
        ));
    }
}

/// The asset of a `Modified` event.
fn modified<A: Asset>(e: &AssetEvent<A>) -> Option<AssetId<A>> {
    match e {
        AssetEvent::Modified { id } => Some(*id),
        _ => None,
    }
}

/// Takes down a head's face (its meshes and joints) so that [`build_faces`] builds it again.
fn unbuild_face(commands: &mut Commands, entity: Entity, built: &FaceBuilt, joints: Option<&FaceJoints>) {
    for &part in &built.parts {
        commands.entity(part).try_despawn();
    }
    if let Some(j) = joints {
        commands.entity(j.entities[0]).try_despawn(); // the other joints are below it
    }
    commands.entity(entity).remove::<(FaceBuilt, FaceJoints, MorphWeights)>();
}

/// Drops the shared faces and clips of assets that changed (a hot reload, `Assets::get_mut`)
/// and rebuilds the faces and lines that used them; rebuilds a neutral face once its head has
/// a baked line that fits.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub(crate) fn refresh_changed_assets(
    mut commands: Commands,
    mut model_events: MessageReader<AssetEvent<VocaModelAsset>>,
    mut head_events: MessageReader<AssetEvent<HeadAsset>>,
    mut baked_events: MessageReader<AssetEvent<BakedClip>>,
    mut shared: ResMut<SharedFaces>,
    mut cache: ResMut<ClipCache>,
    baked_clips: Res<Assets<BakedClip>>,
    head_assets: Res<Assets<HeadAsset>>,
    heads: Query<(
        Entity,
        AnyOf<(&TalkingHead, &crate::arkit::ArkitFace)>,
        Option<&BakedLine>,
        Option<&FaceBuilt>,
        Option<&FaceJoints>,
        Has<LineState>,
    )>,
) {
    let models: Vec<AssetId<VocaModelAsset>> = model_events.read().filter_map(modified).collect();
    let head_ids: Vec<AssetId<HeadAsset>> = head_events.read().filter_map(modified).collect();
    let bakes: Vec<AssetId<BakedClip>> = baked_events.read().filter_map(modified).collect();
    for m in &models {
        shared.0.retain(|(source, _), _| *source != FaceSource::Model(*m));
        cache.ready.retain(|k, _| k.1 != *m);
        cache.pending.retain(|k, _| k.1 != *m);
    }
    for h in &head_ids {
        shared.0.retain(|(_, head), _| head != h);
    }
    for b in &bakes {
        cache.baked.remove(b);
    }
    for (entity, (talking, arkit), baked, built, joints, has_line) in &heads {
        let model = talking.map(|t| t.model.id()).or(arkit.map(|a| a.model.id()));
        let model_changed = model.is_some_and(|m| models.contains(&m));
        let bake_changed = baked.is_some_and(|b| bakes.contains(&b.0.id()));
        let head_changed = talking.is_some_and(|t| head_ids.contains(&t.head.id()));
        if (model_changed || bake_changed) && has_line {
            commands.entity(entity).insert(LineState::Waiting);
        }
        if (model_changed || bake_changed) && arkit.is_some() {
            commands.entity(entity).remove::<crate::arkit::ArkitBinding>();
        }
        let Some(built) = built else { continue };
        let rebuild = match built.source {
            Some(FaceSource::Model(_)) => model_changed || head_changed,
            Some(FaceSource::Baked(_)) => bake_changed || head_changed,
            // a neutral face waits for a baked line that fits
            Some(FaceSource::Neutral) => {
                head_changed
                    || match (baked.and_then(|b| baked_clips.get(&b.0)), talking.and_then(|t| head_assets.get(&t.head))) {
                        (Some(bake), Some(head)) => baked_decoder(&bake.clip, &head.0).is_ok(),
                        _ => false,
                    }
            }
            None => model_changed || head_changed || bake_changed,
        };
        if rebuild {
            unbuild_face(&mut commands, entity, built, joints);
        }
    }
}

/// Writes [`HeadPose`] onto the joints: global, neck and jaw rotations as given, and the eyes
/// turned toward the gaze target (from the eye's rest direction, +z, clamped).
pub(crate) fn apply_pose(
    heads: Query<(&HeadPose, &FaceJoints, &GlobalTransform, Option<&IdleState>)>,
    mut joints: Query<&mut Transform>,
    globals: Query<&GlobalTransform>,
) {
    use voca::head::{JAW, NUM_JOINTS};
    for (pose, fj, head_global, idle) in &heads {
        let idle_head = idle.map_or(Quat::IDENTITY, |i| Quat::from_euler(EulerRot::YXZ, i.head.x, i.head.y, i.head.z));
        let neck = pose.neck.map(|n| n * idle_head);
        for (k, rot) in [(0, pose.global), (1, neck), (JAW, pose.jaw)] {
            if let (Some(r), Ok(mut t)) = (rot, joints.get_mut(fj.entities[k])) {
                t.rotation = r;
            }
        }
        let Some(target) = pose.gaze else { continue };
        // the neck's world rotation this frame, from the head's transform and the local chain
        let head_rot = head_global.compute_transform().rotation;
        let global_rot = pose.global.unwrap_or_else(|| joints.get(fj.entities[0]).map(|j| j.rotation).unwrap_or_default());
        let neck_rot = neck.unwrap_or_else(|| joints.get(fj.entities[1]).map(|j| j.rotation).unwrap_or_default());
        let parent_rot = head_rot * global_rot * neck_rot;
        for k in 3..NUM_JOINTS {
            let eye_world =
                globals.get(fj.entities[k]).map(|g| g.translation()).unwrap_or_else(|_| head_global.transform_point(fj.rest[k]));
            let dir_world = (target - eye_world).normalize_or_zero();
            if dir_world == Vec3::ZERO {
                continue;
            }
            let dir_local = parent_rot.inverse() * dir_world;
            let saccade = idle.map_or(Quat::IDENTITY, |i| Quat::from_euler(EulerRot::YXZ, i.saccade.x, i.saccade.y, 0.0));
            let mut rot = Quat::from_rotation_arc(Vec3::Z, dir_local) * saccade;
            let (axis, angle) = rot.to_axis_angle();
            if angle > MAX_GAZE_RADIANS {
                rot = Quat::from_axis_angle(axis, MAX_GAZE_RADIANS);
            }
            if let Ok(mut t) = joints.get_mut(fj.entities[k]) {
                t.rotation = rot;
            }
        }
    }
}
