//! Experiments: the factorial read from the file, refusals naming line and field, results
//! that depend on neither threads nor shards, warm-up windows by hand, and confidence
//! intervals that cover queueing theory's means as often as they claim.

use crate::common::{floor_obj, scratch, write};
use driveway_core::experiment::{self as exp, Experiment, Shard};
use std::path::{Path, PathBuf};

const HOME: &str = "[5.0, 0.0, 5.0]";

/// A 10 × 10 m floor with `body` (vehicles, stations, connections) in `dir/name`.
fn layout(dir: &Path, name: &str, body: &str) -> PathBuf {
    write(dir, "floor.obj", floor_obj(&[[0.0, 0.0, 10.0, 10.0]]));
    write(
        dir,
        name,
        format!(
            "traffic = false\n[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n{body}"
        ),
    )
}

fn vehicle(name: &str, load: f64) -> String {
    format!(
        "[[vehicle]]\nname = \"{name}\"\nclass = \"worker\"\nhome = {HOME}\nload_time = {load}\nunload_time = {load}\n\n"
    )
}

fn station(name: &str, kind: &str, extra: &str) -> String {
    format!("[[station]]\nname = \"{name}\"\nkind = \"{kind}\"\nposition = {HOME}\n{extra}\n")
}

fn connection(from: &str, to: &str, vehicles: &str) -> String {
    format!("[[connection]]\nfrom = \"{from}\"\nto = \"{to}\"\nvehicles = [{vehicles}]\n\n")
}

/// Poisson arrivals (mean 40 s) into a machine with exponential service (mean 20 s), moved
/// by vehicles that take no time: M/M/1 with rho = 0.5, Lq = 0.5.
fn mm1(dir: &Path) -> PathBuf {
    let body = vehicle("in", 0.0)
        + &vehicle("out", 0.0)
        + &station(
            "A",
            "source",
            "interval = { dist = \"exponential\", mean = 40.0 }",
        )
        + &station(
            "M",
            "machine",
            "process = { dist = \"exponential\", mean = 20.0 }",
        )
        + &station("K", "sink", "")
        + &connection("A", "M", "\"in\"")
        + &connection("M", "K", "\"out\"");
    layout(dir, "mm1.toml", &body)
}

/// Poisson arrivals (mean 40 s) served by one vehicle in 10 s loading + 10 s unloading at
/// one place: M/D/1 with rho = 0.5, Wq = lambda D^2 / (2 (1 - rho)) = 10 s.
fn md1(dir: &Path) -> PathBuf {
    let body = vehicle("fl", 10.0)
        + &station(
            "A",
            "source",
            "interval = { dist = \"exponential\", mean = 40.0 }",
        )
        + &station("B", "sink", "")
        + &connection("A", "B", "\"fl\"");
    layout(dir, "md1.toml", &body)
}

fn experiment(dir: &Path, text: &str) -> Result<Experiment, String> {
    let p = write(dir, "exp.toml", text);
    Experiment::load(&p).map_err(|e| e.to_string())
}

#[test]
fn the_factors_make_a_full_factorial_and_a_fleet_size_copies_the_vehicle() {
    let dir = scratch("exp-factorial");
    md1(&dir);
    let e = experiment(
        &dir,
        "layout = \"md1.toml\"\nuntil = 600\nreplications = 3\n\
         [[factor]]\nset = \"vehicle.fl.count\"\nvalues = [1, 3]\n\
         [[factor]]\nset = \"policy\"\nvalues = [\"nearest\", \"earliest\", \"fifo\"]\n\
         [[factor]]\nset = \"vehicle.fl.load_time\"\nvalues = [5.0, 10.0]\n",
    )
    .unwrap();
    assert_eq!(e.scenarios.len(), 12);
    assert_eq!(e.runs(), 36);
    // The last factor varies fastest.
    let f = |i: usize| {
        e.scenarios[i]
            .factors
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert_eq!(
        f(0),
        "vehicle.fl.count=1 policy=\"nearest\" vehicle.fl.load_time=5.0"
    );
    assert_eq!(
        f(1),
        "vehicle.fl.count=1 policy=\"nearest\" vehicle.fl.load_time=10.0"
    );
    assert_eq!(
        f(11),
        "vehicle.fl.count=3 policy=\"fifo\" vehicle.fl.load_time=10.0"
    );
    let v = &e.scenarios[11].variant;
    let names: Vec<&str> = v.layout.vehicles.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["fl", "fl_2", "fl_3"]);
    assert_eq!(v.layout.connections[0].vehicles, ["fl", "fl_2", "fl_3"]);
    assert!(v.layout.vehicles.iter().all(|x| x.load_time == Some(10.0)));
    assert_eq!(v.geometry().vehicles.len(), 1);
    // Copies start on the surface, clear of each other, and work.
    let o = exp::run_all(&e, 2, &|| {}).unwrap();
    let s = &o.scenarios[11];
    assert_eq!(s.runs, 3);
    // Every job is done by one of the three: their jobs add up to the connection's.
    let by_vehicles: f64 = ["fl", "fl_2", "fl_3"]
        .iter()
        .map(|v| s.kpis[&format!("vehicle.{v}.jobs_per_h")].mean)
        .sum();
    let done = s.kpis["connection.A->B.throughput_per_h"].mean;
    assert!(
        done > 0.0 && (by_vehicles - done).abs() < 1e-9,
        "{by_vehicles} against {done}"
    );
    let p = exp::prepare(&e).unwrap();
    assert_eq!(p.plans, 1, "one geometry: one plan for every scenario");
}

