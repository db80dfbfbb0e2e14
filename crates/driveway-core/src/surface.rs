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

use crate::vehicle::VehicleClass;
use crate::voxel::Voxels;
use crate::zone::{LaneMap, LaneRule};
use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;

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
    /// Per span, its neighbours on the surface (-x, +z, +x, -z), `NONE` where there is none.
    pub links: Vec<[u32; 4]>,
    /// Number of reached cells.
    pub cells: usize,
    /// The nearest border of each span within two cells of the clearance radius.
    pub border: BorderField,
    /// One-way and speed rules of the cells inside the class's lanes.
    pub lanes: LaneMap,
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
    /// (`tile_edges[tile_start[t]..tile_start[t + 1]]`) and the floors of the component in
    /// it, so a path check on a plane floor reads a few tiles instead of every cell it
    /// crosses.
    pub tiles_x: u32,
    pub tile_start: Vec<u32>,
    pub tile_edges: Vec<u32>,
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
fn add_level(levels: &mut [Level; LEVELS], vox: &Voxels, s: usize) {
    let span = &vox.spans[s];
    let h = span.height;
    let (x, z) = vox.span_cell(s);
    let (x, z) = (x as f32 + 0.5, z as f32 + 0.5);
    let near = |l: &Level| h >= l.lo - LEVEL_GAP && h <= l.hi + LEVEL_GAP;
    if let Some(l) = levels.iter_mut().find(|l| near(l)) {
        l.lo = l.lo.min(h);
        l.hi = l.hi.max(h);
        l.planar &= (l.height_at(x, z) - h).abs() <= 1e-3;
    } else if let Some(l) = levels.iter_mut().find(|l| **l == NO_LEVEL) {
        let n = span.normal;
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
    /// Fills the tiles from the edges and the spans of the components.
    fn build_tiles(&mut self, vox: &Voxels, in_comp: &[bool]) {
        let tx = vox.nx.div_ceil(TILE);
        let tz = vox.nz.div_ceil(TILE);
        let nt = (tx * tz) as usize;
        self.tiles_x = tx;
        // The floors of each tile, a row of tiles per task.
        let tile_levels: Vec<[Level; LEVELS]> = (0..tz)
            .into_par_iter()
            .flat_map_iter(|row| {
                let mut levels = vec![[NO_LEVEL; LEVELS]; tx as usize];
                for z in row * TILE..((row + 1) * TILE).min(vox.nz) {
                    for x in 0..vox.nx {
                        let l = &mut levels[(x / TILE) as usize];
                        for s in vox.column_spans(vox.column_index(x, z)) {
                            if in_comp[s] {
                                add_level(l, vox, s);
                            }
                        }
                    }
                }
                levels
            })
            .collect();
        self.tile_levels = tile_levels;
        let reach = self.radius + 1.0;
        let range = |e: &Edge| {
            let (a, b) = e.ends();
            let lo = (a.min(b) - Vec2::splat(reach)).max(Vec2::ZERO) / TILE as f32;
            let hi = (a.max(b) + Vec2::splat(reach)) / TILE as f32;
            let (x0, z0) = (lo.x as u32, lo.y as u32);
            let (x1, z1) = ((hi.x as u32).min(tx - 1), (hi.y as u32).min(tz - 1));
            (x0..=x1).flat_map(move |x| (z0..=z1).map(move |z| (z * tx + x) as usize))
        };
        let mut count = vec![0u32; nt + 1];
        for e in &self.edges {
            for t in range(e) {
                count[t + 1] += 1;
            }
        }
        for t in 0..nt {
            count[t + 1] += count[t];
        }
        let mut fill = count.clone();
        let mut tile_edges = vec![0u32; count[nt] as usize];
        for (k, e) in self.edges.iter().enumerate() {
            for t in range(e) {
                tile_edges[fill[t] as usize] = k as u32;
                fill[t] += 1;
            }
        }
        self.tile_start = count;
        self.tile_edges = tile_edges;
    }

    /// The nearest border edge of span `s`, if it is near one.
    pub fn edge(&self, s: usize) -> Option<&Edge> {
        let e = self.cells.get(s)?.edge()?;
        Some(&self.edges[e as usize])
    }
}

impl DrivingSurface {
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
#[derive(Debug, Clone, Copy)]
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
    fn border(vox: &Voxels, r: &Rules, i: usize, d: usize) -> Edge {
        let (x, z) = vox.span_cell(i);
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

/// Height and ceiling of each span the class can stand on (faces up within the slope limit,
/// headroom for its height); NaN for the others, so a test on height differences alone
/// passes them over. Eight bytes a span: the link search reads little else.
fn footholds(vox: &Voxels, r: &Rules, class: &VehicleClass) -> Vec<[f32; 2]> {
    vox.spans
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            // A cell in a forbidden zone is no floor for it: its edge keeps the clearance
            // radius as a drop does, so no part of the vehicle enters.
            let no_go = || {
                !class.no_go.is_empty() && {
                    let p = vox.to_world(vox.span_point(i));
                    class.no_go.iter().any(|z| z.contains(p))
                }
            };
            if s.normal.y >= r.min_normal_y && s.ceiling - s.height >= r.height && !no_go() {
                [s.height, s.ceiling]
            } else {
                [f32::NAN; 2]
            }
        })
        .collect()
}

fn stands(feet: &[[f32; 2]], s: usize) -> bool {
    !feet[s][0].is_nan()
}

/// The walkable span next to `i` in direction `d` it can step to, if any: the one with the
/// smallest height change within the climb limit and enough opening between the two.
fn raw_link(vox: &Voxels, feet: &[[f32; 2]], r: &Rules, i: usize, d: usize) -> u32 {
    let [h, ceiling] = feet[i];
    let (x, z) = vox.span_cell(i);
    let nx = x as i32 + DX[d];
    let nz = z as i32 + DZ[d];
    if nx < 0 || nz < 0 || nx >= vox.nx as i32 || nz >= vox.nz as i32 {
        return NONE;
    }
    let c = vox.column_index(nx as u32, nz as u32);
    let mut best = NONE;
    let mut best_dh = f32::INFINITY;
    for j in vox.column_spans(c) {
        let [th, tc] = feet[j];
        // NaN, so false, for spans the class cannot stand on.
        let dh = (th - h).abs();
        if dh <= r.climb && dh < best_dh && ceiling.min(tc) - h.max(th) >= r.height {
            best = j as u32;
            best_dh = dh;
        }
    }
    best
}

/// Marks a span whose links are not computed yet.
const UNSET: u32 = NONE - 1;

/// Links between walkable spans, made mutual (A links B iff B links A, as the flood and the
/// rectangles need). Computed one by one for the spans a flood reaches while the flood is
/// small (a class confined to its belts never pays for the rest of the grid), for the whole
/// grid at once when it grows large.
struct LazyLinks<'a> {
    vox: &'a Voxels,
    feet: &'a [[f32; 2]],
    rules: &'a Rules,
    /// Raw links until a span is visited, its mutual links after; `UNSET` before either.
    links: Vec<[u32; 4]>,
    /// Visits left before the flood counts as large: then every raw link is computed at
    /// once, in raster order on all cores, which costs far less per span than one by one.
    until_eager: usize,
}

