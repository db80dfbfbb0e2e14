//! The driving surface tile by tile, so an edit recomputes only the tiles it can reach.
//!
//! The grid is cut into square tiles of [`SURFACE_TILE`] cells. Per tile, every result
//! depends only on the voxels of the tile and a halo around it (the clearance radius plus
//! the reach of links and border faces):
//! - the clearance field, propagated over the links inside the tile's window (the tile and
//!   its halo), keeps the spans of the tile that are at least the radius from every border;
//! - those *usable* spans split into components linked inside the tile;
//! - components of neighbouring tiles joined by a link form the graph the surface's flood
//!   runs on: the driving surface is every component reached from the seed's.
//!
//! Planning from scratch and updating after an edit run the same per-tile functions, so
//! an update equals planning the new scene from scratch: an edit dirties the tiles whose
//! window holds a changed column, those are computed again, and the flood over components
//! (a few per tile) is repeated, which is what catches connectivity changes such as a
//! docked truck joining a new region.

use super::*;
use crate::voxel::ColumnChange;

/// Side of a surface tile (cells); a multiple of the border tile [`TILE`].
pub const SURFACE_TILE: u32 = 32;
/// No component: the span is not usable.
pub const NO_COMP: u16 = u16::MAX;

/// What a tile's computation found, beyond the per-span tables.
#[derive(Debug, Clone, Default)]
pub struct TileState {
    pub computed: bool,
    /// Bumped whenever the tile is computed again: what the rectangles follow.
    pub version: u64,
    /// Components of usable spans linked inside the tile.
    pub comps: u16,
    /// Links from a usable span of the tile to a walkable span of another tile:
    /// (component, that tile, that span), sorted, so a component's links are one run:
    /// `out[out_start[c]..out_start[c + 1]]`.
    pub out: Vec<(u16, u32, u32)>,
    pub out_start: Vec<u32>,
    /// Reached spans in the tile.
    pub reached: u32,
}

/// Per span, the span it links to in each direction (-x, +z, +x, -z), kept as its place in
/// the neighbouring column: 8 bytes a span where span numbers took 16. A column holds at
/// most one span a level (65,535 levels), so every place fits below `NO_LINK`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Walk(Vec<[u16; 4]>);

const NO_LINK: u16 = u16::MAX;

impl Walk {
    fn new(n: usize) -> Walk {
        Walk(vec![[NO_LINK; 4]; n])
    }

    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }

    fn resize(&mut self, n: usize) {
        self.0.resize(n, [NO_LINK; 4]);
    }

    /// The columns next to span `s`'s column (-x, +z, +x, -z); only those a link leads to
    /// are in the grid.
    #[inline]
    fn next_columns(vox: &Voxels, s: usize) -> [usize; 4] {
        let c = vox.span_column[s] as usize;
        let nx = vox.nx as usize;
        [c.wrapping_sub(1), c + nx, c + 1, c.wrapping_sub(nx)]
    }

    /// The span `s` links to in direction `d`, `NONE` where none.
    #[inline]
    pub(crate) fn get(&self, vox: &Voxels, s: usize, d: usize) -> u32 {
        match self.0[s][d] {
            NO_LINK => NONE,
            k => vox.columns[Self::next_columns(vox, s)[d]] + k as u32,
        }
    }

    /// All four links of `s`.
    #[inline]
    pub(crate) fn all(&self, vox: &Voxels, s: usize) -> [u32; 4] {
        let k = self.0[s];
        let c = Self::next_columns(vox, s);
        let at = |d: usize| match k[d] {
            NO_LINK => NONE,
            k => vox.columns[c[d]] + k as u32,
        };
        [at(0), at(1), at(2), at(3)]
    }

    /// Place of the span `s` links to in direction `d` within its column, `None` where none.
    #[inline]
    fn place(&self, s: usize, d: usize) -> Option<u32> {
        match self.0[s][d] {
            NO_LINK => None,
            k => Some(k as u32),
        }
    }

    /// Span `s`'s links (span numbers) as places in the neighbouring columns.
    fn encode(vox: &Voxels, s: usize, links: [u32; 4]) -> [u16; 4] {
        let c = Self::next_columns(vox, s);
        let at = |d: usize| match links[d] {
            NONE => NO_LINK,
            j => (j - vox.columns[c[d]]) as u16,
        };
        [at(0), at(1), at(2), at(3)]
    }

    fn set(&mut self, vox: &Voxels, s: usize, links: [u32; 4]) {
        self.0[s] = Self::encode(vox, s, links);
    }

    /// Span `s`'s links kept where the partner links back.
    fn mutual(&self, vox: &Voxels, s: usize) -> [u16; 4] {
        let k = self.0[s];
        let c = Self::next_columns(vox, s);
        let me = (s as u32 - vox.columns[vox.span_column[s] as usize]) as u16;
        let at = |d: usize| {
            if k[d] == NO_LINK {
                return NO_LINK;
            }
            let j = vox.columns[c[d]] as usize + k[d] as usize;
            if self.0[j][(d + 2) % 4] == me {
                k[d]
            } else {
                NO_LINK
            }
        };
        [at(0), at(1), at(2), at(3)]
    }

    fn clear(&mut self, s: usize) {
        self.0[s] = [NO_LINK; 4];
    }
}

