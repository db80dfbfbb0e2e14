//! Traffic: vehicles that see each other. Each drive is planned in space-time against the
//! motions the other vehicles have already committed to (prioritized planning, first come
//! first served): along its path, sampled every [`STEP`] metres, with the safe intervals of
//! each sample (SIPP on a chain), so it waits before a place another vehicle will cross,
//! follows at a gap, and never meets one head-on. A committed motion ends standing for good
//! at its goal; the next drive of that vehicle cuts it there. So every plan leaves every
//! other one clear at all times, and a vehicle standing still is always safe.
//!
//! Footprints are length x width rectangles turned to the heading, on the (x, z) plane;
//! two vehicles whose heights differ by at least the taller one's height do not meet.
//! Acceleration and braking are instantaneous; turns at a path's corners happen in place.

use super::*;
use glam::DVec2;

/// Distance between the samples of a path (m).
const STEP: f64 = 0.5;
/// Free space kept round another vehicle's footprint (m, on each side).
const GAP: f64 = 0.15;
const FOREVER: f64 = f64::INFINITY;

/// A vehicle's footprint and height (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Body {
    pub length: f64,
    pub width: f64,
    pub height: f64,
    /// It hangs below its surface (a crane on a rail's underside) instead of standing on it.
    #[serde(default)]
    pub hangs: bool,
}

impl Body {
    /// The heights it takes up at surface height `y`.
    pub fn extent(&self, y: f64) -> [f64; 2] {
        if self.hangs {
            [y - self.height, y]
        } else {
            [y, y + self.height]
        }
    }
}

/// Whether body `a` at height `ya` and body `b` at heights `yb` (low, high: a motion) can
/// meet. Two standing vehicles meet unless their heights differ by the taller one's height;
/// with a hanging one, where their bodies' heights overlap (a crane passes over a forklift
/// on the floor above its rail).
pub fn share_height(a: &Body, ya: f64, b: &Body, yb: [f64; 2]) -> bool {
    if !a.hangs && !b.hangs {
        let h = a.height.max(b.height);
        return ya > yb[0] - h && ya < yb[1] + h;
    }
    let ea = a.extent(ya);
    let eb = [b.extent(yb[0])[0], b.extent(yb[1])[1]];
    ea[0] < eb[1] && eb[0] < ea[1]
}

/// One straight piece of a committed motion: from `p0` at `t0` to `p1` at `t1` facing `dir`
/// (standing when the two points are one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    pub t0: f64,
    pub t1: f64,
    pub p0: DVec3,
    pub p1: DVec3,
    /// Unit heading in (x, z).
    pub dir: DVec2,
    /// The (x, z) box the footprint sweeps, and the heights it passes.
    lo: DVec2,
    hi: DVec2,
    y: [f64; 2],
    /// The standing at the vehicle's first home, which other vehicles' first homes may
    /// overlap (several vehicles parked on one spot at the start).
    first_home: bool,
}

impl Piece {
    fn new(t0: f64, t1: f64, p0: DVec3, p1: DVec3, dir: DVec2, b: &Body) -> Piece {
        let r = 0.5 * b.length.hypot(b.width);
        let (a, c) = (DVec2::new(p0.x, p0.z), DVec2::new(p1.x, p1.z));
        Piece {
            t0,
            t1,
            p0,
            p1,
            dir,
            lo: a.min(c) - DVec2::splat(r),
            hi: a.max(c) + DVec2::splat(r),
            y: [p0.y.min(p1.y), p0.y.max(p1.y)],
            first_home: false,
        }
    }

    /// Position at time `t` (clamped into the piece).
    pub fn at(&self, t: f64) -> DVec3 {
        if self.p0 == self.p1 || self.t1 <= self.t0 || self.t1 == FOREVER {
            return self.p0;
        }
        self.p0.lerp(
            self.p1,
            ((t - self.t0) / (self.t1 - self.t0)).clamp(0.0, 1.0),
        )
    }
}

/// An oriented rectangle in (x, z): centre, unit axis along its length, half extents
/// (along, across).
#[derive(Debug, Clone, Copy)]
struct Rect {
    c: DVec2,
    u: DVec2,
    half: DVec2,
}

