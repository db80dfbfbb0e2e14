//! One hand-made scene per driving-surface rule.

use crate::common::*;
use driveway_core::pipeline::{ClassRequest, plan, plan_class};
use driveway_core::scene::Role;
use driveway_core::scene::builder::SceneBuilder;
use driveway_core::surface::{SeedError, levels};
use driveway_core::vehicle::{Preset, Up};
use driveway_core::voxel::{Resolution, VoxelParams};

/// Floor, a ramp of `deg` degrees rising 1 m along +x, and an upper deck.
fn ramp_scene(deg: f64) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    floor(&mut b, 30.0, 10.0);
    let run = 1.0 / deg.to_radians().tan();
    b.ramp("ramp", (2.0, 2.0 + run), (3.0, 7.0), (0.0, 1.0), 0.0, true);
    b.cuboid(
        "deck",
        Role::Floor,
        d(2.0 + run, 0.0, 0.0),
        d(30.0, 1.0, 10.0),
    );
    b
}

#[test]
fn six_degree_ramp_is_drivable_at_ten_not_at_five() {
    let b = ramp_scene(6.0);
    let mut c = Preset::Forklift.class();
    c.max_slope_deg = 10.0;
    let (vox, p) = surface(&b, &c, d(1.0, 0.0, 5.0));
    let p = p.unwrap();
    assert!(
        reaches(&vox, &p, d(25.0, 1.0, 5.0), 0.2),
        "deck reached at 10°"
    );
    c.max_slope_deg = 5.0;
    let (vox, p) = surface(&b, &c, d(1.0, 0.0, 5.0));
    let p = p.unwrap();
    assert!(
        !reaches(&vox, &p, d(25.0, 1.0, 5.0), 3.0),
        "deck not reached at 5°"
    );
    assert!(
        !reaches(&vox, &p, d(8.0, 0.6, 5.0), 0.5),
        "the ramp itself is not drivable"
    );
}

#[test]
fn ramp_heights_are_exact_not_voxel_steps() {
    let b = ramp_scene(6.0);
    let (vox, p) = surface(&b, &Preset::Forklift.class(), d(1.0, 0.0, 5.0));
    let p = p.unwrap();
    let tan = 6f64.to_radians().tan();
    let mut on_ramp = 0;
    for q in reached_points(&vox, &p) {
        if q.x > 2.3 && q.x < 2.0 + 1.0 / tan - 0.3 && q.z > 3.7 && q.z < 6.3 {
            let expect = (q.x - 2.0) * tan;
            assert!(
                (q.y - expect).abs() < 0.002,
                "height {} vs plane {expect}",
                q.y
            );
            on_ramp += 1;
        }
    }
    assert!(on_ramp > 100);
    // The whole ramp is planar, so it comes out as few rectangles (one or two per surface
    // tile it crosses), not one per voxel level.
    let ramp_rects = p.rects.rects.iter().filter(|r| r.gx.abs() > 1e-4).count();
    assert!(
        (1..=12).contains(&ramp_rects),
        "{ramp_rects} ramp rectangles"
    );
}

fn stairs_scene() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    floor(&mut b, 10.0, 12.0);
    b.stairs("stairs", (3.0, 5.0), 2.0, 0.3, 0.2, 10, 0.0);
    b.cuboid("upper", Role::Floor, d(0.0, 0.0, 5.0), d(10.0, 2.0, 12.0));
    b
}

#[test]
fn stairs_are_walkable_with_quarter_metre_steps_never_for_a_forklift() {
    let b = stairs_scene();
    let mut w = Preset::Worker.class();
    w.max_step = 0.25;
    let (vox, p) = surface(&b, &w, d(4.0, 0.0, 1.0));
    let p = p.unwrap();
    assert!(
        reaches(&vox, &p, d(5.0, 2.0, 9.0), 0.2),
        "worker reaches the upper floor"
    );
    w.max_step = 0.15;
    let (vox, p) = surface(&b, &w, d(4.0, 0.0, 1.0));
    assert!(!reaches(&vox, &p.unwrap(), d(5.0, 2.0, 9.0), 3.0));
    let mut f = Preset::Forklift.class();
    f.max_slope_deg = 45.0; // even a steep limit does not make stairs a ramp
    let (vox, p) = surface(&b, &f, d(4.0, 0.0, 1.0));
    assert!(!reaches(&vox, &p.unwrap(), d(5.0, 2.0, 9.0), 3.0));
}

