//! The view layer: 3D view, orbit camera, picking and dragging, green rectangle frames and
//! red paths, egui panels and file dialogs. Everything it changes goes through the
//! planning plugin's `Edit` messages, so the headless tests exercise the same commands.

use crate::ecs::{
    Document, Edit, LiveSimulation, PlanConfig, Planning, PlanningPlugin, RouteRequest, Routes,
    SimControl,
};
use crate::scene::{Layout, LayoutObject, ObjMesh, Role};
use crate::vehicle::Preset;
use crate::voxel::Resolution;
use bevy::asset::RenderAssetUsages;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::picking::pointer::PointerButton;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy::tasks::{IoTaskPool, Task, futures::check_ready};
use bevy::window::{PrimaryWindow, WindowCloseRequested};
use bevy_egui::input::EguiWantsInput;
use bevy_egui::{EguiContexts, EguiGlobalSettings, EguiPlugin, EguiPrimaryContextPass, egui};
use glam::DVec3;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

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
            crate::flat::FlatMaterialPlugin,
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

pub struct EditorPlugin {
    pub opts: EditorOptions,
}

impl Plugin for EditorPlugin {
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
        // The panels' camera is spawned in `setup`.
        if let Some(mut egui) = app.world_mut().get_resource_mut::<EguiGlobalSettings>() {
            egui.auto_create_primary_context = false;
        }
        app.insert_resource(ready)
            .insert_resource(presented)
            .init_resource::<FramePlan>()
            .add_plugins(bevy::render::extract_resource::ExtractResourcePlugin::<
                FramePlan,
            >::default());
        app.insert_resource(View {
            cut: self.opts.cut,
            show_rects: HashMap::new(),
            snap: false,
            selected: None,
            route_vehicle: None,
            route_start: None,
            help: false,
            message: None,
            confirm_quit: false,
            drawn_generation: None,
            panel_width: 0.0,
            on_screen_ms: None,
            on_screen_generation: None,
            levels: Vec::new(),
            cut_chosen: self.opts.cut.is_some(),
            sim_open: self.opts.sim_time.is_some(),
        })
        .insert_resource(Capture {
            path: self.opts.screenshot.clone(),
            frames: self.opts.frames,
            countdown: None,
            exit_in: None,
            blank: false,
            then_move: self.opts.then_move.clone(),
            settle: 3,
        })
        .insert_resource(StartCamera(self.opts.camera))
        .insert_resource(ScriptedSim(self.opts.sim_time))
        .init_resource::<LiveStats>()
        .insert_resource(GlobalAmbientLight {
            color: Color::WHITE,
            brightness: 400.0,
            ..default()
        })
        .insert_resource(ClearColor(Color::srgb(0.78, 0.82, 0.86)))
        .insert_resource(Dialogs {
            sim_hours: 8.0,
            ..default()
        })
        .add_systems(Startup, (setup, configure_egui, wake_on_plan))
        .add_systems(
            PreUpdate,
            drop_repeated_modifiers
                .after(bevy_egui::EguiPreUpdateSet::ProcessInput)
                .before(bevy_egui::EguiPreUpdateSet::BeginPass),
        )
        .add_systems(
            Update,
            (
                sync_objects,
                rebuild_overlays.after(crate::ecs::PlanningSet),
                apply_cut,
                draw_paths,
                orbit_camera,
                keyboard,
                poll_dialogs,
                update_title,
                close_requests,
                capture,
                scripted_simulation,
                sync_vehicle_models.after(crate::ecs::LiveSimulationSet),
            ),
        )
        // After egui has asked for its frames (PostUpdate).
        .add_systems(Last, (pace_frames, fit_viewport))
        .add_systems(EguiPrimaryContextPass, panels);
    }
}

/// A finished replan wakes the event loop, which otherwise sleeps until input or the idle tick.
fn wake_on_plan(proxy: Res<bevy::winit::EventLoopProxyWrapper>, mut planning: ResMut<Planning>) {
    let proxy = (**proxy).clone();
    planning.wake = Some(Arc::new(move || {
        let _ = proxy.send_event(bevy::winit::WinitUserEvent::WakeUp);
    }));
}

