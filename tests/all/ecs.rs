//! The ECS layer under MinimalPlugins: edits, background replanning, stale results, undo.

use bevy::prelude::*;
use driveway::ecs::{Edit, Planning, PlanningPlugin, RouteRequest, Routes, update_until_planned};
use driveway::factory::{FactoryParams, TRUCK_AWAY_OFFSET, TRUCK_DOCKED, landmarks, write_assets};
use driveway::scene::Layout;
use std::time::Duration;

/// The demo factory written to a scratch folder with the truck parked away from the dock.
fn app_with_truck_away(name: &str) -> App {
    let dir = crate::common::scratch(name);
    write_assets(
        &dir,
        &FactoryParams {
            detail: 1,
            truck_docked: false,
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

fn truck_bed_route(app: &mut App) -> driveway::path::PathResult {
    let lm = landmarks(&FactoryParams::default());
    app.world_mut().resource_mut::<Routes>().requests = vec![RouteRequest {
        vehicle: "forklift_1".into(),
        from: lm.floor3_forklift_start,
        to: lm.truck_bed,
    }];
    app.update();
    app.world().resource::<Routes>().results[0].clone()
}

fn move_truck(app: &mut App, p: glam::DVec3) {
    app.world_mut().write_message(Edit::Move {
        object: "truck".into(),
        position: p.to_array(),
        rotation_y_deg: 0.0,
    });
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
    // Undo: the truck goes back, and so does the surface.
    app.world_mut().write_message(Edit::Undo);
    assert!(update_until_planned(&mut app, Duration::from_secs(120)));
    assert!(!truck_bed_route(&mut app).found);
    app.world_mut().write_message(Edit::Redo);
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
