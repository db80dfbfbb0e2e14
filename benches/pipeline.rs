//! Voxelize + surface + rectangles on Recast's meshes (at Recast's "fine" settings) and on the
//! demo factory at its benchmark size. Run: `cargo bench --bench pipeline`.

use criterion::{Criterion, criterion_group, criterion_main};
use driveway::pipeline::plan_class;
use driveway::rects::framed_rects;
use driveway::scene::Scene;
use driveway::surface::driving_surface;
use driveway::vehicle::{Preset, VehicleClass};
use driveway::voxel::{Resolution, VoxelParams, voxelize};
use glam::DVec3;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

fn recast_agent() -> VehicleClass {
    let mut c = Preset::Worker.class();
    c.height = 2.0;
    c.width = 1.2;
    c.max_step = 0.9;
    c.max_slope_deg = 45.0;
    c
}

fn bench_scene(c: &mut Criterion, name: &str, scene: &Scene, class: &VehicleClass, seed: DVec3) {
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), Some(0.1), hi).unwrap();
    let vox = voxelize(scene, &params, false);
    let surf = driving_surface(&vox, class, seed).expect("seed on the surface");
    let mut g = c.benchmark_group(name);
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.bench_function("voxelize", |b| {
        b.iter(|| black_box(voxelize(scene, &params, false)))
    });
    g.bench_function("surface", |b| {
        b.iter(|| black_box(driving_surface(&vox, class, seed).unwrap()))
    });
    g.bench_function("rectangles", |b| {
        b.iter(|| black_box(framed_rects(&vox, &surf)))
    });
    g.bench_function("total", |b| {
        b.iter(|| {
            let vox = voxelize(scene, &params, false);
            black_box(plan_class(&vox, class, seed).unwrap())
        })
    });
    g.finish();
}

fn recast_meshes(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    for (file, seed) in [
        ("nav_test.obj", DVec3::new(18.1385, -2.37, -21.3191)),
        ("dungeon.obj", DVec3::new(-12.06, 0.0015, 0.62)),
    ] {
        let path = dir.join(file);
        if !path.exists() {
            eprintln!("skipping {}: not found", path.display());
            continue;
        }
        let scene = Scene::load(&path).unwrap();
        bench_scene(
            c,
            file.trim_end_matches(".obj"),
            &scene,
            &recast_agent(),
            seed,
        );
    }
}

criterion_group!(benches, recast_meshes);
criterion_main!(benches);
