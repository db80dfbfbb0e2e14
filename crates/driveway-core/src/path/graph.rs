//! Building the search graph: rectangles and portal strips as convex pieces, gate nodes,
//! connected parts, and the ALT landmark tables.

use super::*;
use crate::order::{packed_id, packed_key, packed_value};
use rayon::prelude::*;

impl NavGraph {
    pub fn build(vox: &Voxels, rects: &FramedRects) -> NavGraph {
        let mut g = NavGraph::build_bare(vox, rects);
        g.refresh_landmarks();
        g
    }

    /// The graph without its ALT landmark tables: queries fall back on the straight-line
    /// distance, which never overestimates (every rule's slowness is at least 1), so they
    /// stay exact, only slower. What a local update builds while an edit is under way; the
    /// landmarks' distances would be stale after it (a moved obstacle can shorten them).
    pub fn build_bare(vox: &Voxels, rects: &FramedRects) -> NavGraph {
        let cell = vox.cell;
        let lanes = rects.rules.len() > 1;
        let rule = if lanes {
            rects.rect_rule.clone()
        } else {
            vec![0; rects.rects.len()]
        };
        let pieces = merge::pieces(rects, &rule);
        let nr = pieces.rects.len();
        // Each portal appears from both sides; one strip per pair.
        let mut strips = Vec::with_capacity(pieces.portals.len() / 2 + 1);
        for p in &pieces.portals {
            if p.from > p.to {
                continue;
            }
            let ra = &pieces.rects[p.from as usize];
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
        let guess = strips.len() * 2;
        let mut nodes = Vec::with_capacity(guess);
        let mut node_pieces = Vec::with_capacity(guess);
        let mut node_strip = Vec::with_capacity(guess);
        let mut piece_nodes = vec![Vec::new(); nr];
        let height = |r: u32, p: Vec2| pieces.rects[r as usize].height_at(p.x / cell, p.y / cell);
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
            rects: pieces.rects,
            rect_map: pieces.map,
            strips,
            nodes,
            node_pieces,
            node_strip,
            piece_nodes: PieceNodes::new(piece_nodes),
            index: rects.index.clone(),
            rect_part: Vec::new(),
            landmarks: Landmarks::default(),
            rect_rule: Vec::new(),
            rules: Vec::new(),
            directed: false,
        };
        if lanes {
            g.rect_rule = pieces.rule;
            g.rules = rects.rules.clone();
            g.directed = g.rules.iter().any(|r| !r.one_way.is_empty());
        }
        g.rect_part = g.parts();
        g
    }

    /// The piece holding span `s`, `NONE` off the surface.
    #[inline]
    pub(super) fn piece_of(&self, vox: &Voxels, s: usize) -> u32 {
        match self.index.rect_of(vox, s) {
            NONE => NONE,
            r => self.rect_map[r as usize],
        }
    }

    /// Computes the landmark tables for the graph as it is now.
    pub fn refresh_landmarks(&mut self) {
        self.landmarks = self.choose_landmarks(LANDMARKS);
    }

    /// Whether the graph has its landmark tables.
    pub fn has_landmarks(&self) -> bool {
        self.landmarks.k > 0 || self.nodes.is_empty()
    }

