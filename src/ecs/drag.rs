//! Local updates while a drag is under way: the rectangles and routes follow the pointer.
//!
//! The full replan waits for the pointer to rest (or for the release); meanwhile every new
//! position of the dragged object is brought into a [`LocalPlan`] kept in a background task
//! (voxels, surfaces, rectangles and graphs updated only where the object was and is), and
//! the rectangles' outlines and the routes of the result come back as a [`Preview`]. The
//! view draws the preview until the full plan of a newer layout is in.

use super::*;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use driveway_core::local_update::LocalPlan;
use driveway_core::path::{PathError, PathResult};
use driveway_core::pipeline::{class_requests, ms};
use glam::DVec3;
use std::sync::{Arc, Mutex};

/// What a local update shows: the layout's generation, each vehicle's rectangle outlines
/// (world corners) and the route requests' results.
#[derive(Debug)]
pub struct Preview {
    pub generation: u64,
    pub rects: Vec<(String, Vec<[DVec3; 4]>)>,
    pub routes: Vec<PathResult>,
    pub requests: Vec<RouteRequest>,
    /// Every connection's route on the updated plan.
    pub connections: Vec<driveway_core::local_update::ConnectionRoute>,
    /// From the move to the updated routes (ms).
    pub update_ms: f64,
}

/// The drag's local plan and its latest preview.
#[derive(Resource, Default)]
pub struct DragPreview {
    pub latest: Option<Arc<Preview>>,
    /// Previews shown since the editor opened.
    pub shown: u64,
    /// The local plan, and the generation of the full plan seen at its last update.
    state: Arc<Mutex<(Option<LocalPlan>, u64)>>,
    task: Option<LocalTask>,
    /// Local plans made from a full plan so far (each a copy of its tables).
    copies: Arc<std::sync::atomic::AtomicU64>,
    /// The full plan the local plan was last made ready for, and the task doing it.
    warmed: u64,
    warming: Option<Task<()>>,
}

struct LocalTask {
    done: Arc<Mutex<Option<Preview>>>,
    _task: Task<()>,
}

impl DragPreview {
    /// How many local plans have been made from a full plan (a copy of its tables each):
    /// one after each full plan that the kept one does not fit, made before a drag needs it.
    pub fn copies(&self) -> u64 {
        self.copies.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The local plan is being made ready for the last full plan.
    pub fn warming(&self) -> bool {
        self.warming.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// A local update is in flight.
    pub fn running(&self) -> bool {
        self.task.is_some()
    }
}

/// Starts a local update of the newest layout while a drag streams moves in (the full
/// replan is waiting for the pointer to rest), one at a time.
pub(super) fn start_local_update(
    doc: Res<Document>,
    planning: Res<Planning>,
    routes: Res<Routes>,
    mut drag: ResMut<DragPreview>,
) {
    if drag.task.is_some() || !planning.dragging() {
        return;
    }
    let generation = planning.generation;
    let shown = drag.latest.as_ref().map_or(0, |p| p.generation);
    let planned = planning.result.as_ref().map_or(0, |r| r.generation);
    if shown >= generation || planned >= generation {
        return;
    }
    let Some(base) = planning.result.clone().filter(|r| r.error.is_none()) else {
        return;
    };
    let layout = doc.layout.clone();
    let meshes = doc.meshes.clone();
    let requests = routes.requests.clone();
    let state = drag.state.clone();
    let copies = drag.copies.clone();
    let wake = planning.wake.clone();
    let done = Arc::new(Mutex::new(None));
    let slot = done.clone();
    let task = AsyncComputeTaskPool::get().spawn(async move {
        let t = std::time::Instant::now();
        let preview = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut guard = state.lock().unwrap_or_else(|e| e.into_inner());
            let plan = ready_plan(&mut guard, &base, &layout, false, &copies)?;
            if plan.apply_layout(&layout, &meshes).is_err() {
                guard.0 = None;
                return None;
            }
            Some(preview_of(plan, &layout, generation, requests, t))
        }))
        .unwrap_or_else(|panic| {
            let why = panic_message(&*panic);
            warn!("the drag's local update failed: {why}");
            None
        });
        *slot.lock().unwrap_or_else(|e| e.into_inner()) = preview;
        if let Some(wake) = wake {
            wake();
        }
    });
    drag.task = Some(LocalTask { done, _task: task });
}

