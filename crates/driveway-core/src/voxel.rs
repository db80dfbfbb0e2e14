//! Voxelization (paper 4.1): triangles -> sparse solid spans per (x, z) column.
//!
//! Each column holds a sorted list of solid runs, as Recast's heightfield does, so memory
//! grows with the surface, not the volume. Every span top keeps the exact surface height at
//! the cell centre and the normal of the triangle that forms it: connectivity is decided on
//! those, never on voxel levels (a 6° ramp rises 1 cm per 0.1 m cell). A run of coplanar
//! triangles whose union is convex (a facet, [`crate::scene::facets`]: a tessellated face)
//! is cut into cells as one polygon rather than triangle by triangle.

use crate::error::{InputError, Result};
use crate::scene::facets::{FACET_MAX, Facets};
use crate::scene::{Scene, Triangle};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::ops::Range;

/// Grid size cap: 16 Mi columns (about 1.3 km x 1.3 km at 0.33 m) keeps the column table
/// under 64 MB; anything larger is refused before allocating.
pub const MAX_COLUMNS: u64 = 16 * 1024 * 1024;
/// Highest vertical level a span can have.
pub const MAX_LEVELS: u64 = u16::MAX as u64 - 1;
pub const MIN_CELL: f32 = 0.005;
pub const MAX_CELL: f32 = 10.0;
pub const MAX_DEPTH: u32 = 16;

/// Default work and memory budget of a voxelization (`--max-spans`): the bound
/// [`span_bound`] may reach. 50 M spans of 28 bytes, about 1.4 GB, plus the surfaces' data.
pub const DEFAULT_MAX_SPANS: u64 = 50_000_000;

/// An upper bound on the solid spans (and the rasterization work) of voxelizing `scene` at
/// `cell`: each triangle adds at most one span to each column under its footprint's box.
/// O(triangles), before anything is allocated.
pub fn span_bound(scene: &Scene, cell: f32) -> u64 {
    let inv = 1.0 / cell as f64;
    scene
        .triangles
        .par_iter()
        .map(|t| {
            let cols = |a: f32, b: f32, c: f32| {
                let lo = a.min(b).min(c) as f64 * inv;
                let hi = a.max(b).max(c) as f64 * inv;
                (hi.floor() - lo.floor()).max(0.0) as u64 + 1
            };
            cols(t[0].x, t[1].x, t[2].x).saturating_mul(cols(t[0].z, t[1].z, t[2].z))
        })
        .reduce(|| 0, u64::saturating_add)
}

/// Refuses to voxelize when [`span_bound`] exceeds `budget`, naming the scene's file, the
/// bound, the budget and the finest cell size that fits (one that is itself accepted).
pub fn check_budget(
    scene: &Scene,
    params: &VoxelParams,
    budget: u64,
    source: &std::path::Path,
) -> Result<()> {
    let bound = span_bound(scene, params.cell);
    if bound <= budget {
        return Ok(());
    }
    let mut fit = None;
    let mut c = params.cell;
    while c < MAX_CELL {
        c = (c * 1.1).min(MAX_CELL);
        // Rounded up to the millimetre, as the user would type it.
        let typed = (c * 1000.0).ceil() / 1000.0;
        if span_bound(scene, typed) <= budget {
            fit = Some(typed);
            break;
        }
    }
    let advice = match fit {
        Some(c) => format!("a cell of {c} m fits (--cell), or raise --max-spans"),
        None => format!(
            "even the coarsest cell ({MAX_CELL} m) does not fit: raise --max-spans or split the scene"
        ),
    };
    Err(InputError::file(
        source,
        None,
        format!(
            "{} triangles at cell {} m may make up to {bound} spans, more than the budget of \
             {budget} (--max-spans); {advice}",
            scene.triangles.len(),
            params.cell
        ),
    ))
}

/// How the user chose the horizontal cell size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Resolution {
    /// Cell edge in metres.
    Cell(f32),
    /// The paper's octree depth: 2^D cells across the largest extent.
    Depth(u32),
}

impl Default for Resolution {
    fn default() -> Self {
        Resolution::Cell(0.1)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelParams {
    /// Horizontal cell edge (m).
    pub cell: f32,
    /// Vertical resolution (m), finer than `cell`.
    pub cell_height: f32,
}

impl VoxelParams {
    /// Resolves and checks the resolution against the scene's extent, refusing grids that
    /// would not fit before anything is allocated.
    pub fn resolve(res: Resolution, cell_height: Option<f32>, extent: Vec3) -> Result<Self> {
        let (cell, arg) = match res {
            Resolution::Cell(c) => (c, "--cell"),
            Resolution::Depth(d) => {
                if d == 0 || d > MAX_DEPTH {
                    return Err(InputError::arg(
                        "--depth",
                        format!("must be between 1 and {MAX_DEPTH}, got {d}"),
                    ));
                }
                let largest = extent.max_element().max(1e-3);
                (largest / (1u64 << d) as f32, "--depth")
            }
        };
        if !cell.is_finite() || cell <= 0.0 {
            return Err(InputError::arg(
                arg,
                format!("cell size must be a positive number of metres, got {cell}"),
            ));
        }
        if cell < MIN_CELL {
            return Err(InputError::arg(
                arg,
                format!("cell size {cell} m is absurdly fine (minimum {MIN_CELL} m)"),
            ));
        }
        if cell > MAX_CELL {
            return Err(InputError::arg(
                arg,
                format!("cell size {cell} m is too coarse to plan with (maximum {MAX_CELL} m)"),
            ));
        }
        let ch = cell_height.unwrap_or(cell * 0.5);
        if !ch.is_finite() || ch <= 0.0 || ch > cell {
            return Err(InputError::arg(
                "--cell-height",
                format!("must be positive and at most the cell size ({cell} m), got {ch}"),
            ));
        }
        // In f64: a scene in the wrong unit (1e30 m) must not overflow the count it reports.
        let nx = (extent.x as f64 / cell as f64).ceil().max(1.0);
        let nz = (extent.z as f64 / cell as f64).ceil().max(1.0);
        if nx * nz > MAX_COLUMNS as f64 {
            let fit = ((extent.x.max(cell) as f64 * extent.z.max(cell) as f64)
                / MAX_COLUMNS as f64)
                .sqrt()
                * 1.01;
            let fit = (fit * 1000.0).ceil() / 1000.0;
            let advice = if fit <= MAX_CELL as f64 {
                format!("a cell of {fit} m or coarser fits")
            } else {
                format!(
                    "no cell up to the coarsest ({MAX_CELL} m) fits: is the scene in millimetres \
                     or another unit, or far from its other parts?"
                )
            };
            return Err(InputError::arg(
                arg,
                format!(
                    "scene extent {:.1} x {:.1} m needs {nx:.0} x {nz:.0} = {:.0} columns at cell \
                     {cell} m, more than the limit of {MAX_COLUMNS}; {advice}",
                    extent.x,
                    extent.z,
                    nx * nz,
                ),
            ));
        }
        let ny = (extent.y as f64 / ch as f64).ceil() + 2.0;
        if ny > MAX_LEVELS as f64 {
            let fit = extent.y as f64 / (MAX_LEVELS - 2) as f64;
            let fit = (fit * 10000.0).ceil() / 10000.0;
            let advice = if fit <= cell as f64 {
                format!("use a cell height of {fit} m or coarser")
            } else {
                "no cell height up to the cell size fits: is the scene in millimetres or \
                 another unit?"
                    .to_string()
            };
            return Err(InputError::arg(
                "--cell-height",
                format!(
                    "scene height {:.1} m needs {ny:.0} levels at {ch} m, more than {MAX_LEVELS}; \
                     {advice}",
                    extent.y
                ),
            ));
        }
        Ok(VoxelParams {
            cell,
            cell_height: ch,
        })
    }
}

/// A solid run in one column, in vertical levels, with its top surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub bottom: u16,
    pub top: u16,
    /// Exact height of the top surface at the cell centre (local metres).
    pub height: f32,
    /// The scene triangle forming the top surface: its normal is [`Voxels::normal`], kept
    /// once a triangle rather than once a span (a floor triangle tops thousands of spans),
    /// and exact (x and z packed to 16 bits moved the rectangles' gradients by 1e-4 and the
    /// paths' bends with them). The free space above is [`Voxels::ceiling`], read from the
    /// next span: 16 bytes a span.
    pub face: u32,
    /// Where in the cell the solid stands above its lowest level (x0, x1, z0, z1 in 1/255 of
    /// a cell), when a floor covers the whole cell below it: a box whose side cuts through
    /// the cell blocks only its part. The whole cell otherwise.
    pub extent: [u8; 4],
}

/// The extent of a span that fills its cell.
pub const FULL_EXTENT: [u8; 4] = [0, 255, 0, 255];

/// An (x0, x1, z0, z1) box within a cell in 1/255 of a cell, rounded outwards so it never
/// shrinks the solid; empty when x0 > x1.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ext([u8; 4]);

impl Ext {
    const EMPTY: Ext = Ext([255, 0, 255, 0]);

    /// The box of x0..x1, z0..z1 given in cell units.
    fn new(x0: f32, x1: f32, z0: f32, z1: f32) -> Ext {
        // Truncation floors a non-negative value (no libm call on this hot path).
        let lo = |v: f32| (v.clamp(0.0, 1.0) * 255.0) as u8;
        let hi = |v: f32| {
            let f = v.clamp(0.0, 1.0) * 255.0;
            let t = f as u8;
            if (t as f32) < f { t + 1 } else { t }
        };
        Ext([lo(x0), hi(x1), lo(z0), hi(z1)])
    }

    fn union(self, o: Ext) -> Ext {
        Ext([
            self.0[0].min(o.0[0]),
            self.0[1].max(o.0[1]),
            self.0[2].min(o.0[2]),
            self.0[3].max(o.0[3]),
        ])
    }

    fn is_empty(&self) -> bool {
        self.0[0] > self.0[1]
    }

