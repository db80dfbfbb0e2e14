//! Straightening a corridor: the funnel (string pulling) through its gates.

use super::*;

impl NavGraph {
    /// Funnel through the gates between consecutive pieces, then lifts the result onto the
    /// surface with a point at every gate crossing.
    pub(super) fn straighten(&self, pieces: &[u32], ps: Vec3, pg: Vec3) -> Vec<Vec3> {
        let nr = self.rects.len() as u32;
        // Gates with (left, right) as seen along the direction of travel.
        let mut gates: Vec<(Vec2, Vec2, Gate)> = Vec::with_capacity(pieces.len());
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
        let mut out = Vec::with_capacity(gates.len() + 2);
        out.push(ps);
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
pub(super) fn oriented(g: &Gate, dir: Vec2) -> (Vec2, Vec2) {
    let mid = (g.a + g.b) * 0.5;
    if cross(dir, g.a - mid) > 0.0 {
        (g.a, g.b)
    } else {
        (g.b, g.a)
    }
}

/// Simple stupid funnel (Mononen) over gates given as (left, right) points in x, z.
pub(super) fn funnel(start: Vec2, goal: Vec2, gates: &[(Vec2, Vec2, Gate)]) -> Vec<Vec2> {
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

    #[test]
    fn funnel_goes_straight_when_it_can() {
        let g = gate(Vec2::new(5.0, -1.0), Vec2::new(5.0, 1.0));
        let (l, r) = oriented(&g, Vec2::X);
        let path = funnel(Vec2::ZERO, Vec2::new(10.0, 0.5), &[(l, r, g)]);
        assert_eq!(path.len(), 2);
    }
}
