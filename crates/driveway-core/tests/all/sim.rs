//! The material-flow simulation: a hand-calculable case, determinism, n-to-n invariants and
//! the demo factory's scenario on real paths.

use driveway_core::sim::{
    Breakdown, Connection, Dist, EarliestCompletion, FailureClock, Fifo, Model, NearestIdle,
    Policy, Report, SimVehicle, Simulation, Station, StationKind, Travel, TravelError, simulate,
};
use glam::DVec3;
use proptest::prelude::*;

/// Straight-line travel at each vehicle's speed; pairs listed in `blocked` are unreachable.
struct Straight {
    speed: Vec<f64>,
    blocked: Vec<(usize, DVec3)>,
}

impl Travel for Straight {
    fn time(&mut self, v: usize, from: DVec3, to: DVec3) -> Result<f64, TravelError> {
        if self
            .blocked
            .iter()
            .any(|&(bv, p)| bv == v && (p.distance(to) < 1e-9 || p.distance(from) < 1e-9))
        {
            return Err(TravelError::NoPath);
        }
        Ok(from.distance(to) / self.speed[v])
    }
}

fn station(name: &str, kind: StationKind, x: f64) -> Station {
    Station {
        name: name.into(),
        kind,
        position: [x, 0.0, 0.0],
        interval: None,
        times: Vec::new(),
        process: None,
        capacity: 1,
        input_buffer: None,
        output_buffer: None,
        pickup: None,
        breakdown: None,
    }
}

fn vehicle(name: &str, x: f64) -> SimVehicle {
    SimVehicle {
        name: name.into(),
        home: DVec3::new(x, 0.0, 0.0),
        load_time: 5.0,
        unload_time: 5.0,
        breakdown: None,
        body: None,
    }
}

/// A token every 200 s at A, a sink B 50 m down the x axis, one vehicle "fl" at 1 m/s.
fn a_to_b() -> (Model, Station, Straight) {
    let mut a = station("A", StationKind::Source, 0.0);
    a.interval = Some(Dist::Fixed { value: 200.0 });
    let b = station("B", StationKind::Sink, 50.0);
    let conn = Connection {
        from: "A".into(),
        to: "B".into(),
        vehicles: vec!["fl".into()],
    };
    let model = Model::new(vec![a, b.clone()], vec![conn], vec![vehicle("fl", 0.0)]).unwrap();
    let travel = Straight {
        speed: vec![1.0],
        blocked: Vec::new(),
    };
    (model, b, travel)
}

#[test]
fn one_vehicle_fixed_interval_matches_the_hand_calculation() {
    // A token every 200 s at A; B is 50 m away; 1 m/s; 5 s to load and to unload.
    // Job 1 starts at A: 5 + 50 + 5 = 60 s. Jobs 2-4 start at B: 50 + 5 + 50 + 5 = 110 s.
    // The token of t = 1000 is assigned at the horizon. Busy 60 + 3 * 110 = 390 s of 1000.
    let (model, _, mut travel) = a_to_b();
    let r = simulate(&model, &mut travel, &mut NearestIdle, 1000.0, 7, false);
    let v = &r.vehicles[0];
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
    assert!(close(v.utilisation, 0.39), "{v:?}");
    assert!(
        close(v.loaded_s, 200.0) && close(v.empty_s, 150.0) && close(v.loading_unloading_s, 40.0)
    );
    assert!(close(v.idle_s, 610.0));
    let c = &r.connections[0];
    assert_eq!(c.jobs, 4);
    assert!(close(c.transport_mean_s, 97.5), "{c:?}");
    assert!(close(c.transport_p95_s, 110.0));
    assert!(close(c.waiting_mean_s, 0.0));
    assert!(close(c.throughput_per_h, 14.4));
    assert_eq!(r.tokens_created, 5);
    assert_eq!(r.tokens_delivered, 4);
    assert_eq!(r.tokens_in_system, 1);
}

fn busy_model() -> Model {
    let mut src = station("src", StationKind::Source, 0.0);
    src.interval = Some(Dist::Exponential { mean: 40.0 });
    let mut m = station("press", StationKind::Machine, 30.0);
    m.process = Some(Dist::Uniform {
        min: 10.0,
        max: 30.0,
    });
    m.input_buffer = Some(2);
    let sink = station("out", StationKind::Sink, 60.0);
    let conns = vec![
        Connection {
            from: "src".into(),
            to: "press".into(),
            vehicles: vec!["a".into(), "b".into()],
        },
        Connection {
            from: "press".into(),
            to: "out".into(),
            vehicles: vec!["b".into()],
        },
    ];
    Model::new(
        vec![src, m, sink],
        conns,
        vec![vehicle("a", 0.0), vehicle("b", 60.0)],
    )
    .unwrap()
}