    fn covers_cell(&self) -> bool {
        self.0 == FULL_EXTENT
    }
}

/// Sparse voxels: spans of all columns in row-major order (index = z * nx + x).
#[derive(Debug, Clone)]
pub struct Voxels {
    pub origin: DVec3,
    /// `Some(h)` when the scene was mirrored for `up = -Y`: local y = h - unmirrored y.
    pub mirror_height: Option<f32>,
    pub cell: f32,
    pub cell_height: f32,
    pub nx: u32,
    pub nz: u32,
    /// First span of each column (plus the span count at the end).
    pub columns: Vec<u32>,
    /// One past the last span of each column: `columns[c]..ends[c]`. After an in-place
    /// update ([`Voxels::update_views`]) a column's spans may sit anywhere, and spans no
    /// column holds are dead ([`Span::is_dead`]).
    pub ends: Vec<u32>,
    pub spans: Vec<Span>,
    /// Column of each span.
    pub span_column: Vec<u32>,
    /// Per scene triangle, its unit normal as this grid sees it (y flipped in the mirrored
    /// one): what a span's `face` names.
    pub normals: Vec<Vec3>,
}

impl Voxels {
    pub fn column_index(&self, x: u32, z: u32) -> usize {
        z as usize * self.nx as usize + x as usize
    }

    pub fn column_spans(&self, c: usize) -> Range<usize> {
        self.columns[c] as usize..self.ends[c] as usize
    }

    /// (x, z) cell of a span.
    pub fn span_cell(&self, s: usize) -> (u32, u32) {
        let c = self.span_column[s];
        (c % self.nx, c / self.nx)
    }

    /// Local centre of cell (x, z), horizontally.
    pub fn cell_center(&self, x: u32, z: u32) -> (f32, f32) {
        ((x as f32 + 0.5) * self.cell, (z as f32 + 0.5) * self.cell)
    }

    /// Local 3D point on the top of span `s` at its cell centre.
    pub fn span_point(&self, s: usize) -> Vec3 {
        let (x, z) = self.span_cell(s);
        let (cx, cz) = self.cell_center(x, z);
        Vec3::new(cx, self.spans[s].height, cz)
    }

    /// Local (possibly mirrored) point -> world.
    pub fn to_world(&self, p: Vec3) -> DVec3 {
        let y = match self.mirror_height {
            Some(h) => h - p.y,
            None => p.y,
        };
        self.origin + DVec3::new(p.x as f64, y as f64, p.z as f64)
    }

    /// World point -> local (possibly mirrored).
    pub fn to_local(&self, w: DVec3) -> Vec3 {
        let d = (w - self.origin).as_vec3();
        match self.mirror_height {
            Some(h) => Vec3::new(d.x, h - d.y, d.z),
            None => d,
        }
    }

    /// Cell containing a local point, if inside the grid.
    pub fn cell_of(&self, x: f32, z: f32) -> Option<(u32, u32)> {
        let cx = (x / self.cell).floor();
        let cz = (z / self.cell).floor();
        if cx < 0.0 || cz < 0.0 || cx >= self.nx as f32 || cz >= self.nz as f32 {
            return None;
        }
        Some((cx as u32, cz as u32))
    }

    /// Where the free space above span `s` ends (local metres): the next span's bottom in
    /// its column, or infinity.
    pub fn ceiling(&self, s: usize) -> f32 {
        self.ceiling_in(s, self.ends[self.span_column[s] as usize] as usize)
    }

    /// [`Voxels::ceiling`] where the end of `s`'s column (`end`) is known.
    #[inline]
    pub(crate) fn ceiling_in(&self, s: usize, end: usize) -> f32 {
        if s + 1 < end {
            self.spans[s + 1].bottom as f32 * self.cell_height
        } else {
            f32::INFINITY
        }
    }

    pub fn memory_bytes(&self) -> usize {
        self.columns.len() * 4
            + self.spans.len() * std::mem::size_of::<Span>()
            + self.span_column.len() * 4
            + self.ends.len() * 4
            + self.normals.len() * std::mem::size_of::<Vec3>()
    }

    /// Normal of span `s`'s top surface (facing down for a slot freed by an update).
    #[inline]
    pub fn normal(&self, s: usize) -> Vec3 {
        self.face_normal(self.spans[s].face)
    }

    /// Normal of triangle `f` in this grid (facing down for none).
    #[inline]
    pub fn face_normal(&self, f: u32) -> Vec3 {
        self.normals.get(f as usize).copied().unwrap_or(Vec3::NEG_Y)
    }
}

const NIL: u32 = u32::MAX;

/// The surface a triangle piece gives a column's span top.
#[derive(Clone, Copy)]
struct Top {
    level: u16,
    height: f32,
    /// [`facing`] of the triangle's normal in this grid (the normal itself is the grid's,
    /// by `face`): a node stays small.
    facing: i8,
    /// Object the triangle belongs to: a different object's bottom resting on a floor covers it.
    object: u32,
    /// The triangle itself (its place in the scene).
    face: u32,
    /// The piece covers the cell centre, so `height` is the surface there, not an extrapolation.
    centred: bool,
}

/// Faces within about 1° of vertical count as walls, whatever their winding.
const WALL_NY: f32 = 0.02;

fn facing(n: Vec3) -> i8 {
    if n.y < -WALL_NY {
        -1
    } else if n.y > WALL_NY {
        1
    } else {
        0
    }
}

impl Top {
    /// Whether `self` rather than `other` forms the top of their merged span.
    fn wins_over(&self, other: &Top, cell: f32, cell_height: f32) -> bool {
        let dh = self.height - other.height;
        let (fa, fb) = (self.facing, other.facing);
        // Two upward pieces of one continuous surface (a kink inside the cell): the one over
        // the centre gives the true height there.
        if fa == 1 && fb == 1 && dh.abs() <= cell && self.centred != other.centred {
            return self.centred;
        }
        // A wall or riser edge ending within one vertical level of a floor is that floor's
        // edge, not a step up (stairs under a ramp surface, a floor's own rim).
        if fa == 1 && fb == 0 && -dh <= cell_height {
            return true;
        }
        if fa == 0 && fb == 1 && dh <= cell_height {
            return false;
        }
        if self.level != other.level {
            return self.level > other.level;
        }
        if dh.abs() > 1e-4 {
            return dh > 0.0;
        }
        // Coincident faces: another object's bottom standing on a floor covers the floor; a
        // double-sided floor of one object stays a floor; a wall's top edge never beats a floor.
        match (fa, fb) {
            (-1, 1) => self.object != other.object,
            (1, -1) => self.object == other.object,
            _ => fa.abs() > fb.abs() || (fa == fb && self.centred && !other.centred),
        }
    }
}

#[derive(Clone, Copy)]
struct Node {
    bottom: u16,
    top: Top,
    next: u32,
    /// Pieces reaching no higher than one level above the bottom (the floor under a box),
    /// and how high the highest of them reaches.
    low: Ext,
    low_top: u16,
    /// All other pieces: what stands on that floor.
    high: Ext,
}

impl Node {
    /// The extent a span reports (see [`Span::extent`]).
    fn extent(&self) -> [u8; 4] {
        if !self.high.is_empty() && self.low.covers_cell() {
            self.high.0
        } else {
            FULL_EXTENT
        }
    }
}

/// The spans of a band of grid rows, as per-column linked lists in one pool (Recast style).
struct Band {
    cell: f32,
    cell_height: f32,
    heads: Vec<u32>,
    pool: Vec<Node>,
    free: u32,
}

impl Band {
    /// `columns` empty columns.
    fn new(columns: usize, cell: f32, cell_height: f32) -> Band {
        Band {
            cell,
            cell_height,
            heads: vec![NIL; columns],
            // About a node a column: what the pool grows to on most floors, without the
            // doublings' copies.
            pool: Vec::with_capacity(columns),
            free: NIL,
        }
    }

    /// Nodes in use: the pool less its free list.
    fn live(&self) -> usize {
        let mut free = 0;
        let mut cur = self.free;
        while cur != NIL {
            free += 1;
            cur = self.pool[cur as usize].next;
        }
        self.pool.len() - free
    }

    /// Appends column `col`'s spans, bottom to top; returns how many.
    fn column_spans(&self, col: usize, spans: &mut Vec<Span>) -> usize {
        let start = spans.len();
        let mut cur = self.heads[col];
        while cur != NIL {
            let n = self.pool[cur as usize];
            spans.push(Span {
                bottom: n.bottom,
                top: n.top.level,
                height: n.top.height,
                face: n.top.face,
                extent: n.extent(),
            });
            cur = n.next;
        }
        spans.len() - start
    }