/// The parameters u in [0, 1] for which a rectangle of axis `bu` and half extents `bh`,
/// centred at q0 + u (q1 - q0), overlaps `a` (separating axes; the set is an interval,
/// as the two shapes are convex and the motion straight).
fn overlap(a: &Rect, bu: DVec2, bh: DVec2, q0: DVec2, q1: DVec2) -> Option<[f64; 2]> {
    let (av, bv) = (a.u.perp(), bu.perp());
    let mut t = [0.0f64, 1.0];
    for n in [a.u, av, bu, bv] {
        let r = a.half.x * a.u.dot(n).abs()
            + a.half.y * av.dot(n).abs()
            + bh.x * bu.dot(n).abs()
            + bh.y * bv.dot(n).abs();
        let alpha = (q0 - a.c).dot(n);
        let beta = (q1 - q0).dot(n);
        if beta.abs() < 1e-12 {
            if alpha.abs() >= r {
                return None;
            }
            continue;
        }
        let (x, y) = ((-r - alpha) / beta, (r - alpha) / beta);
        t[0] = t[0].max(x.min(y));
        t[1] = t[1].min(x.max(y));
        if t[0] >= t[1] {
            return None;
        }
    }
    Some(t)
}

/// A drive as planned: points with their times (a wait is a point repeated), the waits.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub points: Vec<DVec3>,
    pub times: Vec<f64>,
    pub waits: Vec<[f64; 2]>,
}

/// Why a drive cannot start now: vehicles standing for good in its way.
#[derive(Debug, Clone, PartialEq)]
pub struct Blocked {
    pub by: Vec<usize>,
    /// Where on the path the first such place is, and how far along the path (m).
    pub at: DVec3,
    pub along: f64,
}

/// A row of the trajectory output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryRow {
    pub time_s: f64,
    pub vehicle: String,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub heading_deg: f64,
}

/// The committed motions of every vehicle, from the earliest time still of interest.
#[derive(Debug, Clone)]
pub struct Traffic {
    bodies: Vec<Option<Body>>,
    plans: Vec<Vec<Piece>>,
    /// Pairs of vehicles whose first homes overlap.
    stacked: Vec<(usize, usize)>,
    /// Finished pieces, kept when trajectories are asked for.
    done: Option<Vec<(usize, Piece)>>,
    /// Drives that had to wait for another vehicle.
    pub conflicts: u64,
    /// Drives that went round vehicles standing in their way.
    pub detours: u64,
    /// Per vehicle, how often its committed motion changed.
    moves: Vec<u64>,
}

fn heading_of(a: DVec3, b: DVec3) -> Option<DVec2> {
    let d = DVec2::new(b.x - a.x, b.z - a.z);
    (d.length() > 1e-9).then(|| d.normalize())
}

impl Traffic {
    /// Every vehicle with a body stands at its home, facing +x, from time 0.
    pub fn new(bodies: Vec<Option<Body>>, homes: &[DVec3], record: bool) -> Traffic {
        let plans: Vec<Vec<Piece>> = bodies
            .iter()
            .zip(homes)
            .map(|(b, &h)| match b {
                Some(b) => {
                    let mut p = Piece::new(0.0, FOREVER, h, h, DVec2::X, b);
                    p.first_home = true;
                    vec![p]
                }
                None => Vec::new(),
            })
            .collect();
        let mut t = Traffic {
            bodies,
            plans,
            stacked: Vec::new(),
            done: record.then(Vec::new),
            conflicts: 0,
            detours: 0,
            moves: vec![0; homes.len()],
        };
        for u in 0..homes.len() {
            for v in u + 1..homes.len() {
                if let (Some(a), Some(b)) = (t.plans[u].first(), t.plans[v].first())
                    && t.meets(v, &t.rects(v, a.p0, &[a.dir], 0.0)[0], a.p0.y, u, b)
                {
                    t.stacked.push((u, v));
                }
            }
        }
        t
    }

    pub fn body(&self, v: usize) -> Option<Body> {
        self.bodies[v]
    }

    /// How often vehicle `v`'s committed motion has changed.
    pub fn moves(&self, v: usize) -> u64 {
        self.moves[v]
    }

