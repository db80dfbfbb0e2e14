//! Frames on demand: the window draws on input, while something animates and when a plan
//! arrives; the frame that first shows a plan reports when it was presented.

use super::*;
use crate::ecs::{LiveSimulation, Planning};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::egui;
use std::collections::HashMap;
use std::sync::Arc;

/// Frames on demand and the edit-to-screen measurement.
pub(super) struct FramesPlugin;

impl Plugin for FramesPlugin {
    fn build(&self, app: &mut App) {
        // Shaders compile in the background (seconds under a software renderer); a picture
        // waits until no pipeline is pending, or meshes would be missing from it.
        let ready = RendererReady::default();
        let presented = Presented::default();
        if let Some(render) = app.get_sub_app_mut(bevy::render::RenderApp) {
            render
                .insert_resource(ready.clone())
                .insert_resource(presented.clone())
                .add_systems(bevy::render::Render, report_pipelines)
                .add_systems(
                    bevy::render::Render,
                    report_presented.in_set(bevy::render::RenderSystems::Cleanup),
                );
        }
        app.insert_resource(ready)
            .insert_resource(presented)
            .init_resource::<FramePlan>()
            .add_plugins(bevy::render::extract_resource::ExtractResourcePlugin::<
                FramePlan,
            >::default())
            .add_systems(Startup, wake_on_plan)
            .add_systems(
                PreUpdate,
                drop_repeated_modifiers
                    .after(bevy_egui::EguiPreUpdateSet::ProcessInput)
                    .before(bevy_egui::EguiPreUpdateSet::BeginPass),
            )
            // After egui has asked for its frames (PostUpdate).
            .add_systems(Last, pace_frames);
    }
}

/// A finished replan wakes the event loop, which otherwise sleeps until input or the idle tick.
pub(super) fn wake_on_plan(
    proxy: Res<bevy::winit::EventLoopProxyWrapper>,
    mut planning: ResMut<Planning>,
) {
    let proxy = (**proxy).clone();
    planning.wake = Some(Arc::new(move || {
        let _ = proxy.send_event(bevy::winit::WinitUserEvent::WakeUp);
    }));
}

/// Frames on demand: continuously while the simulation plays or the camera moves by key
/// or button, and a couple more after a new plan is drawn. The frame that draws a new plan
/// tells the render world which edit it shows ([`FramePlan`]); once that frame has been
/// presented, the time since the edit is logged and shown in the panel.
/// What asks for frames: a plan in the making, the simulation, camera keys and buttons, a
/// whole run in the background.
#[derive(SystemParam)]
pub(super) struct FrameAsks<'w> {
    planning: Res<'w, Planning>,
    live: Res<'w, LiveSimulation>,
    keys: Res<'w, ButtonInput<KeyCode>>,
    buttons: Res<'w, ButtonInput<MouseButton>>,
    dialogs: Res<'w, Dialogs>,
}

