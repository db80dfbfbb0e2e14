//! Material-flow simulation (paper section 5): a discrete-event engine whose motion-planning
//! blocks move tokens between stations with a pool of vehicles under a global scheduler.
//! Plain Rust: travel times come from a [`Travel`] model (real paths in the CLI and editor,
//! fixed distances in tests).

use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, VecDeque};
use std::sync::Arc;

/// A time distribution (seconds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "lowercase", deny_unknown_fields)]
pub enum Dist {
    Fixed { value: f64 },
    Exponential { mean: f64 },
    Uniform { min: f64, max: f64 },
}

impl Dist {
    pub fn sample(&self, rng: &mut Rng) -> f64 {
        match *self {
            Dist::Fixed { value } => value,
            Dist::Exponential { mean } => -mean * (1.0 - rng.next_f64()).ln(),
            Dist::Uniform { min, max } => min + (max - min) * rng.next_f64(),
        }
    }

    fn valid(&self) -> bool {
        match *self {
            Dist::Fixed { value } => value.is_finite() && value >= 0.0,
            Dist::Exponential { mean } => mean.is_finite() && mean > 0.0,
            Dist::Uniform { min, max } => {
                min.is_finite() && max.is_finite() && 0.0 <= min && min <= max
            }
        }
    }
}

/// Seeded random stream (SplitMix64): one per station, so adding a station does not change
/// the others' samples.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64, stream: u64) -> Rng {
        Rng(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StationKind {
    Source,
    Machine,
    Sink,
}

/// A `[[station]]` of the layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Station {
    pub name: String,
    pub kind: StationKind,
    /// Where vehicles pick up and drop tokens (world metres, on the floor).
    pub position: [f64; 3],
    /// Source: time between tokens.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<Dist>,
    /// Source: explicit creation times instead of an interval.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub times: Vec<f64>,
    /// Machine: processing time per token.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process: Option<Dist>,
    /// Machine: tokens processed at once.
    #[serde(default = "one")]
    pub capacity: u32,
    /// Tokens waiting to be processed (machines); unlimited when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_buffer: Option<u32>,
    /// Tokens waiting to be picked up; unlimited when absent. A full one blocks the station.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_buffer: Option<u32>,
    /// Where vehicles collect finished tokens, when not at `position` (a machine fed by a
    /// belt is emptied from the floor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pickup: Option<[f64; 3]>,
}

impl Station {
    pub fn pickup_point(&self) -> DVec3 {
        DVec3::from(self.pickup.unwrap_or(self.position))
    }
}

fn one() -> u32 {
    1
}

/// A `[[connection]]`: the motion-planning block from one station's output to another's input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Connection {
    pub from: String,
    pub to: String,
    /// Vehicles (names from `[[vehicle]]`) that may serve it.
    pub vehicles: Vec<String>,
}

/// A vehicle as the simulation sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimVehicle {
    pub name: String,
    pub home: DVec3,
    pub load_time: f64,
    pub unload_time: f64,
}

/// Travel time of a vehicle between two points, or why it cannot go.
pub trait Travel {
    fn time(&mut self, vehicle: usize, from: DVec3, to: DVec3) -> Result<f64, String>;
    /// The polyline the vehicle drives (for animation); a straight line when `None`.
    fn path(&mut self, _vehicle: usize, _from: DVec3, _to: DVec3) -> Option<Arc<Vec<DVec3>>> {
        None
    }
}

/// Which waiting job goes to which idle vehicle.
pub trait Policy {
    /// `jobs` are in arrival order; `idle` lists idle vehicles; `cost(v, j)` is the estimated
    /// (empty travel, completion) time for vehicle v doing job j, `None` when it may not.
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)>;
}

/// The oldest job goes to the idle vehicle that reaches its pick-up soonest (default).
pub struct NearestIdle;
/// Among all waiting jobs and idle vehicles, the pair that finishes first.
pub struct EarliestCompletion;
/// The oldest job goes to the first idle vehicle allowed to serve it.
pub struct Fifo;

impl Policy for NearestIdle {
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)> {
        for &j in jobs {
            let best = idle
                .iter()
                .filter_map(|&v| cost(v, j).map(|c| (c.0, v)))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            if let Some((_, v)) = best {
                return Some((j, v));
            }
        }
        None
    }
}