    /// Footprints of vehicle `v` at `p` for each heading, longer by `grow` and with the gap.
    fn rects(&self, v: usize, p: DVec3, dirs: &[DVec2], grow: f64) -> Vec<Rect> {
        let b = self.bodies[v].expect("a body");
        dirs.iter()
            .map(|&u| Rect {
                c: DVec2::new(p.x, p.z),
                u,
                half: DVec2::new(0.5 * (b.length + grow) + GAP, 0.5 * b.width + GAP),
            })
            .collect()
    }

    /// Whether `rect` of vehicle `v` at height `y` can meet piece `q` of vehicle `u` at all.
    fn meets(&self, v: usize, rect: &Rect, y: f64, u: usize, q: &Piece) -> bool {
        self.overlap_times(v, rect, y, u, q).is_some()
    }

    /// When piece `q` of vehicle `u` overlaps `rect` of vehicle `v` standing at height `y`.
    fn overlap_times(
        &self,
        v: usize,
        rect: &Rect,
        y: f64,
        u: usize,
        q: &Piece,
    ) -> Option<[f64; 2]> {
        let (bv, bu) = (self.bodies[v]?, self.bodies[u]?);
        if !share_height(&bv, y, &bu, q.y) {
            return None;
        }
        let reach = rect.half.x.hypot(rect.half.y);
        let c = rect.c;
        if c.x + reach < q.lo.x
            || c.x - reach > q.hi.x
            || c.y + reach < q.lo.y
            || c.y - reach > q.hi.y
        {
            return None;
        }
        let (q0, q1) = (DVec2::new(q.p0.x, q.p0.z), DVec2::new(q.p1.x, q.p1.z));
        let half = DVec2::new(0.5 * bu.length, 0.5 * bu.width);
        let [a, b] = overlap(rect, q.dir, half, q0, q1)?;
        if q.t1 == FOREVER || q0 == q1 {
            return Some([q.t0, q.t1]);
        }
        let dt = q.t1 - q.t0;
        Some([q.t0 + a * dt, q.t0 + b * dt])
    }

    fn exempt(&self, v: usize, u: usize, q: &Piece) -> bool {
        let pair = (v.min(u), v.max(u));
        self.stacked.contains(&pair)
            && (q.first_home || self.plans[v].first().is_some_and(|p| p.first_home))
    }

    /// Drops pieces that ended before `now` (into the record).
    fn forget_before(&mut self, now: f64) {
        for (u, plan) in self.plans.iter_mut().enumerate() {
            let keep = plan.iter().position(|p| p.t1 > now).unwrap_or(plan.len());
            for p in plan.drain(..keep) {
                if let Some(d) = &mut self.done {
                    d.push((u, p));
                }
            }
        }
    }

