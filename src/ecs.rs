//! The ECS layer: a thin Bevy plugin holding the layout being edited and the planning core's
//! latest results. Edits arrive as messages; replanning runs on a snapshot in an
//! `AsyncComputeTaskPool` task and a result for an outdated snapshot is dropped. Runs under
//! `MinimalPlugins` (no window, no rendering).

use crate::path::PathResult;
pub use crate::pipeline::{PlanOutput, StageTimings, class_requests, replan};
use crate::pipeline::{ms, replan_until};
use crate::scene::{Layout, LayoutObject, MeshCache};
use crate::vehicle::VehicleClass;
use crate::voxel::Resolution;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use glam::DVec3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The layout being edited, with its undo history.
#[derive(Resource, Debug, Clone)]
pub struct Document {
    pub layout: Layout,
    pub meshes: Arc<MeshCache>,
    pub undo: Vec<Layout>,
    pub redo: Vec<Layout>,
    /// Changed since the last save.
    pub modified: bool,
}

impl Document {
    pub fn new(layout: Layout) -> crate::error::Result<Document> {
        let mut meshes = MeshCache::new();
        layout.load_meshes(&mut meshes)?;
        Ok(Document {
            layout,
            meshes: Arc::new(meshes),
            undo: Vec::new(),
            redo: Vec::new(),
            modified: false,
        })
    }

    pub fn object(&self, name: &str) -> Option<&LayoutObject> {
        self.layout.objects.iter().find(|o| o.name == name)
    }
}

/// Every change a user (or a test) can make; a drag sends `Move` as it goes.
#[derive(Message, Debug, Clone, PartialEq)]
pub enum Edit {
    Move {
        object: String,
        position: [f64; 3],
        rotation_y_deg: f64,
    },
    Delete {
        object: String,
    },
    Duplicate {
        object: String,
        new_name: String,
        offset: [f64; 3],
    },
    /// Replace one vehicle's definition (parameters, home).
    SetVehicle(crate::scene::LayoutVehicle),
    /// Move a station (its pick-up point moves with it).
    MoveStation {
        station: String,
        position: [f64; 3],
    },
    SetResolution(Resolution),
    Undo,
    Redo,
}

/// The pointer let go of what it dragged: the edits of the drag are complete, so the
/// replan starts at once instead of waiting out the debounce, and the latency counts from
/// here.
#[derive(Message, Debug, Clone, Copy)]
pub struct DragEnded;

/// How replanning runs.
#[derive(Resource, Debug, Clone)]
pub struct PlanConfig {
    pub resolution: Resolution,
    /// While edits stream in (a drag), wait this long after the last one before replanning
    /// (the pointer rests); a single edit, or the end of a drag, replans at once.
    pub debounce: Duration,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            resolution: Resolution::Cell(0.1),
            // Longer than the gap between a drag's moves, so a moving drag leaves the cores
            // to drawing it; a replan that starts anyway is cancelled by the next move.
            debounce: Duration::from_millis(200),
        }
    }
}

/// What the editor shows: the latest result and the state of the background task.
#[derive(Resource, Default)]
pub struct Planning {
    /// Bumped by every edit.
    pub generation: u64,
    pub result: Option<Arc<PlanOutput>>,
    task: Option<Replan>,
    last_edit: Option<Instant>,
    /// When the drag that made the last edits ended, if it ended after them.
    released: Option<Instant>,
    /// Edits came in since the last drag ended.
    unreleased: bool,
    /// The last edit came shortly after the one before (a drag): wait out the debounce.
    streaming: bool,
    /// Edit-to-result time of the last swapped-in result (ms).
    pub last_latency_ms: Option<f64>,
    /// Results dropped because a newer edit came in meanwhile.
    pub stale_dropped: u64,
    /// Called from the task when a result is ready, so a window that only redraws on
    /// input (or a headless host) can pick it up at once instead of at its next tick.
    pub wake: Option<Arc<dyn Fn() + Send + Sync>>,
}