impl<'a> LazyLinks<'a> {
    fn new(vox: &'a Voxels, feet: &'a [[f32; 2]], rules: &'a Rules) -> LazyLinks<'a> {
        let n = vox.spans.len();
        LazyLinks {
            vox,
            feet,
            rules,
            links: vec![[UNSET; 4]; n],
            until_eager: (n / 64).max(4096),
        }
    }

    /// Whether every link is computed and mutual.
    fn filled(&self) -> bool {
        self.until_eager == 0
    }

    fn compute(&self, i: usize) -> [u32; 4] {
        if stands(self.feet, i) {
            [0, 1, 2, 3].map(|d| raw_link(self.vox, self.feet, self.rules, i, d))
        } else {
            [NONE; 4]
        }
    }

    /// Computes every raw link, then keeps only the mutual ones everywhere. Filtering a mix
    /// of raw and already mutual links gives the mutual links: a link stays iff its
    /// partner's raw link points back, and visiting never drops such a link.
    fn fill(&mut self) {
        let mut links = std::mem::take(&mut self.links);
        links
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(i, l)| {
                if l[0] == UNSET {
                    *l = self.compute(i);
                }
            });
        // Which links to drop, then dropped in place: no second link table.
        let drop: Vec<u8> = (0..links.len())
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let mut m = 0;
                for (d, &j) in links[i].iter().enumerate() {
                    if j != NONE && links[j as usize][(d + 2) % 4] != i as u32 {
                        m |= 1 << d;
                    }
                }
                m
            })
            .collect();
        links
            .par_iter_mut()
            .with_min_len(4096)
            .zip(&drop)
            .filter(|(_, m)| **m != 0)
            .for_each(|(l, m)| {
                for (d, j) in l.iter_mut().enumerate() {
                    if m & (1 << d) != 0 {
                        *j = NONE;
                    }
                }
            });
        self.links = links;
        self.until_eager = 0;
    }

    fn raw(&mut self, i: usize) -> [u32; 4] {
        if self.links[i][0] == UNSET {
            self.links[i] = self.compute(i);
        }
        self.links[i]
    }

    /// The mutual links of `i`. Keeping them in place of the raw ones changes no later
    /// check: a mutual link is a raw link whose partner links back.
    fn visit(&mut self, i: usize) -> [u32; 4] {
        if !self.filled() {
            self.until_eager -= 1;
            if self.until_eager == 0 {
                self.fill();
            }
        }
        if self.filled() {
            return self.links[i];
        }
        let mut l = self.raw(i);
        for (d, slot) in l.iter_mut().enumerate() {
            if *slot != NONE && self.raw(*slot as usize)[(d + 2) % 4] != i as u32 {
                *slot = NONE;
            }
        }
        self.links[i] = l;
        l
    }
}

