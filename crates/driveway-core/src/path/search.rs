//! The query: snapping both ends onto the surface, then A* over the gate nodes (guided by
//! the ALT landmarks) for the corridor of pieces.

use super::*;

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
        let snap = |w: DVec3, end: &'static str| -> Result<(u32, Vec3), PathError> {
            let l = vox.to_local(w);
            match snap_point(vox, l, |s| surf.reached[s]) {
                Ok(s) => {
                    let r = self.span_rect[s as usize];
                    Ok((r, self.on_rect(r, Vec2::new(l.x, l.z))))
                }
                Err(_) => Err(PathError::OffSurface {
                    end,
                    point: w,
                    class: surf.class.name.clone(),
                }),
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
                return PathResult::not_found(PathError::Unreachable {
                    class: surf.class.name.clone(),
                });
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
    pub(super) fn corridor(&self, rs: u32, ps: Vec3, rg: u32, pg: Vec3) -> Option<Vec<u32>> {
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
                    heap.push(Reverse((TotalOrd(st.g + st.h), m)));
                }
                state[n] = fresh;
                while let Some(Reverse((TotalOrd(_), u))) = heap.pop() {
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
                                heap.push(Reverse((TotalOrd(c), goal)));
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
                                    heap.push(Reverse((TotalOrd(c + st.h), m)));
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
