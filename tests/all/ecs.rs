//! The ECS layer under MinimalPlugins: edits, background replanning, stale results, undo.

use bevy::prelude::*;
use driveway::ecs::{
    DocumentEdit, Edit, LiveSimulation, Planning, PlanningPlugin, RouteRequest, Routes, SimControl,
    update_until_planned,
};
use driveway_core::factory::{
    FactoryParams, TRUCK_AWAY_OFFSET, TRUCK_DOCKED, named_points, write_assets,
};
use driveway_core::scene::Layout;
use std::time::Duration;

/// The demo factory written to a scratch folder, replanning without debounce.
fn factory_app(name: &str, truck_docked: bool) -> App {
    let dir = crate::common::scratch(name);
    write_assets(
        &dir,
        &FactoryParams {
            detail: 1,
            truck_docked,
        },
    )
    .unwrap();
    let layout = Layout::load(&dir.join("factory.toml")).unwrap();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, PlanningPlugin { layout }));
    app.world_mut()
        .resource_mut::<driveway::ecs::PlanConfig>()
        .debounce = Duration::ZERO;
    app
}

/// The demo factory with the truck parked away from the dock.
fn app_with_truck_away(name: &str) -> App {
    factory_app(name, false)
}

/// The demo with its truck away, planned, and a debounce no pointer outwaits: only a
/// single edit or a release replans.
fn planned_with_long_debounce(name: &str) -> App {
    let mut app = app_with_truck_away(name);
    app.world_mut()
        .resource_mut::<driveway::ecs::PlanConfig>()
        .debounce = Duration::from_secs(3600);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    app
}