/// The per-class state behind a driving surface, kept so edits can update it locally.
#[derive(Debug, Clone, Default)]
pub struct Tiling {
    /// Per span: whether the class can stand there.
    pub(crate) stand: Vec<bool>,
    /// Per span: mutual links between walkable spans (`NONE` where none), valid in tiles
    /// whose links are computed.
    pub(crate) walk: Walk,
    /// Per span: its component in its tile, `NO_COMP` when not usable.
    pub(crate) comp: Vec<u16>,
    pub tiles_x: u32,
    pub tiles_z: u32,
    pub tiles: Vec<TileState>,
    pub(crate) links_done: Vec<bool>,
    /// Per tile: its spans hold their raw links at least (computed as the ring of tiles
    /// whose links were made mutual), so they need not be searched again.
    pub(crate) raw_done: Vec<bool>,
    /// Per tile, which of its components the flood reached.
    pub(crate) comp_reached: Vec<Vec<bool>>,
    /// Lane rule ids by the set of lanes holding a span.
    pub(crate) lane_ids: std::collections::HashMap<u64, u16>,
    /// Halo of a tile's window (cells).
    pub halo: u32,
    next_version: u64,
}

/// The columns of cell box `b`, row by row.
fn columns_in(vox: &Voxels, b: [u32; 4]) -> impl Iterator<Item = usize> + use<> {
    let nx = vox.nx as usize;
    (b[2]..b[3]).flat_map(move |z| (b[0]..b[1]).map(move |x| z as usize * nx + x as usize))
}

/// Tile of a column.
#[inline]
pub fn tile_of(vox: &Voxels, tiles_x: u32, c: usize) -> usize {
    let (x, z) = (c as u32 % vox.nx, c as u32 / vox.nx);
    ((z / SURFACE_TILE) * tiles_x + x / SURFACE_TILE) as usize
}

/// Cell range `[x0, x1, z0, z1]` of tile `t`, grown by `grow` and clipped to the grid.
fn tile_box(vox: &Voxels, tiles_x: u32, t: usize, grow: u32) -> [u32; 4] {
    let (tx, tz) = (t as u32 % tiles_x, t as u32 / tiles_x);
    [
        (tx * SURFACE_TILE).saturating_sub(grow),
        ((tx + 1) * SURFACE_TILE + grow).min(vox.nx),
        (tz * SURFACE_TILE).saturating_sub(grow),
        ((tz + 1) * SURFACE_TILE + grow).min(vox.nz),
    ]
}

fn mutual_links(vox: &Voxels, stand: &[bool], r: &Rules, i: usize) -> [u32; 4] {
    let mut l = raw_links(vox, stand, r, i, [0, 1, 2, 3]);
    for (d, j) in l.iter_mut().enumerate() {
        if *j != NONE && raw_link(vox, stand, r, *j as usize, (d + 2) % 4) != i as u32 {
            *j = NONE;
        }
    }
    l
}

impl Tiling {
    fn new(vox: &Voxels, r: &Rules, class: &VehicleClass) -> Tiling {
        let tiles_x = vox.nx.div_ceil(SURFACE_TILE);
        let tiles_z = vox.nz.div_ceil(SURFACE_TILE);
        let nt = (tiles_x * tiles_z) as usize;
        let n = vox.spans.len();
        Tiling {
            stand: footholds(vox, r, class),
            walk: Walk::new(n),
            comp: vec![NO_COMP; n],
            tiles_x,
            tiles_z,
            tiles: vec![TileState::default(); nt],
            links_done: vec![false; nt],
            raw_done: vec![false; nt],
            comp_reached: vec![Vec::new(); nt],
            lane_ids: std::collections::HashMap::from([(0, 0)]),
            // The clearance radius, the two cells the border field keeps beyond it, and
            // the cell a border face may reach into.
            halo: (r.radius_cells.max(0.0).ceil() as u32) + 3,
            next_version: 0,
        }
    }

    /// Bytes of the per-span tables and tiles kept for updates.
    pub fn memory_bytes(&self) -> usize {
        self.stand.len()
            + self.walk.len() * 8
            + self.comp.len() * 2
            + self
                .tiles
                .iter()
                .map(|t| {
                    t.out.len() * 12 + t.out_start.len() * 4 + std::mem::size_of::<TileState>()
                })
                .sum::<usize>()
    }

    fn columns_of(&self, vox: &Voxels, b: [u32; 4]) -> impl Iterator<Item = usize> + use<> {
        columns_in(vox, b)
    }

    /// Tiles whose boxes grown by `grow` meet cell box `b`.
    fn tiles_meeting(&self, b: [u32; 4], grow: u32) -> Vec<usize> {
        let ts = SURFACE_TILE;
        let lo = |v: u32| v.saturating_sub(grow) / ts;
        let hi = |v: u32, n: u32| ((v + grow).div_ceil(ts)).min(n);
        let mut out = Vec::new();
        for tz in lo(b[2])..hi(b[3], self.tiles_z) {
            for tx in lo(b[0])..hi(b[1], self.tiles_x) {
                out.push((tz * self.tiles_x + tx) as usize);
            }
        }
        out
    }