    #[inline(always)]
    fn add(&mut self, col: usize, mut bottom: u16, mut top: Top, ext: Ext) {
        // The piece and every span it merges with, as (low, low_top, high) parts.
        let (mut low, mut low_top, mut high) = if top.level <= bottom + 1 {
            (ext, top.level, Ext::EMPTY)
        } else {
            (Ext::EMPTY, 0, ext)
        };
        let mut prev = NIL;
        let mut cur = self.heads[col];
        while cur != NIL {
            let c = self.pool[cur as usize];
            if c.bottom > top.level {
                break;
            }
            if c.top.level < bottom {
                prev = cur;
                cur = c.next;
                continue;
            }
            // Overlapping or touching: one solid run from the lower bottom to the higher top.
            // Floor pieces stay low only while they reach no higher than one level above
            // the merged bottom (a box's bottom face is not a floor once under its shelf).
            bottom = bottom.min(c.bottom);
            high = high.union(c.high);
            let lift = |e: Ext, t: u16, high: &mut Ext| -> Option<(Ext, u16)> {
                if e.is_empty() {
                    None
                } else if t > bottom + 1 {
                    *high = high.union(e);
                    None
                } else {
                    Some((e, t))
                }
            };
            let mine = lift(low, low_top, &mut high);
            let theirs = lift(c.low, c.low_top, &mut high);
            (low, low_top) = match (mine, theirs) {
                (Some((a, ta)), Some((b, tb))) => (a.union(b), ta.max(tb)),
                (Some(p), None) | (None, Some(p)) => p,
                (None, None) => (Ext::EMPTY, 0),
            };
            let level = top.level.max(c.top.level);
            if c.top.wins_over(&top, self.cell, self.cell_height) {
                top = c.top;
            }
            top.level = level;
            let next = c.next;
            self.pool[cur as usize].next = self.free;
            self.free = cur;
            if prev == NIL {
                self.heads[col] = next;
            } else {
                self.pool[prev as usize].next = next;
            }
            cur = next;
        }
        let node = Node {
            bottom,
            top,
            next: cur,
            low,
            low_top,
            high,
        };
        let idx = if self.free != NIL {
            let i = self.free;
            self.free = self.pool[i as usize].next;
            self.pool[i as usize] = node;
            i
        } else {
            self.pool.push(node);
            (self.pool.len() - 1) as u32
        };
        if prev == NIL {
            self.heads[col] = idx;
        } else {
            self.pool[prev as usize].next = idx;
        }
    }
}

/// Up to N vertices: a triangle clipped by two slabs (four half-planes) has at most 7, a
/// facet of [`FACET_MAX`] corners at most 12. Kept small because the rasterizer copies one
/// per clip (a triangle's is the smaller kind).
#[derive(Clone, Copy)]
struct Poly<const N: usize> {
    n: usize,
    v: [Vec3; N],
}

/// Room for a clipped triangle.
const TRI_POLY: usize = 8;
/// Room for a clipped facet.
const FACET_POLY: usize = FACET_MAX + 4;

impl Poly<TRI_POLY> {
    fn from_tri(t: &Triangle) -> Self {
        let mut v = [Vec3::ZERO; TRI_POLY];
        v[..3].copy_from_slice(t);
        Poly { n: 3, v }
    }
}

impl Poly<FACET_POLY> {
    fn from_corners(c: &[Vec3]) -> Self {
        let mut v = [Vec3::ZERO; FACET_POLY];
        v[..c.len()].copy_from_slice(c);
        Poly { n: c.len(), v }
    }
}

impl<const N: usize> Poly<N> {
    /// Keeps the part with `p[axis] >= lo` (sign 1) or `p[axis] <= lo` (sign -1): one plane
    /// at a time, what [`Poly::slab`] is checked against.
    #[cfg(test)]
    fn clip(&self, axis: usize, lo: f32, sign: f32) -> Self {
        let mut out = Poly {
            n: 0,
            v: [Vec3::ZERO; N],
        };
        if self.n == 0 {
            return out;
        }
        let d = |p: Vec3| (p[axis] - lo) * sign;
        // Edge by edge from the last vertex, so no modulo: the same points as from the first,
        // one place round (no caller depends on where the loop starts).
        let mut a = self.v[self.n - 1];
        let mut da = d(a);
        for &b in &self.v[..self.n] {
            let db = d(b);
            if (da >= 0.0) != (db >= 0.0) {
                let t = da / (da - db);
                let mut p = a + (b - a) * t;
                p[axis] = lo; // exact on the slab plane
                out.push(p);
            }
            if db >= 0.0 {
                out.push(b);
            }
            (a, da) = (b, db);
        }
        out
    }

    fn push(&mut self, p: Vec3) {
        if self.n < N {
            self.v[self.n] = p;
            self.n += 1;
        }
    }

    /// The part with `lo <= p[axis] <= hi`, in one pass over the edges: what clipping at `lo`
    /// and then at `hi` gives (up to rounding: an edge crossing both planes is cut at each
    /// from its own ends), for half the work. The rasterizer's pieces are these.
    fn slab(&self, axis: usize, lo: f32, hi: f32) -> Self {
        let mut out = Poly {
            n: 0,
            v: [Vec3::ZERO; N],
        };
        if self.n == 0 {
            return out;
        }
        let cut = |a: Vec3, b: Vec3, pa: f32, pb: f32, at: f32| {
            let t = (pa - at) / (pa - pb);
            let mut p = a + (b - a) * t;
            p[axis] = at; // exact on the slab plane
            p
        };
        let mut a = self.v[self.n - 1];
        let mut pa = a[axis];
        for &b in &self.v[..self.n] {
            let pb = b[axis];
            // The crossings of the edge a -> b in the order it meets them.
            let at_lo = (pa >= lo) != (pb >= lo);
            let at_hi = (pa <= hi) != (pb <= hi);
            if pa <= pb {
                if at_lo {
                    out.push(cut(a, b, pa, pb, lo));
                }
                if at_hi {
                    out.push(cut(a, b, pa, pb, hi));
                }
            } else {
                if at_hi {
                    out.push(cut(a, b, pa, pb, hi));
                }
                if at_lo {
                    out.push(cut(a, b, pa, pb, lo));
                }
            }
            if pb >= lo && pb <= hi {
                out.push(b);
            }
            (a, pa) = (b, pb);
        }
        out
    }

    /// Whether the polygon covers the point (x, z) seen from above (either winding).
    fn contains_xz(&self, x: f32, z: f32) -> bool {
        let (mut pos, mut neg) = (false, false);
        for i in 0..self.n {
            let a = self.v[i];
            let b = self.v[(i + 1) % self.n];
            let c = (b.x - a.x) * (z - a.z) - (b.z - a.z) * (x - a.x);
            pos |= c > 1e-7;
            neg |= c < -1e-7;
        }
        !(pos && neg)
    }

    /// Its box seen from above: (min x, min z), (max x, max z), as [`ground_box`] gives a
    /// triangle's.
    fn ground_box(&self) -> (glam::Vec2, glam::Vec2) {
        let (mut lo, mut hi) = (glam::Vec2::INFINITY, glam::Vec2::NEG_INFINITY);
        for p in &self.v[..self.n] {
            let q = glam::Vec2::new(p.x, p.z);
            lo = lo.min(q);
            hi = hi.max(q);
        }
        (lo, hi)
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::INFINITY;
        let mut hi = Vec3::NEG_INFINITY;
        for &p in &self.v[..self.n] {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo, hi)
    }

    fn range(&self, axis: usize) -> (f32, f32) {
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for p in &self.v[..self.n] {
            lo = lo.min(p[axis]);
            hi = hi.max(p[axis]);
        }
        (lo, hi)
    }
}

/// A triangle's box seen from above: (min x, min z), (max x, max z).
#[inline]
fn ground_box(t: &Triangle) -> (glam::Vec2, glam::Vec2) {
    (
        glam::Vec2::new(
            t[0].x.min(t[1].x).min(t[2].x),
            t[0].z.min(t[1].z).min(t[2].z),
        ),
        glam::Vec2::new(
            t[0].x.max(t[1].x).max(t[2].x),
            t[0].z.max(t[1].z).max(t[2].z),
        ),
    )
}

/// The box of triangles seen from above (inverted when there are none).
pub fn ground_bounds(tris: &[Triangle]) -> (glam::Vec2, glam::Vec2) {
    tris.iter().fold(
        (glam::Vec2::INFINITY, glam::Vec2::NEG_INFINITY),
        |(lo, hi), t| {
            let (a, b) = ground_box(t);
            (lo.min(a), hi.max(b))
        },
    )
}

/// The grid rows a triangle's box covers, clamped to the `nz` rows (`inv`: 1 / cell).
#[inline]
fn tri_rows(t: &Triangle, inv: f32, nz: u32) -> (u32, u32) {
    let (lo, hi) = ground_box(t);
    (
        cell_floor(lo.y * inv).min(nz - 1),
        cell_floor(hi.y * inv).min(nz - 1),
    )
}

/// `x.floor().max(0.0) as u32` without a call into libm (x86-64's baseline has no rounding
/// instruction, and the rasterizer floors several times a cell): from zero up truncation is
/// the floor, and below zero both give 0.
#[inline]
fn cell_floor(x: f32) -> u32 {
    x.max(0.0) as u32
}

/// `x.floor().clamp(0.0, max) as u16`, the same way.
#[inline]
fn level_floor(x: f32, max: f32) -> u16 {
    x.clamp(0.0, max) as u16
}

/// `x.ceil().clamp(0.0, max) as u16`, the same way.
#[inline]
fn level_ceil(x: f32, max: f32) -> u16 {
    let x = x.clamp(0.0, max);
    let t = x as u16;
    if (t as f32) < x { t + 1 } else { t }
}

/// Which views a rasterization fills: the grid seen from above (`up = +Y`) and the one
/// mirrored at the scene's top (`up = -Y`, for ceiling vehicles). Both come from the same
/// clipped pieces, so the mirrored grid costs its span merging, not a second clipping.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Views {
    pub up: bool,
    pub down: bool,
}

impl Views {
    pub const BOTH: Views = Views {
        up: true,
        down: true,
    };

    /// The one view a class with this orientation drives on.
    pub fn one(mirror: bool) -> Views {
        Views {
            up: !mirror,
            down: mirror,
        }
    }
}

/// Rasterizes all triangles (in parallel bands of rows) into sparse voxels.
/// `mirror`: build the `up = -Y` view (y flipped, so the scene's undersides are its floors).
pub fn voxelize(scene: &Scene, params: &VoxelParams, mirror: bool) -> Voxels {
    let (up, down) = voxelize_views(scene, params, Views::one(mirror));
    up.or(down).expect("one view asked for")
}

/// [`voxelize`] for each view asked for, in one pass over the triangles.
pub fn voxelize_views(
    scene: &Scene,
    params: &VoxelParams,
    views: Views,
) -> (Option<Voxels>, Option<Voxels>) {
    let (tris, objects, extent) = prepared(scene);
    rasterize(
        &tris,
        &objects,
        facets_of(scene),
        extent,
        params,
        scene.origin,
        views,
        bands(),
    )
}

