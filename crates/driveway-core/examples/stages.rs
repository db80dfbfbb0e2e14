use driveway_core::local_update::*;
use driveway_core::pipeline::*;
use driveway_core::scene::*;
use driveway_core::voxel::*;
use glam::DVec3;
use std::time::Instant;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let obj = std::env::args().nth(2).unwrap();
    let dx: f64 = std::env::args().nth(3).unwrap().parse().unwrap();
    let layout = Layout::load(std::path::Path::new(&path)).unwrap();
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).unwrap();
    let (_, hi) = layout.to_scene_from(&meshes).unwrap().local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let mut plan = LocalPlan::from_layout(&layout, &meshes, params).unwrap();
    let k = layout.objects.iter().position(|o| o.name == obj).unwrap();
    let to = DVec3::from(layout.objects[k].position) + DVec3::X * dx;
    let steps = drag_steps(&layout, k, to, None, 40);
    let (mut a, mut b, mut c, mut d) = (vec![], vec![], vec![], vec![]);
    for rep in 0..3 {
        for l in &steps {
            let before: Vec<Vec<u64>> = plan
                .surfaces
                .iter()
                .map(|s| {
                    s.surface
                        .as_ref()
                        .map(|p| p.surface.tiling.tiles.iter().map(|t| t.version).collect())
                        .unwrap_or_default()
                })
                .collect();
            let t = Instant::now();
            let u = plan.apply_layout(l, &meshes).unwrap();
            if rep == 1 && d.len() < 3 {
                for (b, s) in before.iter().zip(&plan.surfaces) {
                    if let Ok(p) = &s.surface {
                        let n = p
                            .surface
                            .tiling
                            .tiles
                            .iter()
                            .zip(b)
                            .filter(|(t, v)| t.version != **v)
                            .count();
                        print!("{}:{} ", s.request.class.name, n);
                    }
                }
                println!();
            }
            let m = ms(t);
            let t = Instant::now();
            let r = connection_routes(l, &plan);
            let rt = ms(t);
            std::hint::black_box(r);
            if rep > 0 {
                a.push(u.voxels_ms);
                b.push(u.surfaces_ms);
                c.push(m);
                d.push(rt);
            }
        }
        plan.apply_layout(&layout, &meshes).unwrap();
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "voxels {:.2} surfaces {:.2} update {:.2} routes {:.2}",
        med(&mut a),
        med(&mut b),
        med(&mut c),
        med(&mut d)
    );
}
