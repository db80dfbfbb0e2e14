//! Traffic zones: forbidden areas keep the vehicles they name off their cells, checked with
//! geometry alone (distances of the surface and of the path to the zone's box).

use crate::common::*;
use driveway_core::path::{NavGraph, PathResult};
use driveway_core::pipeline::plan_class;
use driveway_core::scene::{Layout, Scene};
use driveway_core::zone::Zone;
use glam::DVec3;
use std::path::Path;

/// A 20 x 10 m floor, an AGV and a worker at (2, 0, 5), and `zone`.
fn hall(name: &str, zone: &str) -> (Scene, Layout) {
    let dir = scratch(name);
    write(
        &dir,
        "floor.obj",
        "o floor\nv 0 0 0\nv 20 0 0\nv 20 0 10\nv 0 0 10\nf 1 3 2\nf 1 4 3\n",
    );
    let text = format!(
        "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n\
         [[vehicle]]\nname = \"agv_1\"\nclass = \"agv\"\nhome = [2.0, 0.0, 5.0]\n\n\
         [[vehicle]]\nname = \"walker\"\nclass = \"worker\"\nhome = [2.0, 0.0, 5.0]\n\n{zone}"
    );
    let path = write(&dir, "plant.toml", text);
    (Scene::load(&path).unwrap(), Layout::load(&path).unwrap())
}

/// Horizontal distance from `p` to the box's (x, z) rectangle (0 inside).
fn to_box(p: DVec3, lo: [f64; 2], hi: [f64; 2]) -> f64 {
    let dx = (lo[0] - p.x).max(p.x - hi[0]).max(0.0);
    let dz = (lo[1] - p.z).max(p.z - hi[1]).max(0.0);
    dx.hypot(dz)
}

fn route(scene: &Scene, layout: &Layout, vehicle: &str, to: DVec3) -> (Vec<DVec3>, Vec<DVec3>) {
    let (cells, r) = query(scene, layout, vehicle, None, to);
    (cells, r.points)
}

/// The reached cells of `vehicle` and its path from `from` (default: its home) to `to`.
fn query(
    scene: &Scene,
    layout: &Layout,
    vehicle: &str,
    from: Option<DVec3>,
    to: DVec3,
) -> (Vec<DVec3>, PathResult) {
    let v = layout.vehicles.iter().find(|v| v.name == vehicle).unwrap();
    let class = layout.class_of(v);
    let vox = voxels(scene, 0.1, false);
    let home = DVec3::from(v.home.unwrap());
    let p = plan_class(&vox, &class, home).unwrap();
    let r = NavGraph::build(&vox, &p.rects).find_path(&vox, &p.surface, from.unwrap_or(home), to);
    (reached_points(&vox, &p), r)
}

/// A floor of the given quads (x0, z0, x1, z1), an AGV at `home`, and `zones`.
fn floors(name: &str, quads: &[[f64; 4]], home: [f64; 2], zones: &str) -> (Scene, Layout) {
    let dir = scratch(name);
    write(&dir, "floor.obj", floor_obj(quads));
    let text = format!(
        "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n\
         [[vehicle]]\nname = \"agv_1\"\nclass = \"agv\"\nhome = [{}, 0.0, {}]\n\n{zones}",
        home[0], home[1]
    );
    let path = write(&dir, "plant.toml", text);
    (Scene::load(&path).unwrap(), Layout::load(&path).unwrap())
}

/// Every sample of the path deeper than `margin` inside a one-way zone moves with its
/// direction (or across it), by the zones' own boxes: not the planner's cells. "Across"
/// within the rule's own tolerance (`LaneRule::allows`: an upstream part of 1e-4 of the
/// move, a 0.006° turn): a query straight across a lane between two points 2.6e-5 m apart
/// upstream over 15 m is a move across it.
fn against_one_way(path: &[DVec3], zones: &[Zone], margin: f64) -> Option<String> {
    for w in path.windows(2) {
        let dxz = glam::DVec2::new(w[1].x - w[0].x, w[1].z - w[0].z);
        let n = (dxz.length() / 0.02).ceil().max(1.0) as usize;
        for k in 0..n {
            let p = w[0].lerp(w[1], (k as f64 + 0.5) / n as f64);
            for z in zones {
                let (Some(dir), Some(lo), Some(hi)) = (z.direction, z.min, z.max) else {
                    continue;
                };
                let deep = p.x > lo[0] + margin
                    && p.x < hi[0] - margin
                    && p.z > lo[2] + margin
                    && p.z < hi[2] - margin;
                if deep && dxz.dot(glam::DVec2::from(dir)) < -1e-4 * dxz.length() {
                    return Some(format!("{} -> {} against '{}' at {p}", w[0], w[1], z.name));
                }
            }
        }
    }
    None
}

