//! `driveway path`: shortest paths for a vehicle class between 3D points.

use super::args::*;
use super::surface::rects_obj;
use clap::Args;
use driveway_core::error::{InputError, Result};
use driveway_core::path::{PathError, PathResult};
use driveway_core::pipeline::ms;
use driveway_core::scene::Scene;
use driveway_core::surface::{SeedError, nearest_drivable};
use driveway_core::vehicle::Up;
use glam::DVec3;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct PathArgs {
    /// Scene: a mesh (.obj, .stl, .gltf, .glb; read as Y-up metres) or a .toml layout (whose objects may say `up = "z"` and `unit = "mm"`).
    pub scene: PathBuf,
    /// Start X,Y,Z (world metres).
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub from: Option<DVec3>,
    /// Goal X,Y,Z; repeat for several goals from the same start.
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub to: Vec<DVec3>,
    /// File of queries, one per line: `X,Y,Z X,Y,Z` (start, goal); `#` starts a comment.
    #[arg(long, value_name = "FILE")]
    pub queries: Option<PathBuf>,
    #[command(flatten)]
    pub vehicle: VehicleArgs,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Print JSON instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Write the paths as OBJ polylines (and the rectangles as line loops) to this file.
    #[arg(long, value_name = "FILE.obj")]
    pub export: Option<PathBuf>,
}

/// Reads `X,Y,Z X,Y,Z` lines.
fn read_queries(path: &Path) -> Result<Vec<(DVec3, DVec3)>> {
    let bytes = driveway_core::io::read_input(path, "a query file", 256 << 20)?;
    let text = String::from_utf8(bytes)
        .map_err(|_| InputError::file(path, None, "invalid UTF-8: not a query file"))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() != 2 {
            return Err(InputError::file(
                path,
                Some(i + 1),
                "expected a start and a goal: `X,Y,Z X,Y,Z`",
            ));
        }
        let a = parse_point(parts[0]).map_err(|e| InputError::file(path, Some(i + 1), e))?;
        let b = parse_point(parts[1]).map_err(|e| InputError::file(path, Some(i + 1), e))?;
        out.push((a, b));
    }
    if out.is_empty() {
        return Err(InputError::file(path, None, "no queries in the file"));
    }
    Ok(out)
}

#[derive(Serialize)]
struct PathTimings {
    load: f64,
    voxelize: f64,
    surface: f64,
    rectangles: f64,
    query: f64,
}

#[derive(Serialize)]
struct PathReport {
    found: bool,
    from: [f64; 3],
    to: [f64; 3],
    length_m: f64,
    time_s: f64,
    points: Vec<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    timings_ms: PathTimings,
}

