//! Framed 3D rectangles (paper 4.2): the driving surface cut into axis-aligned planar
//! rectangles, each with its frame (border cells) and portals to its neighbours.
//!
//! A rectangle's cells are all on the surface, pairwise linked and on one plane (flat, or a
//! constant slope), so a straight segment inside it stays on the surface.

use crate::surface::{DrivingSurface, NO_COMP, NONE, SURFACE_TILE, tile_of};
use crate::voxel::Voxels;
use glam::Vec3;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramedRect {
    /// Cell range, `x0..x1` by `z0..z1` (exclusive ends).
    pub x0: u32,
    pub z0: u32,
    pub x1: u32,
    pub z1: u32,
    /// Surface height at the centre of cell (x0, z0), local metres.
    pub h0: f32,
    /// Height change per cell along x and z.
    pub gx: f32,
    pub gz: f32,
}

impl FramedRect {
    pub fn cells(&self) -> u64 {
        (self.x1 - self.x0) as u64 * (self.z1 - self.z0) as u64
    }

    /// Surface height at a point given in cell units (cell centres at k + 0.5).
    pub fn height_at(&self, cx: f32, cz: f32) -> f32 {
        self.h0 + self.gx * (cx - self.x0 as f32 - 0.5) + self.gz * (cz - self.z0 as f32 - 0.5)
    }

    /// The frame: the border cells of the rectangle, each once.
    pub fn frame(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let (x0, x1, z0, z1) = (self.x0, self.x1, self.z0, self.z1);
        let top = (x0..x1).map(move |x| (x, z0));
        let bottom = (x0..x1)
            .filter(move |_| z1 - z0 > 1)
            .map(move |x| (x, z1 - 1));
        let sides = (z0 + 1..z1.saturating_sub(1)).flat_map(move |z| {
            let l = std::iter::once((x0, z));
            let r = std::iter::once((x1 - 1, z)).filter(move |_| x1 - x0 > 1);
            l.chain(r)
        });
        top.chain(bottom).chain(sides)
    }

    /// Local 3D corners of the rectangle's outline (cell edges), in order.
    pub fn outline(&self, cell: f32) -> [Vec3; 4] {
        let c = |x: u32, z: u32| {
            let h = self.height_at(x as f32, z as f32);
            Vec3::new(x as f32 * cell, h, z as f32 * cell)
        };
        [
            c(self.x0, self.z0),
            c(self.x1, self.z0),
            c(self.x1, self.z1),
            c(self.x0, self.z1),
        ]
    }
}

/// A shared border between two rectangles: cells `lo..hi` along side `side` of `from`
/// (side = direction index: 0 -x, 1 +z, 2 +x, 3 -z) step into `to`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Portal {
    pub from: u32,
    pub to: u32,
    pub side: u8,
    pub lo: u32,
    pub hi: u32,
}

/// Which rectangle holds each span: rectangles never cross a surface tile's border, so a
/// span's rectangle is found through its tile, and an edit renumbers a few tiles.
#[derive(Debug, Clone, Default)]
pub struct RectIndex {
    /// Per span: its rectangle's number within its tile, `NONE` off the rectangles.
    pub span_local: Arc<Vec<u32>>,
    /// Per tile: the number of each of its rectangles in the list, `NONE` for those off
    /// the surface (components the flood did not reach).
    pub tile_map: Arc<Vec<Vec<u32>>>,
    pub tiles_x: u32,
}

impl RectIndex {
    /// The rectangle holding span `s`, `NONE` off the surface.
    #[inline]
    pub fn rect_of(&self, vox: &Voxels, s: usize) -> u32 {
        let k = match self.span_local.get(s) {
            Some(&k) if k != NONE => k,
            _ => return NONE,
        };
        let t = tile_of(vox, self.tiles_x, vox.span_column[s] as usize);
        self.tile_map[t][k as usize]
    }

    /// [`RectIndex::rect_of`] for a span whose column (x, z) is known: no division.
    #[inline]
    pub fn rect_at(&self, s: u32, x: u32, z: u32) -> u32 {
        let k = match self.span_local.get(s as usize) {
            Some(&k) if k != NONE => k,
            _ => return NONE,
        };
        let t = (z / SURFACE_TILE) * self.tiles_x + x / SURFACE_TILE;
        self.tile_map[t as usize][k as usize]
    }
}

