//! Rectangles joined across surface tiles for the search. The rectangles are cut tile by
//! tile, so an edit re-cuts only a few tiles, but the wave pays for every rectangle and
//! portal it crosses, and an open floor is cut into tile-sized squares. Two neighbours that
//! share a whole side, one plane and one lane rule form one convex piece (every cell on
//! the surface, every pair across the side linked), so the graph joins them: first along x,
//! then those rows along z. The graph is a function of the rectangles alone, so a local
//! update still equals planning from scratch. Pieces stay at most [`MERGE_SPAN`] cells a
//! side: a piece closed round a vehicle standing in it (driving round) stays local.

use super::*;
use crate::rects::{PLANE_TOL, Portal};

/// Longest side (cells) of a joined piece: two surface tiles.
pub(super) const MERGE_SPAN: u32 = 2 * crate::surface::SURFACE_TILE;

/// The pieces: their rectangles, the piece of each input rectangle, the portals between
/// pieces (both directions, adjoining stretches joined) and each piece's lane rule.
pub(super) struct Pieces {
    pub rects: Vec<FramedRect>,
    pub map: Vec<u32>,
    pub portals: Vec<Portal>,
    pub rule: Vec<u16>,
}

/// Whether `b` lies on `a`'s plane.
fn coplanar(a: &FramedRect, b: &FramedRect) -> bool {
    a.gx == b.gx
        && a.gz == b.gz
        && (a.height_at(b.x0 as f32 + 0.5, b.z0 as f32 + 0.5) - b.h0).abs() <= PLANE_TOL
}

/// Portals between the groups `map` gives, both directions, sorted, with stretches along
/// one side to one neighbour joined.
fn group_portals(portals: &[Portal], map: &[u32]) -> Vec<Portal> {
    // Ordered by (from, to, side, lo): counted into one run per `from` piece (a few
    // portals each), then each run sorted, where one sort of the whole list cost more
    // than the grouping.
    let pieces = map.iter().map(|&m| m as usize + 1).max().unwrap_or(0);
    let mut start = vec![0u32; pieces + 1];
    let moved = |p: &Portal| Portal {
        from: map[p.from as usize],
        to: map[p.to as usize],
        ..*p
    };
    let kept = || {
        portals
            .iter()
            .filter(|p| map[p.from as usize] != map[p.to as usize])
            .map(moved)
    };
    for p in kept() {
        start[p.from as usize + 1] += 1;
    }
    for i in 0..pieces {
        start[i + 1] += start[i];
    }
    let mut out: Vec<Portal> = vec![Portal::default(); start[pieces] as usize];
    let mut at = start.clone();
    for p in kept() {
        out[at[p.from as usize] as usize] = p;
        at[p.from as usize] += 1;
    }
    for w in start.windows(2) {
        out[w[0] as usize..w[1] as usize].sort_unstable_by_key(|p| (p.to, p.side, p.lo, p.hi));
    }
    let mut joined: Vec<Portal> = Vec::with_capacity(out.len());
    for p in out {
        match joined.last_mut() {
            Some(q) if (q.from, q.to, q.side) == (p.from, p.to, p.side) && q.hi == p.lo => {
                q.hi = p.hi
            }
            _ => joined.push(p),
        }
    }
    joined
}

