//! Local updates of a whole plan after an object moves: what a drag needs frame by frame.
//!
//! A [`LocalPlan`] owns the voxels, each distinct driving surface with its rectangles and
//! search graph, and keeps them up to date edit by edit:
//! 1. voxels: the columns under the object's old and new place are rasterized again in
//!    place ([`Voxels::update_columns`]), every other span keeps its index;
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
use crate::pipeline::{ClassRequest, changed_region, ms};
use crate::rects::{FramedRects, framed_rects};
use crate::scene::Scene;
use crate::surface::{DrivingSurface, SeedError, driving_surface, snap_point};
use crate::vehicle::{Up, VehicleClass};
use crate::voxel::{VoxelParams, Voxels, voxelize};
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

/// Surfaces are shared between classes with the same limits.
fn key(c: &VehicleClass) -> (u32, u32, u32, u32, Up) {
    (
        c.height.to_bits(),
        c.width.to_bits(),
        c.max_slope_deg.to_bits(),
        c.max_step.to_bits(),
        c.up,
    )
}

fn pieces(vox: &Voxels, r: &ClassRequest) -> Result<SurfacePieces, SeedError> {
    let surface = driving_surface(vox, &r.class, r.seed)?;
    let rects = framed_rects(vox, &surface);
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
        let (up, down) = rayon::join(
            || need(Up::PosY).then(|| voxelize(&scene, &params, false)),
            || need(Up::NegY).then(|| voxelize(&scene, &params, true)),
        );
        let mut plan = LocalPlan {
            scene,
            params,
            requests,
            up,
            down,
            surfaces: Vec::new(),
            vehicle_surface: Vec::new(),
        };
        plan.assign();
        plan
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
                *self = LocalPlan::new(scene, self.params, std::mem::take(&mut self.requests));
                let total = ms(t0);
                return UpdateTimes {
                    voxels_ms: 0.0,
                    surfaces_ms: total,
                    total_ms: total,
                    local: false,
                };
            }
        };
        let params = self.params;
        let (up, down) = (self.up.as_mut(), self.down.as_mut());
        let (cu, cd) = rayon::join(
            || up.map(|v| v.update_columns(&scene, &params, false, region)),
            || down.map(|v| v.update_columns(&scene, &params, true, region)),
        );
        if matches!(cu, Some(None)) || matches!(cd, Some(None)) {
            // The grid itself changed (the scene grew): from scratch.
            *self = LocalPlan::new(scene, params, std::mem::take(&mut self.requests));
            let total = ms(t0);
            return UpdateTimes {
                voxels_ms: 0.0,
                surfaces_ms: total,
                total_ms: total,
                local: false,
            };
        }
        self.scene = scene;
        let voxels_ms = ms(t0);
        let t = Instant::now();
        let (cu, cd) = (cu.flatten(), cd.flatten());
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

    /// A path for request `i` from `from` to `to` (world).
    pub fn find_path(&self, i: usize, from: DVec3, to: DVec3) -> Option<PathResult> {
        let (vox, p) = self.vehicle(i).ok()?;
        Some(p.graph.find_path(vox, &p.surface, from, to))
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
                    let column = |v: &Voxels, s: &DrivingSurface, c: usize| {
                        v.column_spans(c)
                            .map(|k| (v.spans[k], s.reached[k]))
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
    let station = |name: &str| layout.stations.iter().find(|s| s.name == name);
    let mut out = Vec::new();
    for c in &layout.connections {
        let (Some(a), Some(b)) = (station(&c.from), station(&c.to)) else {
            continue;
        };
        let (a, b) = (a.pickup_point(), DVec3::from(b.position));
        let names: Vec<&String> = if c.vehicles.is_empty() {
            plan.requests.iter().map(|r| &r.class.name).collect()
        } else {
            c.vehicles.iter().collect()
        };
        for v in names {
            let Some(i) = plan.requests.iter().position(|r| &r.class.name == v) else {
                continue;
            };
            let path = plan.find_path(i, a, b).unwrap_or_else(|| {
                PathResult::not_found(crate::path::PathError::NoSurface { vehicle: v.clone() })
            });
            out.push(ConnectionRoute {
                vehicle: v.clone(),
                from: c.from.clone(),
                to: c.to.clone(),
                path,
            });
        }
    }
    out
}
