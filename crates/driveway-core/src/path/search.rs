//! The query: snapping both ends onto the surface, then A* over the gate nodes (guided by
//! the ALT landmarks) for the corridor of pieces.

use super::*;
use crate::order::{packed_id, packed_key};
use glam::{BVec4A, Vec4};

/// The path cut where it enters or leaves a speed-limited lane, with the time at each point:
/// each piece at the lowest of the vehicle's speed and the limits of the lanes holding it.
pub(super) fn timed(class: &VehicleClass, points: Vec<DVec3>) -> (Vec<DVec3>, Vec<f64>) {
    let speed = class.speed as f64;
    let limited: Vec<&Zone> = class
        .lanes
        .iter()
        .filter(|z| z.speed_limit.is_some_and(|v| v < speed))
        .collect();
    let mut out = Vec::with_capacity(points.len());
    let mut times = Vec::with_capacity(points.len());
    let Some(&first) = points.first() else {
        return (out, times);
    };
    out.push(first);
    times.push(0.0);
    let mut t = 0.0;
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let mut cuts = vec![0.0, 1.0];
        for z in &limited {
            for [u, v] in z.clip(a, b) {
                cuts.extend([u, v]);
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
        for c in cuts.windows(2) {
            let mid = a.lerp(b, (c[0] + c[1]) * 0.5);
            let v = limited
                .iter()
                .filter(|z| z.contains(mid))
                .filter_map(|z| z.speed_limit)
                .fold(speed, f64::min);
            let q = a.lerp(b, c[1]);
            t += a.lerp(b, c[0]).distance(q) / v;
            out.push(q);
            times.push(t);
        }
    }
    (out, times)
}

impl NavGraph {
    /// Local 3D point of `p` (x, z) on rectangle `r`, clamped into its box of cell centres.
    pub(super) fn on_rect(&self, r: u32, p: Vec2) -> Vec3 {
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
        self.find_path_as(vox, surf, &surf.class, from, to)
    }

    /// [`NavGraph::find_path`] for `class`, a vehicle that shares the surface (the same
    /// limits) but may be faster or slower than the one it was grown for: the candidates
    /// are timed, and the quickest chosen, at its own speed.
    pub fn find_path_as(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        class: &VehicleClass,
        from: DVec3,
        to: DVec3,
    ) -> PathResult {
        let [(rs, ps), (rg, pg)] = match self.snap_ends(vox, surf, class, from, to) {
            Ok(ends) => ends,
            Err(e) => return PathResult::not_found(e),
        };
        let (pieces, hops) = match self.corridor(rs, ps, rg, pg) {
            Some(p) => p,
            None => {
                let class = class.name.clone();
                let reason = if self.directed
                    && self.rect_part[rs as usize] == self.rect_part[rg as usize]
                {
                    PathError::AgainstOneWay {
                        class,
                        zones: self.one_way_zones(),
                    }
                } else {
                    PathError::Unreachable { class }
                };
                return PathResult::not_found(reason);
            }
        };
        let straight = self.straighten(&pieces, ps, pg);
        let mut local = straight.clone();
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
        // Straightening knows the pieces, not the lanes: where a shortcut runs against a
        // one-way rule, or through a slow zone the wave went round, the funnel's path, or
        // else the wave's own hops (each obeys the rule of the rectangle it crosses), stands.
        if self.rules.is_empty() {
            self.quickest(vox, surf, class, vec![local])
        } else {
            self.quickest(vox, surf, class, vec![local, straight, simplify(hops)])
        }
    }

    /// Both ends snapped onto the surface: each end's rectangle and point on it (local).
    fn snap_ends(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        class: &VehicleClass,
        from: DVec3,
        to: DVec3,
    ) -> Result<[(u32, Vec3); 2], PathError> {
        let snap = |w: DVec3, end: &'static str| -> Result<(u32, Vec3), PathError> {
            let l = vox.to_local(w);
            let s = snap_point(vox, l, |s| surf.reached[s]).map_err(|_| PathError::OffSurface {
                end,
                point: w,
                class: class.name.clone(),
            })?;
            let r = self.piece_of(vox, s as usize);
            Ok((r, self.on_rect(r, Vec2::new(l.x, l.z))))
        };
        Ok([snap(from, "start")?, snap(to, "goal")?])
    }

    /// The quickest of the candidate local paths that obeys the one-way rules, timed, as
    /// the result; the last one (the wave's own hops, or the only one) always stands.
    fn quickest(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        class: &VehicleClass,
        candidates: Vec<Vec<Vec3>>,
    ) -> PathResult {
        let last = candidates.len() - 1;
        let world = |l: &[Vec3]| l.iter().map(|&p| vox.to_world(p)).collect::<Vec<DVec3>>();
        let (points, times) = candidates
            .into_iter()
            .enumerate()
            .filter(|(i, l)| *i == last || !self.directed || self.obeys_one_way(vox, surf, l))
            .map(|(_, l)| timed(class, world(&l)))
            .min_by(|a, b| {
                a.1.last()
                    .unwrap_or(&0.0)
                    .total_cmp(b.1.last().unwrap_or(&0.0))
            })
            .expect("the last candidate always stands");
        let length_m = points.windows(2).map(|w| w[0].distance(w[1])).sum();
        PathResult {
            found: true,
            points,
            length_m,
            time_s: times.last().copied().unwrap_or(0.0),
            times,
            reason: None,
        }
    }

    /// A way from `from` to `to` that keeps clear of the discs `avoid` (world centre, radius
    /// in metres, on the centre's floor) and takes at most about `max_time` seconds: every
    /// rectangle a disc touches is closed, except the start's and the goal's. The path is
    /// the funnel's through the open rectangles (the shortcuts over surface cells would not
    /// see the discs); the one-way rules are obeyed as in `find_path`. For driving round
    /// vehicles that stand in the way.
    pub fn find_path_avoiding(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        from: DVec3,
        to: DVec3,
        avoid: &[(DVec3, f64)],
        max_time: f64,
    ) -> PathResult {
        let [(rs, ps), (rg, pg)] = match self.snap_ends(vox, surf, &surf.class, from, to) {
            Ok(ends) => ends,
            Err(e) => return PathResult::not_found(e),
        };
        let discs: Vec<(Vec3, f32)> = avoid
            .iter()
            .map(|&(c, r)| (vox.to_local(c), r as f32))
            .collect();
        let c = self.cell;
        let closed = |piece: u32| {
            let Some(rc) = self.rects.get(piece as usize) else {
                return false;
            };
            discs.iter().any(|&(d, r)| {
                let x = d.x.clamp(rc.x0 as f32 * c, rc.x1 as f32 * c);
                let z = d.z.clamp(rc.z0 as f32 * c, rc.z1 as f32 * c);
                let y = rc.height_at(x / c, z / c);
                (x - d.x).hypot(z - d.z) < r && (y - d.y).abs() < 1.5
            })
        };
        // Costs are lengths, slowed in speed-limited lanes: never more than time x speed.
        let limit = (max_time * surf.class.speed as f64) as f32;
        let Some((pieces, hops)) = self.corridor_skipping(rs, ps, rg, pg, Some(&closed), limit)
        else {
            return PathResult::not_found(PathError::Unreachable {
                class: surf.class.name.clone(),
            });
        };
        let straight = self.straighten(&pieces, ps, pg);
        self.quickest(vox, surf, &surf.class, vec![straight, simplify(hops)])
    }

    /// Whether every motion along the local path obeys the one-way rule of the surface
    /// cells it crosses (sampled a quarter cell apart, ends excluded: they lie on borders).
    pub fn obeys_one_way(&self, vox: &Voxels, surf: &DrivingSurface, path: &[Vec3]) -> bool {
        let cell = vox.cell;
        // The one-way lanes: direction and ground box (local metres, a cell wider, since a
        // cell's rule is that of its centre). A move that enters no lane it runs against
        // needs no samples.
        let lanes: Vec<(Vec2, Vec2, Vec2)> = surf
            .class
            .lanes
            .iter()
            .filter_map(|z| {
                let [x, y] = z.direction?;
                let (lo, hi) = z.ground_box()?;
                let at = |p: glam::DVec2| {
                    let l = vox.to_local(glam::DVec3::new(p.x, 0.0, p.y));
                    Vec2::new(l.x, l.z)
                };
                let w = Vec2::new(x as f32, y as f32).normalize();
                Some((w, at(lo) - Vec2::splat(cell), at(hi) + Vec2::splat(cell)))
            })
            .collect();
        path.windows(2).all(|w| {
            let d = Vec2::new(w[1].x - w[0].x, w[1].z - w[0].z);
            let len = d.length();
            if len < 1e-6 {
                return true;
            }
            // As `LaneRule::allows` tests each of a rule's directions.
            let tol = 1e-4 * len;
            let (a, b) = (Vec2::new(w[0].x, w[0].z), Vec2::new(w[1].x, w[1].z));
            let (lo, hi) = (a.min(b), a.max(b));
            if !lanes.iter().any(|&(dir, zlo, zhi)| {
                dir.dot(d) < -tol && lo.cmple(zhi).all() && hi.cmpge(zlo).all()
            }) {
                return true;
            }
            let steps = (len / (cell * 0.25)).ceil() as usize;
            (0..steps).all(|i| {
                let p = w[0].lerp(w[1], (i as f32 + 0.5) / steps as f32);
                let Some((cx, cz)) = vox.cell_of(p.x, p.z) else {
                    return true;
                };
                match layer_span(vox, surf, cx as i64, cz as i64, p.y) {
                    Some(s) => surf.lanes.rules[surf.lanes.rule(s as usize) as usize].allows(d),
                    None => true,
                }
            })
        })
    }

    /// A* over gate end points; returns the sequence of pieces the best path runs through
    /// and the gate nodes it hops between.
    pub(super) fn corridor(
        &self,
        rs: u32,
        ps: Vec3,
        rg: u32,
        pg: Vec3,
    ) -> Option<(Vec<u32>, Vec<Vec3>)> {
        self.corridor_skipping(rs, ps, rg, pg, None, f32::INFINITY)
    }

    /// The corridor through pieces other than those `skip` names (the start's and the
    /// goal's pieces are always open), of cost below `limit`. Skipping pieces only lengthens
    /// paths, so the landmark bounds stay admissible (their upper bound round a landmark
    /// does not: it is used only when nothing is skipped); the limit bounds the wave when
    /// the way is shut.
    pub(super) fn corridor_skipping(
        &self,
        rs: u32,
        ps: Vec3,
        rg: u32,
        pg: Vec3,
        skip: Option<&dyn Fn(u32) -> bool>,
        limit: f32,
    ) -> Option<(Vec<u32>, Vec<Vec3>)> {
        if rs == rg && self.hop(rs, ps, pg).is_finite() {
            return Some((vec![rs], vec![ps, pg]));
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
                let Scratch { now, state, heap } = &mut *sc;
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
                heap.clear();
                // Landmark distances of the goal point, through the nodes of its rectangle:
                // from each landmark to it, and (directed graphs) from it to each landmark.
                let ld = &self.landmarks.dist;
                let lb = &self.landmarks.back;
                let mut goal_d = [f32::INFINITY; LANDMARKS];
                let mut goal_b = [f32::INFINITY; LANDMARKS];
                let mut start_d = [f32::INFINITY; LANDMARKS];
                if !ld.is_empty() {
                    if !self.directed && skip.is_none() {
                        for &(m, pm) in self.piece_nodes.of(rs) {
                            let e = self.hop(rs, ps, pm);
                            for (sd, d) in start_d.iter_mut().zip(&ld[m as usize]) {
                                *sd = sd.min(d + e);
                            }
                        }
                    }
                    for &(m, pm) in self.piece_nodes.of(rg) {
                        let e = self.hop(rg, pm, pg);
                        for (gd, d) in goal_d.iter_mut().zip(&ld[m as usize]) {
                            *gd = gd.min(d + e);
                        }
                        if self.directed {
                            let e = self.hop(rg, pg, pm);
                            for (gb, b) in goal_b.iter_mut().zip(&lb[m as usize]) {
                                *gb = gb.min(b + e);
                            }
                        }
                    }
                }
                // Every node the wave meets is in the goal's part, so on an undirected graph
                // it reaches exactly the landmarks the goal reaches. On a directed one
                // d(v, goal) >= d(L, goal) - d(L, v) and >= d(v, L) - d(goal, L). Only the
                // landmarks the goal reaches count; the lanes are taken four at a time.
                let quads = |t: &[f32; LANDMARKS]| -> [(Vec4, BVec4A); LANDMARKS / 4] {
                    std::array::from_fn(|j| {
                        let v = Vec4::from_slice(&t[4 * j..]);
                        (v, v.cmplt(Vec4::INFINITY))
                    })
                };
                let (gd, gb) = (quads(&goal_d), quads(&goal_b));
                // No path is longer than the way round any landmark (undirected graphs, no
                // piece skipped): a node whose estimate is past that is never expanded before
                // the goal, so it need not enter the open list. With slack for the rounding
                // of the sums.
                let upper = start_d
                    .iter()
                    .zip(&goal_d)
                    .map(|(a, b)| a + b)
                    .fold(f32::INFINITY, f32::min);
                let upper = upper * (1.0 + 1e-4) + 1e-3;
                let directed = self.directed;
                let h = |m: usize, pm: Vec3| {
                    let best = pm.distance(pg);
                    if ld.is_empty() {
                        return best;
                    }
                    let dm = &ld[m];
                    let mut acc = Vec4::ZERO;
                    if directed {
                        let bm = &lb[m];
                        for j in 0..LANDMARKS / 4 {
                            let d = Vec4::from_slice(&dm[4 * j..]);
                            let b = Vec4::from_slice(&bm[4 * j..]);
                            let lo = Vec4::NEG_INFINITY;
                            acc = acc
                                .max(Vec4::select(gd[j].1, gd[j].0 - d, lo))
                                .max(Vec4::select(gb[j].1, b - gb[j].0, lo));
                        }
                    } else {
                        for j in 0..LANDMARKS / 4 {
                            let d = Vec4::from_slice(&dm[4 * j..]);
                            acc = acc.max(Vec4::select(gd[j].1, (gd[j].0 - d).abs(), Vec4::ZERO));
                        }
                    }
                    best.max(acc.max_element())
                };
                for &(m, pm) in self.piece_nodes.of(rs) {
                    let c = self.hop(rs, ps, pm);
                    if !c.is_finite() {
                        continue;
                    }
                    let st = &mut state[m as usize];
                    if st.stamp == now && st.g <= c {
                        continue;
                    }
                    *st = fresh;
                    st.h = h(m as usize, pm);
                    st.g = c;
                    st.via = rs;
                    heap.push(Reverse(packed_key(st.g + st.h, m)));
                }
                state[n] = fresh;
                while let Some(Reverse(key)) = heap.pop() {
                    let u = packed_id(key);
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
                        if piece != rg && piece != rs && skip.is_some_and(|f| f(piece)) {
                            continue;
                        }
                        if piece == rg {
                            let c = gu + self.hop(piece, pu, pg);
                            let sg = &mut state[n];
                            if c < sg.g {
                                sg.g = c;
                                sg.parent = u;
                                sg.via = piece;
                                heap.push(Reverse(packed_key(c, goal)));
                            }
                        }
                        // A node whose estimate is past the best path to the goal found so
                        // far cannot improve it (the heuristic is consistent).
                        let bound = state[n].g.min(limit).min(upper);
                        for &(m, pm) in self.piece_nodes.of(piece) {
                            let st = &mut state[m as usize];
                            if st.stamp != now {
                                *st = fresh;
                            }
                            if st.closed {
                                continue;
                            }
                            let c = gu + self.hop(piece, pu, pm);
                            if c < st.g {
                                if st.h.is_nan() {
                                    st.h = h(m as usize, pm);
                                }
                                if c + st.h < bound {
                                    st.g = c;
                                    st.parent = u;
                                    st.via = piece;
                                    heap.push(Reverse(packed_key(c + st.h, m)));
                                }
                            }
                        }
                    }
                }
                let g = &*state;
                if !g[n].g.is_finite() {
                    return None;
                }
                // The chain's length first: two pieces and a hop a node, pushed without
                // the doublings' copies.
                let mut len = 0;
                let mut cur = g[n].parent;
                while cur != NONE {
                    len += 1;
                    cur = g[cur as usize].parent;
                }
                let mut seq = Vec::with_capacity(2 * len + 1);
                seq.push(rg);
                let mut hops = Vec::with_capacity(len + 2);
                hops.push(pg);
                let mut cur = g[n].parent;
                while cur != NONE {
                    seq.push(self.node_strip[cur as usize]);
                    seq.push(g[cur as usize].via);
                    hops.push(self.nodes[cur as usize]);
                    cur = g[cur as usize].parent;
                }
                hops.push(ps);
                Some((seq, hops))
            })
            .map(|(mut seq, mut hops)| {
                seq.reverse();
                hops.reverse();
                seq.dedup();
                // Drop excursions that come straight back (X, Y, X -> X); on a directed
                // graph such a detour may be the only way round a one-way rule.
                let mut out: Vec<u32> = Vec::with_capacity(seq.len());
                for p in seq {
                    if !self.directed && out.len() >= 2 && out[out.len() - 2] == p {
                        out.pop();
                    } else if out.last() != Some(&p) {
                        out.push(p);
                    }
                }
                (out, hops)
            })
    }
}

