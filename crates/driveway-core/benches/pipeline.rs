//! Voxelize + surface + rectangles on Recast's meshes (at Recast's "fine" settings) and on the
//! demo factory at its benchmark size. Run: `cargo bench --bench pipeline`.

use criterion::{Criterion, criterion_group, criterion_main};
use driveway_core::factory::{
    BENCHMARK_DETAIL, FactoryParams, factory, named_points, write_assets,
};
use driveway_core::path::NavGraph;
use driveway_core::pipeline::plan_class;
use driveway_core::pipeline::replan;
use driveway_core::rects::framed_rects;
use driveway_core::scene::Scene;
use driveway_core::scene::{Layout, MeshCache};
use driveway_core::sim::{Model, NearestIdle, simulate};
use driveway_core::surface::driving_surface;
use driveway_core::transport::PathTravel;
use driveway_core::vehicle::{Preset, VehicleClass};
use driveway_core::voxel::{Resolution, VoxelParams, voxelize};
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
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/meshes");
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

/// The demo factory at the paper's benchmark size (648,140 triangles), forklift class.
fn factory_benchmark(c: &mut Criterion) {
    let params = FactoryParams {
        detail: BENCHMARK_DETAIL,
        truck_docked: true,
    };
    let scene = factory(&params).build();
    let lm = named_points(&params);
    let forklift = Preset::Forklift.class();
    bench_scene(
        c,
        "factory_648k",
        &scene,
        &forklift,
        lm.floor3_forklift_start,
    );
    // Path queries between random pairs of surface cells (across floors).
    let (_, hi) = scene.local_bounds();
    let grid = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let vox = voxelize(&scene, &grid, false);
    let plan = plan_class(&vox, &forklift, lm.floor3_forklift_start).unwrap();
    let cells: Vec<usize> = (0..vox.spans.len())
        .filter(|&s| plan.surface.reached[s])
        .collect();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        cells[(seed % cells.len() as u64) as usize]
    };
    let pairs: Vec<(DVec3, DVec3)> = (0..256)
        .map(|_| {
            let a = vox.to_world(vox.span_point(next()));
            let b = vox.to_world(vox.span_point(next()));
            (a, b)
        })
        .collect();
    // Criterion reports the mean over batches; the requirement is on the median query, so
    // time each one on its own as well.
    let t = std::time::Instant::now();
    let graph = NavGraph::build(&vox, &plan.rects);
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut each: Vec<f64> = (0..3)
        .flat_map(|_| pairs.iter())
        .map(|&(a, z)| {
            let t = std::time::Instant::now();
            black_box(graph.find_path(&vox, &plan.surface, a, z));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    each.sort_by(f64::total_cmp);
    let q = |f: f64| each[((each.len() - 1) as f64 * f) as usize];
    println!(
        "factory_648k_paths: {} search nodes built in {build_ms:.1} ms; per query over {} random pairs: median {:.1} us, p90 {:.1} us, max {:.1} us",
        graph.node_count(),
        pairs.len(),
        q(0.5),
        q(0.9),
        q(1.0)
    );
    let mut g = c.benchmark_group("factory_648k_paths");
    g.sample_size(50);
    let mut i = 0;
    g.bench_function("random_pair_query", |b| {
        b.iter(|| {
            let (a, z) = pairs[i % pairs.len()];
            i += 1;
            black_box(graph.find_path(&vox, &plan.surface, a, z))
        })
    });
    g.finish();
}

/// What the editor runs after an edit: scene from the layout, voxels, the surfaces of all
/// five vehicles of the demo factory, rectangles and search graphs.
fn editor_replan(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("driveway-bench-{}", std::process::id()));
    write_assets(&dir, &FactoryParams::default()).unwrap();
    let layout = Layout::load(&dir.join("factory.toml")).unwrap();
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).unwrap();
    let mut g = c.benchmark_group("demo_factory_replan");
    g.sample_size(10).measurement_time(Duration::from_secs(6));
    g.bench_function("five_vehicles", |b| {
        b.iter(|| black_box(replan(&layout, &meshes, Resolution::Cell(0.1), 1, None)))
    });
    // The truck dragged onto the dock: only its columns are rasterized again.
    let mut away = layout.clone();
    let truck = away.objects.iter_mut().find(|o| o.name == "truck").unwrap();
    truck.position[0] += driveway_core::factory::TRUCK_AWAY_OFFSET;
    let before = replan(&away, &meshes, Resolution::Cell(0.1), 1, None);
    g.bench_function("truck_docked_after_away", |b| {
        b.iter(|| {
            black_box(replan(
                &layout,
                &meshes,
                Resolution::Cell(0.1),
                2,
                Some(&before),
            ))
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Eight simulated hours of the demo factory's material flow on real paths (travel times
/// cached per point pair after the first run, as in the editor).
fn demo_simulation(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("driveway-sim-bench-{}", std::process::id()));
    write_assets(&dir, &FactoryParams::default()).unwrap();
    let layout = Layout::load(&dir.join("factory.toml")).unwrap();
    let (mut travel, vehicles) = PathTravel::new(&layout, Resolution::Cell(0.1)).unwrap();
    let model = Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
    .unwrap();
    let mut g = c.benchmark_group("demo_simulation");
    g.sample_size(20);
    g.bench_function("eight_hours", |b| {
        b.iter(|| {
            black_box(simulate(
                &model,
                &mut travel,
                &mut NearestIdle,
                8.0 * 3600.0,
                1,
                false,
            ))
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(
    benches,
    recast_meshes,
    factory_benchmark,
    editor_replan,
    demo_simulation
);
criterion_main!(benches);
