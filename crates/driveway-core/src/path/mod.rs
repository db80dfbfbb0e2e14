//! Path queries over framed rectangles (paper 4.3): near-Euclidean-shortest 3D polylines.
//!
//! The free space for the vehicle's centre is cut into convex pieces: each rectangle's box
//! of cell centres, and between two neighbouring rectangles the strip joining their border
//! cell centres along a portal. A straight segment inside one piece stays on the surface.
//! Like Chen et al.'s framed quadtrees, a wave (A*) runs over points on the rectangles'
//! frames (rows of points along each portal) with straight-line costs across each rectangle,
//! guided by landmark distances (ALT); the corridor of pieces it finds is then straightened
//! exactly by a funnel (string pulling) through the gates between pieces.
//!
//! The pieces only hold cell centres, so each bend still sits up to a cell farther from the
//! obstacle it wraps than the clearance needs. Last, each run of bends near a border is
//! replaced by the taut string round circles of the clearance radius about the nearest
//! border points, checked in continuous space against the surface's border edges.

use crate::rects::{FramedRect, FramedRects};
use crate::surface::{DX, DZ, DrivingSurface, NONE, TILE, snap_point};
use crate::vehicle::VehicleClass;
use crate::voxel::Voxels;
use crate::zone::{LaneRule, Zone};
use glam::{DVec3, Vec2, Vec3};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

mod clearance;
mod funnel;
mod graph;
mod merge;
mod search;
mod taut;

use clearance::*;

/// Longest stretch of a gate without a search node (m).
const GATE_SPACING: f32 = 1.2;
/// How many bends ahead string pulling tries to see.
const PULL_AHEAD: usize = 32;

/// A gate: the segment shared by two consecutive pieces, in local metres (x, z).
#[derive(Debug, Clone, Copy)]
struct Gate {
    a: Vec2,
    b: Vec2,
    /// Rectangle whose plane gives the gate's heights.
    rect: u32,
}

/// The strip between rectangles `a` and `b` across one portal.
#[derive(Debug, Clone, Copy)]
struct Strip {
    a: u32,
    b: u32,
    /// Crossing direction from `a` to `b`.
    dir: Vec2,
    gate_a: Gate,
    gate_b: Gate,
}

/// The search graph of one driving surface: gate end points joined inside each piece.
#[derive(Debug, Clone, Default)]
pub struct NavGraph {
    cell: f32,
    /// The pieces: the surface's rectangles joined across tiles (see [`merge`]).
    rects: Vec<FramedRect>,
    /// The piece of each of the surface's rectangles.
    rect_map: Vec<u32>,
    strips: Vec<Strip>,
    /// Node positions (local metres, y on the surface).
    nodes: Vec<Vec3>,
    /// The two rectangles each node joins.
    node_pieces: Vec<[u32; 2]>,
    /// The strip (piece number) each node crosses.
    node_strip: Vec<u32>,
    /// Nodes of each piece with their positions, so a wave step reads one array.
    piece_nodes: PieceNodes,
    index: crate::rects::RectIndex,
    /// Connected part of the graph each rectangle is in: a query between two parts fails
    /// at once instead of exploring everything the start reaches.
    rect_part: Vec<u32>,
    landmarks: Landmarks,
    /// Lane rule of each rectangle and the rules; empty when the vehicle has no lanes.
    rect_rule: Vec<u16>,
    rules: Vec<LaneRule>,
    /// Some rule is one-way: costs differ by direction.
    directed: bool,
}

/// The nodes of every piece in one array, piece after piece: a wave step reads one run.
#[derive(Debug, Clone, Default)]
struct PieceNodes {
    start: Vec<u32>,
    items: Vec<(u32, Vec3)>,
}

impl PieceNodes {
    fn new(per_piece: Vec<Vec<(u32, Vec3)>>) -> PieceNodes {
        let mut start = Vec::with_capacity(per_piece.len() + 1);
        start.push(0);
        let mut items = Vec::with_capacity(per_piece.iter().map(Vec::len).sum());
        for v in per_piece {
            items.extend(v);
            start.push(items.len() as u32);
        }
        PieceNodes { start, items }
    }

    #[inline]
    fn of(&self, piece: u32) -> &[(u32, Vec3)] {
        let p = piece as usize;
        &self.items[self.start[p] as usize..self.start[p + 1] as usize]
    }
}

/// Graph distances from a few far-apart nodes (ALT): by the triangle inequality
/// |d(L, goal) - d(L, v)| never overestimates d(v, goal), and across floors it is far
/// tighter than the straight line, which ignores where the ramps are.
#[derive(Debug, Clone, Default)]
struct Landmarks {
    k: usize,
    /// `dist[v][l]`: from landmark `l` to node `v`, infinite when unreachable; a row holds
    /// [`LANDMARKS`] lanes (those past `k` infinite) so the bound is taken four at a time.
    dist: Vec<[f32; LANDMARKS]>,
    /// On a directed graph, `back[v][l]`: from node `v` to landmark `l`; empty otherwise.
    back: Vec<[f32; LANDMARKS]>,
}

/// How many landmarks the heuristic uses. The slowest queries run from one floor to the
/// floor below it by a far ramp, where few landmarks bound the detour; 48 (from 16) cut
/// their expansions by 40-65 % on the corpus's tanks and rotated halls, for 1.7 MB and
/// ~35 ms more of graph building per 13,000 nodes.
const LANDMARKS: usize = 48;

/// Outcome of a path query.
#[derive(Debug, Clone, PartialEq)]
pub struct PathResult {
    pub found: bool,
    /// World points from the snapped start to the snapped goal.
    pub points: Vec<DVec3>,
    pub length_m: f64,
    /// Travel time at the vehicle's speed and the speed limits on the way (s).
    pub time_s: f64,
    /// Time from the start at each of `points` (s).
    pub times: Vec<f64>,
    pub reason: Option<PathError>,
}

