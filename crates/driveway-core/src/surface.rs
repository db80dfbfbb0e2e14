//! Driving surfaces (paper 4.2, 6.1, 6.2): everything a vehicle class reaches from a seed.
//!
//! 1. A span top is *walkable* for a class when it faces up within the slope limit and has
//!    the class's headroom above it.
//! 2. Neighbouring walkable spans are *linked* when the height change is within
//!    `max(max_step, cell * tan(max_slope))` and the opening between them is high enough.
//! 3. A walkable span missing any of its four links borders an obstacle, a wall or a drop:
//!    the cell's side, or the face of a solid standing in part of the neighbouring cell.
//!    Collinear sides in a row merge into one border edge. An (almost exact) Euclidean
//!    distance transform over the 2.5D link graph removes every centre closer than the
//!    clearance radius to a border edge; the edges near the surface stay with it (the
//!    [`BorderField`]) for path checks in continuous space.
//! 4. A flood over the remaining links from the seed gives the driving surface.
//!
//! Steps 3 and 4 run tile by tile ([`tiles`]), so an edit updates the surface locally.

use crate::vehicle::VehicleClass;
use crate::voxel::Voxels;
use crate::zone::{LaneMap, LaneRule};
use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;

mod tiles;
pub use tiles::{NO_COMP, SURFACE_TILE, Tiling, tile_of};

pub const NONE: u32 = u32::MAX;
/// Neighbour directions: -x, +z, +x, -z.
pub const DX: [i32; 4] = [-1, 0, 1, 0];
pub const DZ: [i32; 4] = [0, 1, 0, -1];

/// The driving surface of one vehicle class.
#[derive(Debug, Clone)]
pub struct DrivingSurface {
    pub class: VehicleClass,
    /// Span the flood started from.
    pub seed: u32,
    /// Per span: whether the vehicle's centre can be there and reach the seed.
    pub reached: Vec<bool>,
    /// Number of reached cells.
    pub cells: usize,
    /// The nearest border of each span within two cells of the clearance radius.
    pub border: BorderField,
    /// One-way and speed rules of the cells inside the class's lanes.
    pub lanes: LaneMap,
    /// The world point the surface was grown from.
    pub seed_point: DVec3,
    /// The per-tile state an edit updates.
    pub tiling: Tiling,
}

/// Where the border lies from the spans near it: what lets a path use the part of a cell
/// beyond the lattice of centres that still keeps the clearance.
#[derive(Debug, Clone, Default)]
pub struct BorderField {
    /// Per span, what a path check reads of it in one place. Empty when the class has no
    /// radius.
    pub cells: Vec<BorderCell>,
    pub edges: Vec<Edge>,
    /// Lowest and highest span top (local m) along each edge.
    pub edge_y: Vec<[f32; 2]>,
    /// Clearance radius (cells).
    pub radius: f32,
    /// Square tiles of `TILE` cells, row by row: the edges within the radius of each
    /// and the floors of the walkable spans in it, so a path check on a plane floor reads
    /// a few tiles instead of every cell it crosses. (After updates, `edges` also holds
    /// the replaced edges of recomputed tiles, which nothing refers to.)
    pub tiles_x: u32,
    pub tile_edges: Vec<Vec<u32>>,
    pub tile_levels: Vec<[Level; LEVELS]>,
}

/// One floor of a border tile: the span tops of the component within `LEVEL_GAP` of each
/// other in height, and whether they all lie on one plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    pub lo: f32,
    pub hi: f32,
    /// The plane through the first span top (cell-centre coordinates in cells, height in
    /// local m), with its slope (m per cell) along x and z.
    x0: f32,
    z0: f32,
    h0: f32,
    gx: f32,
    gz: f32,
    pub planar: bool,
}

/// Floors a border tile tells apart; span tops closer than `LEVEL_GAP` (m) in height count
/// as one floor.
pub const LEVELS: usize = 4;
const LEVEL_GAP: f32 = 0.5;
const NO_LEVEL: Level = Level {
    lo: f32::INFINITY,
    hi: f32::NEG_INFINITY,
    x0: 0.0,
    z0: 0.0,
    h0: 0.0,
    gx: 0.0,
    gz: 0.0,
    planar: false,
};

