//! [`VocaInspectorPlugin`] (feature `inspector`): an egui panel for a talking head, to tune a
//! character while the game runs: the style mix, identity shapes, head pose and gaze, play,
//! pause and seek, and a live plot of the lip distance.

use std::collections::VecDeque;

use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};

use crate::assets::{BakedClip, HeadAsset, VocaModelAsset};
use crate::face::{FaceBuilt, FaceShape, HeadPose, TalkingHead};
use crate::line::{BakedLine, FaceCode, LineState, SpeechClock, VoiceLine};
use crate::style::SpeakingStyle;

/// Adds an egui window that inspects one [`TalkingHead`]: the one marked [`Inspected`], or the
/// only one. Adds `bevy_egui`'s `EguiPlugin` if the app has none.
#[derive(Default)]
pub struct VocaInspectorPlugin;

/// Marks the head the inspector shows (needed only when there are several).
#[derive(Component, Reflect, Clone, Copy, Debug, Default)]
#[reflect(Component)]
pub struct Inspected;

impl Plugin for VocaInspectorPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<EguiPlugin>() {
            app.add_plugins(EguiPlugin::default());
        }
        app.init_resource::<InspectorState>().add_systems(EguiPrimaryContextPass, inspector);
    }
}

/// What the panel remembers between frames.
#[derive(Resource, Default)]
struct InspectorState {
    head: Option<Entity>,
    yaw: f32,
    pitch: f32,
    gaze: [f32; 2],
    /// Lip gap (mm) of the last frames, for the plot.
    gaps: VecDeque<f32>,
}

type HeadItems<'a> = (
    Entity,
    &'a TalkingHead,
    &'a mut SpeakingStyle,
    &'a mut FaceShape,
    &'a mut HeadPose,
    &'a mut SpeechClock,
    &'a FaceCode,
    Option<&'a VoiceLine>,
    Option<&'a LineState>,
    Option<&'a FaceBuilt>,
    Option<&'a BakedLine>,
    Has<Inspected>,
);

/// The lip gap of the face's code this frame (mm), through the decoder rows of the two inner-lip
/// landmarks: the model's decoder, or the bake's targets and base.
fn lip_gap(
    head: &voca::head::HeadModel,
    model: Option<&voca::net::VocaModel>,
    bake: Option<&voca::baked::BakedClip>,
    code: &FaceCode,
) -> Option<f32> {
    let (u, l) = (head.landmark("lip_upper_inner").ok()?, head.landmark("lip_lower_inner").ok()?);
    let at = |v: usize, k: usize| {
        let (bias, column): (f32, Box<dyn Fn(usize) -> f32>) = match (model, bake) {
            (Some(m), _) => {
                let dec = m.decoder();
                let row = v * 3 + k;
                (dec.bias[row], Box::new(move |j| dec.weight[row * voca::CODE_DIM + j]))
            }
            (None, Some(b)) => (b.base[[v, k]] - head.template[[v, k]], Box::new(move |j| b.deltas[[j, v, k]])),
            (None, None) => (0.0, Box::new(|_| 0.0)),
        };
        let mut x = head.template[[v, k]] + bias * code.activity;
        for (j, c) in code.code.iter().enumerate() {
            x += column(j) * c * code.activity;
        }
        x
    };
    Some(1e3 * (0..3).map(|k| (at(u, k) - at(l, k)).powi(2)).sum::<f32>().sqrt())
}

