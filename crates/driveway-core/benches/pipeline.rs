//! Voxelize + surface + rectangles on Recast's meshes (at Recast's "fine" settings) and on the
//! demo factory at its benchmark size. Run: `cargo bench --bench pipeline`.

use criterion::{Criterion, criterion_group, criterion_main};
use driveway_core::factory::corpus::recast_agent;
use driveway_core::factory::{
    BENCHMARK_DETAIL, FactoryParams, factory, named_points, write_assets,
};
use driveway_core::local_update::{LocalPlan, connection_routes, drag_steps};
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

/// The corpus of scene styles (`driveway factory --style`), 200,000 triangles each, with
/// Recast's agent and cells (0.1 m, cell height 0.1 m): `… -- corpus_`.
fn corpus_styles(c: &mut Criterion) {
    use driveway_core::factory::corpus::{GROUND_POINT, Style, corpus};
    for style in Style::ALL {
        let scene = corpus(style, 200_000).build();
        let name = format!("corpus_{}", style.name());
        bench_scene(c, &name, &scene, &recast_agent(), GROUND_POINT);
    }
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
    for traffic in [true, false] {
        let mut model = model.clone();
        model.traffic = traffic;
        let name = if traffic {
            "eight_hours"
        } else {
            "eight_hours_no_traffic"
        };
        g.bench_function(name, |b| {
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
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

/// A 90 x 60 m warehouse: eight 50 m racks with 3.8 m aisles, sources at the aisles' west
/// ends, sinks at the east ends (each line crosses to another aisle), `fleet` forklifts
/// (up to 61) parked along the walls; six jobs per forklift and hour in all.
fn warehouse(dir: &Path, fleet: usize) -> Layout {
    std::fs::create_dir_all(dir).unwrap();
    let mut obj =
        String::from("o floor\nv 0 0 0\nv 90 0 0\nv 90 0 60\nv 0 0 60\nf 1 3 2\nf 1 4 3\n");
    let mut n = 4;
    for k in 0..8 {
        let (x0, x1, z0, z1, h) = (20.0, 70.0, 5.0 + 5.0 * k as f64, 6.2 + 5.0 * k as f64, 3.0);
        obj += &format!("o rack{k}\n");
        for (x, y, z) in [
            (x0, 0.0, z0),
            (x1, 0.0, z0),
            (x1, 0.0, z1),
            (x0, 0.0, z1),
            (x0, h, z0),
            (x1, h, z0),
            (x1, h, z1),
            (x0, h, z1),
        ] {
            obj += &format!("v {x} {y} {z}\n");
        }
        for f in [
            [1, 3, 2],
            [1, 4, 3],
            [5, 6, 7],
            [5, 7, 8],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 4, 8],
            [3, 8, 7],
            [4, 1, 5],
            [4, 5, 8],
        ] {
            obj += &format!("f {} {} {}\n", n + f[0] - 4, n + f[1] - 4, n + f[2] - 4);
        }
        n += 8;
    }
    std::fs::write(dir.join("hall.obj"), obj).unwrap();
    let mut t =
        String::from("[[object]]\nname = \"hall\"\nmesh = \"hall.obj\"\nrole = \"floor\"\n\n");
    let names: Vec<String> = (0..fleet).map(|i| format!("forklift_{i}")).collect();
    // Parked along the north, west and east walls, each free to drive off.
    let homes: Vec<(f64, f64)> = (0..23)
        .map(|i| (5.0 + 3.5 * i as f64, 57.0))
        .chain((0..19).map(|j| (3.0, 5.0 + 2.5 * j as f64)))
        .chain((0..19).map(|j| (87.0, 5.0 + 2.5 * j as f64)))
        .collect();
    for (name, &(x, z)) in names.iter().zip(&homes) {
        t += &format!(
            "[[vehicle]]\nname = \"{name}\"\nclass = \"forklift\"\nhome = [{x}, 0.0, {z}]\nload_time = 10.0\nunload_time = 10.0\n\n"
        );
    }
    let mean = 3600.0 * 8.0 / (6.0 * fleet as f64);
    let list = names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ");
    for k in 0..8 {
        let z = 8.1 + 5.0 * k as f64;
        t += &format!(
            "[[station]]\nname = \"in{k}\"\nkind = \"source\"\nposition = [12.0, 0.0, {z}]\n[station.interval]\ndist = \"exponential\"\nmean = {mean}\n\n"
        );
        t += &format!(
            "[[station]]\nname = \"out{k}\"\nkind = \"sink\"\nposition = [78.0, 0.0, {z}]\n\n"
        );
    }
    for k in 0..8 {
        t += &format!(
            "[[connection]]\nfrom = \"in{k}\"\nto = \"out{}\"\nvehicles = [{list}]\n\n",
            (k + 3) % 8
        );
    }
    std::fs::write(dir.join("warehouse.toml"), t).unwrap();
    Layout::load(&dir.join("warehouse.toml")).unwrap()
}

/// Eight hours of the warehouse with traffic, for growing fleets; for 25 and 50 also with
/// drives that only wait (`--drive-round off`), side by side.
fn warehouse_traffic(c: &mut Criterion) {
    let mut g = c.benchmark_group("warehouse_traffic");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    for fleet in [10, 25, 50] {
        let dir =
            std::env::temp_dir().join(format!("driveway-warehouse-{fleet}-{}", std::process::id()));
        let layout = warehouse(&dir, fleet);
        let (mut travel, vehicles) = PathTravel::new(&layout, Resolution::Cell(0.1)).unwrap();
        let variants: &[bool] = if fleet == 10 { &[true] } else { &[true, false] };
        for &drive_round in variants {
            let mut model = Model::new(
                layout.stations.clone(),
                layout.connections.clone(),
                vehicles.clone(),
            )
            .unwrap();
            model.drive_round = drive_round;
            let name = if drive_round {
                format!("{fleet}_forklifts_eight_hours")
            } else {
                format!("{fleet}_forklifts_eight_hours_waiting_only")
            };
            let r = simulate(
                &model,
                &mut travel,
                &mut NearestIdle,
                8.0 * 3600.0,
                1,
                false,
            );
            let jobs: u64 = r.connections.iter().map(|c| c.jobs).sum();
            let wait: f64 = r.vehicles.iter().map(|v| v.traffic_wait_s).sum();
            eprintln!(
                "warehouse {name}: {jobs} jobs, {} failed, {} drives waited, {} drove round, traffic wait {:.0} s per forklift",
                r.failures.len(),
                r.traffic_conflicts,
                r.traffic_detours,
                wait / fleet as f64
            );
            g.bench_function(name, |b| {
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
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    g.finish();
}

/// Step times of replayed drags, for the median and 95th percentile criterion's means hide.
fn step_stats(name: &str, steps: &mut [f64]) {
    // Criterion skips the bench when a filter leaves it out: nothing to report.
    if steps.is_empty() {
        return;
    }
    steps.sort_by(f64::total_cmp);
    let q = |p: f64| steps[((steps.len() - 1) as f64 * p).round() as usize];
    eprintln!(
        "{name}: {} steps, median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        steps.len(),
        q(0.5),
        q(0.95),
        steps[steps.len() - 1]
    );
}

/// One drag of `object` there and back in 40 steps per way, every step a local update
/// with every connection's routes; criterion times one way, the steps are printed.
fn drag_bench(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    layout: &Layout,
    meshes: &MeshCache,
    object: &str,
    to: DVec3,
) {
    let k = layout
        .objects
        .iter()
        .position(|o| o.name == object)
        .unwrap();
    let from = DVec3::from(layout.objects[k].position);
    let scene = layout.to_scene_from(meshes).unwrap();
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let t = std::time::Instant::now();
    let mut plan = LocalPlan::from_layout(layout, meshes, params).unwrap();
    let full_ms = t.elapsed().as_secs_f64() * 1e3;
    let (vox_bytes, surf_bytes) = plan.memory_bytes();
    eprintln!(
        "{name}: {} triangles, full plan {full_ms:.0} ms, voxels {:.0} MB, surfaces with their tiles {:.0} MB",
        scene.triangles.len(),
        vox_bytes as f64 / 1e6,
        surf_bytes as f64 / 1e6
    );
    let there = drag_steps(layout, k, to, None, 40);
    let mut back_from = layout.clone();
    back_from.objects[k].position = to.to_array();
    let back = drag_steps(&back_from, k, from, None, 40);
    let mut forward = true;
    let mut steps = Vec::new();
    g.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                for l in if forward { &there } else { &back } {
                    let t = std::time::Instant::now();
                    plan.apply_layout(l, meshes).unwrap();
                    black_box(connection_routes(l, &plan));
                    let dt = t.elapsed();
                    steps.push(dt.as_secs_f64() * 1e3);
                    total += dt;
                }
                forward = !forward;
            }
            total / 40
        })
    });
    step_stats(name, &mut steps);
}

/// Local updates while dragging: the demo truck onto the dock, and a machine dragged 8 m
/// across the ground floor at growing tessellation (the cost of a step should follow what
/// moved, not the scene's size). Criterion's figure is the mean step.
fn local_update(c: &mut Criterion) {
    let mut g = c.benchmark_group("local_update");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for detail in [1, 3, BENCHMARK_DETAIL] {
        let dir = std::env::temp_dir().join(format!(
            "driveway-local-bench-{}-{detail}",
            std::process::id()
        ));
        write_assets(
            &dir,
            &FactoryParams {
                detail,
                truck_docked: false,
            },
        )
        .unwrap();
        let layout = Layout::load(&dir.join("factory.toml")).unwrap();
        let mut meshes = MeshCache::new();
        layout.load_meshes(&mut meshes).unwrap();
        if detail == 1 {
            let docked = driveway_core::factory::TRUCK_DOCKED;
            drag_bench(
                &mut g,
                "truck_onto_dock_step",
                &layout,
                &meshes,
                "truck",
                docked,
            );
        }
        let to = DVec3::from(
            layout
                .objects
                .iter()
                .find(|o| o.name == "packer_g1")
                .unwrap()
                .position,
        ) + DVec3::X * 8.0;
        drag_bench(
            &mut g,
            &format!("machine_8m_step_detail_{detail}"),
            &layout,
            &meshes,
            "packer_g1",
            to,
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
    g.finish();
}

/// The demo experiment (`assets/experiments/demo.toml`: 4 scenarios × 20 replications × 8 h,
/// fleet size × policy) on 1 and on 2 threads, planning included: what a planner waits for.
fn demo_experiment(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("driveway-exp-bench-{}", std::process::id()));
    write_assets(&dir.join("factory"), &FactoryParams::default()).unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/experiments/demo.toml"),
    )
    .unwrap();
    let file = dir.join("experiments/demo.toml");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    std::fs::write(&file, text).unwrap();
    let e = driveway_core::experiment::Experiment::load(&file).unwrap();
    assert_eq!(e.runs(), 80);
    let mut g = c.benchmark_group("demo_experiment");
    g.sample_size(10).measurement_time(Duration::from_secs(30));
    for jobs in [1, 2] {
        g.bench_function(format!("4x20x8h_jobs_{jobs}"), |b| {
            b.iter(|| black_box(driveway_core::experiment::run_all(&e, jobs, &|| {}).unwrap()))
        });
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(
    benches,
    demo_experiment,
    recast_meshes,
    corpus_styles,
    factory_benchmark,
    editor_replan,
    local_update,
    demo_simulation,
    warehouse_traffic
);
criterion_main!(benches);