/// A vertical face lying on a cell border belongs to the cells behind it (inside the solid
/// it bounds), not to the cells it faces: moved back by a tenth of a millimetre, it
/// rasterizes there. Without this, a box side on a +x or +z border put a wall in the free
/// cell in front of it, so a low step beside a ramp read as a wall.
fn behind_its_face(t: Triangle) -> Triangle {
    let n = (t[1] - t[0]).cross(t[2] - t[0]);
    let len = n.length();
    if len <= 0.0 || !len.is_finite() || (n.y / len).abs() >= 1e-3 {
        return t;
    }
    let back = Vec3::new(n.x, 0.0, n.z).normalize_or_zero() * -1e-4;
    t.map(|p| p + back)
}

/// The scene's triangles as the rasterizer sees them, the object of each and the local
/// extent (whose height is the mirrored view's mirror height).
fn prepared(scene: &Scene) -> (Vec<Triangle>, Vec<u32>, Vec3) {
    let (_, hi) = scene.local_bounds();
    let hi = hi.max(Vec3::ZERO);
    let tris: Vec<Triangle> = scene
        .triangles
        .par_iter()
        .map(|t| behind_its_face(*t))
        .collect();
    let mut objects = vec![0u32; tris.len()];
    for (i, o) in scene.objects.iter().enumerate() {
        objects[o.triangles.clone()].fill(i as u32);
    }
    (tris, objects, hi)
}

/// The scene's runs of coplanar triangles, if it has them for every triangle.
fn facets_of(scene: &Scene) -> Option<&Facets> {
    (scene.facets.len() == scene.triangles.len()).then_some(&scene.facets)
}

/// The units the rasterizer cuts: (first triangle, count, rows), a facet or a triangle each,
/// from `facets` (none: every triangle alone) and each triangle's rows.
fn units(facets: Option<&Facets>, rows: &[(u32, u32)]) -> Vec<(u32, u32, (u32, u32))> {
    let Some(f) = facets.filter(|f| f.len() == rows.len()) else {
        return (0..rows.len() as u32)
            .map(|i| (i, 1, rows[i as usize]))
            .collect();
    };
    let mut out = Vec::with_capacity(rows.len());
    let mut i = 0;
    while i < rows.len() {
        let len = f.run(i);
        let r = rows[i + 1..i + len]
            .iter()
            .fold(rows[i], |(a, b), &(c, d)| (a.min(c), b.max(d)));
        out.push((i as u32, len as u32, r));
        i += len;
    }
    out
}

/// What [`window_parts`] gives.
type WindowParts = (Vec<Bands>, [u32; 4], Vec<(u32, Vec3)>);

/// The columns of the grids under the local box `lo..hi` (one cell wider all round),
/// rasterized again from `scene` for each grid given (`[up, down]`): the parts of rows
/// (several when `split`, rasterized in parallel), the window `[x0, x1, z0, z1]`, and the
/// triangles rasterized with their normals (seen from above; the only triangles a fresh
/// span names, and the only ones that may have moved). `None` when a grid itself changed.
fn window_parts(
    grids: [Option<&Voxels>; 2],
    scene: &Scene,
    params: &VoxelParams,
    (lo, hi): (glam::Vec2, glam::Vec2),
    index: Option<&TriangleGrid>,
    split: bool,
) -> Option<WindowParts> {
    let extent = match index {
        Some(g) => g.extent,
        None => scene.local_bounds().1.max(Vec3::ZERO),
    };
    let (cs, ch) = (params.cell, params.cell_height);
    let nx = ((extent.x / cs).ceil() as u32).max(1);
    let nz = ((extent.z / cs).ceil() as u32).max(1);
    for (k, g) in grids.iter().enumerate() {
        let Some(old) = g else { continue };
        let mirror_height = (k == 1).then_some(extent.y);
        if nx != old.nx
            || nz != old.nz
            || cs != old.cell
            || ch != old.cell_height
            || scene.origin != old.origin
            || mirror_height != old.mirror_height
        {
            return None;
        }
    }
    let views = Views {
        up: grids[0].is_some(),
        down: grids[1].is_some(),
    };
    let cell_of = |v: f32, n: u32| ((v / cs).floor() as i64).clamp(0, n as i64 - 1) as u32;
    let b = [
        cell_of(lo.x, nx).saturating_sub(1),
        (cell_of(hi.x, nx) + 2).min(nx),
        cell_of(lo.y, nz).saturating_sub(1),
        (cell_of(hi.y, nz) + 2).min(nz),
    ];
    // What a triangle must reach into: the window in local metres, a cell wider.
    let reach_lo = glam::Vec2::new(b[0] as f32 * cs - cs, b[2] as f32 * cs - cs);
    let reach_hi = glam::Vec2::new(b[1] as f32 * cs + cs, b[3] as f32 * cs + cs);
    let ids: Vec<u32> = match index {
        Some(g) => g.near(reach_lo, reach_hi),
        None => (0..scene.triangles.len() as u32).collect(),
    };
    // The object of a triangle: objects hold consecutive ranges.
    let object_of = |i: usize| {
        scene
            .objects
            .partition_point(|o| o.triangles.end <= i)
            .min(scene.objects.len().saturating_sub(1)) as u32
    };
    // Every triangle reaching into the window, in scene order; columns outside the window
    // are not used.
    let inv = 1.0 / cs;
    let hit: Vec<u32> = ids
        .into_par_iter()
        .filter(|&i| {
            let t = behind_its_face(scene.triangles[i as usize]);
            let (lo, hi) = ground_box(&t);
            if hi.cmplt(reach_lo).any() || lo.cmpgt(reach_hi).any() {
                return false;
            }
            let (r0, r1) = tri_rows(&t, inv, nz);
            r1 >= b[2] && r0 < b[3]
        })
        .collect();
    // Their units, each facet whole (its outline needs all its triangles), in scene order
    // (tie rules see the same sequence as a full run).
    let facets = facets_of(scene);
    let mut starts: Vec<(u32, u32)> = Vec::new();
    for &i in &hit {
        // Inside the facet just listed (`hit` is in scene order): no walk back to its start,
        // which cost a dragged machine's 13,608 triangles a few hundred steps each.
        if starts.last().is_some_and(|&(s, n)| i < s + n) {
            continue;
        }
        let unit = match facets {
            None => (i, 1),
            Some(f) => {
                let s = f.start(i as usize);
                (s as u32, f.run(s) as u32)
            }
        };
        if starts.last() != Some(&unit) {
            starts.push(unit);
        }
    }
    let members: Vec<u32> = starts.iter().flat_map(|&(s, n)| s..s + n).collect();
    let (tris, normals): (Vec<Triangle>, Vec<Option<Vec3>>) = members
        .par_iter()
        .map(|&i| {
            let t = behind_its_face(scene.triangles[i as usize]);
            (t, unit_normal(&t))
        })
        .unzip();
    // (offset in `tris`, count, (object, first triangle), rows, outline)
    type Outline = Option<([Vec3; FACET_MAX], usize)>;
    type Unit = (usize, usize, (u32, u32), (u32, u32), Outline);
    let mut near: Vec<Unit> = Vec::with_capacity(starts.len());
    let mut at = 0;
    for &(first, n) in &starts {
        let n = n as usize;
        let rows = tris[at..at + n]
            .iter()
            .map(|t| tri_rows(t, inv, nz))
            .fold((u32::MAX, 0), |(a, b), (c, d)| (a.min(c), b.max(d)));
        let outline = facets.and_then(|f| f.outline(first as usize, &tris[at..at + n]));
        near.push((at, n, (object_of(first as usize), first), rows, outline));
        at += n;
    }
    let faces: Vec<(u32, Vec3)> = members
        .iter()
        .zip(&normals)
        .map(|(&i, n)| (i, n.unwrap_or(Vec3::NEG_Y)))
        .collect();
    let rows = |z0: u32, z1: u32| {
        let mut bands = Bands::new((z0, z1), (b[0], b[1]), nx, cs, ch, views, extent.y);
        for &(at, n, ids, (r0, r1), outline) in &near {
            if r1 < z0 || r0 >= z1 {
                continue;
            }
            rasterize_unit(
                &mut bands,
                &tris[at..at + n],
                &normals[at..at + n],
                outline,
                ids,
                (r0.max(z0), r1.min(z1 - 1)),
                (b[0], b[1] - 1),
                cs,
                ch,
            );
        }
        bands
    };
    // Parts of rows with about as many triangles each, rasterized in parallel.
    let cuts = if split {
        let mut per_row = vec![0usize; (b[3] - b[2]) as usize];
        for (_, _, _, (r0, r1), _) in &near {
            per_row[(((r0 + r1) / 2).clamp(b[2], b[3] - 1) - b[2]) as usize] += 1;
        }
        let parts = (rayon::current_num_threads() * 2).min(per_row.len()).max(1);
        let mut cuts = vec![b[2]];
        let mut sum = 0;
        for (k, n) in per_row.iter().enumerate() {
            sum += n;
            if sum * parts >= near.len() * cuts.len() && cuts.len() < parts {
                cuts.push(b[2] + k as u32 + 1);
            }
        }
        cuts.retain(|&z| z < b[3]);
        cuts.push(b[3]);
        cuts
    } else {
        vec![b[2], b[3]]
    };
    let parts = cuts
        .windows(2)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|w| rows(w[0], w[1]))
        .collect();
    Some((parts, b, faces))
}

/// Which triangles lie over each square of the ground (local x, z), and the scene's extent:
/// what lets a local update rasterize a window again without reading the whole scene.
#[derive(Debug, Clone)]
pub struct TriangleGrid {
    size: f32,
    nx: u32,
    nz: u32,
    buckets: Vec<Vec<u32>>,
    /// Objects taken out of the buckets while they move (a drag), with the ground box of
    /// their triangles: a drag step re-files none of its object's triangles, and `near`
    /// lists a loose object whole where its box meets.
    loose: Vec<(Range<usize>, glam::Vec2, glam::Vec2)>,
    /// The scene's local extent (its bounds' maximum, at least zero).
    pub extent: Vec3,
}

impl TriangleGrid {
    /// Squares of this side (m).
    const SIZE: f32 = 2.0;

