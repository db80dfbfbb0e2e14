//! Traffic in the simulation, checked from the outside: the trajectories a run writes are
//! read back, and at fine time steps every pair of footprints is tested for overlap with
//! separating axes over their corners (not the planner's own sweep code).

use crate::common::*;
use driveway_core::scene::Layout;
use driveway_core::sim::{Model, NearestIdle, Report, Simulation, TrajectoryRow};
use driveway_core::transport::PathTravel;
use driveway_core::voxel::Resolution;
use glam::{DVec2, DVec3};
use proptest::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

/// A floor of quads (x0, z0, x1, z1) and the layout text after the floor object.
fn layout(name: &str, quads: &[[f64; 4]], rest: &str) -> Layout {
    let dir = scratch(name);
    write(&dir, "floor.obj", floor_obj(quads));
    let text =
        format!("[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n{rest}");
    Layout::load(&write(&dir, "plant.toml", text)).unwrap()
}

fn run(l: &Layout, until: f64, traffic: bool, seed: u64) -> (Report, Vec<TrajectoryRow>) {
    let (mut travel, vehicles) = PathTravel::new(l, Resolution::Cell(0.1)).unwrap();
    let mut model = Model::new(l.stations.clone(), l.connections.clone(), vehicles).unwrap();
    model.traffic = traffic;
    model.record_trajectories = true;
    let mut sim = Simulation::new(Arc::new(model), seed, false);
    sim.advance(&mut travel, &mut NearestIdle, until);
    (sim.report(), sim.trajectories())
}

/// Footprint (length, width) and height of each vehicle of the layout.
fn bodies(l: &Layout) -> HashMap<String, (f64, f64, f64)> {
    l.vehicles
        .iter()
        .map(|v| {
            let c = v.vehicle_class();
            (
                v.name.clone(),
                (c.length as f64, c.width as f64, c.height as f64),
            )
        })
        .collect()
}

/// Pose of a vehicle at `t` from its rows: linear between consecutive rows.
fn pose(rows: &[&TrajectoryRow], t: f64) -> Option<(DVec3, f64)> {
    let i = rows.iter().rposition(|r| r.time_s <= t)?;
    let a = rows[i];
    let p = |r: &TrajectoryRow| DVec3::new(r.x, r.y, r.z);
    match rows.get(i + 1) {
        Some(b) if b.time_s > a.time_s => {
            let f = (t - a.time_s) / (b.time_s - a.time_s);
            Some((p(a).lerp(p(b), f), a.heading_deg))
        }
        _ => Some((p(a), a.heading_deg)),
    }
}

fn corners(c: DVec3, heading_deg: f64, (l, w): (f64, f64)) -> [DVec2; 4] {
    let u = DVec2::from_angle(heading_deg.to_radians());
    let v = u.perp();
    let c = DVec2::new(c.x, c.z);
    [
        c + u * l / 2.0 + v * w / 2.0,
        c + u * l / 2.0 - v * w / 2.0,
        c - u * l / 2.0 - v * w / 2.0,
        c - u * l / 2.0 + v * w / 2.0,
    ]
}

/// Whether two convex quads overlap with some depth (touching does not count).
fn quads_overlap(a: &[DVec2; 4], b: &[DVec2; 4]) -> bool {
    let axes = [a[1] - a[0], a[2] - a[1], b[1] - b[0], b[2] - b[1]];
    axes.iter().all(|n| {
        let n = n.perp().normalize();
        let span = |q: &[DVec2; 4]| {
            q.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                (lo.min(p.dot(n)), hi.max(p.dot(n)))
            })
        };
        let (a0, a1) = span(a);
        let (b0, b1) = span(b);
        a0 < b1 - 1e-6 && b0 < a1 - 1e-6
    })
}

/// The first overlap of two footprints on one floor, every `step` seconds up to `until`.
fn first_overlap(
    rows: &[TrajectoryRow],
    bodies: &HashMap<String, (f64, f64, f64)>,
    until: f64,
    step: f64,
) -> Option<String> {
    let mut by: HashMap<&str, Vec<&TrajectoryRow>> = HashMap::new();
    for r in rows {
        by.entry(r.vehicle.as_str()).or_default().push(r);
    }
    let names: Vec<&str> = by.keys().copied().collect();
    let mut t = 0.0;
    while t <= until {
        for (i, a) in names.iter().enumerate() {
            for b in &names[i + 1..] {
                let (Some((pa, ha)), Some((pb, hb))) = (pose(&by[a], t), pose(&by[b], t)) else {
                    continue;
                };
                let (ba, bb) = (bodies[*a], bodies[*b]);
                if (pa.y - pb.y).abs() >= ba.2.max(bb.2) {
                    continue;
                }
                if quads_overlap(
                    &corners(pa, ha, (ba.0, ba.1)),
                    &corners(pb, hb, (bb.0, bb.1)),
                ) {
                    return Some(format!(
                        "{a} at {pa} and {b} at {pb} overlap at t = {t:.2} s"
                    ));
                }
            }
        }
        t += step;
    }
    None
}

