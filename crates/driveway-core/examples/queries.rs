//! Times path queries on an OBJ scene with Recast's agent (2.0 m high, 1.2 m wide, 0.9 m
//! step, 45°, 0.1 m cells): each pair of the file `REPEATS` times, the median of each pair's
//! times, then their median, p90, p99 and maximum, and the total length of the paths found
//! (the same total before and after a change that keeps the paths). The pairs file holds
//! `X,Y,Z X,Y,Z` per line; `tools/recast-peer/side_by_side.py` writes one per corpus style.
//!
//!     cargo run --release -p driveway-core --example queries -- SCENE.obj PAIRS REPEATS

use driveway_core::factory::corpus::{recast_agent, recast_grid};
use driveway_core::path::NavGraph;
use driveway_core::pipeline::plan_class;
use driveway_core::scene::{Scene, parse_point};
use driveway_core::voxel::voxelize;
use glam::DVec3;
use std::time::Instant;

fn point(s: &str) -> Option<DVec3> {
    parse_point(s).ok()
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, scene, pairs, repeats] = &args[..] else {
        return Err("usage: queries SCENE.obj PAIRS REPEATS".into());
    };
    let repeats: usize = repeats
        .parse()
        .ok()
        .filter(|&r| r > 0)
        .ok_or("REPEATS: a count of at least 1")?;
    let text = std::fs::read_to_string(pairs).map_err(|e| format!("{pairs}: {e}"))?;
    let pairs: Vec<(DVec3, DVec3)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut w = l.split_whitespace().map(point);
            match (w.next(), w.next()) {
                (Some(Some(a)), Some(Some(b))) => Ok((a, b)),
                _ => Err(format!("{}: line {}: want X,Y,Z X,Y,Z", args[2], i + 1)),
            }
        })
        .collect::<Result<_, _>>()?;
    let first = pairs.first().ok_or("no pairs")?.0;
    let scene = Scene::load(std::path::Path::new(scene)).map_err(|e| e.to_string())?;
    let grid = recast_grid(&scene).map_err(|e| e.to_string())?;
    let vox = voxelize(&scene, &grid, false);
    let class = recast_agent();
    let plan = plan_class(&vox, &class, first).map_err(|e| format!("the first start: {e}"))?;
    let t = Instant::now();
    let graph = NavGraph::build(&vox, &plan.rects);
    let graph_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); pairs.len()];
    let (mut total, mut found) = (0.0, 0);
    for rep in 0..repeats {
        for (i, &(a, b)) in pairs.iter().enumerate() {
            let t = Instant::now();
            let r = graph.find_path(&vox, &plan.surface, a, b);
            times[i].push(t.elapsed().as_secs_f64() * 1e6);
            if rep == 0 && r.found {
                total += r.length_m;
                found += 1;
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut per: Vec<f64> = times.iter_mut().map(median).collect();
    per.sort_by(f64::total_cmp);
    let at = |q: f64| per[((per.len() as f64 * q) as usize).min(per.len() - 1)];
    println!(
        "graph {graph_ms:.1} ms, {} nodes; found {found}/{}, total length {total:.4} m; \
         median {:.1} us, p90 {:.1}, p99 {:.1}, max {:.1}",
        graph.node_count(),
        pairs.len(),
        at(0.5),
        at(0.9),
        at(0.99),
        per[per.len() - 1]
    );
    Ok(())
}