#[test]
fn copies_get_homes_of_their_own_on_the_surface() {
    let dir = scratch("exp-copies");
    // Work enough for three: arrivals every 10 s, 20 s a job.
    let body = vehicle("fl", 10.0)
        + &station(
            "A",
            "source",
            "interval = { dist = \"fixed\", value = 10.0 }",
        )
        + &station("B", "sink", "")
        + &connection("A", "B", "\"fl\"");
    layout(&dir, "busy.toml", &body);
    let e = experiment(
        &dir,
        "layout = \"busy.toml\"\nuntil = 3600\nreplications = 1\n\
         [[factor]]\nset = \"vehicle.fl.count\"\nvalues = [3]\n",
    )
    .unwrap();
    let o = exp::run_all(&e, 1, &|| {}).unwrap();
    let k = &o.scenarios[0].kpis;
    for v in ["fl", "fl_2", "fl_3"] {
        assert!(
            k[&format!("vehicle.{v}.jobs_per_h")].mean > 10.0,
            "{v}: {k:?}"
        );
    }
    // Three vehicles at 20 s a job keep up with one token every 10 s.
    let t = k["connection.A->B.throughput_per_h"].mean;
    assert!(t > 340.0, "throughput {t}");
}

#[test]
fn bad_experiment_files_are_refused_naming_line_and_field() {
    let dir = scratch("exp-bad");
    md1(&dir);
    let head = "layout = \"md1.toml\"\nuntil = 600\nreplications = 3\n";
    let cases: &[(&str, &[&str])] = &[
        (
            "[[factor]]\nset = \"vehicle.fl.sped\"\nvalues = [1.0]\n",
            &["exp.toml:6", "sped"],
        ),
        (
            "[[factor]]\nset = \"vehicle.fl.speed\"\nvalues = [\"fast\"]\n",
            &["exp.toml:6", "vehicle.fl.speed", "fast"],
        ),
        (
            "[[factor]]\nset = \"vehicle.nobody.speed\"\nvalues = [1.0]\n",
            &["exp.toml:6", "no vehicle 'nobody'", "fl"],
        ),
        (
            "[[factor]]\nset = \"machine.M.speed\"\nvalues = [1.0]\n",
            &["exp.toml:5", "unknown field path 'machine.M.speed'"],
        ),
        (
            "[[factor]]\nset = \"vehicle.fl.count\"\nvalues = [0]\n",
            &["exp.toml:6", "whole number from 1"],
        ),
        (
            "[[factor]]\nset = \"policy\"\nvalues = [\"fastest\"]\n",
            &["exp.toml:6", "nearest"],
        ),
        (
            "[[factor]]\nset = \"policy\"\nvalues = []\n",
            &["exp.toml:6", "empty"],
        ),
        (
            "[[factor]]\nset = \"station.A.interval.mean\"\nvalues = [-5.0]\n",
            &["exp.toml:6", "interval"],
        ),
        (
            "[[factor]]\nset = \"connection.A->C.vehicles\"\nvalues = [[\"fl\"]]\n",
            &["exp.toml:6", "no connection 'A->C'", "A->B"],
        ),
        ("colour = 3\n", &["exp.toml:4", "colour"]),
    ];
    for (tail, want) in cases {
        let err = experiment(&dir, &format!("{head}{tail}")).unwrap_err();
        for w in *want {
            assert!(err.contains(w), "{tail:?}: {err:?} lacks {w:?}");
        }
    }
    for (text, want) in [
        (
            "layout = \"md1.toml\"\nuntil = 600\nreplications = 0\n",
            "exp.toml:3: replications",
        ),
        (
            "layout = \"md1.toml\"\nuntil = -1\nreplications = 2\n",
            "exp.toml:2: until",
        ),
        (
            "layout = \"md1.toml\"\nuntil = 600\nwarmup = 600\nreplications = 2\n",
            "exp.toml:3: warmup",
        ),
        ("until = 600\nreplications = 2\n", "no layout"),
        (
            "layout = \"gone.toml\"\nuntil = 600\nreplications = 2\n",
            "exp.toml:1: layout 'gone.toml'",
        ),
    ] {
        let err = experiment(&dir, text).unwrap_err();
        assert!(err.contains(want), "{err:?} lacks {want:?}");
    }
}

