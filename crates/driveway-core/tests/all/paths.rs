//! Path queries: near-shortest, collision-free (checked independently), multi-floor.

use crate::check::Checker;
use crate::common::*;
use driveway_core::path::{NavGraph, PathResult};
use driveway_core::pipeline::ClassPlan;
use driveway_core::scene::builder::SceneBuilder;
use driveway_core::scene::{Role, Scene};
use driveway_core::vehicle::{Preset, VehicleClass};
use driveway_core::voxel::Voxels;
use glam::{DVec2, DVec3};
use proptest::prelude::*;

pub fn query(vox: &Voxels, p: &ClassPlan, from: DVec3, to: DVec3) -> PathResult {
    NavGraph::build(vox, &p.rects).find_path(vox, &p.surface, from, to)
}

/// Exact Euclidean shortest path in a square room around boxes inflated by `r` (each box
/// corner rounded by a finely circumscribed polygon), by a visibility graph.
fn reference_length(room: f64, boxes: &[[f64; 4]], r: f64, a: DVec2, b: DVec2) -> Option<f64> {
    const SEG: usize = 16;
    let grow = r / (std::f64::consts::FRAC_PI_4 / SEG as f64).cos();
    let mut polys: Vec<Vec<DVec2>> = Vec::new();
    for &[x0, z0, x1, z1] in boxes {
        let mut poly = Vec::new();
        for (cx, cz, a0) in [
            (x1, z0, -90.0f64),
            (x1, z1, 0.0),
            (x0, z1, 90.0),
            (x0, z0, 180.0),
        ] {
            for k in 0..=SEG {
                let ang = (a0 + 90.0 * k as f64 / SEG as f64).to_radians();
                poly.push(DVec2::new(cx + grow * ang.cos(), cz + grow * ang.sin()));
            }
        }
        polys.push(poly);
    }
    let inside_room = |p: DVec2| {
        p.x >= r - 1e-9 && p.y >= r - 1e-9 && p.x <= room - r + 1e-9 && p.y <= room - r + 1e-9
    };
    // Segment p-q enters the interior of convex polygon `poly` (Cyrus-Beck).
    let blocks = |poly: &[DVec2], p: DVec2, q: DVec2| {
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let d = q - p;
        let n = poly.len();
        for i in 0..n {
            let e0 = poly[i];
            let e1 = poly[(i + 1) % n];
            let edge = e1 - e0;
            let normal = DVec2::new(edge.y, -edge.x); // outward for counter-clockwise
            let num = normal.dot(e0 - p);
            let den = normal.dot(d);
            if den.abs() < 1e-15 {
                if num < 1e-9 {
                    return false;
                }
            } else {
                let t = num / den;
                if den < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        t1 - t0 > 1e-7
    };
    let mut nodes = vec![a, b];
    for poly in &polys {
        for &v in poly {
            let free = inside_room(v) && polys.iter().all(|q| !point_inside(q, v));
            if free {
                nodes.push(v);
            }
        }
    }
    let visible = |p: DVec2, q: DVec2| polys.iter().all(|poly| !blocks(poly, p, q));
    let n = nodes.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    dist[0] = 0.0;
    for _ in 0..n {
        let u = (0..n)
            .filter(|&i| !done[i])
            .min_by(|&i, &j| dist[i].total_cmp(&dist[j]))?;
        if !dist[u].is_finite() {
            return None;
        }
        if u == 1 {
            return Some(dist[1]);
        }
        done[u] = true;
        for v in 0..n {
            if !done[v] {
                let c = dist[u] + nodes[u].distance(nodes[v]);
                if c < dist[v] && visible(nodes[u], nodes[v]) {
                    dist[v] = c;
                }
            }
        }
    }
    None
}

fn point_inside(poly: &[DVec2], p: DVec2) -> bool {
    let n = poly.len();
    (0..n).all(|i| {
        let e = poly[(i + 1) % n] - poly[i];
        let w = p - poly[i];
        e.x * w.y - e.y * w.x > 1e-9
    })
}

fn room_with_boxes(room: f64, boxes: &[[f64; 4]]) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    floor(&mut b, room, room);
    for (i, &[x0, z0, x1, z1]) in boxes.iter().enumerate() {
        b.cuboid(
            &format!("m{i}"),
            Role::Machine,
            d(x0, 0.0, z0),
            d(x1, 1.5, z1),
        );
    }
    b
}

/// Paths on a flat floor with four boxes against the exact shortest paths around the boxes
/// inflated by the clearance radius; `within` bounds ours over the exact ones.
fn flat_floor_against_exact(cell: f32, within: f64) {
    let boxes = [
        [4.13, 3.07, 7.71, 9.42],
        [10.37, 6.58, 12.24, 17.11],
        [14.52, 1.33, 16.86, 8.29],
        [5.31, 12.76, 8.93, 14.18],
    ];
    let b = room_with_boxes(20.0, &boxes);
    let c = Preset::Forklift.class();
    let (vox, p) = surface_at(&b, &c, d(1.5, 0.0, 1.5), cell);
    let p = p.unwrap();
    let checker = Checker::new(&b.build());
    let cases = [
        ((1.5, 1.5), (18.3, 18.4)),
        ((1.5, 18.0), (18.5, 1.2)),
        ((9.0, 2.0), (9.5, 18.5)),
        ((2.0, 10.5), (18.0, 10.0)),
        ((13.2, 3.0), (9.0, 11.0)),
    ];
    for ((ax, az), (bx, bz)) in cases {
        let r = query(&vox, &p, d(ax, 0.0, az), d(bx, 0.0, bz));
        assert!(r.found, "{r:?}");
        let (a, z) = (DVec2::new(ax, az), DVec2::new(bx, bz));
        let rr = c.radius() as f64;
        let exact = reference_length(20.0, &boxes, rr, a, z).expect("reference path");
        // What the lattice of cell centres alone would give: obstacles up to a cell larger.
        let margin =
            reference_length(20.0, &boxes, rr + cell as f64, a, z).expect("reference path");
        let ours = r.length_m;
        eprintln!(
            "{cell} m cells, ({ax},{az})->({bx},{bz}): ours {ours:.3}, exact {exact:.3}, exact with grid margin {margin:.3}"
        );
        assert!(
            ours >= exact * 0.999,
            "shorter than the exact shortest path: {ours:.3} vs {exact:.3}"
        );
        assert!(
            ours <= margin + 1e-3,
            "{ours:.3} is longer than the lattice's {margin:.3}"
        );
        assert!(
            ours <= exact * (1.0 + within),
            "{ours:.3} vs exact {exact:.3} at {cell} m cells"
        );
        let problems = checker.check(&c, &r.points, 0.02);
        assert!(problems.is_empty(), "{problems:?}");
    }
}

/// The path bends on circles of the clearance radius round the boxes' corners, not on the
/// lattice of cell centres, so the cell size hardly matters: within 0.3% (the issue asks
/// for 1%) at 2.5, 5 and 10 cm cells.
#[test]
fn flat_floor_paths_are_within_a_third_of_a_percent_of_the_exact_shortest_at_25_mm_cells() {
    flat_floor_against_exact(0.025, 0.003);
}

#[test]
fn flat_floor_paths_are_within_a_third_of_a_percent_of_the_exact_shortest_at_5_cm_cells() {
    flat_floor_against_exact(0.05, 0.003);
}

#[test]
fn flat_floor_paths_are_within_a_third_of_a_percent_of_the_exact_shortest_at_10_cm_cells() {
    flat_floor_against_exact(0.1, 0.003);
}

/// Random room: boxes, optionally a ramp up to a deck and a low beam.
#[derive(Debug, Clone)]
struct Room {
    boxes: Vec<[f64; 4]>,
    ramp: bool,
    beam: Option<f64>,
}

fn room() -> impl Strategy<Value = Room> {
    (
        prop::collection::vec((0.5..16.0f64, 0.5..16.0f64, 0.4..4.0f64, 0.4..4.0f64), 0..6),
        any::<bool>(),
        prop::option::of(1.6..2.6f64),
    )
        .prop_map(|(bs, ramp, beam)| Room {
            boxes: bs
                .into_iter()
                .map(|(x, z, w, l)| [x, z, (x + w).min(19.5), (z + l).min(15.5)])
                .collect(),
            ramp,
            beam,
        })
}

impl Room {
    fn build(&self) -> SceneBuilder {
        let mut b = room_with_boxes(20.0, &self.boxes);
        if self.ramp {
            // 7° ramp along +x on z 16..19.5 up to a 1 m deck at x > 14.
            let run = 1.0 / 7f64.to_radians().tan();
            b.ramp(
                "ramp",
                (14.0 - run, 14.0),
                (16.0, 19.5),
                (0.0, 1.0),
                0.0,
                true,
            );
            b.cuboid("deck", Role::Floor, d(14.0, 0.0, 16.0), d(20.0, 1.0, 20.0));
        }
        if let Some(h) = self.beam {
            b.cuboid("beam", Role::Static, d(0.0, h, 9.0), d(20.0, h + 0.3, 9.4));
        }
        b
    }
}

/// Independent connectivity on a fine grid straight from the room's geometry: a 5 cm cell
/// is free when its centre keeps `r + margin` from every box, the room's edge and (if lower
/// than the vehicle) the beam; ramps and decks are left out (they only add connections).
fn connected_fine(room: &Room, c: &VehicleClass, margin: f64, a: DVec3, b: DVec3) -> bool {
    let r = c.radius() as f64 + margin;
    let n = 400usize;
    let h = 20.0 / n as f64;
    let free = |i: usize, j: usize| {
        let (x, z) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
        if x < r || z < r || x > 20.0 - r || z > 20.0 - r {
            return false;
        }
        if let Some(bh) = room.beam
            && bh < c.height as f64
            && z > 9.0 - r
            && z < 9.4 + r
        {
            return false;
        }
        if room.ramp && z > 16.0 - r {
            return false;
        }
        room.boxes.iter().all(|&[x0, z0, x1, z1]| {
            let dx = (x0 - x).max(x - x1).max(0.0);
            let dz = (z0 - z).max(z - z1).max(0.0);
            dx * dx + dz * dz >= r * r
        })
    };
    let cell = |p: DVec3| ((p.x / h) as usize, (p.z / h) as usize);
    let (s, g) = (cell(a), cell(b));
    if !free(s.0, s.1) || !free(g.0, g.1) {
        return false;
    }
    let mut seen = vec![false; n * n];
    let mut stack = vec![s];
    seen[s.1 * n + s.0] = true;
    while let Some((i, j)) = stack.pop() {
        if (i, j) == g {
            return true;
        }
        for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (ni, nj) = (i as i64 + di, j as i64 + dj);
            if ni < 0 || nj < 0 || ni >= n as i64 || nj >= n as i64 {
                continue;
            }
            let (ni, nj) = (ni as usize, nj as usize);
            if !seen[nj * n + ni] && free(ni, nj) {
                seen[nj * n + ni] = true;
                stack.push((ni, nj));
            }
        }
    }
    false
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    #[test]
    fn found_paths_pass_the_sweep_and_misses_are_disconnected(
        room in room(),
        ax in 1.0..19.0f64, az in 1.0..15.0f64,
        bx in 1.0..19.0f64, bz in 1.0..15.0f64,
        tall in any::<bool>(),
    ) {
        let b = room.build();
        let mut c = Preset::Forklift.class();
        c.height = if tall { 2.2 } else { 1.4 };
        let (vox, p) = surface(&b, &c, d(ax, 0.0, az));
        prop_assume!(p.is_ok(), "the seed is not on a surface");
        let p = p.unwrap();
        let r = query(&vox, &p, d(ax, 0.0, az), d(bx, 0.0, bz));
        let scene: Scene = b.build();
        if r.found {
            let problems = Checker::new(&scene).check(&c, &r.points, 0.02);
            prop_assert!(problems.is_empty(), "{:?} {:?}", problems, r.points);
        } else {
            prop_assert!(
                !connected_fine(&room, &c, 0.15, d(ax, 0.0, az), d(bx, 0.0, bz)),
                "no path, yet connected with a 0.15 m margin: {:?}", r.reason
            );
        }
    }
}

