//! What is simulated: time distributions, random streams, stations, connections, vehicles,
//! the travel-time interface, and the checked model.

use super::*;

/// A time distribution (seconds). In a layout: `{ dist = "exponential", mean = 300 }`.
/// Every sample is a time >= 0: the normal is truncated at 0 (drawn again below it), the
/// others cannot go below.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "lowercase", deny_unknown_fields)]
pub enum Dist {
    Fixed {
        value: f64,
    },
    Exponential {
        mean: f64,
    },
    Uniform {
        min: f64,
        max: f64,
    },
    Triangular {
        min: f64,
        mode: f64,
        max: f64,
    },
    /// Truncated at 0; `mean` and `sd` are those of the untruncated normal.
    Normal {
        mean: f64,
        sd: f64,
    },
    /// Given by the mean and standard deviation of the times themselves (not of their log).
    Lognormal {
        mean: f64,
        sd: f64,
    },
    Gamma {
        shape: f64,
        scale: f64,
    },
    /// The sum of `k` exponential phases: a gamma of integer shape `k`, with this mean.
    Erlang {
        k: u32,
        mean: f64,
    },
    Weibull {
        shape: f64,
        scale: f64,
    },
    /// One of `values`, with probability proportional to its weight (equal when absent).
    Empirical {
        values: Vec<f64>,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        weights: Vec<f64>,
    },
}

/// Tries of the truncated normal before giving up: with a mean >= 0 each is accepted with
/// probability >= 1/2, so this many fail about once in 10^19 draws.
const NORMAL_TRIES: usize = 64;

impl Dist {
    pub fn sample(&self, rng: &mut Rng) -> f64 {
        use rand_distr::Distribution;
        let r = &mut rng.0;
        let x = match self {
            &Dist::Fixed { value } => value,
            &Dist::Exponential { mean } => {
                rand_distr::Exp::new(1.0 / mean).map_or(mean, |d| d.sample(r))
            }
            &Dist::Uniform { min, max } => {
                rand_distr::Uniform::new_inclusive(min, max).map_or(min, |d| d.sample(r))
            }
            &Dist::Triangular { min, mode, max } => {
                rand_distr::Triangular::new(min, max, mode).map_or(mode, |d| d.sample(r))
            }
            &Dist::Normal { mean, sd } => match rand_distr::Normal::new(mean, sd) {
                Ok(d) => (0..NORMAL_TRIES)
                    .map(|_| d.sample(r))
                    .find(|&x| x >= 0.0)
                    .unwrap_or(0.0),
                Err(_) => mean,
            },
            &Dist::Lognormal { mean, sd } => {
                rand_distr::LogNormal::from_mean_cv(mean, sd / mean).map_or(mean, |d| d.sample(r))
            }
            &Dist::Gamma { shape, scale } => {
                rand_distr::Gamma::new(shape, scale).map_or(shape * scale, |d| d.sample(r))
            }
            &Dist::Erlang { k, mean } => {
                let k = k as f64;
                rand_distr::Gamma::new(k, mean / k).map_or(mean, |d| d.sample(r))
            }
            &Dist::Weibull { shape, scale } => {
                rand_distr::Weibull::new(scale, shape).map_or(scale, |d| d.sample(r))
            }
            Dist::Empirical { values, weights } => {
                if weights.is_empty() {
                    let i = rand::RngExt::random_range(r, 0..values.len().max(1));
                    values.get(i).copied().unwrap_or(0.0)
                } else {
                    rand_distr::weighted::WeightedIndex::new(weights)
                        .map_or(0.0, |w| values[w.sample(r)])
                }
            }
        };
        x.max(0.0)
    }