/// A replan in flight: the task fills `done`, then calls the waker.
struct Replan {
    generation: u64,
    since: Instant,
    /// Set when a newer edit comes in: the task stops at its next check.
    cancel: Arc<AtomicBool>,
    done: Arc<Mutex<Option<PlanOutput>>>,
    _task: Task<()>,
}

impl Planning {
    /// When the last edit was complete: for a drag, its release. Latencies count from here.
    pub fn last_edit(&self) -> Option<Instant> {
        self.released.or(self.last_edit)
    }

    /// A replan task is in flight.
    pub fn running(&self) -> bool {
        self.task.is_some()
    }

    pub fn busy(&self) -> bool {
        self.task.is_some()
            || self
                .result
                .as_ref()
                .is_none_or(|r| r.generation != self.generation)
    }
}

/// A route the user asked for: recomputed whenever a new surface arrives.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteRequest {
    pub vehicle: String,
    pub from: DVec3,
    pub to: DVec3,
}

#[derive(Resource, Default, Debug)]
pub struct Routes {
    pub requests: Vec<RouteRequest>,
    pub results: Vec<PathResult>,
    /// Generation and requests the results belong to.
    pub generation: Option<u64>,
    computed_for: Vec<RouteRequest>,
}

impl Routes {
    pub fn new(requests: Vec<RouteRequest>) -> Routes {
        Routes {
            requests,
            ..Default::default()
        }
    }
}

/// Holds the document and keeps its plan up to date in the background.
pub struct PlanningPlugin {
    pub layout: Layout,
}

impl Plugin for PlanningPlugin {
    fn build(&self, app: &mut App) {
        let doc = match Document::new(self.layout.clone()) {
            Ok(d) => d,
            Err(e) => {
                error!("{e}");
                Document {
                    layout: self.layout.clone(),
                    meshes: Arc::new(MeshCache::new()),
                    undo: Vec::new(),
                    redo: Vec::new(),
                    modified: false,
                }
            }
        };
        app.insert_resource(doc)
            .init_resource::<PlanConfig>()
            .insert_resource(Planning {
                generation: 1,
                ..Default::default()
            })
            .init_resource::<Routes>()
            .init_resource::<LiveSimulation>()
            .add_message::<Edit>()
            .add_message::<DragEnded>()
            .add_message::<SimControl>()
            .add_systems(
                Update,
                (
                    (apply_edits, start_replan, finish_replan, update_routes)
                        .chain()
                        .in_set(PlanningSet),
                    run_live_simulation.in_set(LiveSimulationSet),
                )
                    .chain(),
            );
    }
}

fn apply_edits(
    mut edits: MessageReader<Edit>,
    mut released: MessageReader<DragEnded>,
    mut doc: ResMut<Document>,
    mut planning: ResMut<Planning>,
    mut config: ResMut<PlanConfig>,
) {
    for edit in edits.read() {
        let before = doc.layout.clone();
        let changed = match edit {
            Edit::Undo => match doc.undo.pop() {
                Some(prev) => {
                    doc.redo.push(before);
                    doc.layout = prev;
                    true
                }
                None => false,
            },
            Edit::Redo => match doc.redo.pop() {
                Some(next) => {
                    doc.undo.push(before);
                    doc.layout = next;
                    true
                }
                None => false,
            },
            Edit::SetResolution(r) => {
                config.resolution = *r;
                true
            }
            other => {
                let ok = apply(&mut doc.layout, other);
                if ok {
                    // A drag sends many moves of one object: they undo as one step.
                    let merge = matches!(other, Edit::Move { object, .. }
                        if doc.undo.last().is_some() && planning.last_edit.is_some_and(|t| t.elapsed() < Duration::from_millis(400))
                        && last_moved(&doc, object));
                    if !merge {
                        doc.undo.push(before);
                    }
                    doc.redo.clear();
                }
                ok
            }
        };
        if changed {
            doc.modified = true;
            planning.generation += 1;
            // Its result would be dropped: free the cores for the newer layout sooner.
            if let Some(task) = &planning.task {
                task.cancel.store(true, Ordering::Relaxed);
            }
            let now = Instant::now();
            planning.streaming = planning
                .last_edit
                .is_some_and(|t| now - t < Duration::from_millis(250));
            planning.last_edit = Some(now);
            planning.released = None;
            planning.unreleased = true;
        }
    }
    if released.read().count() > 0 && std::mem::take(&mut planning.unreleased) {
        let now = Instant::now();
        planning.streaming = false;
        planning.released = Some(now);
        // A replan of the final layout may be under way already: the wait the planner
        // sees starts now.
        let generation = planning.generation;
        if let Some(task) = planning
            .task
            .as_mut()
            .filter(|t| t.generation == generation)
        {
            task.since = task.since.max(now);
        }
    }
}

