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
use crate::voxel::Voxels;
use glam::{DVec3, Vec2, Vec3};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Longest stretch of a gate without a search node (m).
const GATE_SPACING: f32 = 0.6;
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
#[derive(Debug, Clone)]
pub struct NavGraph {
    cell: f32,
    rects: Vec<FramedRect>,
    strips: Vec<Strip>,
    /// Node positions (local metres, y on the surface).
    nodes: Vec<Vec3>,
    /// The two rectangles each node joins.
    node_pieces: Vec<[u32; 2]>,
    /// The strip (piece number) each node crosses.
    node_strip: Vec<u32>,
    /// Nodes of each piece with their positions, so a wave step reads one array.
    piece_nodes: Vec<Vec<(u32, Vec3)>>,
    span_rect: Vec<u32>,
    /// Connected part of the graph each rectangle is in: a query between two parts fails
    /// at once instead of exploring everything the start reaches.
    rect_part: Vec<u32>,
    landmarks: Landmarks,
}

/// Graph distances from a few far-apart nodes (ALT): by the triangle inequality
/// |d(L, goal) - d(L, v)| never overestimates d(v, goal), and across floors it is far
/// tighter than the straight line, which ignores where the ramps are.
#[derive(Debug, Clone, Default)]
struct Landmarks {
    k: usize,
    /// `dist[v * k + l]`: from landmark `l` to node `v`, infinite when unreachable.
    dist: Vec<f32>,
}

/// How many landmarks the heuristic uses.
const LANDMARKS: usize = 8;

/// Outcome of a path query.
#[derive(Debug, Clone, PartialEq)]
pub struct PathResult {
    pub found: bool,
    /// World points from the snapped start to the snapped goal.
    pub points: Vec<DVec3>,
    pub length_m: f64,
    pub reason: Option<String>,
}

