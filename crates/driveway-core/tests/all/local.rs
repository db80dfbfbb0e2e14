//! Local updates equal planning from scratch: the demo factory under moves, turns,
//! additions and deletions, and random scenes under random edits.

use crate::common::*;
use driveway_core::factory::{FactoryParams, TRUCK_AWAY_OFFSET, write_assets};
use driveway_core::local_update::{LocalPlan, connection_routes};
use driveway_core::pipeline::ClassRequest;
use driveway_core::scene::builder::SceneBuilder;
use driveway_core::scene::{Layout, MeshCache, Role, Scene};
use driveway_core::vehicle::Preset;
use driveway_core::voxel::{Resolution, VoxelParams};
use proptest::prelude::*;

/// Plans `scene` from scratch and checks `plan` (updated up to it) against that: surfaces
/// column by column, rectangles, portals, and paths between the given points.
fn assert_same(plan: &LocalPlan, points: &[glam::DVec3], what: &str) {
    let mut plan = plan.clone();
    plan.settle();
    let plan = &plan;
    let fresh = LocalPlan::new(plan.scene.clone(), plan.params, plan.requests.clone());
    let diff = plan.differences(&fresh);
    assert!(diff.is_empty(), "{what}: {diff:?}");
    for i in 0..plan.requests.len() {
        for (k, &a) in points.iter().enumerate() {
            let b = points[(k + 1) % points.len()];
            let (x, y) = (plan.find_path(i, a, b), fresh.find_path(i, a, b));
            let (Some(x), Some(y)) = (x, y) else {
                continue;
            };
            assert_eq!(x.found, y.found, "{what}: {a} -> {b}");
            let tol = 1e-6 * x.length_m.max(y.length_m).max(1.0);
            assert!(
                (x.length_m - y.length_m).abs() <= tol,
                "{what}: {a} -> {b}: {} against {} from scratch",
                x.length_m,
                y.length_m
            );
        }
    }
}

struct Demo {
    dir: std::path::PathBuf,
    layout: Layout,
    meshes: MeshCache,
}

impl Drop for Demo {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn demo() -> Demo {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("driveway-local-{}-{k}", std::process::id()));
    write_assets(&dir, &FactoryParams::default()).unwrap();
    let layout = Layout::load(&dir.join("factory.toml")).unwrap();
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).unwrap();
    Demo {
        dir,
        layout,
        meshes,
    }
}

fn object(l: &mut Layout, name: &str) -> usize {
    l.objects.iter().position(|o| o.name == name).unwrap()
}

/// The truck docked, driven away, a shelf turned, a shelf removed, a machine copied onto
/// another floor spot, the truck back: after each, the local update equals planning the
/// same layout from scratch, routes included.
#[test]
fn demo_factory_edits_update_locally_as_from_scratch() {
    let d = demo();
    let scene = |l: &Layout| l.to_scene_from(&d.meshes).unwrap();
    let mut l = d.layout.clone();
    let (_, hi) = scene(&l).local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let truck = object(&mut l, "truck");
    l.objects[truck].position[0] += TRUCK_AWAY_OFFSET;
    let mut plan = LocalPlan::from_layout(&l, &d.meshes, params).unwrap();
    let points: Vec<glam::DVec3> = l
        .stations
        .iter()
        .map(|s| s.pickup_point())
        .chain(
            l.vehicles
                .iter()
                .filter_map(|v| v.home.map(glam::DVec3::from)),
        )
        .collect();
    let routes = |plan: &LocalPlan, l: &Layout| {
        connection_routes(l, plan)
            .iter()
            .map(|r| (r.vehicle.clone(), r.path.found))
            .collect::<Vec<_>>()
    };
    let away = routes(&plan, &l);
    type Edit = Box<dyn Fn(&mut Layout)>;
    let mut edits: Vec<(&str, Edit)> = vec![
        (
            "truck docked",
            Box::new(|l: &mut Layout| {
                let k = object(l, "truck");
                l.objects[k].position[0] -= TRUCK_AWAY_OFFSET;
            }),
        ),
        (
            "shelf turned",
            Box::new(|l: &mut Layout| {
                let k = object(l, "shelf_c1");
                l.objects[k].rotation_y_deg += 30.0;
            }),
        ),
        (
            "shelf removed",
            Box::new(|l: &mut Layout| {
                let k = object(l, "shelf_d");
                l.objects.remove(k);
            }),
        ),
        (
            "machine copied",
            Box::new(|l: &mut Layout| {
                let k = object(l, "packer_g1");
                let mut o = l.objects[k].clone();
                o.name = "packer_copy".into();
                o.position[0] += 3.5;
                o.position[2] += 2.0;
                l.objects.push(o);
            }),
        ),
    ];
    let mut docked = None;
    for (what, edit) in edits.drain(..) {
        edit(&mut l);
        let u = plan.apply_layout(&l, &d.meshes).unwrap();
        assert!(u.local, "{what}: updated locally");
        // Only the moved objects were placed again, to the same triangles.
        let whole = scene(&l);
        assert!(plan.scene.triangles == whole.triangles, "{what}");
        assert_eq!(plan.scene.origin, whole.origin, "{what}");
        assert_same(&plan, &points, what);
        if what == "truck docked" {
            docked = Some(routes(&plan, &l));
        }
    }
    // Docking joins the truck's bed to the dock: the truck's connection is served only then.
    let docked = docked.unwrap();
    let served = |r: &[(String, bool)]| r.iter().filter(|x| x.1).count();
    assert!(served(&docked) > served(&away), "{away:?} -> {docked:?}");
    // Settling computes the landmark tables; queries answer the same.
    plan.settle();
    assert_same(&plan, &points, "settled");
}