impl Level {
    /// Height of the level's plane at (x, z) in cells.
    pub fn height_at(&self, x: f32, z: f32) -> f32 {
        self.h0 + self.gx * (x - self.x0) + self.gz * (z - self.z0)
    }
}

/// Adds the top of span `s` to a tile's floors.
fn add_level(levels: &mut [Level; LEVELS], vox: &Voxels, s: usize, (x, z): (u32, u32)) {
    let span = &vox.spans[s];
    let h = span.height;
    let (x, z) = (x as f32 + 0.5, z as f32 + 0.5);
    let near = |l: &Level| h >= l.lo - LEVEL_GAP && h <= l.hi + LEVEL_GAP;
    if let Some(l) = levels.iter_mut().find(|l| near(l)) {
        l.lo = l.lo.min(h);
        l.hi = l.hi.max(h);
        l.planar &= (l.height_at(x, z) - h).abs() <= 1e-3;
    } else if let Some(l) = levels.iter_mut().find(|l| **l == NO_LEVEL) {
        let n = vox.normal(s);
        let slope = |c: f32| if n.y > 1e-3 { -c / n.y * vox.cell } else { 0.0 };
        *l = Level {
            lo: h,
            hi: h,
            x0: x,
            z0: z,
            h0: h,
            gx: slope(n.x),
            gz: slope(n.z),
            planar: n.y > 1e-3,
        };
    } else {
        // Too many floors in one tile: none of them counts as a plane.
        for l in levels.iter_mut() {
            l.lo = f32::NEG_INFINITY;
            l.hi = f32::INFINITY;
            l.planar = false;
        }
    }
}

impl BorderField {
    /// Whether tile `t` has a plane floor that the straight stretch from `from` to `to`
    /// ((x, z) in cells, height in local m) follows within `slack` (m).
    pub fn plane_at(&self, t: usize, from: (Vec2, f32), to: (Vec2, f32), slack: f32) -> bool {
        self.tile_levels[t].iter().any(|l| {
            l.planar
                && [from, to].iter().all(|&(p, y)| {
                    y >= l.lo - slack
                        && y <= l.hi + slack
                        && (l.height_at(p.x, p.y) - y).abs() <= slack
                })
        })
    }
}

/// Side of a border tile (cells).
pub const TILE: u32 = 8;

/// One span as a path check near the border sees it: its nearest border edge in `edges`
/// (`NO_EDGE` for spans off the component or farther from any border than the clearance
/// radius plus two cells), and in the top bit whether it is on the surface.
#[derive(Debug, Clone, Copy)]
pub struct BorderCell(u32);

const REACHED_BIT: u32 = 1 << 31;
const NO_EDGE: u32 = REACHED_BIT - 1;

impl BorderCell {
    pub fn reached(&self) -> bool {
        self.0 & REACHED_BIT != 0
    }

    /// Index of its nearest border edge, if it is near one.
    pub fn edge(&self) -> Option<u32> {
        let e = self.0 & NO_EDGE;
        (e != NO_EDGE).then_some(e)
    }

    /// On the surface, or on its component near the border.
    pub fn near_surface(&self) -> bool {
        self.0 != NO_EDGE
    }
}

impl BorderField {
    /// The nearest border edge of span `s`, if it is near one.
    pub fn edge(&self, s: usize) -> Option<&Edge> {
        let e = self.cells.get(s)?.edge()?;
        Some(&self.edges[e as usize])
    }
}

impl DrivingSurface {
    /// Neighbour of span `s` on the surface in direction `d` (-x, +z, +x, -z): a mutual link
    /// between two reached spans, `NONE` where there is none. Read from the walkable links
    /// and the reached flags rather than kept as a table of its own (16 bytes a span).
    #[inline]
    pub fn link(&self, vox: &Voxels, s: u32, d: usize) -> u32 {
        if !self.reached[s as usize] {
            return NONE;
        }
        let j = self.tiling.walk.get(vox, s as usize, d);
        if j != NONE && self.reached[j as usize] {
            j
        } else {
            NONE
        }
    }