impl Policy for EarliestCompletion {
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)> {
        let mut best: Option<(f64, usize, usize)> = None;
        for &j in jobs {
            for &v in idle {
                if let Some((_, done)) = cost(v, j)
                    && best.is_none_or(|b| done < b.0)
                {
                    best = Some((done, j, v));
                }
            }
        }
        best.map(|b| (b.1, b.2))
    }
}

impl Policy for Fifo {
    fn choose(
        &mut self,
        jobs: &[usize],
        idle: &[usize],
        cost: &mut dyn FnMut(usize, usize) -> Option<(f64, f64)>,
    ) -> Option<(usize, usize)> {
        for &j in jobs {
            if let Some(&v) = idle.iter().find(|&&v| cost(v, j).is_some()) {
                return Some((j, v));
            }
        }
        None
    }
}

/// The model to simulate, checked.
#[derive(Debug, Clone)]
pub struct Model {
    pub stations: Vec<Station>,
    pub connections: Vec<Connection>,
    pub vehicles: Vec<SimVehicle>,
    /// Per connection, indices of the vehicles that may serve it.
    serve: Vec<Vec<usize>>,
    conn_from: Vec<usize>,
    conn_to: Vec<usize>,
}

impl Model {
    pub fn new(
        stations: Vec<Station>,
        connections: Vec<Connection>,
        vehicles: Vec<SimVehicle>,
    ) -> Result<Model, String> {
        let sidx: HashMap<&str, usize> = stations
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.as_str(), i))
            .collect();
        if sidx.len() != stations.len() {
            return Err("two stations have the same name".into());
        }
        for s in &stations {
            match s.kind {
                StationKind::Source if s.interval.is_none() && s.times.is_empty() => {
                    return Err(format!("source '{}' needs an interval or times", s.name));
                }
                StationKind::Machine if s.process.is_none() => {
                    return Err(format!("machine '{}' needs a process time", s.name));
                }
                _ => {}
            }
            if s.interval.is_some_and(|d| !d.valid()) || s.process.is_some_and(|d| !d.valid()) {
                return Err(format!("station '{}': invalid time distribution", s.name));
            }
            if s.capacity == 0 || !s.position.iter().all(|v| v.is_finite()) {
                return Err(format!(
                    "station '{}': capacity must be >= 1 and position finite",
                    s.name
                ));
            }
        }
        let vidx: HashMap<&str, usize> = vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| (v.name.as_str(), i))
            .collect();
        let mut serve = Vec::new();
        let (mut conn_from, mut conn_to) = (Vec::new(), Vec::new());
        for c in &connections {
            let f = *sidx
                .get(c.from.as_str())
                .ok_or_else(|| format!("connection from unknown station '{}'", c.from))?;
            let t = *sidx
                .get(c.to.as_str())
                .ok_or_else(|| format!("connection to unknown station '{}'", c.to))?;
            if stations[f].kind == StationKind::Sink || stations[t].kind == StationKind::Source {
                return Err(format!(
                    "connection {} -> {}: must leave a source or machine and enter a machine or sink",
                    c.from, c.to
                ));
            }
            let vs = c
                .vehicles
                .iter()
                .map(|n| {
                    vidx.get(n.as_str()).copied().ok_or_else(|| {
                        format!("connection {} -> {}: unknown vehicle '{n}'", c.from, c.to)
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            if vs.is_empty() {
                return Err(format!("connection {} -> {} has no vehicles", c.from, c.to));
            }
            serve.push(vs);
            conn_from.push(f);
            conn_to.push(t);
        }
        Ok(Model {
            stations,
            connections,
            vehicles,
            serve,
            conn_from,
            conn_to,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Ev {
    Create(usize),
    ProcessDone(usize, usize),
    /// Vehicle reached the pick-up, finished loading, reached the drop-off, finished unloading.
    /// Arrivals carry the number of the leg they end: a rerouted vehicle's old arrival
    /// is ignored.
    AtPickup(usize, u64),
    Loaded(usize),
    AtDropoff(usize, u64),
    Unloaded(usize),
}

#[derive(Debug, Clone, Default)]
struct StationState {
    input: VecDeque<usize>,
    busy: u32,
    /// Finished tokens waiting for space in the output buffer.
    held: VecDeque<usize>,
    output: VecDeque<usize>,
    /// Output tokens already promised to a job.
    claimed: usize,
    next_conn: usize,
    blocked_since: Option<f64>,
    blocked: f64,
    queue_area: f64,
    queue_max: usize,
    last_change: f64,
    created: u64,
    consumed: u64,
}

#[derive(Debug, Clone)]
struct Job {
    conn: usize,
    token: usize,
    created: f64,
    assigned: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Empty,
    Loading,
    Loaded,
    Unloading,
    /// Waiting at the drop-off for space in the input buffer.
    Waiting,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Empty => "driving empty",
            Phase::Loading => "loading",
            Phase::Loaded => "driving loaded",
            Phase::Unloading => "unloading",
            Phase::Waiting => "waiting for space",
        }
    }
}

#[derive(Debug, Clone)]
struct VehicleState {
    pos: DVec3,
    phase: Phase,
    job: Option<usize>,
    since: f64,
    time: [f64; 6],
    jobs: u64,
    leg: Option<Leg>,
    leg_no: u64,
    heading: DVec3,
}

/// One line of the event log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogEntry {
    pub time: f64,
    pub event: String,
    pub station: String,
    pub vehicle: String,
    pub token: Option<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VehicleStats {
    pub name: String,
    pub loaded_s: f64,
    pub empty_s: f64,
    pub loading_unloading_s: f64,
    pub waiting_s: f64,
    pub idle_s: f64,
    pub utilisation: f64,
    pub jobs: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConnectionStats {
    pub from: String,
    pub to: String,
    pub jobs: u64,
    pub throughput_per_h: f64,
    pub transport_mean_s: f64,
    pub transport_p95_s: f64,
    pub waiting_mean_s: f64,
    pub failed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StationStats {
    pub name: String,
    pub created: u64,
    pub consumed: u64,
    pub queue_mean: f64,
    pub queue_max: usize,
    pub blocked_s: f64,
}

/// A job that could not be done, with the reason (never dropped silently).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    pub time: f64,
    pub connection: String,
    pub vehicle: String,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub until_s: f64,
    pub seed: u64,
    pub events: u64,
    pub tokens_created: u64,
    pub tokens_delivered: u64,
    /// Tokens still in buffers, machines or vehicles at the end.
    pub tokens_in_system: u64,
    /// Tokens lost to jobs that could not be done (see `failures`).
    pub tokens_failed: u64,
    pub vehicles: Vec<VehicleStats>,
    pub connections: Vec<ConnectionStats>,
    pub stations: Vec<StationStats>,
    pub failures: Vec<Failure>,
    #[serde(skip)]
    pub log: Vec<LogEntry>,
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

/// One drive of a vehicle: along `points` from `t0` to `t1` at constant speed.
#[derive(Debug, Clone)]
pub struct Leg {
    pub t0: f64,
    pub t1: f64,
    pub points: Arc<Vec<DVec3>>,
    pub loaded: bool,
}

impl Leg {
    /// Position and horizontal direction of travel at time `t`.
    pub fn at(&self, t: f64) -> (DVec3, DVec3) {
        let (p, h, _) = self.pose(t);
        (p, h)
    }

    /// Position, horizontal direction and climb (rise per horizontal metre) at time `t`.
    pub fn pose(&self, t: f64) -> (DVec3, DVec3, f64) {
        let p = &self.points;
        let total: f64 = p.windows(2).map(|w| w[0].distance(w[1])).sum();
        let f = if self.t1 > self.t0 {
            ((t - self.t0) / (self.t1 - self.t0)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let mut left = total * f;
        let heading = |a: DVec3, b: DVec3| {
            let d = DVec3::new(b.x - a.x, 0.0, b.z - a.z);
            if d.length() > 1e-9 {
                d.normalize()
            } else {
                DVec3::X
            }
        };
        let climb = |a: DVec3, b: DVec3| {
            let run = DVec3::new(b.x - a.x, 0.0, b.z - a.z).length();
            if run > 1e-6 { (b.y - a.y) / run } else { 0.0 }
        };
        for w in p.windows(2) {
            let l = w[0].distance(w[1]);
            if left <= l && l > 0.0 {
                return (
                    w[0].lerp(w[1], left / l),
                    heading(w[0], w[1]),
                    climb(w[0], w[1]),
                );
            }
            left -= l;
        }
        let n = p.len();
        let dir = if n >= 2 {
            heading(p[n - 2], p[n - 1])
        } else {
            DVec3::X
        };
        (p[n - 1], dir, 0.0)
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
}

/// A running simulation: advance it step by step (the editor) or in one go ([`simulate`]).
#[derive(Clone)]
pub struct Simulation {
    m: Arc<Model>,
    now: f64,
    seq: u64,
    queue: BinaryHeap<Reverse<(OrdF64, u64, usize)>>,
    events: Vec<Ev>,
    rngs: Vec<Rng>,
    st: Vec<StationState>,
    veh: Vec<VehicleState>,
    jobs: Vec<Job>,
    waiting: Vec<usize>,
    done: Vec<Vec<(f64, f64)>>,
    failed: Vec<u64>,
    failures: Vec<Failure>,
    log: Vec<LogEntry>,
    keep_log: bool,
    count: u64,
    seed: u64,
    tokens: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct OrdF64(f64);
impl Eq for OrdF64 {}
impl PartialOrd for OrdF64 {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for OrdF64 {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

impl Simulation {
    pub fn new(m: Arc<Model>, seed: u64, keep_log: bool) -> Simulation {
        let mut sim = Simulation {
            now: 0.0,
            seq: 0,
            queue: BinaryHeap::new(),
            events: Vec::new(),
            rngs: (0..m.stations.len() as u64)
                .map(|i| Rng::new(seed, i + 1))
                .collect(),
            st: vec![StationState::default(); m.stations.len()],
            veh: m
                .vehicles
                .iter()
                .map(|v| VehicleState {
                    pos: v.home,
                    phase: Phase::Idle,
                    job: None,
                    since: 0.0,
                    time: [0.0; 6],
                    jobs: 0,
                    leg: None,
                    leg_no: 0,
                    heading: DVec3::X,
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
            m,
        };
        let m = Arc::clone(&sim.m);
        for (s, def) in m.stations.iter().enumerate() {
            if def.kind == StationKind::Source {
                if def.times.is_empty() {
                    let t = def.interval.expect("checked").sample(&mut sim.rngs[s]);
                    sim.at(t, Ev::Create(s));
                } else {
                    for &t in &def.times {
                        sim.at(t, Ev::Create(s));
                    }
                }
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
                VehicleView {
                    name: def.name.clone(),
                    position,
                    heading,
                    climb,
                    activity: v.phase.name(),
                    loaded: matches!(v.phase, Phase::Loaded | Phase::Unloading | Phase::Waiting),
                }
            })
            .collect()
    }

    /// The leg vehicle `v` is driving now, if it is driving.
    pub fn leg(&self, v: usize) -> Option<&Leg> {
        let s = &self.veh[v];
        s.leg
            .as_ref()
            .filter(|_| matches!(s.phase, Phase::Empty | Phase::Loaded))
    }

    /// Starts a drive of vehicle `v` to `to`; on arrival `arrive` (numbered with the leg) runs.
    fn drive(&mut self, travel: &mut dyn Travel, v: usize, from: DVec3, to: DVec3, dt: f64) {
        let loaded = self.veh[v].phase == Phase::Loaded;
        let points = travel
            .path(v, from, to)
            .unwrap_or_else(|| Arc::new(vec![from, to]));
        let vs = &mut self.veh[v];
        vs.leg_no += 1;
        vs.leg = Some(Leg {
            t0: self.now,
            t1: self.now + dt,
            points,
            loaded,
        });
        let n = vs.leg_no;
        let ev = if loaded {
            Ev::AtDropoff(v, n)
        } else {
            Ev::AtPickup(v, n)
        };
        self.at(self.now + dt, ev);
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
            let j = self.veh[v].job.expect("driving vehicles have a job");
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

    fn at(&mut self, t: f64, ev: Ev) {
        self.events.push(ev);
        // Ties run in the order they were scheduled: deterministic.
        self.queue
            .push(Reverse((OrdF64(t), self.seq, self.events.len() - 1)));
        self.seq += 1;
    }

    fn note(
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

    fn queue_changed(&mut self, s: usize) {
        let st = &mut self.st[s];
        let len = st.input.len() + st.output.len();
        st.queue_area += len as f64 * (self.now - st.last_change);
        st.last_change = self.now;
        st.queue_max = st.queue_max.max(len);
    }

    fn set_phase(&mut self, v: usize, p: Phase) {
        let idx = |p: Phase| match p {
            Phase::Idle => 0,
            Phase::Empty => 1,
            Phase::Loading => 2,
            Phase::Loaded => 3,
            Phase::Unloading => 4,
            Phase::Waiting => 5,
        };
        let vs = &mut self.veh[v];
        vs.time[idx(vs.phase)] += self.now - vs.since;
        vs.phase = p;
        vs.since = self.now;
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
        let Some(&Reverse((OrdF64(t), _, e))) = self.queue.peek() else {
            return false;
        };
        if t > until {
            return false;
        }
        self.queue.pop();
        self.now = t;
        match self.events[e] {
            Ev::Create(s) => {
                let def = &m.stations[s];
                if def.times.is_empty() {
                    let dt = def.interval.expect("checked").sample(&mut self.rngs[s]);
                    self.at(t + dt, Ev::Create(s));
                }
                let tok = self.tokens;
                self.tokens += 1;
                self.st[s].created += 1;
                self.note("create", Some(s), None, Some(tok));
                self.finish_token(s, tok);
            }
            Ev::ProcessDone(s, tok) => {
                self.note("processed", Some(s), None, Some(tok));
                if self.finish_token(s, tok) {
                    self.st[s].busy -= 1;
                    self.start_processing(s);
                }
            }
            // An arrival planned before the vehicle was rerouted.
            Ev::AtPickup(v, n) | Ev::AtDropoff(v, n) if n != self.veh[v].leg_no => return true,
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
                self.deliver(b, job.token);
            }
        }
        self.count += 1;
        self.dispatch(travel, policy);
        true
    }

    /// End of a drive: the vehicle keeps facing the way it came.
    fn arrive(&mut self, v: usize) {
        if let Some(leg) = self.veh[v].leg.take() {
            self.veh[v].heading = leg.at(leg.t1).1;
        }
    }

    /// The statistics as of now (the running simulation goes on unchanged).
    pub fn report(&self) -> Report {
        let mut s = self.clone();
        let until = s.now;
        for i in 0..s.st.len() {
            s.queue_changed(i);
            if let Some(b) = s.st[i].blocked_since.take() {
                s.st[i].blocked += until - b;
            }
        }
        for v in 0..s.veh.len() {
            let p = s.veh[v].phase;
            s.set_phase(v, p);
        }
        s.finish_report(until, s.tokens as u64)
    }

    /// A token is ready at station `s` (created, or processed): into its output buffer, or
    /// held (blocking the station) when the buffer is full. True when it went in.
    fn finish_token(&mut self, s: usize, tok: usize) -> bool {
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
        self.make_job(s, tok);
        true
    }

    fn release_held(&mut self, s: usize) {
        let m = Arc::clone(&self.m);
        while let Some(&tok) = self.st[s].held.front() {
            let cap = m.stations[s].output_buffer.unwrap_or(u32::MAX) as usize;
            if self.st[s].output.len() >= cap {
                break;
            }
            self.st[s].held.pop_front();
            self.st[s].output.push_back(tok);
            self.queue_changed(s);
            self.make_job(s, tok);
            if m.stations[s].kind == StationKind::Machine {
                self.st[s].busy -= 1;
                self.start_processing(s);
            }
        }
        if self.st[s].held.is_empty()
            && let Some(b) = self.st[s].blocked_since.take()
        {
            self.st[s].blocked += self.now - b;
        }
    }

    /// Removes a claimed token from station `s`'s output buffer and lets held tokens in.
    fn take_from_output(&mut self, s: usize, tok: usize) {
        if let Some(pos) = self.st[s].output.iter().position(|&x| x == tok) {
            self.st[s].output.remove(pos);
            self.st[s].claimed -= 1;
            self.queue_changed(s);
        }
        self.release_held(s);
    }

    fn make_job(&mut self, s: usize, tok: usize) {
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

    fn deliver(&mut self, b: usize, tok: usize) {
        let m = Arc::clone(&self.m);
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

    fn start_processing(&mut self, s: usize) {
        let m = Arc::clone(&self.m);
        let def = &m.stations[s];
        while self.st[s].busy < def.capacity && !self.st[s].input.is_empty() {
            let tok = self.st[s].input.pop_front().expect("non-empty");
            self.queue_changed(s);
            self.st[s].busy += 1;
            let dt = def.process.expect("checked").sample(&mut self.rngs[s]);
            self.note("process", Some(s), None, Some(tok));
            self.at(self.now + dt, Ev::ProcessDone(s, tok));
        }
    }

    fn try_unload(&mut self, v: usize) {
        let m = Arc::clone(&self.m);
        let j = self.veh[v].job.expect("busy");
        let b = m.conn_to[self.jobs[j].conn];
        let def = &m.stations[b];
        let full = def.kind == StationKind::Machine
            && def
                .input_buffer
                .is_some_and(|cap| self.st[b].input.len() >= cap as usize);
        if full {
            self.set_phase(v, Phase::Waiting);
            return;
        }
        self.set_phase(v, Phase::Unloading);
        let ut = m.vehicles[v].unload_time;
        self.at(self.now + ut, Ev::Unloaded(v));
    }

    fn fail(&mut self, v: usize, j: usize, reason: String) {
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
    }

    fn dispatch(&mut self, travel: &mut dyn Travel, policy: &mut dyn Policy) {
        let m = Arc::clone(&self.m);
        // Vehicles waiting for buffer space retry first.
        for v in 0..self.veh.len() {
            if self.veh[v].phase == Phase::Waiting {
                self.try_unload(v);
            }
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
            let mut unreachable: Vec<(usize, usize, String)> = Vec::new();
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

    fn finish_report(&self, until: f64, tokens: u64) -> Report {
        let m = Arc::clone(&self.m);
        let vehicles = self
            .m
            .vehicles
            .iter()
            .zip(&self.veh)
            .map(|(v, s)| {
                let busy = s.time[1] + s.time[2] + s.time[3] + s.time[4] + s.time[5];
                VehicleStats {
                    name: v.name.clone(),
                    idle_s: s.time[0],
                    empty_s: s.time[1],
                    loading_unloading_s: s.time[2] + s.time[4],
                    loaded_s: s.time[3],
                    waiting_s: s.time[5],
                    utilisation: if until > 0.0 { busy / until } else { 0.0 },
                    jobs: s.jobs,
                }
            })
            .collect();
        let connections = self
            .m
            .connections
            .iter()
            .enumerate()
            .map(|(c, def)| {
                let d = &self.done[c];
                let mut tt: Vec<f64> = d.iter().map(|x| x.1).collect();
                tt.sort_by(f64::total_cmp);
                let mean = |v: &[f64]| {
                    if v.is_empty() {
                        0.0
                    } else {
                        v.iter().sum::<f64>() / v.len() as f64
                    }
                };
                let p95 = if tt.is_empty() {
                    0.0
                } else {
                    tt[((tt.len() as f64 * 0.95).ceil() as usize).clamp(1, tt.len()) - 1]
                };
                let waits: Vec<f64> = d.iter().map(|x| x.0).collect();
                ConnectionStats {
                    from: def.from.clone(),
                    to: def.to.clone(),
                    jobs: d.len() as u64,
                    throughput_per_h: if until > 0.0 {
                        d.len() as f64 * 3600.0 / until
                    } else {
                        0.0
                    },
                    transport_mean_s: mean(&tt),
                    transport_p95_s: p95,
                    waiting_mean_s: mean(&waits),
                    failed: self.failed[c],
                }
            })
            .collect();
        let stations = self
            .m
            .stations
            .iter()
            .zip(&self.st)
            .map(|(d, s)| StationStats {
                name: d.name.clone(),
                created: s.created,
                consumed: s.consumed,
                queue_mean: if until > 0.0 {
                    s.queue_area / until
                } else {
                    0.0
                },
                queue_max: s.queue_max,
                blocked_s: s.blocked,
            })
            .collect();
        Report {
            until_s: until,
            seed: self.seed,
            events: self.count,
            tokens_created: tokens,
            tokens_delivered: self.st.iter().map(|s| s.consumed).sum(),
            tokens_in_system: self
                .st
                .iter()
                .zip(&m.stations)
                .map(|(s, d)| {
                    let queued = (s.input.len() + s.output.len()) as u64;
                    match d.kind {
                        // A held token keeps its machine slot: it is counted in `busy`.
                        StationKind::Machine => queued + s.busy as u64,
                        _ => queued + s.held.len() as u64,
                    }
                })
                .sum::<u64>()
                + self
                    .veh
                    .iter()
                    .filter(|v| {
                        matches!(v.phase, Phase::Loaded | Phase::Unloading | Phase::Waiting)
                    })
                    .count() as u64,
            tokens_failed: self.failures.len() as u64,
            vehicles,
            connections,
            stations,
            failures: self.failures.clone(),
            log: self.log.clone(),
        }
    }
}