/// Search state of one node in one query.
#[derive(Clone, Copy)]
pub(super) struct State {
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
pub(super) struct Scratch {
    now: u32,
    state: Vec<State>,
    /// The open list, kept for its allocation.
    heap: BinaryHeap<Reverse<u64>>,
}

impl Scratch {
    pub(super) fn reset(&mut self, n: usize) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factory::{FactoryParams, factory, named_points};
    use crate::rects::framed_rects;
    use crate::surface::driving_surface;
    use crate::vehicle::Preset;
    use crate::voxel::{Resolution, VoxelParams, voxelize};

    /// The landmark bound never overestimates: across the three floors of the demo factory
    /// the wave finds corridors exactly as short as with the straight-line bound alone.
    #[test]
    fn the_landmark_bound_finds_corridors_as_short_as_the_straight_line_alone() {
        let params = FactoryParams {
            detail: 1,
            truck_docked: true,
        };
        let scene = factory(&params).build();
        let (_, hi) = scene.local_bounds();
        let grid = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
        let vox = voxelize(&scene, &grid, false);
        let class = Preset::Forklift.class();
        let seed = named_points(&params).floor3_forklift_start;
        let surf = driving_surface(&vox, &class, seed).unwrap();
        let rects = framed_rects(&vox, &surf);
        let (alt, bare) = (
            NavGraph::build(&vox, &rects),
            NavGraph::build_bare(&vox, &rects),
        );
        assert_eq!(
            alt.landmarks.k,
            LANDMARKS,
            "a graph of {} nodes",
            alt.nodes.len()
        );
        let n = alt.nodes.len();
        let len = |p: &[Vec3]| p.windows(2).map(|w| w[0].distance(w[1])).sum::<f32>();
        let (mut compared, mut floors) = (0, 0);
        for k in 0..200 {
            let (a, b) = ((k * 7919) % n, (k * 104_729 + n / 2) % n);
            let (pa, pb) = (alt.nodes[a], alt.nodes[b]);
            let (ra, rb) = (alt.node_pieces[a][0], alt.node_pieces[b][0]);
            let with = alt.corridor(ra, pa, rb, pb);
            let without = bare.corridor(ra, pa, rb, pb);
            assert_eq!(with.is_some(), without.is_some(), "{pa} -> {pb}");
            let (Some((_, hw)), Some((_, ho))) = (with, without) else {
                continue;
            };
            let (lw, lo) = (len(&hw), len(&ho));
            assert!(
                (lw - lo).abs() <= 1e-4 * lo.max(1.0),
                "{pa} -> {pb}: {lw} against {lo}"
            );
            compared += 1;
            floors += ((pa.y - pb.y).abs() > 2.0) as usize;
        }
        assert!(
            compared > 150 && floors > 50,
            "{compared} pairs, {floors} across floors"
        );
    }
}