/// One pass: each rectangle joined with its neighbours on side `side` (2: +x, 1: +z) into
/// chains of at most [`MERGE_SPAN`] cells; returns the chains' rectangles and the chain of
/// each input rectangle.
fn join(
    rects: &[FramedRect],
    portals: &[Portal],
    rule: &[u16],
    side: u8,
) -> (Vec<FramedRect>, Vec<u32>) {
    let n = rects.len();
    let along_x = side == 2;
    // The neighbour sharing the whole side, on the same plane and rule.
    let mut next = vec![NONE; n];
    let mut has_prev = vec![false; n];
    for p in portals.iter().filter(|p| p.side == side) {
        let (a, b) = (&rects[p.from as usize], &rects[p.to as usize]);
        let whole = if along_x {
            (p.lo, p.hi) == (a.z0, a.z1) && (b.z0, b.z1) == (a.z0, a.z1)
        } else {
            (p.lo, p.hi) == (a.x0, a.x1) && (b.x0, b.x1) == (a.x0, a.x1)
        };
        if whole && rule[p.from as usize] == rule[p.to as usize] && coplanar(a, b) {
            next[p.from as usize] = p.to;
            has_prev[p.to as usize] = true;
        }
    }
    let mut map = vec![NONE; n];
    let mut out = Vec::new();
    for (start, _) in has_prev.iter().enumerate().filter(|(_, p)| !**p) {
        let mut cur = start as u32;
        while cur != NONE {
            let first = rects[cur as usize];
            let mut piece = first;
            let id = out.len() as u32;
            map[cur as usize] = id;
            cur = next[cur as usize];
            while cur != NONE {
                let r = &rects[cur as usize];
                let span = if along_x {
                    r.x1 - piece.x0
                } else {
                    r.z1 - piece.z0
                };
                if span > MERGE_SPAN || !coplanar(&first, r) {
                    break;
                }
                (piece.x1, piece.z1) = (r.x1, r.z1);
                map[cur as usize] = id;
                cur = next[cur as usize];
            }
            out.push(piece);
        }
    }
    (out, map)
}

