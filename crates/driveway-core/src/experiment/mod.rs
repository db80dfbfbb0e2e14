//! Experiments: scenarios (a full factorial of factors, or a listed set) run for a number of
//! independent replications each, with every KPI's mean, standard deviation and 95 %
//! confidence half-width per scenario.
//!
//! - **Seeds** come from (base seed, scenario, replication) alone, so a result never depends
//!   on the order of the runs, the number of threads or the sharding.
//! - **Plans** are made once per distinct geometry (objects, zones, vehicles) and shared by
//!   every run on it, with one cache of the paths found.
//! - **Statistics** start after the warm-up: each KPI is taken over `[warmup, until]` from
//!   the report at the warm-up and the one at the end.
//! - **Shards**: run `K` of `N` takes runs `K-1, K-1+N, ...`; [`merge`] puts shards together
//!   into exactly what the unsharded run gives.

pub mod spec;
pub mod stats;

pub use spec::*;
pub use stats::*;

use crate::error::{InputError, Result};
use crate::pipeline::{PlanOutput, replan};
use crate::scene::{Layout, MeshCache};
use crate::sim::{Model, Report, Simulation};
use crate::transport::{PathCache, PathTravel, sim_vehicles};
use crate::voxel::Resolution;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::Arc;

/// What one run measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub scenario: usize,
    pub replication: u32,
    pub seed: u64,
    pub kpis: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FactorHeader {
    pub set: String,
    pub values: Vec<serde_json::Value>,
}

/// The experiment as it ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub file: String,
    pub fingerprint: String,
    pub until_s: f64,
    pub warmup_s: f64,
    pub replications: u32,
    pub seed: u64,
    pub factors: Vec<FactorHeader>,
    pub scenarios: usize,
    pub runs: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioOutcome {
    pub factors: BTreeMap<String, serde_json::Value>,
    pub runs: usize,
    pub kpis: BTreeMap<String, Summary>,
}

/// An experiment's result: per scenario, every KPI's statistics over its runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub experiment: Header,
    pub scenarios: Vec<ScenarioOutcome>,
}

impl Outcome {
    /// Scenario `i`'s factors in the file's order (listed scenarios' own keys after).
    pub fn factors_of(&self, i: usize) -> Vec<(&String, &serde_json::Value)> {
        let f = &self.scenarios[i].factors;
        let mut out: Vec<_> = self
            .experiment
            .factors
            .iter()
            .filter_map(|h| f.get_key_value(&h.set))
            .collect();
        for kv in f {
            if !out.iter().any(|(k, _)| *k == kv.0) {
                out.push(kv);
            }
        }
        out
    }
}

pub const SHARD_FORMAT: &str = "driveway-experiment-shard/1";

/// The raw results of one shard, as written to `--out`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    pub format: String,
    pub shard: u32,
    pub shards: u32,
    pub experiment: Header,
    pub scenario_factors: Vec<BTreeMap<String, serde_json::Value>>,
    pub runs: Vec<RunResult>,
}

/// The seed of run `replication` of `scenario`.
pub fn run_seed(base: u64, scenario: usize, replication: u32) -> u64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    mix(mix(mix(base) ^ scenario as u64) ^ replication as u64)
}

/// Runs `(scenario, replication)` of shard `k` of `n` (1-based), all runs without one.
pub fn run_list(exp: &Experiment, shard: Option<(u32, u32)>) -> Vec<(usize, u32)> {
    let reps = exp.replications as usize;
    (0..exp.runs())
        .filter(|i| shard.is_none_or(|(k, n)| i % n as usize == (k - 1) as usize))
        .map(|i| (i / reps, (i % reps) as u32))
        .collect()
}

/// A scenario ready to run: its model and the plan its vehicles drive.
struct Ready {
    model: Arc<Model>,
    plan: Arc<PlanOutput>,
    cache: PathCache,
    /// Per simulation vehicle, the plan's vehicle whose surface it drives.
    names: Vec<String>,
    policy: PolicyKind,
}

/// Every scenario planned, geometry by geometry.
pub struct Prepared {
    scenarios: Vec<Ready>,
    /// Distinct geometries planned.
    pub plans: usize,
}

