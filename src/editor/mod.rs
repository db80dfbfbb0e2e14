//! The view layer: 3D view, orbit camera, picking and dragging, green rectangle frames and
//! red paths, egui panels and file dialogs, as one sub-plugin per concern. Everything it
//! changes goes through the planning plugin's edit messages, so the headless tests exercise
//! the same commands.

mod camera;
mod capture;
mod experiments;
mod files;
mod flat;
mod frames;
mod interaction;
mod live;
mod palette;
mod panels;
mod scene_view;
mod settings;
mod zones;

use camera::*;
use files::*;
use frames::*;
use interaction::*;
use live::*;
use scene_view::*;

use crate::ecs::{PlanningPlugin, RouteRequest, Routes};
use bevy::prelude::*;
use bevy_egui::EguiPlugin;
use driveway_core::scene::Layout;
use glam::DVec3;
use std::collections::HashMap;
use std::path::PathBuf;

/// Options from the command line.
#[derive(Debug, Clone, Default)]
pub struct EditorOptions {
    /// Save a screenshot here once the plan is on screen, then exit.
    pub screenshot: Option<PathBuf>,
    /// Frames to wait (after planning) before the screenshot.
    pub frames: u32,
    /// Start with the view cut at this height (m).
    pub cut: Option<f32>,
    /// Camera (eye, target) to start from instead of framing everything.
    pub camera: Option<(Vec3, Vec3)>,
    /// Routes to show from the start.
    pub routes: Vec<RouteRequest>,
    /// Once the first plan is on screen, move this object here (as a drag release would);
    /// the screenshot then waits for the replan.
    pub then_move: Option<(String, [f64; 3])>,
    /// Once planned, start the simulation paused at this simulation time (s).
    pub sim_time: Option<f64>,
    /// Run the whole simulation for this many hours at start (its statistics and Gantt
    /// chart shown); the screenshot waits for it.
    pub whole_run: Option<f64>,
    /// The layout given could not be opened: say so in a window (the editor starts empty).
    pub open_error: Option<String>,
    /// Run this experiment file at the start (its results shown); the screenshot waits.
    pub experiment: Option<PathBuf>,
}

/// Opens the editor window on a layout; returns when the window closes.
pub fn run(layout: Layout, opts: EditorOptions) {
    let title = window_title(&layout, false);
    App::new()
        .add_plugins(
            DefaultPlugins
                .set(WindowPlugin {
                    primary_window: Some(Window {
                        title,
                        resolution: (1600u32, 900u32).into(),
                        ..default()
                    }),
                    close_when_requested: false,
                    ..default()
                })
                .set(bevy::log::LogPlugin {
                    filter: "wgpu=error,naga=warn,bevy_render=warn,driveway=info".into(),
                    ..default()
                }),
        )
        .add_plugins((
            MeshPickingPlugin,
            EguiPlugin::default(),
            flat::FlatMaterialPlugin,
        ))
        // Draw on input, not continuously: the replanning task gets the cores, and a
        // software renderer does not burn them while nothing moves. `pace_frames` asks for
        // frames while something animates; a finished replan wakes the loop itself.
        .insert_resource(bevy::winit::WinitSettings {
            focused_mode: bevy::winit::UpdateMode::reactive(IDLE_TICK),
            unfocused_mode: bevy::winit::UpdateMode::reactive(IDLE_TICK),
        })
        .add_plugins(PlanningPlugin { layout })
        .insert_resource(Routes::new(opts.routes.clone()))
        .add_plugins(EditorPlugin { opts })
        .run();
}

/// Longest wait between frames when nothing happens (background dialogs are polled then).
const IDLE_TICK: std::time::Duration = std::time::Duration::from_millis(1000);

fn window_title(layout: &Layout, modified: bool) -> String {
    let name = layout
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "demo factory".into());
    format!("Driveway — {name}{}", if modified { " *" } else { "" })
}

/// The view layer: one sub-plugin per concern, over the planning plugin's resources.
pub struct EditorPlugin {
    pub opts: EditorOptions,
}