#[test]
fn same_seed_same_results_other_seed_other_results() {
    let model = busy_model();
    let run = |seed, policy: &mut dyn Policy| {
        let mut t = Straight {
            speed: vec![1.5, 1.0],
            blocked: Vec::new(),
        };
        simulate(&model, &mut t, policy, 20_000.0, seed, true)
    };
    let a = run(3, &mut NearestIdle);
    let b = run(3, &mut NearestIdle);
    assert_eq!(a, b);
    assert_eq!(a.log, b.log);
    assert_ne!(run(4, &mut NearestIdle).tokens_created, 0);
    assert_ne!(a, run(4, &mut NearestIdle));
    for p in [&mut EarliestCompletion as &mut dyn Policy, &mut Fifo] {
        let r = run(3, p);
        assert!(r.tokens_delivered > 0);
    }
}

#[test]
fn bad_models_are_refused_with_a_reason() {
    let a = station("A", StationKind::Source, 0.0);
    let b = station("B", StationKind::Sink, 1.0);
    let e = Model::new(vec![a.clone(), b.clone()], vec![], vec![])
        .unwrap_err()
        .to_string();
    assert!(e.contains("interval"), "{e}");
    let mut a2 = a.clone();
    a2.interval = Some(Dist::Fixed { value: 1.0 });
    let c = Connection {
        from: "A".into(),
        to: "B".into(),
        vehicles: vec!["ghost".into()],
    };
    let e = Model::new(vec![a2, b], vec![c], vec![])
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown vehicle 'ghost'"), "{e}");
}

/// Random n-to-n configuration: sources, machines, sinks, connections with random vehicle
/// sets; some vehicle/station pairs unreachable.
fn random_breakdown(rng: &mut driveway_core::sim::Rng) -> Breakdown {
    Breakdown {
        mtbf: Dist::Exponential {
            mean: 100.0 + rng.next_f64() * 900.0,
        },
        mttr: Dist::Exponential {
            mean: 10.0 + rng.next_f64() * 200.0,
        },
        clock: if rng.next_f64() < 0.5 {
            FailureClock::Operating
        } else {
            FailureClock::Calendar
        },
    }
}

