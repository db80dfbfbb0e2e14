//! Line of sight and continuous clearance checks on the surface, and string pulling past
//! bends that are not surface corners.

use super::*;

impl NavGraph {
    /// Span of the surface at the cell containing local `p` on the layer closest to `y`.
    pub(super) fn span_at(&self, vox: &Voxels, surf: &DrivingSurface, p: Vec3) -> Option<u32> {
        let (x, z) = vox.cell_of(p.x, p.z)?;
        vox.column_spans(vox.column_index(x, z))
            .filter(|&s| surf.reached[s])
            .min_by(|&a, &b| {
                (vox.spans[a].height - p.y)
                    .abs()
                    .total_cmp(&(vox.spans[b].height - p.y).abs())
            })
            .map(|s| s as u32)
    }

    /// Walks the straight segment a-b over the unit squares between surface cell centres;
    /// every square it touches must have its four corners on the surface and linked, so the
    /// segment keeps the clearance everywhere. Writes the segment lifted onto the surface
    /// (a point wherever the height profile may bend) without `a` into `out` (cleared
    /// first: string pulling reuses two buffers for its tries); `None` when blocked.
    pub(super) fn line_of_sight(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        a: Vec3,
        b: Vec3,
        out: &mut Vec<Vec3>,
    ) -> Option<()> {
        out.clear();
        let ua = centre_coords(self.cell, Vec2::new(a.x, a.z));
        let ub = centre_coords(self.cell, Vec2::new(b.x, b.z));
        let d = ub - ua;
        let len = d.length();
        if len < 1e-6 {
            out.push(b);
            return Some(());
        }
        let start = self.span_at(vox, surf, a)?;
        let (sx, sz) = vox.span_cell(start as usize);
        let eps = 1e-3;
        let a1 = ua + d / len * eps;
        let (mut i, mut j) = (a1.x.floor() as i64, a1.y.floor() as i64);
        // Span at corner (i, j) of the first square, from the start cell.
        let mut s00 = start;
        if (sx as i64) > i {
            s00 = surf.link(vox, s00, 0);
        }
        if s00 != NONE && (sz as i64) > j {
            s00 = surf.link(vox, s00, 3);
        }
        if s00 == NONE || (sx as i64 - i).abs() > 1 || (sz as i64 - j).abs() > 1 {
            return None;
        }
        let corners = |s00: u32| -> Option<[u32; 4]> {
            let s10 = surf.link(vox, s00, 2);
            let s01 = surf.link(vox, s00, 1);
            if s10 == NONE || s01 == NONE {
                return None;
            }
            let s11 = surf.link(vox, s10, 1);
            if s11 == NONE || surf.link(vox, s01, 2) != s11 {
                return None;
            }
            Some([s00, s10, s01, s11])
        };
        let height = |c: [u32; 4], u: Vec2, i: i64, j: i64| bilinear(vox, c, u, i, j);
        let to_local =
            |u: Vec2, y: f32| Vec3::new((u.x + 0.5) * self.cell, y, (u.y + 0.5) * self.cell);
        let idx = &self.index;
        let map = &self.rect_map;
        let at = |s: u32, i: i64, j: i64| match idx.rect_at(s, i as u32, j as u32) {
            NONE => NONE,
            r => map[r as usize],
        };
        let step_x: i64 = if d.x > 0.0 { 1 } else { -1 };
        let step_z: i64 = if d.y > 0.0 { 1 } else { -1 };
        // Parameter (0..1) of the next crossing of a vertical / horizontal grid line.
        let next_t = |from: f32, dir: f32, cell: i64, step: i64| -> f32 {
            if dir.abs() < 1e-9 {
                f32::INFINITY
            } else {
                let bound = if step > 0 { cell + 1 } else { cell } as f32;
                (bound - from) / dir
            }
        };
        let mut t_x = next_t(ua.x, d.x, i, step_x);
        let mut t_z = next_t(ua.y, d.y, j, step_z);
        let dt_x = if d.x.abs() < 1e-9 {
            f32::INFINITY
        } else {
            1.0 / d.x.abs()
        };
        let dt_z = if d.y.abs() < 1e-9 {
            f32::INFINITY
        } else {
            1.0 / d.y.abs()
        };
        let mut c = corners(s00)?;
        // The rectangles at the square's corners; a step shares two corners with the last.
        let mut sig = [
            at(c[0], i, j),
            at(c[1], i + 1, j),
            at(c[2], i, j + 1),
            at(c[3], i + 1, j + 1),
        ];
        loop {
            // Inside one piece's box of cell centres every square is on the surface, its
            // corners are the piece's and linked, and nothing is emitted: step on without
            // looking them up, then find the corners where the walk stops.
            if sig[0] != NONE && sig.iter().all(|&r| r == sig[0]) {
                let rc = &self.rects[sig[0] as usize];
                let inside = |i: i64, j: i64| {
                    rc.x0 as i64 <= i
                        && i + 2 <= rc.x1 as i64
                        && rc.z0 as i64 <= j
                        && j + 2 <= rc.z1 as i64
                };
                let mut moved = false;
                while t_x.min(t_z) < 1.0 - eps / len {
                    if t_x <= t_z {
                        if !inside(i + step_x, j) {
                            break;
                        }
                        i += step_x;
                        t_x += dt_x;
                    } else {
                        if !inside(i, j + step_z) {
                            break;
                        }
                        j += step_z;
                        t_z += dt_z;
                    }
                    moved = true;
                }
                if moved {
                    let col = vox.column_index(i as u32, j as u32);
                    s00 = vox
                        .column_spans(col)
                        .find(|&s| self.piece_of(vox, s) == sig[0])
                        .map_or(NONE, |s| s as u32);
                    if s00 == NONE {
                        return None;
                    }
                    c = corners(s00)?;
                }
            }
            let t = t_x.min(t_z);
            if t >= 1.0 - eps / len {
                break;
            }
            let along_x = t_x <= t_z;
            // Leaving a square exactly along a grid line needs the squares on both sides
            // only when the segment is not running along that line.
            if along_x {
                i += step_x;
                t_x += dt_x;
                s00 = surf.link(vox, c[0], if step_x > 0 { 2 } else { 0 });
            } else {
                j += step_z;
                t_z += dt_z;
                s00 = surf.link(vox, c[0], if step_z > 0 { 1 } else { 3 });
            }
            if s00 == NONE {
                return None;
            }
            let prev = c;
            c = corners(s00)?;
            let new_sig = [0, 1, 2, 3].map(|k| match prev.iter().position(|&p| p == c[k]) {
                Some(m) => sig[m],
                None => at(c[k], i + (k & 1) as i64, j + (k >> 1) as i64),
            });
            let mixed = new_sig.iter().any(|&r| r != new_sig[0]);
            if new_sig != sig || mixed {
                let u = ua + d * t;
                out.push(to_local(u, height(c, u, i, j)));
                sig = new_sig;
            }
        }
        // The walk must end on b's own layer, not on a floor above or below it.
        if (height(c, ub, i, j) - b.y).abs() > 0.05 {
            return None;
        }
        out.push(b);
        Some(())
    }

