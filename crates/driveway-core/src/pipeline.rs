//! The whole planning pipeline for several vehicle classes over one scene, timed per stage.

use crate::error::InputError;
use crate::path::NavGraph;
use crate::rects::{FramedRects, framed_rects};
use crate::scene::{Layout, MeshCache, Scene};
use crate::surface::{DrivingSurface, SeedError, driving_surface, nearest_drivable};
use crate::vehicle::{Up, VehicleClass};
use crate::voxel::{
    DEFAULT_MAX_SPANS, Resolution, Views, VoxelParams, Voxels, check_budget, face_map, revoxelize,
    voxelize, voxelize_views,
};
use glam::{DVec3, Vec2};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub struct ClassRequest {
    pub class: VehicleClass,
    /// World point the surface is grown from.
    pub seed: DVec3,
}

#[derive(Debug, Clone)]
pub struct ClassPlan {
    /// Shared by the vehicles of one surface key (a fleet of 50 forklifts holds one copy);
    /// its `class` is the first of them unless another's speed or size differs.
    pub surface: Arc<DrivingSurface>,
    pub rects: Arc<FramedRects>,
    pub surface_ms: f64,
    pub rects_ms: f64,
}

#[derive(Debug, Clone)]
pub struct ClassResult {
    pub request: ClassRequest,
    pub plan: Result<ClassPlan, SeedError>,
    /// When the home or seed was refused: the nearest place the vehicle fits, if any is near.
    pub nearest: Option<DVec3>,
}

#[derive(Debug, Clone)]
pub struct Planned {
    /// Voxels seen with +Y up; `None` when no class needed them.
    pub up: Option<Voxels>,
    /// Mirrored voxels for `up = -Y` classes.
    pub down: Option<Voxels>,
    pub classes: Vec<ClassResult>,
    /// Search graph per class (same order as `classes`) where a surface exists; empty
    /// when not asked for.
    pub graphs: Vec<Option<Arc<NavGraph>>>,
    pub voxelize_ms: f64,
}

impl Planned {
    pub fn voxels_for(&self, class: &VehicleClass) -> &Voxels {
        match class.up {
            Up::PosY => self.up.as_ref(),
            Up::NegY => self.down.as_ref(),
        }
        .expect("voxels exist for every requested orientation")
    }
}

/// Classes with the same key see the same driving surface from the same seed.
pub(crate) fn surface_key(c: &VehicleClass) -> (u32, u32, u32, u32, Up, String) {
    (
        c.height.to_bits(),
        c.width.to_bits(),
        c.max_slope_deg.to_bits(),
        c.max_step.to_bits(),
        c.up,
        // The zones that apply to this vehicle shape its surface (no entry) and its
        // rectangles and graph (lanes): two vehicles of a class differ when a zone names
        // one. Debug prints every float so that it reads back exactly.
        format!("{:?}{:?}", c.no_go, c.lanes),
    )
}

/// A poisoned lock still holds data no panic left half-written here.
fn unlock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// Voxelizes once per needed orientation, then grows every class's surface and its
/// rectangles in parallel.
pub fn plan(scene: &Scene, params: &VoxelParams, requests: &[ClassRequest]) -> Planned {
    plan_reusing(
        scene,
        params,
        requests,
        None,
        false,
        &AtomicBool::new(false),
    )
    .expect("never cancelled")
}