    /// Area where the vehicle's centre may be (m²).
    pub fn area_m2(&self, vox: &Voxels) -> f64 {
        self.cells as f64 * (vox.cell as f64 * vox.cell as f64)
    }
}

/// Why a seed point cannot start a driving surface.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeedError {
    #[error("the point lies outside the scene")]
    OutsideGrid,
    #[error("no floor within 0.5 m horizontally and from 1.0 m below to 0.5 m above the point")]
    NoFloor,
    /// There is a floor, but this vehicle does not fit there.
    #[error(
        "there is a floor here, but the vehicle does not fit (too steep, too little \
         headroom, or closer than its clearance radius to an obstacle or a drop)"
    )]
    NoFit,
}

/// Per-class quantities the rules need, in local units.
struct Rules {
    min_normal_y: f32,
    height: f32,
    climb: f32,
    radius_cells: f32,
}

impl Rules {
    fn new(class: &VehicleClass, vox: &Voxels) -> Rules {
        let slope = class.max_slope_deg.clamp(0.0, 89.0).to_radians();
        Rules {
            min_normal_y: class.max_slope_deg.to_radians().cos().max(0.02) - 1e-4,
            height: class.height,
            climb: class.max_step.max(vox.cell * slope.tan()) + 1e-3,
            radius_cells: class.radius() / vox.cell,
        }
    }
}

/// A border segment in cell units (cell (x, z) spans x..x+1, z..z+1): its midpoint,
/// direction and half length. A cell edge, or the face of a solid that stands in only part
/// of the neighbouring cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    x: f32,
    z: f32,
    along_x: bool,
    half: f32,
}

impl Edge {
    /// The edge's line (its coordinate across) and its ends along it.
    fn on_line(&self) -> (f32, f32, f32) {
        if self.along_x {
            (self.z, self.x - self.half, self.x + self.half)
        } else {
            (self.x, self.z - self.half, self.z + self.half)
        }
    }

    /// Grows this edge by `e` when `e` continues it on the same line; false otherwise.
    fn extend(&mut self, e: &Edge) -> bool {
        const EPS: f32 = 1e-4;
        if e.along_x != self.along_x {
            return false;
        }
        let ((line, lo, hi), (e_line, e_lo, e_hi)) = (self.on_line(), e.on_line());
        if (line - e_line).abs() > EPS || e_lo > hi + EPS || e_hi < lo - EPS {
            return false;
        }
        let (lo, hi) = (lo.min(e_lo), hi.max(e_hi));
        self.half = (hi - lo) * 0.5;
        if self.along_x {
            self.x = (lo + hi) * 0.5;
        } else {
            self.z = (lo + hi) * 0.5;
        }
        true
    }

    /// End points (cell units, x and z).
    pub fn ends(&self) -> (Vec2, Vec2) {
        let c = Vec2::new(self.x, self.z);
        let h = if self.along_x {
            Vec2::new(self.half, 0.0)
        } else {
            Vec2::new(0.0, self.half)
        };
        (c - h, c + h)
    }

    /// The point of the edge nearest `p` (cell units).
    pub fn nearest(&self, p: Vec2) -> Vec2 {
        let (a, b) = self.ends();
        closest_on_segment(p, a, b)
    }

