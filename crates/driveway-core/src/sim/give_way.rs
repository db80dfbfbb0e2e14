//! Giving way: what a drive does when vehicles stand in its way for good. Idle or stalled
//! ones move aside (home, or the nearest free place off the way); else it goes another way
//! round them when one is not much longer (any way when they cannot move at all); otherwise
//! it waits, at its start or short of the blocked place; when nothing can move, the job
//! fails with the vehicles and the place named.

use super::engine::*;
use super::*;

/// A wait this short (s) is waited out rather than driven round.
const SHORT_WAIT_S: f64 = 20.0;

impl Simulation {
    /// Sends idle vehicle `u`, which stands in the way of vehicle `v`'s drive along `way`,
    /// home, or else to the nearest free place clear of that way (rings of places round it
    /// on its surface). False when it cannot move.
    pub(super) fn send_aside(
        &mut self,
        travel: &mut dyn Travel,
        u: usize,
        v: usize,
        way: &[DVec3],
    ) -> bool {
        let Some(tr) = self.traffic.as_ref() else {
            return false;
        };
        let (Some(bu), Some(bv)) = (tr.body(u), tr.body(v)) else {
            return false;
        };
        // Idle, or stalled itself (it yields, then tries again from there).
        let vs = &self.veh[u];
        let stalled = vs.stall.is_some() && vs.parking.is_none();
        if !(vs.phase == Phase::Idle || stalled) {
            return false;
        }
        let here = vs.pos;
        // Where every other vehicle will stand: a parked vehicle keeps room to turn round.
        let standing: Vec<(DVec3, Body)> = (0..self.veh.len())
            .filter(|&w| w != u)
            .filter_map(|w| Some((tr.position(w, f64::INFINITY)?, tr.body(w)?)))
            .collect();
        let clear = |c: DVec3| {
            clear_of(way, c, &bu, &bv)
                && standing.iter().all(|(p, b)| clear_of(&[*p, *p], c, &bu, b))
        };
        // Home first, then rings round it at the heights of the layout's homes and stations
        // (the floors it may be near), nearest first.
        let mut heights: Vec<f64> = std::iter::once(here.y)
            .chain(self.m.vehicles.iter().map(|v| v.home.y))
            .chain(self.m.stations.iter().map(|s| s.position[1]))
            .collect();
        heights.sort_by(|a, b| (a - here.y).abs().total_cmp(&(b - here.y).abs()));
        heights.dedup_by(|a, b| (*a - *b).abs() < 0.05);
        let mut places = vec![self.m.vehicles[u].home];
        for r in [3.0, 5.0, 8.0, 12.0, 18.0, 25.0, 35.0] {
            for &y in &heights {
                for k in 0..12 {
                    let a = k as f64 * std::f64::consts::TAU / 12.0;
                    places.push(DVec3::new(here.x + r * a.cos(), y, here.z + r * a.sin()));
                }
            }
        }
        // A bounded search: the nearest reachable places that are clear, 40 plans at most.
        let mut plans = 0;
        for to in places {
            if to.distance(here) < 1e-3 || !clear(to) {
                continue;
            }
            if plans == 40 {
                break;
            }
            let Ok(dt) = travel.time(u, here, to) else {
                continue;
            };
            let route = route_or_line(travel, u, here, to, dt);
            // The place the path found (snapped onto the surface) must be clear too.
            if !route.points.last().is_some_and(|&e| clear(e)) {
                continue;
            }
            let now = self.now;
            let tr = self.traffic.as_mut().expect("traffic");
            plans += 1;
            if let Ok(p) = tr.plan(u, now, &route.points, &route.times) {
                self.note(if stalled { "yield" } else { "park" }, None, Some(u), None);
                if !stalled {
                    self.set_phase(u, Phase::Empty);
                }
                self.veh[u].parking = Some(*p.points.last().expect("a point"));
                self.start_leg(u, p.points, p.times, p.waits);
                return true;
            }
        }
        false
    }

    /// Whether vehicle `u` will not move out of anyone's way: idle (it was just asked to move
    /// aside and could not) or waiting itself.
    fn stuck(&self, u: usize) -> bool {
        let s = &self.veh[u];
        (s.stall.is_some() && s.parking.is_none()) || s.phase == Phase::Idle
    }

