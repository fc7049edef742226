//! The plugin under churn, seeded and repeatable: a thousand heads spawned and despawned at
//! random, mid-inference or not; lines replaced, paused, stopped and seeked; inferred, baked and
//! streamed lines; a model removed while in use and put back, another hot-reloaded from its file
//! (once as a corrupt file); sounds dropped and new ones made; styles, poses and identity shapes
//! changed every frame. It holds:
//! - no panic;
//! - every line left to run to its end ends in `SpeechFinished` or `SpeechFailed` (a line the
//!   game replaced, stopped or despawned ends by the game's hand, with no event);
//! - every face whose line ended is neutral;
//! - once the heads are gone and the game's handles dropped, no task, entity, mesh, material or
//!   clip is left behind: every count is back to its value before the churn.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy::asset::io::memory::{Dir, MemoryAssetReader};
use bevy::asset::io::{AssetSourceBuilder, AssetSourceId};
use bevy::mesh::morph::MorphWeights;
use bevy::mesh::skinning::SkinnedMeshInverseBindposes;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_kira_audio::AudioSource;
use voca::export::glb::MorphTargets;
use voca::net::SplitMix;
use voca::net::onnx::Precision;

use super::{bake, head, model_for, sound, speech};
use crate::face::SharedFaces;
use crate::*;

/// What the observers saw, per head: (frame, event).
#[derive(Resource, Default, Clone)]
struct Log(Arc<Mutex<HashMap<Entity, Vec<(u64, Ended)>>>>);

#[derive(Clone, Copy, Debug, PartialEq)]
enum Ended {
    Finished,
    Failed,
}

/// The frame number the observers stamp events with.
#[derive(Resource, Default)]
struct Frame(u64);

/// What the test knows of a head it spawned.
struct Head {
    entity: Entity,
    /// Frame its current line was set; `None` once the game stopped it.
    line_set: Option<u64>,
    stream: Option<(VoiceStream, Vec<f32>, usize)>,
}

/// The counts that must come back after the churn.
#[derive(Debug, PartialEq)]
struct Counts {
    entities: usize,
    meshes: usize,
    materials: usize,
    bindposes: usize,
    images: usize,
    sounds: usize,
    bakes: usize,
    shared_faces: usize,
    clips: usize,
    pending: usize,
    baked_clips: usize,
}

fn counts(app: &mut App) -> Counts {
    let entities = app.world_mut().query::<()>().iter(app.world()).count();
    let w = app.world();
    let cache = w.resource::<ClipCache>();
    Counts {
        entities,
        meshes: w.resource::<Assets<Mesh>>().len(),
        materials: w.resource::<Assets<StandardMaterial>>().len(),
        bindposes: w.resource::<Assets<SkinnedMeshInverseBindposes>>().len(),
        images: w.resource::<Assets<Image>>().len(),
        sounds: w.resource::<Assets<AudioSource>>().len(),
        bakes: w.resource::<Assets<BakedClip>>().len(),
        shared_faces: w.resource::<SharedFaces>().len(),
        clips: cache.len(),
        pending: cache.pending(),
        baked_clips: cache.baked.len(),
    }
}

fn model_bytes(vertices: usize, seed: u64) -> Vec<u8> {
    let meta = voca::net::ModelMeta {
        encoder: voca::features::LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: vertices,
        styles: (0..8).map(|i| format!("style{i}")).collect(),
        arkit_names: Vec::new(),
        has_jaw: false,
        head: "test".into(),
        description: "untrained test network".into(),
        window_ahead: voca::net::CENTRED_AHEAD,
        widths: voca::net::VOCA_WIDTHS,
    };
    voca::net::VocaWeights::random(meta, seed).to_onnx(Precision::F16).unwrap()
}

/// One frame, stamped `frame`.
fn step(app: &mut App, frame: &mut u64) {
    app.world_mut().resource_mut::<Frame>().0 = *frame;
    app.update();
    *frame += 1;
}

struct Rng(SplitMix);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n.max(1) as u64) as usize
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        0.5 * (self.0.uniform() + 1.0)
    }
    fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// Runs the churn with `seed`, spawning `total` heads; panics on any broken promise.