/// A hall cut in two by a beam whose underside is 2.0 m above the floor.
fn beam_scene() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    floor(&mut b, 20.0, 10.0);
    b.cuboid("beam", Role::Static, d(10.0, 2.0, 0.0), d(10.4, 2.4, 10.0));
    b
}

#[test]
fn tall_forklift_cannot_pass_under_low_beam_shorter_one_can() {
    let b = beam_scene();
    let mut c = Preset::Forklift.class();
    c.height = 2.1;
    let (vox, p) = surface(&b, &c, d(3.0, 0.0, 5.0));
    let p = p.unwrap();
    assert!(!reaches(&vox, &p, d(17.0, 0.0, 5.0), 2.0));
    // Nothing under the beam, and the radius is kept from its shadow.
    assert!(
        reached_points(&vox, &p)
            .iter()
            .all(|q| q.x <= 10.0 - 0.6 + 0.06)
    );
    c.height = 1.8;
    let (vox, p) = surface(&b, &c, d(3.0, 0.0, 5.0));
    assert!(reaches(&vox, &p.unwrap(), d(17.0, 0.0, 5.0), 0.2));
}

fn table_scene() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    floor(&mut b, 12.0, 12.0);
    b.cuboid("top", Role::Machine, d(4.0, 0.7, 4.0), d(8.0, 0.75, 8.0));
    for (x, z) in [(4.0, 4.0), (7.95, 4.0), (4.0, 7.95), (7.95, 7.95)] {
        b.cuboid(
            "leg",
            Role::Machine,
            d(x, 0.0, z),
            d(x + 0.05, 0.7, z + 0.05),
        );
    }
    b
}

#[test]
fn low_agv_drives_under_table_forklift_does_not() {
    let b = table_scene();
    let (vox, p) = surface(&b, &Preset::Agv.class(), d(1.0, 0.0, 1.0));
    assert!(reaches(&vox, &p.unwrap(), d(6.0, 0.0, 6.0), 0.1));
    let (vox, p) = surface(&b, &Preset::Forklift.class(), d(1.0, 0.0, 1.0));
    let p = p.unwrap();
    assert!(!reaches(&vox, &p, d(6.0, 0.0, 6.0), 1.5));
    // The forklift's centre stays a radius away from the table's footprint.
    for q in reached_points(&vox, &p) {
        let dx = (4.0 - q.x).max(q.x - 8.0).max(0.0);
        let dz = (4.0 - q.z).max(q.z - 8.0).max(0.0);
        assert!(
            (dx * dx + dz * dz).sqrt() >= 0.6 - 0.01,
            "{q} too close to the table"
        );
    }
}

/// A loading dock 1.2 m high; the floor below.
fn dock_scene() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    floor(&mut b, 20.0, 10.0);
    b.cuboid("dock", Role::Floor, d(0.0, 0.0, 0.0), d(8.0, 1.2, 10.0));
    b
}

#[test]
fn forklift_keeps_its_radius_from_the_dock_edge() {
    let b = dock_scene();
    let c = Preset::Forklift.class();
    let (vox, p) = surface(&b, &c, d(4.0, 1.2, 5.0));
    let p = p.unwrap();
    let pts = reached_points(&vox, &p);
    assert!(
        pts.iter().all(|q| (q.y - 1.2).abs() < 1e-3),
        "stays on the dock"
    );
    let max_x = pts.iter().map(|q| q.x).fold(f64::MIN, f64::max);
    assert!(max_x <= 8.0 - c.radius() as f64 + 1e-3, "max x {max_x}");
    assert!(
        max_x >= 8.0 - c.radius() as f64 - 0.1,
        "max x {max_x}: not over-eroded"
    );
    // Same from below: the dock's wall is an obstacle for the floor.
    let (vox, p) = surface(&b, &c, d(15.0, 0.0, 5.0));
    let min_x = reached_points(&vox, &p.unwrap())
        .iter()
        .map(|q| q.x)
        .fold(f64::MAX, f64::min);
    assert!(min_x >= 8.0 + c.radius() as f64 - 1e-3);
}