fn one_way(name: &str, x: [f64; 2], z: [f64; 2], dir: [f64; 2]) -> String {
    format!(
        "[[zone]]\nname = \"{name}\"\nmin = [{}, -1.0, {}]\nmax = [{}, 3.0, {}]\ndirection = [{}, {}]\n\n",
        x[0], z[0], x[1], z[1], dir[0], dir[1]
    )
}

/// A 20 x 20 m ring aisle round a 12 x 12 m hole, one-way clockwise seen from above
/// (+x along the south side, then +z, -x, -z) in four zones that meet like a pinwheel.
fn ring(name: &str) -> (Scene, Layout) {
    let quads = [
        [0.0, 0.0, 20.0, 4.0],
        [16.0, 4.0, 20.0, 20.0],
        [0.0, 16.0, 16.0, 20.0],
        [0.0, 4.0, 4.0, 16.0],
    ];
    let zones = one_way("south", [0.0, 16.0], [0.0, 4.0], [1.0, 0.0])
        + &one_way("east", [16.0, 20.0], [0.0, 16.0], [0.0, 1.0])
        + &one_way("north", [4.0, 20.0], [16.0, 20.0], [-1.0, 0.0])
        + &one_way("west", [0.0, 4.0], [4.0, 20.0], [0.0, -1.0]);
    floors(name, &quads, [10.0, 2.0], &zones)
}

#[test]
fn a_one_way_ring_sends_the_agv_the_long_way_round() {
    let (scene, layout) = ring("zone-ring");
    // 4 m west along the south side, against its direction: round the ring instead.
    let (_, r) = query(&scene, &layout, "agv_1", None, d(6.0, 0.0, 2.0));
    assert!(r.found, "{:?}", r.reason);
    assert!(r.length_m > 40.0, "the long way: {} m", r.length_m);
    assert_eq!(against_one_way(&r.points, &layout.zones, 0.15), None);
    assert!(
        r.points.iter().any(|p| p.z > 16.0),
        "through the north side"
    );
    // With the flow it is the short way, and time is length over speed.
    let (_, r) = query(&scene, &layout, "agv_1", None, d(14.0, 0.0, 2.0));
    assert!(
        r.found && (r.length_m - 4.0).abs() < 0.05,
        "{} m",
        r.length_m
    );
    assert!((r.time_s - r.length_m / 1.0).abs() < 1e-6);
    // Every pair of places round the ring, each against the rules by the zones' boxes.
    let places = [
        d(2.0, 0.0, 2.0),
        d(10.0, 0.0, 2.5),
        d(18.0, 0.0, 3.0),
        d(18.0, 0.0, 10.0),
        d(17.5, 0.0, 18.0),
        d(10.0, 0.0, 18.0),
        d(2.0, 0.0, 17.0),
        d(2.5, 0.0, 10.0),
    ];
    for &a in &places {
        for &b in &places {
            let (_, r) = query(&scene, &layout, "agv_1", Some(a), b);
            assert!(r.found, "{a} -> {b}: {:?}", r.reason);
            assert_eq!(
                against_one_way(&r.points, &layout.zones, 0.15),
                None,
                "{a} -> {b}"
            );
        }
    }
}

#[test]
fn a_goal_behind_a_one_way_aisle_is_not_found_and_the_reason_names_it() {
    // A 20 x 4 m corridor, one-way +x between x 6 and 14: from x = 18 back to x = 2 no way.
    let zones = one_way("gate", [6.0, 14.0], [-1.0, 5.0], [1.0, 0.0]);
    let (scene, layout) = floors(
        "zone-dead-end",
        &[[0.0, 0.0, 20.0, 4.0]],
        [2.0, 2.0],
        &zones,
    );
    let (_, r) = query(
        &scene,
        &layout,
        "agv_1",
        Some(d(18.0, 0.0, 2.0)),
        d(2.0, 0.0, 2.0),
    );
    assert!(!r.found);
    let why = r.reason.unwrap().to_string();
    assert!(
        why.contains("only against the one-way zone(s) 'gate'"),
        "{why}"
    );
    let (_, r) = query(&scene, &layout, "agv_1", None, d(18.0, 0.0, 2.0));
    assert!(r.found && (r.length_m - 16.0).abs() < 0.05, "{r:?}");
}