    /// Computes tile `t` (its links must be known over its window): clearance over the
    /// window, usable spans, components, the links leaving it, border edges and floors,
    /// lane masks. Reads only; [`Tiling::apply`] stores the result.
    fn tile_result(&self, vox: &Voxels, r: &Rules, class: &VehicleClass, t: usize) -> TileResult {
        let win = tile_box(vox, self.tiles_x, t, self.halo);
        let core = tile_box(vox, self.tiles_x, t, 0);
        let r2 = r.radius_cells * r.radius_cells;
        let near2 = (r.radius_cells + 2.0) * (r.radius_cells + 2.0);
        let mut res = TileResult {
            t,
            ..TileResult::default()
        };
        // Usable spans of the core, by the clearance over the window.
        let mut usable: Vec<(u32, u32, u32)> = Vec::new();
        let xz = |c: usize| (c as u32 % vox.nx, c as u32 / vox.nx);
        if r.radius_cells <= 0.0 {
            for c in self.columns_of(vox, core) {
                let (x, z) = xz(c);
                for s in vox.column_spans(c) {
                    if self.stand[s] {
                        usable.push((s as u32, x, z));
                    }
                }
            }
        } else {
            let w = Window::new(vox, win);
            let f = w.border_distance(vox, r, &self.stand, &self.walk);
            let wx = win[1] - win[0];
            for c in self.columns_of(vox, core) {
                let (x, z) = xz(c);
                let k0 = w.base[((z - win[2]) * wx + (x - win[0])) as usize] as usize;
                for (o, s) in vox.column_spans(c).enumerate() {
                    if !self.stand[s] {
                        continue;
                    }
                    let k = f.wl[k0 + o] as usize;
                    if f.nearest[k] != NONE && f.d2[k] < near2 {
                        res.cells.push((s as u32, f.nearest[k]));
                    }
                    if f.d2[k] >= r2 * (1.0 - 1e-4) {
                        usable.push((s as u32, x, z));
                    }
                }
            }
            res.edges = f.edges;
            res.edge_y = f.edge_y;
            // The floors of each border tile of the core, in order.
            let (sx0, sz0) = (core[0] / TILE, core[2] / TILE);
            let sw = core[1].div_ceil(TILE) - sx0;
            let sh = core[3].div_ceil(TILE) - sz0;
            let mut levels = vec![[NO_LEVEL; LEVELS]; (sw * sh) as usize];
            for c in self.columns_of(vox, core) {
                let (x, z) = xz(c);
                let l = &mut levels[((z / TILE - sz0) * sw + (x / TILE - sx0)) as usize];
                for s in vox.column_spans(c) {
                    if self.stand[s] {
                        add_level(l, vox, s, (x, z));
                    }
                }
            }
            res.levels = (0..sh)
                .flat_map(|z| (0..sw).map(move |x| (x, z)))
                .zip(levels)
                .map(|((x, z), l)| ((sx0 + x, sz0 + z), l))
                .collect();
        }
        // Components of the usable spans, linked inside the tile.
        let cw = Window::new(vox, core);
        let cwx = core[1] - core[0];
        let mut comp = vec![NO_COMP; cw.len];
        let marker = NO_COMP - 1;
        let local = |s: u32, x: u32, z: u32| {
            cw.base[((z - core[2]) * cwx + (x - core[0])) as usize]
                + (s - vox.columns[vox.column_index(x, z)])
        };
        for &(s, x, z) in &usable {
            comp[local(s, x, z) as usize] = marker;
        }
        let mut stack = Vec::new();
        for &(s, x, z) in &usable {
            if comp[local(s, x, z) as usize] != marker {
                continue;
            }
            let id = res.comps;
            res.comps += 1;
            comp[local(s, x, z) as usize] = id;
            stack.push((s, x, z));
            while let Some((i, x, z)) = stack.pop() {
                res.comp.push((i, id));
                for (d, j) in self.walk.all(vox, i as usize).into_iter().enumerate() {
                    if j == NONE {
                        continue;
                    }
                    let (tx, tz) = ((x as i32 + DX[d]) as u32, (z as i32 + DZ[d]) as u32);
                    if tx < core[0] || tx >= core[1] || tz < core[2] || tz >= core[3] {
                        let u = (tz / SURFACE_TILE) * self.tiles_x + tx / SURFACE_TILE;
                        res.out.push((id, u, j));
                        continue;
                    }
                    let k = local(j, tx, tz) as usize;
                    if comp[k] == marker {
                        comp[k] = id;
                        stack.push((j, tx, tz));
                    }
                }
            }
        }
        if !class.lanes.is_empty() {
            for &(s, x, z) in &usable {
                let (cx, cz) = vox.cell_center(x, z);
                let p = vox.to_world(Vec3::new(cx, vox.spans[s as usize].height, cz));
                let m = class
                    .lanes
                    .iter()
                    .enumerate()
                    .filter(|(_, z)| z.contains(p))
                    .fold(0u64, |m, (k, _)| m | 1 << k);
                res.masks.push((s, m));
            }
        }
        res
    }