    /// Plans vehicle `v`'s drive from now along `points` (times from the start of the
    /// drive at its own speed) and commits it; or says who stands in the way for good.
    pub fn plan(
        &mut self,
        v: usize,
        now: f64,
        points: &[DVec3],
        times: &[f64],
    ) -> Result<Planned, Blocked> {
        let free = || Planned {
            points: points.to_vec(),
            times: times.iter().map(|t| now + t).collect(),
            waits: Vec::new(),
        };
        if self.bodies[v].is_none() || points.len() < 2 {
            return Ok(free());
        }
        self.forget_before(now);
        // Samples: position, time from the start, headings (two at a corner).
        let mut samples: Vec<(DVec3, f64, Vec<DVec2>, bool)> = Vec::new();
        let mut along = Vec::new();
        let mut walked = 0.0;
        let last_dir = self.plans[v].last().map_or(DVec2::X, |p| p.dir);
        let mut prev = last_dir;
        for i in 0..points.len() - 1 {
            let (a, b) = (points[i], points[i + 1]);
            let dir = heading_of(a, b).unwrap_or(prev);
            let n = (a.distance(b) / STEP).ceil().max(1.0) as usize;
            for k in 0..n {
                let f = k as f64 / n as f64;
                let dirs = if k == 0 && dir != prev {
                    vec![prev, dir]
                } else {
                    vec![dir]
                };
                samples.push((
                    a.lerp(b, f),
                    times[i] + (times[i + 1] - times[i]) * f,
                    dirs,
                    k == 0,
                ));
                along.push(walked + a.distance(b) * f);
            }
            walked += a.distance(b);
            prev = dir;
        }
        samples.push((
            *points.last().unwrap(),
            *times.last().unwrap(),
            vec![prev],
            true,
        ));
        along.push(walked);
        // Blocked times of each sample: the footprint stretched by a step, so a vehicle
        // between two samples is inside one of theirs.
        let mut safe: Vec<Vec<[f64; 2]>> = Vec::with_capacity(samples.len());
        let mut forever: Vec<Vec<usize>> = Vec::with_capacity(samples.len());
        // The box each other vehicle's whole motion sweeps: most are far from most samples.
        let boxes: Vec<Option<(DVec2, DVec2)>> = self
            .plans
            .iter()
            .enumerate()
            .map(|(u, plan)| {
                if u == v || self.bodies[u].is_none() {
                    return None;
                }
                plan.iter()
                    .map(|q| (q.lo, q.hi))
                    .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
            })
            .collect();
        for (p, _, dirs, _) in &samples {
            let mut blocked: Vec<[f64; 2]> = Vec::new();
            let mut by = Vec::new();
            for rect in self.rects(v, *p, dirs, STEP) {
                let reach = rect.half.x.hypot(rect.half.y);
                let (lo, hi) = (rect.c - DVec2::splat(reach), rect.c + DVec2::splat(reach));
                for (u, plan) in self.plans.iter().enumerate() {
                    let Some((blo, bhi)) = boxes[u] else {
                        continue;
                    };
                    if hi.x < blo.x || lo.x > bhi.x || hi.y < blo.y || lo.y > bhi.y {
                        continue;
                    }
                    for q in plan {
                        if self.exempt(v, u, q) {
                            continue;
                        }
                        if let Some([a, b]) = self.overlap_times(v, &rect, p.y, u, q)
                            && b > now
                        {
                            blocked.push([a.max(now), b]);
                            if b == FOREVER && !by.contains(&u) {
                                by.push(u);
                            }
                        }
                    }
                }
            }
            blocked.sort_by(|a, b| a[0].total_cmp(&b[0]));
            let mut free_iv = Vec::new();
            let mut from = now;
            for [a, b] in blocked {
                if a > from {
                    free_iv.push([from, a]);
                }
                from = from.max(b);
            }
            if from < FOREVER {
                free_iv.push([from, FOREVER]);
            }
            safe.push(free_iv);
            forever.push(by);
        }
        // Earliest arrival in each safe interval of each sample, sample by sample; the
        // vehicle may wait at its start whatever the stretched footprint meets (it stands
        // where every other plan left it room).
        let n = samples.len();
        let mut arrive: Vec<Vec<f64>> = safe.iter().map(|s| vec![FOREVER; s.len()]).collect();
        let mut from: Vec<Vec<(usize, f64)>> =
            safe.iter().map(|s| vec![(0, 0.0); s.len()]).collect();
        for (j, iv) in safe[0].iter().enumerate() {
            arrive[0][j] = iv[0].max(now);
        }
        for k in 0..n - 1 {
            let dt = samples[k + 1].1 - samples[k].1;
            for j in 0..safe[k].len() {
                let a = arrive[k][j];
                if a == FOREVER {
                    continue;
                }
                let hi = safe[k][j][1];
                for (jj, iv) in safe[k + 1].iter().enumerate() {
                    let t = a.max(iv[0]);
                    if t + dt <= hi && t + dt <= iv[1] && t + dt < arrive[k + 1][jj] {
                        arrive[k + 1][jj] = t + dt;
                        from[k + 1][jj] = (j, t);
                    }
                }
            }
        }
        let goal = safe[n - 1]
            .iter()
            .enumerate()
            .filter(|(j, iv)| iv[1] == FOREVER && arrive[n - 1][*j] < FOREVER)
            .map(|(j, _)| j)
            .next();
        let Some(mut j) = goal else {
            let k = forever.iter().position(|b| !b.is_empty()).unwrap_or(n - 1);
            return Err(Blocked {
                by: forever[k].clone(),
                at: samples[k].0,
                along: along[k],
            });
        };
        // Back from the goal: at each sample the arrival and the departure.
        let mut stops = vec![(arrive[n - 1][j], FOREVER)];
        for k in (1..n).rev() {
            let (pj, dep) = from[k][j];
            stops.push((arrive[k - 1][pj], dep));
            j = pj;
        }
        stops.reverse();
        // It stands at its start from now, whatever its stretched footprint meets.
        stops[0].0 = now;
        let mut planned = Planned {
            points: Vec::new(),
            times: Vec::new(),
            waits: Vec::new(),
        };
        for (k, &(a, d)) in stops.iter().enumerate() {
            let (p, _, _, corner) = &samples[k];
            let waits = d < FOREVER && d > a + 1e-9;
            if *corner || waits || k == 0 {
                planned.points.push(*p);
                planned.times.push(a);
            }
            if waits {
                planned.points.push(*p);
                planned.times.push(d);
                planned.waits.push([a, d]);
            }
        }
        if !planned.waits.is_empty() {
            self.conflicts += 1;
        }
        self.commit(v, now, &planned);
        Ok(planned)
    }