#[test]
fn a_speed_limit_is_counted_in_the_time_and_driven_round_when_that_is_faster() {
    let slow = |v: f64, z1: f64| {
        format!(
            "[[zone]]\nname = \"slow\"\nmin = [8.0, -1.0, -1.0]\nmax = [12.0, 3.0, {z1}]\nspeed_limit = {v}\n"
        )
    };
    // A 20 x 4 m corridor with 4 m at 0.5 m/s: the AGV (1 m/s) takes 12 s + 8 s.
    let (scene, layout) = floors(
        "zone-slow",
        &[[0.0, 0.0, 20.0, 4.0]],
        [2.0, 2.0],
        &slow(0.5, 5.0),
    );
    let (_, r) = query(&scene, &layout, "agv_1", None, d(18.0, 0.0, 2.0));
    assert!(r.found && (r.length_m - 16.0).abs() < 1e-3, "{r:?}");
    assert!((r.time_s - 20.0).abs() < 1e-3, "{} s", r.time_s);
    assert_eq!(r.times.len(), r.points.len());
    // The times are the distances over the speed of each piece.
    for (w, t) in r.points.windows(2).zip(r.times.windows(2)) {
        let mid = w[0].lerp(w[1], 0.5);
        let v = if (8.0..=12.0).contains(&mid.x) {
            0.5
        } else {
            1.0
        };
        assert!((t[1] - t[0] - w[0].distance(w[1]) / v).abs() < 1e-6);
    }
    // In a 20 x 10 m hall a crawl zone over z 0..7 is driven round on the north side.
    let (scene, layout) = floors(
        "zone-crawl",
        &[[0.0, 0.0, 20.0, 10.0]],
        [2.0, 3.0],
        &slow(0.1, 7.0),
    );
    let (_, r) = query(&scene, &layout, "agv_1", None, d(18.0, 0.0, 3.0));
    assert!(r.found);
    let through = 12.0 + 4.0 / 0.1;
    assert!(
        r.time_s < 0.6 * through,
        "{} s against {through} s straight",
        r.time_s
    );
    assert!(r.points.iter().any(|p| p.z > 7.0), "round the zone");
    let expect: f64 = r.points.windows(2).map(|w| w[0].distance(w[1])).sum();
    assert!((r.length_m - expect).abs() < 1e-9);
}

#[test]
fn a_forbidden_zone_keeps_the_agv_out_and_lets_the_worker_through() {
    let zone = "[[zone]]\nname = \"no_agv\"\nmin = [8.0, -1.0, -1.0]\nmax = [12.0, 3.0, 11.0]\n\
                forbidden = true\nvehicles = [\"agv\"]\n";
    let (scene, layout) = hall("zone-wall", zone);
    let goal = d(16.0, 0.0, 5.0);
    let (cells, path) = route(&scene, &layout, "agv_1", goal);
    let r = radius_of("agv");
    // No centre within the AGV's radius of the zone: its body stays out.
    assert!(
        cells
            .iter()
            .all(|q| to_box(*q, [8.0, -1.0], [12.0, 11.0]) >= r - 1e-3)
    );
    assert!(
        cells.iter().all(|q| q.x < 8.0),
        "the zone spans the hall: nothing beyond"
    );
    assert!(path.is_empty(), "no way through for the AGV");
    let (cells, path) = route(&scene, &layout, "walker", goal);
    assert!(
        cells.iter().any(|q| q.x > 12.0 && q.x < 13.0),
        "the worker crosses the zone"
    );
    assert!(!path.is_empty());
}

fn radius_of(class: &str) -> f64 {
    driveway_core::vehicle::Preset::parse(class)
        .unwrap()
        .class()
        .radius() as f64
}

#[test]
fn a_forbidden_box_is_driven_round_at_the_vehicles_radius() {
    // The zone covers z 0..6 of x 8..12: the AGV goes round through z 6..10.
    let zone = "[[zone]]\nname = \"keep_out\"\nmin = [8.0, -1.0, -1.0]\nmax = [12.0, 3.0, 6.0]\n\
                forbidden = true\n";
    let (scene, layout) = hall("zone-box", zone);
    let (_, path) = route(&scene, &layout, "agv_1", d(16.0, 0.0, 5.0));
    assert!(!path.is_empty(), "a way round");
    let r = radius_of("agv");
    // Every point of every segment, sampled every 5 cm.
    for w in path.windows(2) {
        let n = (w[0].distance(w[1]) / 0.05).ceil().max(1.0) as usize;
        for k in 0..=n {
            let p = w[0].lerp(w[1], k as f64 / n as f64);
            let dist = to_box(p, [8.0, -1.0], [12.0, 6.0]);
            assert!(dist >= r - 0.06, "{p} is {dist} m from the zone");
        }
    }
    assert!(
        path.iter().any(|p| p.z > 6.0 + r - 0.06),
        "round the north side"
    );
}

