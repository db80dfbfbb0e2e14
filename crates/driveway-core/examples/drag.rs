//! Replays the `local_update` bench's machine drag outside criterion: the demo factory at
//! `DETAIL`, `packer_g1` dragged 8 m along +x in `STEPS` steps, each step a local update with
//! every connection's routes. Prints the full plan's time, each stage's mean and the steps'
//! median and 95th percentile. With `STEPS` 1 and 41 under callgrind, the difference over 40
//! is the instructions of one step.
//!
//!     cargo run --release -p driveway-core --example drag -- DETAIL STEPS [ROUNDS]

use driveway_core::factory::{FactoryParams, write_assets};
use driveway_core::local_update::{LocalPlan, connection_routes, drag_steps};
use driveway_core::scene::{Layout, MeshCache};
use driveway_core::voxel::{Resolution, VoxelParams};
use glam::DVec3;
use std::time::Instant;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: drag DETAIL STEPS [ROUNDS]";
    let num = |i: usize, default: Option<u32>| -> Result<u32, String> {
        match args.get(i) {
            Some(a) => a.parse().map_err(|_| format!("{a}: {usage}")),
            None => default.ok_or_else(|| usage.to_string()),
        }
    };
    let (detail, steps, rounds) = (num(1, None)?, num(2, None)?, num(3, Some(1))?);
    let dir = std::env::temp_dir().join(format!("driveway-drag-{}-{detail}", std::process::id()));
    write_assets(
        &dir,
        &FactoryParams {
            detail,
            truck_docked: false,
        },
    )
    .map_err(|e| e.to_string())?;
    let layout = Layout::load(&dir.join("factory.toml")).map_err(|e| e.to_string())?;
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_dir_all(&dir);
    let k = layout
        .objects
        .iter()
        .position(|o| o.name == "packer_g1")
        .ok_or("no packer_g1 in the factory")?;
    let from = DVec3::from(layout.objects[k].position);
    let scene = layout.to_scene_from(&meshes).map_err(|e| e.to_string())?;
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, scene.local_bounds().1)
        .map_err(|e| e.to_string())?;
    let t = Instant::now();
    let mut plan = LocalPlan::from_layout(&layout, &meshes, params).map_err(|e| e.to_string())?;
    println!(
        "{} triangles, full plan {:.0} ms",
        scene.triangles.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    let there = drag_steps(&layout, k, from + DVec3::X * 8.0, None, steps as usize);
    let mut back_from = layout.clone();
    back_from.objects[k].position = (from + DVec3::X * 8.0).to_array();
    let back = drag_steps(&back_from, k, from, None, steps as usize);
    let mut times = Vec::new();
    // Every route's length summed over the steps: the same sum before and after a change
    // that keeps the plans.
    let mut lengths = 0.0f64;
    let mut found = 0usize;
    let mut stages = [0.0f64; 2];
    for r in 0..rounds {
        for l in if r % 2 == 0 { &there } else { &back } {
            let t = Instant::now();
            let u = plan.apply_layout(l, &meshes).map_err(|e| e.to_string())?;
            for r in connection_routes(l, &plan) {
                found += r.path.found as usize;
                lengths += r.path.length_m;
            }
            times.push(t.elapsed().as_secs_f64() * 1e3);
            for (s, v) in stages.iter_mut().zip([u.voxels_ms, u.surfaces_ms]) {
                *s += v;
            }
        }
    }
    let n = times.len() as f64;
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!("routes found {found}, their lengths summed {lengths:.6} m");
    println!(
        "{} steps: median {:.2} ms, p95 {:.2} ms, max {:.2} ms; means: voxels {:.2}, surfaces and the rest {:.2} ms",
        times.len(),
        q(0.5),
        q(0.95),
        times[times.len() - 1],
        stages[0] / n,
        stages[1] / n
    );
    Ok(())
}
