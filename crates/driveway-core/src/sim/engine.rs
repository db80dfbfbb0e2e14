//! The discrete-event engine: the event queue, stations, jobs and vehicles in simulation time.

use super::*;

/// What breaks down: a machine (station index) or a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Unit {
    Station(usize),
    Vehicle(usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Ev {
    Create(usize),
    /// Station, token, and the station's processing epoch it was scheduled in: a breakdown
    /// starts a new epoch, so the jobs it paused finish at their new times only.
    ProcessDone(usize, usize, u64),
    /// A failure falls due, scheduled in the unit's failure epoch (a stopped operating clock
    /// starts a new one); then the end of its repair.
    Fail(Unit, u64),
    Repaired(Unit),
    /// Vehicle reached the pick-up, finished loading, reached the drop-off, finished unloading.
    /// Arrivals carry the number of the leg they end: a rerouted vehicle's old arrival
    /// is ignored.
    AtPickup(usize, u64),
    Loaded(usize),
    AtDropoff(usize, u64),
    Unloaded(usize),
    /// A vehicle that stood in another's way has moved aside (home or to a free place).
    AtHome(usize, u64),
}

#[derive(Debug, Clone, Default)]
pub(super) struct StationState {
    pub(super) input: VecDeque<usize>,
    /// Tokens being unloaded into the input right now: they take its space already.
    pub(super) incoming: u32,
    pub(super) busy: u32,
    /// Finished tokens waiting for space in the output buffer.
    pub(super) held: VecDeque<usize>,
    pub(super) output: VecDeque<usize>,
    /// Output tokens already promised to a job.
    pub(super) claimed: usize,
    pub(super) next_conn: usize,
    pub(super) blocked_since: Option<f64>,
    pub(super) blocked: f64,
    /// Integral of the queue length over time, up to `last_change`.
    pub(super) queue_area: f64,
    pub(super) queue_max: usize,
    /// The queue length since `last_change`.
    pub(super) queue_len: usize,
    pub(super) last_change: f64,
    pub(super) created: u64,
    pub(super) consumed: u64,
    /// Tokens being processed, with the time each is done (while the machine is down: the
    /// time each has left).
    pub(super) in_progress: Vec<(usize, f64)>,
    pub(super) proc_epoch: u64,
    pub(super) wear: Option<Wear>,
}

/// The failure state of a machine or vehicle with a breakdown.
#[derive(Debug, Clone)]
pub(super) struct Wear {
    pub(super) rng: Rng,
    /// Time to the next failure still to run (operating clock), and since when it runs.
    pub(super) left: f64,
    pub(super) running_since: Option<f64>,
    pub(super) epoch: u64,
    /// A vehicle's failure fell due on a job: it goes down when the job ends.
    pub(super) pending: bool,
    pub(super) down_since: Option<f64>,
    pub(super) down_s: f64,
    pub(super) breakdowns: u64,
}

impl Wear {
    fn new(rng: Rng) -> Wear {
        Wear {
            rng,
            left: 0.0,
            running_since: None,
            epoch: 0,
            pending: false,
            down_since: None,
            down_s: 0.0,
            breakdowns: 0,
        }
    }
}

#[derive(Debug, Clone)]
pub(super) struct Job {
    pub(super) conn: usize,
    pub(super) token: usize,
    pub(super) created: f64,
    pub(super) assigned: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Phase {
    Idle,
    Empty,
    Loading,
    Loaded,
    Unloading,
    /// Waiting at the drop-off for space in the input buffer.
    Waiting,
    /// Broken down, out of the pool until repaired.
    Down,
}

impl Phase {
    pub(super) fn name(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Empty => "driving empty",
            Phase::Loading => "loading",
            Phase::Loaded => "driving loaded",
            Phase::Unloading => "unloading",
            Phase::Waiting => "waiting for space",
            Phase::Down => "broken down",
        }
    }
}

#[derive(Debug, Clone)]
pub(super) struct VehicleState {
    pub(super) pos: DVec3,
    pub(super) phase: Phase,
    pub(super) job: Option<usize>,
    pub(super) since: f64,
    /// Time per phase, in the order of [`Phase`].
    pub(super) time: [f64; 7],
    pub(super) jobs: u64,
    pub(super) leg: Option<Leg>,
    pub(super) leg_no: u64,
    pub(super) heading: DVec3,
    pub(super) wear: Option<Wear>,
    /// Time stopped for other vehicles on finished drives (s).
    pub(super) traffic_wait: f64,
    /// A drive that cannot start yet: others stand in its way.
    pub(super) stall: Option<Stall>,
    /// Where it drives to park, out of another's way, or to wait near a blocked place.
    pub(super) parking: Option<DVec3>,
    /// After such a drive on a job: where the job goes on to.
    pub(super) resume: Option<DVec3>,
    /// The last drive that found no way round the vehicles in it: its ends and where they
    /// stood. Looking again is pointless until one of them stands elsewhere.
    pub(super) no_way_round: Option<(DVec3, DVec3, Vec<DVec3>)>,
}

/// A vehicle waiting to start a drive that others block for now.
#[derive(Debug, Clone)]
pub(super) struct Stall {
    pub(super) to: DVec3,
    pub(super) since: f64,
    /// What stood in the way when it last tried: each blocker with its motion count and
    /// phase. It tries again once one of them has moved or changed what it does.
    pub(super) by: Vec<(usize, u64, Phase)>,
}

/// Runs the model from t = 0 until `until` seconds.
pub fn simulate(
    model: &Model,
    travel: &mut dyn Travel,
    policy: &mut dyn Policy,
    until: f64,
    seed: u64,
    keep_log: bool,
) -> Report {
    let mut sim = Simulation::new(Arc::new(model.clone()), seed, keep_log);
    sim.advance(travel, policy, until);
    sim.report()
}

/// One drive of a vehicle: along `points`, reaching each at its time in `times`, linearly
/// in between (a point repeated is a wait).
#[derive(Debug, Clone)]
pub struct Leg {
    pub t0: f64,
    pub t1: f64,
    pub points: Arc<Vec<DVec3>>,
    pub times: Arc<Vec<f64>>,
    pub loaded: bool,
    /// Where it stops for other vehicles, as time intervals.
    pub waits: Vec<[f64; 2]>,
}

impl Leg {
    /// Position and horizontal direction of travel at time `t`.
    pub fn at(&self, t: f64) -> (DVec3, DVec3) {
        let (p, h, _) = self.pose(t);
        (p, h)
    }

    /// Position, horizontal direction and climb (rise per horizontal metre) at time `t`.
    /// While it waits it faces the way it goes on (or, at the end, the way it came).
    pub fn pose(&self, t: f64) -> (DVec3, DVec3, f64) {
        let p = &self.points;
        let ts = &self.times;
        let heading = |a: DVec3, b: DVec3| {
            let d = DVec3::new(b.x - a.x, 0.0, b.z - a.z);
            (d.length() > 1e-9).then(|| d.normalize())
        };
        let climb = |a: DVec3, b: DVec3| {
            let run = DVec3::new(b.x - a.x, 0.0, b.z - a.z).length();
            if run > 1e-6 { (b.y - a.y) / run } else { 0.0 }
        };
        let n = p.len();
        // The piece holding t: the last one that starts by then.
        let i = ts.partition_point(|&x| x <= t).clamp(1, n.max(2) - 1) - 1;
        if n < 2 {
            return (p.first().copied().unwrap_or_default(), DVec3::X, 0.0);
        }
        let (a, b) = (p[i], p[i + 1]);
        let span = ts[i + 1] - ts[i];
        let f = if span > 0.0 {
            ((t - ts[i]) / span).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let dir = heading(a, b)
            .or_else(|| (i + 1..n - 1).find_map(|k| heading(p[k], p[k + 1])))
            .or_else(|| (0..i).rev().find_map(|k| heading(p[k], p[k + 1])))
            .unwrap_or(DVec3::X);
        (a.lerp(b, f), dir, climb(a, b))
    }
}

/// What a vehicle is doing at the simulation's current time (for animation).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleView {
    pub name: String,
    pub position: DVec3,
    /// Horizontal unit direction it faces.
    pub heading: DVec3,
    /// Rise per horizontal metre of the stretch it is on (ramps, stairs).
    pub climb: f64,
    pub activity: &'static str,
    pub loaded: bool,
    /// Stopped for other vehicles right now.
    pub traffic_wait: bool,
}

/// A running simulation: advance it step by step (the editor) or in one go ([`simulate`]).
#[derive(Clone)]
pub struct Simulation {
    pub(super) m: Arc<Model>,
    pub(super) now: f64,
    pub(super) seq: u64,
    pub(super) queue: BinaryHeap<Reverse<(TotalOrd<f64>, u64, usize)>>,
    pub(super) events: Vec<Ev>,
    pub(super) rngs: Vec<Rng>,
    pub(super) st: Vec<StationState>,
    pub(super) veh: Vec<VehicleState>,
    pub(super) jobs: Vec<Job>,
    pub(super) waiting: Vec<usize>,
    pub(super) done: Vec<Vec<(f64, f64)>>,
    pub(super) failed: Vec<u64>,
    pub(super) failures: Vec<Failure>,
    pub(super) log: Vec<LogEntry>,
    pub(super) keep_log: bool,
    pub(super) count: u64,
    pub(super) seed: u64,
    pub(super) tokens: usize,
    /// The vehicles' committed motions, when they see each other.
    pub(super) traffic: Option<Traffic>,
}

impl Simulation {
    pub fn new(m: Arc<Model>, seed: u64, keep_log: bool) -> Simulation {
        let mut sim = Simulation {
            now: 0.0,
            seq: 0,
            queue: BinaryHeap::new(),
            events: Vec::new(),
            rngs: m
                .stations
                .iter()
                .map(|s| Rng::for_station(seed, &s.name))
                .collect(),
            st: m
                .stations
                .iter()
                .map(|s| StationState {
                    wear: s
                        .breakdown
                        .as_ref()
                        .map(|_| Wear::new(Rng::named(seed, &[&s.name, "breakdown"]))),
                    ..StationState::default()
                })
                .collect(),
            veh: m
                .vehicles
                .iter()
                .map(|v| VehicleState {
                    pos: v.home,
                    phase: Phase::Idle,
                    job: None,
                    since: 0.0,
                    time: [0.0; 7],
                    jobs: 0,
                    leg: None,
                    leg_no: 0,
                    heading: DVec3::X,
                    traffic_wait: 0.0,
                    stall: None,
                    parking: None,
                    resume: None,
                    no_way_round: None,
                    wear: v
                        .breakdown
                        .as_ref()
                        .map(|_| Wear::new(Rng::named(seed, &["vehicle", &v.name, "breakdown"]))),
                })
                .collect(),
            jobs: Vec::new(),
            waiting: Vec::new(),
            done: vec![Vec::new(); m.connections.len()],
            failed: vec![0; m.connections.len()],
            failures: Vec::new(),
            log: Vec::new(),
            keep_log,
            count: 0,
            seed,
            tokens: 0,
            traffic: (m.traffic && m.vehicles.iter().any(|v| v.body.is_some())).then(|| {
                Traffic::new(
                    m.vehicles.iter().map(|v| v.body).collect(),
                    &m.vehicles.iter().map(|v| v.home).collect::<Vec<_>>(),
                    m.record_trajectories,
                )
            }),
            m,
        };
        let m = Arc::clone(&sim.m);
        for (s, def) in m.stations.iter().enumerate() {
            if def.kind == StationKind::Source {
                if def.times.is_empty() {
                    let t = def
                        .interval
                        .as_ref()
                        .expect("checked")
                        .sample(&mut sim.rngs[s]);
                    sim.at(t, Ev::Create(s));
                } else {
                    for &t in &def.times {
                        sim.at(t, Ev::Create(s));
                    }
                }
            }
        }
        for s in 0..sim.st.len() {
            if sim.st[s].wear.is_some() {
                sim.next_failure(Unit::Station(s));
            }
        }
        for v in 0..sim.veh.len() {
            if sim.veh[v].wear.is_some() {
                sim.next_failure(Unit::Vehicle(v));
            }
        }
        sim
    }

    /// Simulation time reached so far (s).
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Time of the next event, if any.
    pub fn next_event(&self) -> Option<f64> {
        self.queue.peek().map(|Reverse((t, _, _))| t.0)
    }

    pub fn model(&self) -> &Model {
        &self.m
    }

    /// Every vehicle's position, heading and activity now.
    pub fn vehicles(&self) -> Vec<VehicleView> {
        self.m
            .vehicles
            .iter()
            .zip(&self.veh)
            .map(|(def, v)| {
                let (position, heading, climb) = match &v.leg {
                    Some(l) if matches!(v.phase, Phase::Empty | Phase::Loaded) => l.pose(self.now),
                    _ => (v.pos, v.heading, 0.0),
                };
                let driving = matches!(v.phase, Phase::Empty | Phase::Loaded);
                let traffic_wait = driving
                    && (v.stall.is_some()
                        || v.leg.as_ref().is_some_and(|l| {
                            l.waits.iter().any(|w| w[0] <= self.now && self.now < w[1])
                        }));
                VehicleView {
                    name: def.name.clone(),
                    position,
                    heading,
                    climb,
                    traffic_wait,
                    activity: if traffic_wait {
                        "waiting for traffic"
                    } else {
                        v.phase.name()
                    },
                    loaded: matches!(v.phase, Phase::Loaded | Phase::Unloading | Phase::Waiting),
                }
            })
            .collect()
    }

    /// Every vehicle's motion up to now (with [`Model::record_trajectories`]): a row at
    /// each start and end of a straight motion and of a stop; empty without traffic.
    pub fn trajectories(&self) -> Vec<TrajectoryRow> {
        let names: Vec<String> = self.m.vehicles.iter().map(|v| v.name.clone()).collect();
        self.traffic
            .as_ref()
            .map_or_else(Vec::new, |t| t.trajectories(&names, self.now))
    }

    /// Time vehicle `v` has stopped for other vehicles up to now (s).
    pub(super) fn traffic_wait(&self, v: usize) -> f64 {
        let s = &self.veh[v];
        let now = self.now;
        let leg = s.leg.as_ref().map_or(0.0, |l| {
            l.waits
                .iter()
                .map(|w| (w[1].min(now) - w[0]).max(0.0))
                .sum::<f64>()
        });
        s.traffic_wait + leg + s.stall.as_ref().map_or(0.0, |st| now - st.since)
    }

    /// The leg vehicle `v` is driving now, if it is driving.
    pub fn leg(&self, v: usize) -> Option<&Leg> {
        let s = &self.veh[v];
        s.leg
            .as_ref()
            .filter(|_| matches!(s.phase, Phase::Empty | Phase::Loaded))
    }

    /// Starts a drive of vehicle `v` to `to`; on arrival `arrive` (numbered with the leg) runs.
    /// With traffic the drive is planned round the others' motions; when vehicles stand in
    /// its way for good, idle ones are sent home, or it waits (a stall) for them to move.
    pub(super) fn drive(
        &mut self,
        travel: &mut dyn Travel,
        v: usize,
        from: DVec3,
        to: DVec3,
        dt: f64,
    ) {
        let route = route_or_line(travel, v, from, to, dt);
        let Some(tr) = self.traffic.as_mut().filter(|t| t.body(v).is_some()) else {
            let times = route.times.iter().map(|t| self.now + t).collect();
            self.start_leg(v, route.points.clone(), times, Vec::new());
            return;
        };
        let mut result = tr.plan(v, self.now, &route.points, &route.times);
        // Vehicles in the way that can move (idle, or stalled themselves) go home or to a
        // free place off this drive's way, then the drive is tried again; each is asked once.
        let mut asked: Vec<usize> = Vec::new();
        while let Err(b) = &result {
            let fresh: Vec<usize> =
                b.by.iter()
                    .copied()
                    .filter(|u| !asked.contains(u))
                    .collect();
            let mut moved = false;
            for u in fresh {
                asked.push(u);
                moved |= self.send_aside(travel, u, v, &route.points);
            }
            if !moved {
                break;
            }
            let tr = self.traffic.as_mut().expect("traffic");
            result = tr.plan(v, self.now, &route.points, &route.times);
        }
        if let Err(b) = &result
            && let Some(p) = self.drive_round(travel, v, from, to, &route, b)
        {
            result = Ok(p);
        }
        match result {
            Ok(p) => self.start_leg(v, p.points, p.times, p.waits),
            Err(b) => {
                if !self.approach(travel, v, to, &route, &b) {
                    self.stall(v, to, b);
                }
            }
        }
    }

    pub(super) fn start_leg(
        &mut self,
        v: usize,
        points: Vec<DVec3>,
        times: Vec<f64>,
        waits: Vec<[f64; 2]>,
    ) {
        let loaded = self.veh[v].phase == Phase::Loaded;
        let aside = self.veh[v].parking.is_some();
        let now = self.now;
        let vs = &mut self.veh[v];
        if !aside && let Some(s) = vs.stall.take() {
            vs.traffic_wait += now - s.since;
        }
        vs.leg_no += 1;
        let (t0, t1) = (times[0], *times.last().expect("a point"));
        vs.leg = Some(Leg {
            t0,
            t1,
            points: Arc::new(points),
            times: Arc::new(times),
            loaded,
            waits,
        });
        let n = vs.leg_no;
        let ev = if aside {
            Ev::AtHome(v, n)
        } else if loaded {
            Ev::AtDropoff(v, n)
        } else {
            Ev::AtPickup(v, n)
        };
        self.at(t1, ev);
    }

    /// Stations moved in the layout: later drives go to their new places (stations are
    /// matched by name; others are kept).
    pub fn move_stations(&mut self, stations: &[Station]) {
        if stations.iter().all(|n| {
            self.m
                .stations
                .iter()
                .all(|s| s.name != n.name || (s.position == n.position && s.pickup == n.pickup))
        }) {
            return;
        }
        let m = Arc::make_mut(&mut self.m);
        for s in &mut m.stations {
            if let Some(n) = stations.iter().find(|n| n.name == s.name) {
                s.position = n.position;
                s.pickup = n.pickup;
            }
        }
    }

    /// The layout changed: every driving vehicle replans from where it is with `travel`
    /// (the new paths); one that can no longer reach its goal stops there and its job is
    /// reported as failed. Jobs not yet started use `travel` anyway.
    pub fn reroute(&mut self, travel: &mut dyn Travel) {
        let m = Arc::clone(&self.m);
        for v in 0..self.veh.len() {
            let Some(leg) = self.leg(v).cloned() else {
                continue;
            };
            let (here, heading) = leg.at(self.now);
            let Some(j) = self.veh[v].job else {
                // On its way home: it stops where it is, idle.
                self.veh[v].pos = here;
                self.veh[v].heading = heading;
                self.veh[v].leg = None;
                self.veh[v].leg_no += 1;
                self.set_phase(v, Phase::Idle);
                continue;
            };
            let conn = self.jobs[j].conn;
            // Where the job goes now (its stations may have moved).
            let to = if leg.loaded {
                DVec3::from(m.stations[m.conn_to[conn]].position)
            } else {
                m.stations[m.conn_from[conn]].pickup_point()
            };
            self.veh[v].pos = here;
            self.veh[v].heading = heading;
            match travel.time(v, here, to) {
                Ok(dt) => self.drive(travel, v, here, to, dt),
                Err(e) => {
                    self.veh[v].leg = None;
                    self.veh[v].leg_no += 1;
                    let c = &m.connections[conn];
                    self.fail(
                        v,
                        j,
                        format!(
                            "blocked at {:.1},{:.1},{:.1} on the way {} -> {}: {e}",
                            here.x, here.y, here.z, c.from, c.to
                        ),
                    );
                }
            }
        }
    }

    pub(super) fn at(&mut self, t: f64, ev: Ev) {
        self.events.push(ev);
        // Ties run in the order they were scheduled: deterministic.
        self.queue
            .push(Reverse((TotalOrd(t), self.seq, self.events.len() - 1)));
        self.seq += 1;
    }

    pub(super) fn note(
        &mut self,
        event: &str,
        station: Option<usize>,
        vehicle: Option<usize>,
        token: Option<usize>,
    ) {
        let m = Arc::clone(&self.m);
        if self.keep_log {
            self.log.push(LogEntry {
                time: self.now,
                event: event.into(),
                station: station
                    .map(|s| m.stations[s].name.clone())
                    .unwrap_or_default(),
                vehicle: vehicle
                    .map(|v| m.vehicles[v].name.clone())
                    .unwrap_or_default(),
                token,
            });
        }
    }

    pub(super) fn queue_changed(&mut self, s: usize) {
        let st = &mut self.st[s];
        // The time since the last change had the length before this one.
        st.queue_area += st.queue_len as f64 * (self.now - st.last_change);
        st.last_change = self.now;
        st.queue_len = st.input.len() + st.output.len();
        st.queue_max = st.queue_max.max(st.queue_len);
    }

    pub(super) fn set_phase(&mut self, v: usize, p: Phase) {
        let idx = |p: Phase| match p {
            Phase::Idle => 0,
            Phase::Empty => 1,
            Phase::Loading => 2,
            Phase::Loaded => 3,
            Phase::Unloading => 4,
            Phase::Waiting => 5,
            Phase::Down => 6,
        };
        let vs = &mut self.veh[v];
        vs.time[idx(vs.phase)] += self.now - vs.since;
        vs.phase = p;
        vs.since = self.now;
        self.work_changed(Unit::Vehicle(v));
    }

    fn wear(&mut self, u: Unit) -> Option<&mut Wear> {
        match u {
            Unit::Station(s) => self.st[s].wear.as_mut(),
            Unit::Vehicle(v) => self.veh[v].wear.as_mut(),
        }
    }

    fn breakdown(&self, u: Unit) -> Option<&Breakdown> {
        match u {
            Unit::Station(s) => self.m.stations[s].breakdown.as_ref(),
            Unit::Vehicle(v) => self.m.vehicles[v].breakdown.as_ref(),
        }
    }

    /// Whether the unit works now, as the operating clock counts: a machine processing, a
    /// vehicle on a job.
    fn at_work(&self, u: Unit) -> bool {
        match u {
            Unit::Station(s) => {
                let st = &self.st[s];
                !st.in_progress.is_empty()
                    && st.wear.as_ref().is_some_and(|w| w.down_since.is_none())
            }
            Unit::Vehicle(v) => !matches!(self.veh[v].phase, Phase::Idle | Phase::Down),
        }
    }

    /// Draws the time to the unit's next failure and starts its clock.
    pub(super) fn next_failure(&mut self, u: Unit) {
        let Some(b) = self.breakdown(u).cloned() else {
            return;
        };
        let now = self.now;
        let w = self.wear(u).expect("a unit with a breakdown has wear");
        w.left = b.mtbf.sample(&mut w.rng);
        w.epoch += 1;
        w.running_since = None;
        match b.clock {
            FailureClock::Calendar => {
                w.running_since = Some(now);
                let (t, e) = (now + w.left, w.epoch);
                self.at(t, Ev::Fail(u, e));
            }
            FailureClock::Operating => self.work_changed(u),
        }
    }

    /// The operating clock runs while the unit is at work: start or stop it.
    pub(super) fn work_changed(&mut self, u: Unit) {
        if self
            .breakdown(u)
            .is_none_or(|b| b.clock != FailureClock::Operating)
        {
            return;
        }
        let working = self.at_work(u);
        let now = self.now;
        let w = self.wear(u).expect("a unit with a breakdown has wear");
        if w.down_since.is_some() || w.pending {
            return;
        }
        match (working, w.running_since) {
            (true, None) => {
                w.running_since = Some(now);
                let (t, e) = (now + w.left, w.epoch);
                self.at(t, Ev::Fail(u, e));
            }
            (false, Some(t0)) => {
                w.left = (w.left - (now - t0)).max(0.0);
                w.running_since = None;
                // The failure scheduled while it ran is void.
                w.epoch += 1;
            }
            _ => {}
        }
    }

    /// A failure fell due: a machine goes down at once, a vehicle once its job is done.
    fn fail_due(&mut self, u: Unit) {
        let w = self.wear(u).expect("a unit with a breakdown has wear");
        w.running_since = None;
        w.epoch += 1;
        match u {
            Unit::Vehicle(v) if self.veh[v].phase != Phase::Idle => {
                self.wear(u).expect("wear").pending = true;
            }
            _ => self.go_down(u),
        }
    }

    fn go_down(&mut self, u: Unit) {
        let b = self.breakdown(u).cloned().expect("a unit with a breakdown");
        let now = self.now;
        let w = self.wear(u).expect("wear");
        w.pending = false;
        w.down_since = Some(now);
        w.breakdowns += 1;
        let repair = b.mttr.sample(&mut w.rng);
        self.at(now + repair, Ev::Repaired(u));
        match u {
            Unit::Station(s) => {
                // Jobs in progress pause: keep the time each has left.
                let st = &mut self.st[s];
                st.proc_epoch += 1;
                for (_, due) in &mut st.in_progress {
                    *due -= now;
                }
                self.note("breakdown", Some(s), None, None);
            }
            Unit::Vehicle(v) => {
                self.set_phase(v, Phase::Down);
                self.note("breakdown", None, Some(v), None);
            }
        }
    }

    fn repaired(&mut self, u: Unit) {
        let now = self.now;
        let w = self.wear(u).expect("wear");
        if let Some(t0) = w.down_since.take() {
            w.down_s += now - t0;
        }
        // The next failure's clock starts with the work that resumes now.
        self.next_failure(u);
        match u {
            Unit::Station(s) => {
                self.note("repaired", Some(s), None, None);
                let epoch = self.st[s].proc_epoch;
                let paused: Vec<(usize, f64)> = self.st[s].in_progress.clone();
                for (i, (tok, left)) in paused.into_iter().enumerate() {
                    self.st[s].in_progress[i].1 = now + left;
                    self.at(now + left, Ev::ProcessDone(s, tok, epoch));
                }
                self.start_processing(s);
            }
            Unit::Vehicle(v) => {
                self.note("repaired", None, Some(v), None);
                self.set_phase(v, Phase::Idle);
            }
        }
    }

    /// A vehicle's job ended (done or failed): it goes down now if a failure fell due on it.
    fn job_ended(&mut self, v: usize) {
        if self.veh[v].wear.as_ref().is_some_and(|w| w.pending) {
            self.go_down(Unit::Vehicle(v));
        }
    }

    /// Runs every event up to `until` (s) and moves the clock there.
    pub fn advance(&mut self, travel: &mut dyn Travel, policy: &mut dyn Policy, until: f64) {
        while self.step_before(travel, policy, until) {}
        self.now = self.now.max(until);
    }

    /// Runs the next event if it is due by `until`; false when there is none.
    pub fn step_before(
        &mut self,
        travel: &mut dyn Travel,
        policy: &mut dyn Policy,
        until: f64,
    ) -> bool {
        let m = Arc::clone(&self.m);
        let Some(&Reverse((TotalOrd(t), _, e))) = self.queue.peek() else {
            return false;
        };
        if t > until {
            return false;
        }
        self.queue.pop();
        self.now = t;
        match self.events[e] {
            Ev::Create(s) => {
                let tok = self.tokens;
                self.tokens += 1;
                self.st[s].created += 1;
                self.note("create", Some(s), None, Some(tok));
                // A blocked source stops creating (its token waits for space); it starts
                // again, with a fresh interval, once the token is let into the buffer.
                if self.finish_token(s, tok) {
                    self.next_creation(s);
                }
            }
            Ev::ProcessDone(s, _, e) if e != self.st[s].proc_epoch => return true,
            Ev::ProcessDone(s, tok, _) => {
                self.note("processed", Some(s), None, Some(tok));
                self.st[s].in_progress.retain(|&(t, _)| t != tok);
                if self.finish_token(s, tok) {
                    self.st[s].busy -= 1;
                    self.start_processing(s);
                }
                self.work_changed(Unit::Station(s));
            }
            Ev::Fail(u, e) => {
                if self.wear(u).is_none_or(|w| w.epoch != e) {
                    return true;
                }
                self.fail_due(u);
            }
            Ev::Repaired(u) => self.repaired(u),
            // An arrival planned before the vehicle was rerouted.
            Ev::AtPickup(v, n) | Ev::AtDropoff(v, n) | Ev::AtHome(v, n)
                if n != self.veh[v].leg_no =>
            {
                return true;
            }
            Ev::AtHome(v, _) => {
                self.arrive(v);
                let to = self.veh[v].parking.take().unwrap_or(m.vehicles[v].home);
                self.veh[v].pos = to;
                // A stalled one that yielded, or one that drove up to a blocked place, tries
                // its drive again from here.
                if self.veh[v].job.is_none() {
                    self.set_phase(v, Phase::Idle);
                    self.job_ended(v);
                } else if let Some(to) = self.veh[v].resume.take() {
                    self.veh[v].stall = Some(Stall {
                        to,
                        since: t,
                        by: Vec::new(),
                    });
                }
            }
            Ev::AtPickup(v, _) => {
                self.arrive(v);
                self.set_phase(v, Phase::Loading);
                let j = self.veh[v].job.expect("busy");
                let s = m.conn_from[self.jobs[j].conn];
                self.veh[v].pos = m.stations[s].pickup_point();
                self.note("load", Some(s), Some(v), Some(self.jobs[j].token));
                let lt = m.vehicles[v].load_time;
                self.at(t + lt, Ev::Loaded(v));
            }
            Ev::Loaded(v) => {
                let j = self.veh[v].job.expect("busy");
                let conn = self.jobs[j].conn;
                let (a, b) = (m.conn_from[conn], m.conn_to[conn]);
                // The token leaves the pick-up's output buffer: space for held tokens.
                self.take_from_output(a, self.jobs[j].token);
                let from = m.stations[a].pickup_point();
                let to = DVec3::from(m.stations[b].position);
                match travel.time(v, from, to) {
                    Ok(dt) => {
                        self.set_phase(v, Phase::Loaded);
                        self.drive(travel, v, from, to, dt);
                    }
                    Err(reason) => self.fail(v, j, reason),
                }
            }
            Ev::AtDropoff(v, _) => {
                self.arrive(v);
                let j = self.veh[v].job.expect("busy");
                let b = m.conn_to[self.jobs[j].conn];
                self.veh[v].pos = DVec3::from(m.stations[b].position);
                self.try_unload(v);
            }
            Ev::Unloaded(v) => {
                let j = self.veh[v].job.take().expect("busy");
                let job = self.jobs[j].clone();
                let b = m.conn_to[job.conn];
                self.done[job.conn].push((job.assigned - job.created, t - job.assigned));
                self.note("unload", Some(b), Some(v), Some(job.token));
                self.veh[v].jobs += 1;
                self.set_phase(v, Phase::Idle);
                self.job_ended(v);
                self.deliver(b, job.token);
            }
        }
        self.count += 1;
        self.dispatch(travel, policy);
        true
    }

    /// End of a drive: the vehicle keeps facing the way it came.
    pub(super) fn arrive(&mut self, v: usize) {
        if let Some(leg) = self.veh[v].leg.take() {
            self.veh[v].heading = leg.at(leg.t1).1;
            self.veh[v].traffic_wait += leg.waits.iter().map(|w| w[1] - w[0]).sum::<f64>();
        }
    }

    /// A token is ready at station `s` (created, or processed): into its output buffer, or
    /// held (blocking the station) when the buffer is full. True when it went in.
    pub(super) fn finish_token(&mut self, s: usize, tok: usize) -> bool {
        let m = Arc::clone(&self.m);
        let def = &m.stations[s];
        let full = def
            .output_buffer
            .is_some_and(|cap| self.st[s].output.len() >= cap as usize);
        if full {
            self.st[s].held.push_back(tok);
            self.st[s].blocked_since.get_or_insert(self.now);
            return false;
        }
        self.st[s].output.push_back(tok);
        self.queue_changed(s);
        self.note("output", Some(s), None, Some(tok));
        self.make_job(s, tok);
        true
    }

    /// Schedules an interval source's next token.
    pub(super) fn next_creation(&mut self, s: usize) {
        let def = &self.m.stations[s];
        if def.kind == StationKind::Source && def.times.is_empty() {
            let dt = def
                .interval
                .as_ref()
                .expect("checked")
                .sample(&mut self.rngs[s]);
            self.at(self.now + dt, Ev::Create(s));
        }
    }

    pub(super) fn release_held(&mut self, s: usize) {
        let m = Arc::clone(&self.m);
        while let Some(&tok) = self.st[s].held.front() {
            let cap = m.stations[s].output_buffer.unwrap_or(u32::MAX) as usize;
            if self.st[s].output.len() >= cap {
                break;
            }
            self.st[s].held.pop_front();
            self.st[s].output.push_back(tok);
            self.queue_changed(s);
            self.note("output", Some(s), None, Some(tok));
            self.make_job(s, tok);
            match m.stations[s].kind {
                StationKind::Machine => {
                    self.st[s].busy -= 1;
                    self.start_processing(s);
                }
                StationKind::Source => self.next_creation(s),
                StationKind::Sink => {}
            }
        }
        if self.st[s].held.is_empty()
            && let Some(b) = self.st[s].blocked_since.take()
        {
            self.st[s].blocked += self.now - b;
        }
    }

    /// Removes a claimed token from station `s`'s output buffer and lets held tokens in.
    pub(super) fn take_from_output(&mut self, s: usize, tok: usize) {
        if let Some(pos) = self.st[s].output.iter().position(|&x| x == tok) {
            self.st[s].output.remove(pos);
            self.st[s].claimed -= 1;
            self.queue_changed(s);
            self.note("collected", Some(s), None, Some(tok));
        }
        self.release_held(s);
    }

    pub(super) fn make_job(&mut self, s: usize, tok: usize) {
        let m = Arc::clone(&self.m);
        let conns: Vec<usize> = (0..m.connections.len())
            .filter(|&c| m.conn_from[c] == s)
            .collect();
        if conns.is_empty() {
            return;
        }
        let c = conns[self.st[s].next_conn % conns.len()];
        self.st[s].next_conn += 1;
        self.st[s].claimed += 1;
        self.jobs.push(Job {
            conn: c,
            token: tok,
            created: self.now,
            assigned: f64::NAN,
        });
        self.waiting.push(self.jobs.len() - 1);
    }

    pub(super) fn deliver(&mut self, b: usize, tok: usize) {
        let m = Arc::clone(&self.m);
        self.st[b].incoming = self.st[b].incoming.saturating_sub(1);
        let def = &m.stations[b];
        match def.kind {
            StationKind::Sink => {
                self.st[b].consumed += 1;
            }
            _ => {
                self.st[b].input.push_back(tok);
                self.queue_changed(b);
                self.start_processing(b);
            }
        }
    }

    pub(super) fn start_processing(&mut self, s: usize) {
        let m = Arc::clone(&self.m);
        let def = &m.stations[s];
        let down = self.st[s]
            .wear
            .as_ref()
            .is_some_and(|w| w.down_since.is_some());
        while !down && self.st[s].busy < def.capacity && !self.st[s].input.is_empty() {
            let tok = self.st[s].input.pop_front().expect("non-empty");
            self.queue_changed(s);
            self.st[s].busy += 1;
            let dt = def
                .process
                .as_ref()
                .expect("checked")
                .sample(&mut self.rngs[s]);
            self.note("process", Some(s), None, Some(tok));
            let (done, epoch) = (self.now + dt, self.st[s].proc_epoch);
            self.st[s].in_progress.push((tok, done));
            self.at(done, Ev::ProcessDone(s, tok, epoch));
        }
        self.work_changed(Unit::Station(s));
    }

    pub(super) fn try_unload(&mut self, v: usize) {
        let m = Arc::clone(&self.m);
        let j = self.veh[v].job.expect("busy");
        let b = m.conn_to[self.jobs[j].conn];
        let def = &m.stations[b];
        // Space for a token: the buffer's free places plus the machine's idle ones (so a
        // machine without a buffer takes a token straight in), counting the tokens that other
        // vehicles are unloading into it now.
        let st = &self.st[b];
        let full = def.kind == StationKind::Machine
            && def.input_buffer.is_some_and(|cap| {
                let free = cap as usize + def.capacity.saturating_sub(st.busy) as usize;
                st.input.len() + st.incoming as usize >= free
            });
        if full {
            self.set_phase(v, Phase::Waiting);
            return;
        }
        self.st[b].incoming += 1;
        self.set_phase(v, Phase::Unloading);
        let ut = m.vehicles[v].unload_time;
        self.at(self.now + ut, Ev::Unloaded(v));
    }

    pub(super) fn fail(&mut self, v: usize, j: usize, reason: impl ToString) {
        let reason = reason.to_string();
        let m = Arc::clone(&self.m);
        let conn = self.jobs[j].conn;
        // A token never picked up leaves its station's buffer: it is reported, not kept.
        self.take_from_output(m.conn_from[conn], self.jobs[j].token);
        self.failed[conn] += 1;
        self.failures.push(Failure {
            time: self.now,
            connection: format!("{} -> {}", m.connections[conn].from, m.connections[conn].to),
            vehicle: m.vehicles[v].name.clone(),
            reason,
        });
        self.note(
            "failed",
            Some(m.conn_from[conn]),
            Some(v),
            Some(self.jobs[j].token),
        );
        self.veh[v].job = None;
        self.set_phase(v, Phase::Idle);
        self.job_ended(v);
    }

    pub(super) fn dispatch(&mut self, travel: &mut dyn Travel, policy: &mut dyn Policy) {
        let m = Arc::clone(&self.m);
        // Vehicles waiting for buffer space, then stalled drives, retry first.
        for v in 0..self.veh.len() {
            if self.veh[v].phase == Phase::Waiting {
                self.try_unload(v);
            }
        }
        if self.traffic.is_some() {
            self.retry_stalls(travel);
        }
        loop {
            let idle: Vec<usize> = (0..self.veh.len())
                .filter(|&v| self.veh[v].phase == Phase::Idle)
                .collect();
            if idle.is_empty() || self.waiting.is_empty() {
                return;
            }
            let jobs = self.waiting.clone();
            let veh = &self.veh;
            let all_jobs = &self.jobs;
            let mut unreachable: Vec<(usize, usize, TravelError)> = Vec::new();
            let mut cost = |v: usize, j: usize| -> Option<(f64, f64)> {
                let job = &all_jobs[j];
                if !m.serve[job.conn].contains(&v) {
                    return None;
                }
                let a = m.stations[m.conn_from[job.conn]].pickup_point();
                let b = DVec3::from(m.stations[m.conn_to[job.conn]].position);
                let empty = match travel.time(v, veh[v].pos, a) {
                    Ok(t) => t,
                    Err(e) => {
                        unreachable.push((v, j, e));
                        return None;
                    }
                };
                let loaded = travel.time(v, a, b).unwrap_or(f64::INFINITY);
                Some((
                    empty,
                    empty + m.vehicles[v].load_time + loaded + m.vehicles[v].unload_time,
                ))
            };
            let choice = policy.choose(&jobs, &idle, &mut cost);
            let Some((j, v)) = choice else {
                // Jobs no idle vehicle can reach: report them once and drop them.
                let mut dropped = Vec::new();
                for (v, j, e) in unreachable {
                    let conn = self.jobs[j].conn;
                    let others = m.serve[conn]
                        .iter()
                        .any(|&w| w != v && self.veh[w].phase != Phase::Idle);
                    if !others && !dropped.contains(&j) {
                        dropped.push(j);
                        self.fail(v, j, e);
                    }
                }
                self.waiting.retain(|j| !dropped.contains(j));
                return;
            };
            self.waiting.retain(|&x| x != j);
            self.jobs[j].assigned = self.now;
            self.veh[v].job = Some(j);
            let a = m.conn_from[self.jobs[j].conn];
            let to = m.stations[a].pickup_point();
            let from = self.veh[v].pos;
            self.note("assign", Some(a), Some(v), Some(self.jobs[j].token));
            match travel.time(v, from, to) {
                Ok(dt) => {
                    self.set_phase(v, Phase::Empty);
                    self.drive(travel, v, from, to, dt);
                }
                Err(e) => self.fail(v, j, e),
            }
        }
    }
}

/// The way `travel` gives vehicle `v` from `from` to `to`, or the straight line taking `dt`.
pub(super) fn route_or_line(
    travel: &mut dyn Travel,
    v: usize,
    from: DVec3,
    to: DVec3,
    dt: f64,
) -> Arc<Route> {
    travel.route(v, from, to).unwrap_or_else(|| {
        Arc::new(Route {
            points: vec![from, to],
            times: vec![0.0, dt],
        })
    })
}
