//! What is simulated: time distributions, random streams, stations, connections, vehicles,
//! the travel-time interface, and the checked model.

use super::*;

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
        use rand_distr::Distribution;
        match *self {
            Dist::Fixed { value } => value,
            Dist::Exponential { mean } => {
                rand_distr::Exp::new(1.0 / mean).map_or(mean, |d| d.sample(&mut rng.0))
            }
            Dist::Uniform { min, max } => {
                rand_distr::Uniform::new_inclusive(min, max).map_or(min, |d| d.sample(&mut rng.0))
            }
        }
    }

    pub fn mean(&self) -> f64 {
        match *self {
            Dist::Fixed { value } => value,
            Dist::Exponential { mean } => mean,
            Dist::Uniform { min, max } => 0.5 * (min + max),
        }
    }

    pub(super) fn valid(&self) -> bool {
        match *self {
            Dist::Fixed { value } => value.is_finite() && value >= 0.0,
            Dist::Exponential { mean } => mean.is_finite() && mean > 0.0,
            Dist::Uniform { min, max } => {
                min.is_finite() && max.is_finite() && 0.0 <= min && min <= max
            }
        }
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
        let h = name.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3)
        });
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
        if let Some(d) = self.interval {
            if !d.valid() {
                return Err((
                    "interval",
                    format!("{d:?} is not a valid time distribution"),
                ));
            }
            // A source whose interval can only be 0 never lets the clock move.
            if d.mean() <= 0.0 {
                return Err(("interval", "must be longer than 0 s on average".into()));
            }
        }
        if let Some(d) = self.process
            && !d.valid()
        {
            return Err(("process", format!("{d:?} is not a valid time distribution")));
        }
        if let Some(t) = self.times.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
            return Err(("times", format!("{t} is not a time >= 0 s")));
        }
        if self.capacity == 0 {
            return Err(("capacity", "must be at least 1".into()));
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
}

/// Travel time of a vehicle between two points, or why it cannot go.
pub trait Travel {
    fn time(&mut self, vehicle: usize, from: DVec3, to: DVec3) -> Result<f64, TravelError>;
    /// The polyline the vehicle drives (for animation); a straight line when `None`.
    fn path(&mut self, _vehicle: usize, _from: DVec3, _to: DVec3) -> Option<Arc<Vec<DVec3>>> {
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

    #[test]
    fn distributions_sample_their_mean_and_refuse_nonsense() {
        let mut r = Rng::new(3, 1);
        let n = 20_000;
        let mean = |d: Dist, r: &mut Rng| (0..n).map(|_| d.sample(r)).sum::<f64>() / n as f64;
        assert_eq!(Dist::Fixed { value: 4.0 }.sample(&mut r), 4.0);
        let e = mean(Dist::Exponential { mean: 30.0 }, &mut r);
        assert!((e - 30.0).abs() < 4.0 * 30.0 / (n as f64).sqrt(), "{e}");
        let u = mean(
            Dist::Uniform {
                min: 10.0,
                max: 20.0,
            },
            &mut r,
        );
        assert!((u - 15.0).abs() < 0.2, "{u}");
        for bad in [
            Dist::Fixed { value: -1.0 },
            Dist::Exponential { mean: 0.0 },
            Dist::Uniform { min: 5.0, max: 1.0 },
            Dist::Fixed { value: f64::NAN },
        ] {
            assert!(!bad.valid(), "{bad:?}");
        }
    }
}
