use driveway_core::path::NavGraph;
use driveway_core::pipeline::*;
use driveway_core::rects::framed_rects;
use driveway_core::scene::*;
use driveway_core::surface::driving_surface;
use driveway_core::voxel::*;
use std::time::Instant;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let layout = Layout::load(std::path::Path::new(&path)).unwrap();
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes).unwrap();
    let scene = layout.to_scene_from(&meshes).unwrap();
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let t = Instant::now();
    let vox = voxelize(&scene, &params, false);
    println!("voxelize {:.1} ms, spans {}", ms(t), vox.spans.len());
    for r in class_requests(&layout) {
        if r.class.up != driveway_core::vehicle::Up::PosY {
            continue;
        }
        let t = Instant::now();
        let s = driving_surface(&vox, &r.class, r.seed).unwrap();
        let a = ms(t);
        let t = Instant::now();
        let rects = framed_rects(&vox, &s);
        let b = ms(t);
        let t = Instant::now();
        let g = NavGraph::build(&vox, &rects);
        let c = ms(t);
        println!(
            "{}: surface {a:.1} rects {b:.1} ({} rects) graph {c:.1} ({} nodes) cells {} tiles computed {}",
            r.class.name,
            rects.rects.len(),
            g.node_count(),
            s.cells,
            s.tiling.tiles.iter().filter(|t| t.computed).count()
        );
    }
}
