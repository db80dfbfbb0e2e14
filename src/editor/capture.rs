//! Scripted runs for pictures and measurements: `--screenshot`, `--move` and `--sim-time`.

use super::*;
use crate::ecs::{Document, DocumentEdit, Edit, Planning, SimControl};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use std::path::PathBuf;

/// `--screenshot`, `--move` and `--sim-time`.
pub(super) struct CapturePlugin {
    pub(super) screenshot: Option<PathBuf>,
    pub(super) frames: u32,
    pub(super) then_move: Option<(String, [f64; 3])>,
    pub(super) sim_time: Option<f64>,
    pub(super) whole_run: Option<f64>,
}

impl Plugin for CapturePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Capture {
            path: self.screenshot.clone(),
            frames: self.frames,
            countdown: None,
            exit_in: None,
            blank: false,
            then_move: self.then_move.clone(),
            settle: 3,
        })
        .insert_resource(ScriptedSim(self.sim_time))
        // A scripted run shows what it was asked for; otherwise the saved choice holds.
        .insert_resource(AutoPlay(
            self.screenshot.is_none()
                && self.sim_time.is_none()
                && self.whole_run.is_none()
                && self.then_move.is_none(),
        ))
        .insert_resource(ScriptedRun(self.whole_run))
        .add_systems(
            Update,
            (capture, scripted_simulation, scripted_whole_run, autoplay),
        );
    }
}

#[derive(Resource)]
pub(super) struct Capture {
    pub(super) path: Option<PathBuf>,
    pub(super) frames: u32,
    pub(super) countdown: Option<u32>,
    pub(super) exit_in: Option<u32>,
    pub(super) then_move: Option<(String, [f64; 3])>,
    /// Frames to draw, with no pipeline left to compile, after the first plan and before
    /// the scripted move.
    pub(super) settle: u32,
    /// The last capture came back blank (the renderer was still compiling its shaders).
    pub(super) blank: bool,
}

/// `--screenshot`: once the plan is on screen and N frames have passed, save and exit.
/// Whether the plan is on screen and the renderer is ready.
#[derive(SystemParam)]
pub(super) struct PlanOnScreen<'w> {
    planning: Res<'w, Planning>,
    view: Res<'w, View>,
    doc: Res<'w, Document>,
    ready: Res<'w, RendererReady>,
    dialogs: Res<'w, files::Dialogs>,
    run: Res<'w, ScriptedRun>,
    experiments: Res<'w, super::experiments::Experiments>,
}

/// What a scripted run sends: its move, the exit, and frames.
#[derive(SystemParam)]
pub(super) struct CaptureOutputs<'w> {
    edits: MessageWriter<'w, DocumentEdit>,
    exit: MessageWriter<'w, AppExit>,
    redraw: MessageWriter<'w, bevy::window::RequestRedraw>,
}

pub(super) fn capture(
    mut commands: Commands,
    mut cap: ResMut<Capture>,
    state: PlanOnScreen,
    mut out: CaptureOutputs,
) {
    // A scripted whole run must have reported too.
    let planned = !state.planning.busy()
        && state.view.drawn_generation == Some(state.planning.generation)
        && state.run.0.is_none()
        && state.dialogs.simulation.is_none()
        && !state.experiments.running();
    // The scripted move waits, as a user's drag would, until the first plan is drawn and
    // the renderer has compiled every pipeline: until then meshes whose shaders are still
    // compiling are left out of frames, which makes frames cheap and the timing flattering.
    if planned && cap.then_move.is_some() && (cap.settle > 0 || !state.ready.get()) {
        if state.ready.get() {
            cap.settle -= 1;
        }
        out.redraw.write(bevy::window::RequestRedraw);
        return;
    }
    if planned && let Some((object, position)) = cap.then_move.take() {
        let rotation_y_deg = state.doc.object(&object).map_or(0.0, |o| o.rotation_y_deg);
        info!("moving {object} to {position:?}");
        out.edits.write(DocumentEdit(Edit::Move {
            object,
            position,
            rotation_y_deg,
        }));
        return;
    }
    let Some(path) = cap.path.clone() else { return };
    // The window only draws on demand: keep frames coming until the picture is saved, but
    // not while a replan runs (the task wakes the window, as it does for a user).
    if !state.planning.busy() {
        out.redraw.write(bevy::window::RequestRedraw);
    }
    if cap.blank {
        cap.blank = false;
        cap.exit_in = None;
        cap.countdown = Some(cap.frames.max(3));
    }
    if let Some(n) = cap.exit_in {
        // The PNG is written a frame or two after the request.
        if n == 0 {
            out.exit.write(AppExit::Success);
        }
        cap.exit_in = Some(n.saturating_sub(1));
        return;
    }
    match cap.countdown {
        None if planned && cap.then_move.is_none() && state.ready.get() => {
            cap.countdown = Some(cap.frames.max(3));
        }
        None => {}
        Some(0) if !state.ready.get() => cap.countdown = Some(cap.frames.max(3)),
        Some(0) => {
            info!("saving screenshot to {}", path.display());
            let mut save = save_to_disk(path);
            commands.spawn(Screenshot::primary_window()).observe(
                move |shot: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                      mut cap: ResMut<Capture>| {
                    if is_blank(&shot.image) {
                        info!("the frame came back blank; waiting for the renderer");
                        cap.blank = true;
                    } else {
                        save(shot);
                    }
                },
            );
            cap.exit_in = Some(15);
        }
        Some(n) => cap.countdown = Some(n - 1),
    }
}

/// Whether every pixel of a captured frame is the same (nothing drawn yet).
pub(super) fn is_blank(image: &Image) -> bool {
    let Some(data) = image.data.as_ref() else {
        return true;
    };
    let px = image
        .texture_descriptor
        .format
        .block_copy_size(None)
        .unwrap_or(4) as usize;
    data.len() < px || data.chunks_exact(px).all(|p| p == &data[..px])
}

/// `--whole-run`: the hours of the whole run to start once, at the start.
#[derive(Resource)]
pub(super) struct ScriptedRun(pub(super) Option<f64>);

pub(super) fn scripted_whole_run(
    mut script: ResMut<ScriptedRun>,
    doc: Res<Document>,
    mut dialogs: ResMut<files::Dialogs>,
) {
    if let Some(hours) = script.0.take() {
        dialogs.sim_hours = hours;
        dialogs.simulation = Some(panels::spawn_simulation(doc.layout.clone(), hours));
    }
}

/// Start the live simulation once the first plan is in, when the settings say so.
#[derive(Resource)]
pub(super) struct AutoPlay(pub(super) bool);

fn autoplay(
    mut auto: ResMut<AutoPlay>,
    settings: Res<super::settings::Settings>,
    planning: Res<Planning>,
    doc: Res<Document>,
    mut controls: MessageWriter<SimControl>,
) {
    if !auto.0 || planning.busy() || planning.result.is_none() {
        return;
    }
    auto.0 = false;
    if settings.autoplay && !doc.layout.connections.is_empty() {
        controls.write(SimControl::Start);
    }
}

/// `--sim-time`: where the simulation is shown once the plan is on screen.
#[derive(Resource)]
pub(super) struct ScriptedSim(pub(super) Option<f64>);

pub(super) fn scripted_simulation(
    mut script: ResMut<ScriptedSim>,
    planning: Res<Planning>,
    mut controls: MessageWriter<SimControl>,
) {
    if planning.busy() {
        return;
    }
    if let Some(t) = script.0.take() {
        controls.write(SimControl::Start);
        controls.write(SimControl::Pause);
        controls.write(SimControl::RunTo(t));
    }
}