/// The walkable spans linked to `root`, sorted in raster order; their links are final.
fn component(root: u32, seen: &mut [bool], links: &mut LazyLinks) -> Vec<u32> {
    let mut comp = vec![root];
    seen[root as usize] = true;
    let mut k = 0;
    while k < comp.len() {
        let i = comp[k] as usize;
        k += 1;
        for j in links.visit(i) {
            if j != NONE && !seen[j as usize] {
                seen[j as usize] = true;
                comp.push(j);
            }
        }
    }
    comp.sort_unstable();
    comp
}

/// Squared distance (cells²) from each span's centre in `comp` (raster order) to the nearest
/// border edge, by a forward and a backward raster pass of vector propagation over the link
/// graph (8 neighbours): the nearest border edge reaches every cell within the clearance
/// radius. Entries outside `comp` stay infinite. Also returns each span's nearest edge, as
/// an index into the border edges, which are merged along straight runs of faces: a wall
/// is one edge, however many cells it borders.
fn border_distance(
    vox: &Voxels,
    rules: &Rules,
    comp: &[u32],
    links: &[[u32; 4]],
) -> (Vec<f32>, Vec<u32>, Vec<Edge>, Vec<[f32; 2]>) {
    let n = vox.spans.len();
    let mut nearest: Vec<u32> = vec![NONE; n];
    let mut d2 = vec![f32::INFINITY; n];
    let pos = |i: usize| {
        let (x, z) = vox.span_cell(i);
        (x as f32 + 0.5, z as f32 + 0.5)
    };
    let mut edges: Vec<Edge> = Vec::new();
    let mut edge_y: Vec<[f32; 2]> = Vec::new();
    // Per span, the edge of each side it has no link on.
    let mut first_side = vec![NONE; n];
    let mut side_edge: Vec<u32> = Vec::new();
    let side_of = |first_side: &[u32], i: usize, d: usize| -> usize {
        let before = links[i][..d].iter().filter(|&&l| l == NONE).count();
        first_side[i] as usize + before
    };
    for &i in comp {
        let i = i as usize;
        let (px, pz) = pos(i);
        for (d, &l) in links[i].iter().enumerate() {
            if l != NONE {
                continue;
            }
            let e = Edge::border(vox, rules, i, d);
            // The same side of the cell before this one along the edge: -z for a face
            // across x, -x for a face across z. It comes earlier in raster order.
            let prev = links[i][if d % 2 == 0 { 3 } else { 0 }];
            let mut id = NONE;
            if prev != NONE && links[prev as usize][d] == NONE {
                let pe = side_edge[side_of(&first_side, prev as usize, d)];
                if edges[pe as usize].extend(&e) {
                    id = pe;
                }
            }
            let h = vox.spans[i].height;
            if id == NONE {
                id = edges.len() as u32;
                edges.push(e);
                edge_y.push([h, h]);
            } else {
                let y = &mut edge_y[id as usize];
                *y = [y[0].min(h), y[1].max(h)];
            }
            if first_side[i] == NONE {
                first_side[i] = side_edge.len() as u32;
            }
            side_edge.push(id);
        }
        for (d, &l) in links[i].iter().enumerate() {
            if l == NONE {
                let id = side_edge[side_of(&first_side, i, d)];
                let dd = edges[id as usize].dist2(px, pz);
                if dd < d2[i] {
                    d2[i] = dd;
                    nearest[i] = id;
                }
            }
        }
    }
    drop(first_side);
    // A span that borders a wall further on may have met only its own short piece of it.
    for &i in comp {
        let i = i as usize;
        if nearest[i] != NONE {
            let (px, pz) = pos(i);
            d2[i] = edges[nearest[i] as usize].dist2(px, pz);
        }
    }
    let step = |i: usize, d: usize| -> u32 { links[i][d] };
    let relax = |i: usize, j: u32, nearest: &mut [u32], d2: &mut [f32]| {
        if j == NONE {
            return;
        }
        let e = nearest[j as usize];
        if e != NONE {
            let (px, pz) = pos(i);
            let dd = edges[e as usize].dist2(px, pz);
            if dd < d2[i] {
                d2[i] = dd;
                nearest[i] = e;
            }
        }
    };
    let diag = |i: usize, a: usize, b: usize| -> u32 {
        let j = step(i, a);
        if j != NONE {
            let k = step(j as usize, b);
            if k != NONE {
                return k;
            }
        }
        let j = step(i, b);
        if j != NONE { step(j as usize, a) } else { NONE }
    };
    for &i in comp {
        let i = i as usize;
        if d2[i] == 0.0 {
            continue;
        }
        relax(i, step(i, 0), &mut nearest, &mut d2);
        relax(i, step(i, 3), &mut nearest, &mut d2);
        relax(i, diag(i, 0, 3), &mut nearest, &mut d2);
        relax(i, diag(i, 2, 3), &mut nearest, &mut d2);
    }
    for &i in comp.iter().rev() {
        let i = i as usize;
        if d2[i] == 0.0 {
            continue;
        }
        relax(i, step(i, 2), &mut nearest, &mut d2);
        relax(i, step(i, 1), &mut nearest, &mut d2);
        relax(i, diag(i, 2, 1), &mut nearest, &mut d2);
        relax(i, diag(i, 0, 1), &mut nearest, &mut d2);
    }
    (d2, nearest, edges, edge_y)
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
                    if vox.spans[s].normal.y > 0.0 {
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
/// Only the walkable region connected to the seed is eroded, so a class confined to a small
/// part of the scene (a packet on its belts) costs little.
pub fn driving_surface(
    vox: &Voxels,
    class: &VehicleClass,
    seed: DVec3,
) -> Result<DrivingSurface, SeedError> {
    let rules = Rules::new(class, vox);
    let feet = footholds(vox, &rules, class);
    let local = vox.to_local(seed);
    let n = vox.spans.len();
    let mut seen = vec![false; n];
    let mut lazy = LazyLinks::new(vox, &feet, &rules);
    let r2 = rules.radius_cells * rules.radius_cells;
    let mut usable = vec![false; n];
    let mut border = BorderField {
        radius: rules.radius_cells.max(0.0),
        ..BorderField::default()
    };
    let near2 = (rules.radius_cells + 2.0) * (rules.radius_cells + 2.0);
    let mut edge_of: Vec<u32> = Vec::new();
    let mut start = None;
    // Grow the region of the nearest walkable span; if the vehicle fits nowhere near the seed
    // there, try the next region within reach (a floor below a mezzanine edge, say).
    for _ in 0..4 {
        let root = match snap_point(vox, local, |s| stands(&feet, s) && !seen[s]) {
            Ok(r) => r,
            Err(SeedError::NoFloor) if start.is_none() && seen.iter().any(|&b| b) => {
                return Err(SeedError::NoFit);
            }
            Err(SeedError::NoFit) | Err(SeedError::NoFloor) if seen.iter().any(|&b| b) => break,
            Err(e) => return Err(e),
        };
        let comp = component(root, &mut seen, &mut lazy);
        let links = &lazy.links;
        if rules.radius_cells <= 0.0 {
            for &i in &comp {
                usable[i as usize] = true;
            }
        } else {
            let (d2, nearest, edges, edge_y) = border_distance(vox, &rules, &comp, links);
            if edge_of.is_empty() {
                edge_of = vec![NO_EDGE; n];
            }
            let offset = border.edges.len() as u32;
            border.edges.extend(edges);
            border.edge_y.extend(edge_y);
            for &i in &comp {
                let i = i as usize;
                usable[i] = d2[i] >= r2 * (1.0 - 1e-4);
                if nearest[i] != NONE && d2[i] < near2 {
                    edge_of[i] = offset + nearest[i];
                }
            }
        }
        if let Ok(s) = snap_point(vox, local, |s| usable[s]) {
            start = Some(s);
            break;
        }
    }
    let start = start.ok_or(SeedError::NoFit)?;
    let mut links = lazy.links;
    let mut reached = vec![false; n];
    let mut stack = vec![start];
    reached[start as usize] = true;
    let mut cells = 0usize;
    while let Some(i) = stack.pop() {
        cells += 1;
        for &j in &links[i as usize] {
            if j != NONE && usable[j as usize] && !reached[j as usize] {
                reached[j as usize] = true;
                stack.push(j);
            }
        }
    }
    if !edge_of.is_empty() {
        // In place: the per-span table is the largest part of the field.
        edge_of
            .par_iter_mut()
            .zip(reached.par_iter())
            .for_each(|(e, &r)| *e |= if r { REACHED_BIT } else { 0 });
        border.cells = edge_of.into_iter().map(BorderCell).collect();
        border.build_tiles(vox, &seen);
    }
    links
        .par_iter_mut()
        .with_min_len(4096)
        .zip(&reached)
        .for_each(|(l, &r)| {
            for j in l.iter_mut() {
                if !r || (*j != NONE && !reached[*j as usize]) {
                    *j = NONE;
                }
            }
        });
    let lanes = lane_map(vox, class, &reached);
    Ok(DrivingSurface {
        class: class.clone(),
        seed: start,
        reached,
        links,
        cells,
        border,
        lanes,
    })
}

/// The lane rule of each reached span: the set of the class's lanes holding its centre.
fn lane_map(vox: &Voxels, class: &VehicleClass, reached: &[bool]) -> LaneMap {
    if class.lanes.is_empty() {
        return LaneMap::default();
    }
    let masks: Vec<u64> = reached
        .par_iter()
        .enumerate()
        .map(|(i, &r)| {
            if !r {
                return 0;
            }
            let p = vox.to_world(vox.span_point(i));
            class
                .lanes
                .iter()
                .enumerate()
                .filter(|(_, z)| z.contains(p))
                .fold(0u64, |m, (k, _)| m | 1 << k)
        })
        .collect();
    let mut ids: std::collections::HashMap<u64, u16> = std::collections::HashMap::from([(0, 0)]);
    let mut rules = vec![LaneRule::free()];
    let rule_of = masks
        .iter()
        .map(|&m| {
            *ids.entry(m).or_insert_with(|| {
                rules.push(LaneRule::of(&class.lanes, m, class.speed));
                (rules.len() - 1) as u16
            })
        })
        .collect();
    LaneMap { rule_of, rules }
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
/// refused. Walkable regions are visited by their span nearest to the seed, so the search
/// stops at the first region that cannot hold anything nearer; it runs on the error path only.
pub fn nearest_drivable(vox: &Voxels, class: &VehicleClass, seed: DVec3) -> Option<DVec3> {
    let rules = Rules::new(class, vox);
    let feet = footholds(vox, &rules, class);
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
    let mut near: Vec<(f32, u32)> = Vec::new();
    for z in z0..=z1 {
        for x in x0..=x1 {
            for s in vox.column_spans(vox.column_index(x as u32, z as u32)) {
                if stands(&feet, s) {
                    near.push((vox.span_point(s).distance_squared(p), s as u32));
                }
            }
        }
    }
    near.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut seen = vec![false; vox.spans.len()];
    let mut lazy = LazyLinks::new(vox, &feet, &rules);
    let r2 = rules.radius_cells * rules.radius_cells;
    let mut best: Option<(f32, u32)> = None;
    // Each region costs a clearance pass over the whole grid: a bounded number of them.
    let mut regions = 0;
    for &(d, root) in &near {
        if seen[root as usize] {
            continue;
        }
        if best.is_some_and(|(b, _)| d >= b) || regions == 16 {
            break;
        }
        regions += 1;
        let comp = component(root, &mut seen, &mut lazy);
        let d2 =
            (rules.radius_cells > 0.0).then(|| border_distance(vox, &rules, &comp, &lazy.links).0);
        for &i in &comp {
            let fits = d2
                .as_ref()
                .is_none_or(|d2| d2[i as usize] >= r2 * (1.0 - 1e-4));
            let di = vox.span_point(i as usize).distance_squared(p);
            if fits && best.is_none_or(|(b, j)| (di, i) < (b, j)) {
                best = Some((di, i));
            }
        }
    }
    best.map(|(_, i)| vox.to_world(vox.span_point(i as usize)))
}

/// Distinct floor heights (world y) the surface reaches: heights of flat ground that
/// holds at least 2 m² or 1% of the surface, clustered within 0.5 m.
pub fn levels(vox: &Voxels, surf: &DrivingSurface) -> Vec<f64> {
    let mut flat: Vec<f32> = (0..vox.spans.len())
        .filter(|&i| surf.reached[i] && vox.spans[i].normal.y > 0.9998)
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

    /// Links computed one span at a time as the flood reaches them and links computed for
    /// the whole grid at once, part way through the flood, give the same component and the
    /// same mutual links.
    #[test]
    fn eager_links_equal_lazy_links() {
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
            let rules = Rules::new(&class, &vox);
            let feet = footholds(&vox, &rules, &class);
            let root =
                snap_point(&vox, vox.to_local(d(1.0, 0.0, 1.0)), |s| stands(&feet, s)).unwrap();
            let run = |until_eager: usize| {
                let mut links = LazyLinks::new(&vox, &feet, &rules);
                links.until_eager = until_eager;
                let mut seen = vec![false; vox.spans.len()];
                let comp = component(root, &mut seen, &mut links);
                let l: Vec<[u32; 4]> = comp.iter().map(|&i| links.links[i as usize]).collect();
                (comp, l, links.filled())
            };
            let (lazy, eager) = (run(usize::MAX), run(50));
            assert!(!lazy.2 && eager.2);
            assert!(
                lazy.0.len() > 1000,
                "{}: {} spans",
                class.name,
                lazy.0.len()
            );
            assert_eq!(lazy.0, eager.0, "{}", class.name);
            assert_eq!(lazy.1, eager.1, "{}", class.name);
        }
    }
}
