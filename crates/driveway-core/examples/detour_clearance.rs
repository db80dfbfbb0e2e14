//! How close Detour's paths come to what Recast's agent must keep clear of, judged on
//! Driveway's own surface for the same agent (2.0 m high, 0.6 m radius, 0.9 m step, 45°,
//! 0.1 m cells): every 5 cm along each straight path of the queries file that
//! `tools/recast-peer/driver.cpp` writes (`X,Y,Z X,Y,Z LENGTH` then the path's corners),
//! whether the agent's centre stands on the surface (at least the radius from every border
//! side), and if not, how much closer than the radius it comes to the nearest border side;
//! on flat floors only, where both agree on the height.
//! Prints one JSON line.
//!
//!     cargo run --release -p driveway-core --example detour_clearance -- SCENE.obj QUERIES

use driveway_core::factory::corpus::{recast_agent, recast_grid};
use driveway_core::pipeline::plan_class;
use driveway_core::scene::{Scene, parse_point};
use driveway_core::voxel::voxelize;
use glam::{DVec3, Vec3};

fn point(s: &str) -> Option<DVec3> {
    parse_point(s).ok()
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, scene, queries] = &args[..] else {
        return Err("usage: detour_clearance SCENE.obj QUERIES".into());
    };
    let text = std::fs::read_to_string(queries).map_err(|e| format!("{queries}: {e}"))?;
    let paths: Vec<Vec<DVec3>> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let corners: Option<Vec<DVec3>> = w.iter().skip(3).map(|s| point(s)).collect();
            match corners {
                Some(c) if c.len() >= 2 => Ok(c),
                _ => Err(format!(
                    "{queries}: line {}: no path corners after the length",
                    i + 1
                )),
            }
        })
        .collect::<Result<_, _>>()?;
    let scene = Scene::load(std::path::Path::new(scene)).map_err(|e| e.to_string())?;
    let grid = recast_grid(&scene).map_err(|e| e.to_string())?;
    let vox = voxelize(&scene, &grid, false);
    let class = recast_agent();
    let plan =
        plan_class(&vox, &class, paths[0][0]).map_err(|e| format!("the first start: {e}"))?;
    let surf = &plan.surface;
    let radius = class.width / 2.0;
    // Where local point p stands: on the surface (`Some(0)`), within the radius of a
    // border by how much (`Some(depth)`), or on no floor the surface knows (`None`).
    let judge = |p: Vec3| -> Option<f32> {
        let (cx, cz) = vox.cell_of(p.x, p.z)?;
        let s = vox
            .column_spans(vox.column_index(cx, cz))
            .filter(|&s| (vox.spans[s].height - p.y).abs() <= 0.5)
            .min_by(|&a, &b| {
                let d = |s: usize| (vox.spans[s].height - p.y).abs();
                d(a).total_cmp(&d(b))
            })?;
        // Flat floors only, where the two agree on the height: on stairs and ramps a
        // straight path's corners carry its polygons' heights, not the steps'.
        if vox.normal(s).y < 0.999 || (vox.spans[s].height - p.y).abs() > 0.25 {
            return None;
        }
        if surf.reached[s] {
            return Some(0.0);
        }
        let e = surf.border.edge(s)?;
        let q = glam::Vec2::new(p.x, p.z) / vox.cell;
        let d = e.segment_dist2(q, q).sqrt() * vox.cell;
        Some((radius - d).max(0.0))
    };
    let step = 0.05;
    let (mut total, mut outside, mut far) = (0usize, 0usize, 0usize);
    let mut depths: Vec<f32> = Vec::new();
    let mut paths_out = 0;
    for path in &paths {
        let mut any = false;
        for w in path.windows(2) {
            let n = ((w[1] - w[0]).length() / step).ceil().max(1.0) as usize;
            for k in 0..n {
                let p = vox.to_local(w[0].lerp(w[1], k as f64 / n as f64));
                total += 1;
                match judge(p) {
                    Some(0.0) => {}
                    Some(d) => {
                        outside += 1;
                        depths.push(d);
                        any = true;
                    }
                    // Not a flat floor the two agree on (stairs, ramps, a point between
                    // corners in the air), or no border within reach of the radius.
                    None => far += 1,
                }
            }
        }
        paths_out += usize::from(any);
    }
    depths.sort_by(f32::total_cmp);
    let q = |f: f64| {
        depths
            .get(((depths.len() as f64 * f) as usize).min(depths.len().saturating_sub(1)))
            .copied()
            .unwrap_or(0.0)
    };
    println!(
        "{{\"paths\": {}, \"paths_inside_the_radius\": {paths_out}, \"samples\": {total}, \"inside_the_radius\": {outside}, \"elsewhere\": {far}, \"depth_m_median\": {:.3}, \"depth_m_p95\": {:.3}, \"depth_m_max\": {:.3}}}",
        paths.len(),
        q(0.5),
        q(0.95),
        depths.last().copied().unwrap_or(0.0)
    );
    Ok(())
}