/// Whether the previous undo step differs from the current layout only in `object`'s place.
fn last_moved(doc: &Document, object: &str) -> bool {
    let Some(prev) = doc.undo.last() else {
        return false;
    };
    prev.objects.len() == doc.layout.objects.len()
        && prev
            .objects
            .iter()
            .zip(&doc.layout.objects)
            .all(|(a, b)| a.name == b.name && (a == b || a.name == object))
        && prev.vehicles == doc.layout.vehicles
}

/// Applies one layout edit; false when it names nothing that exists.
pub fn apply(layout: &mut Layout, edit: &Edit) -> bool {
    match edit {
        Edit::Move {
            object,
            position,
            rotation_y_deg,
        } => match layout.objects.iter_mut().find(|o| &o.name == object) {
            Some(o) if o.role.is_movable() => {
                o.position = *position;
                o.rotation_y_deg = rotation_y_deg.rem_euclid(360.0);
                true
            }
            _ => false,
        },
        Edit::Delete { object } => {
            let n = layout.objects.len();
            layout
                .objects
                .retain(|o| &o.name != object || !o.role.is_movable());
            layout.objects.len() != n
        }
        Edit::Duplicate {
            object,
            new_name,
            offset,
        } => {
            let Some(o) = layout.objects.iter().find(|o| &o.name == object).cloned() else {
                return false;
            };
            if layout.objects.iter().any(|o| &o.name == new_name) {
                return false;
            }
            let mut copy = o;
            copy.name = new_name.clone();
            for (p, d) in copy.position.iter_mut().zip(offset) {
                *p += d;
            }
            layout.objects.push(copy);
            true
        }
        Edit::SetVehicle(v) => match layout.vehicles.iter_mut().find(|x| x.name == v.name) {
            Some(x) => {
                *x = v.clone();
                true
            }
            None => false,
        },
        Edit::MoveStation { station, position } => {
            match layout.stations.iter_mut().find(|s| &s.name == station) {
                Some(s) => {
                    if let Some(p) = &mut s.pickup {
                        for i in 0..3 {
                            p[i] += position[i] - s.position[i];
                        }
                    }
                    s.position = *position;
                    true
                }
                None => false,
            }
        }
        Edit::SetResolution(_) | Edit::Undo | Edit::Redo => false,
    }
}

fn start_replan(doc: Res<Document>, config: Res<PlanConfig>, mut planning: ResMut<Planning>) {
    let up_to_date = planning
        .result
        .as_ref()
        .is_some_and(|r| r.generation == planning.generation);
    let running_latest = planning
        .task
        .as_ref()
        .is_some_and(|t| t.generation == planning.generation);
    if up_to_date || running_latest || planning.task.is_some() {
        // One task at a time; a newer edit starts its own once this one is in.
        return;
    }
    if planning.streaming
        && planning
            .last_edit
            .is_some_and(|t| t.elapsed() < config.debounce)
    {
        return;
    }
    let generation = planning.generation;
    let layout = doc.layout.clone();
    let meshes = doc.meshes.clone();
    let res = config.resolution;
    let previous = planning.result.clone();
    let wake = planning.wake.clone();
    let done = Arc::new(Mutex::new(None));
    let slot = done.clone();
    let cancel = Arc::new(AtomicBool::new(false));
    let cancelled = cancel.clone();
    let task = AsyncComputeTaskPool::get().spawn(async move {
        // A panic in the planning core is reported as this plan's error, not a replan that
        // never ends.
        let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            replan_until(
                &layout,
                &meshes,
                res,
                generation,
                previous.as_deref(),
                &cancelled,
            )
            .unwrap_or_else(|| PlanOutput {
                generation,
                planned: None,
                triangles: 0,
                timings: Default::default(),
                error: Some("cancelled by a newer edit".into()),
                scene: None,
            })
        }))
        .unwrap_or_else(|panic| {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            PlanOutput {
                generation,
                planned: None,
                triangles: 0,
                timings: Default::default(),
                error: Some(format!("internal error in the planner: {why}")),
                scene: None,
            }
        });
        *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
        if let Some(wake) = wake {
            wake();
        }
    });
    let since = planning.last_edit().unwrap_or_else(Instant::now);
    planning.task = Some(Replan {
        generation,
        since,
        cancel,
        done,
        _task: task,
    });
}