/// Updates until the local preview of the newest layout is in.
fn wait_for_preview(app: &mut App) {
    let t = std::time::Instant::now();
    loop {
        app.update();
        let drag = app.world().resource::<driveway::ecs::DragPreview>();
        let latest = app.world().resource::<Planning>().generation;
        if !drag.running() && drag.latest.as_ref().is_some_and(|p| p.generation == latest) {
            return;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no preview");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn truck_bed_route(app: &mut App) -> driveway_core::path::PathResult {
    let lm = named_points(&FactoryParams::default());
    app.world_mut().resource_mut::<Routes>().requests = vec![RouteRequest {
        vehicle: "forklift_1".into(),
        from: lm.floor3_forklift_start,
        to: lm.truck_bed,
    }];
    app.update();
    app.world().resource::<Routes>().results[0].clone()
}

fn move_truck(app: &mut App, p: glam::DVec3) {
    app.world_mut().write_message(DocumentEdit(Edit::Move {
        object: "truck".into(),
        position: p.to_array(),
        rotation_y_deg: 0.0,
    }));
}

/// The app's latest plan equals planning its layout from scratch: the same voxels, and per
/// class the same vehicle, surface and number of rectangles.
fn assert_plan_matches_fresh(app: &App) {
    let doc = app.world().resource::<driveway::ecs::Document>();
    let res = app
        .world()
        .resource::<driveway::ecs::PlanConfig>()
        .resolution;
    let fresh = driveway_core::pipeline::replan(&doc.layout, &doc.meshes, res, 0, None);
    let fresh = fresh.planned.unwrap();
    let result = app.world().resource::<Planning>().result.clone().unwrap();
    let live = result.planned.as_ref().unwrap();
    assert!(live.up.as_ref().unwrap().spans == fresh.up.as_ref().unwrap().spans);
    for (a, b) in live.classes.iter().zip(&fresh.classes) {
        assert_eq!(a.request.class, b.request.class);
        let (a, b) = (a.plan.as_ref().unwrap(), b.plan.as_ref().unwrap());
        let name = &b.surface.class.name;
        assert_eq!(a.surface.reached, b.surface.reached, "{name}");
        assert_eq!(a.surface.class, b.surface.class);
        assert_eq!(a.rects.rects.len(), b.rects.rects.len(), "{name}");
    }
}

#[test]
fn moving_the_truck_to_the_dock_puts_its_load_bed_on_the_forklift_surface() {
    let mut app = app_with_truck_away("ecs-dock");
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(
        !truck_bed_route(&mut app).found,
        "bed unreachable while the truck is away"
    );
    move_truck(&mut app, TRUCK_DOCKED);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    let r = truck_bed_route(&mut app);
    assert!(r.found, "{:?}", r.reason);
    assert!((r.points.last().unwrap().y - 1.2).abs() < 0.01);
    assert!(app.world().resource::<Planning>().last_latency_ms.is_some());
    // That replan redid only the truck's columns; it matches planning from scratch.
    assert_plan_matches_fresh(&app);
    // Undo: the truck goes back, and so does the surface.
    app.world_mut().write_message(DocumentEdit(Edit::Undo));
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(!truck_bed_route(&mut app).found);
    app.world_mut().write_message(DocumentEdit(Edit::Redo));
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(truck_bed_route(&mut app).found);
}

#[test]
fn a_result_for_an_outdated_layout_is_dropped() {
    let mut app = app_with_truck_away("ecs-stale");
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    move_truck(&mut app, TRUCK_DOCKED);
    app.update(); // the replan for the docked truck starts
    // A newer edit arrives while it runs: the truck goes away again.
    move_truck(&mut app, TRUCK_DOCKED + glam::DVec3::X * TRUCK_AWAY_OFFSET);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    let p = app.world().resource::<Planning>();
    assert!(
        p.stale_dropped >= 1,
        "the docked-truck result was discarded"
    );
    assert_eq!(p.result.as_ref().unwrap().generation, p.generation);
    assert!(!truck_bed_route(&mut app).found, "the newest layout wins");
}

/// The demo factory with the truck docked, its live simulation started and paused.
fn app_simulating(name: &str) -> App {
    let mut app = factory_app(name, true);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    app.world_mut().write_message(SimControl::Start);
    app.world_mut().write_message(SimControl::Pause);
    app.update();
    app
}

fn live_report(app: &App) -> driveway_core::sim::Report {
    let live = app.world().resource::<LiveSimulation>();
    live.sim.as_ref().expect("started").report()
}

fn run_to(app: &mut App, t: f64) {
    app.world_mut().write_message(SimControl::RunTo(t));
    app.update();
}

#[test]
fn a_forklift_whose_way_to_the_truck_is_cut_stops_where_it_is_and_the_job_is_reported() {
    let mut app = app_simulating("ecs-live-block");
    let truck = glam::DVec3::from(
        app.world()
            .resource::<driveway::ecs::Document>()
            .layout
            .stations
            .iter()
            .find(|s| s.name == "truck")
            .unwrap()
            .position,
    );
    // Run until a forklift carries goods towards the truck.
    let mut t = 0.0;
    let (v, here) = loop {
        t += 2.0;
        assert!(
            t < 7200.0,
            "no forklift drove to the truck within two hours"
        );
        run_to(&mut app, t);
        let live = app.world().resource::<LiveSimulation>();
        let sim = live.sim.as_ref().unwrap();
        let driving = sim.vehicles().into_iter().enumerate().find(|(i, view)| {
            view.loaded
                && sim.leg(*i).is_some_and(|l| {
                    l.points.last().unwrap().distance(truck) < 1.0 && t < l.t1 - 5.0
                })
        });
        if let Some((i, view)) = driving {
            break (i, view.position);
        }
    };
    let before = live_report(&app);
    assert!(before.failures.is_empty(), "{:?}", before.failures);
    // The truck leaves the dock while the forklift is on its way.
    move_truck(&mut app, TRUCK_DOCKED + glam::DVec3::X * TRUCK_AWAY_OFFSET);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    app.update();
    let live = app.world().resource::<LiveSimulation>();
    assert_eq!(live.reroutes, 1);
    let sim = live.sim.as_ref().unwrap();
    assert_eq!(
        sim.now(),
        t,
        "paused: the clock stood still while replanning"
    );
    let view = &sim.vehicles()[v];
    assert!(!view.loaded && view.activity == "idle", "{view:?}");
    assert!(view.position.distance(here) < 1e-9, "stopped where it was");
    let r = sim.report();
    assert_eq!(r.failures.len(), 1, "{:?}", r.failures);
    let f = &r.failures[0];
    assert_eq!(f.connection, "interim_storage -> truck");
    assert!(f.reason.contains("blocked at"), "{}", f.reason);
    // Later jobs to the truck are impossible too: each one is reported, none is lost.
    run_to(&mut app, t + 1800.0);
    let r = live_report(&app);
    assert!(r.failures.len() > 1, "{:?}", r.failures);
    assert!(
        r.failures
            .iter()
            .all(|f| f.connection == "interim_storage -> truck")
    );
    assert_eq!(
        r.tokens_created,
        r.tokens_delivered + r.tokens_in_system + r.tokens_failed
    );
    // Docked again: the forklifts deliver to the truck again on the new paths.
    let delivered = |app: &App| {
        let r = live_report(app);
        r.connections.iter().find(|c| c.to == "truck").unwrap().jobs
    };
    let jobs = delivered(&app);
    move_truck(&mut app, TRUCK_DOCKED);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    app.update();
    run_to(&mut app, t + 3600.0);
    assert!(delivered(&app) > jobs);
}

#[test]
fn play_moves_vehicles_along_their_paths_in_simulation_time() {
    let mut app = app_simulating("ecs-live-play");
    run_to(&mut app, 1800.0);
    let live = app.world().resource::<LiveSimulation>();
    let sim = live.sim.as_ref().unwrap();
    assert_eq!(sim.now(), 1800.0);
    let next = sim.next_event().unwrap();
    let homes: Vec<glam::DVec3> = sim.model().vehicles.iter().map(|v| v.home).collect();
    let views = sim.vehicles();
    assert!(
        views
            .iter()
            .zip(&homes)
            .any(|(v, h)| v.position.distance(*h) > 1.0),
        "someone left home in half an hour: {views:?}"
    );
    // A driving vehicle is on its leg's polyline, facing along it.
    for (i, view) in views.iter().enumerate() {
        if let Some(leg) = sim.leg(i) {
            let on = leg.points.windows(2).any(|w| {
                let (a, b) = (w[0], w[1]);
                let t = ((view.position - a).dot(b - a) / (b - a).length_squared().max(1e-12))
                    .clamp(0.0, 1.0);
                (a + (b - a) * t).distance(view.position) < 1e-6
            });
            assert!(on, "{view:?} off its path");
            assert!((view.heading.length() - 1.0).abs() < 1e-9 && view.heading.y == 0.0);
        }
    }
    // A step runs exactly the next event.
    app.world_mut().write_message(SimControl::Step);
    app.update();
    let now = app
        .world()
        .resource::<LiveSimulation>()
        .sim
        .as_ref()
        .unwrap()
        .now();
    assert_eq!(now, next);
    assert!(!app.world().resource::<LiveSimulation>().playing);
    // Play at x100 runs the clock at a hundred simulated seconds per real second.
    app.world_mut().write_message(SimControl::Speed(100.0));
    app.world_mut().write_message(SimControl::Play);
    app.update();
    std::thread::sleep(Duration::from_millis(200));
    app.update();
    let live = app.world().resource::<LiveSimulation>();
    let played = live.sim.as_ref().unwrap().now() - now;
    assert!(
        live.playing && played >= 15.0,
        "{played} s in 0.2 s at x100"
    );
}

#[test]
fn a_single_edit_replans_at_once_and_the_finished_task_wakes_the_host() {
    let mut app = app_with_truck_away("ecs-wake");
    // A long debounce: only edits that stream in (a drag) may wait for it.
    app.world_mut()
        .resource_mut::<driveway::ecs::PlanConfig>()
        .debounce = Duration::from_secs(3600);
    let woken = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let w = woken.clone();
    app.world_mut().resource_mut::<Planning>().wake = Some(std::sync::Arc::new(move || {
        w.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    }));
    // The task stores its result, then wakes the host: the host may see the result first.
    let wakes = |n: usize| {
        let t = std::time::Instant::now();
        while woken.load(std::sync::atomic::Ordering::SeqCst) < n
            && t.elapsed() < Duration::from_secs(10)
        {
            std::thread::sleep(Duration::from_millis(1));
        }
        woken.load(std::sync::atomic::Ordering::SeqCst)
    };
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert_eq!(wakes(1), 1);
    move_truck(&mut app, TRUCK_DOCKED);
    app.update();
    assert!(
        app.world().resource::<Planning>().running(),
        "an isolated edit starts its replan on the frame it arrives"
    );
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert_eq!(wakes(2), 2);
    // Two moves in quick succession (a drag): the second waits out the debounce.
    let mut p = TRUCK_DOCKED;
    p.x += 1.0;
    move_truck(&mut app, p);
    app.update();
    p.x += 1.0;
    move_truck(&mut app, p);
    // The first move's task (if it started) finishes; the second move's does not start.
    let t = std::time::Instant::now();
    while app.world().resource::<Planning>().running() && t.elapsed() < Duration::from_secs(120) {
        app.update();
        std::thread::sleep(Duration::from_millis(5));
    }
    for _ in 0..3 {
        app.update();
    }
    let planning = app.world().resource::<Planning>();
    assert!(
        planning.busy() && !planning.running(),
        "the drag's last move waits"
    );
    assert!(planning.result.as_ref().unwrap().generation < planning.generation);
}

/// A drag is a drag from its first move: once the pointer has taken hold, even a single
/// move is updated locally and the full replan waits for the release.
#[test]
fn a_drag_is_updated_locally_from_its_first_move() {
    let mut app = planned_with_long_debounce("ecs-first-move");
    let planned = app.world().resource::<Planning>().generation;
    app.world_mut().write_message(driveway::ecs::DragStarted);
    move_truck(&mut app, TRUCK_DOCKED);
    app.update();
    assert!(
        !app.world().resource::<Planning>().running(),
        "the first move of a drag starts no full replan"
    );
    wait_for_preview(&mut app);
    let planning = app.world().resource::<Planning>();
    assert_eq!(planning.result.as_ref().unwrap().generation, planned);
    assert!(!planning.running());
    assert!(app.world().resource::<Routes>().connections_generation == Some(planned + 1));
    release_replans_at_once(&mut app);
}

#[test]
fn the_end_of_a_drag_replans_at_once() {
    // A long debounce: a drag whose pointer never rests would never replan.
    let mut app = planned_with_long_debounce("ecs-release");
    let mut p = TRUCK_DOCKED;
    p.x += 1.0;
    move_truck(&mut app, p);
    app.update();
    move_truck(&mut app, TRUCK_DOCKED);
    // The first move's task (if it started) is cancelled by the second and dropped.
    let t = std::time::Instant::now();
    while app.world().resource::<Planning>().running() && t.elapsed() < Duration::from_secs(120) {
        app.update();
        std::thread::sleep(Duration::from_millis(5));
    }
    app.update();
    assert!(
        !app.world().resource::<Planning>().running(),
        "the drag's last move waits for the pointer to rest"
    );
    release_replans_at_once(&mut app);
}

/// Letting go of the truck on the dock starts the full replan on the frame the release
/// arrives, and that plan has the truck bed's route.
fn release_replans_at_once(app: &mut App) {
    app.world_mut().write_message(driveway::ecs::DragEnded);
    app.update();
    assert!(
        app.world().resource::<Planning>().running(),
        "the release starts the replan on the frame it arrives"
    );
    assert!(update_until_planned(app, Duration::from_secs(120)));
    assert!(truck_bed_route(app).found, "the released layout is planned");
}

#[test]
fn a_cancelled_replan_gives_up_and_an_uncancelled_one_matches_replan() {
    use std::sync::atomic::AtomicBool;
    let app = app_with_truck_away("ecs-cancel");
    let doc = app.world().resource::<driveway::ecs::Document>();
    let res = driveway_core::voxel::Resolution::Cell(0.1);
    let cancelled = AtomicBool::new(true);
    assert!(
        driveway_core::pipeline::replan_until(&doc.layout, &doc.meshes, res, 1, None, &cancelled)
            .is_none()
    );
    let go_on = AtomicBool::new(false);
    let a = driveway_core::pipeline::replan_until(&doc.layout, &doc.meshes, res, 1, None, &go_on)
        .expect("not cancelled");
    let b = driveway_core::pipeline::replan(&doc.layout, &doc.meshes, res, 1, None);
    let (a, b) = (a.planned.unwrap(), b.planned.unwrap());
    for (a, b) in a.classes.iter().zip(&b.classes) {
        let (a, b) = (a.plan.as_ref().unwrap(), b.plan.as_ref().unwrap());
        assert_eq!(a.surface.reached, b.surface.reached);
    }
}

#[test]
fn changing_one_vehicle_replans_only_its_surface() {
    let mut app = app_with_truck_away("ecs-keep");
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    let graph_of = |app: &App, name: &str| {
        let result = app.world().resource::<Planning>().result.clone().unwrap();
        let planned = result.planned.as_ref().unwrap();
        let i = planned
            .classes
            .iter()
            .position(|c| c.request.class.name == name)
            .unwrap();
        planned.graphs[i].clone().expect("a graph")
    };
    let (forklift, worker) = (graph_of(&app, "forklift_1"), graph_of(&app, "worker_1"));
    // The worker grows 10 cm: nothing else moved, so the forklifts keep their plan.
    let mut v = app
        .world()
        .resource::<driveway::ecs::Document>()
        .layout
        .vehicles
        .iter()
        .find(|v| v.name == "worker_1")
        .unwrap()
        .clone();
    v.height = Some(
        app.world()
            .resource::<driveway::ecs::Document>()
            .vehicle_class("worker_1")
            .unwrap()
            .height
            + 0.1,
    );
    app.world_mut()
        .write_message(DocumentEdit(Edit::SetVehicle(v)));
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(std::sync::Arc::ptr_eq(
        &forklift,
        &graph_of(&app, "forklift_1")
    ));
    assert!(!std::sync::Arc::ptr_eq(
        &worker,
        &graph_of(&app, "worker_1")
    ));
    // What was kept and what was grown again equal planning from scratch.
    assert_plan_matches_fresh(&app);
}

#[test]
fn an_edit_that_cannot_be_planned_says_why_and_keeps_the_last_plan() {
    let mut app = factory_app("ecs-unplannable", true);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    let rects = |app: &App| {
        let p = app.world().resource::<Planning>();
        let planned = p.result.as_ref().unwrap().planned.clone().unwrap();
        planned
            .classes
            .iter()
            .map(|c| c.plan.as_ref().map_or(0, |p| p.rects.rects.len()))
            .collect::<Vec<_>>()
    };
    let before = rects(&app);
    // A 5 mm grid over the whole factory is refused before anything is allocated.
    app.world_mut()
        .write_message(DocumentEdit(Edit::SetResolution(
            driveway_core::voxel::Resolution::Cell(0.005),
        )));
    assert!(update_until_planned(&mut app, Duration::from_secs(60)));
    let p = app.world().resource::<Planning>();
    let r = p.result.as_ref().unwrap();
    assert_eq!(r.generation, p.generation);
    let e = r.error.as_ref().expect("refused").to_string();
    assert!(e.contains("factory.toml") && e.contains("columns"), "{e}");
    assert_eq!(rects(&app), before, "the last plan that worked is kept");
    // The next edit that can be planned replans in full.
    app.world_mut()
        .write_message(DocumentEdit(Edit::SetResolution(
            driveway_core::voxel::Resolution::Cell(0.1),
        )));
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(
        app.world()
            .resource::<Planning>()
            .result
            .as_ref()
            .unwrap()
            .error
            .is_none()
    );
    assert_plan_matches_fresh(&app);
}

/// While a drag streams moves in (the full replan waiting for the pointer to rest), each
/// new position is updated locally: previews of newer layouts arrive without a full
/// replan, and the last one shows what planning that layout from scratch gives.
#[test]
fn a_drag_updates_rectangles_and_routes_locally_while_the_full_replan_waits() {
    let mut app = planned_with_long_debounce("ecs-drag-local");
    assert!(!truck_bed_route(&mut app).found, "the truck is away");
    // Every connection's route for each of its vehicles is there without asking: seven in
    // the demo, all found but the two forklifts' into the truck that is away.
    let to_truck = |app: &App| {
        let routes = app.world().resource::<Routes>();
        assert_eq!(routes.connections.len(), 7, "{:?}", routes.connections);
        for c in routes.connections.iter().filter(|c| c.to != "truck") {
            assert!(c.path.found, "{} -> {} by {}", c.from, c.to, c.vehicle);
        }
        routes
            .connections
            .iter()
            .filter(|c| c.to == "truck")
            .map(|c| c.path.found)
            .collect::<Vec<_>>()
    };
    assert_eq!(to_truck(&app), [false, false]);
    // The local plan a drag starts from is made once the full plan is in, before the
    // first move: the drag's moves make no copy of their own.
    let t = std::time::Instant::now();
    while app
        .world()
        .resource::<driveway::ecs::DragPreview>()
        .warming()
    {
        assert!(t.elapsed() < Duration::from_secs(120), "still warming");
        app.update();
        std::thread::sleep(Duration::from_millis(2));
    }
    let copies = |app: &App| {
        app.world()
            .resource::<driveway::ecs::DragPreview>()
            .copies()
    };
    assert_eq!(copies(&app), 1, "made ready after the full plan");
    let planned = app
        .world()
        .resource::<Planning>()
        .result
        .clone()
        .unwrap()
        .generation;
    // A drag in steps onto the dock, frame after frame (as a pointer sends them: each
    // move within the debounce of the one before), then the pointer holds still.
    let steps = 6;
    for k in 1..=steps {
        let mut p = TRUCK_DOCKED;
        p.x += TRUCK_AWAY_OFFSET * (1.0 - k as f64 / steps as f64);
        move_truck(&mut app, p);
        app.update();
    }
    wait_for_preview(&mut app);
    let world = app.world();
    let planning = world.resource::<Planning>();
    assert_eq!(
        planning.result.as_ref().unwrap().generation,
        planned,
        "no full replan during the drag"
    );
    let drag = world.resource::<driveway::ecs::DragPreview>();
    assert!(drag.shown >= 1, "{} previews", drag.shown);
    assert_eq!(
        drag.copies(),
        1,
        "the drag went on from the plan made ready"
    );
    let preview = drag.latest.clone().unwrap();
    // The routes follow: the docked truck's bed is reachable in the preview.
    let routes = world.resource::<Routes>();
    assert_eq!(routes.generation, Some(preview.generation));
    assert!(routes.results[0].found, "the bed is reached once docked");
    assert_eq!(routes.connections_generation, Some(preview.generation));
    // The preview's rectangles are those of planning the docked layout from scratch.
    let doc = world.resource::<driveway::ecs::Document>();
    let fresh = driveway_core::pipeline::replan(
        &doc.layout,
        &doc.meshes,
        driveway_core::voxel::Resolution::Cell(0.1),
        0,
        None,
    );
    // The connections' routes too (the truck's station stays in the yard: still none).
    let fresh_routes = fresh.connection_routes(&doc.layout);
    assert_eq!(fresh_routes.len(), routes.connections.len());
    for (a, b) in routes.connections.iter().zip(&fresh_routes) {
        assert_eq!((&a.from, &a.to, &a.vehicle), (&b.from, &b.to, &b.vehicle));
        assert_eq!(a.path.found, b.path.found, "{} -> {}", a.from, a.to);
        let (la, lb) = (a.path.length_m, b.path.length_m);
        assert!(
            (la - lb).abs() <= 1e-6 * lb.max(1.0),
            "{} -> {}: {la} vs {lb}",
            a.from,
            a.to
        );
    }
    let fresh = fresh.planned.unwrap();
    for (name, outlines) in &preview.rects {
        let c = fresh
            .classes
            .iter()
            .find(|c| &c.request.class.name == name)
            .unwrap();
        let vox = fresh.voxels_for(&c.request.class);
        let expect: Vec<_> = c
            .plan
            .as_ref()
            .unwrap()
            .rects
            .rects
            .iter()
            .map(|r| {
                r.outline(vox.cell)
                    .map(|q| vox.to_world(q + glam::Vec3::Y * 0.03))
            })
            .collect();
        assert!(outlines == &expect, "{name}");
    }
    // Letting go plans the final layout in full.
    app.world_mut().write_message(driveway::ecs::DragEnded);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(truck_bed_route(&mut app).found);
}