#[test]
fn wall_top_narrower_than_the_vehicle_and_box_bottoms_are_not_floors() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 10.0, 10.0);
    b.cuboid("wall", Role::Static, d(5.0, 0.0, 0.0), d(5.3, 1.0, 10.0));
    b.cuboid("hanging", Role::Machine, d(1.0, 3.0, 1.0), d(3.0, 4.0, 3.0));
    b.cuboid("closed", Role::Machine, d(1.0, 0.0, 6.0), d(3.0, 3.0, 9.0));
    let c = Preset::Worker.class();
    let (_, p) = surface(&b, &c, d(5.15, 1.0, 5.0));
    assert_eq!(
        p.unwrap_err(),
        SeedError::NoFit,
        "0.3 m wall top, 0.6 m worker"
    );
    let (_, p) = surface(&b, &c, d(2.0, 3.0, 2.0));
    assert_eq!(
        p.unwrap_err(),
        SeedError::NoFloor,
        "a box's bottom face is no floor"
    );
    // Inside a closed 3 m machine there is headroom, but its bottom covers the floor.
    let (_, p) = surface(&b, &c, d(2.0, 0.0, 7.5));
    assert_eq!(
        p.unwrap_err(),
        SeedError::NoFloor,
        "inside a closed machine"
    );
}

/// A refused home comes with the nearest place the vehicle fits: itself accepted, and no
/// cell of the surface grown from it nearer to the home.
#[test]
fn a_refused_home_names_the_nearest_place_that_fits() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 10.0, 10.0);
    b.cuboid("wall", Role::Static, d(5.0, 0.0, 0.0), d(5.3, 1.0, 10.0));
    b.cuboid("closed", Role::Machine, d(1.0, 0.0, 6.0), d(3.0, 3.0, 9.0));
    let c = Preset::Worker.class();
    let r = c.radius() as f64;
    let scene = b.build();
    let vox = voxels(&scene, 0.1, false);
    for (home, beside, below) in [
        // On the wall top: the floor 1 m below, beside the wall, a radius from its face.
        (d(5.15, 1.0, 5.0), 0.15 + r, 1.0),
        // Inside the machine: the floor beside it, not its 3 m high top.
        (d(2.0, 0.0, 7.5), 1.0 + r, 0.0),
    ] {
        // A cell's centre within a cell of the exact distance.
        let (near, far) = (beside.hypot(below), (beside + 0.1).hypot(below));
        let req = ClassRequest {
            class: c.clone(),
            seed: home,
        };
        let (_, hi) = scene.local_bounds();
        let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
        let planned = plan(&scene, &params, &[req]);
        let res = &planned.classes[0];
        assert!(res.plan.is_err());
        let n = res.nearest.expect("a place that fits");
        let dist = n.distance(home);
        assert!(n.y.abs() < 0.01, "{n} on the floor");
        assert!(
            dist >= near - 1e-3 && dist <= far,
            "{home}: {n} is {dist} m away, expected about {near}"
        );
        let from_there = plan_class(&vox, &c, n).expect("the suggestion is accepted");
        for q in reached_points(&vox, &from_there) {
            assert!(q.distance(home) >= dist - 1e-3, "{q} is nearer than {n}");
        }
        let msg = driveway_core::surface::nearest_note(home, res.nearest);
        assert!(
            msg.contains(&format!("{:.2},{:.2},{:.2}", n.x, n.y, n.z)),
            "{msg}"
        );
    }
    // Far from anything drivable: said so.
    assert_eq!(
        driveway_core::surface::nearest_drivable(&vox, &c, d(60.0, 0.0, 60.0)),
        None
    );
}