fn inspector(
    mut contexts: EguiContexts,
    mut state: ResMut<InspectorState>,
    mut heads: Query<HeadItems>,
    models: Res<Assets<VocaModelAsset>>,
    baked_clips: Res<Assets<BakedClip>>,
    head_assets: Res<Assets<HeadAsset>>,
    #[cfg(feature = "kira")] mut instances: Option<ResMut<Assets<bevy_kira_audio::AudioInstance>>>,
) -> Result {
    let marked = heads.iter().filter(|h| h.11).count();
    let pick = heads.iter().filter(|h| marked == 0 || h.11).map(|h| h.0).collect::<Vec<_>>();
    let [entity] = pick[..] else { return Ok(()) };
    let Ok((_, th, mut style, mut shape, mut pose, mut clock, code, line, line_state, built, baked, _)) = heads.get_mut(entity) else {
        return Ok(());
    };
    if state.head != Some(entity) {
        *state = InspectorState { head: Some(entity), ..default() };
    }
    let Some(head) = head_assets.get(&th.head) else { return Ok(()) };
    let head = &head.0;
    let model = th.model.as_ref().and_then(|h| models.get(h)).map(|m| &*m.0);
    let bake = baked.and_then(|b| baked_clips.get(&b.0)).map(|b| &*b.clip);
    if let Some(gap) = lip_gap(head, model, bake, code) {
        state.gaps.push_back(gap);
        while state.gaps.len() > 240 {
            state.gaps.pop_front();
        }
    }
    let duration = line_state.and_then(LineState::duration).filter(|d| d.is_finite()).unwrap_or(0.0);
    #[cfg(feature = "kira")]
    let mut instance = match (line.and_then(|l| l.instance.as_ref()), instances.as_deref_mut()) {
        (Some(crate::Playback::Kira(h)), Some(instances)) => instances.get_mut(h),
        _ => None,
    };
    let ctx = contexts.ctx_mut()?;
    egui::Window::new("bevy_voca").default_width(260.0).default_pos((8.0, 8.0)).show(ctx, |ui| {
        ui.heading("bevy_voca");
        let status = match line_state {
            None if line.is_none() => "no line".to_string(),
            Some(s) if s.error().is_some() => format!("failed: {}", s.error().map(|e| e.to_string()).unwrap_or_default()),
            Some(s) if s.is_ready() => format!("line ready ({duration:.2} s)"),
            _ => "line waiting (loading or inferring)".to_string(),
        };
        ui.label(status);
        ui.horizontal(|ui| {
            #[cfg(feature = "kira")]
            if let Some(i) = instance.as_mut() {
                let playing = matches!(i.state(), bevy_kira_audio::PlaybackState::Playing { .. });
                if ui.button(if playing { "pause" } else { "play" }).clicked() {
                    if playing {
                        i.pause(bevy_kira_audio::AudioTween::default());
                    } else {
                        i.resume(bevy_kira_audio::AudioTween::default());
                    }
                }
                ui.label(format!("{:.2} s", clock.time));
                return;
            }
            if ui.button(if clock.running { "pause" } else { "play" }).clicked() {
                clock.running = !clock.running;
            }
            ui.label(format!("{:.2} s", clock.time));
        });
        let mut t = clock.time.clamp(0.0, duration.max(0.01));
        if ui.add(egui::Slider::new(&mut t, 0.0..=duration.max(0.01)).text("seek")).changed() {
            clock.time = t;
            #[cfg(feature = "kira")]
            if let Some(i) = instance.as_mut() {
                i.seek_to(f64::from(t));
            }
        }
        ui.separator();
        match (model, bake) {
            (Some(model), _) => {
                ui.label("style mix");
                for (k, name) in model.meta().styles.iter().enumerate() {
                    if let Some(w) = style.weights.get_mut(k) {
                        ui.add(egui::Slider::new(w, 0.0..=1.0).text(name));
                    }
                }
            }
            (None, Some(b)) => {
                ui.label(format!("baked line, style mix {:?} (fixed at bake time)", b.style_weights));
            }
            (None, None) => {}
        }
        if style.weights.iter().all(|w| *w <= 0.0) {
            style.weights[0] = 1.0;
        }
        ui.separator();
        // the identity components the face carries as morph targets (Bevy's morph-texture
        // budget limits how many fit beside the 50 code columns)
        let identity = built.map(FaceBuilt::identity_count).unwrap_or(0);
        ui.label(format!("identity ({identity} of {} components on this face)", head.shape.len()));
        if shape.coefficients.len() < head.shape.len() {
            shape.coefficients.resize(head.shape.len(), 0.0);
        }
        for (k, name) in head.shape.names.iter().enumerate().take(identity.min(8)) {
            ui.add(egui::Slider::new(&mut shape.coefficients[k], -1.0..=1.0).text(name));
        }
        ui.separator();
        ui.label("head pose and gaze");
        let mut turned = ui.add(egui::Slider::new(&mut state.yaw, -0.6..=0.6).text("yaw")).changed();
        turned |= ui.add(egui::Slider::new(&mut state.pitch, -0.4..=0.4).text("pitch")).changed();
        let g0 = ui.add(egui::Slider::new(&mut state.gaze[0], -0.3..=0.3).text("gaze x")).changed();
        let g1 = ui.add(egui::Slider::new(&mut state.gaze[1], -0.2..=0.2).text("gaze y")).changed();
        if turned {
            pose.neck = Some(Quat::from_euler(EulerRot::YXZ, state.yaw, state.pitch, 0.0));
        }
        if (g0 || g1)
            && let Ok(n) = head.landmark("nose_tip")
        {
            let nose = Vec3::new(head.template[[n, 0]], head.template[[n, 1]], head.template[[n, 2]]);
            pose.gaze = Some(nose + Vec3::new(state.gaze[0], state.gaze[1], 0.42));
        }
        ui.separator();
        ui.label("lip distance (mm), last 4 s");
        plot(ui, &state.gaps);
    });
    Ok(())
}

/// A line plot of the last lip gaps.
fn plot(ui: &mut egui::Ui, gaps: &VecDeque<f32>) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(ui.available_width(), 90.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(30));
    let top = gaps.iter().copied().fold(15.0f32, f32::max);
    let n = gaps.len().max(2);
    let points: Vec<egui::Pos2> = gaps
        .iter()
        .enumerate()
        .map(|(i, g)| {
            egui::pos2(rect.left() + rect.width() * i as f32 / (n - 1) as f32, rect.bottom() - rect.height() * (g / top).clamp(0.0, 1.0))
        })
        .collect();
    painter.add(egui::Shape::line(points, egui::Stroke::new(1.5, egui::Color32::from_rgb(240, 180, 90))));
    painter.text(
        rect.left_top() + egui::vec2(4.0, 2.0),
        egui::Align2::LEFT_TOP,
        format!("{top:.0} mm"),
        egui::FontId::proportional(11.0),
        egui::Color32::GRAY,
    );
}