/// Frames on demand: continuously while the simulation plays or the camera moves by key
/// or button, and a couple more after a new plan is drawn. The frame that draws a new plan
/// tells the render world which edit it shows ([`FramePlan`]); once that frame has been
/// presented, the time since the edit is logged and shown in the panel.
#[allow(clippy::too_many_arguments)]
fn pace_frames(
    mut view: ResMut<View>,
    planning: Res<Planning>,
    live: Res<LiveSimulation>,
    keys: Res<ButtonInput<KeyCode>>,
    buttons: Res<ButtonInput<MouseButton>>,
    dialogs: Res<Dialogs>,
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
    let animating = (live.playing && live.sim.is_some())
        || keys.any_pressed(camera_keys)
        || buttons.get_pressed().next().is_some()
        || dialogs.simulation.is_some();
    if let Some(g) = view.drawn_generation
        && shown.is_none_or(|(seen, _)| seen != g)
    {
        *shown = Some((g, 0));
        if g == planning.generation
            && let Some(edit) = planning.last_edit()
        {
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
    if planning.running() && !animating {
        redraw.clear();
    }
    // A couple of frames for any new plan (the overlays are built on the first), and one
    // more to put the presented time into the panel.
    if let Some((g, frames)) = shown.as_mut()
        && (*frames < 2
            || (*g == planning.generation && view.on_screen_generation != Some(*g) && *frames < 30))
    {
        *frames += 1;
        redraw.write(bevy::window::RequestRedraw);
    }
    if animating || (planning.busy() && !planning.running()) {
        // Also while an edit waits out the debounce: its replan starts on a later frame.
        redraw.write(bevy::window::RequestRedraw);
    }
}

/// The edit whose plan the frame being drawn shows first, for the render world.
#[derive(Resource, Clone, Default, bevy::render::extract_resource::ExtractResource)]
struct FramePlan(Option<(u64, std::time::Instant)>);

/// Filled by the render world once the frame that first shows a plan has been presented:
/// the plan's generation and the time (ms) from its edit.
#[derive(Resource, Clone, Default)]
struct Presented(Arc<std::sync::Mutex<Option<(u64, f64)>>>);

impl Presented {
    fn take(&self) -> Option<(u64, f64)> {
        self.0.lock().ok()?.take()
    }
}

/// After the frame is rendered and presented (the cleanup set runs after both). The
/// queue may still be executing it (a software renderer draws on its own threads), so
/// this one frame is waited for.
fn report_presented(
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
    let ms = crate::pipeline::ms(*edit);
    info!("generation {g} on screen {ms:.0} ms after the edit");
    if let Ok(mut slot) = presented.0.lock() {
        *slot = Some((*g, ms));
    }
}

/// bevy_egui reports the modifier keys as an event on every frame, and egui repaints
/// (so Bevy redraws) on any event: the window would never go idle. Only a change is kept.
fn drop_repeated_modifiers(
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

fn configure_egui(mut settings: ResMut<EguiGlobalSettings>, mut gizmos: ResMut<GizmoConfigStore>) {
    // Clicks and keys that egui uses never reach the 3D view.
    settings.enable_absorb_bevy_input_system = true;
    // Paths show through the floors above them.
    let (config, _) = gizmos.config_mut::<DefaultGizmoConfigGroup>();
    config.depth_bias = -1.0;
    config.line.width = 4.0;
}

#[derive(Resource)]
struct View {
    cut: Option<f32>,
    show_rects: HashMap<String, bool>,
    snap: bool,
    selected: Option<String>,
    route_vehicle: Option<String>,
    route_start: Option<DVec3>,
    help: bool,
    message: Option<String>,
    confirm_quit: bool,
    drawn_generation: Option<u64>,
    /// Right edge of the side panel in physical pixels.
    panel_width: f32,
    /// Edit-to-screen time of the last replan (ms), and the plan it was measured for.
    on_screen_ms: Option<f64>,
    on_screen_generation: Option<u64>,
    levels: Vec<f64>,
    /// The cut came from the command line: keep it.
    cut_chosen: bool,
    /// Open the simulation panel from the start (`--sim-time`).
    sim_open: bool,
}

#[derive(Resource)]
struct Capture {
    path: Option<PathBuf>,
    frames: u32,
    countdown: Option<u32>,
    exit_in: Option<u32>,
    then_move: Option<(String, [f64; 3])>,
    /// Frames to draw, with no pipeline left to compile, after the first plan and before
    /// the scripted move.
    settle: u32,
    /// The last capture came back blank (the renderer was still compiling its shaders).
    blank: bool,
}

#[derive(Resource)]
struct StartCamera(Option<(Vec3, Vec3)>);

/// File dialogs run as tasks; the app keeps drawing while they are open.
#[derive(Resource, Default)]
struct Dialogs {
    open: Option<Task<Option<PathBuf>>>,
    save_as: Option<Task<Option<PathBuf>>>,
    import: Option<Task<Option<PathBuf>>>,
    /// A simulation of the current layout running in the background, and its last result.
    simulation: Option<Task<Result<crate::sim::Report, String>>>,
    report: Option<crate::sim::Report>,
    sim_hours: f64,
}

/// Runs the layout's material flow on real paths for `hours` (in a task).
fn spawn_simulation(layout: Layout, hours: f64) -> Task<Result<crate::sim::Report, String>> {
    bevy::tasks::AsyncComputeTaskPool::get().spawn(async move {
        let (mut travel, vehicles) =
            crate::transport::PathTravel::new(&layout, Resolution::Cell(0.1))
                .map_err(|e| e.to_string())?;
        let model = crate::sim::Model::new(
            layout.stations.clone(),
            layout.connections.clone(),
            vehicles,
        )?;
        Ok(crate::sim::simulate(
            &model,
            &mut travel,
            &mut crate::sim::NearestIdle,
            hours * 3600.0,
            1,
            true,
        ))
    })
}

/// Each vehicle's activity over the run: busy from assignment to unloading (or failure).
fn gantt(ui: &mut egui::Ui, report: &crate::sim::Report) {
    let width = ui.available_width().max(100.0);
    let row = 14.0;
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(width, row * report.vehicles.len() as f32 + 4.0),
        egui::Sense::hover(),
    );
    let painter = ui.painter_at(rect);
    let x = |t: f64| rect.left() + 70.0 + (width - 72.0) * (t / report.until_s.max(1.0)) as f32;
    for (i, v) in report.vehicles.iter().enumerate() {
        let y0 = rect.top() + i as f32 * row;
        painter.text(
            egui::pos2(rect.left(), y0 + row * 0.5),
            egui::Align2::LEFT_CENTER,
            &v.name,
            egui::FontId::proportional(10.0),
            egui::Color32::LIGHT_GRAY,
        );
        let mut start = None;
        for e in report.log.iter().filter(|e| e.vehicle == v.name) {
            match e.event.as_str() {
                "assign" => start = Some(e.time),
                "unload" | "failed" => {
                    if let Some(s) = start.take() {
                        let color = if e.event == "failed" {
                            egui::Color32::RED
                        } else {
                            egui::Color32::from_rgb(60, 170, 90)
                        };
                        painter.rect_filled(
                            egui::Rect::from_min_max(
                                egui::pos2(x(s), y0 + 2.0),
                                egui::pos2(x(e.time).max(x(s) + 1.0), y0 + row - 2.0),
                            ),
                            0.0,
                            color,
                        );
                    }
                }
                _ => {}
            }
        }
    }
}

/// One object of the layout on screen (static geometry is cut into height bands so floors
/// above the cut can be hidden).
#[derive(Component)]
struct ObjectView {
    name: String,
    band_min: f32,
}

#[derive(Component)]
struct RectOverlay {
    vehicle: String,
}

/// Draggable marker of a vehicle's home.
#[derive(Component)]
struct HomeMarker {
    vehicle: String,
}

/// Draggable marker of a material-flow station.
#[derive(Component)]
struct StationMarker {
    station: String,
}

#[derive(Component)]
struct OrbitCamera {
    focus: Vec3,
    yaw: f32,
    pitch: f32,
    distance: f32,
}

impl OrbitCamera {
    fn transform(&self) -> Transform {
        let dir = Vec3::new(
            self.yaw.cos() * self.pitch.cos(),
            self.pitch.sin(),
            self.yaw.sin() * self.pitch.cos(),
        );
        Transform::from_translation(self.focus + dir * self.distance)
            .looking_at(self.focus, Vec3::Y)
    }

    fn look(eye: Vec3, target: Vec3) -> OrbitCamera {
        let d = eye - target;
        let distance = d.length().max(0.5);
        OrbitCamera {
            focus: target,
            yaw: d.z.atan2(d.x),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin(),
            distance,
        }
    }
}

fn role_color(role: Role) -> Color {
    match role {
        Role::Static | Role::Floor => Color::srgb(0.72, 0.72, 0.70),
        Role::Wall => Color::srgb(0.60, 0.62, 0.66),
        Role::Machine => Color::srgb(0.20, 0.42, 0.80),
        Role::Truck => Color::srgb(0.85, 0.55, 0.15),
        Role::Conveyor => Color::srgb(0.25, 0.25, 0.28),
        Role::Shelf => Color::srgb(0.85, 0.35, 0.20),
        Role::Robot => Color::srgb(0.95, 0.75, 0.10),
        Role::Pallet => Color::srgb(0.65, 0.50, 0.30),
    }
}

/// A flat-shaded Bevy mesh from triangles (local coordinates of the OBJ).
fn bevy_mesh(tris: &[[Vec3; 3]]) -> Mesh {
    let mut pos = Vec::with_capacity(tris.len() * 3);
    let mut nrm = Vec::with_capacity(tris.len() * 3);
    for t in tris {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        for p in t {
            pos.push(p.to_array());
            nrm.push(n.to_array());
        }
    }
    let idx: Vec<u32> = (0..pos.len() as u32).collect();
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, pos)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, nrm)
    .with_inserted_indices(Indices::U32(idx))
}

fn object_transform(o: &LayoutObject) -> Transform {
    Transform::from_translation(DVec3::from(o.position).as_vec3()).with_rotation(
        Quat::from_rotation_y((o.rotation_y_deg as f32).to_radians()),
    )
}

fn setup(
    mut commands: Commands,
    doc: Res<Document>,
    start: Res<StartCamera>,
    adapter: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
) {
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: false,
            ..default()
        },
        Transform::from_translation(SUN).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    let (lo, hi) = layout_bounds(&doc);
    let orbit = match start.0 {
        Some((eye, target)) => OrbitCamera::look(eye, target),
        None => frame(lo, hi),
    };
    let camera = commands
        .spawn((Camera3d::default(), orbit.transform(), orbit))
        .id();
    // The panels get a camera of their own over the whole window, drawn over the 3D view,
    // which draws only beside the side panel ([`fit_viewport`]). Both cameras keep the same
    // multisampling: cameras on one window that differ in it are a known crash in Bevy
    // 0.19 (bevy#25501).
    let panels = commands
        .spawn((
            bevy_egui::PrimaryEguiContext,
            Camera2d,
            bevy::camera::visibility::RenderLayers::none(),
            Camera {
                order: 1,
                output_mode: bevy::camera::CameraOutputMode::Write {
                    blend_state: Some(bevy::render::render_resource::BlendState::ALPHA_BLENDING),
                    clear_color: ClearColorConfig::None,
                },
                clear_color: ClearColorConfig::Custom(Color::NONE),
                ..default()
            },
        ))
        .id();
    // A software rasterizer (no GPU, as under Xvfb) spends its frames shading pixels, and
    // every frame it draws is time the replanning task does not get. 4x MSAA doubles a
    // frame, and the PBR material's per-pixel setup costs more than its lighting: with
    // diffuse-only flat shading a frame of the demo factory takes 35-45 ms, not 140-150.
    if adapter.is_some_and(|a| format!("{:?}", a.device_type) == "Cpu") {
        info!("software renderer: multisampling off, flat shading");
        commands.entity(camera).insert(Msaa::Off);
        commands.entity(panels).insert(Msaa::Off);
        commands.insert_resource(FlatShading);
    }
}

/// Camera that shows the box lo..hi from the south-west, above.
fn frame(lo: Vec3, hi: Vec3) -> OrbitCamera {
    let c = (lo + hi) * 0.5;
    let size = (hi - lo).length().max(2.0);
    OrbitCamera {
        focus: c,
        yaw: 1.9,
        pitch: 0.95,
        distance: size * 0.85,
    }
}

fn layout_bounds(doc: &Document) -> (Vec3, Vec3) {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    let dir = doc.layout.base_dir();
    for o in &doc.layout.objects {
        if let Some(m) = doc.meshes.get(&dir.join(&o.mesh)) {
            let tf = object_transform(o);
            for (_, tris) in &m.objects {
                for t in tris {
                    for p in t {
                        let w = tf.transform_point(*p);
                        lo = lo.min(w);
                        hi = hi.max(w);
                    }
                }
            }
        }
    }
    if !lo.is_finite() {
        return (Vec3::ZERO, Vec3::ONE);
    }
    (lo, hi)
}

type MeshKey = (PathBuf, i32);

/// Where the sun stands (its light falls towards the origin).
const SUN: Vec3 = Vec3::new(-30.0, 60.0, 20.0);

/// Present when the adapter is a software rasterizer: meshes get [`crate::flat::FlatMaterial`].
#[derive(Resource)]
struct FlatShading;

#[derive(Clone)]
enum RoleMaterial {
    Lit(Handle<StandardMaterial>),
    Flat(Handle<crate::flat::FlatMaterial>),
}