/// The local plan a drag goes on from, made ready for the full plan `base`: the kept one
/// while it fits, else a copy of `base`'s tables. `None` when `base` has no plan to copy.
/// `planned` says that `layout` is the layout `base` was planned from.
fn ready_plan<'a>(
    guard: &'a mut (Option<LocalPlan>, u64),
    base: &driveway_core::pipeline::PlanOutput,
    layout: &driveway_core::scene::Layout,
    planned: bool,
    copies: &std::sync::atomic::AtomicU64,
) -> Option<&'a mut LocalPlan> {
    let (slot, seen) = guard;
    // A full plan came in since the last local update: a new drag, where a worn plan is
    // made afresh (never in the middle of one).
    let new_drag = *seen != base.generation;
    *seen = base.generation;
    // The vehicles are what the plan was made for: another set of them (an edit of a
    // vehicle) waits for the full replan.
    let want = class_requests(layout);
    // And the grid of the last full plan (the cell size is an edit too).
    let cell = base
        .planned
        .as_ref()
        .and_then(|p| p.up.as_ref().or(p.down.as_ref()))
        .map(|v| (v.cell, v.cell_height));
    let fits =
        |p: &LocalPlan| p.requests == want && cell == Some((p.params.cell, p.params.cell_height));
    if !slot
        .as_ref()
        .is_some_and(|p| fits(p) && !(new_drag && p.worn()))
    {
        let made = if planned {
            LocalPlan::from_output_of(base, layout)
        } else {
            LocalPlan::from_output(base)
        };
        if made.is_some() {
            copies.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        *slot = made.filter(fits);
    }
    slot.as_mut()
}

/// Once a full plan is in and nothing waits to be planned, makes the local plan ready for
/// it in the background: copying a large plan's tables takes hundreds of milliseconds,
/// which the first move of a drag would otherwise wait for. (The copy is what a drag keeps
/// anyway; until the first drag it is memory held ahead.)
pub(super) fn warm_local_plan(
    planning: Res<Planning>,
    doc: Res<Document>,
    mut drag: ResMut<DragPreview>,
) {
    if planning.busy() || drag.warming() {
        return;
    }
    let Some(base) = planning.result.clone().filter(|r| r.error.is_none()) else {
        return;
    };
    if drag.warmed == base.generation || base.generation != planning.generation {
        return;
    }
    drag.warmed = base.generation;
    let layout = doc.layout.clone();
    let state = drag.state.clone();
    let copies = drag.copies.clone();
    drag.warming = Some(AsyncComputeTaskPool::get().spawn(async move {
        let made = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut guard = state.lock().unwrap_or_else(|e| e.into_inner());
            ready_plan(&mut guard, &base, &layout, true, &copies).is_some()
        }));
        if let Err(panic) = made {
            warn!(
                "making the local plan ready failed: {}",
                panic_message(&*panic)
            );
        }
    }));
}

fn preview_of(
    plan: &LocalPlan,
    layout: &driveway_core::scene::Layout,
    generation: u64,
    requests: Vec<RouteRequest>,
    t: std::time::Instant,
) -> Preview {
    let rects = (0..plan.requests.len())
        .filter_map(|i| {
            let (vox, p) = plan.vehicle(i).ok()?;
            let outlines = p
                .rects
                .rects
                .iter()
                .map(|r| {
                    r.outline(vox.cell)
                        .map(|q| vox.to_world(q + glam::Vec3::Y * 0.03))
                })
                .collect();
            Some((plan.requests[i].class.name.clone(), outlines))
        })
        .collect();
    let routes = requests
        .iter()
        .map(|r| {
            plan.requests
                .iter()
                .position(|q| q.class.name == r.vehicle)
                .and_then(|i| plan.find_path(i, r.from, r.to))
                .unwrap_or_else(|| {
                    PathResult::not_found(PathError::NoSurface {
                        vehicle: r.vehicle.clone(),
                    })
                })
        })
        .collect();
    Preview {
        generation,
        rects,
        routes,
        requests,
        connections: driveway_core::local_update::connection_routes(layout, plan),
        update_ms: ms(t),
    }
}

/// Takes a finished local update's preview, and shows its routes.
pub(super) fn finish_local_update(
    planning: Res<Planning>,
    mut drag: ResMut<DragPreview>,
    mut routes: ResMut<Routes>,
) {
    let Some(task) = drag.task.as_ref() else {
        return;
    };
    let Some(preview) = task.done.lock().unwrap_or_else(|e| e.into_inner()).take() else {
        if task._task.is_finished() {
            drag.task = None;
        }
        return;
    };
    drag.task = None;
    let planned = planning.result.as_ref().map_or(0, |r| r.generation);
    if preview.generation <= planned {
        // The full plan of this layout or a newer one is in already.
        return;
    }
    if preview.requests == routes.requests {
        routes.show_preview(
            preview.generation,
            preview.routes.clone(),
            preview.connections.clone(),
        );
    }
    info!(
        "local update of generation {} in {:.0} ms ({:.0} ms after its edit)",
        preview.generation,
        preview.update_ms,
        planning.edit_time(preview.generation).map_or(f64::NAN, ms)
    );
    drag.shown += 1;
    drag.latest = Some(Arc::new(preview));
}
