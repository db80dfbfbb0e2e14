//! Local updates of a whole plan after an object moves: what a drag needs frame by frame.
//!
//! A [`LocalPlan`] owns the voxels, each distinct driving surface with its rectangles and
//! search graph, and keeps them up to date edit by edit:
//! 1. voxels: the columns under the object's old and new place are rasterized again in
//!    place ([`Voxels::update_views`]), every other span keeps its index;
//! 2. surfaces: the tiles whose window holds a changed column are computed again and the
//!    flood over tile components is repeated ([`DrivingSurface::update`]);
//! 3. rectangles: the tiles whose surface changed are cut again, portals are found again
//!    around them ([`FramedRects::update`]);
//! 4. search graph: rebuilt from the rectangles without landmark tables
//!    ([`NavGraph::build_bare`]): queries use the straight-line heuristic (admissible)
//!    until [`LocalPlan::settle`] computes the tables for the final layout.
//!
//! Every stage runs the same per-tile code as planning from scratch, so the result equals
//! [`LocalPlan::new`] on the final scene (the tests check it); vehicles that share a
//! surface (same limits, seed on it) share one here as in [`crate::pipeline::plan`].

use crate::path::{NavGraph, PathResult};
// Surfaces are shared between classes with the same limits.
use crate::pipeline::{ClassRequest, changed_region, ms, surface_key as key};
use crate::rects::{FramedRects, framed_rects};
use crate::scene::{Layout, MeshCache, Scene};
use crate::surface::{DrivingSurface, SeedError, driving_surface, snap_point};
use crate::vehicle::Up;
use crate::voxel::{
    TriangleGrid, Views, VoxelParams, Voxels, face_map, ground_bounds, voxelize_views,
};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

/// One distinct driving surface with what is built on it.
#[derive(Debug, Clone)]
pub struct SurfacePlan {
    /// The request it was grown for.
    pub request: ClassRequest,
    pub surface: Result<SurfacePieces, SeedError>,
}

#[derive(Debug, Clone)]
pub struct SurfacePieces {
    pub surface: DrivingSurface,
    pub rects: FramedRects,
    pub graph: NavGraph,
}

/// The plan of a scene for several vehicles, kept up to date by local updates.
#[derive(Debug, Clone)]
pub struct LocalPlan {
    pub scene: Scene,
    pub params: VoxelParams,
    pub requests: Vec<ClassRequest>,
    pub up: Option<Voxels>,
    pub down: Option<Voxels>,
    pub surfaces: Vec<SurfacePlan>,
    /// Per request, the surface it drives on.
    pub vehicle_surface: Vec<usize>,
    /// The layout the scene was made of, when the plan follows a layout
    /// ([`LocalPlan::apply_layout`]).
    pub layout: Option<Layout>,
    /// The triangles over each part of the ground, kept while objects only move: a window
    /// is rasterized again without reading the whole scene.
    pub index: Option<TriangleGrid>,
}