/// Where two scenes differ, as a local (x, z) box over the old and new places of every
/// changed object (matched by name: moved, turned, added or removed); `Some(None)` when
/// nothing changed, `None` when they cannot be compared (another origin, so another grid).
pub fn changed_region(old: &Scene, new: &Scene) -> Option<Option<(Vec2, Vec2)>> {
    if old.origin != new.origin {
        return None;
    }
    let mut region: Option<(Vec2, Vec2)> = None;
    let mut cover = |tris: &[crate::scene::Triangle]| {
        for p in tris.iter().flatten() {
            let q = Vec2::new(p.x, p.z);
            region = Some(match region {
                Some((lo, hi)) => (lo.min(q), hi.max(q)),
                None => (q, q),
            });
        }
    };
    fn by_name(s: &Scene) -> std::collections::HashMap<&str, std::ops::Range<usize>> {
        s.objects
            .iter()
            .map(|o| (o.name.as_str(), o.triangles.clone()))
            .collect()
    }
    let (old_objects, new_objects) = (by_name(old), by_name(new));
    for o in &new.objects {
        let a = &new.triangles[o.triangles.clone()];
        match old_objects.get(o.name.as_str()) {
            Some(p) => {
                let b = &old.triangles[p.clone()];
                if a != b {
                    cover(a);
                    cover(b);
                }
            }
            None => cover(a),
        }
    }
    for o in &old.objects {
        if !new_objects.contains_key(o.name.as_str()) {
            cover(&old.triangles[o.triangles.clone()]);
        }
    }
    Some(region)
}

