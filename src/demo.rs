//! A small built-in hall: two levels joined by a ramp and stairs, a pipe run, a table and
//! machines. It is what `driveway` prints a summary of when run without arguments.

use crate::error::Result;
use crate::geom::SceneBuilder;
use crate::pipeline::{ClassRequest, ms, plan};
use crate::scene::Role;
use crate::surface::levels;
use crate::vehicle::Preset;
use crate::voxel::{Resolution, VoxelParams};
use glam::DVec3;
use std::time::Instant;

fn d(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

/// Height of the mezzanine floor (m).
pub const MEZZANINE: f64 = 2.6;

pub fn demo_hall() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    b.cuboid(
        "ground_floor",
        Role::Floor,
        d(0.0, -0.2, 0.0),
        d(40.0, 0.0, 24.0),
    );
    // Mezzanine over the back of the hall; 2.4 m clear underneath.
    b.cuboid(
        "mezzanine",
        Role::Floor,
        d(0.0, 2.4, 12.0),
        d(30.0, MEZZANINE, 24.0),
    );
    // 8° ramp rising along +x onto a landing that joins the mezzanine.
    let run = MEZZANINE / 8f64.to_radians().tan();
    b.ramp(
        "ramp",
        (26.5 - run, 26.5),
        (8.0, 11.0),
        (0.0, MEZZANINE),
        0.0,
        true,
    );
    b.cuboid(
        "landing",
        Role::Floor,
        d(26.5, 2.4, 8.0),
        d(30.0, MEZZANINE, 12.0),
    );
    // Worker stairs: 13 steps of 0.2 m.
    b.stairs("stairs", (2.0, 3.5), 12.0 - 13.0 * 0.3, 0.3, 0.2, 13, 0.0);
    // A pipe run 2.0 m above the floor across the east bay.
    b.cuboid(
        "pipe_run",
        Role::Static,
        d(34.0, 2.0, 0.0),
        d(34.3, 2.3, 24.0),
    );
    // A table with legs: an AGV fits under, a forklift does not.
    b.cuboid(
        "table_top",
        Role::Machine,
        d(15.0, 0.7, 2.0),
        d(17.0, 0.75, 3.5),
    );
    for (x, z) in [(15.0, 2.0), (16.95, 2.0), (15.0, 3.45), (16.95, 3.45)] {
        b.cuboid(
            "table_legs",
            Role::Machine,
            d(x, 0.0, z),
            d(x + 0.05, 0.7, z + 0.05),
        );
    }
    b.cuboid("press", Role::Machine, d(6.0, 0.0, 2.0), d(9.0, 2.2, 5.0));
    b.cuboid(
        "packer",
        Role::Machine,
        d(20.0, 0.0, 14.0),
        d(24.0, 1.8, 17.0),
    );
    b.cuboid(
        "shelf",
        Role::Shelf,
        d(8.0, MEZZANINE, 20.0),
        d(20.0, MEZZANINE + 2.5, 21.0),
    );
    b
}

/// Where each preset starts in the demo hall.
pub fn demo_homes() -> Vec<(Preset, DVec3)> {
    vec![
        (Preset::Forklift, d(12.0, 0.0, 7.0)),
        (Preset::Worker, d(4.0, 0.0, 6.0)),
        (Preset::Agv, d(12.0, 0.0, 7.0)),
    ]
}

pub fn print_summary() -> Result<()> {
    let t = Instant::now();
    let scene = demo_hall().build();
    let (_, hi) = scene.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi)?;
    let requests: Vec<ClassRequest> = demo_homes()
        .into_iter()
        .map(|(p, seed)| ClassRequest {
            class: p.class(),
            seed,
        })
        .collect();
    let planned = plan(&scene, &params, &requests);
    println!(
        "Driveway demo hall: {} triangles, two levels (0 m and {MEZZANINE} m) joined by an 8° ramp and stairs",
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
                    "  {:<9} {:>8.1} m² drivable, {:>4} framed rectangles, levels [{}] m",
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
        "computed in {:.0} ms; run `driveway --help` for the command line",
        ms(t)
    );
    Ok(())
}