    /// The mean of the samples (of the truncated normal for `normal`).
    pub fn mean(&self) -> f64 {
        match self {
            &Dist::Fixed { value } => value,
            &Dist::Exponential { mean } | &Dist::Lognormal { mean, .. } => mean,
            &Dist::Erlang { mean, .. } => mean,
            &Dist::Uniform { min, max } => 0.5 * (min + max),
            &Dist::Triangular { min, mode, max } => (min + mode + max) / 3.0,
            &Dist::Normal { mean, sd } => {
                if sd == 0.0 {
                    return mean.max(0.0);
                }
                // E[X | X >= 0] = mean + sd * phi(a) / (1 - Phi(a)), a = -mean / sd.
                let a = -mean / sd;
                let phi = (-0.5 * a * a).exp() / (2.0 * std::f64::consts::PI).sqrt();
                let tail = 0.5 * libm::erfc(a / std::f64::consts::SQRT_2);
                mean + sd * phi / tail
            }
            &Dist::Gamma { shape, scale } => shape * scale,
            &Dist::Weibull { shape, scale } => scale * libm::tgamma(1.0 + 1.0 / shape),
            Dist::Empirical { values, weights } => {
                if weights.is_empty() {
                    values.iter().sum::<f64>() / values.len().max(1) as f64
                } else {
                    let total: f64 = weights.iter().sum();
                    values.iter().zip(weights).map(|(v, w)| v * w).sum::<f64>() / total
                }
            }
        }
    }

    /// What is wrong with the parameters, if anything: every sample must be a finite time.
    pub fn check(&self) -> Result<(), String> {
        let time = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v} is not a time >= 0 s"))
            }
        };
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be a number > 0"))
            }
        };
        match self {
            &Dist::Fixed { value } => time("value", value),
            &Dist::Exponential { mean } => positive("mean", mean),
            &Dist::Uniform { min, max } => {
                time("min", min)?;
                time("max", max)?;
                if min > max {
                    return Err(format!("min = {min} is larger than max = {max}"));
                }
                Ok(())
            }
            &Dist::Triangular { min, mode, max } => {
                time("min", min)?;
                time("mode", mode)?;
                time("max", max)?;
                if !(min <= mode && mode <= max) {
                    return Err(format!(
                        "needs min <= mode <= max, not {min}, {mode}, {max}"
                    ));
                }
                Ok(())
            }
            &Dist::Normal { mean, sd } => {
                // A mean below 0 would reject most draws of the truncated normal.
                time("mean", mean)?;
                time("sd", sd)
            }
            &Dist::Lognormal { mean, sd } => {
                positive("mean", mean)?;
                time("sd", sd)
            }
            &Dist::Gamma { shape, scale } | &Dist::Weibull { shape, scale } => {
                positive("shape", shape)?;
                positive("scale", scale)
            }
            &Dist::Erlang { k, mean } => {
                if k == 0 {
                    return Err("k must be at least 1".into());
                }
                positive("mean", mean)
            }
            Dist::Empirical { values, weights } => {
                if values.is_empty() {
                    return Err("values is empty".into());
                }
                for &v in values {
                    time("a value", v)?;
                }
                if weights.is_empty() {
                    return Ok(());
                }
                if weights.len() != values.len() {
                    return Err(format!(
                        "{} weights for {} values",
                        weights.len(),
                        values.len()
                    ));
                }
                if let Some(w) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
                    return Err(format!("weight {w} must be a number >= 0"));
                }
                if weights.iter().sum::<f64>() <= 0.0 {
                    return Err("the weights add up to 0".into());
                }
                Ok(())
            }
        }
    }
}

/// What a breakdown's time between failures counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FailureClock {
    /// Time at work: a machine processing, a vehicle on a job (driving, loading, waiting).
    #[default]
    Operating,
    /// Every second of the run, at work or not.
    Calendar,
}

/// How a machine or vehicle fails and is repaired: `[station.breakdown]` or
/// `[vehicle.breakdown]` in a layout.
///
/// A machine that fails stops at once: its jobs in progress pause for the repair and then
/// finish the time they had left; it takes no new job while down, though vehicles still
/// unload into its input buffer. A vehicle that fails on a job finishes that job first and
/// then drops out of the pool where it is until repaired; an idle one drops out at once.
/// After each repair the time to the next failure is drawn afresh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Breakdown {
    /// Time between failures (s).
    pub mtbf: Dist,
    /// Time to repair (s).
    pub mttr: Dist,
    #[serde(default)]
    pub clock: FailureClock,
}

impl Breakdown {
    /// What is wrong, as (field, what): failures must be apart by more than 0 s on average.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        self.mtbf.check().map_err(|e| ("breakdown.mtbf", e))?;
        if self.mtbf.mean() <= 0.0 {
            return Err((
                "breakdown.mtbf",
                "must be longer than 0 s on average".into(),
            ));
        }
        self.mttr.check().map_err(|e| ("breakdown.mttr", e))
    }
}