#[test]
fn bad_zones_are_refused_with_file_zone_field_and_line() {
    let head = "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\n\n[[vehicle]]\nname = \"agv_1\"\nclass = \"agv\"\n\n";
    for (zone, says) in [
        (
            "[[zone]]\nname = \"z\"\nmin = [5.0, 0.0, 0.0]\nmax = [5.0, 1.0, 1.0]\n",
            "[[zone]] \"z\" max: the box is empty: x from 5 to 5",
        ),
        (
            "[[zone]]\nname = \"z\"\nmin = [0.0, 0.0, 0.0]\nmax = [5.0, 1.0, 1.0]\ndirection = [0.0, 0.0]\n",
            "[[zone]] \"z\" direction",
        ),
        (
            "[[zone]]\nname = \"z\"\nmin = [0.0, 0.0, 0.0]\nmax = [5.0, 1.0, 1.0]\nspeed_limit = -1.0\n",
            "[[zone]] \"z\" speed_limit: -1 is not a speed",
        ),
        (
            "[[zone]]\nname = \"z\"\nmin = [0.0, 0.0, 0.0]\nmax = [5.0, 1.0, 1.0]\nvehicles = [\"agv_2\"]\n",
            "[[zone]] \"z\" vehicles: no vehicle or class is called 'agv_2'",
        ),
        (
            "[[zone]]\nname = \"z\"\npolygon = [[0.0, 0.0], [1.0, 0.0]]\ny = [0.0, 2.0]\n",
            "[[zone]] \"z\" polygon: 2 corners",
        ),
        (
            "[[zone]]\nname = \"z\"\n",
            "give either min and max, or polygon and y",
        ),
    ] {
        let e = Layout::parse(&format!("{head}{zone}"), Path::new("plant.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("plant.toml:9:") && e.contains(says),
            "{says}: {e}"
        );
    }
    // A polygon zone: an L of corners, inside and outside by the even-odd rule.
    let l = Layout::parse(
        "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\n\n[[zone]]\nname = \"l\"\npolygon = [[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [1.0, 1.0], [1.0, 4.0], [0.0, 4.0]]\ny = [-1.0, 3.0]\nforbidden = true\n",
        Path::new("plant.toml"),
    )
    .unwrap();
    let z = &l.zones[0];
    assert!(z.contains(d(0.5, 0.0, 3.0)) && z.contains(d(3.0, 0.0, 0.5)));
    assert!(!z.contains(d(2.0, 0.0, 2.0)) && !z.contains(d(0.5, 5.0, 0.5)));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    /// Random one-way zones in a 24 x 12 m hall, random queries: a path found never moves
    /// against the zone (by its box), its time is its length at the AGV's speed; none found
    /// only when the zone spans the hall and the goal lies upstream.
    #[test]
    fn random_one_way_zones_are_obeyed_or_the_goal_is_refused_with_the_reason(
        x0 in 3.0f64..14.0,
        w in 3.0f64..8.0,
        spans in proptest::bool::ANY,
        z_lo in 3.0f64..5.0,
        axis in 0usize..4,
        a in (1.0f64..23.0, 1.0f64..11.0),
        b in (1.0f64..23.0, 1.0f64..11.0),
    ) {
        let dir = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]][axis];
        // Spanning the hall: a wall one can cross one way only; else a block with room round it.
        let z = if spans { [-1.0, 13.0] } else { [z_lo, z_lo + 4.0] };
        let zone = one_way("lane", [x0, x0 + w], z, dir);
        let (scene, layout) = floors("zone-random", &[[0.0, 0.0, 24.0, 12.0]], [a.0, a.1], &zone);
        let (_, r) = query(&scene, &layout, "agv_1", None, d(b.0, 0.0, b.1));
        if r.found {
            proptest::prop_assert_eq!(against_one_way(&r.points, &layout.zones, 0.15), None);
            proptest::prop_assert!((r.time_s - r.length_m / 1.0).abs() < 1e-6);
        } else {
            let why = r.reason.map(|e| e.to_string()).unwrap_or_default();
            proptest::prop_assert!(spans && why.contains("only against the one-way zone(s) 'lane'"), "{}", why);
        }
    }
}