    /// Squared distance (cells²) from segment p-q to the edge.
    pub fn segment_dist2(&self, p: Vec2, q: Vec2) -> f32 {
        // In the edge's frame: u along it (|u| <= half on it), v across.
        let (pu, pv, qu, qv) = if self.along_x {
            (p.x - self.x, p.y - self.z, q.x - self.x, q.y - self.z)
        } else {
            (p.y - self.z, p.x - self.x, q.y - self.z, q.x - self.x)
        };
        let h = self.half;
        if pv * qv <= 0.0 {
            // The segment meets the edge's line.
            let u = if pv == qv {
                // Both on the line: the gap between the two intervals.
                let (lo, hi) = (pu.min(qu), pu.max(qu));
                let gap = (lo - h).max(-h - hi).max(0.0);
                return gap * gap;
            } else {
                pu + (qu - pu) * (pv / (pv - qv))
            };
            if u.abs() <= h {
                return 0.0;
            }
        }
        let end = |u: f32, v: f32| {
            let du = (u.abs() - h).max(0.0);
            du * du + v * v
        };
        let (du, dv) = (qu - pu, qv - pv);
        let l2 = du * du + dv * dv;
        let to_segment = |eu: f32| {
            let t = if l2 > 0.0 {
                (((eu - pu) * du - pv * dv) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (cu, cv) = (pu + du * t - eu, pv + dv * t);
            cu * cu + cv * cv
        };
        end(pu, pv)
            .min(end(qu, qv))
            .min(to_segment(-h))
            .min(to_segment(h))
    }

    fn dist2(&self, px: f32, pz: f32) -> f32 {
        let (u, v) = if self.along_x {
            (px - self.x, pz - self.z)
        } else {
            (pz - self.z, px - self.x)
        };
        let u = (u.abs() - self.half).max(0.0);
        u * u + v * v
    }

    /// The border of span `i`'s cell towards `d`, where it has no link: the near face of
    /// what stands in the neighbouring cell within the vehicle's height when that is known
    /// (every such solid stands on a floor covering the cell), else the cell edge.
    fn border(vox: &Voxels, r: &Rules, i: usize, (x, z): (u32, u32), d: usize) -> Edge {
        let (px, pz) = (x as f32 + 0.5, z as f32 + 0.5);
        let cell_edge = Edge {
            x: px + 0.5 * DX[d] as f32,
            z: pz + 0.5 * DZ[d] as f32,
            along_x: DX[d] == 0,
            half: 0.5,
        };
        let (nx, nz) = (x as i32 + DX[d], z as i32 + DZ[d]);
        if nx < 0 || nz < 0 || nx >= vox.nx as i32 || nz >= vox.nz as i32 {
            return cell_edge;
        }
        let s = &vox.spans[i];
        let (lo, hi) = (s.height + r.climb, s.height + r.height);
        let mut ext: Option<[f32; 4]> = None;
        for j in vox.column_spans(vox.column_index(nx as u32, nz as u32)) {
            let t = &vox.spans[j];
            if t.height <= lo || t.bottom as f32 * vox.cell_height >= hi {
                continue;
            }
            if t.extent == crate::voxel::FULL_EXTENT {
                return cell_edge;
            }
            let e = t.extent.map(|v| v as f32 / 255.0);
            ext = Some(match ext {
                None => e,
                Some(a) => [
                    a[0].min(e[0]),
                    a[1].max(e[1]),
                    a[2].min(e[2]),
                    a[3].max(e[3]),
                ],
            });
        }
        let Some([x0, x1, z0, z1]) = ext else {
            return cell_edge;
        };
        let (ox, oz) = (nx as f32, nz as f32);
        match d {
            // -x: the solid's +x face; +x: its -x face (and likewise in z).
            0 => Edge {
                x: ox + x1,
                z: oz + (z0 + z1) * 0.5,
                along_x: false,
                half: (z1 - z0) * 0.5,
            },
            2 => Edge {
                x: ox + x0,
                z: oz + (z0 + z1) * 0.5,
                along_x: false,
                half: (z1 - z0) * 0.5,
            },
            1 => Edge {
                x: ox + (x0 + x1) * 0.5,
                z: oz + z0,
                along_x: true,
                half: (x1 - x0) * 0.5,
            },
            _ => Edge {
                x: ox + (x0 + x1) * 0.5,
                z: oz + z1,
                along_x: true,
                half: (x1 - x0) * 0.5,
            },
        }
    }
}

fn closest_on_segment(p: Vec2, a: Vec2, b: Vec2) -> Vec2 {
    let d = b - a;
    let l2 = d.length_squared();
    if l2 <= 0.0 {
        return a;
    }
    a + d * ((p - a).dot(d) / l2).clamp(0.0, 1.0)
}

/// Whether the class can stand on span `i`: it faces up within the slope limit and leaves
/// headroom for the vehicle's height, outside the class's forbidden zones. One byte a span:
/// the link search reads the heights from the voxels.
fn foothold(vox: &Voxels, r: &Rules, class: &VehicleClass, i: usize) -> bool {
    let s = &vox.spans[i];
    // A cell in a forbidden zone is no floor for it: its edge keeps the clearance radius
    // as a drop does, so no part of the vehicle enters.
    let no_go = || {
        !class.no_go.is_empty() && {
            let p = vox.to_world(vox.span_point(i));
            class.no_go.iter().any(|z| z.contains(p))
        }
    };
    vox.normal(i).y >= r.min_normal_y && vox.ceiling(i) - s.height >= r.height && !no_go()
}

fn footholds(vox: &Voxels, r: &Rules, class: &VehicleClass) -> Vec<bool> {
    (0..vox.spans.len())
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| foothold(vox, r, class, i))
        .collect()
}

/// The walkable span next to `i` in direction `d` it can step to, if any: the one with the
/// smallest height change within the climb limit and enough opening between the two.
fn raw_link(vox: &Voxels, stand: &[bool], r: &Rules, i: usize, d: usize) -> u32 {
    raw_links(vox, stand, r, i, [d])[0]
}

/// [`raw_link`] in each direction of `dirs`, reading span `i`'s cell, height and opening
/// once.
fn raw_links<const N: usize>(
    vox: &Voxels,
    stand: &[bool],
    r: &Rules,
    i: usize,
    dirs: [usize; N],
) -> [u32; N] {
    if !stand[i] {
        return [NONE; N];
    }
    let (h, ceiling) = (vox.spans[i].height, vox.ceiling(i));
    let (x, z) = vox.span_cell(i);
    // A plain loop: `[T; N]::map` with this closure compiled to an iterator over the array
    // that cost more than the search itself.
    let mut out = [NONE; N];
    for (o, &d) in out.iter_mut().zip(&dirs) {
        *o = raw_link_towards(vox, stand, r, (h, ceiling), (x, z), d);
    }
    out
}

/// The search of [`raw_links`] in direction `d` from a span of cell (x, z) at height `h`
/// with ceiling `ceiling`.
#[inline(always)]
fn raw_link_towards(
    vox: &Voxels,
    stand: &[bool],
    r: &Rules,
    (h, ceiling): (f32, f32),
    (x, z): (u32, u32),
    d: usize,
) -> u32 {
    let nx = x as i32 + DX[d];
    let nz = z as i32 + DZ[d];
    if nx < 0 || nz < 0 || nx >= vox.nx as i32 || nz >= vox.nz as i32 {
        return NONE;
    }
    let c = vox.column_index(nx as u32, nz as u32);
    let mut best = NONE;
    let mut best_dh = f32::INFINITY;
    let spans = vox.column_spans(c);
    let end = spans.end;
    for j in spans {
        let th = vox.spans[j].height;
        let dh = (th - h).abs();
        if dh > r.climb || dh >= best_dh || !stand[j] {
            continue;
        }
        // The opening only for the few spans within the climb.
        let tc = vox.ceiling_in(j, end);
        if ceiling.min(tc) - h.max(th) >= r.height {
            best = j as u32;
            best_dh = dh;
        }
    }
    best
}

/// Finds the span a 3D point (local) stands on: the nearest one whose top is within 0.5 m
/// horizontally and from 1.0 m below to 0.5 m above the point, among those `accept` allows.
pub fn snap_point(vox: &Voxels, p: Vec3, accept: impl Fn(usize) -> bool) -> Result<u32, SeedError> {
    const HORIZ: f32 = 0.5;
    let Some(_) = vox.cell_of(p.x.clamp(0.0, f32::MAX), p.z.clamp(0.0, f32::MAX)) else {
        return Err(SeedError::OutsideGrid);
    };
    let extent_x = vox.nx as f32 * vox.cell;
    let extent_z = vox.nz as f32 * vox.cell;
    if p.x < -HORIZ || p.z < -HORIZ || p.x > extent_x + HORIZ || p.z > extent_z + HORIZ {
        return Err(SeedError::OutsideGrid);
    }
    let r = (HORIZ / vox.cell).ceil() as i32;
    let (cx, cz) = (
        (p.x / vox.cell).floor() as i32,
        (p.z / vox.cell).floor() as i32,
    );
    let mut best = None;
    let mut best_d = f32::INFINITY;
    let mut any_floor = false;
    // Ring by ring outwards, until no cell of the next ring can be nearer; among equally
    // near spans the lowest index wins, as in a plain raster scan.
    for k in 0..=r {
        let nearest_in_ring = (k as f32 - 0.5).max(0.0) * vox.cell;
        if best.is_some() && nearest_in_ring * nearest_in_ring > best_d {
            break;
        }
        for z in (cz - k)..=(cz + k) {
            let edge_row = z == cz - k || z == cz + k;
            // The ring's top and bottom rows whole, its other rows at both ends only.
            let step = if edge_row { 1 } else { 2 * k as usize };
            for x in ((cx - k)..=(cx + k)).step_by(step) {
                if x < 0 || z < 0 || x >= vox.nx as i32 || z >= vox.nz as i32 {
                    continue;
                }
                let (ccx, ccz) = vox.cell_center(x as u32, z as u32);
                let dxz = ((ccx - p.x).powi(2) + (ccz - p.z).powi(2)).sqrt();
                if dxz > HORIZ + vox.cell * 0.71 {
                    continue;
                }
                for s in vox.column_spans(vox.column_index(x as u32, z as u32)) {
                    let h = vox.spans[s].height;
                    if h < p.y - 1.0 || h > p.y + 0.5 {
                        continue;
                    }
                    if vox.normal(s).y > 0.0 {
                        any_floor = true;
                    }
                    if !accept(s) {
                        continue;
                    }
                    let d = dxz * dxz + (h - p.y).powi(2) * 0.25;
                    if d < best_d || (d == best_d && best.is_some_and(|b| (s as u32) < b)) {
                        best_d = d;
                        best = Some(s as u32);
                    }
                }
            }
        }
    }
    match best {
        Some(s) => Ok(s),
        None if any_floor => Err(SeedError::NoFit),
        None => Err(SeedError::NoFloor),
    }
}

/// The driving surface of `class` grown from the world point `seed`.
///
/// Only the tiles the flood from the seed reaches are computed, so a class confined to a
/// small part of the scene (a packet on its belts) costs little.
pub fn driving_surface(
    vox: &Voxels,
    class: &VehicleClass,
    seed: DVec3,
) -> Result<DrivingSurface, SeedError> {
    DrivingSurface::grow(vox, class, seed)
}

/// What to tell a planner about a refused point: where the vehicle would fit instead.
pub fn nearest_note(point: DVec3, nearest: Option<DVec3>) -> String {
    match nearest {
        Some(n) => format!(
            "; the nearest place it fits is {:.2},{:.2},{:.2} ({:.1} m away)",
            n.x,
            n.y,
            n.z,
            n.distance(point)
        ),
        None => format!("; it fits nowhere within {NEAREST_REACH} m"),
    }
}

/// How far from a refused home or seed [`nearest_drivable`] looks (m, horizontally).
pub const NEAREST_REACH: f32 = 25.0;

/// The nearest place (world) where `class` fits and could start its driving surface, within
/// [`NEAREST_REACH`] of `seed` horizontally: what a planner should move a home to when it is
/// refused. It computes the clearance of every tile in reach: it runs on the error path only.
pub fn nearest_drivable(vox: &Voxels, class: &VehicleClass, seed: DVec3) -> Option<DVec3> {
    let p = vox.to_local(seed);
    if !p.is_finite() {
        return None;
    }
    let reach = (NEAREST_REACH / vox.cell).ceil() as i64;
    let (cx, cz) = (
        (p.x / vox.cell).floor() as i64,
        (p.z / vox.cell).floor() as i64,
    );
    let (x0, x1) = ((cx - reach).max(0), (cx + reach).min(vox.nx as i64 - 1));
    let (z0, z1) = ((cz - reach).max(0), (cz + reach).min(vox.nz as i64 - 1));
    let box_ = [x0 as u32, x1 as u32 + 1, z0 as u32, z1 as u32 + 1];
    let mut best: Option<(f32, u32)> = None;
    for i in DrivingSurface::usable_in(vox, class, box_) {
        let di = vox.span_point(i as usize).distance_squared(p);
        if best.is_none_or(|(b, j)| (di, i) < (b, j)) {
            best = Some((di, i));
        }
    }
    best.map(|(_, i)| vox.to_world(vox.span_point(i as usize)))
}

/// Distinct floor heights (world y) the surface reaches: heights of flat ground that
/// holds at least 2 m² or 1% of the surface, clustered within 0.5 m.
pub fn levels(vox: &Voxels, surf: &DrivingSurface) -> Vec<f64> {
    let mut flat: Vec<f32> = (0..vox.spans.len())
        .filter(|&i| surf.reached[i] && vox.normal(i).y > 0.9998)
        .map(|i| vox.spans[i].height)
        .collect();
    flat.sort_by(f32::total_cmp);
    let cell_area = vox.cell * vox.cell;
    let min_area = (surf.cells as f32 * cell_area * 0.01).max(2.0);
    let mut out = Vec::new();
    let mut i = 0;
    while i < flat.len() {
        let start = flat[i];
        let mut j = i;
        while j < flat.len() && flat[j] - start <= 0.5 {
            j += 1;
        }
        // The dominant height of the cluster: its most common value.
        let count = j - i;
        if count as f32 * cell_area >= min_area {
            let mut best = flat[i];
            let mut best_run = 0;
            let mut k = i;
            while k < j {
                let mut m = k;
                while m < j && flat[m] - flat[k] <= 0.01 {
                    m += 1;
                }
                if m - k > best_run {
                    best_run = m - k;
                    best = flat[k];
                }
                k = m;
            }
            out.push(vox.to_world(Vec3::new(0.0, best, 0.0)).y);
        }
        i = j;
    }
    out.sort_by(f64::total_cmp);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Segment-to-edge distance against dense sampling of both, over random pairs that
    /// cross, touch, run along and miss the edge.
    #[test]
    fn segment_to_edge_distance_matches_sampling() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 10_000) as f32 / 10_000.0
        };
        for k in 0..2000 {
            let e = Edge {
                x: rnd() * 4.0,
                z: rnd() * 4.0,
                along_x: k % 2 == 0,
                half: rnd() * 0.5,
            };
            let (a, b) = e.ends();
            let mut p = Vec2::new(rnd() * 4.0, rnd() * 4.0);
            let q = if k % 7 == 0 {
                // Along the edge's own line.
                p = a + (b - a) * (rnd() * 3.0 - 1.0);
                a + (b - a) * (rnd() * 3.0 - 1.0) + Vec2::splat(1e-7)
            } else {
                Vec2::new(rnd() * 4.0, rnd() * 4.0)
            };
            let mut best = f32::INFINITY;
            for i in 0..=200 {
                let s = p.lerp(q, i as f32 / 200.0);
                best = best.min(s.distance_squared(closest_on_segment(s, a, b)));
                let t = a.lerp(b, i as f32 / 200.0);
                best = best.min(t.distance_squared(closest_on_segment(t, p, q)));
            }
            let got = e.segment_dist2(p, q);
            assert!(got <= best + 1e-5, "{k}: {got} > sampled {best}");
            assert!(
                got.sqrt() >= best.sqrt() - 0.03,
                "{k}: {got} well below sampled {best}"
            );
        }
    }

    /// The surface grown tile by tile against brute force: no reached centre is nearer
    /// than the clearance radius to any border face of its floor (every missing link of a
    /// span linked to it, checked edge by edge), and every walkable centre farther than the
    /// radius plus a cell from all of them, linked to the seed through such centres, is
    /// reached.
    #[test]
    fn tiled_clearance_matches_brute_force() {
        use crate::scene::Role;
        use crate::scene::builder::SceneBuilder;
        use crate::vehicle::Preset;
        use crate::voxel::{Resolution, VoxelParams, voxelize};
        let d = DVec3::new;
        let mut b = SceneBuilder::new();
        b.cuboid("floor", Role::Floor, d(0.0, -0.2, 0.0), d(12.0, 0.0, 8.0))
            .cuboid("deck", Role::Floor, d(8.0, 0.0, 0.0), d(12.0, 1.0, 4.0))
            .ramp("ramp", (4.0, 8.0), (0.5, 2.5), (0.0, 1.0), 0.0, true)
            .cuboid("box", Role::Machine, d(2.0, 0.0, 5.0), d(3.0, 1.0, 6.0))
            .cuboid("beam", Role::Static, d(0.0, 1.6, 3.0), d(12.0, 1.9, 3.3))
            .stairs("stairs", (1.0, 2.0), 6.0, 0.3, 0.2, 4, 0.0);
        let scene = b.build();
        let (_, hi) = scene.local_bounds();
        let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
        let vox = voxelize(&scene, &params, false);
        for class in [Preset::Forklift.class(), Preset::Worker.class()] {
            let surf = driving_surface(&vox, &class, d(1.0, 0.0, 1.0)).unwrap();
            let rules = Rules::new(&class, &vox);
            let walk = &surf.tiling.walk;
            // Every border face, with the component (over walkable links) of its span.
            let n = vox.spans.len();
            let mut comp = vec![u32::MAX; n];
            let mut faces: Vec<(u32, Edge)> = Vec::new();
            for s in 0..n {
                if !surf.tiling.stand[s] || comp[s] != u32::MAX {
                    continue;
                }
                let mut stack = vec![s];
                comp[s] = s as u32;
                while let Some(i) = stack.pop() {
                    for (dir, j) in walk.all(&vox, i).into_iter().enumerate() {
                        if j == NONE {
                            faces.push((
                                s as u32,
                                Edge::border(&vox, &rules, i, vox.span_cell(i), dir),
                            ));
                        } else if comp[j as usize] == u32::MAX {
                            comp[j as usize] = s as u32;
                            stack.push(j as usize);
                        }
                    }
                }
            }
            let r = rules.radius_cells;
            let dist = |s: usize| {
                let (x, z) = vox.span_cell(s);
                let (px, pz) = (x as f32 + 0.5, z as f32 + 0.5);
                faces
                    .iter()
                    .filter(|(c, _)| *c == comp[s])
                    .map(|(_, e)| e.dist2(px, pz).sqrt())
                    .fold(f32::INFINITY, f32::min)
            };
            let wide: Vec<bool> = (0..n)
                .map(|s| {
                    if surf.reached[s] {
                        assert!(dist(s) >= r * (1.0 - 1e-3), "{}: span {s}", class.name);
                    }
                    surf.tiling.stand[s] && dist(s) >= r + 1.0
                })
                .collect();
            let mut stack = vec![surf.seed as usize];
            let mut seen = vec![false; n];
            seen[surf.seed as usize] = true;
            let mut count = 0;
            while let Some(i) = stack.pop() {
                assert!(
                    surf.reached[i] || !wide[i],
                    "{}: span {i} missed",
                    class.name
                );
                count += 1;
                for j in walk.all(&vox, i) {
                    if j != NONE
                        && !seen[j as usize]
                        && (wide[j as usize] || surf.reached[j as usize])
                    {
                        seen[j as usize] = true;
                        stack.push(j as usize);
                    }
                }
            }
            assert!(
                count >= surf.cells,
                "{}: {count} of {}",
                class.name,
                surf.cells
            );
            assert!(count > 300, "{}: {count}", class.name);
        }
    }
}