    /// Stores a tile's result in the per-span tables, the border field and the lanes.
    fn apply(
        &mut self,
        vox: &Voxels,
        class: &VehicleClass,
        border: &mut BorderField,
        lanes: &mut LaneMap,
        res: TileResult,
    ) {
        let t = res.t;
        let core = tile_box(vox, self.tiles_x, t, 0);
        for c in self.columns_of(vox, core) {
            for s in vox.column_spans(c) {
                self.comp[s] = NO_COMP;
                if let Some(cell) = border.cells.get_mut(s) {
                    *cell = BorderCell(NO_EDGE);
                }
                if let Some(l) = lanes.rule_of.get_mut(s) {
                    *l = 0;
                }
            }
        }
        for &(s, k) in &res.comp {
            self.comp[s as usize] = k;
        }
        if !border.cells.is_empty() {
            // This tile's edges join the field's list; an older copy of them stays unused.
            let offset = border.edges.len() as u32;
            for &(s, e) in &res.cells {
                border.cells[s as usize] = BorderCell(offset + e);
            }
            let (sx0, sz0) = (core[0] / TILE, core[2] / TILE);
            let (sx1, sz1) = (core[1].div_ceil(TILE), core[3].div_ceil(TILE));
            let bx = border.tiles_x;
            for sz in sz0..sz1 {
                for sx in sx0..sx1 {
                    let k = (sz * bx + sx) as usize;
                    border.tile_edges[k].clear();
                    border.tile_levels[k] = [NO_LEVEL; LEVELS];
                }
            }
            for ((x, z), l) in res.levels {
                border.tile_levels[(z * bx + x) as usize] = l;
            }
            // Edges within the radius (and a cell) of each border tile of the core.
            let reach = border.radius + 1.0;
            for (k, e) in res.edges.iter().enumerate() {
                let (a, b) = e.ends();
                let lo = (a.min(b) - Vec2::splat(reach)) / TILE as f32;
                let hi = (a.max(b) + Vec2::splat(reach)) / TILE as f32;
                let x0 = (lo.x.max(0.0) as u32).max(sx0);
                let z0 = (lo.y.max(0.0) as u32).max(sz0);
                let (x1, z1) = (
                    (hi.x.max(0.0) as u32).min(sx1 - 1),
                    (hi.y.max(0.0) as u32).min(sz1 - 1),
                );
                for sz in z0..=z1 {
                    for sx in x0..=x1 {
                        border.tile_edges[(sz * bx + sx) as usize].push(offset + k as u32);
                    }
                }
            }
            border.edges.extend(res.edges);
            border.edge_y.extend(res.edge_y);
        }
        if !class.lanes.is_empty() {
            // Neighbouring spans mostly lie in the same lanes: the last mask's rule is kept
            // at hand rather than hashed again.
            let mut last: Option<(u64, u16)> = None;
            for &(s, m) in &res.masks {
                let id = match last {
                    Some((lm, id)) if lm == m => id,
                    _ => {
                        let next = lanes.rules.len() as u16;
                        let id = *self.lane_ids.entry(m).or_insert(next);
                        if id == next {
                            lanes.rules.push(LaneRule::of(&class.lanes, m, class.speed));
                        }
                        last = Some((m, id));
                        id
                    }
                };
                lanes.rule_of[s as usize] = id;
            }
        }
        self.next_version += 1;
        self.comp_reached[t] = vec![false; res.comps as usize];
        let mut out = res.out;
        out.sort_unstable();
        out.dedup();
        let mut out_start = vec![0u32; res.comps as usize + 1];
        for &(c, _, _) in &out {
            out_start[c as usize + 1] += 1;
        }
        for c in 0..res.comps as usize {
            out_start[c + 1] += out_start[c];
        }
        self.tiles[t] = TileState {
            computed: true,
            version: self.next_version,
            comps: res.comps,
            out,
            out_start,
            reached: 0,
        };
    }

