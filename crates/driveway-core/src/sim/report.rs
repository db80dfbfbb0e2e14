//! What a run reports: statistics per vehicle, connection and station, failures, the log.

use super::*;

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
    /// Broken down (see [`Breakdown`]): neither idle nor busy.
    pub down_s: f64,
    pub breakdowns: u64,
    pub utilisation: f64,
    pub jobs: u64,
    /// Stopped for other vehicles (part of its driving times).
    pub traffic_wait_s: f64,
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
    pub down_s: f64,
    pub breakdowns: u64,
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
    /// Whether vehicles saw each other, and how many drives had to wait for another.
    pub traffic: bool,
    pub traffic_conflicts: u64,
    /// Drives that went another way round vehicles standing in theirs.
    pub traffic_detours: u64,
    #[serde(skip)]
    pub log: Vec<LogEntry>,
}

impl Simulation {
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
        // A vehicle's down time is its phase time; a machine's is counted here.
        for w in s.st.iter_mut().filter_map(|x| x.wear.as_mut()) {
            if let Some(t0) = w.down_since.take() {
                w.down_s += until - t0;
            }
        }
        s.finish_report(until, s.tokens as u64)
    }

    pub(super) fn finish_report(&self, until: f64, tokens: u64) -> Report {
        let m = Arc::clone(&self.m);
        let vehicles = self
            .m
            .vehicles
            .iter()
            .zip(&self.veh)
            .enumerate()
            .map(|(i, (v, s))| {
                let busy = s.time[1] + s.time[2] + s.time[3] + s.time[4] + s.time[5];
                VehicleStats {
                    name: v.name.clone(),
                    idle_s: s.time[0],
                    empty_s: s.time[1],
                    loading_unloading_s: s.time[2] + s.time[4],
                    loaded_s: s.time[3],
                    waiting_s: s.time[5],
                    down_s: s.time[6],
                    breakdowns: s.wear.as_ref().map_or(0, |w| w.breakdowns),
                    utilisation: if until > 0.0 { busy / until } else { 0.0 },
                    jobs: s.jobs,
                    traffic_wait_s: self.traffic_wait(i),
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
                down_s: s.wear.as_ref().map_or(0.0, |w| w.down_s),
                breakdowns: s.wear.as_ref().map_or(0, |w| w.breakdowns),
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
            traffic: self.traffic.is_some(),
            traffic_conflicts: self.traffic.as_ref().map_or(0, |t| t.conflicts),
            traffic_detours: self.traffic.as_ref().map_or(0, |t| t.detours),
            log: self.log.clone(),
        }
    }
}