/// Places again the objects of `scene` (made of `was`) that `now` moves or turns, in
/// place: the local box they covered and cover now (`Some(None)`: nothing moved). `None`,
/// with `scene` untouched, when more than that changed: then the scene must be made again.
fn local_moves(
    was: &Layout,
    now: &Layout,
    meshes: &MeshCache,
    scene: &mut Scene,
    index: &mut TriangleGrid,
) -> Option<Option<(glam::Vec2, glam::Vec2)>> {
    if was.objects.len() != now.objects.len()
        || scene.objects.len() != now.objects.len()
        || was.zones != now.zones
        || was.vehicles != now.vehicles
        || was.path != now.path
    {
        return None;
    }
    let mut placed = Vec::new();
    for (k, (a, b)) in was.objects.iter().zip(&now.objects).enumerate() {
        if a.name != b.name
            || a.mesh != b.mesh
            || a.role != b.role
            || scene.objects[k].name != b.name
        {
            return None;
        }
        if a.position == b.position && a.rotation_y_deg == b.rotation_y_deg {
            continue;
        }
        let mesh = now.mesh_of(b, meshes)?;
        let mut new: Vec<[DVec3; 3]> = b.place(mesh);
        // The mesh's runs of coplanar triangles, less those the new place breaks (as
        // `Scene::from_world_objects` keeps them).
        let mut runs = None;
        if !new
            .par_iter()
            .with_min_len(4096)
            .all(crate::scene::usable_triangle)
        {
            let keep: Vec<bool> = new.iter().map(crate::scene::usable_triangle).collect();
            if mesh.facets().len() == keep.len() {
                runs = Some(mesh.facets().kept(|k| keep[k]));
            }
            new.retain(crate::scene::usable_triangle);
        }
        let range = scene.objects[k].triangles.clone();
        if new.len() != range.len() {
            return None;
        }
        // Every triangle usable again where one was not before: the mesh's runs whole.
        if runs.is_none()
            && mesh.facets().len() == range.len()
            && scene.facets.len() == scene.triangles.len()
            && scene.facets.runs[range.clone()] != mesh.facets().runs[..]
        {
            runs = Some(mesh.facets().clone());
        }

        // The origin is the bounds' minimum: it stays only if the object never reached it
        // (its local coordinates, where it stands now, never reach zero) and does not go
        // below it.
        let o = scene.origin;
        let old_min = scene.triangles[range.clone()]
            .iter()
            .flatten()
            .fold(glam::Vec3::INFINITY, |m, p| m.min(*p));
        let min = new.iter().flatten().fold(DVec3::INFINITY, |m, p| m.min(*p));
        if old_min.cmple(glam::Vec3::ZERO).any() || min.cmplt(o).any() {
            return None;
        }
        placed.push((range, new, runs));
    }
    let mut region: Option<(glam::Vec2, glam::Vec2)> = None;
    let mut cover = |(a, b): (glam::Vec2, glam::Vec2)| {
        if a.cmple(b).all() {
            region = Some(match region {
                Some((lo, hi)) => (lo.min(a), hi.max(b)),
                None => (a, b),
            });
        }
    };
    let mut whole_extent = false;
    let mut moved = Vec::new();
    let local_max = |t: &[crate::scene::Triangle]| {
        t.iter()
            .flatten()
            .fold(glam::Vec3::NEG_INFINITY, |m, p| m.max(*p))
    };
    for (range, new, runs) in placed {
        if let Some(runs) = runs
            && scene.facets.len() == scene.triangles.len()
        {
            scene.facets.replace(range.start, &runs);
        }
        let old = &scene.triangles[range.clone()];
        cover(ground_bounds(old));
        // An object that held the scene's far corner may have taken it along.
        whole_extent |= local_max(old).cmpge(index.extent).any();
        index.take_out(range.clone(), old);
        let o = scene.origin;
        scene.triangles[range.clone()]
            .par_iter_mut()
            .zip(&new)
            .for_each(|(slot, t)| *slot = [0, 1, 2].map(|i| (t[i] - o).as_vec3()));
        let placed = &scene.triangles[range.clone()];
        let now = ground_bounds(placed);
        cover(now);
        index.extent = index.extent.max(local_max(placed));
        index.moved_to(range.clone(), now);
        moved.push(range);
    }
    index.settle(&moved, &scene.triangles);
    if whole_extent {
        index.extent = scene.local_bounds().1.max(glam::Vec3::ZERO);
    }
    Some(region)
}

/// What one update cost.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateTimes {
    pub voxels_ms: f64,
    pub surfaces_ms: f64,
    pub total_ms: f64,
    /// Whether the update was local (false: the scenes could not be compared object by
    /// object, and everything was planned from scratch).
    pub local: bool,
}

/// Spans a drag may add before a per-span table moves: a sixteenth more, reserved when a
/// plan is made. Only address space until a drag uses it (the pages stay untouched), where
/// growing past a table's end would copy every table, doubled, at the drag's first step.
fn headroom(vox: &Voxels) -> usize {
    headroom_of(vox.spans.len())
}

fn headroom_of(spans: usize) -> usize {
    spans / 16
}

fn pieces(vox: &Voxels, r: &ClassRequest) -> Result<SurfacePieces, SeedError> {
    let mut surface = driving_surface(vox, &r.class, r.seed)?;
    surface.reserve_spans(headroom(vox));
    let mut rects = framed_rects(vox, &surface);
    // Before the graph shares the rectangles' span table.
    rects.reserve_spans(headroom(vox));
    let graph = NavGraph::build(vox, &rects);
    Ok(SurfacePieces {
        surface,
        rects,
        graph,
    })
}

