//! Traffic zones: forbidden areas keep the vehicles they name off their cells, checked with
//! geometry alone (distances of the surface and of the path to the zone's box).

use crate::common::*;
use driveway_core::path::NavGraph;
use driveway_core::pipeline::plan_class;
use driveway_core::scene::{Layout, Scene};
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
    let v = layout.vehicles.iter().find(|v| v.name == vehicle).unwrap();
    let class = layout.class_of(v);
    let vox = voxels(scene, 0.1, false);
    let from = DVec3::from(v.home.unwrap());
    let p = plan_class(&vox, &class, from).unwrap();
    let r = NavGraph::build(&vox, &p.rects).find_path(&vox, &p.surface, from, to);
    (reached_points(&vox, &p), r.points)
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
