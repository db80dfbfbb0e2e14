use driveway_core::local_update::LocalPlan;
use driveway_core::pipeline::*;
use driveway_core::scene::*;
use driveway_core::voxel::*;
use std::time::Instant;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let layout = Layout::load(std::path::Path::new(&path)).unwrap();
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).unwrap();
    let mut away = layout.clone();
    let off = driveway_core::factory::TRUCK_AWAY_OFFSET;
    away.objects
        .iter_mut()
        .find(|o| o.name == "truck")
        .unwrap()
        .position[0] += off;
    let scene = away.to_scene_from(&meshes).unwrap();
    let (_, hi) = layout.to_scene_from(&meshes).unwrap().local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let t = Instant::now();
    let mut plan = LocalPlan::new(scene, params, class_requests(&layout));
    println!("scratch {:.1} ms, surfaces {}", ms(t), plan.surfaces.len());
    let steps: usize = std::env::args().nth(2).map(|s| s.parse().unwrap()).unwrap_or(40);
    let mut times = vec![];
    for k in 1..=steps {
        let mut l = layout.clone();
        l.objects
            .iter_mut()
            .find(|o| o.name == "truck")
            .unwrap()
            .position[0] += off * (1.0 - k as f64 / steps as f64);
        let sc = l.to_scene_from(&meshes).unwrap();
        let u = plan.apply(sc);
        times.push(u.total_ms);
        if k % 10 == 0 {
            println!("step {k}: {:?}", u);
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "median {:.1} p95 {:.1}",
        times[steps / 2],
        times[steps * 95 / 100]
    );
    let t = Instant::now();
    let fresh = LocalPlan::new(
        layout.to_scene_from(&meshes).unwrap(),
        params,
        class_requests(&layout),
    );
    println!("final scratch {:.1} ms", ms(t));
    for (a, b) in plan.surfaces.iter().zip(&fresh.surfaces) {
        let (pa, pb) = (a.surface.as_ref().unwrap(), b.surface.as_ref().unwrap());
        println!(
            "{}: cells {} {} rects {} {} portals {} {}",
            a.request.class.name,
            pa.surface.cells,
            pb.surface.cells,
            pa.rects.rects.len(),
            pb.rects.rects.len(),
            pa.rects.portals.len(),
            pb.rects.portals.len()
        );
        assert_eq!(pa.rects.rects, pb.rects.rects);
    }
}