/// Two boxes leave a gap whose sides cut through cells: the surface keeps the part of each
/// cell the boxes leave free, so a forklift passes a gap 12 cm wider than itself at 10 cm
/// cells. With 4 cm to spare no cell centre fits on the 10 cm lattice, and none is claimed.
#[test]
fn a_forklift_passes_a_gap_twelve_cm_wider_than_itself_whose_sides_cut_through_cells() {
    let c = Preset::Forklift.class();
    let gap = |spare: f64| {
        let (x0, x1) = (9.37, 9.37 + c.width as f64 + spare);
        room_with_boxes(20.0, &[[0.0, 9.0, x0, 11.0], [x1, 9.0, 20.0, 11.0]])
    };
    let b = gap(0.12);
    let (vox, p) = surface_at(&b, &c, d(10.0, 0.0, 3.0), 0.1);
    let p = p.unwrap();
    let r = query(&vox, &p, d(10.0, 0.0, 3.0), d(10.0, 0.0, 17.0));
    assert!(r.found, "{r:?}");
    assert!(r.length_m < 14.05, "{}", r.length_m);
    let problems = Checker::new(&b.build()).check(&c, &r.points, 0.02);
    assert!(problems.is_empty(), "{problems:?}");
    let (vox, p) = surface_at(&gap(0.04), &c, d(10.0, 0.0, 3.0), 0.1);
    let r = query(&vox, &p.unwrap(), d(10.0, 0.0, 3.0), d(10.0, 0.0, 17.0));
    assert!(!r.found, "{r:?}");
}