impl Plugin for EditorPlugin {
    fn build(&self, app: &mut App) {
        let o = &self.opts;
        app.insert_resource(settings::Settings::load());
        app.insert_resource(View {
            cut: o.cut,
            show_rects: HashMap::new(),
            snap: false,
            selected: None,
            route_vehicle: None,
            route_start: None,
            selected_route: None,
            palette: None,
            palette_drop: None,
            mesh_size: None,
            help: false,
            message: None,
            confirm_quit: false,
            drawn_generation: None,
            panel_width: 0.0,
            on_screen_ms: None,
            on_screen_generation: None,
            levels: Vec::new(),
            cut_chosen: o.cut.is_some(),
            sim_open: o.sim_time.is_some() || o.whole_run.is_some(),
            open_error: o.open_error.clone(),
            zone_tool: false,
            zone_draft: None,
            selected_zone: None,
        })
        .add_plugins((
            frames::FramesPlugin,
            camera::CameraPlugin { start: o.camera },
            scene_view::SceneViewPlugin,
            interaction::InteractionPlugin,
            files::FilesPlugin,
            capture::CapturePlugin {
                screenshot: o.screenshot.clone(),
                frames: o.frames,
                then_move: o.then_move.clone(),
                sim_time: o.sim_time,
                whole_run: o.whole_run,
            },
            panels::PanelsPlugin,
            palette::PalettePlugin,
            live::LiveModelsPlugin,
            experiments::ExperimentsPlugin {
                start: o.experiment.clone(),
            },
        ));
    }
}

/// What the planner sees and has chosen in the view (shared by the sub-plugins).
#[derive(Resource)]
pub(super) struct View {
    pub(super) cut: Option<f32>,
    pub(super) show_rects: HashMap<String, bool>,
    pub(super) snap: bool,
    pub(super) selected: Option<String>,
    pub(super) route_vehicle: Option<String>,
    pub(super) route_start: Option<DVec3>,
    /// The connection route highlighted (index into `Routes::connections`).
    pub(super) selected_route: Option<usize>,
    /// The palette entry (object to copy) being dragged into the view.
    pub(super) palette: Option<String>,
    /// A palette entry let go over the view: the object to copy and the screen point.
    pub(super) palette_drop: Option<(String, Vec2)>,
    /// The inspector's last measured mesh: its file and frame, and its size.
    pub(super) mesh_size: Option<((PathBuf, driveway_core::scene::MeshFrame), DVec3)>,
    pub(super) help: bool,
    pub(super) message: Option<String>,
    pub(super) confirm_quit: bool,
    pub(super) drawn_generation: Option<u64>,
    /// Right edge of the side panel in physical pixels.
    pub(super) panel_width: f32,
    /// Edit-to-screen time of the last replan (ms), and the plan it was measured for.
    pub(super) on_screen_ms: Option<f64>,
    pub(super) on_screen_generation: Option<u64>,
    pub(super) levels: Vec<f64>,
    /// The cut came from the command line: keep it.
    pub(super) cut_chosen: bool,
    /// Open the simulation panel from the start (`--sim-time`).
    pub(super) sim_open: bool,
    /// Why the layout could not be opened, shown in a window until dismissed.
    pub(super) open_error: Option<String>,
    /// A left drag on a floor draws a traffic zone.
    pub(super) zone_tool: bool,
    pub(super) zone_draft: Option<zones::ZoneDraft>,
    pub(super) selected_zone: Option<String>,
}

/// The controls, shown in the help window and the README.
pub const HELP: &[(&str, &str)] = &[
    (
        "left drag",
        "move a machine, truck, shelf or conveyor on its floor; drag a green home marker",
    ),
    (
        "left drag, zone tool on",
        "draw a traffic zone on a floor; a drag inside a zone moves it (Zones section: rule, vehicles, place, delete)",
    ),
    (
        "drag from the Palette",
        "drop a copy of that object on the floor under the pointer (snapped; ctrl+Z undoes it)",
    ),
    ("click", "select an object"),
    (
        "shift+click",
        "route start, then goal (for the vehicle chosen under Routes)",
    ),
    ("right drag", "orbit"),
    ("middle drag", "pan"),
    ("wheel", "zoom"),
    ("W A S D / Q E", "pan / turn the camera"),
    ("F", "frame all"),
    ("G", "frame the selection"),
    ("R / shift+R", "rotate the selection by 90° / 15°"),
    ("Delete", "delete the selection"),
    ("ctrl+D", "duplicate the selection"),
    ("ctrl+Z / ctrl+Y", "undo / redo"),
    ("ctrl+S / ctrl+O", "save / open"),
    ("Esc", "clear selection and route start"),
    ("H or F1", "this help"),
];