fn finish_replan(mut planning: ResMut<Planning>) {
    let Some(task) = planning.task.as_ref() else {
        return;
    };
    let Some(out) = task.done.lock().unwrap_or_else(|e| e.into_inner()).take() else {
        return;
    };
    let (generation, since) = (task.generation, task.since);
    planning.task = None;
    if generation != planning.generation {
        // An edit came in while this ran: its layout is outdated.
        planning.stale_dropped += 1;
        return;
    }
    let latency = ms(since);
    if let Some(e) = &out.error {
        warn!("replanning failed: {e}");
    } else {
        info!(
            "replanned generation {generation} in {:.0} ms ({:.0} ms after the edit)",
            out.timings.total, latency
        );
    }
    planning.last_latency_ms = Some(latency);
    planning.result = Some(Arc::new(out));
}

fn update_routes(planning: Res<Planning>, mut routes: ResMut<Routes>) {
    let Some(result) = planning.result.as_ref() else {
        return;
    };
    if routes.generation == Some(result.generation) && routes.computed_for == routes.requests {
        return;
    }
    let results = routes
        .requests
        .iter()
        .map(|r| match result.vehicle(&r.vehicle) {
            Some((plan, vox, graph)) => graph.find_path(vox, &plan.surface, r.from, r.to),
            None => PathResult {
                found: false,
                points: Vec::new(),
                length_m: 0.0,
                reason: Some(format!("no driving surface for '{}'", r.vehicle)),
            },
        })
        .collect();
    routes.results = results;
    routes.generation = Some(result.generation);
    routes.computed_for = routes.requests.clone();
}