    /// Whether the path bends at a cell centre `v` around a unit square that is off the
    /// surface on the inner side of the turn: the funnel's bends at obstacle corners.
    pub(super) fn tight_corner(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        prev: Vec3,
        v: Vec3,
        next: Vec3,
    ) -> bool {
        let u = centre_coords(self.cell, Vec2::new(v.x, v.z));
        if (u - u.round()).abs().max_element() > 1e-3 {
            return false;
        }
        let Some(sv) = self.span_at(vox, surf, v) else {
            return false;
        };
        let flat = |p: Vec3| Vec2::new(p.x - v.x, p.z - v.z).normalize_or_zero();
        let inner = flat(prev) + flat(next);
        let full = |s00: u32| {
            if s00 == NONE {
                return false;
            }
            let s10 = surf.link(vox, s00, 2);
            let s01 = surf.link(vox, s00, 1);
            s10 != NONE
                && s01 != NONE
                && surf.link(vox, s10, 1) != NONE
                && surf.link(vox, s10, 1) == surf.link(vox, s01, 2)
        };
        let step = |s: u32, d: usize| {
            if s == NONE {
                NONE
            } else {
                surf.link(vox, s, d)
            }
        };
        // Quadrants around v by the corner span of their lower-left cell centre.
        let quads = [
            (Vec2::new(1.0, 1.0), sv),
            (Vec2::new(-1.0, 1.0), step(sv, 0)),
            (Vec2::new(1.0, -1.0), step(sv, 3)),
            (Vec2::new(-1.0, -1.0), step(step(sv, 0), 3)),
        ];
        quads
            .iter()
            .any(|&(dir, s00)| dir.dot(inner) >= 0.0 && !full(s00))
    }