/// Keeps one entity per object (per height band for static geometry) in step with the
/// document: spawns new ones, moves moved ones, removes deleted ones.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn sync_objects(
    mut commands: Commands,
    doc: Res<Document>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut cache: Local<HashMap<MeshKey, Handle<Mesh>>>,
    mut flat_materials: ResMut<Assets<crate::flat::FlatMaterial>>,
    flat: Option<Res<FlatShading>>,
    mut materials_by_role: Local<HashMap<Role, RoleMaterial>>,
    mut views: Query<
        (Entity, &ObjectView, &mut Transform),
        (Without<HomeMarker>, Without<StationMarker>),
    >,
    mut homes: Query<
        (Entity, &HomeMarker, &mut Transform),
        (Without<ObjectView>, Without<StationMarker>),
    >,
    mut stations: Query<
        (Entity, &StationMarker, &mut Transform),
        (Without<ObjectView>, Without<HomeMarker>),
    >,
    mut marker_assets: Local<Option<(Handle<Mesh>, Handle<StandardMaterial>)>>,
    mut station_assets: Local<Option<(Handle<Mesh>, Handle<StandardMaterial>)>>,
) {
    if !doc.is_changed() {
        return;
    }
    let dir = doc.layout.base_dir();
    let mut present: HashMap<String, Vec<Entity>> = HashMap::new();
    for (e, v, _) in &views {
        present.entry(v.name.clone()).or_default().push(e);
    }
    for (name, ents) in &present {
        if doc.object(name).is_none() {
            for e in ents {
                commands.entity(*e).despawn();
            }
        }
    }
    for (_, v, mut tf) in &mut views {
        if let Some(o) = doc.object(&v.name) {
            let t = object_transform(o);
            if *tf != t {
                *tf = t;
            }
        }
    }
    for o in &doc.layout.objects {
        if present.contains_key(&o.name) {
            continue;
        }
        let Some(mesh) = doc.meshes.get(&dir.join(&o.mesh)).cloned() else {
            continue;
        };
        let material = materials_by_role
            .entry(o.role)
            .or_insert_with(|| {
                if flat.is_some() {
                    RoleMaterial::Flat(flat_materials.add(crate::flat::FlatMaterial {
                        color: role_color(o.role).to_linear(),
                        sun: SUN.normalize().extend(0.0),
                    }))
                } else {
                    RoleMaterial::Lit(materials.add(StandardMaterial {
                        base_color: role_color(o.role),
                        perceptual_roughness: 0.8,
                        ..default()
                    }))
                }
            })
            .clone();
        for (band, handle) in bands(&mesh, o, &dir, &mut cache, &mut meshes) {
            let mut entity = commands.spawn((
                Mesh3d(handle),
                object_transform(o),
                ObjectView {
                    name: o.name.clone(),
                    band_min: band,
                },
            ));
            match &material {
                RoleMaterial::Lit(m) => entity.insert(MeshMaterial3d(m.clone())),
                RoleMaterial::Flat(m) => entity.insert(MeshMaterial3d(m.clone())),
            };
            if o.role.is_movable() {
                entity
                    .observe(start_drag)
                    .observe(drag_object)
                    .observe(end_drag)
                    .observe(release_drag);
            }
            entity.observe(click_object);
        }
    }
    // Vehicle home markers.
    let (marker_mesh, marker_mat) = marker_assets
        .get_or_insert_with(|| {
            (
                meshes.add(Cylinder::new(0.35, 0.1)),
                materials.add(StandardMaterial {
                    base_color: Color::srgb(0.1, 0.8, 0.3),
                    unlit: true,
                    ..default()
                }),
            )
        })
        .clone();
    let mut have: HashMap<String, Entity> = HashMap::new();
    for (e, h, mut tf) in &mut homes {
        match doc
            .layout
            .vehicles
            .iter()
            .find(|v| v.name == h.vehicle)
            .and_then(|v| v.home)
        {
            Some(home) => {
                tf.translation = DVec3::from(home).as_vec3() + Vec3::Y * 0.05;
                have.insert(h.vehicle.clone(), e);
            }
            None => commands.entity(e).despawn(),
        }
    }
    // Station markers: small boxes at the drop-off points.
    let (st_mesh, st_mat) = station_assets
        .get_or_insert_with(|| {
            (
                meshes.add(Cuboid::new(0.5, 0.5, 0.5)),
                materials.add(StandardMaterial {
                    base_color: Color::srgb(0.6, 0.2, 0.9),
                    unlit: true,
                    ..default()
                }),
            )
        })
        .clone();
    let mut have_st: HashMap<String, Entity> = HashMap::new();
    for (e, m, mut tf) in &mut stations {
        match doc.layout.stations.iter().find(|s| s.name == m.station) {
            Some(s) => {
                tf.translation = DVec3::from(s.position).as_vec3() + Vec3::Y * 0.25;
                have_st.insert(m.station.clone(), e);
            }
            None => commands.entity(e).despawn(),
        }
    }
    for s in &doc.layout.stations {
        if !have_st.contains_key(&s.name) {
            commands
                .spawn((
                    Mesh3d(st_mesh.clone()),
                    MeshMaterial3d(st_mat.clone()),
                    Transform::from_translation(DVec3::from(s.position).as_vec3() + Vec3::Y * 0.25),
                    StationMarker {
                        station: s.name.clone(),
                    },
                ))
                .observe(drag_station)
                .observe(release_drag);
        }
    }
    for v in &doc.layout.vehicles {
        if let (Some(home), false) = (v.home, have.contains_key(&v.name)) {
            commands
                .spawn((
                    Mesh3d(marker_mesh.clone()),
                    MeshMaterial3d(marker_mat.clone()),
                    Transform::from_translation(DVec3::from(home).as_vec3() + Vec3::Y * 0.05),
                    HomeMarker {
                        vehicle: v.name.clone(),
                    },
                ))
                .observe(drag_home)
                .observe(release_drag);
        }
    }
}

