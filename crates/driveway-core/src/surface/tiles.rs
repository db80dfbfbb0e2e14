//! The driving surface tile by tile, so an edit recomputes only the tiles it can reach.
//!
//! The grid is cut into square tiles of [`SURFACE_TILE`] cells, each made of border tiles
//! of [`TILE`] cells. Every result depends only on the voxels of a tile and a halo around
//! it (the clearance radius plus the reach of links and border faces):
//! - per border tile, a [`Block`]: its walkable spans split into parts linked inside it,
//!   the links leaving it, and the sides of its spans without a link;
//! - per border tile, its clearance field from the blocks within the halo alone: their
//!   parts joined by their links, and per span the exact distance to the nearest side of
//!   its own joined part, which keeps the spans at least the radius from every border;
//! - per surface tile, those *usable* spans split into components linked inside it;
//! - components of neighbouring tiles joined by a link form the graph the surface's flood
//!   runs on: the driving surface is every component reached from the seed's.
//!
//! Planning from scratch and updating after an edit run the same functions, so an update
//! equals planning the new scene from scratch: an edit invalidates the blocks next to a
//! changed column and the fields that read them; a surface tile is computed again where a
//! link changed or its usable spans did, and the flood over components (a few per tile) is
//! repeated, which is what catches connectivity changes such as a docked truck joining a
//! new region. A field's cost does not depend on the tile grid, so a drag recomputes the
//! fields within the halo of what it moved, not whole surface tiles' windows.

use super::*;
use crate::voxel::ColumnChange;

/// Side of a surface tile (cells); a multiple of the border tile [`TILE`].
pub const SURFACE_TILE: u32 = 32;
/// No component: the span is not usable.
pub const NO_COMP: u16 = u16::MAX;