/// What planning depends on: the objects, zones and vehicles' bodies and homes.
fn geometry_key(l: &Layout) -> String {
    let vehicles: Vec<_> = l
        .vehicles
        .iter()
        .map(|v| {
            let mut v = v.clone();
            (v.load_time, v.unload_time, v.breakdown) = (None, None, None);
            v
        })
        .collect();
    serde_json::to_string(&(l.base_dir(), &l.objects, &l.zones, vehicles)).expect("plain data")
}

/// Plans every scenario's geometry (once per distinct one) and builds its model; copies of
/// vehicles are placed beside the original's home, on its surface, clear of other homes.
pub fn prepare(exp: &Experiment) -> Result<Prepared> {
    let mut meshes = MeshCache::new();
    let mut plans: HashMap<String, (Arc<PlanOutput>, PathCache)> = HashMap::new();
    let mut scenarios = Vec::with_capacity(exp.scenarios.len());
    for (i, s) in exp.scenarios.iter().enumerate() {
        let v = &s.variant;
        let named = || describe(&s.factors, i);
        let geometry = v.geometry();
        let key = geometry_key(&geometry);
        if !plans.contains_key(&key) {
            geometry.load_meshes(&mut meshes)?;
            let plan = replan(&geometry, &meshes, Resolution::Cell(exp.cell), 0, None);
            if let Some(e) = &plan.error {
                return Err(InputError::file(
                    &exp.file,
                    None,
                    format!("{}: {e}", named()),
                ));
            }
            plans.insert(key.clone(), (Arc::new(plan), PathCache::default()));
        }
        let (plan, cache) = plans[&key].clone();
        let mut layout = v.layout.clone();
        place_copies(&mut layout, &v.copies, &plan)
            .map_err(|m| InputError::file(&exp.file, None, format!("{}: {m}", named())))?;
        let vehicles = sim_vehicles(&layout)?;
        let mut model = Model::new(
            layout.stations.clone(),
            layout.connections.clone(),
            vehicles,
        )
        .map_err(|e| InputError::file(&exp.file, None, format!("{}: {e}", named())))?;
        model.traffic = v.settings.traffic.or(layout.traffic).unwrap_or(true);
        model.drive_round = v.settings.drive_round;
        let names = layout
            .vehicles
            .iter()
            .map(|x| {
                v.copies
                    .iter()
                    .find(|(c, _)| *c == x.name)
                    .map_or(x.name.clone(), |(_, o)| o.clone())
            })
            .collect();
        scenarios.push(Ready {
            model: Arc::new(model),
            plan,
            cache,
            names,
            policy: v.settings.policy,
        });
    }
    Ok(Prepared {
        scenarios,
        plans: plans.len(),
    })
}

fn describe(factors: &[(String, toml::Value)], i: usize) -> String {
    if factors.is_empty() {
        return format!("scenario {}", i + 1);
    }
    let f: Vec<String> = factors.iter().map(|(k, v)| format!("{k} = {v}")).collect();
    format!("scenario {} ({})", i + 1, f.join(", "))
}

