//! Recast's demo meshes (../shared/meshes): multi-level connectivity and far-from-origin precision.

use crate::common::*;
use driveway_core::pipeline::{ClassPlan, plan_class};
use driveway_core::scene::Scene;
use driveway_core::surface::levels;
use driveway_core::vehicle::Preset;
use driveway_core::voxel::Voxels;
use glam::DVec3;

// Recast's settings of ../shared/peers: height 2.0, radius 0.6, climb 0.9, slope 45°.
use driveway_core::factory::corpus::recast_agent;

fn load(name: &str, cell: f32) -> Option<(Scene, Voxels)> {
    let path = shared_mesh(name)?;
    let scene = Scene::load(&path).unwrap();
    let vox = voxels(&scene, cell, false);
    Some((scene, vox))
}

fn near(vox: &Voxels, p: &ClassPlan, at: [f64; 3]) -> bool {
    reaches(vox, p, DVec3::from(at), 1.0)
}

#[test]
fn nav_test_reaches_several_levels_like_detour() {
    let Some((_, vox)) = load("nav_test.obj", 0.1) else {
        return;
    };
    let c = recast_agent();
    let up = plan_class(&vox, &c, d(10.53, 8.236, -11.02)).unwrap();
    // Detour finds this query: the upper floors connect.
    assert!(near(&vox, &up, [-0.89, 15.2404, 12.4]));
    let lv = levels(&vox, &up.surface);
    assert!(lv.len() >= 2, "levels {lv:?}");
    assert!(lv.iter().any(|l| (l - 8.2).abs() < 0.5) && lv.iter().any(|l| (l - 15.2).abs() < 0.5));
    // Detour: the ground floor does not reach the top floor at these settings.
    let ground = plan_class(&vox, &c, d(18.2528, -2.3682, -7.00024)).unwrap();
    assert!(!near(&vox, &ground, [-0.89, 15.2404, 12.4]));
    assert!(near(&vox, &ground, [-19.2062, -2.3691, 24.8027]));
    assert!(near(&vox, &ground, [-23.297, -2.3698, -17.411]));
    // Hilly part: from the terrain up to the ramps' top (Detour query 4).
    let hill = plan_class(&vox, &c, d(45.66, -1.0521, -5.05)).unwrap();
    assert!(near(&vox, &hill, [44.19, 7.7976, 19.16]));
}

#[test]
fn dungeon_ramps_and_stairs_connect_levels() {
    let Some((_, vox)) = load("dungeon.obj", 0.1) else {
        return;
    };
    let c = recast_agent();
    let low = plan_class(&vox, &c, d(-12.06, 0.0015, 0.62)).unwrap();
    assert!(near(&vox, &low, [25.13, 15.4252, -79.64]));
    assert!(near(&vox, &low, [10.03, 9.9982, -38.89]));
    assert!(levels(&vox, &low.surface).len() >= 3);
    // The forklift (10°, 3 cm steps) gets much less of it than the agent.
    let f = plan_class(&vox, &Preset::Forklift.class(), d(40.98, 9.9982, -0.54)).unwrap();
    assert!(f.surface.cells < low.surface.cells);
}

/// Height of the mesh below/above (x, z) by casting a vertical line through its triangles
/// in f64 world coordinates: independent of the voxels.
fn terrain_height(scene: &Scene, x: f64, z: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for t in &scene.triangles {
        let w = t.map(|p| scene.to_world(p));
        let (a, b, c) = (w[0], w[1], w[2]);
        let det = (b.z - c.z) * (a.x - c.x) + (c.x - b.x) * (a.z - c.z);
        if det.abs() < 1e-12 {
            continue;
        }
        let l1 = ((b.z - c.z) * (x - c.x) + (c.x - b.x) * (z - c.z)) / det;
        let l2 = ((c.z - a.z) * (x - c.x) + (a.x - c.x) * (z - c.z)) / det;
        let l3 = 1.0 - l1 - l2;
        if l1 >= 0.0 && l2 >= 0.0 && l3 >= 0.0 {
            let y = l1 * a.y + l2 * b.y + l3 * c.y;
            best = Some(best.map_or(y, |h: f64| h.max(y)));
        }
    }
    best
}