#[test]
fn listed_scenarios_and_layout_variants_take_dotted_or_quoted_paths() {
    let dir = scratch("exp-listed");
    md1(&dir);
    mm1(&dir);
    let e = experiment(
        &dir,
        "layouts = [\"md1.toml\", \"mm1.toml\"]\nuntil = 600\nreplications = 2\n\
         [[factor]]\nset = \"policy\"\nvalues = [\"fifo\"]\n",
    )
    .unwrap();
    assert_eq!(e.scenarios.len(), 2);
    assert_eq!(e.scenarios[1].variant.layout.stations.len(), 3);
    let e = experiment(
        &dir,
        "layout = \"md1.toml\"\nuntil = 600\nreplications = 2\n\
         [[scenario]]\nvehicle.fl.load_time = 4.0\n\
         [[scenario]]\n\"vehicle.fl.load_time\" = 6.0\npolicy = \"fifo\"\n",
    )
    .unwrap();
    assert_eq!(e.scenarios.len(), 2);
    let lt = |i: usize| e.scenarios[i].variant.layout.vehicles[0].load_time;
    assert_eq!((lt(0), lt(1)), (Some(4.0), Some(6.0)));
    assert_eq!(
        e.scenarios[1].variant.settings.policy,
        exp::PolicyKind::Fifo
    );
}

#[test]
fn results_depend_on_neither_threads_nor_shards() {
    let dir = scratch("exp-shards");
    mm1(&dir);
    let e = experiment(
        &dir,
        "layout = \"mm1.toml\"\nuntil = 4000\nwarmup = 500\nreplications = 5\nseed = 7\n\
         [[factor]]\nset = \"station.M.process\"\n\
         values = [{ dist = \"exponential\", mean = 20.0 }, { dist = \"fixed\", value = 20.0 }]\n",
    )
    .unwrap();
    let one = exp::run_all(&e, 1, &|| {}).unwrap();
    let two = exp::run_all(&e, 2, &|| {}).unwrap();
    assert_eq!(one, two);
    // Deterministic service waits less than exponential (Pollaczek-Khinchine).
    let lq = |i: usize| one.scenarios[i].kpis["station.M.queue_mean"].mean;
    assert!(lq(1) < lq(0), "{} {}", lq(1), lq(0));
    // Three shards through JSON, as files would carry them, merged in any order.
    let p = exp::prepare(&e).unwrap();
    let shard = |k: u32| {
        let runs = exp::run(&e, &p, &exp::run_list(&e, Some((k, 3))), 1, &|| {});
        let s = Shard {
            format: exp::SHARD_FORMAT.into(),
            shard: k,
            shards: 3,
            experiment: exp::header(&e),
            scenario_factors: exp::scenario_factors(&e),
            runs,
        };
        let text = serde_json::to_string(&s).unwrap();
        (
            PathBuf::from(format!("shard-{k}-of-3.json")),
            serde_json::from_str::<Shard>(&text).unwrap(),
        )
    };
    let shards = vec![shard(3), shard(1), shard(2)];
    assert_eq!(shards.iter().map(|s| s.1.runs.len()).sum::<usize>(), 10);
    let merged = exp::merge(shards.clone()).unwrap();
    assert_eq!(merged, one);
    // Missing, doubled or foreign shards are refused.
    let err = exp::merge(shards[..2].to_vec()).unwrap_err().to_string();
    assert!(err.contains("shard(s) 2 of 3 are missing"), "{err}");
    let mut twice = shards.clone();
    twice[2] = (PathBuf::from("copy.json"), shards[0].1.clone());
    let err = exp::merge(twice).unwrap_err().to_string();
    assert!(
        err.contains("copy.json") && err.contains("also in"),
        "{err}"
    );
    let mut foreign = shards.clone();
    foreign[1].1.experiment.fingerprint = "0000".into();
    let err = exp::merge(foreign).unwrap_err().to_string();
    assert!(err.contains("another experiment"), "{err}");
}