/// Two 10 x 10 m halls joined by a 12 m corridor 2.2 m wide: one forklift at a time.
fn two_halls(name: &str, extra: &str) -> Layout {
    let quads = [
        [0.0, 0.0, 10.0, 10.0],
        [10.0, 3.9, 22.0, 6.1],
        [22.0, 0.0, 32.0, 10.0],
    ];
    let st = |n: &str, kind: &str, x: f64, z: f64, more: &str| {
        format!(
            "[[station]]\nname = \"{n}\"\nkind = \"{kind}\"\nposition = [{x}, 0.0, {z}]\n{more}\n"
        )
    };
    let every = "[station.interval]\ndist = \"fixed\"\nvalue = 120.0\n";
    let fl = |n: &str, x: f64, z: f64| {
        format!(
            "[[vehicle]]\nname = \"{n}\"\nclass = \"forklift\"\nhome = [{x}, 0.0, {z}]\nload_time = 5.0\nunload_time = 5.0\n\n"
        )
    };
    let conn = |a: &str, b: &str, v: &str| {
        format!("[[connection]]\nfrom = \"{a}\"\nto = \"{b}\"\nvehicles = [\"{v}\"]\n\n")
    };
    let text = fl("east_bound", 3.0, 8.0)
        + &fl("west_bound", 29.0, 2.0)
        + &st("west_in", "source", 2.5, 2.5, every)
        + &st("east_out", "sink", 29.5, 7.5, "")
        + &st("east_in", "source", 29.5, 2.5, every)
        + &st("west_out", "sink", 2.5, 7.5, "")
        + &conn("west_in", "east_out", "east_bound")
        + &conn("east_in", "west_out", "west_bound")
        + extra;
    layout(name, &quads, &text)
}

#[test]
fn the_checker_sees_a_head_on_crossing_and_passes_vehicles_a_floor_apart() {
    let row = |t: f64, v: &str, x: f64, y: f64, h: f64| TrajectoryRow {
        time_s: t,
        vehicle: v.into(),
        x,
        y,
        z: 0.0,
        heading_deg: h,
    };
    let b: HashMap<String, (f64, f64, f64)> = [
        ("a".to_string(), (2.0, 1.0, 2.0)),
        ("b".to_string(), (2.0, 1.0, 2.0)),
    ]
    .into();
    let rows = vec![
        row(0.0, "a", 0.0, 0.0, 0.0),
        row(10.0, "a", 20.0, 0.0, 0.0),
        row(0.0, "b", 20.0, 0.0, 180.0),
        row(10.0, "b", 0.0, 0.0, 180.0),
    ];
    let hit = first_overlap(&rows, &b, 10.0, 0.05).expect("they meet");
    assert!(hit.contains("t = 4.5") || hit.contains("t = 4.6"), "{hit}");
    let apart: Vec<TrajectoryRow> = rows
        .iter()
        .cloned()
        .map(|mut r| {
            if r.vehicle == "b" {
                r.y = 2.0;
            }
            r
        })
        .collect();
    assert_eq!(first_overlap(&apart, &b, 10.0, 0.05), None);
    // Side by side 1.01 m apart (widths 1 m): clear; turned across each other: not.
    let side = vec![row(0.0, "a", 0.0, 0.0, 0.0), row(0.0, "b", 0.0, 0.0, 0.0)];
    let mut side = side;
    side[1].z = 1.01;
    assert_eq!(first_overlap(&side, &b, 1.0, 0.5), None);
    side[1].heading_deg = 90.0;
    assert!(first_overlap(&side, &b, 1.0, 0.5).is_some());
}