/// A local plan taken over from a pipeline result (as the editor's drag does) and moved to
/// another layout at once equals planning that layout from scratch.
#[test]
fn a_plan_taken_from_a_pipeline_result_updates_to_the_next_layout() {
    let d = demo();
    let mut away = d.layout.clone();
    let truck = object(&mut away, "truck");
    away.objects[truck].position[0] += TRUCK_AWAY_OFFSET;
    let res = Resolution::Cell(0.1);
    let out = driveway_core::pipeline::replan(&away, &d.meshes, res, 1, None);
    let mut plan = LocalPlan::from_output(&out).unwrap();
    assert!(plan.layout.is_none(), "the layout of a result is not known");
    let u = plan.apply_layout(&d.layout, &d.meshes).unwrap();
    assert!(u.local);
    assert_same(&plan, &[], "taken over, then docked");
    // And goes on locally from there.
    let mut l = d.layout.clone();
    l.objects[truck].position[2] += 0.5;
    assert!(plan.apply_layout(&l, &d.meshes).unwrap().local);
    assert_same(&plan, &[], "then nudged");
    // Taken over knowing the layout it was planned from: the same, from the first move on.
    let mut plan = LocalPlan::from_output_of(&out, &away).unwrap();
    let u = plan.apply_layout(&d.layout, &d.meshes).unwrap();
    assert!(u.local);
    assert_same(&plan, &[], "taken over with its layout, then docked");
}