    pub fn new(scene: &Scene) -> TriangleGrid {
        let (_, hi) = scene.local_bounds();
        let extent = hi.max(Vec3::ZERO);
        let nx = ((extent.x / Self::SIZE).ceil() as u32).max(1);
        let nz = ((extent.z / Self::SIZE).ceil() as u32).max(1);
        let mut g = TriangleGrid {
            size: Self::SIZE,
            nx,
            nz,
            buckets: vec![Vec::new(); (nx * nz) as usize],
            loose: Vec::new(),
            extent,
        };
        g.insert(0..scene.triangles.len(), &scene.triangles);
        g
    }

    /// Squares `[x0, x1, z0, z1]` (inclusive) over the box, clamped to the grid.
    fn squares(&self, lo: glam::Vec2, hi: glam::Vec2) -> [u32; 4] {
        let c = |v: f32, n: u32| cell_floor(v / self.size).min(n - 1);
        [
            c(lo.x, self.nx),
            c(hi.x, self.nx),
            c(lo.y, self.nz),
            c(hi.y, self.nz),
        ]
    }

    fn tri_squares(&self, t: &Triangle) -> [u32; 4] {
        let (lo, hi) = ground_box(t);
        self.squares(lo, hi)
    }

    /// Adds triangles `ids` (`tris[k]` is triangle `ids.start + k`). Buckets stay in
    /// scene order, so `near` merges sorted runs rather than sorting.
    pub fn insert(&mut self, ids: Range<usize>, tris: &[Triangle]) {
        let mut touched = Vec::new();
        for (i, t) in ids.zip(tris) {
            let [x0, x1, z0, z1] = self.tri_squares(t);
            for z in z0..=z1 {
                for x in x0..=x1 {
                    let b = (z * self.nx + x) as usize;
                    let bucket = &mut self.buckets[b];
                    if bucket.last().is_some_and(|&l| l > i as u32) {
                        touched.push(b);
                    }
                    bucket.push(i as u32);
                }
            }
        }
        touched.sort_unstable();
        touched.dedup();
        for b in touched {
            // Two sorted runs: a stable sort merges them in one pass.
            self.buckets[b].sort();
        }
    }

    /// Takes triangles `ids` out, as they were (`tris`).
    pub fn remove(&mut self, ids: Range<usize>, tris: &[Triangle]) {
        let Some(first) = tris.first() else {
            return;
        };
        // The squares under the triangles lie in the box of their squares.
        let mut sq = self.tri_squares(first);
        for t in tris {
            let [x0, x1, z0, z1] = self.tri_squares(t);
            sq = [sq[0].min(x0), sq[1].max(x1), sq[2].min(z0), sq[3].max(z1)];
        }
        let (a, e) = (ids.start as u32, ids.end as u32);
        for z in sq[2]..=sq[3] {
            for x in sq[0]..=sq[1] {
                self.buckets[(z * self.nx + x) as usize].retain(|&k| k < a || k >= e);
            }
        }
    }

    /// Takes object triangles `ids` (as they were: `tris`) out of the buckets while the
    /// object moves; [`TriangleGrid::moved_to`] then keeps its box. Once per drag.
    pub fn take_out(&mut self, ids: Range<usize>, tris: &[Triangle]) {
        if self.loose.iter().all(|l| l.0 != ids) {
            self.remove(ids.clone(), tris);
            self.loose.push((ids, glam::Vec2::ZERO, glam::Vec2::ZERO));
        }
    }

    /// Where the loose object `ids` lies now: its triangles' ground box.
    pub fn moved_to(&mut self, ids: Range<usize>, (lo, hi): (glam::Vec2, glam::Vec2)) {
        if let Some(l) = self.loose.iter_mut().find(|l| l.0 == ids) {
            (l.1, l.2) = (lo, hi);
        }
    }

    /// Files the loose objects not in `keep` back into the buckets (`tris`: the scene's
    /// triangles): an object whose drag ended.
    pub fn settle(&mut self, keep: &[Range<usize>], tris: &[Triangle]) {
        let (stay, done): (Vec<_>, Vec<_>) = std::mem::take(&mut self.loose)
            .into_iter()
            .partition(|l| keep.contains(&l.0));
        self.loose = stay;
        for (ids, _, _) in done {
            self.insert(ids.clone(), &tris[ids]);
        }
    }

    /// The triangles over the box, in scene order.
    fn near(&self, lo: glam::Vec2, hi: glam::Vec2) -> Vec<u32> {
        let [x0, x1, z0, z1] = self.squares(lo, hi);
        let mut out = Vec::new();
        for z in z0..=z1 {
            for x in x0..=x1 {
                out.extend_from_slice(&self.buckets[(z * self.nx + x) as usize]);
            }
        }
        for (ids, a, b) in &self.loose {
            if a.cmple(hi).all() && b.cmpge(lo).all() {
                out.extend(ids.start as u32..ids.end as u32);
            }
        }
        // Sorted runs, one per square and loose object: the stable sort merges them.
        out.sort();
        out.dedup();
        out
    }
}

/// How the triangles of `old` are numbered in `new` when objects were added or removed (or
/// changed their triangle count): per old triangle its number in `new`, `u32::MAX` for one
/// gone; objects matched by name. `None` when every object kept its numbers. What the spans
/// outside a re-rasterized window need, since they name their triangles by number.
pub fn face_map(old: &Scene, new: &Scene) -> Option<Vec<u32>> {
    let same = old.triangles.len() == new.triangles.len()
        && old.objects.len() == new.objects.len()
        && old
            .objects
            .iter()
            .zip(&new.objects)
            .all(|(a, b)| a.name == b.name && a.triangles == b.triangles);
    if same {
        return None;
    }
    let starts: std::collections::HashMap<&str, Range<usize>> = new
        .objects
        .iter()
        .map(|o| (o.name.as_str(), o.triangles.clone()))
        .collect();
    let mut map = vec![u32::MAX; old.triangles.len()];
    for o in &old.objects {
        if let Some(r) = starts.get(o.name.as_str())
            && r.len() == o.triangles.len()
        {
            for (k, i) in o.triangles.clone().enumerate() {
                map[i] = (r.start + k) as u32;
            }
        }
    }
    Some(map)
}

/// `face` of a span copied from a grid whose triangles `map` renumbers.
#[inline]
fn renumbered(face: u32, map: Option<&[u32]>) -> u32 {
    match map {
        Some(m) => m.get(face as usize).copied().unwrap_or(u32::MAX),
        None => face,
    }
}

/// The normals of a grid's triangles renumbered by `map`, for `n` triangles.
fn renumbered_normals(old: &[Vec3], map: Option<&[u32]>, n: usize) -> Vec<Vec3> {
    let mut out = vec![Vec3::NEG_Y; n];
    for (i, &v) in old.iter().enumerate() {
        let j = renumbered(i as u32, map) as usize;
        if j < n {
            out[j] = v;
        }
    }
    out
}

/// `voxelize` for a scene that differs from the one `old` was made of only inside the local
/// box `lo..hi` (x, z; the old and new places of moved objects): re-rasterizes the columns
/// of that box and copies the others (their triangles renumbered by `renumber`, from
/// [`face_map`], when objects were added or removed). The result equals a full `voxelize`.
/// `None` when the grid itself changed (other bounds or origin) or `old` is not compact:
/// voxelize in full then.
pub fn revoxelize(
    old: &Voxels,
    scene: &Scene,
    params: &VoxelParams,
    mirror: bool,
    region: (glam::Vec2, glam::Vec2),
    renumber: Option<&[u32]>,
) -> Option<Voxels> {
    if !old.is_compact() {
        return None;
    }
    let mirror_height = old.mirror_height;
    let grids = if mirror {
        [None, Some(old)]
    } else {
        [Some(old), None]
    };
    let (parts, [x0, x1, z0, z1], faces) = window_parts(grids, scene, params, region, None, false)?;
    let mut normals = renumbered_normals(&old.normals, renumber, scene.triangles.len());
    for (i, n) in faces {
        normals[i as usize] = mirrored(n, mirror);
    }
    let band = parts[0].view(mirror);
    let (nx, nz, cs, ch) = (old.nx, old.nz, old.cell, old.cell_height);
    let mut columns = Vec::with_capacity(old.columns.len());
    let mut spans = Vec::with_capacity(old.spans.len() + band.pool.len());
    let mut span_column = Vec::with_capacity(old.spans.len() + band.pool.len());
    columns.push(0u32);
    // Unchanged columns c0..c1 (row-major) are copied as one block.
    let copy = |c0: usize,
                c1: usize,
                columns: &mut Vec<u32>,
                spans: &mut Vec<Span>,
                span_column: &mut Vec<u32>| {
        let (s0, s1) = (old.columns[c0] as usize, old.columns[c1] as usize);
        let shift = spans.len() as i64 - s0 as i64;
        let at = spans.len();
        spans.extend_from_slice(&old.spans[s0..s1]);
        if renumber.is_some() {
            for sp in &mut spans[at..] {
                sp.face = renumbered(sp.face, renumber);
            }
        }
        span_column.extend_from_slice(&old.span_column[s0..s1]);
        columns.extend(
            old.columns[c0 + 1..=c1]
                .iter()
                .map(|&o| (o as i64 + shift) as u32),
        );
    };
    let row = |z: u32| (z * nx) as usize;
    copy(0, row(z0), &mut columns, &mut spans, &mut span_column);
    for z in z0..z1 {
        copy(
            row(z),
            row(z) + x0 as usize,
            &mut columns,
            &mut spans,
            &mut span_column,
        );
        for x in x0..x1 {
            let c = row(z) + x as usize;
            let n = band.column_spans(parts[0].column(x, z), &mut spans);
            span_column.extend(std::iter::repeat_n(c as u32, n));
            columns.push(spans.len() as u32);
        }
        copy(
            row(z) + x1 as usize,
            row(z + 1),
            &mut columns,
            &mut spans,
            &mut span_column,
        );
    }
    copy(row(z1), row(nz), &mut columns, &mut spans, &mut span_column);
    Some(Voxels {
        origin: old.origin,
        mirror_height,
        cell: cs,
        cell_height: ch,
        nx,
        nz,
        ends: columns[1..].to_vec(),
        columns,
        spans,
        span_column,
        normals,
    })
}