/// A seeded random stream (PCG64 from `rand_pcg`): one per station and purpose. Its whole
/// state and stream selector come from (seed, stream) through a SplitMix64 seed sequence, so
/// two streams are two generators, not one sequence read at two offsets.
#[derive(Debug, Clone)]
pub struct Rng(rand_pcg::Pcg64);

/// One step of SplitMix64: a good mix of the bits of `x`.
fn splitmix(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    pub fn new(seed: u64, stream: u64) -> Rng {
        let mut x = seed;
        let mut y = splitmix(&mut x) ^ stream;
        let mut next = || splitmix(&mut y) as u128;
        let state = (next() << 64) | next();
        let selector = (next() << 64) | next();
        Rng(rand_pcg::Pcg64::new(state, selector))
    }

    /// The stream of a named station: a stable hash (FNV-1a) of its name, so adding,
    /// removing or reordering stations does not change the others' samples.
    pub fn for_station(seed: u64, name: &str) -> Rng {
        Rng::named(seed, &[name])
    }

    /// The stream named by `parts` (a station's or vehicle's name and a purpose, say), by a
    /// stable hash of the parts, each closed by a byte no UTF-8 text contains.
    pub fn named(seed: u64, parts: &[&str]) -> Rng {
        let fnv = |h: u64, b: u8| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3);
        let mut h = 0xCBF2_9CE4_8422_2325u64;
        for (i, p) in parts.iter().enumerate() {
            if i > 0 {
                h = fnv(h, 0xFF);
            }
            h = p.bytes().fold(h, fnv);
        }
        Rng::new(seed, h)
    }

    pub fn next_u64(&mut self) -> u64 {
        rand::Rng::next_u64(&mut self.0)
    }

    /// Uniform on [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        rand::RngExt::random::<f64>(&mut self.0)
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
    /// Machines: how it fails and is repaired; never when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakdown: Option<Breakdown>,
}

impl Station {
    /// What is wrong with this station's times and counts, as (field, what), before anything
    /// runs: every interval must let time advance, every time must be a finite, non-negative
    /// number of seconds.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if self.kind == StationKind::Source && self.interval.is_none() && self.times.is_empty() {
            return Err(("interval", "a source needs an interval or times".into()));
        }
        if self.kind == StationKind::Machine && self.process.is_none() {
            return Err(("process", "a machine needs a process time".into()));
        }
        if let Some(d) = &self.interval {
            d.check().map_err(|e| ("interval", e))?;
            // A source whose interval can only be 0 never lets the clock move.
            if d.mean() <= 0.0 {
                return Err(("interval", "must be longer than 0 s on average".into()));
            }
        }
        if let Some(d) = &self.process {
            d.check().map_err(|e| ("process", e))?;
        }
        if let Some(t) = self.times.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
            return Err(("times", format!("{t} is not a time >= 0 s")));
        }
        if self.capacity == 0 {
            return Err(("capacity", "must be at least 1".into()));
        }
        if let Some(b) = &self.breakdown {
            if self.kind != StationKind::Machine {
                return Err(("breakdown", "only machines and vehicles break down".into()));
            }
            b.check()?;
        }
        if !self.position.iter().all(|v| v.is_finite()) {
            return Err(("position", "must be finite".into()));
        }
        if let Some(p) = self.pickup
            && !p.iter().all(|v| v.is_finite())
        {
            return Err(("pickup", "must be finite".into()));
        }
        Ok(())
    }

    pub fn pickup_point(&self) -> DVec3 {
        DVec3::from(self.pickup.unwrap_or(self.position))
    }
}

pub(super) fn one() -> u32 {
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
    pub breakdown: Option<Breakdown>,
    /// Footprint and height: with one it takes part in traffic.
    pub body: Option<Body>,
}

/// The polyline a vehicle drives and the time from the start at each point.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    pub points: Vec<DVec3>,
    pub times: Vec<f64>,
}