pub(crate) fn run(seed: u64, total: usize) {
    let mut rng = Rng(SplitMix(seed));
    let dir = Dir::default();
    let head_model = head();
    let n = head_model.vertex_count();
    dir.insert_asset(std::path::Path::new("models/hot.onnx"), model_bytes(n, 40));
    let mut app = App::new();
    let reader_dir = dir.clone();
    app.register_asset_source(
        AssetSourceId::Default,
        AssetSourceBuilder::new(move || Box::new(MemoryAssetReader { root: reader_dir.clone() })),
    );
    app.add_plugins((MinimalPlugins, AssetPlugin::default(), TransformPlugin, VocaPlugin::default()));
    app.init_asset::<AudioSource>()
        .init_asset::<Mesh>()
        .init_asset::<StandardMaterial>()
        .init_asset::<SkinnedMeshInverseBindposes>()
        .init_asset::<Image>();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f32(1.0 / 60.0)));
    let log = Log::default();
    app.insert_resource(Frame::default());
    let l1 = log.clone();
    app.add_observer(move |e: On<SpeechFinished>, f: Res<Frame>| {
        l1.0.lock().unwrap().entry(e.entity).or_default().push((f.0, Ended::Finished))
    });
    let l2 = log.clone();
    let reasons: Arc<Mutex<HashMap<String, usize>>> = Arc::default();
    let r2 = reasons.clone();
    app.add_observer(move |e: On<SpeechFailed>, f: Res<Frame>| {
        l2.0.lock().unwrap().entry(e.entity).or_default().push((f.0, Ended::Failed));
        // the reason without the asset's id or path
        let why = e.error.to_string();
        *r2.lock().unwrap().entry(why.split(':').next().unwrap_or_default().chars().take(60).collect()).or_default() += 1;
    });
    app.update();
    let baseline = counts(&mut app);

    // the game's assets: two models added by hand (B is removed and put back), one loaded
    // from its file (hot-reloaded), the head, bakes, a pool of sounds
    let head_h = app.world_mut().resource_mut::<Assets<HeadAsset>>().add(HeadAsset(Arc::new(head_model.clone())));
    let model_a = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(VocaModelAsset(Arc::new(model_for(n))));
    let model_b_value = VocaModelAsset(Arc::new(super::model_with(n, Vec::new(), 11)));
    let model_b = app.world_mut().resource_mut::<Assets<VocaModelAsset>>().add(model_b_value.clone());
    let model_c: Handle<VocaModelAsset> = app.world().resource::<AssetServer>().load("models/hot.onnx");
    let models = [model_a.clone(), model_b.clone(), model_c.clone()];
    let bakes: Vec<Handle<BakedClip>> = (0..2)
        .map(|i| {
            let (bytes, _) = bake(&head_model, 30 + 20 * i, MorphTargets::Code, Vec::new());
            let clip = voca::baked::BakedClip::from_glb(&bytes, "chaos.glb").unwrap();
            app.world_mut().resource_mut::<Assets<BakedClip>>().add(BakedClip::new(clip))
        })
        .collect();
    let new_sound = |app: &mut App, rng: &mut Rng| {
        let mut samples = speech(rng.range(0.2, 1.0));
        // now and then a line with a broken sample: it must fail, not stop the game
        if rng.chance(0.05) {
            let i = rng.below(samples.len());
            samples[i] = f32::NAN;
        }
        app.world_mut().resource_mut::<Assets<AudioSource>>().add(sound(&samples))
    };
    let mut sounds: Vec<Handle<AudioSource>> = (0..6).map(|_| new_sound(&mut app, &mut rng)).collect();

    let mut heads: Vec<Head> = Vec::new();
    let mut spawned = 0;
    let mut frame = 0u64;
    let mut b_removed = false;
    let mut c_state = 0; // 0 valid, 1 corrupt on disk
    let new_line =
        |app: &mut App, rng: &mut Rng, e: Entity, sounds: &[Handle<AudioSource>], bakes: &[Handle<BakedClip>], frame: u64| -> Head {
            let sound = sounds[rng.below(sounds.len())].clone();
            let mut stream = None;
            let mut entity = app.world_mut().entity_mut(e);
            entity.remove::<(VoiceLine, BakedLine, VoiceStream)>();
            match rng.below(10) {
                0..=5 => {
                    entity.insert(VoiceLine::new(sound));
                }
                6 | 7 => {
                    entity.insert((VoiceLine::new(sound), BakedLine(bakes[rng.below(bakes.len())].clone())));
                }
                _ => {
                    let voice = VoiceStream::default();
                    entity.insert(voice.clone());
                    stream = Some((voice, speech(rng.range(0.3, 1.2)), 0));
                }
            }
            let mut clock = entity.get_mut::<SpeechClock>().unwrap();
            clock.running = true;
            Head { entity: e, line_set: Some(frame), stream }
        };

    // the churn
    while spawned < total {
        // spawn
        if heads.len() < 48 && rng.chance(0.7) {
            let model = models[rng.below(models.len())].clone();
            let e = app.world_mut().spawn((TalkingHead::new(model, head_h.clone()), Transform::default())).id();
            heads.push(new_line(&mut app, &mut rng, e, &sounds, &bakes, frame));
            spawned += 1;
        }
        // despawn, mid-inference or not
        if !heads.is_empty() && rng.chance(0.6) {
            let h = heads.swap_remove(rng.below(heads.len()));
            app.world_mut().despawn(h.entity);
        }
        // a head's line: replaced, paused or resumed, seeked, stopped
        if !heads.is_empty() {
            let i = rng.below(heads.len());
            let e = heads[i].entity;
            match rng.below(8) {
                0 => heads[i] = new_line(&mut app, &mut rng, e, &sounds, &bakes, frame),
                1 => {
                    let mut c = app.world_mut().get_mut::<SpeechClock>(e).unwrap();
                    c.running = !c.running;
                }
                2 => {
                    let t = rng.range(-0.2, 1.5);
                    app.world_mut().get_mut::<SpeechClock>(e).unwrap().time = t;
                }
                3 => {
                    // stopped: the game takes the line off (a later replace gives it a new one)
                    app.world_mut().entity_mut(e).remove::<(VoiceLine, BakedLine, VoiceStream)>();
                    heads[i].stream = None;
                    heads[i].line_set = None;
                }
                _ => {}
            }
        }
        // styles (some invalid), poses and identity shapes, every frame
        for h in &heads {
            let mut weights = [0.0f32; voca::NUM_STYLES];
            for w in &mut weights {
                *w = if rng.chance(0.02) { -1.0 } else { rng.range(0.0, 1.0) };
            }
            let pose = HeadPose {
                global: rng.chance(0.5).then(|| Quat::from_euler(EulerRot::YXZ, rng.range(-3.0, 3.0), rng.range(-1.0, 1.0), 0.0)),
                neck: rng.chance(0.5).then(|| Quat::from_rotation_x(rng.range(-0.5, 0.5))),
                jaw: rng.chance(0.2).then(|| Quat::from_rotation_x(rng.range(0.0, 0.3))),
                gaze: rng.chance(0.7).then(|| Vec3::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), rng.range(-2.0, 2.0))),
            };
            let shape = FaceShape { coefficients: (0..rng.below(12)).map(|_| rng.range(-3.0, 3.0)).collect() };
            app.world_mut().entity_mut(h.entity).insert((SpeakingStyle { weights }, pose, shape));
        }
        // streams: audio in chunks of random size, then the end
        for h in &mut heads {
            if let Some((voice, samples, at)) = &mut h.stream {
                let n = (rng.below(6000) + 1).min(samples.len() - *at);
                voice.push(&samples[*at..*at + n]);
                *at += n;
                if *at == samples.len() {
                    voice.finish();
                }
            }
        }
        // assets: model B removed while in use and put back; model C's file made corrupt and
        // good again, then reloaded; a sound of the pool dropped for a new one
        if rng.chance(0.01) {
            if b_removed {
                app.world_mut().resource_mut::<Assets<VocaModelAsset>>().insert(model_b.id(), model_b_value.clone()).unwrap();
            } else {
                app.world_mut().resource_mut::<Assets<VocaModelAsset>>().remove(model_b.id());
            }
            b_removed = !b_removed;
        }
        if rng.chance(0.01) {
            c_state = 1 - c_state;
            let bytes = if c_state == 1 { b"not an onnx model".to_vec() } else { model_bytes(n, 40 + frame) };
            dir.insert_asset(std::path::Path::new("models/hot.onnx"), bytes);
            app.world().resource::<AssetServer>().reload("models/hot.onnx");
        }
        if rng.chance(0.02) {
            let i = rng.below(sounds.len());
            sounds[i] = new_sound(&mut app, &mut rng);
        }
        step(&mut app, &mut frame);
    }

    let at_end = counts(&mut app);
    let events: Vec<Ended> = log.0.lock().unwrap().values().flatten().map(|(_, e)| *e).collect();
    println!(
        "seed {seed}: {spawned} heads over {frame} frames; at the end of the churn {} alive, {} meshes, {} clips, {} tasks; {} finished, {} failed so far",
        heads.len(),
        at_end.meshes,
        at_end.clips,
        at_end.pending,
        events.iter().filter(|e| **e == Ended::Finished).count(),
        events.iter().filter(|e| **e == Ended::Failed).count()
    );
    let mut why: Vec<_> = reasons.lock().unwrap().iter().map(|(k, v)| (*v, k.clone())).collect();
    why.sort();
    println!("seed {seed}: failures by reason: {why:?}");
    // the end: model B back, every stream finished, every clock running; each line
    // left to run ends, in an event
    if b_removed {
        app.world_mut().resource_mut::<Assets<VocaModelAsset>>().insert(model_b.id(), model_b_value.clone()).unwrap();
    }
    for h in &mut heads {
        if let Some((voice, samples, at)) = &mut h.stream {
            voice.push(&samples[*at..]);
            voice.finish();
        }
        app.world_mut().get_mut::<SpeechClock>(h.entity).unwrap().running = true;
    }
    let ended = |app: &App, h: &Head, log: &Log| {
        let Some(set) = h.line_set else { return true }; // stopped by the game
        let state = app.world().get::<LineState>(h.entity).unwrap();
        let event = log.0.lock().unwrap().get(&h.entity).is_some_and(|v| v.iter().any(|(f, _)| *f >= set));
        // a finished line seeked back into plays again until its clock passes the end once more
        let past_end = app.world().get::<SpeechClock>(h.entity).unwrap().time > state.duration().unwrap_or(0.0);
        ((state.is_finished() && past_end) || state.error().is_some()) && event
    };
    let mut waited = 0;
    while !heads.iter().all(|h| ended(&app, h, &log)) {
        assert!(waited < 60 * 60, "seed {seed}: lines that never ended after 60 s: {:?}", {
            let w = app.world();
            heads
                .iter()
                .filter(|h| !ended(&app, h, &log))
                .map(|h| {
                    let model = w.get::<TalkingHead>(h.entity).and_then(|t| t.model.clone()).map(|m| models.iter().position(|x| *x == m));
                    let kind = (
                        w.get::<VoiceLine>(h.entity).is_some(),
                        w.get::<BakedLine>(h.entity).is_some(),
                        w.get::<VoiceStream>(h.entity).is_some(),
                    );
                    let sound = w.get::<VoiceLine>(h.entity).map(|l| l.audio.id());
                    let has_sound = sound.is_some_and(|id| w.resource::<Assets<AudioSource>>().iter().any(|(i, _)| i.untyped() == id));
                    format!(
                        "{} {:?} model {model:?} (line, baked, stream) {kind:?} sound present {has_sound} events {:?} set {:?} built {}",
                        h.entity,
                        w.get::<LineState>(h.entity),
                        log.0.lock().unwrap().get(&h.entity),
                        h.line_set,
                        w.get::<FaceBuilt>(h.entity).is_some()
                    )
                })
                .collect::<Vec<_>>()
        });
        step(&mut app, &mut frame);
        std::thread::sleep(Duration::from_millis(1));
        waited += 1;
    }
    // the blend back to neutral (0.15 s)
    for _ in 0..12 {
        step(&mut app, &mut frame);
    }
    for h in &heads {
        let face = app.world().get::<FaceCode>(h.entity).unwrap();
        assert_eq!(
            face.activity,
            0.0,
            "seed {seed}: head {} not neutral after its line: {:?}, line set {:?}, events {:?}, clock {:?}, stream {}",
            h.entity,
            app.world().get::<LineState>(h.entity),
            h.line_set,
            log.0.lock().unwrap().get(&h.entity),
            app.world().get::<SpeechClock>(h.entity),
            h.stream.is_some()
        );
        if let Some(w) = app.world().get::<MorphWeights>(h.entity) {
            let w = w.weights();
            assert!(w.iter().take(voca::CODE_DIM + 1).all(|x| *x == 0.0), "seed {seed}: head {} weights {:?}", h.entity, &w[..8]);
        }
    }

    // every head gone and every handle dropped: back to the counts before the churn
    for h in heads.drain(..) {
        app.world_mut().despawn(h.entity);
    }
    drop((head_h, model_a, model_b, model_c, models, bakes, sounds, model_b_value));
    for _ in 0..10 {
        step(&mut app, &mut frame);
    }
    assert_eq!(counts(&mut app), baseline, "seed {seed}: left behind after the churn");
}

#[test]
fn a_thousand_heads_of_churn_leave_nothing_behind() {
    for seed in [1, 2] {
        run(seed, 1000);
    }
}

/// `VOCA_CHAOS_SEEDS=N cargo test -p bevy_voca chaos_random_seeds -- --ignored --nocapture`:
/// N seeds (default 20) from the clock, each printed first so a failure can be rerun
/// (`VOCA_CHAOS_SEED=S VOCA_CHAOS_SEEDS=1` runs seed S).
#[test]
#[ignore = "minutes of churn; run by hand"]
fn chaos_random_seeds() {
    let n: u64 = std::env::var("VOCA_CHAOS_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let base = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    let given: Option<u64> = std::env::var("VOCA_CHAOS_SEED").ok().and_then(|s| s.parse().ok());
    for i in 0..n {
        let seed = given.unwrap_or_else(|| SplitMix(base ^ i).next_u64());
        println!("chaos seed {seed}");
        run(seed, 1000);
    }
}