/// Vehicles on one surface share a connection's search; each still gets its own answer:
/// the path its own search finds, timed at its own speed, and its own name where none is
/// found. Both forklifts serve two connections of the demo on one surface; a slower third
/// forklift drives there too, and a fourth with no surface (its home off every floor) names
/// itself.
#[test]
fn routes_shared_between_vehicles_are_each_vehicles_own() {
    let d = demo();
    let mut l = d.layout.clone();
    let mut lost = l
        .vehicles
        .iter()
        .find(|v| v.name == "forklift_2")
        .unwrap()
        .clone();
    lost.name = "forklift_lost".into();
    lost.home = Some([-50.0, 0.0, -50.0]);
    let mut slow = lost.clone();
    slow.name = "forklift_slow".into();
    slow.home = l
        .vehicles
        .iter()
        .find(|v| v.name == "forklift_1")
        .unwrap()
        .home;
    slow.speed = Some(l.class_of(&slow).speed * 0.5);
    l.vehicles.push(lost);
    l.vehicles.push(slow);
    for c in &mut l.connections {
        if c.vehicles.iter().any(|v| v == "forklift_1") {
            c.vehicles.push("forklift_lost".into());
            c.vehicles.push("forklift_slow".into());
        }
    }
    let res = Resolution::Cell(0.1);
    let (_, hi) = l.to_scene_from(&d.meshes).unwrap().local_bounds();
    let plan = LocalPlan::from_layout(&l, &d.meshes, VoxelParams::resolve(res, None, hi).unwrap())
        .unwrap();
    let i = |name: &str| {
        plan.requests
            .iter()
            .position(|r| r.class.name == name)
            .unwrap()
    };
    let (f1, f2) = (i("forklift_1"), i("forklift_2"));
    for other in [f2, i("forklift_slow")] {
        assert_eq!(
            plan.vehicle_surface[f1], plan.vehicle_surface[other],
            "the forklifts share a surface"
        );
    }
    let out = driveway_core::pipeline::replan(&l, &d.meshes, res, 1, None);
    let station = |n: &str| l.stations.iter().find(|s| s.name == n).unwrap();
    let time = |routes: &[driveway_core::local_update::ConnectionRoute], v: &str, to: &str| {
        let r = routes
            .iter()
            .find(|r| r.vehicle == v && r.to == to)
            .unwrap();
        r.path.time_s
    };
    let (local, full) = (connection_routes(&l, &plan), out.connection_routes(&l));
    for to in ["interim_storage", "truck"] {
        let (fast, slow) = (
            time(&local, "forklift_1", to),
            time(&local, "forklift_slow", to),
        );
        assert!(slow > 1.5 * fast, "to {to}: {slow} s slow against {fast} s");
        // Planning from scratch gives the slow forklift a copy of the surface to time on.
        let scratch = time(&full, "forklift_slow", to);
        assert!(
            (slow - scratch).abs() <= 1e-9 * scratch,
            "{slow} against {scratch}"
        );
    }
    for routes in [local, full] {
        let mut forklifts = 0;
        for r in &routes {
            let (a, b) = (station(&r.from).pickup_point(), station(&r.to).position);
            // `None`: the vehicle has no surface to search on.
            let own = plan.find_path(i(&r.vehicle), a, glam::DVec3::from(b));
            let (found, points) = own.map_or((false, Vec::new()), |p| (p.found, p.points));
            assert_eq!(r.path.found, found, "{} {} -> {}", r.vehicle, r.from, r.to);
            assert_eq!(
                r.path.points, points,
                "{} {} -> {}",
                r.vehicle, r.from, r.to
            );
            if r.vehicle == "forklift_lost" {
                assert!(!r.path.found);
                let why = r.path.reason.as_ref().unwrap().to_string();
                assert!(why.contains("forklift_lost"), "{why}");
            } else if r.vehicle.starts_with("forklift") {
                assert!(r.path.found, "{} {} -> {}", r.vehicle, r.from, r.to);
                forklifts += 1;
            }
        }
        assert_eq!(forklifts, 6, "two connections, three forklifts each");
    }
}

/// A random hall: a floor, a deck on a ramp, boxes.
fn hall(boxes: &[(f64, f64, f64, f64, bool)]) -> Scene {
    let mut b = SceneBuilder::new();
    floor(&mut b, 16.0, 12.0);
    b.cuboid("deck", Role::Floor, d(11.0, 0.0, 0.0), d(16.0, 1.0, 5.0))
        .ramp("ramp", (4.0, 10.0), (1.0, 3.0), (0.0, 1.0), 0.0, true)
        .cuboid("roof", Role::Static, d(0.0, 3.8, 0.0), d(16.0, 4.0, 12.0));
    for (k, &(x, z, w, l, beam)) in boxes.iter().enumerate() {
        let (y0, y1) = if beam { (1.7, 2.0) } else { (0.0, 1.2) };
        b.cuboid(
            &format!("box{k}"),
            Role::Machine,
            d(x, y0, z),
            d(x + w, y1, z + l),
        );
    }
    b.build()
}

fn requests() -> Vec<ClassRequest> {
    [
        (Preset::Forklift, d(1.0, 0.0, 11.0)),
        (Preset::Worker, d(15.0, 1.0, 1.0)),
        (Preset::Agv, d(1.0, 0.0, 1.0)),
    ]
    .into_iter()
    .map(|(p, seed)| ClassRequest {
        class: p.class(),
        seed,
    })
    .collect()
}