#[test]
fn a_zone_for_one_vehicle_leaves_another_of_its_class_alone_when_both_are_planned() {
    use driveway_core::sim::Travel;
    use driveway_core::transport::PathTravel;
    use driveway_core::voxel::Resolution;
    let dir = scratch("zones-one-of-a-class");
    write(&dir, "floor.obj", floor_obj(&[[0.0, 0.0, 20.0, 10.0]]));
    let (from, to) = (DVec3::new(2.0, 0.0, 5.0), DVec3::new(18.0, 0.0, 5.0));
    for (kept_out, free) in [("agv_2", "agv_1"), ("agv_1", "agv_2")] {
        let text = format!(
            "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n\
             [[vehicle]]\nname = \"agv_1\"\nclass = \"agv\"\nhome = [2.0, 0.0, 5.0]\n\n\
             [[vehicle]]\nname = \"agv_2\"\nclass = \"agv\"\nhome = [2.0, 0.0, 3.0]\n\n\
             [[zone]]\nname = \"wall\"\nmin = [9.0, -1.0, -1.0]\nmax = [11.0, 3.0, 11.0]\n\
             forbidden = true\nvehicles = [\"{kept_out}\"]\n"
        );
        let layout = Layout::load(&write(&dir, "plant.toml", text)).unwrap();
        let (mut travel, _) = PathTravel::new(&layout, Resolution::Cell(0.1)).unwrap();
        let index = |n: &str| layout.vehicles.iter().position(|v| v.name == n).unwrap();
        assert!(
            travel.route(index(free), from, to).is_some(),
            "{free} crosses"
        );
        assert!(
            travel.route(index(kept_out), from, to).is_none(),
            "{kept_out} is kept out"
        );
    }
}

#[test]
fn a_fleet_of_one_kind_shares_one_surface_and_each_vehicle_hears_its_own_name() {
    use driveway_core::pipeline::replan;
    use driveway_core::scene::MeshCache;
    use driveway_core::sim::{Travel, TravelError};
    use driveway_core::transport::PathTravel;
    use driveway_core::voxel::Resolution;
    use std::sync::Arc;
    let dir = scratch("zones-fleet-shares");
    write(&dir, "floor.obj", floor_obj(&[[0.0, 0.0, 20.0, 10.0]]));
    let mut text =
        String::from("[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n");
    for i in 0..6 {
        text += &format!(
            "[[vehicle]]\nname = \"fl_{i}\"\nclass = \"forklift\"\nhome = [{}, 0.0, 5.0]\n\n",
            2.0 + 3.0 * i as f64
        );
    }
    // One of them faster: the same surface, but its own times.
    text +=
        "[[vehicle]]\nname = \"fast\"\nclass = \"forklift\"\nspeed = 4.0\nhome = [5.0, 0.0, 8.0]\n";
    let layout = Layout::load(&write(&dir, "plant.toml", text)).unwrap();
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).unwrap();
    let plan = replan(&layout, &meshes, Resolution::Cell(0.1), 0, None);
    let planned = plan.planned.as_ref().unwrap();
    let surface = |i: usize| Arc::clone(&planned.classes[i].plan.as_ref().unwrap().surface);
    for i in 1..6 {
        assert!(
            Arc::ptr_eq(&surface(0), &surface(i)),
            "fl_{i} shares fl_0's"
        );
    }
    assert_eq!(surface(6).class.speed, 4.0);
    assert_eq!(
        surface(0).class.speed,
        layout.vehicles[0].vehicle_class().speed
    );
    let (mut travel, _) = PathTravel::new(&layout, Resolution::Cell(0.1)).unwrap();
    let (a, b) = (DVec3::new(2.0, 0.0, 2.0), DVec3::new(18.0, 0.0, 2.0));
    let slow = travel.time(3, a, b).unwrap();
    let fast = travel.time(6, a, b).unwrap();
    assert!(fast < slow * 0.75, "{fast} s against {slow} s");
    match travel.time(4, a, DVec3::new(50.0, 0.0, 2.0)) {
        Err(TravelError::Path(e)) => assert!(e.to_string().contains("'fl_4'"), "{e}"),
        other => panic!("{other:?}"),
    }
}
