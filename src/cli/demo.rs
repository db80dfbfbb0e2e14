//! `driveway demo`: the demo factory planned for its vehicles, printed as a headless summary
//! (with no arguments at all, `driveway` opens the editor on the same factory instead).

use driveway_core::error::Result;
use driveway_core::factory::{FactoryParams, factory, named_points};
use driveway_core::pipeline::{ClassRequest, ms, plan};
use driveway_core::surface::levels;
use driveway_core::vehicle::Preset;
use driveway_core::voxel::{Resolution, VoxelParams};
use std::time::Instant;

pub fn run() -> Result<()> {
    let t = Instant::now();
    let params = FactoryParams::default();
    let scene = factory(&params).build();
    let lm = named_points(&params);
    let (_, hi) = scene.local_bounds();
    let grid = VoxelParams::resolve(Resolution::Cell(0.1), None, hi)?;
    let requests = [
        (Preset::Forklift, lm.floor3_forklift_start),
        (Preset::Worker, lm.worker_floor3),
        (Preset::Agv, lm.ground_start),
        (Preset::Packet, lm.belt_start),
    ]
    .map(|(p, seed)| ClassRequest {
        class: p.class(),
        seed,
    });
    let planned = plan(&scene, &grid, &requests);
    println!(
        "Driveway demo factory: {} triangles, three floors joined by two ramps and stairs, \
         a loading dock with a docked truck",
        scene.triangles.len()
    );
    for r in &planned.classes {
        let vox = planned.voxels_for(&r.request.class);
        match &r.plan {
            Ok(p) => {
                let lv: Vec<String> = levels(vox, &p.surface)
                    .iter()
                    .map(|l| format!("{l:.2}"))
                    .collect();
                println!(
                    "  {:<9} {:>8.1} m² drivable, {:>5} framed rectangles, levels [{}] m",
                    r.request.class.name,
                    p.surface.area_m2(vox),
                    p.rects.rects.len(),
                    lv.join(", ")
                );
            }
            Err(e) => println!("  {:<9} not placed: {e}", r.request.class.name),
        }
    }
    println!(
        "computed in {:.0} ms at 0.1 m cells; `driveway --help` lists the commands",
        ms(t)
    );
    Ok(())
}