    /// Greedy string pulling by line of sight over the funnel's bends: removes the detours
    /// a corridor through many small rectangles (terrain, clutter) can leave.
    pub(super) fn pull_string(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        path: &[Vec3],
    ) -> Option<Vec<Vec3>> {
        if path.len() <= 2 {
            return None;
        }
        // Sized for the points a few shortcuts add: a query grew these a dozen times.
        let mut out = Vec::with_capacity(path.len() * 2);
        out.push(path[0]);
        // The sight line being tried, and the farthest clear one so far.
        let (mut tried, mut seen) = (Vec::with_capacity(64), Vec::with_capacity(64));
        let mut i = 0;
        while i + 1 < path.len() {
            if i + 2 < path.len() && self.tight_corner(vox, surf, path[i], path[i + 1], path[i + 2])
            {
                // Wrapping an edge of the surface: no sight line can cut this bend.
                out.push(path[i + 1]);
                i += 1;
                continue;
            }
            let mut next = None;
            // The farthest bend in sight, looking forward until one is not: a blocked sight
            // line costs a walk to the obstacle, and beyond one the next rarely clears (the
            // farthest-first order walked ~30 blocked lines per bend for the same paths).
            for j in i + 2..path.len().min(i + 1 + PULL_AHEAD) {
                match self.line_of_sight(vox, surf, path[i], path[j], &mut tried) {
                    Some(()) => {
                        std::mem::swap(&mut tried, &mut seen);
                        next = Some(j);
                    }
                    None => break,
                }
            }
            match next {
                Some(j) => {
                    out.extend_from_slice(&seen);
                    i = j;
                }
                None => {
                    out.push(path[i + 1]);
                    i += 1;
                }
            }
        }
        Some(simplify(out))
    }
}

/// How far (m) from a path point's height a span may lie to carry it.
pub(super) const LAYER: f32 = 0.3;
/// How far (m) the surface may leave a straight segment's height profile.
pub(super) const HEIGHT_SLACK: f32 = 0.02;

/// The span of cell (cx, cz) nearest height `y` that the vehicle's centre may come near:
/// reached, or on the surface's component close to its border.
pub(super) fn layer_span(
    vox: &Voxels,
    surf: &DrivingSurface,
    cx: i64,
    cz: i64,
    y: f32,
) -> Option<u32> {
    if cx < 0 || cz < 0 || cx >= vox.nx as i64 || cz >= vox.nz as i64 {
        return None;
    }
    let cells = &surf.border.cells;
    let mut best = None;
    let mut best_dh = LAYER;
    for s in vox.column_spans(vox.column_index(cx as u32, cz as u32)) {
        let dh = (vox.spans[s].height - y).abs();
        if cells[s].near_surface() && dh <= best_dh {
            best = Some(s as u32);
            best_dh = dh;
        }
    }
    best
}