impl LocalPlan {
    /// Plans `scene` from scratch for every request.
    pub fn new(scene: Scene, params: VoxelParams, requests: Vec<ClassRequest>) -> LocalPlan {
        let need = |u: Up| requests.iter().any(|r| r.class.up == u);
        let views = Views {
            up: need(Up::PosY),
            down: need(Up::NegY),
        };
        let (mut up, mut down) = voxelize_views(&scene, &params, views);
        for v in [up.as_mut(), down.as_mut()].into_iter().flatten() {
            v.reserve_spans(headroom(v));
        }
        let mut plan = LocalPlan {
            scene,
            params,
            requests,
            up,
            down,
            surfaces: Vec::new(),
            vehicle_surface: Vec::new(),
            layout: None,
            index: None,
        };
        plan.assign();
        plan
    }

    /// Plans `layout` from scratch for each of its vehicles with a home.
    pub fn from_layout(
        layout: &Layout,
        meshes: &MeshCache,
        params: VoxelParams,
    ) -> crate::error::Result<LocalPlan> {
        let scene = layout.to_scene_from(meshes)?;
        let mut plan = LocalPlan::new(scene, params, crate::pipeline::class_requests(layout));
        plan.layout = Some(layout.clone());
        Ok(plan)
    }

    /// A local plan with the pieces of a pipeline result (copied): what a drag starts from
    /// in the editor. `None` when the result has no plan or scene. The layout it was made
    /// of is not known, so the first [`LocalPlan::apply_layout`] compares whole scenes.
    pub fn from_output(out: &crate::pipeline::PlanOutput) -> Option<LocalPlan> {
        let planned = out.planned.as_ref()?;
        let scene = out.scene.as_deref()?.clone();
        let vox = planned.up.as_ref().or(planned.down.as_ref())?;
        let params = VoxelParams {
            cell: vox.cell,
            cell_height: vox.cell_height,
        };
        let requests: Vec<ClassRequest> =
            planned.classes.iter().map(|c| c.request.clone()).collect();
        let mut plan = LocalPlan {
            scene,
            params,
            requests,
            up: planned.up.clone(),
            down: planned.down.clone(),
            surfaces: Vec::new(),
            vehicle_surface: Vec::new(),
            layout: None,
            index: None,
        };
        // Surfaces as `assign` shares them: the first of its limits that holds the seed.
        for (i, c) in planned.classes.iter().enumerate() {
            if plan.find_surface(i).is_some() {
                continue;
            }
            let graph = planned.graphs.get(i).cloned().flatten();
            let surface = match &c.plan {
                Ok(p) => {
                    let graph = graph.map(|g| (*g).clone())?;
                    Ok(SurfacePieces {
                        surface: (*p.surface).clone(),
                        rects: (*p.rects).clone(),
                        graph,
                    })
                }
                Err(e) => Err(e.clone()),
            };
            plan.surfaces.push(SurfacePlan {
                request: c.request.clone(),
                surface,
            });
        }
        plan.vehicle_surface = (0..plan.requests.len())
            .map(|i| plan.find_surface(i))
            .collect::<Option<Vec<_>>>()?;
        plan.reserve_spans();
        Some(plan)
    }

    /// [`LocalPlan::from_output`] for `layout`, the layout `out` was planned from (the
    /// caller knows it): the first update then compares layouts instead of whole scenes,
    /// and the triangle grid it looks moved objects up in is made now. What the editor
    /// makes ready after a full plan, before a drag asks for it.
    pub fn from_output_of(out: &crate::pipeline::PlanOutput, layout: &Layout) -> Option<LocalPlan> {
        let mut plan = LocalPlan::from_output(out)?;
        plan.index = Some(TriangleGrid::new(&plan.scene));
        plan.layout = Some(layout.clone());
        Some(plan)
    }