/// Travel time of a vehicle between two points, or why it cannot go.
pub trait Travel {
    fn time(&mut self, vehicle: usize, from: DVec3, to: DVec3) -> Result<f64, TravelError>;
    /// The way the vehicle drives; a straight line at constant speed when `None`.
    fn route(&mut self, _vehicle: usize, _from: DVec3, _to: DVec3) -> Option<Arc<Route>> {
        None
    }
    /// A way that keeps clear of the discs `avoid` (centre, radius in metres: vehicles
    /// standing in the way) and takes at most about `max_time` seconds. `None` when there
    /// is none, or the model cannot tell.
    fn detour(
        &mut self,
        _vehicle: usize,
        _from: DVec3,
        _to: DVec3,
        _avoid: &[(DVec3, f64)],
        _max_time: f64,
    ) -> Option<Route> {
        None
    }
}

/// Why a layout's stations, connections and vehicles cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("two stations have the same name")]
    DuplicateStation,
    #[error("[[station]] \"{station}\" {field}: {what}")]
    InvalidStation {
        station: String,
        field: &'static str,
        what: String,
    },
    #[error("[[vehicle]] \"{vehicle}\" {field}: {what}")]
    InvalidVehicle {
        vehicle: String,
        field: &'static str,
        what: String,
    },
    #[error("connection from unknown station '{0}'")]
    UnknownFrom(String),
    #[error("connection to unknown station '{0}'")]
    UnknownTo(String),
    #[error(
        "connection {from} -> {to}: must leave a source or machine and enter a machine or sink"
    )]
    WrongDirection { from: String, to: String },
    #[error("connection {from} -> {to}: unknown vehicle '{vehicle}'")]
    UnknownVehicle {
        from: String,
        to: String,
        vehicle: String,
    },
    #[error("connection {from} -> {to} has no vehicles")]
    NoVehicles { from: String, to: String },
}

/// Why a vehicle cannot drive between two points.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TravelError {
    #[error(transparent)]
    Path(#[from] crate::path::PathError),
    #[error("'{vehicle}' has no driving surface at its home {:.2},{:.2},{:.2}: {cause}{}", .home.x, .home.y, .home.z, crate::surface::nearest_note(*.home, *.nearest))]
    NotPlaced {
        vehicle: String,
        home: glam::DVec3,
        cause: crate::surface::SeedError,
        nearest: Option<glam::DVec3>,
    },
    #[error("'{vehicle}' has no driving surface")]
    NoSurface { vehicle: String },
    #[error("no path")]
    NoPath,
}

/// The model to simulate, checked.
#[derive(Debug, Clone)]
pub struct Model {
    pub stations: Vec<Station>,
    pub connections: Vec<Connection>,
    pub vehicles: Vec<SimVehicle>,
    /// Per connection, indices of the vehicles that may serve it.
    pub(super) serve: Vec<Vec<usize>>,
    pub(super) conn_from: Vec<usize>,
    pub(super) conn_to: Vec<usize>,
    /// Vehicles with a body see each other (see [`Traffic`]); on unless switched off.
    pub traffic: bool,
    /// With traffic, a drive blocked by a standing vehicle may go another way round it
    /// (see `give_way`); off, it only waits. On unless switched off.
    pub drive_round: bool,
    /// Keep every vehicle's motion for [`Simulation::trajectories`].
    pub record_trajectories: bool,
}