pub(super) fn pace_frames(
    mut view: ResMut<View>,
    asks: FrameAsks,
    presented: Res<Presented>,
    mut frame_plan: ResMut<FramePlan>,
    mut shown: Local<Option<(u64, u32)>>,
    mut redraw: ResMut<Messages<bevy::window::RequestRedraw>>,
) {
    let camera_keys = [
        KeyCode::KeyW,
        KeyCode::KeyA,
        KeyCode::KeyS,
        KeyCode::KeyD,
        KeyCode::KeyQ,
        KeyCode::KeyE,
    ];
    let animating = (asks.live.playing && asks.live.sim.is_some())
        || asks.keys.any_pressed(camera_keys)
        || asks.buttons.get_pressed().next().is_some()
        || asks.dialogs.simulation.is_some();
    if let Some(g) = view.drawn_generation
        && shown.is_none_or(|(seen, _)| seen != g)
    {
        *shown = Some((g, 0));
        // A drag's local update may show an older generation than the newest edit's.
        if let Some(edit) = asks.planning.edit_time(g) {
            *frame_plan = FramePlan(Some((g, edit)));
        }
    }
    if let Some((g, ms)) = presented.take() {
        view.on_screen_ms = Some(ms);
        view.on_screen_generation = Some(g);
    }
    // egui asks for a follow-up frame after its panel changed ("replanning…"); on a
    // software renderer that frame would take the cores from the replan and show nothing
    // new. The finished replan wakes the window itself.
    if asks.planning.running() && !animating {
        redraw.clear();
    }
    // A couple of frames for any new plan (the overlays are built on the first), and one
    // more to put the presented time into the panel.
    if let Some((g, frames)) = shown.as_mut()
        && (*frames < 2
            || (*g == asks.planning.generation
                && view.on_screen_generation != Some(*g)
                && *frames < 30))
    {
        *frames += 1;
        redraw.write(bevy::window::RequestRedraw);
    }
    if animating || (asks.planning.busy() && !asks.planning.running()) {
        // Also while an edit waits out the debounce: its replan starts on a later frame.
        redraw.write(bevy::window::RequestRedraw);
    }
}

/// The edit whose plan the frame being drawn shows first, for the render world.
#[derive(Resource, Clone, Default, bevy::render::extract_resource::ExtractResource)]
pub(super) struct FramePlan(pub(super) Option<(u64, std::time::Instant)>);

/// Filled by the render world once the frame that first shows a plan has been presented:
/// the plan's generation and the time (ms) from its edit.
#[derive(Resource, Clone, Default)]
pub(super) struct Presented(pub(super) Arc<std::sync::Mutex<Option<(u64, f64)>>>);

impl Presented {
    pub(super) fn take(&self) -> Option<(u64, f64)> {
        self.0.lock().ok()?.take()
    }
}

/// After the frame is rendered and presented (the cleanup set runs after both). The
/// queue may still be executing it (a software renderer draws on its own threads), so
/// this one frame is waited for.
pub(super) fn report_presented(
    plan: Option<Res<FramePlan>>,
    presented: Res<Presented>,
    device: Res<bevy::render::renderer::RenderDevice>,
    mut last: Local<Option<u64>>,
) {
    let Some(FramePlan(Some((g, edit)))) = plan.as_deref() else {
        return;
    };
    if *last == Some(*g) {
        return;
    }
    *last = Some(*g);
    let _ = device.poll(bevy::render::render_resource::PollType::wait_indefinitely());
    let ms = driveway_core::pipeline::ms(*edit);
    info!("generation {g} on screen {ms:.0} ms after the edit");
    if let Ok(mut slot) = presented.0.lock() {
        *slot = Some((*g, ms));
    }
}

/// bevy_egui reports the modifier keys as an event on every frame, and egui repaints
/// (so Bevy redraws) on any event: the window would never go idle. Only a change is kept.
pub(super) fn drop_repeated_modifiers(
    mut inputs: Query<(Entity, &mut bevy_egui::EguiInput)>,
    mut last: Local<HashMap<Entity, egui::Modifiers>>,
) {
    for (entity, mut input) in &mut inputs {
        input.events.retain(|e| match e {
            egui::Event::ModifiersChanged(m) => last.insert(entity, *m) != Some(*m),
            _ => true,
        });
    }
}

/// Whether the render world had no pipeline waiting to compile on its last frame.
#[derive(Resource, Clone, Default)]
pub(super) struct RendererReady(pub(super) Arc<std::sync::atomic::AtomicBool>);

impl RendererReady {
    pub(super) fn get(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

pub(super) fn report_pipelines(
    cache: Res<bevy::render::render_resource::PipelineCache>,
    ready: Res<RendererReady>,
) {
    let idle = cache.waiting_pipelines().next().is_none();
    ready.0.store(idle, std::sync::atomic::Ordering::Relaxed);
}