#[test]
fn two_forklifts_head_on_through_a_one_lane_corridor_wait_and_never_touch() {
    let l = two_halls("traffic-head-on", "");
    let until = 3600.0;
    let (r, rows) = run(&l, until, true, 1);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    assert!(rows.len() > 100, "{} rows", rows.len());
    assert_eq!(first_overlap(&rows, &bodies(&l), until, 0.05), None);
    // Both lines deliver all but the last token; someone waited at the corridor.
    for c in &r.connections {
        assert!(c.jobs >= 28, "{c:?}");
    }
    assert!(r.traffic && r.traffic_conflicts > 0, "{r:?}");
    let waited: f64 = r.vehicles.iter().map(|v| v.traffic_wait_s).sum();
    assert!(waited > 1.0, "{:?}", r.vehicles);
    // The trajectory has a row at each start and end of a motion and of a wait, headings
    // are the direction of travel.
    for w in rows.windows(2).filter(|w| w[0].vehicle == w[1].vehicle) {
        assert!(w[1].time_s >= w[0].time_s - 1e-9);
        let (dx, dz) = (w[1].x - w[0].x, w[1].z - w[0].z);
        if dx.hypot(dz) > 1e-3 {
            let h = dz.atan2(dx).to_degrees();
            let diff = (h - w[0].heading_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(diff.abs() < 0.5, "{:?} -> {:?}", w[0], w[1]);
        }
    }
    // Without traffic the same run has no waits, and they drive through each other.
    let (off, _) = run(&l, until, false, 1);
    assert!(!off.traffic && off.vehicles.iter().all(|v| v.traffic_wait_s == 0.0));
    let mean = |r: &Report| {
        r.connections
            .iter()
            .map(|c| c.transport_mean_s)
            .sum::<f64>()
    };
    assert!(mean(&r) > mean(&off), "waits make transport slower");
}

#[test]
fn a_vehicle_parked_in_the_corridor_moves_aside_and_a_deadlock_fails_with_names() {
    // An idle AGV parked in the middle of the corridor: it moves out of the way.
    let agv = "[[vehicle]]\nname = \"agv_1\"\nclass = \"agv\"\nhome = [16.0, 0.0, 5.0]\n\n";
    let l = two_halls("traffic-aside", agv);
    let (r, rows) = run(&l, 1800.0, true, 2);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    assert_eq!(first_overlap(&rows, &bodies(&l), 1800.0, 0.05), None);
    let agv_rows: Vec<_> = rows.iter().filter(|r| r.vehicle == "agv_1").collect();
    assert!(
        agv_rows.iter().any(|r| (r.x - 16.0).abs() > 3.0),
        "the AGV moved aside"
    );
    // A forklift parked for good mid-corridor (its home, and no other floor to go to, as
    // a one-cell-wide dead end leaves it nowhere): the forklift behind fails, named.
    let quads = [[0.0, 0.0, 10.0, 10.0], [10.0, 3.9, 22.0, 6.1]];
    let text = "[[vehicle]]\nname = \"stuck\"\nclass = \"forklift\"\nhome = [20.0, 0.0, 5.0]\n\n\
                [[vehicle]]\nname = \"mover\"\nclass = \"forklift\"\nhome = [2.5, 0.0, 8.5]\n\n\
                [[station]]\nname = \"a\"\nkind = \"source\"\nposition = [2.0, 0.0, 2.0]\ntimes = [10.0]\n\n\
                [[station]]\nname = \"b\"\nkind = \"sink\"\nposition = [21.0, 0.0, 5.0]\n\n\
                [[connection]]\nfrom = \"a\"\nto = \"b\"\nvehicles = [\"mover\"]\n";
    let l = layout("traffic-dead-end", &quads, text);
    let (r, rows) = run(&l, 600.0, true, 3);
    assert_eq!(first_overlap(&rows, &bodies(&l), 600.0, 0.05), None);
    assert_eq!(r.failures.len(), 1, "{:?}", r.failures);
    let why = &r.failures[0].reason;
    assert!(
        why.contains("mover") && why.contains("stuck") && why.contains(','),
        "{why}"
    );
    assert_eq!(r.tokens_failed, 1);
}

/// Two 10 x 10 m halls joined by two 2.2 m corridors, south (z 0.5-2.7) and north
/// (z 7.3-9.5); `loader` loads for 200 s at a station in the south corridor while `mover`
/// carries a token from the west hall's south side to the east hall's.
fn two_corridors(name: &str) -> Layout {
    let quads = [
        [0.0, 0.0, 10.0, 10.0],
        [10.0, 0.5, 22.0, 2.7],
        [10.0, 7.3, 22.0, 9.5],
        [22.0, 0.0, 32.0, 10.0],
    ];
    let text = "[[vehicle]]\nname = \"loader\"\nclass = \"forklift\"\nhome = [6.0, 0.0, 5.0]\nload_time = 200.0\nunload_time = 5.0\n\n\
                [[vehicle]]\nname = \"mover\"\nclass = \"forklift\"\nhome = [2.5, 0.0, 8.5]\nload_time = 5.0\nunload_time = 5.0\n\n\
                [[station]]\nname = \"corridor_shelf\"\nkind = \"source\"\nposition = [16.0, 0.0, 1.6]\ntimes = [0.0]\n\n\
                [[station]]\nname = \"east_bay\"\nkind = \"sink\"\nposition = [29.0, 0.0, 8.0]\n\n\
                [[station]]\nname = \"west_in\"\nkind = \"source\"\nposition = [2.0, 0.0, 1.6]\ntimes = [30.0]\n\n\
                [[station]]\nname = \"east_out\"\nkind = \"sink\"\nposition = [30.0, 0.0, 1.6]\n\n\
                [[connection]]\nfrom = \"corridor_shelf\"\nto = \"east_bay\"\nvehicles = [\"loader\"]\n\n\
                [[connection]]\nfrom = \"west_in\"\nto = \"east_out\"\nvehicles = [\"mover\"]\n";
    layout(name, &quads, text)
}

#[test]
fn a_drive_goes_round_a_vehicle_working_in_its_way_by_the_other_corridor() {
    let l = two_corridors("traffic-round");
    let until = 900.0;
    let (r, rows) = run(&l, until, true, 1);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    assert_eq!(first_overlap(&rows, &bodies(&l), until, 0.05), None);
    assert_eq!(r.tokens_delivered, 2, "{r:?}");
    assert!(r.traffic_detours >= 1, "{r:?}");
    // The mover crossed by the north corridor while the loader stood in the south one, and
    // was delivered long before the loader's 200 s of loading ended.
    // A motion of the mover past the corridors' middle (x = 16) north of z = 7.
    let by_north = |rows: &[TrajectoryRow]| {
        let mover: Vec<_> = rows.iter().filter(|r| r.vehicle == "mover").collect();
        mover.windows(2).any(|w| {
            w[0].z > 7.0 && w[1].z > 7.0 && w[0].x.min(w[1].x) < 16.0 && w[0].x.max(w[1].x) > 16.0
        })
    };
    assert!(by_north(&rows), "{rows:?}");
    let c = r
        .connections
        .iter()
        .find(|c| c.from == "west_in")
        .expect("the mover's line");
    assert!(c.transport_mean_s < 60.0, "{c:?}");
    // Driving as if alone (traffic off), the mover takes the south corridor.
    let (off, off_rows) = run(&l, until, false, 1);
    assert_eq!(off.traffic_detours, 0);
    assert!(!by_north(&off_rows), "{off_rows:?}");
}

#[test]
fn a_way_round_discs_keeps_clear_of_them_or_is_refused() {
    use driveway_core::sim::Travel;
    let l = two_corridors("traffic-round-path");
    let (mut travel, _) = PathTravel::new(&l, Resolution::Cell(0.1)).unwrap();
    let mover = l.vehicles.iter().position(|v| v.name == "mover").unwrap();
    let (from, to) = (DVec3::new(2.0, 0.0, 1.6), DVec3::new(30.0, 0.0, 1.6));
    let straight = travel.route(mover, from, to).unwrap();
    assert!(straight.points.iter().all(|p| p.z < 3.0), "south corridor");
    let disc = (DVec3::new(16.0, 0.0, 1.6), 2.0);
    let way = travel
        .detour(mover, from, to, &[disc], 120.0)
        .expect("north");
    // Its own check: every segment's closest point to the disc's centre.
    for w in way.points.windows(2) {
        let d = w[1] - w[0];
        let t = ((disc.0 - w[0]).dot(d) / d.length_squared().max(1e-12)).clamp(0.0, 1.0);
        let q = w[0] + d * t;
        assert!(
            q.distance(disc.0) >= disc.1,
            "{:?} passes at {}",
            w,
            q.distance(disc.0)
        );
    }
    assert!(way.points.iter().any(|p| p.z > 7.0));
    let length: f64 = way.points.windows(2).map(|w| w[0].distance(w[1])).sum();
    let speed = l.vehicles[mover].vehicle_class().speed as f64;
    assert!((way.times.last().unwrap() - length / speed).abs() < 1e-6);
    // Not within 10 s; and with both corridors shut there is no way.
    assert!(travel.detour(mover, from, to, &[disc], 10.0).is_none());
    let north = (DVec3::new(16.0, 0.0, 8.4), 2.0);
    assert!(
        travel
            .detour(mover, from, to, &[disc, north], 600.0)
            .is_none()
    );
}

/// A 30 x 20 m hall split by a wall with two 2.4 m gaps, two lines crossing it.
fn random_plant(name: &str, pts: &[(f64, f64)], fleet: usize) -> Layout {
    let quads = [
        [0.0, 0.0, 14.0, 20.0],
        [14.0, 3.0, 16.0, 5.4],
        [14.0, 14.0, 16.0, 16.4],
        [16.0, 0.0, 30.0, 20.0],
    ];
    let mut text = String::new();
    let names: Vec<String> = (0..fleet).map(|i| format!("v{i}")).collect();
    for (i, n) in names.iter().enumerate() {
        let class = if i % 3 == 2 { "agv" } else { "forklift" };
        let (x, z) = (2.0 + 3.0 * i as f64, 18.5);
        text += &format!(
            "[[vehicle]]\nname = \"{n}\"\nclass = \"{class}\"\nhome = [{x}, 0.0, {z}]\nload_time = 5.0\nunload_time = 5.0\n\n"
        );
    }
    let list = names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ");
    for (k, &(x, z)) in pts.iter().enumerate() {
        let (kind, more) = if k % 2 == 0 {
            (
                "source",
                "[station.interval]\ndist = \"exponential\"\nmean = 90.0\n",
            )
        } else {
            ("sink", "")
        };
        // Sources in the west half, sinks in the east.
        let x = if k % 2 == 0 {
            1.5 + x * 11.0
        } else {
            17.5 + x * 11.0
        };
        let z = 1.5 + z * 15.0;
        text += &format!(
            "[[station]]\nname = \"s{k}\"\nkind = \"{kind}\"\nposition = [{x}, 0.0, {z}]\n{more}\n"
        );
    }
    for k in (0..pts.len()).step_by(2) {
        text += &format!(
            "[[connection]]\nfrom = \"s{k}\"\nto = \"s{}\"\nvehicles = [{list}]\n\n",
            k + 1
        );
    }
    layout(name, &quads, &text)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10, ..ProptestConfig::default() })]

    #[test]
    fn random_fleets_never_overlap_and_every_token_is_accounted_for(
        pts in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0), 4),
        fleet in 2usize..5,
        seed in any::<u64>(),
    ) {
        let l = random_plant("traffic-random", &pts, fleet);
        let until = 1800.0;
        let (r, rows) = run(&l, until, true, seed);
        prop_assert_eq!(first_overlap(&rows, &bodies(&l), until, 0.1), None);
        prop_assert_eq!(r.tokens_created, r.tokens_delivered + r.tokens_in_system + r.tokens_failed);
        for f in &r.failures {
            prop_assert!(!f.reason.is_empty());
        }
        let delivered: u64 = r.connections.iter().map(|c| c.jobs).sum();
        prop_assert!(delivered > 0, "{:?}", r);
    }
}