    /// Computes tiles `list` (none computed yet), in parallel: first the links over their
    /// windows, then each tile.
    fn compute_tiles(
        &mut self,
        vox: &Voxels,
        r: &Rules,
        class: &VehicleClass,
        border: &mut BorderField,
        lanes: &mut LaneMap,
        list: &[usize],
    ) {
        let mut need: Vec<usize> = list
            .iter()
            .flat_map(|&t| self.tiles_meeting(tile_box(vox, self.tiles_x, t, self.halo), 1))
            .filter(|&u| !self.links_done[u])
            .collect();
        need.sort_unstable();
        need.dedup();
        // Raw links of those tiles and the ring of tiles around them (not yet known there),
        // then kept where the partner links back: a partner's table, raw or already mutual,
        // links back exactly when the pair is mutual.
        let mut raw: Vec<usize> = need
            .iter()
            .flat_map(|&u| self.tiles_meeting(tile_box(vox, self.tiles_x, u, 0), 1))
            .filter(|&u| !self.links_done[u] && !self.raw_done[u])
            .collect();
        raw.sort_unstable();
        raw.dedup();
        let tiles_x = self.tiles_x;
        let per_tile = |list: &[usize], f: &(dyn Fn(usize) -> [u16; 4] + Sync)| {
            list.par_iter()
                .map(|&u| {
                    let b = tile_box(vox, tiles_x, u, 0);
                    columns_in(vox, b)
                        .flat_map(|c| vox.column_spans(c))
                        .map(|s| (s as u32, f(s)))
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        };
        let stand = &self.stand;
        // Most spans are no floor for the class: they skip the search and the encoding.
        let found = per_tile(&raw, &|s| {
            if stand[s] {
                Walk::encode(vox, s, raw_links(vox, stand, r, s, [0, 1, 2, 3]))
            } else {
                [NO_LINK; 4]
            }
        });
        for (u, l) in raw.iter().zip(found) {
            for (s, w) in l {
                self.walk.0[s as usize] = w;
            }
            self.raw_done[*u] = true;
        }
        let walk = &self.walk;
        let mutual = per_tile(&need, &|s| walk.mutual(vox, s));
        for (u, l) in need.iter().zip(mutual) {
            for (s, w) in l {
                self.walk.0[s as usize] = w;
            }
            self.links_done[*u] = true;
        }
        let results: Vec<TileResult> = list
            .par_iter()
            .map(|&t| self.tile_result(vox, r, class, t))
            .collect();
        for res in results {
            self.apply(vox, class, border, lanes, res);
        }
    }
}

/// What computing one tile found, before it is stored.
#[derive(Default)]
struct TileResult {
    t: usize,
    comps: u16,
    /// Usable spans of the tile with their component.
    comp: Vec<(u32, u16)>,
    out: Vec<(u16, u32, u32)>,
    /// Spans near a border with their nearest edge (in `edges`).
    cells: Vec<(u32, u32)>,
    edges: Vec<Edge>,
    edge_y: Vec<[f32; 2]>,
    /// Floors per border tile (x, z in the field's grid).
    levels: Vec<((u32, u32), [Level; LEVELS])>,
    /// Lanes holding each usable span, as a bit set.
    masks: Vec<(u32, u64)>,
}

/// The spans of a window of columns, numbered in raster order.
struct Window {
    b: [u32; 4],
    /// Local number of the first span of each window column.
    base: Vec<u32>,
    /// Spans in the window.
    len: usize,
}

struct WindowField {
    /// Per span of the window, its number in `d2` and `nearest` (`NONE`: not walkable).
    wl: Vec<u32>,
    d2: Vec<f32>,
    nearest: Vec<u32>,
    edges: Vec<Edge>,
    edge_y: Vec<[f32; 2]>,
}

impl Window {
    fn new(vox: &Voxels, b: [u32; 4]) -> Window {
        let mut base = Vec::with_capacity(((b[1] - b[0]) * (b[3] - b[2])) as usize);
        let mut len = 0u32;
        for z in b[2]..b[3] {
            for x in b[0]..b[1] {
                base.push(len);
                len += vox.column_spans(vox.column_index(x, z)).len() as u32;
            }
        }
        Window {
            b,
            base,
            len: len as usize,
        }
    }

    /// The border distance over the walkable spans of the window (vector propagation as
    /// in the paper's erosion): the link graph is cut at the window's rim, so the field is
    /// exact only deeper inside than the halo. Runs in the window's own numbering.
    fn border_distance(
        &self,
        vox: &Voxels,
        rules: &Rules,
        stand: &[bool],
        links: &Walk,
    ) -> WindowField {
        const OUT: u32 = NONE - 1;
        // Walkable spans in raster order get the numbers 0..n (`wl`: per span of the
        // window, its number or `NONE`); then their links in those numbers (`OUT`: a link
        // leaving the window) and their cell centres.
        let mut wl = vec![NONE; self.len];
        let mut globals: Vec<u32> = Vec::new();
        let mut pos: Vec<(f32, f32)> = Vec::new();
        let w = self.b[1] - self.b[0];
        for z in self.b[2]..self.b[3] {
            for x in self.b[0]..self.b[1] {
                let c = vox.column_index(x, z);
                let k0 = self.base[((z - self.b[2]) * w + (x - self.b[0])) as usize];
                for (o, s) in vox.column_spans(c).enumerate() {
                    if stand[s] {
                        wl[k0 as usize + o] = globals.len() as u32;
                        globals.push(s as u32);
                        pos.push((x as f32 + 0.5, z as f32 + 0.5));
                    }
                }
            }
        }
        let n = globals.len();
        let ll: Vec<[u32; 4]> = (0..n)
            .map(|k| {
                let s = globals[k] as usize;
                let (x, z) = (pos[k].0 as i64, pos[k].1 as i64);
                let mut l = [NONE; 4];
                for d in 0..4 {
                    let Some(j) = links.place(s, d) else {
                        continue;
                    };
                    // A link leads to the next column that way: its number from that
                    // column's first span, no division.
                    let (tx, tz) = (x + DX[d] as i64, z + DZ[d] as i64);
                    l[d] = if tx < self.b[0] as i64
                        || tx >= self.b[1] as i64
                        || tz < self.b[2] as i64
                        || tz >= self.b[3] as i64
                    {
                        OUT
                    } else {
                        let (tx, tz) = (tx as u32, tz as u32);
                        let k = self.base[((tz - self.b[2]) * w + (tx - self.b[0])) as usize] + j;
                        wl[k as usize]
                    };
                }
                l
            })
            .collect();
        let mut nearest: Vec<u32> = vec![NONE; n];
        let mut d2 = vec![f32::INFINITY; n];
        let mut edges: Vec<Edge> = Vec::new();
        let mut edge_y: Vec<[f32; 2]> = Vec::new();
        let mut first_side = vec![NONE; n];
        let mut side_edge: Vec<u32> = Vec::new();
        let side_of = |first_side: &[u32], ll: &[[u32; 4]], k: usize, d: usize| -> usize {
            let before = ll[k][..d].iter().filter(|&&l| l == NONE).count();
            first_side[k] as usize + before
        };
        for k in 0..n as u32 {
            let k = k as usize;
            let i = globals[k] as usize;
            let (px, pz) = pos[k];
            for d in 0..4 {
                if ll[k][d] != NONE {
                    continue;
                }
                let e = Edge::border(vox, rules, i, (px as u32, pz as u32), d);
                // The same side of the cell before this one along the edge: -z for a face
                // across x, -x for a face across z. It comes earlier in raster order.
                let pk = ll[k][if d % 2 == 0 { 3 } else { 0 }];
                let mut id = NONE;
                if pk < OUT && ll[pk as usize][d] == NONE {
                    let pe = side_edge[side_of(&first_side, &ll, pk as usize, d)];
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
                if first_side[k] == NONE {
                    first_side[k] = side_edge.len() as u32;
                }
                side_edge.push(id);
            }
            for d in 0..4 {
                if ll[k][d] == NONE {
                    let id = side_edge[side_of(&first_side, &ll, k, d)];
                    let dd = edges[id as usize].dist2(px, pz);
                    if dd < d2[k] {
                        d2[k] = dd;
                        nearest[k] = id;
                    }
                }
            }
        }
        drop(first_side);
        // A span that borders a wall further on may have met only its own short piece of it.
        for k in 0..n as u32 {
            let k = k as usize;
            if nearest[k] != NONE {
                let (px, pz) = pos[k];
                d2[k] = edges[nearest[k] as usize].dist2(px, pz);
            }
        }
        // Steps over links; none beyond the window's rim.
        let step = |k: u32, d: usize| -> u32 {
            match ll[k as usize][d] {
                OUT => NONE,
                j => j,
            }
        };
        let relax = |k: usize, j: u32, nearest: &mut [u32], d2: &mut [f32]| {
            if j == NONE {
                return;
            }
            let e = nearest[j as usize];
            // `d2[k]` is the distance to `nearest[k]` already: the same edge cannot be nearer.
            if e != NONE && e != nearest[k] {
                let (px, pz) = pos[k];
                let dd = edges[e as usize].dist2(px, pz);
                if dd < d2[k] {
                    d2[k] = dd;
                    nearest[k] = e;
                }
            }
        };
        let diag = |k: u32, a: usize, b: usize| -> u32 {
            let j = step(k, a);
            if j != NONE {
                let m = step(j, b);
                if m != NONE {
                    return m;
                }
            }
            let j = step(k, b);
            if j != NONE { step(j, a) } else { NONE }
        };
        for k in 0..n as u32 {
            let ku = k as usize;
            if d2[ku] == 0.0 {
                continue;
            }
            relax(ku, step(k, 0), &mut nearest, &mut d2);
            relax(ku, step(k, 3), &mut nearest, &mut d2);
            relax(ku, diag(k, 0, 3), &mut nearest, &mut d2);
            relax(ku, diag(k, 2, 3), &mut nearest, &mut d2);
        }
        for k in (0..n as u32).rev() {
            let ku = k as usize;
            if d2[ku] == 0.0 {
                continue;
            }
            relax(ku, step(k, 2), &mut nearest, &mut d2);
            relax(ku, step(k, 1), &mut nearest, &mut d2);
            relax(ku, diag(k, 2, 1), &mut nearest, &mut d2);
            relax(ku, diag(k, 0, 1), &mut nearest, &mut d2);
        }
        WindowField {
            wl,
            d2,
            nearest,
            edges,
            edge_y,
        }
    }
}

impl DrivingSurface {
    /// Grows the surface from scratch: the tiles the flood from the seed reaches.
    pub(super) fn grow(
        vox: &Voxels,
        class: &VehicleClass,
        seed: DVec3,
    ) -> Result<DrivingSurface, SeedError> {
        let rules = Rules::new(class, vox);
        let mut surf = DrivingSurface::blank(vox, class, seed, &rules);
        surf.flood(vox, &rules, &[])?;
        Ok(surf)
    }

    /// A surface with no tile computed yet.
    fn blank(vox: &Voxels, class: &VehicleClass, seed: DVec3, rules: &Rules) -> DrivingSurface {
        let n = vox.spans.len();
        let mut surf = DrivingSurface {
            class: class.clone(),
            seed: NONE,
            seed_point: seed,
            reached: vec![false; n],
            cells: 0,
            border: BorderField {
                radius: rules.radius_cells.max(0.0),
                cells: if rules.radius_cells > 0.0 {
                    vec![BorderCell(NO_EDGE); n]
                } else {
                    Vec::new()
                },
                ..BorderField::default()
            },
            lanes: if class.lanes.is_empty() {
                LaneMap::default()
            } else {
                LaneMap {
                    rule_of: vec![0; n],
                    rules: vec![LaneRule::free()],
                }
            },
            tiling: Tiling::new(vox, rules, class),
        };
        if rules.radius_cells > 0.0 {
            let bx = vox.nx.div_ceil(TILE);
            let nb = (bx * vox.nz.div_ceil(TILE)) as usize;
            surf.border.tiles_x = bx;
            surf.border.tile_edges = vec![Vec::new(); nb];
            surf.border.tile_levels = vec![[NO_LEVEL; LEVELS]; nb];
        }
        surf
    }

    /// Room for `extra` more spans in the per-span tables, reserved (not touched) now so
    /// that the columns a drag grows do not move every table at its first step.
    pub fn reserve_spans(&mut self, extra: usize) {
        let t = &mut self.tiling;
        t.stand.reserve(extra);
        t.walk.0.reserve(extra);
        t.comp.reserve(extra);
        self.reached.reserve(extra);
        if !self.border.cells.is_empty() {
            self.border.cells.reserve(extra);
        }
        if !self.lanes.rule_of.is_empty() {
            self.lanes.rule_of.reserve(extra);
        }
    }

    /// Brings the surface up to date after `change` rewrote columns of `vox` in place: the
    /// tiles whose window holds a changed column are computed again and the flood is
    /// repeated over the components. Equals [`driving_surface`] on the new voxels.
    pub fn update(&mut self, vox: &Voxels, change: &ColumnChange) -> Result<(), SeedError> {
        let rules = Rules::new(&self.class, vox);
        let n = vox.spans.len();
        let t = &mut self.tiling;
        t.stand.resize(n, false);
        t.walk.resize(n);
        t.comp.resize(n, NO_COMP);
        self.reached.resize(n, false);
        if !self.border.cells.is_empty() {
            self.border.cells.resize(n, BorderCell(NO_EDGE));
        }
        if !self.lanes.rule_of.is_empty() {
            self.lanes.rule_of.resize(n, 0);
        }
        for &s in &change.dead {
            let s = s as usize;
            t.stand[s] = false;
            t.walk.clear(s);
            t.comp[s] = NO_COMP;
            self.reached[s] = false;
            if let Some(c) = self.border.cells.get_mut(s) {
                *c = BorderCell(NO_EDGE);
            }
            if let Some(l) = self.lanes.rule_of.get_mut(s) {
                *l = 0;
            }
        }
        for &c in &change.columns {
            for s in vox.column_spans(c as usize) {
                t.stand[s] = foothold(vox, &rules, &self.class, s);
            }
        }
        // Links change in the changed columns and the ones next to them; a span's border
        // sides read its links and the columns next to it: a tile is dirty when its window
        // comes within two columns of a changed one.
        let (nx, nz) = (vox.nx as i64, vox.nz as i64);
        let mut ring: Vec<u32> = Vec::with_capacity(change.columns.len() * 5);
        let mut dirty: Vec<usize> = Vec::new();
        let reach = (t.halo + 2) as i64;
        let ts = SURFACE_TILE as i64;
        for &c in &change.columns {
            let (x, z) = ((c % vox.nx) as i64, (c / vox.nx) as i64);
            for (dx, dz) in [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)] {
                let (px, pz) = (x + dx, z + dz);
                if px >= 0 && pz >= 0 && px < nx && pz < nz {
                    ring.push((pz * nx + px) as u32);
                }
            }
            let span = |v: i64, n: i64| ((v - reach).max(0) / ts, ((v + reach).min(n - 1)) / ts);
            let ((tx0, tx1), (tz0, tz1)) = (span(x, nx), span(z, nz));
            for tz in tz0..=tz1 {
                for tx in tx0..=tx1 {
                    dirty.push((tz * t.tiles_x as i64 + tx) as usize);
                }
            }
        }
        ring.sort_unstable();
        ring.dedup();
        for c in ring {
            for s in vox.column_spans(c as usize) {
                let l = mutual_links(vox, &t.stand, &rules, s);
                t.walk.set(vox, s, l);
            }
        }
        dirty.sort_unstable();
        dirty.dedup();
        dirty.retain(|&u| t.tiles[u].computed);
        for &u in &dirty {
            t.tiles[u].computed = false;
        }
        self.flood(vox, &rules, &dirty)
    }

    /// The spans of cell box `b` where `class` fits (the clearance of the tiles meeting it).
    pub(super) fn usable_in(vox: &Voxels, class: &VehicleClass, b: [u32; 4]) -> Vec<u32> {
        let rules = Rules::new(class, vox);
        let mut surf = DrivingSurface::blank(vox, class, DVec3::ZERO, &rules);
        let mut out = Vec::new();
        let list = surf.tiling.tiles_meeting(b, 0);
        surf.ensure_tiles(vox, &rules, &list);
        for c in surf.tiling.columns_of(vox, b) {
            for s in vox.column_spans(c) {
                if surf.tiling.comp[s] != NO_COMP {
                    out.push(s as u32);
                }
            }
        }
        out
    }

    /// Computes those of tiles `list` not computed yet.
    fn ensure_tiles(&mut self, vox: &Voxels, rules: &Rules, list: &[usize]) {
        let mut todo: Vec<usize> = list
            .iter()
            .copied()
            .filter(|&t| !self.tiling.tiles[t].computed)
            .collect();
        todo.sort_unstable();
        todo.dedup();
        if todo.is_empty() {
            return;
        }
        let class = self.class.clone();
        self.tiling
            .compute_tiles(vox, rules, &class, &mut self.border, &mut self.lanes, &todo);
    }

    /// Snaps the seed, floods the components from it and brings the per-span tables of
    /// every tile whose reach changed (and of the `dirty` ones) up to date.
    fn flood(&mut self, vox: &Voxels, rules: &Rules, dirty: &[usize]) -> Result<(), SeedError> {
        let local = vox.to_local(self.seed_point);
        // The tiles the seed may snap into.
        let reach = 0.5 + vox.cell;
        let cell = |v: f32, n: u32| ((v / vox.cell).floor().max(0.0) as u32).min(n - 1);
        let sb = [
            cell(local.x - reach, vox.nx),
            cell(local.x + reach, vox.nx) + 1,
            cell(local.z - reach, vox.nz),
            cell(local.z + reach, vox.nz) + 1,
        ];
        let mut first = self.tiling.tiles_meeting(sb, 0);
        first.extend_from_slice(dirty);
        self.ensure_tiles(vox, rules, &first);
        let tiles_x = self.tiling.tiles_x;
        let seed = {
            let comp = &self.tiling.comp;
            snap_point(vox, local, |s| comp[s] != NO_COMP)
        };
        let seed = match seed {
            Ok(s) => s,
            Err(e) => {
                let stand = &self.tiling.stand;
                let e = match snap_point(vox, local, |s| stand[s]) {
                    Ok(_) => SeedError::NoFit,
                    Err(SeedError::NoFloor) | Err(SeedError::NoFit) => e,
                    Err(o) => o,
                };
                return Err(e);
            }
        };
        self.seed = seed;
        // Flood over components.
        let nt = self.tiling.tiles.len();
        let old: Vec<Vec<bool>> = std::mem::take(&mut self.tiling.comp_reached);
        self.tiling.comp_reached = (0..nt)
            .map(|t| vec![false; self.tiling.tiles[t].comps as usize])
            .collect();
        let st = tile_of(vox, tiles_x, vox.span_column[seed as usize] as usize);
        let sc = self.tiling.comp[seed as usize];
        self.tiling.comp_reached[st][sc as usize] = true;
        // Components whose links lead into tiles not computed yet wait for them: the
        // flood computes the tiles it reaches a wave at a time, each wave in parallel.
        let mut stack = vec![(st, sc)];
        loop {
            let mut need = Vec::new();
            let mut waiting = Vec::new();
            while let Some((t, c)) = stack.pop() {
                let mut blocked = false;
                let run = &self.tiling.tiles[t].out_start;
                let (k0, k1) = (run[c as usize] as usize, run[c as usize + 1] as usize);
                for k in k0..k1 {
                    let (_, u, j) = self.tiling.tiles[t].out[k];
                    let u = u as usize;
                    if !self.tiling.tiles[u].computed {
                        need.push(u);
                        blocked = true;
                        continue;
                    }
                    let cj = self.tiling.comp[j as usize];
                    if cj != NO_COMP && !self.tiling.comp_reached[u][cj as usize] {
                        self.tiling.comp_reached[u][cj as usize] = true;
                        stack.push((u, cj));
                    }
                }
                if blocked {
                    waiting.push((t, c));
                }
            }
            if need.is_empty() {
                break;
            }
            self.ensure_tiles(vox, rules, &need);
            stack = waiting;
        }
        // Tiles whose reached spans may differ: the dirty ones and those a component of
        // which changed; their neighbours' links into them too.
        let mut touched: Vec<bool> = vec![false; nt];
        for &t in dirty {
            touched[t] = true;
        }
        for (t, now) in self.tiling.comp_reached.iter().enumerate() {
            let was = old.get(t).map(|v| v.as_slice()).unwrap_or(&[]);
            if (now.iter().any(|&r| r) || was.iter().any(|&r| r)) && now != was {
                touched[t] = true;
            }
        }
        let list: Vec<usize> = (0..nt).filter(|&t| touched[t]).collect();
        for &t in &list {
            self.refresh_tile(vox, t);
        }
        self.cells = self.tiling.tiles.iter().map(|t| t.reached as usize).sum();
        Ok(())
    }

    /// Reached flags and border bits of tile `t`'s spans from its components.
    fn refresh_tile(&mut self, vox: &Voxels, t: usize) {
        let core = tile_box(vox, self.tiling.tiles_x, t, 0);
        let mut count = 0;
        let computed = self.tiling.tiles[t].computed;
        for c in self.tiling.columns_of(vox, core) {
            for s in vox.column_spans(c) {
                let k = self.tiling.comp[s];
                let r = computed && k != NO_COMP && self.tiling.comp_reached[t][k as usize];
                self.reached[s] = r;
                count += r as u32;
                if let Some(cell) = self.border.cells.get_mut(s) {
                    cell.0 = (cell.0 & NO_EDGE) | if r { REACHED_BIT } else { 0 };
                }
            }
        }
        self.tiling.tiles[t].reached = count;
    }
}