/// The columns an in-place update rewrote, and the span slots it freed.
#[derive(Debug, Clone, Default)]
pub struct ColumnChange {
    /// The columns whose spans changed (row-major indices), and their bounding window
    /// `x0..x1` by `z0..z1` (empty when none did).
    pub columns: Vec<u32>,
    pub x0: u32,
    pub x1: u32,
    pub z0: u32,
    pub z1: u32,
    /// Span slots no column holds any more.
    pub dead: Vec<u32>,
}

/// A freed span slot: no floor, no solid (faces down, so no class stands on it).
const DEAD_SPAN: Span = Span {
    bottom: 0,
    top: 0,
    height: 0.0,
    face: u32::MAX,
    extent: FULL_EXTENT,
};

impl Span {
    /// A slot freed by an in-place update.
    pub fn is_dead(&self) -> bool {
        *self == DEAD_SPAN
    }
}

impl Voxels {
    /// Room for `extra` more spans, reserved (not touched) now: what columns growing in
    /// place ([`Voxels::update_views`]) move to the end takes no copy of the whole grid.
    pub fn reserve_spans(&mut self, extra: usize) {
        self.spans.reserve(extra);
        self.span_column.reserve(extra);
    }

    /// Span slots no column holds any more (freed by in-place updates).
    pub fn dead_spans(&self) -> usize {
        let live: usize = self
            .columns
            .iter()
            .zip(&self.ends)
            .map(|(&a, &b)| (b - a) as usize)
            .sum();
        self.spans.len() - live
    }

    /// Whether the spans lie column after column with none dead, as `voxelize` makes them.
    pub fn is_compact(&self) -> bool {
        self.ends[..] == self.columns[1..]
    }

    /// [`revoxelize`] in place, for each grid given (the `up = +Y` one and the mirrored
    /// one, from the same clipped pieces): the columns under the changed box are rasterized
    /// again and every other span keeps its index, so what is stored per span elsewhere
    /// stays valid outside the window. A column that grows moves to the end of the span
    /// list; freed slots are dead. Per column, the spans equal a full `voxelize`'s. `None`
    /// (and nothing changed) when a grid itself changed.
    pub fn update_views(
        up: Option<&mut Voxels>,
        down: Option<&mut Voxels>,
        scene: &Scene,
        params: &VoxelParams,
        region: (glam::Vec2, glam::Vec2),
        index: Option<&TriangleGrid>,
        renumber: Option<&[u32]>,
    ) -> Option<(Option<ColumnChange>, Option<ColumnChange>)> {
        let (parts, b, faces) = window_parts(
            [up.as_deref(), down.as_deref()],
            scene,
            params,
            region,
            index,
            true,
        )?;
        let n = scene.triangles.len();
        let rewrite = |v: &mut Voxels, mirror: bool| {
            if renumber.is_some() {
                v.normals = renumbered_normals(&v.normals, renumber, n);
                v.spans
                    .par_iter_mut()
                    .for_each(|sp| sp.face = renumbered(sp.face, renumber));
            }
            v.rewrite_window(&parts, mirror, b, n, &faces)
        };
        Some(rayon::join(
            || up.map(|v| rewrite(v, false)),
            || down.map(|v| rewrite(v, true)),
        ))
    }

    /// Writes the window's columns from the rasterized parts of its rows, and the normals
    /// of the triangles rasterized (`faces`, in scene order).
    fn rewrite_window(
        &mut self,
        parts: &[Bands],
        mirror: bool,
        [x0, x1, z0, _]: [u32; 4],
        triangles: usize,
        faces: &[(u32, Vec3)],
    ) -> ColumnChange {
        let nx = self.nx;
        self.normals.resize(triangles, Vec3::NEG_Y);
        // Triangles whose normal moved (turned, or moved off the grid it was cut on): a
        // column whose spans name one has changed even where its spans read the same.
        let bits = |n: Vec3| n.to_array().map(f32::to_bits);
        let turned: Vec<u32> = faces
            .iter()
            .filter(|&&(i, n)| bits(mirrored(n, mirror)) != bits(self.normals[i as usize]))
            .map(|&(i, _)| i)
            .collect();
        let mut dead = Vec::new();
        let mut fresh = Vec::new();
        let mut changed = Vec::new();
        let mut b = [u32::MAX, 0, u32::MAX, 0];
        for (z, x, part) in parts
            .iter()
            .flat_map(|p| (p.z0..p.z1).flat_map(move |z| (x0..x1).map(move |x| (z, x, p))))
        {
            let c = (z * nx + x) as usize;
            fresh.clear();
            part.view(mirror)
                .column_spans(part.column(x, z), &mut fresh);
            let (s0, s1) = (self.columns[c] as usize, self.ends[c] as usize);
            // A column the object neither left nor entered keeps its spans as they are.
            if fresh[..] == self.spans[s0..s1]
                && !fresh
                    .iter()
                    .any(|sp| turned.binary_search(&sp.face).is_ok())
            {
                continue;
            }
            // Spans that read the same but name other triangles of the same normal (another
            // piece of a tessellated face moved over the cell) take the new names in their
            // slots, and the column counts as unchanged: what is built on it reads values.
            let old_normal = |f: u32| bits(self.face_normal(f));
            // Only a turned triangle reads another normal now (none, on most steps).
            let new_normal = |f: u32| {
                if turned.binary_search(&f).is_err() {
                    return old_normal(f);
                }
                let k = faces.partition_point(|&(i, _)| i < f);
                bits(mirrored(faces[k].1, mirror))
            };
            let same = fresh.len() == s1 - s0
                && fresh.iter().zip(&self.spans[s0..s1]).all(|(a, b)| {
                    (a.bottom, a.top, a.height, a.extent) == (b.bottom, b.top, b.height, b.extent)
                        && new_normal(a.face) == old_normal(b.face)
                });
            if same {
                self.spans[s0..s1].copy_from_slice(&fresh);
                continue;
            }
            changed.push(c as u32);
            b = [b[0].min(x), b[1].max(x + 1), b[2].min(z), b[3].max(z + 1)];
            let start = if fresh.len() <= s1 - s0 {
                s0
            } else {
                dead.extend(s0 as u32..s1 as u32);
                let at = self.spans.len();
                self.spans.resize(at + fresh.len(), DEAD_SPAN);
                self.span_column.resize(at + fresh.len(), c as u32);
                at
            };
            self.spans[start..start + fresh.len()].copy_from_slice(&fresh);
            let end = start + fresh.len();
            if start == s0 {
                dead.extend(end as u32..s1 as u32);
                self.spans[end..s1].fill(DEAD_SPAN);
            } else {
                self.spans[s0..s1].fill(DEAD_SPAN);
            }
            self.columns[c] = start as u32;
            self.ends[c] = end as u32;
        }
        if let Some(last) = self.columns.last_mut() {
            *last = self.spans.len() as u32;
        }
        for &(i, n) in faces {
            self.normals[i as usize] = mirrored(n, mirror);
        }
        if changed.is_empty() {
            b = [x0, x0, z0, z0];
        }
        ColumnChange {
            x0: b[0],
            x1: b[1],
            z0: b[2],
            z1: b[3],
            columns: changed,
            dead,
        }
    }
}

/// Many thin bands, each flattened as soon as it is rasterized and its pool dropped: the
/// pools (44 bytes a node, grown by doubling) never all live at once, and the parts are
/// moved into the grid one by one, so the peak stays near the final spans' size.
fn bands() -> u32 {
    rayon::current_num_threads().max(1) as u32 * 16
}

/// Rasterizes in `nbands` bands of rows; the spans do not depend on `nbands`.
#[allow(clippy::too_many_arguments)]
fn rasterize(
    tris: &[Triangle],
    objects: &[u32],
    facets: Option<&Facets>,
    extent: Vec3,
    params: &VoxelParams,
    origin: DVec3,
    views: Views,
    nbands: u32,
) -> (Option<Voxels>, Option<Voxels>) {
    let cs = params.cell;
    let ch = params.cell_height;
    let nx = ((extent.x / cs).ceil() as u32).max(1);
    let nz = ((extent.z / cs).ceil() as u32).max(1);
    let inv = 1.0 / cs;
    // Row range per triangle, computed once for band selection.
    // Row range and normal per triangle, computed once (bands and grids read them).
    let (rows, normals): (Vec<(u32, u32)>, Vec<Option<Vec3>>) = tris
        .par_iter()
        .map(|t| (tri_rows(t, inv, nz), unit_normal(t)))
        .unzip();
    let units = units(facets, &rows);
    let nbands = nbands.min(nz).max(1);
    let per = nz.div_ceil(nbands);
    // Each band flattened as soon as it is rasterized, its pools dropped: per view, its
    // spans and the count of each column.
    type Part = (Vec<Span>, Vec<u32>);
    type Flat = Option<Part>;
    let flat = |band: Option<Band>| -> Flat {
        let band = band?;
        let mut spans = Vec::with_capacity(band.live());
        let mut counts = Vec::with_capacity(band.heads.len());
        for col in 0..band.heads.len() {
            counts.push(band.column_spans(col, &mut spans) as u32);
        }
        Some((spans, counts))
    };
    let parts: Vec<(u32, Flat, Flat)> = (0..nbands)
        .into_par_iter()
        .filter_map(|b| {
            let z0 = b * per;
            let z1 = ((b + 1) * per).min(nz);
            if z0 >= z1 {
                return None;
            }
            let mut bands = Bands::new((z0, z1), (0, nx), nx, cs, ch, views, extent.y);
            for &(i, len, (r0, r1)) in &units {
                if r1 < z0 || r0 >= z1 {
                    continue;
                }
                let rows = (r0.max(z0), r1.min(z1 - 1));
                let (i, len) = (i as usize, len as usize);
                let ids = (objects[i], i as u32);
                let (t, n) = (&tris[i..i + len], &normals[i..i + len]);
                let outline = facets.and_then(|f| f.outline(i, t));
                rasterize_unit(&mut bands, t, n, outline, ids, rows, (0, nx - 1), cs, ch);
            }
            let up = flat(bands.up);
            let down = flat(bands.down);
            Some((z0, up, down))
        })
        .collect();
    let (ups, downs): (Vec<_>, Vec<_>) = parts
        .into_iter()
        .map(|(z0, u, d)| ((z0, u), (z0, d)))
        .unzip();
    let grid = |parts: Vec<(u32, Flat)>, mirror_height: Option<f32>| -> Option<Voxels> {
        let parts: Vec<(u32, Part)> = parts
            .into_iter()
            .map(|(z0, f)| f.map(|f| (z0, f)))
            .collect::<Option<_>>()?;
        let total: usize = parts.iter().map(|p| p.1.0.len()).sum();
        let mut columns = Vec::with_capacity((nx * nz) as usize + 1);
        let mut spans = Vec::with_capacity(total);
        let mut span_column = Vec::with_capacity(total);
        columns.push(0u32);
        for (z0, (s, counts)) in parts {
            let base = z0 as usize * nx as usize;
            for (i, &n) in counts.iter().enumerate() {
                let last = *columns.last().unwrap();
                columns.push(last + n);
                span_column.extend(std::iter::repeat_n((base + i) as u32, n as usize));
            }
            spans.extend(s);
        }
        debug_assert_eq!(columns.len(), (nx * nz) as usize + 1);
        Some(Voxels {
            origin,
            mirror_height,
            cell: cs,
            cell_height: ch,
            nx,
            nz,
            ends: columns[1..].to_vec(),
            columns,
            spans,
            span_column,
            normals: normals
                .par_iter()
                .map(|n| mirrored(n.unwrap_or(Vec3::NEG_Y), mirror_height.is_some()))
                .collect(),
        })
    };
    let up = views.up.then(|| grid(ups, None)).flatten();
    let down = views.down.then(|| grid(downs, Some(extent.y))).flatten();
    (up, down)
}