/// The rectangles joined into pieces; `rule` is each rectangle's lane rule (all equal when
/// the surface has no lanes).
pub(super) fn pieces(rects: &FramedRects, rule: &[u16]) -> Pieces {
    let (rows, row_of) = join(&rects.rects, &rects.portals, rule, 2);
    let mut row_rule = vec![0u16; rows.len()];
    for (r, &g) in row_of.iter().enumerate() {
        row_rule[g as usize] = rule[r];
    }
    let row_portals = group_portals(&rects.portals, &row_of);
    let (out, piece_of_row) = join(&rows, &row_portals, &row_rule, 1);
    let map: Vec<u32> = row_of.iter().map(|&g| piece_of_row[g as usize]).collect();
    let mut piece_rule = vec![0u16; out.len()];
    for (g, &p) in piece_of_row.iter().enumerate() {
        piece_rule[p as usize] = row_rule[g];
    }
    Pieces {
        rects: out,
        portals: group_portals(&rects.portals, &map),
        map,
        rule: piece_rule,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: u32, x1: u32, z0: u32, z1: u32, h0: f32) -> FramedRect {
        FramedRect {
            x0,
            z0,
            x1,
            z1,
            h0,
            gx: 0.0,
            gz: 0.0,
        }
    }

    /// Both directions of the portal from `a` across `side`, cells lo..hi.
    fn both(a: u32, b: u32, side: u8, lo: u32, hi: u32) -> [Portal; 2] {
        [
            Portal {
                from: a,
                to: b,
                side,
                lo,
                hi,
            },
            Portal {
                from: b,
                to: a,
                side: (side + 2) % 4,
                lo,
                hi,
            },
        ]
    }

    #[test]
    fn squares_sharing_whole_sides_join_and_a_partial_side_or_a_step_does_not() {
        // 2 x 2 tile squares of one floor (0..3), a step up beside them (4), and a strip
        // that shares only part of a side (5).
        let rects = FramedRects {
            rects: vec![
                rect(0, 32, 0, 32, 0.0),
                rect(32, 64, 0, 32, 0.0),
                rect(0, 32, 32, 64, 0.0),
                rect(32, 64, 32, 64, 0.0),
                rect(64, 96, 0, 32, 0.2),
                rect(0, 32, 64, 70, 0.0),
            ],
            portals: [
                both(0, 1, 2, 0, 32),
                both(2, 3, 2, 32, 64),
                both(0, 2, 1, 0, 32),
                both(1, 3, 1, 32, 64),
                both(1, 4, 2, 0, 32),
                both(2, 5, 1, 0, 32),
            ]
            .concat(),
            ..FramedRects::default()
        };
        let p = pieces(&rects, &[0; 6]);
        assert_eq!(p.rects.len(), 3);
        assert_eq!(p.map[0..4], [0, 0, 0, 0]);
        assert_eq!(p.rects[0], rect(0, 64, 0, 64, 0.0));
        // The step and the strip keep their own pieces, with one portal each way.
        assert_ne!(p.map[4], p.map[5]);
        assert_eq!(p.portals.len(), 4);
        // A different lane rule keeps the squares apart too.
        let p = pieces(&rects, &[0, 1, 0, 1, 0, 0]);
        assert_eq!(p.rects.len(), 4);
    }

    proptest::proptest! {
        /// Random grids of tile squares (heights, lane rules, some left out): every piece is
        /// exactly the union of its rectangles (its area is theirs), on one plane and rule,
        /// at most MERGE_SPAN a side; pieces never overlap; a portal joins two pieces along
        /// the side of its own piece.
        #[test]
        fn pieces_are_the_rectangles_they_join(
            cells in proptest::collection::vec((0u8..3, 0u16..2, proptest::bool::weighted(0.85)), 1..48),
            w in 1usize..8,
        ) {
            let t = 32u32;
            let at = |k: usize| ((k % w) as u32, (k / w) as u32);
            let mut rects = Vec::new();
            let mut rule = Vec::new();
            let mut id = vec![NONE; cells.len()];
            for (k, &(h, r, on)) in cells.iter().enumerate() {
                if on {
                    let (x, z) = at(k);
                    id[k] = rects.len() as u32;
                    rects.push(rect(x * t, x * t + t, z * t, z * t + t, h as f32 * 0.2));
                    rule.push(r);
                }
            }
            let mut portals = Vec::new();
            for k in 0..cells.len() {
                let (x, z) = at(k);
                if id[k] == NONE {
                    continue;
                }
                if x + 1 < w as u32 && k + 1 < cells.len() && id[k + 1] != NONE {
                    portals.extend(both(id[k], id[k + 1], 2, z * t, z * t + t));
                }
                if k + w < cells.len() && id[k + w] != NONE {
                    portals.extend(both(id[k], id[k + w], 1, x * t, x * t + t));
                }
            }
            let fr = FramedRects { rects: rects.clone(), portals, ..FramedRects::default() };
            let p = pieces(&fr, &rule);
            let mut area = vec![0u64; p.rects.len()];
            for (r, &g) in p.map.iter().enumerate() {
                let (a, b) = (&rects[r], &p.rects[g as usize]);
                proptest::prop_assert!(a.x0 >= b.x0 && a.x1 <= b.x1 && a.z0 >= b.z0 && a.z1 <= b.z1);
                proptest::prop_assert!(coplanar(b, a));
                proptest::prop_assert_eq!(rule[r], p.rule[g as usize]);
                area[g as usize] += a.cells();
            }
            for (g, b) in p.rects.iter().enumerate() {
                proptest::prop_assert_eq!(area[g], b.cells());
                proptest::prop_assert!(b.x1 - b.x0 <= MERGE_SPAN && b.z1 - b.z0 <= MERGE_SPAN);
                for c in &p.rects[g + 1..] {
                    let apart = b.x1 <= c.x0 || c.x1 <= b.x0 || b.z1 <= c.z0 || c.z1 <= b.z0;
                    proptest::prop_assert!(apart, "{:?} overlaps {:?}", b, c);
                }
            }
            for q in &p.portals {
                proptest::prop_assert_ne!(q.from, q.to);
                let a = &p.rects[q.from as usize];
                let on_side = match q.side {
                    0 | 2 => q.lo >= a.z0 && q.hi <= a.z1,
                    _ => q.lo >= a.x0 && q.hi <= a.x1,
                };
                proptest::prop_assert!(on_side);
            }
        }
    }

    #[test]
    fn a_long_row_is_cut_at_the_merge_span() {
        let n = 5u32;
        let rects = FramedRects {
            rects: (0..n)
                .map(|i| rect(i * 32, i * 32 + 32, 0, 32, 0.0))
                .collect(),
            portals: (0..n - 1).flat_map(|i| both(i, i + 1, 2, 0, 32)).collect(),
            ..FramedRects::default()
        };
        let p = pieces(&rects, &[0; 5]);
        assert_eq!(p.map, [0, 0, 1, 1, 2]);
        assert!(p.rects.iter().all(|r| r.x1 - r.x0 <= MERGE_SPAN));
        // Portals between pieces only: 0|1 and 1|2, both ways.
        assert_eq!(p.portals.len(), 4);
    }
}
