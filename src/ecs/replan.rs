//! Edits into the document, and replanning on a snapshot in a background task: a newer
//! edit cancels the running replan, and a result for an outdated snapshot is dropped.

use super::*;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task};
pub use driveway_core::document::Edit;
use driveway_core::pipeline::{PlanError, PlanOutput, ms, replan_until};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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
    /// The pointer holds something it drags.
    held: bool,
    /// The last edit came shortly after the one before (a drag): wait out the debounce.
    streaming: bool,
    /// When each of the latest generations' edits came in (a drag's local updates show
    /// generations older than the newest).
    edits: std::collections::VecDeque<(u64, Instant)>,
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
    /// Nothing planned yet; the document as opened is generation 1.
    pub(super) fn first() -> Planning {
        Planning {
            generation: 1,
            ..Default::default()
        }
    }

    /// When the last edit was complete: for a drag, its release. Latencies count from here.
    pub fn last_edit(&self) -> Option<Instant> {
        self.released.or(self.last_edit)
    }

    /// When the edit that made generation `g` came in, for the latest few.
    pub fn edit_time(&self, g: u64) -> Option<Instant> {
        if g == self.generation {
            return self.last_edit();
        }
        self.edits.iter().find(|e| e.0 == g).map(|e| e.1)
    }

    /// A drag is streaming moves in and has not ended.
    pub fn dragging(&self) -> bool {
        self.streaming && self.unreleased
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

pub(super) fn apply_edits(
    mut edits: MessageReader<DocumentEdit>,
    mut started: MessageReader<DragStarted>,
    mut released: MessageReader<DragEnded>,
    mut doc: ResMut<Document>,
    mut planning: ResMut<Planning>,
    mut config: ResMut<PlanConfig>,
) {
    if started.read().count() > 0 {
        planning.held = true;
    }
    for edit in edits.read() {
        let changed = match &**edit {
            Edit::SetResolution(r) => {
                config.resolution = *r;
                true
            }
            other => {
                // A drag sends many moves of one object: they undo as one step.
                let continues_drag = planning
                    .last_edit
                    .is_some_and(|t| t.elapsed() < Duration::from_millis(400));
                doc.apply(other, continues_drag)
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
            planning.streaming = planning.held
                || planning
                    .last_edit
                    .is_some_and(|t| now - t < Duration::from_millis(250));
            planning.last_edit = Some(now);
            let g = planning.generation;
            planning.edits.push_back((g, now));
            if planning.edits.len() > 64 {
                planning.edits.pop_front();
            }
            planning.released = None;
            planning.unreleased = true;
        }
    }
    let released = released.read().count() > 0;
    if released {
        planning.held = false;
    }
    if released && std::mem::take(&mut planning.unreleased) {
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

pub(super) fn start_replan(
    doc: Res<Document>,
    config: Res<PlanConfig>,
    mut planning: ResMut<Planning>,
) {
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
                error: Some(PlanError::Cancelled),
                scene: None,
            })
        }))
        .unwrap_or_else(|panic| {
            let why = panic_message(&*panic);
            PlanOutput {
                generation,
                planned: None,
                triangles: 0,
                timings: Default::default(),
                error: Some(PlanError::Internal(why)),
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

pub(super) fn finish_replan(mut planning: ResMut<Planning>) {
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