    /// Moves the plan to `layout`, an edit of the layout it follows. When only where objects
    /// stand changed, only those objects' triangles are placed again (the others' are kept
    /// as they are), and the update is local; any other change (objects added or removed,
    /// another mesh, a new bounds minimum) makes the scene again and goes through
    /// [`LocalPlan::apply`]. The vehicles stay those the plan was made for.
    pub fn apply_layout(
        &mut self,
        layout: &Layout,
        meshes: &MeshCache,
    ) -> crate::error::Result<UpdateTimes> {
        let t0 = Instant::now();
        let scene = &mut self.scene;
        let index = self.index.get_or_insert_with(|| TriangleGrid::new(scene));
        let region = self
            .layout
            .as_ref()
            .and_then(|was| local_moves(was, layout, meshes, scene, index));
        match region {
            Some(region) => {
                self.layout = Some(layout.clone());
                Ok(match region {
                    Some(r) => self.update_region(r, None, t0),
                    None => UpdateTimes {
                        local: true,
                        ..UpdateTimes::default()
                    },
                })
            }
            None => {
                let scene = layout.to_scene_from(meshes)?;
                self.layout = Some(layout.clone());
                let mut u = self.apply(scene);
                u.total_ms = ms(t0);
                Ok(u)
            }
        }
    }

    /// Reserves room for a drag's growing columns in the voxels and in the per-span tables
    /// of every surface (see [`headroom`]).
    fn reserve_spans(&mut self) {
        for v in [self.up.as_mut(), self.down.as_mut()].into_iter().flatten() {
            v.reserve_spans(headroom(v));
        }
        let (up, down) = (self.up.as_ref(), self.down.as_ref());
        for s in &mut self.surfaces {
            let vox = match s.request.class.up {
                Up::PosY => up,
                Up::NegY => down,
            };
            if let (Ok(p), Some(vox)) = (&mut s.surface, vox) {
                p.surface.reserve_spans(headroom(vox));
                p.rects.reserve_spans(headroom(vox));
            }
        }
    }

    /// Whether local updates have left more dead slots in the per-span tables than the
    /// plan reserved room for (a sixteenth of the live spans): every growing column moves
    /// to the tables' end and every recomputed tile adds its border edges, so a long
    /// session's tables only grow. A plan made afresh holds none: the editor makes one
    /// from the last full plan before a drag when this one is worn.
    pub fn worn(&self) -> bool {
        [self.up.as_ref(), self.down.as_ref()]
            .into_iter()
            .flatten()
            .any(|v| {
                let dead = v.dead_spans();
                dead > headroom_of(v.spans.len() - dead)
            })
    }

    fn voxels(&self, u: Up) -> &Voxels {
        match u {
            Up::PosY => self.up.as_ref(),
            Up::NegY => self.down.as_ref(),
        }
        .expect("voxelized for every requested orientation")
    }

    /// Gives each request a surface: the first of its limits whose surface holds its seed,
    /// else its own, grown now (in parallel).
    fn assign(&mut self) {
        let mut firsts: Vec<usize> = Vec::new();
        for (i, r) in self.requests.iter().enumerate() {
            if !firsts
                .iter()
                .any(|&f| key(&self.requests[f].class) == key(&r.class))
            {
                firsts.push(i);
            }
        }
        self.grow_missing(&firsts);
        let mut own = Vec::new();
        self.vehicle_surface = vec![usize::MAX; self.requests.len()];
        for i in 0..self.requests.len() {
            if let Some(k) = self.find_surface(i) {
                self.vehicle_surface[i] = k;
            } else {
                own.push(i);
            }
        }
        self.grow_missing(&own);
        for i in own {
            self.vehicle_surface[i] = self
                .surfaces
                .iter()
                .position(|s| {
                    s.request.seed == self.requests[i].seed
                        && key(&s.request.class) == key(&self.requests[i].class)
                })
                .expect("grown above");
        }
    }

    /// The surface request `i` shares: one grown for its own seed, or the first of its
    /// limits holding its seed.
    fn find_surface(&self, i: usize) -> Option<usize> {
        let r = &self.requests[i];
        let vox = self.voxels(r.class.up);
        self.surfaces.iter().position(|s| {
            key(&s.request.class) == key(&r.class)
                && (s.request.seed == r.seed
                    || s.surface.as_ref().is_ok_and(|p| {
                        snap_point(vox, vox.to_local(r.seed), |k| p.surface.reached[k]).is_ok()
                    }))
        })
    }

    fn grow_missing(&mut self, which: &[usize]) {
        let todo: Vec<&ClassRequest> = which
            .iter()
            .map(|&i| &self.requests[i])
            .filter(|r| {
                !self
                    .surfaces
                    .iter()
                    .any(|s| s.request.seed == r.seed && key(&s.request.class) == key(&r.class))
            })
            .collect();
        let grown: Vec<SurfacePlan> = todo
            .par_iter()
            .map(|r| SurfacePlan {
                request: (*r).clone(),
                surface: pieces(self.voxels(r.class.up), r),
            })
            .collect();
        self.surfaces.extend(grown);
    }

