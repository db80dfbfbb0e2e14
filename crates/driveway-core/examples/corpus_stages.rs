//! The corpus styles' build stages outside criterion, for side-by-side and callgrind runs:
//! per style (200,000 triangles, Recast's agent and cells), its triangles, the facets and
//! single triangles the voxelizer cuts, and the median of `REPS` runs (default 5) of
//! voxelizing and of voxels + surface + rectangles.
//!
//!     cargo run --release -p driveway-core --example corpus_stages -- [STYLE]
//!
//! `VOX_ONLY=1` voxelizes only (callgrind: `REPS=3` less `REPS=1`, over two, is one
//! voxelization's instructions); `FIND=1` times finding each object's facets instead.

use driveway_core::factory::corpus::{GROUND_POINT, Style, corpus, recast_agent, recast_grid};
use driveway_core::pipeline::plan_class;
use driveway_core::scene::facets::Facets;
use driveway_core::voxel::voxelize;
use std::time::Instant;

fn main() -> Result<(), String> {
    let only = std::env::args().nth(1);
    if let Some(o) = &only
        && Style::parse(o).is_none()
    {
        return Err(format!("{o}: not a corpus style"));
    }
    let reps: usize = match std::env::var("REPS") {
        Ok(r) => r
            .parse()
            .ok()
            .filter(|&r| r > 0)
            .ok_or("REPS: a count of at least 1")?,
        Err(_) => 5,
    };
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let class = recast_agent();
    for style in Style::ALL {
        if only.as_deref().is_some_and(|o| o != style.name()) {
            continue;
        }
        let scene = corpus(style, 200_000).build();
        if std::env::var("FIND").is_ok() {
            let t = Instant::now();
            let n: usize = scene
                .objects
                .iter()
                .map(|o| {
                    Facets::find(&scene.triangles[o.triangles.clone()])
                        .outlines
                        .len()
                })
                .sum();
            println!(
                "{:13} facets found in {:.1} ms ({n} of several triangles)",
                style.name(),
                ms(t)
            );
            continue;
        }
        let grid = recast_grid(&scene).map_err(|e| e.to_string())?;
        let (mut vox_ms, mut total_ms) = (Vec::new(), Vec::new());
        for _ in 0..reps {
            let t = Instant::now();
            let vox = voxelize(&scene, &grid, false);
            vox_ms.push(ms(t));
            if std::env::var("VOX_ONLY").is_err() {
                plan_class(&vox, &class, GROUND_POINT).map_err(|e| e.to_string())?;
                total_ms.push(ms(t));
            }
        }
        let units = scene.facets.runs.iter().filter(|&&r| r > 0).count();
        let total = if total_ms.is_empty() {
            String::new()
        } else {
            format!(
                ", with surface and rectangles {:.1} ms",
                median(&mut total_ms)
            )
        };
        println!(
            "{:13} {} triangles, {units} facets and single triangles; voxelize {:.1} ms{total}",
            style.name(),
            scene.triangles.len(),
            median(&mut vox_ms)
        );
    }
    Ok(())
}
