//! The taut string: runs of bends replaced by tangents round circles of the clearance
//! radius about the nearest border points.

use super::*;

impl NavGraph {
    /// Takes up the lattice's slack: each bend of the path sits at a cell centre, up to a
    /// cell farther from the obstacle it wraps than the clearance needs. Each run of bends
    /// near a border becomes the taut string round circles of the clearance radius about
    /// the nearest border points (see [`taut`]); where that string is not clear (see
    /// [`NavGraph::clear_path`]), each bend moves towards its border point as far as its two
    /// segments stay clear.
    pub(super) fn tighten(
        &self,
        vox: &Voxels,
        surf: &DrivingSurface,
        path: Vec<Vec3>,
    ) -> Vec<Vec3> {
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
    pub(super) fn nudge(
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
pub(super) struct Anchor {
    c: Vec2,
    r: f32,
    /// How far (rad) the lattice path turned round it.
    turn: f32,
}

impl Anchor {
    pub(super) fn point(c: Vec2) -> Anchor {
        Anchor {
            c,
            r: 0.0,
            turn: 0.0,
        }
    }
}

pub(super) fn perp(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// Direction of the common tangent from anchor `a` to anchor `b`: a path along it leaves
/// `a` at `a.c - a.r * perp(t)` and meets `b` at `b.c - b.r * perp(t)`.
pub(super) fn tangent(a: &Anchor, b: &Anchor) -> Option<Vec2> {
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
pub(super) fn turning(a: &Anchor, ti: Vec2, to: Vec2) -> f32 {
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
pub(super) fn taut(anchors: &[Anchor]) -> Option<Vec<Vec2>> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