/// The four corner spans of the unit square (i, j) of cell centres, near height `y`.
pub(super) fn square(
    vox: &Voxels,
    surf: &DrivingSurface,
    i: i64,
    j: i64,
    y: f32,
) -> Option<[u32; 4]> {
    Some([
        layer_span(vox, surf, i, j, y)?,
        layer_span(vox, surf, i + 1, j, y)?,
        layer_span(vox, surf, i, j + 1, y)?,
        layer_span(vox, surf, i + 1, j + 1, y)?,
    ])
}

/// Bilinear height over square (i, j) at lattice point `u` (cell centres on integers).
pub(super) fn bilinear(vox: &Voxels, c: [u32; 4], u: Vec2, i: i64, j: i64) -> f32 {
    let fx = (u.x - i as f32).clamp(0.0, 1.0);
    let fz = (u.y - j as f32).clamp(0.0, 1.0);
    let h = |s: u32| vox.spans[s as usize].height;
    let lo = h(c[0]) + (h(c[1]) - h(c[0])) * fx;
    let hi = h(c[2]) + (h(c[3]) - h(c[2])) * fx;
    lo + (hi - lo) * fz
}

/// Height of the surface at local (x, z) `w`, on the layer near `y`.
pub(super) fn surface_y(vox: &Voxels, surf: &DrivingSurface, w: Vec2, y: f32) -> Option<f32> {
    let u = centre_coords(vox.cell, w);
    let (i, j) = (u.x.floor() as i64, u.y.floor() as i64);
    Some(bilinear(vox, square(vox, surf, i, j, y)?, u, i, j))
}

/// The last few border edges tested against one segment: corners along a wall share its
/// edge, and neighbouring tiles list it too.
#[derive(Default)]
pub(super) struct Tested {
    ids: [u32; 8],
    next: usize,
}

impl Tested {
    /// Whether edge `e` is new to the segment; remembers it.
    pub(super) fn first_time(&mut self, e: u32) -> bool {
        if self.ids[..self.next.min(8)].contains(&e) {
            return false;
        }
        self.ids[self.next % 8] = e;
        self.next += 1;
        true
    }
}

impl NavGraph {
    /// Whether every straight segment of `pts` keeps the clearance in continuous space,
    /// tile by tile: over a tile where the segment follows one plane floor, it must stay the
    /// clearance radius away from every border edge near the tile at its height; elsewhere
    /// its stretch in the tile is walked square by square (see [`NavGraph::clear_walk`]).
    pub(super) fn clear_path(&self, vox: &Voxels, surf: &DrivingSurface, pts: &[Vec3]) -> bool {
        pts.windows(2)
            .all(|w| self.clear_tiles(vox, surf, w[0], w[1]))
    }