/// [`plan`], re-rasterizing only where the scene changed since `previous` (its scene and
/// plan): dragging one machine costs the columns under its old and new place.
///
/// With `with_graphs`, each class's path search graph is built too. `None` once `cancel`
/// is set: checked before each class's surface is grown.
pub fn plan_reusing(
    scene: &Scene,
    params: &VoxelParams,
    requests: &[ClassRequest],
    previous: Option<(&Scene, &Planned)>,
    with_graphs: bool,
    cancel: &AtomicBool,
) -> Option<Planned> {
    let cancelled = || cancel.load(Ordering::Relaxed);
    let t = Instant::now();
    let need_up = requests.iter().any(|r| r.class.up == Up::PosY);
    let need_down = requests.iter().any(|r| r.class.up == Up::NegY);
    let region = previous.and_then(|(old, _)| changed_region(old, scene));
    let old_voxels = |mirror: bool| {
        previous.and_then(|(_, p)| {
            if mirror {
                p.down.as_ref()
            } else {
                p.up.as_ref()
            }
        })
    };
    // The previous voxels of one orientation, when they still hold: nothing moved.
    let unchanged = |mirror: bool| {
        old_voxels(mirror).filter(|old| {
            region == Some(None) && old.cell == params.cell && old.cell_height == params.cell_height
        })
    };
    let voxels = |mirror: bool| {
        if let Some(old) = unchanged(mirror) {
            return old.clone();
        }
        match (old_voxels(mirror), region) {
            (Some(old), Some(Some(r))) => {
                let renumber = previous.and_then(|(was, _)| face_map(was, scene));
                revoxelize(old, scene, params, mirror, r, renumber.as_deref())
                    .unwrap_or_else(|| voxelize(scene, params, mirror))
            }
            _ => voxelize(scene, params, mirror),
        }
    };
    // With nothing to start from, both views come from one pass over the triangles.
    let (up, down) = if need_up && need_down && previous.is_none() {
        voxelize_views(scene, params, Views::BOTH)
    } else {
        rayon::join(
            || need_up.then(|| voxels(false)),
            || need_down.then(|| voxels(true)),
        )
    };
    let voxelize_ms = ms(t);
    // Classes that see the same surface (same limits) grow it once when their seeds share it.
    let key = surface_key;
    let firsts: Vec<usize> = (0..requests.len())
        .filter(|&i| (0..i).all(|j| key(&requests[j].class) != key(&requests[i].class)))
        .collect();
    let voxels_of = |c: &VehicleClass| {
        match c.up {
            Up::PosY => up.as_ref(),
            Up::NegY => down.as_ref(),
        }
        .expect("voxelized above")
    };
    let first_of = |i: usize| {
        firsts
            .iter()
            .copied()
            .find(|&f| key(&requests[f].class) == key(&requests[i].class))
            .expect("every class has a first request")
    };
    // Each class's surface with its rectangles is one job, its search graph (when asked)
    // another, queued once the surface is done. The longest surfaces go first (the
    // previous plan's times say which those are) and the graphs fill in after them, so
    // the cores finish together.
    let cost = |i: usize| {
        previous
            .and_then(|(_, p)| {
                p.classes
                    .iter()
                    .find(|c| c.request.class.name == requests[i].class.name)
            })
            .and_then(|c| c.plan.as_ref().ok())
            .map_or(0.0, |p| p.surface_ms + p.rects_ms)
    };
    type Job = (Result<ClassPlan, SeedError>, Option<Arc<NavGraph>>);
    enum Work {
        Surface(usize),
        Graph(usize),
    }
    let plan_all = |which: &[usize], plans: &mut [Option<Job>]| {
        let mut order = which.to_vec();
        order.sort_by(|&a, &b| cost(b).total_cmp(&cost(a)));
        let queue = Mutex::new(
            order
                .into_iter()
                .map(Work::Surface)
                .collect::<VecDeque<_>>(),
        );
        let slots: Vec<Mutex<Option<Job>>> = (0..plans.len()).map(|_| Mutex::new(None)).collect();
        let drive = || {
            loop {
                // Not in a `while let`: the guard would be held through the job.
                let next = unlock(&queue).pop_front();
                let Some(work) = next else { return };
                if cancelled() {
                    return;
                }
                match work {
                    Work::Surface(i) => {
                        let r = &requests[i];
                        let plan = plan_class(voxels_of(&r.class), &r.class, r.seed);
                        let graph = with_graphs && plan.is_ok();
                        *unlock(&slots[i]) = Some((plan, None));
                        if graph {
                            unlock(&queue).push_back(Work::Graph(i));
                        }
                    }
                    Work::Graph(i) => {
                        let vox = voxels_of(&requests[i].class);
                        // Only this job touches the slot now.
                        if let Some((Ok(p), g)) = &mut *unlock(&slots[i]) {
                            *g = Some(Arc::new(NavGraph::build(vox, &p.rects)));
                        }
                    }
                }
            }
        };
        rayon::scope(|s| {
            for _ in 0..rayon::current_num_threads() {
                s.spawn(|_| drive());
            }
        });
        for (plan, slot) in plans.iter_mut().zip(slots) {
            if let Some(job) = slot.into_inner().unwrap_or_else(|e| e.into_inner()) {
                *plan = Some(job);
            }
        }
    };
    if cancelled() {
        return None;
    }
    // A class the edit cannot have touched (the same voxels, limits and seed: another
    // vehicle's parameters changed, say) keeps its plan and graph.
    let kept = |i: usize| -> Option<Job> {
        let r = &requests[i];
        unchanged(r.class.up == Up::NegY)?;
        let (_, p) = previous?;
        // The first class of its limits grew its surface from its own seed (the others may
        // have shared it): only that one's plan is known to be this request's.
        let j = p
            .classes
            .iter()
            .position(|c| key(&c.request.class) == key(&r.class))
            .filter(|&j| p.classes[j].request.seed == r.seed)?;
        let graph = p.graphs.get(j).cloned().flatten();
        let mut plan = p.classes[j].plan.clone();
        if with_graphs && plan.is_ok() && graph.is_none() {
            return None;
        }
        if let Ok(plan) = &mut plan {
            own_class(&mut plan.surface, &r.class);
        }
        Some((plan, graph.filter(|_| with_graphs)))
    };
    let mut plans: Vec<Option<Job>> = vec![None; requests.len()];
    let keep_or_plan = |which: &[usize], plans: &mut [Option<Job>]| {
        let mut fresh = Vec::new();
        for &i in which {
            plans[i] = kept(i);
            if plans[i].is_none() {
                fresh.push(i);
            }
        }
        plan_all(&fresh, plans);
    };
    keep_or_plan(&firsts, &mut plans);
    if cancelled() {
        return None;
    }
    // The others share their first's surface when their seed is on it, else grow their own.
    let own: Vec<usize> = (0..requests.len())
        .filter(|&i| plans[i].is_none())
        .filter(|&i| {
            let vox = voxels_of(&requests[i].class);
            let on_first = plans[first_of(i)]
                .as_ref()
                .and_then(|(p, _)| p.as_ref().ok())
                .is_some_and(|p| {
                    crate::surface::snap_point(vox, vox.to_local(requests[i].seed), |s| {
                        p.surface.reached[s]
                    })
                    .is_ok()
                });
            !on_first
        })
        .collect();
    keep_or_plan(&own, &mut plans);
    if cancelled() {
        return None;
    }
    for i in 0..requests.len() {
        if plans[i].is_none() {
            let (mut p, graph) = plans[first_of(i)].clone().expect("first planned");
            if let Ok(p) = &mut p {
                own_class(&mut p.surface, &requests[i].class);
            }
            plans[i] = Some((p, graph));
        }
    }
    let (classes, graphs) = requests
        .iter()
        .zip(plans)
        .map(|(req, job)| {
            let (plan, graph) = job.expect("every request planned");
            let nearest = match &plan {
                Err(SeedError::NoFloor | SeedError::NoFit) => {
                    nearest_drivable(voxels_of(&req.class), &req.class, req.seed)
                }
                _ => None,
            };
            (
                ClassResult {
                    request: req.clone(),
                    plan,
                    nearest,
                },
                graph,
            )
        })
        .unzip();
    Some(Planned {
        up,
        down,
        classes,
        graphs: if with_graphs { graphs } else { Vec::new() },
        voxelize_ms,
    })
}