/// Why a path query has no path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("the {end} {:.2},{:.2},{:.2} is not on the '{class}' driving surface", .point.x, .point.y, .point.z)]
    OffSurface {
        /// "start" or "goal".
        end: &'static str,
        point: DVec3,
        class: String,
    },
    #[error("the goal is not reachable from the start for '{class}'")]
    Unreachable { class: String },
    #[error("the goal is reachable for '{class}' only against the one-way zone(s) {}", .zones.iter().map(|z| format!("'{z}'")).collect::<Vec<_>>().join(", "))]
    AgainstOneWay { class: String, zones: Vec<String> },
    /// No surface grows from the start (the CLI grows one per start).
    #[error("the start {:.2},{:.2},{:.2} is not on a '{class}' surface: {cause}{}", .point.x, .point.y, .point.z, crate::surface::nearest_note(*.point, *.nearest))]
    StartNotPlaced {
        point: DVec3,
        class: String,
        cause: crate::surface::SeedError,
        /// The nearest place the vehicle fits.
        nearest: Option<DVec3>,
    },
    #[error("no driving surface for '{vehicle}'")]
    NoSurface { vehicle: String },
}

impl PathError {
    /// The same error for vehicle `name`, which asked on a surface it shares with others
    /// of its kind (the surface names the first of them).
    pub fn for_vehicle(self, name: &str) -> PathError {
        let n = name.to_string();
        match self {
            PathError::OffSurface { end, point, .. } => PathError::OffSurface {
                end,
                point,
                class: n,
            },
            PathError::Unreachable { .. } => PathError::Unreachable { class: n },
            PathError::AgainstOneWay { zones, .. } => PathError::AgainstOneWay { class: n, zones },
            PathError::StartNotPlaced {
                point,
                cause,
                nearest,
                ..
            } => PathError::StartNotPlaced {
                point,
                class: n,
                cause,
                nearest,
            },
            PathError::NoSurface { .. } => PathError::NoSurface { vehicle: n },
        }
    }
}

impl PathResult {
    /// Its error, if any, for vehicle `name` (see [`PathError::for_vehicle`]).
    pub fn for_vehicle(mut self, name: &str) -> PathResult {
        self.reason = self.reason.map(|r| r.for_vehicle(name));
        self
    }

    pub fn not_found(reason: PathError) -> PathResult {
        PathResult {
            found: false,
            points: Vec::new(),
            length_m: 0.0,
            time_s: 0.0,
            times: Vec::new(),
            reason: Some(reason),
        }
    }
}

fn cross(a: Vec2, b: Vec2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Local (x, z) of a cell-centre coordinate pair in cell units.
fn at(cell: f32, cx: f32, cz: f32) -> Vec2 {
    Vec2::new(cx * cell, cz * cell)
}

/// Cell-centre grid coordinates of a local point: centres sit on integers.
pub(super) fn centre_coords(cell: f32, p: Vec2) -> Vec2 {
    p / cell - Vec2::splat(0.5)
}

/// Where segment p-q meets gate a-b (inclusive, with a little slack), if it does.
pub(super) fn segment_cross(p: Vec2, q: Vec2, a: Vec2, b: Vec2) -> Option<Vec2> {
    let eps = 1e-4;
    let d = q - p;
    let e = b - a;
    let den = cross(d, e);
    if den.abs() < 1e-12 {
        // Parallel (or a point gate): accept when the gate touches the segment.
        for c in [a, b] {
            let t = if d.length_squared() > 0.0 {
                ((c - p).dot(d) / d.length_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            if (p + d * t).distance(c) < eps * 10.0 {
                return Some(p + d * t);
            }
        }
        return None;
    }
    let t = cross(a - p, e) / den;
    let u = cross(a - p, d) / den;
    if t >= -eps && t <= 1.0 + eps && u >= -eps && u <= 1.0 + eps {
        Some(p + d * t.clamp(0.0, 1.0))
    } else {
        None
    }
}

/// Drops points that lie on the straight 3D line between their neighbours (in place: the
/// kept points are never more than those read).
pub(super) fn simplify(mut pts: Vec<Vec3>) -> Vec<Vec3> {
    let mut w = 0;
    for r in 0..pts.len() {
        let p = pts[r];
        if w > 0 && pts[w - 1].distance(p) < 1e-5 {
            continue;
        }
        if w >= 2 {
            let a = pts[w - 2];
            let b = pts[w - 1];
            let ab = b - a;
            let ap = p - a;
            if ab.cross(ap).length() <= 1e-5 * ap.length().max(1e-6) && ab.dot(ap) > 0.0 {
                w -= 1;
            }
        }
        pts[w] = p;
        w += 1;
    }
    pts.truncate(w);
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_cross_at_the_gate_and_not_beside_it() {
        let (a, b) = (Vec2::new(1.0, -1.0), Vec2::new(1.0, 1.0));
        let p = segment_cross(Vec2::ZERO, Vec2::new(2.0, 1.0), a, b).unwrap();
        assert!(p.distance(Vec2::new(1.0, 0.5)) < 1e-6, "{p:?}");
        // Ends short of the gate, or passes beyond its end: no crossing.
        assert!(segment_cross(Vec2::ZERO, Vec2::new(0.9, 0.0), a, b).is_none());
        assert!(segment_cross(Vec2::ZERO, Vec2::new(2.0, 3.0), a, b).is_none());
        // Touching the gate's end point counts (the slack keeps corners on the path).
        let p = segment_cross(Vec2::new(0.0, 1.0), Vec2::new(2.0, 1.0), a, b).unwrap();
        assert!(p.distance(b) < 1e-6, "{p:?}");
    }
}