/// A tile's components' links to other tiles' components: those of component `c` are
/// `to[start[c]..start[c + 1]]`, sorted, each once.
#[derive(Debug, Clone, Default)]
struct CompLinks {
    start: Vec<u32>,
    to: Vec<(u32, u16)>,
}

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
        let at = |d: usize| Self::place_in(vox, c[d], links[d]);
        [at(0), at(1), at(2), at(3)]
    }

    /// Span `link` (or `NONE`) as its place in column `c`.
    #[inline]
    fn place_in(vox: &Voxels, c: usize, link: u32) -> u16 {
        match link {
            NONE => NO_LINK,
            j => (j - vox.columns[c]) as u16,
        }
    }

    fn set(&mut self, vox: &Voxels, s: usize, links: [u32; 4]) {
        self.0[s] = Self::encode(vox, s, links);
    }

    /// Span `s`'s link in direction `d` alone (a span number, or `NONE`).
    fn set_towards(&mut self, vox: &Voxels, s: usize, d: usize, link: u32) {
        self.0[s][d] = Self::place_in(vox, Self::next_columns(vox, s)[d], link);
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

/// One flag a span, 64 to a word.
#[derive(Debug, Clone, Default)]
pub(crate) struct Bits(Vec<u64>);

impl Bits {
    fn new(n: usize) -> Bits {
        Bits(vec![0; n.div_ceil(64)])
    }

    fn resize(&mut self, n: usize) {
        self.0.resize(n.div_ceil(64), 0);
    }

    #[inline]
    fn get(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 != 0
    }

    #[inline]
    fn set(&mut self, i: usize, v: bool) {
        let (w, b) = (i / 64, 1u64 << (i % 64));
        if v {
            self.0[w] |= b;
        } else {
            self.0[w] &= !b;
        }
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
    /// Per tile, its components' links as the (tile, component) pairs they reach, each
    /// once: what the flood walks instead of every span's link. Made when the tiles linked
    /// to are computed; dropped when the tile or a neighbour is computed again (its
    /// components are numbered anew).
    comp_links: Vec<Option<CompLinks>>,
    /// Lane rule ids by the set of lanes holding a span.
    pub(crate) lane_ids: std::collections::HashMap<u64, u16>,
    /// Halo of a tile's window (cells): for a class with a radius, whole border tiles.
    pub halo: u32,
    /// Per border tile, its share of the clearance field, valid where `block_done`.
    pub(crate) blocks: Vec<Block>,
    pub(crate) block_done: Vec<bool>,
    /// Per border tile: its field is stored (the border cells, edges and floors of its
    /// spans and their `usable` flags).
    pub(crate) field_done: Vec<bool>,
    /// Per span: the class keeps the clearance there (valid where the field is stored;
    /// unused for a class without a radius, whose usable spans are where it stands).
    pub(crate) usable: Bits,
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

/// Span `i`'s raw link `j` in direction `d`, kept where `j` links back.
fn if_mutual(vox: &Voxels, stand: &[bool], r: &Rules, i: usize, d: usize, j: u32) -> u32 {
    if j != NONE && raw_link(vox, stand, r, j as usize, (d + 2) % 4) == i as u32 {
        j
    } else {
        NONE
    }
}

/// [`mutual_links`] in direction `d` alone.
fn mutual_link(vox: &Voxels, stand: &[bool], r: &Rules, i: usize, d: usize) -> u32 {
    if_mutual(vox, stand, r, i, d, raw_link(vox, stand, r, i, d))
}

fn mutual_links(vox: &Voxels, stand: &[bool], r: &Rules, i: usize) -> [u32; 4] {
    let mut l = raw_links(vox, stand, r, i, [0, 1, 2, 3]);
    for (d, j) in l.iter_mut().enumerate() {
        *j = if_mutual(vox, stand, r, i, d, *j);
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
            comp_links: vec![None; nt],
            lane_ids: std::collections::HashMap::from([(0, 0)]),
            // The clearance radius, the two cells the border field keeps beyond it, and
            // the cell a border face may reach into; the field reads whole border tiles.
            halo: if r.radius_cells > 0.0 {
                (r.radius_cells.ceil() as u32 + 3).div_ceil(TILE) * TILE
            } else {
                3
            },
            blocks: Vec::new(),
            block_done: Vec::new(),
            field_done: Vec::new(),
            usable: if r.radius_cells > 0.0 {
                Bits::new(n)
            } else {
                Bits::default()
            },
            next_version: 0,
        }
    }

    /// The surface tiles next to tile `t` (-x, +x, -z, +z), those in the grid.
    fn next_to(&self, t: usize) -> impl Iterator<Item = usize> + use<> {
        let (w, h) = (self.tiles_x as usize, self.tiles_z as usize);
        let (x, z) = (t % w, t / w);
        [
            (x > 0).then(|| t - 1),
            (x + 1 < w).then(|| t + 1),
            (z > 0).then(|| t - w),
            (z + 1 < h).then(|| t + w),
        ]
        .into_iter()
        .flatten()
    }

    /// Bytes of the per-span tables and tiles kept for updates.
    pub fn memory_bytes(&self) -> usize {
        self.stand.len()
            + self.usable.0.len() * 8
            + self.walk.len() * 8
            + self.comp.len() * 2
            + self.block_done.len() * 2
            + self
                .blocks
                .iter()
                .map(|b| {
                    std::mem::size_of::<Block>()
                        + b.links.len() * 8
                        + b.labels.len() * 4
                        + b.edges.len() * std::mem::size_of::<(Edge, [f32; 2], u32)>()
                })
                .sum::<usize>()
            + self
                .tiles
                .iter()
                .map(|t| {
                    t.out.len() * 12 + t.out_start.len() * 4 + std::mem::size_of::<TileState>()
                })
                .sum::<usize>()
            + self
                .comp_links
                .iter()
                .flatten()
                .map(|l| l.to.len() * 8 + l.start.len() * 4)
                .sum::<usize>()
    }

    /// Makes tile `t`'s component links unless some tile it links to is not computed.
    fn ensure_comp_links(&mut self, t: usize) {
        if self.comp_links[t].is_some() {
            return;
        }
        let tile = &self.tiles[t];
        if !tile.computed
            || tile
                .out
                .iter()
                .any(|&(_, u, _)| !self.tiles[u as usize].computed)
        {
            return;
        }
        let mut links = CompLinks {
            start: Vec::with_capacity(tile.comps as usize + 1),
            to: Vec::new(),
        };
        links.start.push(0);
        for c in 0..tile.comps as usize {
            let from = links.to.len();
            let run = &tile.out[tile.out_start[c] as usize..tile.out_start[c + 1] as usize];
            for &(_, u, j) in run {
                let cj = self.comp[j as usize];
                if cj != NO_COMP {
                    links.to.push((u, cj));
                }
            }
            links.to[from..].sort_unstable();
            let mut seg = links.to.split_off(from);
            seg.dedup();
            links.to.extend(seg);
            links.start.push(links.to.len() as u32);
        }
        self.comp_links[t] = Some(links);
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

    /// Computes tile `t` (its links and its border tiles' fields must be known): its usable
    /// spans' components, the links leaving it, lane masks. Reads only; [`Tiling::apply`]
    /// stores the result.
    fn tile_result(&self, vox: &Voxels, r: &Rules, class: &VehicleClass, t: usize) -> TileResult {
        let core = tile_box(vox, self.tiles_x, t, 0);
        let mut res = TileResult {
            t,
            ..TileResult::default()
        };
        // Usable spans of the core: where the class stands or, with a radius, the border
        // tiles' fields keep it.
        let mut usable: Vec<(u32, u32, u32)> = Vec::new();
        let radius = r.radius_cells > 0.0;
        for c in self.columns_of(vox, core) {
            let (x, z) = (c as u32 % vox.nx, c as u32 / vox.nx);
            for s in vox.column_spans(c) {
                if if radius {
                    self.usable.get(s)
                } else {
                    self.stand[s]
                } {
                    usable.push((s as u32, x, z));
                }
            }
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

    /// Stores a tile's result in the per-span tables and the lanes.
    fn apply(&mut self, vox: &Voxels, class: &VehicleClass, lanes: &mut LaneMap, res: TileResult) {
        let t = res.t;
        let core = tile_box(vox, self.tiles_x, t, 0);
        for c in self.columns_of(vox, core) {
            for s in vox.column_spans(c) {
                self.comp[s] = NO_COMP;
                if let Some(l) = lanes.rule_of.get_mut(s) {
                    *l = 0;
                }
            }
        }
        for &(s, k) in &res.comp {
            self.comp[s as usize] = k;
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
        // Its links and its neighbours' name its components by their old numbers.
        self.comp_links[t] = None;
        for u in self.next_to(t) {
            self.comp_links[u] = None;
        }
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

    /// Brings the fields of border tiles `list` up to date where they are not (their links
    /// must be known over their windows): first the [`Block`]s those windows hold, then
    /// each field, stored in the border field and the usable flags. Returns the border
    /// tiles whose usable spans changed.
    fn ensure_fields(
        &mut self,
        vox: &Voxels,
        r: &Rules,
        border: &mut BorderField,
        list: &[usize],
    ) -> Vec<usize> {
        let bw = vox.nx.div_ceil(TILE);
        let bh = vox.nz.div_ceil(TILE);
        let nb = (bw * bh) as usize;
        if self.blocks.len() != nb {
            self.blocks = vec![Block::default(); nb];
            self.block_done = vec![false; nb];
            self.field_done = vec![false; nb];
        }
        let mut todo: Vec<usize> = list
            .iter()
            .copied()
            .filter(|&k| !self.field_done[k])
            .collect();
        todo.sort_unstable();
        todo.dedup();
        if todo.is_empty() {
            return Vec::new();
        }
        let reach = self.halo / TILE;
        let mut blocks: Vec<usize> = Vec::new();
        for &k in &todo {
            for b in border_tiles_near(k, reach, (bw, bh)) {
                if !self.block_done[b] {
                    self.block_done[b] = true;
                    blocks.push(b);
                }
            }
        }
        let (stand, walk) = (&self.stand, &self.walk);
        let made: Vec<Block> = blocks
            .par_iter()
            .map(|&k| block(vox, r, stand, walk, (k as u32 % bw, k as u32 / bw)))
            .collect();
        for (k, b) in blocks.into_iter().zip(made) {
            self.blocks[k] = b;
        }
        let all = &self.blocks;
        let r2 = r.radius_cells * r.radius_cells * (1.0 - 1e-4);
        let near2 = (r.radius_cells + 2.0) * (r.radius_cells + 2.0);
        let mut changed = Vec::new();
        // A few hundred at a time, so that planning from scratch does not hold every
        // tile's field at once.
        for todo in todo.chunks(256) {
            let (usable, cells) = (&self.usable, &border.cells);
            // Per border tile, in parallel: its field, its floors, the spans whose stored flag
            // or edge must be cleared first, and whether its usable spans change.
            let found: Vec<(BlockField, [Level; LEVELS], Vec<u32>, bool)> = todo
                .par_iter()
                .map(|&k| {
                    let at = (k as u32 % bw, k as u32 / bw);
                    let f = block_field(vox, r, stand, all, at, reach);
                    let mut levels = [NO_LEVEL; LEVELS];
                    for &(s, _, _) in &f.spans {
                        add_level(&mut levels, vox, s as usize, vox.span_cell(s as usize));
                    }
                    let mut clear = Vec::with_capacity(f.spans.len());
                    let mut was = Vec::with_capacity(f.spans.len());
                    for c in columns_in(vox, block_box(vox, at)) {
                        for s in vox.column_spans(c) {
                            let u = usable.get(s);
                            if u {
                                was.push(s as u32);
                            }
                            if u || cells[s].edge().is_some() {
                                clear.push(s as u32);
                            }
                        }
                    }
                    let now = f.spans.iter().filter(|x| x.1 >= r2).map(|x| x.0);
                    let differs = !now.eq(was.iter().copied());
                    (f, levels, clear, differs)
                })
                .collect();
            for (&k, (f, levels, clear, differs)) in todo.iter().zip(found) {
                self.field_done[k] = true;
                for s in clear {
                    let cell = &mut border.cells[s as usize];
                    cell.0 = (cell.0 & REACHED_BIT) | NO_EDGE;
                    self.usable.set(s as usize, false);
                }
                // This tile's edges join the field's list; an older copy of them stays unused.
                let offset = border.edges.len() as u32;
                for &(s, d2, e) in &f.spans {
                    let su = s as usize;
                    if e != NONE && d2 < near2 {
                        let cell = &mut border.cells[su];
                        cell.0 = (cell.0 & REACHED_BIT) | (offset + e);
                    }
                    if d2 >= r2 {
                        self.usable.set(su, true);
                    }
                }
                if differs {
                    changed.push(k);
                }
                border.tile_levels[k] = levels;
                border.tile_edges[k] = f.near.iter().map(|&e| offset + e).collect();
                border.edges.extend(f.edges);
                border.edge_y.extend(f.edge_y);
            }
        }
        changed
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
        if r.radius_cells > 0.0 {
            let bw = vox.nx.div_ceil(TILE);
            let mut fields: Vec<usize> = Vec::new();
            for &t in list {
                let b = tile_box(vox, self.tiles_x, t, 0);
                for z in b[2] / TILE..b[3].div_ceil(TILE) {
                    for x in b[0] / TILE..b[1].div_ceil(TILE) {
                        fields.push((z * bw + x) as usize);
                    }
                }
            }
            self.ensure_fields(vox, r, border, &fields);
        }
        let results: Vec<TileResult> = list
            .par_iter()
            .map(|&t| self.tile_result(vox, r, class, t))
            .collect();
        for res in results {
            self.apply(vox, class, lanes, res);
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
    /// Local number of span `s` of column (x, z), which lies in the window.
    #[inline]
    fn local(&self, vox: &Voxels, s: usize, x: u32, z: u32) -> usize {
        let w = self.b[1] - self.b[0];
        self.base[((z - self.b[2]) * w + (x - self.b[0])) as usize] as usize
            + (s - vox.columns[vox.column_index(x, z)] as usize)
    }

    fn holds(&self, x: i64, z: i64) -> bool {
        x >= self.b[0] as i64
            && x < self.b[1] as i64
            && z >= self.b[2] as i64
            && z < self.b[3] as i64
    }
}

/// The border field of one border tile: its walkable spans with the squared distance (cells²)
/// to their nearest border edge and that edge, and the edges a path check near the tile
/// reads.
struct BlockField {
    /// (span, squared distance, nearest edge in `edges` or `NONE`), for every walkable span.
    spans: Vec<(u32, f32, u32)>,
    edges: Vec<Edge>,
    edge_y: Vec<[f32; 2]>,
    /// Edges within the radius and a cell of the tile.
    near: Vec<u32>,
}

/// A border tile's own share of the clearance field: its walkable spans split into the
/// parts linked inside it, the links leaving it, and the sides of its spans without a link,
/// merged along linked runs inside it. Depends only on its columns' spans and links and on
/// the voxels of the columns next to them.
#[derive(Debug, Clone, Default)]
pub(crate) struct Block {
    parts: u32,
    /// The part of each of its walkable spans in raster order, kept only for a tile of
    /// several parts (in one part every walkable span is part 0): its field reads them
    /// instead of flooding the tile again.
    labels: Vec<u32>,
    /// Links leaving the tile across each side (-x, +z, +x, -z), side after side (`ends`):
    /// (span linked to, the span's part), sorted by the span linked to across +x and +z, by
    /// the span itself across -x and -z, so the two tiles' lists of one side pair off in
    /// order. Kept only for a tile of several parts: one part joins all it links to.
    links: Vec<(u32, u32)>,
    ends: [u32; 4],
    /// The sides some link crosses, as bits.
    crossed: u8,
    /// Its sides without a link: the edge, its lowest and highest span top, its part.
    edges: Vec<(Edge, [f32; 2], u32)>,
    /// Lowest and highest corner of all its edges.
    bounds: (Vec2, Vec2),
}

impl Block {
    /// Whether the two give every field the same share: all but the labels, which number
    /// the spans of this tile alone.
    fn same_share(&self, o: &Block) -> bool {
        self.parts == o.parts
            && self.links == o.links
            && self.ends == o.ends
            && self.crossed == o.crossed
            && self.edges == o.edges
            && self.bounds == o.bounds
    }

    fn side(&self, d: usize) -> &[(u32, u32)] {
        let start = if d == 0 { 0 } else { self.ends[d - 1] };
        &self.links[start as usize..self.ends[d] as usize]
    }
}

/// The border tiles within `reach` tiles of border tile `k` (both ways), in a grid of
/// `bw` × `bh` of them.
fn border_tiles_near(k: usize, reach: u32, (bw, bh): (u32, u32)) -> impl Iterator<Item = usize> {
    let (x, z) = (k as u32 % bw, k as u32 / bw);
    (z.saturating_sub(reach)..(z + reach + 1).min(bh)).flat_map(move |bz| {
        (x.saturating_sub(reach)..(x + reach + 1).min(bw)).map(move |bx| (bz * bw + bx) as usize)
    })
}

/// Cell range of border tile (bx, bz).
fn block_box(vox: &Voxels, (bx, bz): (u32, u32)) -> [u32; 4] {
    [
        bx * TILE,
        ((bx + 1) * TILE).min(vox.nx),
        bz * TILE,
        ((bz + 1) * TILE).min(vox.nz),
    ]
}

/// Border tile `at`'s [`Block`].
fn block(vox: &Voxels, rules: &Rules, stand: &[bool], walk: &Walk, at: (u32, u32)) -> Block {
    let (mut blk, win, part) = block_parts(vox, stand, walk, at);
    faces(vox, rules, walk, &win, &part, &mut blk);
    if blk.parts > 1 {
        blk.labels = part.iter().copied().filter(|&p| p != NONE).collect();
    }
    blk.bounds = blk.edges.iter().fold(
        (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)),
        |(lo, hi), (e, _, _)| {
            let (a, b) = e.ends();
            (lo.min(a.min(b)), hi.max(a.max(b)))
        },
    );
    blk
}

/// Border tile `at`'s parts and the links leaving it, with the part of each
/// of its spans (by local number in the returned window; `NONE` for spans the class cannot
/// stand on).
fn block_parts(
    vox: &Voxels,
    stand: &[bool],
    walk: &Walk,
    at: (u32, u32),
) -> (Block, Window, Vec<u32>) {
    let win = Window::new(vox, block_box(vox, at));
    let mut blk = Block::default();
    let mut sides: [Vec<(u32, u32)>; 4] = Default::default();
    let mut part = vec![NONE; win.len];
    let mut stack: Vec<(u32, u32, u32)> = Vec::new();
    let b = win.b;
    for c in columns_in(vox, b) {
        let (x, z) = (c as u32 % vox.nx, c as u32 / vox.nx);
        for s in vox.column_spans(c) {
            let k = win.local(vox, s, x, z);
            if !stand[s] || part[k] != NONE {
                continue;
            }
            let id = blk.parts;
            blk.parts += 1;
            part[k] = id;
            stack.push((s as u32, x, z));
            while let Some((i, x, z)) = stack.pop() {
                for d in 0..4 {
                    let Some(p) = walk.place(i as usize, d) else {
                        continue;
                    };
                    let (tx, tz) = (x as i64 + DX[d] as i64, z as i64 + DZ[d] as i64);
                    let j = vox.columns[vox.column_index(tx as u32, tz as u32)] + p;
                    if !win.holds(tx, tz) {
                        let key = if d == 1 || d == 2 { j } else { i };
                        sides[d].push((key, id));
                        continue;
                    }
                    let kj = win.local(vox, j as usize, tx as u32, tz as u32);
                    if part[kj] == NONE {
                        part[kj] = id;
                        stack.push((j, tx as u32, tz as u32));
                    }
                }
            }
        }
    }
    for (d, mut l) in sides.into_iter().enumerate() {
        if !l.is_empty() {
            blk.crossed |= 1 << d;
        }
        if blk.parts > 1 {
            l.sort_unstable();
            blk.links.extend(l);
        }
        blk.ends[d] = blk.links.len() as u32;
    }
    (blk, win, part)
}

/// The sides of a border tile's walkable spans without a link, with their parts.
fn faces(vox: &Voxels, rules: &Rules, walk: &Walk, win: &Window, part: &[u32], blk: &mut Block) {
    let b = win.b;
    // The sides without a link, in raster order so that a run along a wall grows from the
    // cell before it.
    let mut side = vec![NONE; win.len * 4];
    for c in columns_in(vox, b) {
        let (x, z) = (c as u32 % vox.nx, c as u32 / vox.nx);
        for s in vox.column_spans(c) {
            let k = win.local(vox, s, x, z);
            if part[k] == NONE {
                continue;
            }
            for d in 0..4 {
                if walk.place(s, d).is_some() {
                    continue;
                }
                let e = Edge::border(vox, rules, s, (x, z), d);
                // The same side of the cell before this one along the edge: -z for a face
                // across x, -x for a face across z.
                let pd = if d % 2 == 0 { 3 } else { 0 };
                let mut id = NONE;
                if let Some(p) = walk.place(s, pd) {
                    let (px, pz) = (x as i64 + DX[pd] as i64, z as i64 + DZ[pd] as i64);
                    if win.holds(px, pz) {
                        let (px, pz) = (px as u32, pz as u32);
                        let j = (vox.columns[vox.column_index(px, pz)] + p) as usize;
                        let pe = side[win.local(vox, j, px, pz) * 4 + d];
                        if pe != NONE && blk.edges[pe as usize].0.extend(&e) {
                            id = pe;
                        }
                    }
                }
                let h = vox.spans[s].height;
                if id == NONE {
                    id = blk.edges.len() as u32;
                    blk.edges.push((e, [h, h], part[k]));
                } else {
                    let y = &mut blk.edges[id as usize].1;
                    *y = [y[0].min(h), y[1].max(h)];
                }
                side[k * 4 + d] = id;
            }
        }
    }
}

/// Whether the box from corner `a` to corner `c` meets the box `lo`..`hi` (edges included).
fn meets((a, c): (Vec2, Vec2), lo: Vec2, hi: Vec2) -> bool {
    a.min(c).cmple(hi).all() && a.max(c).cmpge(lo).all()
}

/// The box (cells) border tile `at`'s field reads sides in: the tile grown by the radius
/// and two cells.
fn field_reach(vox: &Voxels, rules: &Rules, at: (u32, u32)) -> (Vec2, Vec2) {
    let bb = block_box(vox, at);
    let reach = rules.radius_cells.max(0.0) + 2.0;
    (
        Vec2::new(bb[0] as f32, bb[2] as f32) - Vec2::splat(reach),
        Vec2::new(bb[1] as f32, bb[3] as f32) + Vec2::splat(reach),
    )
}

/// Calls `join(p, q)` for each part `p` of `here` linked across its side `d` to part `q`
/// of `other`, the tile on that side. Links are mutual: the spans linked to across a side
/// are the other tile's spans linking back, so the two lists hold the same keys in the
/// same order.
fn pair_parts(here: &Block, other: &Block, d: usize, mut join: impl FnMut(u32, u32)) {
    if here.crossed & (1 << d) == 0 {
        return;
    }
    match (here.parts > 1, other.parts > 1) {
        (false, false) => join(0, 0),
        (false, true) => other
            .side((d + 2) % 4)
            .iter()
            .for_each(|&(_, q)| join(0, q)),
        (true, false) => here.side(d).iter().for_each(|&(_, p)| join(p, 0)),
        (true, true) => {
            let there = other.side((d + 2) % 4);
            let mut k = 0;
            for &(key, p) in here.side(d) {
                while k < there.len() && there[k].0 < key {
                    k += 1;
                }
                if k < there.len() && there[k].0 == key {
                    join(p, there[k].1);
                }
            }
        }
    }
}

/// The parts border tile `k` joins with its four neighbours' as (side, its part, the
/// neighbour's part), sorted, each once, with the tiles' shares read through `share`:
/// with the tiles' part counts, all a field's union of parts reads of the tile.
fn joins<'a>(
    k: usize,
    (bw, bh): (u32, u32),
    share: impl Fn(usize) -> &'a Block,
) -> Vec<(u8, u32, u32)> {
    let (x, z) = ((k as u32 % bw) as i64, (k as u32 / bw) as i64);
    let here = share(k);
    let mut out = Vec::new();
    for d in 0..4 {
        let (nx, nz) = (x + DX[d] as i64, z + DZ[d] as i64);
        if nx < 0 || nz < 0 || nx >= bw as i64 || nz >= bh as i64 {
            continue;
        }
        let other = share((nz * bw as i64 + nx) as usize);
        pair_parts(here, other, d, |p, q| out.push((d as u8, p, q)));
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// The border field of border tile `at` from the [`Block`]s within `nb` tiles of it alone,
/// so it is the same whichever surface tile asks and wherever the grid is cut: their parts
/// joined by links inside that window, their sides, and per walkable span of the tile the
/// exact distance to the nearest side of its own joined part. With `nb` tiles reaching the
/// radius plus three cells, every side within the radius and two cells of a span is there.
fn block_field(
    vox: &Voxels,
    rules: &Rules,
    stand: &[bool],
    blocks: &[Block],
    (bx, bz): (u32, u32),
    nb: u32,
) -> BlockField {
    let (bw, bh) = (vox.nx.div_ceil(TILE), vox.nz.div_ceil(TILE));
    let (x0, x1) = (bx.saturating_sub(nb), (bx + nb + 1).min(bw));
    let (z0, z1) = (bz.saturating_sub(nb), (bz + nb + 1).min(bh));
    let ww = x1 - x0;
    let index = |x: u32, z: u32| ((z - z0) * ww + (x - x0)) as usize;
    let global = |x: u32, z: u32| (z * bw + x) as usize;
    // The sides near the tile: none on open floor, where every span keeps the clearance.
    let bb = block_box(vox, (bx, bz));
    let (lo, hi) = field_reach(vox, rules, (bx, bz));
    let mut picked: Vec<(usize, usize)> = Vec::new();
    for z in z0..z1 {
        for x in x0..x1 {
            let blk = &blocks[global(x, z)];
            if !meets(blk.bounds, lo, hi) {
                continue;
            }
            for (k, (e, _, _)) in blk.edges.iter().enumerate() {
                if meets(e.ends(), lo, hi) {
                    picked.push((global(x, z), k));
                }
            }
        }
    }
    if picked.is_empty() {
        let spans = columns_in(vox, bb)
            .flat_map(|c| vox.column_spans(c))
            .filter(|&s| stand[s])
            .map(|s| (s as u32, f32::INFINITY, NONE))
            .collect();
        return BlockField {
            spans,
            edges: Vec::new(),
            edge_y: Vec::new(),
            near: Vec::new(),
        };
    }
    // Every part of the window one number; joined where a link crosses between its tiles.
    let mut off = vec![0u32; (ww * (z1 - z0)) as usize + 1];
    for z in z0..z1 {
        for x in x0..x1 {
            let i = index(x, z);
            off[i + 1] = off[i] + blocks[global(x, z)].parts;
        }
    }
    let mut up: Vec<u32> = (0..off[off.len() - 1]).collect();
    fn root(up: &mut [u32], mut a: u32) -> u32 {
        while up[a as usize] != a {
            let p = up[up[a as usize] as usize];
            up[a as usize] = p;
            a = p;
        }
        a
    }
    for z in z0..z1 {
        for x in x0..x1 {
            let i = index(x, z);
            let here = &blocks[global(x, z)];
            for (d, (nx, nz)) in [(2usize, (x + 1, z)), (1, (x, z + 1))] {
                if nx >= x1 || nz >= z1 {
                    continue;
                }
                let j = index(nx, nz);
                pair_parts(here, &blocks[global(nx, nz)], d, |p, q| {
                    let (a, b) = (root(&mut up, off[i] + p), root(&mut up, off[j] + q));
                    up[a.max(b) as usize] = a.min(b);
                });
            }
        }
    }
    // Each with its joined part, merged along each line where the tiles cut them.
    let mut cand: Vec<(Edge, [f32; 2], u32)> = Vec::with_capacity(picked.len());
    for (g, k) in picked {
        let (x, z) = (g as u32 % bw, g as u32 / bw);
        let blk = &blocks[g];
        let (e, y, p) = blk.edges[k];
        cand.push((e, y, root(&mut up, off[index(x, z)] + p)));
    }
    let key = |c: &(Edge, [f32; 2], u32)| {
        let (line, lo, _) = c.0.on_line();
        (c.0.along_x, line, c.2, lo)
    };
    cand.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.cmp(&kb.2))
            .then(ka.3.total_cmp(&kb.3))
    });
    let climb = rules.climb;
    let mut edges: Vec<Edge> = Vec::new();
    let mut edge_y: Vec<[f32; 2]> = Vec::new();
    let mut edge_root: Vec<u32> = Vec::new();
    for (e, y, r) in cand {
        if let Some(last) = edges.last_mut() {
            let ly = edge_y.last_mut().unwrap();
            // Pieces of one floor's side meet in height too: not a floor's side running on
            // above another's.
            if *edge_root.last().unwrap() == r
                && y[0] <= ly[1] + climb
                && ly[0] <= y[1] + climb
                && last.extend(&e)
            {
                *ly = [ly[0].min(y[0]), ly[1].max(y[1])];
                continue;
            }
        }
        edges.push(e);
        edge_y.push(y);
        edge_root.push(r);
    }
    // Per walkable span of the tile, the nearest side of its own part.
    let me = &blocks[global(bx, bz)];
    let centre = index(bx, bz);
    let mut out = BlockField {
        spans: Vec::with_capacity(me.labels.len().max(TILE as usize * TILE as usize)),
        edges: Vec::new(),
        edge_y: Vec::new(),
        near: Vec::new(),
    };
    // Nearest first by how close each edge comes to the tile's cell centres, so a span's
    // search stops at the first edge that cannot beat the nearest so far.
    let (clo, chi) = (
        Vec2::new(bb[0] as f32 + 0.5, bb[2] as f32 + 0.5),
        Vec2::new(bb[1] as f32 - 0.5, bb[3] as f32 - 0.5),
    );
    let mut order: Vec<(f32, u32)> = edges
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let (a, c) = e.ends();
            let gap = (a.min(c) - chi).max(clo - a.max(c)).max(Vec2::ZERO);
            (gap.length_squared(), k as u32)
        })
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    // Per part of the tile, the edges of its joined part in that order: a span searches
    // only those.
    let roots: Vec<u32> = (0..me.parts)
        .map(|p| root(&mut up, off[centre] + p))
        .collect();
    let mut mine: Vec<Vec<(f32, u32)>> = vec![Vec::new(); roots.len()];
    for &(bound, k) in &order {
        let r = edge_root[k as usize];
        for (p, _) in roots.iter().enumerate().filter(|&(_, &q)| q == r) {
            mine[p].push((bound, k));
        }
    }
    let mut keep = vec![NONE; edges.len()];
    let mut walkable = 0;
    for c in columns_in(vox, bb) {
        let (x, z) = (c as u32 % vox.nx, c as u32 / vox.nx);
        let (px, pz) = (x as f32 + 0.5, z as f32 + 0.5);
        for s in vox.column_spans(c) {
            if !stand[s] {
                continue;
            }
            let p = me.labels.get(walkable).copied().unwrap_or(0);
            walkable += 1;
            let mut best = (f32::INFINITY, NONE);
            for &(bound, k) in &mine[p as usize] {
                if bound > best.0 {
                    break;
                }
                let d2 = edges[k as usize].dist2(px, pz);
                if d2 < best.0 || (d2 == best.0 && k < best.1) {
                    best = (d2, k);
                }
            }
            if best.1 != NONE {
                keep[best.1 as usize] = 0;
            }
            out.spans.push((s as u32, best.0, best.1));
        }
    }
    // The edges a path check near the tile reads (within the radius and a cell of it) and
    // the spans' nearest are kept, renumbered in order.
    let near = rules.radius_cells.max(0.0) + 1.0;
    let (nlo, nhi) = (
        Vec2::new(bb[0] as f32, bb[2] as f32) - Vec2::splat(near),
        Vec2::new(bb[1] as f32, bb[3] as f32) + Vec2::splat(near),
    );
    for (k, e) in edges.iter().enumerate() {
        let close = meets(e.ends(), nlo, nhi);
        if close || keep[k] != NONE {
            keep[k] = out.edges.len() as u32;
            if close {
                out.near.push(keep[k]);
            }
            out.edges.push(*e);
            out.edge_y.push(edge_y[k]);
        }
    }
    for (_, _, e) in &mut out.spans {
        if *e != NONE {
            *e = keep[*e as usize];
        }
    }
    out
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
        if !t.usable.0.is_empty() {
            t.usable.resize(n);
        }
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
            if !t.usable.0.is_empty() {
                t.usable.set(s, false);
            }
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
        // Links change in the changed columns and the ones next to them. Without a radius,
        // a tile is dirty when its window comes within two columns of a changed one.
        let (nx, nz) = (vox.nx as i64, vox.nz as i64);
        // With the directions whose links may differ: all four in a changed column, the
        // one towards it in a column next to it (a link reads its two columns alone).
        let mut towards: Vec<(u32, u8)> = Vec::with_capacity(change.columns.len() * 5);
        let mut dirty: Vec<usize> = Vec::new();
        let reach = (t.halo + 2) as i64;
        let ts = SURFACE_TILE as i64;
        for &c in &change.columns {
            let (x, z) = ((c % vox.nx) as i64, (c / vox.nx) as i64);
            // (dx, dz) of the column, and the bit of the direction from it back to c.
            for (dx, dz, bits) in [
                (0, 0, 0b1111),
                (-1, 0, 1 << 2),
                (1, 0, 1),
                (0, -1, 1 << 1),
                (0, 1, 1 << 3),
            ] {
                let (px, pz) = (x + dx, z + dz);
                if px >= 0 && pz >= 0 && px < nx && pz < nz {
                    towards.push(((pz * nx + px) as u32, bits));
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
        towards.sort_unstable();
        let mut ring: Vec<u32> = Vec::with_capacity(towards.len());
        let mut bits: Vec<u8> = Vec::with_capacity(towards.len());
        for &(c, b) in &towards {
            if ring.last() == Some(&c) {
                *bits.last_mut().unwrap() |= b;
            } else {
                ring.push(c);
                bits.push(b);
            }
        }
        for (&c, &b) in ring.iter().zip(&bits) {
            for s in vox.column_spans(c as usize) {
                if b == 0b1111 {
                    let l = mutual_links(vox, &t.stand, &rules, s);
                    t.walk.set(vox, s, l);
                    continue;
                }
                for d in (0..4).filter(|d| b & (1 << d) != 0) {
                    let j = mutual_link(vox, &t.stand, &rules, s, d);
                    t.walk.set_towards(vox, s, d, j);
                }
            }
        }
        if rules.radius_cells > 0.0 && !t.block_done.is_empty() {
            // A tile's components read its usable spans and their links: it is dirty where
            // a link changed or where its border tiles' fields keep other spans. A border
            // tile's share reads its spans' links and the columns next to them; its field
            // reads the shares within the halo.
            dirty.clear();
            let bw = vox.nx.div_ceil(TILE);
            let bh = vox.nz.div_ceil(TILE);
            let reach = t.halo / TILE;
            let mut stale: Vec<usize> = Vec::new();
            for &c in &ring {
                let (x, z) = ((c % vox.nx) as i64, (c / vox.nx) as i64);
                dirty.push(tile_of(vox, t.tiles_x, c as usize));
                for (dx, dz) in [(-1, -1), (1, -1), (-1, 1), (1, 1)] {
                    let (px, pz) = ((x + dx).clamp(0, nx - 1), (z + dz).clamp(0, nz - 1));
                    let k = (pz as u32 / TILE * bw + px as u32 / TILE) as usize;
                    if t.block_done[k] {
                        t.block_done[k] = false;
                        stale.push(k);
                    }
                }
            }
            // The stale shares made again now. A field reads its own tile's spans, the
            // parts of the shares near it and how they join, and their sides within its
            // reach: each stale tile's own field is made again (its spans may have moved),
            // and a field near a share that changed only where the change is one it reads.
            let (stand, walk) = (&t.stand, &t.walk);
            let made: Vec<Block> = stale
                .par_iter()
                .map(|&k| block(vox, &rules, stand, walk, (k as u32 % bw, k as u32 / bw)))
                .collect();
            let mut redo: Vec<usize> = Vec::new();
            let mut was: Vec<(usize, Block)> = Vec::new();
            for (&k, b) in stale.iter().zip(made) {
                t.block_done[k] = true;
                let old = std::mem::replace(&mut t.blocks[k], b);
                if t.field_done[k] {
                    t.field_done[k] = false;
                    redo.push(k);
                }
                if !old.same_share(&t.blocks[k]) {
                    was.push((k, old));
                }
            }
            was.sort_unstable_by_key(|w| w.0);
            let blocks = &t.blocks;
            let old_share = |j: usize| match was.binary_search_by_key(&j, |w| w.0) {
                Ok(i) => &was[i].1,
                Err(_) => &blocks[j],
            };
            // Per changed share: whether its parts and their joins are as they were.
            let joined_alike: Vec<bool> = was
                .iter()
                .map(|(k, old)| {
                    old.parts == blocks[*k].parts
                        && joins(*k, (bw, bh), old_share) == joins(*k, (bw, bh), |j| &blocks[j])
                })
                .collect();
            let mut near: Vec<usize> = was
                .iter()
                .flat_map(|w| border_tiles_near(w.0, reach, (bw, bh)))
                .filter(|&f| t.field_done[f])
                .collect();
            near.sort_unstable();
            near.dedup();
            for f in near {
                let (fx, fz) = (f as u32 % bw, f as u32 / bw);
                let (lo, hi) = field_reach(vox, &rules, (fx, fz));
                let sides_alike = |a: &Block, b: &Block| {
                    let within = |x: &&(Edge, [f32; 2], u32)| meets(x.0.ends(), lo, hi);
                    a.edges
                        .iter()
                        .filter(within)
                        .eq(b.edges.iter().filter(within))
                };
                let reads_a_change = was.iter().zip(&joined_alike).any(|((k, old), &alike)| {
                    let (kx, kz) = (*k as u32 % bw, *k as u32 / bw);
                    kx.abs_diff(fx) <= reach
                        && kz.abs_diff(fz) <= reach
                        && !(alike && sides_alike(old, &blocks[*k]))
                });
                if reads_a_change {
                    t.field_done[f] = false;
                    redo.push(f);
                }
            }
            // Fields of tiles not computed wait for them.
            let (tiles_per, tiles_x) = (SURFACE_TILE / TILE, t.tiles_x);
            let tile_of_block = |k: usize| {
                let (x, z) = (k as u32 % bw / tiles_per, k as u32 / bw / tiles_per);
                (z * tiles_x + x) as usize
            };
            redo.retain(|&k| t.tiles[tile_of_block(k)].computed);
            for k in t.ensure_fields(vox, &rules, &mut self.border, &redo) {
                dirty.push(tile_of_block(k));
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
        let seed_tiles = self.tiling.tiles_meeting(sb, 0);
        let mut first = seed_tiles.clone();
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
                // The component's (tile, component) pairs, or, while a tile it links to is
                // not computed, its span links.
                self.tiling.ensure_comp_links(t);
                let Tiling {
                    tiles,
                    comp,
                    comp_links,
                    comp_reached,
                    ..
                } = &mut self.tiling;
                let (pairs, spans) = match &comp_links[t] {
                    Some(l) => {
                        let run =
                            &l.to[l.start[c as usize] as usize..l.start[c as usize + 1] as usize];
                        (run, &[][..])
                    }
                    None => {
                        let run = &tiles[t].out_start;
                        (
                            &[][..],
                            &tiles[t].out[run[c as usize] as usize..run[c as usize + 1] as usize],
                        )
                    }
                };
                let mut blocked = false;
                let linked = pairs
                    .iter()
                    .copied()
                    .chain(spans.iter().map(|&(_, u, j)| (u, comp[j as usize])));
                for (u, cj) in linked {
                    let u = u as usize;
                    // Not computed yet (or marked for computing again by this update).
                    if !tiles[u].computed {
                        need.push(u);
                        blocked = true;
                        continue;
                    }
                    if cj != NO_COMP && !comp_reached[u][cj as usize] {
                        comp_reached[u][cj as usize] = true;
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
        // Planning from scratch computes the seed's tiles and those a reached component
        // links into; a tile an earlier edit computed that is neither (the surface has left
        // it) is dropped, so that its spans keep no border sides a path check could read.
        // Only a tile whose reach changed, or one next to it, can have become neither.
        let tiling = &self.tiling;
        let mut near: Vec<usize> = list
            .iter()
            .flat_map(|&t| std::iter::once(t).chain(tiling.next_to(t)))
            .filter(|&u| tiling.tiles[u].computed && !seed_tiles.contains(&u))
            .collect();
        near.sort_unstable();
        near.dedup();
        let reached = |t: usize| tiling.comp_reached[t].iter().any(|&r| r);
        // Whether a reached component of tile `t` links into tile `u`.
        let links_into = |t: usize, u: usize| {
            let tile = &tiling.tiles[t];
            tiling.comp_reached[t]
                .iter()
                .enumerate()
                .filter(|(_, r)| **r)
                .flat_map(|(c, _)| {
                    &tile.out[tile.out_start[c] as usize..tile.out_start[c + 1] as usize]
                })
                .any(|&(_, v, _)| v as usize == u)
        };
        let left: Vec<usize> = near
            .into_iter()
            .filter(|&u| !reached(u) && !tiling.next_to(u).any(|t| links_into(t, u)))
            .collect();
        for t in left {
            self.drop_tile(vox, t);
        }
        self.cells = self.tiling.tiles.iter().map(|t| t.reached as usize).sum();
        Ok(())
    }

    /// Tile `t` as if never computed: its spans in no component and with no border side,
    /// its border tiles' fields gone (its blocks stay: they are kept up to date anyway).
    fn drop_tile(&mut self, vox: &Voxels, t: usize) {
        let core = tile_box(vox, self.tiling.tiles_x, t, 0);
        let tiling = &mut self.tiling;
        for c in tiling.columns_of(vox, core) {
            for s in vox.column_spans(c) {
                tiling.comp[s] = NO_COMP;
                if !tiling.usable.0.is_empty() {
                    tiling.usable.set(s, false);
                }
                if let Some(cell) = self.border.cells.get_mut(s) {
                    *cell = BorderCell(NO_EDGE);
                }
                if let Some(l) = self.lanes.rule_of.get_mut(s) {
                    *l = 0;
                }
            }
        }
        if !tiling.field_done.is_empty() {
            let bw = vox.nx.div_ceil(TILE);
            for z in core[2] / TILE..core[3].div_ceil(TILE) {
                for x in core[0] / TILE..core[1].div_ceil(TILE) {
                    let k = (z * bw + x) as usize;
                    tiling.field_done[k] = false;
                    self.border.tile_edges[k] = Vec::new();
                    self.border.tile_levels[k] = [NO_LEVEL; LEVELS];
                }
            }
        }
        tiling.comp_reached[t] = Vec::new();
        tiling.comp_links[t] = None;
        // A new version: the rectangles cut it again, as a tile with none.
        tiling.next_version += 1;
        tiling.tiles[t] = TileState {
            version: tiling.next_version,
            ..TileState::default()
        };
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