/// A band of rows being rasterized, for each view asked for: its columns x0..x0 + w of
/// rows z0..z1 (a window's, not the grid's whole rows: a drag step allocates only what it
/// rasterizes).
struct Bands {
    z0: u32,
    z1: u32,
    x0: u32,
    w: u32,
    /// The grid's width.
    nx: u32,
    /// The mirrored view's y is this less the scene's.
    mirror_height: f32,
    up: Option<Band>,
    down: Option<Band>,
}

impl Bands {
    /// Rows `z0..z1`, columns `x0..x1` of an `nx`-wide grid.
    #[allow(clippy::too_many_arguments)]
    fn new(
        (z0, z1): (u32, u32),
        (x0, x1): (u32, u32),
        nx: u32,
        cs: f32,
        ch: f32,
        views: Views,
        mirror_height: f32,
    ) -> Bands {
        let w = x1 - x0;
        let columns = (w * (z1 - z0)) as usize;
        let band = |on: bool| on.then(|| Band::new(columns, cs, ch));
        Bands {
            z0,
            z1,
            x0,
            w,
            nx,
            mirror_height,
            up: band(views.up),
            down: band(views.down),
        }
    }

    /// The band's index of the grid's column (x, z).
    #[inline]
    fn column(&self, x: u32, z: u32) -> usize {
        ((z - self.z0) * self.w + (x - self.x0)) as usize
    }

    fn view(&self, mirror: bool) -> &Band {
        if mirror { &self.down } else { &self.up }
            .as_ref()
            .expect("rasterized for the views of the grids given")
    }
}

/// The unit normal the rasterizer gives triangle `t` (as it sees it, after
/// [`behind_its_face`]); `None` for a degenerate one, which it skips.
fn unit_normal(t: &Triangle) -> Option<Vec3> {
    let n = (t[1] - t[0]).cross(t[2] - t[0]);
    let len = n.length();
    (len > 0.0 && len.is_finite()).then(|| n / len)
}

/// `n` as the mirrored grid sees it, when `mirror`.
#[inline]
fn mirrored(n: Vec3, mirror: bool) -> Vec3 {
    if mirror { Vec3::new(n.x, -n.y, n.z) } else { n }
}

/// Rasterizes one unit of the scene: a triangle, or a facet (a run of coplanar triangles
/// whose union is convex, [`crate::scene::facets`]) as one polygon. `tris` are the unit's
/// triangles (as the rasterizer sees them), `normals` theirs ([`unit_normal`]), `outline`
/// a facet's, `face` the first triangle's place in the scene: a facet's spans name its first
/// triangle, whose normal is the facet's. A facet whose first triangle has no normal is
/// rasterized triangle by triangle.
#[allow(clippy::too_many_arguments)]
fn rasterize_unit(
    bands: &mut Bands,
    tris: &[Triangle],
    normals: &[Option<Vec3>],
    outline: Option<([Vec3; FACET_MAX], usize)>,
    (object, face): (u32, u32),
    (r0, r1): (u32, u32),
    cols: (u32, u32),
    cs: f32,
    ch: f32,
) {
    if tris.len() > 1
        && let Some(n) = normals[0]
        && let Some((corners, k)) = outline
    {
        let poly = Poly::from_corners(&corners[..k]);
        rasterize_piece(bands, &poly, n, (object, face), (r0, r1), cols, cs, ch);
        return;
    }
    let inv = 1.0 / cs;
    for (k, (t, n)) in tris.iter().zip(normals).enumerate() {
        let Some(n) = *n else {
            continue;
        };
        // A facet's rows are its triangles' together: each keeps to its own.
        let rows = if tris.len() > 1 {
            let (a, b) = tri_rows(t, inv, u32::MAX);
            (a.max(r0), b.min(r1))
        } else {
            (r0, r1)
        };
        if rows.0 > rows.1 {
            continue;
        }
        let poly = Poly::from_tri(t);
        rasterize_piece(
            bands,
            &poly,
            n,
            (object, face + k as u32),
            rows,
            cols,
            cs,
            ch,
        );
    }
}