/// One tile's rectangles, kept between edits.
#[derive(Debug, Clone, Default)]
pub struct RectTile {
    /// The surface tile's version these were cut from; 0 before any.
    pub version: u64,
    pub rects: Vec<FramedRect>,
    pub rule: Vec<u16>,
    /// Component (within the tile) of each rectangle.
    pub comp: Vec<u16>,
    /// Span at each rectangle's (x0, z0) cell.
    pub corner: Vec<u32>,
    /// Portals leaving them: (rectangle, tile entered, its rectangle there, side, lo, hi).
    pub portals: Vec<(u32, u32, u32, u8, u32, u32)>,
    /// Versions of this tile and its four neighbours the portals were found with.
    pub portal_versions: [u64; 5],
}

#[derive(Debug, Clone, Default)]
pub struct FramedRects {
    /// The rectangles on the surface, tile by tile in raster order.
    pub rects: Vec<FramedRect>,
    pub index: RectIndex,
    pub portals: Vec<Portal>,
    /// Portals leaving rectangle r: `portals[portal_index[r]..portal_index[r + 1]]`.
    pub portal_index: Vec<u32>,
    /// Per rectangle, its lane rule (an index into the surface's `lanes.rules`): a rectangle
    /// never straddles a lane's border.
    pub rect_rule: Vec<u16>,
    /// The surface's lane rules.
    pub rules: Vec<crate::zone::LaneRule>,
    /// Per surface tile, its rectangles (for updates).
    pub tiles: Vec<RectTile>,
}

impl FramedRects {
    pub fn neighbours(&self, r: usize) -> &[Portal] {
        &self.portals[self.portal_index[r] as usize..self.portal_index[r + 1] as usize]
    }

    /// The rectangle holding span `s`, `NONE` off the surface.
    pub fn rect_of(&self, vox: &Voxels, s: usize) -> u32 {
        self.index.rect_of(vox, s)
    }
}

/// Height tolerance for "on the same plane" (m).
pub(crate) const PLANE_TOL: f32 = 0.004;
/// Normals closer than ~1° count as the same plane.
const NORMAL_DOT: f32 = 0.99985;

fn gradient(n: Vec3, cell: f32) -> (f32, f32) {
    let snap = |g: f32| if g.abs() < 1e-6 { 0.0 } else { g };
    (snap(-n.x / n.y * cell), snap(-n.z / n.y * cell))
}

/// The rectangles of a driving surface, cut tile by tile.
pub fn framed_rects(vox: &Voxels, surf: &DrivingSurface) -> FramedRects {
    let mut r = FramedRects::default();
    r.update(vox, surf);
    r
}

impl FramedRects {
    /// Room for `extra` more spans in the span table (see [`DrivingSurface::reserve_spans`]).
    pub fn reserve_spans(&mut self, extra: usize) {
        Arc::make_mut(&mut self.index.span_local).reserve(extra);
    }