    /// The connected part of each rectangle, numbered from its lowest rectangle.
    pub(super) fn parts(&self) -> Vec<u32> {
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

    /// Cost of the straight move a -> b inside rectangle `r`: its length times the rule's
    /// slowness, infinite against a one-way direction.
    #[inline]
    pub(super) fn hop(&self, r: u32, a: Vec3, b: Vec3) -> f32 {
        if self.rules.is_empty() {
            return a.distance(b);
        }
        let rule = &self.rules[self.rect_rule[r as usize] as usize];
        if !rule.allows(Vec2::new(b.x - a.x, b.z - a.z)) {
            return f32::INFINITY;
        }
        a.distance(b) * rule.slowness
    }

    /// Names of the one-way zones on the surface.
    pub(super) fn one_way_zones(&self) -> Vec<String> {
        let mut z: Vec<String> = self
            .rules
            .iter()
            .filter(|r| !r.one_way.is_empty())
            .flat_map(|r| r.zones.iter().cloned())
            .collect();
        z.sort();
        z.dedup();
        z
    }

    /// Dijkstra over the whole graph from one node (to it, along reversed moves, when
    /// `reverse`).
    pub(super) fn distances_from(&self, src: u32, reverse: bool) -> Vec<f32> {
        let n = self.nodes.len();
        let mut d = vec![f32::INFINITY; n];
        let mut via = vec![NONE; n];
        let mut done = vec![false; n];
        let mut heap = BinaryHeap::new();
        d[src as usize] = 0.0;
        heap.push(Reverse(packed_key(0.0, src)));
        while let Some(Reverse(key)) = heap.pop() {
            let (du, u) = (packed_value(key), packed_id(key));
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
                for &(m, pm) in self.piece_nodes.of(piece) {
                    let mi = m as usize;
                    if done[mi] {
                        continue;
                    }
                    let c = du
                        + if reverse {
                            self.hop(piece, pm, pu)
                        } else {
                            self.hop(piece, pu, pm)
                        };
                    if c < d[mi] {
                        d[mi] = c;
                        via[mi] = piece;
                        heap.push(Reverse(packed_key(c, m)));
                    }
                }
            }
        }
        d
    }

    /// Farthest-point landmarks, chosen a round at a time so that each round's distance
    /// tables are computed in parallel: the round's first landmark is the node farthest
    /// (by graph distance) from those chosen before; each further one the node farthest
    /// from those and, by the straight line (never more than the graph distance), from
    /// the round's picks. So they sit at the ends of floors and dead ends. The rounds have
    /// a fixed size: the choice does not depend on the machine's threads.
    pub(super) fn choose_landmarks(&self, k: usize) -> Landmarks {
        const ROUND: usize = 4;
        let k = k.min(LANDMARKS);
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
        let first = farthest(&self.distances_from(0, false));
        let mut tables: Vec<Vec<f32>> = Vec::new();
        let mut backs: Vec<Vec<f32>> = Vec::new();
        // Unreached nodes (other components) count as farthest.
        let mut nearest = vec![f32::MAX; n];
        let mut round = vec![first];
        while !round.is_empty() {
            let found: Vec<(Vec<f32>, Vec<f32>)> = round
                .par_iter()
                .map(|&l| {
                    let back = if self.directed {
                        self.distances_from(l, true)
                    } else {
                        Vec::new()
                    };
                    (self.distances_from(l, false), back)
                })
                .collect();
            for (d, back) in found {
                for (m, &x) in nearest.iter_mut().zip(&d) {
                    *m = m.min(if x.is_finite() { x } else { f32::MAX });
                }
                tables.push(d);
                if self.directed {
                    backs.push(back);
                }
            }
            round.clear();
            let want = ROUND.min(k.min(n).saturating_sub(tables.len()));
            let mut guess = nearest.clone();
            while round.len() < want {
                let next = (0..n)
                    .max_by(|&a, &b| guess[a].total_cmp(&guess[b]))
                    .unwrap();
                if guess[next] <= 0.0 {
                    break;
                }
                round.push(next as u32);
                let p = self.nodes[next];
                for (g, q) in guess.iter_mut().zip(&self.nodes) {
                    *g = g.min(p.distance(*q));
                }
            }
        }
        let rows = |tables: &[Vec<f32>]| {
            let mut rows = vec![[f32::INFINITY; LANDMARKS]; n];
            for (l, t) in tables.iter().enumerate() {
                for (row, &d) in rows.iter_mut().zip(t) {
                    row[l] = d;
                }
            }
            rows
        };
        Landmarks {
            k: tables.len(),
            dist: rows(&tables),
            back: if self.directed {
                rows(&backs)
            } else {
                Vec::new()
            },
        }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }
}
