//! `driveway replan`: replays a drag of one object, each step replanned locally, and checks
//! the result against planning the final layout from scratch.

use super::args::*;
use clap::Args;
use driveway_core::error::{InputError, Result};
use driveway_core::local_update::{LocalPlan, connection_routes, drag_steps};
use driveway_core::pipeline::{class_requests, ms};
use driveway_core::scene::{Layout, MeshCache};
use glam::DVec3;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct ReplanArgs {
    /// Layout (.toml).
    pub layout: PathBuf,
    /// The object to drag and where to: `NAME:X,Y,Z` (world metres, its new position).
    #[arg(long = "move", value_name = "OBJECT:X,Y,Z", allow_hyphen_values = true)]
    pub move_to: String,
    /// Its rotation about +Y at the end of the drag (degrees, as `rotation_y_deg` in the
    /// layout); turned in equal steps along the way. Default: unchanged.
    #[arg(long, allow_hyphen_values = true)]
    pub rotate: Option<f64>,
    /// Steps the drag is replayed in, each replanned locally.
    #[arg(long, default_value_t = 1)]
    pub steps: usize,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Print JSON instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct RouteOut {
    vehicle: String,
    from: String,
    to: String,
    found: bool,
    length_m: f64,
}

#[derive(Serialize)]
struct StageMedians {
    voxels: f64,
    surfaces: f64,
    routes: f64,
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

#[derive(Serialize)]
struct Report {
    object: String,
    steps: usize,
    /// Planning the final layout from scratch (ms).
    full_ms: f64,
    /// Each step, from the move to the updated routes (ms).
    step_ms: Vec<f64>,
    /// Medians over the steps of their parts (ms): voxels, surfaces with rectangles and
    /// graphs, routes.
    stage_median_ms: StageMedians,
    /// Whether every step could be updated locally (false: some step changed the grid,
    /// and that step planned from scratch).
    local: bool,
    /// Whether the final plan equals planning from scratch: surfaces, rectangles, portals
    /// and route lengths (within 1e-6 relative).
    identical: bool,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    differences: Vec<String>,
    routes: Vec<RouteOut>,
}

fn parse_move(s: &str) -> Result<(String, DVec3)> {
    let bad = |why: String| InputError::arg("--move", why);
    let (name, point) = s
        .rsplit_once(':')
        .ok_or_else(|| bad(format!("expected OBJECT:X,Y,Z, got '{s}'")))?;
    if name.is_empty() {
        return Err(bad(format!("no object name in '{s}'")));
    }
    let p = parse_point(point).map_err(bad)?;
    Ok((name.to_string(), p))
}

pub fn run(a: &ReplanArgs) -> Result<()> {
    let (name, to) = parse_move(&a.move_to)?;
    if a.steps == 0 || a.steps > 10_000 {
        return Err(InputError::arg(
            "--steps",
            format!("must be 1 to 10000, got {}", a.steps),
        ));
    }
    if let Some(r) = a.rotate
        && !r.is_finite()
    {
        return Err(InputError::arg("--rotate", "must be a finite angle"));
    }
    let layout = Layout::load(&a.layout)?;
    let Some(object) = layout.objects.iter().position(|o| o.name == name) else {
        let names: Vec<&str> = layout.objects.iter().map(|o| o.name.as_str()).collect();
        return Err(InputError::arg(
            "--move",
            format!(
                "no object '{name}' in {} (objects: {})",
                a.layout.display(),
                names.join(", ")
            ),
        ));
    };
    let mut meshes = MeshCache::new();
    layout.load_meshes(&mut meshes)?;
    let scene = layout.to_scene_from(&meshes)?;
    let params = a.grid.params(&scene, &a.layout)?;
    drop(scene);
    let requests = class_requests(&layout);
    if requests.is_empty() {
        return Err(InputError::file(
            &a.layout,
            None,
            "no [[vehicle]] with a home to plan for",
        ));
    }
    let mut plan = LocalPlan::from_layout(&layout, &meshes, params)?;
    let mut step_ms = Vec::with_capacity(a.steps);
    let (mut voxels_ms, mut surfaces_ms, mut routes_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut local = true;
    let mut last = layout.clone();
    for step in drag_steps(&layout, object, to, a.rotate, a.steps) {
        let t = Instant::now();
        let u = plan.apply_layout(&step, &meshes)?;
        let r = Instant::now();
        let _routes = connection_routes(&step, &plan);
        routes_ms.push(ms(r));
        step_ms.push(ms(t));
        voxels_ms.push(u.voxels_ms);
        surfaces_ms.push(u.surfaces_ms);
        local &= u.local;
        last = step;
    }
    // The drag rests: the landmark tables come back, and the routes are final. (During the
    // drag a route may take another corridor of the same search cost where two tie.)
    plan.settle();
    let routes = connection_routes(&last, &plan);
    let t = Instant::now();
    let fresh = LocalPlan::new(last.to_scene_from(&meshes)?, params, requests);
    let fresh_routes = connection_routes(&last, &fresh);
    let full_ms = ms(t);
    let mut differences = plan.differences(&fresh);
    for (a, b) in routes.iter().zip(&fresh_routes) {
        let (x, y) = (a.path.length_m, b.path.length_m);
        if a.path.found != b.path.found || (x - y).abs() > 1e-6 * x.abs().max(y.abs()) {
            differences.push(format!(
                "{} {} -> {}: {x} m against {y} m from scratch",
                a.vehicle, a.from, a.to
            ));
        }
    }
    let report = Report {
        object: name,
        steps: a.steps,
        full_ms: round(full_ms, 3),
        step_ms: step_ms.iter().map(|&v| round(v, 3)).collect(),
        stage_median_ms: StageMedians {
            voxels: round(median(&voxels_ms), 3),
            surfaces: round(median(&surfaces_ms), 3),
            routes: round(median(&routes_ms), 3),
        },
        local,
        identical: differences.is_empty(),
        differences,
        routes: routes
            .iter()
            .map(|r| RouteOut {
                vehicle: r.vehicle.clone(),
                from: r.from.clone(),
                to: r.to.clone(),
                found: r.path.found,
                length_m: round(r.path.length_m, 4),
            })
            .collect(),
    };
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("plain data")
        );
        return Ok(());
    }
    let mut sorted = step_ms.clone();
    sorted.sort_by(f64::total_cmp);
    let pick = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} dragged to {:.2},{:.2},{:.2} in {} step(s): median {:.1} ms, 95th percentile {:.1} ms, \
         max {:.1} ms a step{}; from scratch {:.1} ms",
        report.object,
        to.x,
        to.y,
        to.z,
        a.steps,
        pick(0.5),
        pick(0.95),
        sorted[sorted.len() - 1],
        if local {
            ""
        } else {
            " (some steps planned from scratch)"
        },
        full_ms
    );
    let _ = writeln!(
        out,
        "identical to planning from scratch: {}",
        if report.identical { "yes" } else { "NO" }
    );
    for d in &report.differences {
        let _ = writeln!(out, "  {d}");
    }
    for r in &report.routes {
        if r.found {
            let _ = writeln!(
                out,
                "  {} {} -> {}: {:.2} m",
                r.vehicle, r.from, r.to, r.length_m
            );
        } else {
            let _ = writeln!(out, "  {} {} -> {}: no path", r.vehicle, r.from, r.to);
        }
    }
    print!("{out}");
    Ok(())
}