    /// Vehicle `v`'s drive from `from` to `to` along `route` is blocked for good at `b`: a
    /// way round the vehicles standing in it (a search over the surface's graph with the
    /// rectangles round them closed), planned in space-time like any drive. A working
    /// vehicle will leave, so the way round may take at most half as long again as the
    /// route (30 s more at least), and never more than waiting for it; round stuck ones up
    /// to three times as long (a minute more at least). Vehicles met on the new way are
    /// avoided too, three tries at most.
    pub(super) fn drive_round(
        &mut self,
        travel: &mut dyn Travel,
        v: usize,
        from: DVec3,
        to: DVec3,
        route: &Route,
        b: &traffic::Blocked,
    ) -> Option<traffic::Planned> {
        let body = self.traffic.as_ref()?.body(v)?;
        let base = *route.times.last()?;
        // Only when a drive is first blocked: a stalled one waits for what blocks it to move
        // (looking again at every change costs a search each, and in a jam changes often).
        if !self.m.drive_round || self.veh[v].stall.is_some() {
            return None;
        }
        // Going round pays only when waiting would be long: not for a vehicle about to
        // finish loading or unloading.
        let left = |u: usize| {
            let s = &self.veh[u];
            let m = &self.m.vehicles[u];
            match s.phase {
                _ if s.stall.is_some() => f64::INFINITY,
                Phase::Loading => s.since + m.load_time - self.now,
                Phase::Unloading => s.since + m.unload_time - self.now,
                _ => f64::INFINITY,
            }
        };
        let wait = b.by.iter().map(|&u| left(u)).fold(0.0, f64::max);
        if wait < SHORT_WAIT_S {
            return None;
        }
        let budget = if b.by.iter().all(|&u| self.stuck(u)) {
            base + (2.0 * base).max(60.0)
        } else {
            base + (0.5 * base).max(30.0).min(wait)
        };
        let tr = self.traffic.as_ref()?;
        let stands = b.by.iter().filter_map(|&u| tr.position(u, f64::INFINITY));
        let situation = (from, to, stands.collect());
        if self.veh[v].no_way_round.as_ref() == Some(&situation) {
            return None;
        }
        let found = self.find_way_round(travel, v, from, to, b, body, budget);
        self.veh[v].no_way_round = if found.is_some() {
            None
        } else {
            Some(situation)
        };
        found
    }

    #[allow(clippy::too_many_arguments)]
    fn find_way_round(
        &mut self,
        travel: &mut dyn Travel,
        v: usize,
        from: DVec3,
        to: DVec3,
        b: &traffic::Blocked,
        body: Body,
        budget: f64,
    ) -> Option<traffic::Planned> {
        let mut avoid = b.by.clone();
        for _ in 0..3 {
            let tr = self.traffic.as_ref()?;
            // A disc round where each will stand that the vehicle's centre must keep out of.
            let discs: Vec<(DVec3, f64)> = avoid
                .iter()
                .filter_map(|&u| {
                    let bu = tr.body(u)?;
                    // Both bodies turned any way, and the step the drive is checked at.
                    let r = 0.5 * (bu.length.hypot(bu.width) + body.length.hypot(body.width)) + 0.7;
                    Some((tr.position(u, f64::INFINITY)?, r))
                })
                .collect();
            // Round a vehicle standing on either end there is no way.
            let near = |c: DVec3, p: DVec3, r: f64| {
                (c.y - p.y).abs() < 1.5 && (c.x - p.x).hypot(c.z - p.z) < r
            };
            if discs
                .iter()
                .any(|&(c, r)| near(c, from, r) || near(c, to, r))
            {
                return None;
            }
            let way = travel.detour(v, from, to, &discs, budget)?;
            let now = self.now;
            let tr = self.traffic.as_mut()?;
            match tr.plan(v, now, &way.points, &way.times) {
                Ok(p) => {
                    tr.detours += 1;
                    self.note("detour", None, Some(v), None);
                    return Some(p);
                }
                Err(again) => {
                    let fresh: Vec<usize> = again
                        .by
                        .into_iter()
                        .filter(|u| !avoid.contains(u))
                        .collect();
                    if fresh.is_empty() {
                        return None;
                    }
                    avoid.extend(fresh);
                }
            }
        }
        None
    }