/// A surface shared by vehicles of one key serves `class` as it is when only the name
/// differs (paths rename their errors: [`crate::path::PathError::for_vehicle`]); a
/// different speed or size, which times and bodies read, gets its own copy.
fn own_class(surface: &mut Arc<DrivingSurface>, class: &VehicleClass) {
    let same = VehicleClass {
        name: surface.class.name.clone(),
        ..class.clone()
    };
    if surface.class != same {
        Arc::make_mut(surface).class = class.clone();
    }
}

/// Surface + rectangles for one class over existing voxels.
pub fn plan_class(vox: &Voxels, class: &VehicleClass, seed: DVec3) -> Result<ClassPlan, SeedError> {
    let t = Instant::now();
    let surface = driving_surface(vox, class, seed)?;
    let surface_ms = ms(t);
    let t = Instant::now();
    let rects = framed_rects(vox, &surface);
    Ok(ClassPlan {
        surface: Arc::new(surface),
        rects: Arc::new(rects),
        surface_ms,
        rects_ms: ms(t),
    })
}

/// Per-stage wall time of one replan (ms).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageTimings {
    pub scene: f64,
    pub voxelize: f64,
    pub surfaces: f64,
    pub total: f64,
}

/// Why a snapshot of the layout has no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The layout, a mesh or the grid cannot be used.
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("cancelled by a newer edit")]
    Cancelled,
    /// The planner panicked: reported as this plan's error, never a replan that never ends.
    #[error("internal error in the planner: {0}")]
    Internal(String),
}

/// The planning core's answer for one snapshot of the layout.
#[derive(Debug)]
pub struct PlanOutput {
    pub generation: u64,
    /// The plan. When this snapshot could not be planned (`error` says why), the last plan
    /// that worked, kept so a view goes on showing it.
    pub planned: Option<Arc<Planned>>,
    pub triangles: usize,
    pub timings: StageTimings,
    pub error: Option<PlanError>,
    /// The scene it was planned on (the next replan re-rasterizes only what changed).
    pub scene: Option<Arc<Scene>>,
}

impl PlanOutput {
    /// Every connection's route for each vehicle that may serve it, on this plan.
    pub fn connection_routes(&self, layout: &Layout) -> Vec<crate::local_update::ConnectionRoute> {
        let planned: Vec<String> = self
            .planned
            .iter()
            .flat_map(|p| p.classes.iter().map(|c| c.request.class.name.clone()))
            .collect();
        // Vehicles on one surface copy (its class times the paths: a vehicle of another
        // speed has its own copy) share searches.
        let shares = |i: usize| {
            self.vehicle(&planned[i])
                .map(|(p, _, _)| Arc::as_ptr(&p.surface) as usize)
        };
        crate::local_update::connection_routes_by(layout, &planned, shares, |i, a, b| {
            let name = &planned[i];
            let (plan, vox, graph) = self.vehicle(name)?;
            Some(graph.find_path(vox, &plan.surface, a, b).for_vehicle(name))
        })
    }