/// Rasterizes the convex polygon `poly` (a triangle or a facet) of unit normal `n` into
/// rows `r0..=r1`, columns `xa..=xb`.
#[allow(clippy::too_many_arguments)]
fn rasterize_piece<const N: usize>(
    bands: &mut Bands,
    poly: &Poly<N>,
    n: Vec3,
    (object, face): (u32, u32),
    (r0, r1): (u32, u32),
    (xa, xb): (u32, u32),
    cs: f32,
    ch: f32,
) {
    let p0 = poly.v[0];
    let vertical = n.y.abs() < 1e-3;
    let up_facing = facing(n);
    let inv = 1.0 / cs;
    let nx = bands.nx;
    let max_level = MAX_LEVELS as f32;
    // Height of the triangle's plane at a point, clamped to the piece's range.
    let plane_h = |x: f32, z: f32, lo: f32, hi: f32| -> f32 {
        if vertical {
            hi
        } else {
            let h = p0.y - (n.x * (x - p0.x) + n.z * (z - p0.z)) / n.y;
            h.clamp(lo, hi)
        }
    };
    // A piece of cell (x, z) from ylo to yhi: whether it covers the cell's centre, and its
    // extent in the cell.
    let put = |bands: &mut Bands, x: u32, z: u32, (ylo, yhi): (f32, f32), centred, ext| {
        let cx = (x as f32 + 0.5) * cs;
        let cz = (z as f32 + 0.5) * cs;
        let height = plane_h(cx, cz, ylo, yhi);
        let col = bands.column(x, z);
        if let Some(band) = bands.up.as_mut() {
            let top = Top {
                level: level_ceil(yhi / ch, max_level),
                height,
                facing: up_facing,
                object,
                face,
                centred,
            };
            band.add(col, level_floor(ylo / ch, max_level), top, ext);
        }
        if let Some(band) = bands.down.as_mut() {
            // Mirrored, the piece's bottom is its top, and a wall's top its lowest point.
            let m = bands.mirror_height;
            let top = Top {
                level: level_ceil((m - ylo) / ch, max_level),
                height: if vertical { m - ylo } else { m - height },
                // Mirrored, a face turns the other way (the thresholds are symmetric).
                facing: -up_facing,
                object,
                face,
                centred,
            };
            band.add(col, level_floor((m - yhi) / ch, max_level), top, ext);
        }
    };
    let add = |bands: &mut Bands, x: u32, z: u32, piece: &Poly<N>| {
        let (lo, hi) = piece.bounds();
        let cx = (x as f32 + 0.5) * cs;
        let cz = (z as f32 + 0.5) * cs;
        let ext = Ext::new(
            lo.x * inv - x as f32,
            hi.x * inv - x as f32,
            lo.z * inv - z as f32,
            hi.z * inv - z as f32,
        );
        let centred = !vertical && piece.contains_xz(cx, cz);
        put(bands, x, z, (lo.y, hi.y), centred, ext);
    };
    let (lo, hi) = poly.ground_box();
    let c0 = cell_floor(lo.x * inv).min(nx - 1);
    let c1 = cell_floor(hi.x * inv).min(nx - 1);
    let (zlo, zhi) = (lo.y, hi.y);
    // Rows of the whole triangle in the grid, not clamped to the band: a triangle crossing
    // the band's last row border is not in one cell, wherever the bands are cut.
    let whole_z0 = cell_floor(zlo * inv);
    let whole_z1 = cell_floor(zhi * inv);
    // Fast path: the whole triangle lies in one cell (typical for detailed machine meshes).
    if c0 == c1 && whole_z0 == whole_z1 && r0 == r1 {
        if (xa..=xb).contains(&c0) {
            add(bands, c0, r0, poly);
        }
        return;
    }
    // A piece thinner than this is only a touching edge of a non-vertical triangle.
    let thin = cs * 1e-4;
    // Cells wholly inside a large triangle or facet (floors, ramps) skip clipping: their
    // piece is the cell square on the plane. The polygon is convex, so a grid line z = const
    // meets it in one stretch of x, found once a line; a corner is inside when it lies on
    // its line's stretch.
    let v = &poly.v[..poly.n];
    let stretch = |z: f32| -> (f64, f64) {
        let z = z as f64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..v.len() {
            let (a, b) = (v[k], v[(k + 1) % v.len()]);
            let (az, bz) = (a.z as f64, b.z as f64);
            if z < az.min(bz) || z > az.max(bz) {
                continue;
            }
            let (ax, bx) = (a.x as f64, b.x as f64);
            let (x0, x1) = if az == bz {
                (ax.min(bx), ax.max(bx))
            } else {
                let x = ax + (bx - ax) * ((z - az) / (bz - az));
                (x, x)
            };
            lo = lo.min(x0);
            hi = hi.max(x1);
        }
        (lo, hi)
    };
    let plane_y = |x: f32, z: f32| p0.y - (n.x * (x - p0.x) + n.z * (z - p0.z)) / n.y;
    for z in r0..=r1 {
        let zs = z as f32 * cs;
        let row = poly.slab(2, zs, zs + cs);
        if row.n < 3 {
            continue;
        }
        let (rx0, rx1) = row.range(0);
        let (rz0, rz1) = row.range(2);
        if !vertical && rz1 - rz0 < thin {
            continue;
        }
        let a = cell_floor(rx0 * inv).min(nx - 1);
        let b = cell_floor(rx1 * inv).min(nx - 1);
        // Only the columns asked for (a window being rasterized again).
        let (first, last) = (a.max(xa), b.min(xb));
        // Whether the corners on the row's two lines are inside, each once for the two cells
        // that share it (left to right: the right corners of one cell are the next one's left).
        let lines = if vertical {
            [(f64::INFINITY, f64::NEG_INFINITY); 2]
        } else {
            [stretch(zs), stretch(zs + cs)]
        };
        let corner = |x: u32| {
            let xs = (x as f32 * cs) as f64;
            lines.iter().all(|&(lo, hi)| lo <= xs && xs <= hi)
        };
        let mut left = first <= last && corner(first);
        for x in first..=last {
            let xs = x as f32 * cs;
            let right = corner(x + 1);
            let whole = left && right;
            left = right;
            if whole {
                // The cell square on the plane: it covers the centre and the whole cell
                // (what `add` finds for it, without building the polygon).
                let ys = [(xs, zs), (xs + cs, zs), (xs + cs, zs + cs), (xs, zs + cs)]
                    .map(|(px, pz)| plane_y(px, pz));
                let ylo = ys.into_iter().fold(f32::INFINITY, f32::min);
                let yhi = ys.into_iter().fold(f32::NEG_INFINITY, f32::max);
                put(bands, x, z, (ylo, yhi), true, Ext(FULL_EXTENT));
                continue;
            }
            let cell = if a == b {
                row
            } else {
                row.slab(0, xs, xs + cs)
            };
            if cell.n < 3 {
                continue;
            }
            if !vertical {
                let (px0, px1) = cell.range(0);
                if px1 - px0 < thin {
                    continue;
                }
            }
            add(bands, x, z, &cell);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A slab cut in one pass is the triangle clipped at one plane and then the other:
        /// the same corners in the same order, up to rounding.
        #[test]
        fn a_slab_is_two_clips(
            tri in prop::array::uniform3((-5.0f32..5.0, -5.0f32..5.0, -5.0f32..5.0)),
            axis in prop::sample::select(vec![0usize, 2]),
            lo in -6.0f32..6.0,
            width in 0.0f32..4.0,
            then in -6.0f32..6.0,
        ) {
            let t = tri.map(|(x, y, z)| Vec3::new(x, y, z));
            // The triangle and, as the rasterizer cuts rows before cells, a row of it.
            let row = Poly::from_tri(&t).slab(2 - axis, then, then + 1.0);
            for poly in [Poly::from_tri(&t), row] {
                let one = poly.slab(axis, lo, lo + width);
                let two = poly.clip(axis, lo, 1.0).clip(axis, lo + width, -1.0);
                prop_assert_eq!(one.n, two.n);
                for (a, b) in one.v[..one.n].iter().zip(&two.v[..two.n]) {
                    prop_assert!((*a - *b).abs().max_element() < 1e-4, "{a} vs {b}");
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Where the bands of rows are cut changes nothing: triangles crossing a band's border
        /// give the same spans as inside one band.
        #[test]
        fn the_spans_do_not_depend_on_the_bands(
            tris in prop::collection::vec(
                prop::array::uniform3((0.0f32..3.0, 0.0f32..2.0, 0.0f32..3.0)), 1..40),
            nbands in 2u32..40,
        ) {
            let tris: Vec<Triangle> = tris
                .iter()
                .map(|t| t.map(|(x, y, z)| Vec3::new(x, y, z)))
                .collect();
            let objects = vec![0; tris.len()];
            let params = VoxelParams { cell: 0.1, cell_height: 0.05 };
            let extent = Vec3::new(3.0, 2.0, 3.0);
            let views = Views::BOTH;
            let one = rasterize(&tris, &objects, None, extent, &params, DVec3::ZERO, views, 1);
            let many = rasterize(&tris, &objects, None, extent, &params, DVec3::ZERO, views, nbands);
            for (one, many) in [(one.0, many.0), (one.1, many.1)] {
                let (one, many) = (one.unwrap(), many.unwrap());
                prop_assert_eq!(&one.columns, &many.columns);
                for (a, b) in one.spans.iter().zip(&many.spans) {
                    prop_assert_eq!(
                        (a.bottom, a.top, a.height.to_bits(), a.face, a.extent),
                        (b.bottom, b.top, b.height.to_bits(), b.face, b.extent)
                    );
                }
            }
        }

        /// However objects move (taken out of the buckets while they move, filed back when
        /// another one moves), `near` lists every triangle whose ground box meets the box
        /// asked for, once each and in scene order.
        #[test]
        fn the_grid_lists_every_triangle_near_a_box_after_moves(
            tris in prop::collection::vec(
                prop::array::uniform3((0.0f32..20.0, 0.0f32..2.0, 0.0f32..20.0)), 4..60),
            moves in prop::collection::vec((0usize..4, -6.0f32..6.0, -6.0f32..6.0), 1..8),
            boxes in prop::collection::vec((0.0f32..20.0, 0.0f32..20.0, 0.0f32..6.0), 1..6),
        ) {
            let mut tris: Vec<Triangle> = tris
                .iter()
                .map(|t| t.map(|(x, y, z)| Vec3::new(x, y, z)))
                .collect();
            // Four objects holding consecutive ranges.
            let n = tris.len();
            let ranges: Vec<Range<usize>> =
                (0..4).map(|k| k * n / 4..(k + 1) * n / 4).collect();
            let scene = Scene {
                triangles: tris.clone(),
                ..Scene::default()
            };
            let mut grid = TriangleGrid::new(&scene);
            for (k, dx, dz) in moves {
                let r = ranges[k].clone();
                grid.take_out(r.clone(), &tris[r.clone()]);
                for t in &mut tris[r.clone()] {
                    for p in t.iter_mut() {
                        // Kept inside the grid, as the local updates keep the extent.
                        p.x = (p.x + dx).clamp(0.0, 20.0);
                        p.z = (p.z + dz).clamp(0.0, 20.0);
                    }
                }
                grid.moved_to(r.clone(), ground_bounds(&tris[r.clone()]));
                grid.settle(&[r], &tris);
                for &(x, z, w) in &boxes {
                    let (lo, hi) = (glam::Vec2::new(x, z), glam::Vec2::new(x + w, z + w));
                    let got = grid.near(lo, hi);
                    prop_assert!(got.windows(2).all(|p| p[0] < p[1]), "not in scene order");
                    for (i, t) in tris.iter().enumerate() {
                        let (a, b) = ground_box(t);
                        if a.cmple(hi).all() && b.cmpge(lo).all() {
                            prop_assert!(got.contains(&(i as u32)), "triangle {} missed", i);
                        }
                    }
                }
            }
        }

        /// The mirrored view (made from the same clipped pieces) holds the same solids as
        /// the upright one, turned upside down: every run of one lies in a run of the
        /// other, to a level at each end.
        #[test]
        fn the_mirror_sees_the_same_solids(
            tris in prop::collection::vec(
                prop::array::uniform3((0.0f32..3.0, 0.0f32..2.0, 0.0f32..3.0)), 1..30),
        ) {
            let tris: Vec<Triangle> = tris
                .iter()
                .map(|t| t.map(|(x, y, z)| Vec3::new(x, y, z)))
                .collect();
            let objects = vec![0; tris.len()];
            let params = VoxelParams { cell: 0.1, cell_height: 0.05 };
            let extent = Vec3::new(3.0, 2.0, 3.0);
            let (up, down) =
                rasterize(&tris, &objects, None, extent, &params, DVec3::ZERO, Views::BOTH, 4);
            let (up, down) = (up.unwrap(), down.unwrap());
            prop_assert_eq!(down.mirror_height, Some(2.0));
            // Levels of `from` runs, seen upside down in `to`'s levels.
            let top = 2.0 / params.cell_height;
            let covered = |from: &Voxels, to: &Voxels, c: usize| {
                from.column_spans(c).all(|i| {
                    let s = &from.spans[i];
                    let (lo, hi) = (top - s.top as f32, top - s.bottom as f32);
                    to.column_spans(c).any(|j| {
                        let t = &to.spans[j];
                        t.bottom as f32 <= lo + 1.0 && t.top as f32 >= hi - 1.0
                    })
                })
            };
            for c in 0..up.columns.len() - 1 {
                prop_assert!(covered(&up, &down, c), "column {}: upright run not mirrored", c);
                prop_assert!(covered(&down, &up, c), "column {}: mirrored run not upright", c);
            }
        }
    }
}