#[test]
fn ceiling_crane_runs_on_the_rail_underside() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 20.0, 10.0);
    b.cuboid(
        "ceiling",
        Role::Static,
        d(0.0, 8.0, 0.0),
        d(20.0, 8.2, 10.0),
    );
    b.cuboid("rail", Role::Static, d(2.0, 7.4, 4.6), d(18.0, 7.6, 5.4));
    let c = Preset::Crane.class();
    assert_eq!(c.up, Up::NegY);
    let (vox, p) = surface(&b, &c, d(10.0, 7.4, 5.0));
    let p = p.unwrap();
    let pts = reached_points(&vox, &p);
    assert!(
        pts.iter().all(|q| (q.y - 7.4).abs() < 1e-3),
        "on the underside at 7.4 m"
    );
    let min_x = pts.iter().map(|q| q.x).fold(f64::MAX, f64::min);
    let max_x = pts.iter().map(|q| q.x).fold(f64::MIN, f64::max);
    assert!(
        min_x < 2.5 && max_x > 17.5,
        "along the whole rail: {min_x}..{max_x}"
    );
    assert!(
        pts.iter().all(|q| (q.z - 5.0).abs() <= 0.21),
        "within the rail's width"
    );
    let lv = levels(&vox, &p.surface);
    assert!(lv.len() == 1 && (lv[0] - 7.4).abs() < 1e-3, "{lv:?}");
    // The upside-up forklift never sees the rail as a floor.
    let (_, f) = surface(&b, &Preset::Forklift.class(), d(10.0, 7.4, 5.0));
    assert!(f.is_err());
}

#[test]
fn several_classes_in_parallel_match_one_at_a_time() {
    let b = stairs_scene();
    let scene = b.build();
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let reqs: Vec<ClassRequest> = [Preset::Forklift, Preset::Worker, Preset::Agv, Preset::Crane]
        .iter()
        .map(|p| ClassRequest {
            class: p.class(),
            seed: d(4.0, 0.0, 1.0),
        })
        .collect();
    let all = plan(&scene, &params, &reqs);
    assert!(all.up.is_some() && all.down.is_some());
    for r in &all.classes[..3] {
        let (_, single) = surface(&b, &r.request.class, r.request.seed);
        let single = single.unwrap();
        let par = r.plan.as_ref().unwrap();
        assert_eq!(par.surface.reached, single.surface.reached);
        assert_eq!(par.rects.rects, single.rects.rects);
    }
}

/// The clearance is measured to the walls and obstacle sides themselves: the border of a
/// hall with one box lies on its four walls and the box's four sides, straight edges
/// (merged cell by cell within each border tile's neighbourhood).
#[test]
fn the_border_of_a_hall_with_a_box_is_eight_straight_edges() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 10.0, 8.0);
    b.cuboid("m", Role::Machine, d(3.13, 0.0, 2.57), d(5.91, 1.5, 6.04));
    let (_, p) = surface(&b, &Preset::Forklift.class(), d(1.0, 0.0, 1.0));
    let border = &p.unwrap().surface.border;
    // The floor's border (the box's top is a floor of its own, with its own border).
    let mut lines: Vec<(bool, i64)> = border
        .edges
        .iter()
        .zip(&border.edge_y)
        .filter(|(_, y)| y[1] < 0.5)
        .map(|(e, _)| {
            let (a, b) = e.ends();
            if (a.y - b.y).abs() < 1e-6 {
                (true, (a.y * 1000.0).round() as i64)
            } else {
                assert!((a.x - b.x).abs() < 1e-6, "axis-aligned: {a} {b}");
                (false, (a.x * 1000.0).round() as i64)
            }
        })
        .collect();
    lines.sort();
    lines.dedup();
    assert_eq!(lines.len(), 8, "{lines:?}");
    // Merged: what a path check near any border tile reads is one edge a line, not one a
    // cell (the walls alone border 360 cells).
    let line = |e: u32| {
        let (a, b) = border.edges[e as usize].ends();
        let along = (a.y - b.y).abs() < 1e-6;
        (
            along,
            ((if along { a.y } else { a.x }) * 1000.0).round() as i64,
        )
    };
    let mut read = 0;
    for list in &border.tile_edges {
        let mut seen: Vec<(bool, i64)> = list
            .iter()
            .filter(|&&e| border.edge_y[e as usize][1] < 0.5)
            .map(|&e| line(e))
            .collect();
        read += seen.len();
        let n = seen.len();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), n, "{list:?}");
    }
    assert!(read > 8, "{read}");
}