    /// Moves the plan to `scene`. When it differs from the current scene only in where
    /// objects stand, the update is local; otherwise everything is planned again.
    pub fn apply(&mut self, scene: Scene) -> UpdateTimes {
        let t0 = Instant::now();
        let region = match changed_region(&self.scene, &scene) {
            Some(None) => {
                self.scene = scene;
                return UpdateTimes {
                    local: true,
                    ..UpdateTimes::default()
                };
            }
            Some(Some(r)) => r,
            None => {
                self.scene = scene;
                return self.start_over(t0);
            }
        };
        let renumber = face_map(&self.scene, &scene);
        self.scene = scene;
        self.index = None;
        self.update_region(region, renumber.as_deref(), t0)
    }

    /// Fresh plan of the current scene, for a change no local update covers.
    fn start_over(&mut self, t0: Instant) -> UpdateTimes {
        let layout = self.layout.take();
        *self = LocalPlan::new(
            std::mem::take(&mut self.scene),
            self.params,
            std::mem::take(&mut self.requests),
        );
        self.layout = layout;
        let total = ms(t0);
        UpdateTimes {
            voxels_ms: 0.0,
            surfaces_ms: total,
            total_ms: total,
            local: false,
        }
    }

    /// The local update once `self.scene` is the new scene and `region` where it changed.
    /// (`renumber`: the old triangles' numbers in the new scene, when objects were added or
    /// removed; see [`face_map`].)
    fn update_region(
        &mut self,
        region: (glam::Vec2, glam::Vec2),
        renumber: Option<&[u32]>,
        t0: Instant,
    ) -> UpdateTimes {
        let params = self.params;
        let scene = &self.scene;
        let index = self.index.as_ref();
        let (up, down) = (self.up.as_mut(), self.down.as_mut());
        let Some((cu, cd)) =
            Voxels::update_views(up, down, scene, &params, region, index, renumber)
        else {
            // The grid itself changed (the scene grew): from scratch.
            return self.start_over(t0);
        };
        let voxels_ms = ms(t0);
        let t = Instant::now();
        let (up, down) = (self.up.as_ref(), self.down.as_ref());
        self.surfaces.par_iter_mut().for_each(|s| {
            let (vox, change) = match s.request.class.up {
                Up::PosY => (up, cu.as_ref()),
                Up::NegY => (down, cd.as_ref()),
            };
            let (Some(vox), Some(change)) = (vox, change) else {
                return;
            };
            s.surface = match std::mem::replace(&mut s.surface, Err(SeedError::NoFloor)) {
                Ok(mut p) => match p.surface.update(vox, change) {
                    Ok(()) => {
                        // The old graph shares the rectangles' span table: let go of it so
                        // the table is updated in place, not copied.
                        p.graph = NavGraph::default();
                        p.rects.update(vox, &p.surface);
                        p.graph = NavGraph::build_bare(vox, &p.rects);
                        Ok(p)
                    }
                    Err(e) => Err(e),
                },
                // A home refused before may fit now.
                Err(_) => pieces(vox, &s.request),
            };
        });
        // A vehicle whose seed left the surface it shared needs its own, and one that
        // had its own may share again: as planning from scratch would assign them.
        self.assign();
        let used: Vec<usize> = self.vehicle_surface.clone();
        let mut k = 0;
        let mut renumber = vec![usize::MAX; self.surfaces.len()];
        self.surfaces = std::mem::take(&mut self.surfaces)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| used.contains(i))
            .map(|(i, s)| {
                renumber[i] = k;
                k += 1;
                s
            })
            .collect();
        for v in &mut self.vehicle_surface {
            *v = renumber[*v];
        }
        let surfaces_ms = ms(t);
        UpdateTimes {
            voxels_ms,
            surfaces_ms,
            total_ms: ms(t0),
            local: true,
        }
    }

    /// Bytes held: the voxels, and the per-span tables of all surfaces (what the tiles and
    /// the local updates keep besides the plan itself is part of it).
    pub fn memory_bytes(&self) -> (usize, usize) {
        let vox = self.up.as_ref().map_or(0, |v| v.memory_bytes())
            + self.down.as_ref().map_or(0, |v| v.memory_bytes());
        let surfaces = self
            .surfaces
            .iter()
            .filter_map(|s| s.surface.as_ref().ok())
            .map(|p| {
                let s = &p.surface;
                let t = &s.tiling;
                s.reached.len()
                    + s.border.cells.len() * 4
                    + s.border.edges.len() * std::mem::size_of::<crate::surface::Edge>()
                    + s.lanes.rule_of.len() * 2
                    + t.memory_bytes()
                    + p.rects.index.span_local.len() * 4
            })
            .sum();
        (vox, surfaces)
    }

    /// Computes the landmark tables the local updates left out (when the drag rests).
    pub fn settle(&mut self) {
        self.surfaces.par_iter_mut().for_each(|s| {
            if let Ok(p) = &mut s.surface
                && !p.graph.has_landmarks()
            {
                p.graph.refresh_landmarks();
            }
        });
    }

    /// The voxels, surface and graph request `i` drives on, or why it has none.
    pub fn vehicle(&self, i: usize) -> Result<(&Voxels, &SurfacePieces), &SeedError> {
        let s = &self.surfaces[self.vehicle_surface[i]];
        let vox = self.voxels(s.request.class.up);
        s.surface.as_ref().map(|p| (vox, p))
    }

    /// A path for request `i` from `from` to `to` (world), timed at its own speed (the
    /// surface it shares may have been grown for a slower or faster vehicle).
    pub fn find_path(&self, i: usize, from: DVec3, to: DVec3) -> Option<PathResult> {
        let (vox, p) = self.vehicle(i).ok()?;
        let class = &self.requests[i].class;
        Some(
            p.graph
                .find_path_as(vox, &p.surface, class, from, to)
                .for_vehicle(&class.name),
        )
    }

    /// The first request that gets the same paths as request `i`: on its surface, and the
    /// same vehicle but for its name.
    fn same_paths_as(&self, i: usize) -> usize {
        // Request `i`'s vehicle under the other's name, compared whole: a field added to
        // the class later counts too.
        let mut probe = self.requests[i].class.clone();
        (0..i)
            .find(|&j| {
                let c = &self.requests[j].class;
                if self.vehicle_surface[j] != self.vehicle_surface[i] {
                    return false;
                }
                probe.name.clone_from(&c.name);
                probe == *c
            })
            .unwrap_or(i)
    }
}