    /// Brings the rectangles up to date with `surf`: tiles whose surface changed are cut
    /// again, portals are found again around them, and the list is renumbered. Equals
    /// [`framed_rects`] on the same surface.
    pub fn update(&mut self, vox: &Voxels, surf: &DrivingSurface) {
        let tiling = &surf.tiling;
        let nt = tiling.tiles.len();
        self.tiles.resize(nt, RectTile::default());
        let n = vox.spans.len();
        let span_local = Arc::make_mut(&mut self.index.span_local);
        span_local.resize(n, NONE);
        let version = |t: usize| tiling.tiles[t].version;
        let mut cut = Vec::new();
        for t in 0..nt {
            if self.tiles[t].version != version(t) {
                cut.push(t);
            }
        }
        for &t in &cut {
            self.tiles[t] = cut_tile(vox, surf, t, span_local);
        }
        let tx = tiling.tiles_x as usize;
        let around = |t: usize| {
            let (x, z) = (t % tx, t / tx);
            let nz = nt / tx.max(1);
            let v = |ok: bool, u: usize| if ok { version(u) } else { 0 };
            [
                version(t),
                v(x > 0, t.wrapping_sub(1)),
                v(x + 1 < tx, t + 1),
                v(z > 0, t.wrapping_sub(tx)),
                v(z + 1 < nz, t + tx),
            ]
        };
        for t in 0..nt {
            let a = around(t);
            if self.tiles[t].portal_versions != a {
                let p = tile_portals(vox, surf, &self.tiles[t], span_local);
                self.tiles[t].portals = p;
                self.tiles[t].portal_versions = a;
            }
        }
        // Number the rectangles the flood reached, tile by tile.
        let mut rects = Vec::new();
        let mut rect_rule = Vec::new();
        let tile_map: Vec<Vec<u32>> = (0..nt)
            .map(|t| {
                let rt = &self.tiles[t];
                let reached = tiling.comp_reached.get(t);
                (0..rt.rects.len())
                    .map(|k| {
                        let on = reached
                            .and_then(|r| r.get(rt.comp[k] as usize))
                            .copied()
                            .unwrap_or(false);
                        if on {
                            rects.push(rt.rects[k]);
                            rect_rule.push(rt.rule[k]);
                            (rects.len() - 1) as u32
                        } else {
                            NONE
                        }
                    })
                    .collect()
            })
            .collect();
        // In rectangle order: tiles in order, each tile's portals by its rectangles.
        let mut portals = Vec::new();
        let mut portal_index = vec![0u32; rects.len() + 1];
        for (t, rt) in self.tiles.iter().enumerate() {
            for &(from, u, to, side, lo, hi) in &rt.portals {
                let a = tile_map[t][from as usize];
                let b = tile_map[u as usize][to as usize];
                if a == NONE || b == NONE {
                    continue;
                }
                portal_index[a as usize + 1] += 1;
                portals.push(Portal {
                    from: a,
                    to: b,
                    side,
                    lo,
                    hi,
                });
            }
        }
        for r in 0..rects.len() {
            portal_index[r + 1] += portal_index[r];
        }
        self.rects = rects;
        self.rect_rule = rect_rule;
        self.rules = surf.lanes.rules.clone();
        self.index.tile_map = Arc::new(tile_map);
        self.index.tiles_x = tiling.tiles_x;
        self.portals = portals;
        self.portal_index = portal_index;
    }
}

/// Greedy maximal rectangles in tile `t`: from each usable span not yet taken, in raster
/// order, grow along +x while the plane holds, then add whole rows along +z while every
/// cell still fits, never beyond the tile.
fn cut_tile(vox: &Voxels, surf: &DrivingSurface, t: usize, span_local: &mut [u32]) -> RectTile {
    let tiling = &surf.tiling;
    let state = &tiling.tiles[t];
    let (tx, tz) = (t as u32 % tiling.tiles_x, t as u32 / tiling.tiles_x);
    let core = [
        tx * SURFACE_TILE,
        ((tx + 1) * SURFACE_TILE).min(vox.nx),
        tz * SURFACE_TILE,
        ((tz + 1) * SURFACE_TILE).min(vox.nz),
    ];
    let mut out = RectTile {
        version: state.version,
        portal_versions: [u64::MAX; 5],
        ..RectTile::default()
    };
    for z in core[2]..core[3] {
        for x in core[0]..core[1] {
            for s in vox.column_spans(vox.column_index(x, z)) {
                span_local[s] = NONE;
            }
        }
    }
    if !state.computed {
        return out;
    }
    let links = &tiling.walk;
    let comp = &tiling.comp;
    let inside = |s: u32| {
        let c = vox.span_column[s as usize];
        let (x, z) = (c % vox.nx, c / vox.nx);
        x >= core[0] && x < core[1] && z >= core[2] && z < core[3]
    };
    for z in core[2]..core[3] {
        for x0 in core[0]..core[1] {
            for s in vox.column_spans(vox.column_index(x0, z)) {
                if comp[s] == NO_COMP || span_local[s] != NONE {
                    continue;
                }
                let sp = vox.spans[s];
                let normal = vox.normal(s);
                let (gx, gz) = gradient(normal, vox.cell);
                let rule = surf.lanes.rule(s);
                let fits = |t: u32, i: u32, k: u32, span_local: &[u32]| -> bool {
                    if t == NONE
                        || comp[t as usize] == NO_COMP
                        || span_local[t as usize] != NONE
                        || !inside(t)
                        || surf.lanes.rule(t as usize) != rule
                    {
                        return false;
                    }
                    let ts = &vox.spans[t as usize];
                    let expect = sp.height + gx * i as f32 + gz * k as f32;
                    (ts.height - expect).abs() <= PLANE_TOL
                        && vox.normal(t as usize).dot(normal) >= NORMAL_DOT
                };
                let id = out.rects.len() as u32;
                // Row along +x.
                let mut row = vec![s as u32];
                span_local[s] = id;
                loop {
                    let t = links.get(vox, *row.last().unwrap() as usize, 2);
                    if !fits(t, row.len() as u32, 0, span_local) {
                        break;
                    }
                    span_local[t as usize] = id;
                    row.push(t);
                }
                let w = row.len();
                // Further rows along +z: each cell must link up from the row below and across.
                let mut depth = 1u32;
                let mut prev = row;
                loop {
                    let mut next = Vec::with_capacity(w);
                    let mut ok = true;
                    for (i, &p) in prev.iter().enumerate() {
                        let t = links.get(vox, p as usize, 1);
                        if !fits(t, i as u32, depth, span_local) {
                            ok = false;
                            break;
                        }
                        if i > 0 && links.get(vox, next[i - 1] as usize, 2) != t {
                            ok = false;
                            break;
                        }
                        next.push(t);
                    }
                    if !ok {
                        break;
                    }
                    for &t in &next {
                        span_local[t as usize] = id;
                    }
                    depth += 1;
                    prev = next;
                }
                out.rule.push(rule);
                out.comp.push(comp[s]);
                out.rects.push(FramedRect {
                    x0,
                    z0: z,
                    x1: x0 + w as u32,
                    z1: z + depth,
                    h0: sp.height,
                    gx,
                    gz,
                });
                // The corner span of each rectangle, to walk its frame from.
                out.corner.push(s as u32);
            }
        }
    }
    out
}