    /// The result of the vehicle called `name` if it was planned and has no surface: why
    /// (`plan`'s error) and where it would fit (`nearest`).
    pub fn class_error(&self, name: &str) -> Option<&ClassResult> {
        let c = self
            .planned
            .as_ref()?
            .classes
            .iter()
            .find(|c| c.request.class.name == name)?;
        c.plan.is_err().then_some(c)
    }

    /// The class result, voxels and graph of the vehicle called `name`.
    pub fn vehicle(
        &self,
        name: &str,
    ) -> Option<(
        &crate::pipeline::ClassPlan,
        &crate::voxel::Voxels,
        &NavGraph,
    )> {
        let planned = self.planned.as_ref()?;
        let i = planned
            .classes
            .iter()
            .position(|c| c.request.class.name == name)?;
        let c = &planned.classes[i];
        let plan = c.plan.as_ref().ok()?;
        Some((
            plan,
            planned.voxels_for(&c.request.class),
            planned.graphs.get(i)?.as_deref()?,
        ))
    }
}

/// The vehicles to plan for: every layout vehicle with a home.
pub fn class_requests(layout: &Layout) -> Vec<ClassRequest> {
    layout
        .vehicles
        .iter()
        .filter_map(|v| {
            Some(ClassRequest {
                class: layout.class_of(v),
                seed: DVec3::from(v.home?),
            })
        })
        .collect()
}

/// The whole replan on a snapshot: scene, voxels, surfaces, rectangles, search graphs.
///
/// With `previous` (the plan of an earlier snapshot), only the columns where objects moved
/// are rasterized again.
pub fn replan(
    layout: &Layout,
    meshes: &MeshCache,
    res: Resolution,
    generation: u64,
    previous: Option<&PlanOutput>,
) -> PlanOutput {
    replan_until(
        layout,
        meshes,
        res,
        generation,
        previous,
        &AtomicBool::new(false),
    )
    .expect("never cancelled")
}

/// [`replan`] that gives up, returning `None`, once `cancel` is set (a newer edit made
/// it outdated); checked between stages and before each class's surface.
pub fn replan_until(
    layout: &Layout,
    meshes: &MeshCache,
    res: Resolution,
    generation: u64,
    previous: Option<&PlanOutput>,
    cancel: &AtomicBool,
) -> Option<PlanOutput> {
    let t0 = Instant::now();
    let fail = |e: InputError, triangles: usize| {
        Some(PlanOutput {
            generation,
            planned: previous.and_then(|p| p.planned.clone()),
            triangles,
            timings: StageTimings::default(),
            error: Some(PlanError::Input(e)),
            scene: None,
        })
    };
    let scene = match layout.to_scene_from(meshes) {
        Ok(s) => s,
        Err(e) => return fail(e, 0),
    };
    let scene_ms = ms(t0);
    let (_, hi) = scene.local_bounds();
    let params = match VoxelParams::resolve(res, None, hi)
        .map_err(|e| InputError::file(&layout.path, None, e.to_string()))
        .and_then(|p| check_budget(&scene, &p, DEFAULT_MAX_SPANS, &layout.path).map(|_| p))
    {
        Ok(p) => p,
        Err(e) => return fail(e, scene.triangles.len()),
    };
    // Only a plan of the previous snapshot itself can be reused, not one it kept.
    let reuse = previous
        .filter(|p| p.error.is_none())
        .and_then(|p| Some((p.scene.as_deref()?, p.planned.as_deref()?)));
    let t = Instant::now();
    let planned = plan_reusing(
        &scene,
        &params,
        &class_requests(layout),
        reuse,
        true,
        cancel,
    )?;
    let surfaces = ms(t) - planned.voxelize_ms;
    Some(PlanOutput {
        generation,
        timings: StageTimings {
            scene: scene_ms,
            voxelize: planned.voxelize_ms,
            surfaces,
            total: ms(t0),
        },
        planned: Some(Arc::new(planned)),
        triangles: scene.triangles.len(),
        error: None,
        scene: Some(Arc::new(scene)),
    })
}