impl PathResult {
    fn not_found(reason: String) -> PathResult {
        PathResult {
            found: false,
            points: Vec::new(),
            length_m: 0.0,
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

impl NavGraph {
    pub fn build(vox: &Voxels, rects: &FramedRects) -> NavGraph {
        let cell = vox.cell;
        let nr = rects.rects.len();
        let mut strips = Vec::new();
        for p in &rects.portals {
            if p.from > p.to {
                continue;
            }
            let ra = &rects.rects[p.from as usize];
            let s = p.side as usize;
            let (lo, hi) = (p.lo as f32 + 0.5, p.hi as f32 - 0.5);
            // Border-cell centre lines on either side of the shared edge.
            let (ea, eb) = match s {
                0 => (ra.x0 as f32 + 0.5, ra.x0 as f32 - 0.5),
                2 => (ra.x1 as f32 - 0.5, ra.x1 as f32 + 0.5),
                1 => (ra.z1 as f32 - 0.5, ra.z1 as f32 + 0.5),
                _ => (ra.z0 as f32 + 0.5, ra.z0 as f32 - 0.5),
            };
            let gate = |e: f32, rect: u32| {
                if s == 0 || s == 2 {
                    Gate {
                        a: at(cell, e, lo),
                        b: at(cell, e, hi),
                        rect,
                    }
                } else {
                    Gate {
                        a: at(cell, lo, e),
                        b: at(cell, hi, e),
                        rect,
                    }
                }
            };
            strips.push(Strip {
                a: p.from,
                b: p.to,
                dir: Vec2::new(DX[s] as f32, DZ[s] as f32),
                gate_a: gate(ea, p.from),
                gate_b: gate(eb, p.to),
            });
        }
        // One node row per portal, on the edge the two rectangles share: the wave runs over
        // rectangles only (a step across a portal is free), the funnel then threads the
        // exact gates of each strip.
        let mut nodes = Vec::new();
        let mut node_pieces = Vec::new();
        let mut node_strip = Vec::new();
        let mut piece_nodes = vec![Vec::new(); nr];
        let height = |r: u32, p: Vec2| rects.rects[r as usize].height_at(p.x / cell, p.y / cell);
        for (i, st) in strips.iter().enumerate() {
            let (ga, gb) = (st.gate_a, st.gate_b);
            // End points, plus points along long gates so the wave's straight-line
            // costs stay close to the true ones and it picks the right corridor.
            let len = ga.a.distance(ga.b);
            let parts = if len < 1e-6 {
                0
            } else {
                (len / GATE_SPACING).ceil().max(1.0) as usize
            };
            for k in 0..=parts {
                let t = if parts == 0 {
                    0.0
                } else {
                    k as f32 / parts as f32
                };
                let (ea, eb) = (ga.a.lerp(ga.b, t), gb.a.lerp(gb.b, t));
                let e = (ea + eb) * 0.5;
                let y = (height(ga.rect, ea) + height(gb.rect, eb)) * 0.5;
                let id = nodes.len() as u32;
                let pos = Vec3::new(e.x, y, e.y);
                nodes.push(pos);
                node_pieces.push([st.a, st.b]);
                node_strip.push((nr + i) as u32);
                piece_nodes[st.a as usize].push((id, pos));
                piece_nodes[st.b as usize].push((id, pos));
            }
        }
        let mut g = NavGraph {
            cell,
            rects: rects.rects.clone(),
            strips,
            nodes,
            node_pieces,
            node_strip,
            piece_nodes,
            span_rect: rects.span_rect.clone(),
            rect_part: Vec::new(),
            landmarks: Landmarks::default(),
        };
        g.rect_part = g.parts();
        g.landmarks = g.choose_landmarks(LANDMARKS);
        g
    }

    /// The connected part of each rectangle, numbered from its lowest rectangle.
    fn parts(&self) -> Vec<u32> {
        let nr = self.rects.len();
        let mut part = vec![NONE; nr];
        let mut next = vec![Vec::new(); nr];
        for st in &self.strips {
            next[st.a as usize].push(st.b);
            next[st.b as usize].push(st.a);
        }
        for r in 0..nr {
            if part[r] != NONE {
                continue;
            }
            part[r] = r as u32;
            let mut stack = vec![r as u32];
            while let Some(u) = stack.pop() {
                for &v in &next[u as usize] {
                    if part[v as usize] == NONE {
                        part[v as usize] = r as u32;
                        stack.push(v);
                    }
                }
            }
        }
        part
    }

    /// Dijkstra over the whole graph from one node.
    fn distances_from(&self, src: u32) -> Vec<f32> {
        let n = self.nodes.len();
        let mut d = vec![f32::INFINITY; n];
        let mut via = vec![NONE; n];
        let mut done = vec![false; n];
        let mut heap = BinaryHeap::new();
        d[src as usize] = 0.0;
        heap.push(Open(0.0, src));
        while let Some(Open(du, u)) = heap.pop() {
            let ui = u as usize;
            if done[ui] {
                continue;
            }
            done[ui] = true;
            let pu = self.nodes[ui];
            for piece in self.node_pieces[ui] {
                if piece == via[ui] {
                    continue;
                }
                for &(m, pm) in &self.piece_nodes[piece as usize] {
                    let mi = m as usize;
                    if done[mi] {
                        continue;
                    }
                    let c = du + pu.distance(pm);
                    if c < d[mi] {
                        d[mi] = c;
                        via[mi] = piece;
                        heap.push(Open(c, m));
                    }
                }
            }
        }
        d
    }

    /// Farthest-point landmarks: each next one is the node farthest (by graph distance)
    /// from those chosen so far, so they sit at the ends of floors and dead ends.
    fn choose_landmarks(&self, k: usize) -> Landmarks {
        let n = self.nodes.len();
        if n == 0 {
            return Landmarks::default();
        }
        let farthest = |d: &[f32]| {
            (0..n)
                .filter(|&i| d[i].is_finite())
                .max_by(|&a, &b| d[a].total_cmp(&d[b]))
                .unwrap_or(0) as u32
        };
        let mut first = farthest(&self.distances_from(0));
        let mut tables: Vec<Vec<f32>> = Vec::new();
        let mut nearest = vec![f32::INFINITY; n];
        for _ in 0..k.min(n) {
            let d = self.distances_from(first);
            for (m, &x) in nearest.iter_mut().zip(&d) {
                // Unreached nodes (other components) count as farthest.
                *m = m.min(if x.is_finite() { x } else { f32::MAX });
            }
            tables.push(d);
            let next = (0..n)
                .max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]))
                .unwrap() as u32;
            if nearest[next as usize] <= 0.0 {
                break;
            }
            first = next;
        }
        let k = tables.len();
        let mut dist = vec![0.0; n * k];
        for (l, t) in tables.iter().enumerate() {
            for v in 0..n {
                dist[v * k + l] = t[v];
            }
        }
        Landmarks { k, dist }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Local 3D point of `p` (x, z) on rectangle `r`, clamped into its box of cell centres.
    fn on_rect(&self, r: u32, p: Vec2) -> Vec3 {
        let rc = &self.rects[r as usize];
        let c = self.cell;
        let x =
            p.x.clamp((rc.x0 as f32 + 0.5) * c, (rc.x1 as f32 - 0.5) * c);
        let z =
            p.y.clamp((rc.z0 as f32 + 0.5) * c, (rc.z1 as f32 - 0.5) * c);
        Vec3::new(x, rc.height_at(x / c, z / c), z)
    }

    /// Shortest path between two world points for the surface this graph was built on.
    pub fn find_path(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        from: DVec3,
        to: DVec3,
    ) -> PathResult {
        let snap = |w: DVec3, what: &str| -> Result<(u32, Vec3), String> {
            let l = vox.to_local(w);
            match snap_point(vox, l, |s| surf.reached[s]) {
                Ok(s) => {
                    let r = self.span_rect[s as usize];
                    Ok((r, self.on_rect(r, Vec2::new(l.x, l.z))))
                }
                Err(_) => Err(format!(
                    "the {what} {:.2},{:.2},{:.2} is not on the '{}' driving surface",
                    w.x, w.y, w.z, surf.class.name
                )),
            }
        };
        let (rs, ps) = match snap(from, "start") {
            Ok(v) => v,
            Err(e) => return PathResult::not_found(e),
        };
        let (rg, pg) = match snap(to, "goal") {
            Ok(v) => v,
            Err(e) => return PathResult::not_found(e),
        };
        let pieces = match self.corridor(rs, ps, rg, pg) {
            Some(p) => p,
            None => {
                return PathResult::not_found(format!(
                    "the goal is not reachable from the start for '{}'",
                    surf.class.name
                ));
            }
        };
        let mut local = self.straighten(&pieces, ps, pg);
        // A second pass sees past the first one's new corners; it only pays when the first
        // one cut something.
        for _ in 0..2 {
            match self.pull_string(vox, surf, &local) {
                Some(p) if p != local => {
                    let len = |p: &[Vec3]| p.windows(2).map(|w| w[0].distance(w[1])).sum::<f32>();
                    if len(&p) >= len(&local) - 1e-4 {
                        break;
                    }
                    local = p;
                }
                _ => break,
            }
        }

        let local = self.tighten(vox, surf, local);

        let points: Vec<DVec3> = local.iter().map(|&p| vox.to_world(p)).collect();
        let length_m = points.windows(2).map(|w| w[0].distance(w[1])).sum();
        PathResult {
            found: true,
            points,
            length_m,
            reason: None,
        }
    }

    /// A* over gate end points; returns the sequence of pieces the best path runs through.
    fn corridor(&self, rs: u32, ps: Vec3, rg: u32, pg: Vec3) -> Option<Vec<u32>> {
        if rs == rg {
            return Some(vec![rs]);
        }
        if self.rect_part[rs as usize] != self.rect_part[rg as usize] {
            return None;
        }
        let n = self.nodes.len();
        let goal = n as u32;
        SCRATCH
            .with(|cell| {
                let mut sc = cell.borrow_mut();
                sc.reset(n + 1);
                let Scratch { now, state } = &mut *sc;
                let now = *now;
                // Lazily reset entries: an entry counts only if stamped in this query.
                let fresh = State {
                    stamp: now,
                    g: f32::INFINITY,
                    h: f32::NAN,
                    parent: NONE,
                    via: NONE,
                    closed: false,
                };
                let mut heap = BinaryHeap::new();
                // Landmark distances of the goal point, through the nodes of its rectangle.
                let k = self.landmarks.k;
                let ld = &self.landmarks.dist;
                let mut goal_d = [f32::INFINITY; LANDMARKS];
                for &(m, pm) in &self.piece_nodes[rg as usize] {
                    let e = pm.distance(pg);
                    for (l, gd) in goal_d[..k].iter_mut().enumerate() {
                        *gd = gd.min(ld[m as usize * k + l] + e);
                    }
                }
                // Every node the wave meets is in the goal's part, so it reaches exactly the
                // landmarks the goal reaches.
                let mut valid = [0usize; LANDMARKS];
                let mut nv = 0;
                for (l, gd) in goal_d[..k].iter().enumerate() {
                    if gd.is_finite() {
                        valid[nv] = l;
                        nv += 1;
                    }
                }
                let h = |m: usize, pm: Vec3| {
                    let dm = &ld[m * k..m * k + k];
                    let mut best = pm.distance(pg);
                    for &l in &valid[..nv] {
                        best = best.max((goal_d[l] - dm[l]).abs());
                    }
                    best
                };
                for &(m, pm) in &self.piece_nodes[rs as usize] {
                    let st = &mut state[m as usize];
                    *st = fresh;
                    st.h = h(m as usize, pm);
                    st.g = ps.distance(pm);
                    st.via = rs;
                    heap.push(Open(st.g + st.h, m));
                }
                state[n] = fresh;
                while let Some(Open(_, u)) = heap.pop() {
                    if u == goal {
                        break;
                    }
                    let ui = u as usize;
                    if state[ui].closed {
                        continue;
                    }
                    state[ui].closed = true;
                    let pu = self.nodes[ui];
                    let State { g: gu, via, .. } = state[ui];
                    for piece in self.node_pieces[ui] {
                        if piece == via {
                            // Going on inside the piece we came through is never shorter.
                            continue;
                        }
                        if piece == rg {
                            let c = gu + pu.distance(pg);
                            let sg = &mut state[n];
                            if c < sg.g {
                                sg.g = c;
                                sg.parent = u;
                                sg.via = piece;
                                heap.push(Open(c, goal));
                            }
                        }
                        // A node whose estimate is past the best path to the goal found so
                        // far cannot improve it (the heuristic is consistent).
                        let bound = state[n].g;
                        for &(m, pm) in &self.piece_nodes[piece as usize] {
                            let st = &mut state[m as usize];
                            if st.stamp != now {
                                *st = fresh;
                            }
                            if st.closed {
                                continue;
                            }
                            let c = gu + pu.distance(pm);
                            if c < st.g {
                                if st.h.is_nan() {
                                    st.h = h(m as usize, pm);
                                }
                                if c + st.h < bound {
                                    st.g = c;
                                    st.parent = u;
                                    st.via = piece;
                                    heap.push(Open(c + st.h, m));
                                }
                            }
                        }
                    }
                }
                let g = &*state;
                if !g[n].g.is_finite() {
                    return None;
                }
                let mut seq = vec![rg];
                let mut cur = g[n].parent;
                while cur != NONE {
                    seq.push(self.node_strip[cur as usize]);
                    seq.push(g[cur as usize].via);
                    cur = g[cur as usize].parent;
                }
                Some(seq)
            })
            .map(|mut seq| {
                seq.reverse();
                seq.dedup();
                // Drop excursions that come straight back (X, Y, X -> X).
                let mut out: Vec<u32> = Vec::with_capacity(seq.len());
                for p in seq {
                    if out.len() >= 2 && out[out.len() - 2] == p {
                        out.pop();
                    } else if out.last() != Some(&p) {
                        out.push(p);
                    }
                }
                out
            })
    }

    /// Funnel through the gates between consecutive pieces, then lifts the result onto the
    /// surface with a point at every gate crossing.
    fn straighten(&self, pieces: &[u32], ps: Vec3, pg: Vec3) -> Vec<Vec3> {
        let nr = self.rects.len() as u32;
        // Gates with (left, right) as seen along the direction of travel.
        let mut gates: Vec<(Vec2, Vec2, Gate)> = Vec::new();
        for w in pieces.windows(2) {
            let (from, to) = (w[0], w[1]);
            let (strip, forward, entering) = if to >= nr {
                let st = &self.strips[(to - nr) as usize];
                (st, st.a == from, true)
            } else {
                let st = &self.strips[(from - nr) as usize];
                (st, st.b == to, false)
            };
            let gate = match (forward, entering) {
                (true, true) | (false, false) => strip.gate_a,
                (true, false) | (false, true) => strip.gate_b,
            };
            let dir = if forward { strip.dir } else { -strip.dir };
            let (l, r) = oriented(&gate, dir);
            gates.push((l, r, gate));
        }
        let s2 = Vec2::new(ps.x, ps.z);
        let g2 = Vec2::new(pg.x, pg.z);
        let bends = funnel(s2, g2, &gates);
        // Heights: every gate crossing, in order, on its rectangle's plane.
        let mut out = vec![ps];
        let mut seg = 0usize;
        for (_, _, gate) in &gates {
            // Find the crossing of the bend polyline with this gate, moving forward only.
            while seg + 1 < bends.len() {
                if let Some(p) = segment_cross(bends[seg], bends[seg + 1], gate.a, gate.b) {
                    let y =
                        self.rects[gate.rect as usize].height_at(p.x / self.cell, p.y / self.cell);
                    out.push(Vec3::new(p.x, y, p.y));
                    break;
                }
                seg += 1;
            }
        }
        out.push(pg);
        simplify(out)
    }
}

/// A gate's (left, right) end points as seen when crossing it along `dir`.
fn oriented(g: &Gate, dir: Vec2) -> (Vec2, Vec2) {
    let mid = (g.a + g.b) * 0.5;
    if cross(dir, g.a - mid) > 0.0 {
        (g.a, g.b)
    } else {
        (g.b, g.a)
    }
}

/// Cell-centre grid coordinates of a local point: centres sit on integers.
fn centre_coords(cell: f32, p: Vec2) -> Vec2 {
    p / cell - Vec2::splat(0.5)
}

impl NavGraph {
    /// Span of the surface at the cell containing local `p` on the layer closest to `y`.
    fn span_at(&self, vox: &Voxels, surf: &DrivingSurface, p: Vec3) -> Option<u32> {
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
    /// segment keeps the clearance everywhere. Returns the segment lifted onto the surface
    /// (a point wherever the height profile may bend) without `a`, or `None` when blocked.
    fn line_of_sight(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        a: Vec3,
        b: Vec3,
    ) -> Option<Vec<Vec3>> {
        let links = &surf.links;
        let ua = centre_coords(self.cell, Vec2::new(a.x, a.z));
        let ub = centre_coords(self.cell, Vec2::new(b.x, b.z));
        let d = ub - ua;
        let len = d.length();
        if len < 1e-6 {
            return Some(vec![b]);
        }
        let start = self.span_at(vox, surf, a)?;
        let (sx, sz) = vox.span_cell(start as usize);
        let eps = 1e-3;
        let a1 = ua + d / len * eps;
        let (mut i, mut j) = (a1.x.floor() as i64, a1.y.floor() as i64);
        // Span at corner (i, j) of the first square, from the start cell.
        let mut s00 = start;
        if (sx as i64) > i {
            s00 = links[s00 as usize][0];
        }
        if s00 != NONE && (sz as i64) > j {
            s00 = links[s00 as usize][3];
        }
        if s00 == NONE || (sx as i64 - i).abs() > 1 || (sz as i64 - j).abs() > 1 {
            return None;
        }
        let corners = |s00: u32| -> Option<[u32; 4]> {
            let s10 = links[s00 as usize][2];
            let s01 = links[s00 as usize][1];
            if s10 == NONE || s01 == NONE {
                return None;
            }
            let s11 = links[s10 as usize][1];
            if s11 == NONE || links[s01 as usize][2] != s11 {
                return None;
            }
            Some([s00, s10, s01, s11])
        };
        let height = |c: [u32; 4], u: Vec2, i: i64, j: i64| bilinear(vox, c, u, i, j);
        let to_local =
            |u: Vec2, y: f32| Vec3::new((u.x + 0.5) * self.cell, y, (u.y + 0.5) * self.cell);
        let rect_of = |c: [u32; 4]| c.map(|s| self.span_rect[s as usize]);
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
        let mut sig = rect_of(c);
        let mut out = Vec::new();
        loop {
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
                s00 = links[c[0] as usize][if step_x > 0 { 2 } else { 0 }];
            } else {
                j += step_z;
                t_z += dt_z;
                s00 = links[c[0] as usize][if step_z > 0 { 1 } else { 3 }];
            }
            if s00 == NONE {
                return None;
            }
            c = corners(s00)?;
            let new_sig = rect_of(c);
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
        Some(out)
    }

    /// Whether the path bends at a cell centre `v` around a unit square that is off the
    /// surface on the inner side of the turn: the funnel's bends at obstacle corners.
    fn tight_corner(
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
        let links = &surf.links;
        let full = |s00: u32| {
            if s00 == NONE {
                return false;
            }
            let s10 = links[s00 as usize][2];
            let s01 = links[s00 as usize][1];
            s10 != NONE
                && s01 != NONE
                && links[s10 as usize][1] != NONE
                && links[s10 as usize][1] == links[s01 as usize][2]
        };
        let step = |s: u32, d: usize| {
            if s == NONE {
                NONE
            } else {
                links[s as usize][d]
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
    fn pull_string(&self, vox: &Voxels, surf: &DrivingSurface, path: &[Vec3]) -> Option<Vec<Vec3>> {
        if path.len() <= 2 {
            return None;
        }
        let mut out = vec![path[0]];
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
            // Look a few bends ahead only: long sight lines rarely pay for their walk.
            for j in (i + 2..path.len().min(i + 1 + PULL_AHEAD)).rev() {
                if let Some(pts) = self.line_of_sight(vox, surf, path[i], path[j]) {
                    next = Some((j, pts));
                    break;
                }
            }
            match next {
                Some((j, pts)) => {
                    out.extend(pts);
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
const LAYER: f32 = 0.3;
/// How far (m) the surface may leave a straight segment's height profile.
const HEIGHT_SLACK: f32 = 0.02;

/// The span of cell (cx, cz) nearest height `y` that the vehicle's centre may come near:
/// reached, or on the surface's component close to its border.
fn layer_span(vox: &Voxels, surf: &DrivingSurface, cx: i64, cz: i64, y: f32) -> Option<u32> {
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
fn square(vox: &Voxels, surf: &DrivingSurface, i: i64, j: i64, y: f32) -> Option<[u32; 4]> {
    Some([
        layer_span(vox, surf, i, j, y)?,
        layer_span(vox, surf, i + 1, j, y)?,
        layer_span(vox, surf, i, j + 1, y)?,
        layer_span(vox, surf, i + 1, j + 1, y)?,
    ])
}

/// Bilinear height over square (i, j) at lattice point `u` (cell centres on integers).
fn bilinear(vox: &Voxels, c: [u32; 4], u: Vec2, i: i64, j: i64) -> f32 {
    let fx = (u.x - i as f32).clamp(0.0, 1.0);
    let fz = (u.y - j as f32).clamp(0.0, 1.0);
    let h = |s: u32| vox.spans[s as usize].height;
    let lo = h(c[0]) + (h(c[1]) - h(c[0])) * fx;
    let hi = h(c[2]) + (h(c[3]) - h(c[2])) * fx;
    lo + (hi - lo) * fz
}

/// Height of the surface at local (x, z) `w`, on the layer near `y`.
fn surface_y(vox: &Voxels, surf: &DrivingSurface, w: Vec2, y: f32) -> Option<f32> {
    let u = centre_coords(vox.cell, w);
    let (i, j) = (u.x.floor() as i64, u.y.floor() as i64);
    Some(bilinear(vox, square(vox, surf, i, j, y)?, u, i, j))
}

/// The last few border edges tested against one segment: corners along a wall share its
/// edge, and neighbouring tiles list it too.
#[derive(Default)]
struct Tested {
    ids: [u32; 8],
    next: usize,
}

impl Tested {
    /// Whether edge `e` is new to the segment; remembers it.
    fn first_time(&mut self, e: u32) -> bool {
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
    fn clear_path(&self, vox: &Voxels, surf: &DrivingSurface, pts: &[Vec3]) -> bool {
        pts.windows(2)
            .all(|w| self.clear_tiles(vox, surf, w[0], w[1]))
    }

    fn clear_tiles(&self, vox: &Voxels, surf: &DrivingSurface, a: Vec3, b: Vec3) -> bool {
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
            let edges = &border.tile_edges
                [border.tile_start[t] as usize..border.tile_start[t + 1] as usize];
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
    fn clear_walk(&self, vox: &Voxels, surf: &DrivingSurface, a: Vec3, b: Vec3) -> bool {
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
                let r = &self.rects[self.span_rect[s as usize] as usize];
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

impl NavGraph {
    /// Takes up the lattice's slack: each bend of the path sits at a cell centre, up to a
    /// cell farther from the obstacle it wraps than the clearance needs. Each run of bends
    /// near a border becomes the taut string round circles of the clearance radius about
    /// the nearest border points (see [`taut`]); where that string is not clear (see
    /// [`NavGraph::clear_path`]), each bend moves towards its border point as far as its two
    /// segments stay clear.
    fn tighten(&self, vox: &Voxels, surf: &DrivingSurface, path: Vec<Vec3>) -> Vec<Vec3> {
        let border = &surf.border;
        let n = path.len();
        if border.radius <= 0.0 || border.cells.is_empty() || n < 3 {
            return path;
        }
        let cell = vox.cell;
        let radius = border.radius * cell;
        let flat = |q: Vec3| Vec2::new(q.x, q.z);
        // The border point each bend wraps, with the side it keeps it on and its turn.
        let mut wraps: Vec<Option<(Vec2, f32, f32)>> = vec![None; n];
        for i in 1..n - 1 {
            let (a2, v2, b2) = (flat(path[i - 1]), flat(path[i]), flat(path[i + 1]));
            let (din, dout) = (v2 - a2, b2 - v2);
            let turn = cross(din, dout);
            if turn.abs() <= 1e-3 * din.length() * dout.length() {
                continue;
            }
            let Some((cx, cz)) = vox.cell_of(v2.x, v2.y) else {
                continue;
            };
            // The nearest border point on the inner side of the turn, among those the
            // cells around the bend know.
            let inner = (a2 - v2).normalize_or_zero() + dout.normalize_or_zero();
            let near = |q: &Vec2| (*q - v2).dot(inner) > 0.0;
            // Nearest point to the bend of the border edge cell (dx, dz) from it knows.
            let border_point = |dx: i64, dz: i64| {
                layer_span(vox, surf, cx as i64 + dx, cz as i64 + dz, path[i].y)
                    .and_then(|s| border.edge(s as usize))
                    .map(|e| e.nearest(v2 / cell) * cell)
            };
            // The bend's own cell knows the nearest border point; when that is on the
            // outer side, look three by three cells, one cell further into the turn.
            let mut best: Option<Vec2> = border_point(0, 0).filter(near);
            let dir = inner.normalize_or_zero();
            let shift = |v: f32| (v.abs() > 0.38) as i64 * v.signum() as i64;
            let (sx, sz) = (shift(dir.x), shift(dir.y));
            let window = if best.is_some() { 0..0 } else { sz - 1..sz + 2 };
            for dz in window {
                for dx in sx - 1..=sx + 1 {
                    let Some(q) = border_point(dx, dz) else {
                        continue;
                    };
                    if near(&q) && best.is_none_or(|b| q.distance(v2) < b.distance(v2)) {
                        best = Some(q);
                    }
                }
            }
            if let Some(q) = best
                && v2.distance(q) <= radius + 2.0 * cell
            {
                wraps[i] = Some((q, turn.signum(), turn.atan2(din.dot(dout)).abs()));
            }
        }
        let mut out = vec![path[0]];
        let mut i = 1;
        while i < n {
            if wraps[i].is_none() {
                out.push(path[i]);
                i += 1;
                continue;
            }
            let mut j = i;
            while wraps[j].is_some() {
                j += 1;
            }
            let (a, b) = (*out.last().unwrap(), path[j]);
            let mut anchors = vec![Anchor::point(flat(a))];
            for &(q, side, turn) in wraps[i..j].iter().flatten() {
                match anchors.last_mut() {
                    Some(l) if l.r != 0.0 && l.c.distance(q) < 1e-3 && l.r.signum() == side => {
                        l.turn += turn;
                    }
                    _ => anchors.push(Anchor {
                        c: q,
                        r: side * radius * (1.0 + 1e-3),
                        turn,
                    }),
                }
            }
            anchors.push(Anchor::point(flat(b)));
            let len = |p: &[Vec3]| p.windows(2).map(|w| w[0].distance(w[1])).sum::<f32>();
            let mut old = vec![a];
            old.extend_from_slice(&path[i..j]);
            old.push(b);
            // On a flat run the new points keep its height; the check below confirms it.
            let flat_run = old.iter().all(|p| (p.y - a.y).abs() < 1e-4);
            let lifted = taut(&anchors).and_then(|pts| {
                let mut run = vec![a];
                for &w in &pts[1..pts.len() - 1] {
                    let y = if flat_run {
                        a.y
                    } else {
                        surface_y(vox, surf, w, path[i].y)?
                    };
                    run.push(Vec3::new(w.x, y, w.y));
                }
                run.push(b);
                let ok = self.clear_path(vox, surf, &run);
                (ok && len(&run) < len(&old)).then_some(run)
            });
            match lifted {
                Some(run) => out.extend_from_slice(&run[1..run.len() - 1]),
                None => {
                    for k in i..j {
                        let (q, _, _) = wraps[k].unwrap();
                        let v = path[k];
                        let a = *out.last().unwrap();
                        let moved = self.nudge(vox, surf, a, v, path[k + 1], q, radius);
                        out.push(moved.unwrap_or(v));
                    }
                }
            }
            i = j;
        }
        simplify(out)
    }

    /// `v` moved towards the border point `q` until it is `radius` away, or halfway or a
    /// quarter of the way there, whichever first keeps both segments clear.
    #[allow(clippy::too_many_arguments)]
    fn nudge(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        a: Vec3,
        v: Vec3,
        b: Vec3,
        q: Vec2,
        radius: f32,
    ) -> Option<Vec3> {
        let v2 = Vec2::new(v.x, v.z);
        let dist = v2.distance(q);
        let slack = dist - radius * (1.0 + 1e-3);
        if slack <= 0.0 {
            return None;
        }
        let target = v2 + (q - v2) * (slack / dist);
        [1.0, 0.5, 0.25].into_iter().find_map(|t| {
            let w = v2.lerp(target, t);
            let w = Vec3::new(w.x, surface_y(vox, surf, w, v.y)?, w.y);
            self.clear_path(vox, surf, &[a, w, b]).then_some(w)
        })
    }
}

/// What the tightened path wraps: a circle round a border point, kept on the left of
/// travel for a positive radius and on the right for a negative one; or a fixed point.
#[derive(Debug, Clone, Copy)]
struct Anchor {
    c: Vec2,
    r: f32,
    /// How far (rad) the lattice path turned round it.
    turn: f32,
}

impl Anchor {
    fn point(c: Vec2) -> Anchor {
        Anchor {
            c,
            r: 0.0,
            turn: 0.0,
        }
    }
}

fn perp(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// Direction of the common tangent from anchor `a` to anchor `b`: a path along it leaves
/// `a` at `a.c - a.r * perp(t)` and meets `b` at `b.c - b.r * perp(t)`.
fn tangent(a: &Anchor, b: &Anchor) -> Option<Vec2> {
    let d = b.c - a.c;
    let rho = b.r - a.r;
    let l2 = d.length_squared();
    let lam2 = l2 - rho * rho;
    if lam2 <= 1e-10 {
        return None;
    }
    Some((d * lam2.sqrt() - perp(d) * rho) / l2)
}

/// How far (rad) a path turns at circle `a` between tangent directions `ti` and `to`, in
/// its own sense: negative when the path would not touch it.
fn turning(a: &Anchor, ti: Vec2, to: Vec2) -> f32 {
    let th = cross(ti, to).atan2(ti.dot(to)) * a.r.signum();
    // Round the end of a thin wall a path may turn further than half round.
    if th < 0.0 && a.turn > 2.5 {
        th + std::f32::consts::TAU
    } else {
        th
    }
}

/// The taut string from the first anchor to the last (fixed points) that keeps each circle
/// between on its side: circles it does not touch are dropped, and each arc becomes a
/// polygon whose sides touch the circle, so the path keeps the radius. `None` when two
/// circles overlap so that no such string exists.
fn taut(anchors: &[Anchor]) -> Option<Vec<Vec2>> {
    let mut act = anchors.to_vec();
    let dirs = loop {
        let dirs: Vec<Vec2> = act
            .windows(2)
            .map(|w| tangent(&w[0], &w[1]))
            .collect::<Option<_>>()?;
        let worst = (1..act.len() - 1)
            .map(|k| (k, turning(&act[k], dirs[k - 1], dirs[k])))
            .filter(|&(_, th)| th < -1e-4)
            .min_by(|x, y| x.1.total_cmp(&y.1));
        match worst {
            Some((k, _)) => {
                act.remove(k);
            }
            None => break dirs,
        }
    };
    const STEP: f32 = std::f32::consts::PI / 12.0;
    let mut out = vec![act[0].c];
    for k in 1..act.len() - 1 {
        let a = &act[k];
        let th = turning(a, dirs[k - 1], dirs[k]).max(0.0);
        let parts = ((th / STEP).ceil() as usize).max(1);
        let phi = th / parts as f32;
        let from = -perp(dirs[k - 1]) * a.r;
        let reach = a.r.abs() / (phi * 0.5).cos();
        for m in 0..parts {
            let ang = a.r.signum() * (m as f32 + 0.5) * phi;
            out.push(a.c + Vec2::from_angle(ang).rotate(from).normalize() * reach);
        }
    }
    out.push(act[act.len() - 1].c);
    Some(out)
}

/// Search state of one node in one query.
#[derive(Clone, Copy)]
struct State {
    /// Query the entry belongs to; older entries read as fresh.
    stamp: u32,
    g: f32,
    /// Heuristic, NaN until computed.
    h: f32,
    parent: u32,
    /// Piece the best path so far reached this node through.
    via: u32,
    closed: bool,
}

/// Per-thread search state, reused between queries and reset lazily by stamps.
#[derive(Default)]
struct Scratch {
    now: u32,
    state: Vec<State>,
}

impl Scratch {
    fn reset(&mut self, n: usize) {
        let stale = State {
            stamp: 0,
            g: f32::INFINITY,
            h: f32::NAN,
            parent: NONE,
            via: NONE,
            closed: false,
        };
        if self.state.len() < n {
            self.state.resize(n, stale);
        }
        self.now = self.now.wrapping_add(1);
        if self.now == 0 {
            self.state.fill(stale);
            self.now = 1;
        }
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// Min-heap entry.
#[derive(PartialEq)]
struct Open(f32, u32);

impl Eq for Open {}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Where segment p-q meets gate a-b (inclusive, with a little slack), if it does.
fn segment_cross(p: Vec2, q: Vec2, a: Vec2, b: Vec2) -> Option<Vec2> {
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

/// Drops points that lie on the straight 3D line between their neighbours.
fn simplify(pts: Vec<Vec3>) -> Vec<Vec3> {
    let mut out: Vec<Vec3> = Vec::with_capacity(pts.len());
    for p in pts {
        if let Some(&last) = out.last()
            && last.distance(p) < 1e-5
        {
            continue;
        }
        if out.len() >= 2 {
            let a = out[out.len() - 2];
            let b = out[out.len() - 1];
            let ab = b - a;
            let ap = p - a;
            if ab.cross(ap).length() <= 1e-5 * ap.length().max(1e-6) && ab.dot(ap) > 0.0 {
                out.pop();
            }
        }
        out.push(p);
    }
    out
}

/// Simple stupid funnel (Mononen) over gates given as (left, right) points in x, z.
fn funnel(start: Vec2, goal: Vec2, gates: &[(Vec2, Vec2, Gate)]) -> Vec<Vec2> {
    let mut portals: Vec<(Vec2, Vec2)> = Vec::with_capacity(gates.len() + 2);
    portals.push((start, start));
    portals.extend(gates.iter().map(|g| (g.0, g.1)));
    portals.push((goal, goal));
    // Signed area: > 0 when c lies to the right of a->b in this convention.
    let tri = |a: Vec2, b: Vec2, c: Vec2| {
        let u = b - a;
        let v = c - a;
        v.x * u.y - u.x * v.y
    };
    let same = |a: Vec2, b: Vec2| a.distance_squared(b) < 1e-12;
    let mut path = vec![start];
    let (mut apex, mut left, mut right) = (start, portals[0].0, portals[0].1);
    let (mut left_i, mut right_i) = (0usize, 0usize);
    let mut i = 1;
    while i < portals.len() {
        let (l, r) = portals[i];
        if tri(apex, right, r) <= 0.0 {
            if same(apex, right) || tri(apex, left, r) > 0.0 {
                right = r;
                right_i = i;
            } else {
                path.push(left);
                apex = left;
                right = apex;
                right_i = left_i;
                i = left_i + 1;
                continue;
            }
        }
        if tri(apex, left, l) >= 0.0 {
            if same(apex, left) || tri(apex, right, l) < 0.0 {
                left = l;
                left_i = i;
            } else {
                path.push(right);
                apex = right;
                left = apex;
                left_i = right_i;
                i = right_i + 1;
                continue;
            }
        }
        i += 1;
    }
    if !same(*path.last().unwrap(), goal) {
        path.push(goal);
    }
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate(a: Vec2, b: Vec2) -> Gate {
        Gate { a, b, rect: 0 }
    }

    #[test]
    fn funnel_bends_at_the_inner_corner_either_way_round() {
        // Corridor east along z in 0..1, then north along x in 9..10: an L turning left
        // or right depending on the sign of z.
        for sign in [1.0f32, -1.0] {
            let v = |x: f32, z: f32| Vec2::new(x, z * sign);
            let g1 = gate(v(9.0, 0.0), v(9.0, 1.0));
            let g2 = gate(v(9.0, 1.0), v(10.0, 1.0));
            let mut gates = Vec::new();
            for (g, dir) in [(g1, Vec2::X), (g2, Vec2::new(0.0, sign))] {
                let (l, r) = oriented(&g, dir);
                gates.push((l, r, g));
            }
            let path = funnel(v(0.5, 0.5), v(9.5, 9.0), &gates);
            assert_eq!(path.len(), 3, "{path:?}");
            assert!(path[1].distance(v(9.0, 1.0)) < 1e-5, "{path:?}");
        }
    }

    /// Length of a polyline in the plane.
    fn length(p: &[Vec2]) -> f32 {
        p.windows(2).map(|w| w[0].distance(w[1])).sum()
    }

    #[test]
    fn the_taut_string_wraps_a_circle_it_meets_and_skips_one_it_misses() {
        // From (-5, 0.5) to (5, 0.5) with the unit circle round the origin on the left:
        // the string passes below it along two tangents and an arc of 0.6 rad.
        let (a, b) = (Vec2::new(-5.0, 0.5), Vec2::new(5.0, 0.5));
        let circle = Anchor {
            c: Vec2::ZERO,
            r: 1.0,
            turn: 0.6,
        };
        let p = taut(&[Anchor::point(a), circle, Anchor::point(b)]).unwrap();
        let exact = 2.0 * (a.length_squared() - 1.0).sqrt() + 0.6000;
        assert!(
            (length(&p) - exact).abs() < 0.005,
            "{} vs {exact}: {p:?}",
            length(&p)
        );
        for w in p.windows(2) {
            let t = (-w[0]).dot(w[1] - w[0]) / w[0].distance_squared(w[1]);
            let closest = w[0].lerp(w[1], t.clamp(0.0, 1.0));
            assert!(closest.length() >= 1.0 - 1e-4, "{w:?} cuts the circle");
            assert!(closest.y < 0.0 || w[0].y > 0.0, "passes above: {p:?}");
        }
        // Kept on the right instead, the same circle is not in the way of a string that
        // runs above it.
        let right = Anchor { r: -1.0, ..circle };
        let (a, b) = (Vec2::new(-5.0, 1.5), Vec2::new(5.0, 1.5));
        let p = taut(&[Anchor::point(a), right, Anchor::point(b)]).unwrap();
        assert_eq!(p, vec![a, b]);
    }

    #[test]
    fn funnel_goes_straight_when_it_can() {
        let g = gate(Vec2::new(5.0, -1.0), Vec2::new(5.0, 1.0));
        let (l, r) = oriented(&g, Vec2::X);
        let path = funnel(Vec2::ZERO, Vec2::new(10.0, 0.5), &[(l, r, g)]);
        assert_eq!(path.len(), 2);
    }
}