/// Homes for the copies: spots a vehicle length apart round the original's home that its
/// surface reaches and no other home is near.
fn place_copies(
    layout: &mut Layout,
    copies: &[(String, String)],
    plan: &PlanOutput,
) -> std::result::Result<(), String> {
    for (copy, original) in copies {
        let o = layout
            .vehicles
            .iter()
            .find(|v| v.name == *original)
            .expect("a copy's original");
        let c = o.vehicle_class();
        let home = glam::DVec3::from(o.home.expect("checked: a home"));
        let step = c.length.max(c.width) as f64 + 0.6;
        let (p, vox, g) = plan
            .vehicle(original)
            .ok_or_else(|| format!("vehicle '{original}' has no driving surface"))?;
        let taken: Vec<glam::DVec3> = layout
            .vehicles
            .iter()
            .filter(|v| !copies.iter().any(|(k, _)| k == &v.name) || v.home != o.home)
            .filter_map(|v| v.home.map(glam::DVec3::from))
            .collect();
        let clear = |q: glam::DVec3| {
            taken.iter().all(|t| {
                (t.y - q.y).abs() > 1.5 || glam::DVec2::new(t.x - q.x, t.z - q.z).length() >= step
            })
        };
        const DIRS: [(f64, f64); 8] = [
            (1.0, 0.0),
            (0.0, 1.0),
            (-1.0, 0.0),
            (0.0, -1.0),
            (1.0, 1.0),
            (-1.0, 1.0),
            (1.0, -1.0),
            (-1.0, -1.0),
        ];
        let spot =
            (1..=12)
                .flat_map(|ring| DIRS.map(|d| (ring, d)))
                .find_map(|(ring, (dx, dz))| {
                    let q = home + glam::DVec3::new(dx, 0.0, dz) * step * ring as f64;
                    if !clear(q) {
                        return None;
                    }
                    let r = g.find_path(vox, &p.surface, home, q);
                    let end = *r.points.last()?;
                    let near = glam::DVec2::new(end.x - q.x, end.z - q.z).length() < 0.25;
                    (r.found && near && (end.y - q.y).abs() < 0.5 && clear(end)).then_some(end)
                });
        let at = spot.ok_or_else(|| {
            format!(
                "no free spot for '{copy}' near the home of '{original}' on its driving surface"
            )
        })?;
        let v = layout
            .vehicles
            .iter_mut()
            .find(|v| v.name == *copy)
            .expect("a copy");
        v.home = Some(at.to_array());
    }
    Ok(())
}

/// Runs `list` on `jobs` threads; `done` is called after each run.
pub fn run(
    exp: &Experiment,
    prepared: &Prepared,
    list: &[(usize, u32)],
    jobs: usize,
    done: &(dyn Fn() + Sync),
) -> Vec<RunResult> {
    let one = |&(s, rep): &(usize, u32)| {
        let r = run_one(exp, &prepared.scenarios[s], s, rep);
        done();
        r
    };
    match rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
    {
        Ok(pool) => pool.install(|| list.par_iter().map(one).collect()),
        Err(_) => list.iter().map(one).collect(),
    }
}

fn run_one(exp: &Experiment, ready: &Ready, s: usize, rep: u32) -> RunResult {
    let seed = run_seed(exp.seed, s, rep);
    let mut travel = PathTravel::sharing(
        Arc::clone(&ready.plan),
        ready.names.iter().map(String::as_str),
        ready.cache.clone(),
    );
    let mut policy = ready.policy.make();
    let mut sim = Simulation::new(Arc::clone(&ready.model), seed, false);
    let start = (exp.warmup > 0.0).then(|| {
        sim.advance(&mut travel, policy.as_mut(), exp.warmup);
        sim.report()
    });
    sim.advance(&mut travel, policy.as_mut(), exp.until);
    let end = sim.report();
    RunResult {
        scenario: s,
        replication: rep,
        seed,
        kpis: kpis(start.as_ref(), &end, exp.warmup, exp.until),
    }
}