fn boxes() -> impl Strategy<Value = Vec<(f64, f64, f64, f64, bool)>> {
    prop::collection::vec(
        (
            0.0..14.0f64,
            0.0..10.0f64,
            0.3..3.0f64,
            0.3..3.0f64,
            prop::bool::weighted(0.2),
        ),
        1..6,
    )
}

/// An edit of the box list: move one, resize it (a stand-in for turning), add or delete.
fn edits() -> impl Strategy<Value = Vec<(u8, usize, f64, f64)>> {
    prop::collection::vec((0u8..4, 0usize..8, -3.0..3.0f64, -3.0..3.0f64), 1..5)
}

fn apply_edit(
    boxes: &mut Vec<(f64, f64, f64, f64, bool)>,
    (kind, k, dx, dz): (u8, usize, f64, f64),
) {
    let clamp = |v: f64, hi: f64| v.clamp(0.0, hi);
    let n = boxes.len();
    match kind {
        0 | 1 if n > 0 => {
            let b = &mut boxes[k % n];
            if kind == 0 {
                b.0 = clamp(b.0 + dx, 14.0);
                b.1 = clamp(b.1 + dz, 10.0);
            } else {
                (b.2, b.3) = (b.3, b.2);
            }
        }
        2 => boxes.push((
            clamp(7.0 + dx, 14.0),
            clamp(6.0 + dz, 10.0),
            1.0,
            2.0,
            dx > 2.0,
        )),
        _ if n > 1 => {
            boxes.remove(k % n);
        }
        _ => {}
    }
}

fn random_edits_case(start: Vec<(f64, f64, f64, f64, bool)>, edits: Vec<(u8, usize, f64, f64)>) {
    let scene = hall(&start);
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let mut plan = LocalPlan::new(scene, params, requests());
    let points = [
        d(1.0, 0.0, 11.0),
        d(15.0, 1.0, 1.0),
        d(8.0, 0.0, 6.0),
        d(1.0, 0.0, 1.0),
    ];
    let mut boxes = start;
    for (i, e) in edits.into_iter().enumerate() {
        apply_edit(&mut boxes, e);
        plan.apply(hall(&boxes));
        assert_same(&plan, &points, &format!("edit {i} {e:?} to {boxes:?}"));
    }
}

/// A beam dragged back and forth leaves dead slots behind (a column it enters holds one
/// span more and moves to the tables' end). Past the room the plan reserved for them it
/// reports itself worn (the editor makes it afresh before the next drag); it still equals
/// planning from scratch, and a fresh plan is not worn.
#[test]
fn a_long_drag_wears_the_plan_out_and_it_still_equals_from_scratch() {
    let mut boxes = vec![(3.0, 4.0, 2.0, 1.5, true)];
    let scene = hall(&boxes);
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let mut plan = LocalPlan::new(scene, params, requests());
    assert!(!plan.worn());
    let mut steps = 0;
    while !plan.worn() && steps < 1000 {
        boxes[0].0 += if (steps / 20) % 2 == 0 { 0.15 } else { -0.15 };
        assert!(plan.apply(hall(&boxes)).local);
        steps += 1;
    }
    assert!(plan.worn(), "not worn after {steps} steps");
    assert!(steps > 5, "worn after {steps} steps already");
    assert_same(&plan, &[d(1.0, 0.0, 11.0), d(8.0, 0.0, 6.0)], "worn");
    let fresh = LocalPlan::new(plan.scene.clone(), plan.params, plan.requests.clone());
    assert!(!fresh.worn());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]
    #[test]
    fn random_edits_update_locally_as_from_scratch(start in boxes(), edits in edits()) {
        random_edits_case(start, edits);
    }
}

/// The same, longer: `cargo test -p driveway-core --release -- --ignored random_edits_long`.
#[test]
#[ignore]
fn random_edits_long() {
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 400,
        ..ProptestConfig::default()
    });
    runner
        .run(&(boxes(), edits()), |(start, edits)| {
            random_edits_case(start, edits);
            Ok(())
        })
        .unwrap();
}