    pub(super) fn clear_tiles(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        a: Vec3,
        b: Vec3,
    ) -> bool {
        let border = &surf.border;
        let r = border.radius;
        let r2 = r * r * (1.0 - 1e-4);
        let (pa, pb) = (
            Vec2::new(a.x, a.z) / vox.cell,
            Vec2::new(b.x, b.z) / vox.cell,
        );
        let (lo, hi) = (pa.min(pb) - Vec2::splat(r), pa.max(pb) + Vec2::splat(r));
        let (ylo, yhi) = (a.y.min(b.y) - LAYER, a.y.max(b.y) + LAYER);
        let tile = TILE as f32;
        let (ta, tb) = (pa / tile, pb / tile);
        let d = tb - ta;
        let (mut ix, mut iz) = (ta.x.floor() as i64, ta.y.floor() as i64);
        let (ex, ez) = (tb.x.floor() as i64, tb.y.floor() as i64);
        let step = |v: f32| if v > 0.0 { 1i64 } else { -1 };
        // Parameter where the segment leaves the first tile along one axis, and per tile.
        let first = |u: f32, du: f32| {
            if du.abs() < 1e-9 {
                f32::INFINITY
            } else {
                let k = if du > 0.0 { u.floor() + 1.0 } else { u.floor() };
                (k - u) / du
            }
        };
        let (mut tx, mut tz) = (first(ta.x, d.x), first(ta.y, d.y));
        let (dtx, dtz) = (1.0 / d.x.abs().max(1e-9), 1.0 / d.y.abs().max(1e-9));
        let tiles_z = border.tile_levels.len() as i64 / border.tiles_x as i64;
        let at = |t: f32| (pa.lerp(pb, t), a.y + (b.y - a.y) * t);
        let mut tested = Tested::default();
        let mut t0 = 0.0f32;
        for _ in 0..(ex - ix).abs() + (ez - iz).abs() + 2 {
            if ix < 0 || iz < 0 || ix >= border.tiles_x as i64 || iz >= tiles_z {
                return false;
            }
            let t = (iz * border.tiles_x as i64 + ix) as usize;
            let last = (ix, iz) == (ex, ez);
            let t1 = if last { 1.0 } else { tx.min(tz).min(1.0) };
            if !border.plane_at(t, at(t0), at(t1), HEIGHT_SLACK) {
                let point = |t: f32| {
                    let (p, y) = at(t);
                    Vec3::new(p.x * vox.cell, y, p.y * vox.cell)
                };
                if !self.clear_walk(vox, surf, point(t0), point(t1)) {
                    return false;
                }
            }
            let edges = &border.tile_edges[t];
            for &e in edges {
                let [elo, ehi] = border.edge_y[e as usize];
                if ehi < ylo || elo > yhi {
                    continue;
                }
                let edge = &border.edges[e as usize];
                let (ea, eb) = edge.ends();
                if ea.max(eb).cmplt(lo).any() || ea.min(eb).cmpgt(hi).any() {
                    continue;
                }
                if tested.first_time(e) && edge.segment_dist2(pa, pb) < r2 {
                    return false;
                }
            }
            if last {
                return true;
            }
            t0 = t1;
            if tx <= tz {
                ix += step(d.x);
                tx += dtx;
            } else {
                iz += step(d.y);
                tz += dtz;
            }
        }
        // The walk over tiles went astray (rounding at a tile corner): walk the squares.
        self.clear_walk(vox, surf, a, b)
    }