/// The KPIs of one run over `[warmup, until]`, from the reports at the warm-up (`None`
/// without one) and at the end. A mean over jobs is absent when no job finished.
pub fn kpis(
    start: Option<&Report>,
    end: &Report,
    warmup: f64,
    until: f64,
) -> BTreeMap<String, f64> {
    let span = until - warmup;
    let mut k = BTreeMap::new();
    for (i, c) in end.connections.iter().enumerate() {
        let c0 = start.map(|s| &s.connections[i]);
        let key = format!("connection.{}->{}", c.from, c.to);
        let n0 = c0.map_or(0, |c| c.jobs);
        let jobs = c.jobs - n0;
        k.insert(
            format!("{key}.throughput_per_h"),
            jobs as f64 * 3600.0 / span,
        );
        k.insert(
            format!("{key}.failed"),
            (c.failed - c0.map_or(0, |c| c.failed)) as f64,
        );
        if jobs > 0 {
            // Means over the jobs finished in the window, from the running sums.
            let window = |m1: f64, m0: f64| (m1 * c.jobs as f64 - m0 * n0 as f64) / jobs as f64;
            k.insert(
                format!("{key}.waiting_mean_s"),
                window(c.waiting_mean_s, c0.map_or(0.0, |c| c.waiting_mean_s)),
            );
            k.insert(
                format!("{key}.transport_mean_s"),
                window(c.transport_mean_s, c0.map_or(0.0, |c| c.transport_mean_s)),
            );
        }
    }
    // A time average over the window from the averages since 0.
    let average = |a1: f64, a0: f64| (a1 * until - a0 * warmup) / span;
    let mut traffic_wait = 0.0;
    for (i, v) in end.vehicles.iter().enumerate() {
        let v0 = start.map(|s| &s.vehicles[i]);
        let key = format!("vehicle.{}", v.name);
        k.insert(
            format!("{key}.utilisation"),
            average(v.utilisation, v0.map_or(0.0, |v| v.utilisation)),
        );
        k.insert(
            format!("{key}.jobs_per_h"),
            (v.jobs - v0.map_or(0, |v| v.jobs)) as f64 * 3600.0 / span,
        );
        if end.traffic {
            let w = v.traffic_wait_s - v0.map_or(0.0, |v| v.traffic_wait_s);
            k.insert(format!("{key}.traffic_wait_s"), w);
            traffic_wait += w;
        }
    }
    for (i, s) in end.stations.iter().enumerate() {
        let s0 = start.map(|r| &r.stations[i]);
        let key = format!("station.{}", s.name);
        k.insert(
            format!("{key}.queue_mean"),
            average(s.queue_mean, s0.map_or(0.0, |s| s.queue_mean)),
        );
        k.insert(
            format!("{key}.blocked_s"),
            s.blocked_s - s0.map_or(0.0, |s| s.blocked_s),
        );
    }
    let delivered = end.tokens_delivered - start.map_or(0, |s| s.tokens_delivered);
    k.insert(
        "system.delivered_per_h".into(),
        delivered as f64 * 3600.0 / span,
    );
    k.insert(
        "system.failed".into(),
        (end.tokens_failed - start.map_or(0, |s| s.tokens_failed)) as f64,
    );
    if end.traffic {
        k.insert("traffic.wait_s".into(), traffic_wait);
        k.insert(
            "traffic.detours".into(),
            (end.traffic_detours - start.map_or(0, |s| s.traffic_detours)) as f64,
        );
    }
    k
}