fn config() -> impl Strategy<Value = (Model, Vec<f64>, Vec<(usize, DVec3)>)> {
    (1usize..4, 0usize..3, 1usize..3, 1usize..5, any::<u64>()).prop_map(|(ns, nm, nk, nv, bits)| {
        let mut rng = driveway_core::sim::Rng::new(bits, 99);
        let mut stations = Vec::new();
        for i in 0..ns {
            let mut s = station(&format!("s{i}"), StationKind::Source, rng.next_f64() * 80.0);
            s.interval = Some(Dist::Exponential {
                mean: 30.0 + rng.next_f64() * 100.0,
            });
            if rng.next_f64() < 0.3 {
                s.output_buffer = Some(2);
            }
            stations.push(s);
        }
        for i in 0..nm {
            let mut s = station(
                &format!("m{i}"),
                StationKind::Machine,
                rng.next_f64() * 80.0,
            );
            s.process = Some(Dist::Uniform {
                min: 5.0,
                max: 60.0,
            });
            s.capacity = 1 + (rng.next_u64() % 2) as u32;
            if rng.next_f64() < 0.5 {
                s.input_buffer = Some(1 + (rng.next_u64() % 3) as u32);
                s.output_buffer = Some(1 + (rng.next_u64() % 3) as u32);
            }
            if rng.next_f64() < 0.4 {
                s.breakdown = Some(random_breakdown(&mut rng));
            }
            stations.push(s);
        }
        for i in 0..nk {
            stations.push(station(
                &format!("k{i}"),
                StationKind::Sink,
                rng.next_f64() * 80.0,
            ));
        }
        let vehicles: Vec<SimVehicle> = (0..nv)
            .map(|i| {
                let mut v = vehicle(&format!("v{i}"), rng.next_f64() * 80.0);
                if rng.next_f64() < 0.3 {
                    v.breakdown = Some(random_breakdown(&mut rng));
                }
                v
            })
            .collect();
        let froms: Vec<usize> = (0..ns + nm).collect();
        let tos: Vec<usize> = (ns..ns + nm + nk).collect();
        let mut connections = Vec::new();
        for &f in &froms {
            let k = 1 + (rng.next_u64() % 2) as usize;
            for _ in 0..k {
                let t = tos[(rng.next_u64() % tos.len() as u64) as usize];
                if t == f {
                    continue;
                }
                let mut vs: Vec<String> = (0..nv)
                    .filter(|_| rng.next_f64() < 0.6)
                    .map(|i| format!("v{i}"))
                    .collect();
                if vs.is_empty() {
                    vs.push(format!("v{}", rng.next_u64() % nv as u64));
                }
                connections.push(Connection {
                    from: stations[f].name.clone(),
                    to: stations[t].name.clone(),
                    vehicles: vs,
                });
            }
        }
        let speed: Vec<f64> = (0..nv).map(|_| 0.5 + rng.next_f64() * 2.0).collect();
        let mut blocked: Vec<(usize, DVec3)> = Vec::new();
        for v in 0..nv {
            if rng.next_f64() < 0.3 {
                let s = (rng.next_u64() % stations.len() as u64) as usize;
                blocked.push((v, DVec3::from(stations[s].position)));
            }
        }
        (
            Model::new(stations, connections, vehicles).expect("valid model"),
            speed,
            blocked,
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn no_vehicle_holds_two_jobs_and_every_token_is_accounted_for((model, speed, blocked) in config(), seed in any::<u64>()) {
        let mut t = Straight { speed, blocked };
        let r = simulate(&model, &mut t, &mut NearestIdle, 5_000.0, seed, true);
        // Per vehicle, jobs alternate: assign, then unload or failed, never two assigns;
        // a vehicle breaks down only between jobs and takes none until repaired.
        for v in &model.vehicles {
            let (mut holding, mut down) = (false, false);
            for e in r.log.iter().filter(|e| e.vehicle == v.name) {
                match e.event.as_str() {
                    "assign" => {
                        prop_assert!(!holding, "{} took a second job at {}", v.name, e.time);
                        prop_assert!(!down, "{} took a job while down at {}", v.name, e.time);
                        holding = true;
                    }
                    "unload" | "failed" => holding = false,
                    "breakdown" => {
                        prop_assert!(!holding && !down, "{} broke down on a job", v.name);
                        down = true;
                    }
                    "repaired" => down = false,
                    _ => {}
                }
            }
        }
        // A machine starts nothing while down; its breakdowns and repairs alternate.
        for s in &model.stations {
            let mut down = false;
            for e in r.log.iter().filter(|e| e.station == s.name && e.vehicle.is_empty()) {
                match e.event.as_str() {
                    "process" => prop_assert!(!down, "{} started a job while down", s.name),
                    "breakdown" => {
                        prop_assert!(!down);
                        down = true;
                    }
                    "repaired" => {
                        prop_assert!(down);
                        down = false;
                    }
                    _ => {}
                }
            }
        }
        // Little's law on its sample path, at every station: the time-average queue is the
        // time tokens spent in its input and output buffers (by the log) over the run.
        for (i, s) in model.stations.iter().enumerate() {
            let mut since = std::collections::HashMap::new();
            let mut total = 0.0;
            for e in r.log.iter().filter(|e| e.station == s.name) {
                let Some(tok) = e.token else { continue };
                let into_input = e.event == "unload" && s.kind == StationKind::Machine;
                match e.event.as_str() {
                    "output" => {
                        since.insert(tok, e.time);
                    }
                    _ if into_input => {
                        since.insert(tok, e.time);
                    }
                    "process" | "collected" => {
                        let t0 = since.remove(&tok);
                        prop_assert!(t0.is_some(), "{}: token {} left a queue it never entered", s.name, tok);
                        total += e.time - t0.unwrap_or(e.time);
                    }
                    _ => {}
                }
            }
            total += since.values().map(|t0| 5_000.0 - t0).sum::<f64>();
            let mean = total / 5_000.0;
            prop_assert!((r.stations[i].queue_mean - mean).abs() < 1e-9 * (1.0 + mean),
                "{}: queue mean {} against {} from the log", s.name, r.stations[i].queue_mean, mean);
        }
        prop_assert_eq!(r.tokens_created, r.tokens_delivered + r.tokens_in_system + r.tokens_failed,
            "created = delivered + in system + reported failed");
        prop_assert_eq!(r.tokens_failed as usize, r.failures.len());
        for v in &r.vehicles {
            prop_assert!(v.utilisation >= 0.0 && v.utilisation <= 1.0 + 1e-9);
            let sum = v.loaded_s + v.empty_s + v.loading_unloading_s + v.waiting_s + v.idle_s
                + v.down_s;
            prop_assert!((sum - 5_000.0).abs() < 1e-6, "time adds up: {}", sum);
        }
    }
}

#[test]
fn demo_factory_scenario_runs_eight_hours_on_real_paths() {
    let dir = crate::common::scratch("sim-demo");
    driveway_core::factory::write_assets(&dir, &driveway_core::factory::FactoryParams::default())
        .unwrap();
    let layout = driveway_core::scene::Layout::load(&dir.join("factory.toml")).unwrap();
    let (mut travel, vehicles) = driveway_core::transport::PathTravel::new(
        &layout,
        driveway_core::voxel::Resolution::Cell(0.1),
    )
    .unwrap();
    let model = Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
    .unwrap();
    let r = simulate(
        &model,
        &mut travel,
        &mut NearestIdle,
        8.0 * 3600.0,
        1,
        false,
    );
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    let delivered = |name: &str| r.stations.iter().find(|s| s.name == name).unwrap().consumed;
    // The welding robots make a token every 300 s on average: 96 expected in 8 h, standard
    // deviation about 10 (Poisson); all but the last few reach the truck.
    assert!(delivered("truck") > 66, "{:?}", r.stations);
    assert!(delivered("rush_desk") > 3, "{:?}", r.stations);
    let forklifts: Vec<_> = r
        .vehicles
        .iter()
        .filter(|v| v.name.starts_with("forklift"))
        .collect();
    assert!(
        forklifts.iter().all(|v| v.jobs > 0 && v.utilisation > 0.05),
        "{forklifts:?}"
    );
}

#[test]
fn a_station_moved_mid_drive_is_where_the_rerouted_vehicle_goes() {
    // As in the hand calculation: the first token at t = 200, loaded at A by 205, then a
    // 50 s drive to B. At t = 230 the vehicle is halfway (x = 25) when B moves to x = 80.
    let (model, b, mut travel) = a_to_b();
    let mut sim = Simulation::new(std::sync::Arc::new(model), 7, false);
    sim.advance(&mut travel, &mut NearestIdle, 230.0);
    let v = &sim.vehicles()[0];
    assert!(v.loaded && (v.position.x - 25.0).abs() < 1e-9, "{v:?}");
    let mut moved = b;
    moved.position = [80.0, 0.0, 0.0];
    sim.move_stations(&[moved]);
    sim.reroute(&mut travel);
    let leg = sim.leg(0).unwrap();
    assert_eq!(*leg.points.last().unwrap(), DVec3::new(80.0, 0.0, 0.0));
    assert!((leg.t1 - 285.0).abs() < 1e-9, "{leg:?}");
    sim.advance(&mut travel, &mut NearestIdle, 300.0);
    let r = sim.report();
    let c = &r.connections[0];
    assert_eq!(c.jobs, 1);
    // Assigned at 200, unloaded at 285 + 5.
    assert!((c.transport_mean_s - 90.0).abs() < 1e-9, "{c:?}");
    assert!(r.failures.is_empty());
    assert_eq!(sim.vehicles()[0].position, DVec3::new(80.0, 0.0, 0.0));
}

#[test]
fn the_queue_mean_is_the_time_average_of_the_queue() {
    // One token at A at t = 100; the vehicle is 5 m away at 1 m/s and loads for 5 s, so the
    // token sits in A's output buffer from 100 to 110: 10 s of a 200 s run is 0.05.
    let mut a = station("A", StationKind::Source, 0.0);
    a.times = vec![100.0];
    let b = station("B", StationKind::Sink, 50.0);
    let conn = Connection {
        from: "A".into(),
        to: "B".into(),
        vehicles: vec!["fl".into()],
    };
    let model = Model::new(vec![a, b], vec![conn], vec![vehicle("fl", 5.0)]).unwrap();
    let mut travel = Straight {
        speed: vec![1.0],
        blocked: Vec::new(),
    };
    let r = simulate(&model, &mut travel, &mut NearestIdle, 200.0, 1, false);
    assert_eq!(r.tokens_delivered, 1);
    let qa = r.stations[0].queue_mean;
    assert!((qa - 0.05).abs() < 1e-9, "A's queue mean {qa}");
    assert_eq!(r.stations[0].queue_max, 1);
    assert!(
        r.stations[1].queue_mean.abs() < 1e-9,
        "{}",
        r.stations[1].queue_mean
    );
    // A report taken while the token still waits counts the wait so far: 5 s of 105 s.
    let mut sim = Simulation::new(std::sync::Arc::new(model), 1, false);
    sim.advance(&mut travel, &mut NearestIdle, 105.0);
    let q = sim.report().stations[0].queue_mean;
    assert!((q - 5.0 / 105.0).abs() < 1e-9, "{q}");
}

/// Three forklifts bring one token each from S to machine M (capacity 1, `input_buffer`
/// places, 1000 s a token), arriving at M a second apart: at 50, 51 and 52 s.
fn three_forklifts_to_a_busy_machine(input_buffer: u32) -> (Model, Straight) {
    let mut s = station("S", StationKind::Source, 0.0);
    s.times = vec![0.0, 0.0, 0.0];
    let mut m = station("M", StationKind::Machine, 45.0);
    m.process = Some(Dist::Fixed { value: 1000.0 });
    m.input_buffer = Some(input_buffer);
    let conn = Connection {
        from: "S".into(),
        to: "M".into(),
        vehicles: vec!["f0".into(), "f1".into(), "f2".into()],
    };
    let vehicles = vec![vehicle("f0", 0.0), vehicle("f1", -1.0), vehicle("f2", -2.0)];
    let model = Model::new(vec![s, m], vec![conn], vehicles).unwrap();
    let travel = Straight {
        speed: vec![1.0; 3],
        blocked: Vec::new(),
    };
    (model, travel)
}

fn unloads(r: &driveway_core::sim::Report) -> Vec<(String, f64)> {
    r.log
        .iter()
        .filter(|e| e.event == "unload")
        .map(|e| (e.vehicle.clone(), e.time))
        .collect()
}

#[test]
fn an_input_buffer_counts_the_tokens_being_unloaded_into_it() {
    // f0 unloads 50-55 into the idle machine (busy 55-1055); f1 unloads 51-56 into the one
    // buffer place; f2 arrives at 52 to a full buffer and waits until the machine takes the
    // buffered token at 1055, then unloads 1055-1060. The buffer never holds two.
    let (model, mut travel) = three_forklifts_to_a_busy_machine(1);
    let r = simulate(&model, &mut travel, &mut NearestIdle, 2000.0, 1, true);
    let u = unloads(&r);
    let at = |v: &str| u.iter().find(|(n, _)| n == v).map(|(_, t)| *t);
    assert_eq!(at("f0"), Some(55.0), "{u:?}");
    assert_eq!(at("f1"), Some(56.0), "{u:?}");
    assert_eq!(at("f2"), Some(1060.0), "{u:?}");
    let f2 = r.vehicles.iter().find(|v| v.name == "f2").unwrap();
    assert!((f2.waiting_s - 1003.0).abs() < 1e-9, "{}", f2.waiting_s);
}

#[test]
fn a_machine_without_an_input_buffer_takes_tokens_straight_in() {
    // input_buffer = 0: f0 unloads into the idle machine (busy 55-1055); f1 waits for it,
    // unloads 1055-1060 (busy 1060-2060); f2 waits for that and unloads 2060-2065, instead
    // of all of them waiting "for space" forever.
    let (model, mut travel) = three_forklifts_to_a_busy_machine(0);
    let r = simulate(&model, &mut travel, &mut NearestIdle, 4000.0, 1, true);
    let times: Vec<f64> = unloads(&r).iter().map(|u| u.1).collect();
    assert_eq!(times, vec![55.0, 1060.0, 2065.0], "{:?}", unloads(&r));
    assert_eq!(r.stations[1].consumed + r.tokens_in_system, 3);
}

#[test]
fn a_blocked_source_stops_creating_until_there_is_space() {
    // A token every 10 s into an output buffer of 1, and the only vehicle crawls (20 m at
    // 1 mm/s: it reaches the pick-up after the horizon): the first token fills the buffer at
    // 10 s, the second waits (the source is blocked from then on) and no third is made.
    // Blocked from 20 s to 1000 s.
    let mut a = station("A", StationKind::Source, 0.0);
    a.interval = Some(Dist::Fixed { value: 10.0 });
    a.output_buffer = Some(1);
    let b = station("B", StationKind::Sink, 50.0);
    let conn = Connection {
        from: "A".into(),
        to: "B".into(),
        vehicles: vec!["fl".into()],
    };
    let model = Model::new(vec![a, b], vec![conn], vec![vehicle("fl", 20.0)]).unwrap();
    let mut travel = Straight {
        speed: vec![0.001],
        blocked: Vec::new(),
    };
    let r = simulate(&model, &mut travel, &mut NearestIdle, 1000.0, 1, false);
    let s = &r.stations[0];
    assert_eq!(s.created, 2, "tokens made by a blocked source");
    assert!(
        (s.blocked_s - 980.0).abs() < 1e-6,
        "blocked {} s",
        s.blocked_s
    );
}

#[test]
fn adding_a_station_leaves_the_others_random_samples() {
    let source = |name: &str, x: f64| {
        let mut s = station(name, StationKind::Source, x);
        s.interval = Some(Dist::Exponential { mean: 60.0 });
        s
    };
    let b = station("B", StationKind::Sink, 50.0);
    let conn = |from: &str, v: &str| Connection {
        from: from.into(),
        to: "B".into(),
        vehicles: vec![v.into()],
    };
    let creations = |model: Model| {
        let mut travel = Straight {
            speed: vec![1.0; model.vehicles.len()],
            blocked: Vec::new(),
        };
        let r = simulate(&model, &mut travel, &mut NearestIdle, 3600.0, 9, true);
        r.log
            .iter()
            .filter(|e| e.event == "create" && e.station == "A")
            .map(|e| e.time)
            .collect::<Vec<f64>>()
    };
    let one = Model::new(
        vec![source("A", 0.0), b.clone()],
        vec![conn("A", "fa")],
        vec![vehicle("fa", 0.0)],
    )
    .unwrap();
    // Another source first in the list, with its own vehicle: A's arrivals stay the same.
    let two = Model::new(
        vec![source("Z", 10.0), source("A", 0.0), b],
        vec![conn("Z", "fz"), conn("A", "fa")],
        vec![vehicle("fz", 10.0), vehicle("fa", 0.0)],
    )
    .unwrap();
    let (a1, a2) = (creations(one), creations(two));
    assert!(a1.len() > 30, "{}", a1.len());
    assert_eq!(a1, a2);
}

#[test]
fn one_vehicle_serving_poisson_arrivals_agrees_with_m_d_1_and_littles_law() {
    // Tokens arrive at A as a Poisson stream (mean 40 s apart); B stands at the same place,
    // so a job is 10 s loading + 10 s unloading: one server, deterministic service D = 20 s,
    // utilisation rho = 0.5. M/D/1 (Pollaczek-Khinchine): Wq = lambda D^2 / (2 (1 - rho))
    // = 10 s. Little at A's output buffer: a token waits Wq, then 10 s of loading:
    // L = lambda (Wq + 10) = 0.5.
    let mut a = station("A", StationKind::Source, 0.0);
    a.interval = Some(Dist::Exponential { mean: 40.0 });
    let b = station("B", StationKind::Sink, 0.0);
    let conn = Connection {
        from: "A".into(),
        to: "B".into(),
        vehicles: vec!["fl".into()],
    };
    let mut fl = vehicle("fl", 0.0);
    fl.load_time = 10.0;
    fl.unload_time = 10.0;
    let model = Model::new(vec![a, b], vec![conn], vec![fl]).unwrap();
    let mut travel = Straight {
        speed: vec![1.0],
        blocked: Vec::new(),
    };
    let until = 4.0e6;
    let r = simulate(&model, &mut travel, &mut NearestIdle, until, 3, false);
    let c = &r.connections[0];
    assert!(c.jobs > 90_000, "{}", c.jobs);
    let (lambda, d) = (1.0 / 40.0, 20.0);
    let rho = lambda * d;
    let wq = lambda * d * d / (2.0 * (1.0 - rho));
    assert!(
        (c.waiting_mean_s - wq).abs() < 0.08 * wq,
        "Wq {} against {wq}",
        c.waiting_mean_s
    );
    let u = r.vehicles[0].utilisation;
    assert!((u - rho).abs() < 0.02, "utilisation {u} against {rho}");
    let l = r.stations[0].queue_mean;
    let little = lambda * (wq + 10.0);
    eprintln!(
        "M/D/1: Wq {:.3} s (theory {wq}), utilisation {u:.4} ({rho}), L {l:.4} ({little}), {} jobs",
        c.waiting_mean_s, c.jobs
    );
    assert!((l - little).abs() < 0.08 * little, "L {l} against {little}");
}

fn fixed(value: f64) -> Dist {
    Dist::Fixed { value }
}

/// Three tokens (two at t = 0, one at t = 500) through a machine that processes for 100 s
/// and breaks down for 50 s by `breakdown`; the vehicles take no time.
fn breaking_machine(breakdown: Breakdown) -> Report {
    let mut a = station("A", StationKind::Source, 0.0);
    a.times = vec![0.0, 0.0, 500.0];
    let mut m = station("M", StationKind::Machine, 0.0);
    m.process = Some(fixed(100.0));
    m.breakdown = Some(breakdown);
    let (model, mut t) = source_machine_sink(a, m);
    simulate(&model, &mut t, &mut NearestIdle, 1000.0, 1, true)
}

/// Source `a` feeding machine `m` at one place, emptied into a sink there, each leg by its
/// own vehicle that takes no time: the machine's queue is all there is to wait in.
fn source_machine_sink(a: Station, m: Station) -> (Model, Straight) {
    let k = station("K", StationKind::Sink, 0.0);
    let conns = vec![
        Connection {
            from: "A".into(),
            to: "M".into(),
            vehicles: vec!["in".into()],
        },
        Connection {
            from: "M".into(),
            to: "K".into(),
            vehicles: vec!["out".into()],
        },
    ];
    let quick = |name: &str| SimVehicle {
        load_time: 0.0,
        unload_time: 0.0,
        ..vehicle(name, 0.0)
    };
    let model = Model::new(vec![a, m, k], conns, vec![quick("in"), quick("out")]).unwrap();
    let t = Straight {
        speed: vec![1.0, 1.0],
        blocked: Vec::new(),
    };
    (model, t)
}

fn times_of(r: &Report, event: &str, who: &str) -> Vec<f64> {
    r.log
        .iter()
        .filter(|e| e.event == event && (e.station == who || e.vehicle == who))
        .map(|e| e.time)
        .collect()
}

#[test]
fn a_machine_breakdown_pauses_its_job_for_the_repair() {
    // Calendar clock, a failure every 250 s, 50 s to repair: tokens 1 and 2 are done at 100
    // and 200; it fails idle at 250 (repaired 300), then at 550 with token 3 (started at 500)
    // 50 s from done: token 3 is done at 600 + 50 = 650; it fails again at 850 (repaired 900).
    let r = breaking_machine(Breakdown {
        mtbf: fixed(250.0),
        mttr: fixed(50.0),
        clock: FailureClock::Calendar,
    });
    assert_eq!(times_of(&r, "processed", "M"), [100.0, 200.0, 650.0]);
    assert_eq!(times_of(&r, "breakdown", "M"), [250.0, 550.0, 850.0]);
    assert_eq!(times_of(&r, "repaired", "M"), [300.0, 600.0, 900.0]);
    let m = &r.stations[1];
    assert_eq!((m.breakdowns, m.down_s), (3, 150.0));
    // Operating clock, 120 s of work between failures: token 2 (started at 100) is paused at
    // 120 with 80 s left and done at 170 + 80 = 250; the clock then stands at 80 of 120 s
    // while the machine waits; token 3 (500) is paused at 540 with 60 s left, done at 650.
    let r = breaking_machine(Breakdown {
        mtbf: fixed(120.0),
        mttr: fixed(50.0),
        clock: FailureClock::Operating,
    });
    assert_eq!(times_of(&r, "processed", "M"), [100.0, 250.0, 650.0]);
    assert_eq!(times_of(&r, "breakdown", "M"), [120.0, 540.0]);
    let m = &r.stations[1];
    assert_eq!((m.breakdowns, m.down_s), (2, 100.0));
    assert_eq!(r.tokens_delivered, 3);
}

/// `a_to_b` (a token every 200 s, B 50 m away at 1 m/s, 5 s to load and to unload) with a
/// vehicle that breaks down.
fn a_to_b_breaking(breakdown: Breakdown) -> Report {
    let (model, _, mut travel) = a_to_b();
    let mut vehicles = model.vehicles.clone();
    vehicles[0].breakdown = Some(breakdown);
    let model = Model::new(model.stations.clone(), model.connections.clone(), vehicles).unwrap();
    simulate(&model, &mut travel, &mut NearestIdle, 1000.0, 1, true)
}

#[test]
fn a_broken_vehicle_finishes_its_job_then_drops_out_until_repaired() {
    // Calendar clock, failures 300 s apart, 150 s to repair. Job 1 (200) is done at 260;
    // it fails idle at 300 and is back at 450, so token 2 (400) waits 50 s: done at 560.
    // Next failure 750 (idle, back at 900): token 3 (600) done at 710; token 4 (800) waits
    // 100 s and is still under way at 1000.
    let r = a_to_b_breaking(Breakdown {
        mtbf: fixed(300.0),
        mttr: fixed(150.0),
        clock: FailureClock::Calendar,
    });
    assert_eq!(times_of(&r, "unload", "fl"), [260.0, 560.0, 710.0]);
    assert_eq!(times_of(&r, "breakdown", "fl"), [300.0, 750.0]);
    let v = &r.vehicles[0];
    assert_eq!((v.breakdowns, v.down_s), (2, 300.0));
    let c = &r.connections[0];
    assert!((c.waiting_mean_s - 50.0 / 3.0).abs() < 1e-9, "{c:?}");
    // Operating clock, 30 s of work between failures, 100 s to repair: every job's failure
    // falls due on the way and the vehicle goes down where the job ends. Job 1: 200-260,
    // down to 360. Job 2: 400-510, down to 610. Token 3 (600) waits 10 s: 610-720, down to
    // 820. Token 4 (800) waits 20 s: 820-930, down past the end (70 s of it in the run).
    let r = a_to_b_breaking(Breakdown {
        mtbf: fixed(30.0),
        mttr: fixed(100.0),
        clock: FailureClock::Operating,
    });
    assert_eq!(times_of(&r, "unload", "fl"), [260.0, 510.0, 720.0, 930.0]);
    assert_eq!(
        times_of(&r, "breakdown", "fl"),
        [260.0, 510.0, 720.0, 930.0]
    );
    let v = &r.vehicles[0];
    assert_eq!((v.breakdowns, v.down_s), (4, 370.0));
    assert!((v.utilisation - 0.39).abs() < 1e-9, "{v:?}");
    let sum = v.loaded_s + v.empty_s + v.loading_unloading_s + v.waiting_s + v.idle_s + v.down_s;
    assert!((sum - 1000.0).abs() < 1e-9);
    assert!((r.connections[0].waiting_mean_s - 7.5).abs() < 1e-9);
}

#[test]
fn breakdowns_are_checked_with_their_field() {
    let bad = |b: Breakdown| {
        let mut m = station("M", StationKind::Machine, 0.0);
        m.process = Some(fixed(1.0));
        m.breakdown = Some(b);
        m.check().unwrap_err()
    };
    let (field, what) = bad(Breakdown {
        mtbf: fixed(0.0),
        mttr: fixed(5.0),
        clock: FailureClock::Calendar,
    });
    assert_eq!(field, "breakdown.mtbf");
    assert!(what.contains("longer than 0 s"), "{what}");
    let (field, _) = bad(Breakdown {
        mtbf: fixed(10.0),
        mttr: Dist::Normal {
            mean: -1.0,
            sd: 1.0,
        },
        clock: FailureClock::Calendar,
    });
    assert_eq!(field, "breakdown.mttr");
    let mut src = station("S", StationKind::Source, 0.0);
    src.interval = Some(fixed(10.0));
    src.breakdown = Some(Breakdown {
        mtbf: fixed(10.0),
        mttr: fixed(1.0),
        clock: FailureClock::Operating,
    });
    assert_eq!(src.check().unwrap_err().0, "breakdown");
}

/// Mean and 99% confidence half-width of `xs` by 20 batch means (Student t, 19 degrees of
/// freedom): the batches of a long run are nearly independent where single waits are not.
fn batch_ci(xs: &[f64]) -> (f64, f64) {
    const BATCHES: usize = 20;
    const T_99_19: f64 = 2.861;
    let per = xs.len() / BATCHES;
    let means: Vec<f64> = (0..BATCHES)
        .map(|b| xs[b * per..(b + 1) * per].iter().sum::<f64>() / per as f64)
        .collect();
    let m = means.iter().sum::<f64>() / BATCHES as f64;
    let var = means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (BATCHES - 1) as f64;
    (m, T_99_19 * (var / BATCHES as f64).sqrt())
}

/// Per token, the time from its `from` event to its `to` event at the station or vehicle.
fn waits(r: &Report, from: &str, to: &str, at: &str) -> Vec<f64> {
    let mut start = std::collections::HashMap::new();
    let mut out = Vec::new();
    for e in &r.log {
        let Some(tok) = e.token else { continue };
        if e.event == from && (e.station == at || at.is_empty()) {
            start.insert(tok, e.time);
        } else if e.event == to
            && (e.station == at || at.is_empty())
            && let Some(t0) = start.remove(&tok)
        {
            out.push(e.time - t0);
        }
    }
    out
}

#[test]
fn a_machine_fed_by_poisson_arrivals_with_exponential_service_agrees_with_m_m_1() {
    // Arrivals 40 s apart on average, service 20 s on average, both exponential, vehicles
    // that take no time: the machine is an M/M/1 queue with rho = 0.5, Wq = rho / (mu -
    // lambda) = 20 s and Lq = rho^2 / (1 - rho) = 0.5.
    let mut a = station("A", StationKind::Source, 0.0);
    a.interval = Some(Dist::Exponential { mean: 40.0 });
    let mut m = station("M", StationKind::Machine, 0.0);
    m.process = Some(Dist::Exponential { mean: 20.0 });
    let (model, mut t) = source_machine_sink(a, m);
    let until = 2.0e6;
    let r = simulate(&model, &mut t, &mut NearestIdle, until, 11, true);
    let wq = waits(&r, "unload", "process", "M");
    assert!(wq.len() > 45_000, "{}", wq.len());
    let (mean, half) = batch_ci(&wq);
    eprintln!(
        "M/M/1: Wq {mean:.2} +- {half:.2} s (theory 20), Lq {:.4} (0.5)",
        r.stations[1].queue_mean
    );
    assert!((mean - 20.0).abs() < half, "Wq {mean} +- {half} misses 20");
    assert!(half < 2.0, "a useful interval: {half}");
    // Lq, and Little's law between the time average and the waits.
    let lq = r.stations[1].queue_mean;
    let lambda = wq.len() as f64 / until;
    assert!((lq - 0.5).abs() < 0.5 * half / 20.0 + 0.01, "Lq {lq}");
    assert!(
        (lq - lambda * mean).abs() < 0.01 * lq,
        "Little: {lq} against {}",
        lambda * mean
    );
}

#[test]
fn earliest_completion_gives_short_jobs_non_preemptive_priority_as_cobham_says() {
    // One vehicle; short jobs A1 -> B1 (10 s: loading and unloading) every 60 s, long ones
    // A2 -> B2 (50 s: 40 s more driving) every 200 s, both Poisson. `earliest` always takes
    // a waiting short job first: non-preemptive priority. Cobham: W0 = sum lambda S^2 / 2 =
    // (100 / 60 + 2500 / 200) / 2 = 7.083 s, rho1 = 1/6, rho = 5/12, so short jobs wait
    // W0 / (1 - rho1) = 8.50 s and long ones W0 / ((1 - rho1) (1 - rho)) = 14.57 s. Oldest
    // first (`nearest` here) gives both Pollaczek-Khinchine's W0 / (1 - rho) = 12.14 s.
    struct Priority;
    impl Travel for Priority {
        fn time(&mut self, _: usize, _: DVec3, to: DVec3) -> Result<f64, TravelError> {
            Ok(if to.x == 3.0 { 40.0 } else { 0.0 })
        }
    }
    let source = |name: &str, x: f64, mean: f64| {
        let mut s = station(name, StationKind::Source, x);
        s.interval = Some(Dist::Exponential { mean });
        s
    };
    let stations = vec![
        source("A1", 0.0, 60.0),
        source("A2", 1.0, 200.0),
        station("B1", StationKind::Sink, 2.0),
        station("B2", StationKind::Sink, 3.0),
    ];
    let conn = |from: &str, to: &str| Connection {
        from: from.into(),
        to: to.into(),
        vehicles: vec!["fl".into()],
    };
    let fl = SimVehicle {
        load_time: 5.0,
        unload_time: 5.0,
        ..vehicle("fl", 0.0)
    };
    let model = Model::new(stations, vec![conn("A1", "B1"), conn("A2", "B2")], vec![fl]).unwrap();
    let w0 = (100.0 / 60.0 + 2500.0 / 200.0) / 2.0;
    let (rho1, rho) = (10.0 / 60.0, 10.0 / 60.0 + 50.0 / 200.0);
    let policies: [(&mut dyn Policy, [f64; 2]); 2] = [
        (
            &mut EarliestCompletion,
            [w0 / (1.0 - rho1), w0 / ((1.0 - rho1) * (1.0 - rho))],
        ),
        (&mut NearestIdle, [w0 / (1.0 - rho); 2]),
    ];
    for (policy, theory) in policies {
        let r = simulate(&model, &mut Priority, policy, 3.0e6, 5, true);
        for (class, sink) in ["B1", "B2"].iter().enumerate() {
            // Creation to assignment, for the tokens delivered to this sink.
            let delivered: std::collections::HashSet<usize> = r
                .log
                .iter()
                .filter(|e| e.event == "unload" && e.station == *sink)
                .filter_map(|e| e.token)
                .collect();
            let mut created = std::collections::HashMap::new();
            let mut w = Vec::new();
            for e in &r.log {
                match (e.event.as_str(), e.token) {
                    ("create", Some(t)) => {
                        created.insert(t, e.time);
                    }
                    ("assign", Some(t)) if delivered.contains(&t) => w.push(e.time - created[&t]),
                    _ => {}
                }
            }
            let (mean, half) = batch_ci(&w);
            eprintln!(
                "class {sink}: W {mean:.2} +- {half:.2} s (theory {:.2})",
                theory[class]
            );
            assert!(
                (mean - theory[class]).abs() < half,
                "{sink}: {mean} +- {half} misses {}",
                theory[class]
            );
            assert!(half < 0.1 * theory[class], "a useful interval: {half}");
        }
    }
}
