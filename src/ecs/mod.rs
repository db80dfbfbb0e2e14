//! The ECS layer: a thin Bevy plugin holding the layout being edited and the planning core's
//! latest results. Edits arrive as messages; replanning runs on a snapshot in an
//! `AsyncComputeTaskPool` task and a result for an outdated snapshot is dropped. Runs under
//! `MinimalPlugins` (no window, no rendering).

mod drag;
mod live;
mod replan;
mod routes;

pub use drag::{DragPreview, Preview};
pub use live::{LiveSimulation, SimControl};
pub use replan::Planning;
pub use routes::Routes;

use drag::*;
use live::*;
use replan::*;
use routes::*;

use bevy::prelude::*;
pub use driveway_core::document::{Edit, RouteRequest};
use driveway_core::scene::{Layout, MeshCache};
use driveway_core::voxel::Resolution;
use std::time::{Duration, Instant};

/// The layout being edited, with its undo history: the core's document as a resource.
#[derive(Resource, Debug, Clone, Deref, DerefMut)]
pub struct Document(pub driveway_core::document::Document);

/// An edit of the document, as a message (the editor's commands and the tests send these).
#[derive(Message, Debug, Clone, PartialEq, Deref)]
pub struct DocumentEdit(pub Edit);

/// The pointer took hold of something to drag: the moves that follow are a drag from the
/// first one on (updated locally, the full replan waiting for the pointer to rest), not a
/// single edit that replans at once.
#[derive(Message, Debug, Clone, Copy)]
pub struct DragStarted;

/// The pointer let go of what it dragged: the edits of the drag are complete, so the
/// replan starts at once instead of waiting out the debounce, and the latency counts from
/// here.
#[derive(Message, Debug, Clone, Copy)]
pub struct DragEnded;

/// What a caught panic said, for the message that reports it.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into())
}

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

/// Edits, replan tasks and routes; a view that draws the latest plan runs after it.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub struct PlanningSet;

/// Where the live simulation advances (the view reads its state after it).
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub struct LiveSimulationSet;

/// Holds the document and keeps its plan up to date in the background.
pub struct PlanningPlugin {
    pub layout: Layout,
}

impl Plugin for PlanningPlugin {
    fn build(&self, app: &mut App) {
        let doc = match driveway_core::document::Document::new(self.layout.clone()) {
            Ok(d) => d,
            Err(e) => {
                error!("{e}");
                driveway_core::document::Document::with_meshes(
                    self.layout.clone(),
                    MeshCache::new(),
                )
            }
        };
        app.insert_resource(Document(doc))
            .init_resource::<PlanConfig>()
            .insert_resource(Planning::first())
            .init_resource::<Routes>()
            .init_resource::<DragPreview>()
            .init_resource::<LiveSimulation>()
            .add_message::<DocumentEdit>()
            .add_message::<DragStarted>()
            .add_message::<DragEnded>()
            .add_message::<SimControl>()
            .add_systems(
                Update,
                (
                    (
                        apply_edits,
                        start_replan,
                        finish_replan,
                        update_routes,
                        finish_local_update,
                        start_local_update,
                        warm_local_plan,
                    )
                        .chain()
                        .in_set(PlanningSet),
                    run_live_simulation.in_set(LiveSimulationSet),
                )
                    .chain(),
            );
    }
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