impl Model {
    pub fn new(
        stations: Vec<Station>,
        connections: Vec<Connection>,
        vehicles: Vec<SimVehicle>,
    ) -> Result<Model, ModelError> {
        let sidx: HashMap<&str, usize> = stations
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.as_str(), i))
            .collect();
        if sidx.len() != stations.len() {
            return Err(ModelError::DuplicateStation);
        }
        for s in &stations {
            s.check()
                .map_err(|(field, what)| ModelError::InvalidStation {
                    station: s.name.clone(),
                    field,
                    what,
                })?;
        }
        for v in &vehicles {
            for (field, t) in [("load_time", v.load_time), ("unload_time", v.unload_time)] {
                if !(t.is_finite() && t >= 0.0) {
                    return Err(ModelError::InvalidVehicle {
                        vehicle: v.name.clone(),
                        field,
                        what: format!("{t} is not a time >= 0 s"),
                    });
                }
            }
            if let Some(Err((field, what))) = v.breakdown.as_ref().map(Breakdown::check) {
                return Err(ModelError::InvalidVehicle {
                    vehicle: v.name.clone(),
                    field,
                    what,
                });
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
                .ok_or_else(|| ModelError::UnknownFrom(c.from.clone()))?;
            let t = *sidx
                .get(c.to.as_str())
                .ok_or_else(|| ModelError::UnknownTo(c.to.clone()))?;
            if stations[f].kind == StationKind::Sink || stations[t].kind == StationKind::Source {
                return Err(ModelError::WrongDirection {
                    from: c.from.clone(),
                    to: c.to.clone(),
                });
            }
            let vs = c
                .vehicles
                .iter()
                .map(|n| {
                    vidx.get(n.as_str())
                        .copied()
                        .ok_or_else(|| ModelError::UnknownVehicle {
                            from: c.from.clone(),
                            to: c.to.clone(),
                            vehicle: n.clone(),
                        })
                })
                .collect::<Result<Vec<_>, _>>()?;
            if vs.is_empty() {
                return Err(ModelError::NoVehicles {
                    from: c.from.clone(),
                    to: c.to.clone(),
                });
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
            traffic: true,
            drive_round: true,
            record_trajectories: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_independent_generators_not_offsets_of_one_sequence() {
        // The old streams `seed ^ stream * G` were one SplitMix sequence at other offsets: one
        // station's k-th draw was another's (k + 2)-th, and seeds 0 and 2^63 tied them.
        let draws = |seed: u64, stream: u64| {
            let mut r = Rng::new(seed, stream);
            (0..64).map(|_| r.next_u64()).collect::<Vec<u64>>()
        };
        for seed in [0u64, 1, 2, 1 << 63] {
            let streams: Vec<Vec<u64>> = (1..5).map(|s| draws(seed, s)).collect();
            for (i, a) in streams.iter().enumerate() {
                for (j, b) in streams.iter().enumerate().filter(|(j, _)| *j != i) {
                    for shift in 0..16 {
                        let same = a.iter().zip(&b[shift..]).filter(|(x, y)| x == y).count();
                        assert_eq!(
                            same, 0,
                            "seed {seed}: streams {i} and {j} at offset {shift}"
                        );
                    }
                }
            }
        }
        assert_ne!(draws(0, 1), draws(1 << 63, 1));
        // A station's stream follows its name, not its place in the layout.
        let mut a = Rng::for_station(5, "packaging");
        let mut b = Rng::for_station(5, "packaging");
        assert_eq!(a.next_u64(), b.next_u64());
        assert_ne!(
            Rng::for_station(5, "packaging").next_u64(),
            Rng::for_station(5, "welding").next_u64()
        );
    }

    #[test]
    fn a_random_stream_is_reproducible_and_uniform_on_the_unit_interval() {
        let draw = |seed, stream| {
            let mut r = Rng::new(seed, stream);
            (0..10_000).map(|_| r.next_f64()).collect::<Vec<f64>>()
        };
        let a = draw(7, 1);
        assert_eq!(a, draw(7, 1));
        assert_ne!(a, draw(7, 2));
        assert!(a.iter().all(|x| (0.0..1.0).contains(x)));
        // Mean 1/2 and variance 1/12, within about four standard errors.
        let n = a.len() as f64;
        let mean = a.iter().sum::<f64>() / n;
        let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        assert!((mean - 0.5).abs() < 4.0 * (1.0 / 12.0 / n).sqrt(), "{mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.004, "{var}");
    }

    /// Sample mean and variance of every distribution against its formulas (mean within five
    /// standard errors, variance within 6%), every sample a time >= 0, and the same seed
    /// giving the same samples.
    #[test]
    fn distributions_sample_their_mean_and_variance_and_refuse_nonsense() {
        let g = libm::tgamma;
        let cases: Vec<(Dist, f64, f64)> = vec![
            (Dist::Fixed { value: 4.0 }, 4.0, 0.0),
            (Dist::Exponential { mean: 30.0 }, 30.0, 900.0),
            (
                Dist::Uniform {
                    min: 10.0,
                    max: 20.0,
                },
                15.0,
                100.0 / 12.0,
            ),
            (
                Dist::Triangular {
                    min: 10.0,
                    mode: 12.0,
                    max: 30.0,
                },
                52.0 / 3.0,
                (100.0 + 144.0 + 900.0 - 120.0 - 300.0 - 360.0) / 18.0,
            ),
            // Hand values of the normal truncated at 0: mean 1, sd 2 gives a mean of
            // 1 + 2 r = 2.0183 and a variance of 4 (1 - 0.5 r - r^2) = 1.9447, where
            // r = phi(0.5) / Phi(0.5) = 0.35207 / 0.69146 = 0.50916.
            (Dist::Normal { mean: 1.0, sd: 2.0 }, 2.0183, 1.9447),
            (
                Dist::Normal {
                    mean: 100.0,
                    sd: 10.0,
                },
                100.0,
                100.0,
            ),
            (
                Dist::Lognormal {
                    mean: 50.0,
                    sd: 20.0,
                },
                50.0,
                400.0,
            ),
            (
                Dist::Gamma {
                    shape: 2.5,
                    scale: 4.0,
                },
                10.0,
                40.0,
            ),
            (Dist::Erlang { k: 3, mean: 60.0 }, 60.0, 1200.0),
            (
                Dist::Weibull {
                    shape: 1.5,
                    scale: 100.0,
                },
                100.0 * g(1.0 + 1.0 / 1.5),
                1e4 * (g(1.0 + 2.0 / 1.5) - g(1.0 + 1.0 / 1.5).powi(2)),
            ),
            (
                Dist::Empirical {
                    values: vec![10.0, 20.0, 60.0],
                    weights: vec![1.0, 2.0, 1.0],
                },
                27.5,
                (0.25 * 100.0 + 0.5 * 400.0 + 0.25 * 3600.0) - 27.5 * 27.5,
            ),
            (
                Dist::Empirical {
                    values: vec![1.0, 3.0],
                    weights: Vec::new(),
                },
                2.0,
                1.0,
            ),
        ];
        let n = 40_000;
        for (d, mean, var) in cases {
            d.check().unwrap();
            assert!(
                (d.mean() - mean).abs() < 1e-3 * mean,
                "{d:?}: mean() {}",
                d.mean()
            );
            let mut r = Rng::new(3, 1);
            let xs: Vec<f64> = (0..n).map(|_| d.sample(&mut r)).collect();
            let mut again = Rng::new(3, 1);
            assert_eq!(d.sample(&mut again), xs[0]);
            assert!(xs.iter().all(|x| x.is_finite() && *x >= 0.0), "{d:?}");
            let m = xs.iter().sum::<f64>() / n as f64;
            let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
            assert!(
                (m - mean).abs() <= 5.0 * (var / n as f64).sqrt() + 1e-12,
                "{d:?}: sample mean {m}, expected {mean}"
            );
            assert!(
                (v - var).abs() <= 0.06 * var + 1e-12,
                "{d:?}: variance {v}, expected {var}"
            );
        }
        for (bad, says) in [
            (Dist::Fixed { value: -1.0 }, "value = -1"),
            (Dist::Exponential { mean: 0.0 }, "mean = 0"),
            (Dist::Uniform { min: 5.0, max: 1.0 }, "larger than max"),
            (Dist::Fixed { value: f64::NAN }, "NaN"),
            (
                Dist::Triangular {
                    min: 1.0,
                    mode: 5.0,
                    max: 4.0,
                },
                "min <= mode <= max",
            ),
            (
                Dist::Normal {
                    mean: -1.0,
                    sd: 1.0,
                },
                "mean = -1",
            ),
            (Dist::Lognormal { mean: 0.0, sd: 1.0 }, "mean = 0"),
            (
                Dist::Gamma {
                    shape: 0.0,
                    scale: 1.0,
                },
                "shape = 0",
            ),
            (Dist::Erlang { k: 0, mean: 1.0 }, "k must be"),
            (
                Dist::Weibull {
                    shape: 1.0,
                    scale: f64::INFINITY,
                },
                "scale = inf",
            ),
            (
                Dist::Empirical {
                    values: vec![],
                    weights: vec![],
                },
                "empty",
            ),
            (
                Dist::Empirical {
                    values: vec![1.0],
                    weights: vec![1.0, 2.0],
                },
                "2 weights for 1",
            ),
            (
                Dist::Empirical {
                    values: vec![1.0, 2.0],
                    weights: vec![0.0, 0.0],
                },
                "add up to 0",
            ),
            (
                Dist::Empirical {
                    values: vec![1.0, -2.0],
                    weights: vec![],
                },
                "-2",
            ),
        ] {
            let e = bad.check().expect_err("refused");
            assert!(e.contains(says), "{bad:?}: {e}");
        }
    }
}