/// Walks each rectangle's four sides and groups border cells by the rectangle they step
/// into (in this tile or the next).
fn tile_portals(
    vox: &Voxels,
    surf: &DrivingSurface,
    rt: &RectTile,
    span_local: &[u32],
) -> Vec<(u32, u32, u32, u8, u32, u32)> {
    let tiling = &surf.tiling;
    let links = &tiling.walk;
    let comp = &tiling.comp;
    let mut portals = Vec::new();
    for (r, rc) in rt.rects.iter().enumerate() {
        let walk = |mut s: u32, dir: usize, steps: u32| {
            for _ in 0..steps {
                s = links.get(vox, s as usize, dir);
            }
            s
        };
        let w = rc.x1 - rc.x0;
        let h = rc.z1 - rc.z0;
        let c00 = rt.corner[r];
        // (side, start span, direction to walk along the side, length, coordinate of start)
        let sides = [
            (0usize, c00, 1usize, h, rc.z0),
            (3, c00, 2, w, rc.x0),
            (2, walk(c00, 2, w - 1), 1, h, rc.z0),
            (1, walk(c00, 1, h - 1), 2, w, rc.x0),
        ];
        for (side, start, along, len, coord0) in sides {
            let mut s = start;
            let mut run: Option<(u32, u32, u32, u8, u32, u32)> = None;
            for i in 0..len {
                let out = links.get(vox, s as usize, side);
                let to = if out == NONE || comp[out as usize] == NO_COMP {
                    None
                } else {
                    let u = tile_of(vox, tiling.tiles_x, vox.span_column[out as usize] as usize);
                    let k = span_local[out as usize];
                    (k != NONE).then_some((u as u32, k))
                };
                let pos = coord0 + i;
                match (&mut run, to) {
                    (Some(p), Some((u, k))) if (p.1, p.2) == (u, k) => p.5 = pos + 1,
                    _ => {
                        if let Some(p) = run.take() {
                            portals.push(p);
                        }
                        if let Some((u, k)) = to {
                            run = Some((r as u32, u, k, side as u8, pos, pos + 1));
                        }
                    }
                }
                if i + 1 < len {
                    s = links.get(vox, s as usize, along);
                }
            }
            if let Some(p) = run.take() {
                portals.push(p);
            }
        }
    }
    portals
}
