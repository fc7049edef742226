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
use bevy_kira_audio::{AudioInstance, AudioSource};
use voca::anim::CodeClip;
use voca::audio::{AudioClip, AudioOptions};
use voca::features::{SpeechEncoder, encoder_by_name};
use voca::net::FrameWindows;

use crate::SpeakingStyle;
use crate::assets::{HeadAsset, VocaModelAsset};

/// How fast a face blends to and from neutral, seconds.
pub const BLEND_SECONDS: f32 = 0.15;
/// How fast a change of [`SpeakingStyle`] is blended in, seconds.
pub const STYLE_BLEND_SECONDS: f32 = 0.3;

/// A head that talks: which model and head to use. Spawning it alone is enough; the other
/// components are filled in.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
#[require(SpeakingStyle, FaceShape, SpeechClock, FaceCode, HeadPose, Transform, Visibility)]
pub struct TalkingHead {
    /// The network.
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
    /// The 50-d code (empty until a line is ready).
    pub code: Vec<f32>,
    /// 0 (neutral) to 1 (speaking).
    pub activity: f32,
    /// The style mix in use, moving toward [`SpeakingStyle`] over [`STYLE_BLEND_SECONDS`]
    /// (empty until first used).
    pub style: Vec<f32>,
}

/// State of a head's current line.
#[derive(Component, Clone, Debug, Default)]
pub enum LineState {
    /// Waiting for assets or inference.
    #[default]
    Waiting,
    /// Codes of all 8 styles are ready.
    Ready {
        /// The clip.
        clip: Arc<CodeClip>,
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
    encoders: Arc<Mutex<HashMap<String, Arc<dyn SpeechEncoder>>>>,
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
}

/// Marks a head whose face meshes have been built (or could not be).
#[derive(Component, Clone, Debug)]
pub struct FaceBuilt {
    /// Morph targets per mesh: 50 code columns, the decoder bias, identity shapes.
    pub targets: usize,
    /// Identity components that are morph targets.
    pub identity: usize,
    /// Index of the left-eye blink target (the right eye's follows), if the head has them.
    pub blink: Option<usize>,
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
fn load_failed(assets: &AssetServer, id: UntypedAssetId) -> bool {
    matches!(assets.get_load_state(id), Some(bevy::asset::LoadState::Failed(_)))
}

fn compute_clip(
    frames: Arc<[bevy_kira_audio::prelude::Frame]>,
    range: std::ops::Range<usize>,
    rate: u32,
    max_seconds: f32,
    model: Arc<voca::net::VocaModel>,
    encoders: Arc<Mutex<HashMap<String, Arc<dyn SpeechEncoder>>>>,
) -> Result<CodeClip, String> {
    let opts = AudioOptions { max_seconds, ..Default::default() };
    let clip = AudioClip::from_interleaved(&interleave(&frames[range]), 2, rate, &opts).map_err(|e| e.to_string())?;
    let name = model.meta().encoder.clone();
    let encoder = {
        let cached = encoders.lock().map_err(|_| "encoder cache poisoned".to_string())?.get(&name).cloned();
        match cached {
            Some(e) => e,
            None => {
                let e: Arc<dyn SpeechEncoder> = Arc::from(encoder_by_name(&name).map_err(|e| e.to_string())?);
                encoders.lock().map_err(|_| "encoder cache poisoned".to_string())?.insert(name, e.clone());
                e
            }
        }
    };
    let features = encoder.encode(&clip).map_err(|e| e.to_string())?;
    let windows = FrameWindows::from_features(&features);
    let codes = model.codes(&windows).map_err(|e| e.to_string())?;
    Ok(CodeClip::new(codes, clip.duration()))
}

/// Starts inference for new lines and hands finished clips to the heads waiting for them.
#[allow(clippy::type_complexity)]
pub(crate) fn run_lines(
    mut commands: Commands,
    mut cache: ResMut<ClipCache>,
    settings: Res<crate::VocaSettings>,
    models: Res<Assets<VocaModelAsset>>,
    sounds: Option<Res<Assets<AudioSource>>>,
    assets: Res<AssetServer>,
    mut heads: Query<(Entity, AnyOf<(&TalkingHead, &crate::arkit::ArkitFace)>, &VoiceLine, &mut LineState)>,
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
    for (entity, (talking, arkit), line, mut state) in &mut heads {
        if !matches!(*state, LineState::Waiting) {
            continue;
        }
        let Some(model_handle) = talking.map(|t| &t.model).or(arkit.map(|a| &a.model)) else { continue };
        let fail = |state: &mut LineState, commands: &mut Commands, reason: String| {
            warn!("talking head {entity}: {reason}; the face stays neutral");
            *state = LineState::Failed(reason.clone());
            commands.trigger(SpeechFailed { entity, reason });
        };
        let failed_load = |id: UntypedAssetId| load_failed(&assets, id);
        if failed_load(line.audio.id().untyped()) {
            fail(&mut state, &mut commands, format!("voice line {:?} could not be loaded", line.audio.path()));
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
                    *state = LineState::Ready { clip: clip.clone(), started: false, finished: false };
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

/// A new or replaced voice line starts from the beginning.
pub(crate) fn reset_lines(mut commands: Commands, mut lines: Query<(Entity, &mut SpeechClock), Changed<VoiceLine>>) {
    for (entity, mut clock) in &mut lines {
        clock.time = 0.0;
        commands.entity(entity).insert(LineState::Waiting);
    }
}

/// Advances the clocks: from the audio instance's playback position where there is one
/// (so pause, seek and frame drops keep lips and sound together), else with game time.
pub(crate) fn advance_clocks(
    time: Res<Time>,
    instances: Option<Res<Assets<AudioInstance>>>,
    mut heads: Query<(&mut SpeechClock, Option<&VoiceLine>)>,
) {
    for (mut clock, line) in &mut heads {
        let instance = line.and_then(|l| l.instance.as_ref());
        match (instance, instances.as_ref()) {
            (Some(h), Some(instances)) => {
                if let Some(pos) = instances.get(h).and_then(|i| i.state().position()) {
                    clock.time = pos as f32;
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
            if t >= clip.duration && *started && !*finished {
                *finished = true;
                commands.trigger(SpeechFinished { entity });
            }
            if t <= clip.duration {
                speaking = *started;
                let code = clip.sample(t.max(0.0), &mix);
                face.code.clear();
                face.code.extend(code.iter().copied());
            }
        }
        let target = if speaking { 1.0 } else { 0.0 };
        face.activity += (target - face.activity).clamp(-step, step);
        if face.activity <= 0.0 && !speaking {
            face.code.iter_mut().for_each(|c| *c = 0.0);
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

/// Builds the face meshes of heads whose model and head have loaded; refuses a model whose
/// output does not fit the head.
#[allow(clippy::type_complexity)]
/// The meshes of one (model, head) pair, shared by all its talking heads.
pub(crate) struct SharedFace {
    parts: Vec<(String, Handle<Mesh>, Handle<StandardMaterial>)>,
    inverse: Handle<SkinnedMeshInverseBindposes>,
}

pub(crate) fn build_faces(
    mut commands: Commands,
    models: Res<Assets<VocaModelAsset>>,
    heads_assets: Res<Assets<HeadAsset>>,
    assets: Res<AssetServer>,
    mut meshes: Option<ResMut<Assets<Mesh>>>,
    mut materials: Option<ResMut<Assets<StandardMaterial>>>,
    mut images: Option<ResMut<Assets<Image>>>,
    mut bindposes: Option<ResMut<Assets<SkinnedMeshInverseBindposes>>>,
    heads: Query<(Entity, &TalkingHead), Without<FaceBuilt>>,
    mut shared: Local<HashMap<(AssetId<VocaModelAsset>, AssetId<HeadAsset>), SharedFace>>,
) {
    for (entity, th) in &heads {
        if load_failed(&assets, th.head.id().untyped()) || load_failed(&assets, th.model.id().untyped()) {
            let reason = format!("head {:?} or model {:?} could not be loaded", th.head.path(), th.model.path());
            warn!("talking head {entity}: {reason}");
            commands.entity(entity).insert(FaceBuilt { targets: 0, identity: 0, blink: None });
            commands.trigger(SpeechFailed { entity, reason });
            continue;
        }
        let (Some(model), Some(head)) = (models.get(&th.model), heads_assets.get(&th.head)) else { continue };
        let (model, head) = (&model.0, &head.0);
        if model.meta().vertex_count != head.vertex_count() {
            let reason = format!(
                "model `{}` moves {} vertices but head `{}` has {}",
                model.meta().head,
                model.meta().vertex_count,
                head.name,
                head.vertex_count()
            );
            warn!("talking head {entity}: {reason}; the face stays neutral");
            commands.entity(entity).insert(FaceBuilt { targets: 0, identity: 0, blink: None });
            commands.trigger(SpeechFailed { entity, reason });
            continue;
        }
        let n = head.vertex_count();
        let dec = model.decoder();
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
                let c = |k: usize| dec.weight[(v * 3 + k) * voca::CODE_DIM + t];
                Vec3::new(c(0), c(1), c(2))
            } else if t == voca::CODE_DIM {
                Vec3::new(dec.bias[v * 3], dec.bias[v * 3 + 1], dec.bias[v * 3 + 2])
            } else if t < voca::CODE_DIM + 1 + identity {
                row(&head.shape, t - voca::CODE_DIM - 1)
            } else {
                row(&head.expression, blink_shapes[t - voca::CODE_DIM - 1 - identity])
            }
        };
        let (Some(meshes), Some(materials), Some(bindposes)) = (meshes.as_mut(), materials.as_mut(), bindposes.as_mut()) else {
            // no renderer (a headless app): weights are still computed
            commands
                .entity(entity)
                .insert((FaceBuilt { targets, identity, blink }, MorphWeights::new(vec![0.0; targets], None).expect("≤ 256")));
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
        let face = shared.entry((th.model.id(), th.head.id())).or_insert_with(|| {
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
            FaceBuilt { targets, identity, blink },
            FaceJoints { entities: joints, rest },
            MorphWeights::new(vec![0.0; targets], first_mesh).expect("at most 256 targets"),
        ));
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