pub fn run(a: &PathArgs) -> Result<()> {
    let t = Instant::now();
    let scene = Scene::load(&a.scene)?;
    let load_ms = ms(t);
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let mut queries: Vec<(DVec3, DVec3)> = Vec::new();
    if let Some(f) = &a.queries {
        queries.extend(read_queries(f)?);
    }
    match (a.from, a.to.is_empty()) {
        (Some(from), false) => queries.extend(a.to.iter().map(|&to| (from, to))),
        (Some(_), true) => return Err(InputError::arg("--to", "required with --from")),
        (None, false) => return Err(InputError::arg("--from", "required with --to")),
        (None, true) if queries.is_empty() => {
            return Err(InputError::arg(
                "--from",
                "give --from X,Y,Z --to X,Y,Z or --queries FILE",
            ));
        }
        _ => {}
    }
    if a.vehicle.vehicle.len() > 1 {
        return Err(InputError::arg(
            "--vehicle",
            "path answers for one vehicle at a time",
        ));
    }
    let params = a.grid.params(&scene, &a.scene)?;
    let request = a.vehicle.requests(&scene, Some(queries[0].0))?.remove(0);
    let class = request.class.clone();
    let t = Instant::now();
    let vox = driveway_core::voxel::voxelize(&scene, &params, class.up == Up::NegY);
    let voxelize_ms = ms(t);
    // Nothing below reads the triangles again (7 MB on a 200k-triangle hall).
    drop(scene);
    // One surface per connected region that holds a start, grown on demand.
    let mut surfaces: Vec<(
        driveway_core::pipeline::ClassPlan,
        driveway_core::path::NavGraph,
    )> = Vec::new();
    let (mut surface_ms, mut rects_ms) = (0.0, 0.0);
    let mut reports = Vec::new();
    let mut export = String::from("# Driveway paths and framed rectangles\n");
    let mut base = 1usize;
    // Only many queries take long enough to show progress.
    let bar = super::progress(
        queries.len() as u64,
        "queries",
        a.json || queries.len() < 1000,
    );
    for &(from, to) in &queries {
        bar.inc(1);
        let local = vox.to_local(from);
        let existing = surfaces.iter().position(|(p, _)| {
            driveway_core::surface::snap_point(&vox, local, |s| p.surface.reached[s]).is_ok()
        });
        let idx = match existing {
            Some(i) => Some(i),
            None => match driveway_core::pipeline::plan_class(&vox, &class, from) {
                Ok(p) => {
                    surface_ms += p.surface_ms;
                    rects_ms += p.rects_ms;
                    let t = Instant::now();
                    let g = driveway_core::path::NavGraph::build(&vox, &p.rects);
                    rects_ms += ms(t);
                    if a.export.is_some() {
                        rects_obj(&vox, &p.surface, &p.rects, &mut export, &mut base);
                    }
                    surfaces.push((p, g));
                    Some(surfaces.len() - 1)
                }
                Err(e) => {
                    let t = Instant::now();
                    let reason = PathError::StartNotPlaced {
                        point: from,
                        class: class.name.clone(),
                        nearest: match e {
                            SeedError::OutsideGrid => None,
                            _ => nearest_drivable(&vox, &class, from),
                        },
                        cause: e,
                    };
                    reports.push((PathResult::not_found(reason), from, to, ms(t)));
                    None
                }
            },
        };
        if let Some(i) = idx {
            let (p, g) = &surfaces[i];
            let t = Instant::now();
            let r = g.find_path(&vox, &p.surface, from, to);
            reports.push((r, from, to, ms(t)));
        }
    }
    bar.finish_and_clear();
    let r3 = |v: DVec3| [round(v.x, 4), round(v.y, 4), round(v.z, 4)];
    let out: Vec<PathReport> = reports
        .iter()
        .map(|(r, from, to, q)| PathReport {
            found: r.found,
            from: r3(*from),
            to: r3(*to),
            length_m: round(r.length_m, 4),
            time_s: round(r.time_s, 3),
            points: r.points.iter().map(|&p| r3(p)).collect(),
            reason: r.reason.as_ref().map(|e| e.to_string()),
            timings_ms: PathTimings {
                load: round(load_ms, 3),
                voxelize: round(voxelize_ms, 3),
                surface: round(surface_ms, 3),
                rectangles: round(rects_ms, 3),
                query: round(*q, 4),
            },
        })
        .collect();
    if let Some(path) = &a.export {
        for (r, ..) in &reports {
            if r.found {
                let _ = writeln!(export, "o path");
                for p in &r.points {
                    let _ = writeln!(export, "v {:.4} {:.4} {:.4}", p.x, p.y + 0.05, p.z);
                }
                let idx: Vec<String> = (base..base + r.points.len())
                    .map(|i| i.to_string())
                    .collect();
                let _ = writeln!(export, "l {}", idx.join(" "));
                base += r.points.len();
            }
        }
        driveway_core::io::write_output(path, export.as_bytes()).map_err(|e| {
            InputError::arg("--export", format!("cannot write {}: {e}", path.display()))
        })?;
    }
    if a.json {
        let text = if out.len() == 1 {
            serde_json::to_string_pretty(&out[0])
        } else {
            serde_json::to_string_pretty(&serde_json::json!({ "queries": out }))
        }
        .expect("reports serialize");
        println!("{text}");
    } else {
        for r in &out {
            if r.found {
                println!(
                    "{}: {:.2} m, {:.1} s at {} m/s, {} points (query {:.3} ms)",
                    class.name,
                    r.length_m,
                    r.time_s,
                    class.speed,
                    r.points.len(),
                    r.timings_ms.query
                );
            } else {
                println!(
                    "{}: no path: {}",
                    class.name,
                    r.reason.as_deref().unwrap_or("")
                );
            }
        }
    }
    Ok(())
}