    /// Vehicle `v`'s drive along `route` to `to` is blocked for now at `b`: it drives up to
    /// a body length and a metre short of that place and waits there, unless that place is
    /// on the way of a vehicle in its way to its home (it would shut it in: a truck, a dead
    /// end). False when it does not go.
    pub(super) fn approach(
        &mut self,
        travel: &mut dyn Travel,
        v: usize,
        to: DVec3,
        route: &Route,
        b: &traffic::Blocked,
    ) -> bool {
        let Some(body) = self.traffic.as_ref().and_then(|t| t.body(v)) else {
            return false;
        };
        if self.veh[v].job.is_none() || self.veh[v].stall.is_some() {
            return false;
        }
        let stop = b.along - body.length - 1.0;
        if stop < 2.0 {
            return false;
        }
        // The route cut at `stop`, with its times.
        let (mut points, mut times) = (vec![route.points[0]], vec![route.times[0]]);
        let mut walked = 0.0;
        for i in 0..route.points.len() - 1 {
            let (a, c) = (route.points[i], route.points[i + 1]);
            let l = a.distance(c);
            if walked + l >= stop {
                let f = if l > 0.0 { (stop - walked) / l } else { 0.0 };
                points.push(a.lerp(c, f));
                times.push(route.times[i] + (route.times[i + 1] - route.times[i]) * f);
                break;
            }
            walked += l;
            points.push(c);
            times.push(route.times[i + 1]);
        }
        let end = *points.last().expect("a point");
        for &u in &b.by {
            let Some(bu) = self.traffic.as_ref().and_then(|t| t.body(u)) else {
                continue;
            };
            // From where it will stand: the end of its committed motion.
            let from = self
                .traffic
                .as_ref()
                .and_then(|t| t.position(u, f64::INFINITY))
                .unwrap_or(self.veh[u].pos);
            let home = self.m.vehicles[u].home;
            let way = travel
                .route(u, from, home)
                .map_or_else(|| vec![from, home], |r| r.points.clone());
            if !clear_of(&way, end, &bu, &body) {
                return false;
            }
        }
        let now = self.now;
        let tr = self.traffic.as_mut().expect("traffic");
        match tr.plan(v, now, &points, &times) {
            Ok(p) => {
                self.note("approach", None, Some(v), None);
                self.veh[v].parking = Some(end);
                self.veh[v].resume = Some(to);
                self.start_leg(v, p.points, p.times, p.waits);
                true
            }
            Err(_) => false,
        }
    }

    /// Vehicle `v` cannot start its drive to `to` yet. When everything in its way stands
    /// for good (idle with nowhere to move, or stalled itself), its job fails, naming them.
    pub(super) fn stall(&mut self, v: usize, to: DVec3, b: traffic::Blocked) {
        let m = Arc::clone(&self.m);
        let stuck = |u: usize| self.stuck(u);
        let since = self.veh[v].stall.as_ref().map_or(self.now, |s| s.since);
        if b.by.iter().all(|&u| stuck(u)) {
            let who: Vec<String> =
                b.by.iter()
                    .map(|&u| {
                        let what = if self.veh[u].stall.is_some() {
                            "waiting itself"
                        } else {
                            "parked, with no free place to move to"
                        };
                        format!("{} ({what})", m.vehicles[u].name)
                    })
                    .collect();
            self.veh[v].stall = None;
            self.veh[v].traffic_wait += self.now - since;
            let reason = format!(
                "deadlock: {} cannot pass {} at {:.1},{:.1},{:.1}",
                m.vehicles[v].name,
                who.join(", "),
                b.at.x,
                b.at.y,
                b.at.z
            );
            match self.veh[v].job {
                Some(j) => self.fail(v, j, reason),
                None => self.set_phase(v, Phase::Idle),
            }
            return;
        }
        let tr = self.traffic.as_ref().expect("traffic");
        let by =
            b.by.iter()
                .map(|&u| (u, tr.moves(u), self.veh[u].phase))
                .collect();
        self.veh[v].stall = Some(Stall { to, since, by });
    }

    /// Stalled drives try again (something may have moved).
    pub(super) fn retry_stalls(&mut self, travel: &mut dyn Travel) {
        for v in 0..self.veh.len() {
            let Some(s) = self.veh[v].stall.clone() else {
                continue;
            };
            if self.veh[v].parking.is_some() {
                continue;
            }
            let tr = self.traffic.as_ref().expect("traffic");
            let unchanged =
                |&(u, m, ph): &(usize, u64, Phase)| tr.moves(u) == m && self.veh[u].phase == ph;
            if !s.by.is_empty() && s.by.iter().all(unchanged) {
                continue;
            }
            let from = self.veh[v].pos;
            match travel.time(v, from, s.to) {
                Ok(dt) => self.drive(travel, v, from, s.to, dt),
                Err(e) => {
                    self.veh[v].stall = None;
                    match self.veh[v].job {
                        Some(j) => self.fail(v, j, e),
                        None => self.set_phase(v, Phase::Idle),
                    }
                }
            }
        }
    }
}

/// Whether a vehicle of body `a` standing at `c` is clear of one of body `b` driving along
/// `way`: their circles apart with half a metre to spare, or a floor apart.
fn clear_of(way: &[DVec3], c: DVec3, a: &Body, b: &Body) -> bool {
    let reach = 0.5 * (a.length.hypot(a.width) + b.length.hypot(b.width)) + 0.5;
    way.windows(2).all(|w| {
        let d = w[1] - w[0];
        let t = if d.length_squared() > 0.0 {
            ((c - w[0]).dot(d) / d.length_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = w[0] + d * t;
        !traffic::share_height(a, c.y, b, [q.y, q.y])
            || DVec3::new(c.x - q.x, 0.0, c.z - q.z).length() >= reach
    })
}