impl LocalPlan {
    /// Where this plan differs from `other` (planned on the same scene, say from scratch):
    /// per vehicle, the surface (its spans column by column), the rectangles and the
    /// portals. Empty when they are the same.
    pub fn differences(&self, other: &LocalPlan) -> Vec<String> {
        let mut out = Vec::new();
        if self.requests.len() != other.requests.len() {
            out.push("different vehicles".to_string());
            return out;
        }
        for i in 0..self.requests.len() {
            let name = &self.requests[i].class.name;
            match (self.vehicle(i), other.vehicle(i)) {
                (Err(a), Err(b)) if a == b => {}
                (Ok((va, a)), Ok((vb, b))) => {
                    if a.surface.cells != b.surface.cells {
                        out.push(format!(
                            "{name}: {} cells against {}",
                            a.surface.cells, b.surface.cells
                        ));
                    }
                    // With the nearest border side each span keeps (the clearance field).
                    let column = |v: &Voxels, s: &DrivingSurface, c: usize| {
                        v.column_spans(c)
                            .map(|k| (v.spans[k], s.reached[k], s.border.edge(k).copied()))
                            .collect::<Vec<_>>()
                    };
                    if let Some(c) = (0..va.columns.len() - 1)
                        .find(|&c| column(va, &a.surface, c) != column(vb, &b.surface, c))
                    {
                        out.push(format!(
                            "{name}: column ({}, {}) differs",
                            c as u32 % va.nx,
                            c as u32 / va.nx
                        ));
                    }
                    if a.rects.rects != b.rects.rects {
                        out.push(format!(
                            "{name}: {} rectangles against {}",
                            a.rects.rects.len(),
                            b.rects.rects.len()
                        ));
                    } else if a.rects.portals != b.rects.portals {
                        out.push(format!("{name}: portals differ"));
                    }
                }
                (a, b) => out.push(format!(
                    "{name}: {} against {}",
                    a.err().map_or("a surface".into(), |e| e.to_string()),
                    b.err().map_or("a surface".into(), |e| e.to_string())
                )),
            }
        }
        out
    }
}