/// Runs `app.update()` until the plan matches the latest edit (tests, screenshots).
pub fn update_until_planned(app: &mut App, timeout: Duration) -> bool {
    let t = Instant::now();
    while t.elapsed() < timeout {
        app.update();
        let p = app.world().resource::<Planning>();
        if !p.busy() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}

/// The class of a layout vehicle by name.
pub fn vehicle_class(doc: &Document, name: &str) -> Option<VehicleClass> {
    doc.layout
        .vehicles
        .iter()
        .find(|v| v.name == name)
        .map(|v| v.vehicle_class())
}

/// Where the live simulation advances (the view reads its state after it).
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub struct LiveSimulationSet;

/// Edits, replan tasks and routes; a view that draws the latest plan runs after it.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub struct PlanningSet;

/// Controls of the live material-flow simulation (the editor's play bar, or a test).
#[derive(Message, Debug, Clone, PartialEq)]
pub enum SimControl {
    /// Start over from t = 0 on the current layout, playing.
    Start,
    Play,
    Pause,
    /// Run the next event, then pause.
    Step,
    /// Simulation seconds per real second.
    Speed(f64),
    /// Run up to this simulation time at once (tests, scripted pictures).
    RunTo(f64),
    Stop,
}

/// The material-flow simulation running in simulation time on the latest plan. When a new
/// plan arrives (the layout changed), waiting jobs use its paths and driving vehicles
/// replan from where they are.
#[derive(Resource)]
pub struct LiveSimulation {
    pub sim: Option<crate::sim::Simulation>,
    travel: Option<crate::transport::PathTravel>,
    /// Plan generation the travel model comes from.
    travel_generation: Option<u64>,
    pub playing: bool,
    pub speed: f64,
    /// Why the simulation could not start.
    pub error: Option<String>,
    /// How often driving vehicles were rerouted onto a new plan.
    pub reroutes: u64,
}

impl Default for LiveSimulation {
    fn default() -> Self {
        LiveSimulation {
            sim: None,
            travel: None,
            travel_generation: None,
            playing: false,
            speed: 10.0,
            error: None,
            reroutes: 0,
        }
    }
}

impl LiveSimulation {
    /// Whether it waits for a plan before it can run.
    pub fn waiting_for_plan(&self) -> bool {
        self.sim.is_some() && self.travel.is_none()
    }
}

fn live_model(layout: &Layout) -> Result<crate::sim::Model, String> {
    if layout.stations.is_empty() || layout.connections.is_empty() {
        return Err("the layout has no stations and connections to simulate".into());
    }
    let vehicles = crate::transport::sim_vehicles(layout).map_err(|e| e.to_string())?;
    crate::sim::Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
}

fn run_live_simulation(
    time: Res<Time>,
    doc: Res<Document>,
    planning: Res<Planning>,
    mut live: ResMut<LiveSimulation>,
    mut controls: MessageReader<SimControl>,
) {
    let live = &mut *live;
    let mut run_to = None;
    let mut step = false;
    for c in controls.read() {
        match c {
            SimControl::Start => match live_model(&doc.layout) {
                Ok(m) => {
                    live.sim = Some(crate::sim::Simulation::new(Arc::new(m), 1, true));
                    live.error = None;
                    live.playing = true;
                    live.reroutes = 0;
                    // A fresh travel model on the current plan: no rerouting to do.
                    live.travel = None;
                    live.travel_generation = None;
                    info!("live simulation started");
                }
                Err(e) => {
                    warn!("cannot simulate: {e}");
                    live.sim = None;
                    live.error = Some(e);
                }
            },
            SimControl::Play => live.playing = live.sim.is_some(),
            SimControl::Pause => live.playing = false,
            SimControl::Step => {
                live.playing = false;
                step = true;
            }
            SimControl::Speed(s) => live.speed = s.clamp(0.1, 1000.0),
            SimControl::RunTo(t) => run_to = Some(*t),
            SimControl::Stop => {
                live.sim = None;
                live.travel = None;
                live.travel_generation = None;
                live.playing = false;
            }
        }
    }
    // Another layout opened, or its vehicles renamed, added or removed: this run no longer
    // matches it.
    if doc.is_changed()
        && let Some(sim) = &live.sim
        && !sim.model().vehicles.iter().map(|v| &v.name).eq(doc
            .layout
            .vehicles
            .iter()
            .map(|v| &v.name))
    {
        live.sim = None;
        live.travel = None;
        live.travel_generation = None;
        live.playing = false;
        live.error = Some("the layout's vehicles changed: start the simulation again".into());
    }
    let Some(sim) = live.sim.as_mut() else {
        return;
    };
    if doc.is_changed() {
        sim.move_stations(&doc.layout.stations);
    }
    // A plan for the current layout that the travel model does not use yet.
    if let Some(plan) = &planning.result
        && plan.generation == planning.generation
        && live.travel_generation != Some(plan.generation)
        && plan.error.is_none()
    {
        let mut travel = crate::transport::PathTravel::from_plan(&doc.layout, Arc::clone(plan));
        if live.travel.is_some() {
            sim.reroute(&mut travel);
            live.reroutes += 1;
        }
        live.travel = Some(travel);
        live.travel_generation = Some(plan.generation);
    }
    let Some(travel) = live.travel.as_mut() else {
        return;
    };
    let policy = &mut crate::sim::NearestIdle;
    if let Some(t) = run_to {
        sim.advance(travel, policy, t);
    }
    if step && let Some(t) = sim.next_event() {
        sim.advance(travel, policy, t);
    }
    if live.playing {
        let until = sim.now() + time.delta_secs_f64() * live.speed;
        sim.advance(travel, policy, until);
    }
}