    /// Whether segment a-b keeps the clearance, walked square by square. Inside a
    /// rectangle's box of cell centres it does (the rectangle lies on the surface, and the
    /// segment must follow its plane). Elsewhere every unit square of cell centres it
    /// crosses must lie on one layer that follows its height profile, and where a corner of
    /// the square is off the surface, the segment must stay the clearance radius away from
    /// the nearest borders of the square's corners.
    pub(super) fn clear_walk(&self, vox: &Voxels, surf: &DrivingSurface, a: Vec3, b: Vec3) -> bool {
        let cell = vox.cell;
        let border = &surf.border;
        let r2 = border.radius * border.radius * (1.0 - 1e-4);
        let ua = centre_coords(cell, Vec2::new(a.x, a.z));
        let ub = centre_coords(cell, Vec2::new(b.x, b.z));
        let d = ub - ua;
        let y_at = |t: f32| a.y + (b.y - a.y) * t;
        let plane_ok = |r: &FramedRect, t: f32| {
            let u = ua + d * t + Vec2::splat(0.5);
            (r.height_at(u.x, u.y) - y_at(t)).abs() <= HEIGHT_SLACK
        };
        // Next parameter after `t` where the segment crosses a lattice line of one axis.
        let next_line = |u: f32, du: f32| -> f32 {
            if du.abs() < 1e-9 {
                f32::INFINITY
            } else {
                let k = if du > 0.0 {
                    (u + 1e-5).floor() + 1.0
                } else {
                    (u - 1e-5).ceil() - 1.0
                };
                (k - u) / du
            }
        };
        let mut t = 0.0f32;
        let whole = (ua + Vec2::splat(0.5), ub + Vec2::splat(0.5));
        let mut tested = Tested::default();
        // The last unit square walked, with its corner spans.
        let mut prev: Option<(i64, i64, [u32; 4])> = None;
        while t < 1.0 - 1e-6 {
            let u = ua + d * t;
            let y = y_at(t);
            // A rectangle's box carries the segment to where it leaves the box.
            let (hx, hz) = {
                let h = (u + Vec2::splat(0.5)).floor();
                (h.x as i64, h.y as i64)
            };
            // The cell under the point is often a corner of the last square.
            let span_here = match prev {
                Some((i, j, c)) if (0..=1).contains(&(hx - i)) && (0..=1).contains(&(hz - j)) => {
                    Some(c[((hx - i) + 2 * (hz - j)) as usize])
                }
                _ => layer_span(vox, surf, hx, hz, y),
            };
            if let Some(s) = span_here
                && surf.border.cells[s as usize].reached()
            {
                let r = &self.rects[self.piece_of(vox, s as usize) as usize];
                let (lo, hi) = (
                    Vec2::new(r.x0 as f32, r.z0 as f32),
                    Vec2::new(r.x1 as f32 - 1.0, r.z1 as f32 - 1.0),
                );
                let mut exit = 1.0f32;
                for k in 0..2 {
                    if d[k].abs() > 1e-9 {
                        let bound = if d[k] > 0.0 { hi[k] } else { lo[k] };
                        exit = exit.min((bound - ua[k]) / d[k]);
                    }
                }
                let inside = (u - lo).min_element() >= -1e-4 && (hi - u).min_element() >= -1e-4;
                if inside && exit > t + 1e-6 {
                    if !plane_ok(r, t) || !plane_ok(r, exit) {
                        return false;
                    }
                    t = exit;
                    prev = None;
                    continue;
                }
            }
            // Otherwise one unit square of cell centres at a time.
            let t1 = t + next_line(u.x, d.x).min(next_line(u.y, d.y));
            let t1 = t1.min(1.0);
            let mid = ua + d * ((t + t1) * 0.5);
            let (i, j) = (mid.x.floor() as i64, mid.y.floor() as i64);
            let ym = y_at((t + t1) * 0.5);
            let look = |x: i64, z: i64| layer_span(vox, surf, x, z, ym);
            // Consecutive squares share two corners.
            let c = match prev {
                Some((pi, pj, p)) if (pi, pj) == (i, j) => Some(p),
                Some((pi, pj, p)) if (pi + 1, pj) == (i, j) => look(i + 1, j)
                    .zip(look(i + 1, j + 1))
                    .map(|(b, d)| [p[1], b, p[3], d]),
                Some((pi, pj, p)) if (pi - 1, pj) == (i, j) => look(i, j)
                    .zip(look(i, j + 1))
                    .map(|(a, c)| [a, p[0], c, p[2]]),
                Some((pi, pj, p)) if (pi, pj + 1) == (i, j) => look(i, j + 1)
                    .zip(look(i + 1, j + 1))
                    .map(|(c, d)| [p[2], p[3], c, d]),
                Some((pi, pj, p)) if (pi, pj - 1) == (i, j) => look(i, j)
                    .zip(look(i + 1, j))
                    .map(|(a, b)| [a, b, p[0], p[1]]),
                _ => square(vox, surf, i, j, ym),
            };
            let Some(c) = c else {
                return false;
            };
            prev = Some((i, j, c));
            for tt in [t, t1] {
                if (bilinear(vox, c, ua + d * tt, i, j) - y_at(tt)).abs() > HEIGHT_SLACK {
                    return false;
                }
            }
            if !c.iter().all(|&s| border.cells[s as usize].reached()) {
                for &s in &c {
                    // Corners along a wall share its edge: test each edge once, against
                    // the whole segment (any part of it near a border is too near).
                    let Some(e) = border.cells[s as usize].edge() else {
                        continue;
                    };
                    if tested.first_time(e)
                        && border.edges[e as usize].segment_dist2(whole.0, whole.1) < r2
                    {
                        return false;
                    }
                }
            }
            t = t1.max(t + 1e-6);
        }
        true
    }
}
