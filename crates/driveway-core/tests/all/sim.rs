//! The material-flow simulation: a hand-calculable case, determinism, n-to-n invariants and
//! the demo factory's scenario on real paths.

use driveway_core::sim::{
    Connection, Dist, EarliestCompletion, Fifo, Model, NearestIdle, Policy, SimVehicle, Simulation,
    Station, StationKind, Travel, TravelError, simulate,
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
    }
}

fn vehicle(name: &str, x: f64) -> SimVehicle {
    SimVehicle {
        name: name.into(),
        home: DVec3::new(x, 0.0, 0.0),
        load_time: 5.0,
        unload_time: 5.0,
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
            .map(|i| vehicle(&format!("v{i}"), rng.next_f64() * 80.0))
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
        // Per vehicle, jobs alternate: assign, then unload or failed, never two assigns.
        for v in &model.vehicles {
            let mut holding = false;
            for e in r.log.iter().filter(|e| e.vehicle == v.name) {
                match e.event.as_str() {
                    "assign" => {
                        prop_assert!(!holding, "{} took a second job at {}", v.name, e.time);
                        holding = true;
                    }
                    "unload" | "failed" => holding = false,
                    _ => {}
                }
            }
        }
        prop_assert_eq!(r.tokens_created, r.tokens_delivered + r.tokens_in_system + r.tokens_failed,
            "created = delivered + in system + reported failed");
        prop_assert_eq!(r.tokens_failed as usize, r.failures.len());
        for v in &r.vehicles {
            prop_assert!(v.utilisation >= 0.0 && v.utilisation <= 1.0 + 1e-9);
            let sum = v.loaded_s + v.empty_s + v.loading_unloading_s + v.waiting_s + v.idle_s;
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