#[test]
fn warm_up_windows_match_the_hand_calculation() {
    // A token every 60 s from t = 60 s, 10 s loading + 10 s unloading at one place: the
    // vehicle is busy 20 s of every 60 s. Over [0, 3600] that is 59 jobs (none at 0): 1180 s;
    // over [1800, 3600] 30 jobs (1800 to 3540): a third. About 60 jobs an hour finish.
    let dir = scratch("exp-warmup");
    let body = vehicle("fl", 10.0)
        + &station(
            "A",
            "source",
            "interval = { dist = \"fixed\", value = 60.0 }",
        )
        + &station("B", "sink", "")
        + &connection("A", "B", "\"fl\"");
    layout(&dir, "clock.toml", &body);
    for (warmup, busy) in [("0", 1180.0 / 3600.0), ("1800", 1.0 / 3.0)] {
        let e = experiment(
            &dir,
            &format!(
                "layout = \"clock.toml\"\nuntil = 3600\nwarmup = {warmup}\nreplications = 2\n"
            ),
        )
        .unwrap();
        let o = exp::run_all(&e, 1, &|| {}).unwrap();
        let k = &o.scenarios[0].kpis;
        let u = &k["vehicle.fl.utilisation"];
        assert!((u.mean - busy).abs() < 1e-9, "warm-up {warmup}: {u:?}");
        assert_eq!(u.sd, Some(0.0));
        assert_eq!(u.ci95, Some(0.0));
        assert_eq!(u.n, 2);
        let t = k["connection.A->B.throughput_per_h"].mean;
        assert!((t - 60.0).abs() <= 2.0, "warm-up {warmup}: {t}");
        assert!(k["connection.A->B.waiting_mean_s"].mean.abs() < 1e-9);
        assert!((k["connection.A->B.transport_mean_s"].mean - 20.0).abs() < 1e-9);
    }
}

#[test]
fn the_t_quantiles_are_students() {
    // Tables: t(0.975; 1) = 12.706, t(0.975; 9) = 2.262, t(0.975; 29) = 2.045.
    for (df, t) in [(1, 12.706), (9, 2.262), (29, 2.045), (1000, 1.962)] {
        assert!((exp::t975(df) - t).abs() < 1e-3, "{df}: {}", exp::t975(df));
    }
    let s = exp::summary(&[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(s.mean, 2.5);
    assert!((s.sd.unwrap() - 1.290_994_4).abs() < 1e-6);
    assert!((s.ci95.unwrap() - 3.182_446 * 1.290_994_4 / 2.0).abs() < 1e-5);
    let one = exp::summary(&[5.0]);
    assert_eq!((one.sd, one.ci95, one.n), (None, None, 1));
}

/// Over many experiments of 10 replications, the 95 % intervals cover the theoretical
/// mean in about 95 % of them: M/M/1's Lq = 0.5 and M/D/1's Wq = 10 s and utilisation 0.5.
#[test]
fn confidence_intervals_cover_queueing_theory_about_95_percent_of_the_time() {
    let dir = scratch("exp-coverage");
    mm1(&dir);
    md1(&dir);
    const EXPERIMENTS: u64 = 200;
    for (file, kpi, theory) in [
        ("mm1.toml", "station.M.queue_mean", 0.5),
        ("md1.toml", "connection.A->B.waiting_mean_s", 10.0),
        ("md1.toml", "vehicle.fl.utilisation", 0.5),
    ] {
        let mut e = experiment(
            &dir,
            &format!("layout = \"{file}\"\nuntil = 42000\nwarmup = 2000\nreplications = 10\n"),
        )
        .unwrap();
        let p = exp::prepare(&e).unwrap();
        let list = exp::run_list(&e, None);
        let mut covered = 0;
        let mut width = 0.0;
        for seed in 0..EXPERIMENTS {
            e.seed = 1000 + seed;
            let runs = exp::run(&e, &p, &list, 2, &|| {});
            let o = exp::outcome(exp::header(&e), exp::scenario_factors(&e), runs);
            let k = &o.scenarios[0].kpis[kpi];
            let h = k.ci95.unwrap();
            width += h;
            if (k.mean - theory).abs() <= h {
                covered += 1;
            }
        }
        let rate = covered as f64 / EXPERIMENTS as f64;
        eprintln!(
            "{kpi}: covered {theory} in {covered} of {EXPERIMENTS}, mean half-width {:.4}",
            width / EXPERIMENTS as f64
        );
        // Binomial(200, 0.95): 190 +- 3; too narrow intervals (a z or a population sd)
        // or biased means land far below.
        assert!((0.90..=0.99).contains(&rate), "{kpi}: coverage {rate}");
        assert!(
            width / (EXPERIMENTS as f64) < 0.2 * theory,
            "{kpi}: useless intervals"
        );
    }
}