/// The layouts a drag of object `object` passes through: from where it stands to `to`
/// (and from its rotation to `rotation_y_deg`, when given) in `steps` equal steps, the
/// last one at the target.
pub fn drag_steps(
    layout: &crate::scene::Layout,
    object: usize,
    to: DVec3,
    rotation_y_deg: Option<f64>,
    steps: usize,
) -> Vec<crate::scene::Layout> {
    let o = &layout.objects[object];
    let from = DVec3::from(o.position);
    let (r0, r1) = (o.rotation_y_deg, rotation_y_deg.unwrap_or(o.rotation_y_deg));
    (1..=steps)
        .map(|k| {
            let t = k as f64 / steps as f64;
            let mut l = layout.clone();
            let p = if k == steps { to } else { from.lerp(to, t) };
            l.objects[object].position = p.to_array();
            l.objects[object].rotation_y_deg = if k == steps { r1 } else { r0 + (r1 - r0) * t };
            l
        })
        .collect()
}

/// A connection's route for one of its vehicles: from the pickup point of the station it
/// starts at to the position (drop point) of the station it ends at, as the simulation
/// drives it.
#[derive(Debug, Clone)]
pub struct ConnectionRoute {
    pub vehicle: String,
    pub from: String,
    pub to: String,
    pub path: PathResult,
}

/// Every connection's route for each vehicle that may serve it (every planned vehicle when
/// it names none).
pub fn connection_routes(layout: &crate::scene::Layout, plan: &LocalPlan) -> Vec<ConnectionRoute> {
    let planned: Vec<String> = plan.requests.iter().map(|r| r.class.name.clone()).collect();
    connection_routes_by(
        layout,
        &planned,
        |i| Some(plan.same_paths_as(i)),
        |i, a, b| plan.find_path(i, a, b),
    )
}

/// [`connection_routes`] over any plan: `planned` names the planned vehicles, `find(i, a, b)`
/// is vehicle `planned[i]`'s path (`None` without a surface). `shares(i)` is equal for
/// vehicles that get the same path between the same ends (one surface, the same speed;
/// `None`: its own): those get one search per pair of ends, each the answer with its own
/// name in the reason when none is found.
pub fn connection_routes_by(
    layout: &crate::scene::Layout,
    planned: &[String],
    shares: impl Fn(usize) -> Option<usize>,
    find: impl Fn(usize, DVec3, DVec3) -> Option<PathResult> + Sync,
) -> Vec<ConnectionRoute> {
    let station = |name: &str| layout.stations.iter().find(|s| s.name == name);
    // Every (connection, vehicle) pair first, each with the search that answers it.
    let mut pairs = Vec::new();
    let mut searches: Vec<(usize, DVec3, DVec3)> = Vec::new();
    let mut seen = std::collections::HashMap::new();
    for c in &layout.connections {
        let (Some(a), Some(b)) = (station(&c.from), station(&c.to)) else {
            continue;
        };
        let (a, b) = (a.pickup_point(), DVec3::from(b.position));
        let names: Vec<&String> = if c.vehicles.is_empty() {
            planned.iter().collect()
        } else {
            c.vehicles.iter().collect()
        };
        let bits = |p: DVec3| p.to_array().map(f64::to_bits);
        for v in names {
            if let Some(i) = planned.iter().position(|r| r == v) {
                let key = (shares(i).ok_or(i), bits(a), bits(b));
                let k = *seen.entry(key).or_insert_with(|| {
                    searches.push((i, a, b));
                    searches.len() - 1
                });
                pairs.push((c, v, k));
            }
        }
    }
    // The searches on all cores.
    let found: Vec<Option<PathResult>> = searches
        .into_par_iter()
        .map(|(i, a, b)| find(i, a, b))
        .collect();
    pairs
        .into_iter()
        .map(|(c, v, k)| {
            let path = match &found[k] {
                Some(p) => p.clone().for_vehicle(v),
                None => {
                    PathResult::not_found(crate::path::PathError::NoSurface { vehicle: v.clone() })
                }
            };
            ConnectionRoute {
                vehicle: v.clone(),
                from: c.from.clone(),
                to: c.to.clone(),
                path,
            }
        })
        .collect()
}