/// A ramp's sides are steps: where the drop is no more than the class's step, it steps off
/// sideways on either side, whichever way the side faces meet the cell borders (they lie
/// exactly on them here); where it is more, it drives down to where it is not.
#[test]
fn a_worker_steps_off_either_side_of_a_ramp_where_the_drop_is_within_its_step() {
    let mut b = SceneBuilder::new();
    b.cuboid("floor", Role::Floor, d(-1.0, -0.3, -1.0), d(21.0, 0.0, 9.0));
    // 1.6 m over 16 m along +x, sides at z = 2 and z = 5 (cell borders at 10 cm).
    b.ramp("ramp", (2.0, 18.0), (2.0, 5.0), (0.0, 1.6), 0.0, true);
    let mut c = Preset::Worker.class();
    c.max_step = 0.6;
    let top = |x: f64| d(x, (x - 2.0) * 0.1, 3.5);
    let (vox, p) = surface_at(&b, &c, top(6.0), 0.1);
    let p = p.unwrap();
    let scene = b.build();
    for side in [0.5, 7.5] {
        // 0.4 m down: straight off the side, the distance plus the step.
        let r = query(&vox, &p, top(6.0), d(6.0, 0.0, side));
        assert!(r.found, "{r:?}");
        let straight = (side - 3.5f64).abs() + 0.45;
        assert!(
            r.length_m < straight,
            "off the side at z = {side}: {}",
            r.length_m
        );
        let problems = Checker::new(&scene).check(&c, &r.points, 0.02);
        assert!(problems.is_empty(), "{problems:?}");
        // 1.2 m down: back to where the drop is 0.6 m (x = 8) and along the foot again,
        // at least twice the hypotenuse of 6 m and 1.5 m, where straight off is 3.2 m.
        let r = query(&vox, &p, top(14.0), d(14.0, 0.0, side));
        assert!(r.found, "{r:?}");
        assert!(
            r.length_m > 12.3,
            "off a 1.2 m drop at z = {side}: {}",
            r.length_m
        );
    }
}