/// Mesh handles for an object: one for movable objects, one per 0.5 m height band (by
/// triangle centre, in world height) for static geometry.
fn bands(
    mesh: &Arc<ObjMesh>,
    o: &LayoutObject,
    dir: &std::path::Path,
    cache: &mut HashMap<MeshKey, Handle<Mesh>>,
    meshes: &mut Assets<Mesh>,
) -> Vec<(f32, Handle<Mesh>)> {
    let path = dir.join(&o.mesh);
    let all: Vec<[Vec3; 3]> = mesh
        .objects
        .iter()
        .flat_map(|(_, t)| t.iter().copied())
        .collect();
    if o.role.is_movable() {
        let h = cache
            .entry((path, i32::MIN))
            .or_insert_with(|| meshes.add(bevy_mesh(&all)))
            .clone();
        return vec![(o.position[1] as f32, h)];
    }
    let lift = o.position[1] as f32;
    let mut by_band: HashMap<i32, Vec<[Vec3; 3]>> = HashMap::new();
    for t in all {
        let y = (t[0].y.min(t[1].y).min(t[2].y) + lift + 0.01) / 0.5;
        by_band.entry(y.floor() as i32).or_default().push(t);
    }
    let mut out: Vec<(f32, Handle<Mesh>)> = by_band
        .into_iter()
        .map(|(b, tris)| {
            let h = cache
                .entry((path.clone(), b))
                .or_insert_with(|| meshes.add(bevy_mesh(&tris)))
                .clone();
            (b as f32 * 0.5, h)
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Where a pointer ray meets the horizontal plane at height `y`.
fn pointer_on_plane(
    cameras: &Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    screen: Vec2,
    y: f32,
) -> Option<Vec3> {
    let (cam, tf) = cameras.iter().next()?;
    let ray = cam.viewport_to_world(tf, screen).ok()?;
    let t = ray.intersect_plane(Vec3::new(0.0, y, 0.0), InfinitePlane3d::new(Vec3::Y))?;
    Some(ray.get_point(t))
}

/// Offset between the grabbed point and the object's origin while dragging.
#[derive(Component)]
struct Grab {
    offset: Vec3,
    height: f32,
}

fn start_drag(
    ev: On<Pointer<DragStart>>,
    mut commands: Commands,
    objects: Query<&ObjectView>,
    doc: Res<Document>,
    mut view: ResMut<View>,
) {
    if ev.button != PointerButton::Primary {
        return;
    }
    let Ok(v) = objects.get(ev.entity) else {
        return;
    };
    let Some(o) = doc.object(&v.name) else { return };
    let pos = DVec3::from(o.position).as_vec3();
    let hit = ev.hit.position.unwrap_or(pos);
    view.selected = Some(v.name.clone());
    commands.entity(ev.entity).insert(Grab {
        offset: pos - Vec3::new(hit.x, pos.y, hit.z),
        height: pos.y,
    });
}

fn drag_object(
    ev: On<Pointer<Drag>>,
    objects: Query<(&ObjectView, Option<&Grab>)>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    doc: Res<Document>,
    view: Res<View>,
    mut edits: MessageWriter<Edit>,
) {
    if ev.button != PointerButton::Primary {
        return;
    }
    let Ok((v, Some(grab))) = objects.get(ev.entity) else {
        return;
    };
    let Some(o) = doc.object(&v.name) else { return };
    let Some(p) = pointer_on_plane(&cameras, ev.pointer_location.position, grab.height) else {
        return;
    };
    let mut target = p + grab.offset;
    if view.snap {
        target.x = (target.x * 2.0).round() / 2.0;
        target.z = (target.z * 2.0).round() / 2.0;
    }
    edits.write(Edit::Move {
        object: v.name.clone(),
        position: [target.x as f64, o.position[1], target.z as f64],
        rotation_y_deg: o.rotation_y_deg,
    });
}

fn end_drag(ev: On<Pointer<DragEnd>>, mut commands: Commands) {
    commands.entity(ev.entity).remove::<Grab>();
}

/// Letting go of anything draggable ends the drag's stream of edits: replan now.
fn release_drag(_: On<Pointer<DragEnd>>, mut ended: MessageWriter<crate::ecs::DragEnded>) {
    ended.write(crate::ecs::DragEnded);
}

fn drag_home(
    ev: On<Pointer<Drag>>,
    homes: Query<&HomeMarker>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    doc: Res<Document>,
    mut edits: MessageWriter<Edit>,
) {
    let Ok(h) = homes.get(ev.entity) else { return };
    let Some(v) = doc.layout.vehicles.iter().find(|v| v.name == h.vehicle) else {
        return;
    };
    let Some(home) = v.home else { return };
    let Some(p) = pointer_on_plane(&cameras, ev.pointer_location.position, home[1] as f32) else {
        return;
    };
    let mut v = v.clone();
    v.home = Some([p.x as f64, home[1], p.z as f64]);
    edits.write(Edit::SetVehicle(v));
}

fn drag_station(
    ev: On<Pointer<Drag>>,
    markers: Query<&StationMarker>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    doc: Res<Document>,
    mut edits: MessageWriter<Edit>,
) {
    let Ok(m) = markers.get(ev.entity) else {
        return;
    };
    let Some(s) = doc.layout.stations.iter().find(|s| s.name == m.station) else {
        return;
    };
    let y = s.position[1];
    let Some(p) = pointer_on_plane(&cameras, ev.pointer_location.position, y as f32) else {
        return;
    };
    edits.write(Edit::MoveStation {
        station: m.station.clone(),
        position: [p.x as f64, y, p.z as f64],
    });
}

/// Click selects; shift-click sets a route's start, then its goal.
fn click_object(
    ev: On<Pointer<Click>>,
    objects: Query<&ObjectView>,
    keys: Res<ButtonInput<KeyCode>>,
    doc: Res<Document>,
    mut view: ResMut<View>,
    mut routes: ResMut<Routes>,
) {
    if ev.button != PointerButton::Primary {
        return;
    }
    let shift = keys.pressed(KeyCode::ShiftLeft) || keys.pressed(KeyCode::ShiftRight);
    if shift {
        let Some(p) = ev.hit.position else { return };
        let p = p.as_dvec3();
        let vehicle = view
            .route_vehicle
            .clone()
            .or_else(|| doc.layout.vehicles.first().map(|v| v.name.clone()));
        let Some(vehicle) = vehicle else { return };
        match view.route_start.take() {
            None => view.route_start = Some(p),
            Some(from) => routes.requests.push(RouteRequest {
                vehicle,
                from,
                to: p,
            }),
        }
        return;
    }
    if let Ok(v) = objects.get(ev.entity) {
        view.selected = Some(v.name.clone());
    }
}

/// Rebuilds the retained rectangle frames when a new plan arrives (not every frame).
fn rebuild_overlays(
    mut commands: Commands,
    planning: Res<Planning>,
    mut view: ResMut<View>,
    mut gizmos: ResMut<Assets<GizmoAsset>>,
    old: Query<Entity, With<RectOverlay>>,
) {
    let Some(result) = planning.result.as_ref() else {
        return;
    };
    if view.drawn_generation == Some(result.generation) {
        return;
    }
    view.drawn_generation = Some(result.generation);
    for e in &old {
        commands.entity(e).despawn();
    }
    let Some(planned) = result.planned.as_ref() else {
        return;
    };
    let mut levels = Vec::new();
    for c in &planned.classes {
        let Ok(p) = &c.plan else { continue };
        let vox = planned.voxels_for(&c.request.class);
        if levels.is_empty() {
            levels = crate::surface::levels(vox, &p.surface);
        }
        let mut asset = GizmoAsset::new();
        let green = Color::srgb(0.05, 0.85, 0.15);
        for r in &p.rects.rects {
            let pts = r
                .outline(vox.cell)
                .map(|q| vox.to_world(q + Vec3::Y * 0.03).as_vec3());
            asset.linestrip([pts[0], pts[1], pts[2], pts[3], pts[0]], green);
        }
        let name = c.request.class.name.clone();
        let first = view.show_rects.is_empty();
        let shown = *view.show_rects.entry(name.clone()).or_insert(first);
        commands.spawn((
            Gizmo {
                handle: gizmos.add(asset),
                line_config: GizmoLineConfig {
                    width: 1.5,
                    ..default()
                },
                ..default()
            },
            if shown {
                Visibility::Visible
            } else {
                Visibility::Hidden
            },
            RectOverlay { vehicle: name },
        ));
    }
    // First plan: cut the roof away above the highest floor unless the user chose a cut.
    if view.levels.is_empty()
        && !view.cut_chosen
        && let Some(top) = levels.iter().copied().reduce(f64::max)
    {
        view.cut = Some(top as f32 + 2.5);
    }
    view.levels = levels;
}

fn apply_cut(
    view: Res<View>,
    doc: Res<Document>,
    mut objects: Query<(&ObjectView, &mut Visibility), Without<RectOverlay>>,
    mut overlays: Query<(&RectOverlay, &mut Visibility), Without<ObjectView>>,
) {
    if !view.is_changed() && !doc.is_changed() {
        return;
    }
    for (o, mut vis) in &mut objects {
        let show = view.cut.is_none_or(|c| o.band_min < c);
        vis.set_if_neq(if show {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        });
    }
    for (r, mut vis) in &mut overlays {
        let show = view.show_rects.get(&r.vehicle).copied().unwrap_or(false);
        vis.set_if_neq(if show {
            Visibility::Visible
        } else {
            Visibility::Hidden
        });
    }
}

fn draw_paths(routes: Res<Routes>, view: Res<View>, mut gizmos: Gizmos) {
    let red = Color::srgb(0.95, 0.05, 0.05);
    for r in routes.results.iter().filter(|r| r.found) {
        let pts: Vec<Vec3> = r
            .points
            .iter()
            .map(|p| p.as_vec3() + Vec3::Y * 0.12)
            .collect();
        gizmos.linestrip(pts.iter().copied(), red);
        // Doubled just above, so the path reads at a distance.
        gizmos.linestrip(pts.iter().map(|p| *p + Vec3::Y * 0.04), red);
    }
    if let Some(s) = view.route_start {
        gizmos.sphere(Isometry3d::from_translation(s.as_vec3()), 0.3, red);
    }
}

fn orbit_camera(
    mut cams: Query<(&mut OrbitCamera, &mut Transform)>,
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    egui_input: Res<EguiWantsInput>,
    time: Res<Time>,
) {
    let Ok((mut cam, mut tf)) = cams.single_mut() else {
        return;
    };
    let d = motion.delta;
    let pointer_free = !egui_input.wants_any_pointer_input();
    if pointer_free && buttons.pressed(MouseButton::Right) {
        cam.yaw += d.x * 0.005;
        cam.pitch = (cam.pitch + d.y * 0.005).clamp(-1.5, 1.5);
    }
    if pointer_free && buttons.pressed(MouseButton::Middle) {
        let right = tf.right().as_vec3();
        let fwd = Vec3::new(tf.forward().x, 0.0, tf.forward().z).normalize_or_zero();
        let s = cam.distance * 0.0015;
        cam.focus += -right * d.x * s + fwd * d.y * s;
    }
    if pointer_free && scroll.delta.y != 0.0 {
        cam.distance = (cam.distance * (1.0 - scroll.delta.y * 0.1)).clamp(1.0, 500.0);
    }
    if !egui_input.wants_any_keyboard_input() {
        let dt = time.delta_secs();
        let fwd = Vec3::new(tf.forward().x, 0.0, tf.forward().z).normalize_or_zero();
        let right = tf.right().as_vec3();
        let speed = cam.distance * 0.8 * dt;
        let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
        if !ctrl {
            for (k, v) in [
                (KeyCode::KeyW, fwd),
                (KeyCode::KeyS, -fwd),
                (KeyCode::KeyA, -right),
                (KeyCode::KeyD, right),
            ] {
                if keys.pressed(k) {
                    cam.focus += v * speed;
                }
            }
        }
        if keys.pressed(KeyCode::KeyQ) {
            cam.yaw -= 1.5 * dt;
        }
        if keys.pressed(KeyCode::KeyE) {
            cam.yaw += 1.5 * dt;
        }
    }
    let t = cam.transform();
    if *tf != t {
        *tf = t;
    }
}

#[allow(clippy::too_many_arguments)]
fn keyboard(
    keys: Res<ButtonInput<KeyCode>>,
    egui_input: Res<EguiWantsInput>,
    mut view: ResMut<View>,
    mut doc: ResMut<Document>,
    mut edits: MessageWriter<Edit>,
    mut cams: Query<&mut OrbitCamera>,
    mut dialogs: ResMut<Dialogs>,
) {
    if egui_input.wants_any_keyboard_input() {
        return;
    }
    let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
    let shift = keys.pressed(KeyCode::ShiftLeft) || keys.pressed(KeyCode::ShiftRight);
    if keys.just_pressed(KeyCode::F1) || keys.just_pressed(KeyCode::KeyH) {
        view.help = !view.help;
    }
    if keys.just_pressed(KeyCode::KeyF) {
        let (lo, hi) = layout_bounds(&doc);
        if let Ok(mut c) = cams.single_mut() {
            *c = frame(lo, hi);
        }
    }
    if keys.just_pressed(KeyCode::KeyG)
        && let Some(o) = view.selected.as_ref().and_then(|s| doc.object(s))
        && let Ok(mut c) = cams.single_mut()
    {
        c.focus = DVec3::from(o.position).as_vec3();
        c.distance = 15.0;
    }
    if ctrl && keys.just_pressed(KeyCode::KeyZ) {
        edits.write(if shift { Edit::Redo } else { Edit::Undo });
    }
    if ctrl && keys.just_pressed(KeyCode::KeyY) {
        edits.write(Edit::Redo);
    }
    if ctrl && keys.just_pressed(KeyCode::KeyS) {
        save(&mut doc, &mut view, None, &mut dialogs);
    }
    if ctrl && keys.just_pressed(KeyCode::KeyO) {
        dialogs.open = Some(spawn_dialog(false, &["toml"]));
    }
    if keys.just_pressed(KeyCode::Escape) {
        view.route_start = None;
        view.selected = None;
    }
    let Some(sel) = view.selected.clone() else {
        return;
    };
    let Some(o) = doc.object(&sel).cloned() else {
        return;
    };
    if keys.just_pressed(KeyCode::KeyR) {
        let step = if shift { 15.0 } else { 90.0 };
        edits.write(Edit::Move {
            object: sel.clone(),
            position: o.position,
            rotation_y_deg: o.rotation_y_deg + step,
        });
    }
    if keys.just_pressed(KeyCode::Delete) || keys.just_pressed(KeyCode::Backspace) {
        edits.write(Edit::Delete {
            object: sel.clone(),
        });
        view.selected = None;
    }
    if ctrl && keys.just_pressed(KeyCode::KeyD) {
        let mut n = 2;
        while doc.object(&format!("{sel}_{n}")).is_some() {
            n += 1;
        }
        edits.write(Edit::Duplicate {
            object: sel.clone(),
            new_name: format!("{sel}_{n}"),
            offset: [2.0, 0.0, 2.0],
        });
    }
}

fn spawn_dialog(save: bool, ext: &'static [&'static str]) -> Task<Option<PathBuf>> {
    IoTaskPool::get().spawn(async move {
        let d = rfd::AsyncFileDialog::new().add_filter(ext[0], ext);
        let f = if save {
            d.save_file().await
        } else {
            d.pick_file().await
        };
        f.map(|h| h.path().to_path_buf())
    })
}

fn save(doc: &mut Document, view: &mut View, to: Option<PathBuf>, dialogs: &mut Dialogs) {
    let path = to.unwrap_or_else(|| doc.layout.path.clone());
    if path.as_os_str().is_empty() {
        dialogs.save_as = Some(spawn_dialog(true, &["toml"]));
        return;
    }
    match save_layout(&doc.layout, &path) {
        Ok(layout) => {
            doc.layout.path = layout.path;
            doc.modified = false;
            view.message = Some(format!("saved {}", path.display()));
        }
        Err(e) => view.message = Some(format!("could not save {}: {e}", path.display())),
    }
}

/// Writes the layout (mesh paths made relative to the new file's folder) atomically.
fn save_layout(layout: &Layout, path: &std::path::Path) -> std::io::Result<Layout> {
    let mut out = layout.clone();
    let from = layout.base_dir();
    let to = path
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default();
    for o in &mut out.objects {
        let abs = from.join(&o.mesh);
        o.mesh = pathdiff(&abs, &to).unwrap_or(abs);
    }
    out.save(path)?;
    out.path = path.to_path_buf();
    Ok(out)
}

/// `path` relative to `base` when one is inside the other's folder tree.
fn pathdiff(path: &std::path::Path, base: &std::path::Path) -> Option<PathBuf> {
    let p = std::fs::canonicalize(path).ok()?;
    let b = std::fs::canonicalize(base).ok()?;
    p.strip_prefix(&b).ok().map(std::path::Path::to_path_buf)
}

fn poll_dialogs(
    mut dialogs: ResMut<Dialogs>,
    mut doc: ResMut<Document>,
    mut view: ResMut<View>,
    mut planning: ResMut<Planning>,
) {
    if let Some(t) = dialogs.open.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.open = None;
        if let Some(path) = res {
            match Layout::load(&path).and_then(Document::new) {
                Ok(d) => {
                    *doc = d;
                    planning.generation += 1;
                    view.message = Some(format!("opened {}", path.display()));
                }
                Err(e) => view.message = Some(format!("could not open: {e}")),
            }
        }
    }
    if let Some(t) = dialogs.save_as.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.save_as = None;
        if let Some(path) = res {
            let mut d = Dialogs::default();
            save(&mut doc, &mut view, Some(path), &mut d);
        }
    }
    if let Some(t) = dialogs.simulation.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.simulation = None;
        match res {
            Ok(r) => dialogs.report = Some(r),
            Err(e) => view.message = Some(format!("simulation failed: {e}")),
        }
    }
    if let Some(t) = dialogs.import.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.import = None;
        if let Some(path) = res {
            match ObjMesh::load(&path) {
                Ok(m) => {
                    let before = doc.layout.clone();
                    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
                    let mut name = stem.unwrap_or_else(|| "imported".into());
                    while doc.object(&name).is_some() {
                        name.push('_');
                    }
                    let mut meshes = (*doc.meshes).clone();
                    let abs = std::fs::canonicalize(&path).unwrap_or(path.clone());
                    meshes.insert(abs.clone(), Arc::new(m));
                    doc.meshes = Arc::new(meshes);
                    doc.layout.objects.push(LayoutObject {
                        name: name.clone(),
                        mesh: abs,
                        role: Role::Machine,
                        position: [0.0, 0.0, 0.0],
                        rotation_y_deg: 0.0,
                    });
                    doc.undo.push(before);
                    doc.modified = true;
                    planning.generation += 1;
                    view.selected = Some(name);
                }
                Err(e) => view.message = Some(format!("could not import: {e}")),
            }
        }
    }
}