#[test]
fn undulating_five_km_out_keeps_its_precision() {
    let Some((scene, vox)) = load("undulating.obj", 0.1) else {
        return;
    };
    assert!(scene.origin.x > 4999.0 && scene.origin.z > 4999.0);
    let (x, z) = (5050.03, 5049.97);
    let y = terrain_height(&scene, x, z).unwrap();
    let p = plan_class(&vox, &recast_agent(), d(x, y, z)).unwrap();
    let seed = vox.to_world(vox.span_point(p.surface.seed as usize));
    // Snapped within the 0.5 m search radius (steep cells nearby are eroded away).
    assert!(
        ((seed.x - x).powi(2) + (seed.z - z).powi(2)).sqrt() < 0.58,
        "{seed}"
    );
    let exact = terrain_height(&scene, seed.x, seed.z).unwrap();
    assert!((seed.y - exact).abs() < 0.01, "{} vs {exact}", seed.y);
    // Every reached cell sits on the terrain within a centimetre, far from the origin.
    for q in reached_points(&vox, &p).iter().step_by(997) {
        let h = terrain_height(&scene, q.x, q.z).unwrap();
        assert!((q.y - h).abs() < 0.01, "{q}: terrain {h}");
    }
    assert!(p.surface.area_m2(&vox) > 5000.0);
}

/// Detour's paths for the same points and settings (../shared/peers): ours is never more
/// than 1% longer (in x, z; Detour's points float 0.1 m above the floor), and where Detour
/// finds none, neither do we.
#[test]
fn paths_are_no_longer_than_detours() {
    let peers = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/peers/recast_detour_queries.json");
    let Ok(text) = std::fs::read_to_string(&peers) else {
        eprintln!("skipping: {} not found", peers.display());
        return;
    };
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for mesh in ["nav_test", "dungeon"] {
        let Some(path) = shared_mesh(&format!("{mesh}.obj")) else {
            return;
        };
        let fine = &v["meshes"][mesh]["fine"];
        let scene = Scene::load(&path).unwrap();
        let (_, hi) = scene.local_bounds();
        let params = driveway_core::voxel::VoxelParams::resolve(
            driveway_core::voxel::Resolution::Cell(0.1),
            Some(0.1),
            hi,
        )
        .unwrap();
        let vox = driveway_core::voxel::voxelize(&scene, &params, false);
        let c = recast_agent();
        for q in fine["queries"].as_array().unwrap() {
            let p3 = |a: &serde_json::Value| {
                let a = a.as_array().unwrap();
                d(
                    a[0].as_f64().unwrap(),
                    a[1].as_f64().unwrap(),
                    a[2].as_f64().unwrap(),
                )
            };
            // The points as Detour snapped them (its path ends, 0.1 m above the floor); a
            // query Detour could not complete keeps its requested goal.
            let pts = q["points"].as_array().unwrap();
            let down = d(0.0, -0.1, 0.0);
            let from = p3(&pts[0]) + down;
            let to = if q["found"].as_bool().unwrap() {
                p3(pts.last().unwrap()) + down
            } else {
                p3(&q["end"])
            };
            let plan = plan_class(&vox, &c, from).unwrap();
            let r = crate::paths::query(&vox, &plan, from, to);
            let detour = q["length_xz"].as_f64().unwrap();
            if q["found"].as_bool().unwrap() {
                assert!(r.found, "{mesh} {from} -> {to}: {:?}", r.reason);
                let ours: f64 = r
                    .points
                    .windows(2)
                    .map(|w| glam::DVec2::new(w[1].x - w[0].x, w[1].z - w[0].z).length())
                    .sum();
                eprintln!("{mesh}: ours {ours:.3} m, Detour {detour:.3} m");
                assert!(
                    ours <= detour * 1.01,
                    "{mesh} {from} -> {to}: {ours:.3} vs Detour {detour:.3}"
                );
            } else {
                assert!(
                    !r.found,
                    "{mesh} {from} -> {to}: Detour finds no path, we do"
                );
            }
        }
    }
}