fn json_value(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

pub fn header(exp: &Experiment) -> Header {
    Header {
        file: exp.file.display().to_string(),
        fingerprint: exp.fingerprint.clone(),
        until_s: exp.until,
        warmup_s: exp.warmup,
        replications: exp.replications,
        seed: exp.seed,
        factors: exp
            .factors
            .iter()
            .map(|f| FactorHeader {
                set: f.set.clone(),
                values: f.values.iter().map(json_value).collect(),
            })
            .collect(),
        scenarios: exp.scenarios.len(),
        runs: exp.runs(),
    }
}

pub fn scenario_factors(exp: &Experiment) -> Vec<BTreeMap<String, serde_json::Value>> {
    exp.scenarios
        .iter()
        .map(|s| {
            s.factors
                .iter()
                .map(|(k, v)| (k.clone(), json_value(v)))
                .collect()
        })
        .collect()
}

/// The statistics of `runs` per scenario, each KPI over the runs in replication order.
pub fn outcome(
    header: Header,
    factors: Vec<BTreeMap<String, serde_json::Value>>,
    mut runs: Vec<RunResult>,
) -> Outcome {
    runs.sort_by_key(|r| (r.scenario, r.replication));
    let scenarios = factors
        .into_iter()
        .enumerate()
        .map(|(i, factors)| {
            let mine: Vec<&RunResult> = runs.iter().filter(|r| r.scenario == i).collect();
            let names: BTreeSet<&String> = mine.iter().flat_map(|r| r.kpis.keys()).collect();
            let kpis = names
                .into_iter()
                .map(|name| {
                    let xs: Vec<f64> = mine
                        .iter()
                        .filter_map(|r| r.kpis.get(name))
                        .copied()
                        .collect();
                    (name.clone(), summary(&xs))
                })
                .collect();
            ScenarioOutcome {
                factors,
                runs: mine.len(),
                kpis,
            }
        })
        .collect();
    Outcome {
        experiment: header,
        scenarios,
    }
}

/// Shards read back, with the files they came from, put together: they must be every shard
/// of one experiment, each once.
pub fn merge(shards: Vec<(PathBuf, Shard)>) -> Result<Outcome> {
    let Some((first_path, first)) = shards.first() else {
        return Err(InputError::arg("DIR", "no shard files found"));
    };
    let n = first.shards;
    let mut seen: BTreeMap<u32, &PathBuf> = BTreeMap::new();
    for (path, s) in &shards {
        if s.format != SHARD_FORMAT {
            return Err(InputError::file(
                path,
                None,
                format!(
                    "not a shard of this version ({:?}, expected {SHARD_FORMAT:?})",
                    s.format
                ),
            ));
        }
        if s.experiment.fingerprint != first.experiment.fingerprint
            || s.experiment != first.experiment
        {
            return Err(InputError::file(
                path,
                None,
                format!(
                    "a shard of another experiment ({} {}) than {} ({} {})",
                    s.experiment.file,
                    s.experiment.fingerprint,
                    first_path.display(),
                    first.experiment.file,
                    first.experiment.fingerprint
                ),
            ));
        }
        if s.shards != n || s.shard == 0 || s.shard > n {
            return Err(InputError::file(
                path,
                None,
                format!(
                    "shard {}/{} does not fit the {n} shards of {}",
                    s.shard,
                    s.shards,
                    first_path.display()
                ),
            ));
        }
        if let Some(other) = seen.insert(s.shard, path) {
            return Err(InputError::file(
                path,
                None,
                format!("shard {}/{n} is also in {}", s.shard, other.display()),
            ));
        }
    }
    let missing: Vec<String> = (1..=n)
        .filter(|k| !seen.contains_key(k))
        .map(|k| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(InputError::arg(
            "DIR",
            format!("shard(s) {} of {n} are missing", missing.join(", ")),
        ));
    }
    let header = first.experiment.clone();
    let factors = first.scenario_factors.clone();
    let runs: Vec<RunResult> = shards.into_iter().flat_map(|(_, s)| s.runs).collect();
    if runs.len() != header.runs {
        return Err(InputError::arg(
            "DIR",
            format!(
                "the shards hold {} runs, the experiment has {}",
                runs.len(),
                header.runs
            ),
        ));
    }
    Ok(outcome(header, factors, runs))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn plain(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// One row per scenario and KPI: `scenario,<factor>...,kpi,mean,sd,ci95,n`.
pub fn csv(o: &Outcome) -> String {
    let mut sets: Vec<String> = o.experiment.factors.iter().map(|f| f.set.clone()).collect();
    for s in &o.scenarios {
        for k in s.factors.keys() {
            if !sets.contains(k) {
                sets.push(k.clone());
            }
        }
    }
    let mut out = String::from("scenario");
    for s in &sets {
        out.push(',');
        out.push_str(&csv_field(s));
    }
    out.push_str(",kpi,mean,sd,ci95,n\n");
    let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    for (i, s) in o.scenarios.iter().enumerate() {
        let cols: String = sets
            .iter()
            .map(|k| {
                format!(
                    ",{}",
                    csv_field(&s.factors.get(k).map(plain).unwrap_or_default())
                )
            })
            .collect();
        for (name, k) in &s.kpis {
            out.push_str(&format!(
                "{}{cols},{},{},{},{},{}\n",
                i + 1,
                csv_field(name),
                k.mean,
                opt(k.sd),
                opt(k.ci95),
                k.n
            ));
        }
    }
    out
}

/// Runs the whole experiment (every shard) on `jobs` threads.
pub fn run_all(exp: &Experiment, jobs: usize, done: &(dyn Fn() + Sync)) -> Result<Outcome> {
    let prepared = prepare(exp)?;
    let runs = run(exp, &prepared, &run_list(exp, None), jobs, done);
    Ok(outcome(header(exp), scenario_factors(exp), runs))
}