#[test]
fn a_hanging_crane_meets_only_vehicles_whose_heights_reach_its_body() {
    use driveway_core::sim::{Body, share_height};
    let body = |height: f64, hangs: bool| Body {
        length: 1.0,
        width: 1.0,
        height,
        hangs,
    };
    let crane = body(1.5, true);
    let forklift = body(2.1, false);
    // The crane under a rail at 3.3 m takes up 1.8 to 3.3 m.
    assert!(
        !share_height(&crane, 3.3, &forklift, [4.0, 4.0]),
        "floor above"
    );
    assert!(
        share_height(&crane, 3.3, &forklift, [0.0, 0.0]),
        "its mast reaches 2.1 m"
    );
    assert!(
        share_height(&forklift, 0.0, &crane, [3.3, 3.3]),
        "either way round"
    );
    assert!(
        !share_height(&crane, 3.3, &body(1.7, false), [0.0, 0.0]),
        "a walker passes under"
    );
    assert!(
        share_height(&crane, 3.3, &forklift, [0.0, 4.0]),
        "a motion up a ramp"
    );
    // Standing vehicles keep the rule of the taller one's height.
    assert!(share_height(&forklift, 0.0, &forklift, [2.0, 2.0]));
    assert!(!share_height(&forklift, 0.0, &forklift, [2.1, 2.1]));
}