    /// Replaces vehicle `v`'s motion from `now` by the drive `d`, standing at its end.
    fn commit(&mut self, v: usize, now: f64, d: &Planned) {
        let b = self.bodies[v].expect("a body");
        let mut dir = self.plans[v].last().map_or(DVec2::X, |p| p.dir);
        self.cut(v, now);
        self.moves[v] += 1;
        for i in 0..d.points.len().saturating_sub(1) {
            let (p, q) = (d.points[i], d.points[i + 1]);
            let (t0, t1) = (d.times[i], d.times[i + 1]);
            if let Some(h) = heading_of(p, q) {
                dir = h;
            }
            if t1 > t0 || p != q {
                self.plans[v].push(Piece::new(t0, t1, p, q, dir, &b));
            }
        }
        let (&end, &t) = (d.points.last().unwrap(), d.times.last().unwrap());
        self.plans[v].push(Piece::new(t, FOREVER, end, end, dir, &b));
    }

    /// Ends vehicle `v`'s standing at `now` (it is about to move or be replanned).
    fn cut(&mut self, v: usize, now: f64) {
        let plan = &mut self.plans[v];
        while plan.len() > 1 && plan.last().is_some_and(|l| l.t0 >= now) {
            plan.pop();
        }
        if let Some(last) = plan.last_mut() {
            let p = last.at(now);
            if last.t1 > now {
                last.p1 = p;
                last.t1 = now;
            }
        }
    }

    /// Where vehicle `v` is at `t` by its committed motion.
    pub fn position(&self, v: usize, t: f64) -> Option<DVec3> {
        let plan = &self.plans[v];
        plan.iter()
            .find(|p| p.t0 <= t && t <= p.t1)
            .or(plan.last())
            .map(|p| p.at(t))
    }

    /// Every committed piece up to `until`, per vehicle in time order.
    pub fn trajectories(&self, names: &[String], until: f64) -> Vec<TrajectoryRow> {
        let mut pieces: Vec<(usize, Piece)> = self.done.clone().unwrap_or_default();
        for (u, plan) in self.plans.iter().enumerate() {
            pieces.extend(plan.iter().map(|p| (u, *p)));
        }
        pieces.retain(|(_, p)| p.t0 <= until);
        pieces.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.t0.total_cmp(&b.1.t0)));
        let mut rows: Vec<TrajectoryRow> = Vec::new();
        for (u, p) in pieces {
            let t1 = p.t1.min(until);
            let heading_deg = p.dir.y.atan2(p.dir.x).to_degrees();
            for (t, q) in [(p.t0, p.p0), (t1, p.at(t1))] {
                let row = TrajectoryRow {
                    time_s: t,
                    vehicle: names[u].clone(),
                    x: q.x,
                    y: q.y,
                    z: q.z,
                    heading_deg,
                };
                if rows.last() != Some(&row) {
                    rows.push(row);
                }
            }
        }
        rows
    }
}