fn update_title(doc: Res<Document>, mut windows: Query<&mut Window, With<PrimaryWindow>>) {
    if !doc.is_changed() {
        return;
    }
    if let Ok(mut w) = windows.single_mut() {
        let t = window_title(&doc.layout, doc.modified);
        if w.title != t {
            w.title = t;
        }
    }
}

fn close_requests(
    mut requests: MessageReader<WindowCloseRequested>,
    doc: Res<Document>,
    mut view: ResMut<View>,
    mut exit: MessageWriter<AppExit>,
) {
    for _ in requests.read() {
        if doc.modified {
            view.confirm_quit = true;
        } else {
            exit.write(AppExit::Success);
        }
    }
}

/// `--screenshot`: once the plan is on screen and N frames have passed, save and exit.
#[allow(clippy::too_many_arguments)]
fn capture(
    mut commands: Commands,
    mut cap: ResMut<Capture>,
    planning: Res<Planning>,
    view: Res<View>,
    doc: Res<Document>,
    mut edits: MessageWriter<Edit>,
    mut exit: MessageWriter<AppExit>,
    mut redraw: MessageWriter<bevy::window::RequestRedraw>,
    ready: Res<RendererReady>,
) {
    let planned = !planning.busy() && view.drawn_generation == Some(planning.generation);
    // The scripted move waits, as a user's drag would, until the first plan is drawn and
    // the renderer has compiled every pipeline: until then meshes whose shaders are still
    // compiling are left out of frames, which makes frames cheap and the timing flattering.
    if planned && cap.then_move.is_some() && (cap.settle > 0 || !ready.get()) {
        if ready.get() {
            cap.settle -= 1;
        }
        redraw.write(bevy::window::RequestRedraw);
        return;
    }
    if planned && let Some((object, position)) = cap.then_move.take() {
        let rotation_y_deg = doc.object(&object).map_or(0.0, |o| o.rotation_y_deg);
        info!("moving {object} to {position:?}");
        edits.write(Edit::Move {
            object,
            position,
            rotation_y_deg,
        });
        return;
    }
    let Some(path) = cap.path.clone() else { return };
    // The window only draws on demand: keep frames coming until the picture is saved, but
    // not while a replan runs (the task wakes the window, as it does for a user).
    if !planning.busy() {
        redraw.write(bevy::window::RequestRedraw);
    }
    if cap.blank {
        cap.blank = false;
        cap.exit_in = None;
        cap.countdown = Some(cap.frames.max(3));
    }
    if let Some(n) = cap.exit_in {
        // The PNG is written a frame or two after the request.
        if n == 0 {
            exit.write(AppExit::Success);
        }
        cap.exit_in = Some(n.saturating_sub(1));
        return;
    }
    match cap.countdown {
        None if planned && cap.then_move.is_none() && ready.get() => {
            cap.countdown = Some(cap.frames.max(3));
        }
        None => {}
        Some(0) if !ready.get() => cap.countdown = Some(cap.frames.max(3)),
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

/// Whether the render world had no pipeline waiting to compile on its last frame.
#[derive(Resource, Clone, Default)]
struct RendererReady(Arc<std::sync::atomic::AtomicBool>);

impl RendererReady {
    fn get(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

fn report_pipelines(
    cache: Res<bevy::render::render_resource::PipelineCache>,
    ready: Res<RendererReady>,
) {
    let idle = cache.waiting_pipelines().next().is_none();
    ready.0.store(idle, std::sync::atomic::Ordering::Relaxed);
}

/// Whether every pixel of a captured frame is the same (nothing drawn yet).
fn is_blank(image: &Image) -> bool {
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

#[allow(clippy::too_many_arguments)]
fn panels(
    mut contexts: EguiContexts,
    mut view: ResMut<View>,
    mut doc: ResMut<Document>,
    planning: Res<Planning>,
    config: Res<PlanConfig>,
    mut routes: ResMut<Routes>,
    mut edits: MessageWriter<Edit>,
    mut dialogs: ResMut<Dialogs>,
    mut exit: MessageWriter<AppExit>,
    (live, mut controls, mut stats): (
        Res<LiveSimulation>,
        MessageWriter<SimControl>,
        ResMut<LiveStats>,
    ),
) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    let ctx = &ctx;
    let mut root = egui::Ui::new(
        ctx.clone(),
        "viewport".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    let side = egui::Panel::left("driveway").default_size(340.0).show(&mut root, |ui| {
        ui.heading("Driveway");
        ui.horizontal(|ui| {
            if ui.button("Open…").clicked() {
                dialogs.open = Some(spawn_dialog(false, &["toml"]));
            }
            if ui.button("Save").clicked() {
                save(&mut doc, &mut view, None, &mut dialogs);
            }
            if ui.button("Save as…").clicked() {
                dialogs.save_as = Some(spawn_dialog(true, &["toml"]));
            }
            if ui.button("Import OBJ…").clicked() {
                dialogs.import = Some(spawn_dialog(false, &["obj"]));
            }
        });
        if let Some(m) = &view.message {
            ui.colored_label(egui::Color32::from_rgb(200, 120, 0), m);
        }
        ui.separator();
        // Planning status.
        if planning.busy() {
            // No spinner: it would redraw every frame and slow the replan it reports on.
            ui.label(
                egui::RichText::new(format!("replanning edit {}…", planning.generation))
                    .color(egui::Color32::from_rgb(200, 120, 0)),
            );
        } else {
            ui.label("plan up to date");
        }
        if let Some(r) = &planning.result {
            let t = &r.timings;
            ui.label(format!(
                "{} triangles · scene {:.0} ms · voxels {:.0} ms · surfaces {:.0} ms · total {:.0} ms",
                r.triangles, t.scene, t.voxelize, t.surfaces, t.total
            ));
            if let Some(l) = planning.last_latency_ms {
                let shown = view
                    .on_screen_ms
                    .map_or(String::new(), |s| format!(", on screen after {s:.0} ms"));
                ui.label(format!("last edit: plan ready after {l:.0} ms{shown}"));
            }
            if let Some(e) = &r.error {
                ui.colored_label(egui::Color32::RED, e);
            }
        }
        // Grid.
        let mut cell = match config.resolution {
            Resolution::Cell(c) => c,
            Resolution::Depth(_) => 0.1,
        };
        ui.horizontal(|ui| {
            ui.label("cell size (m)");
            let resp = ui.add(egui::Slider::new(&mut cell, 0.05..=0.5).step_by(0.01));
            if resp.drag_stopped() || (resp.changed() && !resp.dragged()) {
                edits.write(Edit::SetResolution(Resolution::Cell(cell)));
            }
        });
        ui.separator();
        ui.collapsing("Vehicle classes", |ui| {
            let stats: HashMap<String, (f64, usize)> = planning
                .result
                .as_ref()
                .and_then(|r| r.planned.as_ref())
                .map(|p| {
                    p.classes
                        .iter()
                        .filter_map(|c| {
                            let pl = c.plan.as_ref().ok()?;
                            let vox = p.voxels_for(&c.request.class);
                            Some((c.request.class.name.clone(), (pl.surface.area_m2(vox), pl.rects.rects.len())))
                        })
                        .collect()
                })
                .unwrap_or_default();
            for v in doc.layout.vehicles.clone() {
                let c = v.vehicle_class();
                ui.push_id(&v.name, |ui| {
                    ui.horizontal(|ui| {
                        let mut shown = view.show_rects.get(&v.name).copied().unwrap_or(false);
                        if ui.checkbox(&mut shown, egui::RichText::new(&v.name).strong()).changed() {
                            view.show_rects.insert(v.name.clone(), shown);
                        }
                        ui.label(format!("({})", v.class.name()));
                        if let Some((a, n)) = stats.get(&v.name) {
                            ui.label(format!("{a:.0} m², {n} rects"));
                        }
                    });
                    let mut next = v.clone();
                    let mut changed = false;
                    let mut field = |ui: &mut egui::Ui, label: &str, val: f32, range: std::ops::RangeInclusive<f32>, slot: &mut Option<f32>| {
                        let mut x = val;
                        ui.horizontal(|ui| {
                            ui.label(label);
                            let r = ui.add(egui::DragValue::new(&mut x).range(range).speed(0.01));
                            if r.drag_stopped() || (r.changed() && !r.dragged()) {
                                *slot = Some(x);
                                changed = true;
                            }
                        });
                    };
                    field(ui, "height m", c.height, 0.1..=10.0, &mut next.height);
                    field(ui, "width m", c.width, 0.1..=10.0, &mut next.width);
                    field(ui, "length m", c.length, 0.1..=20.0, &mut next.length);
                    field(ui, "max slope °", c.max_slope_deg, 0.0..=90.0, &mut next.max_slope_deg);
                    field(ui, "max step m", c.max_step, 0.0..=2.0, &mut next.max_step);
                    field(ui, "speed m/s", c.speed, 0.05..=20.0, &mut next.speed);
                    let mut down = c.up == crate::vehicle::Up::NegY;
                    if ui.checkbox(&mut down, "up = -Y (runs on undersides)").changed() {
                        next.up = Some(if down { crate::vehicle::Up::NegY } else { crate::vehicle::Up::PosY });
                        changed = true;
                    }
                    if changed {
                        edits.write(Edit::SetVehicle(next));
                    }
                });
                ui.separator();
            }
        });
        ui.collapsing("View", |ui| {
            let mut cut_on = view.cut.is_some();
            let mut cut = view.cut.unwrap_or(12.0);
            ui.horizontal(|ui| {
                ui.checkbox(&mut cut_on, "cut above");
                ui.add(egui::Slider::new(&mut cut, 0.0..=20.0).suffix(" m"));
            });
            let levels = view.levels.clone();
            ui.horizontal_wrapped(|ui| {
                ui.label("floor:");
                for l in levels.iter().filter(|l| **l >= -0.01) {
                    if ui.button(format!("{l:.1}")).clicked() {
                        cut_on = true;
                        cut = *l as f32 + 3.0;
                    }
                }
                if ui.button("all").clicked() {
                    cut_on = false;
                }
            });
            let new = cut_on.then_some(cut);
            if new != view.cut {
                view.cut = new;
            }
            ui.checkbox(&mut view.snap, "snap drags to 0.5 m");
        });
        ui.collapsing("Inspector", |ui| match view.selected.clone().and_then(|s| doc.object(&s).cloned()) {
            Some(o) => {
                ui.label(format!("{} ({:?}{})", o.name, o.role, if o.role.is_movable() { "" } else { ", fixed" }));
                let mut p = o.position;
                let mut rot = o.rotation_y_deg;
                let mut changed = false;
                ui.horizontal(|ui| {
                    for (i, l) in ["x", "y", "z"].iter().enumerate() {
                        ui.label(*l);
                        changed |= ui.add(egui::DragValue::new(&mut p[i]).speed(0.05)).changed();
                    }
                });
                ui.horizontal(|ui| {
                    ui.label("rotation °");
                    changed |= ui.add(egui::DragValue::new(&mut rot).speed(1.0)).changed();
                });
                if changed && o.role.is_movable() {
                    edits.write(Edit::Move { object: o.name.clone(), position: p, rotation_y_deg: rot });
                }
            }
            None => {
                ui.label("click an object to select it");
            }
        });
        egui::CollapsingHeader::new("Simulation").default_open(view.sim_open).show(ui, |ui| {
            if doc.layout.stations.is_empty() {
                ui.label("this layout has no [[station]] / [[connection]] entries");
                return;
            }
            ui.label(egui::RichText::new("Live (animated in the 3D view)").strong());
            live_simulation_ui(ui, &live, &mut controls, &mut stats);
            ui.separator();
            ui.label(egui::RichText::new("Whole run (background)").strong());
            ui.horizontal(|ui| {
                ui.add(egui::DragValue::new(&mut dialogs.sim_hours).range(0.1..=168.0).speed(0.1).suffix(" h"));
                if dialogs.simulation.is_some() {
                    ui.spinner();
                } else if ui.button("Simulate").clicked() {
                    let hours = if dialogs.sim_hours > 0.0 { dialogs.sim_hours } else { 8.0 };
                    dialogs.simulation = Some(spawn_simulation(doc.layout.clone(), hours));
                }
            });
            if let Some(r) = &dialogs.report {
                ui.label(format!(
                    "{:.1} h: {} tokens created, {} delivered, {} in the system, {} failed",
                    r.until_s / 3600.0,
                    r.tokens_created,
                    r.tokens_delivered,
                    r.tokens_in_system,
                    r.tokens_failed
                ));
                for v in &r.vehicles {
                    ui.horizontal(|ui| {
                        ui.label(format!("{:<12}", v.name));
                        ui.add(egui::ProgressBar::new(v.utilisation as f32).text(format!("{:.0}% · {} jobs", v.utilisation * 100.0, v.jobs)));
                    });
                }
                for c in &r.connections {
                    ui.label(format!(
                        "{} -> {}: {} jobs, {:.1}/h, transport {:.0} s (p95 {:.0} s), wait {:.0} s",
                        c.from, c.to, c.jobs, c.throughput_per_h, c.transport_mean_s, c.transport_p95_s, c.waiting_mean_s
                    ));
                }
                for f in r.failures.iter().take(5) {
                    ui.colored_label(egui::Color32::RED, format!("{:.0} s {}: {}", f.time, f.connection, f.reason));
                }
                gantt(ui, r);
            }
        });
        ui.collapsing("Routes", |ui| {
            let names: Vec<String> = doc.layout.vehicles.iter().map(|v| v.name.clone()).collect();
            let current = view.route_vehicle.clone().or_else(|| names.first().cloned()).unwrap_or_default();
            egui::ComboBox::from_label("vehicle for new routes")
                .selected_text(current.clone())
                .show_ui(ui, |ui| {
                    for n in &names {
                        if ui.selectable_label(*n == current, n).clicked() {
                            view.route_vehicle = Some(n.clone());
                        }
                    }
                });
            ui.label(if view.route_start.is_some() { "shift-click the goal" } else { "shift-click a start on a floor" });
            let mut remove = None;
            for (i, (req, res)) in routes.requests.iter().zip(&routes.results).enumerate() {
                ui.horizontal(|ui| {
                    let speed = doc.layout.vehicles.iter().find(|v| v.name == req.vehicle).map(|v| v.vehicle_class().speed).unwrap_or(1.0);
                    if res.found {
                        ui.label(format!("{}: {:.1} m, {:.0} s", req.vehicle, res.length_m, res.length_m / speed as f64));
                    } else {
                        ui.label(format!("{}: no path", req.vehicle)).on_hover_text(res.reason.clone().unwrap_or_default());
                    }
                    if ui.small_button("✕").clicked() {
                        remove = Some(i);
                    }
                });
            }
            if let Some(i) = remove {
                routes.requests.remove(i);
            }
        });
        ui.separator();
        ui.label("H: help");
    });
    if view.help {
        egui::Window::new("Controls")
            .collapsible(false)
            .show(ctx, |ui| {
                for (k, what) in HELP {
                    ui.horizontal(|ui| {
                        ui.label(egui::RichText::new(*k).monospace().strong());
                        ui.label(*what);
                    });
                }
            });
    }
    if view.confirm_quit {
        egui::Window::new("Unsaved changes")
            .collapsible(false)
            .show(ctx, |ui| {
                ui.label("The layout has unsaved changes.");
                ui.horizontal(|ui| {
                    if ui.button("Save and quit").clicked() {
                        save(&mut doc, &mut view, None, &mut dialogs);
                        if !doc.modified {
                            exit.write(AppExit::Success);
                        }
                    }
                    if ui.button("Quit without saving").clicked() {
                        exit.write(AppExit::Success);
                    }
                    if ui.button("Cancel").clicked() {
                        view.confirm_quit = false;
                    }
                });
            });
    }
    view.panel_width = side.response.rect.right() * ctx.pixels_per_point();
    Ok(())
}

/// The 3D view draws only beside the side panel, so the camera frames the scene (and
/// "frame all" / "frame selection" centre it) in the part the planner sees.
fn fit_viewport(
    view: Res<View>,
    windows: Query<&Window, With<bevy::window::PrimaryWindow>>,
    mut cameras: Query<&mut Camera, With<OrbitCamera>>,
) {
    let (Ok(window), Ok(mut camera)) = (windows.single(), cameras.single_mut()) else {
        return;
    };
    let size = window.physical_size();
    let left = (view.panel_width.round().max(0.0) as u32).min(size.x.saturating_sub(1));
    let viewport = (size.x > 1 && size.y > 0).then(|| bevy::camera::Viewport {
        physical_position: UVec2::new(left, 0),
        physical_size: UVec2::new(size.x - left, size.y),
        ..default()
    });
    let same = match (&camera.viewport, &viewport) {
        (Some(a), Some(b)) => {
            a.physical_position == b.physical_position && a.physical_size == b.physical_size
        }
        (None, None) => true,
        _ => false,
    };
    if !same {
        camera.viewport = viewport;
    }
}

/// The controls, shown in the help window and the README.
pub const HELP: &[(&str, &str)] = &[
    (
        "left drag",
        "move a machine, truck, shelf or conveyor on its floor; drag a green home marker",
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

/// `--sim-time`: where the simulation is shown once the plan is on screen.
#[derive(Resource)]
struct ScriptedSim(Option<f64>);

fn scripted_simulation(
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

/// The 3D model of a simulated vehicle (built facing +X).
#[derive(Component)]
struct VehicleModel(usize);

/// The load a vehicle carries: shown only while it is loaded.
#[derive(Component)]
struct LoadModel(usize);

/// Simple, recognisable models built from primitives, sized from the vehicle class.
fn spawn_vehicle_model(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    index: usize,
    v: &crate::scene::LayoutVehicle,
) {
    let c = v.vehicle_class();
    let mat = |materials: &mut Assets<StandardMaterial>, r: f32, g: f32, b: f32| {
        materials.add(StandardMaterial {
            base_color: Color::srgb(r, g, b),
            perceptual_roughness: 0.7,
            ..default()
        })
    };
    let body = mat(materials, 0.95, 0.65, 0.1);
    let steel = mat(materials, 0.2, 0.2, 0.22);
    let carton = mat(materials, 0.78, 0.6, 0.38);
    let wood = mat(materials, 0.55, 0.4, 0.25);
    let mut parts: Vec<(Mesh, Handle<StandardMaterial>, Vec3, bool)> = Vec::new();
    let (l, w, h) = (c.length, c.width, c.height);
    match v.class {
        Preset::Forklift => {
            // Counterweighted body at the back, overhead guard, mast and forks in front.
            let bl = l * 0.55;
            let bx = -l * 0.5 + bl * 0.5;
            parts.push((
                Cuboid::new(bl, 1.0, w).into(),
                body.clone(),
                Vec3::new(bx, 0.65, 0.0),
                false,
            ));
            parts.push((
                Cuboid::new(bl * 0.9, 0.06, w * 0.95).into(),
                steel.clone(),
                Vec3::new(bx, h - 0.03, 0.0),
                false,
            ));
            for (dx, dz) in [(-0.4, -0.45), (-0.4, 0.45), (0.4, -0.45), (0.4, 0.45)] {
                parts.push((
                    Cuboid::new(0.06, h - 1.15, 0.06).into(),
                    steel.clone(),
                    Vec3::new(bx + dx * bl, 1.15 + (h - 1.15) * 0.5, dz * w),
                    false,
                ));
            }
            let mx = bx + bl * 0.5 + 0.08;
            for dz in [-0.3, 0.3] {
                parts.push((
                    Cuboid::new(0.1, h, 0.1).into(),
                    steel.clone(),
                    Vec3::new(mx, h * 0.5, dz * w),
                    false,
                ));
            }
            let fl = l - bl - 0.16;
            for dz in [-0.22, 0.22] {
                parts.push((
                    Cuboid::new(fl, 0.05, 0.12).into(),
                    steel.clone(),
                    Vec3::new(mx + 0.05 + fl * 0.5, 0.12, dz * w),
                    false,
                ));
            }
            // Pallet and carton on the forks.
            let fx = mx + 0.05 + fl * 0.5;
            parts.push((
                Cuboid::new(fl, 0.14, w * 0.9).into(),
                wood.clone(),
                Vec3::new(fx, 0.22, 0.0),
                true,
            ));
            parts.push((
                Cuboid::new(fl * 0.9, 0.8, w * 0.8).into(),
                carton.clone(),
                Vec3::new(fx, 0.69, 0.0),
                true,
            ));
        }
        Preset::Worker => {
            let shirt = mat(materials, 0.15, 0.35, 0.8);
            let skin = mat(materials, 0.9, 0.72, 0.6);
            let hat = mat(materials, 1.0, 0.85, 0.0);
            parts.push((
                Capsule3d::new(0.2, h * 0.5).into(),
                shirt,
                Vec3::new(0.0, h * 0.45, 0.0),
                false,
            ));
            parts.push((
                Sphere::new(0.13).into(),
                skin,
                Vec3::new(0.0, h * 0.88, 0.0),
                false,
            ));
            parts.push((
                Cylinder::new(0.15, 0.06).into(),
                hat,
                Vec3::new(0.0, h * 0.95, 0.0),
                false,
            ));
            parts.push((
                Cuboid::new(0.35, 0.3, 0.4).into(),
                carton.clone(),
                Vec3::new(0.3, h * 0.55, 0.0),
                true,
            ));
        }
        Preset::Packet => {
            // A carrier tray riding the belt, with the work piece on it when loaded.
            parts.push((
                Cuboid::new(l, 0.04, w).into(),
                steel.clone(),
                Vec3::new(0.0, 0.02, 0.0),
                false,
            ));
            parts.push((
                Cuboid::new(l * 0.85, h.min(0.4), w * 0.85).into(),
                carton.clone(),
                Vec3::new(0.0, 0.04 + h.min(0.4) * 0.5, 0.0),
                true,
            ));
        }
        Preset::Agv | Preset::Crane => {
            let teal = mat(materials, 0.1, 0.6, 0.6);
            let lh = h.min(0.35);
            parts.push((
                Cuboid::new(l, lh, w).into(),
                teal,
                Vec3::new(0.0, lh * 0.5, 0.0),
                false,
            ));
            parts.push((
                Cylinder::new(0.08, 0.1).into(),
                steel.clone(),
                Vec3::new(l * 0.4, lh + 0.05, 0.0),
                false,
            ));
            parts.push((
                Cuboid::new(l * 0.8, 0.6, w * 0.8).into(),
                carton.clone(),
                Vec3::new(0.0, lh + 0.3, 0.0),
                true,
            ));
        }
    }
    commands
        .spawn((
            Transform::default(),
            Visibility::Hidden,
            VehicleModel(index),
        ))
        .with_children(|p| {
            for (mesh, m, at, load) in parts {
                let mut e = p.spawn((
                    Mesh3d(meshes.add(mesh)),
                    MeshMaterial3d(m),
                    Transform::from_translation(at),
                ));
                if load {
                    e.insert((LoadModel(index), Visibility::Hidden));
                }
            }
        });
}

/// Puts each vehicle model where the simulation has it now, facing along its path, with
/// its load shown while it carries one.
#[allow(clippy::too_many_arguments)]
fn sync_vehicle_models(
    mut commands: Commands,
    live: Res<LiveSimulation>,
    doc: Res<Document>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut models: Query<(Entity, &VehicleModel, &mut Transform, &mut Visibility), Without<LoadModel>>,
    mut loads: Query<(&LoadModel, &mut Visibility), Without<VehicleModel>>,
    view: Res<View>,
) {
    let Some(sim) = live.sim.as_ref() else {
        for (e, ..) in &models {
            commands.entity(e).despawn();
        }
        return;
    };
    let views = sim.vehicles();
    if models.is_empty() {
        for (i, v) in doc.layout.vehicles.iter().enumerate().take(views.len()) {
            spawn_vehicle_model(&mut commands, &mut meshes, &mut materials, i, v);
        }
        return;
    }
    let cut = view.cut.unwrap_or(f32::INFINITY);
    for (_, m, mut tf, mut vis) in &mut models {
        let Some(v) = views.get(m.0) else { continue };
        let p = v.position.as_vec3();
        tf.translation = p;
        // Yaw along the path, pitched with the ramp it is on.
        tf.rotation = Quat::from_rotation_y((-v.heading.z as f32).atan2(v.heading.x as f32))
            * Quat::from_rotation_z((v.climb as f32).atan());
        // Vehicles on floors cut away are hidden with them.
        *vis = if p.y < cut {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
    }
    for (l, mut vis) in &mut loads {
        let loaded = views.get(l.0).is_some_and(|v| v.loaded);
        *vis = if loaded {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
    }
}

fn clock(t: f64) -> String {
    let s = t.max(0.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// The play bar of the live simulation, its clock and what it reports.
fn live_simulation_ui(
    ui: &mut egui::Ui,
    live: &LiveSimulation,
    controls: &mut MessageWriter<SimControl>,
    stats: &mut LiveStats,
) {
    ui.horizontal(|ui| match &live.sim {
        None => {
            if ui
                .button("▶ Start")
                .on_hover_text("run the material flow on the current layout")
                .clicked()
            {
                controls.write(SimControl::Start);
            }
        }
        Some(_) => {
            if live.playing {
                if ui.button("⏸ Pause").clicked() {
                    controls.write(SimControl::Pause);
                }
            } else if ui.button("▶ Play").clicked() {
                controls.write(SimControl::Play);
            }
            if ui
                .button("Step")
                .on_hover_text("run the next event")
                .clicked()
            {
                controls.write(SimControl::Step);
            }
            if ui.button("⟲ Restart").clicked() {
                controls.write(SimControl::Start);
            }
            if ui.button("■ Stop").clicked() {
                controls.write(SimControl::Stop);
            }
        }
    });
    let mut speed = live.speed;
    ui.horizontal(|ui| {
        ui.label("speed ×");
        for s in [1.0, 5.0, 10.0, 50.0, 100.0] {
            if ui
                .selectable_label((speed - s).abs() < 1e-9, format!("{s}"))
                .clicked()
            {
                speed = s;
            }
        }
    });
    if ui
        .add(
            egui::Slider::new(&mut speed, 1.0..=100.0)
                .logarithmic(true)
                .text("sim s per s"),
        )
        .changed()
        || speed != live.speed
    {
        controls.write(SimControl::Speed(speed));
    }
    if let Some(e) = &live.error {
        ui.colored_label(egui::Color32::RED, e);
    }
    let Some(sim) = &live.sim else { return };
    ui.horizontal(|ui| {
        ui.monospace(format!("t = {}", clock(sim.now())));
        if live.waiting_for_plan() {
            ui.label("waiting for the plan");
        }
        if live.reroutes > 0 {
            ui.label(format!("· rerouted {}×", live.reroutes));
        }
    });
    // A report costs a copy of the simulation: refresh it a few times a second only.
    if stats.at != Some(sim.now())
        && stats
            .refreshed
            .is_none_or(|t| t.elapsed().as_millis() > 300)
    {
        stats.report = Some(sim.report());
        stats.at = Some(sim.now());
        stats.refreshed = Some(std::time::Instant::now());
    }
    for v in sim.vehicles() {
        ui.label(format!(
            "{:<12} {}{}",
            v.name,
            v.activity,
            if v.loaded { " · loaded" } else { "" }
        ));
    }
    if let Some(r) = &stats.report {
        ui.label(format!(
            "{} created, {} delivered, {} in the system, {} failed",
            r.tokens_created, r.tokens_delivered, r.tokens_in_system, r.tokens_failed
        ));
        for f in r.failures.iter().rev().take(5) {
            ui.colored_label(
                egui::Color32::RED,
                format!("{} {}: {}", clock(f.time), f.connection, f.reason),
            );
        }
    }
}

/// The live simulation's last report, refreshed a few times a second.
#[derive(Resource, Default)]
struct LiveStats {
    report: Option<crate::sim::Report>,
    at: Option<f64>,
    refreshed: Option<std::time::Instant>,
}
